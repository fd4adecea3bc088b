"""IR silhouette: the moving foreground of one IR frame (paper Section III.B).

Background differencing: |frame − background| (slightly blurred) above a threshold, a median
filter, a closing along rows, connected components, small components removed. Two things make
the plain recipe fail, and the stage handles both:

* **The laser band** differs from the background wherever it lands, on the wall too. Pass the
  frame's :class:`~irdepth.types.HLine` (or a band mask): band pixels are left out of the
  difference, and then filled from above and below, so the band neither adds a stripe of false
  foreground on the wall nor cuts the subject in two. Without a band, components that are thin
  and wide (the band on the wall) are dropped instead.
* **Dark stripes** barely differ from the background (the subject and the wall behind it are
  both nearly unlit there), so the difference leaves a hole in every dark stripe of the subject;
  a closing along rows by about half a stripe period (``close_px``) fills them.

The subject's cast shadow (stripe light blocked by the subject) differs from the background too
and is part of the silhouette; that is expected and harmless, since it holds no V-lines
(METHOD.md, step 2); ``irdepth.evaluate.silhouette_shadow_metrics`` measures it apart. Measured
on the simulator's ``walk`` scene at 640×480: 99.1 % of the subject is in the silhouette; of
the silhouette, 35 % is the cast shadow and 6.6 % other pixels (a one-pixel rim, the wall
between limbs that the closing fills). About 2.6 ms per 640×480 frame (one thread): OpenCV
primitives throughout; the components' areas come from the Grana labelling, and only the few
small components are erased, inside their bounding boxes.
"""
from __future__ import annotations

import math

import cv2
import numpy as np

from irdepth.errors import InputError
from irdepth.hline import HEIGHT_PX, band_mask, check_mask, to_float_frame
from irdepth.types import HLine

THRESHOLD = 4.0
"""Default least blurred |frame − background| of the IR silhouette, 8-bit DN."""
CLOSE_PX = 9
"""Default width of the silhouette's closing along rows (a little more than half a 16 px period)."""

__all__ = ["frame_median", "background_model", "background_noise_dn", "sequence_offset_dn",
           "stripe_period_px", "ir_silhouette"]


def frame_median(stack: np.ndarray, *, max_network: int = 32) -> np.ndarray:
    """The per-pixel median of a stack of frames, exactly :func:`numpy.median` over axis 0.

    For up to ``max_network`` frames of a dtype without NaN (integers, or floats that are all
    finite) the frames are sorted per pixel by an odd–even transposition network of whole-image
    minimum/maximum operations, and the middle one taken (the mean of the two middle ones, as
    numpy computes it, for an even count): 5 frames of 640×480×3 in 3 ms instead of 120 ms
    (numpy partitions every pixel's short column apart). Otherwise :func:`numpy.median`.

    Parameters
    ----------
    stack : ndarray (B, ...), B >= 1
    max_network : int, keyword-only
        Most frames for the network (it costs about B² image operations), default 32.

    Returns
    -------
    ndarray (...)
        What ``np.median(stack, axis=0)`` returns, value and dtype.
    """
    a = np.asarray(stack)
    b = a.shape[0]
    if b > int(max_network) or a.dtype.kind not in "uif" or (
            a.dtype.kind == "f" and not np.isfinite(a).all()):
        return np.median(a, axis=0)
    s = [a[i] for i in range(b)]
    for p in range(b):                   # b rounds of compare–exchange sort any b values
        for i in range(p % 2, b - 1, 2):
            lo = np.minimum(s[i], s[i + 1])
            s[i + 1] = np.maximum(s[i], s[i + 1])
            s[i] = lo
    k = b // 2
    if b % 2:
        mid = s[k]
        return mid.astype(np.float64) if a.dtype.kind in "ui" else mid.copy()
    return np.mean(np.stack([s[k - 1], s[k]]), axis=0)


def background_model(frames) -> np.ndarray:
    """The background image: the per-pixel median of frames of the empty scene.

    The median of several frames also removes the laser line, which is at a different row in
    each (METHOD.md, pitfalls).

    Parameters
    ----------
    frames : ndarray (B, H, W) or sequence of (H, W) frames, B >= 1
        uint8, uint16 or float (see :func:`irdepth.hline.to_float_frame`).

    Returns
    -------
    ndarray (H, W) float32, 8-bit scale

    Raises
    ------
    InputError
        No frames, or frames of different sizes.
    """
    if isinstance(frames, np.ndarray) and frames.ndim == 3:
        seq = [frames[i] for i in range(frames.shape[0])]
    elif isinstance(frames, np.ndarray) and frames.ndim == 2:
        seq = [frames]
    else:
        seq = list(frames)
    if not seq:
        raise InputError("background_model: no background frames given")
    first = to_float_frame(seq[0], "background frame 0")
    if len(seq) == 1:
        return first
    stack = np.stack([first] + [to_float_frame(f, f"background frame {i}", first.shape)
                                for i, f in enumerate(seq[1:], 1)])
    return frame_median(stack).astype(np.float32)


