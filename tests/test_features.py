"""IR-frame features (H-line, IR silhouette, V-lines) measured against the simulator's truth.

Small captures (320×240, a dozen frames; one 640×480 capture of 8 frames for the H-line goals)
are simulated once per module; every figure is checked against ground truth with the tolerance
named in the test and kept in ``TOL``. Synthetic frames with a known answer check the parts on
their own (the residual's static structure, a blob, the frame's border, the path of curves, the
compiled kernels against NumPy/OpenCV references). The figures on 30-frame captures of every
scene are in ``bench/bench_features.py``'s output.
"""
from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from scipy.special import erf

from irdepth import evaluate as ev
from irdepth.errors import InputError
import irdepth.hline as hl
from irdepth.hline import (band_mask, estimate_laser_height, hline_candidates, hline_response,
                           locate_hline, static_response, to_float_frame)
from irdepth.recording import Recording
from irdepth.rig import default_rig
from irdepth.sim.render import SimParams
from irdepth.sim.simulate import simulate
from irdepth.silhouette import background_model, ir_silhouette
from irdepth.types import HLine, VLines
from irdepth.vlines import (crowding_px, detect_vlines, drop_crowded, edge_pixels, link_edges,
                            pattern_support, stripe_envelopes)

W, H = 320, 240

TOL = dict(
    hline640_recall=0.96,        # planes 640×480, 8 frames (measured 0.968; 0.983 on 30 frames)
    hline640_false=0.012,        # … false found columns (measured 0.009; 0.002 on 30 frames)
    hline_recall=0.925,          # walk 320×240 (measured 0.940)
    hline_false=0.06,            # … (measured 0.051; 0.208 for the frame alone)
    hline_planes_recall=0.945,   # planes 320×240 (measured 0.962)
    hline_planes_false=0.045,    # … (measured 0.032)
    hline_error_px=0.1,          # median |row − true row| (measured 0.05–0.065)
    vline_recall_interior=0.91,  # ≥ 3 px from the outline (measured 0.915; 0.923 without the
                                 # plateau fit, 0.937 without that and the crowded-segment
                                 # filter, 0.960 without those and the pattern-support
                                 # filter: at 320×240 an arm is narrower than a stripe
                                 # period; at 640×480 0.971 → 0.970 → 0.960)
    vline_recall_all=0.84,       # all foreground edge pixels (measured 0.851; 0.846 without
                                 # the plateau fit, 0.855 without that and the crowded-segment
                                 # filter, 0.884 without those and the pattern-support filter)
    vline_board_error_px=0.15,   # fronto-parallel board (measured 0.054)
    vline_mixed=0.03,
    vline_split_off=0.8,         # mixed segments' wrong pixels after / before the split (0.66)
    vline_split_recall_loss=0.01,  # recall lost by the split's dropped pieces (measured 0.001)            # segments joining fg and bg (measured 0.026; 0.007 at 640×480)
    sil_recall=0.95,             # walk (measured 0.965; 0.99 at 640×480)
    sil_other=0.14,              # lit non-subject pixels in the silhouette (measured 0.122)
    laser_height_px=0.5,         # |estimate − 7.5| (measured 7.34)
)


# ----------------------------------------------------------------------------------------------
# Fixtures: simulate once, run the stages once
# ----------------------------------------------------------------------------------------------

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
        lit = rec.gt_extra_mask("ir_stripe_lit", i)
        out["hline"].append(h)
        out["hline_none"].append(locate_hline(cands[i][1], cands[i][0]))
        out["true_rows"].append(ev.true_hline_rows(z, rays, rig.my_m, float(betas[i]),
                                                   rec.gt_extra_mask("ir_laser", i)))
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
def planes640(tmp_path_factory):
    """8 frames of the planes scene at 640×480, where the H-line goals are stated."""
    path = tmp_path_factory.mktemp("feat") / "planes640"
    simulate(path, scene="planes", n_frames=8, rig=default_rig(640, 480), seed=4)
    rec = Recording(path)
    rig = rec.rig
    rays = rig.ir_camera.ray_grid()
    cands = [hline_candidates(rec.ir_frame(i)) for i in range(rec.n_ir)]
    n = rec.n_ir
    found, true = [], []
    for i in range(n):
        p, q = (i - 1, i + 1) if 0 < i < n - 1 else ((1, 2) if i == 0 else (n - 2, n - 3))
        found.append(locate_hline(cands[i][1], cands[i][0], prev_response=cands[p][1],
                                  next_response=cands[q][1]).row_px)
        true.append(ev.true_hline_rows(rec.gt_ir_depth_m(i), rays, rig.my_m,
                                       float(rec.gt_hplane()[i]), rec.gt_extra_mask("ir_laser", i)))
    return np.concatenate(found), np.concatenate(true)


