"""V-line recall and precision against the simulator's truth, and the envelope guard's rules.

A 320×240 ``walk`` capture (12 frames) is simulated once per module; the V-lines are detected
with both rules of ``envelope_guard_rule`` and every figure is checked against the true stripe
edges (``evaluate.true_vedges``) with the tolerance named in ``TOL``. Synthetic rows with known
edges check the rules on their own. The figures at 640×480 (30 frames) are in
``bench/bench_features.py``'s output (``--envelope-guard-rule any``).
"""
from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from scipy.special import erf

from irdepth import evaluate as ev
from irdepth.errors import InputError
from irdepth.hline import band_mask, hline_candidates, locate_hline
from irdepth.recording import Recording
from irdepth.rig import default_rig
from irdepth.sim.simulate import simulate
from irdepth.silhouette import background_model, ir_silhouette
from irdepth.vlines import detect_vlines, edge_pixels, link_edges

W, H = 320, 240
TOL = dict(
    recall_all=0.84,          # default rule, all foreground edge pixels, without the plateau
                              # fit (measured 0.846; 0.857 without the crowded-segment filter;
                              # 0.851 with the plateau fit)
    recall_gain=0.004,        # "any" over "all" (measured +0.0056: 0.857 → 0.863)
    rim_gain=0.007,           # … of those within 3 px of the outline (measured 0.694 → 0.704)
    false_all=0.40,           # found pixels with no true edge within 0.5 px (measured 0.376;
                              # 0.211 at 640×480, where fewer pixels lie near an outline)
    false_worse=0.0,          # "any" may not find more false pixels (measured 0.376 → 0.363)
    error_px=0.12,            # median |column − true column| of the matched (measured 0.107)
    col_px=1e-4,              # mirrored edge columns
    rim_plateau_gain=0.04,    # true edges within 3 px of the outline found within 0.5 px,
                              # plateau fit on over off (measured +0.055: 0.586 → 0.640)
    rim_bias_drop_px=0.04,    # … the median signed error into the subject of those found
                              # within 1.5 px drops by (measured 0.056: 0.307 → 0.251 px)
)


def _loaded(path):
    """A simulated recording with what the V-line tests use: rig, ray grid, true V-planes, its
    frames, the background model and every frame's H-line candidates."""
    rec = Recording(path)
    frames = [rec.ir_frame(i) for i in range(rec.n_ir)]
    return (rec, rec.rig, rec.rig.ir_camera.ray_grid(), rec.gt_vplanes(), frames,
            background_model(rec.background_ir()), [hline_candidates(f) for f in frames])


@pytest.fixture(scope="module")
def walk(tmp_path_factory):
    path = tmp_path_factory.mktemp("vl") / "walk"
    simulate(path, scene="walk", n_frames=12, rig=default_rig(W, H), seed=3)
    rec, rig, rays, vp, frames, bg, cands = _loaded(path)
    n = rec.n_ir
    out = dict(frames=frames, sil=[], hline=[], fg=[], tv=[],
               vl={"all": [], "any": [], "plateau": []})
    for i in range(n):
        p, q = (i - 1, i + 1) if 0 < i < n - 1 else ((1, 2) if i == 0 else (n - 2, n - 3))
        h = locate_hline(cands[i][1], cands[i][0], prev_response=cands[p][1],
                         next_response=cands[q][1])
        s = ir_silhouette(frames[i], bg, hline=h)
        z, fg = rec.gt_ir_depth_m(i), rec.gt_ir_mask(i)
        lit = rec.gt_extra_mask("ir_stripe_lit", i)
        out["sil"].append(s)
        out["hline"].append(h)
        out["fg"].append(fg)
        out["tv"].append(ev.true_vedges(z, rays, rig.sx_m, vp["alpha"], vp["polarity"], lit,
                                        mask=fg))
        for rule in ("all", "any"):   # the guard's rules, without the plateau fit
            out["vl"][rule].append(detect_vlines(frames[i], s, hline=h,
                                                 envelope_guard_rule=rule, plateau_fit=False))
        out["vl"]["plateau"].append(detect_vlines(frames[i], s, hline=h))   # the defaults
    return out


