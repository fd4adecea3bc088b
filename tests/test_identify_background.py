"""Learning the plane catalogue from the background frames (IdentifyConfig.learn_background).

Measured against the simulator's ground truth on a short 320×240 walk (20 frames, five
background frames that show the laser at other rows), on the features the real detectors find.
At 320×240 the subject shows few and short lines, so without the empty scene's crossings the
catalogue hardly forms in 20 frames: the case where learning from the background matters most.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from irdepth.errors import InputError
from irdepth.evaluate import pooled_line_depth_metrics
from irdepth.hline import band_gap_px
from irdepth.identify import Identifier, IdentifyConfig, identify_sequence, line_depth_m
from irdepth.output import OutputWriter
from irdepth.pipeline import ReconstructConfig, background_lines, reconstruct, recording_background_lines, recording_features
from irdepth.recording import Recording
from irdepth.rig import default_rig
from irdepth.sim.simulate import simulate
from irdepth.types import HLine

W, H = 320, 240
N_FRAMES = 20
# Measured (seed 0), identified / gross, without → with the background:
# offline 0.287 / 12.7 % → 0.526 / 6.7 %; causal 0.190 / 12.4 % → 0.328 / 4.1 %.
GAIN_OFFLINE = 0.15
GAIN_CAUSAL = 0.08
GROSS_RATIO = 0.7        # gross fraction with / without, at most
MIN_TRUSTED = 40         # catalogue planes trusted before the first frame (measured 50)


@pytest.fixture(scope="module")
def walk(tmp_path_factory):
    path = tmp_path_factory.mktemp("bgcat") / "walk"
    simulate(path, scene="walk", n_frames=N_FRAMES, rig=default_rig(W, H), seed=0, overwrite=True)
    rec = Recording(path)
    return rec, recording_features(rec), recording_background_lines(rec)


def _metrics(rec, results):
    return pooled_line_depth_metrics(
        (line_depth_m(fl.vlines, fl.alpha, rec.rig), fl.vlines.row, fl.vlines.col_px,
         rec.gt_ir_depth_m(fl.index), rec.gt_ir_mask(fl.index)) for fl in results)


def test_background_fills_the_catalogue_before_the_first_frame(walk):
    rec, _, bg = walk
    ident = Identifier(rec.rig)
    n = [ident.learn_background(hl, vl) for hl, vl in bg]
    assert len(bg) == 5 and sum(c > 0 for c in n) >= 3, n
    assert ident.catalogue.n_trusted >= MIN_TRUSTED, ident.catalogue.n_trusted
    # Every trusted plane lies on a true V-plane of its polarity (α within a tenth of a step).
    vp = rec.gt_vplanes()
    step = min(ident.steps().values())
    for pol in (1, -1):
        true_a = np.sort(vp["alpha"][vp["polarity"] == pol])
        for a in ident.catalogue.trusted(pol):
            assert np.min(np.abs(true_a - a)) < 0.1 * step, (pol, a)


@pytest.mark.parametrize("causal, gain", [(False, GAIN_OFFLINE), (True, GAIN_CAUSAL)])
def test_background_raises_identification_and_lowers_gross(walk, causal, gain):
    rec, feats, bg = walk
    off = _metrics(rec, identify_sequence(rec.rig, feats, IdentifyConfig(causal=causal, learn_background=False), background=bg))
    on = _metrics(rec, identify_sequence(rec.rig, feats, IdentifyConfig(causal=causal), background=bg))
    assert on["identified_fraction"] - off["identified_fraction"] >= gain, (off, on)
    assert on["gross_fraction"] <= GROSS_RATIO * off["gross_fraction"], (off, on)


def test_background_is_learnt_only_before_the_stream_and_only_with_the_laser_on(walk):
    rec, feats, bg = walk
    ident = Identifier(rec.rig)
    dark = HLine(row_px=np.full(W, np.nan))
    assert ident.learn_background(dark, bg[0][1]) == 0          # laser off: nothing to learn
    assert ident.catalogue.n_trusted == 0 and len(ident._spacings) == 0 and ident.steps() is None
    assert ident.learn_background(*bg[0]) > 0
    assert len(ident._spacings) == 0                            # the empty scene's spacing is not kept
    assert Identifier(rec.rig, IdentifyConfig(intra=False)).learn_background(*bg[0]) == 0
    # Two background frames cannot clean an H-line (two others each): nothing is learnt.
    assert background_lines(rec.background_ir()[:2]) == [] and len(background_lines(rec.background_ir()[:3])) == 3
    ident.push(*feats[0])
    assert ident.learn_background(*bg[0]) == 0                  # too late: the stream has begun


def test_bad_background_input_is_named(walk):
    rec, feats, bg = walk
    with pytest.raises(InputError, match=r"background frame: HLine.row_px has shape \(10,\), expected \(320,\)"):
        Identifier(rec.rig).learn_background(HLine(row_px=np.zeros(10)), bg[0][1])
    with pytest.raises(InputError, match=r"background\[0\] must be an \(HLine, VLines\) pair, got ndarray"):
        identify_sequence(rec.rig, feats, background=list(rec.background_ir()))
    with pytest.raises(InputError, match="background must be a sequence of"):
        identify_sequence(rec.rig, feats, background=rec.background_ir())
    with pytest.raises(InputError, match="background frame 1: vlines must be a VLines, got str"):
        identify_sequence(rec.rig, feats, background=[bg[0], (bg[1][0], "lines")])
    frames = list(rec.background_ir())
    frames[2] = frames[2][:100]
    with pytest.raises(InputError, match=r"background frame 2: shape \(100, 320\)"):
        background_lines(frames)


def test_reconstruct_learns_from_the_background_frames(walk, tmp_path):
    """The pipeline learns from every background frame with the detectors' settings it uses on
    the sequence (the summary says which; here a band height of 9 px instead of the default
    7.5): the crossings it reports are those of background_lines with those settings, and not
    those of the default settings."""
    rec, _, _ = walk
    cfg = ReconstructConfig(preview=False, laser_height_px=9.0)
    s = reconstruct(rec, OutputWriter(tmp_path / "on"), config=cfg, stop=4)
    cap = s["capture"]
    assert s["laser_height_px"] == 9.0
    lines = background_lines(rec.background_ir(), height_px=s["laser_height_px"],
                             hline_threshold=cap["hline_threshold"], edge_threshold=cap["edge_threshold"],
                             strength_window_px=cap["strength_window_px"])
    ident = Identifier(rec.rig, IdentifyConfig(bridge_gap_px=band_gap_px(s["laser_height_px"])))
    expected = sum(ident.learn_background(hl, vl) for hl, vl in lines)
    default = Identifier(rec.rig)
    at_default = sum(default.learn_background(hl, vl) for hl, vl in recording_background_lines(rec))
    assert s["background_crossings"] == expected > 50 and expected != at_default
    off = reconstruct(rec, OutputWriter(tmp_path / "off"), stop=4,
                      config=ReconstructConfig(preview=False, identify=IdentifyConfig(learn_background=False)))
    assert off["background_crossings"] == 0
    assert json.loads((tmp_path / "on" / "summary.json").read_text())["background_crossings"] == expected
