"""The simulated rig's IR light sources: the stripe screen and the swept laser.

Both are described physically (positions in metres, the screen's stripe period, the bulb's size,
the mirror's sweep) and evaluated per surface point, independently of the reconstruction code,
so that the ground truth cannot share a mistake with what it tests.

Stripe light
    A bulb of half-width ``bulb_radius_m`` centred at S lights the scene through a screen in the
    plane z = ``screen_distance_m`` (the screen is parallel to the image plane, its stripes are
    vertical). A screen point x_s lies on the vertical plane through S with
    α = (Sx − x_s) / screen_distance_m (Eq. 3 with z = screen distance), so the pattern is
    periodic in α with period ``stripe_period_m / screen_distance_m``. A surface point sees the
    bulb through an interval of the screen; the fraction of that interval that is open is its
    illumination — a soft edge whose width grows with the bulb.

Laser
    The fan is a plane through the mirror axis (parallel to x through M); its tilt β follows the
    mirror's sweep β(t). The image integrates the line over the exposure, so a point is lit in
    proportion to the time the plane spends within the laser's thickness of it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np


@dataclass(frozen=True)
class StripeScreen:
    """Vertical stripes in front of a point-like bulb (all lengths in metres)."""

    sx_m: float
    """x of the bulb's centre S (S = (Sx, Sy, 0) in IR-camera coordinates)."""
    screen_distance_m: float = 0.5
    """Distance from the bulb to the screen along z."""
    stripe_period_m: float = 0.0138
    """Period of the stripe pattern on the screen (one open and one opaque stripe)."""
    duty: float = 0.5
    """Open fraction of a period."""
    phase_m: float = 0.0
    """Offset of the first open stripe's right edge from x = Sx on the screen."""
    bulb_radius_m: float = 0.0012
    """Half-width of the bulb along x; sets the softness of the stripe edges."""
    dark_level: float = 0.04
    """Transmission of the opaque stripes (light that leaks through), 0..1."""

    @property
    def alpha_period(self) -> float:
        """Period of the pattern in α (unitless)."""
        return self.stripe_period_m / self.screen_distance_m

    def _alpha0(self) -> float:
        return -self.phase_m / self.screen_distance_m

    def transmission(self, alpha: np.ndarray, depth_m: np.ndarray) -> np.ndarray:
        """Fraction of the bulb seen through the screen from points with the given α and depth.

        Parameters
        ----------
        alpha : ndarray
            α = (Sx − x) / z of each surface point (Eq. 4).
        depth_m : ndarray
            z of each surface point, metres.

        Returns
        -------
        ndarray of float64, in [dark_level, 1]
        """
        a = np.asarray(alpha, dtype=np.float64)
        z = np.broadcast_to(np.asarray(depth_m, dtype=np.float64), a.shape)
        out = _transmission_kernel(a.ravel(), np.ascontiguousarray(z).ravel(), self.screen_distance_m,
                                   self.bulb_radius_m, self.alpha_period, self.duty * self.alpha_period,
                                   self._alpha0(), self.dark_level)
        return out.reshape(a.shape)

    def edges(self, alpha_min: float, alpha_max: float) -> list[tuple[int, int, float]]:
        """Every stripe-edge plane with α in [alpha_min, alpha_max], as (edge, polarity, α).

        Polarity is read left to right in the IR image, where α decreases (x/z grows with the
        column): leaving an open interval through its lower α end goes bright→dark (−1), entering
        through its upper end goes dark→bright (+1). ``edge`` is an integer that orders the planes
        by α (even: lower end of an open stripe, odd: upper end).
        """
        P = self.alpha_period
        w = self.duty * P
        a0 = self._alpha0()
        k0 = int(np.floor((alpha_min - a0) / P)) - 1
        k1 = int(np.ceil((alpha_max - a0) / P)) + 1
        out = []
        for k in range(k0, k1 + 1):
            lo, hi = a0 + k * P, a0 + k * P + w
            if alpha_min <= lo <= alpha_max:
                out.append((2 * k, -1, float(lo)))
            if alpha_min <= hi <= alpha_max:
                out.append((2 * k + 1, +1, float(hi)))
        return out


@numba.njit(cache=True, nogil=True)
def _open_integral(a, P, w, a0):
    """∫ open(α') dα' from α0 to a. Open intervals are [α0 + k·P, α0 + k·P + w], so the integral
    is k·w + min(r, w) with k, r the period index and remainder of a − α0."""
    x = a - a0
    k = np.floor(x / P)
    r = x - k * P
    return k * w + min(r, w)