def _figures(run, rule):
    """Recall (all, within 3 px of the outline) and precision of one rule over all frames."""
    f, t, t_rim, tall = ([], [], []), ([], [], []), ([], [], []), ([], [], [])
    for i, v in enumerate(run["vl"][rule]):
        tr, tc, _, tp, on = run["tv"][i]
        dist = cv2.distanceTransform(run["fg"][i].astype(np.uint8), cv2.DIST_L2, 5)
        rim = on & (dist[tr, np.clip(np.rint(tc).astype(int), 0, W - 1)] <= 3)
        off = i * (H + 1)  # rows of different frames never match
        for lst, arrs in ((f, (v.row + off, v.col_px, v.polarity[v.segment_of_pixel])),
                          (t, (tr[on] + off, tc[on], tp[on])),
                          (t_rim, (tr[rim] + off, tc[rim], tp[rim])),
                          (tall, (tr + off, tc, tp))):
            for a, b in zip(lst, arrs):
                a.append(b)
    f, t, t_rim, tall = ([np.concatenate(x) for x in y] for y in (f, t, t_rim, tall))
    return (ev.vline_metrics(*f, *t), ev.vline_metrics(*f, *t_rim),
            ev.vline_precision_metrics(*f, *tall))


def test_vline_recall_and_precision_vs_truth_and_the_any_rule_finds_more(walk):
    rec_all, rim_all, prec_all = _figures(walk, "all")
    rec_any, rim_any, prec_any = _figures(walk, "any")
    assert rec_all["n_true"] > 7000 and rim_all["n_true"] > 2000
    assert rec_all["recall"] >= TOL["recall_all"], rec_all
    assert prec_all["false_fraction"] <= TOL["false_all"], prec_all
    assert rec_any["recall"] >= rec_all["recall"] + TOL["recall_gain"], (rec_all, rec_any)
    assert rim_any["recall"] >= rim_all["recall"] + TOL["rim_gain"], (rim_all, rim_any)
    assert prec_any["false_fraction"] <= prec_all["false_fraction"] + TOL["false_worse"], \
        (prec_all, prec_any)
    assert rec_any["median_error_px"] <= TOL["error_px"], rec_any


@pytest.mark.parametrize("run, kw", [("any", dict(envelope_guard_rule="any", plateau_fit=False)),
                                     ("plateau", dict())])
def test_vline_any_rule_and_plateau_compiled_path_equals_edge_pixels_then_link_edges(walk, run,
                                                                                    kw):
    for i in (3, 8):
        f, s, h = walk["frames"][i], walk["sil"][i], walk["hline"][i]
        fast = walk["vl"][run][i]
        r, c, p, st = edge_pixels(f, silhouette=s, **kw)
        slow = link_edges(r, c, p, (H, W), strength=st, inside=s, band=band_mask(h, (H, W)))
        assert fast.n_segments == slow.n_segments > 20
        np.testing.assert_array_equal(fast.row, slow.row)
        np.testing.assert_allclose(fast.col_px, slow.col_px, atol=1e-4)
        np.testing.assert_array_equal(fast.polarity, slow.polarity)


def test_vline_any_rule_edge_pixels_of_a_mirrored_frame_are_mirrored(walk):
    for i in (2, 9):
        f, s = walk["frames"][i], walk["sil"][i]
        ra, ca, pa, sa = edge_pixels(f, silhouette=s, envelope_guard_rule="any")
        rb, cb, pb, sb = edge_pixels(f[:, ::-1].copy(), silhouette=s[:, ::-1].copy(),
                                     envelope_guard_rule="any")
        oa, ob = np.lexsort((ca, ra)), np.lexsort(((W - 1) - cb, rb))
        assert len(ra) > 1000 and len(ra) == len(rb)
        assert np.array_equal(ra[oa], rb[ob]) and np.array_equal(pa[oa], -pb[ob])
        assert np.max(np.abs(ca[oa] - ((W - 1) - cb[ob]))) <= TOL["col_px"]


