"""The VIS foreground silhouette without the subject's cast shadow (paper Section IV, step 2).

Background differencing in the colour frame finds the subject *and* its cast shadow on the wall
and floor (the paper's Fig. 7): both differ from the empty scene. The paper's text for its fix is
lost; this module builds what METHOD.md asks for, in four stages:

1. **Background model** (:func:`vis_background`): the per-pixel median of the background frames
   (robust to a frame with a passer-by or the laser, which the VIS camera does not see anyway)
   and one noise level σ for the whole image.
2. **Differencing**: a pixel has changed where ‖I − E‖ exceeds a few σ; a median filter removes
   isolated noise pixels.
3. **Photometric shadow model**, in the manner of Horprasert, Harwood & Davis (1999): write the
   colour I as a scaled background colour plus a residual, I = a·E + r. The brightness
   distortion a = (I·E)/(E·E) is how much darker or brighter the pixel is; the chromaticity
   distortion CD = ‖I − a·E‖ is how much its colour left the background's colour line. A shadow
   keeps the chromaticity and lowers the brightness: CD small and a in
   [shadow_min_brightness, shadow_max_brightness]. Such pixels are shadow *candidates*.
4. **IR confirmation**: dark or grey clothing also darkens the background without changing its
   chromaticity much, so the photometric test alone eats dark trousers (on the simulated walk
   it keeps only 60 % of the subject). The projected V-lines
   (:func:`irdepth.project.project_lines_to_vis`) lie on the subject and never on its cast
   shadow, which is on the background, where the IR stage finds no V-line of the subject. The
   *IR support* is the band the lines span — closed across the gaps between neighbouring lines
   and across a line's drop-outs — reaching sideways past the outermost lines by up to a line
   spacing for as long as the colour stays that of the line's end pixel (a shadow touching the
   subject has the background's colour, not the subject's). A shadow candidate inside the
   support is foreground; one outside is removed. Only vertical runs of samples count as
   evidence, so a laser line drawn across the background is none.

Small regions are then removed and small holes (or holes that hold projected depth) are filled.
What is left of the shadow is where it touches the subject in the subject's own colour (dark
shoes on a dark floor), and what is lost of the subject is clothing of the shadow's colour
beyond the reach of the lines (a limb that no line crosses).

Everything here is a pure function on arrays; the recording reader supplies the frames.
"""
from __future__ import annotations

from dataclasses import dataclass

import math

import cv2
import numba
import numpy as np

from irdepth.errors import InputError
from irdepth.project import line_spacing_px
from irdepth.silhouette import frame_median

__all__ = ["VisBackground", "vis_background", "adapt_to_sequence", "vis_silhouette", "ir_support",
           "grow_support_rows"]


@dataclass(frozen=True)
class VisBackground:
    """The empty scene as the VIS camera sees it."""

    mean_rgb: np.ndarray
    """(H, W, 3) float32, the per-pixel median of the background frames, digital numbers (DN)."""
    noise_dn: float
    """σ of one colour channel's noise in one frame, DN (the same for the whole image)."""
    n_frames: int = 1
    """Number of background frames the model was made from."""
    allowance_dn: np.ndarray | None = None
    """(H, W) float32 or None: a per-pixel addition to the change threshold, DN, where a lossy
    codec alters the static scene in the sequence (:func:`adapt_to_sequence`); None: none."""
    lossy: bool = False
    """The sequence was found lossily compressed (:func:`adapt_to_sequence`): the colour of a
    pixel next to the subject may be the subject's, bled across by chroma subsampling."""

    @property
    def shape(self) -> tuple[int, int]:
        return self.mean_rgb.shape[:2]