def background_noise_dn(frames) -> float:
    """Temporal noise of the IR camera, measured on frames of the empty scene.

    The robust standard deviation (1.4826 × median absolute deviation) of the differences between
    consecutive background frames, over √2: one frame's noise on the 8-bit scale, pooled over
    the image (the laser band, in a different place in each frame, is a small part of it).

    Parameters
    ----------
    frames : ndarray (B, H, W) or sequence of (H, W) frames
        uint8, uint16 or float (see :func:`irdepth.hline.to_float_frame`).

    Returns
    -------
    float
        Noise in 8-bit DN; NaN with fewer than two frames.
    """
    seq = list(frames) if not (isinstance(frames, np.ndarray) and frames.ndim == 2) else [frames]
    if len(seq) < 2:
        return float("nan")
    first = to_float_frame(seq[0], "background frame 0")
    prev = first
    mads = []
    for i, f in enumerate(seq[1:], 1):
        cur = to_float_frame(f, f"background frame {i}", first.shape)
        d = (cur - prev).ravel()
        mads.append(np.median(np.abs(d - np.median(d))))
        prev = cur
    return float(1.4826 * np.median(mads) / math.sqrt(2.0))


def sequence_offset_dn(frames, background, *, clip_dn: float = 8.0, min_offset_dn: float = 0.5
                       ) -> float:
    """Level shift of the sequence against its background frames, 8-bit DN.

    A lossy codec (a third party's ``ir.mp4``; the background frames kept as PNGs) moves the
    levels: MPEG-4 part 2 through OpenCV makes every pixel about 2 DN darker, half the IR
    silhouette's threshold. Per frame, the mean of frame − background within ±``clip_dn`` of
    its median (the subject, the laser band and the cast shadow differ by more, or cover too
    little to move it); the median over the frames.

    Parameters
    ----------
    frames : sequence of (H, W) frames of the sequence (uint8, uint16 or float)
    background : ndarray (H, W), :func:`background_model`
    clip_dn : float, keyword-only
        Half-width of the window about the median (default 8 DN).
    min_offset_dn : float, keyword-only
        Shifts smaller than this are the estimate's own noise and give 0 (default 0.5 DN): a
        lossless sequence is left as it is.

    Returns
    -------
    float
        The shift to add to the background, DN; 0 with no frames.
    """
    bg = to_float_frame(background, "background")
    shifts = []
    for i, f in enumerate(frames):
        d = (to_float_frame(f, f"frame {i}", bg.shape) - bg).ravel()
        med = float(np.median(d))
        v = d[np.abs(d - med) <= float(clip_dn)]
        if len(v):
            shifts.append(float(v.mean()))
    if not shifts:
        return 0.0
    off = float(np.median(shifts))
    return off if abs(off) >= float(min_offset_dn) else 0.0


def stripe_period_px(background, *, min_period_px: float = 4.0, min_peak_ratio: float = 20.0
                     ) -> float:
    """Period of the stripe pattern along the rows of the background image, pixels.

    The stripe edges are planes through the light, so on any surface facing the camera their
    image spacing is the same at every depth (Eq. 6: v_x = S_x/z − α steps by the same Δα): the
    background's period is the subject's. The peak of the rows' mean power spectrum, refined
    by a parabola through its log neighbours (rows Hann-windowed and zero-padded eightfold).

    Parameters
    ----------
    background : ndarray (H, W)
        :func:`background_model` (or one frame of the empty scene).
    min_period_px : float, keyword-only
        Shortest period considered (default 4); the longest is a quarter of the width.
    min_peak_ratio : float, keyword-only
        The peak must be this many times the median power of the band searched (default 20;
        the simulator's scenes give 500–800), otherwise there is no clear pattern.

    Returns
    -------
    float
        The period in pixels; NaN if the image shows no clear stripe pattern.
    """
    for name, v, lo in (("min_period_px", min_period_px, 2.0), ("min_peak_ratio", min_peak_ratio, 1.0)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= lo):
            raise InputError(f"stripe_period_px: {name} must be a number >= {lo:g}, got {v!r}")
    img = to_float_frame(background, "background")
    H, W = img.shape
    if W < 4 * min_period_px:
        return float("nan")
    x = (img - img.mean(axis=1, keepdims=True)) * np.hanning(W)[None, :]
    n = 8 * W  # zero-padded: the peak is sampled finely enough for the parabola
    power = (np.abs(np.fft.rfft(x, n=n, axis=1)) ** 2).mean(axis=0)
    freq = np.fft.rfftfreq(n)
    band = np.flatnonzero((freq >= 4.0 / W) & (freq <= 1.0 / float(min_period_px)))
    if len(band) < 3:
        return float("nan")
    k = band[np.argmax(power[band])]
    med = np.median(power[band])
    if not (med > 0 and power[k] >= float(min_peak_ratio) * med) or k <= 0 or k + 1 >= len(power):
        return float("nan")
    y0, y1, y2 = np.log(np.maximum(power[k - 1:k + 2], 1e-30))
    den = y0 - 2.0 * y1 + y2
    dk = 0.5 * (y0 - y2) / den if den < 0 else 0.0
    return float(n / (k + float(np.clip(dk, -0.5, 0.5))))


