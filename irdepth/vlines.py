"""V-line detection: the stripe edges of one IR frame as line segments (paper Section III.B).

Steps (:func:`edge_pixels` does 1–4 with NumPy, :func:`link_edges` 5–9; :func:`detect_vlines`
runs 1–5 in one compiled pass over the rows that the silhouette touches, then links, splits and
filters with the same compiled kernels — the two paths give the same segments):

1. **Horizontal gradient** — the difference of neighbouring columns after a [1, 2, 1]/4
   smoothing across rows, in 8-bit DN per pixel, located between the two columns. (A central
   difference, as in a Sobel filter, spans three columns; next to the subject's outline its
   peak is pulled further towards the outline's step: on the ``walk`` scene 51 % of the true
   edge pixels within 3 px of the outline end up more than 0.5 px off with it, 40 % with the
   two-column difference; 3.7 % and 2.7 % of the others.)
2. **Non-maximum suppression along the row** and a threshold on |gradient|. A peak is a run of
   equal signed gradient (one value, or a tie: 8-bit frames give many) with a smaller |gradient|
   on both sides; a run's position is its centre, its polarity its sign. The rule is
   mirror-symmetric: a frame and its mirror image give mirrored edge pixels, so nothing depends
   on which side of the camera the stripe light is. (The former rule, strictly greater than the
   left neighbour and at least the right one, found a shoulder rising to the right but not one
   rising to the left, and took a one-pixel ridge's polarity from its left half: 2 % of the
   walk's edge pixels differed from the mirror's.)
3. **Sub-pixel position** of each edge pixel from |gradient| at the peak and its two
   neighbours: the vertex of the parabola through the logarithms of the three values (exact for a
   Gaussian-shaped gradient peak, which a blurred soft stripe edge gives; the plain parabola
   through the values, ``subpixel="parabola"``, is off by up to 0.03 px on such peaks). On the
   simulator's fronto-parallel board the median error is 0.05 px. **Shading** — the
   foreshortening that falls steeply towards a limb, the fall-off, the albedo — multiplies the
   stripe light and tilts each peak towards the brighter side (0.2–0.5 px at 1–3 px from the
   outline on ``walk``). So the peaks (steps 2–3) are taken on the gradient of the frame
   divided by its envelopes, (I − D)/(E − D) (:func:`stripe_envelopes`: the closing and the
   opening of each row by one stripe period, inside the silhouette, averaged over 1.25
   periods), where the pattern holds both envelopes around the edge (``envelope_guard``);
   threshold and strength stay the frame's own. Next to a region without the pattern inside
   the silhouette — the subject's cast shadow beside a limb that the stripe light grazes, the
   wall's shadow beside the outline — the envelopes collapse on that side, and the default
   rule (``envelope_guard_rule="all"``) falls back to the plain gradient, whose peak the
   shading there tilts by 0.5–1 px; ``"any"`` keeps the normalised peak while the envelopes
   hold at least one pixel of the edge's support (the collapsed side is 0 in the normalised
   frame: a response that does not use that side). On ``walk`` (30 frames, 640×480) it
   raises the recall below from 0.922 to 0.927 (objects 0.928 → 0.932) and lowers the found
   pixels with no true edge within 0.5 px from 21.1 % to 20.4 % (7.6 % → 7.5 %), but the
   identification downstream makes more gross errors with it (objects 0.36 % → 0.47 % of
   the identified line pixels, walk 2.70 % → 2.78 %), so it is not the default. With the true envelopes (rendered without the
   stripes) the recall of the edge pixels on ``walk`` would be 0.957 instead of 0.921; the
   estimated ones give 0.930. Where the guard holds at one column and fails at the next, an
   edge can lose both its peaks (the frame's own, where only the normalised peak counts, and
   the normalised one next to it, where the envelopes fail). Keeping the frame's peak then was
   tried (session 6): it finds more edge pixels (walk, 2 s at 640×480: recall 0.9222 → 0.9237;
   objects 0.9459 → 0.9467), but most of those lie 0.5–1.5 px off, at the end of the pattern,
   and the identification makes more gross errors with them (objects 687 → 830 gross line
   pixels; the walk with Sx < 0 flips, dense p90 32 → 63 mm), so it was not kept.
3b. **Plateau fit** (:func:`_plateau_kernel`, ``plateau_fit``). Near the subject's outline
   the envelopes, made over a period, cannot follow the stripe light's foreshortening, which
   falls steeply over the last pixels before a limb: with the true envelopes (rendered
   without the stripes) the edge pixels found 1–2 px from the outline on ``walk`` would lie
   +0.08 px into the subject (median) instead of +0.33 px, and the recall of the edge pixels
   before linking would be 0.956 instead of 0.933 (0.759 instead of 0.656 within 3 px of the
   outline; 6 frames). So each edge's bright level is also taken from the frame beyond it: a
   straight line through the ``plateau_samples`` (3) pixels of the bright side that begin
   ``plateau_z`` (1.5) edge widths from the edge (the width σ of the Gaussian through the
   frame's |gradient| there, at least ``plateau_min_sigma_px``) and end before the next
   strong edge of the other polarity, a bright stripe's width out at most (half a period
   when the stripes are equally wide; ``stripe_duty``), and at least
   ``plateau_margin_px`` (2) inside the silhouette (whose outline can lie a pixel or two
   beyond the subject's, on the wall, whose stripes then made the plateau); the frame is
   normalised by that
   line and the dark envelope, and the vertex of its gradient's peak (re-centred on the
   peak's column, up to twice) replaces the column where the line's slope is at least
   ``plateau_min_slope`` (5 %) of the level per pixel — a flat plateau leaves the column as
   it was (a fronto-parallel board's median error stays 0.048 px) — and the column moves by
   at most ``plateau_max_move_px`` (1.5); of two pixels of one polarity that it brings within
   0.05 px of each other in a row the weaker is dropped. Mirror-symmetric as step 2. It
   helps the edges whose dark side faces the outline (their plateau lies inside: found
   within 0.5 px 2–3 px from the outline 0.70 → 0.88 on ``walk``, 1–2 px 0.44 → 0.58), not
   those whose bright side faces it (0.69 → 0.69; 0.66 without the margin: the plateau is
   cut by the outline or lies on the wall). Measured (``bench/bench_features.py``, 30 frames, 640×480, off → on): recall
   0.910 → 0.918 on ``walk`` (0.591 → 0.645 within 3 px of the outline; found pixels on no
   true edge 16.1 → 14.3 %; median error on flat surfaces 0.062 → 0.067 px), 0.926 → 0.925
   on the objects (0.618 → 0.631 within 3 px, 0.940 → 0.938 further in; 6.5 → 6.0 %; flat
   0.039 → 0.041 px), planes unchanged (0.999; flat 0.048 px); 1–5 ms more per frame. End
   to end (``irdepth reconstruct`` + ``evaluate_sequence``, 640×480; dense p90, gross line
   pixels, identified fraction): walk 2 s 19.0 → 17.1 mm, 2.07 → 1.88 %, 0.920 → 0.915;
   walk with Sx < 0 29.9 → 27.1 mm, 2.04 → 1.60 %, 0.877 → 0.876; objects 14.1 → 13.0 mm,
   0.42 → 0.24 %, 0.970 → 0.965; walk 4 s 24.1 → 20.9 mm, 2.20 → 1.88 %; occlude 4 s 17.1 →
   15.1 mm, 2.16 → 1.85 %. (Snapping every found pixel within 1.5 px of a true edge onto it
   would give 16.9 mm on the 2 s walk when done within 3 px of the outline, 15.1 mm
   everywhere: the error left is as much inside as at the rim.)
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
7. **Splitting** (numba, :func:`_split_kernel`). A segment gets one plane in the
   identification, so a segment that follows a true stripe edge for part of its rows and then
   something else — the subject's outline, the border of a cast shadow, another stripe edge
   across an occlusion — gives the rest of its pixels a wrong depth. On the ``walk`` scene
   13.6 % of the linked segments' pixels are such pixels (``evaluate.vline_purity_metrics``),
   90 % of them at a segment's end, in runs of 2–11 rows. A stripe edge on a smooth surface is
   a smooth curve; where the segment changes to another edge its column kinks (a shadow border
   meets the stripes at an angle) or jumps (two edges that happen to lie within ``link_px``).
   Before each pixel, straight lines are fitted to the ``split_window_rows`` pixels before and
   after it (down to ``split_min_window_rows`` at the ends; pixels in the laser band, whose
   light moves the edge, are left out of the fits); a slope change above ``max_kink`` or an
   offset where the lines meet above ``max_jump_px`` — each widened by ``split_noise_z``
   standard deviations of the fits, from the segment's own column noise, so that short, noisy
   windows and a curved limb's edge are not cut — cuts the segment at the largest such score
   within a window. Optional cuts where the median strength steps (``max_strength_step``) or
   where the segment enters or leaves the silhouette's rim (``outline_px``) are off by
   default: on the simulator they cut more true edge than they freed.
8. **Minimum length**: segments with fewer than ``min_length_px`` pixels are dropped, pieces cut
   from a longer one with fewer than ``min_piece_px``.
9. **Weak segments**: a segment whose median strength is below ``min_relative_strength`` of the
   strongest edge nearby (±``strength_window_px`` columns, half as many rows) is dropped: a
   stripe edge is about as strong as its neighbours on the same surface; a shadow border,
   texture or a piece of the outline is much weaker. The test is relative, so that the stripe
   edges on dark clothing stay.
10. **Crowded short segments** (:func:`drop_crowded`): a short segment whose nearest edge in the
    row lies, over most of its rows, much closer than the pattern's spacing is dropped — the
    occluding contour and the stripe ends it cuts, where the pattern's phase jumps
    (``crowded_gap``, ``crowded_max_px`` of :func:`link_edges`). The pattern-support filter
    (``min_pattern_support``) runs between steps 9 and 10.

**Stripe widths.** A third party's screen need not have bright and dark stripes of equal
width. The pattern test (its spacing to a neighbour of the other polarity), the
crowded-segment filter (the spacing it calls crowded) and the plateau's reach (step 3b) use
the bright stripe's width, ``stripe_duty`` · period, across a bright stripe (a +1 edge, then
a −1 one) and the dark one's, (1 − ``stripe_duty``) · period, across a dark stripe;
``stripe_duty`` is measured in each frame from its edge pixels (:func:`stripe_duty`: the
bright share of the spacings of alternating triples, which the surface's slant does not
change), 0.5 where a frame holds too few triples (a small subject: the 320×240 ``walk``);
``irdepth.pipeline`` measures it once on the background frame (:func:`frame_stripe_duty`,
within 0.01 of the simulator's screens) and passes it. With half a period for both (the former
rule), the objects (2 s, 640×480, ``bench/bench_features.py --rec``) kept a V recall of
0.245 at a bright share of 0.25 (4 px bright stripes of 16) and 0.341 at 0.75: the pattern
test dropped most segments (0.32 → 0.95 of the recall without it, every 4th frame) and the
crowded filter, which called every short segment next to a 4 px stripe crowded, most of the
rest (→ 0.97). Measured with the widths: 0.941 (0.25), 0.945 (0.75), 0.940 (0.35; 0.915
before), 0.9425 at 0.5 (0.9424 before); end to end (``irdepth reconstruct`` +
``evaluate_sequence``, dense p90 / identified): 0.25 150 → 25 mm / 0.74 → 0.94, 0.75 114 →
19 mm / 0.67 → 0.92, 0.35 19.1 → 16.9 mm, equal stripes unchanged (objects 13.0 mm, walk
16.9 mm, walk with Sx < 0 27.1 → 26.1 mm). The envelopes (a closing and an opening by one
period) and the strength window (one period) hold for any width below a period.

Measured on the simulator (``bench/bench_features.py``, 30 frames, 640×480; as linked → after
steps 7–9): the pixels that segments following a true edge for most of their length get wrong
("mixed" in the benchmark) 13.6 % → 8.4 % of all segment pixels (walk; 14.0 % → 8.6 % with the
light on the left, Sx = −0.45 m; 13.6 % → 8.3 % with a sawtooth sweep), 3.8 % → 3.5 %
(objects), 11.5 % → 6.8 % (occlude); the pixels of such segments 36 % → 19 % (walk), 10 % → 8 %
(objects), 31 % → 17 % (occlude); segments joining the subject and the wall 28 → 4 of 3 440 →
5 414 (walk). V-line recall 0.919 → 0.916 (walk), 0.928 → 0.924 (objects), 0.948 → 0.943
(occlude); about 3 ms more per frame (walk: 4.5 → 7.7 ms, one thread). With the identification
(``bench/bench_identify.py``'s "full" variant on its 4 s recordings, real features): gross
line-depth errors 7.3 % → 5.4 % of the identified foreground line pixels (walk), 4.3 % → 2.6 %
(occlude), with as many correct pixels within 2.5 %.

Recall of the true foreground stripe-edge pixels within 0.5 px (30 frames, 640×480): 0.924
(walk), 0.930 (objects), 0.999 (planes); without the envelope normalisation
(``normalize=False``) 0.916, 0.923, 0.999. What is missed is mostly *found, but 0.5–1.5 px
off*, three quarters of it within 3 px of the outline: there the shading falls steeply towards
the limb, the edge's dark side can lie beyond the outline, and a stripe edge within a pixel of
an occluding contour mixes with it; on the objects, weak, stretched edges on the box's faces
lit at a grazing angle. (The simulator samples each pixel at its centre: where a limb
compresses the penumbra below a pixel, the image holds no sub-pixel position at all.)

Where the misses are (2 s, 640×480, all 60 frames, before the crowded-segment filter; walk /
objects): 11 046 / 7 453 true foreground edge pixels missed; 8 387 / 2 924 of them within 3 px
of the true outline, where the recall is 0.685 / 0.724 (0.977 / 0.964 further in). Of the
misses, 7 711 / 4 113 are found but 0.5–3 px off (4 204 / 2 074 by 0.5–0.75 px), 1 764 / 1 479
have no edge pixel of their polarity within 3 px, and 1 571 / 1 861 are found in place and
dropped later: by the silhouette 275 / 148, the length limit 639 / 1 109, the strength filter
457 / 414, the pattern filter 200 / 190. Near the outline the found-but-off pixels (0.5–1.5 px)
lie inside the subject: 4 873 of 5 599 on ``walk`` (1 222 of 1 536 on the objects), whatever the
polarity: the stripe light's foreshortening falls steeply over the last pixels before a limb,
which the envelopes, one period wide, cannot follow (their closing radius 6–9 px or an averaging
over 0.5–2 periods change the recall by less than 0.001). Putting the found pixels that lie
within 1.5 px of a true edge of their polarity onto it (an oracle; reconstruct +
``evaluate_sequence``) moves the dense p90 from 20.9 to 18.1 mm on ``walk`` when done within 3
px of the outline, to 16.9 mm everywhere (objects 14.1 → 13.0 / 10.1 mm): their accuracy, not
more pixels, is what the identification gains from. Inside, on ``walk`` the misses are at depth
steps (1 512 of 2 659); on the objects, weak edges (frame gradient below 12 DN/px: recall 0.58
at 8–12, 0.29 at 6–8) on faces lit at a grazing angle, where the pattern stretches (local period
20–40 px: recall 0.81). The truth is fair: no true edge has both neighbours closer than 2 px; an
ideal image — the screen's transmission at the pixel centres, blurred as the sensor does,
without shading or noise — gives a recall of 0.974 (0.890 within 3 px of the outline); without
the noise and quantisation the frames give 0.929 instead of 0.922.

Not every vertical edge is a stripe edge: the subject's outline and the border of its cast
shadow give segments too (METHOD.md, pitfalls); the identification stage must refuse them.
"""
from __future__ import annotations

