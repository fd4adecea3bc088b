"""The simulator's truth checked against its own images and against hand-computed geometry."""
from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from irdepth.cli import main as cli_main
from irdepth.evaluate import true_hline_rows, true_vedges
from irdepth.recording import Recording
from irdepth.rig import ReferenceStrip, StripeLight, default_rig
from irdepth.sim.lights import StripeScreen, Sweep
from irdepth.sim.render import SimParams
from irdepth.sim.simulate import simulate

CHECKER = Path(__file__).resolve().parents[2] / "shared" / "tools" / "check_recording.py"
W, H = 240, 180


@pytest.fixture(scope="module")
def planes(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim") / "planes"
    simulate(out, scene="planes", n_frames=6, rig=default_rig(W, H), n_background=2)
    return Recording(out)


@pytest.fixture(scope="module")
def walk(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim") / "walk"
    simulate(out, scene="walk", n_frames=10, rig=default_rig(W, H), n_background=2)
    return Recording(out)


def test_depth_of_known_board_point_within_1mm(planes):
    # The fronto-parallel board of the `planes` scene is the plane z = 2.4 m, x in [-0.75, -0.15],
    # y in [-0.55, 0.55]. Its point (-0.45, 0.1, 2.4) projects to a hand-computed IR pixel.
    cam = planes.rig.ir_camera
    X = np.array([-0.45, 0.1, 2.4])
    u = cam.fx_px * X[0] / X[2] + cam.cx_px
    v = cam.fy_px * X[1] / X[2] + cam.cy_px
    z = planes.gt_ir_depth_m(0)[int(round(v)), int(round(u))]
    assert abs(z - 2.4) < 1e-3
    assert planes.gt_ir_mask(0)[int(round(v)), int(round(u))]
    # The same point in the VIS camera: X_vis = R X + t, pinhole projection.
    vc = planes.rig.vis_camera
    Xv = vc.R @ X + vc.t
    uv = vc.fx_px * Xv[0] / Xv[2] + vc.cx_px, vc.fy_px * Xv[1] / Xv[2] + vc.cy_px
    zv = planes.gt_vis_depth_m(0)[int(round(uv[1])), int(round(uv[0]))]
    assert abs(zv - Xv[2]) < 1e-3


def test_laser_band_pixels_satisfy_hplane_within_band(planes):
    # Pixels lit by the laser satisfy y − My = β·z up to half the band height (plus the line's width).
    rig = planes.rig
    rays = rig.ir_camera.ray_grid()
    beta = planes.gt_hplane()
    n = 0
    for i in range(planes.n_ir):
        lit = planes.gt_extra_mask("ir_laser", i)
        z = planes.gt_ir_depth_m(i)
        if lit.sum() == 0:  # the sweep overshoots the view at its ends
            continue
        n += 1
        resid_px = np.abs(rays[..., 1] - rig.my_m / np.where(z > 0, z, 1) - beta[i])[lit] * rig.ir_camera.fy_px
        assert np.percentile(resid_px, 99) < 7.5 / 2 + 2.0
    assert n >= planes.n_ir // 2


def test_laser_band_centre_in_image_within_half_px(planes):
    # The band's brightness centroid per column lies on the true line (median < 0.5 px).
    rig = planes.rig
    rays = rig.ir_camera.ray_grid()
    errs = []
    for i in range(planes.n_ir):
        img = planes.ir_frame(i).astype(float)
        rows = true_hline_rows(planes.gt_ir_depth_m(i), rays, rig.my_m, planes.gt_hplane()[i],
                               planes.gt_extra_mask("ir_laser", i))
        for u in np.flatnonzero(np.isfinite(rows))[::3]:
            r0 = rows[u]
            lo, hi = int(max(0, r0 - 8)), int(min(H, r0 + 9))
            prof = img[lo:hi, u] - np.median(img[max(0, lo - 12):min(H, hi + 12), u])
            prof = np.clip(prof, 0, None)
            if prof.max() > 15:
                errs.append(abs((np.arange(lo, hi) * prof).sum() / prof.sum() - r0))
    assert len(errs) > 100
    assert np.median(errs) < 0.5


def test_laser_band_height_is_7_to_8_px(planes):
    # Full width at half maximum of the band on a surface, over many columns.
    rig = planes.rig
    rays = rig.ir_camera.ray_grid()
    widths = []
    for i in range(planes.n_ir):
        img = planes.ir_frame(i).astype(float)
        rows = true_hline_rows(planes.gt_ir_depth_m(i), rays, rig.my_m, planes.gt_hplane()[i],
                               planes.gt_extra_mask("ir_laser", i))
        for u in np.flatnonzero(np.isfinite(rows))[::4]:
            r0 = int(round(rows[u]))
            if r0 < 15 or r0 > H - 16:
                continue
            prof = img[r0 - 15:r0 + 16, u]
            base = np.median(np.r_[prof[:5], prof[-5:]])
            p = prof - base
            if p.max() < 30:
                continue
            widths.append((p > p.max() / 2).sum())
    assert len(widths) > 50
    assert 6.5 <= np.median(widths) <= 8.5


def test_stripe_edges_in_image_where_truth_says_within_0p2_px(planes):
    # Sub-pixel peaks of the horizontal gradient lie on the true edge planes (Eq. 4).
    rig = planes.rig
    rays = rig.ir_camera.ray_grid()
    vp = planes.gt_vplanes()
    img = planes.ir_frame(0).astype(float)
    gx = cv2.Sobel(img, cv2.CV_64F, 1, 0, ksize=3)
    # Away from the boards' outlines (4 px), whose own edges would dominate the gradient window.
    inner = cv2.erode(planes.gt_ir_mask(0).astype(np.uint8), np.ones((1, 9), np.uint8)) > 0
    r, c, a, pol, on = true_vedges(planes.gt_ir_depth_m(0), rays, rig.sx_m, vp["alpha"], vp["polarity"],
                                   planes.gt_extra_mask("ir_stripe_lit", 0), inner)
    errs, signs = [], []
    for rr, cc, pp in zip(r[on], c[on], pol[on]):
        j = int(round(cc))
        if j < 3 or j > W - 4:
            continue
        win = np.abs(gx[rr, j - 2:j + 3])
        m = j - 2 + int(np.argmax(win))
        g0, g1, g2 = np.abs(gx[rr, m - 1:m + 2])
        den = g0 - 2 * g1 + g2
        sub = m + (0.5 * (g0 - g2) / den if den != 0 else 0.0)
        errs.append(abs(sub - cc))
        signs.append(np.sign(gx[rr, m]) == pp)
    assert len(errs) > 300
    assert np.median(errs) < 0.2
    assert np.mean(signs) > 0.98  # polarity +1 = dark→bright left to right


def test_shared_checker_passes(planes):
    if not CHECKER.exists():
        pytest.skip("shared/tools/check_recording.py is not beside the repository")
    res = subprocess.run([sys.executable, str(CHECKER), str(planes.path), "--gt"], capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr


def test_deterministic_for_a_seed(tmp_path):
    rig = default_rig(96, 72)
    simulate(tmp_path / "a", scene="objects", n_frames=2, rig=rig, n_background=1, seed=7)
    simulate(tmp_path / "b", scene="objects", n_frames=2, rig=rig, n_background=1, seed=7)
    simulate(tmp_path / "c", scene="objects", n_frames=2, rig=rig, n_background=1, seed=8)
    for sub in ["ir/000001.png", "vis/000000.png", "gt/ir_depth/000001.png", "background/ir/000000.png"]:
        assert (tmp_path / "a" / sub).read_bytes() == (tmp_path / "b" / sub).read_bytes()
    assert (tmp_path / "a" / "ir/000001.png").read_bytes() != (tmp_path / "c" / "ir/000001.png").read_bytes()


def test_vis_has_no_trace_of_ir_light(planes):
    # The planes scene is static: VIS frames taken with the laser at different rows differ by noise only.
    a = planes.vis_frame(0).astype(float)
    b = planes.vis_frame(1).astype(float)
    assert abs(planes.gt_hplane()[0] - planes.gt_hplane()[3]) > 0.05
    assert np.abs(a - b).mean() < 2.5
    assert np.percentile(np.abs(a - b), 99.9) < 15


def test_vis_cast_shadow_darker_than_background(walk):
    bg = np.median(walk.background_vis().astype(float), axis=0)
    n = 0
    for k in range(walk.n_vis):
        sh = walk.gt_extra_mask("vis_shadow", k)
        if sh.sum() < 30:
            continue
        n += 1
        cur = walk.vis_frame(k).astype(float).sum(-1)[sh]
        ref = bg.sum(-1)[sh]
        assert np.median(cur / np.maximum(ref, 1)) < 0.8
    assert n >= 1


def test_person_in_foreground_at_2_to_3_m(walk):
    zs = np.concatenate([walk.gt_ir_depth_m(i)[walk.gt_ir_mask(i)] for i in range(walk.n_ir)])
    assert len(zs) > 500
    assert 2.0 < np.median(zs) < 3.0


def test_light_on_the_left_strip_on_the_right_sawtooth(tmp_path):
    rig = default_rig(W, H)
    rig = rig.replace(stripe_light=StripeLight(position_m=(-0.4, 0.0, 0.0)),
                      reference_strip=ReferenceStrip(columns_px=(W - 24, W - 8), plane=(0.0, 0.0, 1.0, -2.0)))
    params = dataclasses.replace(SimParams(), waveform="sawtooth", sweep_hz=1.5)
    out = tmp_path / "left"
    simulate(out, scene="planes", n_frames=24, rig=rig, params=params, n_background=1)
    rec = Recording(out)
    assert rec.rig.sx_m == -0.4
    beta = rec.gt_hplane()
    # Sawtooth: one direction (increasing) then a jump back.
    d = np.diff(beta)
    assert (d > 0).sum() >= 18 and (d < -0.3).sum() >= 1
    # The strip is seen at its columns, at its depth.
    z = rec.gt_ir_depth_m(0)[:, W - 20:W - 12]
    assert np.median(z[z > 0]) == pytest.approx(2.0, abs=2e-3)
    if CHECKER.exists():
        res = subprocess.run([sys.executable, str(CHECKER), str(out), "--gt"], capture_output=True, text=True)
        assert res.returncode == 0, res.stdout


def test_stripe_screen_edges_and_transmission():
    s = StripeScreen(sx_m=0.45, screen_distance_m=0.5, stripe_period_m=0.01, bulb_radius_m=1e-5)
    edges = s.edges(-0.2, 0.2)
    al = np.array([e[2] for e in edges])
    assert np.allclose(np.diff(al), s.alpha_period / 2)  # duty 0.5: edges every half period
    pol = np.array([e[1] for e in edges])
    assert set(pol[::2]) != set(pol[1::2])  # polarities alternate
    # Just above a rising edge's α (to its left in the image) it is dark, just below it bright.
    a_r = [e[2] for e in edges if e[1] == 1][0]
    t = s.transmission(np.array([a_r + 1e-3, a_r - 1e-3]), np.array([2.5, 2.5]))
    assert t[0] < 0.1 and t[1] > 0.95


def test_sweep_waveforms():
    tri = Sweep(-0.3, 0.6, sweep_hz=2.0, waveform="triangle")
    assert tri.beta(0.0) == pytest.approx(-0.3)
    assert tri.beta(0.25) == pytest.approx(0.6)
    saw = Sweep(-0.3, 0.6, sweep_hz=2.0, waveform="sawtooth")
    assert saw.beta(0.2499) == pytest.approx(0.6 * 0.4998 - 0.3 * (1 - 0.4998), abs=1e-3)
    sine = Sweep(-0.3, 0.6, sweep_hz=2.0, waveform="sine")
    assert sine.beta(0.0) == pytest.approx(-0.3)
    assert sine.beta(0.25) == pytest.approx(0.6)
    assert sine.beta(0.0625) == pytest.approx(-0.3 + 0.9 * 0.5 * (1 - np.cos(np.pi / 4)))
    assert sine.speed_per_s == pytest.approx(tri.speed_per_s)     # the mean |dβ/dt|
    with pytest.raises(ValueError, match="waveform"):
        Sweep(0, 1, waveform="square")


def test_cli_rejects_bad_arguments(tmp_path, capsys):
    assert cli_main(["simulate", "--scene", "moon", "-o", str(tmp_path / "x")]) == 2
    assert "unknown scene 'moon'" in capsys.readouterr().err
    assert cli_main(["simulate", "--strip-columns", "700:720", "-o", str(tmp_path / "y")]) == 2
    assert "--strip-columns" in capsys.readouterr().err


def test_extra_truth_masks_read_and_refused(planes, tmp_path):
    from irdepth.errors import InputError

    laser = planes.gt_extra_mask("ir_laser", 2)
    raw = cv2.imread(str(planes.path / "gt" / "ir_laser" / "000002.png"), cv2.IMREAD_GRAYSCALE)
    assert laser.dtype == bool and (laser == (raw > 0)).all() and laser.any()
    with pytest.raises(InputError, match="unknown part 'ir_depth'"):
        planes.gt_extra_mask("ir_depth", 0)
    with pytest.raises(IndexError, match="IR frame 99"):
        planes.gt_extra_mask("ir_laser", 99)
    (planes.path / "gt" / "ir_stripe_lit" / "000005.png").rename(tmp_path / "kept.png")
    try:
        assert planes.gt_extra_mask("ir_stripe_lit", 5, required=False) is None
        with pytest.raises(InputError, match="000005.png: missing"):
            planes.gt_extra_mask("ir_stripe_lit", 5)
    finally:
        (tmp_path / "kept.png").rename(planes.path / "gt" / "ir_stripe_lit" / "000005.png")
