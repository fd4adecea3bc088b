"""Metrics against ground truth, in one place, so that tests, benchmarks and reports agree.

Two kinds of functions live here, all pure on arrays:

* **Truth features** — where the laser line and the stripe edges really are in an IR frame,
  derived from the true depth (``gt/ir_depth``), the true planes (``gt/hplane.csv``,
  ``gt/vplanes.csv``) and the simulator's light masks (``gt/ir_laser``, ``gt/ir_stripe_lit``).
* **Metrics** — each stage's figures, defined once:

  ===========================  =================================================================
  ``hline_metrics``            recall of true laser columns within ``tol_px``; false found columns
  ``vline_metrics``            recall of true stripe-edge pixels within ``tol_px``; sub-pixel error
  ``line_depth_metrics``       identified fraction, gross errors, median relative depth error
  ``line_depth_split``         gross errors on and off the true depth discontinuities
  ``dense_metrics``            coverage, spill, median and 90th-percentile |z − z_true|
  ``mask_metrics``             IoU, recall, precision of a silhouette
  ``dense_error_causes``       the dense map's gross pixels by cause (wrong line, unresolved, …)
  ===========================  =================================================================
"""
from __future__ import annotations

import numpy as np

# ----------------------------------------------------------------------------------------------
# Truth features
# ----------------------------------------------------------------------------------------------


def _laser_plane_crossings(depth_m, rays, my_m: float, beta: float):
    """Where the laser plane y − My = β·z passes between two vertically neighbouring pixels of
    one continuous surface (depth within 5 %): the mask (H − 1, W) and the plane's signed
    residual above (a) and below (b) each pair."""
    z = np.asarray(depth_m, dtype=np.float64)
    ok = z > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        f = np.where(ok, rays[..., 1] - my_m / np.where(ok, z, 1.0) - beta, np.nan)
    a, b = f[:-1], f[1:]
    cont = ok[:-1] & ok[1:] & (np.abs(z[:-1] - z[1:]) < 0.05 * z[:-1])
    cross = cont & (np.sign(a) != np.sign(b)) & np.isfinite(a) & np.isfinite(b)
    return cross, a, b


def true_hline_rows(depth_m: np.ndarray, rays: np.ndarray, my_m: float, beta: float,
                    laser_lit: np.ndarray | None = None) -> np.ndarray:
    """Sub-pixel row per column where the laser plane y − My = β·z meets the visible surface.

    Parameters
    ----------
    depth_m : ndarray (H, W)
        True depth z, 0 where there is no surface.
    rays : ndarray (H, W, 2)
        Ray directions (vx/vz, vy/vz) of the pixel centres (``Camera.ray_grid()``).
    my_m, beta : float
        The mirror axis' My and the frame's plane tilt β at mid-exposure.
    laser_lit : ndarray (H, W) of bool, optional
        Pixels the laser really lights (not in its shadow); a crossing counts only next to one.

    Returns
    -------
    ndarray (W,) float64
        Row of the crossing (linear interpolation between pixel centres), NaN where none.
    """
    cross, a, b = _laser_plane_crossings(depth_m, rays, my_m, beta)
    if laser_lit is not None:
        lit = np.asarray(laser_lit, bool)
        cross &= lit[:-1] | lit[1:]
    out = np.full(cross.shape[1], np.nan)
    rows, cols = np.nonzero(cross)
    if len(rows):
        first = np.unique(cols, return_index=True)
        c, k = first
        r = rows[k]
        fa, fb = a[r, c], b[r, c]
        out[c] = r + fa / (fa - fb)
    return out


def true_vedges(depth_m: np.ndarray, rays: np.ndarray, sx_m: float, alphas: np.ndarray,
                polarities: np.ndarray, stripe_lit: np.ndarray | None = None,
                mask: np.ndarray | None = None):
    """Every pixel row crossing of a true stripe-edge plane, with sub-pixel column.

    Each plane x = Sx − α·z (Eq. 3) crosses a row where the per-pixel α(u) = Sx/z − vx/vz
    (Eq. 4) passes the plane's α between two neighbouring pixels on one continuous lit surface.

    Returns
    -------
    rows : ndarray (N,) int
    cols_px : ndarray (N,) float64
        Sub-pixel column of the crossing.
    alpha : ndarray (N,) float64
        α of the plane crossed.
    polarity : ndarray (N,) int8
    on_mask : ndarray (N,) bool
        Whether the crossing lies on ``mask`` (e.g. the true foreground), all True if no mask.
    """
    z = np.asarray(depth_m, dtype=np.float64)
    ok = z > 0
    if stripe_lit is not None:
        ok &= np.asarray(stripe_lit, bool)
    with np.errstate(divide="ignore", invalid="ignore"):
        a = np.where(ok, sx_m / np.where(ok, z, 1.0) - rays[..., 0], np.nan)
    order = np.argsort(alphas)
    al = np.asarray(alphas, dtype=np.float64)[order]
    pol = np.asarray(polarities, dtype=np.int8)[order]
    spacing = np.min(np.diff(al)) if len(al) > 1 else 1.0
    a0, a1 = a[:, :-1], a[:, 1:]
    good = np.isfinite(a0) & np.isfinite(a1) & (np.abs(a0 - a1) < 0.5 * spacing)
    lo, hi = np.minimum(a0, a1), np.maximum(a0, a1)
    # index of the first plane >= lo and of the first plane >= hi: one plane between them
    i_lo = np.searchsorted(al, lo)
    i_hi = np.searchsorted(al, hi)
    one = good & (i_hi - i_lo == 1)
    r, c = np.nonzero(one)
    k = i_lo[r, c]
    av, bv = a0[r, c], a1[r, c]
    col = c + (av - al[k]) / (av - bv)
    on = np.ones(len(r), bool)
    if mask is not None:
        m = np.asarray(mask, bool)
        on = m[r, c] & m[r, np.minimum(c + 1, m.shape[1] - 1)]
    return r.astype(np.int64), col, al[k], pol[k], on


# ----------------------------------------------------------------------------------------------
# Metrics
# ----------------------------------------------------------------------------------------------


def hline_metrics(found_rows: np.ndarray, true_rows: np.ndarray, *, tol_px: float = 1.0) -> dict:
    """H-line figures of one frame (or of concatenated frames).

    Returns
    -------
    dict
        ``recall``: fraction of columns with a true line where a centre was found within tol_px;
        ``false_fraction``: fraction of found columns with no true line within tol_px;
        ``median_error_px``: median |found − true| over matched columns; plus the counts.
    """
    f = np.asarray(found_rows, np.float64)
    t = np.asarray(true_rows, np.float64)
    has_t, has_f = np.isfinite(t), np.isfinite(f)
    both = has_t & has_f
    err = np.abs(f - t)
    hit = both & (err <= tol_px)
    n_t, n_f = int(has_t.sum()), int(has_f.sum())
    return dict(
        recall=float(hit.sum() / n_t) if n_t else float("nan"),
        false_fraction=float((has_f & ~hit).sum() / n_f) if n_f else 0.0,
        median_error_px=float(np.median(err[hit])) if hit.any() else float("nan"),
        n_true=n_t, n_found=n_f, n_hit=int(hit.sum()))


