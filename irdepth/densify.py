"""Dense depth inside the VIS silhouette from the projected depth lines (paper Section IV, step 3).

The projected lines (:func:`irdepth.project.project_lines_to_vis`) are nearly vertical and about
half a stripe period apart, so the gaps to fill are mostly horizontal. The depth must fill the
silhouette to its boundary and must not bleed across the boundary or across depth edges (an
arm in front of the torso).

Interpolators, by name (:data:`DENSIFY_METHODS`; :func:`densify` fails loudly on another name):

``rowwise``
    Per image row, per run of silhouette pixels: linear between neighbouring samples; two
    neighbours are not joined (a depth edge) where their depths differ by more than
    ``max_jump_m`` (plus ``max_slope`` per pixel of gap) and the samples on each side, their
    slope continued across the gap, do not predict the change (a steep rim continues its
    neighbours' trend, a jump between two surfaces does not) — each side keeps its own
    surface up to the split, the
    strongest colour edge between them when ``rgb`` is given, else the midpoint. From a surface
    piece's outermost sample to its bound the depth is extrapolated; where the bound is an
    occluding contour (the silhouette's edge, the near side of a depth edge) the surface turns
    away from the camera, and a circle tangent to the viewing ray there, through the two
    outermost samples, gives the depth (``focal_px`` gives the metric scale it needs), unless
    the piece is flat (a face ending in an edge: the line through the two outermost samples
    explains the next one and the circle does not). Runs whose line dropped out are then
    filled along the columns from the rows above and below; what is left (regions the stripe
    light does not reach) from the filled pixels beside it.
``membrane``
    A membrane (Laplace) solve: minimise Σ w_p (z_p − d_p)² + μ Σ (z_p − r_p)² +
    λ Σ c_pq (z_p − z_q)² over 4-neighbour pairs of silhouette pixels, the samples d_p soft
    constraints weighted by their confidence, r the ``rowwise`` result as a weak prior (it keeps
    the contour profile); c_pq is 1 along rows, ``vertical_weight`` along columns and 0 across
    the depth edges the row pass found. Matrix-free conjugate gradients from r. Evens out noise
    and drop-outs that the row pass leaves as streaks.
``guided`` (default when ``rgb`` is given)
    ``membrane`` with colour-guided pair weights c_pq · exp(−‖I_p − I_q‖² / (2 σ_c²)), so that
    the membrane does not smooth across colour edges. Needs ``rgb``.

Measured on simulated sequences with truth-derived lines (``bench/bench_dense.py``), ``guided``
and ``membrane`` have the lowest 90th-percentile error, ``rowwise`` is about twice as fast.

Before interpolating, a robust filter (:func:`filter_lines`) drops samples that disagree with
the median of their own line (the samples above and below them) by more than ``outlier_m``.

Real IR stages leave many lines unidentified (on the simulated walk about 40 % of the line
pixels found). Given as ``candidates`` (:func:`irdepth.project.project_candidates_to_vis`: each
unidentified segment under every known plane of its polarity), :func:`densify` keeps, round by
round, the hypothesis of a segment that lies on the dense surface near the samples
(:func:`resolve_candidates`) and interpolates again. Silhouette regions that no sample reaches
take the depth of the nearest filled pixel within ``orphan_reach_lines`` line spacings
(:func:`fill_orphans`).
"""
from __future__ import annotations

from typing import Callable

import math

import cv2
import numba
import numpy as np

from irdepth.errors import InputError
from irdepth.project import LineCandidates, line_spacing_px

__all__ = ["densify", "DENSIFY_METHODS", "DEFAULT_METHOD", "densify_rowwise", "densify_membrane",
           "densify_guided", "filter_lines", "resolve_candidates", "fill_orphans"]

DEFAULT_METHOD = "guided"
"""The interpolator :func:`densify` uses when given the colour frame (``membrane`` without it)."""


# ----------------------------------------------------------------------------------------------
# Compiled kernels
# ----------------------------------------------------------------------------------------------

# Extrapolation modes of the row kernel
_NONE, _NEAREST, _LINEAR, _CONTOUR = -1, 0, 1, 2


@numba.njit(cache=True, nogil=True)
def _end_profile(out, i, c_out, z_out, c_in, z_in, c_end, step, mode, max_px, max_extrap_m,
                 fx_px, min_contour_slope, c_3, z_3, width_px, contour_fit_m, contour_px):
    """Fill row i from the outermost sample (c_out, z_out) of a surface piece to its bound c_end.

    (c_in, z_in) is the piece's next sample inwards (c_in < 0: none), (c_3, z_3) the one after
    it (c_3 < 0: none); ``width_px`` is the piece's width from bound to bound. ``step`` is +1
    going right, −1 going left. ``mode``: _NONE fills nothing, _NEAREST holds z_out, _LINEAR
    continues the slope of the two outermost samples (the change clamped to ±max_extrap_m),
    _CONTOUR fits an occluding contour (else falls back to _LINEAR). A bound farther than
    ``max_px`` (> 0) pixels is not reached: only max_px pixels are filled, and not as a contour
    — except a contour bound at most ``contour_px`` (> max_px) pixels away.
    """
    n_px = (c_end - c_out) * step
    if n_px <= 0 or mode == _NONE:
        return
    if mode == _CONTOUR and contour_px > max_px and n_px <= contour_px:
        pass
    elif max_px > 0 and n_px > max_px:
        n_px = max_px
        if mode == _CONTOUR:
            mode = _LINEAR
    if mode == _CONTOUR and c_in >= 0 and fx_px > 0:
        # Occluding contour: the surface turns away and is tangent to the viewing ray half a
        # pixel beyond the bound. A circle in the row's (x, z) plane, tangent there, through
        # the two outermost samples: with d the distance to the contour and y = z − z_out,
        # d² − 2Rd + (y − f)² = 0 at both samples gives a quadratic in f = z_contour − z_out.
        s_m = z_out / fx_px                       # metres per pixel at this depth
        gap = (c_out - c_in) * step
        d2 = (n_px + 0.5) * s_m
        d1 = d2 + gap * s_m
        y1 = z_in - z_out                         # < 0 where the surface recedes outwards
        steep = -y1 >= min_contour_slope * (d1 - d2)
        if steep or contour_fit_m > 0.0:
            qa = d2 - d1
            qb = -2.0 * d2 * y1
            qc = d1 * d2 * (d1 - d2) + d2 * y1 * y1
            disc = qb * qb - 4.0 * qa * qc
            if disc >= 0.0:
                r1 = (-qb + np.sqrt(disc)) / (2.0 * qa)
                r2 = (-qb - np.sqrt(disc)) / (2.0 * qa)
                f = -1.0
                if r1 >= 0.0:
                    f = r1
                if r2 >= 0.0 and (f < 0.0 or r2 < f):
                    f = r2
                ok = 0.0 <= f <= max_extrap_m
                R = (d2 * d2 + f * f) / (2.0 * d2) if ok else 0.0
                if ok and not steep:
                    # Not receding: a limb whose two outermost samples straddle its axis, or
                    # a flat face ending in an edge. A flat face: the straight line through
                    # the two samples explains the third sample and the circle does not;
                    # with two samples, the piece spans more than the circle's diameter.
                    if c_3 >= 0:
                        d3 = d1 + (c_in - c_3) * step * s_m
                        q3 = 2.0 * R * d3 - d3 * d3
                        err_l = abs(z_in + y1 * (d3 - d1) / (d1 - d2) - z_3)
                        ok = err_l > contour_fit_m or (
                            q3 >= 0.0 and abs(z_out + f - np.sqrt(q3) - z_3) <= contour_fit_m)
                    else:
                        ok = width_px * s_m <= 2.0 * R + 2.0 * s_m
                if ok:
                    e = z_out + f
                    for k in range(1, n_px + 1):
                        d = (n_px + 0.5 - k) * s_m
                        q = 2.0 * R * d - d * d
                        out[i, c_out + step * k] = e - np.sqrt(q if q > 0.0 else 0.0)
                    return
    sl = 0.0
    if mode >= _LINEAR and c_in >= 0:
        sl = (z_out - z_in) / ((c_out - c_in) * step)
    for k in range(1, n_px + 1):
        e = sl * k
        if e > max_extrap_m:
            e = max_extrap_m
        elif e < -max_extrap_m:
            e = -max_extrap_m
        out[i, c_out + step * k] = z_out + e


