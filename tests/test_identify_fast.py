"""The compiled identification kernels give the NumPy reference code's results bit for bit.

``irdepth.identify`` runs the inner loops of the window solve (counting, propagation, snapping to
the catalogue, unique planes, the no-split rule) as numba kernels; the NumPy code they replace
stays in the module and runs instead with ``identify._FAST = False``. Here both run on the real
detectors' features of short simulated 320×240 captures (a person behind a moving occluder, and
objects with the stripe light on the left, Sx < 0), offline and causal, and every output of every frame — the V-lines,
α, method, confidence, β, the refusal counts — must be identical (NaN where NaN). The runs must
also exercise the kernels: lines identified by tracking and by counting, refusals counted. The
motion step's kernels (silhouette shifts, the neighbours' depth rows, the vote) need a catalogue,
which forms only at 640×480: they run on a short 640×480 running capture, and on random inputs
built to reach their edge cases.
"""
from __future__ import annotations

import numpy as np
import pytest

import irdepth.identify as identify
from irdepth.identify import Identifier, IdentifyConfig, PlaneCatalogue, identify_sequence
from irdepth.pipeline import recording_background_lines, recording_features
from irdepth.recording import Recording
from irdepth.rig import ReferenceStrip, StripeLight, default_rig
from irdepth.sim.simulate import simulate
from irdepth.types import (METHOD_COUNTING, METHOD_INTER_BACKWARD, METHOD_INTER_FORWARD,
                           METHOD_MOTION)

W, H = 320, 240


@pytest.fixture(scope="module")
def occlude_rec(tmp_path_factory):
    path = tmp_path_factory.mktemp("fast") / "occlude"
    simulate(path, scene="occlude", n_frames=20, rig=default_rig(W, H), seed=0, overwrite=True)
    return Recording(path)


@pytest.fixture(scope="module")
def occlude(occlude_rec):
    return recording_features(occlude_rec), occlude_rec.rig


@pytest.fixture(scope="module")
def mirrored(tmp_path_factory):
    rig = default_rig(W, H)
    rig = rig.replace(stripe_light=StripeLight(position_m=(-0.45, 0.0, 0.0)),
                      reference_strip=ReferenceStrip(columns_px=(300, 316),
                                                     plane=rig.reference_strip.plane))
    path = tmp_path_factory.mktemp("fast") / "mirrored"
    simulate(path, scene="objects", n_frames=20, rig=rig, seed=4, overwrite=True)
    return recording_features(Recording(path)), Recording(path).rig


@pytest.fixture(scope="module")
def running(tmp_path_factory):
    path = tmp_path_factory.mktemp("fast") / "run"
    simulate(path, scene="walk", motion="run", n_frames=16, rig=default_rig(640, 480), seed=0,
             overwrite=True)
    return recording_features(Recording(path)), Recording(path).rig


def _run(features, rig, cfg, fast: bool, monkeypatch):
    monkeypatch.setattr(identify, "_FAST", fast)
    return identify_sequence(rig, features, cfg)


def _lockstep(features, rig, cfg, monkeypatch, background=()):
    """Both paths side by side, push by push (after learning from the same ``background``
    frames); after every push the window's state (α, method, hops, blocked, refusals of every
    frame) must be identical too, not only the outputs."""
    def same_state(fa, fb, when):
        assert np.array_equal(fa.alpha, fb.alpha, equal_nan=True), (when, fa.index)
        for name in ("method", "hops", "blocked"):
            x, y = getattr(fa, name), getattr(fb, name)
            assert x.dtype == y.dtype and np.array_equal(x, y), (when, fa.index, name)
        assert list(fa.rejected.items()) == list(fb.rejected.items()), (when, fa.index)

    fast, ref = Identifier(rig, cfg), Identifier(rig, cfg)
    for hl, vl in background:
        monkeypatch.setattr(identify, "_FAST", True)
        n_fast = fast.learn_background(hl, vl)
        monkeypatch.setattr(identify, "_FAST", False)
        assert ref.learn_background(hl, vl) == n_fast
    for p in (1, -1):
        assert np.array_equal(fast.catalogue.trusted(p), ref.catalogue.trusted(p))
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


def test_fast_equals_reference_with_the_background_learnt(occlude, occlude_rec, monkeypatch):
    """The background frames' crossings learnt first (whole-frame lines: the compiled bridging
    and neighbour kernels on the empty scene), then the stream, offline: identical."""
    features, rig = occlude
    bg = recording_background_lines(occlude_rec)
    fast, ref = _lockstep(features, rig, IdentifyConfig(), monkeypatch, background=bg)
    _assert_identical(fast, ref)
    assert Identifier(rig).learn_background(*bg[0]) > 20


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


