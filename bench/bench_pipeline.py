"""Throughput, I/O floor, latency and memory of `irdepth reconstruct` on a 640×480 sequence.

usage:
  python bench/bench_pipeline.py [--rec REC] [--frames 300] [--scene walk] [--memory] [--no-motion]

Without --rec it simulates a recording of --frames IR frames (cached under /tmp). It prints:
  * offline and causal throughput in IR frames/s, the process's CPU time, and per-stage
    milliseconds per IR frame, wall and CPU time of the thread that runs the stage (the CPU
    figures hold on a shared machine, where the wall figures include waiting for a core);
  * the I/O floor: the time to only read and decode the same IR and VIS frames, and the ratio
    pipeline time ÷ decode time (goal ≤ 3);
  * causal per-frame latency (50th/99th percentile; goal < 33 ms at the 99th): the time between
    consecutive IR frames' outputs being written (the pipeline's `on_frame` calls);
  * with --memory: peak RSS of a reconstruction of 300 and of 3,000 IR frames (the long recording
    is the short one's frames linked over and over), in a fresh process each (goal: within 10%).
With --no-motion the identification runs without its motion step (IdentifyConfig(motion=False),
`irdepth reconstruct --no-motion`): the difference of the two runs' identify CPU is the step's cost.
Last line: one JSON object with every figure.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def ensure_recording(frames: int, scene: str, width: int, height: int) -> Path:
    from irdepth.rig import default_rig
    from irdepth.sim.simulate import simulate

    rec = Path(tempfile.gettempdir()) / f"irdepth-bench-{scene}-{width}x{height}-{frames}"
    if not (rec / "rig.toml").exists():
        print(f"simulating {frames} frames of {scene} into {rec} ...", file=sys.stderr)
        simulate(rec, scene=scene, n_frames=frames, rig=default_rig(width, height), overwrite=True, progress=True)
    return rec


def decode_floor(rec_path: Path) -> dict:
    from irdepth.recording import Recording

    rec = Recording(rec_path)
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in rec.iter_ir():
        pass
    t_ir = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in rec.iter_vis():
        pass
    t_vis = time.perf_counter() - t0
    return dict(decode_s=t_ir + t_vis, decode_ir_s=t_ir, decode_vis_s=t_vis,
                decode_cpu_s=time.process_time() - c0, n_ir=rec.n_ir, n_vis=rec.n_vis)


def run_once(rec_path: Path, causal: bool, motion: bool = True) -> dict:
    from irdepth.identify import IdentifyConfig
    from irdepth.output import OutputWriter
    from irdepth.pipeline import ReconstructConfig, reconstruct
    from irdepth.recording import Recording

    rec = Recording(rec_path)
    lat = []
    last = [time.perf_counter()]

    def tick(i):
        now = time.perf_counter()
        lat.append(now - last[0])
        last[0] = now

    with tempfile.TemporaryDirectory() as d:
        out = OutputWriter(Path(d) / "out")
        t0 = time.perf_counter()
        c0 = time.process_time()
        last[0] = t0
        cfg = ReconstructConfig(causal=causal, preview=False,
                                identify=IdentifyConfig(motion=motion))
        s = reconstruct(rec, out, config=cfg, on_frame=tick)
        dt = time.perf_counter() - t0
        cpu = time.process_time() - c0
    lat_ms = 1e3 * np.asarray(lat[3:] if len(lat) > 5 else lat)
    return dict(seconds=dt, ir_fps=rec.n_ir / dt, cpu_seconds=cpu,
                stage_ms_per_ir_frame=s["stage_ms_per_ir_frame"],
                stage_cpu_ms_per_ir_frame=s.get("stage_cpu_ms_per_ir_frame", {}),  # older trees: none
                latency_ms_p50=float(np.percentile(lat_ms, 50)), latency_ms_p99=float(np.percentile(lat_ms, 99)))


def long_copy(src: Path, n: int) -> Path:
    """A recording of n IR frames made of src's frames linked over and over (for the memory test)."""
    dst = Path(tempfile.gettempdir()) / f"{src.name}-x{n}"
    if (dst / "rig.toml").exists():
        return dst
    import shutil

    from irdepth.recording import Recording

    r = Recording(src)
    tmp = dst.with_name(dst.name + ".partial")
    shutil.rmtree(tmp, ignore_errors=True)
    (tmp / "ir").mkdir(parents=True)
    (tmp / "vis").mkdir()
    shutil.copy(src / "rig.toml", tmp / "rig.toml")
    shutil.copytree(src / "background", tmp / "background")
    every, off = r.rig.timing.vis_every, r.rig.timing.vis_offset
    period = r.n_ir - (r.n_ir % every)  # keep the IR↔VIS pairing intact across repeats
    for i in range(n):
        os.link(src / "ir" / f"{i % period:06d}.png", tmp / "ir" / f"{i:06d}.png")
    for k in range(r.rig.timing.vis_count(n)):
        ir = every * k + off
        os.link(src / "vis" / f"{r.vis_frame_of_ir(ir % period):06d}.png", tmp / "vis" / f"{k:06d}.png")
    tmp.rename(dst)
    return dst