@numba.njit(cache=True, nogil=True)
def _cylinder(out, i, lo, hi, c0, z0, fx_px, max_extrap_m):
    """One sample on a piece bounded by contours on both sides (a limb crossed by one line):
    a cylinder whose contours are the piece's ends, through the sample."""
    s_m = z0 / fx_px
    R = 0.5 * (hi - lo + 1) * s_m
    uc = 0.5 * (lo + hi)
    q0 = R * R - ((c0 - uc) * s_m) ** 2
    p0 = np.sqrt(q0 if q0 > 0.0 else 0.0)
    for j in range(lo, hi + 1):
        q = R * R - ((j - uc) * s_m) ** 2
        rise = p0 - np.sqrt(q if q > 0.0 else 0.0)
        out[i, j] = z0 + (rise if rise < max_extrap_m else max_extrap_m)


@numba.njit(cache=True, nogil=True)
def _plain_joined(c, z, k, jt):
    """Samples k and k + 1 are one surface by the plain test |Δz| ≤ jt[0] + jt[1]·gap."""
    return abs(z[k + 1] - z[k]) <= jt[0] + jt[1] * (c[k + 1] - c[k])


@numba.njit(cache=True, nogil=True)
def _explains(q, a, jt):
    """A side whose own slope, continued across the gap, predicts the depth change q (from its
    sample at the gap to the far sample) explains the actual change a of the same sign if a
    convex surface can: receding (q > 0, towards an occluding contour, where the slope
    grows) a ≤ (1 + jt[3])·q + jt[2]; approaching (q < 0, away from a contour, where the
    slope flattens) |a| ≤ |q| + jt[2]."""
    if q * a <= 0.0:
        return False
    if q > 0.0:
        return a <= (1.0 + jt[3]) * q + jt[2]
    return -a <= -q + jt[2]


@numba.njit(cache=True, nogil=True)
def _joined(c, z, k, left_joined, jt):
    """Samples k and k + 1 of a row (columns c, depths z) lie on one surface.

    ``jt`` = (max_jump_m, max_slope, explained_m, explained_ratio, max_explained_m,
    max_explained_slope, explained_reach, lone_jump_m, lone_slope). A change
    |Δz| ≤ jt[0] + jt[1]·gap is one surface, one above jt[4] + jt[5]·gap a depth edge. In
    between, the sides judge: the pair (k − 1, k) if it was joined (``left_joined``) and the
    pair (k + 1, k + 2) if it passes the plain test; each continues its own slope across the
    gap (over at most jt[6] times its own width) and must explain the change
    (:func:`_explains`). One surface if every side that judges explains it; if none judges,
    |Δz| ≤ jt[7] + jt[8]·gap decides. A steep but continuous surface — a sphere's or a
    limb's rim, whose samples recede ever faster towards the contour — continues both
    neighbours' trends; a jump between two surfaces (an arm in front of the torso) is what
    the far surface's own trend does not predict.
    """
    g = c[k + 1] - c[k]
    dz = z[k + 1] - z[k]
    if abs(dz) <= jt[0] + jt[1] * g:
        return True
    if abs(dz) > jt[4] + jt[5] * g:
        return False
    judged = False
    if left_joined and k >= 1:
        b = c[k] - c[k - 1]
        if not _explains((z[k] - z[k - 1]) / b * min(g, jt[6] * b), dz, jt):
            return False
        judged = True
    if k + 2 < len(c) and _plain_joined(c, z, k + 1, jt):
        b = c[k + 2] - c[k + 1]
        if not _explains(-(z[k + 2] - z[k + 1]) / b * min(g, jt[6] * b), -dz, jt):
            return False
        judged = True
    return judged or abs(dz) <= jt[7] + jt[8] * g


@numba.njit(cache=True, nogil=True)
def _fill_run(out, edges, i, lo, hi, z, c, rgb, edge_rows, jt, extrap, max_px, max_gap,
              max_extrap_m, fx_px, min_contour_slope, max_cylinder_m, contour_fit_m, contour_px):
    """Fill out[i, lo:hi+1], one run of silhouette pixels, from its samples (columns c, sorted).

    The samples fall into surface pieces where neighbours fail the jump test (:func:`_joined`,
    thresholds ``jt``) or are more than ``max_gap`` > 0 apart; inside a piece the depth is
    linear between samples; each piece is extrapolated (mode ``extrap``, at most ``max_px``
    > 0 pixels) to its bounds: the run's ends, or the split between two pieces (if ``rgb``
    is not empty, the column of the largest colour step ‖I(u) − I(u − 1)‖² summed over
    ``edge_rows`` rows above and below, else the midpoint; two pieces too far apart are not
    extended towards each other). Run ends away from the image border, and the nearer side
    of a split, are occluding contours (mode _CONTOUR if ``extrap`` is _CONTOUR).
    ``edges[i, u]`` is set to 1 where a depth edge splits the row between u − 1 and u.
    """
    n = len(c)
    w = out.shape[1]
    cont = extrap                                      # mode at an occluding contour
    flat = extrap if extrap < _CONTOUR else _LINEAR    # elsewhere (image border, far side)
    left_bound = lo
    left_mode = cont if lo > 0 else flat
    k = 0
    while k < n:
        s = k
        while k + 1 < n and (max_gap <= 0 or c[k + 1] - c[k] <= max_gap) and \
                _joined(c, z, k, k > s, jt):
            c0, c1 = c[k], c[k + 1]
            for j in range(c0, c1):
                out[i, j] = z[k] + (j - c0) / (c1 - c0) * (z[k + 1] - z[k])
            k += 1
        e = k
        out[i, c[e]] = z[e]
        # This piece's right bound, and the next piece's left bound
        if e == n - 1:
            right_bound = hi
            right_mode = cont if hi < w - 1 else flat
            next_bound, next_mode = hi + 1, flat
        elif max_gap > 0 and c[e + 1] - c[e] > max_gap:
            right_bound, right_mode = c[e], _NONE
            next_bound, next_mode = c[e + 1], _NONE
        else:
            # Depth edge: split at the strongest colour edge, or the midpoint
            c0, c1 = c[e], c[e + 1]
            split = (c0 + c1 + 1) // 2
            if rgb.shape[0] > 0 and c1 - c0 > 1:
                best = -1.0
                h = rgb.shape[0]
                for j in range(c0 + 1, c1 + 1):
                    g = 0.0
                    for a in range(max(0, i - edge_rows), min(h, i + edge_rows + 1)):
                        for ch in range(3):
                            dv = float(rgb[a, j, ch]) - float(rgb[a, j - 1, ch])
                            g += dv * dv
                    if g > best:
                        best = g
                        split = j
            edges[i, split] = 1
            right_bound = split - 1
            right_mode = cont if z[e] < z[e + 1] else flat
            next_bound = split
            next_mode = cont if z[e + 1] < z[e] else flat
        if (s == e and cont == _CONTOUR and left_mode == _CONTOUR and right_mode == _CONTOUR
                and fx_px > 0 and (right_bound - left_bound + 1) * z[s] / fx_px <= max_cylinder_m
                and (max_px <= 0 or max(c[s] - left_bound, right_bound - c[s])
                     <= max(max_px, contour_px))):
            _cylinder(out, i, left_bound, right_bound, c[s], z[s], fx_px, max_extrap_m)
        else:
            width = right_bound - left_bound + 1
            ci = c[s + 1] if e > s else -1
            zi = z[s + 1] if e > s else 0.0
            c3 = c[s + 2] if e > s + 1 else -1
            z3 = z[s + 2] if e > s + 1 else 0.0
            _end_profile(out, i, c[s], z[s], ci, zi, left_bound, -1, left_mode, max_px,
                         max_extrap_m, fx_px, min_contour_slope, c3, z3, width, contour_fit_m, contour_px)
            ci = c[e - 1] if e > s else -1
            zi = z[e - 1] if e > s else 0.0
            c3 = c[e - 2] if e > s + 1 else -1
            z3 = z[e - 2] if e > s + 1 else 0.0
            _end_profile(out, i, c[e], z[e], ci, zi, right_bound, 1, right_mode, max_px,
                         max_extrap_m, fx_px, min_contour_slope, c3, z3, width, contour_fit_m, contour_px)
        left_bound, left_mode = next_bound, next_mode
        k = e + 1


