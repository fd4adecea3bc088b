"""VIS-frame processing: projection of the depth lines, silhouette without the cast shadow, densify.

Measured on a small simulated walk (320×240, 15 IR frames → 5 VIS frames) with truth-derived
depth lines (the true stripe-edge pixels on the true foreground and the true laser line, each
with its true depth, as a perfect IR stage would hand them over; optionally degraded), against
``gt/vis_depth``, ``gt/vis_mask`` and ``gt/vis_shadow``. Synthetic inputs with known answers
check the projection, the depth-edge handling and the occluding-contour extrapolation.

The bounds below are for 320×240, where the stripe period stays 16 IR pixels, so a limb carries
one or two lines; at 640×480 (bench/bench_dense.py) the errors are about half.
"""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from irdepth.densify import DENSIFY_METHODS, densify, filter_lines, resolve_candidates
from irdepth.errors import InputError
from irdepth.evaluate import dense_metrics, mask_metrics, recording_line_samples
from irdepth.project import line_spacing_px, project_candidates_to_vis, project_lines_to_vis
from irdepth.recording import Recording
from irdepth.rig import default_rig
from irdepth.vis_silhouette import vis_background, vis_silhouette

W, H = 320, 240
N_IR = 15

# Tolerances, in one place (measured values in the comments, 320×240, seed 0)
PROJ_MEDIAN_ERR_M = 0.003    # projected truth vs gt/vis_depth at the same pixel (≈ 1.1 mm)
PROJ_ON_FG = 0.97            # fraction of projected points on the true VIS foreground (≈ 0.99)
SIL_IOU_MIN = 0.95           # silhouette with shadow removal (≈ 0.973; degraded lines ≈ 0.974)
SIL_GAIN_MIN = 0.25          # … better than plain differencing by at least this (plain ≈ 0.62)
IR_GAIN_MIN = 0.06           # … and than the photometric model alone (≈ 0.86)
SHADOW_LEFT_MAX = 0.04       # fraction of the true cast shadow left in it (≈ 0.01; plain ≈ 1.0)
DENSE_COVERAGE_MIN = 0.99    # inside the true mask (≈ 0.997)
DENSE_MEDIAN_MAX_M = 0.01    # (≈ 0.6–0.7 cm)
DENSE_P90_MAX_M = 0.035      # (≈ 2.3–3.2 cm at 320×240, rowwise with degraded lines the worst)
RING_P90_MAX_M = 0.042       # within 2 px of the true outline, truth lines (≈ 3.7 cm)
E2E_COVERAGE_MIN = 0.95      # in the estimated silhouette (≈ 0.98)
E2E_SPILL_MAX = 0.02         # (≈ 0.01)


# ----------------------------------------------------------------------------------------------
# Fixtures and helpers
# ----------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def rec(tmp_path_factory):
    from irdepth.sim.simulate import simulate

    path = tmp_path_factory.mktemp("dense") / "walk"
    simulate(path, scene="walk", n_frames=N_IR, rig=default_rig(W, H), overwrite=True)
    return Recording(path)


def truth_lines(rec: Recording, k: int, *, rng=None, noise_m=0.0, outlier_frac=0.0,
                dropout_frac=0.0):
    """Depth lines of the IR frame exposed with VIS frame k, from the truth, optionally degraded
    (Gaussian noise, gross outliers of ±0.1–0.4 m, random drop-outs)."""
    rows, cols, z, _ = recording_line_samples(rec, rec.ir_frame_of_vis(k))
    if rng is not None:
        n = len(z)
        z = z + rng.normal(0.0, noise_m, n)
        bad = rng.random(n) < outlier_frac
        z[bad] += rng.choice([-1.0, 1.0], bad.sum()) * rng.uniform(0.1, 0.4, bad.sum())
        keep = rng.random(n) >= dropout_frac
        rows, cols, z = rows[keep], cols[keep], z[keep]
    return rows, cols, z


@pytest.fixture(scope="module")
def frames(rec):
    """Per VIS frame: rgb, projected truth lines (clean and degraded), truth."""
    rng = np.random.default_rng(1234)
    out = []
    for k in range(rec.n_vis):
        sp, _ = project_lines_to_vis(*truth_lines(rec, k), rec.rig)
        sp_noisy, _ = project_lines_to_vis(*truth_lines(rec, k, rng=rng, noise_m=0.003,
                                                        outlier_frac=0.01, dropout_frac=0.1),
                                           rec.rig)
        out.append(dict(rgb=rec.vis_frame(k), sparse=sp, sparse_noisy=sp_noisy,
                        depth=rec.gt_vis_depth_m(k), mask=rec.gt_vis_mask(k),
                        shadow=rec.gt_extra_mask("vis_shadow", k)))
    return out


@pytest.fixture(scope="module")
def background(rec):
    return vis_background(rec.background_vis())


# ----------------------------------------------------------------------------------------------
# Projection
# ----------------------------------------------------------------------------------------------

# default_rig(640, 480): IR fx = fy = 580, VIS fx = fy = 600, both c = (319.5, 239.5), VIS = IR
# + (0.08, 0, 0). The VIS ray of pixel (u, v) = (350, 250) is (30.5/600, 10.5/600, 1); its points
# at VIS depth 2 m and 3 m are, in IR coordinates, (0.02167, 0.035, 2) and (0.0725, 0.0525, 3),
# seen by the IR camera at (u, v) = (325.7833, 249.65) and (333.5167, 249.65).
NEAR_IR = (249.65, 325.78333, 2.0)   # row, col, depth
FAR_IR = (249.65, 333.51667, 3.0)


