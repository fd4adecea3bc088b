"""Benchmark of the VIS stage on truth-derived depth lines: projection, silhouette, densify.

For every VIS frame k of a simulated recording, the IR frame exposed with it
(``rec.ir_frame_of_vis(k)``) gives the depth lines a perfect IR stage would hand over
(:func:`irdepth.evaluate.true_line_samples`: true stripe-edge pixels on the true foreground and
the true laser line, each with its true depth), degraded as a real IR stage degrades them:
Gaussian noise per pixel, an offset per line (an α that is a little off), a few gross outliers,
drop-outs in runs, and, like the pipeline, the laser line across the background too. Then:

* ``project_lines_to_vis`` → sparse VIS depth (and how far it is from ``gt/vis_depth``);
* ``vis_silhouette`` without and with the shadow step (and with the photometric model alone),
  against ``gt/vis_mask``, and how much of ``gt/vis_shadow`` is left;
* every interpolator of ``DENSIFY_METHODS``, inside the true mask (the interpolator alone) and
  inside the estimated silhouette (the stage end to end), against ``gt/vis_depth``.

Prints a table and, last, one JSON line with every figure.

    python bench/bench_dense.py                       # simulates walk 640×480, 45 IR frames
    python bench/bench_dense.py --rec REC             # an existing simulated recording
    python bench/bench_dense.py --width 320 --height 240 --scene occlude
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from irdepth.densify import DEFAULT_METHOD, DENSIFY_METHODS, densify
from irdepth.evaluate import dense_metrics, mask_metrics, true_line_samples
from irdepth.project import project_lines_to_vis
from irdepth.recording import Recording
from irdepth.vis_silhouette import vis_background, vis_silhouette


def read_gt_mask(rec: Recording, part: str, index: int) -> np.ndarray:
    """One of the simulator's extra truth masks (gt/ir_laser, gt/ir_stripe_lit, gt/vis_shadow)."""
    path = rec.path / "gt" / part / f"{index:06d}.png"
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise SystemExit(f"{path}: missing (a recording of irdepth's simulator is needed)")
    return img > 0


def truth_lines(rec: Recording, k: int, *, rng: np.random.Generator, noise_m: float = 0.0,
                line_offset_m: float = 0.0, outlier_frac: float = 0.0,
                dropout_frac: float = 0.0, dropout_run_px: float = 10.0,
                hline_background: bool = False):
    """Depth lines of the IR frame exposed with VIS frame k, from the truth, degraded.

    Returns rows, cols_px, depth_m, confidence (N,) as the pipeline hands them to the VIS stage.
    """
    i = rec.ir_frame_of_vis(k)
    rig = rec.rig
    vp = rec.gt_vplanes()
    rows, cols, z, alpha = true_line_samples(
        rec.gt_ir_depth_m(i), rig.ir_camera.ray_grid(), rig.sx_m, vp["alpha"], vp["polarity"],
        rig.my_m, rec.gt_hplane()[i], stripe_lit=read_gt_mask(rec, "ir_stripe_lit", i),
        laser_lit=read_gt_mask(rec, "ir_laser", i), mask=rec.gt_ir_mask(i),
        hline_on_mask=not hline_background)
    n = len(z)
    is_v = np.isfinite(alpha)
    if line_offset_m > 0 and is_v.any():
        planes, inv = np.unique(alpha[is_v], return_inverse=True)
        z[is_v] += rng.normal(0.0, line_offset_m, len(planes))[inv]
    if noise_m > 0:
        z = z + rng.normal(0.0, noise_m, n)
    if outlier_frac > 0:
        bad = rng.random(n) < outlier_frac
        z[bad] += rng.choice([-1.0, 1.0], bad.sum()) * rng.uniform(0.1, 0.4, bad.sum())
    keep = np.ones(n, bool)
    if dropout_frac > 0:
        # Runs along each line: V-line pixels sorted by (plane, row), runs cut at random
        order = np.lexsort((rows, np.where(is_v, alpha, np.inf)))
        p_start = dropout_frac / (dropout_run_px * (1 - dropout_frac) + dropout_frac)
        starts = np.flatnonzero(rng.random(n) < p_start)
        lengths = np.maximum(1, rng.exponential(dropout_run_px, len(starts)).round()).astype(int)
        for s, L in zip(starts, lengths):
            keep[order[s:s + L]] = False
    conf = np.where(is_v, 1.0, 0.8)
    return rows[keep], cols[keep], z[keep], conf[keep]


