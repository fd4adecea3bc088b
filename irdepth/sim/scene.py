"""Scenes for the simulator: triangle meshes, their materials and their motion.

A :class:`Scene` is a list of :class:`Part` s. Each part has a fixed triangle topology, per-vertex
texture values that travel with it, a material, a flag saying whether it belongs to the moving
foreground (absent from the background frames) and a function of time giving its vertices in
IR-camera coordinates (x right, y down, z forward, metres).

Every preset has a background wall, a floor, the reference strip (placed in the rig's strip plane
and seen at the rig's strip columns, wherever the rig puts them) and a bookshelf with thin
horizontal shelves, the paper's source of false H-line responses.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import cv2
import numpy as np
import trimesh

from irdepth.rig import Rig

SCENES = ("walk", "objects", "planes", "occlude")


@dataclass(frozen=True)
class Material:
    """Reflectances of a surface, 0..1."""

    ir_albedo: float
    """Mean IR reflectance."""
    ir_texture: float
    """Relative amplitude of the IR albedo's texture (per-vertex variation)."""
    rgb: tuple[float, float, float]
    """Mean visible reflectance per channel."""
    rgb_texture: float
    """Relative amplitude of the visible texture."""


WALL = Material(0.70, 0.10, (0.78, 0.74, 0.66), 0.10)
FLOOR = Material(0.50, 0.15, (0.45, 0.36, 0.28), 0.20)
STRIP = Material(0.85, 0.02, (0.90, 0.90, 0.90), 0.02)
WOOD = Material(0.60, 0.10, (0.55, 0.38, 0.22), 0.15)
BOOKS = Material(0.55, 0.35, (0.50, 0.30, 0.30), 0.60)
SKIN = Material(0.75, 0.08, (0.85, 0.62, 0.50), 0.08)
SHIRT = Material(0.70, 0.15, (0.20, 0.35, 0.70), 0.25)
TROUSERS = Material(0.55, 0.12, (0.18, 0.18, 0.22), 0.15)
BALL = Material(0.75, 0.15, (0.85, 0.20, 0.15), 0.25)
CRATE = Material(0.65, 0.20, (0.30, 0.60, 0.30), 0.30)
BOARD = Material(0.80, 0.05, (0.92, 0.92, 0.88), 0.05)


@dataclass
class Part:
    """One mesh of the scene with its own material and motion."""

    name: str
    faces: np.ndarray
    """(F, 3) int32 vertex indices."""
    material: Material
    foreground: bool
    vertices_at: Callable[[float], np.ndarray]
    """t (s) → (V, 3) float64 vertices, IR-camera coordinates."""
    ir_texture: np.ndarray = field(default=None)  # (V,) multiplier of the IR albedo
    rgb_texture: np.ndarray = field(default=None)  # (V, 3) multiplier of the visible colour
    static: bool = True


@dataclass
class Scene:
    name: str
    parts: list[Part]
    description: str = ""

    def without_foreground(self) -> "Scene":
        return Scene(self.name + "-background", [p for p in self.parts if not p.foreground])


# ----------------------------------------------------------------------------------------------
# Mesh helpers
# ----------------------------------------------------------------------------------------------

def _grid_quad(corner: np.ndarray, e1: np.ndarray, e2: np.ndarray, step_m: float = 0.08):
    """A parallelogram corner + s·e1 + t·e2 (s, t in [0, 1]) as a grid of triangles."""
    n1 = max(1, int(np.ceil(np.linalg.norm(e1) / step_m)))
    n2 = max(1, int(np.ceil(np.linalg.norm(e2) / step_m)))
    s, t = np.meshgrid(np.linspace(0, 1, n1 + 1), np.linspace(0, 1, n2 + 1), indexing="ij")
    v = corner[None, :] + s.reshape(-1, 1) * e1[None, :] + t.reshape(-1, 1) * e2[None, :]
    idx = np.arange((n1 + 1) * (n2 + 1)).reshape(n1 + 1, n2 + 1)
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
    f = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return v.astype(np.float64), f.astype(np.int32)


def _box(center, size):
    m = trimesh.creation.box(extents=size)
    return np.asarray(m.vertices, dtype=np.float64) + np.asarray(center, dtype=np.float64), np.asarray(m.faces, dtype=np.int32)