def test_projection_of_known_points_hits_hand_computed_vis_pixels():
    rig = default_rig(640, 480)
    d, c = project_lines_to_vis([NEAR_IR[0]], [NEAR_IR[1]], [NEAR_IR[2]], rig, confidence=[0.7])
    assert d.shape == (480, 640) and d.dtype == np.float32
    assert np.flatnonzero(d).tolist() == [250 * 640 + 350]
    assert d[250, 350] == pytest.approx(2.0, abs=1e-6)
    assert c[250, 350] == pytest.approx(0.7, abs=1e-6)
    # The IR principal point at 2 m: X_vis = (0.08, 0, 2) → u = 319.5 + 600·0.04 = 343.5, which
    # rounds to the even pixel 344 (np.rint); v = 239.5 → 240.
    d, _ = project_lines_to_vis([239.5], [319.5], [2.0], rig)
    assert np.flatnonzero(d).tolist() == [240 * 640 + 344]


@pytest.mark.parametrize("far_first", [True, False])
def test_zbuffer_keeps_the_nearest_point_and_its_confidence(far_first):
    rig = default_rig(640, 480)
    pts = [FAR_IR, NEAR_IR] if far_first else [NEAR_IR, FAR_IR]
    conf = [0.9, 0.3] if far_first else [0.3, 0.9]   # the near point has confidence 0.3
    rows, cols, z = (np.array(v) for v in zip(*pts))
    d, c = project_lines_to_vis(rows, cols, z, rig, confidence=conf)
    assert np.count_nonzero(d) == 1
    assert d[250, 350] == pytest.approx(2.0, abs=1e-6)
    assert c[250, 350] == pytest.approx(0.3, abs=1e-6)


def test_projection_skips_invalid_and_outside_points():
    rig = default_rig(640, 480)
    rows = [NEAR_IR[0], 100.0, 100.0, 100.0, np.nan]
    cols = [NEAR_IR[1], 100.0, 100.0, -5000.0, 100.0]
    z = [NEAR_IR[2], 0.0, -1.0, 2.0, 2.0]   # zero, negative, off the VIS image, NaN row
    d, _ = project_lines_to_vis(rows, cols, z, rig)
    assert np.flatnonzero(d).tolist() == [250 * 640 + 350]


def test_projection_of_nothing_is_empty():
    rig = default_rig(64, 48)
    d, c = project_lines_to_vis([], [], [], rig)
    assert d.shape == (48, 64) and not d.any() and not c.any()


def test_projection_refuses_mismatched_arrays():
    rig = default_rig(64, 48)
    with pytest.raises(InputError, match="cols_px has 2 entries but rows has 3"):
        project_lines_to_vis([1, 2, 3], [1, 2], [2, 2, 2], rig)
    with pytest.raises(InputError, match="confidence has 1 entries"):
        project_lines_to_vis([1, 2], [1, 2], [2, 2], rig, confidence=[1.0])
    with pytest.raises(InputError, match="rows must be one-dimensional"):
        project_lines_to_vis(np.zeros((2, 2)), [1, 2], [2, 2], rig)


def test_projected_truth_lines_agree_with_the_vis_truth(rec, frames):
    on_fg, errs = [], []
    for f in frames:
        has = f["sparse"] > 0
        on_fg.append(f["mask"][has].mean())
        errs.append(np.abs(f["sparse"][has] - f["depth"][has]))
    assert np.mean(on_fg) >= PROJ_ON_FG
    assert np.median(np.concatenate(errs)) <= PROJ_MEDIAN_ERR_M
    # The lines of one stripe period (16 IR px) are about 8 VIS pixels apart
    assert 6.0 <= line_spacing_px(frames[0]["sparse"]) <= 10.0


# ----------------------------------------------------------------------------------------------
# Silhouette
# ----------------------------------------------------------------------------------------------

def _sil_figures(frames, background, sparse_key=None, **kw):
    """Mean IoU against gt/vis_mask and mean fraction of gt/vis_shadow left in the mask."""
    iou, left = [], []
    for f in frames:
        sp = None if sparse_key is None else f[sparse_key]
        m = vis_silhouette(f["rgb"], background, sparse_depth_m=sp, **kw)
        iou.append(mask_metrics(m, f["mask"])["iou"])
        left.append((m & f["shadow"]).sum() / max(f["shadow"].sum(), 1))
    return float(np.mean(iou)), float(np.mean(left))


def test_background_model_estimates_the_noise(background, rec):
    assert background.shape == (H, W)
    # The simulator's VIS noise is 1.5 DN per channel
    assert 1.0 <= background.noise_dn <= 2.2


def test_shadow_removal_with_ir_evidence_beats_plain_differencing(frames, background):
    iou_plain, left_plain = _sil_figures(frames, background, remove_shadow=False)
    iou_ir, left_ir = _sil_figures(frames, background, "sparse")
    assert left_plain >= 0.9           # differencing keeps the cast shadow
    assert iou_ir >= SIL_IOU_MIN
    assert iou_ir >= iou_plain + SIL_GAIN_MIN
    assert left_ir <= SHADOW_LEFT_MAX


def test_shadow_removal_survives_degraded_lines(frames, background):
    iou, left = _sil_figures(frames, background, "sparse_noisy")
    assert iou >= SIL_IOU_MIN - 0.02
    assert left <= SHADOW_LEFT_MAX


