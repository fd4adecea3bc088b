"""The rig model: rig.toml round trip, validation messages, camera geometry against hand values."""
from __future__ import annotations

import copy
import dataclasses
import math
import tomllib

import cv2
import numpy as np
import pytest

from irdepth.rig import (FORMAT, Camera, Laser, ReferenceStrip, Rig, RigError, StripeLight,
                         Timing, VisCamera, default_rig, load_rig, rig_from_dict, rig_to_dict,
                         rig_to_toml, save_rig)

TOL_PX = 1e-6        # pixel round trips through the iterative undistortion
TOL_EXACT = 1e-12    # closed-form arithmetic

DISTORTION = (-0.12, 0.03, 0.0015, -0.002, -0.004)


def _rotation(rvec) -> tuple:
    R, _ = cv2.Rodrigues(np.asarray(rvec, dtype=np.float64))
    return tuple(tuple(float(x) for x in row) for row in R)


def odd_rig() -> Rig:
    """A rig unlike the simulator's defaults: light on the left, distortion, rotated VIS camera."""
    ir = Camera(width_px=160, height_px=120, fx_px=151.3, fy_px=149.7, cx_px=80.25, cy_px=58.9,
                distortion=DISTORTION)
    vis = VisCamera(width_px=200, height_px=150, fx_px=190.1, fy_px=191.0, cx_px=99.5, cy_px=74.5,
                    distortion=(0.01, 0.0, 0.0, 0.0, 0.0),
                    rotation=_rotation([0.01, -0.03, 0.002]), translation_m=(-0.07, 0.004, 0.01))
    return Rig(ir_camera=ir, vis_camera=vis,
               stripe_light=StripeLight(position_m=(-0.4 + 0.1 + 0.2, 0.01, -0.02)),
               laser=Laser(mirror_position_m=(0.0, 0.3, 0.05), sweep_hz=None),
               reference_strip=ReferenceStrip(columns_px=(130, 150),
                                              plane=(0.1, 0.0, 0.995, -2.0)),
               timing=Timing(ir_fps_hz=29.97, vis_every=4, vis_offset=1))


def base_dict() -> dict:
    return rig_to_dict(default_rig(160, 120))


# ----------------------------------------------------------------------------------------------
# Round trip
# ----------------------------------------------------------------------------------------------

@pytest.mark.parametrize("make", [odd_rig, lambda: default_rig(160, 120)], ids=["odd", "default"])
def test_save_load_round_trip_is_exact(tmp_path, make):
    rig = make()
    path = tmp_path / "rig.toml"
    save_rig(rig, path)
    back = load_rig(path)
    assert back == rig                                   # dataclass equality: every float exact
    assert dataclasses.asdict(back) == dataclasses.asdict(rig)
    # The text itself is TOML that parses to the same document.
    assert tomllib.loads(path.read_text()) == rig_to_dict(rig)
    assert tomllib.loads(rig_to_toml(rig))["format"] == FORMAT
    assert not list(tmp_path.glob("*.tmp"))              # the atomic write left nothing behind


def test_recording_md_example_loads():
    text = """
format = "irdepth-recording/1"
[ir_camera]
width_px = 640
height_px = 480
fx_px = 580.0
fy_px = 580.0
cx_px = 319.5
cy_px = 239.5
distortion = [0.0, 0.0, 0.0, 0.0, 0.0]
[vis_camera]
width_px = 640
height_px = 480
fx_px = 600.0
fy_px = 600.0
cx_px = 319.5
cy_px = 239.5
distortion = [0.0, 0.0, 0.0, 0.0, 0.0]
rotation = [[1,0,0],[0,1,0],[0,0,1]]
translation_m = [0.08, 0.0, 0.0]
[stripe_light]
position_m = [0.45, 0.0, 0.0]
[laser]
mirror_position_m = [0.0, -0.35, 0.0]
sweep_hz = 2.0
[reference_strip]
columns_px = [8, 40]
plane = [0.0, 0.0, 1.0, -2.2]
[timing]
ir_fps_hz = 30.0
vis_every = 3
vis_offset = 0
"""
    rig = rig_from_dict(tomllib.loads(text))
    assert rig == default_rig(640, 480)
    assert rig.sx_m == 0.45 and rig.my_m == -0.35


