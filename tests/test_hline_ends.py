"""H-line at the ends of the line's pieces: a band cut more and more as the line nears an
occluding edge (``locate_hline``'s ``anchor_*`` parameters), and ``evaluate.hline_jump_distance``.

Synthetic frames give the exact centre; two small simulated scenes (320×240, 12 frames) give
recall and false columns within two columns of a jump of the true line, against truth, with
and without the test. Figures at 640×480 are in ``bench/bench_features.py``'s and
``bench/bench_hline.py``'s output (see the ``anchor_*`` docstring).
"""
from __future__ import annotations

import numpy as np
import pytest

import irdepth.evaluate as ev
from irdepth.errors import InputError
from irdepth.hline import hline_candidates, locate_hline

W, H = 320, 240


def _band_rows(n_rows, lo, hi, amp):
    """(n_rows, 1): ``amp`` times the overlap of each row [r − ½, r + ½] with [lo, hi]."""
    r = np.arange(n_rows, dtype=np.float64)[:, None]
    return amp * np.clip(np.minimum(r + 0.5, hi) - np.maximum(r - 0.5, lo), 0.0, 1.0)


def _narrowing_frames(centre=100.0, h=7.5, first_cut=40, per_col=0.5, last=46, symmetric=False,
                      n_rows=200, n_cols=64):
    """This frame's band, centre ``centre``, whole up to column ``first_cut`` − 1; from there to
    column ``last`` its top is cut by ``per_col`` more rows per column (an occluding edge's laser
    shadow; its bottom stays: the band's own end), then the line jumps to row 80 (another
    surface). ``symmetric``: both ends move in by half as much instead (a band that grows
    narrower on a slanted surface, no cut). The scene is uniform (no static edge, so the cut
    test has no evidence); the other two frames' bands lie far away."""
    scene = np.full((n_rows, n_cols), 60.0)
    cur = scene.copy()
    for c in range(n_cols):
        if c <= last:
            k = per_col * max(c - first_cut + 1, 0)
            top = centre - h / 2 + (0.5 * k if symmetric else k)
            bot = centre + h / 2 - (0.5 * k if symmetric else 0.0)
            cur[:, c:c + 1] += _band_rows(n_rows, top, bot, 60.0)
        else:
            cur[:, c:c + 1] += _band_rows(n_rows, 80 - h / 2, 80 + h / 2, 60.0)
    prev = scene + _band_rows(n_rows, 30 - h / 2, 30 + h / 2, 60.0)
    nxt = scene + _band_rows(n_rows, 170 - h / 2, 170 + h / 2, 60.0)
    return [f.astype(np.float32) for f in (prev, cur, nxt)]


def _locate3(frames, **kw):
    c = [hline_candidates(f) for f in frames]
    return locate_hline(c[1][1], c[1][0], prev_response=c[0][1], next_response=c[2][1],
                        **kw).row_px


def test_a_band_cut_more_and_more_keeps_its_distance_from_the_intact_end():
    frames = _narrowing_frames()
    found = _locate3(frames)
    plain = _locate3(frames, anchor_reach_px=0)
    # columns 42–45 (the band 6.5 to 5 rows tall at half maximum): measured 100.25, 100.13,
    # 100.32, 100.25 — without the test the centroid leans away from the cut: 100.64, 101.19,
    # 101.33, 101.51
    np.testing.assert_allclose(found[42:46], 100.0, atol=0.35)
    assert (np.abs(plain[43:46] - 100.0) > 1.0).all()
    # the whole band before, the other surface after: unchanged
    np.testing.assert_array_equal(found[:42], plain[:42])
    np.testing.assert_array_equal(found[47:], plain[47:])
    np.testing.assert_allclose(found[47:], 80.0, atol=1e-6)


def test_the_ends_are_mirror_exact():
    frames = _narrowing_frames()
    found = _locate3(frames)
    mirrored = _locate3([f[:, ::-1].copy() for f in frames])
    np.testing.assert_array_equal(mirrored[::-1], found)
    # upside down: the cut at the bottom, the centre from the top (measured equal)
    flipped = _locate3([f[::-1].copy() for f in frames])
    np.testing.assert_allclose(199.0 - flipped[:46], found[:46], atol=1e-3)