def test_photometric_model_alone_removes_dark_clothing_too(frames, background):
    """Without IR evidence every shadow-like pixel goes, the subject's dark trousers with it:
    the reason the lines confirm the foreground."""
    iou_photo, left = _sil_figures(frames, background)
    iou_ir, _ = _sil_figures(frames, background, "sparse")
    assert left <= 0.01
    assert iou_photo <= iou_ir - IR_GAIN_MIN


@pytest.mark.parametrize("k", [0, 1, 2])
def test_laser_line_across_the_background_is_no_evidence(frames, background, k):
    """An H-line two pixels high across the widest rows of the cast shadow keeps none of it;
    counted as evidence (evidence_min_rows=1) it would keep a band of the shadow."""
    f = frames[k]
    sp = f["sparse"].copy()
    row = int(np.argmax(f["shadow"].sum(axis=1)))
    for r in (row, row + 1):
        sp[r, f["shadow"][r]] = 2.9
    kept = {}
    for min_rows in (3, 1):
        m0 = vis_silhouette(f["rgb"], background, sparse_depth_m=f["sparse"],
                            evidence_min_rows=min_rows)
        m1 = vis_silhouette(f["rgb"], background, sparse_depth_m=sp, evidence_min_rows=min_rows)
        kept[min_rows] = int((m1 & f["shadow"]).sum() - (m0 & f["shadow"]).sum())
    assert kept[3] == 0
    assert kept[1] >= 50   # the test would see it (≈ 100–300 pixels)


def test_silhouette_of_the_empty_scene_is_empty(background, rec):
    frame = rec.background_vis()[0]
    m = vis_silhouette(frame, background, sparse_depth_m=np.zeros((H, W), np.float32))
    assert m.shape == (H, W) and m.dtype == bool and m.sum() == 0


def test_silhouette_refuses_wrong_shapes(background):
    with pytest.raises(InputError, match=r"frame of shape \(10, 10, 3\) does not match"):
        vis_silhouette(np.zeros((10, 10, 3), np.uint8), background)
    with pytest.raises(InputError, match="sparse_depth_m of shape"):
        vis_silhouette(np.zeros((H, W, 3), np.uint8), background,
                       sparse_depth_m=np.zeros((5, 5)))
    with pytest.raises(InputError, match="vis_background: frames must be"):
        vis_background(np.zeros((3, 10, 10), np.uint8))


# ----------------------------------------------------------------------------------------------
# Densify
# ----------------------------------------------------------------------------------------------

def _dense_figures(frames, key, method, fx, mask_of=lambda f: f["mask"]):
    depth = [densify(f[key], mask_of(f), method=method, rgb=f["rgb"], focal_px=fx)
             for f in frames]
    return dense_metrics(np.stack(depth), np.stack([f["depth"] for f in frames]),
                         np.stack([f["mask"] for f in frames]))


@pytest.mark.parametrize("method", sorted(DENSIFY_METHODS))
@pytest.mark.parametrize("key", ["sparse", "sparse_noisy"])
def test_interpolators_meet_the_bounds_in_the_true_mask(rec, frames, method, key):
    dm = _dense_figures(frames, key, method, rec.rig.vis_camera.fx_px)
    assert dm["coverage"] >= DENSE_COVERAGE_MIN
    assert dm["spill"] == 0.0
    assert dm["median_abs_error_m"] <= DENSE_MEDIAN_MAX_M
    assert dm["p90_abs_error_m"] <= DENSE_P90_MAX_M


def test_default_interpolator_end_to_end_in_the_estimated_silhouette(rec, frames, background):
    fx = rec.rig.vis_camera.fx_px
    sil = {id(f): vis_silhouette(f["rgb"], background, sparse_depth_m=f["sparse"])
           for f in frames}
    dm = _dense_figures(frames, "sparse", None, fx, mask_of=lambda f: sil[id(f)])
    assert dm["coverage"] >= E2E_COVERAGE_MIN
    assert dm["spill"] <= E2E_SPILL_MAX
    assert dm["median_abs_error_m"] <= DENSE_MEDIAN_MAX_M
    assert dm["p90_abs_error_m"] <= DENSE_P90_MAX_M


def test_contour_extrapolation_beats_holding_the_last_depth_at_the_outline(rec, frames):
    """At the silhouette's edge the body turns away from the camera: the circle tangent to the
    viewing ray follows it, holding the outermost line's depth does not."""
    fx = rec.rig.vis_camera.fx_px
    err = {}
    for mode in ("contour", "nearest"):
        e = []
        for f in frames:
            d = densify(f["sparse"], f["mask"], method="rowwise", rgb=f["rgb"], focal_px=fx,
                        extrapolate=mode)
            edge = f["mask"] & ~cv2.erode(f["mask"].astype(np.uint8), np.ones((3, 3))).astype(bool)
            sel = edge & (d > 0) & (f["depth"] > 0)
            e.append(np.abs(d - f["depth"])[sel])
        err[mode] = float(np.median(np.concatenate(e)))
    assert err["contour"] <= 0.8 * err["nearest"]