# ----------------------------------------------------------------------------------------------
# Validation, by message
# ----------------------------------------------------------------------------------------------

def _set(d: dict, dotted: str, value) -> dict:
    d = copy.deepcopy(d)
    *head, last = dotted.split(".")
    t = d
    for k in head:
        t = t[k]
    if value is _DELETE:
        del t[last]
    else:
        t[last] = value
    return d


_DELETE = object()

BAD = [
    ("ir_camera", _DELETE, r"\[ir_camera\]: missing required table"),
    ("timing", _DELETE, r"\[timing\]: missing required table"),
    ("ir_camera.fx_px", _DELETE, r"\[ir_camera\] fx_px: missing required key"),
    ("laser.mirror_position_m", _DELETE, r"\[laser\] mirror_position_m: missing required key"),
    ("ir_camera.fy_px", "580", r"\[ir_camera\] fy_px: expected a number, got str"),
    ("ir_camera.width_px", 160.5, r"\[ir_camera\] width_px: expected an integer"),
    ("stripe_light", 3, r"\[stripe_light\]: expected a table, got int"),
    ("ir_camera.distortion", [0.0, 0.0, 0.0], r"\[ir_camera\] distortion: expected a list of 5 numbers"),
    ("vis_camera.translation_m", [0.1, 0.0], r"\[vis_camera\] translation_m: expected a list of 3"),
    ("vis_camera.rotation", [[1, 0, 0], [0, 1, 0]], r"\[vis_camera\] rotation: expected a 3×3"),
    ("ir_camera.fx_px", 0.0, r"\[ir_camera\] fx_px: must be positive, got 0"),
    ("vis_camera.fy_px", -600.0, r"\[vis_camera\] fy_px: must be positive, got -600"),
    ("ir_camera.height_px", 0, r"\[ir_camera\] height_px: must be positive"),
    ("vis_camera.rotation", [[1, 0, 0], [0, 1, 0.1], [0, 0, 1]],
     r"\[vis_camera\] rotation: not a rotation matrix \(R·Rᵀ differs from I"),
    ("vis_camera.rotation", [[-1, 0, 0], [0, 1, 0], [0, 0, 1]],
     r"\[vis_camera\] rotation: not a rotation matrix \(determinant is negative \(a reflection\)\)"),
    ("reference_strip.columns_px", [150, 160],
     r"\[reference_strip\] columns_px: \[150, 160\] is not a column range inside the IR image \(0\.\.159\)"),
    ("reference_strip.columns_px", [40, 8], r"\[reference_strip\] columns_px: \[40, 8\] is not a column range"),
    ("reference_strip.columns_px", [-1, 8], r"\[reference_strip\] columns_px: \[-1, 8\] is not a column range"),
    ("reference_strip.plane", [0.0, 0.0, 1.0, 2.2],
     r"\[reference_strip\] plane: \[0\.0, 0\.0, 1\.0, 2\.2\] is not in front of the camera"),
    ("reference_strip.plane", [0.0, 0.0, 0.0, -2.2], r"\[reference_strip\] plane: normal .* is zero"),
    ("stripe_light.position_m", [0.0, 0.1, 0.0], r"\[stripe_light\] position_m: Sx is 0"),
    ("laser.mirror_position_m", [0.0, 0.0, 0.0], r"\[laser\] mirror_position_m: My is 0"),
    ("laser.sweep_hz", 0.0, r"\[laser\] sweep_hz: must be positive"),
    ("timing.vis_offset", -1, r"\[timing\] vis_offset: must not be negative, got -1"),
    ("timing.vis_every", 0, r"\[timing\] vis_every: must be positive"),
    ("ir_camera.cx_px", 1000.0, r"\[ir_camera\] cx_px: 1000 is far outside the image width 160"),
    ("ir_camera.fx_px", float("nan"), r"\[ir_camera\] fx_px: must be finite"),
    ("format", "irdepth-recording/2", r"format: unsupported format 'irdepth-recording/2'"),
    ("format", _DELETE, r"format: missing required key"),
]