def vis_background(frames: np.ndarray, *, noise_floor_dn: float = 1.0,
                   default_noise_dn: float = 2.0) -> VisBackground:
    """Background model from frames of the empty scene.

    Parameters
    ----------
    frames : ndarray (B, H, W, 3) or (H, W, 3), uint8 (or any real dtype), RGB
        Frames of the empty scene (``Recording.background_vis()``).
    noise_floor_dn : float, default 1.0
        Smallest σ the model will use, DN; keeps the thresholds sane on noise-free frames.
    default_noise_dn : float, default 2.0
        σ assumed when a single frame gives no estimate of the noise, DN.

    Returns
    -------
    VisBackground
        Median image and σ. σ comes from the spread of the frames about their median, scaled
        so that it estimates one frame's σ (the median absolute deviation times 1.4826, times
        √(B / (B − 1)) for the median's own share of the spread).

    Raises
    ------
    InputError
        If the frames are not (B, H, W, 3) or (H, W, 3), or there is none.
    """
    f = np.asarray(frames)
    if f.ndim == 3:
        f = f[None]
    if f.ndim != 4 or f.shape[-1] != 3 or f.shape[0] < 1:
        raise InputError(f"vis_background: frames must be (B, H, W, 3) RGB with B ≥ 1, got "
                         f"shape {np.asarray(frames).shape}")
    f = f.astype(np.float32)
    b = f.shape[0]
    med = frame_median(f) if b > 1 else f[0]
    if b > 1:
        dev = np.abs(f - med[None])
        sigma = 1.4826 * float(np.median(dev)) * np.sqrt(b / (b - 1.0))
        if sigma == 0.0:  # over half the deviations are exactly 0 (quantised, quiet frames)
            sigma = float(np.sqrt(np.mean(dev * dev)) * np.sqrt(b / (b - 1.0)))
    else:
        sigma = default_noise_dn
    return VisBackground(mean_rgb=np.ascontiguousarray(med, np.float32),
                         noise_dn=max(float(sigma), noise_floor_dn), n_frames=int(b))


def _clipped_mean_rms(d: np.ndarray, clip_dn: float) -> tuple[float, float]:
    """Mean of ``d`` about its median within ± clip_dn, and the RMS about that mean there."""
    d = d.ravel()
    med = float(np.median(d))
    v = d[np.abs(d - med) <= clip_dn]
    if len(v) == 0:
        return med, float("nan")
    mu = float(v.mean())
    return mu, float(np.sqrt(np.mean((v - mu) ** 2)))


