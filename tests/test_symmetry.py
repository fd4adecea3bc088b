"""Nothing may depend on which side of the camera the stripe light is (Sx > 0 or Sx < 0).

The control is a *mirrored* capture (:func:`irdepth.sim.mirror.mirror_recording`): the same scene
seen in a mirror, light on the other side. (A simulation with −Sx is a mirrored light, not a
mirrored scene: on the walk its figures differ from +Sx's because the person's arms and shadows
differ, with oracle features as much as with real ones.) Code without a side preference turns a
mirrored input into the mirrored output, so:

* the edge pixels of every mirrored frame are the mirror of the original's, exactly (up to the
  float32 rounding of the sub-pixel columns); the H-line is but for a few columns where its
  curves, linked from the left with a predicted slope, resolve a fork and its mirror (a merge)
  differently; where the H-lines agree, the IR silhouette is exactly mirrored and the V-lines
  are but for edges at exactly k + ½ (rounded to one pixel of the two for the silhouette and
  band tests);
* the identification of exactly mirrored features gives exactly the negated α by the same method
  for every segment (the α ordering against the columns, the left/right neighbours of line
  counting, the plane catalogue's lattice and every tie-break are tested by this);
* the reconstruction of a mirrored capture scores the same figures against its mirrored truth,
  within the tolerances of ``TOL``.

Captures, simulated (and mirrored) once per module: a walk at 320×240 (16 frames, seed 0, the
default rig: Sx = +0.45 m), a walk at 640×480 with the light on the left (Sx = −0.45 m, 16
frames; the identification's tie-breaks show only on a capture this rich) and the objects at
320×240 (20 frames). Before the fixes (NMS ties in ``vlines``, side-preferring tie-breaks in
``identify``) five of these tests failed: the objects' identified fraction, for one, was 0.858
mirrored against 0.868.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from irdepth import evaluate as ev
from irdepth.identify import IdentifyConfig, identify_sequence
from irdepth.output import OutputWriter, ReconstructionReader
from irdepth.pipeline import ReconstructConfig, reconstruct, recording_features
from irdepth.recording import Recording
from irdepth.rig import default_rig
from irdepth.sim.mirror import mirror_recording, mirror_rig
from irdepth.sim.oracle import oracle_frame
from irdepth.sim.simulate import simulate
from irdepth.types import HLine, VLines
from irdepth.vlines import edge_pixels

W, H = 320, 240
N_FRAMES = 16

TOL = dict(
    col_px=1e-6,          # W − 1 − column (float32 sub-pixel arithmetic: measured 1.5e-7)
    row_px=1e-6,          # H-line rows: float32 responses summed in the other order
    hline_columns=0.02,   # H-line columns not mirrored (measured 0.008)
    vline_segments=0.01,  # V-line segments not mirrored, where the H-lines agree (measured 0.005)
    ident=0.003,          # objects, identified fraction, mirrored vs original (measured 0.000)
    gross=0.002,          # … gross fraction (measured 0.0002)
    coverage=0.002,       # … dense coverage (measured 0.0000)
    depth_mm=1.5,         # … dense median and p90 |z − z_true|: depth PNGs hold whole mm, so
                          # these move in 1 mm steps (measured 0.0 / 1.0 mm)
    vis_iou=0.002,        # … VIS silhouette IoU (measured 0.0000)
)


@pytest.fixture(scope="module")
def recs(tmp_path_factory):
    d = tmp_path_factory.mktemp("symmetry")
    simulate(d / "orig", scene="walk", n_frames=N_FRAMES, rig=default_rig(W, H), seed=0,
             overwrite=True)
    mirror_recording(d / "orig", d / "mirror")
    return Recording(d / "orig"), Recording(d / "mirror")


@pytest.fixture(scope="module")
def feats(recs):
    return recording_features(recs[0]), recording_features(recs[1])


def _mirror_vlines(v: VLines, width: int) -> tuple[VLines, np.ndarray]:
    """Segments of the mirrored image in the detector's order (first pixel by row, then column);
    returns them and, for each, the index of the original segment."""
    first_row = v.row[v.start[:-1]]
    first_col = (width - 1) - v.col_px[v.start[:-1]]
    perm = np.lexsort((first_col, first_row))
    rows, cols = [], []
    for s in perm:
        a, b = v.start[s], v.start[s + 1]
        rows.append(v.row[a:b])
        cols.append((width - 1) - v.col_px[a:b])
    start = np.zeros(len(perm) + 1, np.int64)
    start[1:] = np.cumsum(v.length[perm])
    if not len(perm):
        return VLines.empty(), perm
    return VLines(row=np.concatenate(rows).astype(np.int32), col_px=np.concatenate(cols),
                  start=start, polarity=(-v.polarity[perm]).astype(np.int8)), perm


def _segments(v: VLines, *, mirror_width: int | None = None) -> list:
    """Segments as sorted (rows, cols, polarity) tuples, columns mirrored if asked."""
    out = []
    for s in range(v.n_segments):
        a, b = v.start[s], v.start[s + 1]
        c = v.col_px[a:b] if mirror_width is None else (mirror_width - 1) - v.col_px[a:b]
        p = int(v.polarity[s]) if mirror_width is None else -int(v.polarity[s])
        out.append((tuple(v.row[a:b].tolist()), c, p))
    out.sort(key=lambda t: (t[0][0], float(t[1][0])))
    return out


# ----------------------------------------------------------------------------------------------
# The mirror itself
# ----------------------------------------------------------------------------------------------

def test_mirror_rig_flips_the_side_and_is_an_involution():
    rig = default_rig(W, H)
    m = mirror_rig(rig)
    assert m.sx_m == -rig.sx_m
    assert m.reference_strip.columns_px == (W - 1 - rig.reference_strip.columns_px[1],
                                            W - 1 - rig.reference_strip.columns_px[0])
    assert m.vis_camera.translation_m[0] == -rig.vis_camera.translation_m[0]
    assert mirror_rig(m) == rig


def test_mirrored_truth_is_the_mirror_of_the_truth(recs):
    # The mirrored recording's truth, read through the metrics' own code, is the mirror of the
    # original's: the stripe edges where the true per-pixel α crosses a V-plane.
    a, b = recs
    for i in (0, N_FRAMES // 2):
        ta = ev.true_vedges(a.gt_ir_depth_m(i), a.rig.ir_camera.ray_grid(), a.rig.sx_m,
                            a.gt_vplanes()["alpha"], a.gt_vplanes()["polarity"],
                            a.gt_extra_mask("ir_stripe_lit", i), mask=a.gt_ir_mask(i))
        tb = ev.true_vedges(b.gt_ir_depth_m(i), b.rig.ir_camera.ray_grid(), b.rig.sx_m,
                            b.gt_vplanes()["alpha"], b.gt_vplanes()["polarity"],
                            b.gt_extra_mask("ir_stripe_lit", i), mask=b.gt_ir_mask(i))
        ka = sorted(zip(ta[0].tolist(), np.round(ta[1], 4).tolist(), ta[3].tolist()))
        kb = sorted(zip(tb[0].tolist(), np.round((W - 1) - tb[1], 4).tolist(),
                        (-tb[3]).tolist()))
        assert len(ka) > 500 and ka == kb


# ----------------------------------------------------------------------------------------------
# Features
# ----------------------------------------------------------------------------------------------

def test_edge_pixels_tie_rule_is_symmetric():
    # 8-bit frames give equal gradients side by side. A plateau of two equal gradients is one
    # edge, at the plateau's centre; a shoulder (two equal gradients, then a larger one) is no
    # peak — the former rule (> left, >= right) found one on a shoulder rising to the right and
    # none on its mirror; a one-pixel ridge (+g then −g) is no edge of either polarity — the
    # former rule took the polarity of its left half. Each profile fills its frame's rows.
    cases = {"plateau": ([0] * 8 + [4] + [8] * 7, [8.0]),
             "shoulder": ([0] * 6 + [2, 4] + [8] * 8, [8.0 - 0.5 + 0.0]),
             "ridge": ([0] * 8 + [6] + [0] * 7, [])}
    for name, (profile, want) in cases.items():
        img = np.tile(np.asarray(profile, np.float32), (5, 1))
        for mirrored in (False, True):
            frame = img[:, ::-1].copy() if mirrored else img
            r, c, p, s = edge_pixels(frame, threshold=1.0)
            got = sorted(c[r == 2].tolist())
            if mirrored:
                got = sorted(15.0 - x for x in got)
            if name == "shoulder":   # one peak, the larger gradient (between 7 and 8)
                assert len(got) == 1 and 7.0 < got[0] < 8.0, (name, mirrored, got)
            else:
                assert got == want, (name, mirrored, got)


def test_edge_pixels_of_mirrored_frames_are_mirrored(recs):
    a, b = recs
    for i in range(0, N_FRAMES, 3):
        fa, fb = a.ir_frame(i), b.ir_frame(i)
        ra, ca, pa, sa = edge_pixels(fa)
        rb, cb, pb, sb = edge_pixels(fb)
        oa = np.lexsort((ca, ra))
        ob = np.lexsort(((W - 1) - cb, rb))
        assert len(ra) > 2000 and len(ra) == len(rb)
        assert np.array_equal(ra[oa], rb[ob]) and np.array_equal(pa[oa], -pb[ob])
        assert np.max(np.abs(ca[oa] - ((W - 1) - cb[ob]))) <= TOL["col_px"]
        assert np.array_equal(sa[oa], sb[ob])


def test_features_of_a_mirrored_capture_are_mirrored(feats):
    # The H-line's curves are linked column by column from the left with a slope predicted from
    # the columns already linked, so a fork and its mirror, a merge, can resolve differently:
    # a few columns of a few frames differ (measured here 35 of 4 576 found columns, in 3 of 16
    # frames; 33 of 32 624 in 7 of 60 frames of the 640×480 2 s walk). Where the H-lines agree,
    # the IR silhouette is exactly mirrored and the V-lines are but for edges at k + ½
    # (measured 5 of 1 002 segments; 146 of 9 488 at 640×480).
    fa, fb = feats
    n_found = n_hdiff = n_seg = n_diff = n_same = 0
    for (i, ha, va, sa), (_, hb, vb, sb) in zip(fa, fb):
        h1, h2 = ha.row_px, hb.row_px[::-1]
        both = np.isfinite(h1) & np.isfinite(h2)
        off = np.isfinite(h1) != np.isfinite(h2)
        off[both] = np.abs(h1[both] - h2[both]) > TOL["row_px"]
        n_found += int(np.isfinite(h1).sum())
        n_hdiff += int(off.sum())
        if off.any():
            continue
        n_same += 1
        assert np.array_equal(sa, sb[:, ::-1]), f"frame {i}"
        A, B = _segments(va), _segments(vb, mirror_width=W)
        n_seg += len(A)
        if len(A) != len(B):
            n_diff += abs(len(A) - len(B))
            continue
        for (r1, c1, p1), (r2, c2, p2) in zip(A, B):
            n_diff += not (r1 == r2 and p1 == p2 and np.max(np.abs(c1 - c2)) <= TOL["col_px"])
    assert n_hdiff <= TOL["hline_columns"] * n_found
    assert n_same >= N_FRAMES // 2
    assert n_seg > 400 and n_diff <= TOL["vline_segments"] * n_seg   # 465 segments compared


# ----------------------------------------------------------------------------------------------
# Identification
# ----------------------------------------------------------------------------------------------

def _pixel_alpha(fl, *, mirror_width: int | None = None) -> dict:
    """Per line pixel of a FrameLines: (row, column) -> (α, method), mirrored if asked. Per
    pixel, not per segment: the identifier may cut a segment into pieces (cut_off_plane)."""
    v = fl.vlines
    seg = v.segment_of_pixel
    col = v.col_px if mirror_width is None else (mirror_width - 1) - v.col_px
    a = fl.alpha[seg] if mirror_width is None else -fl.alpha[seg]
    m = fl.method[seg]
    return {(int(r), int(round(c * 1e3))): (float(x), int(k)) for r, c, x, k in zip(v.row, col, a, m)}


def _assert_mirrored(fa, fb, width: int) -> tuple[int, int]:
    """α and method of every pixel of fa equal those of its mirror in fb (α negated)."""
    pa, pb = _pixel_alpha(fa), _pixel_alpha(fb, mirror_width=width)
    assert pa.keys() == pb.keys(), f"frame {fa.index}: the line pixels differ"
    n_id = 0
    for key, (x, k) in pa.items():
        y, kb = pb[key]
        assert np.isfinite(x) == np.isfinite(y), f"frame {fa.index} pixel {key}"
        if np.isfinite(x):
            n_id += 1
            assert abs(x - y) <= 1e-9 and k == kb, f"frame {fa.index} pixel {key}"
    return len(pa), n_id


def _identify_both(features, rig, cfg):
    mirrored, perms = [], []
    for i, h, v, s in features:
        mv, perm = _mirror_vlines(v, rig.ir_camera.width_px)
        mirrored.append((i, HLine(row_px=h.row_px[::-1].copy()), mv, s[:, ::-1].copy()))
        perms.append(perm)
    ra = identify_sequence(rig, features, cfg)
    rb = identify_sequence(mirror_rig(rig), mirrored, cfg)
    return ra, rb, perms


@pytest.fixture(scope="module")
def walk640_left(tmp_path_factory):
    """A 640×480 walk with the stripe light on the left (Sx = −0.45 m), 16 frames, its features."""
    rig = default_rig(640, 480)
    rig = rig.replace(stripe_light=dataclasses.replace(rig.stripe_light,
                                                       position_m=(-0.45, 0.0, 0.0)))
    d = tmp_path_factory.mktemp("symmetry_left")
    simulate(d / "rec", scene="walk", n_frames=16, rig=rig, seed=0, overwrite=True)
    rec = Recording(d / "rec")
    return rec, recording_features(rec)


def test_identification_of_mirrored_features_is_mirrored(walk640_left):
    # Real features, mirrored exactly: every segment gets −α (within float rounding) by the same
    # method. Before the fixes, ties went to the lower line index or the lower α — a side — in
    # duplicates and the catalogue lattice's anchor: 339 of 2 763 segments of this capture
    # differed (the first in frame 0: the lattice's α 0.0017 apart, 2 cm at 2.5 m).
    rec, features = walk640_left
    ra, rb, perms = _identify_both(features, rec.rig, IdentifyConfig())
    n = n_id = 0
    for fa, fb in zip(ra, rb):
        k, k_id = _assert_mirrored(fa, fb, rec.rig.ir_camera.width_px)
        n += k
        n_id += k_id
    assert n > 20000 and n_id > 0.3 * n


def test_identification_of_mirrored_oracle_features_is_mirrored(recs):
    a, b = recs
    cfg = IdentifyConfig()
    vpa, vpb, bt = a.gt_vplanes(), b.gt_vplanes(), a.gt_hplane()
    fa = [(i,) + oracle_frame(a, i, vplanes=vpa, betas=bt) for i in range(a.n_ir)]
    ra, rb, perms = _identify_both(fa, a.rig, cfg)
    for x, y in zip(ra, rb):
        _assert_mirrored(x, y, a.rig.ir_camera.width_px)


# ----------------------------------------------------------------------------------------------
# End to end
# ----------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def objects(tmp_path_factory):
    d = tmp_path_factory.mktemp("symmetry_objects")
    simulate(d / "orig", scene="objects", n_frames=20, rig=default_rig(W, H), seed=0,
             overwrite=True)
    mirror_recording(d / "orig", d / "mirror")
    return Recording(d / "orig"), Recording(d / "mirror")


def test_reconstruction_of_a_mirrored_capture_scores_the_same(objects, tmp_path):
    # End to end on the objects scene (on the small walk the identification is too fragile for a
    # tolerance to mean much: its few crossings feed everything; the exact tests above cover it).
    figs = []
    for rec, name in zip(objects, ("orig", "mirror")):
        out = tmp_path / name
        reconstruct(rec, OutputWriter(out, overwrite=True), config=ReconstructConfig(preview=False))
        figs.append(ev.evaluate_sequence(ReconstructionReader(out), rec))
    a, b = figs
    assert a["lines"]["identified_fraction"] > 0.8      # measured 0.860
    assert abs(a["lines"]["identified_fraction"] - b["lines"]["identified_fraction"]) <= TOL["ident"]
    assert abs(a["lines"]["gross_fraction"] - b["lines"]["gross_fraction"]) <= TOL["gross"]
    assert abs(a["dense"]["coverage"] - b["dense"]["coverage"]) <= TOL["coverage"]
    for k in ("median_abs_error_m", "p90_abs_error_m"):
        assert abs(a["dense"][k] - b["dense"][k]) * 1000 <= TOL["depth_mm"], k
    assert abs(a["vis_mask"]["mean_iou"] - b["vis_mask"]["mean_iou"]) <= TOL["vis_iou"]
