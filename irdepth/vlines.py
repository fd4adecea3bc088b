"""V-line detection: the stripe edges of one IR frame as line segments (paper Section III.B).

Steps (:func:`edge_pixels` does 1–4 with NumPy, :func:`link_edges` 5–7; :func:`detect_vlines`
runs 1–5 in one compiled pass over the rows that the silhouette touches, then links with the
same compiled kernel — the two paths give the same segments):

1. **Horizontal gradient** — the difference of neighbouring columns after a [1, 2, 1]/4
   smoothing across rows, in 8-bit DN per pixel, located between the two columns. (A central
   difference, as in a Sobel filter, spans three columns; next to the subject's outline its
   peak is pulled further towards the outline's step: on the ``walk`` scene 51 % of the true
   edge pixels within 3 px of the outline end up more than 0.5 px off with it, 40 % with the
   two-column difference; 3.7 % and 2.7 % of the others.)
2. **Non-maximum suppression along the row** and a threshold on |gradient|.
3. **Sub-pixel position** of each edge pixel from |gradient| at the peak and its two
   neighbours: the vertex of the parabola through the logarithms of the three values (exact for a
   Gaussian-shaped gradient peak, which a blurred soft stripe edge gives; the plain parabola
   through the values, ``subpixel="parabola"``, is off by up to 0.03 px on such peaks). On the
   simulator's fronto-parallel board the median error is 0.05 px.
4. **Polarity**: the sign of the gradient (+1 dark→bright read left to right).
5. **Clipping to the silhouette**: edge pixels outside it are dropped.
6. **Linking** row to row into segments of one polarity (numba, :func:`_link_kernel`): a pixel
   of row r continues a segment whose last pixel is in row r − 1 within ``link_px`` of the
   segment's predicted column (its last column moved on by its slope, or straight down);
   competing claims (forks) are settled by distance, nearest first, one pixel per segment and
   row. A segment may skip up to ``max_gap_rows`` rows (a pixel lost to noise), or up to
   ``band_gap_rows`` rows inside the laser band — the band can wash the stripe edge out (a
   saturated camera) and the identification needs lines that run on above and below it — but
   only when the skipped pixels, along the predicted path, are all inside the silhouette: a
   segment never continues across a silhouette gap, so a foreground and a background line
   that happen to align stay apart. Skipped rows hold no pixel (rows increase, with holes). A
   jump of the edge's contrast by more than ``max_strength_ratio`` also ends a segment. The
   open segment ends are bucketed by predicted and by last column in each row, so that a pixel
   looks only at the ends within reach.
7. **Minimum length**: segments with fewer than ``min_length_px`` pixels are dropped.

Measured on the simulator (``bench/bench_features.py``, 30 frames, 640×480): recall of the true
foreground stripe-edge pixels within 0.5 px 0.919 (walk), 0.928 (objects), 0.999 (planes); 0.971
/ 0.940 / 0.999 of those ≥ 3 px from the outline. What is left is within 3 px of the outline:
there the shading falls towards the limb, the edge's dark side can lie beyond the outline, and a
stripe edge within a pixel of an occluding contour mixes with it (the gradient peak moves away
from the outline by 0.2–0.4 px at 2–4 px from it); and 0.7 % of the walk's segments join a
subject's edge to a wall edge that lines up with it inside the silhouette's rim.

Not every vertical edge is a stripe edge: the subject's outline and the border of its cast
shadow give segments too (METHOD.md, pitfalls); the identification stage must refuse them.
"""
from __future__ import annotations

import math

import cv2
import numba
import numpy as np

from irdepth.errors import InputError
from irdepth.hline import HEIGHT_PX, band_mask, check_mask, to_float_frame
from irdepth.types import HLine, VLines

__all__ = ["edge_pixels", "link_edges", "detect_vlines", "SUBPIXEL_METHODS"]

_ROWS_121 = np.array([[0.25], [0.5], [0.25]], np.float32)

SUBPIXEL_METHODS = ("gaussian", "parabola")
"""Sub-pixel estimators of the edge position along the row."""


# ----------------------------------------------------------------------------------------------
# Edge pixels
# ----------------------------------------------------------------------------------------------

