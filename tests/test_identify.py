"""Identification of V-lines and depth on the lines (irdepth.identify, irdepth.hplane).

Measured against the simulator's ground truth on short 320×240 captures, simulated once per
module: oracle features (irdepth.sim.oracle: the true laser rows and stripe edges, degraded by
noise and drop-outs) feed the identification, and every figure is the one of
irdepth.evaluate.line_depth_metrics on the true foreground.
"""
from __future__ import annotations


import numpy as np
import pytest

from irdepth.errors import InputError
from irdepth.evaluate import (depth_edge_mask, line_depth_metrics, line_depth_split,
                              line_pixel_truth, pooled_line_depth_metrics)
from irdepth.hplane import SweepTracker, fit_sweep, hline_depth_m, strip_beta
from irdepth.identify import (FrameLines, Identifier, IdentifyConfig, frame_counts,
                              identify_sequence, line_depth_m, sparse_depth_image)
from irdepth.pipeline import recording_features
from irdepth.recording import Recording
from irdepth.rig import ReferenceStrip, StripeLight, default_rig
from irdepth.sim.lights import Sweep
from irdepth.sim.oracle import OracleNoise, oracle_frame
from irdepth.sim.simulate import simulate
from irdepth.types import METHOD_INTRA, HLine, VLines

W, H = 320, 240
N_FRAMES = 24
# Tolerances, in one place.
GOAL_IDENT_OFFLINE = 0.95
GOAL_IDENT_CAUSAL = 0.85
GOAL_GROSS = 0.005
GOAL_REL = 0.003
BETA_PX = 0.5            # |Δβ|·fy of a measured or predicted β
NOISE = OracleNoise(row_sigma_px=0.2, col_sigma_px=0.05, hline_drop=0.03, vline_drop=0.03, seed=7)


@pytest.fixture(scope="module")
def objects(tmp_path_factory):
    path = tmp_path_factory.mktemp("ident") / "objects"
    simulate(path, scene="objects", n_frames=N_FRAMES, rig=default_rig(W, H), seed=3, overwrite=True)
    return Recording(path)


@pytest.fixture(scope="module")
def mirrored(tmp_path_factory):
    """Stripe light on the left (Sx < 0) and the reference strip on the right side."""
    rig = default_rig(W, H)
    rig = rig.replace(stripe_light=StripeLight(position_m=(-0.45, 0.0, 0.0)),
                      reference_strip=ReferenceStrip(columns_px=(300, 316),
                                                     plane=rig.reference_strip.plane))
    path = tmp_path_factory.mktemp("ident") / "mirrored"
    simulate(path, scene="objects", n_frames=20, rig=rig, seed=4, overwrite=True)
    return Recording(path)


def _features(rec, noise=OracleNoise()):
    vp, bt = rec.gt_vplanes(), rec.gt_hplane()
    return [(i,) + oracle_frame(rec, i, noise=noise, vplanes=vp, betas=bt) for i in range(rec.n_ir)]


@pytest.fixture(scope="module")
def features(objects):
    return _features(objects, NOISE)


def _line_metrics(rec, results):
    """line_depth_metrics over the foreground line pixels of all frames (truth at the pixel)."""
    return pooled_line_depth_metrics(
        (line_depth_m(fl.vlines, fl.alpha, rec.rig), fl.vlines.row, fl.vlines.col_px,
         rec.gt_ir_depth_m(fl.index), rec.gt_ir_mask(fl.index)) for fl in results)


# ----------------------------------------------------------------------------------------------
# H-plane
# ----------------------------------------------------------------------------------------------

def test_strip_beta_matches_truth_with_detected_hline(objects):
    """β from the real H-line detector on the reference strip, against gt/hplane.csv."""
    from irdepth.hline import hline_candidates, locate_hline

    rig, truth = objects.rig, objects.gt_hplane()
    frames = [objects.ir_frame(i) for i in range(objects.n_ir)]
    cands = [hline_candidates(f) for f in frames]
    err = []
    for i in range(1, objects.n_ir - 1):
        hl = locate_hline(cands[i][1], cands[i][0], prev_response=cands[i - 1][1],
                          next_response=cands[i + 1][1])
        beta, n = strip_beta(hl, rig, objects.gt_ir_mask(i))
        if np.isfinite(beta):
            err.append(abs(beta - truth[i]) * rig.ir_camera.fy_px)
    assert len(err) >= 0.6 * (objects.n_ir - 2)     # the line leaves the view in some frames
    assert np.median(err) < BETA_PX
    assert np.percentile(err, 90) < 2 * BETA_PX


def test_hline_depth_matches_truth(objects):
    """Depth of every true H-line pixel (ray–plane intersection) with the true β."""
    rig, truth = objects.rig, objects.gt_hplane()
    z, zt = [], []
    for i, hl, _, _ in _features(objects):
        zh = hline_depth_m(hl, truth[i], rig)
        c = np.flatnonzero(np.isfinite(zh))
        r = np.clip(np.round(hl.row_px[c]).astype(int), 0, H - 1)
        d = objects.gt_ir_depth_m(i)
        z.append(zh[c])
        zt.append(d[r, c])
    m = line_depth_metrics(np.concatenate(z), np.concatenate(zt), np.ones(sum(map(len, z)), bool))
    # The truth is sampled at the pixel nearest the sub-pixel row: a small residual remains.
    assert m["median_rel_error"] < 1e-3
    assert m["gross_fraction"] < 0.01
    assert m["n_identified"] > 1000