def _terminator_rows(phase, width=96):
    """Stripes (period 16, soft edges σ 1 px) lit by a light whose cosine rises from 0 at
    column 20 over 10 px (a limb the stripe light grazes), a shadow without the pattern left of
    it; all inside the silhouette. Returns the frame (9 rows) and the true edge columns."""
    x = np.arange(width, dtype=np.float64)
    edges = 22.3 + phase + 8.0 * np.arange(9)        # +, −, +, … from the shadow on
    t = sum((1 if k % 2 == 0 else -1) * 0.5 * (1 + erf((x - e) / math.sqrt(2)))
            for k, e in enumerate(edges))
    shade = 150 * np.sqrt(np.clip((x - 20) / 10.0, 0, 1))
    row = np.where(x < 20, 12.0, 12.0 + shade * t)
    return np.repeat(row[None], 9, axis=0).astype(np.float32), edges


def _terminator_errors(rule, lo, hi, plateau_fit=False):
    err = []
    for phase in np.arange(0, 16, 0.5):
        img, edges = _terminator_rows(phase)
        sil = np.ones(img.shape, bool)
        sil[:, :8] = False
        r, c, _, _ = edge_pixels(img, silhouette=sil, envelope_guard_rule=rule,
                                 plateau_fit=plateau_fit)
        c = c[r == 4]
        err += [np.min(np.abs(c - e)) for e in edges[(edges > lo) & (edges < hi)]]
    return np.array(err)


def test_vline_any_rule_locates_edges_next_to_a_shadow_without_the_pattern():
    # 2–9 px from the shadow the envelopes collapse on the shadow's side: the default rule
    # takes the plain gradient, which the shading (rising away from the shadow) tilts; "any"
    # keeps the normalised one. Measured mean |error| 0.213 → 0.057 px, max 0.384 → 0.133.
    e_all, e_any = _terminator_errors("all", 22, 29), _terminator_errors("any", 22, 29)
    assert len(e_all) == len(e_any) == 14
    assert np.mean(e_all) >= 0.15 and np.max(e_all) >= 0.3, e_all
    assert np.mean(e_any) <= 0.08 and np.max(e_any) <= 0.15, e_any
    # Its cost: the first edge after a dark stripe that joins the shadow (a dark region wider
    # than a period, 9–20 px from the shadow) gets the averaged bright envelope of the rising
    # light, which the default rule refuses there (measured mean 0.069 → 0.153 px, max 0.164
    # → 0.217); beyond, both rules give the same columns.
    e_all, e_any = _terminator_errors("all", 29, 40), _terminator_errors("any", 29, 40)
    assert np.mean(e_any) <= 0.2 and np.max(e_any) <= 0.25, e_any
    e_all, e_any = _terminator_errors("all", 40, 70), _terminator_errors("any", 40, 70)
    np.testing.assert_array_equal(e_all, e_any)


def test_vline_plateau_fit_follows_the_rising_light_next_to_a_shadow():
    # The same rows with the default rule: where it falls back to the plain gradient, the
    # plateau fit normalises by the bright level fitted beyond the edge instead. Measured
    # mean |error| 0.213 → 0.088 px, max 0.384 → 0.181 at 2–9 px from the shadow; 9–20 px
    # out 0.0686 → 0.0682 (one edge of 42 moves); beyond, where the light no longer rises,
    # the columns are the same.
    e_off, e_on = (_terminator_errors("all", 22, 29, plateau_fit=f) for f in (False, True))
    assert len(e_on) == 14
    assert np.mean(e_on) <= 0.11 and np.max(e_on) <= 0.2, e_on
    assert np.mean(e_on) <= 0.5 * np.mean(e_off), (e_off, e_on)
    e_off, e_on = (_terminator_errors("all", 29, 40, plateau_fit=f) for f in (False, True))
    assert np.mean(e_on) <= np.mean(e_off) + 1e-3 and np.max(e_on) <= np.max(e_off) + 1e-3
    e_off, e_on = (_terminator_errors("all", 40, 70, plateau_fit=f) for f in (False, True))
    np.testing.assert_array_equal(e_off, e_on)
    # The light on the other side (Sx < 0): the mirrored rows give the mirrored columns.
    for phase in (0.0, 3.5, 7.25):
        img, _ = _terminator_rows(phase)
        sil = np.ones(img.shape, bool)
        sil[:, :8] = False
        ra, ca, pa, _ = edge_pixels(img, silhouette=sil)
        rb, cb, pb, _ = edge_pixels(img[:, ::-1].copy(), silhouette=sil[:, ::-1].copy())
        oa, ob = np.lexsort((ca, ra)), np.lexsort(((img.shape[1] - 1) - cb, rb))
        assert len(ra) == len(rb) > 50 and np.array_equal(pa[oa], -pb[ob])
        np.testing.assert_allclose(ca[oa], (img.shape[1] - 1) - cb[ob], atol=1e-9)


