"""IR-frame features (H-line, IR silhouette, V-lines) measured against the simulator's truth.

Small captures (320×240, a dozen frames) are simulated once per module; every figure is checked
against ground truth with the tolerance named in the test and kept in ``TOL``. The figures at
640×480 are in ``bench/bench_features.py``'s output.
"""
from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from scipy.special import erf

from irdepth import evaluate as ev
from irdepth.errors import InputError
from irdepth.hline import (band_mask, estimate_laser_height, hline_candidates, locate_hline,
                           to_float_frame)
from irdepth.recording import Recording
from irdepth.rig import default_rig
from irdepth.sim.render import SimParams
from irdepth.sim.simulate import simulate
from irdepth.silhouette import background_model, ir_silhouette
from irdepth.types import HLine
from irdepth.vlines import detect_vlines, edge_pixels, link_edges

W, H = 320, 240

TOL = dict(
    hline_recall=0.90,           # walk, 320×240 (measured 0.924; 0.955 at 640×480)
    hline_false=0.08,            # walk, with the XOR step (measured 0.065; 0.224 without)
    hline_error_px=0.1,          # median |row − true row| (measured 0.05)
    hline_planes_recall=0.90,    # planes (measured 0.925; 0.978 at 640×480)
    vline_recall_interior=0.95,  # ≥ 3 px from the outline (measured 0.965)
    vline_recall_all=0.85,       # all foreground edge pixels (measured 0.89)
    vline_board_error_px=0.15,   # fronto-parallel board (measured 0.054)
    vline_mixed=0.03,            # segments joining fg and bg (measured 0.021; 0.008 at 640×480)
    sil_recall=0.95,             # walk (measured 0.970; 0.99 at 640×480)
    sil_other=0.16,              # lit non-subject pixels in the silhouette (measured 0.134)
    laser_height_px=0.5,         # |estimate − 7.5| (measured 7.35)
)


# ----------------------------------------------------------------------------------------------
# Fixtures: simulate once, run the stages once
# ----------------------------------------------------------------------------------------------

def _gt(path, part, i):
    return cv2.imread(str(path / "gt" / part / f"{i:06d}.png"), cv2.IMREAD_GRAYSCALE) > 0


def _run(path) -> dict:
    """Run the three stages on every frame (offline) and collect them with the truth."""
    rec = Recording(path)
    rig = rec.rig
    rays = rig.ir_camera.ray_grid()
    betas, vp = rec.gt_hplane(), rec.gt_vplanes()
    frames = [rec.ir_frame(i) for i in range(rec.n_ir)]
    bg = background_model(rec.background_ir())
    cands = [hline_candidates(f) for f in frames]
    out = dict(rec=rec, frames=frames, bg=bg, cands=cands, hline=[], hline_none=[], true_rows=[],
               sil=[], vl=[], fg=[], lit=[], tv=[], depth=[])
    n = rec.n_ir
    for i in range(n):
        p, q = (i - 1, i + 1) if 0 < i < n - 1 else ((1, 2) if i == 0 else (n - 2, n - 3))
        h = locate_hline(cands[i][1], cands[i][0], prev_response=cands[p][1],
                         next_response=cands[q][1])
        s = ir_silhouette(frames[i], bg, hline=h)
        v = detect_vlines(frames[i], s, hline=h)
        z, fg = rec.gt_ir_depth_m(i), rec.gt_ir_mask(i)
        lit = _gt(path, "ir_stripe_lit", i)
        out["hline"].append(h)
        out["hline_none"].append(locate_hline(cands[i][1], cands[i][0]))
        out["true_rows"].append(ev.true_hline_rows(z, rays, rig.my_m, float(betas[i]),
                                                   _gt(path, "ir_laser", i)))
        out["sil"].append(s)
        out["vl"].append(v)
        out["fg"].append(fg)
        out["lit"].append(lit)
        out["depth"].append(z)
        out["tv"].append(ev.true_vedges(z, rays, rig.sx_m, vp["alpha"], vp["polarity"], lit,
                                        mask=fg))
    return out


@pytest.fixture(scope="module")
def walk(tmp_path_factory):
    path = tmp_path_factory.mktemp("feat") / "walk"
    simulate(path, scene="walk", n_frames=12, rig=default_rig(W, H), seed=3)
    return _run(path)