def test_hline_depth_exact_on_a_plane():
    rig = default_rig(W, H)
    cam = rig.ir_camera
    beta, z0 = 0.1, 2.0
    # A fronto-parallel plane z = z0 meets the laser plane y − My = β·z at y = My + β·z0.
    row = cam.cy_px + cam.fy_px * (rig.my_m + beta * z0) / z0
    hl = HLine(row_px=np.full(W, row))
    z = hline_depth_m(hl, beta, rig)
    np.testing.assert_allclose(z, z0, rtol=1e-9)


@pytest.mark.parametrize("waveform", ["triangle", "sawtooth"])
def test_sweep_fit_predicts_hidden_frames(waveform):
    """A steady sweep seen only while the line is in view and the strip visible: the fitted
    model predicts β where the strip is hidden, for both waveforms; the true rate (2.13 Hz)
    differs from the rig's nominal 2 Hz."""
    fps, fy = 30.0, 290.0
    sweep = Sweep(beta_min=-0.33, beta_max=0.65, sweep_hz=2.13, waveform=waveform, phase=0.2)
    t = np.arange(150)
    beta = sweep.beta(t / fps)
    rng = np.random.default_rng(5)
    seen = (beta > -0.28) & (beta < 0.55)                    # the line leaves the view
    hidden = (t >= 60) & (t < 95)                             # the subject hides the strip
    meas = beta + rng.normal(0.0, 0.1 / fy, len(t))
    use = seen & ~hidden
    model = fit_sweep(t[use], meas[use], fy_px=fy, nominal_period_frames=fps / 2.0)
    assert model is not None
    assert abs(model.period_frames - fps / 2.13) < 0.01
    assert model.waveform == waveform
    err = np.abs(model.beta(t) - beta) * fy
    assert np.max(err[hidden & seen]) < BETA_PX
    # The streaming tracker gives the same, from the past only.
    rig = default_rig(W, H)
    tr = SweepTracker(rig, refit_every=5)
    for k in range(60):
        if use[k]:
            tr.add(k, meas[k])
    pred = np.array([tr.predict(k) for k in range(60, 95)])
    assert np.max((np.abs(pred - beta[60:95]) * fy)[seen[60:95]]) < BETA_PX


def test_sweep_fit_refuses_noise():
    rng = np.random.default_rng(1)
    t = np.arange(100)
    assert fit_sweep(t, rng.uniform(-0.3, 0.6, 100), fy_px=290.0) is None
    assert fit_sweep(t[:5], np.zeros(5), fy_px=290.0) is None


def _hide_strip(rig, features, frames):
    """The features with the silhouette over the reference strip's columns in ``frames`` (the
    subject in front of the strip: no β measured there)."""
    c0, c1 = rig.reference_strip.columns_px
    out = []
    for i, hl, vl, sil in features:
        if i in frames:
            sil = sil.copy()
            sil[:, c0:c1 + 1] = True
        out.append((i, hl, vl, sil))
    return out


def test_sweep_prediction_when_the_strip_is_hidden(objects, features):
    """Hide the strip (silhouette over its columns) for frames 16–21, after one sweep period
    seen: β is predicted, flagged, and within half a row; without sweep prediction those
    frames have no β."""
    hidden = range(16, 22)
    feats = _hide_strip(objects.rig, features, hidden)
    truth = objects.gt_hplane()
    fy = objects.rig.ir_camera.fy_px
    res = identify_sequence(objects.rig, feats, IdentifyConfig())
    plain = identify_sequence(objects.rig, feats, IdentifyConfig(sweep_prediction=False))
    n_pred = 0
    for fl, fp in zip(res, plain):
        if fl.index in hidden and np.isfinite(fl.hline.row_px).any():
            assert fl.beta_predicted
            assert abs(fl.beta - truth[fl.index]) * fy < BETA_PX
            assert not np.isfinite(fp.beta)
            n_pred += 1
        elif np.isfinite(fl.beta):
            assert not fl.beta_predicted or fl.index not in hidden
    assert n_pred >= 4


def test_offline_waits_for_the_sweep_when_the_strip_is_hidden_from_the_start(objects, features):
    """Hide the strip for frames 0–5, the capture's start: offline, the identifier holds the
    first frames until the sweep fits (``sweep_wait_frames``), and β is predicted for them too,
    within half a row; their lines are identified as the other frames' are. Without the wait
    (0) they leave the window before any model fits, with no β. Live mode never waits, nor
    does an explicit lag.
    Measured (frames 0–5, degraded oracle features): identified 0.922 → 0.990, gross 0 → 0."""
    feats = _hide_strip(objects.rig, features, range(0, 6))
    truth = objects.gt_hplane()
    fy = objects.rig.ir_camera.fy_px
    res = identify_sequence(objects.rig, feats, IdentifyConfig())
    nowait = identify_sequence(objects.rig, feats, IdentifyConfig(sweep_wait_frames=0))
    n_pred = 0
    for fl, fn in zip(res[:6], nowait[:6]):
        if np.isfinite(fl.hline.row_px).any():   # the band is on the image
            assert fl.beta_predicted
            assert abs(fl.beta - truth[fl.index]) * fy < BETA_PX
            n_pred += 1
        assert not np.isfinite(fn.beta)
    assert n_pred >= 4
    m_wait = _line_metrics(objects, res[:6])
    m_no = _line_metrics(objects, nowait[:6])
    assert m_wait["identified_fraction"] >= GOAL_IDENT_OFFLINE
    assert m_wait["gross_fraction"] <= GOAL_GROSS
    assert m_wait["identified_fraction"] > m_no["identified_fraction"] + 0.02
    assert Identifier(objects.rig, IdentifyConfig(causal=True)).sweep_wait == 0
    assert Identifier(objects.rig, IdentifyConfig(lag_frames=2)).sweep_wait == 0  # asked latency
    assert Identifier(objects.rig, IdentifyConfig()).sweep_wait == 30             # two periods
    for name, v in (("sweep_wait_frames", -1), ("sweep_wait_frames", 2.5)):
        with pytest.raises(InputError, match=name):
            IdentifyConfig(**{name: v})