@numba.njit(cache=True, nogil=True)
def _rowwise_kernel(mask, samples, rgb, edge_rows, jt, extrap, max_px, max_gap,
                    max_extrap_m, fx_px, min_contour_slope, max_cylinder_m, contour_fit_m,
                    contour_px, out, edges):
    """Row pass: ``out`` receives the interpolated depth of every run with a sample; pixels it
    does not reach keep their value; ``edges`` marks the depth edges (see :func:`_fill_run`)."""
    h, w = mask.shape
    cbuf = np.empty(w, np.int64)
    zbuf = np.empty(w, np.float64)
    for i in range(h):
        j = 0
        while j < w:
            if mask[i, j] == 0:
                j += 1
                continue
            lo = j
            n = 0
            while j < w and mask[i, j] != 0:
                if samples[i, j] > 0:
                    cbuf[n] = j
                    zbuf[n] = samples[i, j]
                    n += 1
                j += 1
            hi = j - 1
            if n > 0:
                _fill_run(out, edges, i, lo, hi, zbuf[:n], cbuf[:n], rgb, edge_rows, jt,
                          extrap, max_px, max_gap, max_extrap_m, fx_px,
                          min_contour_slope, max_cylinder_m, contour_fit_m, contour_px)


@numba.njit(cache=True, nogil=True)
def _line_filter_kernel(samples, rows, cols, ry, rx, tol, min_n, smooth_tol):
    """Per sample: drop it if farther than tol from the median of its window; else, if
    smooth_tol > 0, replace it by the mean of the window's samples within smooth_tol of that
    median."""
    h, w = samples.shape
    out = samples.copy()
    buf = np.empty((2 * ry + 1) * (2 * rx + 1), np.float64)
    for t in range(len(rows)):
        i, j = rows[t], cols[t]
        n = 0
        for a in range(max(0, i - ry), min(h, i + ry + 1)):
            for b in range(max(0, j - rx), min(w, j + rx + 1)):
                if samples[a, b] > 0:
                    buf[n] = samples[a, b]
                    n += 1
        if n < min_n:
            continue
        med = np.median(buf[:n])
        if abs(samples[i, j] - med) > tol:
            out[i, j] = 0.0
        elif smooth_tol > 0:
            acc = 0.0
            cnt = 0
            for q in range(n):
                if abs(buf[q] - med) <= smooth_tol:
                    acc += buf[q]
                    cnt += 1
            if cnt > 0 and abs(samples[i, j] - med) <= smooth_tol:
                out[i, j] = acc / cnt
    return out


@numba.njit(cache=True, nogil=True)
def _grow_fill_kernel(depth, mask, max_iter):
    """Fill empty mask pixels from filled 8-neighbours (their mean), ring by ring.

    Each ring is the set of empty mask pixels with a filled neighbour; its values are computed
    from the pixels filled before it, then written. Only the frontier is visited (the pixels
    beside the previous ring), so the cost is proportional to the pixels filled, not to
    rings × image."""
    h, w = depth.shape
    cur = depth.copy()
    seen = np.zeros((h, w), np.uint8)   # queued for a ring already
    fy = np.empty(h * w, np.int64)
    fx = np.empty(h * w, np.int64)
    ny = np.empty(h * w, np.int64)
    nx = np.empty(h * w, np.int64)
    vals = np.empty(h * w, np.float64)
    n = 0
    for i in range(h):                   # the first ring, in raster order
        for j in range(w):
            if mask[i, j] == 0 or cur[i, j] > 0:
                continue
            for a in range(max(0, i - 1), min(h, i + 2)):
                for b in range(max(0, j - 1), min(w, j + 2)):
                    if cur[a, b] > 0 and mask[a, b] != 0 and seen[i, j] == 0:
                        seen[i, j] = 1
                        fy[n] = i
                        fx[n] = j
                        n += 1
    for _ in range(max_iter):
        if n == 0:
            break
        for t in range(n):
            i, j = fy[t], fx[t]
            acc = 0.0
            cnt = 0
            for a in range(max(0, i - 1), min(h, i + 2)):
                for b in range(max(0, j - 1), min(w, j + 2)):
                    if cur[a, b] > 0 and mask[a, b] != 0:
                        acc += cur[a, b]
                        cnt += 1
            vals[t] = acc / cnt
        for t in range(n):
            cur[fy[t], fx[t]] = vals[t]
        m = 0                            # the next ring: empty neighbours of this one
        for t in range(n):
            i, j = fy[t], fx[t]
            for a in range(max(0, i - 1), min(h, i + 2)):
                for b in range(max(0, j - 1), min(w, j + 2)):
                    if mask[a, b] != 0 and not cur[a, b] > 0 and seen[a, b] == 0:
                        seen[a, b] = 1
                        ny[m] = a
                        nx[m] = b
                        m += 1
        fy, ny = ny, fy
        fx, nx = nx, fx
        n = m
    return cur


# ----------------------------------------------------------------------------------------------
# Helpers
# ----------------------------------------------------------------------------------------------

def _check(sparse_depth_m, mask, rgb, confidence):
    """Shapes agree, or InputError naming the argument."""
    d = np.asarray(sparse_depth_m)
    m = np.asarray(mask)
    if d.ndim != 2:
        raise InputError(f"densify: sparse_depth_m must be an (H, W) image, got shape {d.shape}")
    if m.shape != d.shape:
        raise InputError(f"densify: mask of shape {m.shape} does not match sparse_depth_m's "
                         f"{d.shape}")
    if rgb is not None and (np.ndim(rgb) != 3 or np.shape(rgb)[:2] != d.shape):
        raise InputError(f"densify: rgb of shape {np.shape(rgb)} does not match "
                         f"sparse_depth_m's {d.shape} (expected (H, W, 3))")
    if confidence is not None and np.shape(confidence) != d.shape:
        raise InputError(f"densify: confidence of shape {np.shape(confidence)} does not match "
                         f"sparse_depth_m's {d.shape}")
    return d, m.astype(bool, copy=False)


def filter_lines(sparse_depth_m: np.ndarray, *, outlier_m: float = 0.05,
                 smooth_m: float | None = 0.02, window_rows: int = 4, window_cols: int = 1,
                 min_samples: int = 4) -> np.ndarray:
    """Robust clean-up of the projected lines: drop outliers, average along each line.

    Each sample is compared with the median of the samples in a tall, narrow window around it,
    which sees the sample's own (nearly vertical) line and not its neighbours, which may lie
    across a depth edge. A sample farther than ``outlier_m`` from the median is dropped; one
    within ``smooth_m`` of it is replaced by the mean of the window's samples within
    ``smooth_m`` of the median (noise along a line averages out; a line's own offset does not).

    Parameters
    ----------
    sparse_depth_m : ndarray (H, W)
        Sparse depth, 0 = none.
    outlier_m : float, default 0.05
        Outlier distance from the window's median, metres.
    smooth_m : float or None, default 0.02
        Inlier band for the averaging, metres; None or 0 leaves the inliers as they are.
    window_rows, window_cols : int, default 4, 1
        Half-height and half-width of the window, pixels.
    min_samples : int, default 4
        Windows with fewer samples (the sample included) leave the sample as it is.

    Returns
    -------
    ndarray (H, W) float64
        The cleaned samples, 0 elsewhere.
    """
    z = np.ascontiguousarray(sparse_depth_m, np.float64)
    r, c = np.nonzero(z > 0)
    return _line_filter_kernel(z, r, c, int(window_rows), int(window_cols), float(outlier_m),
                               int(min_samples), float(smooth_m or 0.0))