def _rim_signed_errors(run, key, rim_px=3.0):
    """Signed error, positive into the subject, of the nearest found pixel of the same
    polarity in the row (nan where none within 1.5 px), for every true foreground edge pixel
    within ``rim_px`` of the true outline."""
    out = []
    for i, v in enumerate(run["vl"][key]):
        tr, tc, _, tp, on = run["tv"][i]
        fg = run["fg"][i]
        fr, fc, fp = v.row, v.col_px, v.polarity[v.segment_of_pixel]
        for k in np.flatnonzero(on):
            row, x = fg[tr[k]], tc[k]
            left = np.flatnonzero(~row[:int(x) + 1])
            right = np.flatnonzero(~row[int(x) + 1:])
            dl = x - left[-1] if len(left) else np.inf
            dr = right[0] + int(x) + 1 - x if len(right) else np.inf
            if min(dl, dr) > rim_px:
                continue
            inward = 1.0 if dl < dr else -1.0
            sel = (fr == tr[k]) & (fp == tp[k])
            e = fc[sel] - x
            e = e[np.argmin(np.abs(e))] * inward if sel.any() else np.nan
            out.append(e if abs(e) <= 1.5 else np.nan)
    return np.array(out)


def test_vline_plateau_fit_moves_the_edges_next_to_the_outline_onto_the_true_edge(walk):
    # Within 3 px of the subject's outline the stripe light's foreshortening falls steeply
    # towards the limb and tilts each edge into the subject; the plateau fit takes the bright
    # level from the samples beyond the edge. Measured (12 frames, 320×240), plateau fit off
    # → on: of the 1 590 true edge pixels there, found within 0.5 px 0.586 → 0.640; median
    # signed error of those found within 1.5 px +0.307 → +0.251 px (into the subject); recall
    # of all the foreground edge pixels 0.846 → 0.851, found pixels on no true edge 34.5 →
    # 33.0 %. (At 640×480, 30 frames, bench_features: walk recall 0.910 → 0.918.)
    e_off, e_on = _rim_signed_errors(walk, "all"), _rim_signed_errors(walk, "plateau")
    assert len(e_on) > 1500
    ok_off, ok_on = np.mean(np.abs(e_off) <= 0.5), np.mean(np.abs(e_on) <= 0.5)
    bias_off, bias_on = np.nanmedian(e_off), np.nanmedian(e_on)
    assert ok_on >= ok_off + TOL["rim_plateau_gain"], (ok_off, ok_on)
    assert bias_on <= bias_off - TOL["rim_bias_drop_px"], (bias_off, bias_on)
    rec_off, _, prec_off = _figures(walk, "all")
    rec_on, _, prec_on = _figures(walk, "plateau")
    assert rec_on["recall"] >= TOL["recall_all"], rec_on
    assert prec_on["false_fraction"] <= prec_off["false_fraction"], (prec_off, prec_on)


def test_vline_any_rule_keeps_the_plain_gradient_on_a_lone_blurred_step():
    # A single step has no pattern: the envelopes collapse on both sides, and both rules take
    # the plain gradient (exact to 0.005 px on a Gaussian-blurred step).
    x0, x = 20.3, np.arange(48)
    row = 30 + 150 * 0.5 * (1 + erf((x - x0) / (1.3 * math.sqrt(2))))
    img = np.repeat(row[None, :], 20, axis=0).astype(np.float32)
    for rule in ("all", "any"):
        r, c, p, _ = edge_pixels(img, envelope_guard_rule=rule)
        assert len(r) == 20 and np.all(p == 1)
        assert np.max(np.abs(c - x0)) <= 0.005, (rule, c[:3])


