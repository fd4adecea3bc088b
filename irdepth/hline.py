"""H-line detection: where the swept laser line lies in one IR frame (paper Section III.A).

The laser band is a bright horizontal bar about ``height_px`` rows tall (exposure time × sweep
speed). The stage is split so that a streaming pipeline can hold a few frames' candidates:

1. :func:`hline_candidates` (per frame) — a matched filter along each column
   (:func:`hline_response`): the mean of a centre box of the band's height minus the mean of a
   box above and a box below it, less a quarter of the two sides' difference (so that horizontal
   steps respond less). Vertical stripes are constant along a column and do not respond: on a
   lit surface the response is the brightness the laser adds. The response is smoothed along
   rows (σ = ``smooth_px``; the line is continuous along the row, noise is not — this is what
   finds the faint line on the floor under grazing light), thinned to its local maxima along the
   column and thresholded; a candidate also needs the *unsmoothed* response in its own column
   to be at least ``support`` DN and ``support_ratio`` of the smoothed one: the laser lights dark
   and bright stripes alike, so along the line the two stay close, while past a line's end,
   across the dark gaps between books, or on a bar that exists on the bright stripes only (a
   stripe's end on a limb) they do not.
2. :func:`locate_hline` — removal of false candidates and the sub-pixel centre per column:

   * **XOR with two other frames.** False responses (thin shelves, folds, the oblique stripes on
     the floor) stay put from frame to frame; the laser moves by fy·Δβ rows per frame (the row of
     the plane y − My = β·z at depth z is fy·(My/z + β) + cy, whose change with β is fy·Δβ at
     every depth: ≈ 76 px per frame at 640×480 with the default sweep). The paper XORs the
     candidate masks; with ``prev_mask``/``next_mask`` this module removes a candidate where
     *every* given mask has one within ``xor_tol_px``. With ``prev_response``/``next_response``
     (recommended) it works on responses instead: the static response — the smaller over the
     two frames of their local maximum — is subtracted and the candidates are found again on
     the difference. A static bar disappears as with masks, but the laser lying *on* a static
     bar (a shelf's front) adds its own response and survives, and the static bars no longer
     pull the line's centre. Measured on the simulator (``bench/bench_features.py``, walk scene,
     640×480): false found columns 14 % without the step, 7.3 % with the mask XOR, 4.9 % with
     the response XOR.
   * **Turnarounds.** At the sweep's turnarounds the line stands nearly still between two
     frames; a literal XOR with that neighbour would erase it. Requiring *both* other frames to
     show the candidate (offline: the previous and the next frame; live, causally: the two
     previous frames, i−1 and i−2) keeps it: of three consecutive frames of a steady sweep at
     most two bracket a turnaround, so one of the two others always differs. The rule needs the
     line to move by more than about 2·``xor_tol_px`` + 1 rows per frame away from turnarounds.
   * **Short-segment removal.** Candidates are grouped into 8-connected curves (curves up to
     ``link_gap_px`` columns apart count as one: the gaps between books); curves spanning fewer
     than ``min_length_px`` columns are dropped.
   * **One row per column.** Where several curves remain in a column, the one spanning the most
     columns wins (ties: the stronger response).
   * **Sub-pixel centre.** The centroid of the smoothed response above half its peak, within
     half a band height of the peak (a band's response is symmetric about its centre). Where an
     occluding edge cuts the band (the top edge of a board), only part of it is seen and the
     centre is biased towards the visible part, by up to half the cut.

Frames are normalised to float32 on an 8-bit scale (uint8 as is, uint16 × 255/65535, float
taken as already on that scale), so thresholds are in 8-bit digital numbers (DN) whatever the
camera's bit depth. Defaults were set on the simulator's scenes at 640×480 and 320×240 (the
band is 7.5 px tall and the stripe period 16 px at both).
"""
from __future__ import annotations

import math

import cv2
import numpy as np

from irdepth.errors import InputError
from irdepth.types import HLine

