"""Capture statistics measured on the background frames (stripe period, camera noise) and the
pipeline's use of them, against the values the simulator rendered with."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from irdepth.pipeline import ReconstructConfig, _capture_tuning
from irdepth.recording import Recording
from irdepth.rig import default_rig
from irdepth.silhouette import background_model, background_noise_dn, stripe_period_px
from irdepth.sim.render import SimParams
from irdepth.sim.simulate import simulate

W, H = 320, 240
PERIOD_TOL_PX = 0.3     # the spectral peak, refined, on a 320 px wide image
NOISE_RATIO_TOL = 0.15  # noise scaled ×2 in read and shot noise: the measured ratio is √-ish


def _capture(tmp_path_factory, name, **params):
    p = tmp_path_factory.mktemp("stats") / name
    simulate(p, scene="planes", n_frames=1, rig=default_rig(W, H), n_background=4,
             params=dataclasses.replace(SimParams(), **params))
    return Recording(p)


@pytest.fixture(scope="module")
def captures(tmp_path_factory):
    base = SimParams()
    return {
        "p16": _capture(tmp_path_factory, "p16"),
        "p24": _capture(tmp_path_factory, "p24", stripe_period_px=24.0),
        "p12": _capture(tmp_path_factory, "p12", stripe_period_px=12.0),
        "noisy": _capture(tmp_path_factory, "noisy", read_noise_dn=2 * base.read_noise_dn,
                          shot_noise_gain=2 * base.shot_noise_gain),
    }


@pytest.mark.parametrize("name,period", [("p16", 16.0), ("p24", 24.0), ("p12", 12.0)])
def test_stripe_period_within_0_3px(captures, name, period):
    bg = background_model(captures[name].background_ir())
    assert abs(stripe_period_px(bg) - period) <= PERIOD_TOL_PX


def test_no_pattern_gives_nan():
    rng = np.random.default_rng(0)
    assert np.isnan(stripe_period_px(rng.normal(100, 5, (H, W)).astype(np.float32)))
    assert np.isnan(background_noise_dn([np.zeros((H, W), np.uint8)]))


def test_noise_doubles_with_the_simulators_noise(captures):
    n1 = background_noise_dn(captures["p16"].background_ir())
    n2 = background_noise_dn(captures["noisy"].background_ir())
    # read noise ×2 and shot-noise gain ×2: the variance is σr² + g·signal, so σ grows by
    # between √2 and 2
    assert 1.0 < n1 < 4.0
    assert np.sqrt(2) - NOISE_RATIO_TOL <= n2 / n1 <= 2.0 + NOISE_RATIO_TOL


def test_tuning_follows_the_capture(captures):
    cfg = ReconstructConfig()
    rec16, rec24, noisy = captures["p16"], captures["p24"], captures["noisy"]
    def tune(rec, c=cfg):
        b = rec.background_ir()
        return _capture_tuning(b, background_model(b), c)

    t16, t24, tn = tune(rec16), tune(rec24), tune(noisy)
    # the default capture keeps the default settings exactly
    assert (t16["close_px"], t16["strength_window_px"], t16["sil_threshold"]) == (9, 16, 4.0)
    assert (t24["close_px"], t24["strength_window_px"]) == (13, 24)
    assert tn["threshold_scale"] > 1.3 and tn["sil_threshold"] == pytest.approx(4.0 * tn["threshold_scale"])
    off = tune(rec24, dataclasses.replace(cfg, adapt=False))
    assert (off["close_px"], off["threshold_scale"], off["stripe_period_px"]) == (9, 1.0, None)


def test_bad_settings_give_one_line(captures):
    from irdepth.errors import InputError

    with pytest.raises(InputError, match="stripe_period_px: min_period_px"):
        stripe_period_px(np.zeros((H, W), np.float32), min_period_px=0)
    from irdepth.output import OutputWriter
    from irdepth.pipeline import reconstruct

    for kw, key in ((dict(laser_height_px=float("nan")), "laser_height_px"),
                    (dict(laser_height_frames=1), "laser_height_frames"),
                    (dict(noise_ref_dn=-1.0), "noise_ref_dn")):
        with pytest.raises(InputError, match=f"ReconstructConfig.{key}"):
            reconstruct(captures["p16"], OutputWriter(captures["p16"].path.parent / f"o_{key}"),
                        config=ReconstructConfig(**kw))