def adapt_to_sequence(model: VisBackground, frames, *, min_offset_dn: float = 0.5,
                      lossy_ratio: float = 1.25, clip_sigmas: float = 4.0,
                      edge_px: int = 5, min_edge_dn: float = 16.0,
                      allowance_factor: float = 2.0, max_allowance_frac: float = 0.25
                      ) -> VisBackground:
    """The background model as a lossily compressed sequence shows the empty scene.

    A recording may store its background frames losslessly and its sequence as lossy video
    (RECORDING.md allows ``vis.mp4``). The codec then shifts the levels (MPEG-4 part 2 through
    OpenCV: −2 to −3 DN per channel), adds noise, and alters the pixels near the background's
    own edges in every frame (ringing and chroma subsampling; up to 30 DN at a bookcase's
    shelves), so the empty scene of the sequence is not the background frames' and plain
    differencing finds "foreground" along every edge of the room. Measured on a few frames of
    the sequence, with the subject in them (every statistic is robust to it as long as it
    covers well under half of the pixels, or of a pixel's frames):

    * the per-channel **offset**: the mean of I − E about its median within ±``clip_sigmas``·σ;
    * the **noise**: the RMS of I − E − offset there, against what a lossless sequence gives,
      σ·√(1 + π / (2B)) for a median of B background frames;
    * the **edge allowance**: per pixel, the median over the frames of ‖I − E − offset‖ minus
      its median on flat pixels, times ``allowance_factor``, on pixels whose background has a
      local range (over ``edge_px`` × ``edge_px``, the largest channel's) of at least
      ``min_edge_dn``, and at most ``max_allowance_frac`` of that range (a subject standing still
      in front of a flat wall gets none, one in front of an edge at most a quarter of its
      contrast).

    When the offset is below ``min_offset_dn`` in every channel and the noise within
    ``lossy_ratio`` times the lossless figure, the sequence is taken as lossless and the model
    is returned unchanged.

    Parameters
    ----------
    model : VisBackground
        :func:`vis_background` of the background frames.
    frames : ndarray (N, H, W, 3) or sequence of (H, W, 3), RGB
        A few frames of the sequence (N ≥ 1; 3 or more for the edge allowance; spread over the
        capture, so that a moving subject leaves each pixel free in most of them).
    min_offset_dn, lossy_ratio : float, keyword-only
        The test for a lossless sequence (defaults 0.5 DN, 1.25).
    clip_sigmas : float, keyword-only
        Half-width of the window about the median, in σ (at least 1.5 DN), default 4.
    edge_px, min_edge_dn, allowance_factor, max_allowance_frac : keyword-only
        The edge allowance, defaults 5 px, 16 DN, 2, 0.25.

    Returns
    -------
    VisBackground
        ``mean_rgb`` + offset, ``noise_dn`` scaled by the measured over the lossless noise (never
        down), ``allowance_dn`` (H, W) float32 (None with fewer than 3 frames), ``lossy`` True.

    Raises
    ------
    InputError
        Frames of a shape other than the model's.
    """
    f = np.asarray(frames if isinstance(frames, np.ndarray) else list(frames))
    if f.ndim == 3:
        f = f[None]
    if f.ndim != 4 or f.shape[1:] != model.shape + (3,) or f.shape[0] < 1:
        raise InputError(f"adapt_to_sequence: frames of shape {f.shape} do not match the background "
                         f"model's (N, {model.shape[0]}, {model.shape[1]}, 3)")
    E = model.mean_rgb
    D = f.astype(np.float32) - E[None]
    clip = clip_sigmas * max(model.noise_dn, 1.5)
    stats = [_clipped_mean_rms(D[..., c], clip) for c in range(3)]
    offset = np.array([s[0] for s in stats], np.float32)
    rms = float(np.nanmean([s[1] for s in stats]))
    expected = model.noise_dn * math.sqrt(1.0 + (math.pi / (2.0 * model.n_frames) if model.n_frames > 1 else 1.0))
    if np.all(np.abs(offset) < float(min_offset_dn)) and not rms > float(lossy_ratio) * expected:
        return model
    sigma = model.noise_dn * max(1.0, rms / expected) if math.isfinite(rms) else model.noise_dn
    Ea = np.ascontiguousarray(E + offset[None, None, :], np.float32)
    allowance = None
    if f.shape[0] >= 3:
        M = frame_median(np.linalg.norm(D - offset[None, None, None, :], axis=3))
        k = np.ones((int(edge_px), int(edge_px)), np.uint8)
        R = (cv2.dilate(E, k) - cv2.erode(E, k)).max(axis=2)
        flat = R < float(min_edge_dn)
        m_flat = float(np.median(M[flat])) if flat.any() else 0.0
        allowance = float(allowance_factor) * np.maximum(M - m_flat, 0.0)
        allowance = np.minimum(allowance, float(max_allowance_frac) * R)
        allowance[flat] = 0.0
        allowance = np.ascontiguousarray(allowance, np.float32)
    return VisBackground(mean_rgb=Ea, noise_dn=float(sigma), n_frames=model.n_frames,
                         allowance_dn=allowance, lossy=True)


def ir_support(sparse_depth_m: np.ndarray, *, gap_px: float, margin_px: float,
               vertical_margin_px: float | None = None,
               vertical_gap_px: float | None = None, vertical_width_px: int = 3) -> np.ndarray:
    """Pixels near the projected IR evidence: lines closed across their gaps, plus a margin.

    Parameters
    ----------
    sparse_depth_m : ndarray (H, W)
        Projected depth, 0 = no sample.
    gap_px : float
        Horizontal gaps up to this width between samples of one row are closed.
    margin_px : float
        The closed band is widened by this much to the left and right.
    vertical_margin_px : float, optional
        … and by this much up and down; default ``margin_px``. The lines run vertically to the
        subject's top and bottom, so little is needed there.
    vertical_gap_px : float, optional
        Vertical gaps up to this height are closed too (missing rows of a line); default
        ``gap_px``.
    vertical_width_px : int, default 3
        Width of the vertical closing's structuring element, so that it bridges the gap of a
        slanted line too.

    Returns
    -------
    ndarray (H, W) bool
    """
    has = (np.asarray(sparse_depth_m) > 0).astype(np.uint8)
    g = max(int(round(gap_px)), 1)
    gv = max(int(round(gap_px if vertical_gap_px is None else vertical_gap_px)), 1)
    # Closing: a horizontal structuring element fills gaps between neighbouring lines, a
    # vertical one the drop-outs along a line.
    sup = cv2.morphologyEx(has, cv2.MORPH_CLOSE, np.ones((1, g + 1), np.uint8))
    sup = cv2.morphologyEx(sup, cv2.MORPH_CLOSE, np.ones((gv + 1, max(int(vertical_width_px), 1)),
                                                         np.uint8))
    mh = max(int(round(margin_px)), 0)
    mv = max(int(round(margin_px if vertical_margin_px is None else vertical_margin_px)), 0)
    if mh or mv:
        ellipse = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * mh + 1, 2 * mv + 1))
        sup = cv2.dilate(sup, ellipse)
    return sup.astype(bool)