def test_vline_precision_metric_counts_found_pixels_off_every_true_edge():
    tr = np.array([0, 0, 1, 1])
    tc = np.array([10.0, 18.0, 10.2, 18.0])
    tp = np.array([1, -1, 1, -1], np.int8)
    # row 0: on (0.3 px), off (0.6 px); row 1: wrong polarity, on (0.4 px); row 2:
    # no true edge at all
    fr = np.array([0, 0, 1, 1, 2])
    fc = np.array([10.3, 17.4, 18.0, 10.6, 10.0])
    fp = np.array([1, -1, 1, 1, 1], np.int8)
    m = ev.vline_precision_metrics(fr, fc, fp, tr, tc, tp)
    assert m == dict(n_found=5, n_false=3, false_fraction=0.6)
    assert ev.vline_precision_metrics(fr, fc, fp, tr, tc, tp, tol_px=0.7)["n_false"] == 2
    assert ev.vline_precision_metrics(fr[:0], fc[:0], fp[:0], tr, tc, tp)["false_fraction"] == 0.0


@pytest.mark.parametrize("kw", [dict(envelope_guard_rule="some"),
                                dict(envelope_guard_rule=None)])
def test_vline_bad_guard_rule_is_refused_by_message(kw):
    img = np.zeros((20, 40), np.uint8)
    img[:, 10:18] = 200
    with pytest.raises(InputError, match="envelope_guard_rule must be one of all, any"):
        detect_vlines(img, **kw)
    with pytest.raises(InputError, match="envelope_guard_rule must be one of all, any"):
        edge_pixels(img, **kw)


@pytest.mark.parametrize("kw, match", [
    (dict(plateau_samples=1), "plateau_samples must be a whole number >= 2"),
    (dict(plateau_samples=2.5), "plateau_samples must be a whole number >= 2"),
    (dict(plateau_z=-1.0), "plateau_z must be a number >= 0"),
    (dict(plateau_min_slope=float("nan")), "plateau_min_slope must be a number >= 0"),
    (dict(plateau_max_move_px=None), "plateau_max_move_px must be a number >= 0"),
])
def test_vline_bad_plateau_parameters_are_refused_by_message(kw, match):
    img = np.zeros((20, 40), np.uint8)
    img[:, 10:18] = 200
    with pytest.raises(InputError, match=match):
        detect_vlines(img, **kw)
    with pytest.raises(InputError, match=match):
        edge_pixels(img, **kw)


# ----------------------------------------------------------------------------------------------
# A screen whose bright stripes are narrow (bright share 0.25 of the period)
# ----------------------------------------------------------------------------------------------

DUTY_TOL = dict(
    duty=0.01,        # measured bright share vs the screen's 0.25
    recall=0.87,      # V recall of the foreground edge pixels within 0.5 px (measured 0.895;
                      # 640×480, 2 s: 0.941)
    recall_as_if_equal=0.4,   # … with the widths taken as equal, the former rule (0.263)
    error_px=0.1,     # median |column − true column| of the matched (measured 0.089)
)


@pytest.fixture(scope="module")
def narrow(tmp_path_factory):
    from irdepth.sim.render import SimParams
    path = tmp_path_factory.mktemp("vl") / "duty25"
    simulate(path, scene="objects", n_frames=8, rig=default_rig(W, H), seed=5,
             params=SimParams(stripe_duty=0.25))
    rec, rig, rays, vp, frames, bg, cands = _loaded(path)
    out = []
    for i in range(1, rec.n_ir - 1):
        h = locate_hline(cands[i][1], cands[i][0], prev_response=cands[i - 1][1],
                         next_response=cands[i + 1][1])
        s = ir_silhouette(frames[i], bg, hline=h)
        z, fg = rec.gt_ir_depth_m(i), rec.gt_ir_mask(i)
        tv = ev.true_vedges(z, rays, rig.sx_m, vp["alpha"], vp["polarity"],
                            rec.gt_extra_mask("ir_stripe_lit", i), mask=fg)
        out.append((frames[i], s, h, tv))
    return out, bg


