"""The motion step of the identification (IdentifyConfig.motion): lines that tracking cannot carry
because the subject moves sideways fast, identified from the neighbouring frames' depth after the
silhouette's shift.

Measured against the simulator's ground truth on a short running capture (640×480: at 320×240
too few lines cross the laser band in 16 frames for the catalogue to form), on the features the
real detectors find; every figure is the one of irdepth.evaluate.line_depth_metrics on the true
foreground.
"""
from __future__ import annotations

import numpy as np
import pytest

from irdepth.errors import InputError
from irdepth.evaluate import pooled_line_depth_metrics
from irdepth.identify import METHOD_MOTION, Identifier, IdentifyConfig, identify_sequence, line_depth_m
from irdepth.pipeline import recording_features
from irdepth.recording import Recording
from irdepth.rig import default_rig
from irdepth.sim.simulate import simulate

W, H = 640, 480
N_FRAMES = 16
# Measured (seed 0): identified and not gross 0.336 → 0.487 (0.684 with the search below), gross
# pixels 1.33 % → 1.72 % (2.88 %) of the foreground line pixels.
GOAL_GAIN = 0.10          # identified-and-not-gross fraction gained, at least
GOAL_GROSS_RATIO = 0.25   # gross pixels added per correct pixel added, at most
GOAL_GROSS = 0.05         # gross fraction of the identified pixels with the step, at most
# The search of a line's own shift on top (measured, seed 0): identified and not gross 0.500 →
# 0.684, gross pixels 1.70 % → 2.88 % of the foreground line pixels.
SEARCH_GAIN = 0.10        # identified-and-not-gross fraction gained by the search, at least
SEARCH_GROSS_RATIO = 0.15 # gross pixels added per correct pixel added by it, at most


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    path = tmp_path_factory.mktemp("motion") / "run"
    simulate(path, scene="walk", motion="run", n_frames=N_FRAMES, rig=default_rig(W, H), seed=0,
             overwrite=True)
    rec = Recording(path)
    return rec, recording_features(rec)


def _figures(rec, results):
    """(correct, gross) pixels as fractions of the foreground line pixels, and the metrics."""
    met = pooled_line_depth_metrics(
        (line_depth_m(fl.vlines, fl.alpha, rec.rig), fl.vlines.row, fl.vlines.col_px,
         rec.gt_ir_depth_m(fl.index), rec.gt_ir_mask(fl.index)) for fl in results)
    ident = met["identified_fraction"]
    gross = ident * met["gross_fraction"]
    return ident - gross, gross, met


def test_motion_step_gains_correct_pixels_on_a_run(run):
    rec, feats = run
    c0, g0, _ = _figures(rec, identify_sequence(rec.rig, feats, IdentifyConfig(motion=False)))
    c1, g1, met = _figures(rec, identify_sequence(rec.rig, feats, IdentifyConfig()))
    assert c1 - c0 >= GOAL_GAIN, (c0, c1)
    assert g1 - g0 <= GOAL_GROSS_RATIO * (c1 - c0), (g0, g1, c0, c1)
    assert met["gross_fraction"] <= GOAL_GROSS, met


def test_motion_step_causal_uses_only_past_frames(run):
    """Live mode: the step still gains (from the previous frame alone), and a frame's result does
    not depend on the frames after it."""
    rec, feats = run
    c0, _, _ = _figures(rec, identify_sequence(rec.rig, feats, IdentifyConfig(motion=False, causal=True)))
    cfg = IdentifyConfig(causal=True, motion_causal_warmup=0)
    full = identify_sequence(rec.rig, feats, cfg)
    c1, _, _ = _figures(rec, full)
    assert c1 > c0, (c0, c1)
    part = identify_sequence(rec.rig, feats[:10], cfg)
    for a, b in zip(part, full[:10]):
        np.testing.assert_array_equal(a.alpha, b.alpha)