@pytest.fixture(scope="module")
def turnaround(tmp_path_factory):
    """A narrow sweep whose upper turnaround falls between frames 3 and 4, mid-image."""
    path = tmp_path_factory.mktemp("feat") / "turn"
    # Triangle sweep at the simulator's rate: frames 3 and 4 straddle the cycle's midpoint
    # (β max) symmetrically.
    hz = SimParams().sweep_hz
    phase = 0.5 - (hz / 30.0) * 3.5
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


def test_hline_planes_640_recall_at_least_96pct_false_at_most_1_2pct(planes640):
    found, true = planes640
    m = ev.hline_metrics(found, true)
    assert m["n_true"] > 3000
    assert m["recall"] >= TOL["hline640_recall"], m
    assert m["false_fraction"] <= TOL["hline640_false"], m
    assert m["median_error_px"] <= TOL["hline_error_px"], m


def test_hline_walk_320_recall_at_least_92_5pct_false_at_most_6pct(walk):
    m = _hline_metrics(walk)
    assert m["n_true"] > 2000
    assert m["recall"] >= TOL["hline_recall"], m
    assert m["false_fraction"] <= TOL["hline_false"], m


def test_hline_planes_320_recall_at_least_94_5pct_false_at_most_4_5pct(planes):
    m = _hline_metrics(planes)
    assert m["recall"] >= TOL["hline_planes_recall"], m
    assert m["false_fraction"] <= TOL["hline_planes_false"], m


def test_hline_residual_cuts_false_columns_of_the_frame_alone_by_half(walk):
    with_others = _hline_metrics(walk)
    alone = _hline_metrics(walk, "hline_none")
    assert with_others["false_fraction"] <= 0.5 * alone["false_fraction"], (with_others, alone)


def test_hline_subpixel_median_error_below_0_1px(walk, planes):
    for run in (walk, planes):
        assert _hline_metrics(run)["median_error_px"] <= TOL["hline_error_px"]


# Synthetic frames: a wall with horizontal structure, a band 7.5 rows tall.

def _band(rows, centre, height=7.5, amp=30.0):
    """Column profile of a band of ``height`` rows centred on ``centre`` (soft ends)."""
    return amp * 0.5 * (erf((rows - centre + 0.5 * height) / 0.9)
                        - erf((rows - centre - 0.5 * height) / 0.9))


def _frames_with_band(base, centres, amp=30.0, seed=1):
    rng = np.random.default_rng(seed)
    rows = np.arange(base.shape[0], dtype=np.float64)[:, None]
    out = []
    for c in centres:
        f = base + (_band(rows, c, amp=amp) if c is not None else 0.0)
        out.append(np.clip(f + rng.normal(0, 1.0, base.shape), 0, 255).astype(np.uint8))
    return out


def _locate(frames, **kw):
    c = [hline_candidates(f) for f in frames]
    return locate_hline(c[1][1], c[1][0], prev_response=c[0][1], next_response=c[2][1], **kw)


def test_hline_found_on_a_dark_gap_under_a_bright_shelf():
    # The static structure's own response is strongly negative where the band lands (a dark gap
    # under a bright bar): the residual of the frame less the other frames' minimum holds the
    # band alone.
    base = np.full((120, 160), 20.0)
    base[40:44] = 120.0                          # a bright shelf front
    base[44:60] = 8.0                            # the dark gap under it
    frames = _frames_with_band(base, [15.0, 51.3, 95.0], amp=25.0)
    h = _locate(frames)
    assert h.found.mean() > 0.95
    assert np.nanmax(np.abs(h.row_px - 51.3)) <= 0.3


def test_hline_finds_a_band_at_the_bottom_border():
    base = np.full((100, 120), 40.0)
    frames = _frames_with_band(base, [20.0, 96.5, 50.0])
    h = _locate(frames)
    assert h.found.mean() > 0.95
    assert np.nanmedian(np.abs(h.row_px - 96.5)) <= 0.5