def match_row_points(rows_a, cols_a, rows_b, cols_b, tol_px: float):
    """For each point a, the nearest point b in the same row (|Δcol|, index); inf/-1 if none."""
    rows_a = np.asarray(rows_a, np.int64)
    rows_b = np.asarray(rows_b, np.int64)
    cols_a = np.asarray(cols_a, np.float64)
    cols_b = np.asarray(cols_b, np.float64)
    dist = np.full(len(rows_a), np.inf)
    idx = np.full(len(rows_a), -1, np.int64)
    if len(rows_b) == 0 or len(rows_a) == 0:
        return dist, idx
    # Sort b by (row, col) and search within each row.
    key_b = rows_b.astype(np.float64) * 1e5 + cols_b
    order = np.argsort(key_b)
    kb = key_b[order]
    ka = rows_a.astype(np.float64) * 1e5 + cols_a
    pos = np.searchsorted(kb, ka)
    for off in (-1, 0):
        j = np.clip(pos + off, 0, len(kb) - 1)
        d = np.abs(kb[j] - ka)
        same_row = rows_b[order[j]] == rows_a
        d = np.where(same_row, d, np.inf)
        better = d < dist
        dist[better] = d[better]
        idx[better] = order[j][better]
    return dist, idx


def vline_metrics(found_rows, found_cols, found_pol, true_rows, true_cols, true_pol, *,
                  tol_px: float = 0.5) -> dict:
    """Recall of true stripe-edge pixels by detected V-line pixels of the same polarity.

    Returns ``recall`` (fraction of true edge pixels with a found pixel of the same polarity in
    the same row within tol_px), ``median_error_px`` (over matched pixels) and counts.
    """
    fr = np.asarray(found_rows); fc = np.asarray(found_cols, np.float64); fp = np.asarray(found_pol)
    tr = np.asarray(true_rows); tc = np.asarray(true_cols, np.float64); tp = np.asarray(true_pol)
    dist = np.full(len(tr), np.inf)
    for p in (-1, 1):
        a, b = tp == p, fp == p
        d, _ = match_row_points(tr[a], tc[a], fr[b], fc[b], tol_px)
        dist[a] = d
    hit = dist <= tol_px
    return dict(recall=float(hit.mean()) if len(tr) else float("nan"),
                median_error_px=float(np.median(dist[hit])) if hit.any() else float("nan"),
                n_true=int(len(tr)), n_hit=int(hit.sum()))


def line_depth_metrics(depth_m: np.ndarray, true_depth_m: np.ndarray, identified: np.ndarray, *,
                       gross_m: float = 0.05) -> dict:
    """Figures of depth on line pixels.

    Parameters
    ----------
    depth_m : ndarray (N,)
        Estimated depth of every line pixel (NaN or 0 where the line is unidentified).
    true_depth_m : ndarray (N,)
        True depth at those pixels (0 = no surface).
    identified : ndarray (N,) bool
        Which pixels have an identified plane.

    Returns
    -------
    dict
        ``identified_fraction`` (of the line pixels given), ``gross_fraction`` (identified pixels
        with |z − z_true| > gross_m), ``median_rel_error`` (median |z − z_true| / z_true on
        identified pixels), ``median_abs_error_m``, counts.
    """
    z = np.asarray(depth_m, np.float64)
    zt = np.asarray(true_depth_m, np.float64)
    idf = np.asarray(identified, bool) & np.isfinite(z) & (z > 0)
    valid = zt > 0
    n = int(valid.sum())
    sel = idf & valid
    err = np.abs(z[sel] - zt[sel])
    return dict(
        identified_fraction=float(sel.sum() / n) if n else float("nan"),
        gross_fraction=float((err > gross_m).mean()) if len(err) else float("nan"),
        median_rel_error=float(np.median(err / zt[sel])) if len(err) else float("nan"),
        median_abs_error_m=float(np.median(err)) if len(err) else float("nan"),
        n_pixels=n, n_identified=int(sel.sum()))