@numba.njit(cache=True, nogil=True)
def _grow_rows_kernel(band, rgb, max_px, abs_tol, rel_tol, min_ratio, max_d2):
    """Extend each row run of ``band`` outwards while the colour stays on the run end's
    colour line (chromaticity distortion ≤ abs_tol + rel_tol·‖I‖, brightness ratio ≥ min_ratio
    and ≤ 1 / min_ratio)."""
    h, w = band.shape
    out = band.copy()
    for i in range(h):
        j = 0
        while j < w:
            if band[i, j] == 0:
                j += 1
                continue
            a = j
            while j < w and band[i, j] != 0:
                j += 1
            b = j - 1
            for side in range(2):
                end = a if side == 0 else b
                step = -1 if side == 0 else 1
                r0 = rgb[i, end, 0]
                g0 = rgb[i, end, 1]
                b0 = rgb[i, end, 2]
                e2 = max(r0 * r0 + g0 * g0 + b0 * b0, 1.0)
                k = end + step
                n = 0
                while 0 <= k < w and n < max_px and band[i, k] == 0:
                    r, g, bb = rgb[i, k, 0], rgb[i, k, 1], rgb[i, k, 2]
                    s = (r * r0 + g * g0 + bb * b0) / e2
                    dr, dg, db = r - s * r0, g - s * g0, bb - s * b0
                    cd2 = dr * dr + dg * dg + db * db
                    lim = abs_tol + rel_tol * np.sqrt(r * r + g * g + bb * bb)
                    d2 = (r - r0) ** 2 + (g - g0) ** 2 + (bb - b0) ** 2
                    if cd2 > lim * lim or s < min_ratio or s * min_ratio > 1.0 or d2 > max_d2:
                        break
                    out[i, k] = 1
                    k += step
                    n += 1
    return out


def grow_support_rows(band: np.ndarray, rgb: np.ndarray, *, max_px: float, abs_tol_dn: float,
                      rel_tol: float, min_ratio: float, max_dist_dn: float) -> np.ndarray:
    """Widen each row run of ``band`` by up to ``max_px`` pixels on either side while the colour
    stays that of the run's end.

    "The same colour" allows for shading: a pixel I continues the run whose end has colour
    I₀ if its chromaticity distortion against I₀, ‖I − s·I₀‖ with s = (I·I₀)/(I₀·I₀), is at
    most ``abs_tol_dn + rel_tol·‖I‖`` and its brightness ratio s lies in
    [min_ratio, 1 / min_ratio]. This is the colour-aware margin of the IR support: the subject
    continues past its outermost line by up to about a line spacing in its own colour, while a
    cast shadow touching it has the colour of the background it darkens.

    Parameters
    ----------
    band : ndarray (H, W) bool
    rgb : ndarray (H, W, 3)
    max_px : float
        Largest widening, pixels.
    abs_tol_dn, rel_tol, min_ratio : float
        The colour test above (DN, unitless, unitless in (0, 1]).

    Returns
    -------
    ndarray (H, W) bool
    """
    out = _grow_rows_kernel(np.ascontiguousarray(band, np.uint8),
                            np.ascontiguousarray(rgb, np.float32), int(round(max_px)),
                            float(abs_tol_dn), float(rel_tol), float(min_ratio),
                            float(max_dist_dn) ** 2)
    return out.astype(bool)