__all__ = ["to_float_frame", "check_mask", "hline_response", "hline_candidates", "xor_filter",
           "static_response", "locate_hline", "band_mask", "estimate_laser_height"]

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
"""Default weight of the side boxes' difference in the matched filter."""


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

def _box_kernel(lo: float, hi: float, half: int) -> np.ndarray:
    """Column kernel of rows −half..half averaging the continuous interval [lo, hi] (rows).

    Row k covers [k − ½, k + ½]; its weight is its overlap with [lo, hi], normalised to sum 1,
    so a fractional box height (7.5 px) is honoured exactly.
    """
    k = np.arange(-half, half + 1, dtype=np.float64)
    w = np.clip(np.minimum(k + 0.5, hi) - np.maximum(k - 0.5, lo), 0.0, None)
    return (w / w.sum()).astype(np.float32).reshape(-1, 1)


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
    half = int(math.ceil(0.5 * h + g + s))
    centre = _box_kernel(-0.5 * h, 0.5 * h, half)
    above = _box_kernel(-0.5 * h - g - s, -0.5 * h - g, half)
    below = above[::-1].copy()
    border = cv2.BORDER_REFLECT
    c = cv2.filter2D(img, cv2.CV_32F, centre, borderType=border)
    a = cv2.filter2D(img, cv2.CV_32F, above, borderType=border)
    b = cv2.filter2D(img, cv2.CV_32F, below, borderType=border)
    return c - 0.5 * (a + b) - (0.5 * k) * np.abs(a - b)


def _smooth_rows(r: np.ndarray, sigma_px: float) -> np.ndarray:
    """Gaussian smoothing along rows only (the line is nearly horizontal)."""
    if sigma_px <= 0:
        return r
    ksize = (2 * int(math.ceil(3 * sigma_px)) + 1, 1)
    return cv2.GaussianBlur(r, ksize, sigma_px, sigmaY=0, borderType=cv2.BORDER_REFLECT)


def _candidates(raw: np.ndarray, threshold: float, smooth_px: float, support: float,
                support_ratio: float) -> tuple[np.ndarray, np.ndarray]:
    """(candidate mask, row-smoothed response) of a raw response; see :func:`hline_candidates`."""
    r = _smooth_rows(raw, _check_nonnegative("smooth_px", smooth_px))
    # Non-maximum suppression along the column: one candidate per bar.
    peak = np.zeros(r.shape, bool)
    peak[1:-1] = (r[1:-1] >= r[:-2]) & (r[1:-1] > r[2:])
    mask = peak & (r > float(threshold))
    # Support in the column itself (best raw response within a row): the laser adds light on
    # dark and bright stripes alike, so its unsmoothed response stays up all along the line;
    # the smoothing's spill past a line's end or into a dark gap does not, nor does a bar that
    # exists on bright stripes only (a stripe's end on a limb).
    sup = raw.copy()
    sup[1:] = np.maximum(sup[1:], raw[:-1])
    sup[:-1] = np.maximum(sup[:-1], raw[1:])
    mask &= (sup > float(support)) & (sup > float(support_ratio) * r)
    return mask, r