def test_outline_ring_error_on_the_simulated_walk(frames):
    """On the true foreground within 2 px of the true outline, truth-derived lines: the contour
    circle kept where the outermost samples straddle a limb's axis and reaching up to 1.5
    line spacings beats the slope test alone with a one-spacing reach."""
    fx = default_rig(W, H).vis_camera.fx_px
    p90 = {}
    for name, kw in (("now", {}), ("before", dict(contour_fit_m=0.0, max_contour_lines=0.0))):
        e = []
        for f in frames:
            d = densify(f["sparse"], f["mask"], rgb=f["rgb"], focal_px=fx, **kw)
            m8 = np.pad(f["mask"].astype(np.uint8), 1)
            ring = cv2.distanceTransform(m8, cv2.DIST_L2, 3)[1:-1, 1:-1] <= 2
            sel = ring & f["mask"] & (d > 0) & (f["depth"] > 0)
            e.append(np.abs(d - f["depth"])[sel])
        p90[name] = float(np.percentile(np.concatenate(e), 90))
    # measured (320×240, seed 0): 36.5 mm now, 48.6 mm before
    assert p90["now"] <= RING_P90_MAX_M
    assert p90["now"] <= 0.85 * p90["before"]


FX_SYN = 600.0  # focal length of the synthetic scenes below, pixels


def _cylinder_scene(radius_m, line_cols, *, h=30, w=80, z_axis_m=2.5, cx=39.5):
    """A vertical cylinder (axis at x = 0, depth z_axis_m) seen by a pinhole camera of focal
    FX_SYN: its mask, its exact depth (ray–circle intersection per column) and lines at the
    columns line_cols (the true depth there)."""
    a = (np.arange(w) - cx) / FX_SYN                     # x / z of each column's ray
    k = 1.0 + a * a
    disc = z_axis_m ** 2 - k * (z_axis_m ** 2 - radius_m ** 2)
    hit = disc >= 0
    z = np.where(hit, (z_axis_m - np.sqrt(np.maximum(disc, 0.0))) / k, 0.0)
    mask = np.zeros((h, w), bool)
    mask[3:h - 3] = hit
    true = np.where(mask, z[None, :], 0.0)
    sparse = np.zeros((h, w), np.float32)
    for c in line_cols:
        sparse[3:h - 3, c] = z[c]
    return sparse, mask, true


def _outline_error(d, mask, true, ring_px):
    """Median and largest |z − z_true| on the pixels within ring_px of the mask's left or right
    end in each row."""
    cols = np.nonzero(mask.any(axis=0))[0]
    ring = mask & ((np.arange(mask.shape[1]) < cols[0] + ring_px)
                   | (np.arange(mask.shape[1]) > cols[-1] - ring_px))[None, :]
    e = np.abs(d - true)[ring]
    return float(np.median(e)), float(e.max())


def test_limb_whose_two_lines_straddle_its_axis_keeps_the_contour_profile():
    """A 10-cm limb at 2.5 m (24 px wide) crossed by two lines 9 px apart, either side of its
    axis, both at one depth: the circle tangent to the rays at both contours through them is
    the limb itself; the slope test alone (contour_fit_m=0) took the piece for a flat face and
    held the lines' depth, 2–3 cm too near at the outline."""
    sparse, mask, true = _cylinder_scene(0.05, [35, 44])
    ring = {}
    for fit in (0.01, 0.0):
        d = densify(sparse, mask, method="rowwise", focal_px=FX_SYN, contour_fit_m=fit)
        ring[fit] = _outline_error(d, mask, true, 3)
    # measured: median and max 0.2 mm with the test; 22 mm, 31 mm with the slope alone
    assert ring[0.01][0] <= 0.002 and ring[0.01][1] <= 0.005
    assert ring[0.0][0] >= 0.015


def test_flat_face_ending_in_an_edge_stays_flat():
    """A plane at 2.5 m, 40 px wide, lines every 8 px: the line through the two outermost
    samples explains the third, so the edge is no contour and the depth holds to the edge;
    the circle through the flat samples (no slope test, min_contour_slope=-1) bulges 2 cm."""
    h, w = 30, 80
    mask = np.zeros((h, w), bool)
    mask[3:27, 20:60] = True
    sparse = np.zeros((h, w), np.float32)
    for c in range(24, 60, 8):
        sparse[3:27, c] = 2.5
    d = densify(sparse, mask, method="rowwise", focal_px=FX_SYN)
    assert np.abs(d - 2.5)[mask].max() <= 1e-4
    d = densify(sparse, mask, method="rowwise", focal_px=FX_SYN, min_contour_slope=-1.0)
    assert np.abs(d - 2.5)[mask].max() >= 0.01


def test_contour_reaches_a_bound_beyond_one_line_spacing():
    """A 20-cm cylinder at 2.5 m (48 px wide) whose outermost lines are 11 and 12 px from the
    outline (1.4–1.5 line spacings: the last stripe edge lost): the contour circle reaches the outline
    (max_contour_lines 1.5); limited to one spacing (max_contour_lines=0), the last pixels
    are filled by holding the depth, too near."""
    sparse, mask, true = _cylinder_scene(0.10, [37, 45, 53, 61], w=100, cx=49.5)
    ring = {}
    for lines in (1.5, 0.0):
        d = densify(sparse, mask, method="rowwise", focal_px=FX_SYN, max_contour_lines=lines)
        ring[lines] = _outline_error(d, mask, true, 4)
    # measured: median and max 0.2–0.3 mm with the reach; 33 mm, 54 mm without
    assert ring[1.5][0] <= 0.002 and ring[1.5][1] <= 0.005
    assert ring[0.0][0] >= 0.02


# The jump test of the row pass as it was before the sides judged (a fixed bound alone)
FIXED_JUMP_ONLY = dict(max_jump_m=0.08, max_slope=0.005, max_explained_m=0.0,
                       max_explained_slope=0.0, lone_jump_m=0.0, lone_slope=0.0)
