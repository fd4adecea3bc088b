"""A person for the simulator: the DeepMimic humanoid driven by motion capture.

The body is pybullet_data's ``humanoid/humanoid.urdf`` (the DeepMimic character: spheres for
pelvis, chest, head and hands, capsules for the limbs, boxes for the feet) and the motion is one
of its mocap clips ``data/motions/humanoid3d_<name>.txt``. :class:`Humanoid` turns the two into
a triangle mesh at any time ``t``, in IR-camera coordinates, for the Embree renderer.

Conventions
-----------
*Mocap frames.* Each row of ``"Frames"`` is ``[duration, root position (3), root quaternion
(w, x, y, z), then per non-fixed URDF joint, in URDF order, a quaternion (w, x, y, z) for a
spherical joint or one angle for a revolute joint]``: chest, neck, right hip, right knee, right
ankle, right shoulder, right elbow, left hip, left knee, left ankle, left shoulder, left elbow
(the order of pybullet_envs' ``humanoid_pose_interpolator``). The mocap is y-up with the
character's forward along its local +x and its right side along local +z; the root positions
are in the units of the URDF loaded with ``globalScaling=0.25`` (as pybullet_envs does).

*Forward kinematics* is computed here from the URDF, not by a pybullet client: the URDF is a
plain tree (joint origins without rotation, spherical or z-axis revolute joints), so parsing
it once and chaining 16 rigid transforms per call is simpler and much faster than a physics
client and needs no connect/disconnect. ``tests/test_humanoid.py`` checks these link poses
against pybullet's own (``resetJointStateMultiDof`` + ``getLinkState`` in DIRECT mode).

*Looping.* Between keyframes, positions and revolute angles are interpolated linearly and
quaternions by slerp. Clips are repeated forever: the small mismatch between a clip's last and
first pose is spread over the clip (loop closing), so the motion is continuous across cycles.
Travelling clips (:data:`TRAVELLING`) accumulate the root's horizontal displacement per cycle,
as DeepMimic's cycle offset does, and are turned so that this displacement points along
camera ±x. The other clips stay in place: their net displacement is removed (spread linearly
over the cycle, so the feet slide slightly) and they are turned so that the character's
initial facing is along camera ±x. Clips that do not loop in DeepMimic (``"Loop": "none"``:
kick, punch, get-ups) are played forward and then backward, so ``duration_s`` is twice the
clip.

*Placement* (:class:`Placement`): mocap up becomes camera −y, the travel direction camera
``direction``·x, and the character's right side points toward the camera when it walks to
+x (a proper rotation, not a mirror, for either direction). The figure is scaled uniformly so
that its rest pose (all joints at zero, standing straight) is ``height_m`` tall, and moved so
that the root is at ``start_x_m`` at t = 0, the root's mean depth over a cycle is ``depth_m``
and the lowest vertex over a cycle touches ``floor_y_m``.
"""
from __future__ import annotations

import json
import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np
import pybullet_data
import trimesh

from irdepth.errors import InputError

__all__ = ["MOTIONS", "TRAVELLING", "GROUNDED", "PART_NAMES", "Placement", "DEFAULT_PLACEMENT",
           "Humanoid"]

MOTIONS: tuple[str, ...] = (
    "walk", "run", "jump", "dance_a", "dance_b", "punch", "kick", "spin", "spinkick",
    "backflip", "cartwheel", "crawl", "roll", "getup_facedown", "getup_faceup",
)
"""Clip names, ``humanoid3d_<name>.txt`` in pybullet_data/data/motions."""

TRAVELLING: frozenset[str] = frozenset(
    {"walk", "run", "jump", "backflip", "cartwheel", "crawl", "roll"})
"""Clips whose root displacement accumulates from cycle to cycle; the others stay in place."""

GROUNDED: frozenset[str] = frozenset({"walk", "punch", "kick"})
"""Clips with a foot on the floor at every instant; by default their root height is corrected
per keyframe so that the lowest vertex is always on the floor (the mocap actor's feet and the
URDF's foot boxes differ: uncorrected, the walk's lowest point floats up to 2.3 cm)."""