def test_hline_refuses_a_blob_that_only_this_frame_shows():
    # A hand at the end of its swing: brighter than both other frames, but 20 rows tall.
    base = np.full((120, 160), 30.0)
    frames = _frames_with_band(base, [None, None, None])
    frames[1] = frames[1].copy()
    frames[1][50:70, 40:120] = 150
    assert not _locate(frames).found.any()
    # The same place with a band of the laser's height is the line.
    frames = _frames_with_band(base, [None, 60.0, None], amp=60.0)
    assert _locate(frames).found[40:120].all()


def test_hline_isolated_short_piece_needs_twice_the_enter_cost():
    base = np.full((100, 200), 30.0)
    rows = np.arange(100, dtype=np.float64)[:, None]
    frames = _frames_with_band(base, [None, None, None])
    for width, expect in ((6, False), (40, True)):
        f = frames[1].astype(np.float64)
        f[:, 80:80 + width] += _band(rows, 50.0)[:, :1].repeat(width, axis=1)
        fr = [frames[0], np.clip(f, 0, 255).astype(np.uint8), frames[2]]
        found = _locate(fr).found
        assert found[80:80 + width].any() == expect, width
        # evidence of 6 columns × 30 DN = 180 < 2 × enter_cost (300); 40 columns: 1200
    assert _locate(fr, enter_cost=1000.0).found.sum() == 0


def test_hline_bridges_dark_gaps_on_its_row_and_fills_them_where_the_band_is_faint():
    base = np.full((100, 200), 30.0)
    rows = np.arange(100, dtype=np.float64)[:, None]
    band = _band(rows, 50.0)[:, 0]
    f = base.copy()
    f += band[:, None]
    f[:, 60:64] = 30.0 + 0.25 * band[:, None]   # a faint gap: the band at a quarter (7.5 DN)
    f[:, 120:124] = 30.0                        # a dark gap: no light at all
    fr = _frames_with_band(base, [None, None, None])
    fr[1] = np.clip(f + np.random.default_rng(2).normal(0, 1, f.shape), 0, 255).astype(np.uint8)
    h = _locate(fr)
    assert h.found[60:64].all()                 # hysteresis: the curve's row, weaker
    assert not h.found[121:123].any()           # nothing there to fill
    assert h.found[:120].sum() + h.found[124:].sum() >= 190
    assert np.nanmax(np.abs(h.row_px - 50.0)) <= 0.5


def test_hline_evidence_is_the_frame_and_its_own_two_sided_response(walk):
    f = walk["frames"][3]
    mask, ev_ = hline_candidates(f)
    assert ev_.shape == (2,) + f.shape and ev_.dtype == np.float32
    np.testing.assert_array_equal(ev_[0], f.astype(np.float32))
    np.testing.assert_allclose(ev_[1], hline_response(f, asymmetry=1.0), atol=1e-4)
    # A frame alone as the response gives the same line as its evidence.
    c = walk["cands"]
    a = locate_hline(c[3][1], c[3][0], prev_response=c[2][1], next_response=c[4][1])
    b = locate_hline(c[3][1][0], c[3][0], prev_response=c[2][1][0], next_response=c[4][1][0])
    np.testing.assert_allclose(a.row_px, b.row_px, equal_nan=True, atol=1e-6)
    np.testing.assert_array_equal(static_response([c[2][1][0], c[4][1][0]]),
                                  np.minimum(c[2][1][0], c[4][1][0]))


def _box_kernel_ref(lo, hi, half):
    k = np.arange(-half, half + 1, dtype=np.float64)
    w = np.clip(np.minimum(k + 0.5, hi) - np.maximum(k - 0.5, lo), 0.0, None)
    return (w / w.sum()).astype(np.float32).reshape(-1, 1)


@pytest.mark.parametrize("height,asym", [(7.5, 0.25), (5.0, 1.0), (8.0, 0.0)])
def test_compiled_band_filter_equals_opencv_box_filters(height, asym):
    img = np.random.default_rng(3).uniform(0, 255, (60, 50)).astype(np.float32)
    s, g = 0.5 * height, 1.0
    half = int(math.ceil(0.5 * height + g + s))
    boxes = ((-0.5 * height, 0.5 * height), (-0.5 * height - g - s, -0.5 * height - g))
    c, a = (cv2.filter2D(img, cv2.CV_32F, _box_kernel_ref(lo, hi, half),
                         borderType=cv2.BORDER_REFLECT) for lo, hi in boxes)
    b = cv2.filter2D(img, cv2.CV_32F, _box_kernel_ref(-0.5 * height - g - s, -0.5 * height - g,
                                                      half)[::-1].copy(),
                     borderType=cv2.BORDER_REFLECT)
    ref = c - 0.5 * (a + b) - 0.5 * asym * np.abs(a - b)
    got = hline_response(img, height_px=height, asymmetry=asym)
    inner = slice(half + 1, -half - 1)           # away from the rows where one side box is out
    np.testing.assert_allclose(got[inner], ref[inner], atol=0.02)


