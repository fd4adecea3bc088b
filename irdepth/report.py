"""The visual evaluation report: ``metrics.json``, PNG figures and a self-contained ``report.html``.

The figures (matplotlib, Agg backend, so no screen is needed):

* ``dense_curves.png``   per VIS frame coverage, spill, median and p90 |z − z_true|;
* ``lines_curves.png``   per IR frame identified fraction and gross errors, and identification by
                         method over time (from ``summary.json``);
* ``hline.png``          H-line recall, β error (in pixels) and H-line depth error per IR frame;
* ``error_hist.png``     histogram of the dense depth error;
* ``frame_NNNNNN.png``   colour | estimated depth | true depth | error, for a few frames.
"""
from __future__ import annotations

import html
import json
from pathlib import Path

import numpy as np

from irdepth.evaluate import headline


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def write_report(metrics: dict, recon, rec, out_dir: str | Path, *, n_examples: int = 4) -> Path:
    """Write metrics.json, the figures and report.html into ``out_dir``; returns report.html."""
    from irdepth.output import _atomic_bytes, _json_default
    from irdepth.pipeline import depth_colormap

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    _atomic_bytes(out / "metrics.json", json.dumps(metrics, indent=1, default=_json_default).encode())
    plt = _plt()
    figs = []

    pv = metrics["per_vis"]
    if pv:
        k = [r["vis_frame"] for r in pv]
        fig, ax = plt.subplots(1, 2, figsize=(11, 3.4))
        ax[0].plot(k, [r["coverage"] for r in pv], label="coverage")
        ax[0].plot(k, [r["spill"] for r in pv], label="spill")
        if any("mask_iou" in r for r in pv):
            ax[0].plot(k, [r.get("mask_iou", np.nan) for r in pv], label="VIS mask IoU")
        ax[0].axhline(0.98, color="gray", ls=":", lw=0.8)
        ax[0].axhline(0.02, color="gray", ls=":", lw=0.8)
        ax[0].set_xlabel("VIS frame"); ax[0].set_ylim(0, 1.05); ax[0].legend(fontsize=8)
        ax[1].plot(k, [1000 * r["median_abs_error_m"] for r in pv], label="median")
        ax[1].plot(k, [1000 * r["p90_abs_error_m"] for r in pv], label="p90")
        ax[1].axhline(10, color="gray", ls=":", lw=0.8); ax[1].axhline(30, color="gray", ls=":", lw=0.8)
        ax[1].set_xlabel("VIS frame"); ax[1].set_ylabel("|z − z_true| (mm)"); ax[1].legend(fontsize=8)
        fig.tight_layout(); fig.savefig(out / "dense_curves.png", dpi=90); plt.close(fig)
        figs.append(("Dense depth per colour frame", "dense_curves.png"))

    pi = metrics["per_ir"]
    if pi:
        i = [r["ir_frame"] for r in pi]
        fig, ax = plt.subplots(1, 2, figsize=(11, 3.4))
        ax[0].plot(i, [r["lines_identified_fraction"] for r in pi], label="identified (foreground line px)")
        ax[0].plot(i, [r["lines_gross_fraction"] for r in pi], label="gross errors > 5 cm")
        ax[0].set_ylim(0, 1.05); ax[0].set_xlabel("IR frame"); ax[0].legend(fontsize=8)
        frames = recon.summary.get("frames", [])
        keys = sorted({kk for c in frames for kk, vv in c.get("by_method", {}).items()} if frames else [])
        if keys:
            xs = [c["ir_frame"] for c in frames]
            ys = [[c.get("by_method", {}).get(kk, 0) for c in frames] for kk in keys]
            ax[1].stackplot(xs, ys, labels=keys)
            ax[1].set_xlabel("IR frame"); ax[1].set_ylabel("lines identified"); ax[1].legend(fontsize=7, loc="upper left")
        fig.tight_layout(); fig.savefig(out / "lines_curves.png", dpi=90); plt.close(fig)
        figs.append(("Identification per IR frame", "lines_curves.png"))

        fig, ax = plt.subplots(1, 3, figsize=(13, 3.2))
        ax[0].plot(i, [r["hline_recall"] for r in pi]); ax[0].set_title("H-line recall (1 px)", fontsize=9)
        ax[0].set_ylim(0, 1.05)
        fy = rec.rig.ir_camera.fy_px
        be = np.array([r["beta_error"] for r in pi]) * fy
        pred = np.array([r.get("beta_predicted", False) for r in pi])
        ax[1].plot(i, be, ".", ms=3, label="from strip")
        if pred.any():
            ax[1].plot(np.array(i)[pred], be[pred], "r.", ms=4, label="predicted")
        ax[1].set_title("β error (px)", fontsize=9); ax[1].legend(fontsize=7)
        ax[2].plot(i, [1000 * r["hline_depth_median_m"] for r in pi]); ax[2].set_title("H-line depth error, median (mm)", fontsize=9)
        for a in ax:
            a.set_xlabel("IR frame")
        fig.tight_layout(); fig.savefig(out / "hline.png", dpi=90); plt.close(fig)
        figs.append(("H-line", "hline.png"))

    # Examples and the error histogram.
    ex = recon.depth_frames[:: max(1, len(recon.depth_frames) // n_examples)][:n_examples]
    errs = []
    for k in recon.depth_frames:
        d, zt, mt = recon.depth_m(k), rec.gt_vis_depth_m(k), rec.gt_vis_mask(k)
        sel = mt & (zt > 0) & (d > 0)
        errs.append(1000 * (d[sel] - zt[sel]))
    if errs and sum(len(e) for e in errs):
        e = np.concatenate(errs)
        fig, ax = plt.subplots(figsize=(6, 3.2))
        ax.hist(np.clip(e, -60, 60), bins=120)
        ax.set_xlabel("z − z_true (mm), clipped to ±60"); ax.set_ylabel("pixels")
        fig.tight_layout(); fig.savefig(out / "error_hist.png", dpi=90); plt.close(fig)
        figs.append(("Dense depth error", "error_hist.png"))
    for k in ex:
        d, zt, mt = recon.depth_m(k), rec.gt_vis_depth_m(k), rec.gt_vis_mask(k)
        ok = mt & (zt > 0)
        zr = (np.percentile(zt[ok], 1), np.percentile(zt[ok], 99)) if ok.sum() > 10 else None
        err = np.where((d > 0) & ok, np.abs(d - zt), 0)
        e_img = np.clip(err / 0.03, 0, 1)
        import cv2

        e_rgb = cv2.applyColorMap((255 * e_img).astype(np.uint8), cv2.COLORMAP_INFERNO)[..., ::-1]
        e_rgb[~((d > 0) | ok)] = 0
        e_rgb[(d > 0) & ~ok] = (0, 120, 255)  # spill in blue
        row = np.hstack([rec.vis_frame(k), depth_colormap(d, zr), depth_colormap(np.where(ok, zt, 0), zr), e_rgb])
        ok_, buf = cv2.imencode(".png", row[..., ::-1])
        _atomic_bytes(out / f"frame_{k:06d}.png", buf.tobytes())
        figs.append((f"VIS frame {k}: colour | estimated depth | true depth | error (0–3 cm; blue = spill)", f"frame_{k:06d}.png"))

    rows = "\n".join(f"<tr><td>{html.escape(ln.split()[0])}</td><td><code>{html.escape(' '.join(ln.split()[1:]))}</code></td></tr>"
                     for ln in headline(metrics))
    hl = metrics["hline"]
    body = [f"<h1>irdepth evaluation</h1><p>reconstruction <code>{html.escape(str(recon.out))}</code> against "
            f"<code>{html.escape(str(rec.path))}</code></p>",
            f"<table>{rows}</table>",
            f"<p>H-line recall {hl['recall']:.4f}, false {hl['false_fraction']:.4f}, β error median "
            f"{hl['beta_median_abs_error_px']:.3f} px, H-line depth error median {1000 * hl['depth_median_abs_error_m']:.2f} mm. "
            f"VIS mask IoU {metrics['vis_mask']['mean_iou']:.4f}, cast shadow left {metrics['vis_mask']['mean_shadow_left']:.4f}.</p>",
            "<p>Identified by method (fraction of foreground line pixels): "
            + ", ".join(f"{k} {v:.3f}" for k, v in metrics["lines"]["identified_by_method"].items()) + "</p>"]
    for title, f in figs:
        body.append(f"<h3>{html.escape(title)}</h3><img src='{f}' style='max-width:100%'>")
    page = ("<!doctype html><html><head><meta charset='utf-8'><title>irdepth evaluation</title>"
            "<style>body{font-family:sans-serif;max-width:1300px;margin:1em auto}td{padding:2px 10px}</style>"
            "</head><body>" + "\n".join(body) + "</body></html>")
    _atomic_bytes(out / "report.html", page.encode())
    return out / "report.html"
