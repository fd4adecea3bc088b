"""Projection of the IR depth lines into the VIS frame (paper Section IV, METHOD.md step 1).

Each IR line pixel (a V-line pixel with its plane's depth, Eq. 6, or an H-line pixel with the
laser plane's depth) is back-projected to 3D with its depth, moved into the VIS camera's
coordinates by the rig's rigid transform X_vis = R · X_ir + t, projected with the VIS
intrinsics, and written into a VIS-sized sparse depth image that keeps the nearest point where
several fall on one pixel (a z-buffer). The sparse image holds the VIS camera's z, the quantity
``gt/vis_depth`` stores, so the dense stage interpolates in the VIS frame directly.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import numba
import numpy as np

from irdepth.errors import InputError
from irdepth.rig import Rig

__all__ = ["project_lines_to_vis", "project_points_to_vis", "line_spacing_px",
           "LineCandidates", "project_candidates_to_vis"]


def _as_1d(name: str, a, n: int | None = None) -> np.ndarray:
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim != 1:
        raise InputError(f"project_lines_to_vis: {name} must be one-dimensional, got shape "
                         f"{arr.shape}")
    if n is not None and len(arr) != n:
        raise InputError(f"project_lines_to_vis: {name} has {len(arr)} entries but rows has {n}")
    return arr


def project_points_to_vis(rows, cols_px, depth_m, rig: Rig) -> tuple[np.ndarray, np.ndarray]:
    """Move IR pixels with depth into the VIS image: sub-pixel VIS positions and VIS depth.

    Parameters
    ----------
    rows, cols_px : array_like (N,)
        IR image row and column of each point (either may be sub-pixel).
    depth_m : array_like (N,)
        Depth z of each point along the IR camera's axis, metres.
    rig : Rig
        The rig; ``rig.ir_camera`` undistorts, ``rig.vis_camera`` transforms and projects.

    Returns
    -------
    uv : ndarray (N, 2) float64
        VIS pixel coordinates (u = column, v = row), the VIS distortion applied; NaN where the
        point is behind the VIS camera.
    z_vis_m : ndarray (N,) float64
        Depth of each point along the VIS camera's axis, metres.
    """
    rows = np.asarray(rows, np.float64)
    cols = np.asarray(cols_px, np.float64)
    z = np.asarray(depth_m, np.float64)
    rays = rig.ir_camera.pixel_to_ray(np.stack([cols, rows], axis=-1))  # (N, 3), vz = 1
    p_vis = rig.vis_camera.from_ir(rays * z[:, None])                   # (N, 3)
    return rig.vis_camera.project(p_vis), p_vis[:, 2]


def project_lines_to_vis(rows, cols_px, depth_m, rig: Rig, *,
                         confidence=None) -> tuple[np.ndarray, np.ndarray]:
    """Sparse VIS depth image of the IR depth lines, nearest point per VIS pixel.

    Parameters
    ----------
    rows : array_like (N,)
        IR image row of each line pixel (integer for V-line pixels; an H-line's sub-pixel centre
        row may be given as a float).
    cols_px : array_like (N,)
        IR image column of each line pixel, sub-pixel.
    depth_m : array_like (N,)
        Depth z along the IR camera's axis, metres; points with z ≤ 0 or non-finite are skipped.
    rig : Rig
        The rig (IR intrinsics and distortion, VIS intrinsics, distortion and IR→VIS transform).
    confidence : array_like (N,), optional
        Confidence of each point in 0..1 (default 1). It travels with the point that wins the
        pixel; it does not take part in the z-buffer test.

    Returns
    -------
    sparse_depth_m : ndarray (Hv, Wv) float32
        VIS camera's z of the nearest projected point per VIS pixel, metres; 0 = no point.
    sparse_conf : ndarray (Hv, Wv) float32
        Confidence of the point kept per pixel; 0 where there is none.

    Raises
    ------
    InputError
        If the arrays are not one-dimensional or their lengths differ.

    Notes
    -----
    A point goes to the VIS pixel whose centre is nearest (pixel centres are at integer
    coordinates, as in the rig's cameras). The z-buffer is one ``np.minimum.at`` over the points
    (no sort, no Python loop); projecting 50 000 points takes a few milliseconds.
    A surface that the VIS camera sees occluded but the IR camera sees can still leave points
    in pixels where no nearer point happens to land; with lines this sparse that cannot be told
    from the image alone, and the dense stage's depth-jump test handles what remains.

    Examples
    --------
    >>> from irdepth.rig import default_rig
    >>> rig = default_rig(64, 48)
    >>> d, c = project_lines_to_vis([24.0], [31.5], [2.0], rig)
    >>> float(d.max())
    2.0
    """
    rows_a = _as_1d("rows", rows)
    n = len(rows_a)
    cols_a = _as_1d("cols_px", cols_px, n)
    z_a = _as_1d("depth_m", depth_m, n)
    conf_a = np.ones(n) if confidence is None else _as_1d("confidence", confidence, n)
    vc = rig.vis_camera
    hv, wv = vc.height_px, vc.width_px
    depth_img = np.zeros((hv, wv), np.float32)
    conf_img = np.zeros((hv, wv), np.float32)

    ok = np.isfinite(rows_a) & np.isfinite(cols_a) & np.isfinite(z_a) & (z_a > 0)
    if not ok.any():
        return depth_img, conf_img
    rows_a, cols_a, z_a, conf_a = rows_a[ok], cols_a[ok], z_a[ok], conf_a[ok]

    # Back-project, transform, project
    uv, zv = project_points_to_vis(rows_a, cols_a, z_a, rig)
    with np.errstate(invalid="ignore"):
        ui = np.rint(uv[:, 0])
        vi = np.rint(uv[:, 1])
        inside = (zv > 0) & (ui >= 0) & (ui < wv) & (vi >= 0) & (vi < hv)
    if not inside.any():
        return depth_img, conf_img
    pix = vi[inside].astype(np.int64) * wv + ui[inside].astype(np.int64)
    zv, cv = zv[inside], np.clip(np.nan_to_num(conf_a[inside]), 0.0, 1.0)

    # Z-buffer: the minimum depth per pixel (an unbuffered ufunc reduction), then each pixel's
    # confidence from a point that has that depth
    zbuf = np.full(hv * wv, np.inf)
    np.minimum.at(zbuf, pix, zv)
    win = zv <= zbuf[pix]
    depth_img.ravel()[pix[win]] = zv[win]
    conf_img.ravel()[pix[win]] = cv[win]
    return depth_img, conf_img


def line_spacing_px(sparse_depth_m: np.ndarray, *, default_px: float = 8.0) -> float:
    """Typical horizontal distance between neighbouring projected lines, VIS pixels.

    The median of the column gaps between consecutive samples of one row (gaps of one pixel,
    which a slanted line makes within itself, are ignored). ``default_px`` if there are fewer
    than 10 gaps.
    """
    a = np.asarray(sparse_depth_m)
    if a.ndim == 2 and a.dtype.kind in "biuf":
        gaps = _row_gaps(np.ascontiguousarray(a.view(np.uint8) if a.dtype == bool else a))
    else:
        r, c = np.nonzero(a > 0)  # row-major: sorted by row, then column
        same = r[1:] == r[:-1]
        gaps = (c[1:] - c[:-1])[same]
        gaps = gaps[gaps > 1]
    return float(np.median(gaps)) if len(gaps) >= 10 else float(default_px)


@numba.njit(cache=True, nogil=True)
def _row_gaps(img):
    """Column gaps of more than one pixel between consecutive positive samples of each row, in
    row-major order, int64 (what ``np.diff`` of ``np.nonzero(img > 0)`` within rows gives)."""
    h, w = img.shape
    n = 0
    for i in range(h):
        prev = -1
        for j in range(w):
            if img[i, j] > 0:
                if prev >= 0 and j - prev > 1:
                    n += 1
                prev = j
    out = np.empty(n, np.int64)
    n = 0
    for i in range(h):
        prev = -1
        for j in range(w):
            if img[i, j] > 0:
                if prev >= 0 and j - prev > 1:
                    out[n] = j - prev
                    n += 1
                prev = j
    return out


@dataclass(frozen=True)
class LineCandidates:
    """Unidentified line segments with every depth they could have, projected into the VIS frame.

    One entry per (line pixel, candidate plane) that lands inside the VIS image in front of the
    camera; the entries of one segment and one candidate plane form a *hypothesis* that
    :func:`irdepth.densify.densify` accepts or rejects as a whole.
    """

    segment: np.ndarray
    """(M,) int64, the segment of the entry (the caller's segment index)."""
    hypothesis: np.ndarray
    """(M,) int64, a number per (segment, candidate plane), 0 … n_hypotheses − 1."""
    u: np.ndarray
    """(M,) int64, VIS column (nearest pixel)."""
    v: np.ndarray
    """(M,) int64, VIS row."""
    z_m: np.ndarray
    """(M,) float64, depth along the VIS camera's axis, metres."""
    n_hypotheses: int
    """Number of hypotheses."""
    segment_pixels: np.ndarray
    """(S,) int64, line pixels per segment (before clipping to the VIS image)."""

    @classmethod
    def empty(cls) -> "LineCandidates":
        e = np.zeros(0, np.int64)
        return cls(e, e, e, e, np.zeros(0), 0, e)

    def shifted(self, dv: int, du: int, shape: tuple[int, int]) -> "LineCandidates":
        """The entries in a crop whose origin is (dv, du) of shape (h, w); outside dropped."""
        u, v = self.u - du, self.v - dv
        ok = (u >= 0) & (u < shape[1]) & (v >= 0) & (v < shape[0])
        return LineCandidates(self.segment[ok], self.hypothesis[ok], u[ok], v[ok], self.z_m[ok],
                              self.n_hypotheses, self.segment_pixels)


def project_candidates_to_vis(rows, cols_px, segment, polarity, planes: Mapping[int, np.ndarray],
                              rig: Rig, *, min_depth_m: float = 0.3,
                              max_depth_m: float = 15.0) -> LineCandidates:
    """Every depth an unidentified V-line could have, projected into the VIS frame.

    A V-line segment whose plane the IR stage could not identify is still a line of the known
    stripe-edge planes: under each candidate plane α of its polarity its pixels have depth
    z = Sx / (vx/vz + α) (Eq. 6). Each (segment, plane) pair is a hypothesis; its pixels are
    moved into the VIS frame as :func:`project_lines_to_vis` moves identified ones. The dense
    stage keeps the hypothesis that lies on the surface the identified lines give
    (:func:`irdepth.densify.densify`, ``candidates=``).

    Parameters
    ----------
    rows, cols_px : array_like (N,)
        IR row and sub-pixel column of each pixel of the unidentified segments.
    segment : array_like (N,) int
        Segment index of each pixel, 0 … S − 1.
    polarity : array_like (S,) int
        Polarity (+1 / −1) of each segment.
    planes : mapping {+1: array, −1: array}
        α of the known planes of each polarity (e.g. the identification's catalogue); a
        polarity that is missing or empty gives its segments no candidates.
    rig : Rig
        ``rig.sx_m``, the IR camera's rays, the VIS camera.
    min_depth_m, max_depth_m : float, default 0.3, 15.0
        Candidate depths outside this range (IR z, metres) are dropped.

    Returns
    -------
    LineCandidates

    Raises
    ------
    InputError
        If the arrays' shapes disagree or a segment index is out of range.
    """
    rows_a = _as_1d("rows", rows)
    n = len(rows_a)
    cols_a = _as_1d("cols_px", cols_px, n)
    seg = np.asarray(segment, np.int64)
    pol = np.asarray(polarity, np.int64)
    if seg.shape != (n,):
        raise InputError(f"project_candidates_to_vis: segment has shape {seg.shape}, expected "
                         f"({n},)")
    if pol.ndim != 1:
        raise InputError(f"project_candidates_to_vis: polarity must be one-dimensional, got "
                         f"shape {pol.shape}")
    n_seg = len(pol)
    if n_seg and not np.isin(pol, (-1, 1)).all():
        raise InputError("project_candidates_to_vis: polarity must be +1 or -1 for every segment")
    if not (math.isfinite(min_depth_m) and math.isfinite(max_depth_m) and 0 <= min_depth_m < max_depth_m):
        raise InputError(f"project_candidates_to_vis: need 0 <= min_depth_m < max_depth_m, got "
                         f"{min_depth_m!r} and {max_depth_m!r}")
    if n and (seg.min() < 0 or seg.max() >= n_seg):
        raise InputError(f"project_candidates_to_vis: segment indices must lie in 0…{n_seg - 1}")
    counts = np.bincount(seg, minlength=n_seg) if n else np.zeros(n_seg, np.int64)
    ok = np.isfinite(rows_a) & np.isfinite(cols_a)
    if not ok.any() or n_seg == 0:
        return LineCandidates.empty()
    rows_a, cols_a, seg = rows_a[ok], cols_a[ok], seg[ok]
    vx = rig.ir_camera.pixel_to_ray(np.stack([cols_a, rows_a], axis=-1))[:, 0]
    pix_pol = np.where(pol[seg] > 0, 1, -1)
    parts = []
    hyp_base = 0
    for p in (1, -1):
        alphas = np.sort(np.asarray(planes.get(p, ()), np.float64).ravel())
        alphas = alphas[np.isfinite(alphas)]
        sel = np.flatnonzero(pix_pol == p)
        if len(alphas) == 0 or len(sel) == 0:
            continue
        with np.errstate(divide="ignore", invalid="ignore"):
            z = rig.sx_m / (vx[sel, None] + alphas[None, :])           # (n_p, K)
        good = np.isfinite(z) & (z >= min_depth_m) & (z <= max_depth_m)
        pi, ki = np.nonzero(good)
        parts.append((sel[pi], seg[sel[pi]] * len(alphas) + ki + hyp_base, z[pi, ki]))
        hyp_base += n_seg * len(alphas)
    if not parts:
        return LineCandidates.empty()
    idx = np.concatenate([a for a, _, _ in parts])
    hyp = np.concatenate([b for _, b, _ in parts])
    z_ir = np.concatenate([c for _, _, c in parts])
    uv, zv = project_points_to_vis(rows_a[idx], cols_a[idx], z_ir, rig)
    vc = rig.vis_camera
    with np.errstate(invalid="ignore"):
        ui, vi = np.rint(uv[:, 0]), np.rint(uv[:, 1])
        inside = (zv > 0) & (ui >= 0) & (ui < vc.width_px) & (vi >= 0) & (vi < vc.height_px)
    hyp = hyp[inside]
    # Renumber the hypotheses that have entries 0 … n − 1
    uniq, hyp_n = np.unique(hyp, return_inverse=True)
    return LineCandidates(segment=seg[idx[inside]].astype(np.int64), hypothesis=hyp_n.astype(np.int64),
                          u=ui[inside].astype(np.int64), v=vi[inside].astype(np.int64),
                          z_m=zv[inside].astype(np.float64), n_hypotheses=int(len(uniq)),
                          segment_pixels=counts.astype(np.int64))