@pytest.fixture(scope="module")
def planes(tmp_path_factory):
    path = tmp_path_factory.mktemp("feat") / "planes"
    simulate(path, scene="planes", n_frames=9, rig=default_rig(W, H), seed=4)
    return _run(path)


@pytest.fixture(scope="module")
def turnaround(tmp_path_factory):
    """A narrow sweep whose upper turnaround falls between frames 3 and 4, mid-image."""
    path = tmp_path_factory.mktemp("feat") / "turn"
    # Triangle sweep, 2 Hz at 30 fps: frames 3 and 4 straddle the cycle's midpoint (β max).
    phase = 0.5 - (2.0 / 30.0) * 3.5
    params = SimParams(beta_range=(-0.2, 0.25), sweep_phase=phase)
    simulate(path, scene="planes", n_frames=8, rig=default_rig(W, H), params=params, seed=5,
             n_background=3)
    return Recording(path), path


def _vline_arrays(run, frames, truth_filter=None):
    """Found and true edge pixels of several frames, rows offset so frames never match."""
    f, t = ([], [], []), ([], [], [])
    for i in frames:
        v = run["vl"][i]
        tr, tc, _, tp, on = run["tv"][i]
        sel = on if truth_filter is None else on & truth_filter(run, i, tr, tc)
        off = i * (H + 1)
        for lst, arrs in ((f, (v.row + off, v.col_px, v.polarity[v.segment_of_pixel])),
                          (t, (tr[sel] + off, tc[sel], tp[sel]))):
            for a, b in zip(lst, arrs):
                a.append(b)
    return [np.concatenate(x) for x in f], [np.concatenate(x) for x in t]


def _interior(run, i, tr, tc):
    """True edge pixels at least 3 px (along the row) from the subject's outline."""
    inner = cv2.erode(run["fg"][i].astype(np.uint8), np.ones((1, 7), np.uint8)) > 0
    return inner[tr, np.clip(np.rint(tc).astype(int), 0, W - 1)]


def _flat(run, i, tr, tc):
    """True edge pixels on fronto-parallel foreground (the planes scene's board)."""
    z = run["depth"][i]
    flat = run["fg"][i] & (z > 0) & (np.abs(np.diff(z, axis=1, append=z[:, -1:])) < 1e-4) & \
        (np.abs(np.diff(z, axis=0, append=z[-1:])) < 1e-4)
    return flat[tr, np.clip(np.rint(tc).astype(int), 0, W - 1)]


# ----------------------------------------------------------------------------------------------
# H-line
# ----------------------------------------------------------------------------------------------

def _hline_metrics(run, key="hline"):
    return ev.hline_metrics(np.concatenate([h.row_px for h in run[key]]),
                            np.concatenate(run["true_rows"]))


def test_hline_recall_at_least_90pct_within_1px_walk(walk):
    m = _hline_metrics(walk)
    assert m["n_true"] > 2000
    assert m["recall"] >= TOL["hline_recall"], m


def test_hline_recall_at_least_90pct_within_1px_planes(planes):
    m = _hline_metrics(planes)
    assert m["recall"] >= TOL["hline_planes_recall"], m


def test_hline_false_columns_at_most_8pct_and_xor_cuts_them_by_half(walk):
    with_xor = _hline_metrics(walk)
    without = _hline_metrics(walk, "hline_none")
    assert with_xor["false_fraction"] <= TOL["hline_false"], with_xor
    assert with_xor["false_fraction"] <= 0.5 * without["false_fraction"], (with_xor, without)


def test_hline_subpixel_median_error_below_0_1px(walk, planes):
    for run in (walk, planes):
        assert _hline_metrics(run)["median_error_px"] <= TOL["hline_error_px"]


def test_hline_kept_at_turnaround_offline_and_live_lost_by_plain_xor(turnaround):
    rec, path = turnaround
    beta = rec.gt_hplane()
    assert abs(beta[3] - beta[4]) < 0.2 * abs(beta[2] - beta[3])  # the line nearly stands still
    rig = rec.rig
    rays = rig.ir_camera.ray_grid()
    c = [hline_candidates(rec.ir_frame(i)) for i in range(rec.n_ir)]

    def recall(i, *others, masks=False):
        kw = {} if masks else dict(prev_response=others[0][1],
                                   next_response=others[1][1] if len(others) > 1 else None)
        args = [o[0] for o in others] if masks else []
        h = locate_hline(c[i][1], c[i][0], *args, **kw)
        t = ev.true_hline_rows(rec.gt_ir_depth_m(i), rays, rig.my_m, float(beta[i]),
                               _gt(path, "ir_laser", i))
        return ev.hline_metrics(h.row_px, t)["recall"]

    for i in (3, 4):
        assert recall(i, c[i - 1], c[i + 1]) >= 0.9                    # offline
        assert recall(i, c[i - 1], c[i + 1], masks=True) >= 0.9        # offline, mask XOR
    assert recall(4, c[3], c[2]) >= 0.9                                 # live: two previous
    assert recall(4, c[3], masks=True) < 0.3                            # plain XOR with one