@pytest.mark.parametrize("sigma", [1.0, 2.0, 3.0])
def test_compiled_row_smoothing_equals_opencv(sigma):
    img = np.random.default_rng(4).uniform(0, 255, (20, 70)).astype(np.float32)
    k = int(math.ceil(3 * sigma))
    ref = cv2.GaussianBlur(img, (2 * k + 1, 1), sigma, sigmaY=0, borderType=cv2.BORDER_REFLECT)
    np.testing.assert_allclose(hl._smooth_rows(img, sigma), ref, atol=1e-3)


def test_band_mask_is_the_rows_within_half_a_band_and_the_margin():
    r = np.random.default_rng(5).uniform(-5, 65, 40)
    r[::7] = np.nan
    m = band_mask(HLine(row_px=r), (60, 40), height_px=7.5, margin_px=2.0)
    rows = np.arange(60)[:, None]
    with np.errstate(invalid="ignore"):
        np.testing.assert_array_equal(m, np.abs(rows - r[None, :]) <= 5.75)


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
                               rec.gt_extra_mask("ir_laser", i))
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

def test_silhouette_recall_at_least_95pct_other_at_most_14pct_shadow_apart(walk):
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

def test_vline_recall_at_least_91pct_interior_84pct_all_within_half_px(walk):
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
        assert np.all(v.length >= 3)                       # min_piece_px (8 if never split)
        # segments ordered by first pixel (row, then column)
        first = v.start[:-1]
        key = v.row[first].astype(np.float64) * 1e4 + v.col_px[first]
        assert np.all(np.diff(key) >= 0)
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
    assert bridged >= 0.85 * clean, (bridged, clean)   # measured 15 of 17 (16 with normalize=False)
    assert cut <= 0.1 * clean, (cut, clean)


def test_vline_never_bridges_a_silhouette_gap():
    img = np.zeros((60, 40), np.uint8)
    img[:, 20:] = 200                                          # one straight edge at x = 19.5
    sil = np.ones_like(img, bool)
    sil[30, :] = False                                         # a one-row gap
    # (one edge alone is no stripe pattern: the pattern-support filter is off)
    v = detect_vlines(img, sil, max_gap_rows=3, min_pattern_support=0.0)
    assert v.n_segments == 2
    assert all(int(v.segment(k)[0].max()) < 30 or int(v.segment(k)[0].min()) > 30
               for k in range(2))
    v = detect_vlines(img, None, max_gap_rows=3, min_pattern_support=0.0)
    assert v.n_segments == 1 and len(v.row) == 60


def test_vline_compiled_path_equals_edge_pixels_then_link_edges(walk):
    # detect_vlines runs one compiled pass (edges clipped to the silhouette on the fly); the
    # public two-step path (NumPy edge_pixels, then link_edges) must give the same segments
    # (the envelopes of the normalisation seeing the same silhouette).
    for i in (2, 7):
        f, s, h = walk["frames"][i], walk["sil"][i], walk["hline"][i]
        fast = detect_vlines(f, s, hline=h)
        r, c, p, st = edge_pixels(f, silhouette=s)
        slow = link_edges(r, c, p, (H, W), strength=st, inside=s,
                          band=band_mask(h, (H, W)))
        assert fast.n_segments == slow.n_segments > 20
        np.testing.assert_array_equal(fast.row, slow.row)
        np.testing.assert_allclose(fast.col_px, slow.col_px, atol=1e-4)
        np.testing.assert_array_equal(fast.polarity, slow.polarity)


