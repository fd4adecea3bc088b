"""H-line detection: where the swept laser line lies in one IR frame (paper Section III.A).

The laser band is a bright horizontal bar about ``height_px`` rows tall (exposure time × sweep
speed). The stage is split so that a streaming pipeline can hold a few frames' evidence:

1. :func:`hline_candidates` (per frame) — the frame's *evidence* for the other frames: the frame
   on the 8-bit scale and its own two-sided matched-filter response (:func:`hline_response`:
   the mean of a centre box of the band's height less the means of a box above and a box below
   it; vertical stripes are constant along a column and do not respond), plus the frame's own
   candidate mask for when no other frame is at hand (the first frame of a live run).
2. :func:`locate_hline` — the line of one frame, given two other frames (offline i−1 and i+1,
   live i−2 and i−1):

   * **What stays put goes, on images.** The laser only adds light. Where the scene is static,
     each frame is the scene plus its own band, so the per-pixel *minimum* of the two other
     frames is the scene itself (their bands lie elsewhere: the laser moves by fy·Δβ rows per
     frame at every depth, ≈ 76 px at 640×480) and the *residual* — this frame less that
     minimum — holds this frame's band alone, on a zero background. This replaces the paper's
     XOR of candidate masks (kept as an option: ``prev_mask``/``next_mask``): a static bar,
     a shelf's front, the floor's oblique stripes vanish, and the band that lands *on* such
     structure keeps its full contrast — also where the structure's own response is strongly
     negative (a dark gap under a bright shelf front), which the former subtraction of
     (clipped) responses lost. **Turnarounds**: at most one of the two other frames can hold
     this frame's band (of three consecutive frames of a sweep at most two bracket a
     turnaround), and the minimum takes the other.
   * **Candidates.** The residual's matched-filter response (``residual_asymmetry`` 0.5:
     steps, which motion leaves, respond little), smoothed along rows (σ = ``smooth_px``: the
     line is continuous along the row — this finds the faint line on the floor under grazing
     light), its local maxima along the column above ``threshold`` with *support* in their own
     column (the laser lights dark and bright stripes alike, so the unsmoothed response stays
     near the smoothed one; past a line's end, in dark gaps, on a bar that exists on bright
     stripes only, it does not).
   * **Motion.** Where the two other frames differ (the subject moves), the residual also holds
     whatever moved; there a candidate must also be a band in this frame alone (its own
     two-sided response at least ``own_ratio`` of the residual's).
   * **Shape.** The bright run of the residual around a candidate must be about a band tall:
     a run taller than ``max_width`` band heights is a blob (a hand that only this frame shows
     there); one narrower than ``min_width`` at half maximum is a band cut by an occluding edge
     or a shadow — refused, its centre is unknown — unless at a low level (``low_level`` of the
     peak) it is a whole band whose brightness steps inside it (where the wall meets the floor):
     that one's centre is the middle of its low-level run; or unless it is one of the two parts
     of a band that an occluding edge splits over two surfaces (a second bright run beyond a
     dark gap): its centre is half a band height from the larger part's outer end.
   * **Curves and one row per column.** Candidates are linked along the columns into curves
     (across ``link_gap_px`` columns, and ``bridge_gap_px`` on the same row: the dark gaps
     between books); then the choice of one row per column is a shortest path (Viterbi) over
     the columns: the path gathers the curves' smoothed response, pays ``enter_cost`` to enter
     or leave a curve and ``jump_cost`` to switch curves. A line is one smooth curve per surface;
     a short isolated piece (motion, a stripe's end) must gather more than twice
     ``enter_cost``, and a strong short piece does not break into a long line for nothing.
     Columns that a chosen curve bridges take its row where the band is still there, weaker
     (hysteresis).
   * **Sub-pixel centre.** The centroid of the row-smoothed residual above half its peak within
     half a band height (a complete band is symmetric about its centre; the smoothing takes
     only the columns of the centre's own curve) — or, where the band lies on a slope or is
     partly covered, the middle of its two edges if they are a band height apart
     (``edge_width_tol``, ``edge_shift_px``); where an edge of the static scene cuts a band
     narrower (``cut_width``), half a band height from its intact end.
   * **Cut along the line** (``anchor_reach_px``). Where the band narrows from column to
     column towards an occluding edge with one end in line with the whole band a few columns
     away, the centre keeps its distance from that intact end.
   * **Kinks** (optional, ``kink_px``). A centre that leaves the median of its neighbours along
     the row for a column or two (a band cut by an occluding edge, a late switch between two
     curves) is dropped: ambiguous is better dropped than wrong.

   The hot loops (the box filters, the row smoothing, the peaks, the band runs, the curves and
   the path) are compiled with numba; ``bench/bench_features.py`` measures the stage.

Measured on the simulator (``bench/bench_features.py``, 30 frames, 640×480, offline): recall
within 1 px / false found columns 0.970 / 1.7 % (walk), 0.980 / 1.2 % (objects), 0.985 / 0.9 %
(planes); against every crossing of the laser plane with a surface
(``evaluate.hline_geometric_metrics``) false 1.4 / 1.0 / 0.8 %. Of the columns still missed on
walk (519), 231 are the first two columns of a piece of the line next to a jump (the true row
changes by more than 2 px, or the line starts or ends); of the 323 within four columns of one,
194 have no candidate within 1.5 rows of the truth, 94 of them no band in the image either (the
unsmoothed response within a row of the truth is below 5 DN: the truth counts lit a column that
the edge leaves at a few DN). 77 more (planes: 145) are one case, a shelf's 2 cm front at 3.1 m,
about 4 rows tall, that cuts the band at both ends: the image does not hold its centre. On 2 s
captures (60 frames, ``bench/bench_hline.py``) 0.963 / 2.0 % (walk), 0.974 / 1.5 % (objects);
within two columns of a jump of the true line (9 % and 7 % of the true columns) 0.80 / 13 % and
0.86 / 11 %, elsewhere 0.979 / 1.0 % and 0.983 / 0.9 %. Split by
``evaluate.hline_plain_columns``: where the band lies whole on one surface (92–93 % of the true
columns at 640×480) recall 0.989 / 0.992 and false 0.3 / 0.2 % — the issue's goals; the rest
(a depth step inside the band: the bookshelf's boards and books, the subject's outline; a fold:
a book's front turning into its top; a band cut to a few lit rows) recall 0.67 / 0.73, false
13–17 %, where the image does not fix the plane's crossing to a pixel. Found where the truth
has no line at all: 0.6 % of found columns (the last column of a surface at a vertical edge,
which the truth's laser mask leaves unlit).

Frames are normalised to float32 on an 8-bit scale (uint8 as is, uint16 × 255/65535, float
taken as already on that scale), so thresholds are in 8-bit digital numbers (DN) whatever the
camera's bit depth. Defaults were set on the simulator's scenes at 640×480 and 320×240 (the
band is 7.5 px tall and the stripe period 16 px at both).
"""
from __future__ import annotations

import math

import cv2
import numba
import numpy as np

from irdepth.errors import InputError
from irdepth.types import HLine

__all__ = ["to_float_frame", "check_mask", "hline_response", "hline_candidates", "xor_filter",
           "static_response", "locate_hline", "band_gap_px", "band_mask", "estimate_laser_height"]

HEIGHT_PX = 7.5
"""Default height of the laser band in the image, pixels (the paper's 7–8 px)."""
THRESHOLD = 5.0
"""Default least row-smoothed response of a candidate, 8-bit DN."""
SMOOTH_PX = 3.0
"""Default standard deviation of the response's smoothing along rows, pixels."""
SUPPORT = 2.0
"""Default least unsmoothed response in a candidate's own column, 8-bit DN."""
SUPPORT_RATIO = 0.5
"""Default least ratio of unsmoothed to smoothed response in a candidate's own column."""
ASYMMETRY = 0.25
"""Default weight of the side boxes' difference in the matched filter (:func:`hline_response`)."""
OWN_ASYMMETRY = 1.0
"""Default weight of the side boxes' difference in a frame's own response
(:func:`hline_candidates`): the band must be brighter than both sides."""


# ----------------------------------------------------------------------------------------------
# Input checks shared by the IR-frame stages
# ----------------------------------------------------------------------------------------------

def to_float_frame(frame, what: str = "frame", shape: tuple[int, int] | None = None) -> np.ndarray:
    """One IR frame as float32 on an 8-bit scale (0..255), checked.

    Parameters
    ----------
    frame : ndarray (H, W), uint8, uint16 or float
        uint8 is taken as is, uint16 is scaled by 255/65535, float is taken to be on the 8-bit
        scale already (it must be finite).
    what : str
        Name of the input in error messages (e.g. ``"frame 12"``).
    shape : (H, W), optional
        The shape the frame must have.

    Returns
    -------
    ndarray (H, W) float32

    Raises
    ------
    InputError
        Not a 2-D array, an unsupported dtype, NaN/inf values, too small, or the wrong shape.
    """
    a = np.asarray(frame)
    if a.ndim != 2:
        raise InputError(f"{what}: expected a 2-D grayscale image (H, W), got shape {a.shape}")
    if shape is not None and a.shape != tuple(shape):
        raise InputError(f"{what}: is {a.shape[1]}×{a.shape[0]} but {shape[1]}×{shape[0]} "
                         f"was expected")
    if a.shape[0] < 3 or a.shape[1] < 3:
        raise InputError(f"{what}: {a.shape[1]}×{a.shape[0]} is too small (at least 3×3)")
    if a.dtype == np.uint8:
        return a.astype(np.float32)
    if a.dtype == np.uint16:
        return a.astype(np.float32) * np.float32(255.0 / 65535.0)
    if a.dtype.kind == "f":
        out = a.astype(np.float32)
        if not np.isfinite(out).all():
            raise InputError(f"{what}: contains NaN or infinite values")
        return out
    raise InputError(f"{what}: unsupported dtype {a.dtype} (uint8, uint16 or float expected)")


def check_mask(mask, what: str, shape: tuple[int, int]) -> np.ndarray:
    """A boolean mask of the given shape, or InputError naming ``what``."""
    m = np.asarray(mask)
    if m.shape != tuple(shape):
        raise InputError(f"{what}: shape {m.shape} does not match the frame's {tuple(shape)}")
    if m.dtype != bool:
        if m.dtype.kind not in "uif":
            raise InputError(f"{what}: expected a boolean mask, got dtype {m.dtype}")
        m = m != 0
    return m


def _check_nonnegative(name: str, value: float) -> float:
    v = float(value)
    if not math.isfinite(v) or v < 0:
        raise InputError(f"{name} must be a finite number >= 0, got {value!r}")
    return v


def _check_positive(name: str, value: float, *, minimum: float = 0.0) -> float:
    v = float(value)
    if not math.isfinite(v) or v <= minimum:
        raise InputError(f"{name} must be a finite number > {minimum:g}, got {value!r}")
    return v


# ----------------------------------------------------------------------------------------------
# Matched filter
# ----------------------------------------------------------------------------------------------