import math

import cv2
import numba
import numpy as np

from irdepth.errors import InputError
from irdepth.hline import HEIGHT_PX, band_gap_px, band_mask, check_mask, to_float_frame
from irdepth.types import HLine, VLines

__all__ = ["edge_pixels", "stripe_envelopes", "link_edges", "detect_vlines", "pattern_support",
           "stripe_duty", "frame_stripe_duty",
           "SUBPIXEL_METHODS", "ENVELOPE_GUARD_RULES"]

_ROWS_121 = np.array([[0.25], [0.5], [0.25]], np.float32)

SUBPIXEL_METHODS = ("gaussian", "parabola")
"""Sub-pixel estimators of the edge position along the row."""


# ----------------------------------------------------------------------------------------------
# Edge pixels
# ----------------------------------------------------------------------------------------------

EDGE_THRESHOLD = 3.0
"""Default least edge strength of a V-line pixel, 8-bit DN per pixel."""
STRENGTH_WINDOW_PX = 16
"""Default reach of the weak-segment test, pixels (one 16 px stripe period)."""


def stripe_envelopes(smoothed, inside=None, *, period_px: float = STRENGTH_WINDOW_PX):
    """The bright and the dark envelope of the stripe pattern along each row.

    The stripe light's brightness at a stripe edge is multiplied by everything that varies
    smoothly over the surface — the foreshortening, which falls steeply towards a limb, the
    fall-off with distance, the albedo. That factor tilts the edge's gradient peak towards the
    brighter side (by 0.2–0.5 px at 1–3 px from the subject's outline on the simulator's
    ``walk``: there the edges lie half a pixel or more off). Dividing it out first removes
    the tilt: the bright envelope E is the closing of the row by one stripe period (the
    dark stripes filled with the level of the bright ones around them), the dark envelope D
    its opening, both averaged along the row over 1.25 periods so that they are smooth across
    an edge; (I − D)/(E − D) is then the screen's transmission, whatever the shading. Only
    pixels inside the silhouette take part (the wall beyond the outline has its own
    brightness).

    Parameters
    ----------
    smoothed : ndarray (H, W) float32
        The frame after the [1, 2, 1]/4 smoothing across rows (8-bit DN).
    inside : ndarray (H, W) bool or uint8, optional
        The silhouette; None: the whole frame.
    period_px : float, keyword-only
        The stripe period, pixels (default 16; ``silhouette.stripe_period_px`` measures it).

    Returns
    -------
    bright, dark : ndarray (H, W) float32
        8-bit DN; outside ``inside`` both are the smoothed frame itself.
    """
    sm = np.ascontiguousarray(smoothed, np.float32)
    if sm.ndim != 2:
        raise InputError(f"stripe_envelopes: expected a 2-D image, got shape {sm.shape}")
    if not (math.isfinite(period_px) and period_px >= 2):
        raise InputError(f"period_px must be a number >= 2, got {period_px!r}")
    m = np.ones(sm.shape, np.uint8) if inside is None else \
        check_mask(inside, "silhouette", sm.shape).view(np.uint8)
    return _envelopes(sm, m, period_px)[:2]