def edge_pixels(frame, *, threshold: float = 3.0, subpixel: str = "gaussian"):
    """Edge pixels of one frame: thinned horizontal-gradient maxima with sub-pixel column.

    Parameters
    ----------
    frame : ndarray (H, W), uint8, uint16 or float
        One IR frame (see :func:`irdepth.hline.to_float_frame`).
    threshold : float, keyword-only
        Least |gradient|, 8-bit DN per pixel (default 3: about five times the gradient's noise at
        the simulator's noise; a stripe edge on the 70 %-albedo wall gives about 15, on the
        darkest clothing about 6).
    subpixel : {"gaussian", "parabola"}, keyword-only
        Peak estimator (see the module notes).

    Returns
    -------
    rows : ndarray (N,) int32
    cols_px : ndarray (N,) float64
        Sub-pixel column of the edge.
    polarity : ndarray (N,) int8
        +1 dark→bright, −1 bright→dark.
    strength : ndarray (N,) float32
        |gradient| at the peak, DN per pixel.

    Pixels are ordered by row, then column.
    """
    if subpixel not in SUBPIXEL_METHODS:
        raise InputError(f"subpixel must be one of {', '.join(SUBPIXEL_METHODS)}, "
                         f"got {subpixel!r}")
    img = to_float_frame(frame)
    # Horizontal gradient: [1, 2, 1]/4 across rows, then the difference of neighbouring columns,
    # which sits between them (column c + ½). Its support is two columns, not three as a
    # central difference's: an edge next to the subject's outline is less pulled by it.
    sm = cv2.filter2D(img, cv2.CV_32F, _ROWS_121, borderType=cv2.BORDER_REPLICATE)
    g = sm[:, 1:] - sm[:, :-1]  # (H, W − 1), at columns 0.5 … W − 1.5
    mag = np.abs(g)
    # Non-maximum suppression along the row (first and last column cannot be peaks).
    mid = mag[:, 1:-1]
    peak = (mid > mag[:, :-2]) & (mid >= mag[:, 2:]) & (mid > float(threshold))
    r, c = np.nonzero(peak)
    c = c + 1
    m0, m1, m2 = mag[r, c - 1], mag[r, c], mag[r, c + 1]
    # Sub-pixel position of the peak
    if subpixel == "gaussian":
        l0, l1, l2 = (np.log(np.maximum(x, 1e-3)) for x in (m0, m1, m2))
    else:
        l0, l1, l2 = m0, m1, m2
    den = l0 - 2.0 * l1 + l2
    with np.errstate(divide="ignore", invalid="ignore"):
        off = np.where(den < 0, 0.5 * (l0 - l2) / den, 0.0)
    off = np.clip(off, -0.5, 0.5)
    pol = np.where(g[r, c] > 0, 1, -1).astype(np.int8)
    return (r.astype(np.int32), c.astype(np.float64) + 0.5 + off.astype(np.float64), pol,
            m1.astype(np.float32))


@numba.njit(cache=True, nogil=True)
def _edge_kernel(img, threshold, gaussian, inside):
    """:func:`edge_pixels` in one pass, keeping only pixels whose rounded column is ``inside``.

    ``inside`` is an (H, W) uint8 image. Returns rows, cols_px, polarity, strength in row-major
    order (sorted by row, then column).
    """
    H, W = img.shape
    cap = 1024
    rows = np.empty(cap, np.int64)
    cols = np.empty(cap, np.float64)
    pols = np.empty(cap, np.int8)
    strs = np.empty(cap, np.float32)
    n = 0
    sm = np.empty(W, np.float32)
    mag = np.empty(max(W - 1, 1), np.float32)
    g = np.empty(max(W - 1, 1), np.float32)
    for r in range(H):
        # Only the span of the row that holds inside pixels (and two columns more each side).
        j0 = W
        j1 = -1
        for j in range(W):
            if inside[r, j]:
                j0 = min(j0, j)
                j1 = j
        if j1 < 0:
            continue
        j0 = max(j0 - 3, 0)
        j1 = min(j1 + 3, W - 1)
        # [1, 2, 1]/4 across rows (replicated at the top and bottom)
        ra = max(r - 1, 0)
        rb = min(r + 1, H - 1)
        for j in range(j0, j1 + 1):
            sm[j] = 0.25 * img[ra, j] + 0.5 * img[r, j] + 0.25 * img[rb, j]
        for j in range(j0, j1):
            g[j] = sm[j + 1] - sm[j]
            mag[j] = abs(g[j])
        for c in range(max(j0 + 1, 1), min(j1 - 1, W - 2)):
            m1 = mag[c]
            if not (m1 > threshold and m1 > mag[c - 1] and m1 >= mag[c + 1]):
                continue
            if inside[r, c] == 0 and inside[r, c + 1] == 0:
                continue  # the rounded column is c or c + 1
            m0 = mag[c - 1]
            m2 = mag[c + 1]
            if gaussian:
                l0 = math.log(max(m0, 1e-3))
                l1 = math.log(max(m1, 1e-3))
                l2 = math.log(max(m2, 1e-3))
            else:
                l0, l1, l2 = m0, m1, m2
            den = l0 - 2.0 * l1 + l2
            off = 0.5 * (l0 - l2) / den if den < 0 else 0.0
            off = min(max(off, -0.5), 0.5)
            col = c + 0.5 + off
            ci = min(max(int(np.rint(col)), 0), W - 1)
            if inside[r, ci] == 0:
                continue
            if n == cap:
                cap *= 2
                rows2 = np.empty(cap, np.int64)
                cols2 = np.empty(cap, np.float64)
                pols2 = np.empty(cap, np.int8)
                strs2 = np.empty(cap, np.float32)
                rows2[:n] = rows[:n]
                cols2[:n] = cols[:n]
                pols2[:n] = pols[:n]
                strs2[:n] = strs[:n]
                rows, cols, pols, strs = rows2, cols2, pols2, strs2
            rows[n] = r
            cols[n] = col
            pols[n] = 1 if g[c] > 0 else -1
            strs[n] = m1
            n += 1
    return rows[:n].copy(), cols[:n].copy(), pols[:n].copy(), strs[:n].copy()


