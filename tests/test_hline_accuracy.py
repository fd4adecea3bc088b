"""H-line: the compiled fast paths against their plain definitions (exact), the kink test, and
the H-line figures against truth on small simulated scenes (320×240, 12 frames).

Figures: ``evaluate.hline_metrics`` (recall within 1 px of the first lit crossing, false found
columns) and ``evaluate.hline_geometric_metrics`` (false against every crossing of the laser
plane with a continuous surface, lit or not). Figures at 640×480 are in
``bench/bench_features.py``'s output.
"""
from __future__ import annotations

import cv2
import numpy as np
import pytest

import irdepth.evaluate as ev
import irdepth.hline as hl
from irdepth.errors import InputError
from irdepth.hline import hline_candidates, hline_response, locate_hline

W, H = 320, 240


@pytest.fixture(scope="module")
def scenes(hline_scenes):
    """The shared small walk and objects captures (``conftest.hline_scenes``)."""
    return hline_scenes


def _figures(rec, cands, **kw):
    rig = rec.rig
    rays = rig.ir_camera.ray_grid()
    beta = rec.gt_hplane()
    found, true, xr, xc = [], [], [], []
    for i in range(1, rec.n_ir - 1):
        found.append(locate_hline(cands[i][1], cands[i][0], prev_response=cands[i - 1][1],
                                  next_response=cands[i + 1][1], **kw).row_px)
        z = rec.gt_ir_depth_m(i)
        true.append(ev.true_hline_rows(z, rays, rig.my_m, float(beta[i]),
                                       rec.gt_extra_mask("ir_laser", i)))
        r, c = ev.true_hline_crossings(z, rays, rig.my_m, float(beta[i]))
        xr.append(r)
        xc.append(c + (len(found) - 1) * W)
    f, t = np.concatenate(found), np.concatenate(true)
    xr, xc = np.concatenate(xr), np.concatenate(xc)
    return dict(m1=ev.hline_metrics(f, t), m3=ev.hline_metrics(f, t, tol_px=3.0),
                g1=ev.hline_geometric_metrics(f, xr, xc),
                g3=ev.hline_geometric_metrics(f, xr, xc, tol_px=3.0))


# ---------------------------------------------------------------------------------------------
# Fast paths: the same values as the plain definitions
# ---------------------------------------------------------------------------------------------

def test_residual_response_in_one_pass_equals_response_of_frame_less_static(scenes):
    _, cands = scenes["walk"]
    img, o0, o1 = cands[5][1][0], cands[4][1][0], cands[6][1][0]
    for n_other, static in ((2, np.minimum(o0, o1)), (1, o0)):
        res = cv2.subtract(img, static)
        raw, res1 = hl._band_kernel1(img, o0, o1, n_other, 7.5, 3.75, 1.0, 0.5)
        assert np.array_equal(res1, res)
        # the same values as the response of the residual (the compiled arithmetic may differ
        # in the last bit: row_px are identical on 6 recordings × 30 frames, see the report)
        np.testing.assert_allclose(raw, hline_response(res, asymmetry=0.5), rtol=0, atol=1e-4)
    # …and the frame alone: the same as the response of the frame itself, within float32
    np.testing.assert_allclose(hl._band_kernel1(img, img, img, 0, 7.5, 3.75, 1.0, 0.25)[0],
                               hline_response(img), rtol=0, atol=1e-4)


def test_moving_excess_equals_own_less_dilated_others_where_moving(scenes):
    _, cands = scenes["walk"]
    own, oo0, oo1 = cands[5][1][1], cands[4][1][1], cands[6][1][1]
    rng = np.random.default_rng(1)
    moving = cv2.dilate((rng.random((H, W)) > 0.995).astype(np.uint8),
                        np.ones((9, 9), np.uint8)).view(bool)
    moving[:, :3] = True        # at the frame's border too
    for wdw in (1, 3, 4):
        ref = own - cv2.dilate(np.maximum(oo0, oo1), np.ones((wdw, wdw), np.uint8))
        ref[~moving] = 0.0
        got, lo, hi = hl._moving_excess(own, oo0, oo1, moving, wdw)
        assert np.array_equal(got, ref)
        # every non-zero value lies inside its row's span
        nz_r, nz_c = np.nonzero(got)
        assert ((nz_c >= lo[nz_r]) & (nz_c < hi[nz_r])).all()


