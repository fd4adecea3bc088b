"""Fixtures shared by several test modules."""
from __future__ import annotations

import pytest

from irdepth.hline import hline_candidates
from irdepth.recording import Recording
from irdepth.rig import default_rig
from irdepth.sim.simulate import simulate


@pytest.fixture(scope="session")
def hline_scenes(tmp_path_factory):
    """{"walk", "objects"}: (recording, H-line candidates of every frame) of two small simulated
    captures (320×240, 12 frames, seed 3), made once for the H-line tests."""
    out = {}
    for scene in ("objects", "walk"):
        path = tmp_path_factory.mktemp("hline_scenes") / scene
        simulate(path, scene=scene, n_frames=12, rig=default_rig(320, 240), seed=3)
        rec = Recording(path)
        out[scene] = (rec, [hline_candidates(rec.ir_frame(i)) for i in range(rec.n_ir)])
    return out
