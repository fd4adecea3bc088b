"""Simulator throughput: IR frames per second at 640×480 (rendering + writing), per scene.

usage: python bench/bench_sim.py [--frames 60] [--scenes walk,objects] [--width 640 --height 480]
Prints one line per scene and a JSON line at the end.
"""
from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from irdepth.rig import default_rig
from irdepth.sim.render import Renderer, SimParams
from irdepth.sim.scene import build_scene
from irdepth.sim.simulate import simulate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--scenes", default="walk,objects,planes")
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    a = ap.parse_args()
    rig = default_rig(a.width, a.height)
    results = {}
    for scene in a.scenes.split(","):
        # Render-only timings of one IR and one VIS frame (single thread of frames).
        r = Renderer(rig, build_scene(scene, rig), SimParams())
        rng = np.random.default_rng(0)
        r.render_ir(0.0, rng), r.render_vis(0.0, rng)  # warm-up (numba compile, caches)
        t0 = time.perf_counter()
        for i in range(6):
            r.render_ir(0.5 + i / 30, rng)
        ir_ms = (time.perf_counter() - t0) / 6 * 1e3
        t0 = time.perf_counter()
        for i in range(3):
            r.render_vis(0.5 + i / 30, rng)
        vis_ms = (time.perf_counter() - t0) / 3 * 1e3
        with tempfile.TemporaryDirectory() as d:
            st = simulate(Path(d) / "rec", scene=scene, n_frames=a.frames, rig=rig, n_background=2)
        results[scene] = dict(ir_frame_ms=ir_ms, vis_frame_ms=vis_ms, end_to_end_ir_fps=st["ir_fps"],
                              frames=a.frames)
        print(f"{scene:8s} render IR {ir_ms:6.1f} ms, VIS {vis_ms:6.1f} ms; simulate end to end "
              f"(2 render threads, PNG writing) {st['ir_fps']:.2f} IR frames/s at {a.width}x{a.height}")
    print(json.dumps(dict(bench="sim", width=a.width, height=a.height, results=results)))


if __name__ == "__main__":
    main()