@pytest.mark.parametrize("key,value,message", BAD, ids=[f"{k}={v!r}"[:40] for k, v, _ in BAD])
def test_invalid_rig_is_refused_by_message(key, value, message):
    d = _set(base_dict(), key, value)
    with pytest.raises(RigError, match=r"^my/rig\.toml: " + message):
        rig_from_dict(d, "my/rig.toml")


def test_unknown_key_warns_with_a_hint():
    d = _set(base_dict(), "ir_camera.fx_pix", 3.0)
    with pytest.warns(UserWarning, match=r"rig\.toml: \[ir_camera\] fx_pix: unknown key, ignored "
                                         r"\(did you mean 'fx_px'\?\)"):
        rig = rig_from_dict(d)
    assert rig == default_rig(160, 120)


def test_load_rig_file_errors(tmp_path):
    with pytest.raises(RigError, match=r"rig\.toml: file not found"):
        load_rig(tmp_path / "rig.toml")
    (tmp_path / "rig.toml").write_text("format = \n")
    with pytest.raises(RigError, match=r"rig\.toml: not valid TOML"):
        load_rig(tmp_path / "rig.toml")


def test_rig_error_is_an_input_error_of_one_line():
    from irdepth.errors import InputError
    with pytest.raises(InputError) as e:
        rig_from_dict(_set(base_dict(), "ir_camera.fx_px", -1.0))
    assert "\n" not in str(e.value)


# ----------------------------------------------------------------------------------------------
# Camera helpers against hand-computed values
# ----------------------------------------------------------------------------------------------

def test_project_pinhole_by_hand():
    cam = Camera(width_px=640, height_px=480, fx_px=500.0, fy_px=400.0, cx_px=320.0, cy_px=240.0)
    uv = cam.project(np.array([[0.2, -0.1, 2.0], [0.0, 0.0, 1.0], [1.0, 1.0, -1.0]]))
    # u = cx + fx·x/z = 320 + 500·0.1, v = cy + fy·y/z = 240 − 400·0.05
    np.testing.assert_allclose(uv[0], [370.0, 220.0], atol=TOL_EXACT)
    np.testing.assert_allclose(uv[1], [320.0, 240.0], atol=TOL_EXACT)
    assert np.isnan(uv[2]).all()                     # behind the camera


def test_project_with_distortion_by_hand_and_against_opencv():
    k1, k2, p1, p2, k3 = -0.1, 0.01, 0.001, -0.002, 0.0
    cam = Camera(width_px=640, height_px=480, fx_px=500.0, fy_px=400.0, cx_px=320.0,
                 cy_px=240.0, distortion=(k1, k2, p1, p2, k3))
    uv = cam.project(np.array([0.2, -0.1, 2.0]))
    # x = 0.1, y = −0.05, r² = 0.0125; radial = 1 + k1 r² + k2 r⁴
    x, y, r2 = 0.1, -0.05, 0.0125
    radial = 1 + k1 * r2 + k2 * r2 ** 2
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    np.testing.assert_allclose(uv, [320 + 500 * xd, 240 + 400 * yd], atol=TOL_EXACT)
    pts = np.random.default_rng(1234).uniform([-1, -1, 1.5], [1, 1, 4], (50, 3))
    ref, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), cam.K, cam.dist)
    np.testing.assert_allclose(cam.project(pts), ref.reshape(-1, 2), atol=1e-9)