PLAIN_ONLY = dict(max_explained_m=0.0, max_explained_slope=0.0, lone_jump_m=0.0, lone_slope=0.0)


def _limb_before_plane(radius_m=0.06, z_axis_m=2.40, z_plane_m=2.45, h=30, w=120, cx=59.5):
    """A vertical cylinder (a limb) in front of a fronto-parallel plane 5 cm behind its axis:
    exact depth, lines every 8 columns from column 4, the limb red on a blue plane."""
    _, limb, z_limb = _cylinder_scene(radius_m, [], h=h, w=w, cx=cx, z_axis_m=z_axis_m)
    mask = np.zeros((h, w), bool)
    mask[3:h - 3] = True
    true = np.where(limb, z_limb, z_plane_m) * mask
    sparse = np.zeros((h, w), np.float32)
    cols = np.arange(4, w, 8)
    sparse[3:h - 3, cols] = true[3:h - 3, cols]
    rgb = np.zeros((h, w, 3), np.uint8)
    rgb[:] = (40, 60, 200)
    rgb[limb] = (200, 60, 40)
    return sparse, mask, rgb, true, limb


@pytest.mark.parametrize("method", ["rowwise", "guided"])
def test_limb_in_front_of_a_plane_is_split_at_its_outline(method):
    """A 12-cm limb 10 cm in front of a plane (its outermost lines at 2.348 m, the plane's at
    2.45 m, 8 px apart): the change exceeds the plain bound, and the plane's own samples,
    flat, do not predict it — a depth edge, placed at the colour edge, the limb's outline
    (column 45). The fixed bound of 0.08 m + 0.005 m/px alone joined the two surfaces and
    interpolated straight across (measured: 54 mm off at worst; split: 2.4 mm)."""
    sparse, mask, rgb, true, limb = _limb_before_plane()
    assert np.flatnonzero(limb[10])[[0, -1]].tolist() == [45, 74]
    d = densify(sparse, mask, method=method, rgb=rgb, focal_px=FX_SYN)
    assert np.abs(d - true)[mask].max() <= 0.005
    assert np.allclose(d[3:27, 40:45], 2.45, atol=1e-3)      # the plane up to the outline
    assert (d[3:27, 45:50] < 2.40).all()                       # the limb from it on
    d = densify(sparse, mask, method=method, rgb=rgb, focal_px=FX_SYN, **FIXED_JUMP_ONLY)
    assert np.abs(d - true)[mask].max() >= 0.04


def test_steep_rim_of_a_continuous_surface_is_not_split():
    """A 60-cm cylinder (a sphere's rim in cross-section) at 2.4 m with lines every 8 px from
    its outline pixel on: the two outermost samples differ by 11 cm (above the plain bound
    of 0.06 m + 0.003 m/px) but the next pair inwards recedes the same way and explains the
    change — one surface, interpolated without a step (largest step 14 mm, the true outermost
    step is 34 mm; rim error ≤ 25 mm). Judged by the plain bound alone it is split, and the
    outermost sample alone holds its depth: a 63-mm step, 66 mm off."""
    sparse, mask, true = _cylinder_scene(0.3, list(range(24, 176, 8)), w=200, cx=99.5,
                                         z_axis_m=2.4)
    assert np.flatnonzero(mask[10])[0] == 24
    assert true[10, 24] - true[10, 32] == pytest.approx(0.111, abs=0.002)
    rim = (slice(3, 27), slice(24, 33))
    step, err = {}, {}
    for name, kw in (("now", {}), ("plain", PLAIN_ONLY)):
        d = densify(sparse, mask, method="rowwise", focal_px=FX_SYN, **kw)
        step[name] = np.abs(np.diff(d[rim], axis=1)).max()
        err[name] = np.abs(d - true)[rim].max()
    assert step["now"] <= 0.02 and err["now"] <= 0.03
    assert step["plain"] >= 0.05 and err["plain"] >= 0.05


def _step_scene(h=40, w=64, edge_col=33):
    """A rectangle mask; surface at 2.0 m left of edge_col, 2.5 m from it on; lines every 8
    columns (not at the edge); a colour edge at edge_col."""
    mask = np.zeros((h, w), bool)
    mask[5:35, 4:60] = True
    sparse = np.zeros((h, w), np.float32)
    for c in range(6, 60, 8):
        sparse[5:35, c] = 2.0 if c < edge_col else 2.5
    rgb = np.zeros((h, w, 3), np.uint8)
    rgb[:, :edge_col] = (200, 60, 40)
    rgb[:, edge_col:] = (40, 60, 200)
    true = np.where(np.arange(w)[None, :] < edge_col, 2.0, 2.5) * mask
    return sparse, mask, rgb, true


@pytest.mark.parametrize("method", sorted(DENSIFY_METHODS))
def test_no_bleeding_across_a_depth_step(method):
    sparse, mask, rgb, true = _step_scene()
    d = densify(sparse, mask, method=method, rgb=rgb)
    inside = d[mask]
    assert not ((inside > 2.02) & (inside < 2.48)).any()     # nothing between the surfaces
    assert (d[~mask] == 0).all()                               # nothing outside the mask
    assert np.abs(d - true)[mask].max() <= 0.02                # the step where the colour is