def _purity(run, **kw):
    """Purity figures (summed over the frames) and the recall of V-lines detected with ``kw``."""
    tot = dict.fromkeys(("n_segments", "n_pixels", "n_impure", "impure_pixels", "off_pixels",
                         "n_no_edge", "no_edge_pixels"), 0)
    found, true = ([], [], []), ([], [], [])
    for i in range(len(run["frames"])):
        v = detect_vlines(run["frames"][i], run["sil"][i], hline=run["hline"][i], **kw)
        tr, tc, ta, tp, on = run["tv"][i]
        m = ev.vline_purity_metrics(v.row, v.col_px, v.start, v.polarity, tr, tc, tp, ta)
        for k in tot:
            tot[k] += m[k]
        for lst, arrs in ((found, (v.row + i * (H + 1), v.col_px,
                                   v.polarity[v.segment_of_pixel])),
                          (true, (tr[on] + i * (H + 1), tc[on], tp[on]))):
            for a, b in zip(lst, arrs):
                a.append(b)
    rec = ev.vline_metrics(*[np.concatenate(x) for x in found],
                           *[np.concatenate(x) for x in true])["recall"]
    # pixels that segments following a true edge for most of their length get wrong
    mixed_off = (tot["off_pixels"] - tot["no_edge_pixels"]) / tot["n_pixels"]
    return tot, mixed_off, rec


def test_vline_split_and_weak_filter_cut_the_wrong_pixels_of_mixed_segments_by_a_fifth(walk):
    """Pixels of segments that leave their true stripe edge (walk 320×240, 12 frames).

    Measured: 20 % of the segment pixels as linked, 13 % after the split and the weak-segment
    filter; recall of the foreground edge pixels 0.884 → 0.884 (pieces of 3 px and more kept).
    """
    # (the pattern-support and the crowded-segment filters, tested on their own below, are off
    # in both)
    before, off0, rec0 = _purity(walk, split=False, min_relative_strength=0.0,
                                 min_pattern_support=0.0, crowded_max_px=0)
    after, off1, rec1 = _purity(walk, min_pattern_support=0.0, crowded_max_px=0)
    assert before["n_pixels"] > 10000
    assert off1 <= TOL["vline_split_off"] * off0, (off0, off1)
    assert rec1 >= rec0 - TOL["vline_split_recall_loss"], (rec0, rec1)
    # The pixels of impure segments of any kind (74 % → 61 %) fall too.
    frac = lambda t: t["impure_pixels"] / t["n_pixels"]
    assert frac(after) <= 0.9 * frac(before), (frac(before), frac(after))



def test_vline_crowded_filter_drops_mostly_segments_on_no_stripe_edge(walk):
    """Short segments crowded against a neighbouring edge — the contour and the cut stripe ends
    where an occluding contour breaks the pattern — are dropped (walk 320×240, 12 frames).

    Measured: 613 of 10 359 segment pixels dropped; 575 of them (94 %) in impure segments, 413
    (67 %) in segments on no stripe edge at all; recall of the foreground edge pixels within
    0.5 px 0.855 → 0.846 (at 640×480, 2 s: 0.922 → 0.910, and end to end the walk's dense p90
    20.9 → 19.1 mm, see ``vlines.link_edges``).
    """
    before, _, rec0 = _purity(walk, crowded_max_px=0)
    after, _, rec1 = _purity(walk)
    dropped = before["n_pixels"] - after["n_pixels"]
    assert dropped >= 300, dropped
    assert before["impure_pixels"] - after["impure_pixels"] >= 0.8 * dropped
    assert before["no_edge_pixels"] - after["no_edge_pixels"] >= 0.5 * dropped
    assert rec1 >= rec0 - 0.015, (rec0, rec1)


def test_crowding_is_the_median_nearest_neighbour_distance_and_bad_settings_are_named():
    """Three segments in rows 0–3: a at column 10, b at 18 (8 px on), c at 20 in rows 0–1 and
    at 30 in rows 2–3. Crowding: a 8; b 2 in two rows, 8 in two (median 5); c 2, 2, 12, 12 (7)."""
    rows = np.array([0, 1, 2, 3] * 3, np.int32)
    cols = np.array([10.0] * 4 + [18.0] * 4 + [20.0, 20.0, 30.0, 30.0])
    vl = VLines(row=rows, col_px=cols, start=np.array([0, 4, 8, 12]),
                polarity=np.array([1, -1, 1], np.int8))
    np.testing.assert_allclose(crowding_px(vl), [8.0, 5.0, 7.0])
    kept = drop_crowded(vl, max_gap_px=6.0, max_length_px=5)     # b goes
    assert kept.n_segments == 2 and kept.polarity.tolist() == [1, 1]
    np.testing.assert_array_equal(kept.col_px, np.r_[cols[:4], cols[8:]])
    assert drop_crowded(vl, max_gap_px=6.0, max_length_px=4).n_segments == 3   # 4 rows: kept
    frame = np.zeros((H, W), np.uint8)
    with pytest.raises(InputError, match="crowded_gap"):
        detect_vlines(frame, crowded_gap=-1.0)
    with pytest.raises(InputError, match="crowded_max_px"):
        detect_vlines(frame, crowded_max_px=2.5)


