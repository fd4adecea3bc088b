"""Benchmark of the IR-frame features: H-line, IR silhouette, V-lines (a script, not a test).

Simulates a capture (or reads one with ``--rec``), runs the three stages on every IR frame as
the offline pipeline does (each frame's H-line cleaned with its previous and next frame), and
prints milliseconds per frame for each stage — wall clock and the calling thread's CPU time
(OpenCV limited to ``--cv-threads`` threads, 1 by default, so that the CPU time is all the
work and does not depend on other processes' load) — and the figures against ground truth:

* H-line: recall of true laser columns within 1 px, false found columns, median error (and
  ``hline_3px``: the same at 3 px, where "false" is a band found where the laser is not) — with
  the response XOR (the default), the mask XOR (the paper's), and no XOR step; and
  ``hline_geometric_1px`` / ``_3px``: found columns with no crossing of the laser plane with a
  continuous surface within 1 (3) px, lit or not (``evaluate.hline_geometric_metrics``: the
  first figure less what the truth's laser-shadow mask and first-crossing rule count as false);
* V-lines: recall of true stripe-edge pixels on the foreground within 0.5 px (all of them, and
  those at least 3 px from the subject's outline), median sub-pixel error, precision (found
  pixels with no true edge of any plane within 0.5 px, ``evaluate.vline_precision_metrics``:
  all of them, and those on the true foreground), the same on
  fronto-parallel foreground surfaces (the ``planes`` scene's board), segments that join
  foreground and background, and *impure* segments (``evaluate.vline_purity_metrics``: more
  than 10 % of their pixels not on the true stripe edge that most of them follow — the pixels a
  single plane per segment gets wrong): all of them, the *mixed* ones (that do follow a true
  edge for most of their pixels; ``mixed_off_pixel_fraction`` is the share of all segment
  pixels that such segments get wrong) and, apart, those on no stripe edge at all — for the
  segments as detected and as linked (``split=False, min_relative_strength=0,
  min_pattern_support=0``, not timed);
* silhouette: recall / precision / IoU of the true foreground, and the part of the silhouette
  that is not the subject (cast shadow, and the rest).

The last line printed is one JSON object with everything.

    python bench/bench_features.py --scene walk --frames 30
    python bench/bench_features.py --scene walk --frames 30 --waveform sawtooth --sx -0.45
    python bench/bench_features.py --rec REC
    python bench/bench_features.py --scene walk --frames 30 --envelope-guard-rule any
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

from irdepth import evaluate as ev
from irdepth.hline import hline_candidates, locate_hline
from irdepth.recording import Recording
from irdepth.silhouette import background_model, ir_silhouette
from irdepth.vlines import detect_vlines


def run(rec_path: Path, *, live: bool = False, vline_kw: dict | None = None) -> dict:
    rec = Recording(rec_path)
    vkw = dict(vline_kw or {})   # extra detect_vlines keywords (e.g. envelope_guard_rule)
    rig = rec.rig
    n = rec.n_ir
    H, W = rig.ir_camera.shape
    rays = rig.ir_camera.ray_grid()
    betas = rec.gt_hplane()
    vp = rec.gt_vplanes()
    t = dict(read=0.0, background=0.0, hline_candidates=0.0, hline_locate=0.0, silhouette=0.0,
             vlines=0.0)
    cpu = dict(hline_candidates=0.0, hline_locate=0.0, silhouette=0.0, vlines=0.0)

    # Warm-up: load (or compile) the compiled kernels of every stage before anything is timed.
    warm = np.zeros((64, 48), np.uint8)
    warm[:, 16:32] = 120
    seq = []
    for k in range(3):  # a band moving down and a block moving right
        f = warm.copy()
        f[10 + 15 * k:18 + 15 * k] += 60
        f[40:50, 5 + 4 * k:15 + 4 * k] = 200
        seq.append(f)
    wc = [hline_candidates(f) for f in seq]
    wh = locate_hline(wc[1][1], wc[1][0], prev_response=wc[0][1], next_response=wc[2][1])
    locate_hline(wc[1][1], wc[1][0])
    ws = ir_silhouette(warm, warm, hline=wh)
    detect_vlines(warm, ws | True, hline=wh)

    t0 = time.perf_counter()
    frames = [rec.ir_frame(i) for i in range(n)]
    t["read"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    bg = background_model(rec.background_ir())
    t["background"] = time.perf_counter() - t0

    cands = []
    for f in frames:
        t0, c0 = time.perf_counter(), time.thread_time()
        cands.append(hline_candidates(f))
        t["hline_candidates"] += time.perf_counter() - t0
        cpu["hline_candidates"] += time.thread_time() - c0

    acc = {k: [] for k in ("h_found", "h_found_mask", "h_found_none", "h_true", "h_cross_rows",
                           "h_cross_cols")}
    vf, vt, vt_in, vt_flat = ([], [], []), ([], [], []), ([], [], []), ([], [], [])
    mixed = dict(n_segments=0, n_mixed=0)
    pkeys = ("n_segments", "n_pixels", "n_impure", "impure_pixels", "off_pixels", "n_no_edge",
             "no_edge_pixels")
    purity = {"vline_purity": dict.fromkeys(pkeys, 0),
              "vline_purity_unsplit": dict.fromkeys(pkeys, 0)}
    vf0 = ([], [], [])
    vall, vf_fg = ([], [], []), ([], [], [])  # all true edge pixels; found pixels on the subject
    sil, sil_true, sil_lit = [], [], []
    n_seg = 0
    for i in range(n):
        # Offline: previous and next frame; live: the two previous frames.
        nb = [j for j in ((i - 1, i - 2) if live else (i - 1, i + 1)) if 0 <= j < n]
        if not live and len(nb) < 2:
            nb = [j for j in (i - 1, i + 1, i + 2, i - 2) if 0 <= j < n][:2]
        resp, mask = cands[i][1], cands[i][0]
        t0, c0 = time.perf_counter(), time.thread_time()
        h = locate_hline(resp, mask, prev_response=cands[nb[0]][1] if nb else None,
                         next_response=cands[nb[1]][1] if len(nb) > 1 else None)
        t["hline_locate"] += time.perf_counter() - t0
        cpu["hline_locate"] += time.thread_time() - c0
        h_mask = locate_hline(resp, mask, *[cands[j][0] for j in nb])
        h_none = locate_hline(resp, mask)

        t0, c0 = time.perf_counter(), time.thread_time()
        s = ir_silhouette(frames[i], bg, hline=h)
        t["silhouette"] += time.perf_counter() - t0
        cpu["silhouette"] += time.thread_time() - c0
        t0, c0 = time.perf_counter(), time.thread_time()
        v = detect_vlines(frames[i], s, hline=h, **vkw)
        t["vlines"] += time.perf_counter() - t0
        cpu["vlines"] += time.thread_time() - c0
        n_seg += v.n_segments

        if betas is None or vp is None:
            continue
        z = rec.gt_ir_depth_m(i)
        fg = rec.gt_ir_mask(i)
        laser = rec.gt_extra_mask("ir_laser", i, required=False)
        lit = rec.gt_extra_mask("ir_stripe_lit", i, required=False)
        acc["h_true"].append(ev.true_hline_rows(z, rays, rig.my_m, float(betas[i]), laser))
        xr, xc = ev.true_hline_crossings(z, rays, rig.my_m, float(betas[i]))
        acc["h_cross_rows"].append(xr)
        acc["h_cross_cols"].append(xc + (len(acc["h_true"]) - 1) * W)
        acc["h_found"].append(h.row_px)
        acc["h_found_mask"].append(h_mask.row_px)
        acc["h_found_none"].append(h_none.row_px)

        tr, tc, ta, tp, on = ev.true_vedges(z, rays, rig.sx_m, vp["alpha"], vp["polarity"], lit,
                                            mask=fg)
        v0 = detect_vlines(frames[i], s, hline=h, **dict(vkw, split=False,  # as linked
                           min_relative_strength=0.0, min_pattern_support=0.0))  # (not timed)
        for name, vv in (("vline_purity", v), ("vline_purity_unsplit", v0)):
            pm = ev.vline_purity_metrics(vv.row, vv.col_px, vv.start, vv.polarity, tr, tc, tp, ta)
            for k in pkeys:
                purity[name][k] += pm[k]
        for a, b in zip(vf0, (v0.row + i * (H + 1), v0.col_px,
                              v0.polarity[v0.segment_of_pixel])):
            a.append(b)
        off = i * (H + 1)  # rows of different frames must not match
        vfp = v.polarity[v.segment_of_pixel]
        on_f = fg[v.row, np.clip(np.rint(v.col_px).astype(int), 0, W - 1)]
        for lst, arrs in ((vall, (tr + off, tc, tp)),
                          (vf_fg, (v.row[on_f] + off, v.col_px[on_f], vfp[on_f]))):
            for a, b in zip(lst, arrs):
                a.append(b)
        tr, tc, tp = tr[on], tc[on], tp[on]
        for lst, arrs in ((vf, (v.row + off, v.col_px, v.polarity[v.segment_of_pixel])),
                          (vt, (tr + off, tc, tp))):
            for a, b in zip(lst, arrs):
                a.append(b)
        tci = np.clip(np.rint(tc).astype(int), 0, W - 1)
        interior = cv2.erode(fg.astype(np.uint8), np.ones((1, 7), np.uint8)) > 0
        flat = fg & (np.abs(np.diff(z, axis=1, append=z[:, -1:])) < 1e-4) & \
            (np.abs(np.diff(z, axis=0, append=z[-1:])) < 1e-4) & (z > 0)
        for lst, sel in ((vt_in, interior[tr, tci]), (vt_flat, flat[tr, tci])):
            for a, b in zip(lst, (tr + off, tc, tp)):
                a.append(b[sel])
        mm = ev.vline_mixing_metrics(v.row, v.col_px, v.start, fg)
        mixed["n_segments"] += mm["n_segments"]
        mixed["n_mixed"] += mm["n_mixed"]
        sil.append(s)
        sil_true.append(fg)
        sil_lit.append(lit if lit is not None else np.ones_like(fg))

    out: dict = dict(recording=str(rec_path), n_frames=n, width=W, height=H,
                     mode="live" if live else "offline",
                     ms_per_frame={k: round(1e3 * v / n, 2) for k, v in t.items()
                                   if k != "background"},
                     background_ms=round(1e3 * t["background"], 2),
                     vline_segments_per_frame=round(n_seg / n, 1))
    out["ms_per_frame"]["features_total"] = round(sum(
        out["ms_per_frame"][k] for k in ("hline_candidates", "hline_locate", "silhouette",
                                         "vlines")), 2)
    out["cpu_ms_per_frame"] = {k: round(1e3 * v / n, 2) for k, v in cpu.items()}
    out["cpu_ms_per_frame"]["features_total"] = round(1e3 * sum(cpu.values()) / n, 2)
    if acc["h_true"]:
        T = np.concatenate(acc["h_true"])
        for key, name in (("h_found", "hline"), ("h_found_mask", "hline_mask_xor"),
                          ("h_found_none", "hline_no_xor")):
            out[name] = ev.hline_metrics(np.concatenate(acc[key]), T)
        # "Found where the laser is not": no true line within 3 px (the 1 px figure above also
        # counts a band found 1–3 px off, mostly cut by the subject's outline, as false).
        out["hline_3px"] = ev.hline_metrics(np.concatenate(acc["h_found"]), T, tol_px=3.0)
        # False against the geometry alone (any crossing of the plane with a continuous
        # surface in the column, lit or at the edge of the laser's shadow): the part of the
        # false figures above that is the truth's (evaluate.hline_geometric_metrics).
        xr, xc = np.concatenate(acc["h_cross_rows"]), np.concatenate(acc["h_cross_cols"])
        for tol in (1.0, 3.0):
            out[f"hline_geometric_{tol:g}px"] = ev.hline_geometric_metrics(
                np.concatenate(acc["h_found"]), xr, xc, tol_px=tol)
        cat = [np.concatenate(x) for x in vf]
        for name, tru in (("vlines", vt), ("vlines_interior", vt_in), ("vlines_flat", vt_flat)):
            tt = [np.concatenate(x) for x in tru]
            out[name] = ev.vline_metrics(*cat, *tt) if len(tt[0]) else None
        # Precision: found pixels with no true edge (any plane, foreground or background) within
        # 0.5 px — all of them, and those on the true foreground.
        ta_ = [np.concatenate(x) for x in vall]
        out["vline_precision"] = ev.vline_precision_metrics(*cat, *ta_)
        out["vline_precision_fg"] = ev.vline_precision_metrics(
            *[np.concatenate(x) for x in vf_fg], *ta_)
        out["vline_mixing"] = dict(mixed, mixed_fraction=mixed["n_mixed"] /
                                   max(mixed["n_segments"], 1))
        out["vlines_unsplit"] = ev.vline_metrics(*[np.concatenate(x) for x in vf0],
                                                 *[np.concatenate(x) for x in vt])
        for name, pu in purity.items():
            npx = max(pu["n_pixels"], 1)
            # "mixed": impure segments that do follow a true edge for most of their pixels
            out[name] = dict(pu, n_mixed=pu["n_impure"] - pu["n_no_edge"],
                             impure_pixel_fraction=pu["impure_pixels"] / npx,
                             mixed_pixel_fraction=(pu["impure_pixels"] - pu["no_edge_pixels"])
                             / npx,
                             off_pixel_fraction=pu["off_pixels"] / npx,
                             mixed_off_pixel_fraction=(pu["off_pixels"] - pu["no_edge_pixels"])
                             / npx,
                             no_edge_pixel_fraction=pu["no_edge_pixels"] / npx)
        S, Tm, L = np.stack(sil), np.stack(sil_true), np.stack(sil_lit)
        out["silhouette"] = dict(ev.mask_metrics(S, Tm), **ev.silhouette_shadow_metrics(S, Tm, L))
    return out


def _fmt(d: dict | None, keys: tuple[str, ...]) -> str:
    if d is None:
        return "n/a"
    return "  ".join(f"{k} {d[k]:.4f}" if isinstance(d[k], float) else f"{k} {d[k]}"
                     for k in keys if k in d)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rec", type=Path, help="read this recording instead of simulating")
    ap.add_argument("--scene", default="walk", help="simulator scene (walk, objects, planes, "
                                                     "occlude)")
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--sx", type=float, default=None,
                    help="stripe light baseline Sx in metres (negative: light on the left)")
    ap.add_argument("--waveform", default="triangle", choices=["triangle", "sawtooth", "sine"],
                    help="laser sweep waveform")
    ap.add_argument("--live", action="store_true",
                    help="clean the H-line with the two previous frames (causal) instead of the "
                         "previous and the next")
    ap.add_argument("--keep", type=Path, help="where to keep the simulated recording")
    ap.add_argument("--envelope-guard-rule", default="all", choices=["all", "any"],
                    help="detect_vlines' envelope_guard_rule (default all)")
    ap.add_argument("--cv-threads", type=int, default=1,
                    help="OpenCV threads (default 1: the CPU time then counts all the work)")
    a = ap.parse_args(argv)
    cv2.setNumThreads(a.cv_threads)
    vkw = dict(envelope_guard_rule=a.envelope_guard_rule)

    if a.rec is not None:
        res = run(a.rec, live=a.live, vline_kw=vkw)
    else:
        import dataclasses

        from irdepth.rig import default_rig
        from irdepth.sim.render import SimParams
        from irdepth.sim.simulate import simulate

        rig = default_rig(a.width, a.height)
        if a.sx is not None:
            rig = rig.replace(stripe_light=dataclasses.replace(rig.stripe_light,
                                                               position_m=(a.sx, 0.0, 0.0)))
        params = dataclasses.replace(SimParams(), waveform=a.waveform)

        with tempfile.TemporaryDirectory() as tmp:
            path = a.keep or Path(tmp) / "rec"
            t0 = time.perf_counter()
            simulate(path, scene=a.scene, n_frames=a.frames, rig=rig, params=params,
                     seed=a.seed, overwrite=True)
            print(f"simulated {a.scene} {a.width}×{a.height}, {a.frames} frames in "
                  f"{time.perf_counter() - t0:.1f} s", file=sys.stderr)
            res = run(path, live=a.live, vline_kw=vkw)
            res["scene"] = a.scene

    print("ms per frame (wall): " + "  ".join(f"{k} {v}" for k, v in res["ms_per_frame"].items()))
    print("ms per frame (CPU):  " + "  ".join(f"{k} {v}"
                                              for k, v in res["cpu_ms_per_frame"].items()))
    hk = ("recall", "false_fraction", "median_error_px", "n_true", "n_found")
    for name in ("hline", "hline_3px", "hline_mask_xor", "hline_no_xor"):
        if name in res:
            print(f"{name:16s} {_fmt(res[name], hk)}")
    for name in ("hline_geometric_1px", "hline_geometric_3px"):
        if name in res:
            print(f"{name:16s} {_fmt(res[name], ('false_fraction', 'n_false', 'n_found'))}")
    vk = ("recall", "median_error_px", "n_true")
    for name in ("vlines", "vlines_unsplit", "vlines_interior", "vlines_flat"):
        if name in res:
            print(f"{name:16s} {_fmt(res[name], vk)}")
    for name in ("vline_precision", "vline_precision_fg"):
        if name in res:
            print(f"{name:16s} {_fmt(res[name], ('false_fraction', 'n_false', 'n_found'))}")
    if "vline_mixing" in res:
        print(f"{'vline_mixing':16s} {_fmt(res['vline_mixing'], ('n_segments', 'n_mixed'))}")
        pk = ("n_segments", "n_impure", "impure_pixel_fraction", "n_mixed",
              "mixed_pixel_fraction", "mixed_off_pixel_fraction", "n_no_edge",
              "no_edge_pixel_fraction")
        for name in ("vline_purity_unsplit", "vline_purity"):
            print(f"{name:16s} {_fmt(res[name], pk)}")
        sk = ("recall", "precision", "iou", "shadow_fraction", "other_fraction")
        print(f"{'silhouette':16s} {_fmt(res['silhouette'], sk)}")
    print(json.dumps(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