def test_pixel_to_ray_then_project_round_trip_with_distortion():
    cam = odd_rig().ir_camera
    vv, uu = np.mgrid[0:cam.height_px:7, 0:cam.width_px:7].astype(np.float64)
    uv = np.stack([uu, vv], axis=-1)                  # (h, w, 2) pixel grid over the image
    rays = cam.pixel_to_ray(uv)
    assert rays.shape == uv.shape[:-1] + (3,)
    assert np.all(rays[..., 2] == 1.0)
    for z in (0.5, 2.5):
        back = cam.project(z * rays)
        assert np.abs(back - uv).max() < TOL_PX


def test_distortion_round_trip_on_normalised_grid():
    cam = odd_rig().ir_camera
    xn, yn = np.meshgrid(np.linspace(-0.45, 0.45, 19), np.linspace(-0.35, 0.35, 15))
    xd, yd = cam.distort_normalized(xn, yn)
    uv = np.stack([cam.fx_px * xd + cam.cx_px, cam.fy_px * yd + cam.cy_px], axis=-1)
    ray = cam.pixel_to_ray(uv)
    # Undistortion recovers the normalised coordinates: 1e-6 px expressed in normalised units.
    assert np.abs(ray[..., 0] - xn).max() * cam.fx_px < TOL_PX
    assert np.abs(ray[..., 1] - yn).max() * cam.fy_px < TOL_PX


def test_ray_grid_matches_pixel_to_ray():
    cam = odd_rig().ir_camera
    grid = cam.ray_grid()
    assert grid.shape == (cam.height_px, cam.width_px, 2) and not grid.flags.writeable
    v, u = 37, 101
    np.testing.assert_allclose(grid[v, u], cam.pixel_to_ray(np.array([u, v]))[:2], atol=TOL_EXACT)


def test_vis_camera_transform_and_inverse():
    vis = odd_rig().vis_camera
    p = np.random.default_rng(1234).uniform(-2, 2, (100, 3))
    q = vis.from_ir(p)
    np.testing.assert_allclose(q[7], vis.R @ p[7] + vis.t, atol=TOL_EXACT)
    np.testing.assert_allclose(vis.to_ir(q), p, atol=TOL_EXACT)
    np.testing.assert_allclose(vis.from_ir(vis.to_ir(p)), p, atol=TOL_EXACT)
    # A pure translation: the IR origin sits at t in VIS coordinates.
    np.testing.assert_allclose(default_rig().vis_camera.from_ir(np.zeros(3)), [0.08, 0, 0])


def test_reference_strip_depth_by_hand():
    strip = ReferenceStrip(columns_px=(0, 1), plane=(0.0, 0.0, 1.0, -2.2))
    assert strip.depth_m(np.array([0.3, -0.2, 1.0])) == pytest.approx(2.2, abs=TOL_EXACT)
    tilted = ReferenceStrip(columns_px=(0, 1), plane=(0.6, 0.0, 0.8, -2.0))
    # n·(z·v) + d = 0 → z = 2 / (0.6·0.5 + 0.8) = 1.8181…
    assert tilted.depth_m(np.array([0.5, 0.0, 1.0])) == pytest.approx(2.0 / 1.1, abs=TOL_EXACT)
    assert np.isnan(tilted.depth_m(np.array([-0.8 / 0.6, 0.0, 1.0])))   # parallel ray


def test_timing_pairing():
    t = Timing(ir_fps_hz=30.0, vis_every=3, vis_offset=1)
    assert t.vis_count(7) == 2 and t.vis_count(8) == 3 and t.vis_count(1) == 0
    assert [t.vis_frame_of_ir(i) for i in range(8)] == [None, 0, None, None, 1, None, None, 2]
    assert [t.ir_frame_of_vis(k) for k in range(3)] == [1, 4, 7]


def test_default_rig_scales_focal_length_with_width():
    r = default_rig(320, 240)
    assert r.ir_camera.fx_px == 290.0 and r.ir_camera.cx_px == 159.5
    assert r.reference_strip.columns_px == (4, 20)
    assert math.isclose(r.sx_m, 0.45) and math.isclose(r.my_m, -0.35)