def _rot_y(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rot_x(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _static(name, v, f, mat, rng, foreground=False) -> Part:
    v = np.asarray(v, dtype=np.float64)
    return Part(name=name, faces=np.asarray(f, np.int32), material=mat, foreground=foreground,
                vertices_at=lambda t, v=v: v, static=True, **_textures(len(v), mat, rng))


def _textures(n: int, mat: Material, rng: np.random.Generator) -> dict:
    ir = 1.0 + mat.ir_texture * rng.uniform(-1, 1, n)
    common = rng.uniform(-1, 1, (n, 1))
    rgb = 1.0 + mat.rgb_texture * (0.7 * common + 0.3 * rng.uniform(-1, 1, (n, 3)))
    return dict(ir_texture=ir, rgb_texture=np.clip(rgb, 0.05, None))


def sim_pixel_rays(K: np.ndarray, dist: np.ndarray, width: int, height: int) -> np.ndarray:
    """Unit-z ray directions (H, W, 3) of a camera's pixel centres, computed by the simulator
    itself (cv2.undistortPoints), independently of :mod:`irdepth.rig`."""
    vv, uu = np.mgrid[0:height, 0:width].astype(np.float64)
    pts = np.stack([uu.ravel(), vv.ravel()], 1)[:, None, :]
    if np.any(np.asarray(dist) != 0):
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 60, 1e-13)
        d = np.asarray(dist, np.float64)
        if hasattr(cv2, "undistortPointsIter"):  # OpenCV 4.x
            n = cv2.undistortPointsIter(pts, K, d, None, None, crit)
        else:  # OpenCV 5 folded the iterative variant into undistortPoints(criteria=...)
            n = cv2.undistortPoints(pts, K, d, None, None, None, crit)
        n = n.reshape(-1, 2)
    else:
        n = np.stack([(pts[:, 0, 0] - K[0, 2]) / K[0, 0], (pts[:, 0, 1] - K[1, 2]) / K[1, 1]], 1)
    return np.concatenate([n, np.ones((n.shape[0], 1))], 1).reshape(height, width, 3)


# ----------------------------------------------------------------------------------------------
# The room every preset shares
# ----------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Room:
    wall_z_m: float = 3.4
    floor_y_m: float = 1.0
    shelf_x_m: tuple[float, float] = (0.72, 1.22)
    strip_pad_px: float = 5.0


def _room(rig: Rig, room: Room, rng: np.random.Generator) -> list[Part]:
    parts = []
    W = room.wall_z_m
    fy = room.floor_y_m
    v, f = _grid_quad(np.array([-4.0, -3.0, W]), np.array([8.0, 0, 0]), np.array([0, fy + 3.0, 0]), 0.2)
    parts.append(_static("wall", v, f, WALL, rng))
    v, f = _grid_quad(np.array([-4.0, fy, 0.2]), np.array([8.0, 0, 0]), np.array([0, 0, W - 0.2]), 0.2)
    parts.append(_static("floor", v, f, FLOOR, rng))

    # Reference strip: the part of the rig's strip plane seen at the strip's columns, full height.
    cam = rig.ir_camera
    rays = sim_pixel_rays(cam.K, cam.dist, cam.width_px, cam.height_px)
    c0, c1 = rig.reference_strip.columns_px
    n = np.asarray(rig.reference_strip.plane[:3], dtype=np.float64)
    d = float(rig.reference_strip.plane[3])
    pad = room.strip_pad_px
    corners = []
    for (u, vrow) in [(c0 - pad, -pad), (c1 + pad, -pad), (c1 + pad, cam.height_px - 1 + pad), (c0 - pad, cam.height_px - 1 + pad)]:
        uc = int(np.clip(round(u), 0, cam.width_px - 1))
        vc = int(np.clip(round(vrow), 0, cam.height_px - 1))
        r = rays[vc, uc].copy()
        # extend beyond the image border linearly in normalised coordinates
        r[0] += (u - uc) / cam.fx_px
        r[1] += (vrow - vc) / cam.fy_px
        z = -d / float(r @ n)
        corners.append(r * z)
    corners = np.array(corners)
    # The strip stands on the floor: extend its bottom edge down to the floor if it is above it.
    e1 = corners[1] - corners[0]
    e2 = corners[3] - corners[0]
    if corners[3][1] < fy:
        e2 = e2 * ((fy - corners[0][1]) / max(e2[1], 1e-9))
    v, f = _grid_quad(corners[0], e1, e2, 0.05)
    parts.append(_static("reference_strip", v, f, STRIP, rng))

    # Bookshelf against the wall, on the floor, with thin horizontal shelves and books.
    x0, x1 = room.shelf_x_m
    depth = 0.30
    zb = W - 0.01
    top = -0.75
    th = 0.02
    for i, x in enumerate([x0, x1]):
        v, f = _box([x, 0.5 * (top + fy), zb - depth / 2], [th, fy - top, depth])
        parts.append(_static(f"shelf_side{i}", v, f, WOOD, rng))
    ys = np.linspace(top, fy - 0.05, 6)
    for i, y in enumerate(ys):
        v, f = _box([0.5 * (x0 + x1), y, zb - depth / 2], [x1 - x0, th, depth])
        parts.append(_static(f"shelf{i}", v, f, WOOD, rng))
        if i < len(ys) - 1:
            gap = ys[i + 1] - y - th
            xb = x0 + 0.03
            while xb < x1 - 0.06:
                w = rng.uniform(0.025, 0.06)
                h = gap * rng.uniform(0.55, 0.9)
                # books stand on the next shelf down (y grows downwards)
                v, f = _box([xb + w / 2, ys[i + 1] - th / 2 - h / 2, zb - depth / 2 - 0.03],
                            [w * 0.95, h, depth * 0.75])
                parts.append(_static(f"book{i}_{len(parts)}", v, f, BOOKS, rng))
                xb += w + 0.004
    return parts


# ----------------------------------------------------------------------------------------------
# Moving parts
# ----------------------------------------------------------------------------------------------

def _moving(name, v_local: np.ndarray, f, mat, rng, pose: Callable[[float], tuple[np.ndarray, np.ndarray]]) -> Part:
    """A rigid part: v(t) = R(t) · v_local + c(t)."""
    v_local = np.asarray(v_local, dtype=np.float64)

    def at(t, v_local=v_local):
        R, c = pose(t)
        return v_local @ R.T + c

    return Part(name=name, faces=np.asarray(f, np.int32), material=mat, foreground=True,
                vertices_at=at, static=False, **_textures(len(v_local), mat, rng))


def _objects(rng) -> list[Part]:
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=0.22)
    box = trimesh.creation.box(extents=[0.36, 0.36, 0.36]).subdivide().subdivide()

    def sphere_pose(t):
        return np.eye(3), np.array([-0.55 + 0.35 * np.sin(2 * np.pi * 0.25 * t), 0.15 + 0.1 * np.cos(2 * np.pi * 0.4 * t),
                                    2.45 + 0.25 * np.cos(2 * np.pi * 0.25 * t)])

    def box_pose(t):
        return _rot_y(0.6 + 0.9 * t) @ _rot_x(0.25), np.array([0.35 + 0.2 * np.sin(2 * np.pi * 0.2 * t), 0.35, 2.6 - 0.2 * np.sin(2 * np.pi * 0.3 * t)])

    return [_moving("sphere", sphere.vertices, sphere.faces, BALL, rng, sphere_pose),
            _moving("box", box.vertices, box.faces, CRATE, rng, box_pose)]