@pytest.mark.parametrize("causal", [False, True])
def test_motion_fast_equals_reference(causal, running, monkeypatch):
    """The motion step compiled (_shift_kernel, _depth_rows_kernel, _motion_vote_kernel) on a
    running subject: the window's state after every push and every output identical; the step
    identified lines (offline, and in causal mode from the first frame on)."""
    features, rig = running
    cfg = IdentifyConfig(causal=causal, motion_causal_warmup=0)
    fast, ref = _lockstep(features, rig, cfg, monkeypatch)
    _assert_identical(fast, ref)
    n_motion = sum(int(np.diff(fl.vlines.start)[fl.method == METHOD_MOTION].sum()) for fl in ref)
    assert n_motion > (2000 if not causal else 200), n_motion


def _blobs(rng, h, w, n):
    """A 0/1 uint8 mask of n random rectangles and ellipses (some touching the image border)."""
    m = np.zeros((h, w), np.uint8)
    yy, xx = np.mgrid[:h, :w]
    for _ in range(n):
        cy, cx = rng.integers(0, h), rng.integers(-10, w + 10)
        ry, rx = rng.integers(3, h // 2), rng.integers(2, 30)
        if rng.uniform() < 0.5:
            m[max(cy - ry, 0):cy + ry, max(cx - rx, 0):max(cx + rx, 0)] = 1
        else:
            m[((yy - cy) / ry) ** 2 + ((xx - cx) / rx) ** 2 <= 1.0] = 1
    return m


def test_shift_kernel_equals_reference():
    """_shift_kernel against Identifier._silhouette_shift (cv2.matchTemplate) on random masks:
    shifted and reshaped blobs, patches at both image borders, patches without any outline
    (ties, which go to the smallest shift), lines with sub-pixel columns; and on a margin and a
    search range other than the defaults."""
    from types import SimpleNamespace

    h, w = 120, 160
    n_tie = n_moved = 0
    for seed in range(40):
        rng = np.random.default_rng(seed)
        cfg = IdentifyConfig() if seed % 2 else IdentifyConfig(motion_margin_px=7,
                                                               motion_max_shift_px=13)
        ident = Identifier(default_rig(w, h), cfg)
        g = _blobs(rng, h, w, rng.integers(0, 5))
        f = np.roll(g, rng.integers(-30, 31), axis=1)
        f |= _blobs(rng, h, w, rng.integers(0, 2))           # not only a shifted copy
        if seed % 7 == 0:
            f[:] = 1                                         # a patch without outline
        starts, rows, cols = [0], [], []
        for _ in range(30):
            n = int(rng.integers(1, 60))
            r0 = int(rng.integers(0, h - n + 1))
            c = rng.uniform(-0.4, w - 0.6) + np.cumsum(rng.normal(0, 0.7, n))
            rows.append(np.arange(r0, r0 + n))
            cols.append(np.clip(c, -0.4, w - 0.6))
            starts.append(starts[-1] + n)
        l_start = np.asarray(starts, np.int64)
        p_row = np.concatenate(rows).astype(np.int64)
        p_col = np.concatenate(cols)
        lines = np.arange(30, dtype=np.int64)
        got = identify._shift_kernel(f, g, lines, l_start, p_row, p_col, int(cfg.motion_margin_px),
                                     int(cfg.motion_max_shift_px))
        F, G = SimpleNamespace(sil=f), SimpleNamespace(sil=g)
        for l in lines:
            i0, i1 = l_start[l], l_start[l + 1]
            c = p_col[i0:i1]
            want = ident._silhouette_shift(F, G, int(p_row[i0]), int(p_row[i1 - 1]),
                                           int(np.floor(c.min())), int(np.ceil(c.max())))
            assert got[l] == want, (seed, l)
            n_tie += want == 0
            n_moved += want != 0
    assert n_tie > 50 and n_moved > 300


def test_motion_vote_fast_equals_reference(monkeypatch):
    """Identifier._motion, compiled and NumPy, on random frames built to reach every branch: the
    neighbour's lines the candidate lines were shifted from (hits), noisy lines (misses), gaps
    wider than the interpolation allows, tied votes, one plane or none in a polarity, two
    neighbours that agree or disagree, lines already identified or blocked, the H-line check."""
    from types import SimpleNamespace

    h, w = 120, 160
    rig = default_rig(w, h)
    n_ident = n_refused = 0
    for seed in range(120):
        rng = np.random.default_rng(seed)
        ident = Identifier(rig, IdentifyConfig())
        planes = np.sort(rng.uniform(0.05, 0.3, 12))
        pos, neg = planes[0::2], planes[1::2]
        if seed % 5 == 1:
            neg = neg[:1]
        elif seed % 5 == 2:
            pos = pos[:0]
        ident.catalogue._trusted = {1: pos, -1: neg}
        ident._steps_cache = (ident._learnt, {1: 0.02, -1: 0.02})
        ident._spacings.append(float(rng.uniform(4.0, 16.0)))
        shift = int(rng.integers(-12, 13))
        sil = np.zeros((h, w), np.uint8)
        sil[10:110, 30:130] = rng.uniform(size=100) < 0.7    # an outline to find the shift by

        def frame(index, cols0, alpha, pol, sil, dx, noise):
            starts, rows, cols, line = [0], [], [], []
            for l, c0 in enumerate(cols0):
                n, r0 = extent[l]
                rows.append(np.arange(r0, r0 + n))
                cols.append(c0 + dx + rng.normal(0, noise[l], n))
                line.append(np.full(n, l))
                starts.append(starts[-1] + n)
            p_row = np.concatenate(rows).astype(np.int64)
            p_col = np.concatenate(cols)
            L = len(cols0)
            return SimpleNamespace(
                index=index, sil=sil, n_lines=L, alpha=alpha.copy(), p_line=np.concatenate(line),
                p_row=p_row, p_col=p_col, p_vx=(p_col - dx - 80.0) / 200.0, l_pol=pol,
                l_start=np.asarray(starts, np.int64), l_n=np.diff(starts).astype(np.int64),
                hops=rng.integers(0, 5, L).astype(np.int32), method=np.zeros(L, np.int8),
                blocked=rng.uniform(size=L) < 0.1, alpha_check=None,
                rejected=dict(hline=0))

        L = 14
        cols0 = np.sort(rng.uniform(45, 115, L))
        cols0[rng.uniform(size=L) < 0.3] += 15.0             # wider gaps here and there
        pol = rng.choice([-1, 1], L).astype(np.int8)
        extent = []
        for _ in range(L):
            n = int(rng.integers(3, 40))
            extent.append((n, int(rng.integers(10, 110 - n))))
        a_g = np.where(pol > 0, rng.choice(pos, L) if len(pos) else np.nan,
                       rng.choice(neg, L) if len(neg) else np.nan)
        a_g[rng.uniform(size=L) < 0.2] = np.nan
        g1 = frame(5, cols0, a_g, pol, sil, 0, np.zeros(L))
        g2 = frame(7, cols0, np.roll(a_g, seed % 3), pol, sil, 0, np.zeros(L))
        a_f = np.where(rng.uniform(size=L) < 0.2, a_g, np.nan)
        f0 = frame(6, cols0, a_f, pol, np.roll(sil, shift, axis=1), shift,
                   np.where(rng.uniform(size=L) < 0.3, 3.0, 0.0))
        if seed % 3 == 0:                                    # the H-line check refuses some
            f0.alpha_check = np.where(rng.uniform(size=(L, 3)) < 0.5,
                                      rng.choice(planes, (L, 3)), np.nan)
        res = []
        for fast in (True, False):
            monkeypatch.setattr(identify, "_FAST", fast)
            f = SimpleNamespace(**{k: (v.copy() if hasattr(v, "copy") else v)
                                   for k, v in vars(f0).items()})
            ident._motion(f, [g1, g2] if seed % 2 else [g1])
            res.append(f)
        a, b = res
        assert np.array_equal(a.alpha, b.alpha, equal_nan=True), seed
        for name in ("method", "hops"):
            assert getattr(a, name).dtype == getattr(b, name).dtype
            assert np.array_equal(getattr(a, name), getattr(b, name)), (seed, name)
        assert a.rejected == b.rejected
        n_refused += b.rejected["hline"]
        for k in a.motion_shift:
            assert np.array_equal(a.motion_shift[k][0], b.motion_shift[k][0])
        n_ident += int((b.method == METHOD_MOTION).sum())
    assert n_ident > 100 and n_refused > 10, (n_ident, n_refused)