def test_depth_step_without_colour_splits_between_the_samples():
    sparse, mask, _, _ = _step_scene()
    d = densify(sparse, mask, method="rowwise")
    inside = d[mask]
    assert not ((inside > 2.02) & (inside < 2.48)).any()
    # Samples at columns 30 (2.0 m) and 38 (2.5 m): the split is at the midpoint, 34
    assert d[20, 33] == pytest.approx(2.0, abs=0.02)
    assert d[20, 34] == pytest.approx(2.5, abs=0.02)


def test_two_regions_keep_their_own_depth():
    mask = np.zeros((30, 60), bool)
    mask[5:25, 5:25] = True
    mask[5:25, 35:55] = True
    sparse = np.zeros((30, 60), np.float32)
    sparse[5:25, [8, 16]] = 2.0
    sparse[5:25, [40, 48]] = 3.0
    for method in DENSIFY_METHODS:
        d = densify(sparse, mask, method=method, rgb=np.full((30, 60, 3), 100, np.uint8))
        assert np.allclose(d[5:25, 5:25], 2.0, atol=0.01)
        assert np.allclose(d[5:25, 35:55], 3.0, atol=0.01)
        assert (d[:, 25:35] == 0).all()


def test_region_without_samples_borrows_the_nearest_depth_within_reach():
    """A silhouette region no line crosses (a forearm cut off at the elbow) takes the depth of
    the filled pixel nearest to it, if that lies within orphan_reach_lines line spacings
    (here 8 px); farther regions, or with the fill switched off, stay unknown."""
    mask = np.zeros((30, 100), bool)
    mask[5:25, 5:25] = True
    mask[5:25, 35:55] = True     # 11 px from the filled region
    mask[5:25, 90:98] = True     # 66 px away
    sparse = np.zeros((30, 100), np.float32)
    sparse[5:25, [8, 16]] = 2.0
    sparse[5:25, 24] = 2.2       # the outermost sample, nearest to the orphan
    rgb = np.zeros((30, 100, 3), np.uint8)
    d = densify(sparse, mask, method="guided", rgb=rgb, orphan_reach_lines=4.0)
    assert np.allclose(d[5:25, 35:55], 2.2, atol=1e-6)
    assert (d[5:25, 90:98] == 0).all()
    d = densify(sparse, mask, method="guided", rgb=rgb, orphan_reach_lines=None)
    assert (d[5:25, 35:55] == 0).all() and (d[5:25, 5:25] > 0).all()


def test_outlier_on_a_line_is_dropped():
    sparse = np.zeros((30, 10), np.float32)
    sparse[:, 5] = 2.0
    sparse[15, 5] = 2.4
    out = filter_lines(sparse)
    assert out[15, 5] == 0.0 and (out[np.arange(30) != 15, 5] == 2.0).all()


def test_unknown_method_names_the_known_ones():
    with pytest.raises(ValueError, match="unknown method 'laplace'; known methods: guided, "
                                         "membrane, rowwise"):
        densify(np.zeros((4, 4)), np.ones((4, 4), bool), method="laplace")


def test_guided_needs_the_colour_frame():
    with pytest.raises(InputError, match="'guided' needs the colour frame"):
        densify(np.full((4, 4), 2.0), np.ones((4, 4), bool), method="guided")


def test_densify_refuses_mismatched_shapes():
    with pytest.raises(InputError, match=r"mask of shape \(3, 4\) does not match"):
        densify(np.zeros((4, 4)), np.ones((3, 4), bool))
    with pytest.raises(InputError, match="rgb of shape"):
        densify(np.zeros((4, 4)), np.ones((4, 4), bool), rgb=np.zeros((4, 5, 3)))


@pytest.mark.parametrize("method", sorted(DENSIFY_METHODS))
def test_empty_inputs_give_zeros(method):
    rgb = np.zeros((20, 30, 3), np.uint8)
    some = np.zeros((20, 30), np.float32)
    some[5:15, 10] = 2.0
    nan = np.full((20, 30), np.nan, np.float32)
    cases = [(np.zeros((20, 30)), np.ones((20, 30), bool)),      # no lines
             (some, np.zeros((20, 30), bool)),                    # empty mask
             (nan, np.ones((20, 30), bool)),                      # only NaN
             (np.zeros((0, 0)), np.zeros((0, 0), bool))]          # empty image
    for sparse, mask in cases:
        d = densify(sparse, mask, method=method, rgb=rgb[:sparse.shape[0], :sparse.shape[1]])
        assert d.shape == sparse.shape and d.dtype == np.float32 and not d.any()


# ----------------------------------------------------------------------------------------------
# Unidentified lines: candidate planes resolved against the dense surface
# ----------------------------------------------------------------------------------------------

def _plane_scene(rig, z_of_row, alphas, rows):
    """Pixels where the stripe-edge planes x = Sx − α·z (Eq. 3) cross a surface of depth
    z_of_row(row) (fronto-parallel per row): rows, cols_px, depth_m, plane index."""
    out_r, out_c, out_z, out_k = [], [], [], []
    fy, cy = rig.ir_camera.fy_px, rig.ir_camera.cy_px
    for k, a in enumerate(alphas):
        for r in rows:
            z = z_of_row(r)
            p = np.array([[rig.sx_m - a * z, (r - cy) / fy * z, z]])
            u, v = rig.ir_camera.project(p)[0]
            if 0 <= u < rig.ir_camera.width_px:
                out_r.append(v), out_c.append(u), out_z.append(z), out_k.append(k)
    return (np.array(out_r), np.array(out_c), np.array(out_z), np.array(out_k))