# ----------------------------------------------------------------------------------------------
# Linking (compiled)
# ----------------------------------------------------------------------------------------------

@numba.njit(cache=True, nogil=True)
def _link_kernel(rows, cols, pols, strength, row_start, inside, band, H, link_px, start_px,
                 max_gap, band_gap, max_ratio, max_slope):
    """Segment id of every edge pixel (pixels sorted by row, then column).

    ``row_start[r]:row_start[r + 1]`` are the pixels of row r; ``inside`` and ``band`` are
    (H, W) uint8 images. The open segment ends (last pixel within the last ``max(max_gap,
    band_gap) + 1`` rows) are sorted twice in each row, by predicted column and by last column,
    so that each pixel looks only at the ends within reach of either. Returns (seg_of_pixel
    (N,), n_segments).
    """
    n = rows.shape[0]
    W = inside.shape[1]
    seg = np.full(n, -1, np.int64)
    seg_last = np.empty(n, np.int64)      # last pixel of each segment
    seg_slope = np.zeros(n, np.float64)   # columns per row, smoothed
    seg_len = np.zeros(n, np.int64)
    seg_claim = np.full(n, -1, np.int64)  # row in which the segment was last extended
    seen = np.full(n, -1, np.int64)       # pixel that last looked at a segment
    open_ids = np.empty(n, np.int64)
    n_open = 0
    n_seg = 0
    reach = max(max_gap, band_gap)
    # Greatest distance of a linkable pixel from an end's prediction or from its last column.
    tol_max = max(link_px, start_px) + 0.15 * reach
    cap = 256
    pc = np.empty(cap, np.float64)
    pp = np.empty(cap, np.int64)
    ps = np.empty(cap, np.int64)
    # Buckets of 4 columns.
    inv_bw = 0.25
    nb = (W + 3) // 4
    key = np.empty(n, np.int64)
    cnt_p = np.zeros(W + 1, np.int64)
    cnt_l = np.zeros(W + 1, np.int64)
    fill = np.zeros(W + 1, np.int64)
    idx_p = np.empty(n, np.int64)
    idx_l = np.empty(n, np.int64)
    for r in range(H):
        # Close the segments that can no longer continue: past the noise allowance, only an
        # end followed by the laser band may wait longer.
        k = 0
        for q in range(n_open):
            s = open_ids[q]
            j = seg_last[s]
            rl = rows[j]
            keep = rl >= r - 1 - max_gap
            if not keep and rl >= r - 1 - reach and rl + 1 < H:
                cl = min(max(int(cols[j] + 0.5), 0), W - 1)
                keep = band[rl + 1, cl] != 0
            if keep:
                open_ids[k] = s
                k += 1
        n_open = k
        a = row_start[r]
        b = row_start[r + 1]
        if a == b:
            continue
        npairs = 0
        if n_open > 0:
            # Bucket the open ends by predicted column and by last column (counting sort).
            for pass_ in range(2):
                cnt = cnt_p if pass_ == 0 else cnt_l
                idx = idx_p if pass_ == 0 else idx_l
                cnt[:nb + 1] = 0
                for q in range(n_open):
                    s = open_ids[q]
                    j = seg_last[s]
                    x = cols[j] + seg_slope[s] * (r - rows[j]) if pass_ == 0 else cols[j]
                    key[q] = min(max(int(math.floor(x * inv_bw)), 0), nb - 1)
                    cnt[key[q] + 1] += 1
                for t in range(nb):
                    cnt[t + 1] += cnt[t]
                for t in range(nb + 1):
                    fill[t] = cnt[t]
                for q in range(n_open):
                    idx[fill[key[q]]] = q
                    fill[key[q]] += 1
            for i in range(a, b):
                k0 = min(max(int(math.floor((cols[i] - tol_max) * inv_bw)), 0), nb - 1)
                k1 = min(max(int(math.floor((cols[i] + tol_max) * inv_bw)), 0), nb - 1)
                for pass_ in range(2):
                    cnt = cnt_p if pass_ == 0 else cnt_l
                    idx = idx_p if pass_ == 0 else idx_l
                    for q in range(cnt[k0], cnt[k1 + 1]):
                        s = open_ids[idx[q]]
                        if seen[s] == i:
                            continue
                        seen[s] = i
                        j = seg_last[s]
                        if pols[j] != pols[i]:
                            continue
                        # Straight on along the slope, or straight down (the slope of the last
                        # rows before a gap can be off where the band's edge disturbs them).
                        pred = cols[j] + seg_slope[s] * (r - rows[j])
                        d = min(abs(cols[i] - pred), abs(cols[i] - cols[j]))
                        gap = r - rows[j] - 1
                        # Across a gap the prediction is less sure: 0.15 px more per skipped row.
                        if d > (link_px if seg_len[s] > 1 else start_px) + 0.15 * gap:
                            continue
                        # A jump in contrast ends a segment, except in the band (whose light
                        # changes the contrast).
                        ci = min(max(int(cols[i] + 0.5), 0), W - 1)
                        cj = min(max(int(cols[j] + 0.5), 0), W - 1)
                        if max_ratio > 0 and band[r, ci] == 0 and band[rows[j], cj] == 0 and (
                                strength[i] > max_ratio * strength[j]
                                or strength[j] > max_ratio * strength[i]):
                            continue
                        if gap > 0:
                            # Skipped rows: inside the silhouette along the predicted path, and
                            # within the noise allowance or inside the laser band.
                            ok = True
                            all_band = True
                            for t in range(1, gap + 1):
                                ct = int(cols[j] + seg_slope[s] * t + 0.5)
                                if ct < 0 or ct >= W or inside[rows[j] + t, ct] == 0:
                                    ok = False
                                    break
                                if band[rows[j] + t, ct] == 0:
                                    all_band = False
                            if not ok:
                                continue
                            if gap > max_gap and not (all_band and gap <= band_gap):
                                continue
                        if npairs == cap:
                            cap2 = 2 * cap
                            pc2 = np.empty(cap2, np.float64)
                            pp2 = np.empty(cap2, np.int64)
                            ps2 = np.empty(cap2, np.int64)
                            pc2[:cap] = pc
                            pp2[:cap] = pp
                            ps2[:cap] = ps
                            pc, pp, ps, cap = pc2, pp2, ps2, cap2
                        pc[npairs] = d + 0.25 * gap
                        pp[npairs] = i
                        ps[npairs] = s
                        npairs += 1
        # Settle forks: nearest claims first, one pixel per segment and one segment per pixel.
        order2 = np.argsort(pc[:npairs])
        for q in range(npairs):
            k = order2[q]
            i = pp[k]
            s = ps[k]
            if seg[i] >= 0 or seg_claim[s] == r:
                continue
            j = seg_last[s]
            step = (cols[i] - cols[j]) / (rows[i] - rows[j])
            if seg_len[s] > 1:
                step = 0.7 * seg_slope[s] + 0.3 * step
            seg_slope[s] = min(max(step, -max_slope), max_slope)
            seg[i] = s
            seg_last[s] = i
            seg_len[s] += 1
            seg_claim[s] = r
        # Unclaimed pixels start segments.
        for i in range(a, b):
            if seg[i] < 0:
                seg[i] = n_seg
                seg_last[n_seg] = i
                seg_slope[n_seg] = 0.0
                seg_len[n_seg] = 1
                open_ids[n_open] = n_seg
                n_open += 1
                n_seg += 1
    return seg, n_seg