PART_NAMES: dict[str, str] = {
    "root": "pelvis", "chest": "chest", "neck": "head",
    "right_hip": "right_thigh", "right_knee": "right_shin", "right_ankle": "right_foot",
    "right_shoulder": "right_upper_arm", "right_elbow": "right_forearm",
    "right_wrist": "right_hand",
    "left_hip": "left_thigh", "left_knee": "left_shin", "left_ankle": "left_foot",
    "left_shoulder": "left_upper_arm", "left_elbow": "left_forearm", "left_wrist": "left_hand",
}
"""Body-part name of each URDF link's geometry (a link is named after the joint that moves it:
the ``neck`` link carries the head sphere, the ``right_hip`` link the thigh capsule)."""

_URDF_SCALE = 0.25
"""pybullet_envs' ``globalScaling`` for the humanoid; the mocap root positions use these units."""

_URDF_PATH = os.path.join(pybullet_data.getDataPath(), "humanoid", "humanoid.urdf")
_MOTION_DIR = os.path.join(pybullet_data.getDataPath(), "data", "motions")


@dataclass(frozen=True)
class Placement:
    """Where the person is in the scene, in IR-camera coordinates (x right, y down, z forward)."""

    floor_y_m: float
    """The floor plane is y = floor_y_m (y points down, so this is the camera's height), metres."""
    start_x_m: float
    """x of the root (pelvis) at t = 0, metres."""
    depth_m: float
    """z of the root's path (its mean over a cycle), metres."""
    direction: float = +1.0
    """+1: the person travels toward +x (rightwards in the image); -1: toward -x."""
    height_m: float = 1.75
    """Standing height the figure is scaled to (rest pose, feet to top of head), metres."""


DEFAULT_PLACEMENT = Placement(floor_y_m=1.1, start_x_m=-1.2, depth_m=2.5)
"""A person crossing the view from left to right at 2.5 m, camera 1.1 m above the floor."""


# ----------------------------------------------------------------------------------------------
# Quaternions, (..., 4) arrays ordered (w, x, y, z)
# ----------------------------------------------------------------------------------------------

def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw], axis=-1)


def _quat_conj(q: np.ndarray) -> np.ndarray:
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def _quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of unit quaternions (..., 4)."""
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=-1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=-1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1),
    ], axis=-2)


def _matrix_to_quat(m: np.ndarray) -> np.ndarray:
    """Unit quaternion (4,) of one rotation matrix (3, 3), w >= 0."""
    # Build from the largest diagonal term for numerical stability (Shepperd's method)
    tr = np.trace(m)
    candidates = np.array([tr, m[0, 0], m[1, 1], m[2, 2]])
    k = int(np.argmax(candidates))
    if k == 0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = np.array([s / 4, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s,
                      (m[1, 0] - m[0, 1]) / s])
    elif k == 1:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = np.array([(m[2, 1] - m[1, 2]) / s, s / 4, (m[0, 1] + m[1, 0]) / s,
                      (m[0, 2] + m[2, 0]) / s])
    elif k == 2:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = np.array([(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, s / 4,
                      (m[1, 2] + m[2, 1]) / s])
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = np.array([(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s,
                      (m[1, 2] + m[2, 1]) / s, s / 4])
    return q if q[0] >= 0 else -q


def _slerp(q0: np.ndarray, q1: np.ndarray, f: np.ndarray | float) -> np.ndarray:
    """Shortest-path spherical interpolation of unit quaternions (..., 4) at fraction f."""
    f = np.asarray(f, dtype=np.float64)[..., None]
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(dot < 0, -q1, q1)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin_theta = np.sin(theta)
    near = sin_theta < 1e-6
    safe = np.where(near, 1.0, sin_theta)
    w0 = np.where(near, 1.0 - f, np.sin((1.0 - f) * theta) / safe)
    w1 = np.where(near, f, np.sin(f * theta) / safe)
    q = w0 * q0 + w1 * q1
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def _axis_angle_matrix(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotation matrices (N, 3, 3) about unit axes (N, 3) by angles (N,) in radians."""
    k = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    kx, ky, kz = k[:, 0], k[:, 1], k[:, 2]
    zero = np.zeros_like(kx)
    kmat = np.stack([np.stack([zero, -kz, ky], -1), np.stack([kz, zero, -kx], -1),
                     np.stack([-ky, kx, zero], -1)], axis=-2)  # (N, 3, 3) cross-product matrices
    s = np.sin(angle)[:, None, None]
    c = np.cos(angle)[:, None, None]
    return np.eye(3) + s * kmat + (1 - c) * (kmat @ kmat)