def test_vline_pattern_support_drops_segments_on_no_stripe_edge(walk):
    """Segments outside the stripe pattern — outline, occluding contour, shadow border — are
    dropped (walk 320×240, 12 frames).

    Measured: pixels of segments with no pixel on a true stripe edge 3 460 → 1 935 (of
    12 449 → 10 400 segment pixels); pixels on the true edge their segment follows 7 352 →
    7 067; recall of the foreground edge pixels within 0.5 px 0.880 → 0.857 (an arm narrower
    than a stripe period holds edges with no neighbour of the pattern; at 640×480, 2 s, the
    loss is 0.0014 on walk and on objects).
    """
    before, _, rec0 = _purity(walk, min_pattern_support=0.0)
    after, _, rec1 = _purity(walk)
    assert before["no_edge_pixels"] > 2000
    assert after["no_edge_pixels"] <= 0.6 * before["no_edge_pixels"], (before, after)
    # the pixels on a true edge: those of segments that follow one for most of their length
    kept_true = lambda t: t["n_pixels"] - t["off_pixels"]
    assert kept_true(after) >= 0.95 * kept_true(before), (before, after)
    assert rec1 >= rec0 - 0.03, (rec0, rec1)


def _pattern_image(lone_col, width=96, period=16, x0=8.3, n_edges=6, flip=False):
    """Rows of a stripe pattern (``n_edges`` alternating edges ``period`` / 2 apart from
    ``x0``), then a lone bright step at ``lone_col`` (an outline); mirrored with ``flip``."""
    x = np.arange(width)[None, :]
    step = lambda c0: 0.5 * (1 + erf((x - c0) / (1.2 * math.sqrt(2))))
    img = 40.0 + sum((-1) ** k * 150 * step(x0 + k * period / 2) for k in range(n_edges))
    img = img + 120 * step(lone_col)
    img = np.repeat(img, 40, axis=0).astype(np.float32)
    return img[:, ::-1].copy() if flip else img


@pytest.mark.parametrize("flip", [False, True])
def test_vline_pattern_support_keeps_the_pattern_drops_a_lone_edge_mirror_symmetric(flip):
    img = _pattern_image(80.4, flip=flip)
    med = lambda v: sorted(round(float(np.median(v.segment(s)[1])), 1)
                           for s in range(v.n_segments))
    mirror = (lambda c: round(95 - c, 1)) if flip else (lambda c: c)
    pattern = sorted(mirror(8.3 + 8 * k) for k in range(6))
    kw = dict(normalize=False)
    assert med(detect_vlines(img, min_pattern_support=0.0, **kw)) == \
        sorted(pattern + [mirror(80.4)])
    assert med(detect_vlines(img, **kw)) == pattern
    # The same test as a per-segment figure, for segments that are kept and marked.
    allv = detect_vlines(img, min_pattern_support=0.0, **kw)
    sup = pattern_support(allv)
    lone = [k for k in range(allv.n_segments)
            if abs(np.median(allv.segment(k)[1]) - mirror(80.4)) < 0.5]
    assert len(lone) == 1 and sup[lone[0]] == 0.0
    assert np.all(np.delete(sup, lone) == 1.0)
    # The pattern compressed to 10 px (a slanted surface): kept by the even spacing.
    img = _pattern_image(80.4, period=10, x0=20.3, flip=flip)
    assert med(detect_vlines(img, **kw)) == sorted(mirror(20.3 + 5 * k) for k in range(6))


@pytest.mark.parametrize("kw, match", [
    (dict(min_pattern_support=1.5), "min_pattern_support must be in"),
    (dict(pattern_tol=0.5), "pattern_tol must be in"),
    (dict(pattern_ratio=0.0), "pattern_ratio must be in"),
    (dict(pattern_max_gap=-1.0), "pattern_max_gap must be a positive"),
])
def test_vline_pattern_support_bad_parameters(kw, match):
    img = _pattern_image(80.4)
    with pytest.raises(InputError, match=match):
        detect_vlines(img, **kw)
    r, c, p, st = edge_pixels(img)
    with pytest.raises(InputError, match=match):
        link_edges(r, c, p, img.shape, strength=st, **kw)