# ----------------------------------------------------------------------------------------------
# Identification and depth
# ----------------------------------------------------------------------------------------------

def test_offline_goals_on_degraded_oracle_features(objects, features):
    res = identify_sequence(objects.rig, features, IdentifyConfig())
    m = _line_metrics(objects, res)
    assert m["identified_fraction"] >= GOAL_IDENT_OFFLINE
    assert m["gross_fraction"] <= GOAL_GROSS
    assert m["median_rel_error"] <= GOAL_REL
    assert m["n_pixels"] > 5000


def test_paper_method_alone_meets_the_goals_and_each_step_adds(objects, features):
    """The paper's methods added in order identify more at each step (plain: no catalogue, no
    sweep prediction)."""
    plain = dict(catalogue=False, sweep_prediction=False)
    steps = [dict(plain, inter=False, counting=False, inter_again=False),
             dict(plain, counting=False, inter_again=False), dict(plain)]
    frac = [_line_metrics(objects, identify_sequence(objects.rig, features, IdentifyConfig(**kw)))
            for kw in steps]
    assert frac[0]["identified_fraction"] < 0.5          # crossings alone: a few lines per frame
    assert frac[1]["identified_fraction"] > frac[0]["identified_fraction"] + 0.3
    assert frac[2]["identified_fraction"] >= frac[1]["identified_fraction"]
    assert frac[2]["identified_fraction"] >= GOAL_IDENT_OFFLINE
    assert frac[2]["gross_fraction"] <= GOAL_GROSS
    off = _line_metrics(objects, identify_sequence(objects.rig, features, IdentifyConfig(intra=False)))
    assert off["identified_fraction"] == 0.0             # nothing to propagate without crossings


def test_depth_consistency_checks_refuse_almost_no_true_line(objects, features):
    """The H-line check and the spike check (IdentifyConfig.hline_check, spike_check) refuse
    lines that disagree with the H-line's or the neighbours' depth; on features that lie on the
    true planes they cost under 1 % of the identified pixels and add no gross error."""
    on = _line_metrics(objects, identify_sequence(objects.rig, features, IdentifyConfig()))
    off = _line_metrics(objects, identify_sequence(
        objects.rig, features, IdentifyConfig(hline_check=False, spike_check=False)))
    assert on["identified_fraction"] >= off["identified_fraction"] - 0.01
    assert on["gross_fraction"] <= max(off["gross_fraction"], GOAL_GROSS)


def test_catalogue_learns_the_planes_from_noisy_crossings():
    """Crossings scattered by 0.1 step around equally spaced planes (plus a slight curvature,
    a screen not parallel to the image, and a few outliers): the catalogue's planes are ten
    times more precise than a single crossing, and it snaps, refuses and steps correctly."""
    from irdepth.identify import PlaneCatalogue

    step = 0.0276
    k = np.arange(-8, 9)
    planes = {1: 0.01 + 2 * step * k + 2e-5 * k * k, -1: 0.012 + step + 2 * step * k + 2e-5 * k * k}
    rng = np.random.default_rng(2)
    cat = PlaneCatalogue()
    for _ in range(12):                                    # twelve frames of crossings
        alpha, pol = [], []
        for p in (1, -1):
            idx = rng.integers(2, 15, 6)
            alpha.append(planes[p][idx] + rng.normal(0.0, 0.1 * step, 6))
            pol.append(np.full(6, p))
        alpha.append(rng.uniform(-0.3, 0.3, 1))            # an outline's crossing
        pol.append(np.array([1]))
        cat.add(np.concatenate(alpha), np.concatenate(pol), step)
    for p in (1, -1):
        lat = cat.lattice[p]
        assert lat is not None
        inner = planes[p][3:14]
        got = cat.trusted(p)
        err = np.array([np.min(np.abs(got - a)) for a in inner])
        assert np.median(err) < 0.03 * step and err.max() < 0.05 * step   # one crossing: 0.1
    st = cat.steps()
    assert abs(st[1] - (planes[1][8] - planes[-1][7])) < 0.05 * step
    assert abs(st[-1] - (planes[-1][8] - planes[1][8])) < 0.05 * step
    a, status = cat.snap(np.array([planes[1][6] + 0.2 * step, planes[1][6] + step,
                                   planes[-1][6]]), np.array([1, 1, 1]), step, 2 * step)
    assert status.tolist() == [1, -1, -1]                  # snapped; between planes; other polarity
    assert abs(a[0] - planes[1][6]) < 0.04 * step and np.isnan(a[1]) and np.isnan(a[2])
    nxt = cat.next_plane(np.array([planes[1][6]]), np.array([-1]), +1, step)
    assert abs(nxt[0] - planes[-1][5]) < 0.04 * step       # to the right: the next lower α


