"""The loop that matters: reconstruct a simulated scene with a calibrated rig.toml instead of the
true one, and report how much the depth error grows.

usage: python bench/bench_calibration_loop.py [--scene objects] [--frames 60] [--size 640x480] [--seed 0]

Steps: render calibration captures from the default rig (`irdepth calibrate --simulate-captures`),
calibrate them (`irdepth calibrate`), simulate a scene with the true rig, reconstruct it twice
(true rig.toml, calibrated rig.toml via `--rig`), evaluate both against the truth.
Last line: one JSON object with both sets of figures and the calibration errors.
"""
from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

from irdepth.cli import main as cli
from irdepth.cli.eval import run_eval
from irdepth.cli.reconstruct import run_reconstruct
from irdepth.pipeline import ReconstructConfig
from irdepth.rig import load_rig
from irdepth.sim.simulate import simulate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scene", default="objects")
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--size", default="640x480")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    w, h = (int(x) for x in a.size.split("x"))
    work = Path(tempfile.mkdtemp(prefix="irdepth-calib-loop-"))
    assert cli(["calibrate", "--simulate-captures", str(work / "cap"), "--size", a.size, "--seed", str(a.seed)]) == 0
    truth = load_rig(work / "cap" / "truth_rig.toml")
    assert cli(["calibrate", str(work / "cap"), "-o", str(work / "calibrated.toml"),
                "--compare", str(work / "cap" / "truth_rig.toml")]) == 0
    simulate(work / "rec", scene=a.scene, n_frames=a.frames, rig=truth, seed=a.seed)
    res = {}
    for name, rig in (("true_rig", None), ("calibrated_rig", work / "calibrated.toml")):
        run_reconstruct(work / "rec", work / name, ReconstructConfig(preview=False), rig_path=rig, quiet=True)
        m, _ = run_eval(work / name, work / "rec")
        res[name] = {k: m[k] for k in ("lines", "dense")}
        print(f"{name:15s} lines: median rel {m['lines']['median_rel_error']:.5f}, gross {m['lines']['gross_fraction']:.4f}; "
              f"dense: median {1000 * m['dense']['median_abs_error_m']:.2f} mm, p90 {1000 * m['dense']['p90_abs_error_m']:.2f} mm, "
              f"coverage {m['dense']['coverage']:.4f}")
    g = res["calibrated_rig"]["dense"]["median_abs_error_m"] / res["true_rig"]["dense"]["median_abs_error_m"]
    print(f"dense median error grows ×{g:.3f} with the calibrated rig")
    print(json.dumps(dict(bench="calibration_loop", scene=a.scene, frames=a.frames, size=a.size, growth_dense_median=g, **res)))


if __name__ == "__main__":
    main()