def _recall(narrow, **kw):
    f, t = ([], [], []), ([], [], [])
    for i, (frame, s, h, (tr, tc, _, tp, on)) in enumerate(narrow[0]):
        v = detect_vlines(frame, s, hline=h, **kw)
        off = i * (H + 1)
        for lst, arrs in ((f, (v.row + off, v.col_px, v.polarity[v.segment_of_pixel])),
                          (t, (tr[on] + off, tc[on], tp[on]))):
            for a, b in zip(lst, arrs):
                a.append(b)
    return ev.vline_metrics(*[np.concatenate(x) for x in f], *[np.concatenate(x) for x in t])


def test_vline_recall_on_a_screen_of_narrow_bright_stripes(narrow):
    from irdepth.vlines import frame_stripe_duty, stripe_duty
    # The background frame (as the pipeline measures it, once per capture) and the frames.
    assert abs(frame_stripe_duty(narrow[1]) - 0.25) <= DUTY_TOL["duty"]
    for frame, s, h, _ in narrow[0][::3]:
        r, c, p, st = edge_pixels(frame, silhouette=s)
        k = s[r, np.clip(np.rint(c).astype(int), 0, W - 1)]
        assert abs(stripe_duty(r[k], c[k], p[k], st[k]) - 0.25) <= DUTY_TOL["duty"]
    m = _recall(narrow)
    assert m["n_true"] > 2500
    assert m["recall"] >= DUTY_TOL["recall"], m
    assert m["median_error_px"] <= DUTY_TOL["error_px"], m
    # The pattern test and the crowded filter with stripes of equal width (the former rule)
    # lose most of them.
    assert _recall(narrow, stripe_duty=0.5)["recall"] <= DUTY_TOL["recall_as_if_equal"]


@pytest.mark.parametrize("duty", [0.0, 1.0, 0.99, float("nan"), "a"])
def test_vline_bad_stripe_duty_is_refused_by_message(duty):
    img = np.zeros((20, 40), np.uint8)
    img[:, 10:18] = 200
    with pytest.raises(InputError, match="stripe_duty must be a number in"):
        detect_vlines(img, stripe_duty=duty)


@pytest.mark.parametrize("duty", [0.25, 0.75])
def test_vline_pattern_of_unequal_stripes_is_kept_and_its_duty_measured_mirror_symmetric(duty):
    """Rows of a 16 px pattern whose bright stripes are 4 (12) px wide, blurred edges at known
    columns: the measured bright share is the screen's, every edge is kept, and the mirror
    gives the mirrored columns; with the widths taken as equal the pattern test drops them."""
    from irdepth.vlines import pattern_support, stripe_duty
    width, period, x0 = 128, 16.0, 10.3
    x = np.arange(width)[None, :]
    step = lambda c0: 0.5 * (1 + erf((x - c0) / (1.0 * math.sqrt(2))))
    edges = []
    for k in range(7):
        edges += [x0 + k * period, x0 + k * period + duty * period]   # +1, then −1
    img = 30.0 + sum((-1) ** k * 160 * step(c) for k, c in enumerate(edges))
    img = np.repeat(img, 40, axis=0).astype(np.float32)
    r, c, p, st = edge_pixels(img)
    assert abs(stripe_duty(r, c, p, st) - duty) <= 0.005
    v = detect_vlines(img)
    assert v.n_segments == len(edges)
    med = np.array([np.median(v.segment(s)[1]) for s in range(v.n_segments)])
    np.testing.assert_allclose(med[2:-2], edges[2:-2], atol=0.05)
    np.testing.assert_allclose(med, edges, atol=0.25)   # the envelopes end with the pattern
    assert np.all(pattern_support(v) == 1.0)
    vm = detect_vlines(img[:, ::-1].copy())
    medm = np.array([np.median(vm.segment(s)[1]) for s in range(vm.n_segments)])
    np.testing.assert_allclose(np.sort((width - 1) - medm), med, atol=1e-6)
    assert detect_vlines(img, stripe_duty=0.5).n_segments == 0