def resolve_candidates(dense_m: np.ndarray, mask: np.ndarray, candidates: LineCandidates, *,
                       tol_m: float = 0.03, margin_m: float = 0.05, min_pixels: int = 5,
                       min_fraction: float = 0.5, exclude: np.ndarray | None = None,
                       reliable: np.ndarray | None = None) -> np.ndarray:
    """Which hypotheses of unidentified segments lie on the dense surface: one per segment at most.

    Each hypothesis (a segment under one candidate plane, :class:`irdepth.project.LineCandidates`)
    is scored by the median of |z − D(v, u)| over its entries that land on a silhouette pixel
    with depth, D the dense depth from the identified lines. A segment takes its best-scoring
    hypothesis if that median is at most ``tol_m``, the next best (of the hypotheses with enough
    entries) scores at least ``margin_m`` worse, and the best has at least ``min_pixels``
    entries and ``min_fraction`` of the segment's pixels on such pixels. Candidate planes of
    one polarity are a stripe period apart (about 20–30 cm in depth at 2–3 m), so a segment on
    the surface the identified lines give picks its plane unambiguously; one on a surface that
    they do not give (a limb in front of a hole's filled depth) scores badly under every plane
    and is left out.

    Parameters
    ----------
    dense_m : ndarray (H, W)
        Dense depth (the first pass), metres, 0 = none.
    mask : ndarray (H, W) bool
        The silhouette.
    candidates : LineCandidates
        In the same pixel frame as ``dense_m``.
    tol_m, margin_m : float, default 0.03, 0.05
        Acceptance and ambiguity thresholds, metres.
    min_pixels : int, default 5
        Fewest scored entries of an accepted hypothesis.
    min_fraction : float, default 0.5
        Smallest fraction of the segment's pixels scored.
    exclude : ndarray (S,) bool, optional
        Segments not to resolve (accepted in an earlier round).
    reliable : ndarray (H, W) bool, optional
        Pixels where ``dense_m`` is trusted (near a sample); entries elsewhere are not scored.

    Returns
    -------
    ndarray (n_hypotheses,) bool
        The accepted hypotheses.
    """
    _finite("tol_m", tol_m, lo=0.0)
    _finite("margin_m", margin_m, lo=0.0)
    _finite("min_pixels", min_pixels, lo=1.0)
    _finite("min_fraction", min_fraction, lo=0.0, hi=1.0)
    c = candidates
    acc = np.zeros(c.n_hypotheses, bool)
    if c.n_hypotheses == 0 or len(c.z_m) == 0:
        return acc
    d = np.asarray(dense_m)
    on = np.asarray(mask, bool)[c.v, c.u] & (d[c.v, c.u] > 0)
    if reliable is not None:
        on &= np.asarray(reliable, bool)[c.v, c.u]
    if exclude is not None:
        on &= ~np.asarray(exclude, bool)[c.segment]
    if not on.any():
        return acc
    hyp, seg = c.hypothesis[on], c.segment[on]
    res = np.abs(c.z_m[on] - d[c.v[on], c.u[on]])
    order = np.lexsort((res, hyp))
    hyp, seg, res = hyp[order], seg[order], res[order]
    n = np.bincount(hyp, minlength=c.n_hypotheses)
    start = np.concatenate([[0], np.cumsum(n)[:-1]])
    has = np.flatnonzero(n > 0)
    med = np.full(c.n_hypotheses, np.inf)
    med[has] = res[start[has] + (n[has] - 1) // 2]
    seg_of = np.full(c.n_hypotheses, -1, np.int64)
    seg_of[hyp] = seg
    need = np.maximum(int(min_pixels), np.ceil(min_fraction * c.segment_pixels[np.maximum(seg_of, 0)]))
    ok = (n >= need) & (seg_of >= 0)
    cand = np.flatnonzero(ok)
    if len(cand) == 0:
        return acc
    o = np.lexsort((med[cand], seg_of[cand]))
    cand = cand[o]
    sg = seg_of[cand]
    first = np.ones(len(cand), bool)
    first[1:] = sg[1:] != sg[:-1]
    best = cand[first]
    idx_first = np.flatnonzero(first)
    second_med = np.full(len(best), np.inf)
    has2 = (idx_first + 1 < len(cand))
    has2[has2] &= sg[idx_first[has2] + 1] == sg[idx_first[has2]]
    second_med[has2] = med[cand[idx_first[has2] + 1]]
    good = (med[best] <= tol_m) & (second_med - med[best] >= margin_m)
    acc[best[good]] = True
    return acc


def _finite(name: str, v, *, lo: float | None = None, lo_open: bool = False,
            hi: float | None = None, none_ok: bool = False) -> None:
    """InputError naming ``name`` unless v is a finite number within [lo, hi] (or None)."""
    if v is None and none_ok:
        return
    try:
        x = float(v)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number, got {v!r}") from None
    bad = not math.isfinite(x) or (lo is not None and (x <= lo if lo_open else x < lo)) \
        or (hi is not None and x > hi)
    if bad:
        rng = f"{'>' if lo_open else '>='} {lo}" if lo is not None else ""
        if hi is not None:
            rng += (" and " if rng else "") + f"<= {hi}"
        raise InputError(f"{name} must be a finite number {rng}".rstrip() + f", got {v!r}")


def _unresolved_pixels(dense_m, mask, samples_m, cands: LineCandidates, done_seg) -> np.ndarray:
    """Where the segments left unresolved lie: per segment the entries of its hypothesis nearest
    to the dense surface (mean |z − D| over its entries on depth; the other hypotheses land a
    parallax away), on silhouette pixels without a sample."""
    out = np.zeros(mask.shape, bool)
    v, u = cands.v, cands.u
    on = mask[v, u] & (dense_m[v, u] > 0) & ~done_seg[cands.segment]
    if not on.any():
        return out
    hyp = cands.hypothesis
    n = np.bincount(hyp[on], minlength=cands.n_hypotheses)
    tot = np.bincount(hyp[on], np.abs(cands.z_m[on] - dense_m[v[on], u[on]]),
                      minlength=cands.n_hypotheses)
    mean = np.where(n > 0, tot / np.maximum(n, 1), np.inf)
    seg_of = np.full(cands.n_hypotheses, -1, np.int64)
    seg_of[hyp[on]] = cands.segment[on]
    h = np.flatnonzero(seg_of >= 0)
    h = h[np.lexsort((mean[h], seg_of[h]))]
    first = np.r_[True, seg_of[h][1:] != seg_of[h][:-1]]
    best = np.zeros(cands.n_hypotheses, bool)
    best[h[first]] = True
    e = best[hyp]
    out[v[e], u[e]] = True
    return out & mask & ~(samples_m > 0)


def fill_orphans(depth_m: np.ndarray, mask: np.ndarray, *, max_px: float) -> np.ndarray:
    """Give silhouette regions without any depth the depth of the nearest filled pixel.

    A connected region of the silhouette that holds no depth (a forearm that no identified
    line crosses, cut off from the upper arm by a thin gap of the silhouette) takes, as a
    whole, the depth of the filled pixel nearest to it if that is at most ``max_px`` pixels
    away — where it attaches to the body —; farther regions stay empty.

    Parameters
    ----------
    depth_m : ndarray (H, W)
        Dense depth, 0 = none.
    mask : ndarray (H, W) bool
    max_px : float
        Largest distance from a region to the filled pixel it borrows from, pixels.

    Returns
    -------
    ndarray (H, W), the dtype of ``depth_m``
    """
    _finite("max_px", max_px, lo=0.0)
    d = np.asarray(depth_m)
    m = np.asarray(mask, bool)
    empty = m & ~(d > 0)
    if not empty.any() or not (d > 0).any():
        return d
    n, lab = cv2.connectedComponents(m.astype(np.uint8), connectivity=8)
    filled_lab = np.bincount(lab[d > 0], minlength=n) > 0
    orphan = ~filled_lab
    orphan[0] = False
    if not orphan.any():
        return d
    dist, near = cv2.distanceTransformWithLabels((~(d > 0)).astype(np.uint8), cv2.DIST_L2, 5,
                                                 labelType=cv2.DIST_LABEL_PIXEL)
    # The filled pixel each label of the transform stands for: labels number the zero pixels of
    # its input (the filled ones) 1…N in row-major order, as np.nonzero lists them
    fy, fx = np.nonzero(d > 0)
    out = d.copy()
    ys, xs = np.nonzero(orphan[lab])
    lb = lab[ys, xs]
    for r in np.unique(lb):
        sel = lb == r
        i = np.argmin(dist[ys[sel], xs[sel]])
        y, x = ys[sel][i], xs[sel][i]
        if dist[y, x] > max_px:
            continue
        k = near[y, x] - 1
        out[ys[sel], xs[sel]] = d[fy[k], fx[k]]
    return out


def _nearest_fill(filled: np.ndarray, mask: np.ndarray, max_iter: int) -> np.ndarray:
    """Grow the filled depth into the mask's empty pixels, one ring of 8-neighbours per step
    (each new pixel the mean of its filled neighbours), never leaving the mask."""
    if not (mask & ~(filled > 0)).any():
        return filled
    ys, xs = np.nonzero(mask)
    y0, y1, x0, x1 = ys.min(), ys.max() + 1, xs.min(), xs.max() + 1  # work on the bounding box
    out = filled.copy()
    out[y0:y1, x0:x1] = _grow_fill_kernel(np.ascontiguousarray(filled[y0:y1, x0:x1]),
                                          np.ascontiguousarray(mask[y0:y1, x0:x1], np.uint8),
                                          int(max_iter))
    return out


# ----------------------------------------------------------------------------------------------
# Interpolators
# ----------------------------------------------------------------------------------------------

def densify_rowwise(sparse_depth_m: np.ndarray, mask: np.ndarray, *, rgb: np.ndarray | None = None,
                    confidence: np.ndarray | None = None, focal_px: float | None = None,
                    max_jump_m: float = 0.06, max_slope: float = 0.003,
                    explained_m: float = 0.01, explained_ratio: float = 1.5,
                    explained_reach: float = 2.0,
                    max_explained_m: float = 0.15, max_explained_slope: float = 0.01,
                    lone_jump_m: float = 0.08, lone_slope: float = 0.005,
                    extrapolate: str = "auto", max_extrapolate_m: float = 0.1,
                    min_contour_slope: float = 0.15, contour_fit_m: float = 0.01,
                    max_cylinder_m: float = 0.25,
                    max_extrapolate_lines: float | None = 1.0, max_contour_lines: float = 1.5,
                    column_pass: bool = True, max_column_gap_lines: float = 4.0,
                    fill_iterations: int = 64, edge_rows: int = 4,
                    _return_edges: bool = False) -> np.ndarray:
    """Row-wise linear interpolation between the lines, with a depth-jump test (``rowwise``).

    Three passes. (1) Along each row, per run of silhouette pixels: linear between neighbouring
    samples of one surface, split at depth edges, extrapolated from each surface piece's
    outermost samples towards its bounds by at most ``max_extrapolate_lines`` line spacings.
    (2) Along each column, linear between the pixels pass 1 filled, across gaps of at most
    ``max_column_gap_lines`` spacings: the rows where a line dropped out, filled from the rows
    above and below rather than from the next surface along the row. (3) Along each row again,
    without a reach limit, holding the depth of the filled pixels beside (regions no line
    reaches, such as the stripe light's shadow). What is still empty grows in from its filled
    neighbours.

    Parameters
    ----------
    sparse_depth_m : ndarray (H, W)
        Sparse depth, metres, 0 = none (filtered already; see :func:`densify`).
    mask : ndarray (H, W) bool
        The silhouette; depth is produced inside it only.
    rgb : ndarray (H, W, 3), optional
        The colour frame: a depth edge between two samples is placed at the strongest colour
        step between them (else at the midpoint), the step ‖I(u) − I(u − 1)‖² summed over
        ``edge_rows`` rows above and below, so that a weak but straight occluding edge beats
        noise and texture.
    confidence : ndarray (H, W), optional
        Unused by this interpolator (``densify`` drops low-confidence samples before it).
    focal_px : float, optional
        The VIS camera's fx in pixels (``rig.vis_camera.fx_px``): the metric scale that the
        occluding-contour extrapolation needs.
    max_jump_m : float, default 0.06
        Neighbouring samples of a row whose depths differ by at most
        ``max_jump_m + max_slope · gap_px`` are one surface, metres.
    max_slope : float, default 0.003
        Depth change per pixel of gap that is always one surface, metres per pixel.
    explained_m, explained_ratio, explained_reach : float, default 0.01, 1.5, 2.0
        A larger change Δz (up to ``max_explained_m``) is judged by the sides' own trends:
        the pair of samples beyond each end of the gap (a pair of one surface) continues its
        slope across the gap — over at most ``explained_reach`` times its own width — and
        predicts a change q. Where the pair recedes into the gap (towards an occluding
        contour, where a convex surface's slope grows) it explains Δz of q's sign up to
        (1 + ``explained_ratio``)·|q| + ``explained_m``; where it approaches (away from a
        contour, where the slope flattens) up to |q| + ``explained_m``. The gap is one
        surface if every side that judges explains it; where neither side can judge (a face
        or a limb with two samples in the row), the lone-pair bound below decides. A steep
        but continuous surface — a sphere's or a limb's rim, whose samples recede ever
        faster towards the contour — continues its neighbours' trend; a jump between two
        surfaces (an arm in front of the torso) is what the far surface's own trend does
        not predict.
    max_explained_m, max_explained_slope : float, default 0.15, 0.01
        A change above ``max_explained_m + max_explained_slope · gap_px`` is a depth edge
        whatever the sides predict, metres and metres per pixel.
    lone_jump_m, lone_slope : float, default 0.08, 0.005
        A pair that no side judges is one surface if its change is at most
        ``lone_jump_m + lone_slope · gap_px`` (a steep face crossed by two or three lines
        only, such as a box's side), metres and metres per pixel.
    extrapolate : {"auto", "contour", "linear", "nearest"}, default "auto"
        From a surface piece's outermost sample to its bound. ``"contour"``: at the
        silhouette's edge and on the near side of a depth edge the surface is an occluding
        contour, tangent to the viewing ray; a circle in the row's (x, z) plane through the
        two outermost samples and tangent to the ray half a pixel beyond the bound gives the
        depth (a piece with a single sample and contours on both sides, narrower than
        ``max_cylinder_m``, is a cylinder spanning the piece); elsewhere (the image border, the
        far side of a depth edge) as ``"linear"``. ``"linear"``: the slope of the two outermost
        samples continued. ``"nearest"``: the outermost sample's depth held. ``"auto"`` is
        ``"contour"`` when ``focal_px`` is given, else ``"linear"``.
    max_extrapolate_m : float, default 0.1
        Largest depth change extrapolation may add, metres.
    min_contour_slope : float, default 0.15
        The contour model applies where the two outermost samples recede outwards by at least
        this slope (dz/dx, metres per metre). Where they do not — the two outermost samples of
        a limb straddle its axis, or a flat face ends in an edge —, it applies unless the piece
        is flat: the straight line through the two samples explains the third within
        ``contour_fit_m`` and the circle does not, or (two samples) the piece is wider than the
        circle's diameter. A flat face's edge is a depth edge, not a contour.
    contour_fit_m : float, default 0.01
        Tolerance of that test, metres (0: the slope test alone decides).
    max_cylinder_m : float, default 0.25
        Widest single-sample piece taken as a cylinder, metres.
    max_extrapolate_lines : float or None, default 1.0
        Reach of pass 1 beyond a piece's outermost sample, in typical line spacings
        (:func:`irdepth.project.line_spacing_px`); None: unlimited (pass 1 fills everything).
    max_contour_lines : float, default 1.5
        … except towards an occluding contour at most this many line spacings away, which the
        contour circle reaches (the outermost line of a surface need not lie within one
        spacing of its contour: the stripes are foreshortened there and the last edge may be
        lost); 0: no exception.
    column_pass : bool, default True
        Run pass 2.
    max_column_gap_lines : float, default 4.0
        Largest vertical gap pass 2 bridges, in line spacings.
    edge_rows : int, default 4
        Half-height of the window that sums the colour steps, pixels (0: the row alone).
    fill_iterations : int, default 64
        What is still empty then grows in from filled 8-neighbours inside the mask, up to this
        many pixels deep; regions without any sample stay empty.

    Returns
    -------
    ndarray (H, W) float32
        Depth in metres inside ``mask``, 0 outside and where nothing could be filled.

    Notes
    -----
    The contour circle: with d the distance (metres) from the contour, y = z − z_out relative
    to the outermost sample and f = z_contour − z_out, a circle tangent to the ray at the
    contour satisfies d² − 2Rd + (y − f)² = 0; at the two samples this gives
    (d₂ − d₁) f² − 2 d₂ y₁ f + d₁ d₂ (d₁ − d₂) + d₂ y₁² = 0, whose smallest non-negative root
    is f; R = (d₂² + f²) / (2 d₂).
    """
    modes = {"nearest": _NEAREST, "linear": _LINEAR, "contour": _CONTOUR}
    if extrapolate == "auto":
        extrapolate = "contour" if focal_px else "linear"
    if extrapolate not in modes:
        raise ValueError(f"densify: extrapolate must be one of auto, {', '.join(modes)}; got "
                         f"{extrapolate!r}")
    if extrapolate == "contour" and not focal_px:
        raise ValueError("densify: extrapolate='contour' needs focal_px (the VIS camera's fx_px)")
    m = np.ascontiguousarray(mask, np.uint8)
    z = np.ascontiguousarray(np.where(m > 0, sparse_depth_m, 0.0), np.float64)
    spacing = line_spacing_px(z)
    reach = int(round(max_extrapolate_lines * spacing)) if max_extrapolate_lines else 0
    creach = int(round(max_contour_lines * spacing)) if max_contour_lines and reach else 0
    col = np.zeros((0, 0, 3), np.uint8) if rgb is None else np.ascontiguousarray(rgb)
    er = int(edge_rows)
    jt = np.array([max_jump_m, max_slope, explained_m, explained_ratio, max_explained_m,
                   max_explained_slope, explained_reach, lone_jump_m, lone_slope], np.float64)
    dz = float(max_extrapolate_m)
    fx = float(focal_px or 0.0)
    out = np.zeros(z.shape, np.float64)
    edges = np.zeros(z.shape, np.uint8)
    # Row pass, reaching at most `reach` pixels beyond a piece's outermost sample
    _rowwise_kernel(m, z, col, er, jt, modes[extrapolate], reach, 0, dz, fx,
                    float(min_contour_slope), float(max_cylinder_m), float(contour_fit_m), creach,
                    out, edges)
    scratch = np.zeros(z.shape, np.uint8)
    empty = (m > 0) & (out <= 0)
    # Column pass: rows where a line dropped out, between filled rows above and below
    if column_pass and empty.any():
        out_t = np.ascontiguousarray(out.T)
        gap = int(round(max_column_gap_lines * spacing))
        # (no extrapolation here, so no split position and no colour needed)
        _rowwise_kernel(np.ascontiguousarray(m.T), out_t.copy(), np.zeros((0, 0, 3), np.uint8),
                        0, jt, _NONE, 0, max(gap, 1), dz, 0.0, 0.0, 0.0, 0.0, 0, out_t,
                        np.zeros(out_t.shape, np.uint8))
        out = np.ascontiguousarray(out_t.T)
        empty = (m > 0) & (out <= 0)
    # Second row pass without a reach limit: wide regions without lines (the stripe light's
    # shadow) from the filled pixels beside them, holding their depth
    if empty.any() and reach > 0:
        out2 = out.copy()
        _rowwise_kernel(m, out, col, er, jt, _NEAREST, 0, 0, dz, 0.0, 0.0, 0.0, 0.0, 0, out2,
                        scratch)
        out[empty] = out2[empty]
        empty = (m > 0) & (out <= 0)
    if fill_iterations > 0 and empty.any():
        out = _nearest_fill(out, m > 0, fill_iterations)
    out = out.astype(np.float32)
    return (out, edges > 0) if _return_edges else out


@numba.njit(cache=True, nogil=True)
def _membrane_apply(x, ids, w_data, w_right, w_down, width, out):
    """out = A·x for the membrane system on the pixels ``ids`` (flat indices into the crop).

    A = diag(w_data) + Σ over right and down neighbour pairs (p, q) of w (e_p − e_q)(e_p − e_q)ᵀ;
    a pair weight is 0 where the neighbour is not an unknown, so x may be anything there.
    """
    for t in range(len(ids)):
        out[ids[t]] = w_data[ids[t]] * x[ids[t]]
    for t in range(len(ids)):
        p = ids[t]
        wr = w_right[p]
        if wr > 0.0:
            f = wr * (x[p] - x[p + 1])
            out[p] += f
            out[p + 1] -= f
        wd = w_down[p]
        if wd > 0.0:
            f = wd * (x[p] - x[p + width])
            out[p] += f
            out[p + width] -= f


@numba.njit(cache=True, nogil=True)
def _membrane_cg(ids, w_data, w_right, w_down, width, b, x, tol, max_iter):
    """Jacobi-preconditioned conjugate gradients for the membrane system, matrix-free.

    ``x`` (flat, the crop's size) holds the initial guess and receives the solution; returns
    the number of iterations."""
    n_all = len(x)
    diag = w_data.copy()
    for t in range(len(ids)):
        p = ids[t]
        diag[p] += w_right[p] + w_down[p]
        if w_right[p] > 0.0:
            diag[p + 1] += w_right[p]
        if w_down[p] > 0.0:
            diag[p + width] += w_down[p]
    ax = np.zeros(n_all)
    _membrane_apply(x, ids, w_data, w_right, w_down, width, ax)
    r = np.zeros(n_all)
    zv = np.zeros(n_all)
    pv = np.zeros(n_all)
    rz = 0.0
    bb = 0.0
    for t in range(len(ids)):
        q = ids[t]
        r[q] = b[q] - ax[q]
        zv[q] = r[q] / diag[q]
        pv[q] = zv[q]
        rz += r[q] * zv[q]
        bb += b[q] * b[q]
    stop = tol * tol * bb
    it = 0
    while it < max_iter:
        rr = 0.0
        for t in range(len(ids)):
            rr += r[ids[t]] * r[ids[t]]
        if rr <= stop:
            break
        _membrane_apply(pv, ids, w_data, w_right, w_down, width, ax)
        pap = 0.0
        for t in range(len(ids)):
            pap += pv[ids[t]] * ax[ids[t]]
        if pap <= 0.0:
            break
        alpha = rz / pap
        rz_new = 0.0
        for t in range(len(ids)):
            q = ids[t]
            x[q] += alpha * pv[q]
            r[q] -= alpha * ax[q]
            zv[q] = r[q] / diag[q]
            rz_new += r[q] * zv[q]
        beta = rz_new / rz
        rz = rz_new
        for t in range(len(ids)):
            q = ids[t]
            pv[q] = zv[q] + beta * pv[q]
        it += 1
    return it


def densify_membrane(sparse_depth_m: np.ndarray, mask: np.ndarray, *,
                     rgb: np.ndarray | None = None, confidence: np.ndarray | None = None,
                     smoothness: float = 0.2, vertical_weight: float = 1.0,
                     prior_weight: float = 0.02, max_step_m: float = 0.085,
                     colour_sigma_dn: float | None = None,
                     tol: float = 1e-3, max_iter: int = 40, **rowwise_kw) -> np.ndarray:
    """Membrane (Laplace) solve inside the silhouette, samples as soft constraints (``membrane``).

    Minimises Σ_p w_p (z_p − d_p)² + μ Σ_p (z_p − r_p)² + λ Σ_(p,q) c_pq (z_p − z_q)² over the
    silhouette pixels of every region that has samples: d the samples (w_p their confidence,
    1 if none is given), r the ``rowwise`` result (a weak prior that keeps its
    occluding-contour profile at the silhouette's edge, where a membrane alone goes flat), and
    4-neighbour pairs weighted c_pq = 1 along rows, ``vertical_weight`` along columns, 0
    across the depth edges of the row pass (where it split a row, and where its result steps
    by more than ``max_step_m`` between neighbours). Solved matrix-free by Jacobi-preconditioned
    conjugate gradients from r.

    Parameters
    ----------
    sparse_depth_m, mask, rgb, confidence
        As :func:`densify_rowwise`; ``confidence`` (0..1) weighs each sample's constraint.
    smoothness : float, default 0.2
        λ, the weight of the membrane term against a sample of confidence 1.
    vertical_weight : float, default 1.0
        Weight of vertical against horizontal neighbour pairs (anisotropy).
    prior_weight : float, default 0.02
        μ, the weight of the pull towards the ``rowwise`` result; it also keeps the system
        well conditioned, so that a few tens of iterations converge.
    max_step_m : float, default 0.085
        Neighbour pairs across which the row pass's depth steps by more than this are cut,
        metres (besides the pairs across which the row pass split a row).
    colour_sigma_dn : float, optional
        If given (and ``rgb``), pair weights are multiplied by exp(−‖ΔI‖² / (2 σ_c²)).
    tol, max_iter
        Conjugate-gradient relative residual and iteration cap.
    **rowwise_kw
        Passed to :func:`densify_rowwise` (the prior, the initial guess and the depth edges).

    Returns
    -------
    ndarray (H, W) float32
        Depth in metres inside ``mask``, 0 outside and in regions without samples.
    """
    z = np.asarray(sparse_depth_m, np.float64)
    m = np.asarray(mask, bool)
    init, split = densify_rowwise(z, m, rgb=rgb, _return_edges=True, **rowwise_kw)
    init = init.astype(np.float64)
    solve = m & (init > 0)  # regions without any sample stay empty
    if not solve.any():
        return init.astype(np.float32)
    h, w = m.shape
    # Pair weights: to the right and downwards, 0 where the neighbour is no unknown
    w_right = np.zeros((h, w))
    w_down = np.zeros((h, w))
    cut = float(max_step_m)
    pr = solve[:, :-1] & solve[:, 1:] & (np.abs(init[:, :-1] - init[:, 1:]) <= cut) & ~split[:, 1:]
    pd = solve[:-1, :] & solve[1:, :] & (np.abs(init[:-1, :] - init[1:, :]) <= cut)
    w_right[:, :-1][pr] = smoothness
    w_down[:-1, :][pd] = smoothness * vertical_weight
    if colour_sigma_dn is not None and rgb is not None:
        f = np.asarray(rgb, np.float32)
        k = -0.5 / float(colour_sigma_dn) ** 2
        dr = f[:, 1:] - f[:, :-1]
        dd = f[1:] - f[:-1]
        w_right[:, :-1] *= np.exp(k * np.einsum("ijc,ijc->ij", dr, dr))
        w_down[:-1, :] *= np.exp(k * np.einsum("ijc,ijc->ij", dd, dd))
    # Data weights
    has = solve & (z > 0)
    w_data = np.where(has, 1.0, 0.0)
    if confidence is not None:
        c = np.clip(np.nan_to_num(np.asarray(confidence, np.float64)), 0.0, 1.0)
        w_data = np.where(has, np.maximum(c, 1e-3), 0.0)
    b = w_data * z + prior_weight * init
    w_data = np.where(solve, w_data + prior_weight, 0.0)
    x = np.where(solve, init, 0.0).ravel()
    ids = np.flatnonzero(solve.ravel())
    _membrane_cg(ids, w_data.ravel(), w_right.ravel(), w_down.ravel(), w, b.ravel(), x,
                 float(tol), int(max_iter))
    out = np.where(solve, x.reshape(h, w), 0.0)
    return out.astype(np.float32)


def densify_guided(sparse_depth_m: np.ndarray, mask: np.ndarray, *, rgb: np.ndarray | None = None,
                   confidence: np.ndarray | None = None, colour_sigma_dn: float = 12.0,
                   **kw) -> np.ndarray:
    """Colour-guided membrane (``guided``): :func:`densify_membrane` with colour pair weights.

    Parameters
    ----------
    colour_sigma_dn : float, default 12.0
        σ_c of the colour weight exp(−‖ΔI‖² / (2 σ_c²)), DN.
    rgb : ndarray (H, W, 3)
        Required.
    Other parameters as :func:`densify_membrane`.
    """
    if rgb is None:
        raise InputError("densify: method 'guided' needs the colour frame (rgb=...)")
    return densify_membrane(sparse_depth_m, mask, rgb=rgb, confidence=confidence,
                            colour_sigma_dn=colour_sigma_dn, **kw)


DENSIFY_METHODS: dict[str, Callable[..., np.ndarray]] = {
    "rowwise": densify_rowwise,
    "membrane": densify_membrane,
    "guided": densify_guided,
}
"""The interpolators :func:`densify` knows, by name."""


def densify(sparse_depth_m: np.ndarray, mask: np.ndarray, *, method: str | None = None,
            rgb: np.ndarray | None = None, confidence: np.ndarray | None = None,
            focal_px: float | None = None, min_confidence: float = 0.0,
            outlier_m: float | None = 0.05, smooth_m: float | None = None,
            candidates: LineCandidates | None = None, candidate_rounds: int = 6,
            candidate_tol_m: float = 0.04, candidate_margin_m: float = 0.05,
            candidate_min_pixels: int = 5, candidate_min_fraction: float = 0.2,
            candidate_confidence: float = 0.5, candidate_reach_lines: float | None = 1.5,
            orphan_reach_lines: float | None = 6.0, max_reach_lines: float | None = None,
            return_details: bool = False, **kw):
    """Dense depth inside the silhouette from sparse projected depth (paper Section IV).

    Parameters
    ----------
    sparse_depth_m : ndarray (H, W)
        Projected depth in the VIS frame, metres, 0 = none
        (:func:`irdepth.project.project_lines_to_vis`). NaN and negative values count as none.
    mask : ndarray (H, W) bool
        The VIS silhouette (:func:`irdepth.vis_silhouette.vis_silhouette`); samples outside it
        are ignored and no depth is written outside it.
    method : str, optional
        One of :data:`DENSIFY_METHODS`: ``"rowwise"``, ``"membrane"``, ``"guided"``. Default:
        :data:`DEFAULT_METHOD` (``"guided"``) when ``rgb`` is given, else ``"membrane"``.
    rgb : ndarray (H, W, 3), optional
        The colour frame (places depth edges; required by ``"guided"``).
    confidence : ndarray (H, W), optional
        Per-sample confidence in 0..1 (the second output of ``project_lines_to_vis``).
    focal_px : float, optional
        The VIS camera's fx in pixels (``rig.vis_camera.fx_px``). With it the silhouette's edges
        are extrapolated as occluding contours (see :func:`densify_rowwise`); without it
        linearly.
    min_confidence : float, default 0.0
        Samples with confidence below this are dropped before interpolating.
    outlier_m : float or None, default 0.05
        Robust pre-filter (:func:`filter_lines`): samples farther than this from the median of
        their own line's neighbourhood are dropped, metres; None skips the filter.
    smooth_m : float or None, default None
        … and samples within this of that median are averaged along the line, metres; None
        keeps them as they are (averaging blurs a line's depth near its ends and measured
        worse on the simulated sequences; the membrane methods smooth noise instead).
    candidates : LineCandidates, optional
        Unidentified segments under every candidate plane
        (:func:`irdepth.project.project_candidates_to_vis`). After a first interpolation, up to
        ``candidate_rounds`` (default 6) times: :func:`resolve_candidates` accepts hypotheses
        (``candidate_tol_m`` 0.04 m, ``candidate_margin_m`` 0.05 m, ``candidate_min_pixels``
        5, ``candidate_min_fraction`` 0.2), scoring only entries within
        ``candidate_reach_lines`` (default 1.5; None: everywhere) line spacings of a sample —
        the interpolation is trusted near samples only —; the accepted entries join the
        samples (an existing sample keeps its pixel) with confidence ``candidate_confidence``
        (default 0.5), and the interpolation is repeated. A segment is judged by the part of
        it near samples (``candidate_min_fraction`` 0.2): a line that runs from a surface the
        identified lines give into one they do not is resolved by the first part. Measured
        (p90 on the true foreground; tol 0.03 / fraction 0.5 → 0.04 / 0.2): walk demo 3 s
        33.5 → 30.9 mm, walk 2 s 29.8 → 25.4 mm, walk with the light on the left 57.8 →
        51.6 mm, objects 14.2 → 14.2 mm (tol 0.045: 31.1 / 25.4 / 50.4; tol 0.05: 31.3 on
        the demo; tol 0.02: 38.1).
    orphan_reach_lines : float or None, default 6.0
        Silhouette regions without any depth take the depth of the nearest filled pixel if it
        is at most this many line spacings away (:func:`fill_orphans`); None: they stay empty.
    max_reach_lines : float or None, default None
        Pixels farther than this many line spacings from every sample (the identified lines,
        the accepted hypotheses) are left without depth, after all the filling: where the
        lines of a whole region are unidentified, the fill would carry the depth of another
        surface into it (an arm one plane step in front of the torso takes the torso's depth;
        in the first frames of a live capture, a few H-line pixels at the outline give the
        whole subject the wall's depth). None: every silhouette pixel gets a depth.
    return_details : bool, default False
        Also return a dict: ``samples`` (H, W), the samples interpolated (filtered, candidates
        added), ``accepted_hypotheses``, and ``unresolved`` (H, W) bool, the silhouette pixels
        without a sample that hold an entry of a segment none of whose hypotheses was accepted
        (line evidence whose depth is unknown: there the depth is the surrounding surface's,
        continued; :func:`irdepth.evaluate.dense_error_causes` counts the errors there).
    **kw
        Tuning parameters of the chosen interpolator (see its function).

    Returns
    -------
    ndarray (H, W) float32
        Depth z of the VIS camera in metres inside the silhouette, 0 outside and where no
        depth could be given (a region without any sample and none within reach).

    Raises
    ------
    ValueError
        On an unknown method name (the message lists the known ones).
    InputError
        If the arrays' shapes do not agree.

    Examples
    --------
    >>> import numpy as np
    >>> d = np.zeros((4, 9), np.float32); d[:, 2] = 2.0; d[:, 6] = 2.04
    >>> m = np.zeros((4, 9), bool); m[:, 1:8] = True
    >>> densify(d, m, method="rowwise", extrapolate="nearest")[0].astype(float).round(2).tolist()
    [0.0, 2.0, 2.0, 2.01, 2.02, 2.03, 2.04, 2.04, 0.0]
    """
    if method is None:
        method = DEFAULT_METHOD if rgb is not None else "membrane"
    fn = DENSIFY_METHODS.get(method)
    if fn is None:
        raise ValueError(f"densify: unknown method {method!r}; known methods: "
                         f"{', '.join(sorted(DENSIFY_METHODS))}")
    d, m = _check(sparse_depth_m, mask, rgb, confidence)
    _finite("orphan_reach_lines", orphan_reach_lines, lo=0.0, lo_open=True, none_ok=True)
    _finite("max_reach_lines", max_reach_lines, lo=0.0, lo_open=True, none_ok=True)
    if candidates is not None:
        _finite("candidate_rounds", candidate_rounds, lo=0.0)
        _finite("candidate_tol_m", candidate_tol_m, lo=0.0)
        _finite("candidate_margin_m", candidate_margin_m, lo=0.0)
        _finite("candidate_min_pixels", candidate_min_pixels, lo=1.0)
        _finite("candidate_min_fraction", candidate_min_fraction, lo=0.0, hi=1.0)
        _finite("candidate_confidence", candidate_confidence, lo=0.0, lo_open=True, hi=1.0)
        _finite("candidate_reach_lines", candidate_reach_lines, lo=0.0, lo_open=True, none_ok=True)
    h, w = m.shape
    out = np.zeros((h, w), np.float32)
    details = {"samples": np.zeros((h, w), np.float32), "accepted_hypotheses": 0,
               "unresolved": np.zeros((h, w), bool)}
    done = (lambda: (out, details)) if return_details else (lambda: out)
    # Work on the mask's bounding box grown by a pixel, so that a run reaching the crop's edge
    # is one reaching the image border
    rows_any, cols_any = np.flatnonzero(m.any(axis=1)), np.flatnonzero(m.any(axis=0))
    if len(rows_any) == 0:
        return done()
    box = (slice(max(rows_any[0] - 1, 0), min(rows_any[-1] + 2, h)),
           slice(max(cols_any[0] - 1, 0), min(cols_any[-1] + 2, w)))
    mc = m[box]
    with np.errstate(invalid="ignore"):
        zc = np.where(mc & np.isfinite(d[box]) & (d[box] > 0), d[box], 0.0).astype(np.float64)
    if confidence is not None and min_confidence > 0:
        zc = np.where(np.asarray(confidence)[box] >= min_confidence, zc, 0.0)
    if not (zc > 0).any():
        return done()
    if outlier_m is not None:
        zc = filter_lines(zc, outlier_m=outlier_m, smooth_m=smooth_m)
    rgb_c = None if rgb is None else np.asarray(rgb)[box]
    conf_c = None if confidence is None else np.asarray(confidence, np.float64)[box]
    res = fn(zc, mc, rgb=rgb_c, confidence=conf_c, focal_px=focal_px, **kw)
    n_acc = 0
    cands = done_seg = None
    if candidates is not None and candidates.n_hypotheses:
        cands = candidates.shifted(box[0].start, box[1].start, mc.shape)
        done_seg = np.zeros(len(cands.segment_pixels), bool)
    if cands is not None and candidate_rounds > 0:
        reach = None
        if candidate_reach_lines is not None:
            reach = candidate_reach_lines * line_spacing_px(zc)
        for _ in range(int(candidate_rounds)):
            rel = None
            if reach is not None:
                rel = cv2.distanceTransform((zc <= 0).astype(np.uint8), cv2.DIST_L2, 3) <= reach
            acc = resolve_candidates(res, mc, cands, tol_m=candidate_tol_m,
                                     margin_m=candidate_margin_m,
                                     min_pixels=candidate_min_pixels,
                                     min_fraction=candidate_min_fraction, exclude=done_seg,
                                     reliable=rel)
            e = acc[cands.hypothesis] & mc[cands.v, cands.u]
            e &= zc[cands.v, cands.u] <= 0  # an identified sample keeps its pixel
            if not e.any():
                break
            n_acc += int(np.unique(cands.hypothesis[e]).size)
            done_seg[cands.segment[e]] = True
            buf = np.full(zc.shape, np.inf)
            np.minimum.at(buf, (cands.v[e], cands.u[e]), cands.z_m[e])
            new = np.isfinite(buf)
            zc = np.where(new, buf, zc)
            if conf_c is None:
                conf_c = np.where(zc > 0, 1.0, 0.0)
            conf_c = np.where(new, float(candidate_confidence), conf_c)
            res = fn(zc, mc, rgb=rgb_c, confidence=conf_c, focal_px=focal_px, **kw)
    if orphan_reach_lines is not None and orphan_reach_lines > 0:
        res = fill_orphans(res, mc, max_px=orphan_reach_lines * line_spacing_px(zc))
    if max_reach_lines is not None:
        far = cv2.distanceTransform((zc <= 0).astype(np.uint8), cv2.DIST_L2, 3)
        res = np.where(far > max_reach_lines * line_spacing_px(zc), 0.0, res).astype(res.dtype)
    details["samples"][box] = zc
    details["accepted_hypotheses"] = n_acc
    if cands is not None and return_details:
        details["unresolved"][box] = _unresolved_pixels(res, mc, zc, cands, done_seg)
    out[box] = res
    return done()