@pytest.mark.parametrize("duty", [0.35, 0.65])
def test_catalogue_with_bright_and_dark_stripes_of_unequal_width(duty):
    """A screen whose bright stripes are narrower (or wider) than its dark ones: the planes of
    the two polarities are a period apart each, but a bright and a dark step of duty·P and
    (1 − duty)·P. Given the period guess (the sum of the two steps), both lattices have the true
    period and every plane within 0.05 of the smaller step; from twice the smaller step alone
    (the guess for equal stripes) no lattice forms where some planes were never crossed (every
    third here, as on a subject that shows a few stripes at a time)."""
    from irdepth.identify import PlaneCatalogue

    period = 0.0276 * 2
    k = np.arange(-8, 9)
    planes = {1: 0.01 + period * k, -1: 0.01 + period * k - duty * period}
    step = min(duty, 1 - duty) * period
    crossed = np.array([2, 3, 5, 6, 8, 9, 11, 12, 14])
    rng = np.random.default_rng(3)

    def learn(guess):
        cat = PlaneCatalogue()
        for _ in range(12):
            alpha, pol = [], []
            for p in (1, -1):
                idx = rng.choice(crossed, 6)
                alpha.append(planes[p][idx] + rng.normal(0.0, 0.1 * step, 6))
                pol.append(np.full(6, p))
            cat.add(np.concatenate(alpha), np.concatenate(pol), step, guess)
        return cat

    cat = learn(period)
    for p in (1, -1):
        lat = cat.lattice[p]
        assert lat is not None and abs(-lat.coef[1] / period - 1.0) < 0.005
        got = cat.trusted(p)
        err = np.array([np.min(np.abs(got - a)) for a in planes[p][2:15]])
        assert err.max() < 0.05 * step                     # the planes never crossed too
    st = cat.steps()
    assert abs(st[1] + st[-1] - period) < 0.02 * step
    old = learn(None)
    assert old.lattice[1] is None and old.lattice[-1] is None


@pytest.mark.parametrize(("duty", "least"), [(0.35, 0.93), (0.25, 0.92)])
def test_counting_extrapolates_across_stripes_of_unequal_width(tmp_path, duty, least):
    """Captures whose bright stripes are 0.35 / 0.25 of the period (degraded oracle features,
    320×240): the identification keeps its gross fraction at 0 and identifies at least 0.93 /
    0.92 (measured 0.944 / 0.930). Line counting's rule (b) compares the line's gap with its
    neighbours' gap scaled by the ratio of the bright and the dark step (0.35: 0.895 with the
    gaps compared unscaled and the catalogue's period guessed as twice the smaller step); the
    steps are learnt from neighbours less than a period apart (0.25: 0.911 with neighbours at
    most 0.75 period or 2.5 smaller steps apart, which left the dark stripe's step unlearnt)."""
    from irdepth.sim.render import SimParams

    path = tmp_path / "duty"
    simulate(path, scene="objects", n_frames=N_FRAMES, rig=default_rig(W, H), seed=3,
             overwrite=True, params=SimParams(stripe_duty=duty))
    rec = Recording(path)
    res = identify_sequence(rec.rig, _features(rec, NOISE), IdentifyConfig())
    m = _line_metrics(rec, res)
    assert m["identified_fraction"] >= least
    assert m["gross_fraction"] <= GOAL_GROSS


def test_causal_goal(objects, features):
    res = identify_sequence(objects.rig, features, IdentifyConfig(causal=True))
    m = _line_metrics(objects, res)
    assert m["identified_fraction"] >= GOAL_IDENT_CAUSAL
    assert m["gross_fraction"] <= GOAL_GROSS


def test_light_on_the_left_and_strip_on_the_right(mirrored):
    rig = mirrored.rig
    assert rig.sx_m < 0 and rig.reference_strip.columns_px[0] > W // 2
    feats = _features(mirrored, NOISE)
    truth = mirrored.gt_hplane()
    n = 0
    for i, hl, _, sil in feats:
        beta, _ = strip_beta(hl, rig, sil)
        if np.isfinite(beta):
            assert abs(beta - truth[i]) * rig.ir_camera.fy_px < BETA_PX
            n += 1
    assert n >= 10
    m = _line_metrics(mirrored, identify_sequence(rig, feats, IdentifyConfig()))
    assert m["identified_fraction"] >= GOAL_IDENT_OFFLINE
    assert m["gross_fraction"] <= GOAL_GROSS
    assert m["median_rel_error"] <= GOAL_REL


def test_streaming_emits_every_frame_once_in_order_with_bounded_window(objects, features):
    lag = 6
    ident = Identifier(objects.rig, IdentifyConfig(lag_frames=lag, solve_every=1,
                                                   sweep_wait_frames=0))
    out = []
    for k, f in enumerate(features):
        got = ident.push(*f)
        assert len(ident.window) <= lag
        assert len(got) == (1 if k >= lag else 0)
        out.extend(got)
    out.extend(ident.flush())
    assert [fl.index for fl in out] == list(range(len(features)))
    # Solving every 4th push: frames leave in batches of 4, each with ≥ lag later frames seen.
    every = 4
    batched = Identifier(objects.rig, IdentifyConfig(lag_frames=lag, solve_every=every,
                                                     sweep_wait_frames=0))
    out = []
    for k, f in enumerate(features):
        got = batched.push(*f)
        assert len(batched.window) <= lag + every - 1
        assert len(got) in (0, every)
        assert all(fl.index <= k - lag for fl in got)
        out.extend(got)
    out.extend(batched.flush())
    assert [fl.index for fl in out] == list(range(len(features)))
    # Waiting for the sweep at the start (a frame without β first): at most sweep_wait more.
    wait = 5
    waiting = Identifier(objects.rig, IdentifyConfig(lag_frames=lag, sweep_wait_frames=wait))
    out, sizes = [], []
    for k, f in enumerate(features):
        got = waiting.push(*f)
        sizes.append(len(waiting.window))
        assert len(waiting.window) <= lag + wait
        assert all(fl.index <= k - lag for fl in got)
        out.extend(got)
    out.extend(waiting.flush())
    assert [fl.index for fl in out] == list(range(len(features)))
    assert max(sizes) == lag + wait       # this capture's first frames do wait (measured: 11)
    causal = Identifier(objects.rig, IdentifyConfig(causal=True))
    for f in features:
        got = causal.push(*f)
        assert [fl.index for fl in got] == [f[0]]      # live: every frame final at once