def line_pixel_truth(rows: np.ndarray, cols_px: np.ndarray, true_depth_m: np.ndarray,
                     true_mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Which line pixels lie on the true foreground, and the true depth there.

    Parameters
    ----------
    rows, cols_px : ndarray (N,)
        The line pixels' rows and sub-pixel columns (judged at the nearest pixel).
    true_depth_m, true_mask : ndarray (H, W)
        The frame's true depth and foreground mask.

    Returns
    -------
    on : ndarray (N,) bool
        The pixels on the true foreground.
    true_depth_m : ndarray (on.sum(),)
        The true depth at those pixels.
    """
    h, w = np.shape(true_mask)
    r = np.clip(np.asarray(rows).astype(np.int64), 0, h - 1)
    c = np.clip(np.round(np.asarray(cols_px)).astype(np.int64), 0, w - 1)
    on = np.asarray(true_mask, bool)[r, c]
    return on, np.asarray(true_depth_m)[r, c][on]


def pooled_line_depth_metrics(frames, *, gross_m: float = 0.05) -> dict:
    """:func:`line_depth_metrics` over the true-foreground line pixels of several frames.

    ``frames`` yields ``(depth_m, rows, cols_px, true_depth_m, true_mask)`` per frame: the line
    pixels' estimated depth (NaN where unidentified) and positions, and the frame's truth
    (:func:`line_pixel_truth` picks the pixels on the foreground).
    """
    z_all, zt_all = [np.zeros(0)], [np.zeros(0)]
    for z, rows, cols, d, m in frames:
        on, zt = line_pixel_truth(rows, cols, d, m)
        z_all.append(np.asarray(z, np.float64)[on])
        zt_all.append(zt)
    z = np.concatenate(z_all)
    return line_depth_metrics(z, np.concatenate(zt_all), np.isfinite(z), gross_m=gross_m)


def dense_metrics(depth_m: np.ndarray, true_depth_m: np.ndarray, true_mask: np.ndarray) -> dict:
    """Figures of a dense depth map against the truth (one frame or stacked frames).

    ``coverage``: fraction of the true foreground with depth; ``spill``: fraction of depth pixels
    outside the true foreground; ``median_abs_error_m`` and ``p90_abs_error_m`` of |z − z_true| on
    the true foreground pixels that have depth.
    """
    z = np.asarray(depth_m, np.float64)
    zt = np.asarray(true_depth_m, np.float64)
    m = np.asarray(true_mask, bool) & (zt > 0)
    has = np.isfinite(z) & (z > 0)
    n_fg, n_has = int(m.sum()), int(has.sum())
    sel = m & has
    err = np.abs(z[sel] - zt[sel])
    return dict(
        coverage=float(sel.sum() / n_fg) if n_fg else float("nan"),
        spill=float((has & ~m).sum() / n_has) if n_has else 0.0,
        median_abs_error_m=float(np.median(err)) if len(err) else float("nan"),
        p90_abs_error_m=float(np.percentile(err, 90)) if len(err) else float("nan"),
        n_foreground=n_fg, n_depth=n_has)


def mask_metrics(mask: np.ndarray, true_mask: np.ndarray) -> dict:
    """IoU, recall and precision of a boolean mask against the truth."""
    a = np.asarray(mask, bool)
    b = np.asarray(true_mask, bool)
    inter = int((a & b).sum())
    union = int((a | b).sum())
    return dict(iou=inter / union if union else 1.0,
                recall=inter / int(b.sum()) if b.any() else 1.0,
                precision=inter / int(a.sum()) if a.any() else 1.0)


# ----------------------------------------------------------------------------------------------
# A whole reconstruction against a recording's truth
# ----------------------------------------------------------------------------------------------

class _PooledError:
    """Running median/percentiles of |error| over many frames without keeping every sample."""

    def __init__(self, max_m: float = 2.0, step_m: float = 1e-4):
        self.step = step_m
        self.hist = np.zeros(int(max_m / step_m) + 1, np.int64)
        self.n = 0

    def add(self, err_m: np.ndarray) -> None:
        e = np.asarray(err_m, np.float64)
        if len(e):
            b = np.minimum((e / self.step).astype(np.int64), len(self.hist) - 1)
            self.hist += np.bincount(b, minlength=len(self.hist))
            self.n += len(e)

    def percentile(self, q: float) -> float:
        if self.n == 0:
            return float("nan")
        c = np.cumsum(self.hist)
        return float((np.searchsorted(c, q / 100.0 * self.n) + 0.5) * self.step)


def _sample(img: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    r = np.clip(np.round(rows).astype(np.int64), 0, img.shape[0] - 1)
    c = np.clip(np.round(cols).astype(np.int64), 0, img.shape[1] - 1)
    return img[r, c]


def evaluate_sequence(recon, rec, *, gross_m: float = 0.05, on_frame=None) -> dict:
    """All figures of a reconstruction against its recording's ground truth.

    Parameters
    ----------
    recon : irdepth.output.ReconstructionReader
    rec : irdepth.recording.Recording
        Must hold ground truth and match the reconstruction (sizes, frame counts).

    Returns
    -------
    dict
        ``lines`` (pooled over IR frames: identified fraction of foreground line pixels, gross
        fraction, median relative error, by method; ``edge_share`` of the identified pixels
        within 2 px of a true depth step (:func:`depth_edge_mask`, a jump above ``gross_m``) and
        the gross fraction at and away from the steps), ``hline`` (recall, false fraction, row and
        depth error, β error), ``dense`` (pooled over VIS frames: coverage, spill, median and p90
        |z − z_true|), ``vis_mask`` (mean IoU, shadow left), and ``per_ir`` / ``per_vis`` lists.
    """
    from irdepth.errors import InputError
    from irdepth.hplane import hline_depth_m
    from irdepth.types import METHOD_NAMES, HLine

    if not rec.has_gt:
        raise InputError(f"{rec.path}: the recording has no ground truth (gt/) to evaluate against")
    rig = rec.rig
    s = recon.summary
    a, b = s.get("ir_frames", [0, rec.n_ir])
    if b > rec.n_ir:
        raise InputError(f"{recon.out}: reconstruction covers IR frames {a}:{b} but {rec.path} has {rec.n_ir}")
    if recon.ir_frames and max(recon.ir_frames) >= rec.n_ir:
        raise InputError(f"{recon.out}: ir_lines/ has frame {max(recon.ir_frames)} beyond the recording's {rec.n_ir} IR frames")
    if recon.depth_frames and max(recon.depth_frames) >= rec.n_vis:
        raise InputError(f"{recon.out}: depth/ has frame {max(recon.depth_frames)} beyond the recording's {rec.n_vis} VIS frames")
    if recon.depth_frames:
        d0 = recon.depth_m(recon.depth_frames[0])
        if d0.shape != rig.vis_camera.shape:
            raise InputError(f"{recon.out}/depth: frames are {d0.shape[1]}x{d0.shape[0]} but the recording's VIS "
                             f"camera is {rig.vis_camera.width_px}x{rig.vis_camera.height_px}")
    rays = rig.ir_camera.ray_grid()
    gt_beta = rec.gt_hplane()

    line_err = _PooledError()
    line_rel = _PooledError(max_m=1.0, step_m=1e-5)
    h_err = _PooledError()
    n_fg = n_id = n_gross = 0
    n_id_edge = n_gross_edge = 0     # identified / gross line pixels near a true depth step
    by_method: dict = {}
    h_true = h_hit = h_found = h_false = 0
    beta_err = []
    per_ir = []
    for i in recon.ir_frames:
        L = recon.lines(i)
        if L is None:
            continue
        zt_img = rec.gt_ir_depth_m(i)
        fg_img = rec.gt_ir_mask(i)
        rows, cols = L["row"], L["col_px"]
        z = L["depth_m"].astype(np.float64)
        zt = _sample(zt_img, rows, cols)
        fg = _sample(fg_img, rows, cols) & (zt > 0)
        ident = np.isfinite(z) & (z > 0)
        seg = np.repeat(np.arange(len(L["start"]) - 1), np.diff(L["start"]))
        meth = L["method"][seg] if len(seg) else np.zeros(0, np.int8)
        m = line_depth_metrics(np.where(ident, z, np.nan)[fg], zt[fg], ident[fg], gross_m=gross_m)
        e = np.abs(z[fg & ident] - zt[fg & ident])
        line_err.add(e)
        line_rel.add(e / zt[fg & ident])
        n_fg += int(fg.sum())
        n_id += int((fg & ident).sum())
        n_gross += int((e > gross_m).sum())
        near = _sample(depth_edge_mask(zt_img, jump_m=gross_m), rows, cols)[fg & ident]
        n_id_edge += int(near.sum())
        n_gross_edge += int((near & (e > gross_m)).sum())
        for code in np.unique(meth[fg & ident]) if len(meth) else []:
            nm = METHOD_NAMES.get(int(code), str(code))
            by_method[nm] = by_method.get(nm, 0) + int(((meth == code) & fg & ident).sum())
        # H-line: rows against the truth, β against gt/hplane.csv, depth of the H-line pixels.
        lit = rec.gt_extra_mask("ir_laser", i, required=False)
        true_rows = true_hline_rows(zt_img, rays, rig.my_m, gt_beta[i], lit)
        hm = hline_metrics(L["hline_row_px"], true_rows)
        h_true += hm["n_true"]
        h_hit += hm["n_hit"]
        h_found += hm["n_found"]
        h_false += int(round(hm["false_fraction"] * hm["n_found"]))
        beta = float(L["beta"])
        hd_med = float("nan")
        if np.isfinite(beta):
            beta_err.append(beta - gt_beta[i])
            hr = L["hline_row_px"]
            hc = np.flatnonzero(np.isfinite(hr))
            if len(hc):
                zh = hline_depth_m(HLine(row_px=hr), beta, rig)[hc]
                zth = _sample(zt_img, hr[hc], hc)
                okh = (zth > 0) & np.isfinite(zh) & (zh > 0) & (np.abs(hr[hc] - true_rows[hc]) <= 1.0)
                eh = np.abs(zh[okh] - zth[okh])
                h_err.add(eh)
                hd_med = float(np.median(eh)) if len(eh) else float("nan")
        per_ir.append(dict(ir_frame=i, **{f"lines_{k}": v for k, v in m.items()},
                           hline_recall=hm["recall"], hline_false_fraction=hm["false_fraction"],
                           hline_depth_median_m=hd_med,
                           beta_error=float(beta - gt_beta[i]) if np.isfinite(beta) else float("nan"),
                           beta_predicted=bool(L.get("beta_predicted", False))))
        if on_frame:
            on_frame()

    dense_err = _PooledError()
    n_vfg = n_vcov = n_vdepth = n_vspill = 0
    ious, shadow_left = [], []
    per_vis = []
    for k in recon.depth_frames:
        d = recon.depth_m(k)
        zt = rec.gt_vis_depth_m(k)
        mt = rec.gt_vis_mask(k)
        dm = dense_metrics(d, zt, mt)
        sel = mt & (zt > 0) & (d > 0)
        dense_err.add(np.abs(d[sel] - zt[sel]))
        n_vfg += dm["n_foreground"]
        n_vcov += int(sel.sum())
        n_vdepth += dm["n_depth"]
        n_vspill += int(((d > 0) & ~(mt & (zt > 0))).sum())
        row = dict(vis_frame=k, **dm)
        vm = recon.vis_mask(k)
        if vm is not None:
            mm = mask_metrics(vm, mt)
            ious.append(mm["iou"])
            row["mask_iou"] = mm["iou"]
            sh = rec.gt_extra_mask("vis_shadow", k, required=False)
            if sh is not None and sh.sum() > 0:
                shadow_left.append(float((vm & sh).sum() / sh.sum()))
                row["shadow_left"] = shadow_left[-1]
        per_vis.append(row)

    nanf = float("nan")
    return dict(
        recording=str(rec.path), reconstruction=str(recon.out),
        lines=dict(identified_fraction=n_id / n_fg if n_fg else nanf,
                   gross_fraction=n_gross / n_id if n_id else nanf,
                   median_rel_error=line_rel.percentile(50), median_abs_error_m=line_err.percentile(50),
                   p90_abs_error_m=line_err.percentile(90), n_foreground_line_px=n_fg, n_identified_px=n_id,
                   edge_share=n_id_edge / n_id if n_id else nanf,
                   gross_at_edge_fraction=n_gross_edge / n_id_edge if n_id_edge else nanf,
                   gross_off_edge_fraction=((n_gross - n_gross_edge) / (n_id - n_id_edge)
                                            if n_id > n_id_edge else nanf),
                   identified_by_method={k: v / n_fg for k, v in sorted(by_method.items())} if n_fg else {}),
        hline=dict(recall=h_hit / h_true if h_true else nanf, false_fraction=h_false / h_found if h_found else nanf,
                   depth_median_abs_error_m=h_err.percentile(50),
                   beta_median_abs_error=float(np.median(np.abs(beta_err))) if beta_err else nanf,
                   beta_median_abs_error_px=float(np.median(np.abs(beta_err))) * rig.ir_camera.fy_px if beta_err else nanf),
        dense=dict(coverage=n_vcov / n_vfg if n_vfg else nanf, spill=n_vspill / n_vdepth if n_vdepth else 0.0,
                   median_abs_error_m=dense_err.percentile(50), p90_abs_error_m=dense_err.percentile(90),
                   n_vis_frames=len(per_vis)),
        vis_mask=dict(mean_iou=float(np.mean(ious)) if ious else nanf,
                      mean_shadow_left=float(np.mean(shadow_left)) if shadow_left else nanf),
        per_ir=per_ir, per_vis=per_vis)


HEADLINE_GOALS = {
    # (section, key): (goal, "min" or "max") — the issues' goals, printed beside the figures.
    ("lines", "identified_fraction"): (0.95, "min"),
    ("lines", "gross_fraction"): (0.005, "max"),
    ("lines", "median_rel_error"): (0.003, "max"),
    ("dense", "coverage"): (0.98, "min"),
    ("dense", "spill"): (0.02, "max"),
    ("dense", "median_abs_error_m"): (0.01, "max"),
    ("dense", "p90_abs_error_m"): (0.03, "max"),
}


def headline(metrics: dict) -> list[str]:
    """One line per headline figure with its goal, for the CLI and the README."""
    lines = []
    for (sec, key), (goal, kind) in HEADLINE_GOALS.items():
        v = metrics.get(sec, {}).get(key, float("nan"))
        ok = (v >= goal) if kind == "min" else (v <= goal)
        unit = " m" if key.endswith("_m") else ""
        lines.append(f"{sec}.{key:<22} {v:10.4f}{unit}   goal {'≥' if kind == 'min' else '≤'} {goal:g}{unit}   "
                     f"{'ok' if ok else 'MISSED'}")
        if (sec, key) == ("lines", "gross_fraction") and "gross_off_edge_fraction" in metrics[sec]:
            ln = metrics[sec]
            lines.append(f"  … {ln['gross_off_edge_fraction']:.4f} away from true depth steps, "
                         f"{ln['gross_at_edge_fraction']:.4f} on the {ln['edge_share']:.1%} of "
                         f"identified pixels within 2 px of one")
    return lines


# ----------------------------------------------------------------------------------------------
# Truth-derived depth lines (the input of the VIS stage, as a perfect IR stage would hand it)
# ----------------------------------------------------------------------------------------------


def true_line_samples(depth_m: np.ndarray, rays: np.ndarray, sx_m: float, alphas: np.ndarray,
                      polarities: np.ndarray, my_m: float, beta: float, *,
                      stripe_lit: np.ndarray | None = None, laser_lit: np.ndarray | None = None,
                      mask: np.ndarray | None = None, hline_on_mask: bool = True):
    """Stripe-edge and laser-line pixels of an IR frame with their true depth.

    The V-line pixels are :func:`true_vedges` on ``mask`` (the true foreground), the H-line
    pixels :func:`true_hline_rows`, optionally kept on ``mask`` only; each gets the true depth
    at its sub-pixel position (linear between the two pixels it lies between, which are one
    continuous surface by construction).

    Returns
    -------
    rows : ndarray (N,) float64
        Image row (integral for V-line pixels, sub-pixel for H-line pixels).
    cols_px : ndarray (N,) float64
        Image column (sub-pixel for V-line pixels, integral for H-line pixels).
    depth_m : ndarray (N,) float64
        True depth z along the IR camera's axis, metres.
    alpha : ndarray (N,) float64
        α of the V-plane of each V-line pixel (Eq. 1–3); NaN for H-line pixels.
    """
    z = np.asarray(depth_m, dtype=np.float64)
    H, W = z.shape
    r, c, a, _, on = true_vedges(z, rays, sx_m, alphas, polarities, stripe_lit, mask)
    r, c, a = r[on], c[on], a[on]
    c0 = np.clip(np.floor(c).astype(np.int64), 0, W - 1)
    c1 = np.minimum(c0 + 1, W - 1)
    f = c - c0
    zv = z[r, c0] * (1.0 - f) + z[r, c1] * f
    hr = np.full(W, np.nan) if not np.isfinite(beta) else \
        true_hline_rows(z, rays, my_m, float(beta), laser_lit)
    hc = np.flatnonzero(np.isfinite(hr))
    hrow = hr[hc]
    r0 = np.clip(np.floor(hrow).astype(np.int64), 0, H - 1)
    r1 = np.minimum(r0 + 1, H - 1)
    g = hrow - r0
    zh = z[r0, hc] * (1.0 - g) + z[r1, hc] * g
    if mask is not None and hline_on_mask:
        keep = np.asarray(mask, bool)[np.clip(np.rint(hrow).astype(np.int64), 0, H - 1), hc]
        hc, hrow, zh = hc[keep], hrow[keep], zh[keep]
    ok_v, ok_h = zv > 0, zh > 0
    return (np.concatenate([r[ok_v].astype(np.float64), hrow[ok_h]]),
            np.concatenate([c[ok_v], hc[ok_h].astype(np.float64)]),
            np.concatenate([zv[ok_v], zh[ok_h]]),
            np.concatenate([a[ok_v], np.full(int(ok_h.sum()), np.nan)]))


def vline_mixing_metrics(rows, cols_px, start, true_mask, *, tol_px: int = 2,
                         min_pixels: int = 3) -> dict:
    """Segments that join the true foreground and the background (should be none).

    A segment is *mixed* when at least ``min_pixels`` of its pixels lie on ``true_mask`` and at
    least ``min_pixels`` lie farther than ``tol_px`` from it (outside the mask dilated by a
    (2·tol_px + 1)² square), so that a pixel or two on the outline do not count.

    Parameters
    ----------
    rows, cols_px, start : ndarray
        The segments, as the fields of :class:`irdepth.types.VLines` (pixels grouped by
        segment, ``start`` (S + 1,) the offsets).
    true_mask : ndarray (H, W) bool
        The true foreground.

    Returns
    -------
    dict
        ``n_segments``, ``n_mixed``, ``mixed_fraction`` (of the segments).
    """
    import cv2

    m = np.asarray(true_mask, bool)
    H, W = m.shape
    k = 2 * int(tol_px) + 1
    near = cv2.dilate(m.astype(np.uint8), np.ones((k, k), np.uint8)) > 0
    r = np.asarray(rows, np.int64)
    c = np.clip(np.rint(np.asarray(cols_px, np.float64)).astype(np.int64), 0, W - 1)
    st = np.asarray(start, np.int64)
    n = len(st) - 1
    if n <= 0:
        return dict(n_segments=0, n_mixed=0, mixed_fraction=0.0)
    seg = np.repeat(np.arange(n), np.diff(st))
    on = np.bincount(seg, weights=m[r, c], minlength=n)
    off = np.bincount(seg, weights=~near[r, c], minlength=n)
    mixed = int(((on >= min_pixels) & (off >= min_pixels)).sum())
    return dict(n_segments=int(n), n_mixed=mixed, mixed_fraction=mixed / n)


def silhouette_shadow_metrics(mask: np.ndarray, true_mask: np.ndarray,
                              stripe_lit: np.ndarray) -> dict:
    """How much of a silhouette is not the subject, split into cast shadow and the rest.

    Parameters
    ----------
    mask : ndarray (H, W) or (N, H, W) bool
        The silhouette(s).
    true_mask : ndarray, same shape, bool
        The true foreground.
    stripe_lit : ndarray, same shape, bool
        Pixels that see the stripe light (``gt/ir_stripe_lit``); a silhouette pixel off the
        subject that does not see it is in the subject's cast shadow.

    Returns
    -------
    dict
        ``not_subject_fraction`` (of the silhouette's pixels: 1 − precision),
        ``shadow_fraction`` (off the subject, unlit), ``other_fraction`` (off the subject, lit),
        ``shadow_to_subject`` (shadow pixels per true foreground pixel).
    """
    a = np.asarray(mask, bool)
    t = np.asarray(true_mask, bool)
    lit = np.asarray(stripe_lit, bool)
    n = int(a.sum())
    off = a & ~t
    shadow = int((off & ~lit).sum())
    other = int((off & lit).sum())
    nt = int(t.sum())
    return dict(not_subject_fraction=(shadow + other) / n if n else 0.0,
                shadow_fraction=shadow / n if n else 0.0,
                other_fraction=other / n if n else 0.0,
                shadow_to_subject=shadow / nt if nt else float("nan"))


def vline_purity_metrics(rows, cols_px, start, polarity, true_rows, true_cols, true_pol,
                         true_alpha, *, tol_px: float = 1.0, max_impurity: float = 0.1) -> dict:
    """Segments that follow one true stripe edge for part of their rows and something else after.

    A segment gets one plane (one α) in the identification, so every pixel of it that is not on
    the *same* true edge as the rest of it gets a wrong depth. Each segment pixel is matched to
    the nearest true edge pixel of the same polarity in the same row within ``tol_px``
    (:func:`match_row_points`); the true edge is named by the α of its plane (``true_vedges``
    returns it per pixel: the same plane seen on two surfaces is the same edge, and Eq. 6 gives
    both the right depth). The segment's *majority* is the α that most of its matched pixels
    carry; its *impurity* is the fraction of its pixels that are not matched to the majority
    (unmatched pixels — an outline, a shadow border, a miss of more than ``tol_px`` — count as
    impure too).

    Parameters
    ----------
    rows, cols_px, start : ndarray
        The segments, as the fields of :class:`irdepth.types.VLines` (pixels grouped by segment,
        ``start`` (S + 1,) the offsets).
    polarity : ndarray (S,) int8
        Polarity of each segment.
    true_rows, true_cols, true_pol, true_alpha : ndarray (M,)
        True stripe-edge pixels (:func:`true_vedges`: rows, sub-pixel columns, polarity, α); pass
        all of them (not only the foreground's), since segments run on the background too.
    tol_px : float, keyword-only
        Greatest |column − true column| of a matched pixel (default 1 px).
    max_impurity : float, keyword-only
        A segment with a larger impurity is *impure* (default 0.1).

    Returns
    -------
    dict
        ``n_segments``, ``n_pixels``; ``n_impure`` segments and ``impure_fraction`` (of the
        segments); ``impure_pixels`` (all pixels of the impure segments) and
        ``impure_pixel_fraction`` (of all segment pixels); ``off_pixels`` (pixels of the impure
        segments not on their majority's edge — the ones a single plane gets wrong); and
        ``n_no_edge`` (segments with no pixel on a true edge: outlines, shadow borders; they are
        counted as impure as well) and ``no_edge_pixels`` (their pixels). ``impurity`` (S,)
        float64 holds each segment's impurity.
    """
    r = np.asarray(rows, np.int64)
    c = np.asarray(cols_px, np.float64)
    st = np.asarray(start, np.int64)
    pol_s = np.asarray(polarity, np.int8)
    n = len(st) - 1
    empty = dict(n_segments=0, n_pixels=0, n_impure=0, impure_fraction=0.0, impure_pixels=0,
                 impure_pixel_fraction=0.0, off_pixels=0, n_no_edge=0, no_edge_pixels=0,
                 impurity=np.zeros(0, np.float64))
    if n <= 0:
        return empty
    seg = np.repeat(np.arange(n), np.diff(st))
    p = pol_s[seg]
    tr = np.asarray(true_rows, np.int64)
    tc = np.asarray(true_cols, np.float64)
    tp = np.asarray(true_pol, np.int8)
    _, label_t = np.unique(np.asarray(true_alpha, np.float64), return_inverse=True)
    label = np.full(len(r), -1, np.int64)  # true edge of each segment pixel, −1 none
    for q in (-1, 1):
        a, b = p == q, tp == q
        if not (a.any() and b.any()):
            continue
        d, j = match_row_points(r[a], c[a], tr[b], tc[b], tol_px)
        label[a] = np.where(d <= tol_px, label_t[b][np.maximum(j, 0)], -1)
    # Majority edge per segment: count (segment, label) pairs of the matched pixels.
    length = np.diff(st)
    on = label >= 0
    best = np.zeros(n, np.int64)
    if on.any():
        n_lab = int(label.max()) + 1
        pair = seg[on] * n_lab + label[on]
        u, cnt = np.unique(pair, return_counts=True)
        s_of = u // n_lab
        # the largest count per segment: sort by (segment, count) and take each segment's last
        o = np.lexsort((cnt, s_of))
        last = np.r_[s_of[o][1:] != s_of[o][:-1], True]
        best[s_of[o][last]] = cnt[o][last]
    impurity = 1.0 - best / np.maximum(length, 1)
    imp = impurity > float(max_impurity)
    n_pix = int(length.sum())
    imp_pix = int(length[imp].sum())
    return dict(n_segments=int(n), n_pixels=n_pix, n_impure=int(imp.sum()),
                impure_fraction=float(imp.mean()), impure_pixels=imp_pix,
                impure_pixel_fraction=imp_pix / n_pix if n_pix else 0.0,
                off_pixels=int((length - best)[imp].sum()), n_no_edge=int((best == 0).sum()),
                no_edge_pixels=int(length[best == 0].sum()), impurity=impurity)


def hline_part_counts(found_rows: np.ndarray, laser: np.ndarray, foreground: np.ndarray, *,
                      tol_px: float = 1.5, near_px: int = 2) -> dict:
    """H-line of one frame against the lit laser band, on the subject and on the background.

    Parameters
    ----------
    found_rows : ndarray (W,) float
        The found centre row per column (NaN: none).
    laser : ndarray (H, W) bool
        Pixels lit by the laser band (``gt/ir_laser``).
    foreground : ndarray (H, W) bool
        The subject (``gt/ir_mask``).
    tol_px : float
        A column is a hit where the found row is within this of the centroid of the lit band
        on that part of the column.
    near_px : int
        A found column is false where no lit pixel lies within this many rows of it.

    Returns
    -------
    dict
        Counts (sum them over frames): ``fg_cols``/``fg_hit`` (columns with the band on the
        subject, and hits there), ``bg_cols``/``bg_hit`` (the same on the rest), ``found`` and
        ``false`` (found columns with no lit pixel near).
    """
    f = np.asarray(found_rows, np.float64)
    laser = np.asarray(laser, bool)
    fg = np.asarray(foreground, bool)
    H = laser.shape[0]
    rows = np.arange(H, dtype=np.float64)[:, None]
    out = {}
    for key, sel in (("fg", laser & fg), ("bg", laser & ~fg)):
        n = sel.sum(axis=0)
        cols = np.flatnonzero(n)
        cen = (rows * sel).sum(axis=0)[cols] / n[cols]
        out[f"{key}_cols"] = int(len(cols))
        out[f"{key}_hit"] = int((np.abs(f[cols] - cen) <= tol_px).sum())
    near = laser.copy()
    for d in range(1, int(near_px) + 1):  # grown by near_px rows up and down
        near[d:] |= laser[:-d]
        near[:-d] |= laser[d:]
    fc = np.flatnonzero(np.isfinite(f))
    fr = np.clip(np.rint(f[fc]).astype(np.int64), 0, H - 1)
    out["found"] = int(len(fc))
    out["false"] = int((~near[fr, fc]).sum())
    return out


def recording_line_samples(rec, i: int, *, hline_on_mask: bool = True):
    """:func:`true_line_samples` of IR frame ``i`` of a simulated recording: its true depth,
    foreground, V-planes, β and light masks (``rec.gt_extra_mask``) read from ``gt/``.

    Returns rows, cols_px, depth_m, alpha (N,), as :func:`true_line_samples`.
    """
    rig = rec.rig
    vp = rec.gt_vplanes()
    return true_line_samples(
        rec.gt_ir_depth_m(i), rig.ir_camera.ray_grid(), rig.sx_m, vp["alpha"], vp["polarity"],
        rig.my_m, rec.gt_hplane()[i], stripe_lit=rec.gt_extra_mask("ir_stripe_lit", i),
        laser_lit=rec.gt_extra_mask("ir_laser", i), mask=rec.gt_ir_mask(i),
        hline_on_mask=hline_on_mask)


def true_hline_crossings(depth_m: np.ndarray, rays: np.ndarray, my_m: float,
                         beta: float) -> tuple[np.ndarray, np.ndarray]:
    """Every crossing of the laser plane y − My = β·z with a continuous visible surface, lit or
    not: where the band may truly lie in a column, for :func:`hline_geometric_metrics`.

    The crossings of :func:`true_hline_rows` (same sub-pixel rows, the same depth-continuity
    test) without the ``laser_lit`` condition and not only the first per column: a surface in
    the laser's shadow by a hair (a pixel at the shadow's edge still sees part of the band) and a
    second surface in the same column hold the plane's crossing too.

    Returns
    -------
    rows_px : ndarray (N,) float64
        Sub-pixel row of each crossing.
    cols : ndarray (N,) int64
        Its column.
    """
    cross, a, b = _laser_plane_crossings(depth_m, rays, my_m, beta)
    r, c = np.nonzero(cross)
    fa, fb = a[r, c], b[r, c]
    return r + fa / (fa - fb), c.astype(np.int64)


def hline_geometric_metrics(found_rows: np.ndarray, crossing_rows: np.ndarray,
                            crossing_cols: np.ndarray, *, tol_px: float = 1.0) -> dict:
    """False found H-line centres judged by the geometry alone (beside :func:`hline_metrics`).

    :func:`hline_metrics` counts as false every found centre more than ``tol_px`` from the
    *first lit* crossing of its column; that also counts a centre found at the right place where
    the truth has none: at the edge of the laser's shadow (the pixel still sees a faint band
    where ``gt/ir_laser`` says shadow), or on a second surface of the same column. Here a found
    centre is false only if no crossing of the plane with a continuous surface
    (:func:`true_hline_crossings`) lies within ``tol_px`` in its column.

    Parameters
    ----------
    found_rows : ndarray (N,)
        Found row per column, NaN where none (frames concatenated: N = frames × W).
    crossing_rows, crossing_cols : ndarray (M,)
        The crossings, their columns indexing ``found_rows`` (add frame × W for frame > 0).

    Returns
    -------
    dict
        ``false_fraction`` (of found columns), ``n_found``, ``n_false``.
    """
    f = np.asarray(found_rows, np.float64)
    cr = np.asarray(crossing_rows, np.float64)
    cc = np.asarray(crossing_cols, np.int64)
    if cc.size and (cc.min() < 0 or cc.max() >= f.size):
        raise ValueError("hline_geometric_metrics: crossing_cols out of range of found_rows")
    d = np.full(f.shape, np.inf)
    with np.errstate(invalid="ignore"):
        np.minimum.at(d, cc, np.abs(f[cc] - cr))
    has_f = np.isfinite(f)
    n_f = int(has_f.sum())
    n_false = int((has_f & ~(d <= tol_px)).sum())
    return dict(false_fraction=n_false / n_f if n_f else 0.0, n_found=n_f, n_false=n_false)


def vline_precision_metrics(found_rows, found_cols, found_pol, true_rows, true_cols, true_pol, *,
                            tol_px: float = 0.5) -> dict:
    """Found V-line pixels with no true stripe-edge pixel of the same polarity in the same row
    within ``tol_px`` (the false side of :func:`vline_metrics`' recall).

    Parameters
    ----------
    found_rows, found_cols, found_pol : ndarray (N,)
        Found line pixels (row, sub-pixel column, polarity ±1).
    true_rows, true_cols, true_pol : ndarray (M,)
        True stripe-edge pixels (:func:`true_vedges`); pass all of them, foreground and
        background, when the found pixels run on both.
    tol_px : float, keyword-only
        Greatest |column − true column| of a true found pixel (default 0.5 px).

    Returns
    -------
    dict
        ``n_found``, ``n_false`` and ``false_fraction`` (of the found pixels; 0 when none is
        found). A found pixel 0.5–1.5 px off its true edge counts as false here (and as a miss
        in the recall).
    """
    fr = np.asarray(found_rows, np.int64)
    fc = np.asarray(found_cols, np.float64)
    fp = np.asarray(found_pol)
    tr = np.asarray(true_rows, np.int64)
    tc = np.asarray(true_cols, np.float64)
    tp = np.asarray(true_pol)
    dist = np.full(len(fr), np.inf)
    for p in (-1, 1):
        a, b = fp == p, tp == p
        dist[a], _ = match_row_points(fr[a], fc[a], tr[b], tc[b], tol_px)
    n_false = int((dist > tol_px).sum())
    return dict(n_found=int(len(fr)), n_false=n_false,
                false_fraction=n_false / len(fr) if len(fr) else 0.0)


def depth_edge_mask(true_depth_m: np.ndarray, *, jump_m: float = 0.05, radius_px: int = 2
                    ) -> np.ndarray:
    """Pixels within ``radius_px`` columns of a true depth discontinuity in their row.

    A discontinuity lies between two horizontally neighbouring pixels whose true depths differ
    by more than ``jump_m`` (a pixel with no surface, depth 0, against one with a surface counts
    too). Line pixels there sit on an occluding contour or on the subject's outline, where a
    pixel sees two surfaces and a V-line is either the contour itself (no stripe edge) or a
    stripe edge cut by it: the gross errors of the line depth concentrate there (see
    :func:`line_depth_split`).

    Parameters
    ----------
    true_depth_m : ndarray (H, W)
        True depth (0 = no surface).
    jump_m : float, keyword-only
        Least depth difference of a discontinuity (default 0.05 m, the gross-error limit).
    radius_px : int, keyword-only
        Columns on each side of the discontinuity that are marked (default 2).

    Returns
    -------
    ndarray (H, W) bool
    """
    z = np.asarray(true_depth_m, np.float64)
    jump = np.abs(np.diff(z, axis=1)) > jump_m                       # between c and c + 1
    k = int(radius_px)
    h, w = z.shape
    # Column x is marked when a jump lies between c and c + 1 for some c in [x − k, x + k − 1]:
    # a running count of the jumps over that window.
    cum = np.zeros((h, w + 2 * k), np.int64)
    cum[:, k + 1:k + w] = np.cumsum(jump, axis=1)
    cum[:, k + w:] = cum[:, k + w - 1:k + w]
    x = np.arange(w)
    return (cum[:, x + 2 * k] - cum[:, x]) > 0


def line_depth_split(depth_m: np.ndarray, true_depth_m: np.ndarray, near_edge: np.ndarray, *,
                     gross_m: float = 0.05) -> dict:
    """Gross line-depth errors apart on and off the true depth discontinuities.

    Parameters
    ----------
    depth_m, true_depth_m : ndarray (N,)
        Estimated (NaN where unidentified) and true depth of the line pixels on the foreground.
    near_edge : ndarray (N,) bool
        Which of them lie near a discontinuity (:func:`depth_edge_mask` at the pixel).
    gross_m : float, keyword-only
        Gross-error limit (default 0.05 m).

    Returns
    -------
    dict
        ``edge_share`` — the fraction of the identified pixels that lie near a discontinuity;
        ``gross_edge`` / ``gross_off_edge`` — the gross fraction among the identified pixels
        near / away from one; ``gross_edge_share`` — the fraction of all gross pixels that lie
        near one. NaN where a set is empty.
    """
    z = np.asarray(depth_m, np.float64)
    zt = np.asarray(true_depth_m, np.float64)
    e = np.asarray(near_edge, bool)
    idf = np.isfinite(z) & (z > 0) & (zt > 0)
    gross = idf & (np.abs(np.where(idf, z, 0.0) - zt) > gross_m)

    def frac(a, b):
        return float(a.sum() / b.sum()) if b.sum() else float("nan")

    return dict(edge_share=frac(idf & e, idf), gross_edge=frac(gross & e, idf & e),
                gross_off_edge=frac(gross & ~e, idf & ~e), gross_edge_share=frac(gross & e, gross))


def hline_plain_columns(depth_m: np.ndarray, laser_lit: np.ndarray, true_rows: np.ndarray, *,
                        height_px: float = 7.5, max_jump: float = 0.01,
                        max_fold: float = 0.002, min_lit: float = 0.6,
                        max_lit: float = 1.6) -> np.ndarray:
    """Columns whose true H-line lies on one plain surface: where a centre is well defined.

    Beside :func:`hline_metrics`, to tell the detector's misses from the truth's hard cases.
    In a column with a true line (:func:`true_hline_rows`), the band is *plain* when the rows
    within ⌈height_px/2⌉ + 1 of the true row all hold a surface (depth > 0) with no depth step
    (relative change between neighbouring rows at most ``max_jump``) and no fold (relative
    second difference at most ``max_fold``: a book's front turning into its top), and the lit
    pixels (``gt/ir_laser``) within ``height_px`` + 1 rows of it are one run of
    ``min_lit``–``max_lit`` band heights. Elsewhere (a band split over two surfaces, cut by an
    occluding edge or a shadow to a few lit rows, stretched over a grazing fold) the image does
    not fix the plane's crossing to a pixel, whatever the detector.

    Parameters
    ----------
    depth_m : ndarray (H, W)
        True depth, 0 where no surface.
    laser_lit : ndarray (H, W) bool
        Pixels lit by the laser band (``gt/ir_laser``).
    true_rows : ndarray (W,)
        The true line (:func:`true_hline_rows`), NaN where none.
    height_px : float
        Band height, pixels (default 7.5).
    max_jump, max_fold, min_lit, max_lit : float
        The thresholds above (defaults 0.01, 0.002, 0.6, 1.6).

    Returns
    -------
    ndarray (W,) bool
        True where the column has a true line on a plain surface.
    """
    z = np.asarray(depth_m, np.float64)
    lit = np.asarray(laser_lit, bool)
    t = np.asarray(true_rows, np.float64)
    H, W = z.shape
    out = np.zeros(W, bool)
    cols = np.flatnonzero(np.isfinite(t))
    if not len(cols):
        return out
    r0 = np.clip(np.rint(t[cols]).astype(np.int64), 0, H - 1)
    k = int(np.ceil(0.5 * height_px)) + 1
    rr = r0[:, None] + np.arange(-k, k + 1)[None, :]
    inside = (rr >= 0) & (rr < H)
    zw = np.where(inside, z[np.clip(rr, 0, H - 1), cols[:, None]], np.nan)
    ok = np.where(inside, zw > 0, True).all(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        d1 = np.abs(np.diff(zw, axis=1)) / zw[:, :-1]
        d2 = np.abs(np.diff(zw, 2, axis=1)) / zw[:, 1:-1]
    ok &= ~(d1 > max_jump).any(axis=1) & ~(d2 > max_fold).any(axis=1)
    kl = int(np.ceil(height_px)) + 1
    rl = r0[:, None] + np.arange(-kl, kl + 1)[None, :]
    lw = np.where((rl >= 0) & (rl < H), lit[np.clip(rl, 0, H - 1), cols[:, None]], False)
    n_lit = lw.sum(axis=1)
    idx = np.arange(lw.shape[1])[None, :]
    first = np.where(lw, idx, lw.shape[1]).min(axis=1)
    last = np.where(lw, idx, -1).max(axis=1)
    ok &= (n_lit > 0) & (last - first + 1 == n_lit)
    ok &= (n_lit >= min_lit * height_px) & (n_lit <= max_lit * height_px)
    out[cols] = ok
    return out


DENSE_CAUSES = ("wrong_line", "unresolved", "no_lines", "depth_step", "outline", "other")
"""The classes of :func:`dense_error_causes`, in the order a gross pixel is attributed."""


def dense_error_causes(depth_m: np.ndarray, true_depth_m: np.ndarray, true_mask: np.ndarray,
                       samples_m: np.ndarray, *, unresolved: np.ndarray | None = None,
                       gross_m: float = 0.05, near_px: float = 8.0, far_px: float = 16.0,
                       step_radius_px: int = 3, outline_px: float = 3.0) -> dict:
    """Where the gross errors of a dense depth map come from, one VIS frame.

    A covered foreground pixel (true foreground with depth, as :func:`dense_metrics` counts
    them) is gross if |z − z_true| > ``gross_m``. Each gross pixel goes to the first class of
    :data:`DENSE_CAUSES` that applies:

    ``wrong_line``
        the nearest wrong sample (|sample − z_true| > ``gross_m``: a misidentified line) is
        nearer than the nearest right one and at most ``near_px`` away;
    ``unresolved``
        a pixel of ``unresolved`` (line evidence of unknown depth, ``densify(...,
        return_details=True)["unresolved"]``) is nearer than any sample: the depth there is the
        neighbouring surface's, continued into a surface of its own (a swinging arm);
    ``no_lines``
        no right sample within ``far_px``;
    ``depth_step``
        within ``step_radius_px`` columns of a true depth discontinuity between two foreground
        pixels (:func:`depth_edge_mask`, jump ``gross_m``);
    ``outline``
        within ``outline_px`` of the true foreground's edge;
    ``other``.

    Parameters
    ----------
    depth_m, true_depth_m : ndarray (H, W)
        Dense and true depth, metres, 0 = none.
    true_mask : ndarray (H, W) bool
    samples_m : ndarray (H, W)
        The samples the dense map was interpolated from, metres, 0 = none
        (``densify(..., return_details=True)["samples"]``).
    unresolved : ndarray (H, W) bool, optional
    gross_m, near_px, far_px, step_radius_px, outline_px
        As above (metres, pixels).

    Returns
    -------
    dict
        ``n_covered``, ``n_gross``, and per class its count (``n_<class>``) and its share of
        the covered pixels (``<class>``); the shares add up to ``n_gross / n_covered``.
    """
    from scipy.ndimage import distance_transform_edt

    z = np.asarray(depth_m, np.float64)
    zt = np.asarray(true_depth_m, np.float64)
    fg = np.asarray(true_mask, bool) & (zt > 0)
    s = np.asarray(samples_m, np.float64)
    covered = fg & np.isfinite(z) & (z > 0)
    gross = covered & (np.abs(z - zt) > gross_m)
    out = {"n_covered": int(covered.sum()), "n_gross": int(gross.sum())}

    def dist_to(m):
        return distance_transform_edt(~m) if m.any() else np.full(m.shape, np.inf)

    has = np.isfinite(s) & (s > 0)
    wrong = has & (zt > 0) & (np.abs(s - zt) > gross_m)
    right = has & ~wrong
    d_right, d_wrong, d_any = dist_to(right), dist_to(wrong), dist_to(has)
    un = np.zeros(z.shape, bool) if unresolved is None else np.asarray(unresolved, bool)
    # steps between two foreground pixels only (the outline is a class of its own)
    with np.errstate(invalid="ignore"):
        edge = depth_edge_mask(np.where(fg, zt, np.nan), jump_m=gross_m, radius_px=step_radius_px)
    tests = {
        "wrong_line": (d_wrong < d_right) & (d_wrong <= near_px),
        "unresolved": dist_to(un & ~has) < d_any,
        "no_lines": d_right > far_px,
        "depth_step": edge,
        "outline": distance_transform_edt(fg) <= outline_px,
        "other": np.ones(z.shape, bool),
    }
    rest = gross.copy()
    n = max(out["n_covered"], 1)
    for name in DENSE_CAUSES:
        c = int((rest & tests[name]).sum())
        rest &= ~tests[name]
        out["n_" + name] = c
        out[name] = c / n
    return out


def hline_jump_distance(true_rows: np.ndarray, *, step_px: float = 2.0) -> np.ndarray:
    """Columns from each column to the nearest end of its piece of the true H-line.

    The true line (:func:`true_hline_rows`) is cut into pieces where its row changes by more
    than ``step_px`` between neighbouring columns or where it starts or ends (a column without
    a line, the image's border). A column next to such a jump is at distance 0 (the first or
    last column of its piece), the next one inwards at 1, and so on.

    Parameters
    ----------
    true_rows : ndarray (W,) float
        Row of the true line per column, NaN where none.
    step_px : float, keyword-only
        Least change of row between neighbouring columns that ends a piece (default 2).

    Returns
    -------
    ndarray (W,) int64
        Distance in columns (also defined where there is no line; meaningful where there is).
    """
    t = np.asarray(true_rows, np.float64)
    W = t.shape[0]
    has = np.isfinite(t)
    jump = np.zeros(W + 1, bool)   # jump[c]: between columns c − 1 and c
    jump[0] = jump[W] = True
    with np.errstate(invalid="ignore"):
        jump[1:W] = (has[1:] != has[:-1]) | (np.abs(t[1:] - t[:-1]) > float(step_px))
    jc = np.flatnonzero(jump)
    c = np.arange(W)
    j = np.searchsorted(jc, c, side="right")      # first jump right of column c
    left = c - jc[j - 1]
    right = jc[j] - 1 - c
    return np.minimum(left, right).astype(np.int64)
