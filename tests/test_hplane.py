"""The sweep model of irdepth.hplane against a known sweep: the fit's parameters, and the
streaming tracker's predictions frame by frame, as the identification uses it (a measured β
checked against the prediction, then added; a prediction for every frame).

The sweeps are irdepth.sim.lights.Sweep (the simulator's), sampled at the IR frame times, seen
only while the line is in the image and the strip not hidden, with noise and gross outliers.
"""
from __future__ import annotations

import numpy as np
import pytest

from irdepth.hplane import SweepTracker, fit_sweep
from irdepth.rig import default_rig
from irdepth.sim.lights import Sweep

W, H = 320, 240
FPS = 30.0
TRUE_HZ = 2.13            # the rig's nominal rate is 2 Hz: the fit must find the true one
# Tolerances, in one place (rows are |Δβ|·fy).
MAX_ERR_PX = 0.5          # any prediction
MEDIAN_ERR_PX = 0.05      # median prediction, with 0.1-row noise
PERIOD_FRAMES = 0.01
CHECK_PX = 4.0            # IdentifyConfig.sweep_check_px


def _samples(waveform: str, n: int, seed: int):
    """True β per frame, the frames where the line is in view, and the measured β (NaN where
    the strip is hidden or the line out of view; 0.1-row noise; 3 % gross outliers: the
    subject in front of the strip, outside the silhouette)."""
    rig = default_rig(W, H)
    fy = rig.ir_camera.fy_px
    sweep = Sweep(beta_min=-0.33, beta_max=0.65, sweep_hz=TRUE_HZ, waveform=waveform, phase=0.2)
    t = np.arange(n)
    beta = sweep.beta(t / FPS)
    rng = np.random.default_rng(seed)
    seen = (beta > -0.28) & (beta < 0.55)
    hidden = ((t >= 60) & (t < 95)) | ((t >= 150) & (t < 175))
    meas = beta + rng.normal(0.0, 0.1 / fy, n)
    out = rng.uniform(size=n) < 0.03
    meas[out] += rng.choice([-1.0, 1.0], out.sum()) * rng.uniform(10.0, 60.0, out.sum()) / fy
    meas[~seen | hidden] = np.nan
    return rig, fy, t, beta, seen, meas


def _jump_frames(beta: np.ndarray) -> np.ndarray:
    """Frames next to a sawtooth's fly-back (the true β jumps between neighbours): which side
    of the jump a frame lies on is a fraction of a frame of phase, not a prediction error."""
    big = np.abs(np.diff(beta)) > 0.5 * (beta.max() - beta.min())
    near = np.zeros(len(beta), bool)
    near[:-1] |= big
    near[1:] |= big
    return near


@pytest.mark.parametrize("waveform", ["triangle", "sawtooth", "sine"])
def test_tracker_predictions_against_the_true_sweep(waveform):
    """Streaming over 8 s (two hidden spans, outliers): from the first model on, the causal
    prediction of every frame with the line in view is within half a row of the truth
    (median under 0.05 rows), the outliers are rejected by the check, and the model has the
    true period and waveform."""
    rig, fy, t, beta, seen, meas = _samples(waveform, 240, seed=11)
    tr = SweepTracker(rig)
    pred = np.full(len(t), np.nan)
    rejected = 0
    for i in t:
        b = meas[i]
        if np.isfinite(b) and tr.model is not None:
            p = tr.predict(i)
            if np.isfinite(p) and abs(b - p) * fy > CHECK_PX:
                b, rejected = np.nan, rejected + 1
        tr.add(i, b)
        pred[i] = tr.predict(i)
    first = int(np.flatnonzero(np.isfinite(pred))[0])
    assert first <= 30                                       # about 1.5 periods of samples
    judge = seen & (t >= first) & ~_jump_frames(beta)
    err = np.abs(pred - beta)[judge] * fy
    assert np.isfinite(err).all()
    assert err.max() < MAX_ERR_PX
    assert np.median(err) < MEDIAN_ERR_PX
    # Every gross outlier after the first model is caught by the check.
    gross = np.isfinite(meas) & (np.abs(meas - beta) * fy > 2 * CHECK_PX) & (t > first)
    assert gross.sum() >= 2
    assert rejected >= gross.sum()
    m = tr.model
    assert abs(m.period_frames - FPS / TRUE_HZ) < PERIOD_FRAMES
    assert m.waveform == waveform
    assert m.rms_px < 0.2