def _rpy_matrix(rpy: np.ndarray) -> np.ndarray:
    """URDF fixed-axis roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), \
        math.cos(y), math.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


# ----------------------------------------------------------------------------------------------
# Skeleton (URDF) and clip (mocap) reading
# ----------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class _Skeleton:
    """The URDF tree in topological order; lengths already scaled."""

    names: list[str]            # link names, index 0 is the base (the mocap root pose)
    parent: np.ndarray          # (L,) int, -1 for the base
    kind: list[str]             # joint type moving each link ("base", "fixed", "spherical", ...)
    origin_xyz: np.ndarray      # (L, 3) joint origin in the parent link's frame, metres
    origin_rot: np.ndarray      # (L, 3, 3) joint origin rotation in the parent link's frame
    axis: np.ndarray            # (L, 3) revolute axis in the joint frame
    spherical: np.ndarray       # (S,) link indices of spherical joints, mocap order
    revolute: np.ndarray        # (Rv,) link indices of revolute joints, mocap order
    mocap_columns: list[tuple[int, int]]  # per non-fixed joint, in URDF order: (link, column)
    shapes: list[list[tuple]]   # per link: [(geometry kind, params, origin 4x4 in link frame)]


def _floats(text: str | None, n: int, default: float = 0.0) -> np.ndarray:
    if text is None:
        return np.full(n, default)
    return np.array([float(v) for v in text.split()], dtype=np.float64)


def _read_skeleton(path: str, scale: float) -> _Skeleton:
    with open(path, "rb") as fh:
        text = fh.read()
    # pybullet_data's humanoid.urdf ends in a NUL byte, which XML parsers refuse
    try:
        root = ET.fromstring(text.rstrip(b"\0\r\n\t "))
    except ET.ParseError as exc:
        raise InputError(f"{path}: not a readable URDF ({exc})") from None
    links = {ln.get("name"): ln for ln in root.findall("link")}
    joints = root.findall("joint")
    child_of = {j.find("child").get("link"): j for j in joints}
    # Order links parent-before-child, keeping URDF order among the joints (mocap order)
    base = [n for n in links if n not in child_of]
    if len(base) != 1:
        raise InputError(f"{path}: expected one base link, found {base}")
    names = base[:]
    pending = list(joints)
    while pending:
        progressed = False
        for j in list(pending):
            if j.find("parent").get("link") in names:
                names.append(j.find("child").get("link"))
                pending.remove(j)
                progressed = True
        if not progressed:
            raise InputError(f"{path}: joints do not form a tree")
    index = {n: i for i, n in enumerate(names)}

    n_links = len(names)
    parent = np.full(n_links, -1, dtype=np.int64)
    kind = ["base"] * n_links
    origin_xyz = np.zeros((n_links, 3))
    origin_rot = np.tile(np.eye(3), (n_links, 1, 1))
    axis = np.tile([0.0, 0.0, 1.0], (n_links, 1))
    for i, name in enumerate(names[1:], start=1):
        j = child_of[name]
        parent[i] = index[j.find("parent").get("link")]
        kind[i] = j.get("type")
        org = j.find("origin")
        if org is not None:
            origin_xyz[i] = _floats(org.get("xyz"), 3) * scale
            origin_rot[i] = _rpy_matrix(_floats(org.get("rpy"), 3))
        ax = j.find("axis")
        if ax is not None:
            axis[i] = _floats(ax.get("xyz"), 3)
        if kind[i] not in ("fixed", "spherical", "revolute"):
            raise InputError(f"{path}: joint {j.get('name')!r} has unsupported type {kind[i]!r}")

    # Mocap columns: after duration (1), root position (3) and root quaternion (4), the
    # non-fixed joints in URDF joint order
    mocap_columns, spherical, revolute = [], [], []
    column = 8
    for j in joints:
        link = index[j.find("child").get("link")]
        if j.get("type") == "spherical":
            mocap_columns.append((link, column))
            spherical.append(link)
            column += 4
        elif j.get("type") == "revolute":
            mocap_columns.append((link, column))
            revolute.append(link)
            column += 1

    shapes: list[list[tuple]] = []
    for name in names:
        parts = []
        for col in links[name].findall("collision"):
            org = col.find("origin")
            tf = np.eye(4)
            if org is not None:
                tf[:3, :3] = _rpy_matrix(_floats(org.get("rpy"), 3))
                tf[:3, 3] = _floats(org.get("xyz"), 3) * scale
            geom = col.find("geometry")[0]
            if geom.tag == "sphere":
                parts.append(("sphere", (float(geom.get("radius")) * scale,), tf))
            elif geom.tag == "capsule":
                parts.append(("capsule", (float(geom.get("length")) * scale,
                                          float(geom.get("radius")) * scale), tf))
            elif geom.tag == "box":
                parts.append(("box", tuple(_floats(geom.get("size"), 3) * scale), tf))
            else:
                raise InputError(f"{path}: link {name!r} has unsupported geometry {geom.tag!r}")
        shapes.append(parts)

    return _Skeleton(names=names, parent=parent, kind=kind, origin_xyz=origin_xyz,
                     origin_rot=origin_rot, axis=axis, spherical=np.array(spherical),
                     revolute=np.array(revolute), mocap_columns=mocap_columns, shapes=shapes)


def _forward_kinematics(skel: _Skeleton, root_pos: np.ndarray, root_rot: np.ndarray,
                        joint_rot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World rotation (L, 3, 3) and origin (L, 3) of every link frame.

    ``joint_rot`` (L, 3, 3) is each link's joint rotation in its joint frame (identity for
    fixed joints; entry 0, the base, is ignored and replaced by ``root_rot``).
    """
    n = len(skel.names)
    rot = np.empty((n, 3, 3))
    pos = np.empty((n, 3))
    rot[0] = root_rot
    pos[0] = root_pos
    for i in range(1, n):
        p = skel.parent[i]
        pos[i] = pos[p] + rot[p] @ skel.origin_xyz[i]
        rot[i] = rot[p] @ skel.origin_rot[i] @ joint_rot[i]
    return rot, pos


