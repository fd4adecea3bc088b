"""Live (causal) reconstruction leaves unsupported regions without depth (ReconstructConfig.
dense_reach_lines "auto": 3 line spacings in causal mode), measured against the simulator's truth
on a short 320×240 walk: in the first frames whole parts of the subject have no identified line
yet, and filling them gives them another surface's depth."""
from __future__ import annotations

import numpy as np
import pytest

from irdepth.errors import InputError
from irdepth.evaluate import evaluate_sequence
from irdepth.output import OutputWriter, ReconstructionReader
from irdepth.pipeline import ReconstructConfig, reconstruct
from irdepth.recording import Recording
from irdepth.rig import default_rig
from irdepth.sim.simulate import simulate

# Measured (seed 0, 24 frames, causal), dense coverage / p90: everywhere 0.883 / 819 mm, within
# 3 line spacings 0.677 / 484 mm.
P90_RATIO = 0.75


@pytest.fixture(scope="module")
def walk(tmp_path_factory):
    path = tmp_path_factory.mktemp("live") / "walk"
    simulate(path, scene="walk", n_frames=24, rig=default_rig(320, 240), seed=0, overwrite=True)
    return Recording(path)


def _dense(rec, out, **kw):
    s = reconstruct(rec, OutputWriter(out), config=ReconstructConfig(causal=True, preview=False, **kw))
    assert s["complete"]
    return evaluate_sequence(ReconstructionReader(out), rec)["dense"]


def test_live_depth_only_near_the_lines(walk, tmp_path):
    auto = _dense(walk, tmp_path / "auto")
    everywhere = _dense(walk, tmp_path / "all", dense_reach_lines=None)
    assert auto["p90_abs_error_m"] <= P90_RATIO * everywhere["p90_abs_error_m"], (auto, everywhere)
    assert auto["coverage"] < everywhere["coverage"]
    with pytest.raises(InputError, match="dense_reach_lines"):
        reconstruct(walk, OutputWriter(tmp_path / "bad"), config=ReconstructConfig(dense_reach_lines=0))


def test_dense_reach_flag(walk, tmp_path, capsys):
    from irdepth.cli import main as cli_main

    for bad in ("abc", "0", "-2", "nan"):
        assert cli_main(["reconstruct", str(walk.path), "-o", str(tmp_path / "x"), "--dense-reach", bad, "-q"]) == 2
        assert f"--dense-reach: expected a positive number of line spacings, 'none' or 'auto', got '{bad}'" in capsys.readouterr().err
    assert cli_main(["reconstruct", str(walk.path), "-o", str(tmp_path / "n"), "--dense-reach", "none",
                     "--causal", "--frames", "0:6", "-q"]) == 0
    import json
    s = json.loads((tmp_path / "n" / "summary.json").read_text())
    assert s["config"]["dense_reach_lines"] is None and s["causal"]
