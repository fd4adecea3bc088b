"""Calibration (irdepth.calibrate) against the truth of the simulated rig that rendered the captures.

Every capture here is rendered by irdepth.sim.boards from a known rig at 320×240; each test
calibrates from the images alone and compares with that rig (irdepth.calibrate.rig_errors).
"""
from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest

from irdepth import calibrate as C
from irdepth.cli import main
from irdepth.errors import InputError
from irdepth.rig import Laser, StripeLight, default_rig, load_rig
from irdepth.sim import boards as B

# Tolerances, all in one place (the brief's figures).
FOCAL_REL = 0.005        # focal lengths within 0.5 %
PP_PX = 2.0              # principal point within 2 px
BASELINE_M = 0.01        # Sx and My within 1 cm
ROT_DEG = 0.2            # IR→VIS rotation within 0.2°
TRANS_M = 0.01           # IR→VIS translation within 1 cm
STRIP_M = 0.005          # strip plane depth within 5 mm
RAY_PX = 0.75            # where the calibrated and the true model send one direction (distortion)

W, H = 320, 240


def _assert_rig_close(errs: dict) -> None:
    for cam in ("ir", "vis"):
        assert abs(errs[f"{cam}_fx_rel"]) < FOCAL_REL, errs
        assert abs(errs[f"{cam}_fy_rel"]) < FOCAL_REL, errs
        assert abs(errs[f"{cam}_cx_px"]) < PP_PX, errs
        assert abs(errs[f"{cam}_cy_px"]) < PP_PX, errs
    assert errs["rotation_deg"] < ROT_DEG, errs
    assert errs["translation_m"] < TRANS_M, errs
    assert abs(errs["sx_m"]) < BASELINE_M, errs
    assert abs(errs["my_m"]) < BASELINE_M, errs
    assert errs["strip_depth_m"] < STRIP_M, errs


# ----------------------------------------------------------------------------------------------
# The whole workflow, through the command line and the capture folder
# ----------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("captures")
    assert main(["calibrate", "--simulate-captures", str(d), "--size", f"{W}x{H}", "--seed", "3"]) == 0
    out = d / "calibrated.toml"
    assert main(["calibrate", str(d), "-o", str(out)]) == 0
    return load_rig(out), load_rig(d / "truth_rig.toml"), d


def test_cli_calibrates_every_number_of_the_default_rig(cli_run):
    rig, truth, _ = cli_run
    assert truth == default_rig(W, H)
    errs = C.rig_errors(rig, truth)
    _assert_rig_close(errs)
    assert errs["ir_ray_px"] < RAY_PX and errs["vis_ray_px"] < RAY_PX, errs
    # What cannot be measured is copied from the settings.
    assert rig.timing == truth.timing and rig.laser.sweep_hz == truth.laser.sweep_hz
    assert rig.reference_strip.columns_px == truth.reference_strip.columns_px


def test_cli_compare_prints_the_errors(cli_run, capsys):
    _, _, d = cli_run
    assert main(["calibrate", str(d), "-o", str(d / "again.toml"), "--compare", str(d / "truth_rig.toml")]) == 0
    out = capsys.readouterr().out
    assert "RMS reprojection" in out and "Sx = +0.45" in out and "My = -0.35" in out
    assert "errors against" in out and "strip depth" in out