def test_exact_oracle_features_identify_every_line_on_its_true_plane(objects):
    """Without noise every identified line lies on a true plane (α within 1e-3 of one)."""
    feats = _features(objects)
    vp = objects.gt_vplanes()
    res = identify_sequence(objects.rig, feats, IdentifyConfig())
    n = 0
    for fl in res:
        for s in np.flatnonzero(np.isfinite(fl.alpha)):
            planes = vp["alpha"][vp["polarity"] == fl.vlines.polarity[s]]
            assert np.min(np.abs(planes - fl.alpha[s])) < 1e-3
            n += 1
    assert n > 200


def test_line_depth_is_eq6_and_sparse_image_holds_it():
    rig = default_rig(W, H)
    cam = rig.ir_camera
    z0, alpha = 2.5, 0.04
    # On z = z0 the plane x = Sx − α·z is at x = Sx − α·z0: column from the projection.
    col = cam.cx_px + cam.fx_px * (rig.sx_m - alpha * z0) / z0
    rows = np.arange(50, 90, dtype=np.int32)
    vl = VLines(row=rows, col_px=np.full(len(rows), col), start=np.array([0, len(rows)]),
                polarity=np.array([1], np.int8))
    z = line_depth_m(vl, np.array([alpha]), rig)
    np.testing.assert_allclose(z, z0, rtol=1e-9)
    assert np.all(np.isnan(line_depth_m(vl, np.array([np.nan]), rig)))
    fl = FrameLines(index=0, hline=HLine(row_px=np.full(W, np.nan)), beta=float("nan"),
                    beta_predicted=False, vlines=vl, alpha=np.array([alpha]),
                    method=np.array([METHOD_INTRA], np.int8),
                    confidence=np.ones(len(rows), np.float32))
    img = sparse_depth_image(fl, rig)
    assert img.dtype == np.uint16 and img.shape == (H, W)
    assert np.all(img[rows, int(round(col))] == 2500)
    assert (img > 0).sum() == len(rows)
    c = frame_counts(fl)
    assert c["lines"] == 1 and c["identified"] == 1 and c["identified_pixels"] == len(rows)
    assert c["by_method"]["intra"] == 1 and not c["beta_known"]


def test_frame_counts_add_up(objects, features):
    res = identify_sequence(objects.rig, features[:10], IdentifyConfig())
    for fl in res:
        c = frame_counts(fl)
        assert sum(c["by_method"].values()) == c["identified"] <= c["lines"]
        assert c["identified"] == int(np.isfinite(fl.alpha).sum())
        assert len(fl.confidence) == c["line_pixels"]
        conf = np.asarray(fl.confidence)
        ident_px = np.isfinite(fl.alpha)[fl.vlines.segment_of_pixel]
        assert np.all(conf[~ident_px] == 0) and np.all(conf[ident_px] > 0) and conf.max() <= 1


def test_confidence_is_lower_near_the_outline(objects, features):
    res = identify_sequence(objects.rig, features, IdentifyConfig())
    near, far = [], []
    for fl in res:
        sil = features[fl.index][3]
        import cv2

        dist = cv2.distanceTransform(sil.astype(np.uint8), cv2.DIST_L2, 3)
        r = fl.vlines.row
        c = np.clip(np.round(fl.vlines.col_px).astype(int), 0, W - 1)
        ok = np.isfinite(fl.alpha)[fl.vlines.segment_of_pixel]
        d = dist[r, c]
        near.append(np.asarray(fl.confidence)[ok & (d < 1.5)])
        far.append(np.asarray(fl.confidence)[ok & (d > 5)])
    assert np.mean(np.concatenate(near)) < 0.6 * np.mean(np.concatenate(far))


# ----------------------------------------------------------------------------------------------
# Odd input and errors
# ----------------------------------------------------------------------------------------------

def test_empty_frames_do_not_crash():
    rig = default_rig(W, H)
    ident = Identifier(rig, IdentifyConfig(lag_frames=2))
    empty_h = HLine(row_px=np.full(W, np.nan))
    out = []
    for i in range(5):
        out += ident.push(i, empty_h, VLines.empty(), np.zeros((H, W), bool))
    out += ident.flush()
    assert len(out) == 5
    for fl in out:
        assert fl.alpha.shape == (0,) and not np.isfinite(fl.beta)
        assert frame_counts(fl)["lines"] == 0
        assert not sparse_depth_image(fl, rig).any()


def test_input_errors_name_the_problem():
    rig = default_rig(W, H)
    ident = Identifier(rig)
    hl = HLine(row_px=np.full(W, np.nan))
    sil = np.zeros((H, W), bool)
    with pytest.raises(InputError, match="frame 0: silhouette has shape"):
        ident.push(0, hl, VLines.empty(), np.zeros((10, 10), bool))
    with pytest.raises(InputError, match=r"frame 0: HLine.row_px has shape \(5,\)"):
        ident.push(0, HLine(row_px=np.zeros(5)), VLines.empty(), sil)
    bad = VLines(row=np.array([1, 2], np.int32), col_px=np.array([3.0, np.nan]),
                 start=np.array([0, 2]), polarity=np.array([1], np.int8))
    with pytest.raises(InputError, match="frame 0: vlines: columns outside the IR image or not finite"):
        ident.push(0, hl, bad, sil)
    ident.push(3, hl, VLines.empty(), sil)
    with pytest.raises(InputError, match="frame 2 after frame 3"):
        ident.push(2, hl, VLines.empty(), sil)
    with pytest.raises(InputError, match="IdentifyConfig.link_min_score"):
        IdentifyConfig(link_min_score=-0.1)
    with pytest.raises(InputError, match="IdentifyConfig.lag_frames"):
        IdentifyConfig(lag_frames=2.5)
    with pytest.raises(InputError, match="alpha: shape"):
        line_depth_m(VLines.empty(), np.zeros(3), rig)
    with pytest.raises(InputError, match="OracleNoise.hline_drop"):
        OracleNoise(hline_drop=1.5)
    with pytest.raises(InputError, match="HLine.row_px: shape"):
        hline_depth_m(HLine(row_px=np.zeros(3)), 0.1, rig)



