"""Image formation of the simulated rig: IR frames, VIS frames and their ground truth.

Rays are cast with Embree (embreex) on the CPU. The IR image of a surface point P with IR albedo ρ,
smooth normal N, is (in digital numbers before noise)

    I = ρ · ( A + L_s · T(α_P, z_P) · cos θ_S · (d0 / |S − P|)² · V_S
               + L_l · E(β_P) · cos θ_M · (d0 / |M − P|) · V_M )

with A the ambient IR, T the stripe screen's transmission (soft edges from the bulb's size,
:class:`~irdepth.sim.lights.StripeScreen`), E the laser light integrated over the exposure while
the plane sweeps (:func:`~irdepth.sim.lights.laser_exposure`), V_S and V_M the visibility of the
bulb and of the mirror (shadow rays), cos θ the foreshortening, the stripe light falling off with
the square of the distance and the fanned laser with the distance. Then an optical blur, shot and
read noise and 8-bit quantisation. Lens distortion is exact: every pixel's ray is the undistorted
direction of its centre.

The VIS image is the visible colour of the same scene from the VIS camera, lit by an ambient term
and a visible lamp that casts the subject's shadow on the wall and floor; it has no trace of the IR
light.
"""
from __future__ import annotations

import concurrent.futures as cf
from dataclasses import dataclass

import numba
import numpy as np
import cv2
from embreex import mesh_construction, rtcore_scene

from irdepth.rig import Rig
from irdepth.sim.lights import StripeScreen, Sweep, laser_exposure
from irdepth.sim.scene import Scene, sim_pixel_rays

_POOL = cf.ThreadPoolExecutor(max_workers=2)


@dataclass(frozen=True)
class SimParams:
    """Physical and sensor parameters of a simulated capture (the rig itself is the Rig)."""

    stripe_period_px: float = 16.0
    """Period of the stripe pattern on a fronto-parallel surface, in IR pixels."""
    stripe_duty: float = 0.5
    """Open fraction of the stripe screen."""
    stripe_softness_px: float = 1.2
    """Half-width of a stripe edge's penumbra far from the light, in IR pixels (bulb size)."""
    screen_distance_m: float = 0.5
    """Distance from the bulb to the stripe screen."""
    laser_height_px: float = 7.5
    """Height of the laser band in the image (exposure × sweep speed), pixels."""
    laser_thickness_px: float = 0.8
    """Standard deviation of the laser line's own cross-section, pixels."""
    sweep_hz: float = 2.13
    """Full cycles of the sweep per second. "About 2 Hz", as a free-running polygon mirror turns:
    not a divisor of the frame rate, so the laser lands on different rows from cycle to cycle
    (at exactly 2 Hz and 30 fps it would cross the same 15 rows forever)."""
    waveform: str = "triangle"
    """``triangle``, ``sawtooth`` or ``sine`` (:class:`irdepth.sim.lights.Sweep`)."""
    sweep_phase: float = 0.13
    """Phase of the sweep at t = 0, in cycles."""
    beta_range: tuple[float, float] | None = None
    """β range of the sweep; by default it covers the view from the wall to 2 m."""
    ambient_ir_dn: float = 16.0
    """Ambient IR at albedo 1, digital numbers."""
    stripe_ir_dn: float = 190.0
    """Stripe light at albedo 1, 2.5 m, normal incidence, open stripe."""
    laser_ir_dn: float = 120.0
    """Laser band plateau at albedo 1, 2.5 m, normal incidence."""
    blur_sigma_px: float = 0.6
    """Optical blur (Gaussian sigma), pixels."""
    read_noise_dn: float = 1.2
    """Read noise, DN (standard deviation)."""
    shot_noise_gain: float = 0.05
    """Shot-noise variance per DN of signal."""
    vis_light_m: tuple[float, float, float] = (-1.3, -1.5, 0.4)
    """Position of the visible lamp, IR-camera coordinates."""
    vis_ambient: float = 0.30
    vis_diffuse: float = 0.95
    vis_noise_dn: float = 1.5
    bit_depth: int = 8
    """8 or 16 bits per IR pixel (16 scales the same signal by 256)."""


@dataclass
class Hits:
    """First hits of a bundle of rays."""

    t: np.ndarray          # (N,) ray parameter (= z for unit-z rays), inf for a miss
    face: np.ndarray       # (N,) global face index, -1 for a miss
    u: np.ndarray
    v: np.ndarray

    @property
    def hit(self) -> np.ndarray:
        return self.face >= 0