def test_estimate_laser_height_within_0_5px_of_7_5(walk):
    est = estimate_laser_height(walk["frames"][:8])
    assert abs(est - 7.5) <= TOL["laser_height_px"], est


def test_hline_uint16_gives_the_same_rows_as_uint8(walk):
    f8 = walk["frames"][2]
    r8 = hline_candidates(f8)[1]
    r16 = hline_candidates(f8.astype(np.uint16) * 257)[1]
    np.testing.assert_allclose(r16, r8, atol=1e-3)


# ----------------------------------------------------------------------------------------------
# Silhouette
# ----------------------------------------------------------------------------------------------

def test_silhouette_recall_at_least_95pct_shadow_reported_apart(walk):
    S, T, L = np.stack(walk["sil"]), np.stack(walk["fg"]), np.stack(walk["lit"])
    m = ev.mask_metrics(S, T)
    sh = ev.silhouette_shadow_metrics(S, T, L)
    assert m["recall"] >= TOL["sil_recall"], m
    # The cast shadow is foreground by design; what is neither subject nor shadow stays small.
    assert sh["shadow_fraction"] > 0.1, sh
    assert sh["other_fraction"] <= TOL["sil_other"], sh


def test_silhouette_leaves_the_laser_band_on_the_wall_out(planes, walk):
    # The empty scene with the laser on: the band differs from the background everywhere.
    bgs = walk["rec"].background_ir()
    bg = background_model(bgs)
    c = [hline_candidates(f) for f in bgs[:3]]
    frame = bgs[1]
    h = locate_hline(c[1][1], c[1][0], prev_response=c[0][1], next_response=c[2][1])
    assert h.found.mean() > 0.8                                   # the band is there
    plain = ir_silhouette(frame, bg, hline=np.zeros((H, W), bool))
    assert plain.sum() > 0.5 * W * 4                              # …and is foreground if kept
    assert ir_silhouette(frame, bg, hline=h).sum() == 0           # ignored with the H-line
    assert ir_silhouette(frame, bg).sum() == 0                    # dropped as thin and wide


# ----------------------------------------------------------------------------------------------
# V-lines
# ----------------------------------------------------------------------------------------------

def test_vline_recall_at_least_95pct_interior_85pct_all_within_half_px(walk):
    frames = range(len(walk["vl"]))
    found, true_in = _vline_arrays(walk, frames, _interior)
    m_in = ev.vline_metrics(*found, *true_in)
    found, true_all = _vline_arrays(walk, frames)
    m_all = ev.vline_metrics(*found, *true_all)
    assert m_in["n_true"] > 5000
    assert m_in["recall"] >= TOL["vline_recall_interior"], m_in
    assert m_all["recall"] >= TOL["vline_recall_all"], m_all


def test_vline_subpixel_median_error_at_most_0_15px_on_fronto_parallel_board(planes):
    found, true = _vline_arrays(planes, range(len(planes["vl"])), _flat)
    m = ev.vline_metrics(*found, *true)
    assert m["n_true"] > 2000
    assert m["recall"] >= 0.98, m
    assert m["median_error_px"] <= TOL["vline_board_error_px"], m


def test_vline_segments_joining_foreground_and_background_at_most_3pct(walk):
    n = mixed = 0
    for v, fg in zip(walk["vl"], walk["fg"]):
        m = ev.vline_mixing_metrics(v.row, v.col_px, v.start, fg)
        n += m["n_segments"]
        mixed += m["n_mixed"]
    assert n > 200
    assert mixed <= TOL["vline_mixed"] * n, (mixed, n)