def _candidate_case(offset_m=0.0):
    """A plane at 2.5 m seen by 12 lines of one polarity; the even ones identified, the odd ones
    not (and, with offset_m, the odd ones lie on a surface offset_m in front)."""
    rig = default_rig(160, 120)
    # α of consecutive same-polarity planes: one stripe period (16 px) at 2.5 m apart
    step = 16 / rig.ir_camera.fx_px
    alphas = rig.sx_m / 2.5 + step * (np.arange(12) - 6.0) - 0.01
    rows = np.arange(20, 100)
    r, c, z, k = _plane_scene(rig, lambda _: 2.5, alphas, rows)
    ident = k % 2 == 0
    ru, cu, ku = r[~ident], c[~ident], k[~ident]
    if offset_m:
        ru, cu, zu, ku = _plane_scene(rig, lambda _: 2.5 - offset_m, alphas[1::2], rows)
        ku = 2 * ku + 1
    seg = np.searchsorted(np.unique(ku), ku)
    cands = project_candidates_to_vis(ru, cu, seg, np.ones(seg.max() + 1, int),
                                      {1: alphas, -1: np.zeros(0)}, rig)
    sparse, _ = project_lines_to_vis(r[ident], c[ident], z[ident], rig)
    mask = np.zeros(sparse.shape, bool)
    mask[20:100, :] = True
    mask &= (np.arange(160) >= np.flatnonzero(sparse.any(0)).min() - 2) & \
            (np.arange(160) <= np.flatnonzero(sparse.any(0)).max() + 2)
    return rig, sparse, mask, cands


def test_unidentified_lines_on_the_surface_get_their_plane():
    """Every unidentified line between identified ones on their surface is resolved to its true
    plane: its samples join with the true depth (2.5 m, the VIS z of a fronto-parallel plane).
    Of the 5 unidentified lines in view, the outermost lies beyond the silhouette (which ends
    2 px past the outermost identified line) and has nothing to be scored against."""
    rig, sparse, mask, cands = _candidate_case()
    assert cands.n_hypotheses > 5 * len(cands.segment_pixels)   # many planes per segment
    d, det = densify(sparse, mask, method="rowwise", return_details=True, candidates=cands)
    added = (det["samples"] > 0) & (sparse <= 0)
    n_lines_added = len(np.unique(np.flatnonzero(added.any(0))))
    assert len(cands.segment_pixels) == 5
    assert det["accepted_hypotheses"] == 4
    assert n_lines_added >= 4
    assert np.abs(det["samples"][added] - 2.5).max() < 1e-3
    assert np.abs(d[mask & (d > 0)] - 2.5).max() < 1e-3


def test_unidentified_lines_off_the_surface_are_refused():
    """Lines 12 cm in front of the surface (about half a plane step in depth) fit no candidate
    plane within candidate_tol_m of the dense surface: none is accepted."""
    rig, sparse, mask, cands = _candidate_case(offset_m=0.12)
    _, det = densify(sparse, mask, method="rowwise", return_details=True, candidates=cands)
    _, plain = densify(sparse, mask, method="rowwise", return_details=True)
    assert det["accepted_hypotheses"] == 0
    assert np.array_equal(det["samples"], plain["samples"])


def test_refused_lines_are_reported_where_they_lie():
    """The refused lines of the case above (12 cm in front of the surface) come back as
    ``unresolved``: every marked pixel within 3 VIS pixels (the parallax of one plane step at
    2.4 m over the 8 cm baseline is about 3 px) of where the lines truly project, none on a
    sample, and each unidentified line inside the silhouette marked along most of its rows."""
    rig, sparse, mask, cands = _candidate_case(offset_m=0.12)
    _, det = densify(sparse, mask, method="rowwise", return_details=True, candidates=cands)
    un = det["unresolved"]
    step = 16 / rig.ir_camera.fx_px
    alphas = rig.sx_m / 2.5 + step * (np.arange(12) - 6.0) - 0.01
    r, c, z, _ = _plane_scene(rig, lambda _: 2.38, alphas[1::2], np.arange(20, 100))
    true_pos, _ = project_lines_to_vis(r, c, z, rig)
    near = cv2.distanceTransform((true_pos <= 0).astype(np.uint8), cv2.DIST_L2, 3) <= 3
    assert un.sum() > 0
    assert (un & near).sum() == un.sum()
    assert not (un & (det["samples"] > 0)).any()
    lines_in = np.unique(np.flatnonzero((true_pos > 0).any(0) & mask.any(0)))
    for col in lines_in:
        assert un[:, max(col - 3, 0):col + 4].any(axis=1).sum() >= 0.8 * 80


def test_resolved_lines_leave_nothing_unresolved_in_the_silhouette():
    """When every unidentified line inside the silhouette is resolved, ``unresolved`` is empty."""
    _, sparse, mask, cands = _candidate_case()
    _, det = densify(sparse, mask, method="rowwise", return_details=True, candidates=cands)
    assert det["accepted_hypotheses"] == 4
    assert not det["unresolved"].any()


def test_ambiguous_hypotheses_are_refused():
    """Two planes of one segment that fit the surface equally well: the margin test refuses."""
    from irdepth.project import LineCandidates

    dense = np.full((10, 10), 2.0)
    mask = np.ones((10, 10), bool)
    v = np.repeat(np.arange(10), 2)
    u = np.tile([3, 6], 10)
    c = LineCandidates(segment=np.zeros(20, np.int64), hypothesis=np.tile([0, 1], 10),
                       u=u, v=v, z_m=np.where(np.tile([0, 1], 10) == 0, 2.0, 2.02),
                       n_hypotheses=2, segment_pixels=np.array([10]))
    assert not resolve_candidates(dense, mask, c, margin_m=0.05).any()
    assert resolve_candidates(dense, mask, c, margin_m=0.01).tolist() == [True, False]