def _part_meshes(skel: _Skeleton, subdivisions: int):
    """Link-frame vertices, faces and per-vertex / per-face part index for every link with
    geometry; part k is link ``links[k]``."""
    count = 3 * 2 ** subdivisions  # capsule segments around and along; 12 at subdivisions=2
    verts, faces, vpart, fpart, links = [], [], [], [], []
    n_verts = 0
    for link, shapes in enumerate(skel.shapes):
        if not shapes:
            continue
        k = len(links)
        links.append(link)
        for geom, params, tf in shapes:
            if geom == "sphere":
                mesh = trimesh.creation.icosphere(subdivisions=subdivisions, radius=params[0])
            elif geom == "capsule":  # along z, centred, height = distance of the sphere centres
                mesh = trimesh.creation.capsule(height=params[0], radius=params[1],
                                                count=[count, count])
            else:
                mesh = trimesh.creation.box(extents=params)
            v = np.asarray(mesh.vertices, dtype=np.float64) @ tf[:3, :3].T + tf[:3, 3]
            f = np.asarray(mesh.faces, dtype=np.int64) + n_verts
            verts.append(v)
            faces.append(f)
            vpart.append(np.full(len(v), k))
            fpart.append(np.full(len(f), k))
            n_verts += len(v)
    return (np.concatenate(verts), np.concatenate(faces).astype(np.int32),
            np.concatenate(vpart), np.concatenate(fpart).astype(np.int16), np.array(links))


