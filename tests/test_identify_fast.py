"""The compiled identification kernels give the NumPy reference code's results bit for bit.

``irdepth.identify`` runs the inner loops of the window solve (counting, propagation, snapping to
the catalogue, unique planes, the no-split rule) as numba kernels; the NumPy code they replace
stays in the module and runs instead with ``identify._FAST = False``. Here both run on the real
detectors' features of short simulated 320×240 captures (a person behind a moving occluder, and
objects with the stripe light on the left, Sx < 0), offline and causal, and every output of every frame — the V-lines,
α, method, confidence, β, the refusal counts — must be identical (NaN where NaN). The runs must
also exercise the kernels: lines identified by tracking and by counting, refusals counted.
"""
from __future__ import annotations

import numpy as np
import pytest

import irdepth.identify as identify
from irdepth.identify import Identifier, IdentifyConfig, PlaneCatalogue, identify_sequence
from irdepth.pipeline import recording_features
from irdepth.recording import Recording
from irdepth.rig import ReferenceStrip, StripeLight, default_rig
from irdepth.sim.simulate import simulate
from irdepth.types import METHOD_COUNTING, METHOD_INTER_BACKWARD, METHOD_INTER_FORWARD

W, H = 320, 240


@pytest.fixture(scope="module")
def occlude(tmp_path_factory):
    path = tmp_path_factory.mktemp("fast") / "occlude"
    simulate(path, scene="occlude", n_frames=20, rig=default_rig(W, H), seed=0, overwrite=True)
    return recording_features(Recording(path)), Recording(path).rig


@pytest.fixture(scope="module")
def mirrored(tmp_path_factory):
    rig = default_rig(W, H)
    rig = rig.replace(stripe_light=StripeLight(position_m=(-0.45, 0.0, 0.0)),
                      reference_strip=ReferenceStrip(columns_px=(300, 316),
                                                     plane=rig.reference_strip.plane))
    path = tmp_path_factory.mktemp("fast") / "mirrored"
    simulate(path, scene="objects", n_frames=20, rig=rig, seed=4, overwrite=True)
    return recording_features(Recording(path)), Recording(path).rig


def _run(features, rig, cfg, fast: bool, monkeypatch):
    monkeypatch.setattr(identify, "_FAST", fast)
    return identify_sequence(rig, features, cfg)


def _lockstep(features, rig, cfg, monkeypatch):
    """Both paths side by side, push by push; after every push the window's state (α, method,
    hops, blocked, refusals of every frame) must be identical too, not only the outputs."""
    def same_state(fa, fb, when):
        assert np.array_equal(fa.alpha, fb.alpha, equal_nan=True), (when, fa.index)
        for name in ("method", "hops", "blocked"):
            x, y = getattr(fa, name), getattr(fb, name)
            assert x.dtype == y.dtype and np.array_equal(x, y), (when, fa.index, name)
        assert list(fa.rejected.items()) == list(fb.rejected.items()), (when, fa.index)

    fast, ref = Identifier(rig, cfg), Identifier(rig, cfg)
    out_fast, out_ref = [], []
    frames = {}   # every frame that was in the window: its final state is compared at the end
    for feat in features:
        monkeypatch.setattr(identify, "_FAST", True)
        out_fast += fast.push(*feat)
        monkeypatch.setattr(identify, "_FAST", False)
        out_ref += ref.push(*feat)
        assert len(fast.window) == len(ref.window)
        for fa, fb in zip(fast.window, ref.window):
            same_state(fa, fb, feat[0])
            frames[fa.index] = (fa, fb)
    monkeypatch.setattr(identify, "_FAST", True)
    out_fast += fast.flush()
    monkeypatch.setattr(identify, "_FAST", False)
    out_ref += ref.flush()
    for fa, fb in frames.values():
        same_state(fa, fb, "final")
    return out_fast, out_ref


def _assert_identical(fast, ref):
    assert [fl.index for fl in fast] == [fl.index for fl in ref]
    for a, b in zip(fast, ref):
        for name in ("row", "col_px", "start", "polarity"):
            x, y = getattr(a.vlines, name), getattr(b.vlines, name)
            assert x.dtype == y.dtype and np.array_equal(x, y), (a.index, name)
        for name in ("alpha", "method", "confidence"):
            x, y = getattr(a, name), getattr(b, name)
            assert x.dtype == y.dtype and np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), \
                (a.index, name)
        assert np.array_equal(a.beta, b.beta, equal_nan=True) and a.beta_predicted == b.beta_predicted
        assert list(a.rejected.items()) == list(b.rejected.items()), a.index


def _totals(results):
    seg_px = {}
    rej = {}
    for fl in results:
        n = np.diff(fl.vlines.start)
        for m in (METHOD_INTER_FORWARD, METHOD_INTER_BACKWARD, METHOD_COUNTING):
            seg_px[m] = seg_px.get(m, 0) + int(n[fl.method == m].sum())
        for k, v in fl.rejected.items():
            rej[k] = rej.get(k, 0) + v
    return seg_px, rej


@pytest.mark.parametrize("scene", ["occlude", "mirrored"])
@pytest.mark.parametrize("causal", [False, True])
def test_fast_equals_reference(scene, causal, request, monkeypatch):
    features, rig = request.getfixturevalue(scene)
    cfg = IdentifyConfig(causal=causal)
    fast, ref = _lockstep(features, rig, cfg, monkeypatch)
    _assert_identical(fast, ref)
    # The kernels were exercised: tracked and counted lines, refusals.
    px, rej = _totals(ref)
    assert px[METHOD_INTER_FORWARD] > 0 and px[METHOD_COUNTING] > 0
    if not causal:
        assert px[METHOD_INTER_BACKWARD] > 0
    assert rej["counting"] > 0
    # Catalogue refusals: on the occlude scene (the short mirrored walk may have none).
    assert rej["catalogue"] > 0 or scene == "mirrored"