@pytest.mark.parametrize("sigma", [2.0, 3.0])
def test_smoothing_on_spans_equals_whole_smoothing(sigma):
    rng = np.random.default_rng(2)
    img = np.zeros((40, 64), np.float32)
    lo = np.array([64] * 10 + [0] * 10 + [3] * 10 + [50] * 10)
    hi = np.array([0] * 10 + [64] * 10 + [20] * 10 + [64] * 10)
    for r in range(40):
        if lo[r] < hi[r]:
            img[r, lo[r]:hi[r]] = rng.normal(0, 10, hi[r] - lo[r])
    assert np.array_equal(hl._smooth_rows(img, sigma, lo, hi), hl._smooth_rows(img, sigma))


# ---------------------------------------------------------------------------------------------
# Kinks
# ---------------------------------------------------------------------------------------------

def test_kink_drops_a_centre_that_leaves_its_neighbours_keeps_steps_and_slopes():
    c = np.arange(60, dtype=np.float64)
    rows = 100.0 + 0.2 * c + np.where(c >= 30, 12.0, 0.0)   # a slope, a step at column 30
    rows[45] += 1.0                                          # one column off by 1 row
    rows[10:12] += 3.0                                       # two columns off by 3
    rows[55:] = np.nan
    out = hl._drop_kinks(rows, 2, 0.6)
    dropped = np.flatnonzero(np.isfinite(rows) & ~np.isfinite(out))
    assert dropped.tolist() == [10, 11, 45]
    assert np.array_equal(out[np.isfinite(out)], rows[np.isfinite(out)])


def test_kink_test_drops_more_false_columns_than_hits(scenes):
    for name in ("objects", "walk"):
        rec, cands = scenes[name]
        off = _figures(rec, cands, kink_px=0.0)
        on = _figures(rec, cands, kink_px=0.6)
        n_false_off = off["m1"]["n_found"] - off["m1"]["n_hit"]
        n_false_on = on["m1"]["n_found"] - on["m1"]["n_hit"]
        # measured (false dropped, hits lost): objects 14, 7; walk 16, 8 (before the centre
        # from a cut band's intact end, which moves some centres off their neighbours: 11, 5;
        # 14, 3)
        assert n_false_off - n_false_on >= 8, (name, off["m1"], on["m1"])
        assert off["m1"]["n_hit"] - on["m1"]["n_hit"] <= 12, (name, off["m1"], on["m1"])
        assert off["m1"]["n_hit"] - on["m1"]["n_hit"] < n_false_off - n_false_on
        assert on["m1"]["false_fraction"] < off["m1"]["false_fraction"]


def test_bad_kink_parameters_raise_one_line(scenes):
    _, cands = scenes["objects"]
    for kw, msg in (({"kink_px": -1.0}, "kink_px must be a finite number >= 0"),
                    ({"kink_half_px": -2}, "kink_half_px must be >= 0")):
        with pytest.raises(InputError, match=msg):
            locate_hline(cands[1][1], cands[1][0], prev_response=cands[0][1],
                         next_response=cands[2][1], **kw)


# ---------------------------------------------------------------------------------------------
# Cut bands and steps (synthetic, exact truth)
# ---------------------------------------------------------------------------------------------

def _band_rows(n_rows, lo, hi, amp):
    """(n_rows, 1): ``amp`` times the overlap of each row [r − ½, r + ½] with [lo, hi]."""
    r = np.arange(n_rows, dtype=np.float64)[:, None]
    return amp * np.clip(np.minimum(r + 0.5, hi) - np.maximum(r - 0.5, lo), 0.0, 1.0)


def _locate3(frames, **kw):
    c = [hline_candidates(f) for f in frames]
    return locate_hline(c[1][1], c[1][0], prev_response=c[0][1], next_response=c[2][1],
                        **kw).row_px