def hline_response(frame, *, height_px: float = HEIGHT_PX, side_px: float | None = None,
                   gap_px: float = 1.0, asymmetry: float = ASYMMETRY) -> np.ndarray:
    """The matched filter's response to a bright horizontal bar of the band's height.

    ``centre − (above + below)/2 − asymmetry·|above − below|/2`` of the box means along each
    column: the paper's box-difference profile, less a share of the two sides' difference. With
    ``asymmetry`` 0 a horizontal step responds with half its contrast; with 1 (the smaller of the
    two differences) not at all, but a bar on a busy background (the floor's oblique stripes
    inside the side boxes) loses much of its response. The default 0.25 keeps the floor's faint
    line and halves the response of steps.

    Parameters
    ----------
    frame : ndarray (H, W), uint8, uint16 or float
        One IR frame (see :func:`to_float_frame`).
    height_px : float, keyword-only
        Height of the laser band, pixels (default 7.5; :func:`estimate_laser_height` measures it).
    side_px : float, optional, keyword-only
        Height of each side box; default ``height_px / 2``.
    gap_px : float, keyword-only
        Rows left out between the centre box and each side box, so that the band's blurred
        edges do not count as background (default 1).
    asymmetry : float, keyword-only
        Weight of the sides' difference, 0..1 (default 0.25).

    Returns
    -------
    ndarray (H, W) float32
        8-bit DN; on a lit surface with the band centred on the pixel, the brightness the laser
        adds.
    """
    img = to_float_frame(frame)
    h = _check_positive("height_px", height_px, minimum=0.5)
    s = _check_positive("side_px", side_px if side_px is not None else 0.5 * h, minimum=0.0)
    g = _check_nonnegative("gap_px", gap_px)
    k = _check_nonnegative("asymmetry", asymmetry)
    return _band_kernel(img, h, s, g, k, k)[0]


@numba.njit(cache=True, nogil=True, fastmath=True)
def _reflected_prefix(img, p):
    """Prefix sums down the columns of ``img`` extended by ``p`` reflected rows at the top and
    the bottom (BORDER_REFLECT): row t + 1 holds the sum of the extended rows 0..t."""
    H, W = img.shape
    P = np.empty((H + 2 * p + 1, W), np.float32)
    P[0, :] = 0.0
    for t in range(H + 2 * p):
        q = (t - p) % (2 * H)
        if q >= H:
            q = 2 * H - 1 - q
        p0 = P[t]
        p1 = P[t + 1]
        src = img[q]
        for j in range(W):
            p1[j] = p0[j] + src[j]
    return P


@numba.njit(cache=True, nogil=True, fastmath=True)
def _box_geometry(h, s, g):
    """The three boxes of the band filter (centre [−h/2, h/2], sides of ``s`` rows a gap ``g``
    beyond): for each, the prefix-sum rows u, v and fractions f, e of its ends
    (F(x) = P[u] + f·(P[u + 1] − P[u]), u = ⌊x + ½⌋) and its weight 1/length; also the upper
    box's top and the lower box's bottom."""
    lo0, hi0 = -0.5 * h, 0.5 * h
    lo1, hi1 = -0.5 * h - g - s, -0.5 * h - g
    lo2, hi2 = 0.5 * h + g, 0.5 * h + g + s
    u0 = int(math.floor(lo0 + 0.5))
    f0 = lo0 + 0.5 - u0
    v0 = int(math.floor(hi0 + 0.5))
    e0 = hi0 + 0.5 - v0
    u1 = int(math.floor(lo1 + 0.5))
    f1 = lo1 + 0.5 - u1
    v1 = int(math.floor(hi1 + 0.5))
    e1 = hi1 + 0.5 - v1
    u2 = int(math.floor(lo2 + 0.5))
    f2 = lo2 + 0.5 - u2
    v2 = int(math.floor(hi2 + 0.5))
    e2 = hi2 + 0.5 - v2
    w0 = 1.0 / (hi0 - lo0)
    w1 = 1.0 / (hi1 - lo1) if hi1 > lo1 else 0.0
    w2 = 1.0 / (hi2 - lo2) if hi2 > lo2 else 0.0
    return lo1, hi2, u0, f0, v0, e0, u1, f1, v1, e1, u2, f2, v2, e2, w0, w1, w2


@numba.njit(cache=True, nogil=True, fastmath=True)
def _band_kernel(img, h, s, g, k, k2):
    """``centre − (above + below)/2 − k·|above − below|/2`` of fractional box means per column,
    for two weights ``k`` and ``k2`` at once (two (H, W) float32 arrays).

    Row q covers [q − ½, q + ½]; a box over the continuous interval [lo, hi] (rows, relative to
    the output row) weighs each row by its overlap, so that a band 7.5 rows tall is matched
    exactly. Box sums come from prefix sums along the columns of the frame extended by
    reflection at the top and bottom (OpenCV's BORDER_REFLECT, ``fedcba|abcdef|fedcba``);
    where one side box reaches past the frame, the other side box stands for both.
    """
    H, W = img.shape
    p = int(math.ceil(0.5 * h + g + s)) + 2
    P = _reflected_prefix(img, p)
    # F(x), the sum of the rows up to x, is P[u] + f·(P[u + 1] − P[u]) with u = ⌊x + ½⌋ (+ p).
    (lo1, hi2, u0, f0, v0, e0, u1, f1, v1, e1, u2, f2, v2, e2, w0, w1,
     w2) = _box_geometry(h, s, g)
    hk = 0.5 * k
    hk2 = 0.5 * k2
    out = np.empty((H, W), np.float32)
    out2 = np.empty((H, W), np.float32)
    for r in range(H):
        i = r + p
        # A side box that reaches past the top or bottom of the frame is not background that
        # was seen: the other side stands for both (a band at the frame's edge).
        above_out = r + lo1 < -0.5
        below_out = r + hi2 > H - 0.5
        for j in range(W):
            c = (P[i + v0, j] + e0 * (P[i + v0 + 1, j] - P[i + v0, j])
                 - P[i + u0, j] - f0 * (P[i + u0 + 1, j] - P[i + u0, j])) * w0
            a = (P[i + v1, j] + e1 * (P[i + v1 + 1, j] - P[i + v1, j])
                 - P[i + u1, j] - f1 * (P[i + u1 + 1, j] - P[i + u1, j])) * w1
            b = (P[i + v2, j] + e2 * (P[i + v2 + 1, j] - P[i + v2, j])
                 - P[i + u2, j] - f2 * (P[i + u2 + 1, j] - P[i + u2, j])) * w2
            if below_out and not above_out:
                b = a
            elif above_out and not below_out:
                a = b
            base = c - 0.5 * (a + b)
            out[r, j] = base - hk * abs(a - b)
            out2[r, j] = base - hk2 * abs(a - b)
    return out, out2


@numba.njit(cache=True, nogil=True, fastmath=True)
def _band_kernel1(img, o0, o1, n_other, h, s, g, k):
    """The response of :func:`_band_kernel` for one weight ``k`` (the same values), of the
    frame ``img`` less what stays put in ``n_other`` other frames (0: the frame itself; 1: less
    ``o0``; 2: less the per-pixel minimum of ``o0`` and ``o1``, :func:`static_response`).

    Returns (response, image): two (H, W) float32 arrays, the second the image whose response
    was taken (the residual, or ``img`` itself when ``n_other`` is 0).
    """
    H, W = img.shape
    if n_other == 0:
        res = img
    else:
        res = np.empty((H, W), np.float32)
        for r in range(H):
            a = img[r]
            b = o0[r]
            c = o1[r]
            d = res[r]
            if n_other == 1:
                for j in range(W):
                    d[j] = a[j] - b[j]
            else:
                for j in range(W):
                    d[j] = a[j] - min(b[j], c[j])
    p = int(math.ceil(0.5 * h + g + s)) + 2
    P = _reflected_prefix(res, p)
    (lo1, hi2, u0, f0, v0, e0, u1, f1, v1, e1, u2, f2, v2, e2, w0, w1,
     w2) = _box_geometry(h, s, g)
    hk = 0.5 * k
    out = np.empty((H, W), np.float32)
    for r in range(H):
        i = r + p
        above_out = r + lo1 < -0.5
        below_out = r + hi2 > H - 0.5
        mode = 1 if (below_out and not above_out) else (2 if (above_out and not below_out) else 0)
        A0 = P[i + v0]
        A1 = P[i + v0 + 1]
        B0 = P[i + u0]
        B1 = P[i + u0 + 1]
        C0 = P[i + v1]
        C1 = P[i + v1 + 1]
        D0 = P[i + u1]
        D1 = P[i + u1 + 1]
        E0 = P[i + v2]
        E1 = P[i + v2 + 1]
        G0 = P[i + u2]
        G1 = P[i + u2 + 1]
        o = out[r]
        for j in range(W):
            c = (A0[j] + e0 * (A1[j] - A0[j]) - B0[j] - f0 * (B1[j] - B0[j])) * w0
            a = (C0[j] + e1 * (C1[j] - C0[j]) - D0[j] - f1 * (D1[j] - D0[j])) * w1
            b = (E0[j] + e2 * (E1[j] - E0[j]) - G0[j] - f2 * (G1[j] - G0[j])) * w2
            if mode == 1:
                b = a
            elif mode == 2:
                a = b
            base = c - 0.5 * (a + b)
            o[j] = base - hk * abs(a - b)
    return out, res


def _smooth_rows(r: np.ndarray, sigma_px: float, lo: np.ndarray | None = None,
                 hi: np.ndarray | None = None) -> np.ndarray:
    """Gaussian smoothing along rows only (the line is nearly horizontal), reflected borders.

    The same as ``cv2.GaussianBlur`` with a (2⌈3σ⌉ + 1) × 1 kernel and BORDER_REFLECT. With
    ``lo`` and ``hi`` ((H,) int64 each), ``r`` is known to be zero in row i outside columns
    ``lo[i]:hi[i]`` (none where ``lo[i] >= hi[i]``): only the columns the kernel reaches from
    there are computed, the rest of the result is 0 (the same values as the whole smoothing).
    """
    if sigma_px <= 0:
        return r
    k = int(math.ceil(3 * sigma_px))
    x = np.arange(-k, k + 1, dtype=np.float64)
    w = np.exp(-0.5 * (x / sigma_px) ** 2)
    w = (w / w.sum()).astype(np.float32)
    if lo is None:
        return _smooth_rows_kernel(np.ascontiguousarray(r, np.float32), w)
    return _smooth_rows_span(np.ascontiguousarray(r, np.float32), w, lo, hi)


@numba.njit(cache=True, nogil=True, fastmath=True)
def _smooth_rows_span(img, w, lo, hi):
    """:func:`_smooth_rows_kernel` where row i is zero outside columns lo[i]:hi[i]."""
    H, W = img.shape
    k = (w.shape[0] - 1) // 2
    out = np.zeros((H, W), np.float32)
    ext = np.empty(W + 2 * k, np.float32)
    for r in range(H):
        if lo[r] >= hi[r]:
            continue
        # Output columns reached from lo:hi (and their reflections at the borders).
        a = lo[r] - k
        b = hi[r] + k
        if a < k:
            a = 0
        if b > W - k:
            b = W
        a = max(a, 0)
        b = min(b, W)
        for j in range(W):
            ext[j + k] = img[r, j]
        for j in range(k):  # reflected: cba|abc…
            ext[k - 1 - j] = img[r, min(j, W - 1)]
            ext[W + k + j] = img[r, max(W - 1 - j, 0)]
        o = out[r, a:b]
        n = b - a
        for t in range(2 * k + 1):
            wt = w[t]
            e = ext[a + t:a + t + n]
            for j in range(n):
                o[j] += wt * e[j]
    return out


def _moving_excess(own, oo0, oo1, moving, wdw):
    """Where ``moving``: ``own`` less the maximum of ``oo0`` and ``oo1`` over a wdw × wdw
    window (``cv2.dilate``); 0 elsewhere. Returns (excess (H, W) float32, lo (H,), hi (H,)):
    per row, the columns that may be non-zero (lo >= hi: none)."""
    H, W = moving.shape
    others_max = cv2.dilate(np.maximum(oo0, oo1), np.ones((wdw, wdw), np.uint8))
    out = np.zeros((H, W), np.float32)
    cv2.subtract(own, others_max, dst=out, mask=moving.view(np.uint8))
    rows = moving.any(axis=1)
    lo = np.where(rows, 0, W).astype(np.int64)
    hi = np.where(rows, W, 0).astype(np.int64)
    return out, lo, hi