# ----------------------------------------------------------------------------------------------
# Lines that leave their stripe edge (IdentifyConfig.cut_off_plane)
# ----------------------------------------------------------------------------------------------

def _bend(vl: VLines, seg: int, rows: int, shift_px: float) -> VLines:
    """A copy of ``vl`` whose segment ``seg`` runs off its edge: its last ``rows`` pixels drift
    sideways linearly up to ``shift_px`` (as a line that ran on along an outline)."""
    col = vl.col_px.copy()
    b = vl.start[seg + 1]
    col[b - rows:b] += np.linspace(shift_px / rows, shift_px, rows)
    return VLines(row=vl.row, col_px=col, start=vl.start, polarity=vl.polarity)


def test_rows_that_leave_the_edge_are_cut_off_and_the_rest_keeps_its_plane(objects):
    """Exact oracle features with one long line of the middle frame bent off its edge in its last
    12 rows (drifting to 3 px, 1/5 of a period): with ``cut_off_plane`` the rows whose depth
    departs from every prediction of the neighbours (by more than 0.3 plane steps) are cut off
    unidentified, which takes at least half of the bend's gross pixels (measured: 8 → 4); the
    rest of the line keeps its α."""
    feats = _features(objects)
    k = N_FRAMES // 2
    i, hl, vl, sil = feats[k]
    on_fg = objects.gt_ir_mask(i)[vl.row, np.clip(np.round(vl.col_px).astype(int), 0, W - 1)]
    fg_len = np.bincount(vl.segment_of_pixel, on_fg, minlength=vl.n_segments)
    seg = int(np.argmax(np.where(vl.length == fg_len, vl.length, 0)))   # longest, all foreground
    assert vl.length[seg] >= 30
    bent = list(feats)
    bent[k] = (i, hl, _bend(vl, seg, 12, 3.0), sil)
    res = {cut: identify_sequence(objects.rig, bent, IdentifyConfig(cut_off_plane=cut))
           for cut in (True, False)}
    m_on, m_off = _line_metrics(objects, res[True]), _line_metrics(objects, res[False])
    plain = _line_metrics(objects, identify_sequence(objects.rig, feats, IdentifyConfig()))
    plain_off = _line_metrics(objects, identify_sequence(objects.rig, feats,
                                                         IdentifyConfig(cut_off_plane=False)))
    # exact features: the cut costs under 1 % of the identified pixels (true edges next to an
    # occluding contour, whose only identified neighbour lies across it) and adds no gross error
    assert plain["n_identified"] >= 0.99 * plain_off["n_identified"]
    assert plain["gross_fraction"] <= plain_off["gross_fraction"]
    n_gross = lambda m: m["gross_fraction"] * m["n_identified"]
    made = n_gross(m_off) - n_gross(plain)
    assert made >= 6                                            # the bend makes gross errors …
    # … and the cut takes most of them: what is left are the first rows of the drift (just
    # below the tolerance) and the last rows, where no neighbour runs beside the line
    assert n_gross(m_on) - n_gross(plain) <= 0.5 * made
    fl = next(f for f in res[True] if f.index == i)
    assert fl.rejected["cut_pixels"] >= 0.5 * made
    # the bent segment's first rows form one piece that keeps the true plane's α
    a0 = vl.start[seg]
    piece = int(np.searchsorted(fl.vlines.start, a0, side="right") - 1)
    assert fl.vlines.start[piece] == a0
    assert fl.vlines.length[piece] >= vl.length[seg] - 12
    true_a = objects.gt_vplanes()["alpha"]
    assert np.min(np.abs(true_a - fl.alpha[piece])) * objects.rig.ir_camera.fx_px < 0.25


@pytest.fixture(scope="module")
def objects_real(objects):
    return recording_features(objects)


def test_cut_takes_gross_errors_of_real_features_for_few_correct_pixels(objects, objects_real):
    """Real features of the objects (320×240, 24 frames; measured: gross 3.30 % → 3.01 %, correct
    pixels −0.3 %; before the crowded-segment filter of the V-lines took some of the same
    segments, 6.2 % → 5.4 %): the cut takes at least 7 % of the gross errors for at most 2.5 % of
    the correct (identified, not gross) pixels. (At 640×480, 4 s: 1.09 % → 0.51 % for −0.5 %,
    see IdentifyConfig.cut_off_plane.)"""
    on = _line_metrics(objects, identify_sequence(objects.rig, objects_real, IdentifyConfig()))
    off = _line_metrics(objects, identify_sequence(objects.rig, objects_real,
                                                   IdentifyConfig(cut_off_plane=False)))
    correct = lambda m: m["n_identified"] * (1.0 - m["gross_fraction"])
    assert on["gross_fraction"] <= 0.93 * off["gross_fraction"]
    assert correct(on) >= 0.975 * correct(off)