def _cut_frames(centre=100.25, edge=99.5, h=7.5, n_rows=200, n_cols=64):
    """A far dim surface above row ``edge``, a near bright one below; this frame's band
    (centre ``centre``) lies on the near one, its part above the edge is elsewhere (cut); the
    other two frames' bands lie far away."""
    scene = np.where(np.arange(n_rows)[:, None] < edge, 40.0, 120.0) * np.ones((1, n_cols))
    cur = scene + _band_rows(n_rows, max(centre - h / 2, edge), centre + h / 2, 60.0)
    prev = scene + _band_rows(n_rows, 30 - h / 2, 30 + h / 2, 60.0)
    nxt = scene + _band_rows(n_rows, 170 - h / 2, 170 + h / 2, 60.0)
    return [f.astype(np.float32) for f in (prev, cur, nxt)]


def test_a_band_cut_by_an_edge_is_centred_from_its_intact_end():
    frames = _cut_frames()               # the band's top 3 of 7.5 rows are cut off at row 99.5
    found = _locate3(frames)
    assert np.isfinite(found).all()
    np.testing.assert_allclose(found, 100.25, atol=0.02)
    # without the test, the centroid of the visible part (rows 99.5–104): 1.25 rows low
    np.testing.assert_allclose(_locate3(frames, cut_width=0.0), 101.5, atol=0.02)
    # upside down: the cut at the bottom, the centre from the top
    flipped = _locate3([f[::-1].copy() for f in frames])
    np.testing.assert_allclose(199.0 - flipped, 100.25, atol=0.02)


def _split_frames(centre=100.0, gap=(98.5, 100.5), amp_upper=60.0, amp_lower=60.0, h=7.5,
                  n_rows=200, n_cols=64):
    """An occluding edge at row ``gap[0]`` (a bright near surface above, a dim far one below)
    splits this frame's band (centre ``centre``): its part above the edge on the near surface,
    its part below ``gap[1]`` on the far one, the rows between in the edge's laser shadow."""
    scene = np.where(np.arange(n_rows)[:, None] < gap[0], 120.0, 50.0) * np.ones((1, n_cols))
    cur = (scene + _band_rows(n_rows, centre - h / 2, gap[0], amp_upper)
           + _band_rows(n_rows, gap[1], centre + h / 2, amp_lower))
    prev = scene + _band_rows(n_rows, 30 - h / 2, 30 + h / 2, 60.0)
    nxt = scene + _band_rows(n_rows, 170 - h / 2, 170 + h / 2, 60.0)
    return [f.astype(np.float32) for f in (prev, cur, nxt)]


def test_a_band_split_by_an_edge_is_centred_from_its_larger_part():
    # 2.25 rows of the band above the edge, 3.25 below the shadow: both narrower than half a
    # band, refused without the split test; the centre is half a band from the lower part's
    # bottom (measured 99.92: the half-maximum end of a box-sampled edge, 0.08 short)
    frames = _split_frames()
    found = _locate3(frames)
    assert np.isfinite(found).all()
    np.testing.assert_allclose(found, 100.0, atol=0.1)
    assert not np.isfinite(_locate3(frames, split_level=0)).any()
    # upside down: the larger part above, the centre half a band below its top
    flipped = _locate3([f[::-1].copy() for f in frames])
    np.testing.assert_allclose(199.0 - flipped, 100.0, atol=0.1)
    # a partner part at half the peak (less than split_level 0.6) is not taken for the band's
    assert not np.isfinite(_locate3(_split_frames(amp_lower=30.0))).any()


def _step_frames(middle_row=None, n_rows=200, n_cols=64, h=7.5):
    """Three frames (band high, the band stepping at column 32 from row 100 to row 104, band
    low); ``middle_row``: column 32 holds a band of its own there, straddling the step."""
    scene = np.full((n_rows, n_cols), 60.0)
    cur = scene.copy()
    right = 32 if middle_row is None else 33
    cur[:, :32] += _band_rows(n_rows, 100 - h / 2, 100 + h / 2, 50.0)
    cur[:, right:] += _band_rows(n_rows, 104 - h / 2, 104 + h / 2, 50.0)
    if middle_row is not None:
        cur[:, 32:33] += _band_rows(n_rows, middle_row - h / 2, middle_row + h / 2, 50.0)
    return [f.astype(np.float32) for f in (scene + _band_rows(n_rows, 26, 34, 50.0), cur,
                                           scene + _band_rows(n_rows, 166, 174, 50.0))]