def test_candidates_refuse_bad_segments():
    rig = default_rig(64, 48)
    with pytest.raises(InputError, match=r"segment indices must lie in 0…0"):
        project_candidates_to_vis([10.0], [20.0], [3], [1], {1: np.array([0.1])}, rig)
    with pytest.raises(InputError, match=r"segment has shape \(2,\), expected \(1,\)"):
        project_candidates_to_vis([10.0], [20.0], [0, 0], [1], {1: np.array([0.1])}, rig)


# ----------------------------------------------------------------------------------------------
# Unidentified lines as silhouette evidence
# ----------------------------------------------------------------------------------------------

def test_unidentified_lines_keep_the_silhouette(rec, background):
    """With half of the V-lines unidentified (every other plane), the shadow step eats the dark
    clothing they no longer support; given as extra evidence at one rough depth (the frame's
    median) they restore the recall without losing precision. Measured at 320×240 (5 frames):
    recall ≈ 0.93 → 0.99, precision ≈ 0.99 both."""
    rig = rec.rig
    figs = {"without": [], "with": []}
    for k in range(rec.n_vis):
        i = rec.ir_frame_of_vis(k)
        rows, cols, z, alpha = recording_line_samples(rec, i)
        planes = np.unique(alpha[np.isfinite(alpha)])
        drop = np.isin(alpha, planes[(np.arange(len(planes)) // 2) % 2 == 1])
        sp, _ = project_lines_to_vis(rows[~drop], cols[~drop], z[~drop], rig)
        extra, _ = project_lines_to_vis(rows[drop], cols[drop],
                                        np.full(int(drop.sum()), np.median(z)), rig)
        rgb, mt = rec.vis_frame(k), rec.gt_vis_mask(k)
        figs["without"].append(mask_metrics(vis_silhouette(rgb, background, sparse_depth_m=sp), mt))
        figs["with"].append(mask_metrics(vis_silhouette(rgb, background, sparse_depth_m=sp,
                                                        extra_evidence=extra), mt))
    rec_wo = np.mean([f["recall"] for f in figs["without"]])
    rec_w = np.mean([f["recall"] for f in figs["with"]])
    prec_w = np.mean([f["precision"] for f in figs["with"]])
    assert rec_w >= rec_wo + 0.02
    assert rec_w >= 0.97 and prec_w >= 0.97


def test_silhouette_refuses_wrong_extra_evidence(background):
    h, w = background.shape
    with pytest.raises(InputError, match=r"extra_evidence of shape \(3, 3\) does not match"):
        vis_silhouette(np.zeros((h, w, 3), np.uint8), background, extra_evidence=np.zeros((3, 3)))


def test_new_densify_settings_are_checked():
    from irdepth.densify import densify, fill_orphans
    from irdepth.errors import InputError

    m = np.zeros((60, 80), bool)
    m[10:50, 10:70] = True
    with pytest.raises(InputError, match="max_px"):
        fill_orphans(np.zeros((60, 80)), m, max_px=float("nan"))
    with pytest.raises(InputError, match="orphan_reach_lines"):
        densify(np.zeros((60, 80)), m, orphan_reach_lines=-3)
    # the details have the same keys whether or not there is anything to interpolate
    keys = set(densify(np.zeros((60, 80)), m, return_details=True)[1])
    assert keys == {"samples", "accepted_hypotheses", "unresolved"}


def test_evidence_from_a_finer_vis_camera_is_kept():
    # A vertical IR line of 120 rows lands on every second row of a VIS camera of twice the
    # scale: with the row step given, it is still one vertical run of evidence.
    from irdepth.vis_silhouette import _vertical_evidence

    sp = np.zeros((300, 100), np.float32)
    sp[20:260:2, 50] = 2.5
    assert _vertical_evidence(sp, 8).sum() == 0
    ev = _vertical_evidence(sp, 8, row_step_px=2.0)
    assert ev[22:256, 50].all() and 234 <= ev.sum() <= 240  # the run's ends within 2 rows


def test_depth_only_within_reach_of_the_samples():
    """max_reach_lines: a silhouette whose samples cover only its left part (lines 8 px apart,
    columns 10–34) keeps depth within 2 line spacings (16 px) of a sample, chamfer distance,
    and none beyond; without it the fill reaches every pixel."""
    mask = np.zeros((40, 120), bool)
    mask[5:35, 5:115] = True
    sparse = np.zeros((40, 120), np.float32)
    sparse[5:35, 10:35:8] = 2.0                  # columns 10, 18, 26, 34
    rgb = np.zeros((40, 120, 3), np.uint8)
    full = densify(sparse, mask, method="guided", rgb=rgb)
    assert (full[mask] > 0).all()
    near = densify(sparse, mask, method="guided", rgb=rgb, max_reach_lines=2.0)
    assert (near[5:35, 5:50] > 0).all()          # up to 16 px right of column 34
    assert (near[5:35, 52:] == 0).all()          # 18 px and more: nothing
    np.testing.assert_array_equal(near[5:35, 5:50], full[5:35, 5:50])   # kept pixels unchanged
    with pytest.raises(InputError, match="max_reach_lines"):
        densify(sparse, mask, max_reach_lines=0.0)
