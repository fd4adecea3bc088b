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

With ``--from-out OUT --rec REC`` the lines are instead the REAL ones a reconstruction handed
over (``OUT/ir_lines/NNNNNN.png`` of the IR frame exposed with each VIS frame, the confidence of
``OUT/lines/``), and the figures are pooled over all frames as ``irdepth eval`` pools them:

* the sparse samples against the truth, in the IR frame (``gt/ir_depth``) and projected into
  the VIS frame (``gt/vis_depth``, on the true VIS foreground): gross fraction (> 5 cm), and
  what the robust filter of :func:`irdepth.densify.densify` removes of the gross and of the
  good samples;
* the silhouette (``vis_silhouette`` with these lines) against ``gt/vis_mask``;
* every interpolator in the true mask and in the estimated silhouette (coverage, spill, median
  and 90th percentile |z − z_true|), and the reconstruction's own ``depth/`` for reference.

    irdepth simulate --scene walk --seconds 3 -o /tmp/dense2/walk
    irdepth reconstruct /tmp/dense2/walk -o /tmp/dense2/out_walk
    python bench/bench_dense.py --from-out /tmp/dense2/out_walk --rec /tmp/dense2/walk
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from irdepth.densify import DEFAULT_METHOD, DENSIFY_METHODS, densify
from irdepth.evaluate import dense_metrics, mask_metrics, recording_line_samples
from irdepth.project import project_lines_to_vis
from irdepth.recording import Recording
from irdepth.vis_silhouette import vis_background, vis_silhouette