def test_the_column_between_two_levels_of_a_step_is_dropped():
    # a vertical occluding edge: the line steps from row 100 to 104; the column on the edge
    # straddles both surfaces, its band half-way (row 102), true to neither
    frames = _step_frames(middle_row=102.0)
    found = _locate3(frames)
    assert np.isnan(found[32])
    assert np.isfinite(np.delete(found, 32)).all()
    np.testing.assert_allclose(_locate3(frames, step_px=0)[32], 102.0, atol=0.05)


def test_plain_columns_are_a_whole_band_on_one_surface():
    h, n_rows = 7.5, 60
    z = np.full((n_rows, 6), 3.0)
    lit = np.zeros((n_rows, 6), bool)
    lit[27:35] = True                                 # 8 lit rows about row 30.5
    true = np.full(6, 30.5)
    z[:, 1] = np.where(np.arange(n_rows) < 31, 3.0, 3.5)   # a depth step inside the band
    z[:, 2] = 3.0 + 0.01 * np.maximum(np.arange(n_rows) - 30, 0)   # a fold (front → top)
    lit[30:35, 3] = False                             # cut to 3 lit rows
    lit[31, 4] = False                                # two runs
    true[5] = np.nan                                  # no line
    plain = ev.hline_plain_columns(z, lit, true, height_px=h)
    assert plain.tolist() == [True, False, False, False, False, False]
    # a slanted plane (depth linear along the column) is plain
    z[:, 2] = 3.0 + 0.01 * np.arange(n_rows)
    assert ev.hline_plain_columns(z, lit, true, height_px=h)[2]


def test_a_band_going_on_dimmer_past_its_end_is_not_taken_for_a_cut_one():
    # the cut band of the test above, going on below at a fifth of its brightness (over a
    # fold, a book's front into its top): the bottom end is not the band's own, the centre
    # stays the centroid (measured 101.62, as without the cut test); taken for cut: 100.5
    frames = _cut_frames()
    frames[1] = frames[1] + _band_rows(200, 104.0, 109.0, 12.0).astype(np.float32)
    found = _locate3(frames)
    np.testing.assert_allclose(found, _locate3(frames, cut_width=0.0), atol=1e-6)
    np.testing.assert_allclose(found, 101.62, atol=0.05)
    np.testing.assert_allclose(_locate3(frames, intact_px=0.0), 100.5, atol=0.05)


def test_a_step_between_surfaces_does_not_pull_the_centres_beside_it():
    frames = _step_frames()
    truth = np.r_[np.full(32, 100.0), np.full(32, 104.0)]
    found = _locate3(frames)
    assert np.isfinite(found).all()
    assert np.abs(found - truth).max() <= 0.01
    # smoothing across the step pulls the columns beside it (measured 0.18 rows)
    assert np.abs(_locate3(frames, centre_same_curve=False) - truth).max() > 0.1


def test_bad_cut_parameters_raise_one_line():
    frames = _cut_frames()
    for kw, msg in (({"cut_width": -1.0}, "cut_width must be a finite number >= 0"),
                    ({"cut_ratio": float("nan")}, "cut_ratio must be a finite number >= 0"),
                    ({"cut_window_px": -1}, "cut_window_px must be >= 0")):
        with pytest.raises(InputError, match=msg):
            _locate3(frames, **kw)


# ---------------------------------------------------------------------------------------------
# Figures against truth
# ---------------------------------------------------------------------------------------------

def test_geometric_crossings_hold_every_first_lit_crossing(scenes):
    rec, _ = scenes["walk"]
    rig = rec.rig
    rays = rig.ir_camera.ray_grid()
    for i in (3, 7):
        z = rec.gt_ir_depth_m(i)
        beta = float(rec.gt_hplane()[i])
        t = ev.true_hline_rows(z, rays, rig.my_m, beta, rec.gt_extra_mask("ir_laser", i))
        r, c = ev.true_hline_crossings(z, rays, rig.my_m, beta)
        cols = np.flatnonzero(np.isfinite(t))
        assert len(cols) > 200
        for col in cols:
            assert np.min(np.abs(r[c == col] - t[col])) == 0.0
        # unlit crossings (the laser's shadow) and further crossings come on top
        assert len(r) >= len(cols)


