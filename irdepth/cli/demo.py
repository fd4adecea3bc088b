"""``irdepth demo``: simulate the default scene, reconstruct it, evaluate it."""
from __future__ import annotations

import argparse
from pathlib import Path


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "demo", help="simulate a walking person, reconstruct and evaluate (the main job)",
        description="Simulate the default capture (a person walking across the view at 2.5 m, from "
                    "motion capture), reconstruct its depth, evaluate it against the simulator's "
                    "ground truth, print the headline figures and say where everything is.")
    p.add_argument("-o", "--output", default="irdepth-demo", help="working folder (default ./irdepth-demo)")
    p.add_argument("--scene", default="walk", help="scene preset (walk, objects, planes, occlude)")
    p.add_argument("--seconds", type=float, default=3.0, help="length of the capture (default 3 s)")
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=480)
    p.add_argument("--causal", action="store_true", help="reconstruct in live (causal) mode")
    p.add_argument("--seed", type=int, default=0)
    return p


def run(args) -> int:
    import math
    import shutil

    from irdepth.cli.eval import run_eval
    from irdepth.cli.reconstruct import run_reconstruct
    from irdepth.evaluate import headline
    from irdepth.pipeline import ReconstructConfig
    from irdepth.rig import default_rig
    from irdepth.sim.simulate import simulate

    from irdepth.cli.simulate import MAX_SIZE_PX
    from irdepth.errors import InputError
    from irdepth.sim.scene import SCENES

    # The checks `irdepth simulate` makes, before anything is written.
    if args.scene not in SCENES:
        raise InputError(f"--scene: unknown scene {args.scene!r}; known: {', '.join(SCENES)}")
    if not (math.isfinite(args.seconds) and args.seconds > 0):
        raise InputError(f"--seconds: must be a positive number, got {args.seconds}")
    if not (32 <= args.width <= MAX_SIZE_PX and 24 <= args.height <= MAX_SIZE_PX):
        raise InputError(f"--width/--height: {args.width}x{args.height} is outside 32x24 .. "
                         f"{MAX_SIZE_PX}x{MAX_SIZE_PX}")
    work = Path(args.output)
    rec_dir, out_dir = work / "recording", work / "reconstruction"
    if work.exists() and not work.is_dir():
        raise InputError(f"{work}: exists and is not a folder; choose another with -o")
    if work.exists() and any(work.iterdir()):
        if not (rec_dir.exists() or out_dir.exists()):
            raise InputError(f"{work}: exists, is not empty and is not a demo folder; choose another with -o")
        shutil.rmtree(work)
    work.mkdir(parents=True, exist_ok=True)
    print(f"1/3 simulating '{args.scene}' for {args.seconds:g} s at {args.width}x{args.height} ...")
    st = simulate(rec_dir, scene=args.scene, seconds=args.seconds, rig=default_rig(args.width, args.height),
                  seed=args.seed, progress=True)
    print(f"    {st['n_ir']} IR + {st['n_vis']} VIS frames, {st['ir_fps']:.1f} IR frames/s")
    print("2/3 reconstructing ...")
    s = run_reconstruct(rec_dir, out_dir, ReconstructConfig(causal=args.causal, preview_video=True))
    print(f"    {s['ir_fps']:.1f} IR frames/s ({'causal' if args.causal else 'offline'})")
    print("3/3 evaluating against the ground truth ...")
    metrics, report = run_eval(out_dir, rec_dir)
    print()
    for ln in headline(metrics):
        print("   ", ln)
    print()
    print(f"recording:       {rec_dir}   (irdepth inspect {rec_dir})")
    print(f"reconstruction:  {out_dir}   (depth/, ir_lines/, summary.json, preview.png, preview.mp4)")
    print(f"report:          {report}")
    return 0