def _read_clip(motion: str, skel: _Skeleton):
    path = os.path.join(_MOTION_DIR, f"humanoid3d_{motion}.txt")
    try:
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
    except OSError as exc:
        raise InputError(f"{path}: cannot read the {motion!r} clip ({exc.strerror})") from None
    frames = np.asarray(data["Frames"], dtype=np.float64)
    expected = 8 + 4 * len(skel.spherical) + len(skel.revolute)
    if frames.ndim != 2 or frames.shape[1] != expected or len(frames) < 2:
        raise InputError(f"{path}: expected >= 2 frames of {expected} numbers, "
                         f"got shape {frames.shape}")
    durations = frames[:-1, 0]
    if np.any(durations <= 0):
        raise InputError(f"{path}: a frame duration is not positive")
    root_pos = frames[:, 1:4]
    root_q = frames[:, 4:8]
    link_col = dict(skel.mocap_columns)
    sph_q = np.stack([frames[:, link_col[ln]:link_col[ln] + 4] for ln in skel.spherical], axis=1)
    rev_a = np.stack([frames[:, link_col[ln]] for ln in skel.revolute], axis=1)
    root_q = root_q / np.linalg.norm(root_q, axis=-1, keepdims=True)
    sph_q = sph_q / np.linalg.norm(sph_q, axis=-1, keepdims=True)
    return data.get("Loop", "wrap"), durations, root_pos, root_q, sph_q, rev_a


# ----------------------------------------------------------------------------------------------
# The person
# ----------------------------------------------------------------------------------------------