def test_depth_edge_mask_and_split_exact():
    """A step of 0.3 m between columns 4 and 5 marks columns 3–6 at radius 2 (4–5 at radius
    1); a step of 0.04 m marks nothing; the split counts the identified pixels on each side."""
    z = np.full((2, 10), 2.0)
    z[0, 5:] = 2.3
    z[1, 5:] = 2.04
    assert np.flatnonzero(depth_edge_mask(z, radius_px=2)[0]).tolist() == [3, 4, 5, 6]
    assert np.flatnonzero(depth_edge_mask(z, radius_px=1)[0]).tolist() == [4, 5]
    assert not depth_edge_mask(z)[1].any()
    est = np.array([2.0, 2.2, 2.0, 2.1, np.nan, 2.0])       # two gross: at an edge, and off it
    true = np.array([2.0, 2.0, 2.0, 2.0, 2.0, 2.0])
    edge = np.array([True, True, False, False, False, False])
    s = line_depth_split(est, true, edge)
    assert s["edge_share"] == pytest.approx(2 / 5)
    assert s["gross_edge"] == pytest.approx(1 / 2)
    assert s["gross_off_edge"] == pytest.approx(1 / 3)
    assert s["gross_edge_share"] == pytest.approx(1 / 2)


def test_gross_errors_gather_at_depth_discontinuities(objects, objects_real):
    """Real features of the objects (320×240, 24 frames; measured: 4.2 % of the identified
    pixels lie within 2 px of a true depth step, 27 % of them gross, against 2.0 % elsewhere):
    a line pixel at a step — an occluding contour, the outline, which a pixel sees as two
    surfaces — is gross at least five times as often as one away from them."""
    zs, ts, es = [], [], []
    for fl in identify_sequence(objects.rig, objects_real, IdentifyConfig()):
        d = objects.gt_ir_depth_m(fl.index)
        vl = fl.vlines
        on, zt = line_pixel_truth(vl.row, vl.col_px, d, objects.gt_ir_mask(fl.index))
        c = np.clip(np.round(vl.col_px).astype(np.int64), 0, d.shape[1] - 1)
        es.append(depth_edge_mask(d)[vl.row, c][on])
        zs.append(line_depth_m(vl, fl.alpha, objects.rig)[on])
        ts.append(zt)
    s = line_depth_split(np.concatenate(zs), np.concatenate(ts), np.concatenate(es))
    assert 0.01 <= s["edge_share"] <= 0.10
    assert s["gross_edge"] >= 5.0 * s["gross_off_edge"]


def test_link_weak_shift_is_checked():
    with pytest.raises(InputError, match="IdentifyConfig.link_weak_shift"):
        IdentifyConfig(link_weak_shift=-0.1)
    with pytest.raises(InputError, match="IdentifyConfig.cut_tol"):
        IdentifyConfig(cut_tol=float("nan"))


# ----------------------------------------------------------------------------------------------
# Weak crossings (IdentifyConfig.cross_weak_margin_px) and covered links (link_cover)
# ----------------------------------------------------------------------------------------------

def _end_below_band(vl: VLines, hl: HLine, rows_below: int) -> VLines:
    """A copy of ``vl`` in which every segment that runs on at least 6 rows above and below the
    H-line ends ``rows_below`` rows below it (as a line whose end the band just reaches)."""
    W_ = len(hl.row_px)
    h = hl.row_px[np.clip(np.round(vl.col_px).astype(int), 0, W_ - 1)]
    seg = vl.segment_of_pixel
    keep = np.ones(len(vl.row), bool)
    for s in range(vl.n_segments):
        a, b = vl.start[s], vl.start[s + 1]
        d = vl.row[a:b] - h[a:b]
        if np.isfinite(d).any() and np.nanmin(d) <= -6 and np.nanmax(d) >= 6:
            keep[a:b] = ~(d > rows_below)
    n = np.bincount(seg[keep], minlength=vl.n_segments)
    alive = n > 0
    return VLines(row=vl.row[keep], col_px=vl.col_px[keep],
                  start=np.r_[0, np.cumsum(n[alive])].astype(np.int64),
                  polarity=np.asarray(vl.polarity)[alive])


def test_weak_crossings_identify_lines_that_end_near_the_band_and_teach_nothing(objects):
    """Exact oracle features whose lines, in every odd frame, end 3 rows below the H-line (fewer
    than the 5-row margin): without weak crossings few lines of those frames are identified at a
    crossing (the short ones the cut left alone); with them (2-row margin) the crossings that snap to a catalogue plane identify
    their lines, every one on its true plane, and the catalogue learns from exactly the same
    crossings as without them."""
    feats = _features(objects)
    cut = [(i, hl, _end_below_band(vl, hl, 3) if i % 2 else vl, sil) for i, hl, vl, sil in feats]
    runs = {}
    for weak in (None, 2.0):
        ident = Identifier(objects.rig, IdentifyConfig(cross_weak_margin_px=weak))
        res = []
        for f in cut:
            res.extend(ident.push(*f))
        res.extend(ident.flush())
        runs[weak] = (ident, res)
    true_a = objects.gt_vplanes()["alpha"]
    fx = objects.rig.ir_camera.fx_px

    def intra_odd(res):
        a = np.concatenate([fl.alpha[fl.method == METHOD_INTRA] for fl in res if fl.index % 2])
        n = sum(int(fl.vlines.length[fl.method == METHOD_INTRA].sum()) for fl in res if fl.index % 2)
        return a, n

    a_none, n_none = intra_odd(runs[None][1])
    a_weak, n_weak = intra_odd(runs[2.0][1])
    assert n_weak >= n_none + 100 and len(a_weak) >= 5    # measured: 44 → 182 pixels, 7 lines
    err_px = np.min(np.abs(a_weak[:, None] - true_a[None, :]), axis=1) * fx
    assert np.all(err_px < 0.25)                          # snapped to the true planes
    count = lambda ident: sorted(pl.count for p in (1, -1) for pl in ident.catalogue.planes[p])
    assert count(runs[None][0]) == count(runs[2.0][0])
    m_none, m_weak = (_line_metrics(objects, runs[k][1]) for k in (None, 2.0))
    assert m_weak["gross_fraction"] <= max(m_none["gross_fraction"], GOAL_GROSS)
    assert m_weak["identified_fraction"] >= m_none["identified_fraction"]