def _planes(rng) -> list[Part]:
    # A fronto-parallel board (sub-pixel accuracy) and a slanted one (depth gradient).
    v, f = _grid_quad(np.array([-0.75, -0.55, 2.4]), np.array([0.6, 0, 0]), np.array([0, 1.1, 0]), 0.05)
    p1 = _static("board_front", v, f, BOARD, rng, foreground=True)
    R = _rot_y(np.deg2rad(35.0))
    v, f = _grid_quad(np.array([-0.35, -0.6, 0.0]), np.array([0.7, 0, 0]), np.array([0, 1.2, 0]), 0.05)
    v = v @ R.T + np.array([0.3, 0.0, 2.55])
    p2 = _static("board_slanted", v, f, BOARD, rng, foreground=True)
    return [p1, p2]


def _person(rng, motion: str, start_x_m: float, depth_m: float, direction: float, floor_y_m: float,
            speed: float, height_m: float = 1.75) -> list[Part]:
    from irdepth.sim.humanoid import Humanoid, Placement

    h = Humanoid(motion, Placement(floor_y_m=floor_y_m, start_x_m=start_x_m, depth_m=depth_m,
                                   direction=direction, height_m=height_m))
    v0, faces, part = h.mesh_at(0.0)
    names = h.part_names()
    # Skin for head and hands/forearms, shirt for the torso and arms, trousers below the waist.
    mats = []
    for nm in names:
        n = nm.lower()
        if any(k in n for k in ("head", "neck", "wrist", "hand", "forearm")):
            mats.append(SKIN)
        elif any(k in n for k in ("pelvis", "hip", "knee", "ankle", "foot", "leg", "thigh", "shin")):
            mats.append(TROUSERS)
        else:
            mats.append(SHIRT)
    # One Part per material keeps per-part textures; vertices are shared, so split by faces.
    parts = []
    cache: dict = {"t": None, "v": None}

    def verts(t):
        if cache["t"] != t:
            cache["t"], cache["v"] = t, h.mesh_at(t * speed)[0]
        return cache["v"]

    for mat in {m for m in mats}:
        sel = np.isin(part, [i for i, m in enumerate(mats) if m is mat])
        fsel = faces[sel]
        used = np.unique(fsel)
        remap = np.full(len(v0), -1, np.int64)
        remap[used] = np.arange(len(used))
        parts.append(Part(name=f"person_{'skin' if mat is SKIN else 'shirt' if mat is SHIRT else 'trousers'}",
                          faces=remap[fsel].astype(np.int32), material=mat, foreground=True,
                          vertices_at=lambda t, used=used: verts(t)[used], static=False,
                          **_textures(len(used), mat, rng)))
    return parts


