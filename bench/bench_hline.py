"""Benchmark of the H-line on the foreground and the background (a script, not a test).

Runs :func:`irdepth.hline.locate_hline` on every IR frame of one or more recordings as the
offline pipeline does (each frame cleaned with its previous and next frame) and measures it
against the simulator's laser truth (``gt/ir_laser``: pixels the band lights, not in its
shadow) split by the subject's mask (``gt/ir_mask``):

* ``fg_recall`` / ``bg_recall``: of the columns whose lit band lies on the subject (on the
  background), the share where the found row is within ``--tol`` px (1.5) of the lit band's
  centroid in that column (a column whose lit pixels are on both counts in both);
* ``false``: found columns more than 2 px (rows) from any lit laser pixel, of all found columns;
* per stage (foreground): the share of foreground columns that still hold a candidate within
  ``--tol`` of the truth after the peaks, the motion check, the saturation and band-shape
  tests, the curve length, and the final choice (``found_anywhere``: any row found there);
* milliseconds per frame of ``locate_hline`` (wall clock, the calling thread; ``hline_candidates``
  apart);
* the issue's figures (``evaluate.hline_metrics``: recall within 1 px of the first lit crossing,
  false found columns; ``evaluate.hline_geometric_metrics``) over all columns, and split by
  ``evaluate.hline_plain_columns``: ``plain`` columns (the band on one surface, no depth step
  or fold inside it, a whole lit band) and ``hard`` ones (a band split over two surfaces, cut to
  a few lit rows, stretched over a fold), where the image does not fix the centre to a pixel;
  with, for the misses of each part, the stage that lost them (``lost_*``: no candidate within
  1.5 rows after the peaks, the motion test, the band-shape tests, the curves; ``path``: a
  candidate was left but no row chosen; ``centre``: a row chosen, its centre more than 1 px
  off);
* the same figures and stages split by the distance to the nearest jump of the true line
  (``evaluate.hline_jump_distance``: the true row changes by more than 2 px between
  neighbouring columns, or the line starts or ends): ``near_jump`` columns (the first
  ``--near`` + 1 columns of a piece, default 2) and the rest (``far_jump``).

The last line printed is one JSON object with everything.

    python bench/bench_hline.py --rec /tmp/irdepth-bench-identify/walk_640x480_4s_seed0
    python bench/bench_hline.py --scene objects --seconds 2 --waveform sawtooth --sx -0.45
    python bench/bench_hline.py --rec REC --kw "own_ratio=0.5, motion_dn=6"
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from irdepth import hline as hl
from irdepth import evaluate as ev
from irdepth.evaluate import hline_part_counts
from irdepth.recording import Recording

STAGES = ("peaks", "motion", "shape", "curves", "final")


def band_truth(laser: np.ndarray, fg: np.ndarray) -> dict:
    """Per part ("fg", "bg"): (columns, centroid row of the lit band there) of a laser mask."""
    rows = np.arange(laser.shape[0], dtype=np.float64)[:, None]
    out = {}
    for key, sel in (("fg", laser & fg), ("bg", laser & ~fg)):
        n = sel.sum(axis=0)
        cols = np.flatnonzero(n)
        out[key] = (cols, (rows * sel).sum(axis=0)[cols] / n[cols])
    return out


def run(rec_path: Path, kw: dict, *, tol_px: float = 1.5, stride: int = 1,
        near_px: int = 2) -> dict:
    rec = Recording(rec_path)
    n = rec.n_ir
    cands = [hl.hline_candidates(rec.ir_frame(i)) for i in range(n)]
    st = {k: 0 for k in ("fg_cols", "bg_cols", "bg_hit", "found", "false")}
    st.update({f"fg_{s}": 0 for s in STAGES})
    st["fg_anywhere"] = 0
    t_loc = 0.0
    n_loc = 0
    rig = rec.rig
    rays = rig.ir_camera.ray_grid()
    betas = rec.gt_hplane()
    acc = dict(found=[], true=[], plain=[], near=[], xr=[], xc=[])
    parts = ("plain", "hard", "near_jump", "far_jump")
    lost = {part: dict.fromkeys(("peaks", "motion", "shape", "curves", "path", "centre"), 0)
            for part in parts}
    for i in range(1, n - 1, stride):
        laser = rec.gt_extra_mask("ir_laser", i)
        truth = band_truth(laser, rec.gt_ir_mask(i))
        trace: dict = {}
        t0 = time.perf_counter()
        h = hl.locate_hline(cands[i][1], cands[i][0], prev_response=cands[i - 1][1],
                            next_response=cands[i + 1][1], _trace=trace, **kw)
        t_loc += time.perf_counter() - t0
        n_loc += 1
        row = h.row_px
        cols, cen = truth["fg"]
        st["fg_cols"] += len(cols)
        for s in STAGES[:-1]:
            rr, cc = trace.get(s, (np.zeros(0, np.int64), np.zeros(0, np.int64)))
            hit = np.zeros(laser.shape[1], bool)
            if len(cc):
                # candidate rows are integers; the centroid may lie between two of them
                cen_w = np.full(laser.shape[1], np.nan)
                cen_w[cols] = cen
                ok = np.abs(rr - cen_w[cc]) <= tol_px + 0.5  # NaN: not a foreground column
                hit[cc[ok]] = True
            st[f"fg_{s}"] += int(hit[cols].sum())
        st["fg_final"] += int((np.abs(row[cols] - cen) <= tol_px).sum())
        st["fg_anywhere"] += int(np.isfinite(row[cols]).sum())
        # The figures, on plain and hard columns.
        z = rec.gt_ir_depth_m(i)
        W = laser.shape[1]
        t = ev.true_hline_rows(z, rays, rig.my_m, float(betas[i]), laser)
        plain = ev.hline_plain_columns(z, laser, t)
        near = ev.hline_jump_distance(t) <= near_px
        sels = dict(plain=plain, hard=~plain, near_jump=near, far_jump=~near)
        xr, xc = ev.true_hline_crossings(z, rays, rig.my_m, float(betas[i]))
        acc["xr"].append(xr)
        acc["xc"].append(xc + len(acc["found"]) * W)
        acc["found"].append(row)
        acc["true"].append(t)
        acc["plain"].append(plain)
        acc["near"].append(near)
        miss = np.isfinite(t) & ~(np.abs(row - t) <= 1.0)
        left = np.ones(W, bool)   # misses not yet attributed to a stage
        for s in STAGES[:-1]:
            rr, cc = trace.get(s, (np.zeros(0, np.int64), np.zeros(0, np.int64)))
            near = np.zeros(W, bool)
            ok = np.abs(rr - t[cc]) <= 1.5          # NaN: no true line in the column
            near[cc[ok]] = True
            gone = miss & left & ~near
            left &= ~gone
            for part, sel in sels.items():
                lost[part][s] += int((gone & sel).sum())
        for part, sel in sels.items():
            lost[part]["path"] += int((miss & left & sel & ~np.isfinite(row)).sum())
            lost[part]["centre"] += int((miss & left & sel & np.isfinite(row)).sum())
        pc = hline_part_counts(row, laser, rec.gt_ir_mask(i), tol_px=tol_px)
        for k in ("bg_cols", "bg_hit", "found", "false"):
            st[k] += pc[k]
    f = max(st["fg_cols"], 1)
    out = dict(rec=str(rec_path), frames=n_loc,
               fg_recall=round(st["fg_final"] / f, 4),
               bg_recall=round(st["bg_hit"] / max(st["bg_cols"], 1), 4),
               false=round(st["false"] / max(st["found"], 1), 4),
               fg_stages={s: round(st[f"fg_{s}"] / f, 4) for s in STAGES},
               fg_found_anywhere=round(st["fg_anywhere"] / f, 4),
               fg_cols=st["fg_cols"], bg_cols=st["bg_cols"],
               locate_ms=round(1000.0 * t_loc / max(n_loc, 1), 2))
    F, T = np.concatenate(acc["found"]), np.concatenate(acc["true"])
    P = np.concatenate(acc["plain"])
    hard = np.isfinite(T) & ~P
    out["hline"] = ev.hline_metrics(F, T)
    out["hline_geometric"] = ev.hline_geometric_metrics(F, np.concatenate(acc["xr"]),
                                                        np.concatenate(acc["xc"]))
    out["hline_plain"] = dict(ev.hline_metrics(np.where(P, F, np.nan), np.where(P, T, np.nan)),
                              lost=lost["plain"])
    out["hline_hard"] = dict(ev.hline_metrics(np.where(hard, F, np.nan),
                                              np.where(hard, T, np.nan)), lost=lost["hard"])
    out["hline_hard"]["share_of_true"] = float(hard.sum() / max(np.isfinite(T).sum(), 1))
    N = np.concatenate(acc["near"])
    for part, sel in (("near_jump", N), ("far_jump", ~N)):
        out[f"hline_{part}"] = dict(ev.hline_metrics(np.where(sel, F, np.nan),
                                                     np.where(sel, T, np.nan)), lost=lost[part])
        out[f"hline_{part}"]["share_of_true"] = float((np.isfinite(T) & sel).sum()
                                                      / max(np.isfinite(T).sum(), 1))
    out["hline_found_no_true"] = int((np.isfinite(F) & ~np.isfinite(T)).sum())
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rec", help="recording folder(s), comma-separated")
    ap.add_argument("--scene", default="walk")
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--sx", type=float, default=None)
    ap.add_argument("--waveform", default=None, choices=("triangle", "sawtooth", "sine"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--kw", default="", help="locate_hline keyword arguments, e.g. 'own_ratio=0'")
    ap.add_argument("--tol", type=float, default=1.5)
    ap.add_argument("--stride", type=int, default=1)
    ap.add_argument("--near", type=int, default=2,
                    help="columns from a jump of the true line that count as near it")
    a = ap.parse_args(argv)
    kw = eval(f"dict({a.kw})", {})  # a benchmark's own command line
    # Warm-up: compile or load the kernels before anything is timed.
    warm = np.zeros((64, 48), np.uint8)
    seq = []
    for k in range(3):
        f = warm.copy()
        f[10 + 15 * k:18 + 15 * k] += 60
        f[40:50, 5 + 4 * k:15 + 4 * k] = 200
        seq.append(f)
    wc = [hl.hline_candidates(f) for f in seq]
    hl.locate_hline(wc[1][1], wc[1][0], prev_response=wc[0][1], next_response=wc[2][1], **kw)
    results = []
    if a.rec:
        paths = [Path(p) for p in a.rec.split(",")]
    else:
        import subprocess
        tmp = Path(tempfile.mkdtemp(prefix="bench_hline_"))
        cmd = [sys.executable, "-m", "irdepth", "simulate", "--scene", a.scene, "--seconds",
               str(a.seconds), "--width", str(a.width), "--height", str(a.height), "--seed",
               str(a.seed), "-o", str(tmp / "rec")]
        if a.waveform:
            cmd += ["--waveform", a.waveform]
        if a.sx is not None:
            cmd += ["--sx", str(a.sx)]
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        paths = [tmp / "rec"]
    for p in paths:
        r = run(p, kw, tol_px=a.tol, stride=a.stride, near_px=a.near)
        results.append(r)
        print(f"{p.name}: fg {r['fg_recall']:.3f}  bg {r['bg_recall']:.3f}  false "
              f"{100 * r['false']:.2f} %  stages {r['fg_stages']}  anywhere "
              f"{r['fg_found_anywhere']:.3f}  {r['locate_ms']:.1f} ms/frame", flush=True)
        for name in ("hline", "hline_plain", "hline_hard", "hline_near_jump", "hline_far_jump"):
            m = r[name]
            print(f"  {name:12s} recall {m['recall']:.4f}  false {100 * m['false_fraction']:.2f} %"
                  f"  n_true {m['n_true']}  n_found {m['n_found']}"
                  + (f"  lost {m['lost']}" if "lost" in m else ""), flush=True)
        print(f"  hard columns {100 * r['hline_hard']['share_of_true']:.1f} % of true;  "
              f"geometric false {100 * r['hline_geometric']['false_fraction']:.2f} %;  found "
              f"where no true line {r['hline_found_no_true']}", flush=True)
    print(json.dumps(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