def test_fast_equals_reference_without_catalogue(occlude, monkeypatch):
    """No catalogue: counting steps by the learnt α step alone, nothing is snapped; the weak-link
    rule on."""
    features, rig = occlude
    cfg = IdentifyConfig(catalogue=False, sweep_prediction=False, link_weak_shift=0.08)
    fast = _run(features, rig, cfg, True, monkeypatch)
    ref = _run(features, rig, cfg, False, monkeypatch)
    _assert_identical(fast, ref)
    px, _ = _totals(ref)
    assert px[METHOD_COUNTING] > 0


def test_snap_fast_equals_reference(monkeypatch):
    """Snapping on its edge cases: α on a plane, halfway between two, beyond both ends, NaN,
    an empty polarity, a plane of the other polarity nearby."""
    cat = PlaneCatalogue()
    cat._trusted = {1: np.array([0.10, 0.13, 0.16, 0.25]), -1: np.array([0.115, 0.145])}
    rng = np.random.default_rng(0)
    alpha = np.r_[cat._trusted[1], cat._trusted[-1], 0.115, 0.145, 0.205, 0.0, 0.4, np.nan,
                  rng.uniform(0.05, 0.3, 400)]
    pol = np.r_[np.ones(4), -np.ones(2), 1, 1, 1, -1, -1, 1,
                rng.choice([-1, 1], 400)].astype(np.int8)
    for step, period in ((0.015, 0.03), (0.015, 0.1), (0.0, 0.03)):
        monkeypatch.setattr(identify, "_FAST", True)
        a1, s1 = cat.snap(alpha, pol, step, period)
        monkeypatch.setattr(identify, "_FAST", False)
        a0, s0 = cat.snap(alpha, pol, step, period)
        assert np.array_equal(a1, a0, equal_nan=True) and np.array_equal(s1, s0)
        assert s0.dtype == s1.dtype == np.int8
    # The three outcomes all occur (α on a plane snaps; between two planes is refused).
    assert set(np.unique(s0)) == {-1, 0, 1}
    cat._trusted = {1: np.zeros(0), -1: np.array([0.115])}
    monkeypatch.setattr(identify, "_FAST", True)
    a1, s1 = cat.snap(alpha, pol, 0.015, 0.03)
    monkeypatch.setattr(identify, "_FAST", False)
    a0, s0 = cat.snap(alpha, pol, 0.015, 0.03)
    assert np.array_equal(a1, a0, equal_nan=True) and np.array_equal(s1, s0)


def test_propagate_fast_equals_reference(monkeypatch):
    """Tracking on random links built to hit every branch: tied scores, competitors with
    another α (ambiguity), blocked and crossing-identified children, the H-line check, and the
    backward arbitration (override, agree, clash) that the captures above never reach."""
    from types import SimpleNamespace

    rig = default_rig(W, H)
    planes = np.array([0.100, 0.115, 0.130, 0.1301, np.nan])
    n_clash = n_over = 0
    for seed in range(200):
        rng = np.random.default_rng(seed)
        Lp, Lc, K = 25, 25, 90
        ident = Identifier(rig, IdentifyConfig(hline_check=bool(seed % 2)))
        ident._pair_steps[1].extend([0.015] * 5)
        ident._pair_steps[-1].extend([0.015] * 5)
        link = dict(a=rng.integers(0, Lp, K), b=rng.integers(0, Lc, K),
                    count=rng.integers(1, 12, K),
                    fwd=np.round(rng.uniform(0.3, 1.0, K), 1), bwd=np.round(rng.uniform(0.3, 1.0, K), 1),
                    fwd_ok=rng.uniform(size=K) < 0.9, bwd_ok=rng.uniform(size=K) < 0.9,
                    shift_px=rng.uniform(0, 3, K))
        parent = (rng.choice(planes, Lp), rng.integers(0, 6, Lp).astype(np.int32))
        check = np.where(rng.uniform(size=(Lc, 5)) < 0.5, rng.choice(planes[:4], (Lc, 5)), np.nan)
        start = dict(alpha=rng.choice(planes, Lc),
                     method=rng.choice([0, 1, 2, 3], Lc).astype(np.int8),
                     hops=rng.integers(0, 8, Lc).astype(np.int32),
                     blocked=rng.uniform(size=Lc) < 0.1)
        for forward in (True, False):
            res = []
            for fast in (True, False):
                monkeypatch.setattr(identify, "_FAST", fast)
                child = SimpleNamespace(**{k: v.copy() for k, v in start.items()},
                                        alpha_check=check, nb=None,
                                        rejected=dict(conflicts=0, hline=0))
                ident._propagate(link, parent, child, forward=forward, method=3)
                res.append(child)
            f, r = res
            assert np.array_equal(f.alpha, r.alpha, equal_nan=True), (seed, forward)
            for name in ("method", "hops", "blocked"):
                assert getattr(f, name).dtype == getattr(r, name).dtype
                assert np.array_equal(getattr(f, name), getattr(r, name)), (seed, forward, name)
            assert f.rejected == r.rejected, (seed, forward)
            n_clash += r.rejected["conflicts"]
            n_over += int(((r.method == 3) & np.isfinite(start["alpha"])).sum())
    assert n_clash > 0 and n_over > 0    # the arbitration's branches were taken