def test_fit_recovers_a_sine_sweep():
    """A resonant mirror's sinusoidal sweep (seen only between β −0.28 and 0.55 of its −0.33 to
    0.65): the fit is a sine with the true period, its unseen extremes within half a row, and
    every prediction within half a row; no piecewise-linear cycle fits it (refused without the
    sine)."""
    rig, fy, t, beta, seen, meas = _samples("sine", 240, seed=12)
    ok = np.isfinite(meas)
    m = fit_sweep(t[ok], meas[ok], fy_px=fy, nominal_period_frames=FPS / 2.0)
    assert m is not None and m.waveform == "sine"
    assert abs(m.period_frames - FPS / TRUE_HZ) < PERIOD_FRAMES
    assert abs(m.lo - -0.33) * fy < MAX_ERR_PX
    assert abs(m.hi - 0.65) * fy < MAX_ERR_PX
    err = np.abs(m.beta(t) - beta)[seen] * fy
    assert err.max() < MAX_ERR_PX
    assert fit_sweep(t[ok], meas[ok], fy_px=fy, nominal_period_frames=FPS / 2.0,
                     sine=False) is None
    # The warm start keeps it.
    warm = fit_sweep(t[ok], meas[ok], fy_px=fy, nominal_period_frames=FPS / 2.0, init=m)
    assert warm is not None and warm.waveform == "sine"
    assert np.max(np.abs(warm.beta(t) - m.beta(t))) * fy < 0.01


@pytest.mark.parametrize("waveform", ["triangle", "sawtooth"])
def test_fit_recovers_the_sweep_parameters(waveform):
    """One fit of the whole capture: period, rise fraction and slope of the flanks against
    the truth, and for the triangle both ends of the cycle (the flanks extrapolated past the
    frames where the line leaves the image meet there; a sawtooth's fly-back, unseen, can lie
    anywhere between the last samples, which moves its ends along the flank)."""
    rig, fy, t, beta, seen, meas = _samples(waveform, 240, seed=12)
    ok = np.isfinite(meas)
    m = fit_sweep(t[ok], meas[ok], fy_px=fy, nominal_period_frames=FPS / 2.0)
    assert m is not None
    assert abs(m.period_frames - FPS / TRUE_HZ) < PERIOD_FRAMES
    rise = 0.5 if waveform == "triangle" else 1.0
    assert abs(m.rise - rise) < 0.01
    slope = (0.65 + 0.33) / (rise * FPS / TRUE_HZ)           # β per frame on the rising flank
    assert abs((m.hi - m.lo) / (m.rise * m.period_frames) / slope - 1.0) < 0.002
    if waveform == "triangle":
        assert abs(m.lo - -0.33) * fy < MAX_ERR_PX
        assert abs(m.hi - 0.65) * fy < MAX_ERR_PX
    err = np.abs(m.beta(t) - beta)[seen & ~_jump_frames(beta)] * fy
    assert err.max() < MAX_ERR_PX


def test_fit_warm_start_keeps_the_model():
    """Refitting from the previous model with a few more samples (the tracker's warm start)
    gives the same sweep as the full search, to a hundredth of a row."""
    rig, fy, t, beta, seen, meas = _samples("triangle", 240, seed=13)
    ok = np.isfinite(meas)
    early = ok & (t < 120)
    m0 = fit_sweep(t[early], meas[early], fy_px=fy, nominal_period_frames=FPS / 2.0)
    warm = fit_sweep(t[ok], meas[ok], fy_px=fy, nominal_period_frames=FPS / 2.0, init=m0)
    full = fit_sweep(t[ok], meas[ok], fy_px=fy, nominal_period_frames=FPS / 2.0)
    assert m0 is not None and warm is not None and full is not None
    assert np.max(np.abs(warm.beta(t) - full.beta(t))) * fy < 0.01


def test_rays_at_interpolates_the_ray_grid():
    """At pixel centres the rays are the grid's, exactly; half-way between four centres their
    mean; positions outside the image are clamped to its border; a position that is not finite
    gives NaN."""
    from irdepth.hplane import rays_at

    rig = default_rig(W, H)
    grid = rig.ir_camera.ray_grid()
    rng = np.random.default_rng(2)
    r, c = rng.integers(0, H, 50), rng.integers(0, W, 50)
    np.testing.assert_array_equal(rays_at(rig, c.astype(float), r.astype(float)), grid[r, c])
    r, c = rng.integers(0, H - 1, 50), rng.integers(0, W - 1, 50)
    mid = (grid[r, c] + grid[r + 1, c] + grid[r, c + 1] + grid[r + 1, c + 1]) / 4
    np.testing.assert_allclose(rays_at(rig, c + 0.5, r + 0.5), mid, rtol=0, atol=1e-12)
    out = rays_at(rig, np.array([-3.0, W + 7.0, 5.0, np.nan]), np.array([-1.0, H + 2.0, np.inf, 3.0]))
    np.testing.assert_array_equal(out[0], grid[0, 0])
    np.testing.assert_array_equal(out[1], grid[H - 1, W - 1])
    assert np.isnan(out[2:]).all()
