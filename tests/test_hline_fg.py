"""H-line on the moving subject (the foreground), against the simulator's laser truth.

fg recall: of the columns whose lit laser band (gt/ir_laser) lies on the subject (gt/ir_mask),
the share where the found row is within 1.5 px of the lit band's centroid there; false: found
columns more than 2 rows from any lit laser pixel. Figures of the objects scene at 640×480 and
more are in ``bench/bench_hline.py``'s output.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from irdepth.errors import InputError
from irdepth.evaluate import hline_part_counts
from irdepth.hline import hline_candidates, locate_hline
from irdepth.recording import Recording
from irdepth.rig import default_rig
from irdepth.sim.simulate import simulate

W, H = 320, 240


@pytest.fixture(scope="module")
def objects(tmp_path_factory):
    path = tmp_path_factory.mktemp("hline_fg") / "objects"
    simulate(path, scene="objects", n_frames=14, rig=default_rig(W, H), seed=2)
    rec = Recording(path)
    cands = [hline_candidates(rec.ir_frame(i)) for i in range(rec.n_ir)]
    return path, rec, cands


def _measure(objects, **kw):
    path, rec, cands = objects
    tot: dict = {}
    for i in range(1, rec.n_ir - 1):
        h = locate_hline(cands[i][1], cands[i][0], prev_response=cands[i - 1][1],
                         next_response=cands[i + 1][1], **kw).row_px
        for k, v in hline_part_counts(h, rec.gt_extra_mask("ir_laser", i), rec.gt_ir_mask(i)).items():
            tot[k] = tot.get(k, 0) + v
    assert tot["fg_cols"] > 250 and tot["bg_cols"] > 2000  # the clip holds the subject's band
    return dict(fg=tot["fg_hit"] / tot["fg_cols"], bg=tot["bg_hit"] / tot["bg_cols"],
                false=tot["false"] / max(tot["found"], 1))


def test_fg_recall_at_least_0_79_bg_0_96_false_at_most_1pct(objects):
    m = _measure(objects)
    # measured fg 0.810, bg 0.969, false 0.53 % (before the split-band and step tests: 0.814,
    # 0.960, 0.54 %)
    assert m["fg"] >= 0.79, m
    assert m["bg"] >= 0.96, m
    assert m["false"] <= 0.01, m


def test_frame_own_evidence_where_moving_gains_fg_recall_not_bg(objects):
    new = _measure(objects)
    old = _measure(objects, moving_own=False)   # the residual with the own-ratio test alone
    # measured 0.745 → 0.810 (fg), 0.967 → 0.969 (bg), false 0.53 % both
    assert new["fg"] >= old["fg"] + 0.04, (new, old)
    assert new["bg"] >= old["bg"] - 0.005, (new, old)
    assert new["false"] <= old["false"] + 0.003, (new, old)


@pytest.mark.parametrize("name, value, msg", [
    ("motion_window_px", -1, "motion_window_px must be >= 0"),
    ("own_residual", -0.5, "own_residual must be a finite number >= 0"),
])
def test_bad_moving_parameters_raise_one_line(objects, name, value, msg):
    _, _, cands = objects
    with pytest.raises(InputError, match=msg):
        locate_hline(cands[1][1], cands[1][0], prev_response=cands[0][1],
                     next_response=cands[2][1], **{name: value})


@pytest.mark.parametrize("c0", [40.3, 40.0, 39.7])
def test_band_centre_on_a_brightness_slope_is_the_middle_of_its_edges_within_0_05px(c0):
    # A 7.5-row band (edges blurred by σ 1 row) on a background that falls by 4 or 8 DN per row,
    # as a moving subject's shading leaves in the residual: the centroid leans to the bright
    # side by 0.3–1.0 rows, the middle of the band's two edges stays within 0.05 rows.
    from scipy.special import erf

    from irdepth.hline import _band_centre, _centroid
    H, W, h = 80, 4, 7.5
    y = np.arange(H)[:, None].astype(np.float64)
    band = 0.5 * (erf((y - (c0 - h / 2)) / math.sqrt(2)) - erf((y - (c0 + h / 2)) / math.sqrt(2)))
    rows, cols = np.full(W, int(round(c0))), np.arange(W)
    for slope in (4.0, 8.0):
        prof = np.repeat(np.clip(80 - slope * (y - 40), 0, None) * (y < 60) + 60 * band, W,
                         axis=1).astype(np.float32)
        mid = _band_centre(prof, rows, cols, h, 0.25, 0.3)
        cen = _centroid(prof, rows, cols, h)
        assert np.all(np.abs(mid - c0) <= 0.05), mid - c0
        assert np.all(np.abs(cen - c0) >= 0.3), cen - c0
    # On a flat background both are the centroid.
    prof = np.repeat(10 + 60 * band, W, axis=1).astype(np.float32)
    np.testing.assert_allclose(_band_centre(prof, rows, cols, h, 0.25, 0.3),
                               _centroid(prof, rows, cols, h))