def test_causal_motion_step_waits_one_sweep_period(run, monkeypatch):
    """By default the causal step runs from the frame that completes one sweep period
    (ceil(30 fps / 2 Hz) = 15 pushed frames): the frames before it are exactly the ones without
    the step, and with the warm-up set to 0 the step identifies lines in them."""
    rec, feats = run
    calls = []
    real = Identifier._motion_pass

    def spy(self, W):
        calls.append(self._n_pushed)
        return real(self, W)
    monkeypatch.setattr(Identifier, "_motion_pass", spy)
    identify_sequence(rec.rig, feats, IdentifyConfig(causal=True))
    assert calls == list(range(15, len(feats) + 1)), calls
    monkeypatch.setattr(Identifier, "_motion_pass", real)
    wait = int(np.ceil(rec.rig.timing.ir_fps_hz / rec.rig.laser.sweep_hz))
    assert wait == 15 and len(feats) > wait
    off = identify_sequence(rec.rig, feats, IdentifyConfig(causal=True, motion_causal=False))
    default = identify_sequence(rec.rig, feats, IdentifyConfig(causal=True))
    early = identify_sequence(rec.rig, feats, IdentifyConfig(causal=True, motion_causal_warmup=0))
    for a, b in zip(off[:wait - 1], default[:wait - 1]):
        np.testing.assert_array_equal(a.alpha, b.alpha)
    n_motion = [int((fl.method == METHOD_MOTION).sum()) for fl in default]
    assert sum(n_motion[:wait - 1]) == 0 and sum(n_motion[wait - 1:]) > 0, n_motion
    assert sum(int((fl.method == METHOD_MOTION).sum()) for fl in early[:wait - 1]) > 0
    with pytest.raises(InputError, match="motion_causal_warmup"):
        IdentifyConfig(motion_causal_warmup=2.5)


def test_silhouette_shift_is_the_subject_moving_sideways():
    """A block moved 17 px to the right (and one 23 px to the left) between two frames: the
    shift of the patch around a line inside it, exactly."""
    ident = Identifier(default_rig(160, 120))
    for true_shift in (17, -23):
        a = np.zeros((120, 160), np.uint8)
        b = np.zeros((120, 160), np.uint8)
        b[30:90, 50:80] = 1                       # the earlier frame
        a[30:90, 50 + true_shift:80 + true_shift] = 1

        class F:
            pass
        f, g = F(), F()
        f.sil, g.sil = a, b
        c = 60 + true_shift
        assert ident._silhouette_shift(f, g, 40, 80, c, c + 3) == true_shift


def test_motion_config_errors():
    with pytest.raises(InputError, match="motion_tol"):
        IdentifyConfig(motion_tol=-0.1)
    with pytest.raises(InputError, match="motion_max_shift_px"):
        IdentifyConfig(motion_max_shift_px=float("nan"))


def test_motion_search_gains_where_the_silhouette_shift_does_not_carry(run):
    """The search of a line's own shift (``motion_search_px``) on the run: more correct pixels
    than the silhouette's shift alone, few gross ones per pixel gained."""
    rec, feats = run
    c0, g0, _ = _figures(rec, identify_sequence(rec.rig, feats, IdentifyConfig(motion_search_px=0)))
    c1, g1, met = _figures(rec, identify_sequence(rec.rig, feats, IdentifyConfig()))
    assert c1 - c0 >= SEARCH_GAIN, (c0, c1)
    assert g1 - g0 <= SEARCH_GROSS_RATIO * (c1 - c0), (g0, g1, c0, c1)
    assert met["gross_fraction"] <= GOAL_GROSS, met


def test_motion_search_config_errors():
    with pytest.raises(InputError, match="motion_search_step_px"):
        IdentifyConfig(motion_search_step_px=0)
    with pytest.raises(InputError, match="motion_search_ambiguity"):
        IdentifyConfig(motion_search_ambiguity=1.5)
    with pytest.raises(InputError, match="motion_search_px"):
        IdentifyConfig(motion_search_px=-4)