def _edge_image(col_of_row, width=48, sigma=1.2, seed=5):
    """A soft dark→bright edge at ``col_of_row[r]`` in each row, 1 DN of noise."""
    x = np.arange(width)[None, :]
    c = np.asarray(col_of_row, np.float64)[:, None]
    img = 40 + 150 * 0.5 * (1 + erf((x - c) / (sigma * math.sqrt(2))))
    img += np.random.default_rng(seed).normal(0.0, 1.0, img.shape)
    return np.clip(img, 0, 255).astype(np.float32)


@pytest.mark.parametrize("kind", ["kink", "jump"])
def test_vline_split_cuts_a_stripe_edge_that_turns_into_another_edge(kind):
    rows = np.arange(60)
    if kind == "kink":   # straight down, then along a shadow border at 0.6 columns per row
        col = np.where(rows < 30, 20.3, 20.3 + 0.6 * (rows - 30))
    else:                # 0.9 px to the right from row 30 on: within link_px, another edge
        col = np.where(rows < 30, 20.3, 21.2)
    img = _edge_image(col)
    linked = detect_vlines(img, split=False, min_pattern_support=0.0)  # one edge: no pattern
    assert linked.n_segments == 1 and linked.length[0] == 60
    v = detect_vlines(img, min_pattern_support=0.0)
    assert v.n_segments == 2, v.length
    first_row_of_second = v.segment(1)[0][0]
    assert abs(first_row_of_second - 30) <= 1, first_row_of_second
    # each piece follows its own edge within 0.1 px
    for s in range(2):
        r, c = v.segment(s)
        assert np.max(np.abs(c - col[r])) <= 0.1 + 0.5 * (abs(r - 30) <= 1).any()


def test_vline_weak_segment_amid_strong_stripe_edges_is_dropped_weak_stripes_alone_kept():
    x = np.arange(64)[None, :]

    def edge(c0, amp):
        return amp * 0.5 * (1 + erf((x - c0) / (1.2 * math.sqrt(2))))

    # Three stripe edges of 150 DN and, in the dark stripe, a texture step of 20 DN. (Three
    # edges are no periodic pattern: the envelope normalisation, which needs one, is off.)
    img = np.repeat(30 + edge(10.3, 150) - edge(26.3, 150) + edge(42.3, 150) + edge(34.2, 20),
                    40, axis=0).astype(np.float32)
    cols = lambda v: [round(float(np.median(v.segment(s)[1])), 1) for s in range(v.n_segments)]
    kw = dict(normalize=False, min_pattern_support=0.0)  # nor is it a pattern of 16 px
    assert cols(detect_vlines(img, **kw)) == [10.3, 26.3, 42.3]
    assert cols(detect_vlines(img, min_relative_strength=0.0, **kw)) == [10.3, 26.3, 34.2, 42.3]
    # Stripe edges of 20 DN alone (dark clothing) are not weak: the test is relative.
    dim = np.repeat(30 + edge(10.3, 20) - edge(26.3, 20) + edge(42.3, 20), 40, axis=0)
    assert cols(detect_vlines(dim.astype(np.float32), **kw)) == [10.3, 26.3, 42.3]


def test_vline_split_leaves_a_smoothly_curved_edge_whole():
    rows = np.arange(60)
    col = 24.0 + 0.006 * (rows - 30.0) ** 2   # slope −0.36 … +0.35 columns per row
    v = detect_vlines(_edge_image(col), min_pattern_support=0.0)  # one edge: no pattern
    assert v.n_segments == 1 and v.length[0] == 60


def test_purity_metric_on_a_segment_that_leaves_its_edge():
    # One true edge (α = 0.1) at column 10.0 in rows 0–19, another (α = 0.2) at 13.0 in rows
    # 10–19; a segment follows the first for rows 0–14 and the second for rows 15–19, a second
    # segment lies on no true edge.
    tr = np.r_[np.arange(20), np.arange(10, 20)]
    tc = np.r_[np.full(20, 10.0), np.full(10, 13.0)]
    ta = np.r_[np.full(20, 0.1), np.full(10, 0.2)]
    tp = np.ones(30, np.int8)
    rows = np.r_[np.arange(20), np.arange(5)]
    cols = np.r_[np.full(15, 10.4), np.full(5, 12.8), np.full(5, 30.0)]
    m = ev.vline_purity_metrics(rows, cols, np.array([0, 20, 25]), np.array([1, 1], np.int8),
                                tr, tc, tp, ta)
    np.testing.assert_allclose(m["impurity"], [0.25, 1.0])
    assert (m["n_impure"], m["impure_pixels"], m["off_pixels"]) == (2, 25, 10)
    assert (m["n_no_edge"], m["no_edge_pixels"]) == (1, 5)
    # The wrong polarity matches nothing.
    m = ev.vline_purity_metrics(rows, cols, np.array([0, 20, 25]), np.array([-1, 1], np.int8),
                                tr, tc, tp, ta)
    assert m["n_no_edge"] == 2