@dataclass
class IRFrame:
    image: np.ndarray      # (H, W) uint8/uint16
    depth_m: np.ndarray    # (H, W) float64, 0 = no surface
    mask: np.ndarray       # (H, W) bool, moving foreground
    beta: float            # laser plane at mid-exposure
    laser_lit: np.ndarray  # (H, W) bool, lit by the laser band during the exposure (not shadowed)
    stripe_lit: np.ndarray  # (H, W) bool, sees the stripe light (not in its shadow)


@dataclass
class VISFrame:
    rgb: np.ndarray        # (H, W, 3) uint8
    depth_m: np.ndarray    # (H, W) float64 z in VIS coordinates, 0 = none
    mask: np.ndarray       # (H, W) bool
    lit: np.ndarray        # (H, W) bool, sees the visible lamp


class Renderer:
    """Renders a scene as the rig sees it. One instance per (rig, scene, params)."""

    def __init__(self, rig: Rig, scene: Scene, params: SimParams = SimParams()):
        self.rig, self.scene, self.params = rig, scene, params
        if rig.stripe_light.position_m[2] != 0.0 or rig.laser.mirror_position_m[2] != 0.0:
            raise ValueError("the simulator needs S and M at z = 0 (RECORDING.md's model)")
        ir = rig.ir_camera
        self.H, self.W = ir.height_px, ir.width_px
        self.ir_rays = sim_pixel_rays(ir.K, ir.dist, ir.width_px, ir.height_px).reshape(-1, 3)
        vc = rig.vis_camera
        R, t = vc.R, vc.t
        self.vis_origin = -R.T @ t
        vr = sim_pixel_rays(vc.K, vc.dist, vc.width_px, vc.height_px).reshape(-1, 3)
        self.vis_rays = vr @ R  # directions in IR coordinates (Rᵀ·d), z_vis = ray parameter
        self.vis_R = R

        # Concatenate the parts once, static ones first: topology never changes, and the static
        # vertices and normals are computed once.
        scene = Scene(scene.name, sorted(scene.parts, key=lambda p: not p.static), scene.description)
        self.scene = scene
        offs, faces, fg, part_of_face = 0, [], [], []
        ir_tex, rgb_tex = [], []
        for k, p in enumerate(scene.parts):
            nv = len(p.ir_texture)
            faces.append(p.faces + offs)
            fg.append(np.full(len(p.faces), p.foreground))
            part_of_face.append(np.full(len(p.faces), k, np.int32))
            ir_tex.append(p.ir_texture * p.material.ir_albedo)
            rgb_tex.append(p.rgb_texture * np.asarray(p.material.rgb)[None, :])
            offs += nv
        self.faces = np.concatenate(faces).astype(np.int32)
        self.face_fg = np.concatenate(fg)
        self.part_of_face = np.concatenate(part_of_face)
        self.vert_ir = np.concatenate(ir_tex)
        self.vert_rgb = np.concatenate(rgb_tex)
        self.n_vertices = offs
        self._static = all(p.static for p in scene.parts)
        static = [p for p in scene.parts if p.static]
        self._n_static_v = sum(len(p.ir_texture) for p in static)
        self._n_static_f = sum(len(p.faces) for p in static)
        self._dynamic = [p for p in scene.parts if not p.static]
        self._static_v = (np.concatenate([p.vertices_at(0.0) for p in static]) if static
                          else np.zeros((0, 3)))
        self._static_vn = _vertex_normals(self._static_v, self.faces[:self._n_static_f])
        self._cache_t = None
        self._f32: dict = {}

        fx = ir.fx_px
        D = params.screen_distance_m
        self.screen = StripeScreen(
            sx_m=rig.sx_m, screen_distance_m=D, stripe_period_m=params.stripe_period_px / fx * D,
            duty=params.stripe_duty, bulb_radius_m=params.stripe_softness_px / fx * D,
            phase_m=0.37 * params.stripe_period_px / fx * D)
        if params.beta_range is None:
            vy = self.ir_rays[:, 1]
            my = rig.my_m
            z_far, z_near = 3.6, 1.6
            b_lo = vy.min() - my / z_far - 0.02
            b_hi = vy.max() - my / z_near + 0.02
            b_lo, b_hi = min(b_lo, vy.min() - my / z_near - 0.02), max(b_hi, vy.max() - my / z_far + 0.02)
        else:
            b_lo, b_hi = params.beta_range
        self.sweep = Sweep(beta_min=float(b_lo), beta_max=float(b_hi), sweep_hz=params.sweep_hz,
                           waveform=params.waveform, phase=params.sweep_phase)
        self.exposure_s = params.laser_height_px / (ir.fy_px * self.sweep.speed_per_s)
        self.thickness_beta = params.laser_thickness_px / ir.fy_px

    # -- geometry ------------------------------------------------------------------------------
    def vertices_at(self, t_s: float) -> np.ndarray:
        """All vertices (V, 3) at time t, IR-camera coordinates."""
        self._embree(t_s)
        return self._cache_v

    def _embree(self, t_s: float):
        if self._cache_t is not None and (self._static or self._cache_t == t_s):
            return self._cache_scene
        if self._dynamic:
            dv = np.concatenate([p.vertices_at(t_s) for p in self._dynamic]).astype(np.float64)
            df = self.faces[self._n_static_f:] - self._n_static_v
            v = np.concatenate([self._static_v, dv])
            vn = np.concatenate([self._static_vn, _vertex_normals(dv, df)])
        else:
            v, vn = self._static_v, self._static_vn
        sc = rtcore_scene.EmbreeScene()
        mesh_construction.TriangleMesh(sc, v.astype(np.float32), self.faces)
        self._cache_t, self._cache_v, self._cache_vn, self._cache_scene = t_s, v, vn, sc
        return sc

    def _run(self, sc, origins, dirs, **kw):
        n = len(dirs)
        if n < 20000:
            return sc.run(origins, dirs, **kw)
        h = n // 2
        a = _POOL.submit(sc.run, origins[:h], dirs[:h], **_split(kw, 0, h))
        b = sc.run(origins[h:], dirs[h:], **_split(kw, h, n))
        ra = a.result()
        if isinstance(ra, dict):
            return {k: np.concatenate([ra[k], b[k]]) for k in ra}
        return np.concatenate([ra, b])

    def cast(self, t_s: float, origin: np.ndarray, dirs: np.ndarray) -> Hits:
        sc = self._embree(t_s)
        key = (id(dirs), tuple(np.asarray(origin, np.float64)))
        if key not in self._f32:
            self._f32[key] = (np.ascontiguousarray(np.broadcast_to(np.asarray(origin, np.float32), dirs.shape)),
                              np.ascontiguousarray(dirs, dtype=np.float32))
        o, d = self._f32[key]
        r = self._run(sc, o, d, output=1)
        face = r["primID"].astype(np.int64)
        face[r["geomID"] < 0] = -1
        t = r["tfar"].astype(np.float64)
        t[face < 0] = np.inf
        return Hits(t=t, face=face, u=r["u"].astype(np.float64), v=r["v"].astype(np.float64))

    def _occluded_rays(self, t_s: float, o: np.ndarray, d: np.ndarray) -> np.ndarray:
        """True where the segment o → o + d (float32 arrays) is blocked."""
        if len(o) == 0:
            return np.zeros(0, bool)
        sc = self._embree(t_s)
        r = self._run(sc, o, d, query="OCCLUDED", dists=np.full(len(d), 0.999, np.float32))
        return r != -1

    def _interp(self, per_vertex: np.ndarray, h: Hits, sel: np.ndarray) -> np.ndarray:
        pv = per_vertex.reshape(len(per_vertex), -1).astype(np.float64)
        out = _interp_kernel(self.faces, h.face, h.u, h.v, sel, pv)
        return out[:, 0] if per_vertex.ndim == 1 else out

    def _surface(self, t_s, h: Hits, origin, dirs):
        """Hit points P, unit normals N facing the ray, for the rays that hit."""
        sel = np.flatnonzero(h.hit)
        P, N = _surface_kernel(self.faces, h.face, h.u, h.v, h.t, sel, np.asarray(origin, np.float64),
                               dirs, self._cache_vn)
        return sel, P, N

    # -- IR ------------------------------------------------------------------------------------
    def beta_at(self, t_s: float) -> float:
        return float(self.sweep.beta(t_s))

    def render_ir(self, t_s: float, rng: np.random.Generator, *, laser: bool = True) -> IRFrame:
        p = self.params
        H, W = self.H, self.W
        dirs = self.ir_rays
        h = self.cast(t_s, np.zeros(3), dirs)
        sel, P, N = self._surface(t_s, h, np.zeros(3), dirs)
        rho = self._interp(self.vert_ir, h, sel)
        S = np.asarray(self.rig.stripe_light.position_m, dtype=np.float64)
        M = np.asarray(self.rig.laser.mirror_position_m, dtype=np.float64)

        # Stripe light: transmission of the screen, fall-off, foreshortening, shadow.
        gS, idx, so, sd = _light_terms(P, N, S, 2.0, 2.5)
        alpha = (S[0] - P[:, 0]) / P[:, 2]
        T = self.screen.transmission(alpha, P[:, 2])
        vis_s = np.zeros(len(sel), bool)
        vis_s[idx] = ~self._occluded_rays(t_s, so, sd)
        signal = p.ambient_ir_dn + p.stripe_ir_dn * (T * gS * vis_s)
        laser_lit = np.zeros(H * W, bool)

        # Laser: integrate the swept plane over the exposure, only near the band.
        if laser:
            beta_p = (P[:, 1] - M[1]) / P[:, 2]
            ts = t_s + np.array([-0.5, 0.5]) * self.exposure_s
            bs = self.sweep.beta(np.linspace(ts[0], ts[1], 9))
            pad = 6 * self.thickness_beta
            near = np.flatnonzero((beta_p > bs.min() - pad) & (beta_p < bs.max() + pad))
            if len(near):
                E = laser_exposure(beta_p[near], self.sweep, t_s, self.exposure_s, self.thickness_beta)
                gM, lidx, lo, ld = _light_terms(P[near], N[near], M, 1.0, 2.5)
                vis_m = np.zeros(len(near), bool)
                vis_m[lidx] = ~self._occluded_rays(t_s, lo, ld)
                signal[near] += p.laser_ir_dn * E * gM * vis_m
                laser_lit[sel[near]] = vis_m & (gM > 0) & (E > 0.25)  # geometric: in the band, facing, unshadowed
        img = np.zeros(H * W)
        img[sel] = rho * signal
        img = img.reshape(H, W)

        # Sensor: blur, shot and read noise, quantisation.
        if p.blur_sigma_px > 0:
            img = cv2.GaussianBlur(img, (0, 0), p.blur_sigma_px)
        noise = rng.standard_normal(img.shape, dtype=np.float32) * np.sqrt(
            p.read_noise_dn ** 2 + p.shot_noise_gain * np.clip(img, 0, None))
        img = img + noise
        if p.bit_depth == 16:
            out = np.clip(np.round(img * 256.0), 0, 65535).astype(np.uint16)
        else:
            out = np.clip(np.round(img), 0, 255).astype(np.uint8)

        depth = np.zeros(H * W)
        depth[sel] = P[:, 2]
        mask = np.zeros(H * W, bool)
        mask[sel] = self.face_fg[h.face[sel]]
        stripe_lit = np.zeros(H * W, bool)
        stripe_lit[sel] = vis_s
        return IRFrame(image=out, depth_m=depth.reshape(H, W), mask=mask.reshape(H, W), beta=self.beta_at(t_s),
                       laser_lit=laser_lit.reshape(H, W), stripe_lit=stripe_lit.reshape(H, W))

    # -- VIS -----------------------------------------------------------------------------------
    def render_vis(self, t_s: float, rng: np.random.Generator) -> VISFrame:
        p = self.params
        vc = self.rig.vis_camera
        H, W = vc.height_px, vc.width_px
        dirs = self.vis_rays
        h = self.cast(t_s, self.vis_origin, dirs)
        sel, P, N = self._surface(t_s, h, self.vis_origin, dirs)
        col = self._interp(self.vert_rgb, h, sel)
        L = np.asarray(p.vis_light_m, dtype=np.float64)
        gL, idx, lo, ld = _light_terms(P, N, L, 2.0, 3.0)
        vis_l = np.zeros(len(sel), bool)
        vis_l[idx] = ~self._occluded_rays(t_s, lo, ld)
        shade = p.vis_ambient + p.vis_diffuse * gL * vis_l
        img = np.zeros((H * W, 3))
        img[sel] = 255.0 * col * shade[:, None] * 0.8
        img = img.reshape(H, W, 3) + rng.standard_normal((H, W, 3), dtype=np.float32) * p.vis_noise_dn
        rgb = np.clip(np.round(img), 0, 255).astype(np.uint8)
        depth = np.zeros(H * W)
        depth[sel] = h.t[sel]  # unit-z rays in VIS coordinates: the parameter is z_vis
        mask = np.zeros(H * W, bool)
        mask[sel] = self.face_fg[h.face[sel]]
        lit = np.zeros(H * W, bool)
        lit[sel] = vis_l
        return VISFrame(rgb=rgb, depth_m=depth.reshape(H, W), mask=mask.reshape(H, W), lit=lit.reshape(H, W))

    # -- truth ---------------------------------------------------------------------------------
    def vplanes(self) -> list[tuple[int, int, float]]:
        """Every stripe-edge plane the light casts into the view (edge, polarity, α)."""
        vx = self.ir_rays[:, 0]
        sx = self.rig.sx_m
        a_lo = min(sx / 1.0, sx / 8.0) - vx.max() - 0.05
        a_hi = max(sx / 1.0, sx / 8.0) - vx.min() + 0.05
        return self.screen.edges(a_lo, a_hi)


