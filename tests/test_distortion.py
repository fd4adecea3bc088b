"""IR lens distortion: identification on a distorted IR camera measured against truth.

* A small objects capture rendered twice, with and without IR distortion (k1 −0.25, k2 0.08,
  p1 0.001, p2 −0.001), reconstructed; the distorted one must identify as much and put as few
  line pixels on a wrong plane as the plain one.
* The plane catalogue's lattice, fed the crossing clusters that a distorted 640×480 capture
  produced (objects scene, frame 22, polarity −1: two groups of stripe edges eight periods apart
  and one spurious cluster 0.12 step off its plane), must stay on the true stripe planes. A
  free quadratic bent the lattice by up to 0.95 step there; the planes it then trusted refused
  right identifications and the capture lost a quarter of its identified line pixels.
* The identifier's first guess of the plane step (before crossings teach it) is half the line
  spacing in ray units, not in pixels over fx, which a barrel lens shrinks.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from irdepth.evaluate import evaluate_sequence, match_row_points, true_vedges
from irdepth.identify import IdentifyConfig, Identifier, PlaneCatalogue
from irdepth.output import OutputWriter, ReconstructionReader
from irdepth.pipeline import ReconstructConfig, reconstruct
from irdepth.recording import Recording
from irdepth.rig import default_rig
from irdepth.sim.simulate import simulate
from irdepth.types import HLine, VLines

DISTORTION = (-0.25, 0.08, 0.001, -0.001, 0.0)


def _wrong_plane_fraction(rec: Recording, recon: ReconstructionReader) -> float:
    """Identified line pixels whose α lies more than half a plane step from the true α of the
    stripe edge they lie on (matched within 1 px in the same row, same polarity)."""
    rig = rec.rig
    rays = rig.ir_camera.ray_grid()
    vp = rec.gt_vplanes()
    step = float(np.median(np.diff(np.sort(vp["alpha"]))))
    n = bad = 0
    for i in recon.ir_frames:
        L = recon.lines(i)
        tr, tc, ta, tp, on = true_vedges(rec.gt_ir_depth_m(i), rays, rig.sx_m, vp["alpha"], vp["polarity"],
                                         rec.gt_extra_mask("ir_stripe_lit", i), rec.gt_ir_mask(i))
        seg = np.repeat(np.arange(len(L["start"]) - 1), np.diff(L["start"]))
        pol, alpha = L["polarity"][seg], L["alpha"][seg]
        for p in (1, -1):
            a = (pol == p) & np.isfinite(alpha)
            b = on & (tp == p)
            d, j = match_row_points(L["row"][a], L["col_px"][a], tr[b], tc[b], 1.0)
            ok = d <= 1.0
            n += int(ok.sum())
            bad += int((np.abs(alpha[a][ok] - ta[b][j[ok]]) > 0.5 * step).sum())
    return bad / max(n, 1)


@pytest.fixture(scope="module")
def figures(tmp_path_factory):
    out = {}
    for name, dist in (("plain", (0.0,) * 5), ("distorted", DISTORTION)):
        root = tmp_path_factory.mktemp(name)
        rig = default_rig(320, 240)
        rig = rig.replace(ir_camera=dataclasses.replace(rig.ir_camera, distortion=dist))
        simulate(root / "rec", scene="objects", n_frames=20, rig=rig, seed=0, overwrite=True)
        rec = Recording(root / "rec")
        assert rec.rig.ir_camera.distortion == tuple(dist)
        reconstruct(rec, OutputWriter(root / "out", overwrite=True), config=ReconstructConfig(preview=False))
        recon = ReconstructionReader(root / "out")
        m = evaluate_sequence(recon, rec)
        out[name] = dict(ident=m["lines"]["identified_fraction"], wrong=_wrong_plane_fraction(rec, recon),
                         beta_px=m["hline"]["beta_median_abs_error_px"])
    return out


def test_a_distorted_ir_camera_identifies_as_much_as_a_plain_one(figures):
    # Measured (320×240, 20 frames): identified 0.848 plain, 0.852 distorted.
    p, d = figures["plain"], figures["distorted"]
    assert p["ident"] >= 0.80
    assert d["ident"] >= p["ident"] - 0.03


def test_a_distorted_ir_camera_puts_no_more_line_pixels_on_a_wrong_plane(figures):
    # Measured: no identified pixel on a wrong plane in either capture; β within 0.05 px.
    for name in ("plain", "distorted"):
        assert figures[name]["wrong"] <= 0.01, name
        assert figures[name]["beta_px"] <= 0.2, name


# Crossing clusters (α centre, crossings) of polarity −1, captured from the distorted 640×480
# objects capture (bench_rigs variant ir_dist) at frame 22; the plane step then was 0.0137097.
_CLUSTERS = [(-0.092547, 2), (-0.065306, 3), (-0.037852, 4), (-0.009944, 3), (-0.002795, 1),
             (0.017522, 5), (0.045207, 3), (0.055740, 1), (0.074279, 2), (0.100210, 1),
             (0.109301, 1), (0.138601, 1), (0.238384, 1), (0.265938, 1), (0.294021, 3),
             (0.321384, 3), (0.348549, 2), (0.375777, 2), (0.402784, 1), (0.430315, 1)]
_STEP = 0.0137097
_TRUE_A0, _TRUE_PERIOD = -0.61710345, 16.0 / 580.0   # the rig's true planes of polarity −1


def test_the_lattice_of_two_distant_groups_of_crossings_stays_on_the_stripe_planes():
    c = np.array([a for a, _ in _CLUSTERS])
    n = np.array([k for _, k in _CLUSTERS])
    cat = PlaneCatalogue()
    cat.add(np.repeat(c, n), np.full(int(n.sum()), -1), _STEP)
    lat = cat.lattice[-1]
    assert lat is not None
    assert lat.coef[1] == pytest.approx(-_TRUE_PERIOD, rel=0.005)   # measured −0.0275977
    t = cat.trusted(-1)
    assert len(t) >= 20
    k = (t - _TRUE_A0) / _TRUE_PERIOD
    # Every trusted plane within 0.1 step of a true one (measured 0.034; 0.95 before).
    assert np.max(np.abs(k - np.round(k))) * 2.0 <= 0.1
    # Both groups are covered (the gap between them too).
    assert t.min() <= -0.09 and t.max() >= 0.37


def _wall_lines(rig, depth_m: float = 2.5) -> VLines:
    """The stripe edges on a fronto-parallel wall at ``depth_m`` as the (distorted) IR camera
    images them: every plane x = Sx − α·z (period 16/580 per polarity, step half of it)."""
    H, W = rig.ir_camera.shape
    period = 16.0 / 580.0
    rows, cols, start, pol = [], [], [0], []
    y = np.linspace(-0.6, 0.6, 400) * depth_m
    for k in range(-60, 61):
        for p, off in ((1, 0.0), (-1, 0.5 * period)):
            a = 0.01 + k * period + off
            pts = np.stack([rig.sx_m - a * depth_m + 0 * y, y, np.full_like(y, depth_m)], 1)
            uv = rig.ir_camera.project(pts)
            ok = (uv[:, 0] >= 0) & (uv[:, 0] <= W - 1) & (uv[:, 1] >= 0) & (uv[:, 1] <= H - 1)
            if ok.sum() < 20:
                continue
            r = np.arange(int(np.ceil(uv[ok, 1].min())), int(np.floor(uv[ok, 1].max())) + 1)
            order = np.argsort(uv[ok, 1])
            c = np.interp(r, uv[ok, 1][order], uv[ok, 0][order])
            rows.append(r); cols.append(c); start.append(start[-1] + len(r)); pol.append(p)
    return VLines(row=np.concatenate(rows).astype(np.int32), col_px=np.concatenate(cols),
                  start=np.array(start, np.int64), polarity=np.array(pol, np.int8))


@pytest.mark.parametrize("dist", [(0.0,) * 5, DISTORTION])
def test_the_first_step_guess_is_the_true_step_through_the_lens(dist):
    rig = default_rig(320, 240)
    rig = rig.replace(ir_camera=dataclasses.replace(rig.ir_camera, distortion=dist))
    ident = Identifier(rig, IdentifyConfig(bridge_gap_px=9))
    H, W = rig.ir_camera.shape
    ident.push(0, HLine(row_px=np.full(W, np.nan)), _wall_lines(rig), np.ones((H, W), bool))
    # Half the same-polarity spacing in ray units: 8/580 on a wall facing the camera. In pixels
    # over fx the distorted wall gave 0.92 of it (the barrel lens shrinks the spacing).
    assert ident.step_guess() == pytest.approx(8.0 / 580.0, rel=0.01)