def test_vline_segments_are_well_formed_and_inside_the_silhouette(walk):
    for v, s in zip(walk["vl"], walk["sil"]):
        assert v.start[0] == 0 and v.start[-1] == len(v.row)
        assert np.all(v.length >= 8)
        assert set(np.unique(v.polarity)) <= {-1, 1}
        for k in range(v.n_segments):
            r, c = v.segment(k)
            assert np.all(np.diff(r) >= 1)
            assert np.all(np.diff(r) <= 13)                    # bridged gaps are short
            assert np.all(np.abs(np.diff(c) / np.diff(r)) <= 3.0 + 1.5)
        assert s[v.row, np.clip(np.rint(v.col_px).astype(int), 0, W - 1)].all()


def test_vline_polarity_matches_truth(planes):
    found, true = _vline_arrays(planes, [0], _flat)
    # Swap the found polarities: almost nothing matches any more.
    flipped = (found[0], found[1], -found[2])
    assert ev.vline_metrics(*flipped, *true)["recall"] < 0.05
    assert ev.vline_metrics(*found, *true)["recall"] > 0.9


def test_vline_bridges_a_saturated_laser_band(planes):
    frame = planes["frames"][1].copy()
    h = planes["hline"][1]
    s = planes["sil"][1]
    band = band_mask(h, (H, W), margin_px=0.0)
    assert band.any(axis=0).mean() > 0.8
    # A laser far too bright for the camera: scene + laser, clipped at 255 over the band.
    laser = 400.0 * cv2.GaussianBlur(band.astype(np.float32), (0, 0), 0.8)
    frame = np.clip(frame.astype(np.float32) + laser, 0, 255).astype(np.uint8)

    def crossing(v):
        """Segments running from 8 rows above the band's centre to 8 rows below it."""
        n = 0
        for k in range(v.n_segments):
            r, c = v.segment(k)
            ci = int(np.clip(np.rint(np.median(c)), 0, W - 5))
            near = h.row_px[max(ci - 4, 0):ci + 5]
            if not np.isfinite(near).all() or np.ptp(near) > 2:
                continue                                       # no band, or a step in it
            n += (r.min() < h.row_px[ci] - 8) and (r.max() > h.row_px[ci] + 8)
        return n

    bridged = crossing(detect_vlines(frame, s, hline=h))
    cut = crossing(detect_vlines(frame, s, hline=h, band_gap_rows=0))
    clean = crossing(detect_vlines(planes["frames"][1], s, hline=h))
    assert clean >= 8
    assert bridged >= 0.9 * clean, (bridged, clean)
    assert cut <= 0.1 * clean, (cut, clean)


def test_vline_never_bridges_a_silhouette_gap():
    img = np.zeros((60, 40), np.uint8)
    img[:, 20:] = 200                                          # one straight edge at x = 19.5
    sil = np.ones_like(img, bool)
    sil[30, :] = False                                         # a one-row gap
    v = detect_vlines(img, sil, max_gap_rows=3)
    assert v.n_segments == 2
    assert all(int(v.segment(k)[0].max()) < 30 or int(v.segment(k)[0].min()) > 30
               for k in range(2))
    v = detect_vlines(img, None, max_gap_rows=3)
    assert v.n_segments == 1 and len(v.row) == 60


@pytest.mark.parametrize("subpixel,tol_px", [("gaussian", 0.005), ("parabola", 0.05)])
def test_vline_subpixel_on_a_blurred_edge(subpixel, tol_px):
    x0 = 20.3
    x = np.arange(48)
    sigma = 1.3
    row = 30 + 150 * 0.5 * (1 + erf((x - x0) / (sigma * math.sqrt(2))))
    img = np.repeat(row[None, :], 20, axis=0).astype(np.float32)
    r, c, p, _ = edge_pixels(img, subpixel=subpixel)
    assert len(r) == 20 and np.all(p == 1)
    assert np.max(np.abs(c - x0)) <= tol_px, c[:3]


# ----------------------------------------------------------------------------------------------
# Odd frames
# ----------------------------------------------------------------------------------------------

def _all_stages(frame, bg, neighbours):
    c = hline_candidates(frame)
    h = locate_hline(c[1], c[0], prev_response=neighbours[0], next_response=neighbours[1])
    s = ir_silhouette(frame, bg, hline=h)
    return h, s, detect_vlines(frame, s, hline=h)