@numba.njit(cache=True, nogil=True, fastmath=True)
def _smooth_rows_kernel(img, w):
    H, W = img.shape
    k = (w.shape[0] - 1) // 2
    out = np.zeros((H, W), np.float32)
    ext = np.empty(W + 2 * k, np.float32)
    for r in range(H):
        for j in range(W):
            ext[j + k] = img[r, j]
        for j in range(k):  # reflected: cba|abc…
            ext[k - 1 - j] = img[r, min(j, W - 1)]
            ext[W + k + j] = img[r, max(W - 1 - j, 0)]
        o = out[r]
        for t in range(2 * k + 1):
            wt = w[t]
            for j in range(W):
                o[j] += wt * ext[j + t]
    return out


def _candidates(raw: np.ndarray, threshold: float, smooth_px: float, support: float,
                support_ratio: float) -> tuple[np.ndarray, np.ndarray]:
    """(candidate mask, row-smoothed response) of a raw response; see :func:`hline_candidates`."""
    r = _smooth_rows(raw, _check_nonnegative("smooth_px", smooth_px))
    mask = _peaks_kernel(r, raw, np.float32(threshold), np.float32(support),
                         np.float32(support_ratio))
    return mask, r


@numba.njit(cache=True, nogil=True)
def _peaks_kernel(r, raw, threshold, support, ratio):
    """Local maxima along the column of ``r`` above ``threshold`` with support in ``raw``.

    Non-maximum suppression along the column: one candidate per bar. Support in the column
    itself (the best raw response within a row): the laser adds light on dark and bright
    stripes alike, so its unsmoothed response stays up all along the line; the smoothing's
    spill past a line's end or into a dark gap does not, nor does a bar that exists on bright
    stripes only (a stripe's end on a limb).
    """
    H, W = r.shape
    mask = np.zeros((H, W), np.bool_)
    for i in range(1, H - 1):
        for j in range(W):
            v = r[i, j]
            if v > threshold and v >= r[i - 1, j] and v > r[i + 1, j]:
                sup = max(raw[i - 1, j], raw[i, j], raw[i + 1, j])
                if sup > support and sup > ratio * v:
                    mask[i, j] = True
    return mask



@numba.njit(cache=True, nogil=True)
def _peak_list(r, raw, threshold, support, ratio):
    """The candidates of :func:`_peaks_kernel` as (rows, cols), in row-major order."""
    m = _peaks_kernel(r, raw, threshold, support, ratio)
    H, W = m.shape
    n = 0
    for i in range(H):
        for j in range(W):
            if m[i, j]:
                n += 1
    rows = np.empty(n, np.int64)
    cols = np.empty(n, np.int64)
    n = 0
    for i in range(H):
        for j in range(W):
            if m[i, j]:
                rows[n] = i
                cols[n] = j
                n += 1
    return rows, cols