def _odd(n: int) -> int:
    n = int(n)
    return n if n % 2 == 1 else n + 1


def ir_silhouette(frame, background, *, hline: HLine | np.ndarray | None = None,
                  threshold: float = THRESHOLD, median_px: int = 3, close_px: int = CLOSE_PX,
                  min_area_px: int = 60, band_height_px: float = HEIGHT_PX,
                  band_margin_px: float = 2.0, thin_px: int = 20,
                  blur_px: float = 1.0) -> np.ndarray:
    """Foreground mask of one IR frame by background differencing.

    Parameters
    ----------
    frame : ndarray (H, W), uint8, uint16 or float
        The IR frame.
    background : ndarray (H, W)
        :func:`background_model` of the empty scene (or one frame of it).
    hline : HLine or ndarray (H, W) bool, optional, keyword-only
        The frame's H-line (its band, ``band_height_px`` tall plus ``band_margin_px`` on each
        side, is ignored), or a mask of pixels to ignore. None: thin wide components are
        dropped instead (see ``thin_px``).
    threshold : float, keyword-only
        Least |frame − background| after the blur, 8-bit DN (default 4: about four times the
        noise of the blurred difference at the simulator's noise; the subject's dark stripes
        differ from the wall's by less, the closing fills them).
    blur_px : float, keyword-only
        Standard deviation of the Gaussian blur of |frame − background| before the threshold,
        pixels (default 1; 0 = none; the kernel reaches ±2σ): averages the noise down so that a
        low threshold holds.
    median_px : int, keyword-only
        Size of the median filter on the mask (odd; default 3; 1 = none).
    close_px : int, keyword-only
        Width of the closing along rows, pixels (default 9: a little more than half the stripe
        period of 16 px, the width of a dark stripe; 1 = none).
    min_area_px : int, keyword-only
        Components smaller than this are dropped (default 60).
    band_height_px, band_margin_px : float, keyword-only
        The ignored band around an HLine (defaults 7.5 and 2).
    thin_px : int, keyword-only
        Without a band: components at most this tall and at least four times as wide as tall
        are dropped (default 20: the band, widened by the blur and the filters).

    Returns
    -------
    ndarray (H, W) bool
        The silhouette (subject and its cast shadow).

    Raises
    ------
    InputError
        Frame and background (or band mask) of different sizes, or bad parameters.
    """
    img = to_float_frame(frame, "frame")
    bg = to_float_frame(background, "background")
    if bg.shape != img.shape:
        raise InputError(f"background is {bg.shape[1]}×{bg.shape[0]} but the frame is "
                         f"{img.shape[1]}×{img.shape[0]}")
    H, W = img.shape
    if hline is None:
        band = None
    elif isinstance(hline, HLine):
        band = band_mask(hline, (H, W), height_px=band_height_px, margin_px=band_margin_px)
    else:
        band = check_mask(hline, "hline band mask", (H, W))
    for name, v in (("median_px", median_px), ("close_px", close_px)):
        if int(v) < 1:
            raise InputError(f"{name} must be >= 1, got {v!r}")

    # Background differencing
    diff = cv2.absdiff(img, bg)
    if float(blur_px) > 0:
        k = 2 * int(math.ceil(2.0 * float(blur_px))) + 1  # ±2σ
        diff = cv2.GaussianBlur(diff, (k, k), float(blur_px))
    fg = diff > float(threshold)
    if band is not None:
        fg &= ~band
    m = fg.view(np.uint8) * np.uint8(255)

    # Median filter: isolated noise pixels and one-pixel slivers go.
    if int(median_px) > 1:
        m = cv2.medianBlur(m, _odd(median_px))

    # Closing along rows: the dark stripes of the subject.
    if int(close_px) > 1:
        m = cv2.morphologyEx(m, cv2.MORPH_CLOSE, np.ones((1, int(close_px)), np.uint8))

    # The band itself: foreground where the column is foreground just above and just below it.
    if band is not None and band.any():
        reach = int(np.ceil(band_height_px + 2 * band_margin_px)) + 3
        closed_v = cv2.morphologyEx(m, cv2.MORPH_CLOSE, np.ones((reach, 1), np.uint8))
        np.copyto(m, closed_v, where=band)

    # Connected components: small ones go (and, with no band known, thin wide ones).
    n, labels, stats, _ = cv2.connectedComponentsWithStatsWithAlgorithm(
        m, 8, cv2.CV_32S, cv2.CCL_GRANA)
    drop = stats[:, cv2.CC_STAT_AREA] < int(min_area_px)
    if band is None:
        hgt = stats[:, cv2.CC_STAT_HEIGHT]
        wid = stats[:, cv2.CC_STAT_WIDTH]
        drop |= (hgt <= int(thin_px)) & (wid >= 4 * hgt)
    out = labels > 0
    for k in np.nonzero(drop[1:])[0] + 1:
        x, y, w, h = stats[k, :4]
        box = out[y:y + h, x:x + w]
        box[labels[y:y + h, x:x + w] == k] = False
    return out