def test_a_band_narrowing_on_both_sides_is_left_as_it_is():
    # both ends move in: no end is in line with the whole band, nothing is moved
    frames = _narrowing_frames(symmetric=True)
    np.testing.assert_array_equal(_locate3(frames), _locate3(frames, anchor_reach_px=0))


def test_bad_anchor_parameters_raise_one_line():
    frames = _narrowing_frames()
    for kw, msg in (({"anchor_reach_px": -1}, "anchor_reach_px must be >= 0"),
                    ({"anchor_tol_px": -0.5}, "anchor_tol_px must be a finite number >= 0"),
                    ({"anchor_cut_px": float("inf")},
                     "anchor_cut_px must be a finite number >= 0"),
                    ({"anchor_max_width": float("nan")},
                     "anchor_max_width must be a finite number >= 0")):
        with pytest.raises(InputError, match=msg):
            _locate3(frames, **kw)


def test_jump_distance_by_hand():
    t = np.array([np.nan, 1, 1, 1, 1, 10, 10, 10, 10, 10, 10, np.nan, 5, 5.5, 6, 6.5])
    d = ev.hline_jump_distance(t)
    assert d.tolist() == [0, 0, 1, 1, 0, 0, 1, 2, 2, 1, 0, 0, 0, 1, 1, 0]
    # a slope of 0.5 px per column is one piece; with step_px 0.4 every column is its own
    assert ev.hline_jump_distance(t, step_px=0.4)[12:].tolist() == [0, 0, 0, 0]


# ---------------------------------------------------------------------------------------------
# Near the jumps of the true line, on simulated scenes
# ---------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def scenes(hline_scenes):
    """The shared small walk and objects captures (``conftest.hline_scenes``)."""
    return hline_scenes


def _near_jump_figures(rec, cands, near_px=2, **kw):
    rig = rec.rig
    rays = rig.ir_camera.ray_grid()
    found, true, dist = [], [], []
    for i in range(1, rec.n_ir - 1):
        found.append(locate_hline(cands[i][1], cands[i][0], prev_response=cands[i - 1][1],
                                  next_response=cands[i + 1][1], **kw).row_px)
        t = ev.true_hline_rows(rec.gt_ir_depth_m(i), rays, rig.my_m, float(rec.gt_hplane()[i]),
                               rec.gt_extra_mask("ir_laser", i))
        true.append(t)
        dist.append(ev.hline_jump_distance(t))
    f, t, d = map(np.concatenate, (found, true, dist))
    near = d <= near_px
    return (ev.hline_metrics(np.where(near, f, np.nan), np.where(near, t, np.nan)),
            ev.hline_metrics(f, t))


@pytest.mark.parametrize("name, recall_near, false_near, recall_all, false_all", [
    # measured (within 2 columns of a jump: 438 and 331 true columns): walk recall 0.742,
    # false 21.7 %, all columns 0.934, 5.0 %; objects 0.831, 21.0 %, 0.960, 4.1 %.
    # Without the test (anchor_reach_px 0): walk 0.724, 23.6 %, 0.932, 5.3 %; objects 0.810,
    # 22.8 %, 0.958, 4.3 %
    ("walk", 0.735, 0.225, 0.933, 0.052),
    ("objects", 0.825, 0.215, 0.959, 0.042),
])
def test_recall_near_jumps_320(scenes, name, recall_near, false_near, recall_all, false_all):
    rec, cands = scenes[name]
    near, every = _near_jump_figures(rec, cands)
    assert near["recall"] >= recall_near, near
    assert near["false_fraction"] <= false_near, near
    assert every["recall"] >= recall_all, every
    assert every["false_fraction"] <= false_all, every
    off, _ = _near_jump_figures(rec, cands, anchor_reach_px=0)
    assert near["n_hit"] > off["n_hit"]                      # walk 325 against 317
    assert near["n_found"] - near["n_hit"] < off["n_found"] - off["n_hit"]