def link_edges(rows, cols_px, polarity, shape, *, strength=None, inside=None, band=None,
               link_px: float = 1.0, start_link_px: float = 1.5, max_slope: float = 3.0,
               max_gap_rows: int = 1, band_gap_rows: int = 12,
               max_strength_ratio: float = 2.5, min_length_px: int = 8) -> VLines:
    """Link edge pixels row to row into V-line segments of one polarity.

    Parameters
    ----------
    rows, cols_px, polarity : ndarray (N,)
        Edge pixels (as from :func:`edge_pixels`), any order.
    shape : (H, W)
        The frame's shape.
    strength : ndarray (N,), optional, keyword-only
        |gradient| of each pixel; with ``max_strength_ratio`` it stops a segment where the
        edge's contrast jumps (a stripe edge on the subject meeting one on the wall behind).
    inside : ndarray (H, W) bool, optional, keyword-only
        Where segments may run (the silhouette); None: everywhere. Pixels outside are dropped
        and no gap is bridged across a pixel outside.
    band : ndarray (H, W) bool, optional, keyword-only
        The laser band, where gaps of up to ``band_gap_rows`` are bridged.
    link_px : float, keyword-only
        Greatest column distance from the segment's predicted column (its last column moved on
        by its slope), pixels (default 1).
    start_link_px : float, keyword-only
        The same for a segment's second pixel, when it has no slope yet (default 1.5).
    max_slope : float, keyword-only
        Bound of a segment's slope, columns per row (default 3).
    max_gap_rows : int, keyword-only
        Rows a segment may skip anywhere (default 1: a pixel lost to noise).
    band_gap_rows : int, keyword-only
        Rows a segment may skip inside the band (default 12: the band's height plus its margins).
    max_strength_ratio : float, keyword-only
        Greatest ratio of the strengths of two linked pixels (default 2.5; 0 = no limit).
    min_length_px : int, keyword-only
        Least number of pixels of a kept segment (default 8).

    Returns
    -------
    VLines
        Segments ordered by their first pixel (row, then column); each segment's pixels by row.

    Raises
    ------
    InputError
        Arrays of different lengths, pixels outside the frame, masks of another size, bad
        parameters.
    """
    H, W = int(shape[0]), int(shape[1])
    r = np.asarray(rows, np.int64).ravel()
    c = np.asarray(cols_px, np.float64).ravel()
    p = np.asarray(polarity, np.int8).ravel()
    st = np.ones(len(r), np.float64) if strength is None else \
        np.asarray(strength, np.float64).ravel()
    if not (len(r) == len(c) == len(p) == len(st)):
        raise InputError(f"link_edges: rows, cols_px, polarity and strength differ in length "
                         f"({len(r)}, {len(c)}, {len(p)}, {len(st)})")
    if len(r) and (r.min() < 0 or r.max() >= H or not np.isfinite(c).all()
                   or c.min() < -0.5 or c.max() > W - 0.5):
        raise InputError(f"link_edges: edge pixels lie outside the {W}×{H} frame")
    _check_link_params(link_px, start_link_px, max_slope, max_gap_rows, band_gap_rows,
                       min_length_px)
    ins = np.ones((H, W), np.uint8) if inside is None else \
        check_mask(inside, "silhouette", (H, W)).view(np.uint8)
    bnd = np.zeros((H, W), np.uint8) if band is None else \
        check_mask(band, "band", (H, W)).view(np.uint8)

    # Clip to the silhouette
    ci = np.clip(np.rint(c).astype(np.int64), 0, W - 1)
    keep = ins[r, ci] > 0
    r, c, p, st = r[keep], c[keep], p[keep], st[keep]
    order = np.lexsort((c, r))
    r, c, p, st = r[order], c[order], p[order], st[order]
    return _link(r, c, p, st, ins, bnd, H, link_px, start_link_px, max_slope, max_gap_rows,
                 band_gap_rows, max_strength_ratio if strength is not None else 0.0,
                 min_length_px)


