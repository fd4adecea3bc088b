"""evaluate.dense_error_causes: the gross pixels of a dense map, each in the class it is built for.

One synthetic frame with a known answer: a true foreground of two planes (2.5 m and 2.2 m, a
depth step between them), right samples on two columns, a misidentified line on a third, a
column of unresolved line evidence, and one gross pixel placed for each class.
"""
from __future__ import annotations

import numpy as np
import pytest

from irdepth.evaluate import DENSE_CAUSES, dense_error_causes

H, W = 30, 60


def _scene():
    fg = np.zeros((H, W), bool)
    fg[:, 5:55] = True
    zt = np.where(fg, np.where(np.arange(W) < 30, 2.5, 2.2), 0.0)
    samples = np.zeros((H, W))
    samples[:, 10] = 2.5            # right
    samples[:, 45] = 2.2            # right
    samples[:, 15] = 2.8            # a misidentified line, 30 cm behind
    unresolved = np.zeros((H, W), bool)
    unresolved[:, 50] = True
    dense = zt.copy()
    dense[:, 0] = 2.0               # spill outside the true foreground: not covered, not counted
    dense[20, 33] = 2.2 + 0.03      # an error below the gross limit
    placed = {"wrong_line": (5, 16), "unresolved": (5, 49), "no_lines": (5, 28),
              "depth_step": (5, 31), "outline": (5, 6), "other": (15, 12)}
    for r, c in placed.values():
        dense[r, c] += 0.2
    return dense, zt, fg, samples, unresolved


def test_each_gross_pixel_goes_to_the_class_it_was_placed_for():
    dense, zt, fg, samples, unresolved = _scene()
    out = dense_error_causes(dense, zt, fg, samples, unresolved=unresolved)
    assert out["n_covered"] == H * 50
    assert out["n_gross"] == len(DENSE_CAUSES)
    for name in DENSE_CAUSES:
        assert out["n_" + name] == 1, name
        assert out[name] == pytest.approx(1 / (H * 50))


def test_without_unresolved_evidence_the_pixel_falls_to_the_next_class():
    """The pixel beside the unresolved column, without it, is 4 px from a right sample and away
    from the step and the outline: ``other``."""
    dense, zt, fg, samples, _ = _scene()
    out = dense_error_causes(dense, zt, fg, samples)
    assert out["n_unresolved"] == 0
    assert out["n_other"] == 2
    assert sum(out["n_" + n] for n in DENSE_CAUSES) == out["n_gross"] == 6


def test_a_map_without_samples_is_all_no_lines():
    dense, zt, fg, _, _ = _scene()
    out = dense_error_causes(dense, zt, fg, np.zeros((H, W)))
    assert out["n_no_lines"] == out["n_gross"] == 6