def _envelopes(sm, inside_u8, period_px):
    """(bright, dark, closing − opening before the averaging) of :func:`stripe_envelopes`."""
    return _envelope_kernel(sm, inside_u8, int(round(period_px)) // 2,
                            (int(round(1.25 * period_px)) | 1) // 2)


@numba.njit(cache=True, nogil=True, fastmath=True)
def _running_max(x, n, r, out, buf_g, buf_h):
    """out[j] = max(x[j − r … j + r]) for j < n, values beyond 0 … n − 1 being −inf (van Herk /
    Gil–Werman: three comparisons per value whatever the window). ``x`` holds n values after r
    −inf of padding on each side (``x[r + j]`` is value j); the buffers hold ≥ n + 3r + 1."""
    k = 2 * r + 1
    m = n + 2 * r
    for b0 in range(0, m, k):
        b1 = min(b0 + k, m)
        acc = x[b0]
        buf_g[b0] = acc
        for i in range(b0 + 1, b1):
            acc = max(acc, x[i])
            buf_g[i] = acc
        acc = x[b1 - 1]
        buf_h[b1 - 1] = acc
        for i in range(b1 - 2, b0 - 1, -1):
            acc = max(acc, x[i])
            buf_h[i] = acc
    for j in range(n):
        out[j] = max(buf_h[j], buf_g[j + 2 * r])


@numba.njit(cache=True, nogil=True)
def _vertex(m0, m1, m2, gaussian, floor):
    """Sub-pixel offset (−0.5..0.5) of a peak m1 between m0 and m2: the vertex of the parabola
    through the three values, or through their logarithms (floored at ``floor``) for a
    Gaussian peak."""
    if gaussian:
        l0 = math.log(max(m0, floor))
        l1 = math.log(max(m1, floor))
        l2 = math.log(max(m2, floor))
    else:
        l0, l1, l2 = m0, m1, m2
    den = l0 - 2.0 * l1 + l2
    off = 0.5 * (l0 - l2) / den if den < 0 else 0.0
    return min(max(off, -0.5), 0.5)


@numba.njit(cache=True, nogil=True)
def _inside_span(inside, row):
    """First and last column of a row's inside pixels; (W, −1) if it has none."""
    W = inside.shape[1]
    j0 = W
    j1 = -1
    for j in range(W):
        if inside[row, j]:
            j0 = min(j0, j)
            j1 = j
    return j0, j1


@numba.njit(cache=True, nogil=True, fastmath=True)
def _envelope_kernel(sm, inside, r, rs):
    """Bright and dark envelopes (:func:`stripe_envelopes`): per row, over the span of the
    inside pixels, the closing and the opening by 2r + 1 columns, then the mean of the inside
    pixels over 2rs + 1 columns."""
    H, W = sm.shape
    bright = sm.copy()
    dark = sm.copy()
    span = np.zeros((H, W), np.float32)
    L = W + 3 * r + 2
    ninf = np.float32(-np.inf)
    x = np.full(L, ninf, np.float32)
    t1 = np.empty(W, np.float32)
    bg = np.empty(L, np.float32)
    bh = np.empty(L, np.float32)
    cs = np.empty(W + 1, np.float64)
    cm = np.empty(W + 1, np.int64)
    for row in range(H):
        j0, j1 = _inside_span(inside, row)
        if j1 < 0:
            continue
        n = j1 - j0 + 1
        cm[0] = 0
        for j in range(n):
            cm[j + 1] = cm[j] + (1 if inside[row, j0 + j] else 0)
        for side in range(2):
            sg = np.float32(1.0 if side == 0 else -1.0)   # bright: closing; dark: opening
            for j in range(n):
                x[r + j] = sg * sm[row, j0 + j] if inside[row, j0 + j] else ninf
            for j in range(n, n + r):
                x[r + j] = ninf
            _running_max(x, n, r, t1, bg, bh)
            for j in range(n):
                x[r + j] = -t1[j] if inside[row, j0 + j] else ninf
            _running_max(x, n, r, t1, bg, bh)
            # Mean over the inside pixels of 2rs + 1 columns.
            cs[0] = 0.0
            for j in range(n):
                cs[j + 1] = cs[j] + (-sg * t1[j] if inside[row, j0 + j] else 0.0)
                if inside[row, j0 + j]:
                    span[row, j0 + j] += -t1[j]   # closing, then less the opening
            out = bright if side == 0 else dark
            for j in range(n):
                if inside[row, j0 + j]:
                    a = max(j - rs, 0)
                    b = min(j + rs + 1, n)
                    out[row, j0 + j] = (cs[b] - cs[a]) / max(cm[b] - cm[a], 1)
    return bright, dark, span


PLATEAU_MIN_SLOPE = 0.05
"""Default least relative slope of the bright plateau (per pixel) at which the plateau fit
replaces an edge's column (:func:`edge_pixels`, ``plateau_min_slope``)."""


ENVELOPE_FLOOR_DN = 2.0
"""Least E − D of the normalisation, 8-bit DN (below it the pattern has no contrast)."""


def edge_pixels(frame, *, threshold: float = EDGE_THRESHOLD, subpixel: str = "gaussian",
                silhouette=None, normalize: bool = True, period_px: float = STRENGTH_WINDOW_PX,
                envelope_guard: float = 0.25, envelope_guard_rule: str = "all",
                plateau_fit: bool = True, plateau_min_slope: float = PLATEAU_MIN_SLOPE,
                plateau_z: float = 1.5, plateau_samples: int = 3,
                plateau_max_move_px: float = 1.5, plateau_min_sigma_px: float = 0.9,
                plateau_margin_px: float = 2.0, stripe_duty: float | None = None):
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
    silhouette : ndarray (H, W) bool, optional, keyword-only
        The pixels whose brightness makes the envelopes (:func:`stripe_envelopes`); None: the
        whole frame. Edges are not clipped to it here (:func:`link_edges` does that).
    normalize : bool, keyword-only
        Find the peaks on the gradient of the envelope-normalised frame (default True; see
        :func:`stripe_envelopes`); the threshold and the strength stay those of the frame's
        own gradient.
    period_px : float, keyword-only
        Stripe period, pixels, of the envelopes (default 16).
    envelope_guard : float, keyword-only
        The envelopes are used at an edge only where the closing less the opening (before
        their averaging) is at least this share of the frame's own range over the four pixels
        around the edge (default 0.25). Where the pattern is not periodic within a period
        there (a single step, a dark region or a stripe wider than the period next to the
        edge) they collapse onto the frame, and the plain gradient is used.
    envelope_guard_rule : {"all", "any"}, keyword-only
        ``"all"`` (the default): the least closing less opening of the four pixels must pass the
        guard, against the range of all four; ``"any"``: the largest of those of them inside
        ``silhouette``, against the range of those inside (outside it there are no envelopes,
        and a side where they collapse — a shadow without the pattern — is 0 in the
        normalised frame). See the module notes, step 3.
    plateau_fit : bool, keyword-only
        Refit each edge pixel inside ``silhouette`` with the bright level taken from the
        plateau beyond it (default True; module notes, step 3b).
    plateau_min_slope : float, keyword-only
        Least slope of that level, as a share of the level (less the dark envelope) per pixel,
        for the refitted column to be used (default 0.05).
    plateau_z : float, keyword-only
        Where the plateau begins, in edge widths σ from the edge (default 1.5).
    plateau_samples : int, keyword-only
        Pixels of the plateau fitted (default 3; at least 2).
    plateau_max_move_px : float, keyword-only
        Greatest move of a column by the refit, pixels (default 1.5).
    plateau_min_sigma_px : float, keyword-only
        Least edge width σ, pixels (default 0.9: the plateau begins at least 1.35 px out).
    plateau_margin_px : float, keyword-only
        Least distance of the plateau's pixels from the outside of ``silhouette``, pixels
        (default 2: the silhouette's outline can lie a pixel or two beyond the subject's).
    stripe_duty : float, optional, keyword-only
        Bright share of the stripe period: the plateau lies at most a bright stripe's width,
        ``stripe_duty`` · ``period_px``, beyond the edge. None (the default): measured
        (:func:`stripe_duty`) from the edge pixels inside ``silhouette`` before the refit, 0.5
        if they hold too few triples.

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
    H, W = img.shape
    ins = None if silhouette is None else check_mask(silhouette, "silhouette", (H, W))
    guard = _check_guard(envelope_guard)
    any_rule = _check_guard_rule(envelope_guard_rule)
    plat = _plateau_args(plateau_fit, plateau_min_slope, plateau_z, plateau_samples,
                         plateau_max_move_px, plateau_min_sigma_px, plateau_margin_px)
    if (normalize or plat is not None) and not (math.isfinite(period_px) and period_px >= 2):
        raise InputError(f"period_px must be a number >= 2, got {period_px!r}")
    duty = _check_duty(stripe_duty)
    # Horizontal gradient: [1, 2, 1]/4 across rows, then the difference of neighbouring columns,
    # which sits between them (column c + ½). Its support is two columns, not three as a
    # central difference's: an edge next to the subject's outline is less pulled by it.
    sm = cv2.filter2D(img, cv2.CV_32F, _ROWS_121, borderType=cv2.BORDER_REPLICATE)
    g = sm[:, 1:] - sm[:, :-1]  # (H, W − 1), at columns 0.5 … W − 1.5
    mag = np.abs(g)
    Wg = g.shape[1]
    valid = np.zeros(g.shape, bool)
    gn = g
    m = np.ones((H, W), np.uint8) if ins is None else ins.view(np.uint8)
    if normalize or plat is not None:
        E, D, span = _envelopes(sm, m, period_px)
    if normalize:
        nrm = (sm - D) / np.maximum(E - D, np.float32(ENVELOPE_FLOOR_DN))
        gn = nrm[:, 1:] - nrm[:, :-1]
        # Where the envelopes hold the edge: the closing less the opening, before their
        # averaging, over the four pixels c − 1 … c + 2 against the frame's range there (a
        # dark region wider than a period next to the edge has no bright envelope).
        win4 = lambda a: np.lib.stride_tricks.sliding_window_view(a, 4, axis=1)  # (H, W − 3)
        if any_rule:
            # The inside pixels only: the largest span against their range.
            isin = m > 0
            vmax = win4(np.where(isin, sm, -np.inf)).max(axis=2)
            vmin = win4(np.where(isin, sm, np.inf)).min(axis=2)
            lo = win4(np.where(isin, span, -np.inf)).max(axis=2)
            with np.errstate(invalid="ignore"):
                valid[:, 1:-1] = (vmax >= vmin) & (lo >= guard * (vmax - vmin))
        else:
            win = win4(sm)
            rng = win.max(axis=2) - win.min(axis=2)
            lo = win4(span).min(axis=2)
            valid[:, 1:-1] = lo >= guard * rng
        # A tie of the frame's gradient with a neighbour is a run (below): plain gradient.
        valid[:, 1:-1] &= (g[:, 1:-1] != g[:, :-2]) & (g[:, 1:-1] != g[:, 2:])
    # Non-maximum suppression along the row, mirror-symmetric: a peak is a run c..e of equal
    # signed gradient (usually one value; 8-bit frames give ties) with a smaller |gradient| on
    # both sides; the first and last gradient cannot be peaks. See the module notes, step 2.
    # Where the envelopes hold a single-value edge, the peak is taken on the normalised
    # gradient instead (its own value, in the frame's sign, above |normalised gradient| on both
    # sides).
    last = np.ones(g.shape, bool)                 # j is the last of its run of equal g
    last[:, :-1] = g[:, 1:] != g[:, :-1]
    end = np.where(last, np.arange(Wg)[None, :], Wg)
    end = np.minimum.accumulate(end[:, ::-1], axis=1)[:, ::-1]   # last index of j's run
    peak = np.zeros(g.shape, bool)
    peak[:, 1:] = (mag[:, 1:] > mag[:, :-1]) & (mag[:, 1:] > float(threshold))
    peak[:, 0] = False
    peak &= ~valid
    r, c = np.nonzero(peak)
    e = end[r, c]
    ok = e <= Wg - 2
    r, c, e = r[ok], c[ok], e[ok]
    ok = mag[r, e + 1] < mag[r, c]
    r, c, e = r[ok], c[ok], e[ok]
    m0, m1, m2 = mag[r, c - 1], mag[r, c], mag[r, c + 1]
    nm = np.zeros(len(r), bool)
    if normalize:
        sg = np.where(g > 0, 1.0, -1.0).astype(np.float32)
        pn = np.zeros(g.shape, bool)
        v1 = sg[:, 1:-1] * gn[:, 1:-1]
        pn[:, 1:-1] = valid[:, 1:-1] & (v1 > np.abs(gn[:, :-2])) & (v1 > np.abs(gn[:, 2:])) & \
            (mag[:, 1:-1] > float(threshold))
        rn, cn = np.nonzero(pn)
        r = np.concatenate([r, rn])
        c = np.concatenate([c, cn])
        e = np.concatenate([e, cn])
        m0 = np.concatenate([m0, np.abs(gn[rn, cn - 1])])
        m1 = np.concatenate([m1, sg[rn, cn] * gn[rn, cn]])
        m2 = np.concatenate([m2, np.abs(gn[rn, cn + 1])])
        nm = np.concatenate([nm, np.ones(len(rn), bool)])
        o = np.lexsort((c, r))
        r, c, e, m0, m1, m2, nm = r[o], c[o], e[o], m0[o], m1[o], m2[o], nm[o]
    # Sub-pixel position of the peak: a single gradient, the vertex of the parabola through the
    # three values; a run of equal ones, its centre.
    if subpixel == "gaussian":
        floor = np.where(nm, 1e-4, 1e-3)
        l0, l1, l2 = (np.log(np.maximum(x, floor)) for x in (m0, m1, m2))
    else:
        l0, l1, l2 = m0, m1, m2
    den = l0 - 2.0 * l1 + l2
    with np.errstate(divide="ignore", invalid="ignore"):
        off = np.where(den < 0, 0.5 * (l0 - l2) / den, 0.0)
    off = np.clip(off, -0.5, 0.5).astype(np.float64)
    off = np.where(e > c, 0.5 * (e - c), off)
    pol = np.where(g[r, c] > 0, 1, -1).astype(np.int8)
    col = c.astype(np.float64) + 0.5 + off
    st = mag[r, c].astype(np.float32)
    if plat is not None and len(r):
        # Step 3b, on the pixels that the silhouette keeps (their rounded column inside it).
        use = m[r, np.clip(np.rint(col).astype(np.int64), 0, W - 1)] > 0
        if duty is None:
            duty = _duty_of(None, *_row_major(r[use], col[use], pol[use], st[use]), period_px)
        col, keep = _plateau_fit(sm, D, m, r, col, pol, st, use, duty * float(period_px),
                                 plat, subpixel == "gaussian")
        r, col, pol, st = _row_major(r[keep], col[keep], pol[keep], st[keep])
    return r.astype(np.int32), col, pol, st


# ----------------------------------------------------------------------------------------------
# Plateau fit: the bright level followed up to the edge (steep shading at a limb)
# ----------------------------------------------------------------------------------------------

@numba.njit(cache=True, nogil=True)
def _plateau_kernel(sm, dark, inside, rows, cols, pols, strength, use, reach, z, n_samples,
                    min_sigma, max_sigma, min_slope, max_move, rel_strength, floor_dn, gaussian,
                    same_px):
    """Columns of the edge pixels after the plateau fit (see :func:`edge_pixels`, step 3b).

    ``sm`` is the smoothed frame, ``dark`` the dark envelope, ``inside`` the (H, W) uint8
    silhouette; the pixels are sorted by row, then column, and only those with ``use`` are
    refitted or looked at as neighbours. Returns the new columns (the old ones where the fit
    does not apply) and which pixels to keep.
    """
    H, W = sm.shape
    n = rows.shape[0]
    out = cols.copy()
    # The pixels of each pixel's row: row_a[i] … row_b[i] − 1.
    row_a = np.empty(n, np.int64)
    row_b = np.empty(n, np.int64)
    ra = 0
    while ra < n:
        rb = ra
        while rb < n and rows[rb] == rows[ra]:
            rb += 1
        for q in range(ra, rb):
            row_a[q] = ra
            row_b[q] = rb
        ra = rb
    ns = max(n_samples, 2)
    us = np.empty(ns)
    ys = np.empty(ns)
    nv = np.empty(4)
    for i in range(n):
        if not use[i]:
            continue
        r = rows[i]
        s = 1 if pols[i] > 0 else -1
        col = cols[i]
        done = False
        kap = 0.0
        for it in range(3):
            done = False
            # The gradient between columns k and k + 1 nearest the column; at a whole column
            # (the centre of a tie, a clamped vertex) the stronger of the two, none if equal.
            k = int(math.floor(col))
            if col == k:
                if k < 1 or k > W - 2:
                    break
                ga = abs(sm[r, k] - sm[r, k - 1])
                gb = abs(sm[r, k + 1] - sm[r, k])
                if ga == gb:
                    break
                if ga > gb:
                    k -= 1
            if k < 1 or k > W - 3:
                break
            # Width of the edge: the Gaussian through the frame's |gradient| at k − 1 … k + 1.
            g0 = abs(sm[r, k] - sm[r, k - 1])
            g1 = abs(sm[r, k + 1] - sm[r, k])
            g2 = abs(sm[r, k + 2] - sm[r, k + 1])
            den = math.log(max(g0, 1e-3)) - 2.0 * math.log(max(g1, 1e-3)) + \
                math.log(max(g2, 1e-3))
            sig = math.sqrt(-1.0 / den) if den < 0 else max_sigma
            sig = min(max(sig, min_sigma), max_sigma)
            # The next strong edge of the other polarity on the bright side ends the plateau.
            # (The pixels of a row are sorted by column: the search stops beyond the reach.)
            lim = np.inf
            far = reach + z * max_sigma + 2.0
            j = i + s
            while row_a[i] <= j < row_b[i]:
                d = (cols[j] - col) * s
                if d > far:
                    break
                if d > 0 and d < lim and use[j] and pols[j] != pols[i] and \
                        strength[j] >= rel_strength * strength[i]:
                    lim = d
                j += s
            start = col + s * z * sig
            u = int(math.ceil(start)) if s > 0 else int(math.floor(start))
            m = 0
            while m < n_samples and 0 <= u < W and inside[r, u] and abs(u - col) <= reach \
                    and abs(u - col) <= lim - z * sig:
                us[m] = u
                ys[m] = sm[r, u]
                m += 1
                u += s
            if m < 2:
                break
            # The bright level: a straight line through the plateau's samples, centred on their
            # mean (not _line_fit's slope and intercept: the centred form gives a mirrored frame
            # the mirrored columns exactly, tests/test_symmetry.py).
            mu, my, b = _centred_fit(us, ys, 0, m)
            kap = s * b / max(my + b * (col - mu) - 0.5 * (dark[r, k] + dark[r, k + 1]),
                              floor_dn)
            # The frame normalised by that level and the dark envelope, its gradient's peak.
            for q in range(4):
                uu = k - 1 + q
                nv[q] = (sm[r, uu] - dark[r, uu]) / max(my + b * (uu - mu) - dark[r, uu],
                                                         floor_dn)
            v0 = abs(nv[1] - nv[0])
            v1 = s * (nv[2] - nv[1])
            v2 = abs(nv[3] - nv[2])
            if not (v1 > v0 and v1 > v2):
                if it < 2 and v2 != v0:
                    col += 1.0 if v2 > v0 else -1.0   # the peak is a column further on
                    continue
                break
            new = k + 0.5 + _vertex(v0, v1, v2, gaussian, 1e-4)
            done = True
            if abs(new - col) < 0.01:
                col = new
                break
            col = new
        if done and abs(kap) >= min_slope and abs(col - cols[i]) <= max_move:
            out[i] = col
    # Two pixels of one polarity that the refit brought within same_px of each other in a row
    # are one edge: the weaker is dropped (both kept if equally strong, as in the mirror).
    keep = np.ones(n, np.bool_)
    for i in range(n):
        if not use[i] or out[i] == cols[i]:
            continue
        for j in range(row_a[i], row_b[i]):
            if j != i and use[j] and pols[j] == pols[i] and abs(out[j] - out[i]) < same_px:
                if strength[i] < strength[j]:
                    keep[i] = False
                elif strength[j] < strength[i]:
                    keep[j] = False
    return out, keep


def _plateau_args(plateau_fit, plateau_min_slope, plateau_z, plateau_samples,
                  plateau_max_move_px, plateau_min_sigma_px, plateau_margin_px):
    """Checked parameters of :func:`_plateau_kernel` (None: no plateau fit)."""
    for name, v in (("plateau_min_slope", plateau_min_slope), ("plateau_z", plateau_z),
                    ("plateau_max_move_px", plateau_max_move_px),
                    ("plateau_min_sigma_px", plateau_min_sigma_px),
                    ("plateau_margin_px", plateau_margin_px)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
            raise InputError(f"{name} must be a number >= 0, got {v!r}")
    if not (isinstance(plateau_samples, (int, np.integer)) and plateau_samples >= 2):
        raise InputError(f"plateau_samples must be a whole number >= 2, got {plateau_samples!r}")
    if not plateau_fit:
        return None
    return (float(plateau_z), int(plateau_samples), float(plateau_min_sigma_px),
            max(2.0, float(plateau_min_sigma_px)), float(plateau_min_slope),
            float(plateau_max_move_px), 0.5, float(plateau_margin_px))


def _plateau_fit(sm, dark, inside_u8, r, c, p, st, use, reach_px, args, gaussian):
    """:func:`_plateau_kernel` on pixels in any order: (the new columns, which pixels to keep)
    in their order; the plateau lies at most ``reach_px`` (the bright stripe's width) beyond
    the edge. Of two ``use`` pixels of one polarity in a row that the refit brings
    within ``_SAME_EDGE_PX`` of each other, the weaker is dropped (both kept if equally
    strong, so that the rule is the same in the mirror image)."""
    if args is None or len(r) == 0:
        return c, np.ones(len(r), bool)
    r = np.asarray(r, np.int64)
    c = np.asarray(c, np.float64)
    # Row-major order, as both callers give it already (else sorted here).
    ordered = _is_row_major(r, c)
    o = slice(None) if ordered else np.lexsort((c, r))
    z, ns, smin, smax, kmin, move, rel, margin = args
    # The plateau's pixels lie at least ``margin`` inside the silhouette: its outline can lie
    # a pixel or two beyond the subject's, on the wall.
    deep = inside_u8
    if margin > 0:
        deep = (cv2.distanceTransform(inside_u8, cv2.DIST_L2, 3) >= margin).view(np.uint8)
    new, keep = _plateau_kernel(sm, dark, deep, r[o], c[o], np.asarray(p, np.int64)[o],
                                np.asarray(st, np.float64)[o], np.asarray(use, np.bool_)[o],
                                float(reach_px), z, ns, smin, smax, kmin, move, rel,
                                ENVELOPE_FLOOR_DN, gaussian, _SAME_EDGE_PX)
    if ordered:
        return new, keep
    out = np.empty(len(r), np.float64)
    kp = np.empty(len(r), bool)
    out[o] = new
    kp[o] = keep
    return out, kp


def _is_row_major(r, c) -> bool:
    """Whether pixels (r, c) are sorted by row, then column."""
    return bool(np.all((r[1:] > r[:-1]) | ((r[1:] == r[:-1]) & (c[1:] >= c[:-1]))))


def _row_major(r, c, *rest):
    """The arrays sorted by row, then column (r, c); unchanged if they are already."""
    if _is_row_major(r, c):
        return (r, c) + rest
    o = np.lexsort((c, r))
    return (r[o], c[o]) + tuple(a[o] for a in rest)


_SAME_EDGE_PX = 0.05
"""Two refitted edge pixels of one polarity closer than this in a row are one edge."""


def _check_guard(v) -> float:
    if not (math.isfinite(v) and v >= 0):
        raise InputError(f"envelope_guard must be a number >= 0, got {v!r}")
    return float(v)


ENVELOPE_GUARD_RULES = ("all", "any")
"""Rules of the envelope guard (see :func:`edge_pixels`)."""


def _check_guard_rule(rule) -> bool:
    """True for the ``"any"`` rule."""
    if rule not in ENVELOPE_GUARD_RULES:
        raise InputError(f"envelope_guard_rule must be one of {', '.join(ENVELOPE_GUARD_RULES)}, "
                         f"got {rule!r}")
    return rule == "any"


@numba.njit(cache=True, nogil=True)
def _edge_kernel(img, threshold, gaussian, inside, bright, dark, span, normalize, guard,
                 floor_dn, any_rule):
    """:func:`edge_pixels` in one pass, keeping only pixels whose rounded column is ``inside``.

    ``inside`` is an (H, W) uint8 image; ``bright``, ``dark`` and ``span`` the envelopes
    (:func:`_envelopes`, used when ``normalize``); ``any_rule``: the guard's ``"any"`` rule.
    Returns rows, cols_px, polarity, strength
    in row-major order (sorted by row, then column).
    """
    H, W = img.shape
    cap = 1024
    rows = np.empty(cap, np.int64)
    cols = np.empty(cap, np.float64)
    pols = np.empty(cap, np.int8)
    strs = np.empty(cap, np.float32)
    n = 0
    sm = np.empty(W, np.float32)
    nrm = np.empty(W, np.float32)
    mag = np.empty(max(W - 1, 1), np.float32)
    g = np.empty(max(W - 1, 1), np.float32)
    gn = np.empty(max(W - 1, 1), np.float32)
    for r in range(H):
        # Only the span of the row that holds inside pixels (and three columns more each side).
        j0, j1 = _inside_span(inside, r)
        if j1 < 0:
            continue
        j0 = max(j0 - 3, 0)
        j1 = min(j1 + 3, W - 1)
        # [1, 2, 1]/4 across rows (replicated at the top and bottom)
        ra = max(r - 1, 0)
        rb = min(r + 1, H - 1)
        for j in range(j0, j1 + 1):
            sm[j] = 0.25 * img[ra, j] + 0.5 * img[r, j] + 0.25 * img[rb, j]
            if normalize:
                nrm[j] = (sm[j] - dark[r, j]) / max(bright[r, j] - dark[r, j], floor_dn)
        for j in range(j0, j1):
            g[j] = sm[j + 1] - sm[j]
            mag[j] = abs(g[j])
            gn[j] = nrm[j + 1] - nrm[j] if normalize else g[j]
        jg = j1 - 1  # the last gradient computed
        for c in range(max(j0 + 1, 1), min(j1 - 1, W - 2)):
            m1 = mag[c]
            if not m1 > threshold:
                continue
            use = False
            if normalize and g[c] != g[c - 1] and g[c] != g[c + 1]:
                # The envelopes hold the edge: the closing less the opening over the four
                # pixels c − 1 … c + 2 against the frame's range there.
                if any_rule:
                    # Only the inside pixels: the largest span against their range.
                    lo = np.float32(-np.inf)
                    vmax = np.float32(-np.inf)
                    vmin = np.float32(np.inf)
                    for k in range(c - 1, c + 3):
                        if inside[r, k]:
                            lo = max(lo, span[r, k])
                            vmax = max(vmax, sm[k])
                            vmin = min(vmin, sm[k])
                    use = vmax >= vmin and lo >= guard * (vmax - vmin)
                else:
                    lo = min(min(span[r, c - 1], span[r, c]),
                             min(span[r, c + 1], span[r, c + 2]))
                    vmax = max(max(sm[c - 1], sm[c]), max(sm[c + 1], sm[c + 2]))
                    vmin = min(min(sm[c - 1], sm[c]), min(sm[c + 1], sm[c + 2]))
                    use = lo >= guard * (vmax - vmin)
            if use:
                # The peak on the normalised gradient, in the frame's sign.
                s = 1.0 if g[c] > 0 else -1.0
                v1 = s * gn[c]
                v0 = abs(gn[c - 1])
                v2 = abs(gn[c + 1])
                if not (v1 > v0 and v1 > v2):
                    continue
                if inside[r, c] == 0 and inside[r, c + 1] == 0:
                    continue
                off = _vertex(v0, v1, v2, gaussian, 1e-4)
            else:
                if not m1 > mag[c - 1]:
                    continue
                # The run c..e of equal gradient (see edge_pixels), computing past the span if
                # the run reaches its end.
                e = c
                while e + 1 <= W - 2:
                    if e + 1 > jg:
                        jg += 1
                        sm[jg + 1] = 0.25 * img[ra, jg + 1] + 0.5 * img[r, jg + 1] + 0.25 * img[rb, jg + 1]
                        g[jg] = sm[jg + 1] - sm[jg]
                        mag[jg] = abs(g[jg])
                    if g[e + 1] != g[c]:
                        break
                    e += 1
                if e + 1 > W - 2 or not (mag[e + 1] < m1):
                    continue
                if e == c and inside[r, c] == 0 and inside[r, c + 1] == 0:
                    continue  # the rounded column is c or c + 1
                m0 = mag[c - 1]
                m2 = mag[c + 1]
                if e > c:
                    off = 0.5 * (e - c)
                else:
                    off = _vertex(m0, m1, m2, gaussian, 1e-3)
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


# ----------------------------------------------------------------------------------------------
# Splitting (compiled)
# ----------------------------------------------------------------------------------------------

@numba.njit(cache=True, nogil=True)
def _centred_fit(x, y, a, b):
    """Least-squares line through (x, y)[a:b] in centred form: (mean x, mean y, slope)."""
    n = b - a
    mx = 0.0
    my = 0.0
    for i in range(a, b):
        mx += x[i]
        my += y[i]
    mx /= n
    my /= n
    sxx = 0.0
    sxy = 0.0
    for i in range(a, b):
        sxx += (x[i] - mx) ** 2
        sxy += (x[i] - mx) * (y[i] - my)
    return mx, my, (sxy / sxx if sxx > 0 else 0.0)


@numba.njit(cache=True, nogil=True)
def _line_fit(r, c, a, b):
    """Least-squares column = slope·row + intercept over pixels a:b; (slope, intercept)."""
    mr, mc, slope = _centred_fit(r, c, a, b)
    return slope, mc - slope * mr


@numba.njit(cache=True, nogil=True)
def _split_kernel(r, c, st, seg, dist, band, window, min_window, max_kink, max_jump, noise_z,
                  log_step, outline_px):
    """New segment id of every pixel after splitting (pixels grouped by segment, rows increasing).

    A cut goes before pixel t of a segment where the straight lines fitted to the ``window``
    pixels before and after it (fewer, down to ``min_window``, near the segment's ends) differ
    in slope by more than ``max_kink`` or meet more than ``max_jump`` apart (both widened by
    ``noise_z`` standard deviations of the fits), or where the median strength steps by more
    than exp(``log_step``) — the largest such score within a window — and where the pixel
    enters or leaves the silhouette's rim (``dist`` below ``outline_px``). Pixels in the
    laser ``band`` ((H, W) uint8; its light moves the edge) take no part in the fits. Ids are
    consecutive in the pixels' order.
    """
    n = r.shape[0]
    H, W = band.shape
    out = np.empty(n, np.int64)
    score = np.zeros(n, np.float64)     # of a cut before the k-th fitted pixel
    pos = np.empty(n, np.int64)         # the fitted pixels (not in the band)
    rf = np.empty(n, np.float64)
    cf = np.empty(n, np.float64)
    sf = np.empty(n, np.float64)
    cut = np.zeros(n, np.bool_)         # cut before pixel t
    nid = -1
    a = 0
    while a < n:
        b = a
        while b < n and seg[b] == seg[a]:
            b += 1
        m = 0
        for t in range(a, b):
            ci = min(max(int(c[t] + 0.5), 0), W - 1)
            cut[t] = False
            if outline_px > 0 and t > a:
                cj = min(max(int(c[t - 1] + 0.5), 0), W - 1)
                cut[t] = (dist[r[t], ci] < outline_px) != (dist[r[t - 1], cj] < outline_px)
            if band[r[t], ci] == 0:
                pos[m] = t
                rf[m] = r[t]
                cf[m] = c[t]
                sf[m] = st[t]
                m += 1
        # The column noise of the segment, from its second differences (robust).
        sigma = 0.02
        if m >= 3 and noise_z > 0:
            d2 = np.empty(m - 2, np.float64)
            for k in range(1, m - 1):
                d2[k - 1] = abs(cf[k + 1] - 2.0 * cf[k] + cf[k - 1])
            sigma = max(sigma, 1.4826 * np.median(d2) / math.sqrt(6.0))
        # Scores of a cut before each fitted pixel
        for k in range(m):
            score[k] = 0.0
        for k in range(min_window, m - min_window + 1):
            kb = min(window, k)
            ka = min(window, m - k)
            sb, ib = _line_fit(rf, cf, k - kb, k)
            sa, ia = _line_fit(rf, cf, k, k + ka)
            mid = 0.5 * (rf[k - 1] + rf[k])
            jump = abs((sb * mid + ib) - (sa * mid + ia))
            kink = abs(sa - sb)
            # Thresholds widened by the noise of the two fits (the slope and the end value of
            # a line through k pixels have variances 12σ²/(k(k² − 1)) and about 4σ²/k).
            tk = max_kink + noise_z * sigma * math.sqrt(12.0 / (kb * (kb * kb - 1))
                                                         + 12.0 / (ka * (ka * ka - 1)))
            tj = max_jump + noise_z * sigma * math.sqrt(4.0 / kb + 4.0 / ka)
            sc = max(kink / tk, jump / tj)
            if log_step > 0:
                mb = np.median(sf[k - kb:k])
                ma = np.median(sf[k:k + ka])
                if mb > 0 and ma > 0:
                    sc = max(sc, abs(math.log(ma / mb)) / log_step)
            score[k] = sc
        # Cuts at the largest score within a window (the first of equal ones)
        for k in range(1, m):
            if score[k] <= 1.0:
                continue
            best = True
            for u in range(max(1, k - window + 1), min(m, k + window)):
                if score[u] > score[k] or (score[u] == score[k] and u < k):
                    best = False
                    break
            if best:
                cut[pos[k]] = True
        nid += 1
        out[a] = nid
        for t in range(a + 1, b):
            if cut[t]:
                nid += 1
            out[t] = nid
        a = b
    return out


def link_edges(rows, cols_px, polarity, shape, *, strength=None, inside=None, band=None,
               link_px: float = 1.0, start_link_px: float = 1.5, max_slope: float = 3.0,
               max_gap_rows: int = 1, band_gap_rows: int = 12,
               max_strength_ratio: float = 2.5, min_length_px: int = 8, split: bool = True,
               split_window_rows: int = 6, split_min_window_rows: int = 3,
               max_kink: float = 0.3, max_jump_px: float = 0.4, split_noise_z: float = 2.0,
               max_strength_step: float = 0.0, outline_px: float = 0.0,
               min_piece_px: int = 3, min_relative_strength: float = 0.2,
               strength_window_px: int = STRENGTH_WINDOW_PX,
               min_pattern_support: float = 0.2, pattern_tol: float = 0.15,
               pattern_ratio: float = 0.7, pattern_max_gap: float = 1.0,
               period_px: float | None = None, crowded_gap: float = 0.3125,
               crowded_max_px: int | None = None,
               stripe_duty: float | None = None) -> VLines:
    """Link edge pixels row to row into V-line segments of one polarity, then split them.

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
    split : bool, keyword-only
        Split the linked segments where they run off a stripe edge (default True; see the
        module notes, step 7). False gives the segments as linked.
    split_window_rows : int, keyword-only
        Pixels of the straight lines fitted before and after a possible cut (default 6).
    split_min_window_rows : int, keyword-only
        Fewest pixels of such a line near a segment's end (default 3): a run shorter than this
        at an end is never cut off.
    max_kink : float, keyword-only
        Least change of slope, columns per row, between the lines before and after that cuts
        the segment (default 0.3), widened by the fits' noise (``split_noise_z``).
    max_jump_px : float, keyword-only
        Least column offset between the two lines where they meet that cuts the segment
        (default 0.4 px), widened likewise.
    split_noise_z : float, keyword-only
        Standard deviations of the two fits' noise added to ``max_kink`` and ``max_jump_px``
        (default 2); the column noise of each segment is estimated from its second
        differences, so noisy and short windows need a larger kink.
    max_strength_step : float, keyword-only
        Least ratio of the median strengths after and before (or before and after) that cuts
        the segment (default 0: off — on the simulator it cut more true edges than it freed).
    outline_px : float, keyword-only
        Cut where the segment enters or leaves the silhouette's rim, the pixels closer than
        this to its outline (default 0: off).
    min_piece_px : int, keyword-only
        Least number of pixels of a piece cut from a segment of at least ``min_length_px``
        (default 3: a piece of a true edge is kept for the recall; the end that ran off the
        edge, mostly 2–11 rows long, becomes a segment of its own).
    min_relative_strength : float, keyword-only
        Least ratio of a segment's median strength to the median, along it, of the strongest
        edge pixel nearby (``strength_window_px``); weaker segments are dropped (default 0.2;
        0 = keep all; needs ``strength``). A stripe edge is about as strong as its neighbours
        of the same surface; the border of a cast shadow, texture and pieces of the outline
        are much weaker (walk: 80 of 20 900 pixels of pure segments dropped, 2 600 of 8 000 of
        segments on no stripe edge).
    strength_window_px : int, keyword-only
        Half width, columns, of the neighbourhood of that strongest pixel; its half height is
        half as many rows (default 16: a stripe period).
    min_pattern_support : float, keyword-only
        Least fraction of a segment's pixels that sit in the stripe pattern — an edge of the
        other polarity next to it in the row a stripe's width away (half a period when bright
        and dark stripes are equally wide; ``stripe_duty``), or two evenly spaced ones
        (:func:`_pattern_support`, applied after the other filters); segments with less are
        dropped (default 0.2; 0 = keep all). They are the subject's outline, occluding
        contours and shadow borders: on the ``walk`` scene (2 s, 640×480, every other frame)
        20.9 % of the foreground segment pixels lie on no true stripe edge (> 1 px off); of
        them 64 % are within 2.5 px of the outline, 22 % at a depth jump inside the subject,
        8 % at the border of the stripe light's shadow, 6 % elsewhere. The filter drops 31 %
        of them and 0.15 % of the pixels on a true edge (objects: 7.1 % false, 40 % of them
        dropped, 0.25 % of the true ones).
    pattern_tol : float, keyword-only
        Tolerance of that spacing, in periods of a pattern of equal stripes (default 0.15:
        0.35–0.65 periods; the stripe's width w within 0.7–1.3 w whatever the duty).
    pattern_ratio : float, keyword-only
        Least ratio (smaller / larger) of the two spacings of three evenly spaced alternating
        edges (default 0.7).
    pattern_max_gap : float, keyword-only
        Greatest spacing of such edges, in periods (default 1: the pattern stretched twice).
    period_px : float, optional, keyword-only
        Stripe period of that test, pixels; None (the default): ``strength_window_px``, one
        stripe period.
    crowded_gap, crowded_max_px : keyword-only
        Segments shorter than ``crowded_max_px`` rows (None, the default: a 24th of the frame's
        height, 20 rows at 480, 10 at 240 — the subject's lines are as many times shorter as
        the frame is smaller, the stripe period is not) whose nearest neighbouring
        edge in the row lies, over most of their rows (:func:`crowding_px`, the median), closer
        than ``crowded_gap`` stripe periods (``period_px``; default 0.3125, 5 px at 16 px) are
        dropped (``crowded_max_px`` 0 = off): where an occluding contour cuts the pattern its
        phase jumps, and the contour and the cut stripe ends make short edges crowded against
        their neighbours — segments on no stripe edge, which either stay unidentified or take
        a stripe edge's plane and a depth between the two surfaces. Measured end to end
        (``irdepth reconstruct`` + ``evaluate_sequence``, 640×480; dense p90 / identified
        fraction / gross line pixels, without → with): walk 2 s 20.9 → 19.1 mm / 0.890 →
        0.927 / 2.97 → 2.23 %; walk, light on the left 32.1 → 31.1 mm / 0.842 → 0.884 / 2.70
        → 2.29 %; walk 4 s 26.1 → 24.9 mm / 0.885 → 0.920 / 3.04 → 2.40 %; occlude 4 s 17.1 →
        16.9 mm / 0.922 → 0.944 / 2.52 → 2.25 %; objects 4 s 12.1 mm (unchanged) / 0.972 →
        0.978 / 0.68 → 0.54 %; run 163 → 143 mm; punch 265 → 284 mm (its gross 10.1 → 10.6 %).
        The price is in the detector's own figures (``bench/bench_features.py --rec``, the 2 s
        walk, 640×480): recall of true stripe-edge pixels 0.922 → 0.910 (0.62 of the 1.2
        points lost lie within 3 px of a depth step, beside the contour), found pixels on no
        true edge 21.5 → 16.9 %. The spacings are scaled as in the pattern test
        (:func:`crowding_px`, ``stripe_duty``): next to a 4 px bright stripe of a 16 px period
        every short segment was "crowded", and 0.5 − 0.6 of the true edge pixels of the
        screen of bright share 0.25 (0.75) were lost to the two filters.
    stripe_duty : float, optional, keyword-only
        Bright share of the stripe period, for the pattern test and the crowded-segment
        filter: a bright stripe is ``stripe_duty`` · ``period_px`` wide, a dark one the rest.
        None (the default): measured from the edge pixels (inside ``inside``) by
        :func:`stripe_duty`; 0.5 where they hold too few triples.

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
    sp = _split_args(ins, split, split_window_rows, split_min_window_rows, max_kink,
                     max_jump_px, split_noise_z, max_strength_step, outline_px, min_piece_px)
    weak = _weak_args(min_relative_strength, strength_window_px)  # checked even when unused
    if strength is None:
        weak = None
    per = strength_window_px if period_px is None else period_px
    pat = _pattern_args(min_pattern_support, per, pattern_tol, pattern_ratio, pattern_max_gap)
    crowd = _crowded_args(crowded_gap, crowded_max_px, per, H)
    duty = _check_duty(stripe_duty)
    if (pat is not None or crowd[1] > 0) and duty is None:
        duty = _duty_of(None, r, c, p, None if strength is None else st, float(per))
    vl = _link(r, c, p, st, ins, bnd, H, link_px, start_link_px, max_slope, max_gap_rows,
               band_gap_rows, max_strength_ratio if strength is not None else 0.0,
               min_length_px, split=sp, weak=weak,
               pattern=None if pat is None else pat + (duty,))
    return drop_crowded(vl, max_gap_px=crowd[0], max_length_px=crowd[1],
                        stripe_duty=DEFAULT_DUTY if duty is None else duty)


def _check_link_params(link_px, start_link_px, max_slope, max_gap_rows, band_gap_rows,
                       min_length_px) -> None:
    for name, v in (("link_px", link_px), ("start_link_px", start_link_px),
                    ("max_slope", max_slope)):
        if not (math.isfinite(v) and v > 0):
            raise InputError(f"{name} must be a positive number, got {v!r}")
    if int(max_gap_rows) < 0 or int(band_gap_rows) < 0 or int(min_length_px) < 1:
        raise InputError("max_gap_rows and band_gap_rows must be >= 0, min_length_px >= 1")


def _split_args(ins, split, split_window_rows, split_min_window_rows, max_kink, max_jump_px,
                split_noise_z, max_strength_step, outline_px, min_piece_px):
    """Checked parameters of :func:`_split_kernel` (None: no splitting)."""
    if not split:
        return None
    w, w0 = int(split_window_rows), int(split_min_window_rows)
    if not (2 <= w0 <= w):
        raise InputError(f"split_min_window_rows must be >= 2 and <= split_window_rows, got "
                         f"{split_min_window_rows!r} and {split_window_rows!r}")
    for name, v in (("max_kink", max_kink), ("max_jump_px", max_jump_px)):
        if not (math.isfinite(v) and v > 0):
            raise InputError(f"{name} must be a positive number, got {v!r}")
    if not (math.isfinite(max_strength_step) and (max_strength_step == 0
                                                 or max_strength_step > 1)):
        raise InputError(f"max_strength_step must be 0 (off) or a ratio > 1, "
                         f"got {max_strength_step!r}")
    if not (math.isfinite(outline_px) and outline_px >= 0):
        raise InputError(f"outline_px must be a number >= 0, got {outline_px!r}")
    if outline_px > 0:
        # Distance of each silhouette pixel from the nearest pixel outside it.
        dist = cv2.distanceTransform(ins, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    else:
        dist = np.zeros_like(ins, np.float32)
    log_step = math.log(max_strength_step) if max_strength_step > 0 else 0.0
    if int(min_piece_px) < 1:
        raise InputError(f"min_piece_px must be >= 1, got {min_piece_px!r}")
    if not (math.isfinite(split_noise_z) and split_noise_z >= 0):
        raise InputError(f"split_noise_z must be a number >= 0, got {split_noise_z!r}")
    return (dist, w, w0, float(max_kink), float(max_jump_px), float(split_noise_z), log_step,
            float(outline_px),
            int(min_piece_px))


def _weak_args(min_relative_strength, strength_window_px):
    """Checked parameters of the weak-segment filter (None: off)."""
    v, w = float(min_relative_strength), strength_window_px
    if not (math.isfinite(v) and 0 <= v <= 1):
        raise InputError(f"min_relative_strength must be in [0, 1], got {min_relative_strength!r}")
    if int(w) != w or int(w) < 1:
        raise InputError(f"strength_window_px must be an integer >= 1, got {strength_window_px!r}")
    return (v, int(w)) if v > 0 else None


def _relative_strength(r, c, st, seg, shape, window_px):
    """Median strength of each segment over the median, along it, of the strongest edge pixel
    within ±``window_px`` columns and ±``window_px``/2 rows (pixels grouped by segment)."""
    H, W = shape
    ci = np.clip(np.rint(c).astype(np.int64), 0, W - 1)
    # Only the box that holds the pixels; the maximum filter as two 1-D passes.
    r0, r1, c0, c1 = int(r.min()), int(r.max()) + 1, int(ci.min()), int(ci.max()) + 1
    img = np.zeros((r1 - r0, c1 - c0), np.float32)
    np.maximum.at(img, (r - r0, ci - c0), st.astype(np.float32))  # the strongest of one place
    w = int(window_px)
    local = cv2.dilate(img, np.ones((1, 2 * w + 1), np.uint8))
    local = cv2.dilate(local, np.ones((w + 1 if w % 2 == 0 else w, 1), np.uint8))
    return _segment_median_ratio(st, local[r - r0, ci - c0].astype(np.float64), seg)


@numba.njit(cache=True, nogil=True)
def _segment_median_ratio(a, b, seg):
    """median(a) / median(b) over each segment's pixels (pixels grouped by segment)."""
    n = a.shape[0]
    out = np.empty(seg[n - 1] + 1 if n else 0, np.float64)
    i = 0
    while i < n:
        j = i
        while j < n and seg[j] == seg[i]:
            j += 1
        out[seg[i]] = np.median(a[i:j]) / max(np.median(b[i:j]), 1e-6)
        i = j
    return out


DUTY_MIN_RATIO = 0.5
"""Default least ratio (weakest / strongest) of the three edge pixels of a triple that
:func:`stripe_duty` measures."""
DUTY_MIN_TRIPLES = 150
"""Default least number of triples for :func:`stripe_duty` to give a figure (the 320×240
``walk`` frames hold 60–100, and their figures scatter over 0.37–0.50 at a true 0.5; the
320×240 objects 200–265, within 0.01 of the truth; 640×480 frames 200–1 400)."""
DEFAULT_DUTY = 0.5
"""Bright share of the period used where a frame holds too few triples to measure it."""


def stripe_duty(rows, cols_px, polarity, strength=None, *, period_px: float = STRENGTH_WINDOW_PX,
                min_ratio: float = DUTY_MIN_RATIO, min_triples: int = DUTY_MIN_TRIPLES) -> float:
    """Bright share of the stripe period (the screen's duty cycle), measured from edge pixels.

    A third party's screen need not have bright and dark stripes of equal width. Inside the
    pattern a dark→bright edge (+1) has the bright stripe on its right, a bright→dark one (−1)
    on its left; so of an edge pixel whose left and right neighbours in the row have the other
    polarity, the spacing on its bright side over the sum of the two spacings is the bright
    share of the period — the same however the surface's slant stretches the pattern, and in
    the mirror image. The figure is the median of that share over such triples whose two
    spacings add up to 0.8–1.25 periods and whose weakest pixel has at least ``min_ratio`` of the
    strongest's strength (a weak edge inside a wide stripe — noise, texture, shading — splits
    it: on the simulator's duty-0.75 objects the median without that test is 0.64, with it
    0.746; duty 0.25 and 0.5: 0.249, 0.499; the walk at 0.5: 0.49–0.50 per 640×480 frame).

    Parameters
    ----------
    rows, cols_px, polarity : ndarray (N,)
        Edge pixels of one frame (as from :func:`edge_pixels`), any order.
    strength : ndarray (N,), optional
        Their |gradient|; None: the strength test is left out.
    period_px : float, keyword-only
        Stripe period, pixels (default 16).
    min_ratio : float, keyword-only
        Least weakest / strongest strength of a triple (default 0.5).
    min_triples : int, keyword-only
        Fewest triples for a figure (default 150).

    Returns
    -------
    float
        The bright share in (0, 1), clipped to 0.05–0.95; NaN with fewer than ``min_triples``
        triples.

    Raises
    ------
    InputError
        Arrays of different lengths or bad parameters.
    """
    r = np.asarray(rows, np.int64).ravel()
    c = np.asarray(cols_px, np.float64).ravel()
    p = np.asarray(polarity, np.int8).ravel()
    st = None if strength is None else np.asarray(strength, np.float64).ravel()
    if not (len(r) == len(c) == len(p) and (st is None or len(st) == len(r))):
        raise InputError("stripe_duty: rows, cols_px, polarity and strength differ in length")
    per = float(period_px)
    if not (math.isfinite(per) and per >= 2):
        raise InputError(f"period_px must be a number >= 2, got {period_px!r}")
    if not (math.isfinite(float(min_ratio)) and 0 <= min_ratio <= 1):
        raise InputError(f"min_ratio must be in [0, 1], got {min_ratio!r}")
    if int(min_triples) != min_triples or min_triples < 1:
        raise InputError(f"min_triples must be a whole number >= 1, got {min_triples!r}")
    o = np.lexsort((c, r))
    return _measure_duty(r[o], c[o], p[o], None if st is None else st[o], per,
                         float(min_ratio), int(min_triples))


def frame_stripe_duty(frame, silhouette=None, *, period_px: float = STRENGTH_WINDOW_PX,
                      threshold: float = EDGE_THRESHOLD) -> float:
    """Bright share of the stripe period of one frame: :func:`stripe_duty` of its edge pixels
    (:func:`edge_pixels` without the plateau fit) inside ``silhouette``.

    Meant for the background frame (the empty scene: a wall and a floor that hold the whole
    pattern), once per capture: a small subject's frame may hold too few triples (320×240
    ``walk``: 60–100, below the 150 that :func:`stripe_duty` asks for, and there
    :func:`detect_vlines` falls back to 0.5). The simulator's backgrounds (320×240, 640×480)
    give the screen's share within 0.01.

    Parameters
    ----------
    frame : ndarray (H, W), uint8, uint16 or float
    silhouette : ndarray (H, W) bool, optional
        Where to look; None: the whole frame.
    period_px : float, keyword-only
        Stripe period, pixels (default 16).
    threshold : float, keyword-only
        Least edge strength, DN per pixel (default 3).

    Returns
    -------
    float
        In 0.05–0.95; NaN where the frame holds too few triples.

    Raises
    ------
    InputError
        A bad frame, a silhouette of another size, bad parameters.
    """
    r, c, p, st = edge_pixels(frame, silhouette=silhouette, period_px=period_px,
                              threshold=threshold, plateau_fit=False)
    if silhouette is not None and len(r):
        m = check_mask(silhouette, "silhouette", np.shape(frame)[:2])
        k = m[r, np.clip(np.rint(c).astype(np.int64), 0, m.shape[1] - 1)]
        r, c, p, st = r[k], c[k], p[k], st[k]
    return stripe_duty(r, c, p, st, period_px=period_px)


def _measure_duty(r, c, p, st, period_px, min_ratio=DUTY_MIN_RATIO,
                  min_triples=DUTY_MIN_TRIPLES) -> float:
    """:func:`stripe_duty` of pixels sorted by row, then column (NaN: too few triples)."""
    if len(r) < 3:
        return float("nan")
    g = np.diff(c)
    alt = (r[1:] == r[:-1]) & (p[1:] != p[:-1])
    gl, gr = g[:-1], g[1:]
    ok = alt[:-1] & alt[1:]
    tot = gl + gr
    ok &= (tot >= 0.8 * period_px) & (tot <= 1.25 * period_px)
    if st is not None and min_ratio > 0:
        a, b, d = st[:-2], st[1:-1], st[2:]
        ok &= np.minimum(np.minimum(a, b), d) >= min_ratio * np.maximum(np.maximum(a, b), d)
    if int(ok.sum()) < min_triples:
        return float("nan")
    bright = np.where(p[1:-1] > 0, gr, gl)[ok]
    return float(np.clip(np.median(bright / tot[ok]), 0.05, 0.95))


def _check_duty(stripe_duty) -> float | None:
    """A given bright share checked (None: to be measured)."""
    if stripe_duty is None:
        return None
    try:
        v = float(stripe_duty)
    except (TypeError, ValueError):
        v = float("nan")
    if not (math.isfinite(v) and 0.05 <= v <= 0.95):
        raise InputError(f"stripe_duty must be a number in [0.05, 0.95] or None, "
                         f"got {stripe_duty!r}")
    return v


def _duty_of(duty, r, c, p, st, period_px) -> float:
    """The given bright share, else the one measured from the pixels (row-major), else
    :data:`DEFAULT_DUTY`."""
    if duty is not None:
        return duty
    d = _measure_duty(r, c, p, st, float(period_px))
    return DEFAULT_DUTY if not math.isfinite(d) else d


def _gap_scale(pl, pr, duty):
    """Factor that takes the spacing of row neighbours of polarities ``pl`` (left) and ``pr``
    (right) to the spacing it would have between stripes of equal width: a bright stripe
    (+1 then −1) of ``duty`` periods and a dark one of 1 − ``duty`` periods both become half a
    period; neighbours of one polarity are left as they are."""
    return np.where(pl == pr, 1.0, np.where(pl > 0, 0.5 / duty, 0.5 / (1.0 - duty)))


def _pattern_args(min_pattern_support, period_px, pattern_tol, pattern_ratio, pattern_max_gap):
    """Checked parameters of the pattern-support filter (None: off)."""
    v, per, tol = float(min_pattern_support), float(period_px), float(pattern_tol)
    q, g = float(pattern_ratio), float(pattern_max_gap)
    if not (math.isfinite(v) and 0 <= v <= 1):
        raise InputError(f"min_pattern_support must be in [0, 1], got {min_pattern_support!r}")
    if not (math.isfinite(per) and per >= 2):
        raise InputError(f"period_px must be a number >= 2, got {period_px!r}")
    if not (math.isfinite(tol) and 0 < tol < 0.5):
        raise InputError(f"pattern_tol must be in (0, 0.5), got {pattern_tol!r}")
    if not (math.isfinite(q) and 0 < q <= 1):
        raise InputError(f"pattern_ratio must be in (0, 1], got {pattern_ratio!r}")
    if not (math.isfinite(g) and g > 0):
        raise InputError(f"pattern_max_gap must be a positive number, got {pattern_max_gap!r}")
    return (v, per, tol, q, g) if v > 0 else None


def pattern_support(vlines: VLines, *, period_px: float = STRENGTH_WINDOW_PX,
                    pattern_tol: float = 0.15, pattern_ratio: float = 0.7,
                    pattern_max_gap: float = 1.0, stripe_duty: float | None = None) -> np.ndarray:
    """Fraction of each segment's pixels that sit in the stripe pattern (the test of
    ``detect_vlines(min_pattern_support=...)``, :func:`_pattern_support`), for segments detected
    with ``min_pattern_support=0`` that are to be kept but marked (e.g. never identified, yet
    seen by the identifier's consistency checks).

    Parameters
    ----------
    vlines : VLines
        All the segments of one frame (the neighbours in each row are read from them).
    period_px, pattern_tol, pattern_ratio, pattern_max_gap : keyword-only
        See :func:`link_edges` (defaults 16 px, 0.15, 0.7, 1).
    stripe_duty : float, optional, keyword-only
        Bright share of the period; None (the default): :func:`stripe_duty` of the segments'
        pixels (without the strength test), 0.5 if they hold too few triples.

    Returns
    -------
    ndarray (S,) float64
        In [0, 1]; ``detect_vlines`` drops the segments below ``min_pattern_support`` (0.2).

    Raises
    ------
    InputError
        Bad parameters.
    """
    pat = _pattern_args(1.0, period_px, pattern_tol, pattern_ratio, pattern_max_gap)
    duty = _check_duty(stripe_duty)
    if vlines.n_segments == 0:
        return np.zeros(0, np.float64)
    r = np.asarray(vlines.row, np.int64)
    c = np.asarray(vlines.col_px, np.float64)
    p = np.asarray(vlines.polarity, np.int8)[vlines.segment_of_pixel]
    if duty is None:
        o = np.lexsort((c, r))
        duty = _duty_of(None, r[o], c[o], p[o], None, pat[1])
    return _pattern_support(r, c, p, vlines.segment_of_pixel, *pat[1:], duty)


def _pattern_support(r, c, p, seg, period_px, tol, ratio, max_gap, duty=0.5):
    """Fraction of each segment's pixels that sit in the stripe pattern (pixels grouped by
    segment, ``seg`` numbered 0..S−1).

    Inside the pattern, dark→bright and bright→dark edges alternate along the row, a bright
    stripe's width (``duty`` periods: a +1 edge, then a −1 one) or a dark stripe's (1 −
    ``duty``: −1, then +1) apart where the surface faces the camera, closer or further apart
    on a slanted surface but in that proportion over a few edges. Each spacing of alternating
    neighbours is first scaled to what it would be between stripes of equal width
    (:func:`_gap_scale`: by 0.5 / ``duty`` across a bright stripe, 0.5 / (1 − ``duty``)
    across a dark one; at duty 0.5 nothing changes). A line pixel is in the pattern when,
    with the line pixels of the same row sorted by column,

    * its left or right neighbour has the other polarity and lies, scaled, (0.5 ± ``tol``) ·
      ``period_px`` away (the stripe's width within ±2 ``tol`` of itself), or
    * it is one of three neighbours in a row with alternating polarity whose two scaled
      spacings differ by less than the factor ``ratio`` (smaller / larger) and are at most
      ``max_gap`` · ``period_px``: the pattern compressed or stretched by the surface's slant,
      and the last edges before the pattern ends.

    (With the half-period spacing of equal stripes, the screen of bright share 0.25 on the
    simulator's objects kept 0.25 of the true edge pixels, 0.95 without the filter.)

    The subject's outline, an occluding contour (the pattern's phase jumps there: the spacing
    to the neighbour on one side is not that of the pattern) and the border of a cast shadow
    (no pattern beyond it) fail both over most of their length. The test reads only the line
    pixels and the period, and is the same in the mirror image.
    """
    n = len(r)
    o = np.lexsort((c, r))
    rs, cs, ps = r[o], c[o], p[o]
    g = np.diff(cs) * _gap_scale(ps[:-1], ps[1:], duty)
    alt = (rs[1:] == rs[:-1]) & (ps[1:] != ps[:-1])  # neighbours in the row, other polarity
    ok = np.zeros(n, bool)
    half = alt & (np.abs(g - 0.5 * period_px) < tol * period_px)
    ok[:-1] |= half
    ok[1:] |= half
    if n >= 3:
        g0, g1 = g[:-1], g[1:]
        lo, hi = np.minimum(g0, g1), np.maximum(g0, g1)
        even = alt[:-1] & alt[1:] & (lo >= ratio * hi) & (hi <= max_gap * period_px)
        ok[:-2] |= even
        ok[1:-1] |= even
        ok[2:] |= even
    n_seg = int(seg.max()) + 1 if n else 0
    out = np.zeros(n, bool)
    out[o] = ok
    return np.bincount(seg, weights=out, minlength=n_seg) / \
        np.maximum(np.bincount(seg, minlength=n_seg), 1)


def _link(r, c, p, st, ins, bnd, H, link_px, start_link_px, max_slope, max_gap_rows,
          band_gap_rows, max_strength_ratio, min_length_px, split=None, weak=None,
          pattern=None) -> VLines:
    """Link edge pixels sorted by row, then column (see :func:`link_edges`).

    ``split``: the :func:`_split_kernel` arguments and ``min_piece_px`` (None: no split);
    ``weak``: (min_relative_strength, strength_window_px) or None; ``pattern``:
    (min_pattern_support, period_px, pattern_tol, pattern_ratio, pattern_max_gap, stripe_duty)
    or None (:func:`_pattern_support`).
    """
    if len(r) == 0:
        return VLines.empty()
    row_start = np.searchsorted(r, np.arange(H + 1)).astype(np.int64)

    # Linking
    seg, n_seg = _link_kernel(r, c, p, st, row_start, ins, bnd, H, float(link_px),
                              float(start_link_px), int(max_gap_rows), int(band_gap_rows),
                              float(max_strength_ratio), float(max_slope))

    # Group by segment (a stable sort keeps each segment's rows increasing).
    order = np.argsort(seg, kind="stable")
    seg, r, c, p, st = seg[order], r[order], c[order], p[order], st[order]
    long_ = (np.bincount(seg) >= int(min_length_px))[seg]
    if split is not None:
        # Split where the segment runs off a stripe edge (see :func:`_split_kernel`).
        seg = _split_kernel(r, c, st, seg, split[0], bnd, *split[1:-1])
    # Minimum length: of a linked segment, and of a piece of a long one that was split.
    cnt = np.bincount(seg)
    good = cnt >= int(min_length_px)
    if split is not None:
        good |= (cnt >= split[-1]) & (np.bincount(seg, weights=long_) > 0)
    if weak is not None and len(seg):
        # Weak segments amid strong stripe edges: shadow borders, texture, outline pieces.
        good &= _relative_strength(r, c, st, seg, ins.shape, weak[1]) >= weak[0]
    sel = good[seg]
    seg, r, c, p = (np.cumsum(good) - 1)[seg[sel]], r[sel], c[sel], p[sel]
    if pattern is not None and len(seg):
        # Segments outside the stripe pattern: outlines, occluding contours, shadow borders.
        good = _pattern_support(r, c, p, seg, *pattern[1:]) >= pattern[0]
        sel = good[seg]
        seg, r, c, p = (np.cumsum(good) - 1)[seg[sel]], r[sel], c[sel], p[sel]
    if split is not None and len(seg):
        # Pieces of a split segment start later: order the segments by first pixel again.
        first = np.r_[0, np.flatnonzero(np.diff(seg)) + 1]
        rank = np.empty(len(first), np.int64)
        rank[np.lexsort((c[first], r[first]))] = np.arange(len(first))
        order = np.argsort(rank[seg], kind="stable")
        seg, r, c, p = rank[seg][order], r[order], c[order], p[order]
    n = int(good.sum())
    start = np.zeros(n + 1, np.int64)
    start[1:] = np.cumsum(np.bincount(seg, minlength=n))
    pol = p[start[:-1]] if n else np.zeros(0, np.int8)
    return VLines(row=r.astype(np.int32), col_px=c, start=start, polarity=pol.astype(np.int8))

def detect_vlines(frame, silhouette=None, *, hline: HLine | None = None, threshold: float = EDGE_THRESHOLD,
                  subpixel: str = "gaussian", link_px: float = 1.0, start_link_px: float = 1.5,
                  max_slope: float = 3.0, max_gap_rows: int = 1, band_gap_rows: int | None = None,
                  max_strength_ratio: float = 2.5, min_length_px: int = 8,
                  band_height_px: float = HEIGHT_PX, split: bool = True,
                  split_window_rows: int = 6, split_min_window_rows: int = 3,
                  max_kink: float = 0.3, max_jump_px: float = 0.4, split_noise_z: float = 2.0,
                  max_strength_step: float = 0.0, outline_px: float = 0.0,
                  min_piece_px: int = 3, min_relative_strength: float = 0.2,
                  strength_window_px: int = STRENGTH_WINDOW_PX, normalize: bool = True,
                  period_px: float | None = None, envelope_guard: float = 0.25,
                  envelope_guard_rule: str = "all",
                  min_pattern_support: float = 0.2, pattern_tol: float = 0.15,
                  pattern_ratio: float = 0.7, pattern_max_gap: float = 1.0,
                  crowded_gap: float = 0.3125, crowded_max_px: int | None = None,
                  plateau_fit: bool = True, plateau_min_slope: float = PLATEAU_MIN_SLOPE,
                  plateau_z: float = 1.5, plateau_samples: int = 3,
                  plateau_max_move_px: float = 1.5,
                  plateau_min_sigma_px: float = 0.9,
                  plateau_margin_px: float = 2.0,
                  stripe_duty: float | None = None) -> VLines:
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
    threshold, subpixel, normalize, envelope_guard, envelope_guard_rule : keyword-only
        See :func:`edge_pixels` (defaults 3 DN/px, ``"gaussian"``, True, 0.25, ``"all"``).
    plateau_fit, plateau_min_slope, plateau_z, plateau_samples, plateau_max_move_px, \
plateau_min_sigma_px, plateau_margin_px : keyword-only
        See :func:`edge_pixels` (defaults True, 0.05, 1.5, 3, 1.5 px, 0.9 px, 2 px); the
        plateau ends a bright stripe's width (``stripe_duty`` · ``period_px``) out.
    period_px : float, optional, keyword-only
        Stripe period of the envelopes (:func:`stripe_envelopes`), pixels; None (the default):
        ``strength_window_px``, which is one stripe period too (the pipeline sets it from the
        measured period). It is also the period of the pattern-support filter.
    link_px, start_link_px, max_slope, max_gap_rows, band_gap_rows, max_strength_ratio, \
min_length_px, split, split_window_rows, split_min_window_rows, max_kink, max_jump_px, \
split_noise_z, max_strength_step, outline_px, min_piece_px, min_relative_strength, \
strength_window_px, min_pattern_support, pattern_tol, pattern_ratio, pattern_max_gap, \
crowded_gap, crowded_max_px : keyword-only
        See :func:`link_edges`.
    stripe_duty : float, optional, keyword-only
        Bright share of the stripe period (the plateau's reach, the pattern test, the
        crowded-segment filter); None (the default): measured by :func:`stripe_duty`, from the
        edge pixels before the plateau fit for the one (as :func:`edge_pixels` does) and after
        it for the others (as :func:`link_edges` does), 0.5 where too few triples.
    band_height_px : float, keyword-only
        Height of the band around ``hline``, pixels (default 7.5); ``band_gap_rows`` None
        (the default) is :func:`irdepth.hline.band_gap_px` of it (12 at 7.5 px).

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
    >>> img[:, 24:32] = 200                      # one bright stripe, half a period wide
    >>> v = detect_vlines(img)
    >>> v.n_segments, v.polarity.tolist()
    (2, [1, -1])
    >>> [round(float(np.median(v.segment(s)[1])), 2) for s in range(2)]
    [23.5, 31.5]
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
    if band_gap_rows is None:
        band_gap_rows = band_gap_px(band_height_px)
    _check_link_params(link_px, start_link_px, max_slope, max_gap_rows, band_gap_rows,
                       min_length_px)
    # Edge pixels inside the silhouette, already in row-major order.
    sp = _split_args(ins, split, split_window_rows, split_min_window_rows, max_kink,
                     max_jump_px, split_noise_z, max_strength_step, outline_px, min_piece_px)
    weak = _weak_args(min_relative_strength, strength_window_px)
    guard = _check_guard(envelope_guard)
    any_rule = _check_guard_rule(envelope_guard_rule)
    per = float(strength_window_px if period_px is None else period_px)
    if not (math.isfinite(per) and per >= 2):
        raise InputError(f"period_px must be a number >= 2, got {period_px!r}")
    pat = _pattern_args(min_pattern_support, per, pattern_tol, pattern_ratio, pattern_max_gap)
    crowd = _crowded_args(crowded_gap, crowded_max_px, per, H)
    plat = _plateau_args(plateau_fit, plateau_min_slope, plateau_z, plateau_samples,
                         plateau_max_move_px, plateau_min_sigma_px, plateau_margin_px)
    duty = _check_duty(stripe_duty)
    if normalize or plat is not None:
        sm = cv2.filter2D(img, cv2.CV_32F, _ROWS_121, borderType=cv2.BORDER_REPLICATE)
        E, D, span = _envelopes(sm, ins, per)
    else:
        E = D = span = np.zeros((1, 1), np.float32)
    r, c, p, st = _edge_kernel(img, np.float32(threshold), subpixel == "gaussian", ins, E, D,
                               span, bool(normalize), np.float32(guard),
                               np.float32(ENVELOPE_FLOOR_DN), any_rule)
    if plat is not None and len(r):
        # Step 3b; a pixel whose new column rounds outside the silhouette is dropped, as
        # link_edges drops it.
        reach = _duty_of(duty, r, c, p, st, per) * per
        c, keep = _plateau_fit(sm, D, ins, r, c, p, st, np.ones(len(r), np.bool_), reach, plat,
                               subpixel == "gaussian")
        keep &= ins[r, np.clip(np.rint(c).astype(np.int64), 0, W - 1)] > 0
        r, c, p, st = _row_major(r[keep], c[keep], p[keep], st[keep])
    st = st.astype(np.float64)
    if (pat is not None or crowd[1] > 0) and duty is None:
        duty = _duty_of(None, r, c, p, st, per)
    vl = _link(r, c, p, st, ins, band, H, link_px, start_link_px,
               max_slope, max_gap_rows, band_gap_rows, max_strength_ratio, min_length_px,
               split=sp, weak=weak, pattern=None if pat is None else pat + (duty,))
    return drop_crowded(vl, max_gap_px=crowd[0], max_length_px=crowd[1],
                        stripe_duty=DEFAULT_DUTY if duty is None else duty)


# ----------------------------------------------------------------------------------------------
# Crowded short segments (phase jumps of the pattern at occluding contours)
# ----------------------------------------------------------------------------------------------

def crowding_px(vlines: VLines, *, stripe_duty: float = DEFAULT_DUTY) -> np.ndarray:
    """Median, over each segment's pixels, of the column distance to the nearest pixel of
    another segment in the same row, on either side (inf for a segment alone in its rows),
    each distance scaled to what it would be between stripes of equal width
    (:func:`_gap_scale`: across a bright stripe, +1 then −1, by 0.5 / ``stripe_duty``, across
    a dark one by 0.5 / (1 − ``stripe_duty``); at 0.5, the default, the distances as they are).

    Inside the stripe pattern the nearest edge is about a stripe's width away — half a period,
    so scaled — (closer on a surface slanted to the camera, but then on both sides alike). Where an occluding contour
    cuts the pattern, its phase jumps: the contour is a vertical edge too, and the runs of
    stripe and gap next to it are cut short, so that an edge lies much closer to the contour
    than the pattern's spacing. The figure is the same in the mirror image.

    Parameters
    ----------
    vlines : VLines
    stripe_duty : float, keyword-only
        Bright share of the stripe period (default 0.5).

    Returns
    -------
    ndarray (S,) float64
        Pixels.
    """
    duty = _check_duty(stripe_duty)
    S = vlines.n_segments
    if S == 0:
        return np.zeros(0)
    r = np.asarray(vlines.row, np.int64)
    c = np.asarray(vlines.col_px, np.float64)
    o = np.lexsort((c, r))
    rs, cs = r[o], c[o]
    d = np.diff(cs)
    if duty != 0.5:
        ps = np.asarray(vlines.polarity, np.int8)[vlines.segment_of_pixel][o]
        d = d * _gap_scale(ps[:-1], ps[1:], duty)
    gap = np.where(rs[1:] == rs[:-1], d, np.inf)
    near = np.empty(len(r))
    near[o] = np.minimum(np.r_[np.inf, gap], np.r_[gap, np.inf])
    seg = vlines.segment_of_pixel
    order = np.lexsort((near, seg))                 # by segment, then distance
    n = vlines.length
    mid_lo = vlines.start[:-1] + (n - 1) // 2
    mid_hi = vlines.start[:-1] + n // 2
    v = near[order]
    return 0.5 * (v[mid_lo] + v[mid_hi])


def _crowded_args(crowded_gap, crowded_max_px, period_px, height_px) -> tuple[float, int]:
    """Checked parameters of the crowded-segment filter: (gap in pixels, rows)."""
    g = float(crowded_gap)
    if not (math.isfinite(g) and g >= 0):
        raise InputError(f"crowded_gap must be a number >= 0, got {crowded_gap!r}")
    if crowded_max_px is None:
        crowded_max_px = int(round(height_px / 24))
    if int(crowded_max_px) != crowded_max_px or crowded_max_px < 0:
        raise InputError(f"crowded_max_px must be a whole number >= 0, got {crowded_max_px!r}")
    return g * float(period_px), int(crowded_max_px)


def drop_crowded(vlines: VLines, *, max_gap_px: float, max_length_px: int,
                 stripe_duty: float = DEFAULT_DUTY) -> VLines:
    """The segments less ``max_length_px`` rows long whose :func:`crowding_px` (with
    ``stripe_duty``, default 0.5) is below ``max_gap_px`` removed (see :func:`detect_vlines`,
    ``crowded_gap``)."""
    S = vlines.n_segments
    if S == 0 or max_length_px <= 0:
        return vlines
    drop = (vlines.length < int(max_length_px)) & \
        (crowding_px(vlines, stripe_duty=stripe_duty) < float(max_gap_px))
    if not drop.any():
        return vlines
    keep = ~drop
    pix = keep[vlines.segment_of_pixel]
    start = np.zeros(int(keep.sum()) + 1, np.int64)
    start[1:] = np.cumsum(vlines.length[keep])
    return VLines(row=vlines.row[pix], col_px=vlines.col_px[pix], start=start,
                  polarity=vlines.polarity[keep])