@numba.njit(cache=True, nogil=True)
def _transmission_kernel(alpha, z, D, bulb, P, w, a0, dark):
    out = np.empty(alpha.shape[0])
    for i in range(alpha.shape[0]):
        zi = max(z[i], D * 1.01)
        # Half-width, in α, of the screen interval through which the point sees the bulb.
        h = max(bulb * (1.0 - D / zi) / D, 1e-9)
        frac = (_open_integral(alpha[i] + h, P, w, a0) - _open_integral(alpha[i] - h, P, w, a0)) / (2.0 * h)
        out[i] = dark + (1.0 - dark) * min(max(frac, 0.0), 1.0)
    return out


WAVEFORMS = ("triangle", "sawtooth", "sine")
"""The sweep waveforms the simulator renders."""


@dataclass(frozen=True)
class Sweep:
    """The laser plane's tilt β(t) for a mirror turning at a steady rate.

    ``waveform`` is ``"triangle"`` (up and down, as an oscillating mirror or a mirror read on both
    flanks gives), ``"sawtooth"`` (a polygon mirror: one direction, then a jump back) or
    ``"sine"`` (a resonant galvanometer mirror: β − β_min ∝ 1 − cos 2πc, slow at the ends).
    """

    beta_min: float
    """Lowest β of the sweep (the laser highest in the image)."""
    beta_max: float
    """Highest β of the sweep."""
    sweep_hz: float = 2.0
    """Full cycles per second."""
    waveform: str = "triangle"
    phase: float = 0.0
    """Phase of the cycle at t = 0, in cycles (0..1)."""

    def __post_init__(self) -> None:
        if self.waveform not in WAVEFORMS:
            raise ValueError(f"sweep waveform must be one of {', '.join(WAVEFORMS)}, "
                             f"got {self.waveform!r}")
        if not self.beta_max > self.beta_min:
            raise ValueError("sweep beta_max must exceed beta_min")
        if not self.sweep_hz > 0:
            raise ValueError("sweep_hz must be positive")

    def beta(self, t_s: np.ndarray | float) -> np.ndarray:
        """β at times t (seconds)."""
        c = np.mod(np.asarray(t_s, dtype=np.float64) * self.sweep_hz + self.phase, 1.0)
        if self.waveform == "triangle":
            f = 1.0 - np.abs(2.0 * c - 1.0)  # 0 → 1 → 0 over a cycle
        elif self.waveform == "sine":
            f = 0.5 - 0.5 * np.cos(2.0 * np.pi * c)
        else:
            f = c
        return self.beta_min + (self.beta_max - self.beta_min) * f

    @property
    def speed_per_s(self) -> float:
        """|dβ/dt| on the sweep's linear parts (the sine's mean over a cycle)."""
        k = 1.0 if self.waveform == "sawtooth" else 2.0
        return k * (self.beta_max - self.beta_min) * self.sweep_hz


def laser_exposure(beta_point: np.ndarray, sweep: Sweep, t_mid_s: float, exposure_s: float,
                   thickness_beta: float, n_steps: int = 24) -> np.ndarray:
    """Time-integrated laser light at points of plane tilt ``beta_point`` over one exposure.

    The line's cross-section is a Gaussian of standard deviation ``thickness_beta`` (in β units).
    The result is normalised so that a point swept through at constant speed, far from the ends
    of the exposure, receives 1 in the band's plateau (when the band is wider than the line).

    Returns
    -------
    ndarray, same shape as ``beta_point``, float64 >= 0
    """
    ts = t_mid_s + (np.arange(n_steps) + 0.5) / n_steps * exposure_s - 0.5 * exposure_s
    betas = sweep.beta(ts)  # (n,)
    bp = np.asarray(beta_point, dtype=np.float64)
    acc = np.zeros_like(bp)
    for b in betas:
        d = (bp - b) / thickness_beta
        acc += np.exp(-0.5 * d * d)
    # Plateau level of a swept Gaussian: (1/T)·∫ exp(-½((β-vt)/σ)²) dt · n/T ... expressed per step.
    sweep_per_step = sweep.speed_per_s * exposure_s / n_steps
    plateau = np.sqrt(2.0 * np.pi) * thickness_beta / max(sweep_per_step, 1e-12)
    return acc / max(plateau, 1.0)