def build_scene(name: str, rig: Rig, *, seed: int = 0, motion: str = "walk", room: Room = Room(),
                speed: float | None = None) -> Scene:
    """Build a named scene preset for a rig.

    Parameters
    ----------
    name : {"walk", "objects", "planes", "occlude"}
        ``walk``: a person walking across the view at about 2.5 m, from motion capture;
        ``objects``: a sphere and a box moving and turning; ``planes``: a fronto-parallel and a
        slanted board, static; ``occlude``: the person passes slowly in front of the reference
        strip (hiding it for about a second).
    rig : Rig
        The rig the scene is rendered with (the reference strip is placed from it).
    seed : int
        Seed of the textures.
    motion : str
        Motion-capture clip for the person (``walk``, ``run``, ``dance_a``, …).
    speed : float, optional
        Playback speed of the clip (1 = as captured).
    """
    rng = np.random.default_rng(seed)
    parts = _room(rig, room, rng)
    if name == "planes":
        parts += _planes(rng)
        desc = "wall, floor, bookshelf and two static boards (fronto-parallel and slanted 35°)"
    elif name == "objects":
        parts += _objects(rng)
        desc = "a sphere and a box moving and turning in front of the wall"
    elif name == "walk":
        parts += _person(rng, motion, start_x_m=-1.0, depth_m=2.5, direction=+1.0,
                         floor_y_m=room.floor_y_m, speed=0.7 if speed is None else speed)
        desc = f"a person ({motion}) crossing the view at 2.5 m"
    elif name == "occlude":
        # Walk right to left in front of the strip's line of sight, slowly.
        c = 0.5 * sum(rig.reference_strip.columns_px)
        cam = rig.ir_camera
        x_strip = (c - cam.cx_px) / cam.fx_px * 1.9
        parts += _person(rng, motion, start_x_m=x_strip + 0.55, depth_m=1.9, direction=-1.0 if x_strip < 0 else 1.0,
                         floor_y_m=room.floor_y_m, speed=0.45 if speed is None else speed)
        desc = f"a person ({motion}) passing in front of the reference strip at 1.9 m"
    else:
        raise ValueError(f"unknown scene {name!r}; known scenes: {', '.join(SCENES)}")
    return Scene(name, parts, desc)