def hline_candidates(frame, *, height_px: float = HEIGHT_PX, threshold: float = THRESHOLD,
                     smooth_px: float = SMOOTH_PX, support: float = SUPPORT,
                     support_ratio: float = SUPPORT_RATIO, asymmetry: float = ASYMMETRY,
                     side_px: float | None = None, gap_px: float = 1.0
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Candidate H-line pixels of one frame, and the raw matched-filter response.

    Parameters
    ----------
    frame : ndarray (H, W), uint8, uint16 or float
        One IR frame (see :func:`to_float_frame`).
    height_px, side_px, gap_px, asymmetry : keyword-only
        The matched filter (see :func:`hline_response`).
    threshold : float, keyword-only
        Least row-smoothed response of a candidate, 8-bit DN of added brightness (default 5:
        about six times the noise of the smoothed response at the simulator's noise; the line
        on the 70 %-albedo wall at 4 m responds with about 45, on the floor under grazing light
        with 6–12).
    smooth_px : float, keyword-only
        Standard deviation of the Gaussian that smooths the response along rows before the
        threshold and the centre, pixels (default 3): the line is continuous along the row,
        noise and clutter are not.
    support : float, keyword-only
        Least unsmoothed response in the candidate's own column (within one row), DN (default 2).
    support_ratio : float, keyword-only
        Least ratio of the unsmoothed to the smoothed response (default 0.5); see the notes.

    Returns
    -------
    mask : ndarray (H, W) bool
        Local maxima along the column of the row-smoothed response above ``threshold``, with
        support in their own column: at most one pixel per bar and column.
    response : ndarray (H, W) float32
        The raw response (:func:`hline_response`); :func:`locate_hline` takes it.

    Notes
    -----
    The support tests remove the smoothing's spill past a line's end and into dark gaps (between
    books), and the bars that exist only on the bright stripes (a stripe's end at a limb's
    edge): the laser adds light on dark and bright stripes alike, so its unsmoothed response
    stays near the smoothed one all along the line.
    """
    raw = hline_response(frame, height_px=height_px, side_px=side_px, gap_px=gap_px,
                         asymmetry=asymmetry)
    mask, _ = _candidates(raw, threshold, smooth_px, support, support_ratio)
    return mask, raw


# ----------------------------------------------------------------------------------------------
# False-response removal and the line's centre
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


def static_response(responses: list[np.ndarray], *, tol_px: int = 1) -> np.ndarray:
    """The response that stays put: the least over the other frames of their local maximum.

    Parameters
    ----------
    responses : list of ndarray (H, W) float32
        Raw responses of the other frames (see :func:`locate_hline`).
    tol_px : int, keyword-only
        Half-size of the square neighbourhood of the local maximum (default 1).

    Returns
    -------
    ndarray (H, W) float32, >= 0
    """
    k = np.ones((2 * tol_px + 1, 2 * tol_px + 1), np.uint8)
    static = None
    for o in responses:
        d = cv2.dilate(o, k) if tol_px > 0 else o
        static = d if static is None else np.minimum(static, d)
    return np.clip(static, 0.0, None)


def locate_hline(response, mask, prev_mask=None, next_mask=None, *, prev_response=None,
                 next_response=None, threshold: float = THRESHOLD, smooth_px: float = SMOOTH_PX,
                 support: float = SUPPORT, support_ratio: float = SUPPORT_RATIO,
                 min_length_px: int = 10, link_gap_px: int = 2, xor_tol_px: int = 1,
                 height_px: float = HEIGHT_PX) -> HLine:
    """The H-line of one frame from its candidates, cleaned with two other frames.

    Parameters
    ----------
    response, mask : ndarray (H, W)
        The outputs of :func:`hline_candidates` for this frame (``mask`` is not used when
        responses of other frames are given: the candidates are then found again).
    prev_mask, next_mask : ndarray (H, W) bool, optional
        Candidate masks of two other frames (offline: the previous and the next frame; live:
        the two previous frames). A candidate is removed where every given mask has one within
        ``xor_tol_px`` (the XOR step). Not used when responses are given. Neither masks nor
        responses: no XOR step (the first frame of a live run).
    prev_response, next_response : ndarray (H, W) float32, optional, keyword-only
        Raw responses of the same two frames. When given, the XOR works on responses: what
        stays put (:func:`static_response`) is subtracted from this frame's response and the
        candidates are found again on the difference, with the same thresholds. A static bar
        then disappears as with the mask XOR, but the laser *on* a static bar (a shelf) adds
        its own response and stays; this is the recommended form.
    threshold, smooth_px, support, support_ratio : keyword-only
        As in :func:`hline_candidates` (the same defaults).
    min_length_px : int, keyword-only
        Least number of columns that a curve of candidates must span (default 10: more than the
        half stripe period of 8 px that bounds a stripe's end on a limb).
    link_gap_px : int, keyword-only
        Curves separated by up to this many columns count as one for ``min_length_px``
        (default 2: the dark gaps between books).
    xor_tol_px : int, keyword-only
        Tolerance of "the same place" between frames, pixels (default 1).
    height_px : float, keyword-only
        Band height; sets the window of the sub-pixel centroid (default 7.5).

    Returns
    -------
    HLine
        ``row_px`` (W,) float64, the band's sub-pixel centre row per column, NaN where none.
    """
    resp = np.asarray(response, dtype=np.float32)
    if resp.ndim != 2:
        raise InputError(f"response: expected a 2-D array, got shape {resp.shape}")
    if not np.isfinite(resp).all():
        raise InputError("response: contains NaN or infinite values")
    H, W = resp.shape
    m = check_mask(mask, "mask", (H, W))
    others = [check_mask(o, name, (H, W)) for o, name in ((prev_mask, "prev_mask"),
                                                           (next_mask, "next_mask"))
              if o is not None]
    oresp = []
    for o, name in ((prev_response, "prev_response"), (next_response, "next_response")):
        if o is None:
            continue
        o = np.asarray(o, np.float32)
        if o.shape != (H, W):
            raise InputError(f"{name}: shape {o.shape} does not match the response's {(H, W)}")
        oresp.append(o)
    min_len = int(min_length_px)
    gap = int(link_gap_px)
    tol = int(xor_tol_px)
    if tol < 0 or gap < 0:
        raise InputError(f"xor_tol_px and link_gap_px must be >= 0, got {xor_tol_px!r}, "
                         f"{link_gap_px!r}")
    h = _check_positive("height_px", height_px, minimum=0.5)

    # XOR with the other frames: what stays put goes.
    if oresp:
        raw = resp - static_response(oresp, tol_px=tol)
        keep, sresp = _candidates(raw, threshold, smooth_px, support, support_ratio)
    else:
        keep, sresp = _candidates(resp, threshold, smooth_px, support, support_ratio)
        keep &= m
        keep = xor_filter(keep, others, tol_px=tol)

    # Short-segment removal: curves spanning fewer than min_length_px columns, once curves
    # within link_gap_px columns of each other are joined.
    link = keep.view(np.uint8)
    if gap > 0:
        link = cv2.dilate(link, np.ones((1, 2 * gap + 1), np.uint8))
    _, labels, stats, _ = cv2.connectedComponentsWithStats(link, connectivity=8)
    width = stats[:, cv2.CC_STAT_WIDTH].astype(np.float32) - 2 * gap
    width[0] = 0.0
    span = width[labels]  # (H, W)
    keep &= span >= min_len
    out = np.full(W, np.nan)
    if not keep.any():
        return HLine(row_px=out)

    # One row per column: the longest curve, then the strongest response.
    rmax = float(max(sresp.max(), 1.0))
    score = np.where(keep, span + 0.5 * np.clip(sresp, 0, None) / rmax, -1.0)
    cols = np.nonzero(keep.any(axis=0))[0]
    rows = np.argmax(score, axis=0)[cols]

    # Sub-pixel centre: centroid of the smoothed response above half its peak, within ±h/2 rows
    # (a band's response is symmetric about the band's centre).
    k = int(math.ceil(0.5 * h))
    offs = np.arange(-k, k + 1)
    rr = rows[None, :] + offs[:, None]  # (2k+1, C)
    inside = (rr >= 0) & (rr < H)
    prof = sresp[np.clip(rr, 0, H - 1), cols[None, :]]
    peak = sresp[rows, cols]
    w = np.where(inside, np.clip(prof - 0.5 * peak[None, :], 0.0, None), 0.0)
    wsum = w.sum(axis=0)
    out[cols] = rows + (w * offs[:, None]).sum(axis=0) / np.maximum(wsum, 1e-12)
    return HLine(row_px=out)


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
    half = 0.5 * float(height_px) + float(margin_px)
    rows = np.arange(H, dtype=np.float64)[:, None]
    with np.errstate(invalid="ignore"):
        return np.abs(rows - r[None, :]) <= half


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