def hline_candidates(frame, *, height_px: float = HEIGHT_PX, threshold: float = THRESHOLD,
                     smooth_px: float = SMOOTH_PX, support: float = SUPPORT,
                     support_ratio: float = SUPPORT_RATIO, asymmetry: float = ASYMMETRY,
                     side_px: float | None = None, gap_px: float = 1.0
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Candidate H-line pixels of one frame on its own, and the frame's laser evidence.

    Parameters
    ----------
    frame : ndarray (H, W), uint8, uint16 or float
        One IR frame (see :func:`to_float_frame`).
    height_px, side_px, gap_px, asymmetry : keyword-only
        The matched filter of the mask (see :func:`hline_response`).
    threshold : float, keyword-only
        Least row-smoothed response of a candidate, 8-bit DN of added brightness (default 5:
        about six times the noise of the smoothed response at the simulator's noise; the line
        on the 70 %-albedo wall at 4 m responds with about 45, on the floor under grazing light
        with 6–12).
    smooth_px : float, keyword-only
        Standard deviation of the Gaussian that smooths the response along rows before the
        threshold, pixels (default 3): the line is continuous along the row, noise is not.
    support : float, keyword-only
        Least unsmoothed response in the candidate's own column (within one row), DN (default 2).
    support_ratio : float, keyword-only
        Least ratio of the unsmoothed to the smoothed response (default 0.5); see the notes.

    Returns
    -------
    mask : ndarray (H, W) bool
        Local maxima along the column of the frame's own row-smoothed matched-filter response
        above ``threshold``, with support in their own column. :func:`locate_hline` uses it only
        when no other frame is given (the first frame of a live run) or with the mask XOR.
    response : ndarray (2, H, W) float32
        The frame's laser evidence that :func:`locate_hline` takes, for this frame and as one
        of the two other frames of a neighbour: ``[0]`` the frame itself on the 8-bit scale
        (the removal of what stays put works on images, where the laser only ever adds light;
        see the module notes), ``[1]`` the frame's own two-sided matched-filter response
        (asymmetry 1: the band brighter than both sides), which tells the laser from motion.

    Notes
    -----
    The support tests remove the smoothing's spill past a line's end and into dark gaps (between
    books), and the bars that exist only on the bright stripes (a stripe's end at a limb's
    edge): the laser adds light on dark and bright stripes alike, so its unsmoothed response
    stays near the smoothed one all along the line.
    """
    img = to_float_frame(frame)
    h = _check_positive("height_px", height_px, minimum=0.5)
    s = _check_positive("side_px", side_px if side_px is not None else 0.5 * h, minimum=0.0)
    g = _check_nonnegative("gap_px", gap_px)
    k = _check_nonnegative("asymmetry", asymmetry)
    raw, own = _band_kernel(img, h, s, g, k, OWN_ASYMMETRY)
    mask, _ = _candidates(raw, threshold, smooth_px, support, support_ratio)
    evidence = np.empty((2,) + img.shape, np.float32)
    evidence[0] = img
    evidence[1] = own
    return mask, evidence


# ----------------------------------------------------------------------------------------------
# False-response removal
# ----------------------------------------------------------------------------------------------

def _dilate(mask: np.ndarray, tol_px: int) -> np.ndarray:
    if tol_px <= 0:
        return mask
    k = np.ones((2 * tol_px + 1, 2 * tol_px + 1), np.uint8)
    return cv2.dilate(mask.view(np.uint8), k).view(bool)


def xor_filter(mask: np.ndarray, others: list[np.ndarray], *, tol_px: int = 1) -> np.ndarray:
    """Candidates of ``mask`` that are not (within ``tol_px``) a candidate in *every* other mask.

    With one other mask this is the paper's XOR (keeping only ``mask``'s side); with two it keeps
    a candidate that either neighbour lacks — see the module notes on turnarounds.

    Parameters
    ----------
    mask : ndarray (H, W) bool
    others : list of ndarray (H, W) bool
    tol_px : int, keyword-only
        Half-size of the square neighbourhood that counts as "the same place" (default 1).
    """
    if not others:
        return mask
    still = np.ones_like(mask)
    for o in others:
        still &= _dilate(o, tol_px)
    return mask & ~still


def static_response(images: list[np.ndarray]) -> np.ndarray:
    """What stays put in two other frames: their per-pixel minimum.

    The laser only adds light, so where the scene is static each frame is the scene plus its
    own band; in the minimum of two frames whose bands lie apart, each band is replaced by the
    other frame's view of the scene there, which is the scene itself.

    Parameters
    ----------
    images : list of ndarray (H, W) float32
        The other frames' laser evidence (:func:`hline_candidates`), one or two.

    Returns
    -------
    ndarray (H, W) float32
    """
    if len(images) == 1:
        return images[0]
    return np.minimum(images[0], images[1])


# ----------------------------------------------------------------------------------------------
# Curves and the choice of one row per column (compiled)
# ----------------------------------------------------------------------------------------------

@numba.njit(cache=True)
def _link_curves(cols, rows, W, max_gap, step_px, max_slope, bridge_gap, bridge_px):
    """Curve id of every candidate (candidates sorted by column, then row).

    A candidate of column c continues a curve whose last candidate lies in a column
    c − 1 − max_gap … c − 1, within ``step_px`` rows (plus half a row per skipped column) of the
    curve's predicted row (its last row moved on by its slope) or of its last row; claims are
    settled nearest first, one candidate per curve and column.
    """
    n = cols.shape[0]
    cid = np.full(n, -1, np.int64)
    last = np.empty(n, np.int64)
    slope = np.zeros(n, np.float64)
    length = np.zeros(n, np.int64)
    open_ids = np.empty(n, np.int64)
    n_open = 0
    n_cur = 0
    a = 0
    while a < n:
        c = cols[a]
        b = a
        while b < n and cols[b] == c:
            b += 1
        # Close the curves that can no longer continue.
        k = 0
        for q in range(n_open):
            s = open_ids[q]
            if cols[last[s]] >= c - 1 - max(max_gap, bridge_gap):
                open_ids[k] = s
                k += 1
        n_open = k
        cap = (b - a) * max(n_open, 1)
        pd = np.empty(cap, np.float64)
        pi = np.empty(cap, np.int64)
        ps = np.empty(cap, np.int64)
        m = 0
        for i in range(a, b):
            for q in range(n_open):
                s = open_ids[q]
                j = last[s]
                dc = c - cols[j]
                tol = step_px + 0.5 * (dc - 1)
                d = min(abs(rows[i] - (rows[j] + slope[s] * dc)), abs(rows[i] - rows[j]))
                if dc - 1 > max_gap:
                    # A longer gap only on the curve's own row (collinear: dark gaps between books)
                    tol = bridge_px
                    d = abs(rows[i] - rows[j])
                if d <= tol:
                    pd[m] = d
                    pi[m] = i
                    ps[m] = s
                    m += 1
        order = np.argsort(pd[:m])
        claimed = np.zeros(n_cur + (b - a), np.bool_)
        for q in range(m):
            t = order[q]
            i = pi[t]
            s = ps[t]
            if cid[i] >= 0 or claimed[s]:
                continue
            j = last[s]
            step = (rows[i] - rows[j]) / (cols[i] - cols[j])
            if length[s] > 1:
                step = 0.7 * slope[s] + 0.3 * step
            slope[s] = min(max(step, -max_slope), max_slope)
            cid[i] = s
            last[s] = i
            length[s] += 1
            claimed[s] = True
        for i in range(a, b):
            if cid[i] < 0:
                cid[i] = n_cur
                last[n_cur] = i
                slope[n_cur] = 0.0
                length[n_cur] = 1
                open_ids[n_open] = n_cur
                n_open += 1
                n_cur += 1
        a = b
    return cid, n_cur


@numba.njit(cache=True)
def _choose_path(cols, cid, score, first, last, W, enter_cost, jump_cost):
    """One candidate (or none) per column: the path of greatest evidence (Viterbi).

    States per column: "no line", or one of the curves spanning the column (a curve's gap
    columns have no candidate and score 0). Moving on along a curve is free; switching to
    another curve costs ``jump_cost``; entering a curve from "no line" or leaving it costs
    ``enter_cost``, except at the image's left and right borders (the curve may go on outside
    the frame). Returns the chosen candidate index per column (−1: none).
    """
    n_c = first.shape[0]
    span = last - first + 1
    base = np.zeros(n_c + 1, np.int64)
    for p in range(n_c):
        base[p + 1] = base[p] + span[p]
    cand_at = np.full(base[n_c], -1, np.int64)
    for i in range(cols.shape[0]):
        p = cid[i]
        if p >= 0:
            cand_at[base[p] + cols[i] - first[p]] = i
    back = np.full(base[n_c], -2, np.int64)   # previous state: -1 none, p curve
    back_none = np.full(W, -1, np.int64)
    val = np.full(n_c, -1e30)
    # Curves active in each column, in a flat list ordered by column.
    starts = np.zeros(W + 1, np.int64)
    for p in range(n_c):
        for c in range(first[p], last[p] + 1):
            starts[c + 1] += 1
    for c in range(W):
        starts[c + 1] += starts[c]
    fill = starts[:-1].copy()
    active = np.empty(starts[W], np.int64)
    for p in range(n_c):
        for c in range(first[p], last[p] + 1):
            active[fill[c]] = p
            fill[c] += 1
    v_none = 0.0
    new_val = np.full(n_c, -1e30)
    for c in range(W):
        # Best and second-best curve value of the previous column.
        b1 = -1e30
        b1p = -1
        b2 = -1e30
        b2p = -1
        if c > 0:
            for q in range(starts[c - 1], starts[c]):
                p = active[q]
                if val[p] > b1:
                    b2, b2p = b1, b1p
                    b1, b1p = val[p], p
                elif val[p] > b2:
                    b2, b2p = val[p], p
        nn = v_none
        back_none[c] = -1
        if b1p >= 0 and b1 - enter_cost > nn:
            nn = b1 - enter_cost
            back_none[c] = b1p
        for q in range(starts[c], starts[c + 1]):
            p = active[q]
            k = base[p] + c - first[p]
            i = cand_at[k]
            r = score[i] if i >= 0 else 0.0
            best = v_none - (0.0 if c == 0 else enter_cost)
            bk = -1
            if c > first[p] and val[p] > best:
                best = val[p]
                bk = p
            other, other_p = (b2, b2p) if b1p == p else (b1, b1p)
            if other_p >= 0 and other - jump_cost > best:
                best = other - jump_cost
                bk = other_p
            new_val[p] = best + r
            back[k] = bk
        # Curves that ended in the previous column are no longer reachable.
        if c > 0:
            for q in range(starts[c - 1], starts[c]):
                p = active[q]
                if last[p] == c - 1:
                    val[p] = -1e30
        for q in range(starts[c], starts[c + 1]):
            p = active[q]
            val[p] = new_val[p]
        v_none = nn
    # Leaving at the right border is free.
    best = v_none
    state = -1
    for q in range(starts[W - 1], starts[W]):
        p = active[q]
        if val[p] > best:
            best = val[p]
            state = p
    chosen = np.full(W, -1, np.int64)
    curve = np.full(W, -1, np.int64)
    for c in range(W - 1, -1, -1):
        if state >= 0:
            k = base[state] + c - first[state]
            chosen[c] = cand_at[k]
            curve[c] = state
            state = back[k]
        else:
            state = back_none[c]
    return chosen, curve


# ----------------------------------------------------------------------------------------------
# Band shape and centre
# ----------------------------------------------------------------------------------------------

@numba.njit(cache=True, nogil=True)
def _band_run(res, rows, cols, h, level, floor_dn):
    """The bright run around each candidate: its top and bottom ends, rows.

    ``res`` is the (row-smoothed) residual, where a band is a plateau on a zero background. The
    peak is the largest value within ±h/2 rows of the candidate row; the run is followed up and
    down to the first rows below ``max(level × peak, floor_dn)`` (level 0.5: the full width at
    half maximum), at most 2h rows away, linearly interpolated; the frame's border ends a run.
    NaN where the run does not end within reach. Returns (top, bottom), (N,) float64 each.
    """
    H = res.shape[0]
    k = int(math.ceil(0.5 * h))
    reach = int(math.ceil(2.0 * h))
    n = rows.shape[0]
    top = np.empty(n, np.float64)
    bot = np.empty(n, np.float64)
    for q in range(n):
        r0 = rows[q]
        c = cols[q]
        pk = r0
        for t in range(max(r0 - k, 0), min(r0 + k, H - 1) + 1):
            if res[t, c] > res[pk, c]:
                pk = t
        half = max(level * res[pk, c], floor_dn)
        for side in range(2):
            sign = -1 if side == 0 else 1
            end = np.nan
            for step in range(1, reach + 1):
                t = pk + sign * step
                if t < 0 or t >= H:
                    end = t - sign  # the frame's border ends the run
                    break
                v0 = res[t, c]
                if v0 < half:
                    v1 = res[t - sign, c]
                    frac = (v1 - half) / max(v1 - v0, 1e-6)
                    end = (t - sign) + sign * min(max(frac, 0.0), 1.0)
                    break
            if side == 0:
                top[q] = end
            else:
                bot[q] = end
    return top, bot


def _centroid(prof_img: np.ndarray, rows: np.ndarray, cols: np.ndarray, h: float) -> np.ndarray:
    """Centroid of ``prof_img`` above half its value at ``rows``, within ±h/2 rows of ``rows``."""
    H = prof_img.shape[0]
    k = int(math.ceil(0.5 * h))
    offs = np.arange(-k, k + 1)
    rr = rows[None, :] + offs[:, None]  # (2k+1, C)
    inside = (rr >= 0) & (rr < H)
    prof = prof_img[np.clip(rr, 0, H - 1), cols[None, :]]
    peak = prof_img[rows, cols]
    w = np.where(inside, np.clip(prof - 0.5 * peak[None, :], 0.0, None), 0.0)
    wsum = w.sum(axis=0)
    return rows + (w * offs[:, None]).sum(axis=0) / np.maximum(wsum, 1e-12)


def _band_centre(prof_img: np.ndarray, rows: np.ndarray, cols: np.ndarray, h: float,
                 width_tol: float, min_shift_px: float) -> np.ndarray:
    """Sub-pixel band centre per column: the centroid (:func:`_centroid`), or the middle of the
    band's two edges where those differ.

    The centroid of a band lying on a brightness slope (a moving subject's stripe or shading
    that the other frames do not cancel) or partly covered leans to the brighter side. The
    band's own edges — the steepest rise above the centre and the steepest fall below it,
    within half a band and 2 px more, each to a sub-pixel by a parabola — lie a band height
    apart whatever the slope; where they do (within ``width_tol`` band heights) and their
    middle differs from the centroid by more than ``min_shift_px``, the middle is taken.
    """
    cen = _centroid(prof_img, rows, cols, h)
    if len(rows) == 0:
        return cen
    H = prof_img.shape[0]
    k = int(math.ceil(0.5 * h)) + 2
    offs = np.arange(-k, k + 1)
    prof = prof_img[np.clip(rows[None, :] + offs[:, None], 0, H - 1), cols[None, :]]
    d = (prof[1:] - prof[:-1]).astype(np.float64)       # between rows, at offs[:-1] + 0.5
    pos = offs[:-1] + 0.5
    n = len(pos)

    def steepest(a):
        i = np.argmax(a, axis=0)
        j = np.arange(a.shape[1])
        a1 = a[i, j]
        a0 = np.where(i > 0, a[np.maximum(i - 1, 0), j], a1)
        a2 = np.where(i < n - 1, a[np.minimum(i + 1, n - 1), j], a1)
        a0 = np.where(np.isfinite(a0), a0, a1)
        a2 = np.where(np.isfinite(a2), a2, a1)
        den = a0 - 2.0 * a1 + a2
        with np.errstate(divide="ignore", invalid="ignore"):
            off = np.where(den < 0, 0.5 * (a0 - a2) / den, 0.0)
        return pos[i] + np.clip(off, -0.5, 0.5)

    top = steepest(np.where(pos[:, None] <= 1.5, d, -np.inf))     # the rise, above
    bot = steepest(np.where(pos[:, None] >= -1.5, -d, -np.inf))   # the fall, below
    mid = rows + 0.5 * (top + bot)
    use = (np.abs((bot - top) - h) <= width_tol * h) & (np.abs(mid - cen) > min_shift_px)
    return np.where(use, mid, cen)


def _gauss(sigma_px: float) -> np.ndarray:
    """The normalised Gaussian weights of :func:`_smooth_rows` ((2⌈3σ⌉ + 1,) float32)."""
    if sigma_px <= 0:
        return np.ones(1, np.float32)
    k = int(math.ceil(3 * sigma_px))
    x = np.arange(-k, k + 1, dtype=np.float64)
    w = np.exp(-0.5 * (x / sigma_px) ** 2)
    return (w / w.sum()).astype(np.float32)


@numba.njit(cache=True, nogil=True)
def _curve_smooth(res, rs, rows, cols, lab, w, half):
    """``rs`` (the residual smoothed along rows) where, around each chosen centre (rows
    ``rows[q] ± half`` of column ``cols[q]``), the smoothing takes only the columns whose chosen
    curve is the centre's own (``lab``: curve per column, −1 none): another surface's band a
    few rows away (a book's edge) or its absence does not pull the centroid."""
    H, W = res.shape
    k = (w.shape[0] - 1) // 2
    out = rs.copy()
    for q in range(rows.shape[0]):
        c = cols[q]
        me = lab[c]
        a = max(rows[q] - half, 0)
        b = min(rows[q] + half, H - 1)
        for r in range(a, b + 1):
            acc = 0.0
            ws = 0.0
            for t in range(-k, k + 1):
                j = c + t
                if j < 0 or j >= W or lab[j] != me:
                    continue
                acc += w[t + k] * res[r, j]
                ws += w[t + k]
            out[r, c] = acc / ws
    return out


@numba.njit(cache=True, nogil=True)
def _edge_strength(o0, o1, top, bot, cols, half_cols):
    """How strongly what stays put (the per-pixel minimum of the two other frames) steps along
    the column at each end of a band run: the largest |S(r + 1) − S(r − 1)| / 2 within ±2 rows
    of the end and ±``half_cols`` columns. Returns (at the top, at the bottom), (N,) each."""
    H, W = o0.shape
    n = cols.shape[0]
    g_top = np.zeros(n, np.float64)
    g_bot = np.zeros(n, np.float64)
    for q in range(n):
        for side in range(2):
            e = top[q] if side == 0 else bot[q]
            if not np.isfinite(e):
                continue
            r0 = int(math.floor(e + 0.5))
            best = 0.0
            for r in range(max(r0 - 2, 1), min(r0 + 2, H - 2) + 1):
                for j in range(max(cols[q] - half_cols, 0), min(cols[q] + half_cols, W - 1) + 1):
                    a = min(o0[r + 1, j], o1[r + 1, j])
                    b = min(o0[r - 1, j], o1[r - 1, j])
                    g = 0.5 * abs(a - b)
                    if g > best:
                        best = g
            if side == 0:
                g_top[q] = best
            else:
                g_bot[q] = best
    return g_top, g_bot


@numba.njit(cache=True, nogil=True)
def _run_end(res, r, c, sign, half):
    """Sub-pixel end of a run whose last row above ``half`` is ``r`` (going ``sign``)."""
    H = res.shape[0]
    t = r + sign
    if t < 0 or t >= H:
        return float(r)
    v1 = res[r, c]
    v0 = res[t, c]
    return r + sign * min(max((v1 - half) / max(v1 - v0, 1e-6), 0.0), 1.0)


@numba.njit(cache=True, nogil=True)
def _half_max_rows(res, pk, c, peak):
    """First and last row, in column ``c``, of the run about row ``pk`` where the residual stays
    at or above half of ``peak``."""
    H = res.shape[0]
    a = pk
    while a > 0 and res[a - 1, c] >= 0.5 * peak:
        a -= 1
    b = pk
    while b < H - 1 and res[b + 1, c] >= 0.5 * peak:
        b += 1
    return a, b


@numba.njit(cache=True, nogil=True)
def _split_centre(res, rows, cols, h, reach, level, max_width, min_diff_px, min_part):
    """The centre of a band that an occluding edge splits into two parts, one on each surface.

    Where an occluding edge crosses the band (a board's front and the wall behind it), the band
    is two bright runs of the (row-smoothed) residual ``res`` separated by a dark gap (the
    edge's laser shadow, or the edge itself), each narrower than a whole band; their outer ends
    are the band's own edges, their inner ends the cut. The band's centre lies in the larger
    part (the one holding more of the band's height), half a band height (``h``) from that
    part's outer end. For each candidate (``rows``, ``cols``): the run around its peak (the
    largest value within ±h/2 rows) at half maximum, a second run beyond a gap whose peak is
    at least ``level`` of the first's (searched up to ``reach`` rows beyond each end; between
    the two, the residual falls below half of the smaller peak), the two together at most
    ``max_width`` rows tall, one of them wider by more than ``min_diff_px`` and at least
    ``min_part`` rows wide (a part narrower than half a band need not hold its surface's
    centre). Returns (N,) float64: the centre, NaN where no such pair.
    """
    H = res.shape[0]
    n = rows.shape[0]
    out = np.full(n, np.nan)
    k = int(math.ceil(0.5 * h))
    rr = int(math.ceil(reach))
    for q in range(n):
        c = cols[q]
        pk = rows[q]
        for t in range(max(rows[q] - k, 0), min(rows[q] + k, H - 1) + 1):
            if res[t, c] > res[pk, c]:
                pk = t
        p1 = res[pk, c]
        if p1 <= 0:
            continue
        # The first part's ends at half maximum (integer rows where it stays above).
        a1, b1 = _half_max_rows(res, pk, c, p1)
        best = -1
        bside = 0
        bval = 0.0
        for side in range(2):
            lo = a1 - rr if side == 0 else b1 + 1
            hi = a1 - 1 if side == 0 else b1 + rr
            for t in range(max(lo, 0), min(hi, H - 1) + 1):
                if res[t, c] > bval:
                    bval = res[t, c]
                    best = t
                    bside = side
        if best < 0 or bval < level * p1:
            continue
        p2 = bval
        # The gap: between the parts the residual falls below half of the smaller peak.
        dip = 1e30
        g0 = best + 1 if bside == 0 else b1 + 1
        g1 = a1 - 1 if bside == 0 else best - 1
        for t in range(g0, g1 + 1):
            dip = min(dip, res[t, c])
        if g1 < g0 or dip >= 0.5 * min(p1, p2):
            continue
        a2, b2 = _half_max_rows(res, best, c, p2)
        if (bside == 0 and b2 >= a1) or (bside == 1 and a2 <= b1):
            continue
        # Sub-pixel ends: linear interpolation to half the part's own peak.
        pu = p2 if bside == 0 else p1
        pl = p1 if bside == 0 else p2
        ia0, ib0 = (a2, b2) if bside == 0 else (a1, b1)   # the upper part's rows
        ja0, jb0 = (a1, b1) if bside == 0 else (a2, b2)   # the lower part's
        top_a = _run_end(res, ia0, c, -1, 0.5 * pu)
        bot_a = _run_end(res, ib0, c, 1, 0.5 * pu)
        top_b = _run_end(res, ja0, c, -1, 0.5 * pl)
        bot_b = _run_end(res, jb0, c, 1, 0.5 * pl)
        if bot_b - top_a > max_width:
            continue
        # The larger part holds the centre, half a band from its outer end.
        wa = bot_a - top_a
        wb = bot_b - top_b
        if wa > wb + min_diff_px and wa >= min_part:
            out[q] = top_a + 0.5 * h
        elif wb > wa + min_diff_px and wb >= min_part:
            out[q] = bot_b - 0.5 * h
        # as large: the centre lies at the cut, unknown
    return out


@numba.njit(cache=True, nogil=True)
def _anchor_cut(row_px, top, bot, lab, decided, reach, tol_px, cut_px, max_w):
    """Centres of bands cut along the line: ``row_px`` (W,) with the centre moved where the
    band's bright run (``top``, ``bot`` (W,): its ends at half maximum, rows; NaN none) is
    narrower by more than ``cut_px`` than the widest run (at most ``max_w`` rows) of the same
    curve (``lab`` (W,), −1 none) within ``reach`` columns on one side, and one of its ends is
    in line with that run's (within ``tol_px``) while the other lies more than ``cut_px``
    inside: a band that an occluding edge or its laser shadow cuts more and more as the line
    nears the edge. The centre keeps the wider run's distance from the intact end. Where both
    sides give a centre: their mean if they agree within ``tol_px``, else the centre stays.
    Columns set by the cut or low-level tests (``decided``) are left alone. The two sides are
    treated alike, so a mirrored frame gives the mirrored result."""
    W = row_px.shape[0]
    out = row_px.copy()
    # Widest runs first: a column's reference is wider by more than cut_px, so its centre is
    # final (moved already where it is cut itself) when the column's turn comes.
    wd = bot - top
    order = np.argsort(np.where(np.isfinite(wd), -wd, np.inf))
    for c in order:
        if lab[c] < 0 or decided[c] or not np.isfinite(row_px[c]) or not np.isfinite(top[c]) \
                or not np.isfinite(bot[c]):
            continue
        n_ok = 0
        acc0 = 0.0
        acc1 = 0.0
        for side in range(2):
            s = -1 if side == 0 else 1
            best = -1
            bw = -1.0
            for k in range(1, reach + 1):
                d = c + s * k
                if d < 0 or d >= W or lab[d] != lab[c] or not np.isfinite(row_px[d]):
                    break
                if np.isfinite(top[d]) and np.isfinite(bot[d]) and bot[d] - top[d] > bw \
                        and bot[d] - top[d] <= max_w:
                    bw = bot[d] - top[d]
                    best = d
            if best < 0 or bw - (bot[c] - top[c]) <= cut_px:
                continue
            dt = top[c] - top[best]
            db = bot[c] - bot[best]
            if abs(db) <= tol_px and dt > cut_px:
                v = out[best] + db
            elif abs(dt) <= tol_px and -db > cut_px:
                v = out[best] + dt
            else:
                continue
            if n_ok == 0:
                acc0 = v
            else:
                acc1 = v
            n_ok += 1
        if n_ok == 1:
            out[c] = acc0
        elif n_ok == 2 and abs(acc0 - acc1) <= tol_px:
            out[c] = 0.5 * (acc0 + acc1)
    return out


@numba.njit(cache=True, nogil=True)
def _drop_between(row_px, min_step, max_dev):
    """``row_px`` with NaN where a found row lies between its two neighbours' (columns c − 1 and
    c + 1, both found) that differ by more than ``min_step`` rows, more than ``max_dev`` rows
    from each: the column of a step of the line, whose pixels straddle the two surfaces."""
    W = row_px.shape[0]
    out = row_px.copy()
    for c in range(1, W - 1):
        v = row_px[c]
        a = row_px[c - 1]
        b = row_px[c + 1]
        if not (np.isfinite(v) and np.isfinite(a) and np.isfinite(b)):
            continue
        if abs(a - b) > min_step and min(abs(v - a), abs(v - b)) > max_dev \
                and min(a, b) < v < max(a, b):
            out[c] = np.nan
    return out


@numba.njit(cache=True, nogil=True)
def _drop_kinks(row_px, half, max_dev):
    """``row_px`` with NaN where a found row lies more than ``max_dev`` rows from the median of
    the found rows in columns c − half … c + half (itself included; at least half + 1 of them)."""
    W = row_px.shape[0]
    out = row_px.copy()
    buf = np.empty(2 * half + 1, np.float64)
    for c in range(W):
        v = row_px[c]
        if not np.isfinite(v):
            continue
        m = 0
        for d in range(max(c - half, 0), min(c + half, W - 1) + 1):
            if np.isfinite(row_px[d]):
                buf[m] = row_px[d]
                m += 1
        if m < half + 1:
            continue
        srt = np.sort(buf[:m])
        med = srt[m // 2] if m % 2 == 1 else 0.5 * (srt[m // 2 - 1] + srt[m // 2])
        if abs(v - med) > max_dev:
            out[c] = np.nan
    return out


def _evidence(x, name: str) -> tuple[np.ndarray, np.ndarray | None]:
    """(frame, own response or None) of a laser evidence array (:func:`hline_candidates`).

    A (2, H, W) array is the evidence; an (H, W) array is taken as the frame alone.
    """
    a = np.asarray(x, dtype=np.float32)
    if a.ndim == 3 and a.shape[0] == 2:
        img, own = a[0], a[1]
    elif a.ndim == 2:
        img, own = a, None
    else:
        raise InputError(f"{name}: expected the (2, H, W) evidence of hline_candidates or an "
                         f"(H, W) frame, got shape {a.shape}")
    # The sum is finite when every value is (and is cheap); on the 8-bit scale it cannot
    # overflow.
    if not math.isfinite(float(a.sum())):
        raise InputError(f"{name}: contains NaN or infinite values")
    return img, own


def _own_support(own: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """The frame's own two-sided response at candidates: smoothed along the row (σ = 1 px,
    as the residual's is), the best of the candidate's row and the rows above and below."""
    H, W = own.shape
    dc = np.arange(-3, 4)
    w = np.exp(-0.5 * dc.astype(np.float64) ** 2)
    w /= w.sum()
    rr = np.clip(rows[:, None, None] + np.arange(-1, 2)[None, :, None], 0, H - 1)  # (M, 3, 1)
    ci = np.clip(cols[:, None, None] + dc[None, None, :], 0, W - 1)              # (M, 1, 7)
    return (own[rr, ci] * w).sum(axis=2).max(axis=1)


# ----------------------------------------------------------------------------------------------
# The H-line of one frame
# ----------------------------------------------------------------------------------------------

def locate_hline(response, mask, prev_mask=None, next_mask=None, *, prev_response=None,
                 next_response=None, threshold: float = THRESHOLD, smooth_px: float = SMOOTH_PX,
                 support: float = SUPPORT, support_ratio: float = SUPPORT_RATIO,
                 residual_asymmetry: float = 0.5, min_width: float = 0.5, max_width: float = 1.6,
                 motion_dn: float = 6.0, motion_grow_px: int = 9, own_ratio: float = 0.5,
                 saturation_dn: float | None = 255.0, low_level: float = 0.15,
                 low_width: float = 0.8, min_length_px: int = 3, link_gap_px: int = 4,
                 bridge_gap_px: int = 6,
                 enter_cost: float = 150.0, jump_cost: float = 150.0,
                 gap_threshold: float | None = None, centre_smooth_px: float = 2.0,
                 xor_tol_px: int = 1, height_px: float = HEIGHT_PX, moving_own: bool = True,
                 motion_window_px: int = 3, own_residual: float = 1.0,
                 edge_width_tol: float = 0.25, edge_shift_px: float = 0.3,
                 kink_px: float = 1.0, kink_half_px: int = 2,
                 centre_same_curve: bool = True, cut_width: float = 0.9,
                 cut_ratio: float = 3.0, cut_dn: float = 3.0, cut_window_px: int = 4,
                 split_level: float = 0.6, split_reach: float = 0.75, split_part: float = 0.4,
                 split_diff_px: float = 0.25, step_px: float = 2.0, intact_px: float = 3.0,
                 anchor_reach_px: int = 3, anchor_tol_px: float = 0.5,
                 anchor_cut_px: float = 1.0, anchor_max_width: float = 1.25,
                 _trace=None) -> HLine:
    """The H-line of one frame, cleaned with two other frames.

    Parameters
    ----------
    response : ndarray (2, H, W) or (H, W) float32
        This frame's evidence (:func:`hline_candidates`); an (H, W) array is taken as the frame
        alone (its own response is then computed where needed).
    mask : ndarray (H, W) bool
        This frame's own candidates (:func:`hline_candidates`); used only without other
        frames' responses.
    prev_mask, next_mask : ndarray (H, W) bool, optional
        Candidate masks of two other frames, for the paper's mask XOR (a candidate is removed
        where every given mask has one within ``xor_tol_px``); used only without responses.
    prev_response, next_response : ndarray (2, H, W) or (H, W) float32, optional, keyword-only
        The laser evidence (:func:`hline_candidates`) of two other frames — offline the previous
        and the next frame, live the two previous ones (i−1, i−2). With them (recommended), the
        line is found on the residual: this frame less the per-pixel minimum of the two
        (:func:`static_response`). Neither masks nor responses: the frame's own candidates.
    threshold, smooth_px, support, support_ratio : keyword-only
        As in :func:`hline_candidates` (the same defaults), applied to the residual's response.
    residual_asymmetry : float, keyword-only
        ``asymmetry`` of the matched filter on the residual (default 0.5; 1 = the band must be
        brighter than *both* sides by the threshold). Static structure is gone from the
        residual, so a two-sided test costs little there and refuses the steps that motion
        leaves; fully two-sided (1) loses the band where it is cut into pieces a few rows apart
        (a shelf's front and the books behind it).
    min_width, max_width : float, keyword-only
        Least and greatest height of the bright run of the residual around a candidate (full
        width at half maximum; a run going on past 2 band heights counts as too tall), in band
        heights (defaults 0.5 and 1.6). A band is about
        ``height_px`` tall, somewhat more or less on a surface slanted along the column; a band
        that an occluding edge or a shadow cuts to less than half is refused, since its centre
        is then more than a quarter of a band off and the visible part may not even hold the
        crossing (the top of a bookshelf); a part of a moving subject that only this frame
        shows (a hand at the end of its swing) is a blob, too tall.
    motion_dn : float, keyword-only
        Where the two other frames differ by more than this (8-bit DN, 5×5 mean of the absolute
        difference), the scene moves (default 6, about five times the noise of that mean).
    motion_grow_px : int, keyword-only
        The moving part is dilated by a square of this size (default 9: more than half the
        stripe period, so that the flat parts of a moving stripe count too; 1 = none).
    moving_own : bool, keyword-only
        Where the scene moves (default True), the candidates are the peaks of the frame's *own*
        evidence instead of the residual's: the frame's own two-sided response (the band
        brighter than both sides in this frame alone; the vertical stripes do not respond)
        less the other two frames' own responses there (their maximum over
        ``motion_window_px``), row-smoothed, above ``threshold`` with support as in
        :func:`hline_candidates`, and with the residual's support (``own_residual``). There
        the residual holds whatever moved, and it loses the band where this frame shows a dark
        stripe that both other frames show bright (the subject's stripes move with it); the
        band on a limb is still a bright bar in the frame itself, whereas static structure
        that the subject uncovers is a bar in one of the other frames too. These candidates
        skip the band-shape tests and are used only where no residual candidate is left
        within a row; their centre is the residual's centroid, and they skip the saturation
        test too (they come from the frame's own response, which shows no band where the
        frame is clipped). Either way the residual's candidates in the moving part must pass
        ``own_ratio``; False: those are the only candidates there (the former behaviour).
    motion_window_px : int, keyword-only
        Square window (pixels) of the maximum of the other frames' own responses (default 3;
        1: the same pixel, more of the subject's band (walk 640×480: 0.75 against 0.74) but
        more false columns at 320×240; a wider one also removes a bar of the subject that
        moved by less, but loses the band where the subject's structure lies near it in the
        other frames).
    own_residual : float, keyword-only
        An own-evidence candidate needs the residual's row-smoothed response (within a row)
        to be at least this share of its own (default 1; 0 = no such test): the laser adds
        light, so the band is in the residual too, if weakened by the motion; a bar of the
        subject's shading that the other frames show darker elsewhere is not.
    own_ratio : float, keyword-only
        In the moving part a residual candidate also needs the
        frame's own two-sided response (within a row) to be at least this share of the
        residual's (default 0.5).
    low_level, low_width : float, keyword-only
        A candidate narrower than ``min_width`` at half maximum is still a band if its run above
        ``low_level`` of the peak (at least ``support`` DN) is ``low_width`` to ``max_width``
        band heights tall (defaults 0.15 and 0.8): a whole band whose brightness steps inside
        it, where a bright wall meets a dim floor under grazing light; its centre is the middle
        of that run (the centroid would lean to the bright part). A band cut by an edge has
        nothing beyond the cut, so its low-level run is as narrow as its half-maximum run.
    saturation_dn : float or None, keyword-only
        The frame's clipping level on the 8-bit scale (default 255; None: never clipped). No
        band is sought where the frame is clipped both above and below it.
    min_length_px : int, keyword-only
        Curves spanning fewer columns are dropped before the choice of rows (default 3).
    link_gap_px : int, keyword-only
        A curve may skip up to this many columns without a candidate (default 4; 2 before:
        the band on the floor between the subject's legs, in pieces where the legs moved,
        was left as curves too short to choose; 30 frames at 640×480, walk recall within 1 px
        0.967 → 0.970, false columns 1.84 → 1.88 %, objects and planes unchanged).
    bridge_gap_px : int, keyword-only
        … and up to this many when it goes on in the same row, ±1 (default 6: the dark gaps
        between books, where the laser lights almost nothing).
    enter_cost, jump_cost : float, keyword-only
        The choice of one row per column is the path through the columns of greatest total
        evidence (row-smoothed response, DN, summed over the columns): entering a curve from "no
        line" or leaving it costs ``enter_cost`` (so a curve alone must gather more than twice
        that), switching from one curve to another in the next column costs ``jump_cost``
        (defaults 150 and 150: ten columns at three times the threshold, a little less than the
        shortest limb that the line crosses at 640×480). Entering or leaving at the image's left
        or right border is free (the curve goes on outside).
    gap_threshold : float, optional, keyword-only
        A column skipped by a chosen curve takes the curve's row (±1) where the unsmoothed
        response there is above this, DN (default: ``threshold``): hysteresis, for the dark
        gaps a curve bridges.
    centre_smooth_px : float, keyword-only
        Standard deviation of the smoothing along rows of the residual before the centroid,
        pixels (default 2).
    edge_width_tol, edge_shift_px : float, keyword-only
        The centre is the middle of the band's two edges (its steepest rise above and fall
        below) instead of the centroid where those lie a band height apart within
        ``edge_width_tol`` band heights (default 0.25) and their middle is more than
        ``edge_shift_px`` from the centroid (default 0.3 px): the centroid of a band on a
        brightness slope that the other frames do not cancel (a moving subject's stripes and
        shading) or of a partly covered band leans to the brighter side, the edges do not
        (walk, 30 frames at 640×480: recall within 1 px 0.960 → 0.964, false columns 2.5 % →
        2.1 %; objects 0.976 → 0.977, 1.6 % → 1.5 %; planes unchanged).
    kink_px, kink_half_px : keyword-only
        A found centre more than ``kink_px`` rows (default 1; 0: no such test) from the
        median of the found centres in the ``kink_half_px`` columns on either side (default
        2; itself included, at least ``kink_half_px`` + 1 of them) is dropped: the line is
        smooth along a surface and steps between surfaces, so a centre that leaves its
        neighbours for a column or two is a band cut by an edge or a late switch between two
        curves — ambiguous, better dropped than wrong. 30 frames at 640×480 (with the cut
        test and ``link_gap_px`` 4): 1 drops false columns walk 1.88 → 1.76 %, objects 1.25 →
        1.22 %, planes 0.97 → 0.96 % for at most 0.02 point of recall within 1 px; 0.6 drops
        more of both (walk 1.84 → 1.61 %, recall −0.13 point) and a whole band at the frame's
        border whose centre jitters by 0.8 px from column to column.
    centre_same_curve : bool, keyword-only
        The residual's smoothing along rows before the centre (``centre_smooth_px``) takes only
        the columns that the chosen path gives to the centre's own curve (default True): where
        the line steps between surfaces (a book's edge) the other surface's band a few rows
        away no longer pulls the centroid (30 frames at 640×480, with the cut test below off:
        recall within 1 px walk 0.964 → 0.965, false columns 2.08 → 2.00 %; objects 1.50 →
        1.47 %; planes 1.35 → 1.33 %).
    cut_width, cut_ratio, cut_dn, cut_window_px : keyword-only
        A band cut by an edge. Where the bright run at half maximum is narrower than
        ``cut_width`` band heights (default 0.9; 0: no such test) and at least ``min_width``,
        and what stays put in the other frames (their per-pixel minimum) steps along the column
        at one end of the run (the largest half central difference within ±2 rows of the end
        and ±``cut_window_px`` columns, default 4: a dark stripe hides the step) more than
        ``cut_ratio`` times (default 3) as strongly as at the other end and by more than
        ``cut_dn`` DN (default 3), that end is an occluding edge or a fold (a book's top, the
        subject's outline) and the band was cut there: its centre is half a band height from
        its other, intact end (the centroid of a cut band leans away from the cut). Residual
        candidates only (not the low-level whole bands). 30 frames at 640×480 (with
        ``centre_same_curve``): recall within 1 px walk 0.965 → 0.967, objects 0.977 → 0.979,
        planes 0.981 → 0.985; false columns 2.00 → 1.84 %, 1.47 → 1.26 %, 1.33 → 0.97 %.
    intact_px : float, keyword-only
        The cut test's intact end must be the band's own: ``intact_px`` rows beyond it
        (default 3; 0: no such test) the residual is below ``low_level`` of the peak. Else
        the band goes on there, dimmer (a book's front turning into its top, lit at grazing),
        and the step at the other end is not a cut: the centre stays the centroid (60 frames
        at 640×480: found columns more than 3 px off walk 1.03 → 0.92 %, objects 0.71 → 0.59 %;
        recall +0.03 point; unchanged on the 30-frame captures of ``bench_features``).
    step_px : float, keyword-only
        With ``kink_px``: a found centre that lies between its two neighbours' (columns c ± 1)
        where those differ by more than ``step_px`` rows (default 2; 0: no such test), more than
        ``kink_px`` from each, is dropped: the column of a step of the line (a vertical
        occluding edge), whose pixels straddle the two surfaces (60 frames at 640×480: false
        columns walk 2.12 → 2.10 %, objects 1.63 → 1.62 %; 12 frames at 320×240: 5.2 → 5.1 %,
        3.7 → 3.6 %; recall −0.01 point).
    split_level, split_reach, split_diff_px, split_part : keyword-only
        A band split over two surfaces by an occluding edge (a board's front and the wall
        behind it, the subject's outline): a narrow candidate that is not a whole band at a low
        level (see ``low_level``) is still taken where a second bright run of the residual lies
        beyond a dark gap — its peak at least ``split_level`` of the first's (default 0.6; 0:
        no such test; 0.3 takes more residue of motion as a part at 320×240), within ``split_reach`` band heights beyond the first run's end (default
        0.75), the two together at most ``max_width`` band heights tall. The band's centre lies
        in the larger part (wider at half its own maximum by more than ``split_diff_px``,
        default 0.25 px, and at least ``split_part`` band heights wide, default 0.4; else
        unknown, refused), half a band height from that part's outer end
        (:func:`_split_centre`; ``split_part`` 0 → 0.4: 14 frames of objects at 320×240, false
        columns 4.0 → 3.8 %, nothing else changed). 60 frames at 640×480 (2 s captures, walk and objects):
        recall within 1 px walk 0.9600 → 0.9622, objects 0.9707 → 0.9730, false columns
        2.10 → 2.12 %, 1.60 → 1.63 %; 12 frames at 320×240: walk 0.936 → 0.941, objects
        0.961 → 0.965, false columns 5.4 → 5.2 %, 3.9 → 3.7 %.
    anchor_reach_px, anchor_tol_px, anchor_cut_px, anchor_max_width : keyword-only
        A band cut more and more along the line, as it nears an occluding edge (the subject's
        outline, a limb) or the edge's laser shadow: where a chosen centre's bright run (of the
        residual, smoothed along its curve, at half maximum) is narrower by more than
        ``anchor_cut_px`` rows (default 1) than the widest run of the same curve within
        ``anchor_reach_px`` columns on one side (default 3; 0: no such test), that run at most
        ``anchor_max_width`` band heights tall (default 1.25: a whole band, not a blob), and
        one end of the narrow run lies within ``anchor_tol_px`` rows (default 0.5) of that
        run's while the other lies more than ``anchor_cut_px`` inside, the centre keeps the
        wider run's distance from the intact end (the centroid leans away from the cut). Both
        sides are looked at (their centres must agree within ``anchor_tol_px``, else the
        centre stays); columns that the cut test or the low-level test set are left alone.
        Unlike the cut test it needs no edge of the static scene (a moving subject's outline
        has none in the other frames' minimum). 30 frames at 640×480 (``bench_features``):
        recall within 1 px walk 0.9689 → 0.9699, objects 0.9790 → 0.9798, planes 0.9848 →
        0.9851; false columns 1.76 → 1.65 %, 1.22 → 1.15 %, 0.96 → 0.93 %; 12 frames at
        320×240: recall 0.9305 → 0.9329, 0.9630 → 0.9639, planes unchanged; false 6.45 →
        6.32 %, 4.09 → 3.98 %. Reach 4: a little more at 1 px, less within 3 px (walk 3 px
        recall 0.9765 → 0.9759); reach 2 about half the gain.
    xor_tol_px : int, keyword-only
        Tolerance of "the same place" of the mask XOR, pixels (default 1).
    height_px : float, keyword-only
        Band height, pixels (default 7.5).
    _trace : dict, optional, keyword-only
        For measurement only (``bench/bench_hline.py``): filled with the candidates (rows,
        columns) left after each stage, keys ``peaks``, ``motion``, ``shape``, ``curves``; and
        ``final``: the chosen columns, their candidate rows, the top and bottom of their bright
        run at half maximum, their centres and sources (0: residual, 1: the frame's own).

    Returns
    -------
    HLine
        ``row_px`` (W,) float64, the band's sub-pixel centre row per column, NaN where none.

    Raises
    ------
    InputError
        Inputs of other shapes, NaN/inf in the response, or bad parameters.
    """
    resp, own = _evidence(response, "response")
    H, W = resp.shape
    m = check_mask(mask, "mask", (H, W))
    others = [check_mask(o, name, (H, W)) for o, name in ((prev_mask, "prev_mask"),
                                                           (next_mask, "next_mask"))
              if o is not None]
    oresp = []
    oown = []
    for o, name in ((prev_response, "prev_response"), (next_response, "next_response")):
        if o is None:
            continue
        o, oo = _evidence(o, name)
        if o.shape != (H, W):
            raise InputError(f"{name}: shape {o.shape} does not match the response's {(H, W)}")
        oresp.append(o)
        oown.append(oo)
    ints = dict(xor_tol_px=xor_tol_px, link_gap_px=link_gap_px, bridge_gap_px=bridge_gap_px,
                min_length_px=min_length_px, motion_grow_px=motion_grow_px,
                motion_window_px=motion_window_px, kink_half_px=kink_half_px,
                cut_window_px=cut_window_px, anchor_reach_px=anchor_reach_px)
    for name, v in ints.items():
        if int(v) < 0:
            raise InputError(f"{name} must be >= 0, got {v!r}")
    h = _check_positive("height_px", height_px, minimum=0.5)
    for name, v in (("enter_cost", enter_cost), ("jump_cost", jump_cost),
                    ("own_ratio", own_ratio), ("centre_smooth_px", centre_smooth_px),
                    ("min_width", min_width), ("max_width", max_width),
                    ("low_level", low_level), ("low_width", low_width),
                    ("residual_asymmetry", residual_asymmetry), ("motion_dn", motion_dn),
                    ("own_residual", own_residual), ("edge_width_tol", edge_width_tol),
                    ("edge_shift_px", edge_shift_px), ("kink_px", kink_px),
                    ("cut_width", cut_width), ("cut_ratio", cut_ratio), ("cut_dn", cut_dn),
                    ("split_level", split_level), ("split_reach", split_reach),
                    ("split_diff_px", split_diff_px), ("split_part", split_part),
                    ("step_px", step_px),
                    ("intact_px", intact_px), ("anchor_tol_px", anchor_tol_px),
                    ("anchor_cut_px", anchor_cut_px), ("anchor_max_width", anchor_max_width)):
        _check_nonnegative(name, v)
    gap_th = float(threshold if gap_threshold is None else gap_threshold)

    if oresp:
        # What stays put goes: the frame less the other frames' minimum (the laser only adds
        # light, and the other frames' bands lie elsewhere).
        # (One compiled pass: the residual and its matched-filter response, as
        # hline_response(frame − static_response(others)).)
        raw, res = _band_kernel1(resp, oresp[0], oresp[-1], len(oresp), h, 0.5 * h, 1.0,
                                 float(residual_asymmetry))
        sresp = _smooth_rows(raw, _check_nonnegative("smooth_px", smooth_px))
        rr, cc = _peak_list(sresp, raw, np.float32(threshold), np.float32(support),
                            np.float32(support_ratio))
        if _trace is not None:
            _trace["peaks"] = (rr.copy(), cc.copy())
        r2 = c2 = None   # the frame's own candidates where the scene moves
        if len(oresp) == 2:
            # Where the scene moves, the band must show in this frame alone as well.
            moving = cv2.blur(cv2.absdiff(oresp[0], oresp[1]), (5, 5)) > float(motion_dn)
            g = int(motion_grow_px)
            if g > 1:
                moving = cv2.dilate(moving.view(np.uint8), np.ones((g, g), np.uint8)).view(bool)
            if own is None:
                own = hline_response(resp, height_px=h, asymmetry=OWN_ASYMMETRY)
            mv = moving[rr, cc]
            if mv.any():
                ok = _own_support(own, rr[mv], cc[mv]) >= float(own_ratio) * sresp[rr[mv], cc[mv]]
                keep_c = np.ones(len(rr), bool)
                keep_c[np.nonzero(mv)[0][~ok]] = False
                rr, cc = rr[keep_c], cc[keep_c]
            if moving_own and moving.any():
                # The band seen in this frame alone (its own two-sided response) less what the
                # other frames show there as a bar (their own responses' maximum over a window:
                # the static structure that the subject uncovers, and what moved by less than
                # the window), with the residual's support.
                oo = [o if o is not None else hline_response(x, height_px=h,
                                                             asymmetry=OWN_ASYMMETRY)
                      for o, x in zip(oown, oresp)]
                wdw = max(int(motion_window_px), 1)
                oe, lo, hi = _moving_excess(own, oo[0], oo[1], moving, wdw)
                soe = _smooth_rows(oe, _check_nonnegative("smooth_px", smooth_px), lo, hi)
                r2, c2 = _peak_list(soe, oe, np.float32(threshold), np.float32(support),
                                    np.float32(support_ratio))
                if len(r2) and own_residual > 0:
                    # The residual shows the band there too, if weaker (within a row).
                    rsup = np.maximum(np.maximum(sresp[np.clip(r2 - 1, 0, H - 1), c2],
                                                 sresp[r2, c2]),
                                      sresp[np.clip(r2 + 1, 0, H - 1), c2])
                    new = rsup >= float(own_residual) * soe[r2, c2]
                    r2, c2 = r2[new], c2[new]
        if _trace is not None:
            _trace["motion"] = (np.concatenate([rr] + ([r2] if r2 is not None else [])),
                                np.concatenate([cc] + ([c2] if c2 is not None else [])))
        if len(rr) and saturation_dn is not None:
            # Where the frame is clipped above and below the band, no band can be seen in it
            # (the residual there is only the other frames' structure, upside down).
            d = int(round(0.5 * h + 1.0 + 0.25 * h))
            up = resp[np.clip(rr - d, 0, H - 1), cc] >= float(saturation_dn)
            down = resp[np.clip(rr + d, 0, H - 1), cc] >= float(saturation_dn)
            rr, cc = rr[~(up & down)], cc[~(up & down)]
        mid_low = np.full(len(rr), np.nan)
        rs = _smooth_rows(res, float(centre_smooth_px))
        if len(rr):
            # Band shape: a cut band or a blob is not the laser's centre.
            t5, b5 = _band_run(rs, rr, cc, h, 0.5, 0.0)
            wd = b5 - t5
            bad = ~(wd <= float(max_width) * h)  # NaN: the run goes on past 2h, a blob
            narrow = wd < float(min_width) * h
            if narrow.any():
                # Narrow at half maximum: a band cut by an edge or a shadow, or a whole band
                # whose brightness steps inside it (where the wall meets the floor). Only the
                # second is still a band of the laser's height at a low level.
                ni = np.nonzero(narrow)[0]
                t1, b1 = _band_run(rs, rr[ni], cc[ni], h, float(low_level), float(support))
                w1 = b1 - t1
                whole = (w1 >= float(low_width) * h) & (w1 <= float(max_width) * h)
                bad[ni[~whole]] = True
                mid_low[ni[whole]] = 0.5 * (t1[whole] + b1[whole])
                if split_level > 0 and (~whole).any():
                    # Not whole: a band cut by an edge; split over two surfaces, its centre
                    # is known from the larger part.
                    si = ni[~whole]
                    sc = _split_centre(rs, rr[si], cc[si], h, float(split_reach) * h,
                                       float(split_level), float(max_width) * h,
                                       float(split_diff_px), float(split_part) * h)
                    ok = np.isfinite(sc)
                    bad[si[ok]] = False
                    mid_low[si[ok]] = sc[ok]
            rr, cc, mid_low = rr[~bad], cc[~bad], mid_low[~bad]
        src = np.zeros(len(rr), np.int8)   # 0: the residual's candidate, 1: the frame's own
        if r2 is not None and len(r2):
            # The frame's own candidates where no residual candidate is left within a row
            # (they are not on the residual: no band-shape test; centre on their evidence).
            have = np.zeros((H, W), bool)
            have[rr, cc] = True
            new = ~(have[r2, c2] | (have[np.maximum(r2 - 1, 0), c2] & (r2 > 0))
                    | (have[np.minimum(r2 + 1, H - 1), c2] & (r2 < H - 1)))
            r2, c2 = r2[new], c2[new]
            if sresp is raw:  # no smoothing: raw is still needed as it is
                sresp = sresp.copy()
            sresp[r2, c2] = soe[r2, c2]
            rr = np.concatenate([rr, r2])
            cc = np.concatenate([cc, c2])
            mid_low = np.concatenate([mid_low, np.full(len(r2), np.nan)])
            src = np.concatenate([src, np.ones(len(r2), np.int8)])
        if _trace is not None:
            _trace["shape"] = (rr.copy(), cc.copy())
    else:
        # No other frame: the frame's own candidates, with the paper's mask XOR if given.
        res = None
        raw = hline_response(resp, height_px=h)
        keep, sresp = _candidates(raw, threshold, smooth_px, support, support_ratio)
        keep &= m
        keep = xor_filter(keep, others, tol_px=int(xor_tol_px))
        rr, cc = np.nonzero(keep)
        mid_low = np.full(len(rr), np.nan)
        src = np.zeros(len(rr), np.int8)
    out = np.full(W, np.nan)
    if len(cc) == 0:
        return HLine(row_px=out)
    order = np.argsort(cc.astype(np.int64) * H + rr, kind="stable")  # by column, then row
    cc = cc[order].astype(np.int64)
    rr = rr[order].astype(np.int64)
    mid_low = mid_low[order]
    src = src[order]
    score = sresp[rr, cc].astype(np.float64)

    # Curves along the columns; short ones go.
    cid, n_cur = _link_curves(cc, rr, W, int(link_gap_px), 1.0, 2.0, int(bridge_gap_px), 1.0)
    first = np.full(n_cur, W, np.int64)
    last = np.full(n_cur, -1, np.int64)
    np.minimum.at(first, cid, cc)
    np.maximum.at(last, cid, cc)
    good = (last - first + 1) >= int(min_length_px)
    if not good.any():
        return HLine(row_px=out)
    cid = np.where(good[cid], (np.cumsum(good) - 1)[cid], -1)
    first, last = first[good], last[good]
    if _trace is not None:
        _trace["curves"] = (rr[cid >= 0], cc[cid >= 0])

    # One row per column: the path of greatest evidence.
    chosen, curve = _choose_path(cc, cid, score, first, last, W, float(enter_cost),
                                 float(jump_cost))
    sel = chosen >= 0
    cols = np.nonzero(sel)[0]
    rows = rr[chosen[sel]]
    mids = mid_low[chosen[sel]]
    srcs = src[chosen[sel]]

    # Hysteresis: a column that a chosen curve skips takes the curve's row where the band is
    # still there, weaker (a dark gap between books).
    gapc = np.nonzero((curve >= 0) & ~sel)[0]
    if len(gapc) and len(cols) >= 2:
        j = np.searchsorted(cols, gapc)
        jl, jr = np.clip(j - 1, 0, len(cols) - 1), np.clip(j, 0, len(cols) - 1)
        inner = (j > 0) & (j < len(cols)) & (curve[cols[jl]] == curve[gapc]) & \
            (curve[cols[jr]] == curve[gapc])
        gapc = gapc[inner]
        r0 = np.rint(np.interp(gapc, cols, rows.astype(np.float64))).astype(np.int64)
        cand = np.clip(r0[None, :] + np.arange(-1, 2)[:, None], 1, H - 2)  # (3, G)
        vals = raw[cand, gapc[None, :]]
        best = np.argmax(vals, axis=0)
        g_idx = np.arange(len(gapc))
        ok = vals[best, g_idx] > gap_th
        cols = np.concatenate([cols, gapc[ok]])
        rows = np.concatenate([rows, cand[best, g_idx][ok]])
        mids = np.concatenate([mids, np.full(int(ok.sum()), np.nan)])
        srcs = np.concatenate([srcs, np.zeros(int(ok.sum()), np.int8)])

    # Sub-pixel centre: centroid of the residual's band (of the response without other frames).
    if res is not None:
        rc = rs
        if centre_same_curve and len(cols):
            lab = np.full(W, -1, np.int64)
            lab[cols] = curve[cols]
            rc = _curve_smooth(res, rs, rows.astype(np.int64), cols.astype(np.int64), lab,
                               _gauss(float(centre_smooth_px)), int(math.ceil(0.5 * h)) + 3)
        out[cols] = _band_centre(rc, rows, cols, h, float(edge_width_tol),
                                 float(edge_shift_px))
        decided = np.zeros(W, bool)   # centres that the cut and low-level tests set
        if cut_width > 0 and len(cols):
            # A band cut by an edge: the centre from its intact side.
            cut = ~np.isfinite(mids) & (srcs == 0)
            if cut.any():
                ci = np.nonzero(cut)[0]
                t5, b5 = _band_run(rc, rows[ci], cols[ci], h, 0.5, 0.0)
                wd = b5 - t5
                nar = (wd < float(cut_width) * h) & (wd >= float(min_width) * h)
                ci, t5, b5 = ci[nar], t5[nar], b5[nar]
                if len(ci):
                    g_top, g_bot = _edge_strength(oresp[0], oresp[-1], t5, b5, cols[ci],
                                                  int(cut_window_px))
                    top_cut = (g_top > float(cut_ratio) * g_bot) & (g_top > float(cut_dn))
                    bot_cut = (g_bot > float(cut_ratio) * g_top) & (g_bot > float(cut_dn))
                    if intact_px > 0:
                        # The intact end must be the band's own: beyond it the residual falls
                        # below low_level of the peak (else the band goes on, dimmer, over a
                        # fold: a book's front turning into its top).
                        cc_ = cols[ci]
                        rr_ = rows[ci]
                        pk = np.max(rc[np.clip(rr_[None, :] + np.arange(-3, 4)[:, None], 0,
                                               H - 1), cc_[None, :]], axis=0)
                        d = float(intact_px)
                        below = rc[np.clip(np.ceil(b5 + d).astype(np.int64), 0, H - 1), cc_]
                        above = rc[np.clip(np.floor(t5 - d).astype(np.int64), 0, H - 1), cc_]
                        top_cut &= below < float(low_level) * pk
                        bot_cut &= above < float(low_level) * pk
                    out[cols[ci[top_cut]]] = b5[top_cut] - 0.5 * h
                    out[cols[ci[bot_cut]]] = t5[bot_cut] + 0.5 * h
                    decided[cols[ci[top_cut | bot_cut]]] = True
        # A band whose brightness steps inside it: the middle of its extent.
        low = np.isfinite(mids)
        out[cols[low]] = mids[low]
        decided[cols[low]] = True
        if anchor_reach_px > 0 and len(cols):
            # Where the band narrows along the line (towards an occluding edge that cuts it, or
            # the edge's laser shadow), the centre keeps its distance from the end that stays
            # in line with the whole band nearby.
            t5, b5 = _band_run(rc, rows, cols, h, 0.5, 0.0)
            lab = np.full(W, -1, np.int64)
            lab[cols] = curve[cols]
            tw = np.full(W, np.nan)
            bw = np.full(W, np.nan)
            tw[cols] = t5
            bw[cols] = b5
            out = _anchor_cut(out, tw, bw, lab, decided, int(anchor_reach_px),
                               float(anchor_tol_px), float(anchor_cut_px),
                               float(anchor_max_width) * h)
    else:
        out[cols] = _centroid(sresp, rows, cols, h)
    if _trace is not None and res is not None:
        t5, b5 = _band_run(rs, rows, cols, h, 0.5, 0.0)
        _trace["final"] = (cols.copy(), rows.copy(), t5, b5, out[cols].copy(), srcs.copy())
    if kink_px > 0:
        out = _drop_kinks(out, int(kink_half_px), float(kink_px))
        if step_px > 0:
            out = _drop_between(out, float(step_px), float(kink_px))
    return HLine(row_px=out)


def band_gap_px(height_px: float = HEIGHT_PX) -> int:
    """Rows a laser band of this height cuts out of a vertical line: the band plus its blurred
    edges, ⌈height + 4.5⌉ (12 at the default 7.5 px) — the gap the V-line linking and the
    identification bridge across the band."""
    return int(math.ceil(_check_positive("height_px", height_px, minimum=0.5) + 4.5))


def band_mask(hline: HLine, shape: tuple[int, int], *, height_px: float = HEIGHT_PX,
              margin_px: float = 2.0) -> np.ndarray:
    """Pixels covered by the laser band of an H-line: |row − row_px| ≤ height_px/2 + margin_px.

    Returns
    -------
    ndarray (H, W) bool
    """
    H, W = shape
    r = np.asarray(hline.row_px, dtype=np.float64)
    if r.shape != (W,):
        raise InputError(f"hline: row_px has shape {r.shape}, expected ({W},) for a "
                         f"{W}×{H} frame")
    return _band_mask_kernel(r, H, 0.5 * float(height_px) + float(margin_px))


@numba.njit(cache=True, nogil=True)
def _band_mask_kernel(row_px, H, half):
    W = row_px.shape[0]
    out = np.zeros((H, W), np.bool_)
    for j in range(W):
        r = row_px[j]
        if not np.isfinite(r):
            continue
        lo = max(int(math.ceil(r - half)), 0)
        hi = min(int(math.floor(r + half)), H - 1)
        for i in range(lo, hi + 1):
            out[i, j] = True
    return out


# ----------------------------------------------------------------------------------------------
# Band height from data
# ----------------------------------------------------------------------------------------------

def estimate_laser_height(frames, *, min_contrast: float = 15.0) -> float:
    """Height of the laser band (full width at half maximum, pixels) measured on a sequence.

    The median of the frames holds the scene without the laser (the line is elsewhere in most
    frames); each frame minus it holds the band. In every column whose band is clear (peak of the
    difference above ``min_contrast``, its half-maximum crossings found on both sides within a
    quarter of the image), the distance between the two half-maximum crossings (linearly
    interpolated) is one measurement; the result is their median.

    Parameters
    ----------
    frames : ndarray (N, H, W) or sequence of (H, W) frames, N >= 3
        Frames of one sweep, the laser at different rows (consecutive frames of a capture).
    min_contrast : float, keyword-only
        Least peak of frame − median for a column to count, 8-bit DN (default 15).

    Returns
    -------
    float
        The band's height in pixels.

    Raises
    ------
    InputError
        Fewer than 3 frames, frames of different sizes, or no column with a clear band.
    """
    if isinstance(frames, np.ndarray) and frames.ndim == 3:
        seq = [frames[i] for i in range(frames.shape[0])]
    else:
        seq = list(frames)
    if len(seq) < 3:
        raise InputError(f"estimate_laser_height: needs at least 3 frames, got {len(seq)}")
    first = to_float_frame(seq[0], "frame 0")
    stack = np.stack([first] + [to_float_frame(f, f"frame {i}", first.shape)
                                for i, f in enumerate(seq[1:], 1)])
    med = np.median(stack, axis=0)
    H, W = first.shape
    reach = max(H // 4, 4)
    widths = []
    for d in stack - med[None]:
        d = cv2.GaussianBlur(d, (5, 1), 0)  # along rows only: less noise, same vertical profile
        peak_r = np.argmax(d, axis=0)
        cols = np.arange(W)
        peak = d[peak_r, cols]
        ok = peak > float(min_contrast)
        for c in np.nonzero(ok)[0]:
            p, r0, half = d[:, c], peak_r[c], 0.5 * peak[c]
            lo = r0
            while lo > 0 and p[lo] > half and r0 - lo < reach:
                lo -= 1
            hi = r0
            while hi < H - 1 and p[hi] > half and hi - r0 < reach:
                hi += 1
            if p[lo] > half or p[hi] > half:
                continue
            top = lo + (half - p[lo]) / (p[lo + 1] - p[lo])
            bot = hi - (half - p[hi]) / (p[hi - 1] - p[hi])
            widths.append(bot - top)
    if not widths:
        raise InputError("estimate_laser_height: no column shows a clear laser band "
                         f"(peak above {min_contrast:g} DN over the frames' median)")
    return float(np.median(widths))
