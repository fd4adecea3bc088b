"""Lossy video recordings: the VIS background model adapted to what the codec does to the scene.

A small simulated capture (objects, 320×240, 13 IR frames, 5 VIS frames) keeps its background
frames as PNGs while its VIS sequence is stored as MPEG-4 part 2 (``vis.mp4``, OpenCV's
default bit rate) — as a third party delivers it. Measured against the simulator's truth.
"""
from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np
import pytest

from irdepth.errors import InputError
from irdepth.recording import Recording
from irdepth.rig import default_rig
from irdepth.sim.simulate import simulate
from irdepth.vis_silhouette import adapt_to_sequence, vis_background, vis_silhouette

W, H = 320, 240
N_IR = 13


@pytest.fixture(scope="module")
def recs(tmp_path_factory):
    """(PNG recording, the same with vis.mp4)."""
    root = tmp_path_factory.mktemp("video")
    png = root / "png"
    simulate(png, scene="objects", n_frames=N_IR, rig=default_rig(W, H), overwrite=True, seed=0)
    mp4 = root / "mp4"
    mp4.mkdir()
    for name in ("rig.toml", "ir", "background", "gt"):
        os.symlink(png / name, mp4 / name)
    files = sorted((png / "vis").glob("*.png"))
    vw = cv2.VideoWriter(str(mp4 / "vis.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), 10.0, (W, H), isColor=True)
    if not vw.isOpened():
        pytest.skip("no mp4v encoder in this OpenCV build")
    for p in files:
        vw.write(cv2.imread(str(p), cv2.IMREAD_COLOR))
    vw.release()
    return Recording(png), Recording(mp4)


def _frames(rec):
    return np.stack([rec.vis_frame(k) for k in range(rec.n_vis)])


def _false_fraction(rec, model):
    """Changed pixels (plain differencing) outside the subject and its cast shadow, over the
    subject's area; and the subject's recall."""
    false = true = inside = 0
    for k in range(rec.n_vis):
        m = vis_silhouette(rec.vis_frame(k), model, remove_shadow=False)
        gt = rec.gt_vis_mask(k)
        shadow = cv2.imread(str(Path(rec.path) / "gt" / "vis_shadow" / f"{k:06d}.png"), cv2.IMREAD_GRAYSCALE) > 0
        false += int((m & ~gt & ~shadow).sum())
        inside += int((m & gt).sum())
        true += int(gt.sum())
    return false / true, inside / true


def test_a_lossless_sequence_leaves_the_model_unchanged(recs):
    png, _ = recs
    model = vis_background(png.background_vis())
    assert adapt_to_sequence(model, _frames(png)) is model


def test_the_codecs_level_shift_is_measured(recs):
    png, mp4 = recs
    model = vis_background(png.background_vis())
    adapted = adapt_to_sequence(model, _frames(mp4))
    assert adapted.lossy and adapted.allowance_dn is not None
    # the codec's mean shift per channel, decoded minus lossless frames, on pixels away from edges
    d = (_frames(mp4).astype(np.float32) - _frames(png).astype(np.float32)).reshape(-1, 3)
    true_shift = np.array([np.mean(c[np.abs(c - np.median(c)) <= 6]) for c in d.T])
    measured = adapted.mean_rgb.reshape(-1, 3).mean(0) - model.mean_rgb.reshape(-1, 3).mean(0)
    assert np.max(np.abs(measured - true_shift)) < 0.5, (measured, true_shift)


def test_the_adapted_model_finds_no_foreground_along_the_rooms_edges(recs):
    png, mp4 = recs
    model = vis_background(png.background_vis())
    f_png, r_png = _false_fraction(png, model)
    f_before, r_before = _false_fraction(mp4, model)
    f_after, r_after = _false_fraction(mp4, adapt_to_sequence(model, _frames(mp4)))
    # measured: PNG 2.8 % false (a rim); MPEG-4 86 % before, 4.2 % after; recall 1.000 → 0.989
    assert f_png < 0.05 and r_png > 0.99
    assert f_before > 0.3
    assert f_after < 0.1 * f_before and f_after < 0.07
    assert r_after > 0.98


def test_frames_of_another_size_are_refused():
    model = vis_background(np.zeros((2, 8, 10, 3), np.uint8))
    with pytest.raises(InputError, match=r"adapt_to_sequence: frames of shape \(1, 8, 9, 3\)"):
        adapt_to_sequence(model, np.zeros((1, 8, 9, 3), np.uint8))