def truth_lines(rec: Recording, k: int, *, rng: np.random.Generator, noise_m: float = 0.0,
                line_offset_m: float = 0.0, outlier_frac: float = 0.0,
                dropout_frac: float = 0.0, dropout_run_px: float = 10.0,
                hline_background: bool = False):
    """Depth lines of the IR frame exposed with VIS frame k, from the truth, degraded.

    Returns rows, cols_px, depth_m, confidence (N,) as the pipeline hands them to the VIS stage.
    """
    rows, cols, z, alpha = recording_line_samples(rec, rec.ir_frame_of_vis(k),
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


def real_lines(reader, rec: Recording, k: int):
    """The line depths a reconstruction handed over for the IR frame exposed with VIS frame k.

    ``ir_lines/`` holds V-line pixels at their rounded column and the H-line (across the whole
    image); the confidence of a V-line pixel comes from ``lines/`` when it is there (the
    pipeline's own), 0.8 for the rest (the H-line's, as in the pipeline). Returns rows,
    cols_px, depth_m, confidence (N,), or None if the reconstruction has no such IR frame.
    """
    i = rec.ir_frame_of_vis(k)
    if i not in reader._ir_set:
        return None
    z = reader.ir_lines_m(i)
    rows, cols = np.nonzero(z > 0)
    conf = np.full(len(rows), 0.8)
    lines = reader.lines(i)
    if lines is not None and len(lines["row"]):
        cimg = np.zeros(z.shape, np.float64)
        ok = np.isfinite(lines["depth_m"]) & (lines["depth_m"] > 0)
        r = lines["row"][ok].astype(np.int64)
        c = np.clip(np.round(lines["col_px"][ok]).astype(np.int64), 0, z.shape[1] - 1)
        cimg[r, c] = lines["confidence"][ok]
        v = cimg[rows, cols] > 0
        conf[v] = cimg[rows, cols][v]
    return rows.astype(np.float64), cols.astype(np.float64), z[rows, cols], conf


def plane_lattice(reader) -> dict[int, np.ndarray]:
    """The V-planes of a reconstruction: α of its identified segments, per polarity, fitted by
    an equally spaced lattice (α = a + step·k) and extended by two planes at either end — what
    the identification's catalogue holds, rebuilt from ``lines/``."""
    alphas: dict[int, list] = {1: [], -1: []}
    for i in reader.ir_frames:
        L = reader.lines(i)
        if L is None:
            continue
        ok = np.isfinite(L["alpha"])
        for p in (1, -1):
            alphas[p].append(L["alpha"][ok & (L["polarity"] == p)])
    out = {}
    for p in (1, -1):
        a = np.sort(np.concatenate(alphas[p])) if alphas[p] else np.zeros(0)
        if len(a) < 10:
            continue
        g = np.diff(a)
        step = float(np.median(g[g > 0.1 * g.max()]))
        k = np.round((a - a[0]) / step)
        A = np.stack([np.ones_like(k), k], 1)
        (a0, st), *_ = np.linalg.lstsq(A, a, rcond=None)
        ks = np.arange(k.min() - 2, k.max() + 3)
        out[p] = a0 + st * ks
    return out


def real_candidates(reader, rec: Recording, k: int, planes):
    """The unidentified segments of the IR frame exposed with VIS frame k, as candidates."""
    from irdepth.project import project_candidates_to_vis

    L = reader.lines(rec.ir_frame_of_vis(k))
    if L is None or not len(L["row"]):
        return None
    st = L["start"]
    un = ~np.isfinite(L["alpha"])
    seg = np.repeat(np.arange(len(st) - 1), np.diff(st))
    pix = un[seg]
    seg_ids, seg_new = np.unique(seg[pix], return_inverse=True)
    return project_candidates_to_vis(L["row"][pix].astype(np.float64), L["col_px"][pix], seg_new,
                                     L["polarity"][seg_ids], planes, rec.rig)


def real_unidentified(reader, rec: Recording, k: int, depth_m: float):
    """The unidentified line pixels of the IR frame of VIS frame k projected at one rough depth
    (the frame's median line depth): evidence of the subject for the silhouette."""
    L = reader.lines(rec.ir_frame_of_vis(k))
    if L is None or not len(L["row"]) or not np.isfinite(depth_m):
        return None
    seg = np.repeat(np.arange(len(L["start"]) - 1), np.diff(L["start"]))
    pix = ~np.isfinite(L["alpha"])[seg]
    ev, _ = project_lines_to_vis(L["row"][pix].astype(np.float64), L["col_px"][pix],
                                 np.full(int(pix.sum()), depth_m), rec.rig)
    return ev


def _pool(frames: list[dict]) -> dict:
    return {k: np.stack([f[k] for f in frames]) for k in frames[0]}


def main_from_out(args) -> int:
    """The ``--from-out`` mode: the VIS stage on a reconstruction's real lines (module doc)."""
    from irdepth.evaluate import line_depth_metrics
    from irdepth.output import ReconstructionReader

    if args.rec is None:
        raise SystemExit("--from-out needs --rec REC (the recording it came from)")
    reader = ReconstructionReader(args.from_out)
    reader._ir_set = set(reader.ir_frames)
    rec = Recording(args.rec)
    rig = rec.rig
    fx = rig.vis_camera.fx_px
    model = vis_background(rec.background_vis())
    kw = json.loads(args.densify_kw) if args.densify_kw else {}
    methods = list(DENSIFY_METHODS) if args.methods is None else args.methods.split(",")
    planes = None
    if args.candidates == "out":
        planes = plane_lattice(reader)
    elif args.candidates == "truth":
        vp = rec.gt_vplanes()
        planes = {p: vp["alpha"][vp["polarity"] == p] for p in (1, -1)}
    ir_err = {"z": [], "zt": []}
    vis_err = {"z": [], "zt": [], "kept": []}
    cand_err = {"z": [], "zt": []}
    sil = []
    dense: dict = {w: {m: [] for m in methods} for w in ("gt_mask", "est_mask")}
    own = []
    ms: dict = {m: [] for m in methods}
    n_vis = rec.n_vis if args.max_frames is None else min(rec.n_vis, args.max_frames)
    for k in range(n_vis):
        got = real_lines(reader, rec, k)
        if got is None:
            continue
        rows, cols, z, conf = got
        i = rec.ir_frame_of_vis(k)
        zt_ir = rec.gt_ir_depth_m(i)
        fg_ir = rec.gt_ir_mask(i)
        r, c = rows.astype(np.int64), cols.astype(np.int64)
        on = fg_ir[r, c] & (zt_ir[r, c] > 0)
        ir_err["z"].append(z[on])
        ir_err["zt"].append(zt_ir[r, c][on])
        rgb = rec.vis_frame(k)
        zt, mt = rec.gt_vis_depth_m(k), rec.gt_vis_mask(k)
        sp, spc = project_lines_to_vis(rows, cols, z, rig, confidence=conf)
        fkw = dict(kw)
        if planes is not None:
            fkw["candidates"] = real_candidates(reader, rec, k, planes)
        extra = real_unidentified(reader, rec, k, float(np.median(z))) if args.evidence else None
        vmask = vis_silhouette(rgb, model, sparse_depth_m=sp, extra_evidence=extra)
        sil.append(mask_metrics(vmask, mt))
        # The samples the dense stage keeps (in the true mask), against the truth
        _, det = densify(sp, mt, rgb=rgb, confidence=spc, focal_px=fx, return_details=True,
                         **fkw)
        has = (sp > 0) & mt & (zt > 0)
        vis_err["z"].append(sp[has])
        vis_err["zt"].append(zt[has])
        vis_err["kept"].append(det["samples"][has] > 0)
        added = (sp <= 0) & (det["samples"] > 0) & mt & (zt > 0)
        cand_err["z"].append(det["samples"][added])
        cand_err["zt"].append(zt[added])
        for m in methods:
            for which, mask in (("gt_mask", mt), ("est_mask", vmask)):
                t0 = time.perf_counter()
                d = densify(sp, mask, method=m, rgb=rgb, confidence=spc, focal_px=fx, **fkw)
                if which == "est_mask":
                    ms[m].append(1e3 * (time.perf_counter() - t0))
                dense[which][m].append(dict(d=d.astype(np.float32), zt=zt.astype(np.float32),
                                            mt=mt))
        if k in reader.depth_frames:
            own.append(dict(d=reader.depth_m(k).astype(np.float32), zt=zt.astype(np.float32),
                            mt=mt))
    if not sil:
        raise SystemExit(f"{args.from_out}: no IR frame of a VIS frame was reconstructed")
    cat = {k: np.concatenate(v) for k, v in vis_err.items()}
    kept = cat["kept"]
    bad = np.abs(cat["z"] - cat["zt"]) > 0.05
    ir_m = line_depth_metrics(np.concatenate(ir_err["z"]), np.concatenate(ir_err["zt"]),
                              np.ones(sum(len(a) for a in ir_err["z"]), bool))
    summary: dict = dict(
        mode="from_out", out=str(args.from_out), recording=str(args.rec),
        vis_frames=len(sil), densify_kw=kw,
        ir_lines=dict(gross_fraction=ir_m["gross_fraction"],
                      median_abs_error_m=ir_m["median_abs_error_m"], n=ir_m["n_identified"]),
        sparse_vis=dict(n=int(len(bad)), gross_fraction=float(bad.mean()),
                        gross_removed=float((~kept[bad]).mean()) if bad.any() else float("nan"),
                        good_removed=float((~kept[~bad]).mean()) if (~bad).any() else float("nan"),
                        gross_fraction_kept=float(bad[kept].mean()) if kept.any() else float("nan")),
        candidates=dict(source=args.candidates, n_added=int(sum(len(a) for a in cand_err["z"])),
                        gross_fraction=float(np.mean(np.abs(np.concatenate(cand_err["z"]) -
                                                            np.concatenate(cand_err["zt"])) > 0.05))
                        if sum(len(a) for a in cand_err["z"]) else float("nan")),
        silhouette={k: float(np.mean([s_[k] for s_ in sil])) for k in ("iou", "recall", "precision")},
    )
    for which in ("gt_mask", "est_mask"):
        summary[which] = {}
        for m, fr in dense[which].items():
            p = _pool(fr)
            summary[which][m] = dense_metrics(p["d"], p["zt"], p["mt"])
            if which == "est_mask":
                summary[which][m]["ms"] = float(np.mean(ms[m]))
    if own:
        p = _pool(own)
        summary["reconstruction_depth"] = dense_metrics(p["d"], p["zt"], p["mt"])
    s = summary
    print(f"{s['out']}: {s['vis_frames']} VIS frames, real lines, densify kw {kw}")
    print(f"IR line pixels on the true fg: gross (> 5 cm) {s['ir_lines']['gross_fraction']:.4f}, "
          f"median {100 * s['ir_lines']['median_abs_error_m']:.2f} cm, n {s['ir_lines']['n']}")
    v = s["sparse_vis"]
    print(f"projected samples on the true VIS fg: gross {v['gross_fraction']:.4f}; filter removes "
          f"{v['gross_removed']:.3f} of the gross, {v['good_removed']:.3f} of the good; gross "
          f"left {v['gross_fraction_kept']:.4f}")
    ca = s["candidates"]
    if ca["source"] != "none":
        print(f"unidentified segments resolved ({ca['source']} planes): {ca['n_added']} samples "
              f"added, gross {ca['gross_fraction']:.4f}")
    si = s["silhouette"]
    print(f"silhouette IoU {si['iou']:.4f} recall {si['recall']:.4f} precision {si['precision']:.4f}")
    _print_densify(s, width=36, worst=False)
    if "reconstruction_depth" in s:
        r = s["reconstruction_depth"]
        print(f"  OUT/depth (as reconstructed)          {r['coverage']:.4f}  {r['spill']:.4f}  "
              f"{100 * r['median_abs_error_m']:6.2f}    {100 * r['p90_abs_error_m']:6.2f}")
    print(json.dumps(summary))
    return 0


def _fmt(d: dict, keys) -> str:
    return "  ".join(f"{k} {d[k]:.4f}" for k in keys)


def _print_densify(s: dict, *, width: int, worst: bool) -> None:
    """The interpolators' table, in the true mask and in the estimated silhouette."""
    for which, title in (("gt_mask", "densify in the true mask"),
                         ("est_mask", "densify in the estimated silhouette")):
        print(f"{title:{width}s}  coverage  spill   median cm  p90 cm{' (worst)' if worst else '    '}   ms")
        for m, r in s[which].items():
            star = "*" if m == DEFAULT_METHOD else " "
            p90 = f"{100 * r['p90_abs_error_m']:6.2f}"
            if worst:
                p90 += f" ({100 * r['p90_abs_error_m_max']:5.2f})"
            ms = f"   {r['ms']:6.1f}" if "ms" in r else ""
            print(f"  {m:10s}{star}{' ' * (width - 11)}{r['coverage']:.4f}  {r['spill']:.4f}  "
                  f"{100 * r['median_abs_error_m']:6.2f}    {p90}{ms}")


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
    ap.add_argument("--from-out", type=Path, metavar="OUT",
                    help="use the real lines of this reconstruction of --rec (see above)")
    ap.add_argument("--densify-kw", help="(--from-out) JSON of extra densify keywords")
    ap.add_argument("--methods", help="(--from-out) comma-separated interpolators (default all)")
    ap.add_argument("--max-frames", type=int, help="(--from-out) only the first VIS frames")
    ap.add_argument("--no-evidence", dest="evidence", action="store_false",
                    help="(--from-out) do not give the silhouette the unidentified lines")
    ap.add_argument("--candidates", choices=("none", "out", "truth"), default="out",
                    help="(--from-out) resolve unidentified segments against the planes of the "
                         "reconstruction (out), of the truth, or not (none)")
    args = ap.parse_args(argv)
    if args.from_out is not None:
        return main_from_out(args)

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
        shadow = rec.gt_extra_mask("vis_shadow", k)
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
    _print_densify(s, width=26, worst=True)
    print(json.dumps(summary))
    if tmp is not None:
        tmp.cleanup()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