def _assert_gains_more_correct_than_gross(on, off):
    """``on`` (line metrics) has at least the correct (identified, not gross) pixels of ``off``,
    and adds no more gross pixels than correct ones."""
    correct = lambda m: m["n_identified"] * (1.0 - m["gross_fraction"])
    gross = lambda m: m["n_identified"] * m["gross_fraction"]
    assert correct(on) >= correct(off)
    assert gross(on) - gross(off) <= max(correct(on) - correct(off), 0.0)

def test_a_grown_line_keeps_its_parent_when_covered():
    """Link scores (``_link``): a 15-row parent lying along a 45-row child in the next frame
    (same columns) scores 1/3 (the child's shared fraction) without ``link_cover`` and 1.0 with
    it; a 10-row parent (under ``link_cover_rows``) keeps 1/3."""
    from dataclasses import replace

    from irdepth.identify import _Frame, _link
    rig = default_rig(W, H)
    sil = np.zeros((H, W), bool)
    sil[20:200, 20:300] = True
    hl = HLine(row_px=np.full(W, np.nan))

    def frame(idx, rows):
        r = np.arange(*rows, dtype=np.int32)
        vl = VLines(row=r, col_px=np.full(len(r), 100.0), start=np.array([0, len(r)], np.int64),
                    polarity=np.array([1], np.int8))
        return _Frame(idx, hl, vl, sil, rig, replace(IdentifyConfig(), bridge_gap_px=12))

    child = frame(1, (50, 95))
    for n, want in ((15, 1.0), (10, 1.0 / 3.0)):
        parent = frame(0, (60, 60 + n))
        off = _link(parent, child, 4.8)
        on = _link(parent, child, 4.8, cover=0.8, cover_rows=14)
        assert off["fwd"][0] == pytest.approx(n / 45.0)
        assert on["fwd"][0] == pytest.approx(want if n >= 14 else n / 45.0)
        assert on["bwd"][0] == pytest.approx(1.0)


def test_covered_links_gain_correct_pixels_on_real_features(objects, objects_real):
    """Real features of the objects (320×240, 24 frames): ``link_cover`` adds correct
    (identified, not gross) pixels and no more gross pixels than it adds correct ones.
    (At 640×480, 4 s, see IdentifyConfig.link_cover: walk 0.632 → 0.670 correct.)"""
    on = _line_metrics(objects, identify_sequence(objects.rig, objects_real, IdentifyConfig()))
    off = _line_metrics(objects, identify_sequence(objects.rig, objects_real,
                                                   IdentifyConfig(link_cover=None)))
    _assert_gains_more_correct_than_gross(on, off)


def test_weak_and_cover_options_are_checked():
    with pytest.raises(InputError, match="IdentifyConfig.link_cover"):
        IdentifyConfig(link_cover=1.5)
    with pytest.raises(InputError, match="IdentifyConfig.cross_weak_margin_px"):
        IdentifyConfig(cross_weak_margin_px=-1.0)


def test_pieces_cut_at_a_kink_are_one_line_and_a_jump_keeps_them_apart():
    """``rejoin_col_px``: two pieces of one polarity in consecutive rows whose ends, continued
    along their own slopes, meet within 0.5 px (a smooth edge the V-line splitter cut at a
    kink) are one line; 1.5 px apart (two edges that met) they stay two; so do pieces of the
    two polarities, and with the option off."""
    from dataclasses import replace

    from irdepth.identify import _Frame
    rig = default_rig(W, H)
    sil = np.zeros((H, W), bool)
    sil[20:200, 20:300] = True
    hl = HLine(row_px=np.full(W, np.nan))

    def lines(offset_px, pol_b=1, rejoin=0.5):
        ra, rb = np.arange(50, 81), np.arange(81, 111)
        ca = np.full(len(ra), 100.0)
        cb = 100.0 + offset_px + 0.15 * np.arange(len(rb))          # a kink: the slope changes
        vl = VLines(row=np.r_[ra, rb].astype(np.int32), col_px=np.r_[ca, cb],
                    start=np.array([0, len(ra), len(ra) + len(rb)], np.int64),
                    polarity=np.array([1, pol_b], np.int8))
        cfg = replace(IdentifyConfig(rejoin_col_px=rejoin), bridge_gap_px=12)
        return _Frame(0, hl, vl, sil, rig, cfg).n_lines

    assert lines(0.15) == 1
    assert lines(1.5) == 2
    assert lines(0.15, pol_b=-1) == 2
    assert lines(0.15, rejoin=None) == 2


def test_rejoined_pieces_gain_correct_pixels_on_real_features(objects, objects_real):
    """Real features of the objects (320×240, 24 frames): ``rejoin_col_px`` adds correct
    (identified, not gross) pixels and fewer gross pixels than correct ones (measured: correct
    12,205 → 12,397, gross 258 → 387). (At 640×480, 2 s,
    see IdentifyConfig.rejoin_col_px: walk 0.727 → 0.779 correct, objects 0.954 → 0.958.)"""
    on = _line_metrics(objects, identify_sequence(objects.rig, objects_real, IdentifyConfig()))
    off = _line_metrics(objects, identify_sequence(objects.rig, objects_real,
                                                   IdentifyConfig(rejoin_col_px=None)))
    _assert_gains_more_correct_than_gross(on, off)