class Humanoid:
    """The DeepMimic humanoid playing a mocap clip, as a triangle mesh in IR-camera coordinates.

    Parameters
    ----------
    motion : str
        One of :data:`MOTIONS`.
    placement : Placement
        Floor, start, depth, direction and height of the person.
    subdivisions : int, keyword-only
        Mesh resolution, 1..4: icosphere subdivisions of the spheres; capsules get
        ``3 * 2**subdivisions`` segments around and along. 2 gives about 3.9k faces.
    ground_contact : bool or None, keyword-only
        Shift the root vertically, keyframe by keyframe, so that the lowest vertex is always
        on the floor (foot contact). None (default): True for the clips in :data:`GROUNDED`,
        False for the others (they jump, roll or lie down, and keep the mocap's heights).

    Raises
    ------
    InputError (a ValueError)
        Unknown motion (the message lists :data:`MOTIONS`), or a placement that is not finite,
        a non-positive height, a direction other than ±1, or subdivisions out of range.

    Examples
    --------
    >>> person = Humanoid("walk", Placement(floor_y_m=1.1, start_x_m=-1.0, depth_m=2.5))
    >>> vertices, faces, part = person.mesh_at(0.5)
    """

    def __init__(self, motion: str = "walk", placement: Placement = DEFAULT_PLACEMENT, *,
                 subdivisions: int = 2, ground_contact: bool | None = None):
        if motion not in MOTIONS:
            raise InputError(f"unknown motion {motion!r}; known motions: {', '.join(MOTIONS)}")
        values = (placement.floor_y_m, placement.start_x_m, placement.depth_m,
                  placement.direction, placement.height_m)
        if not all(math.isfinite(v) for v in values):
            raise InputError(f"placement: every field must be finite, got {placement}")
        if placement.height_m <= 0:
            raise InputError(f"placement.height_m must be > 0, got {placement.height_m}")
        if placement.direction not in (1.0, -1.0):
            raise InputError(f"placement.direction must be +1 or -1, got {placement.direction}")
        if not (isinstance(subdivisions, int) and 1 <= subdivisions <= 4):
            raise InputError(f"subdivisions must be an integer in 1..4, got {subdivisions!r}")
        self.motion = motion
        self.placement = placement

        # Skeleton at the pybullet_envs scale, then rescaled to the requested standing height
        skel = _read_skeleton(_URDF_PATH, _URDF_SCALE)
        rest_height = self._rest_height(skel)
        size = placement.height_m / rest_height  # multiplies every length, mocap root included
        self._skel = skel = _read_skeleton(_URDF_PATH, _URDF_SCALE * size)
        (self._local_vertices, self._faces, self._vertex_part, self._face_part,
         self._part_links) = _part_meshes(skel, subdivisions)
        self._faces.setflags(write=False)
        self._face_part.setflags(write=False)
        # Vertex slices per part (vertices of a part are contiguous)
        bounds = np.flatnonzero(np.diff(self._vertex_part)) + 1
        starts = np.concatenate([[0], bounds])
        stops = np.concatenate([bounds, [len(self._vertex_part)]])
        self._slices = [(int(a), int(b), int(self._part_links[self._vertex_part[a]]))
                        for a, b in zip(starts, stops)]

        loop, durations, root_pos, root_q, sph_q, rev_a = _read_clip(motion, skel)
        root_pos = root_pos * size

        # Clips that do not wrap: play forward then backward, which closes the loop exactly
        if loop != "wrap":
            back = slice(-2, None, -1)
            durations = np.concatenate([durations, durations[::-1]])
            root_pos = np.concatenate([root_pos, root_pos[back]])
            root_q = np.concatenate([root_q, root_q[back]])
            sph_q = np.concatenate([sph_q, sph_q[back]])
            rev_a = np.concatenate([rev_a, rev_a[back]])
        times = np.concatenate([[0.0], np.cumsum(durations)])
        cycle_s = float(times[-1])
        frac = (times / cycle_s)[:, None]  # (N, 1) position of each keyframe in the cycle

        # Loop closing: spread the last-to-first pose mismatch over the cycle
        travelling = motion in TRAVELLING
        shift = root_pos[-1] - root_pos[0]
        offset = np.array([shift[0], 0.0, shift[2]]) if travelling else np.zeros(3)
        root_pos = root_pos - frac * (shift - offset)
        err_root = _quat_mul(root_q[0], _quat_conj(root_q[-1]))        # world-side correction
        root_q = _quat_mul(_slerp(np.array([1.0, 0, 0, 0]), err_root, frac[:, 0]), root_q)
        err_sph = _quat_mul(_quat_conj(sph_q[-1]), sph_q[0])            # (S, 4) local-side
        ident = np.tile([1.0, 0, 0, 0], err_sph.shape[:-1] + (1,))
        sph_q = _quat_mul(sph_q, _slerp(ident[None], err_sph[None], frac))
        rev_a = rev_a - frac * (rev_a[-1] - rev_a[0])

        # Heading: travel direction (travelling clips) or initial facing (the rest) -> mocap +x
        if travelling and np.hypot(offset[0], offset[2]) > 1e-6:
            heading = offset
        else:
            heading = _quat_to_matrix(root_q[0]) @ np.array([1.0, 0.0, 0.0])
        hx, hz = heading[0], heading[2]
        norm = math.hypot(hx, hz)
        hx, hz = (hx / norm, hz / norm) if norm > 1e-9 else (1.0, 0.0)
        align = np.array([[hx, 0.0, hz], [0.0, 1.0, 0.0], [-hz, 0.0, hx]])  # rows: new x, y, z
        # Mocap (x forward, y up, z right) -> camera (x = direction * forward, y down): a
        # rotation by pi about camera x (direction +1) or z (direction -1)
        d = placement.direction
        to_camera = np.diag([d, -1.0, -d]) @ align
        q_cam = _matrix_to_quat(to_camera)

        self._times = times
        self._durations = np.diff(times)
        self._root_pos = root_pos @ to_camera.T                          # (N, 3)
        self._root_q = _quat_mul(q_cam, root_q)                          # (N, 4)
        self._sph_q = sph_q                                              # (N, S, 4)
        self._rev_a = rev_a                                              # (N, Rv)
        self._cycle_offset = to_camera @ offset                          # (3,)
        self._shift = np.zeros(3)
        self.duration_s: float = cycle_s
        """Length of one cycle of the clip, seconds (twice the clip for non-looping clips)."""
        self.n_parts: int = len(self._part_links)
        """Number of body parts; ``part`` values of :meth:`mesh_at` are in 0..n_parts-1."""

        # Foot contact: bring every keyframe's lowest vertex to the level of the lowest one
        if motion in GROUNDED if ground_contact is None else ground_contact:
            lowest_y = np.array([self.mesh_at(t)[0][:, 1].max() for t in times])  # y is down
            self._root_pos[:, 1] += lowest_y.max() - lowest_y

        # Place: root x at t = 0, mean root depth, lowest vertex over a cycle on the floor
        samples = np.concatenate([times[:-1], times[:-1] + 0.5 * self._durations])
        roots = np.array([self.root_at(t) for t in samples])
        lowest = max(self.mesh_at(t)[0][:, 1].max() for t in samples)
        self._shift = np.array([placement.start_x_m - self.root_at(0.0)[0],
                                placement.floor_y_m - lowest,
                                placement.depth_m - roots[:, 2].mean()])

    @staticmethod
    def _rest_height(skel: _Skeleton) -> float:
        """Vertical extent of the rest pose (all joints zero), in the skeleton's units."""
        n = len(skel.names)
        rot, pos = _forward_kinematics(skel, np.zeros(3), np.eye(3), np.tile(np.eye(3), (n, 1, 1)))
        verts, _, vpart, _, links = _part_meshes(skel, 2)
        link = links[vpart]
        world = np.einsum("vij,vj->vi", rot[link], verts) + pos[link]
        return float(world[:, 1].max() - world[:, 1].min())

    # -- pose -----------------------------------------------------------------------------------

    def _keyframe(self, t_s: float) -> tuple[int, int, float]:
        """Cycle number, keyframe index and fraction toward the next keyframe at time t_s."""
        t = float(t_s)
        if not math.isfinite(t):
            raise InputError(f"humanoid time must be finite, got {t_s!r}")
        cycle = math.floor(t / self.duration_s)
        tau = t - cycle * self.duration_s
        i = int(np.searchsorted(self._times, tau, side="right")) - 1
        i = min(max(i, 0), len(self._durations) - 1)
        f = min(max((tau - self._times[i]) / self._durations[i], 0.0), 1.0)
        return cycle, i, f

    def _link_poses(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """World rotation (L, 3, 3) and origin (L, 3) of every link, camera coordinates."""
        cycle, i, f = self._keyframe(t_s)
        skel = self._skel
        root_pos = ((1 - f) * self._root_pos[i] + f * self._root_pos[i + 1]
                    + cycle * self._cycle_offset + self._shift)
        quats = _slerp(np.concatenate([self._root_q[i][None], self._sph_q[i]]),
                       np.concatenate([self._root_q[i + 1][None], self._sph_q[i + 1]]), f)
        mats = _quat_to_matrix(quats)                                    # (1 + S, 3, 3)
        angles = (1 - f) * self._rev_a[i] + f * self._rev_a[i + 1]       # (Rv,)
        joint_rot = np.tile(np.eye(3), (len(skel.names), 1, 1))
        joint_rot[skel.spherical] = mats[1:]
        joint_rot[skel.revolute] = _axis_angle_matrix(skel.axis[skel.revolute], angles)
        return _forward_kinematics(skel, root_pos, mats[0], joint_rot)

    def root_at(self, t_s: float) -> np.ndarray:
        """Pelvis (root link origin) position at time t_s.

        Parameters
        ----------
        t_s : float
            Time in seconds; any finite value (the clip repeats).

        Returns
        -------
        ndarray of float64, shape (3,)
            Camera coordinates, metres.
        """
        cycle, i, f = self._keyframe(t_s)
        return ((1 - f) * self._root_pos[i] + f * self._root_pos[i + 1]
                + cycle * self._cycle_offset + self._shift)

    def mesh_at(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The body's triangle mesh at time t_s.

        Parameters
        ----------
        t_s : float
            Time in seconds; any finite value (the clip repeats, travelling clips keep going).

        Returns
        -------
        vertices : ndarray of float64, shape (V, 3)
            IR-camera coordinates (x right, y down, z forward), metres.
        faces : ndarray of int32, shape (F, 3)
            Vertex indices, the same (read-only) array for every t.
        part : ndarray of int16, shape (F,)
            Body-part index of each face, into :meth:`part_names`; the same for every t.
        """
        rot, pos = self._link_poses(t_s)
        out = np.empty_like(self._local_vertices)
        local = self._local_vertices
        for a, b, link in self._slices:
            np.matmul(local[a:b], rot[link].T, out=out[a:b])
            out[a:b] += pos[link]
        return out, self._faces, self._face_part

    def part_names(self) -> list[str]:
        """Body-part names, indexed by the ``part`` values of :meth:`mesh_at`."""
        return [PART_NAMES.get(self._skel.names[k], self._skel.names[k])
                for k in self._part_links]