def test_all_dark_frame_gives_nothing(walk):
    dark = np.zeros((H, W), np.uint8)
    h, s, v = _all_stages(dark, dark.astype(np.float32), [hline_candidates(dark)[1]] * 2)
    assert not h.found.any() and not s.any() and v.n_segments == 0


def test_saturated_frame_gives_no_line_and_no_edges(walk):
    sat = np.full((H, W), 255, np.uint8)
    h, s, v = _all_stages(sat, walk["bg"], [walk["cands"][0][1], walk["cands"][1][1]])
    assert not h.found.any()
    assert s.mean() > 0.99                 # everything differs from the background…
    assert v.n_segments == 0               # …but there is no edge in it


def test_frame_without_laser_gives_no_line(walk):
    bg = walk["bg"]                        # median of the background frames: no laser in it
    frame = np.clip(np.rint(bg), 0, 255).astype(np.uint8)
    r = [walk["cands"][i][1] for i in (0, 1)]
    h, s, v = _all_stages(frame, bg, r)
    assert h.found.sum() <= 0.01 * W, np.nonzero(h.found)[0]


def test_frame_without_foreground_gives_empty_silhouette_and_no_vlines(walk):
    bgs = walk["rec"].background_ir()
    bg = background_model(bgs)
    frame = bgs[1]                          # empty scene, laser on
    c = hline_candidates(frame)
    h = locate_hline(c[1], c[0], prev_response=hline_candidates(bgs[0])[1],
                     next_response=hline_candidates(bgs[2])[1])
    s = ir_silhouette(frame, bg, hline=h)
    assert s.sum() == 0
    assert detect_vlines(frame, s, hline=h).n_segments == 0


def test_frame_of_another_size_is_refused_clearly(walk):
    big = np.zeros((480, 640), np.uint8)
    with pytest.raises(InputError, match=r"background is 320×240 but the frame is 640×480"):
        ir_silhouette(big, walk["bg"])
    with pytest.raises(InputError, match=r"silhouette: shape \(240, 320\) does not match"):
        detect_vlines(big, walk["sil"][0])
    c = hline_candidates(big)
    with pytest.raises(InputError, match=r"prev_response: shape \(240, 320\) does not match"):
        locate_hline(c[1], c[0], prev_response=walk["cands"][0][1])
    with pytest.raises(InputError, match=r"prev_mask: shape \(240, 320\) does not match"):
        locate_hline(c[1], c[0], walk["cands"][0][0])
    with pytest.raises(InputError, match=r"hline: row_px has shape \(320,\), expected \(640,\)"):
        detect_vlines(big, None, hline=walk["hline"][0])
    with pytest.raises(InputError, match=r"background frame 1: is 640×480 but 320×240"):
        background_model([walk["bg"], big])


@pytest.mark.parametrize("bad,msg", [
    (np.full((H, W), np.nan, np.float32), "contains NaN or infinite values"),
    (np.zeros((H, W, 3), np.uint8), r"expected a 2-D grayscale image \(H, W\), got shape"),
    (np.zeros((H, W), np.int64), "unsupported dtype int64"),
    (np.zeros((2, W), np.uint8), "too small"),
])
def test_bad_frames_are_refused_by_message(bad, msg):
    with pytest.raises(InputError, match=msg):
        hline_candidates(bad)
    with pytest.raises(InputError, match=msg):
        detect_vlines(bad)


def test_bad_parameters_are_refused_by_message(walk):
    f = walk["frames"][0]
    with pytest.raises(InputError, match="height_px must be a finite number > 0.5"):
        hline_candidates(f, height_px=0)
    with pytest.raises(InputError, match="subpixel must be one of gaussian, parabola"):
        detect_vlines(f, subpixel="spline")
    with pytest.raises(InputError, match="differ in length"):
        link_edges([1, 2], [3.0], [1, 1], (H, W))
    with pytest.raises(InputError, match="outside the 320×240 frame"):
        link_edges([300], [3.0], [1], (H, W))
    with pytest.raises(InputError, match="needs at least 3 frames"):
        estimate_laser_height(walk["frames"][:2])
    with pytest.raises(InputError, match="no column shows a clear laser band"):
        estimate_laser_height([np.zeros((H, W), np.uint8)] * 3)
    with pytest.raises(InputError, match="no background frames"):
        background_model([])
    assert to_float_frame(np.full((4, 4), 65535, np.uint16)).max() == pytest.approx(255.0)
    assert isinstance(walk["hline"][0], HLine)