def test_vline_envelope_normalisation_removes_the_pull_of_shading_to_at_most_0_1px():
    # Stripes of period 16 px (soft edges, σ 1 px) under a shading that falls by 3 % of its
    # middle value per pixel towards the left (a limb): the plain gradient peak is pulled
    # towards the bright side by up to 0.14 px where the light is dim; dividing by the
    # envelopes leaves at most 0.1 px, a third on average (both without the plateau fit,
    # which takes the tilt out of the plain gradient too: 0.07 px at most).
    x = np.arange(96, dtype=np.float64)
    edges = 8.3 + 8.0 * np.arange(10)                       # +, −, +, … (period 16)
    t = sum((1 if k % 2 == 0 else -1) * 0.5 * (1 + erf((x - e) / math.sqrt(2)))
            for k, e in enumerate(edges))
    shade = 120 * np.clip(1 + 0.03 * (x - 48), 0.05, None)
    img = np.repeat((15 + shade * t)[None], 20, axis=0).astype(np.float32)
    inner = edges[3:-2]          # lit well enough, and not at the ends of the pattern
    err = {}
    for norm in (False, True):
        r, c, p, _ = edge_pixels(img, normalize=norm, plateau_fit=False)
        c = c[r == 10]
        err[norm] = np.array([c[np.argmin(np.abs(c - e))] - e for e in inner])
    assert np.max(np.abs(err[False])) >= 0.12, err[False]     # measured 0.14
    assert np.max(np.abs(err[True])) <= 0.1, err[True]        # measured 0.08
    assert np.mean(np.abs(err[True])) <= 0.5 * np.mean(np.abs(err[False])), err  # 0.37


def test_stripe_envelopes_hold_the_pattern_and_ignore_pixels_outside_the_silhouette():
    x = np.arange(80)
    row = np.where((x // 8) % 2 == 0, 40.0, 160.0)       # period 16, hard edges
    img = np.repeat(row[None], 6, axis=0).astype(np.float32)
    sil = np.ones_like(img, bool)
    sil[:, 60:] = False
    img[:, 60:] = 255.0                                    # a bright wall beyond the outline
    bright, dark = stripe_envelopes(img, sil, period_px=16)
    np.testing.assert_allclose(bright[:, 8:52], 160.0, atol=1e-3)
    np.testing.assert_allclose(dark[:, 8:52], 40.0, atol=1e-3)
    assert np.all(bright[:, :60] <= 160.0 + 1e-3)           # the wall does not leak in
    with pytest.raises(InputError, match="period_px must be a number >= 2"):
        stripe_envelopes(img, sil, period_px=1.0)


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
    with pytest.raises(InputError, match="max_kink must be a positive number"):
        detect_vlines(f, max_kink=0.0)
    with pytest.raises(InputError, match="split_min_window_rows must be >= 2 and <= split_wind"):
        detect_vlines(f, split_window_rows=3, split_min_window_rows=4)
    with pytest.raises(InputError, match="max_strength_step must be 0 .off. or a ratio > 1"):
        link_edges([1], [3.0], [1], (H, W), max_strength_step=0.5)
    with pytest.raises(InputError, match="min_relative_strength must be in .0, 1."):
        detect_vlines(f, min_relative_strength=1.5)
    with pytest.raises(InputError, match="strength_window_px must be an integer >= 1"):
        detect_vlines(f, strength_window_px=0)
    with pytest.raises(InputError, match="min_piece_px must be >= 1"):
        detect_vlines(f, min_piece_px=0)
    with pytest.raises(InputError, match="needs at least 3 frames"):
        estimate_laser_height(walk["frames"][:2])
    with pytest.raises(InputError, match="no column shows a clear laser band"):
        estimate_laser_height([np.zeros((H, W), np.uint8)] * 3)
    with pytest.raises(InputError, match="no background frames"):
        background_model([])
    assert to_float_frame(np.full((4, 4), 65535, np.uint16)).max() == pytest.approx(255.0)
    assert isinstance(walk["hline"][0], HLine)