@pytest.mark.parametrize("name, recall, false1, false3, geo1", [
    # measured: objects recall 0.958, false 4.3 % (1 px), 2.0 % (3 px), geometric 3.6 %;
    #           walk 0.932, 5.3 %, 2.4 %, 4.5 %
    # (before the split-band and step tests: objects 0.952, 4.6 %, 2.0 %, 3.9 %;
    #  walk 0.927, 5.7 %, 2.4 %, 4.8 %; before the cut test, the curve-only centre
    #  smoothing, link_gap_px 4 and kink_px 1: objects 0.951, 4.9 %, 2.0 %, 4.3 %;
    #  walk 0.924, 6.3 %, 2.7 %, 5.4 %)
    ("objects", 0.95, 0.046, 0.023, 0.039),
    ("walk", 0.925, 0.056, 0.027, 0.048),
])
def test_hline_figures_320(scenes, name, recall, false1, false3, geo1):
    rec, cands = scenes[name]
    f = _figures(rec, cands)
    assert f["m1"]["recall"] >= recall, f["m1"]
    assert f["m1"]["false_fraction"] <= false1, f["m1"]
    assert f["m3"]["false_fraction"] <= false3, f["m3"]
    assert f["g1"]["false_fraction"] <= geo1, f["g1"]
    # the geometric figure counts a subset of the strict one's false columns
    assert f["g1"]["n_false"] <= f["m1"]["n_found"] - f["m1"]["n_hit"]
    assert f["g3"]["n_false"] <= f["g1"]["n_false"]
    assert f["m1"]["median_error_px"] <= 0.1, f["m1"]


@pytest.mark.parametrize("name, recall, false1, hard_share", [
    # measured: objects plain recall 0.990, false 0.8 %, hard columns 30 % of the true ones
    # (recall there 0.88, false 7.1 %); walk 0.985, 0.7 %, 31 % (0.81, 11.1 %). At 320×240 the
    # 7.5-row band spans twice the scene it does at 640×480 (8 % hard columns there).
    ("objects", 0.985, 0.012, 0.35),
    ("walk", 0.98, 0.011, 0.35),
])
def test_hline_figures_on_plain_columns_320(scenes, name, recall, false1, hard_share):
    """The issue's goals (recall >= 0.98, false <= 1 %) hold where the band lies whole on one
    surface (``evaluate.hline_plain_columns``); the rest are a band split over two surfaces,
    cut to a few rows or stretched over a fold."""
    rec, cands = scenes[name]
    rig = rec.rig
    rays = rig.ir_camera.ray_grid()
    found, true, plain = [], [], []
    for i in range(1, rec.n_ir - 1):
        found.append(locate_hline(cands[i][1], cands[i][0], prev_response=cands[i - 1][1],
                                  next_response=cands[i + 1][1]).row_px)
        z, lit = rec.gt_ir_depth_m(i), rec.gt_extra_mask("ir_laser", i)
        true.append(ev.true_hline_rows(z, rays, rig.my_m, float(rec.gt_hplane()[i]), lit))
        plain.append(ev.hline_plain_columns(z, lit, true[-1]))
    f, t, p = np.concatenate(found), np.concatenate(true), np.concatenate(plain)
    m = ev.hline_metrics(np.where(p, f, np.nan), np.where(p, t, np.nan))
    assert m["recall"] >= recall, m
    assert m["false_fraction"] <= false1, m
    assert (np.isfinite(t) & ~p).sum() <= hard_share * np.isfinite(t).sum()


def test_geometric_metrics_counts_by_hand():
    found = np.array([10.0, np.nan, 20.5, 30.0, 40.0])
    rows = np.array([10.4, 22.0, 19.9, 33.5, 40.2])
    cols = np.array([0, 2, 2, 3, 4])
    m = ev.hline_geometric_metrics(found, rows, cols)
    assert m == dict(false_fraction=0.25, n_found=4, n_false=1)   # column 3 is 3.5 rows off
    with pytest.raises(ValueError, match="out of range"):
        ev.hline_geometric_metrics(found, rows, cols + 1)