def peak_rss_mb(rec_path: Path) -> float:
    code = ("import resource,sys,tempfile;from pathlib import Path;"
            "from irdepth.recording import Recording;from irdepth.output import OutputWriter;"
            "from irdepth.pipeline import ReconstructConfig,reconstruct;"
            "d=tempfile.mkdtemp();reconstruct(Recording(sys.argv[1]),OutputWriter(Path(d)/'o'),config=ReconstructConfig(preview=False));"
            "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss/1024)")
    res = subprocess.run([sys.executable, "-c", code, str(rec_path)], capture_output=True, text=True, check=True)
    return float(res.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rec", default=None)
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--scene", default="walk")
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--memory", action="store_true", help="also measure peak RSS at 300 and 3,000 frames")
    ap.add_argument("--no-motion", action="store_true", help="identification without its motion step")
    a = ap.parse_args()
    rec = Path(a.rec) if a.rec else ensure_recording(a.frames, a.scene, a.width, a.height)
    res: dict = dict(bench="pipeline", recording=str(rec), motion=not a.no_motion)
    run_once(rec, False) if a.frames <= 30 else None  # warm-up of numba caches on tiny runs
    floor = decode_floor(rec)
    res["io_floor"] = floor
    for mode in ("offline", "causal"):
        r = run_once(rec, mode == "causal", motion=not a.no_motion)
        r["pipeline_over_decode"] = r["seconds"] / floor["decode_s"]
        res[mode] = r
        cpu = r["stage_cpu_ms_per_ir_frame"]
        stages = ", ".join(f"{k} {v:.1f}/{cpu.get(k, float('nan')):.1f}"
                           for k, v in sorted(r["stage_ms_per_ir_frame"].items(), key=lambda kv: -kv[1]))
        print(f"{mode:8s} {r['ir_fps']:6.1f} IR frames/s ({r['seconds']:.1f} s for {floor['n_ir']} frames, "
              f"{r['cpu_seconds']:.1f} s CPU); pipeline/decode = {r['pipeline_over_decode']:.2f}; "
              f"per-frame latency p50 {r['latency_ms_p50']:.1f} ms, p99 {r['latency_ms_p99']:.1f} ms")
        print(f"         ms per IR frame, wall/CPU of the stage's thread: {stages}")
    print(f"I/O floor: decode {floor['n_ir']} IR + {floor['n_vis']} VIS frames in {floor['decode_s']:.2f} s "
          f"({floor['decode_cpu_s']:.2f} s CPU; {floor['n_ir'] / floor['decode_s']:.0f} IR frames/s incl. VIS)")
    if a.memory:
        long = long_copy(rec, 10 * floor["n_ir"])
        m_short, m_long = peak_rss_mb(rec), peak_rss_mb(long)
        res["memory"] = dict(frames_short=floor["n_ir"], frames_long=10 * floor["n_ir"], peak_rss_mb_short=m_short,
                             peak_rss_mb_long=m_long, ratio=m_long / m_short)
        print(f"peak RSS: {m_short:.0f} MB for {floor['n_ir']} frames, {m_long:.0f} MB for {10 * floor['n_ir']} frames "
              f"(ratio {m_long / m_short:.3f})")
    print(json.dumps(res))


if __name__ == "__main__":
    main()