@numba.njit(cache=True, nogil=True)
def _photometric_kernel(img, bg, thr2, a_min, a_max, cd_abs, cd_rel, allow):
    """Per pixel: changed (‖I − E‖² > thr2, or (√thr2 + allow)² where ``allow`` (H, W) is not
    empty) and shadow-like (brightness distortion a = I·E / E·E in [a_min, a_max],
    chromaticity distortion ‖I − a·E‖ ≤ cd_abs (+ allow) + cd_rel·a‖E‖), two (H, W) uint8 masks."""
    h, w = img.shape[0], img.shape[1]
    changed = np.zeros((h, w), np.uint8)
    shadow = np.zeros((h, w), np.uint8)
    has_allow = allow.shape[0] == h and allow.shape[1] == w
    thr = np.sqrt(thr2)
    for i in range(h):
        for j in range(w):
            r, g, b = img[i, j, 0], img[i, j, 1], img[i, j, 2]
            er, eg, eb = bg[i, j, 0], bg[i, j, 1], bg[i, j, 2]
            d2 = (r - er) ** 2 + (g - eg) ** 2 + (b - eb) ** 2
            al = allow[i, j] if has_allow else 0.0
            if has_allow and al > 0.0:
                if d2 <= (thr + al) ** 2:
                    continue
            elif d2 <= thr2:
                continue
            changed[i, j] = 1
            ee = max(er * er + eg * eg + eb * eb, 1.0)
            a = (r * er + g * eg + b * eb) / ee
            if a < a_min or a > a_max:
                continue
            cd2 = (r - a * er) ** 2 + (g - a * eg) ** 2 + (b - a * eb) ** 2
            lim = cd_abs + al + cd_rel * a * np.sqrt(ee)
            if cd2 <= lim * lim:
                shadow[i, j] = 1
    return changed, shadow


def _vertical_evidence(sparse_depth_m, min_rows: int, row_step_px: float = 1.0) -> np.ndarray | None:
    """Samples that are part of a vertical run of at least ``min_rows`` IR rows, (H, W) bool.

    ``row_step_px``: VIS rows between the projections of consecutive IR rows (the VIS camera's
    fy over the IR camera's); a step of 1.5 or more first closes the gaps it leaves, and the
    run is counted in IR rows."""
    if sparse_depth_m is None:
        return None
    has = (np.asarray(sparse_depth_m) > 0).astype(np.uint8)
    step = float(row_step_px)
    if step >= 1.5:  # below that a projected line has few gaps, and the opening bridges them
        g = int(math.ceil(step)) + 1
        has = cv2.morphologyEx(has, cv2.MORPH_CLOSE, np.ones((g, 1), np.uint8))
        min_rows = int(math.ceil(min_rows * step))
    if min_rows > 1:
        has = cv2.morphologyEx(has, cv2.MORPH_OPEN, np.ones((int(min_rows), 1), np.uint8))
    return has.astype(bool)


_LUMA = np.array([0.299, 0.587, 0.114], np.float32)


def _trim_bleed(changed: np.ndarray, I: np.ndarray, E: np.ndarray, px: int, thr_dn: float,
                allowance: np.ndarray | None) -> np.ndarray:
    """``changed`` without the pixels of its border ring (``px`` wide) whose luma is the
    background's (within ``thr_dn`` + allowance): colour bled across by chroma subsampling."""
    inner = cv2.erode(changed.view(np.uint8), np.ones((2 * px + 1, 2 * px + 1), np.uint8)).astype(bool)
    ring = changed & ~inner
    if not ring.any():
        return changed
    dy = np.abs((I - E) @ _LUMA)
    return changed & ~(ring & (dy <= thr_dn))


def _remove_small(mask: np.ndarray, min_px: int) -> np.ndarray:
    n, lab, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    if n <= 1:
        return mask.astype(bool)
    keep = stats[:, cv2.CC_STAT_AREA] >= min_px
    keep[0] = False
    return keep[lab]


def _fill_holes(mask: np.ndarray, max_hole_px: int, evidence: np.ndarray | None) -> np.ndarray:
    """Fill background regions enclosed by the mask that are small or hold IR evidence."""
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    if len(rows) == 0:
        return mask
    # Holes lie inside the mask's bounding box; a region touching the box's edge is not one
    box = (slice(rows[0], rows[-1] + 1), slice(cols[0], cols[-1] + 1))
    out = mask.copy()
    out[box] = _fill_holes_box(mask[box], max_hole_px,
                               None if evidence is None else evidence[box])
    return out