def test_cli_unusable_folder_is_one_line_and_exit_2(tmp_path, capsys):
    assert main(["calibrate", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "calib.toml: file not found" in err
    assert main(["calibrate", str(tmp_path), "--board", "9x6", "--square-mm", "40"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "IR intrinsics: no board images" in err


# ----------------------------------------------------------------------------------------------
# Other rigs: lens distortion, the stripe light on the left and the mirror below
# ----------------------------------------------------------------------------------------------

def test_ir_lens_distortion_is_recovered():
    truth = default_rig(W, H)
    ir = dataclasses.replace(truth.ir_camera, distortion=(-0.25, 0.08, 0.0, 0.0, 0.0))
    truth = truth.replace(ir_camera=ir)
    # 60 mm squares: 40 mm ones shrink below what the detector finds at the strip (2.2 m, in the
    # image's barrel-compressed left part); 20 views per camera, since distortion adds unknowns.
    board = C.Board(9, 6, 0.06, 0.04)
    sim = B.render_captures(truth, board, n_intrinsics=20, seed=5)
    rig, report = C.calibrate_captures(sim.captures)
    errs = C.rig_errors(rig, truth)
    _assert_rig_close(errs)
    k1, k2 = rig.ir_camera.distortion[:2]
    assert abs(k1 + 0.25) < 0.02 and abs(k2 - 0.08) < 0.05, rig.ir_camera.distortion
    assert errs["ir_ray_px"] < RAY_PX, errs
    assert report.ir.rms_px < 0.2


def test_stripe_light_on_the_left_and_mirror_below():
    truth = default_rig(W, H)
    truth = truth.replace(stripe_light=StripeLight((-0.40, 0.02, 0.0)),
                          laser=Laser((0.0, 0.30, 0.0), sweep_hz=1.5))
    sim = B.render_captures(truth, B.board_for_rig(truth), seed=7)
    rig, report = C.calibrate_captures(sim.captures)
    errs = C.rig_errors(rig, truth)
    _assert_rig_close(errs)
    assert rig.sx_m < 0 and rig.my_m > 0
    assert report.baselines.sx_std_m < 0.002 and report.baselines.my_std_m < 0.002


# ----------------------------------------------------------------------------------------------
# Steps one at a time
# ----------------------------------------------------------------------------------------------

def test_bad_views_are_rejected_with_their_reason():
    truth = default_rig(W, H)
    board = B.DEFAULT_BOARD
    rng = np.random.default_rng(11)
    cam = truth.ir_camera
    images = {f"good{k}": B.render_view(cam, board, p, blur_px=0.6, rng=rng)
              for k, p in enumerate(B.random_poses(board, truth, 10, rng, max_angle_deg=30.0))}
    pose = B.board_pose(board, distance_m=0.9, yaw_deg=15, pitch_deg=10)
    images["blurred"] = B.render_view(cam, board, pose, blur_px=3.0, rng=rng)
    # Warped views (rolling-shutter wobble): a slow wobble fits no pose of this camera, a fast one
    # puts corners off where their neighbours put them.
    good = B.render_view(cam, board, B.board_pose(board, distance_m=0.8, yaw_deg=-20), blur_px=0.6, rng=rng)
    vv, uu = np.mgrid[0:H, 0:W].astype(np.float32)
    images["warped"] = cv2.remap(good, uu + 1.5 * np.sin(vv / 30.0), vv, cv2.INTER_LINEAR)
    images["wobbly"] = cv2.remap(good, uu + 1.5 * np.sin(vv / 9.0), vv, cv2.INTER_LINEAR)
    images["oblique"] = B.render_view(cam, board, B.board_pose(board, distance_m=0.8, yaw_deg=60.0),
                                      blur_px=0.6, rng=rng)
    images["empty"] = np.full((H, W), 90, np.uint8)
    cal, rep = C.calibrate_intrinsics(images, board, camera_name="IR", max_tilt_deg=55.0)
    reasons = {v.name: v.reason for v in rep.views if not v.used}
    assert set(reasons) == {"blurred", "warped", "wobbly", "oblique", "empty"}, reasons
    assert reasons["oblique"].startswith("too oblique (60°")
    assert reasons["blurred"].startswith("blurred")
    assert reasons["warped"].startswith("outlier reprojection error")
    assert reasons["wobbly"].startswith("corners inconsistent")
    assert reasons["empty"] == "board not found"
    assert abs(cal.fx_px / cam.fx_px - 1) < FOCAL_REL
    assert any("rejected: blurred" in line for line in rep.lines())


def test_no_board_found_names_what_to_capture():
    rng = np.random.default_rng(0)
    wall = np.linspace(70, 110, W)[None, :] + np.zeros((H, 1))
    blanks = [np.clip(wall + rng.normal(0, 2, (H, W)), 0, 255).astype(np.uint8) for _ in range(6)]
    with pytest.raises(InputError, match=r"VIS intrinsics: the board .* found sharp in 0 of 6 images, need at least 5"):
        C.calibrate_intrinsics(blanks, B.DEFAULT_BOARD, camera_name="VIS")


def test_too_few_views():
    truth = default_rig(W, H)
    rng = np.random.default_rng(2)
    views = [B.render_view(truth.ir_camera, B.DEFAULT_BOARD, p, rng=rng)
             for p in B.random_poses(B.DEFAULT_BOARD, truth, 3, rng)]
    with pytest.raises(InputError, match=r"found sharp in 3 of 3 images, need at least 5: capture 10–20"):
        C.calibrate_intrinsics(views, B.DEFAULT_BOARD, camera_name="IR")


def test_fronto_parallel_views_cannot_give_the_focal_length():
    truth = default_rig(W, H)
    board = B.DEFAULT_BOARD
    views = [B.render_view(truth.ir_camera, board,
                           B.board_pose(board, distance_m=0.9 + 0.05 * k, roll_deg=5 * k,
                                        offset_m=(0.03 * (k % 3 - 1), 0.02 * (k % 2))))
             for k in range(6)]
    with pytest.raises(InputError, match="nearly fronto-parallel"):
        C.calibrate_intrinsics(views, board, camera_name="IR")


@pytest.mark.parametrize("tilts, missing", [(((0.0, 0.0),) * 4, "Sx is unobservable"),
                                            (((30.0, 0.0), (-30.0, 0.0), (25.0, 0.0)), "My is unobservable"),
                                            (((0.0, 30.0), (0.0, -30.0), (0.0, 25.0)), "Sx is unobservable")])
def test_degenerate_light_poses(tilts, missing):
    truth = default_rig(W, H)
    sim = B.render_captures(truth, n_intrinsics=0, n_stereo=0, n_strip=0, light_tilts=tilts, seed=1)
    with pytest.raises(InputError, match=missing + r".*need 2: capture poses with the board"):
        C.calibrate_baselines(sim.captures.lights, sim.captures.board, truth.ir_camera)


def test_light_pose_needs_two_lit_frames():
    truth = default_rig(W, H)
    sim = B.render_captures(truth, n_intrinsics=0, n_stereo=0, n_strip=0, frames_per_pose=1,
                            light_tilts=((30.0, 30.0),), seed=1)
    with pytest.raises(InputError, match="lights pose00: needs at least 2 lit frames"):
        C.calibrate_baselines(sim.captures.lights, sim.captures.board, truth.ir_camera)


def test_symmetric_board_is_refused_for_stereo():
    cam = default_rig(W, H).ir_camera
    with pytest.raises(InputError, match="looks the same turned by 180°"):
        C.calibrate_extrinsics({}, C.Board(8, 6, 0.04), cam, cam)


def test_strip_columns_from_the_board_and_thickness():
    truth = default_rig(W, H)
    board = C.Board(9, 6, 0.05, 0.03, thickness_m=0.01)
    views = {f"{k}": B.render_view(truth.ir_camera, board, p, blur_px=0.6)
             for k, p in enumerate(B.strip_poses(board, truth, 2))}
    plane, cols, rep = C.calibrate_strip(views, board, truth.ir_camera)
    assert rep.columns_source == "board"
    # The columns are where the board's inner corners are, in both views.
    for p in B.strip_poses(board, truth, 2):
        uv = cv2.projectPoints(board.object_points() @ p.R.T + p.t, np.zeros(3), np.zeros(3),
                               truth.ir_camera.K, truth.ir_camera.dist)[0].reshape(-1, 2)
        assert uv[:, 0].min() - 1 <= cols[0] and cols[1] <= uv[:, 0].max() + 1
    # The plane is the strip's, not the board's face 1 cm in front of it (true depth 2.2 m).
    assert plane[2] > 0.999 and abs(-plane[3] - 2.2) < STRIP_M


def test_corner_order_is_fixed_by_the_black_corner_square():
    truth = default_rig(W, H)
    board = B.DEFAULT_BOARD
    cam = truth.ir_camera
    for roll in (0.0, 90.0, 180.0, -150.0):
        pose = B.board_pose(board, distance_m=1.0, roll_deg=roll, yaw_deg=10.0)
        corners, width, problem = C.detect_board(B.render_view(cam, board, pose, blur_px=0.6), board)
        assert problem == ""
        uv = cv2.projectPoints(board.object_points() @ pose.R.T + pose.t, np.zeros(3), np.zeros(3),
                               cam.K, cam.dist)[0].reshape(-1, 2)
        assert np.abs(corners - uv).max() < 0.3, roll
        assert 1.0 < width < 3.5


def test_fit_common_intercept_recovers_the_shared_intercept():
    rng = np.random.default_rng(4)
    z = rng.uniform(0.8, 1.6, 3000)
    group = rng.integers(0, 30, 3000)
    slopes = rng.uniform(-0.4, 0.4, 30)
    w = 0.45 + slopes[group] * z + rng.normal(0, 0.0005, 3000)
    w[:300] += rng.uniform(-0.05, 0.05, 300)  # 10 % gross outliers
    c, c_std, fitted, resid, inlier = C.fit_common_intercept(z, w, group)
    assert abs(c - 0.45) < 1e-4 and c_std < 1e-4
    assert max(abs(fitted[k] - slopes[k]) for k in range(30)) < 1e-3
    assert inlier[:300].mean() < 0.3 and inlier[300:].mean() > 0.97


def test_rendered_edges_sit_where_the_geometry_puts_them():
    """The simulator's truth: a fronto-parallel board's square edge, read off a row profile
    (box-filtered step: edge = left pixel edge + white fraction), lies at the projection."""
    cam = default_rig(640, 480).ir_camera
    board = B.DEFAULT_BOARD
    pose = B.board_pose(board, distance_m=0.8, offset_m=(0.013, 0.007))
    img = B.render_view(cam, board, pose, noise_dn=0.0).astype(np.float64)
    u0 = (pose.t[0] / pose.t[2]) * cam.fx_px + cam.cx_px  # board X = 0: white to its left, black right
    v_mid = ((pose.t[1] + 0.5 * board.square_m) / pose.t[2]) * cam.fy_px + cam.cy_px
    row = img[int(round(v_mid))]
    k = int(np.floor(u0 + 0.5))  # the pixel the edge falls in
    white, black = row[k - 3], row[k + 3]
    assert white > black + 100
    frac_white = (row[k] - black) / (white - black)
    assert abs((k - 0.5 + frac_white) - u0) < 0.02


def test_capture_folder_errors_name_the_file(tmp_path):
    img = np.full((H, W), 100, np.uint8)
    cs = C.CaptureSet(board=B.DEFAULT_BOARD, stereo={"a": (img, np.dstack([img] * 3)), "b": (img, img)},
                      lights={"p0": C.LightPose(img, {"lit_000": img})}, strip_columns_px=(4, 20))
    root = C.save_captures(tmp_path, cs)
    back = C.load_captures(tmp_path)
    assert back.board == cs.board and back.strip_columns_px == (4, 20)
    assert back.stereo["a"][1].shape == (H, W, 3) and set(back.lights["p0"].lit_images) == {"lit_000"}
    (root / "stereo" / "vis" / "b.png").unlink()
    with pytest.raises(InputError, match=r"stereo: b has no partner"):
        C.load_captures(tmp_path)
    (root / "stereo" / "ir" / "b.png").unlink()
    (root / "lights" / "p0" / "board.png").unlink()
    with pytest.raises(InputError, match=r"p0: no board.png"):
        C.load_captures(tmp_path)
    (root / "calib.toml").write_text("[board]\ninner_corners = [9]\nsquare_mm = 40\n")
    with pytest.raises(InputError, match=r"calib.toml: \[board\] inner_corners: expected two integers"):
        C.load_captures(tmp_path)
