"""Benchmark of V-line identification and line depth (irdepth.identify, irdepth.hplane).

Simulates (or reuses) the scenes, extracts features once per scene — oracle features from the
ground truth (irdepth.sim.oracle) and the real detectors' (hline, silhouette, vlines) — and runs
the identification in every variant: the paper's methods added in order, each switched off in
turn, with the plane catalogue, with sweep prediction, both (with and without learning the
catalogue from the background frames first), causal and with a short lag. Prints one table per
feature source and, last, one JSON line with every figure.

Figures (irdepth.evaluate.line_depth_metrics on the foreground line pixels, foreground =
gt/ir_mask at the pixel, true depth = gt/ir_depth at the pixel):
  ident    identified fraction of foreground line pixels       goal ≥ 0.95 offline, ≥ 0.85 causal
  gross    identified pixels with |z − z_true| > 5 cm           goal ≤ 0.005
  g_off    gross among the identified pixels more than 2 px from a true depth
           discontinuity (evaluate.depth_edge_mask, line_depth_split)
  g_at     share of the gross pixels that lie within 2 px of one (occluding contours,
           the subject's outline: a pixel there sees two surfaces)
  rel      median |z − z_true| / z_true                         goal ≤ 0.003
  h_rel    H-line: median relative depth error on the foreground H-line pixels
  h_cov    H-line: fraction of foreground H-line pixels with a depth (β known)
  beta_px  median |β − β_true|·fy over frames with β (measured or predicted)
  ms       identification time per frame

Usage:
  python bench/bench_identify.py                       # objects, walk, occlude at 640×480, 4 s
  python bench/bench_identify.py --width 320 --height 240 --seconds 2 --scenes objects
  python bench/bench_identify.py --features oracle     # oracle features only
  python bench/bench_identify.py --noise 0.2           # oracle features with row/column noise
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from irdepth.evaluate import depth_edge_mask, line_depth_metrics, line_depth_split, line_pixel_truth
from irdepth.hplane import hline_depth_m
from irdepth.identify import IdentifyConfig, frame_counts, identify_sequence, line_depth_m
from irdepth.pipeline import recording_background_lines, recording_features
from irdepth.recording import Recording
from irdepth.rig import default_rig
from irdepth.sim.oracle import OracleNoise, oracle_frame
from irdepth.types import METHOD_NAMES

PLAIN = dict(catalogue=False, sweep_prediction=False, learn_background=False)
VARIANTS = [
    ("intra", dict(PLAIN, inter=False, counting=False, inter_again=False)),
    ("+inter", dict(PLAIN, counting=False, inter_again=False)),
    ("+counting", dict(PLAIN, inter_again=False)),
    ("paper (+inter again)", dict(PLAIN)),
    ("paper - intra", dict(PLAIN, intra=False)),
    ("paper - inter", dict(PLAIN, inter=False)),
    ("paper - counting", dict(PLAIN, counting=False)),
    ("paper - inter again", dict(PLAIN, inter_again=False)),
    ("paper + catalogue", dict(PLAIN, catalogue=True)),
    ("paper + catalogue, no lattice", dict(PLAIN, catalogue=True, cat_lattice=False)),
    ("paper + sweep prediction", dict(PLAIN, sweep_prediction=True)),
    ("full (catalogue + sweep)", dict()),
    ("full, no background", dict(learn_background=False)),
    ("full causal", dict(causal=True)),
    ("full causal, no background", dict(causal=True, learn_background=False)),
    # Live with a short delay: the frame is final `lag_frames` frames later (the offline
    # features need one frame more, for the H-line's XOR with the next frame).
    ("full lag 1", dict(lag_frames=1)),
    ("full lag 2", dict(lag_frames=2)),
    ("full lag 4", dict(lag_frames=4)),
]


def ensure_recording(path: Path, scene: str, width: int, height: int, seconds: float,
                     seed: int) -> Recording:
    if not (path / "rig.toml").is_file():
        from irdepth.sim.simulate import simulate

        print(f"simulating {scene} {width}x{height} {seconds} s -> {path}", file=sys.stderr)
        simulate(path, scene=scene, seconds=seconds, rig=default_rig(width, height), seed=seed,
                 overwrite=True)
    return Recording(path)


def oracle_features(rec: Recording, noise: OracleNoise) -> list:
    vp, bt = rec.gt_vplanes(), rec.gt_hplane()
    return [(i,) + oracle_frame(rec, i, noise=noise, vplanes=vp, betas=bt) for i in range(rec.n_ir)]


class Truth:
    """Per-frame truth, read once."""

    def __init__(self, rec: Recording):
        self.depth = [rec.gt_ir_depth_m(i) for i in range(rec.n_ir)]
        self.mask = [rec.gt_ir_mask(i) for i in range(rec.n_ir)]
        self.beta = rec.gt_hplane()
        self.edge = [depth_edge_mask(d) for d in self.depth]


def evaluate(results, truth: Truth, rig) -> dict:
    H = rig.ir_camera.height_px
    z_all, zt_all, id_all, e_all = [], [], [], []
    hz, hzt, hid = [], [], []
    beta_err, beta_pred_err, n_beta, n_pred = [], [], 0, 0
    by = {k: 0 for k in METHOD_NAMES.values()}
    for fl in results:
        d, m = truth.depth[fl.index], truth.mask[fl.index]
        vl = fl.vlines
        z = line_depth_m(vl, fl.alpha, rig)
        fg, zt = line_pixel_truth(vl.row, vl.col_px, d, m)
        z_all.append(z[fg])
        zt_all.append(zt)
        id_all.append(np.isfinite(z[fg]))
        e_all.append(line_pixel_truth(vl.row, vl.col_px, truth.edge[fl.index], m)[1])
        seg = vl.segment_of_pixel
        for k, name in METHOD_NAMES.items():
            by[name] += int(((fl.method[seg] == k) & fg).sum())
        # H-line on the foreground
        cols = np.flatnonzero(np.isfinite(fl.hline.row_px))
        rows = np.clip(np.round(fl.hline.row_px[cols]).astype(np.int64), 0, H - 1)
        on = m[rows, cols]
        zh = hline_depth_m(fl.hline, fl.beta, rig)[cols]
        hz.append(zh[on])
        hzt.append(d[rows, cols][on])
        hid.append(np.isfinite(zh[on]))
        if np.isfinite(fl.beta) and np.isfinite(truth.beta[fl.index]):
            e = abs(fl.beta - truth.beta[fl.index]) * rig.ir_camera.fy_px
            (beta_pred_err if fl.beta_predicted else beta_err).append(e)
            n_beta += 1
            n_pred += int(fl.beta_predicted)
    lm = line_depth_metrics(np.concatenate(z_all), np.concatenate(zt_all), np.concatenate(id_all))
    sp = line_depth_split(np.concatenate(z_all), np.concatenate(zt_all), np.concatenate(e_all))
    hm = line_depth_metrics(np.concatenate(hz), np.concatenate(hzt), np.concatenate(hid))
    return dict(
        ident=lm["identified_fraction"], gross=lm["gross_fraction"], rel=lm["median_rel_error"],
        n_px=lm["n_pixels"], gross_off_edge=sp["gross_off_edge"], edge_share=sp["edge_share"],
        gross_edge_share=sp["gross_edge_share"], h_rel=hm["median_rel_error"], h_gross=hm["gross_fraction"],
        h_cov=hm["identified_fraction"],
        beta_px=float(np.median(beta_err + beta_pred_err)) if beta_err or beta_pred_err else float("nan"),
        beta_pred_px=float(np.median(beta_pred_err)) if beta_pred_err else float("nan"),
        beta_pred_p95_px=float(np.percentile(beta_pred_err, 95)) if beta_pred_err else float("nan"),
        frames_beta=n_beta, frames_beta_predicted=n_pred, pixels_by_method=by)


def run(features, rig, truth, kw, background=()) -> dict:
    cfg = IdentifyConfig(**kw)
    t0 = time.perf_counter()
    res = identify_sequence(rig, features, cfg, background=background)
    dt = time.perf_counter() - t0
    out = evaluate(res, truth, rig)
    out["ms"] = 1000.0 * dt / max(len(res), 1)
    tot = {}
    for fl in res:
        for k, v in frame_counts(fl)["rejected"].items():
            tot[k] = tot.get(k, 0) + v
    out["rejected"] = tot
    return out


def table(title: str, rows: list[tuple[str, dict]]) -> str:
    head = (f"{'variant':<31} {'ident':>6} {'gross':>7} {'g_off':>7} {'g_at':>5} {'rel':>7} "
            f"{'h_rel':>7} {'h_cov':>6} {'beta_px':>7} {'ms':>6}")
    lines = [title, head, "-" * len(head)]
    for name, r in rows:
        lines.append(f"{name:<31} {r['ident']:6.3f} {r['gross']:7.4f} {r['gross_off_edge']:7.4f} "
                     f"{r['gross_edge_share']:5.2f} {r['rel']:7.4f} "
                     f"{r['h_rel']:7.4f} {r['h_cov']:6.3f} {r['beta_px']:7.3f} {r['ms']:6.1f}")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenes", default="objects,walk,occlude")
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--seconds", type=float, default=4.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--cache", default="/tmp/irdepth-bench-identify", help="where recordings are kept")
    ap.add_argument("--features", default="oracle,real", help="oracle, real or both")
    ap.add_argument("--noise", type=float, default=0.0,
                    help="oracle noise: row and column sigma in px (and 5%% drop-outs if > 0)")
    ap.add_argument("--variants", default=None, help="comma-separated subset of variant names")
    args = ap.parse_args(argv)

    variants = VARIANTS
    if args.variants:
        want = [v.strip() for v in args.variants.split(",")]
        variants = [v for v in VARIANTS if v[0] in want]
    noise = OracleNoise(row_sigma_px=args.noise, col_sigma_px=args.noise,
                        hline_drop=0.05 if args.noise > 0 else 0.0,
                        vline_drop=0.05 if args.noise > 0 else 0.0)
    everything = {}
    for scene in [s.strip() for s in args.scenes.split(",") if s.strip()]:
        path = Path(args.cache) / f"{scene}_{args.width}x{args.height}_{args.seconds:g}s_seed{args.seed}"
        rec = ensure_recording(path, scene, args.width, args.height, args.seconds, args.seed)
        truth = Truth(rec)
        for source in [s.strip() for s in args.features.split(",") if s.strip()]:
            if source == "oracle":
                feats = oracle_features(rec, noise)
            elif source == "real":
                feats = recording_features(rec)
            else:
                raise SystemExit(f"--features: unknown source {source!r}")
            # The background frames' lines (for learn_background) come from the real detectors:
            # the oracle has no background features, so its variants learn from none.
            bg = recording_background_lines(rec) if source == "real" else ()
            rows = []
            for name, kw in variants:
                if source != "real" and "no background" in name:
                    continue  # the oracle learns from no background: the row would repeat
                if source == "real" and kw.get("causal"):
                    f_use = recording_features(rec, live=True)
                else:
                    f_use = feats
                rows.append((name, run(f_use, rec.rig, truth, kw, bg)))
            title = f"\n{scene} {args.width}x{args.height}, {rec.n_ir} frames, {source} features"
            if source == "oracle" and args.noise > 0:
                title += f" (noise {args.noise} px, 5% drop-outs)"
            print(table(title, rows), flush=True)
            everything[f"{scene}/{source}"] = {n: r for n, r in rows}
    print(json.dumps(dict(benchmark="identify", width=args.width, height=args.height,
                          seconds=args.seconds, results=everything), default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