def _check_link_params(link_px, start_link_px, max_slope, max_gap_rows, band_gap_rows,
                       min_length_px) -> None:
    for name, v in (("link_px", link_px), ("start_link_px", start_link_px),
                    ("max_slope", max_slope)):
        if not (math.isfinite(v) and v > 0):
            raise InputError(f"{name} must be a positive number, got {v!r}")
    if int(max_gap_rows) < 0 or int(band_gap_rows) < 0 or int(min_length_px) < 1:
        raise InputError("max_gap_rows and band_gap_rows must be >= 0, min_length_px >= 1")


def _link(r, c, p, st, ins, bnd, H, link_px, start_link_px, max_slope, max_gap_rows,
          band_gap_rows, max_strength_ratio, min_length_px) -> VLines:
    """Link edge pixels sorted by row, then column (see :func:`link_edges`)."""
    if len(r) == 0:
        return VLines.empty()
    row_start = np.searchsorted(r, np.arange(H + 1)).astype(np.int64)

    # Linking
    seg, n_seg = _link_kernel(r, c, p, st, row_start, ins, bnd, H, float(link_px),
                              float(start_link_px), int(max_gap_rows), int(band_gap_rows),
                              float(max_strength_ratio), float(max_slope))

    # Minimum length; group by segment (a stable sort keeps each segment's rows increasing).
    good = np.bincount(seg, minlength=n_seg) >= int(min_length_px)
    sel = good[seg]
    seg, r, c, p = (np.cumsum(good) - 1)[seg[sel]], r[sel], c[sel], p[sel]
    order = np.argsort(seg, kind="stable")
    seg, r, c, p = seg[order], r[order], c[order], p[order]
    n = int(good.sum())
    start = np.zeros(n + 1, np.int64)
    start[1:] = np.cumsum(np.bincount(seg, minlength=n))
    pol = p[start[:-1]] if n else np.zeros(0, np.int8)
    return VLines(row=r.astype(np.int32), col_px=c, start=start, polarity=pol.astype(np.int8))

