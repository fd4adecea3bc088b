"""Oracle features: the H-line and the V-lines of a simulated IR frame, built from its truth.

Identification (:mod:`irdepth.identify`) is developed and tested on these before, and beside,
the real detectors: they say where the laser line and the stripe edges really are, linked the way
a detector links them, optionally degraded (noise on rows and columns, drop-outs that cut lines
and leave gaps in the H-line) so that identification is measured against imperfect input too.

* **H-line**: per column, the row where the true H-plane ``y − My = β·z`` meets the visible
  surface next to a pixel the laser really lights (:func:`irdepth.evaluate.true_hline_rows`
  with ``gt/ir_laser``).
* **V-lines**: every pixel-row crossing of a true stripe-edge plane on a surface that sees the
  stripe light (:func:`irdepth.evaluate.true_vedges` with ``gt/ir_stripe_lit``), kept on the true
  foreground dilated by a few pixels (a detector clips its lines to a silhouette that is a little
  larger than the subject), then linked into segments: one plane, one pixel per row, rows
  consecutive, column steps below ``max_step_px``.
* **Silhouette**: the true foreground, dilated the same way.

Only :func:`oracle_frame` reads files (the truth PNGs of a recording); the rest is pure.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from irdepth.errors import InputError
from irdepth.evaluate import true_hline_rows, true_vedges
from irdepth.rig import Rig
from irdepth.types import HLine, VLines

__all__ = ["OracleNoise", "oracle_hline", "oracle_vlines", "oracle_silhouette", "oracle_frame",
           "read_light_masks"]


@dataclass(frozen=True)
class OracleNoise:
    """How to degrade oracle features (all zero: exact features)."""

    row_sigma_px: float = 0.0
    """Standard deviation of Gaussian noise added to every H-line row, pixels."""
    col_sigma_px: float = 0.0
    """Standard deviation of Gaussian noise added to every V-line column, pixels."""
    hline_drop: float = 0.0
    """Expected fraction of H-line columns removed, in runs (0..1)."""
    vline_drop: float = 0.0
    """Expected fraction of V-line pixels removed, in runs that cut segments (0..1)."""
    drop_run_px: float = 6.0
    """Mean length of a removed run, pixels (exponentially distributed)."""
    seed: int = 0
    """Seed of the noise; frame ``i`` uses the generator ``default_rng([seed, i])``."""

    def __post_init__(self) -> None:
        for name in ("row_sigma_px", "col_sigma_px", "drop_run_px"):
            if not getattr(self, name) >= 0:
                raise InputError(f"OracleNoise.{name}: must not be negative, got {getattr(self, name)}")
        for name in ("hline_drop", "vline_drop"):
            if not 0.0 <= getattr(self, name) < 1.0:
                raise InputError(f"OracleNoise.{name}: must be in [0, 1), got {getattr(self, name)}")


def _drop_runs(n: int, fraction: float, run_px: float, rng: np.random.Generator) -> np.ndarray:
    """Keep-mask (n,) with runs removed so that about ``fraction`` of the entries go."""
    keep = np.ones(n, bool)
    if fraction <= 0 or n == 0:
        return keep
    run = max(run_px, 1.0)
    # Run starts as a Bernoulli process; each start removes an exponential run length.
    p_start = fraction / (run * (1.0 - fraction) + fraction)
    starts = np.flatnonzero(rng.random(n) < p_start)
    lengths = np.maximum(1, np.round(rng.exponential(run, len(starts)))).astype(np.int64)
    for s, L in zip(starts, lengths):
        keep[s:s + L] = False
    return keep


def oracle_silhouette(fg_mask: np.ndarray, *, dilate_px: int = 2) -> np.ndarray:
    """The true foreground dilated by ``dilate_px`` pixels (a square structuring element).

    Parameters
    ----------
    fg_mask : ndarray (H, W) bool
        ``gt/ir_mask``.
    dilate_px : int
        Dilation radius in pixels, keyword-only; 0 keeps the mask as it is.

    Returns
    -------
    ndarray (H, W) bool
    """
    m = np.asarray(fg_mask, bool)
    if dilate_px <= 0:
        return m.copy()
    k = np.ones((2 * dilate_px + 1, 2 * dilate_px + 1), np.uint8)
    return cv2.dilate(m.astype(np.uint8), k) > 0


def oracle_hline(depth_m: np.ndarray, laser_lit: np.ndarray, rig: Rig, beta: float, *,
                 noise: OracleNoise = OracleNoise(),
                 rng: np.random.Generator | None = None) -> HLine:
    """The true H-line of a frame, optionally degraded.

    Parameters
    ----------
    depth_m : ndarray (H, W) float
        True depth (``gt/ir_depth``), 0 = no surface.
    laser_lit : ndarray (H, W) bool
        Pixels lit by the laser band (``gt/ir_laser``).
    rig : Rig
    beta : float
        The frame's true β (``gt/hplane.csv``); NaN gives an H-line with no columns.
    noise : OracleNoise
    rng : numpy Generator, optional
        Needed only when ``noise`` degrades something.

    Returns
    -------
    HLine
    """
    W = rig.ir_camera.width_px
    if not np.isfinite(beta):
        return HLine(row_px=np.full(W, np.nan))
    rays = rig.ir_camera.ray_grid()
    rows = true_hline_rows(depth_m, rays, rig.my_m, float(beta), laser_lit)
    if noise.row_sigma_px > 0 or noise.hline_drop > 0:
        rng = rng if rng is not None else np.random.default_rng(noise.seed)
        if noise.row_sigma_px > 0:
            rows = rows + rng.normal(0.0, noise.row_sigma_px, W)
        rows = np.where(_drop_runs(W, noise.hline_drop, noise.drop_run_px, rng), rows, np.nan)
    return HLine(row_px=rows.astype(np.float64))


def _link(rows: np.ndarray, cols: np.ndarray, plane: np.ndarray, max_step_px: float,
          min_length: int) -> tuple[np.ndarray, np.ndarray]:
    """Link edge pixels into segments: same plane, consecutive rows, small column steps.

    Returns the pixel order (indices into the inputs, grouped by segment, rows increasing) and
    the segment starts (S + 1,).
    """
    order = np.lexsort((cols, rows, plane))
    seg_of = np.full(len(rows), -1, np.int64)
    n_seg = 0
    # Open track ends of the current plane: [last_row, last_col, segment].
    tracks: list[list] = []
    cur_plane = None
    for k in order:
        p, r, c = int(plane[k]), int(rows[k]), float(cols[k])
        if p != cur_plane:
            tracks, cur_plane = [], p
        tracks = [t for t in tracks if t[0] >= r - 1]
        best, best_d = None, max_step_px
        for t in tracks:
            if t[0] == r - 1 and abs(t[1] - c) <= best_d:
                best, best_d = t, abs(t[1] - c)
        if best is None:
            seg_of[k] = n_seg
            tracks.append([r, c, n_seg])
            n_seg += 1
        else:
            seg_of[k] = best[2]
            best[0], best[1] = r, c
    # Group by segment, rows increasing; drop short segments.
    lengths = np.bincount(seg_of, minlength=n_seg) if n_seg else np.zeros(0, np.int64)
    keep_seg = lengths >= max(min_length, 1)
    sel = np.flatnonzero(keep_seg[seg_of]) if n_seg else np.zeros(0, np.int64)
    sel = sel[np.lexsort((rows[sel], seg_of[sel]))]
    seg_sorted = seg_of[sel]
    if len(sel):
        brk = np.flatnonzero(np.diff(seg_sorted)) + 1
        start = np.concatenate([[0], brk, [len(sel)]]).astype(np.int64)
    else:
        start = np.zeros(1, np.int64)
    return sel, start


def oracle_vlines(depth_m: np.ndarray, stripe_lit: np.ndarray, fg_mask: np.ndarray, rig: Rig,
                  vplanes: np.ndarray, *, dilate_px: int = 2, max_step_px: float = 1.5,
                  min_length: int = 3, noise: OracleNoise = OracleNoise(),
                  rng: np.random.Generator | None = None) -> VLines:
    """The true V-lines of a frame on its foreground, linked into segments, optionally degraded.

    Parameters
    ----------
    depth_m : ndarray (H, W) float
        True depth (``gt/ir_depth``).
    stripe_lit : ndarray (H, W) bool
        Pixels that see the stripe light (``gt/ir_stripe_lit``).
    fg_mask : ndarray (H, W) bool
        True foreground (``gt/ir_mask``); edges are kept on it dilated by ``dilate_px``.
    rig : Rig
    vplanes : structured ndarray (P,)
        ``Recording.gt_vplanes()`` (fields ``edge``, ``polarity``, ``alpha``).
    dilate_px : int
        Dilation of the foreground that the edges are restricted to, pixels.
    max_step_px : float
        Largest column step between the pixels of consecutive rows of one segment.
    min_length : int
        Shortest segment kept, rows (checked after the drop-outs).
    noise : OracleNoise
    rng : numpy Generator, optional

    Returns
    -------
    VLines
        Segments ordered by (plane, first row); each pixel's column is the true sub-pixel
        crossing (plus noise).
    """
    vp = np.asarray(vplanes)
    if len(vp) == 0:
        return VLines.empty()
    rays = rig.ir_camera.ray_grid()
    region = oracle_silhouette(fg_mask, dilate_px=dilate_px)
    r, c, a, pol, on = true_vedges(depth_m, rays, rig.sx_m, vp["alpha"], vp["polarity"],
                                   stripe_lit=stripe_lit, mask=region)
    r, c, a, pol = r[on], c[on], a[on], pol[on]
    if len(r) == 0:
        return VLines.empty()
    plane = np.searchsorted(np.sort(vp["alpha"]), a)
    degrade = noise.col_sigma_px > 0 or noise.vline_drop > 0
    if degrade:
        rng = rng if rng is not None else np.random.default_rng(noise.seed)
    # Link first (on exact positions), then degrade: drop-outs cut segments in two.
    sel, start = _link(r, c, plane, max_step_px, 1)
    rows, cols, p_pix = r[sel], c[sel].astype(np.float64), pol[sel]
    seg = np.repeat(np.arange(len(start) - 1), np.diff(start))
    if degrade:
        if noise.col_sigma_px > 0:
            cols = cols + rng.normal(0.0, noise.col_sigma_px, len(cols))
        keep = _drop_runs(len(rows), noise.vline_drop, noise.drop_run_px, rng)
        rows, cols, p_pix, seg = rows[keep], cols[keep], p_pix[keep], seg[keep]
        # A gap in the rows of a segment cuts it.
        new = np.ones(len(rows), bool)
        new[1:] = (seg[1:] != seg[:-1]) | (rows[1:] != rows[:-1] + 1)
        seg = np.cumsum(new) - 1
    # Drop short segments and build the offsets.
    if len(rows) == 0:
        return VLines.empty()
    lengths = np.bincount(seg)
    ok = lengths[seg] >= max(min_length, 1)
    rows, cols, p_pix, seg = rows[ok], cols[ok], p_pix[ok], seg[ok]
    if len(rows) == 0:
        return VLines.empty()
    brk = np.flatnonzero(np.diff(seg)) + 1
    st = np.concatenate([[0], brk, [len(rows)]]).astype(np.int64)
    return VLines(row=rows.astype(np.int32), col_px=cols, start=st,
                  polarity=p_pix[st[:-1]].astype(np.int8))


def read_light_masks(rec, i: int) -> tuple[np.ndarray, np.ndarray]:
    """``gt/ir_laser`` and ``gt/ir_stripe_lit`` of IR frame ``i`` of a simulated recording
    (:meth:`irdepth.recording.Recording.gt_extra_mask`), each (H, W) bool."""
    return rec.gt_extra_mask("ir_laser", i), rec.gt_extra_mask("ir_stripe_lit", i)


def oracle_frame(rec, i: int, *, noise: OracleNoise = OracleNoise(), dilate_px: int = 2,
                 vplanes: np.ndarray | None = None, betas: np.ndarray | None = None):
    """Oracle H-line, V-lines and silhouette of IR frame ``i`` of a simulated recording.

    Parameters
    ----------
    rec : irdepth.recording.Recording
        A simulated recording (with ``gt/``).
    i : int
        IR frame index.
    noise : OracleNoise
        Degradation; frame ``i`` draws from ``default_rng([noise.seed, i])``.
    dilate_px : int
        Dilation of the true foreground for the V-lines and the silhouette, pixels.
    vplanes, betas : ndarray, optional
        ``rec.gt_vplanes()`` and ``rec.gt_hplane()``, to avoid re-reading them every frame.

    Returns
    -------
    hline : HLine
    vlines : VLines
    silhouette : ndarray (H, W) bool
    """
    rig = rec.rig
    depth = rec.gt_ir_depth_m(i)
    fg = rec.gt_ir_mask(i)
    laser, lit = read_light_masks(rec, i)
    vp = rec.gt_vplanes() if vplanes is None else vplanes
    bt = rec.gt_hplane() if betas is None else betas
    rng = np.random.default_rng([noise.seed, i])
    hl = oracle_hline(depth, laser, rig, float(bt[i]), noise=noise, rng=rng)
    vl = oracle_vlines(depth, lit, fg, rig, vp, dilate_px=dilate_px, noise=noise, rng=rng)
    return hl, vl, oracle_silhouette(fg, dilate_px=dilate_px)