def _fill_holes_box(mask: np.ndarray, max_hole_px: int, evidence: np.ndarray | None) -> np.ndarray:
    inv = (~mask).astype(np.uint8)
    n, lab, stats, _ = cv2.connectedComponentsWithStats(inv, connectivity=4)
    if n <= 1:
        return mask
    h, w = mask.shape
    x, y = stats[:, cv2.CC_STAT_LEFT], stats[:, cv2.CC_STAT_TOP]
    bw, bh = stats[:, cv2.CC_STAT_WIDTH], stats[:, cv2.CC_STAT_HEIGHT]
    touches = (x == 0) | (y == 0) | (x + bw == w) | (y + bh == h)
    fill = ~touches & (stats[:, cv2.CC_STAT_AREA] <= max_hole_px)
    if evidence is not None and evidence.any():
        with_ev = np.bincount(lab[evidence], minlength=n) > 0
        fill |= ~touches & with_ev
    fill[0] = False  # label 0 is the mask itself
    return mask | fill[lab]


def vis_silhouette(rgb: np.ndarray, model: VisBackground, *,
                   sparse_depth_m: np.ndarray | None = None,
                   extra_evidence: np.ndarray | None = None,
                   remove_shadow: bool = True,
                   diff_sigmas: float = 5.0,
                   diff_min_dn: float = 6.0,
                   median_px: int = 3,
                   min_region_frac: float = 5e-4,
                   shadow_min_brightness: float = 0.2,
                   shadow_max_brightness: float = 0.95,
                   chroma_sigmas: float = 2.0,
                   chroma_tol: float = 0.06,
                   support_gap_lines: float = 2.0,
                   support_margin_lines: float = 1.0,
                   support_vmargin_lines: float = 0.1,
                   grow_colour: bool = True,
                   grow_sigmas: float = 4.0,
                   grow_chroma_tol: float = 0.05,
                   grow_min_ratio: float = 0.5,
                   grow_max_dist_dn: float = 20.0,
                   max_hole_frac: float = 2e-4,
                   bleed_px: int = 2, bleed_sigmas: float = 3.0, bleed_min_dn: float = 3.0,
                   evidence_min_rows: int = 3,
                   extra_min_rows: int = 8, evidence_row_step_px: float = 1.0,
                   return_details: bool = False):
    """Foreground silhouette of a VIS frame, the subject's cast shadow removed.

    Parameters
    ----------
    rgb : ndarray (H, W, 3), RGB
        The VIS frame (``Recording.vis_frame(k)``).
    model : VisBackground
        The background model (:func:`vis_background`).
    sparse_depth_m : ndarray (H, W), optional
        The IR depth lines projected into this frame (:func:`irdepth.project.project_lines_to_vis`),
        0 = none. Only points on the IR foreground should be in it (V-lines are clipped to the
        IR silhouette; clip the H-line there too). Without it, every shadow candidate is removed
        (dark clothing with it); with it, shadow candidates near the lines are kept.
    extra_evidence : ndarray (H, W), optional
        More IR evidence of the subject without a trusted depth, non-zero where a pixel of a
        V-line that the IR stage found but could not identify lands (projected at a rough
        depth, e.g. the frame's median line depth: a line is on the subject whatever its
        plane). It joins the evidence of ``sparse_depth_m`` (vertical runs only) for the IR
        support and the hole filling; a limb whose lines were not identified keeps its dark
        clothing.
    remove_shadow : bool, default True
        Apply the shadow model. False gives plain differencing (shadow included).
    diff_sigmas : float, default 5.0
        A pixel has changed where ‖I − E‖ > diff_sigmas · σ (σ the model's per-channel noise).
    diff_min_dn : float, default 6.0
        Lower bound of that threshold, DN.
    median_px : int, default 3
        Aperture of the median filters on the masks (odd; 1 = none).
    min_region_frac : float, default 5e-4
        Connected regions smaller than this fraction of the image are removed.
    shadow_min_brightness, shadow_max_brightness : float, default 0.2, 0.95
        Range of the brightness distortion a = (I·E)/(E·E) that a shadow may have. Darker than
        the lower bound is taken as a dark object, not a shadow.
    chroma_sigmas : float, default 2.0
        A shadow's chromaticity distortion ‖I − a·E‖ may reach chroma_sigmas · σ · √3 (noise;
        the residual of pure noise exceeds it in about 0.3 % of the pixels) …
    chroma_tol : float, default 0.06
        … plus chroma_tol · ‖a·E‖ (a small colour shift of the shadowed light). A scene whose
        shadows take a colour (blue skylight as the only ambient light) needs a larger value;
        the IR confirmation keeps the subject's pixels that a looser test lets through. On the
        simulated walk, chroma_sigmas 4 instead of 2 makes 38 % instead of 8 % of the subject
        shadow candidates.
    support_gap_lines : float, default 2.0
        IR support: gaps between projected lines up to this many typical line spacings
        (:func:`irdepth.project.line_spacing_px`) are bridged, along rows and along columns
        (drop-outs of a line). A wider bridge spans the narrow gap between two legs and keeps
        the cast shadow seen through it. Measured (walk; spill / IoU with the true VIS mask,
        2.5 → 2.0): demo 3 s 0.0200 / 0.975 → 0.0155 / 0.978, 2 s 0.0176 → 0.0168, light on the
        left 0.0182 → 0.0170, objects 0.0024 → 0.0024; coverage within 0.1 point.
    support_margin_lines : float, default 1.0
        The support reaches up to this many line spacings beyond the outermost lines of a row
        (the silhouette extends past its last line by up to one spacing) …
    support_vmargin_lines : float, default 0.1
        … and this many above and below the lines' ends (they run to the subject's top and
        bottom).
    grow_colour : bool, default True
        The sideways reach stops where the colour leaves that of the outermost line's pixel
        (:func:`grow_support_rows`): a cast shadow touching the subject is not reached. False:
        a plain dilation.
    grow_sigmas, grow_chroma_tol, grow_min_ratio, grow_max_dist_dn : float
        The colour test of the reach, default 4.0, 0.05, 0.5, 20.0: chromaticity distortion
        against the end pixel's colour at most grow_sigmas · σ · √3 + grow_chroma_tol · ‖I‖,
        brightness ratio within [grow_min_ratio, 1 / grow_min_ratio], and colour distance at
        most grow_max_dist_dn (DN).
    max_hole_frac : float, default 2e-4
        Enclosed holes smaller than this fraction of the image are filled; larger holes are
        filled only when projected depth lies inside them.
    bleed_px, bleed_sigmas, bleed_min_dn : default 2, 3.0, 3.0
        Only for a lossy sequence (``model.lossy``): changed pixels within ``bleed_px`` of the
        changed region's border whose luma Y = 0.299 R + 0.587 G + 0.114 B differs from the
        background's by at most max(bleed_sigmas · σ, bleed_min_dn) (+ the model's allowance)
        are dropped: the codec stores colour at half resolution, so the subject's colour bleeds
        a pixel or two onto the wall while the luma, at full resolution, stays the wall's. On
        the simulated objects scene as MPEG-4 part 2: a rim of 3.6 % of the subject's area.
    evidence_min_rows : int, default 3
        Only samples in vertical runs at least this long (the V-lines) count as IR evidence;
        an H-line crossing the background, one or two pixels high, does not.
    extra_min_rows : int, default 8
        … and of ``extra_evidence`` only vertical runs at least this long (a short piece
        found at a contour is no stripe edge).
    evidence_row_step_px : float, default 1
        VIS rows between the projections of consecutive IR rows (VIS fy / IR fy): from 1.5
        on (a VIS camera of much finer scale) the projected lines have gaps, which are closed
        first, and the runs above are counted in IR rows.
    return_details : bool, default False
        Also return a dict of the intermediate masks (``changed``; with ``remove_shadow`` also
        ``shadow_candidate``, ``support`` and ``removed``) for inspection and measurement.

    Returns
    -------
    mask : ndarray (H, W) bool
        The foreground silhouette.
    details : dict, only if ``return_details``

    Raises
    ------
    InputError
        If the frame's shape does not match the model or the sparse depth's shape.

    Notes
    -----
    Brightness and chromaticity distortion after Horprasert, Harwood & Davis, "A statistical
    approach for real-time robust background subtraction and shadow detection" (ICCV FRAME-RATE
    workshop, 1999), with one σ for all pixels and channels instead of per-pixel statistics
    (a few background frames do not estimate per-pixel variances well).
    """
    img = np.asarray(rgb)
    if img.ndim != 3 or img.shape[2] != 3 or img.shape[:2] != model.shape:
        raise InputError(f"vis_silhouette: frame of shape {img.shape} does not match the "
                         f"background model's {model.shape + (3,)}")
    if sparse_depth_m is not None and np.shape(sparse_depth_m) != model.shape:
        raise InputError(f"vis_silhouette: sparse_depth_m of shape {np.shape(sparse_depth_m)} "
                         f"does not match the frame's {model.shape}")
    h, w = model.shape
    I = np.ascontiguousarray(img, np.float32)
    E = model.mean_rgb
    sigma = model.noise_dn
    k_med = max(1, int(median_px) | 1)

    # Differencing, and the brightness / chromaticity distortion of every changed pixel
    thr = max(diff_sigmas * sigma, diff_min_dn)
    allow = model.allowance_dn if model.allowance_dn is not None else np.zeros((0, 0), np.float32)
    changed, cand = _photometric_kernel(I, E, thr * thr, float(shadow_min_brightness),
                                        float(shadow_max_brightness),
                                        chroma_sigmas * sigma * np.sqrt(3.0), float(chroma_tol),
                                        np.ascontiguousarray(allow, np.float32))
    if k_med > 1:
        changed = cv2.medianBlur(changed, k_med)
    changed = changed.astype(bool)
    if model.lossy and int(bleed_px) > 0:
        changed = _trim_bleed(changed, I, E, int(bleed_px),
                              max(bleed_sigmas * sigma, bleed_min_dn), model.allowance_dn)

    details: dict = {"changed": changed}
    mask = changed
    # IR evidence: the V-lines only, vertical runs of at least evidence_min_rows samples. A
    # laser line drawn across the background (a one-pixel-high horizontal streak) is none.
    if not (math.isfinite(float(evidence_row_step_px)) and evidence_row_step_px > 0):
        raise InputError(f"evidence_row_step_px must be a positive number, got {evidence_row_step_px!r}")
    evidence = _vertical_evidence(sparse_depth_m, evidence_min_rows, evidence_row_step_px)
    if extra_evidence is not None:
        if np.shape(extra_evidence) != model.shape:
            raise InputError(f"vis_silhouette: extra_evidence of shape {np.shape(extra_evidence)} "
                             f"does not match the frame's {model.shape}")
        ex = _vertical_evidence(extra_evidence, max(evidence_min_rows, extra_min_rows),
                                evidence_row_step_px)
        evidence = ex if evidence is None else evidence | ex
    if remove_shadow:
        cand = cand.astype(bool)
        if k_med > 1:
            cand = cv2.medianBlur(cand.astype(np.uint8), k_med).astype(bool)
        cand &= changed

        # IR confirmation: shadow candidates inside the IR support are the subject
        if evidence is not None and evidence.any():
            sp = line_spacing_px(evidence)
            if not grow_colour:
                support = ir_support(evidence, gap_px=support_gap_lines * sp,
                                     margin_px=support_margin_lines * sp,
                                     vertical_margin_px=support_vmargin_lines * sp)
            else:
                band = ir_support(evidence, gap_px=support_gap_lines * sp,
                                  margin_px=0, vertical_margin_px=support_vmargin_lines * sp)
                support = grow_support_rows(band, I, max_px=support_margin_lines * sp,
                                            abs_tol_dn=grow_sigmas * sigma * np.sqrt(3.0),
                                            rel_tol=grow_chroma_tol, min_ratio=grow_min_ratio,
                                            max_dist_dn=grow_max_dist_dn)
        else:
            support = np.zeros((h, w), bool)
        removed = cand & ~support
        mask = changed & ~removed
        if k_med > 1:
            mask = cv2.medianBlur(mask.astype(np.uint8), k_med).astype(bool) & changed
        details.update(shadow_candidate=cand, support=support, removed=removed)

    # Small regions, holes
    mask = _remove_small(mask, max(1, int(round(min_region_frac * h * w))))
    mask = _fill_holes(mask, int(round(max_hole_frac * h * w)), evidence)
    if return_details:
        return mask, details
    return mask
