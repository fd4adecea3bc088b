"""The H-plane of every IR frame: β from the reference strip, the sweep model, H-line depth.

The laser fan is a plane through the mirror axis (parallel to x through M = (0, My, 0)), so in
IR-camera coordinates it is ``y − My = β·z`` (METHOD.md, "H-plane"); one number per frame.

* :func:`strip_beta` measures β where the H-line crosses the reference strip: a strip pixel's ray
  meets the strip's calibrated plane at depth z_R, so R = z_R·v and β = (R_y − My) / R_z. Only
  columns consistent with the strip count — outside the IR silhouette, and agreeing with each
  other — and their median is β.
* :class:`SweepModel` / :func:`fit_sweep` / :class:`SweepTracker` go beyond the paper: the mirror
  turns at a steady rate, so β(t) is periodic. Its period and waveform (a piecewise-linear cycle:
  a triangle, a sawtooth, or anything between; or a sinusoid, a resonant mirror's) are fitted to
  the frames where the strip is seen,
  and β is predicted when the subject hides the strip. Samples exist only while the line is in
  view (censored sweeps), which the piecewise-linear model bridges by extrapolating its flanks.
* :func:`hline_depth_m`: the depth of every H-line pixel, z = My / (vy/vz − β).

Rays come from ``rig.ir_camera.ray_grid()`` (undistorted pixel-centre directions), interpolated
bilinearly at sub-pixel positions (:func:`rays_at`).
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numba
import numpy as np

from irdepth.errors import InputError
from irdepth.rig import Rig
from irdepth.types import HLine

__all__ = ["rays_at", "hline_depth_m", "strip_beta_columns", "strip_beta", "SweepModel",
           "fit_sweep", "SweepTracker"]


# ----------------------------------------------------------------------------------------------
# Rays and H-line depth
# ----------------------------------------------------------------------------------------------

def rays_at(rig: Rig, cols_px: np.ndarray, rows_px: np.ndarray) -> np.ndarray:
    """Ray directions (vx/vz, vy/vz) at sub-pixel image positions.

    Parameters
    ----------
    rig : Rig
    cols_px, rows_px : ndarray (N,) float
        Image positions (pixel centres at integers); clamped to the image. A position that is
        not finite gives NaN.

    Returns
    -------
    ndarray (N, 2) float64
        Bilinear interpolation of ``rig.ir_camera.ray_grid()`` (lens distortion included).
    """
    grid = rig.ir_camera.ray_grid()
    u, v = np.broadcast_arrays(np.asarray(cols_px, np.float64), np.asarray(rows_px, np.float64))
    out = np.empty(u.shape + (2,))
    _rays_at_kernel(grid, np.ascontiguousarray(u).ravel(), np.ascontiguousarray(v).ravel(),
                    out.reshape(-1, 2))
    return out


@numba.njit(cache=True, nogil=True)
def _rays_at_kernel(grid, u_px, v_px, out):
    """Bilinear interpolation of ``grid`` (H, W, 2) at (u, v), clamped to the image, into
    ``out`` (N, 2); the same operations in the same order as the NumPy expression
    ``(g00·(1 − fu) + g01·fu)·(1 − fv) + (g10·(1 − fu) + g11·fu)·fv``."""
    H, W = grid.shape[0], grid.shape[1]
    for i in range(len(u_px)):
        u, v = u_px[i], v_px[i]
        if not (math.isfinite(u) and math.isfinite(v)):
            out[i, 0] = np.nan
            out[i, 1] = np.nan
            continue
        u = min(max(u, 0.0), W - 1.0)
        v = min(max(v, 0.0), H - 1.0)
        u0 = min(int(math.floor(u)), W - 2) if W > 1 else 0
        v0 = min(int(math.floor(v)), H - 2) if H > 1 else 0
        fu = u - u0
        fv = v - v0
        u1 = min(u0 + 1, W - 1)
        v1 = min(v0 + 1, H - 1)
        for k in range(2):
            top = grid[v0, u0, k] * (1 - fu) + grid[v0, u1, k] * fu
            bot = grid[v1, u0, k] * (1 - fu) + grid[v1, u1, k] * fu
            out[i, k] = top * (1 - fv) + bot * fv


def _check_hline(hline: HLine, rig: Rig) -> np.ndarray:
    rows = np.asarray(hline.row_px, np.float64)
    if rows.shape != (rig.ir_camera.width_px,):
        raise InputError(f"HLine.row_px: shape {rows.shape} does not match the IR image width "
                         f"{rig.ir_camera.width_px}")
    return rows


def hline_depth_m(hline: HLine, beta: float, rig: Rig) -> np.ndarray:
    """Depth of every H-line pixel: the ray–plane intersection z = My / (vy/vz − β).

    Parameters
    ----------
    hline : HLine
        Sub-pixel row per column, NaN where not found.
    beta : float
        The frame's H-plane ``y − My = β·z``; NaN gives all NaN.
    rig : Rig

    Returns
    -------
    ndarray (W,) float64
        z in metres, NaN where the line was not found or the ray does not meet the plane in
        front of the camera.
    """
    rows = _check_hline(hline, rig)
    W = len(rows)
    out = np.full(W, np.nan)
    if not np.isfinite(beta):
        return out
    c = np.flatnonzero(np.isfinite(rows))
    if len(c) == 0:
        return out
    vy = rays_at(rig, c.astype(np.float64), rows[c])[:, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        z = rig.my_m / (vy - float(beta))
    out[c] = np.where(z > 0, z, np.nan)
    return out


# ----------------------------------------------------------------------------------------------
# β from the reference strip
# ----------------------------------------------------------------------------------------------

def strip_beta_columns(hline: HLine, rig: Rig, silhouette: np.ndarray | None = None
                       ) -> tuple[np.ndarray, np.ndarray]:
    """β implied by every strip column where the H-line was found outside the silhouette.

    Returns
    -------
    cols : ndarray (K,) int64
    beta : ndarray (K,) float64
        (R_y − My) / R_z with R the ray's intersection with the strip's plane.
    """
    rows = _check_hline(hline, rig)
    c0, c1 = rig.reference_strip.columns_px
    cols = np.arange(c0, c1 + 1)
    r = rows[cols]
    ok = np.isfinite(r)
    if silhouette is not None:
        sil = np.asarray(silhouette, bool)
        if sil.shape != rig.ir_camera.shape:
            raise InputError(f"silhouette: shape {sil.shape} does not match the IR image "
                             f"{rig.ir_camera.shape}")
        H = sil.shape[0]
        ri = np.clip(np.round(np.nan_to_num(r)).astype(np.int64), 0, H - 1)
        # The band is a few pixels tall: a column counts only if the silhouette is clear there.
        clear = ~sil[ri, cols]
        for d in (-2, 2):
            clear &= ~sil[np.clip(ri + d, 0, H - 1), cols]
        ok &= clear
    cols, r = cols[ok], r[ok]
    if len(cols) == 0:
        return cols, np.zeros(0)
    ray = rays_at(rig, cols.astype(np.float64), r)
    ray3 = np.concatenate([ray, np.ones((len(cols), 1))], axis=1)
    z_r = rig.reference_strip.depth_m(ray3)
    with np.errstate(invalid="ignore", divide="ignore"):
        beta = ray[:, 1] - rig.my_m / z_r  # (z_R·vy − My) / z_R
    fin = np.isfinite(beta)
    return cols[fin], beta[fin]


def strip_beta(hline: HLine, rig: Rig, silhouette: np.ndarray | None = None, *,
               agree_px: float = 1.0, min_columns: int = 3, min_fraction: float = 0.3
               ) -> tuple[float, int]:
    """β of a frame from where its H-line crosses the reference strip.

    Parameters
    ----------
    hline : HLine
    rig : Rig
        ``rig.reference_strip`` gives the columns and the plane.
    silhouette : ndarray (H, W) bool, optional
        The IR foreground: strip columns where the line lies on it are not used (the subject
        in front of the strip).
    agree_px : float
        A column agrees with the others if its β lies within ``agree_px / fy`` of their median
        (the line's row moves by about ``Δβ·fy`` pixels for a change Δβ).
    min_columns : int
        Fewest agreeing columns for a measurement.
    min_fraction : float
        Fewest agreeing columns as a fraction of the strip's width.

    Returns
    -------
    beta : float
        Median β of the agreeing columns, NaN if too few.
    n_columns : int
        Number of agreeing columns.
    """
    cols, beta = strip_beta_columns(hline, rig, silhouette)
    c0, c1 = rig.reference_strip.columns_px
    need = max(int(min_columns), int(math.ceil(min_fraction * (c1 - c0 + 1))))
    if len(beta) < need:
        return float("nan"), int(len(beta))
    tol = agree_px / rig.ir_camera.fy_px
    med = np.median(beta)
    good = np.abs(beta - med) <= tol
    if good.sum() < need:
        return float("nan"), int(good.sum())
    return float(np.median(beta[good])), int(good.sum())


# ----------------------------------------------------------------------------------------------
# The sweep: a periodic, piecewise-linear β(t)
# ----------------------------------------------------------------------------------------------

def _cycle_shape(c: np.ndarray, rise: float) -> np.ndarray:
    """The unit cycle g(c), c in [0, 1): 0 → 1 linearly over [0, rise], back to 0 over the rest."""
    if rise >= 1.0 - 1e-9:
        return c
    if rise <= 1e-9:
        return 1.0 - c
    return np.where(c < rise, c / rise, (1.0 - c) / (1.0 - rise))


@dataclass(frozen=True)
class SweepModel:
    """A steady sweep: β(t) = β_lo + (β_hi − β_lo)·g(frac(t / T + φ)), t in IR frames.

    g rises linearly from 0 to 1 over the first ``rise`` of the cycle and falls back over the
    rest: ``rise`` = 0.5 is a symmetric triangle, 1 a sawtooth that rises and jumps back, 0 one
    that falls. With ``shape`` "sine", g(c) = (1 − cos 2πc) / 2 instead (a resonant mirror;
    ``rise`` is then 0.5 and unused). With ``angular`` the law holds for the mirror's tilt angle
    arctan β instead of β itself (a mirror turning at a constant rate).
    """

    period_frames: float
    """Length of one cycle, IR frames."""
    phase: float
    """Cycle fraction at frame 0, in [0, 1)."""
    rise: float
    """Fraction of the cycle spent rising, in [0, 1]."""
    lo: float
    """Lowest value of the cycle (β, or arctan β if ``angular``)."""
    hi: float
    """Highest value of the cycle."""
    angular: bool = False
    """Whether the cycle is linear in arctan β rather than in β."""
    rms_px: float = float("nan")
    """Robust RMS residual of the fit, in image rows (Δβ·fy)."""
    n_samples: int = 0
    """Number of samples fitted."""
    shape: str = "linear"
    """``"linear"`` (the piecewise-linear cycle of ``rise``) or ``"sine"``."""

    @property
    def waveform(self) -> str:
        """``"triangle"``, ``"sawtooth"``, ``"asymmetric"`` or ``"sine"`` (a name for reports)."""
        if self.shape == "sine":
            return "sine"
        if min(self.rise, 1 - self.rise) < 0.05:
            return "sawtooth"
        if abs(self.rise - 0.5) < 0.05:
            return "triangle"
        return "asymmetric"

    def beta(self, frame: np.ndarray | float) -> np.ndarray:
        """β at IR frame times (fractional frames allowed)."""
        t = np.asarray(frame, np.float64)
        c = np.mod(t / self.period_frames + self.phase, 1.0)
        g = 0.5 - 0.5 * np.cos(2.0 * np.pi * c) if self.shape == "sine" else _cycle_shape(c, self.rise)
        v = self.lo + (self.hi - self.lo) * g
        return np.tan(v) if self.angular else v


@numba.njit(cache=True, nogil=True)
def _cycle_g(c, rise):
    """:func:`_cycle_shape` of one phase ``c`` (the compiled fits' scalar form)."""
    if rise >= 1.0 - 1e-9:
        return c
    if rise <= 1e-9:
        return 1.0 - c
    if c < rise:
        return c / rise
    return (1.0 - c) / (1.0 - rise)


@numba.njit(cache=True, nogil=True)
def _fold_fit(t, y, freq, phase, rise):
    """Least-squares lo, hi for every (phase, rise) pair at a frequency.

    Returns
    -------
    sse, lo, hi : ndarray (P, R) float64
        The sum of squared residuals and the fitted cycle's ends (the amplitude is linear once
        phase and rise are fixed).
    """
    n, P, R = len(t), len(phase), len(rise)
    sse = np.zeros((P, R))
    lo = np.zeros((P, R))
    hi = np.zeros((P, R))
    ym = 0.0
    for i in range(n):
        ym += y[i]
    ym /= n
    syy = 0.0
    for i in range(n):
        syy += (y[i] - ym) ** 2
    c = np.empty(n)
    for p in range(P):
        for i in range(n):
            v = t[i] * freq + phase[p]
            c[i] = v - math.floor(v)
        for q in range(R):
            r = rise[q]
            sg = sgg = sgy = 0.0
            for i in range(n):
                g = _cycle_g(c[i], r)
                sg += g
                sgg += g * g
                sgy += g * (y[i] - ym)
            gm = sg / n
            var = sgg - sg * gm
            amp = sgy / var if var > 1e-12 else 0.0
            lo[p, q] = ym - amp * gm
            hi[p, q] = lo[p, q] + amp
            sse[p, q] = max(syy - 2.0 * amp * sgy + amp * amp * var, 0.0)
    return sse, lo, hi


@numba.njit(cache=True, nogil=True)
def _sweep_cost(t, y, scale, x, f_scale):
    """Soft-L1 cost of the sweep model ``x`` = (frequency, phase, rise, lo, hi) on the samples."""
    f, ph, rise, lo, hi = x[0], x[1], x[2], x[3], x[4]
    amp = hi - lo
    cost = 0.0
    for i in range(len(t)):
        c = t[i] * f + ph
        c -= math.floor(c)
        g = _cycle_g(c, rise)
        z = ((y[i] - lo - amp * g) * scale[i] / f_scale) ** 2
        cost += math.sqrt(1.0 + z) - 1.0
    return cost * f_scale * f_scale


@numba.njit(cache=True, nogil=True)
def _solve_spd(M, b, out) -> bool:
    """Solve M·out = b for a small symmetric positive definite M by Cholesky; False if M is
    not positive definite (to working precision)."""
    n = len(b)
    L = np.zeros((n, n))
    for j in range(n):
        d = M[j, j]
        for k in range(j):
            d -= L[j, k] * L[j, k]
        if not d > 1e-300:
            return False
        L[j, j] = math.sqrt(d)
        for i in range(j + 1, n):
            v = M[i, j]
            for k in range(j):
                v -= L[i, k] * L[j, k]
            L[i, j] = v / L[j, j]
    for i in range(n):
        v = b[i]
        for k in range(i):
            v -= L[i, k] * out[k]
        out[i] = v / L[i, i]
    for i in range(n - 1, -1, -1):
        v = out[i]
        for k in range(i + 1, n):
            v -= L[k, i] * out[k]
        out[i] = v / L[i, i]
    return True


@numba.njit(cache=True, nogil=True)
def _sweep_lm(t, y, scale, x0, free, lb, ub, x_scale, f_scale, max_iter):
    """Robust Levenberg–Marquardt fit of the sweep model, from ``x0``.

    Minimises Σ ρ(r_i²/f_scale²) with the soft-L1 loss ρ(z) = 2(√(1+z) − 1) of the residuals
    r_i = (y_i − lo − (hi − lo)·g(frac(t_i·f + φ))) · scale_i, over the parameters where
    ``free`` (the others stay at ``x0``), within [lb, ub]. Each step solves the Gauss–Newton
    normal equations with the loss's weights ρ'(z) = 1/√(1+z) (iteratively reweighted least
    squares) and the analytic Jacobian of the piecewise-linear cycle, damped in the variables
    x / x_scale and projected onto the bounds; a step that does not lower the cost raises the
    damping. Stops after ``max_iter`` steps, when no step lowers the cost, or when the cost
    changes by less than 1e-10 of itself.

    Returns
    -------
    ndarray (5,) float64
    """
    n = len(t)
    # Times about their mean: the phase then no longer moves with the frequency (the normal
    # equations of frequency and phase are nearly singular for times far from 0).
    tm = 0.0
    for i in range(n):
        tm += t[i]
    tm /= max(n, 1)
    t = t - tm
    x = x0.copy()
    x[1] += tm * x[0]
    cost = _sweep_cost(t, y, scale, x, f_scale)
    A = np.zeros((5, 5))
    b = np.zeros(5)
    J = np.zeros(5)
    du = np.zeros(5)
    lam = -1.0
    lam_min = 0.0
    for _ in range(max_iter):
        f, ph, rise, lo, hi = x[0], x[1], x[2], x[3], x[4]
        amp = hi - lo
        rr = min(max(rise, 1e-6), 1.0 - 1e-6)
        A[:, :] = 0.0
        b[:] = 0.0
        for i in range(n):
            c = t[i] * f + ph
            c -= math.floor(c)
            if rise >= 1.0 - 1e-9:
                g, dgc, dgr = c, 1.0, -c
            elif rise <= 1e-9:
                g, dgc, dgr = 1.0 - c, -1.0, 1.0 - c
            elif c < rise:
                g, dgc, dgr = c / rise, 1.0 / rise, -c / (rr * rr)
            else:
                g, dgc = (1.0 - c) / (1.0 - rise), -1.0 / (1.0 - rise)
                dgr = (1.0 - c) / ((1.0 - rr) * (1.0 - rr))
            s = scale[i]
            r = (y[i] - lo - amp * g) * s
            w = 1.0 / math.sqrt(1.0 + (r / f_scale) ** 2)
            # dr/d(x / x_scale)
            J[0] = -s * amp * dgc * t[i] * x_scale[0]
            J[1] = -s * amp * dgc * x_scale[1]
            J[2] = -s * amp * dgr * x_scale[2]
            J[3] = -s * (1.0 - g) * x_scale[3]
            J[4] = -s * g * x_scale[4]
            for p in range(5):
                if not free[p]:
                    continue
                b[p] -= w * J[p] * r
                for q in range(p, 5):
                    if free[q]:
                        A[p, q] += w * J[p] * J[q]
        for p in range(5):
            for q in range(p):
                A[p, q] = A[q, p]
            if not free[p]:
                A[p, p] = 1.0
        if lam < 0.0:
            d = 0.0
            for p in range(5):
                if free[p]:
                    d = max(d, A[p, p])
            lam_min = 1e-12 * max(d, 1e-12)
            lam = 1e9 * lam_min
        moved = False
        new = x.copy()
        new_cost = cost
        for _try in range(40):
            M = A.copy()
            for p in range(5):
                if free[p]:
                    M[p, p] += lam
            if not _solve_spd(M, b, du):
                lam *= 4.0
                continue
            for p in range(5):
                new[p] = min(max(x[p] + du[p] * x_scale[p], lb[p]), ub[p]) if free[p] else x[p]
            new_cost = _sweep_cost(t, y, scale, new, f_scale)
            if new_cost < cost:
                moved = True
                lam = max(lam / 3.0, lam_min)
                break
            lam *= 4.0
        if not moved:
            break
        done = cost - new_cost <= 1e-10 * cost
        x[:] = new
        cost = new_cost
        if done:
            break
    x[1] -= tm * x[0]
    return x


def _robust_sigma(r: np.ndarray) -> float:
    return float(1.4826 * np.median(np.abs(r - np.median(r)))) if len(r) else float("nan")


def _period_candidates(t: np.ndarray, y: np.ndarray, f_lo: float, f_hi: float, n: int) -> list[float]:
    """Frequencies (cycles per frame) of the strongest periodogram peaks in [f_lo, f_hi].

    Frames are integer times, so the series is laid on an integer grid with its gaps zero-filled
    (after removing the mean) and transformed with a padded FFT; other times fall back to the
    Lomb–Scargle periodogram.
    """
    yc = y - y.mean()
    ti = np.round(t - t.min()).astype(np.int64)
    if np.allclose(t - t.min(), ti):
        grid = np.zeros(int(ti.max()) + 1)
        grid[ti] = yc
        n_fft = 1 << int(np.ceil(np.log2(max(16 * len(grid), 256))))
        power = np.abs(np.fft.rfft(grid, n_fft)) ** 2
        freqs = np.arange(len(power)) / n_fft
    else:
        from scipy.signal import lombscargle

        span = float(t.max() - t.min())
        freqs = np.linspace(f_lo, f_hi, int(np.clip(10 * span * (f_hi - f_lo), 64, 20000)))
        power = lombscargle(t, yc, 2 * np.pi * freqs, precenter=False)
    sel = (freqs >= f_lo) & (freqs <= f_hi)
    freqs, power = freqs[sel], power[sel]
    if len(power) < 3:
        return []
    peak = np.flatnonzero((power[1:-1] >= power[:-2]) & (power[1:-1] >= power[2:])) + 1
    peak = peak[np.argsort(power[peak])[::-1]][:n]
    return [float(f) for f in freqs[peak]]


def fit_sweep(frames: np.ndarray, betas: np.ndarray, *, fy_px: float,
              nominal_period_frames: float | None = None, min_period_frames: float = 2.5,
              max_period_frames: float | None = None, min_cycles: float = 1.5,
              min_samples: int = 10, max_rms_px: float = 1.0, n_candidates: int = 3,
              angular: bool | None = None, init: SweepModel | None = None,
              max_phase_gap: float = 0.35, max_steps: int = 100, freq_starts: int = 2,
              sine: bool = True) -> SweepModel | None:
    """Fit a steady sweep to measured β.

    Parameters
    ----------
    frames : ndarray (N,) float
        IR frame index of each measurement (its mid-exposure time in frames).
    betas : ndarray (N,) float
        Measured β; NaN entries are ignored.
    fy_px : float
        The IR camera's vertical focal length: residuals are judged in image rows (Δβ·fy).
    nominal_period_frames : float, optional
        The rig's nominal period (``ir_fps / sweep_hz``), tried as one more candidate; the fit
        does not rely on it.
    min_period_frames, max_period_frames : float
        Range of periods searched; the maximum defaults to the span of the samples divided by
        ``min_cycles``.
    min_cycles : float
        The samples must span at least this many cycles of a candidate period.
    min_samples : int
        Fewest samples to fit at all.
    max_rms_px : float
        A fit whose robust RMS residual exceeds this many rows is refused (None returned).
    n_candidates : int
        Number of periodogram peaks refined by the full fit.
    angular : bool, optional
        Fit the cycle as linear in β (False), in arctan β (True), or choose (None, the default):
        arctan β is tried only if β itself fits worse than a third of ``max_rms_px``.
    init : SweepModel, optional
        A previous fit: refined first, and kept if it still fits (the full search is skipped).
    max_phase_gap : float
        The samples must cover the cycle: no gap between the phases of consecutive samples may
        exceed this fraction of a cycle (half a cycle unseen leaves the waveform open).
    max_steps : int
        Most Levenberg–Marquardt steps of one refinement (:func:`_sweep_lm`; a warm start
        takes a few, a refinement from the grid some tens).
    freq_starts : int
        The full search refines its best candidate again from this many frequencies on either
        side, spaced so that the ends of the span move by a quarter cycle (the robust cost has
        local minima where a sample sits on the wrong side of a corner of the cycle); the best
        fit is kept. 0: the candidates only.
    sine : bool
        Where no piecewise-linear cycle fits within a third of ``max_rms_px``, also fit a
        sinusoid (a resonant mirror's sweep) at the same period candidates, and keep it if it
        fits better (default True).

    Returns
    -------
    SweepModel or None
        None if there are too few samples, no period fits, or the residual is too large.

    Notes
    -----
    The period comes from a periodogram of the gappy series (an FFT of the frames with the
    gaps zero-filled, or Lomb–Scargle for other times), which allows the frames where the line
    is out of view or the strip hidden; each of its strongest peaks, and the nominal period, is
    refined by a grid over phase and rise (the amplitude is linear given those) and then a
    robust nonlinear least-squares fit of all five parameters (soft-L1 loss, so that a frame
    taken during a sawtooth's fly-back does not pull the fit; a compiled Levenberg–Marquardt
    with the analytic Jacobian, :func:`_sweep_lm`, about a millisecond, so that a refit in the
    stream delays no frame). A rise that the samples leave
    open (turning points out of view) is set to the physical 0.5 (triangle) or 0/1 (instant
    fly-back) when that fits nearly as well.
    """
    t = np.asarray(frames, np.float64)
    b = np.asarray(betas, np.float64)
    ok = np.isfinite(t) & np.isfinite(b)
    t, b = t[ok], b[ok]
    if len(t) < min_samples:
        return None
    span = float(t.max() - t.min())
    if span <= 0:
        return None
    p_max = span / min_cycles if max_period_frames is None else min(max_period_frames, span / min_cycles)
    if nominal_period_frames and span >= nominal_period_frames and p_max < 1.2 * nominal_period_frames:
        # The rig's nominal period lets one cycle of samples suffice: search up to just above it.
        p_max = 1.2 * nominal_period_frames
    if p_max <= min_period_frames:
        return None
    f_lo, f_hi = 1.0 / p_max, min(0.5, 1.0 / min_period_frames)
    phases = np.linspace(0.0, 1.0, 48, endpoint=False)
    rises = np.linspace(0.0, 1.0, 21)
    lb = np.array([f_lo * 0.9, -np.inf, 0.0, -np.inf, -np.inf])
    ub = np.array([f_hi * 1.1, np.inf, 1.0, np.inf, np.inf])
    x_scale = np.array([1.0 / max(span, 1.0), 0.05, 0.05, 0.01, 0.01])
    physical = (0.5, 0.0, 1.0)

    def grid_start(y, f0, rise_grid):
        sse, lo, hi = _fold_fit(t, y, f0, phases, rise_grid)
        k = np.unravel_index(np.argmin(sse), sse.shape)
        return np.array([np.clip(f0, lb[0], ub[0]), phases[k[0]], rise_grid[k[1]], lo[k], hi[k]])

    def refine(y, scale, x0, fix_rise):
        free = np.array([True, True, not fix_rise, True, True])

        def resid(xf):
            x = x0.copy()
            x[free] = xf
            c = np.mod(t * x[0] + x[1], 1.0)
            return (y - (x[3] + (x[4] - x[3]) * _cycle_shape(c, x[2]))) * scale

        xs = np.clip(x0, lb, ub)
        xf = _sweep_lm(t, y, scale, xs, free, lb, ub, x_scale, 0.5, max_steps)[free]
        x = x0.copy()
        x[free] = xf
        r = resid(xf)
        sig = _robust_sigma(r)
        inl = np.abs(r) <= max(3.0 * sig, 0.5)
        cost = float(np.sqrt(np.mean(r[inl] ** 2))) if inl.any() else np.inf
        if inl.mean() < 0.8:  # a model must explain most samples, not just a few
            cost = np.inf
        return x, cost

    def fit_at(y, scale, f0, shifts):
        """The best refinement from the grid's start at f0 + k·¼/span, k in ``shifts``."""
        best_x, best_c = None, np.inf
        for k in shifts:
            f = f0 + k * 0.25 / span
            if k and not lb[0] <= f <= ub[0]:
                continue
            x, cost = refine(y, scale, grid_start(y, f, rises), False)
            # Where the samples leave the turning points unseen (the line out of view), any rise
            # between the last samples fits: prefer the physical ones — a symmetric triangle or
            # an instant fly-back — unless they fit clearly worse.
            for r_fix in physical:
                if min(abs(x[2] - r_fix), abs(1.0 - x[2] - r_fix)) > 0.35:
                    continue
                xr, cr = refine(y, scale, grid_start(y, f, np.array([r_fix])), True)
                if cr <= max(1.1 * cost, cost + 0.05):
                    x, cost = xr, cr
                    break
            if best_x is None or cost < best_c:
                best_x, best_c = x, cost
        return best_x, best_c

    def space(ang):
        y = np.arctan(b) if ang else b
        return y, (fy_px * (1.0 + b * b) if ang else np.full(len(b), fy_px))  # rows per unit y

    def covered(x) -> bool:
        ph = np.sort(np.mod(t * x[0] + x[1], 1.0))
        gaps = np.diff(np.concatenate([ph, ph[:1] + 1.0]))
        return bool(gaps.max() <= max_phase_gap)

    def model(x, cost, ang):
        lo_, hi_, rise, ph = float(x[3]), float(x[4]), float(x[2]), float(x[1])
        if hi_ < lo_:  # the same cycle read upside down: 1 − g(c) is g(c − r), rise 1 − r
            lo_, hi_ = hi_, lo_
            ph, rise = ph - rise, 1.0 - rise
        return SweepModel(period_frames=float(1.0 / x[0]), phase=float(np.mod(ph, 1.0)),
                          rise=rise, lo=lo_, hi=hi_, angular=ang, rms_px=cost, n_samples=int(len(t)))

    def sine_lin(y, scale, f):
        """(m, A, B) at each frequency of ``f`` (array) by iteratively reweighted least squares
        with the soft-L1 loss of ``refine`` (f_scale half a row), and that loss."""
        f = np.atleast_1d(np.asarray(f, np.float64))
        w = 2.0 * np.pi * f[:, None] * t[None, :]
        M = np.stack([np.broadcast_to(scale, w.shape), np.cos(w) * scale, np.sin(w) * scale],
                     axis=2)                                            # (G, N, 3)
        ys = y * scale
        wt = np.ones(w.shape)
        Mt = M.transpose(0, 2, 1)                                       # (G, 3, N)
        for _ in range(5):
            Mw = Mt * wt[:, None, :]
            coef = np.linalg.solve(Mw @ M + 1e-12 * np.eye(3), (Mw @ ys)[..., None])
            r = (ys[None, :] - (M @ coef)[..., 0]) / 0.5
            wt = 1.0 / np.sqrt(1.0 + r * r)
        coef = coef[..., 0]
        return coef, np.sum(2.0 * (np.sqrt(1.0 + r * r) - 1.0), axis=1)

    def sine_fit(y, scale, f0, rel):
        """Robust fit of y = m + A cos 2πft + B sin 2πft with f within ``rel`` of f0: a grid
        over f, then golden-section search (the rest is linear given f); the cost of
        ``refine``. Returns ((f, m, A, B), cost)."""
        grid = f0 * (1.0 + np.linspace(-rel, rel, 1 + 2 * int(math.ceil(rel * span * 8.0))))
        grid = grid[(grid >= lb[0]) & (grid <= ub[0])]
        if not len(grid):
            return np.array([f0, 0.0, 0.0, 0.0]), np.inf
        k = int(np.argmin(sine_lin(y, scale, grid)[1]))
        a_, b_ = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
        g = 0.5 * (math.sqrt(5.0) - 1.0)
        c_, d_ = b_ - g * (b_ - a_), a_ + g * (b_ - a_)
        fc, fd = sine_lin(y, scale, c_)[1][0], sine_lin(y, scale, d_)[1][0]
        for _ in range(25):
            if fc < fd:
                b_, d_, fd = d_, c_, fc
                c_ = b_ - g * (b_ - a_)
                fc = sine_lin(y, scale, c_)[1][0]
            else:
                a_, c_, fc = c_, d_, fd
                d_ = a_ + g * (b_ - a_)
                fd = sine_lin(y, scale, d_)[1][0]
        f = 0.5 * (a_ + b_)
        coef = sine_lin(y, scale, f)[0][0]
        x = np.array([f, coef[0], coef[1], coef[2]])
        wv = 2.0 * np.pi * f * t
        r = (y - (coef[0] + coef[1] * np.cos(wv) + coef[2] * np.sin(wv))) * scale
        sig = _robust_sigma(r)
        inl = np.abs(r) <= max(3.0 * sig, 0.5)
        cost = float(np.sqrt(np.mean(r[inl] ** 2))) if inl.any() else np.inf
        if inl.mean() < 0.8:
            cost = np.inf
        return x, cost

    def sine_x(x):
        """A sine fit (f, m, A, B) in the model's convention, as (f, phase, lo, hi)."""
        R = float(np.hypot(x[2], x[3]))
        psi = float(np.arctan2(x[3], x[2]))
        return float(x[0]), float(np.mod(0.5 - psi / (2.0 * np.pi), 1.0)), float(x[1]) - R, float(x[1]) + R

    def sine_model(x, cost, ang):
        f, ph, lo_, hi_ = sine_x(x)
        return SweepModel(period_frames=1.0 / f, phase=ph, rise=0.5, lo=lo_, hi=hi_, angular=ang,
                          rms_px=cost, n_samples=int(len(t)), shape="sine")

    def sine_covered(x) -> bool:
        return covered(np.array([x[0], sine_x(x)[1]]))

    # Warm start: refine the previous model.
    if (init is not None and init.shape == "sine"
            and f_lo * 0.9 <= 1.0 / init.period_frames <= f_hi * 1.1):
        y, scale = space(init.angular)
        x, cost = sine_fit(y, scale, 1.0 / init.period_frames, 0.01)
        if cost <= max_rms_px and 1.0 / x[0] <= p_max * 1.05 and sine_covered(x):
            return sine_model(x, cost, init.angular)
    elif init is not None and f_lo * 0.9 <= 1.0 / init.period_frames <= f_hi * 1.1:
        y, scale = space(init.angular)
        x0 = np.array([1.0 / init.period_frames, init.phase, init.rise, init.lo, init.hi])
        x, cost = refine(y, scale, x0, any(abs(init.rise - r) < 1e-9 for r in physical))
        if cost <= max_rms_px and 1.0 / x[0] <= p_max * 1.05 and covered(x):
            return model(x, cost, init.angular)

    # Period candidates: the strongest peaks of the periodogram of the gappy series.
    cands = _period_candidates(t, b, f_lo, f_hi, n_candidates)
    if nominal_period_frames and min_period_frames <= nominal_period_frames <= p_max:
        cands.append(1.0 / nominal_period_frames)
    if not cands:
        return None

    best: SweepModel | None = None
    best_cost = np.inf
    for ang in ((False, True) if angular is None else (bool(angular),)):
        if ang and angular is None and best_cost <= max_rms_px / 3.0:
            break
        y, scale = space(ang)
        pass_best, pass_f0 = np.inf, None
        for f0 in cands:
            x, cost = fit_at(y, scale, f0, (0,))
            if cost < pass_best:
                pass_best, pass_f0 = cost, f0
            if cost < best_cost and 1.0 / x[0] <= p_max * 1.05 and covered(x):
                best_cost = cost
                best = model(x, cost, ang)
        # The cost jumps where a sample crosses a corner of the cycle (a sawtooth's fly-back),
        # so a refinement can stop in a local minimum with samples on the wrong side of it:
        # the best candidate is refined again from frequencies that move the ends of the span
        # by quarter cycles.
        if freq_starts > 0 and pass_f0 is not None:
            shifts = [k for k in range(-freq_starts, freq_starts + 1) if k]
            x, cost = fit_at(y, scale, pass_f0, shifts)
            if cost < best_cost and 1.0 / x[0] <= p_max * 1.05 and covered(x):
                best_cost = cost
                best = model(x, cost, ang)
    if sine and not best_cost <= max_rms_px / 3.0:
        # No piecewise-linear cycle fits closely: a sinusoid (a resonant mirror), at the same
        # period candidates, in β and in arctan β.
        for ang in ((False, True) if angular is None else (bool(angular),)):
            y, scale = space(ang)
            for f0 in cands:
                x, cost = sine_fit(y, scale, f0, 0.1)
                if cost < best_cost and 1.0 / x[0] <= p_max * 1.05 and sine_covered(x):
                    best_cost = cost
                    best = sine_model(x, cost, ang)
    if best is None or not best_cost <= max_rms_px:
        return None
    return best


class SweepTracker:
    """Streaming sweep model: measured β in, predicted β out, with bounded memory.

    Holds at most ``max_samples`` recent measurements and refits after every ``refit_every``
    new ones (less often while no model fits: the full search is the expensive part).

    Parameters
    ----------
    rig : Rig
        ``ir_camera.fy_px`` scales residuals; ``laser.sweep_hz`` (optional) adds the nominal
        period as a candidate.
    max_samples : int
        Measurements kept (the oldest are dropped).
    refit_every : int
        Refit after this many new measurements.
    max_rms_px, min_cycles : float
        Passed to :func:`fit_sweep`.
    """

    def __init__(self, rig: Rig, *, max_samples: int = 600, refit_every: int = 10,
                 max_rms_px: float = 1.0, min_cycles: float = 1.5):
        self.rig = rig
        self.fy = rig.ir_camera.fy_px
        hz = rig.laser.sweep_hz
        self.nominal = rig.timing.ir_fps_hz / hz if hz else None
        self.samples: deque[tuple[int, float]] = deque(maxlen=max_samples)
        self.refit_every = refit_every
        self.max_rms_px = max_rms_px
        self.min_cycles = min_cycles
        self.model: SweepModel | None = None
        self._new = 0
        self._wait = refit_every

    def add(self, frame: int, beta: float) -> None:
        """Record a measured β (NaN ignored)."""
        if np.isfinite(beta):
            self.samples.append((int(frame), float(beta)))
            self._new += 1
            if self._new >= self._wait:
                self.refit()

    def refit(self) -> SweepModel | None:
        """Fit the model to the samples held now."""
        self._new = 0
        if len(self.samples) < 2:
            return self.model
        arr = np.asarray(self.samples, np.float64)
        m = fit_sweep(arr[:, 0], arr[:, 1], fy_px=self.fy, nominal_period_frames=self.nominal,
                      max_rms_px=self.max_rms_px, min_cycles=self.min_cycles, init=self.model)
        if m is not None:
            self.model = m
            # A model that fits many samples changes little with a few more: refit less often
            # as the samples grow (at most every 4·refit_every), which bounds the cost.
            self._wait = int(min(max(self.refit_every, len(self.samples) // 4), 4 * self.refit_every))
        else:
            # No fit yet (too short a span, or no steady sweep): wait longer before the next
            # full search, which is the expensive part.
            self._wait = min(2 * self._wait, 8 * self.refit_every)
        return self.model

    def predict(self, frame: int | float) -> float:
        """β predicted at a frame, NaN if there is no model yet.

        Refits only while there is no model, and then at most every ``refit_every // 2`` new
        samples (:meth:`add` refits otherwise): a refit on every prediction ran the full period
        search on every frame while no model existed, which dominated the identification's cost."""
        if self.model is None and self._new >= max(1, self.refit_every // 2):
            self.refit()
        if self.model is None:
            return float("nan")
        return float(self.model.beta(frame))