def _fmt(d: dict, keys) -> str:
    return "  ".join(f"{k} {d[k]:.4f}" for k in keys)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rec", type=Path, help="simulated recording (default: simulate one)")
    ap.add_argument("--scene", default="walk")
    ap.add_argument("--frames", type=int, default=45, help="IR frames to simulate")
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--noise-m", type=float, default=0.003)
    ap.add_argument("--line-offset-m", type=float, default=0.003)
    ap.add_argument("--outliers", type=float, default=0.01)
    ap.add_argument("--dropout", type=float, default=0.15)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeat", type=int, default=3, help="timing repetitions per frame")
    args = ap.parse_args(argv)

    tmp = None
    rec_path = args.rec
    if rec_path is None:
        from irdepth.rig import default_rig
        from irdepth.sim.simulate import simulate

        tmp = tempfile.TemporaryDirectory(prefix="bench_dense_")
        rec_path = Path(tmp.name) / "rec"
        print(f"simulating {args.scene} {args.width}x{args.height}, {args.frames} IR frames …",
              file=sys.stderr)
        simulate(rec_path, scene=args.scene, n_frames=args.frames,
                 rig=default_rig(args.width, args.height), overwrite=True)
    rec = Recording(rec_path)
    rig = rec.rig
    fx = rig.vis_camera.fx_px
    rng = np.random.default_rng(args.seed)
    model = vis_background(rec.background_vis())

    def timed(fn):
        best = np.inf
        for _ in range(max(1, args.repeat)):
            t = time.perf_counter()
            res = fn()
            best = min(best, time.perf_counter() - t)
        return res, best * 1e3

    sil_variants = {"plain": dict(remove_shadow=False), "photometric": dict(use_ir=False),
                    "ir_confirmed": dict()}
    acc: dict = {"project": [], "sparse": [], "sil": {v: [] for v in sil_variants},
                 "gt_mask": {m: [] for m in DENSIFY_METHODS},
                 "est_mask": {m: [] for m in DENSIFY_METHODS}}
    for k in range(rec.n_vis):
        rows, cols, z, conf = truth_lines(rec, k, rng=rng, noise_m=args.noise_m,
                                          line_offset_m=args.line_offset_m,
                                          outlier_frac=args.outliers, dropout_frac=args.dropout,
                                          hline_background=True)
        rgb = rec.vis_frame(k)
        zt, mt = rec.gt_vis_depth_m(k), rec.gt_vis_mask(k)
        shadow = read_gt_mask(rec, "vis_shadow", k)
        (sp, spc), t = timed(lambda: project_lines_to_vis(rows, cols, z, rig, confidence=conf))
        acc["project"].append(dict(ms=t, n_points=len(z)))
        has = sp > 0
        err = np.abs(sp[has] - zt[has])
        acc["sparse"].append(dict(
            on_fg=float(mt[has].mean()) if has.any() else np.nan,
            median_abs_error_m=float(np.median(err)) if has.any() else np.nan))
        masks = {}
        for name, kw in sil_variants.items():
            if kw.get("use_ir") is False:
                call = lambda: vis_silhouette(rgb, model)
            else:
                call = lambda kw=kw: vis_silhouette(rgb, model, sparse_depth_m=sp, **kw)
            m, t = timed(call)
            masks[name] = m
            mm = mask_metrics(m, mt)
            mm["shadow_left"] = float((m & shadow).sum() / max(shadow.sum(), 1))
            mm["ms"] = t
            acc["sil"][name].append(mm)
        for method in DENSIFY_METHODS:
            for which, mask in (("gt_mask", mt), ("est_mask", masks["ir_confirmed"])):
                d, t = timed(lambda: densify(sp, mask, method=method, rgb=rgb, confidence=spc,
                                             focal_px=fx))
                dm = dense_metrics(d, zt, mt)
                dm["ms"] = t
                acc[which][method].append(dm)

    def mean(rows_, key):
        v = np.array([r[key] for r in rows_], np.float64)
        return float(np.nanmean(v))

    summary: dict = {
        "recording": str(rec_path), "scene": args.scene if args.rec is None else None,
        "width": rig.vis_camera.width_px, "height": rig.vis_camera.height_px,
        "vis_frames": rec.n_vis, "default_method": DEFAULT_METHOD,
        "degradation": dict(noise_m=args.noise_m, line_offset_m=args.line_offset_m,
                            outlier_frac=args.outliers, dropout_frac=args.dropout,
                            hline_background=True),
        "project": {"ms": mean(acc["project"], "ms"), "n_points": mean(acc["project"], "n_points"),
                    "on_fg": mean(acc["sparse"], "on_fg"),
                    "median_abs_error_m": mean(acc["sparse"], "median_abs_error_m")},
        "silhouette": {v: {k: mean(r, k)
                           for k in ("iou", "recall", "precision", "shadow_left", "ms")}
                       for v, r in acc["sil"].items()},
    }
    keys = ("coverage", "spill", "median_abs_error_m", "p90_abs_error_m", "ms")
    for which in ("gt_mask", "est_mask"):
        summary[which] = {m: {k: mean(r, k) for k in keys} for m, r in acc[which].items()}
        for m, r in acc[which].items():
            summary[which][m]["p90_abs_error_m_max"] = float(max(x["p90_abs_error_m"] for x in r))
    s = summary
    print(f"{s['width']}x{s['height']}, {s['vis_frames']} VIS frames, lines degraded by "
          f"{s['degradation']}")
    p = s["project"]
    print(f"project: {p['n_points']:.0f} points, {p['ms']:.2f} ms; on true fg {p['on_fg']:.3f}, "
          f"median |z − z_true| {100 * p['median_abs_error_m']:.2f} cm")
    print("silhouette            IoU     recall  precision  shadow-left   ms")
    for v, r in s["silhouette"].items():
        print(f"  {v:18s} {r['iou']:.4f}  {r['recall']:.4f}  {r['precision']:.4f}     "
              f"{r['shadow_left']:.4f}   {r['ms']:6.2f}")
    for which, title in (("gt_mask", "densify in the true mask"),
                         ("est_mask", "densify in the estimated silhouette")):
        print(f"{title:26s}  coverage  spill   median cm  p90 cm (worst)   ms")
        for m, r in s[which].items():
            star = "*" if m == DEFAULT_METHOD else " "
            print(f"  {m:10s}{star}             {r['coverage']:.4f}  {r['spill']:.4f}  "
                  f"{100 * r['median_abs_error_m']:6.2f}    {100 * r['p90_abs_error_m']:5.2f} "
                  f"({100 * r['p90_abs_error_m_max']:5.2f})  {r['ms']:6.2f}")
    print(json.dumps(summary))
    if tmp is not None:
        tmp.cleanup()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