def _vertex_normals(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals (V, 3), unit length."""
    if len(f) == 0:
        return np.zeros_like(v)
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    vn = np.zeros_like(v)
    for c in range(3):
        for j in range(3):
            vn[:, c] += np.bincount(f[:, j], weights=fn[:, c], minlength=len(v))
    return vn / np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-12)


@numba.njit(cache=True, nogil=True)
def _interp_kernel(faces, face, u, v, sel, pv):
    out = np.empty((len(sel), pv.shape[1]))
    for k in range(len(sel)):
        i = sel[k]
        f = faces[face[i]]
        w0 = 1.0 - u[i] - v[i]
        for c in range(pv.shape[1]):
            out[k, c] = w0 * pv[f[0], c] + u[i] * pv[f[1], c] + v[i] * pv[f[2], c]
    return out


@numba.njit(cache=True, nogil=True)
def _surface_kernel(faces, face, u, v, t, sel, origin, dirs, vn):
    n = len(sel)
    P = np.empty((n, 3))
    N = np.empty((n, 3))
    for k in range(n):
        i = sel[k]
        f = faces[face[i]]
        w0 = 1.0 - u[i] - v[i]
        dot = 0.0
        nn = 0.0
        for c in range(3):
            P[k, c] = origin[c] + dirs[i, c] * t[i]
            N[k, c] = w0 * vn[f[0], c] + u[i] * vn[f[1], c] + v[i] * vn[f[2], c]
            nn += N[k, c] * N[k, c]
            dot += N[k, c] * dirs[i, c]
        s = 1.0 / max(np.sqrt(nn), 1e-12)
        if dot > 0:
            s = -s
        for c in range(3):
            N[k, c] *= s
    return P, N


@numba.njit(cache=True, nogil=True)
def _light_terms(P, N, L, power, d0):
    """Foreshortening × fall-off of a point light L at points P with normals N, and the shadow
    rays (float32 origins, directions to L) of the points that face it.

    Returns g (n,) = cos θ · (d0 / |L − P|)^power (0 where facing away), idx (m,) of the facing
    points, origins (m, 3), directions (m, 3)."""
    n = P.shape[0]
    g = np.zeros(n)
    lit = np.zeros(n, np.bool_)
    m = 0
    for k in range(n):
        lx, ly, lz = L[0] - P[k, 0], L[1] - P[k, 1], L[2] - P[k, 2]
        dist = np.sqrt(lx * lx + ly * ly + lz * lz)
        c = (N[k, 0] * lx + N[k, 1] * ly + N[k, 2] * lz) / dist
        if c > 0:
            g[k] = c * (d0 / dist) ** power
            lit[k] = True
            m += 1
    idx = np.empty(m, np.int64)
    o = np.empty((m, 3), np.float32)
    d = np.empty((m, 3), np.float32)
    j = 0
    for k in range(n):
        if lit[k]:
            idx[j] = k
            for c in range(3):
                oc = P[k, c] + 1e-3 * N[k, c]
                o[j, c] = oc
                d[j, c] = L[c] - oc
            j += 1
    return g, idx, o, d


def _split(kw: dict, a: int, b: int) -> dict:
    out = dict(kw)
    if "dists" in out:
        out["dists"] = out["dists"][a:b]
    return out