def detect_vlines(frame, silhouette=None, *, hline: HLine | None = None, threshold: float = 3.0,
                  subpixel: str = "gaussian", link_px: float = 1.0, start_link_px: float = 1.5,
                  max_slope: float = 3.0, max_gap_rows: int = 1, band_gap_rows: int = 12,
                  max_strength_ratio: float = 2.5, min_length_px: int = 8,
                  band_height_px: float = HEIGHT_PX) -> VLines:
    """V-line segments of one IR frame, clipped to its silhouette.

    Parameters
    ----------
    frame : ndarray (H, W), uint8, uint16 or float
        The IR frame.
    silhouette : ndarray (H, W) bool, optional
        The IR silhouette (:func:`irdepth.silhouette.ir_silhouette`); None: the whole frame.
    hline : HLine, optional, keyword-only
        The frame's H-line; its band (``band_height_px`` plus 2 px each side) is where gaps of
        up to ``band_gap_rows`` are bridged.
    threshold, subpixel : keyword-only
        See :func:`edge_pixels` (defaults 3 DN/px, ``"gaussian"``).
    link_px, start_link_px, max_slope, max_gap_rows, band_gap_rows, max_strength_ratio, \
min_length_px : keyword-only
        See :func:`link_edges`.
    band_height_px : float, keyword-only
        Height of the band around ``hline``, pixels (default 7.5).

    Returns
    -------
    VLines
        Segments with one pixel per row (rows increasing, with holes where a gap was bridged),
        sub-pixel columns and polarity.

    Raises
    ------
    InputError
        Bad frame, a silhouette or H-line of another size, or bad parameters.

    Examples
    --------
    >>> import numpy as np
    >>> from irdepth.vlines import detect_vlines
    >>> img = np.zeros((40, 64), np.uint8)
    >>> img[:, 20:36] = 200                      # one bright stripe: two edges
    >>> v = detect_vlines(img)
    >>> v.n_segments, v.polarity.tolist()
    (2, [1, -1])
    >>> [round(float(np.median(v.segment(s)[1])), 2) for s in range(2)]
    [19.5, 35.5]
    """
    img = to_float_frame(frame, "frame")
    H, W = img.shape
    if subpixel not in SUBPIXEL_METHODS:
        raise InputError(f"subpixel must be one of {', '.join(SUBPIXEL_METHODS)}, "
                         f"got {subpixel!r}")
    ins = np.ones((H, W), np.uint8) if silhouette is None else \
        check_mask(silhouette, "silhouette", (H, W)).view(np.uint8)
    band = np.zeros((H, W), np.uint8) if hline is None else \
        band_mask(hline, (H, W), height_px=band_height_px).view(np.uint8)
    _check_link_params(link_px, start_link_px, max_slope, max_gap_rows, band_gap_rows,
                       min_length_px)
    # Edge pixels inside the silhouette, already in row-major order.
    r, c, p, st = _edge_kernel(img, np.float32(threshold), subpixel == "gaussian", ins)
    return _link(r, c, p, st.astype(np.float64), ins, band, H, link_px, start_link_px,
                 max_slope, max_gap_rows, band_gap_rows, max_strength_ratio, min_length_px)
