"""The rig model: cameras, stripe light, laser mirror, reference strip and timing.

Everything is expressed in the IR camera's coordinates (METHOD.md, "The rig"): origin at the
IR camera's centre of projection, x right, y down, z forward; lengths in metres, angles in
radians, rates in hertz. The rig is read from and written to ``rig.toml`` (RECORDING.md); the
dataclasses here are the one source of its keys, their types and their defaults.

Readers refuse a rig that cannot describe a rig with a :class:`RigError` whose one-line
message names the file, the key and the problem. Keys this module does not know are allowed
by the contract; they are ignored with a warning so that a typo does not pass silently.
"""
from __future__ import annotations

import dataclasses
import difflib
import math
import tomllib
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from irdepth.errors import InputError

FORMAT = "irdepth-recording/1"

__all__ = [
    "FORMAT", "RigError", "Camera", "VisCamera", "StripeLight", "Laser", "ReferenceStrip",
    "Timing", "Rig", "load_rig", "save_rig", "rig_from_dict", "rig_to_dict", "rig_to_toml",
    "default_rig",
]


class RigError(InputError):
    """A rig file that cannot be used; the message is one line naming file, key and problem."""


# ----------------------------------------------------------------------------------------------
# Dataclasses
# ----------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Camera:
    """A pinhole camera with OpenCV's 5-term distortion (k1, k2, p1, p2, k3)."""

    width_px: int
    """Image width in pixels."""
    height_px: int
    """Image height in pixels."""
    fx_px: float
    """Focal length along x, in pixels."""
    fy_px: float
    """Focal length along y, in pixels."""
    cx_px: float
    """Principal point x, in pixels (pixel centres are at integer coordinates)."""
    cy_px: float
    """Principal point y, in pixels."""
    distortion: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)
    """OpenCV distortion coefficients k1, k2, p1, p2, k3 (unitless)."""

    # -- derived ------------------------------------------------------------------------------
    @property
    def K(self) -> np.ndarray:
        """The 3×3 intrinsic matrix, float64."""
        return np.array([[self.fx_px, 0.0, self.cx_px],
                         [0.0, self.fy_px, self.cy_px],
                         [0.0, 0.0, 1.0]])

    @property
    def dist(self) -> np.ndarray:
        """Distortion coefficients as a float64 array of shape (5,)."""
        return np.asarray(self.distortion, dtype=np.float64)

    @property
    def shape(self) -> tuple[int, int]:
        """Image shape (height, width) as NumPy indexes it."""
        return (self.height_px, self.width_px)

    @property
    def has_distortion(self) -> bool:
        return any(d != 0.0 for d in self.distortion)

    # -- geometry -----------------------------------------------------------------------------
    def distort_normalized(self, xn: np.ndarray, yn: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Apply the lens distortion to normalised image coordinates (x/z, y/z)."""
        k1, k2, p1, p2, k3 = self.distortion
        r2 = xn * xn + yn * yn
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        xd = xn * radial + 2.0 * p1 * xn * yn + p2 * (r2 + 2.0 * xn * xn)
        yd = yn * radial + p1 * (r2 + 2.0 * yn * yn) + 2.0 * p2 * xn * yn
        return xd, yd

    def project(self, points: np.ndarray) -> np.ndarray:
        """Project 3D points in this camera's coordinates to pixels.

        Parameters
        ----------
        points : ndarray, shape (..., 3)
            Points in metres, camera coordinates; z must be positive.

        Returns
        -------
        ndarray, shape (..., 2), float64
            Pixel coordinates (u, v), distortion applied. Points with z <= 0 give NaN.
        """
        p = np.asarray(points, dtype=np.float64)
        z = p[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            zs = np.where(z > 0, z, np.nan)
            xn, yn = p[..., 0] / zs, p[..., 1] / zs
        if self.has_distortion:
            xn, yn = self.distort_normalized(xn, yn)
        return np.stack([self.fx_px * xn + self.cx_px, self.fy_px * yn + self.cy_px], axis=-1)

    def pixel_to_ray(self, uv: np.ndarray) -> np.ndarray:
        """Back-project pixels to ray directions (vx/vz, vy/vz, 1), undistorting first.

        Parameters
        ----------
        uv : ndarray, shape (..., 2)
            Pixel coordinates (u, v).

        Returns
        -------
        ndarray, shape (..., 3), float64
            Ray directions scaled so that vz = 1; a 3D point at depth z is ``z * ray``.
        """
        uv = np.asarray(uv, dtype=np.float64)
        shp = uv.shape[:-1]
        flat = uv.reshape(-1, 2)
        if self.has_distortion:
            import cv2

            crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12)
            if hasattr(cv2, "undistortPointsIter"):  # OpenCV 4.x
                n = cv2.undistortPointsIter(flat[:, None, :], self.K, self.dist, None, None, crit)
            else:  # OpenCV 5 folded the iterative variant into undistortPoints(criteria=...)
                n = cv2.undistortPoints(flat[:, None, :], self.K, self.dist, None, None, None, crit)
            xy = n.reshape(-1, 2)
        else:
            xy = np.stack([(flat[:, 0] - self.cx_px) / self.fx_px,
                           (flat[:, 1] - self.cy_px) / self.fy_px], axis=1)
        ray = np.concatenate([xy, np.ones((xy.shape[0], 1))], axis=1)
        return ray.reshape(*shp, 3)

    def ray_grid(self) -> np.ndarray:
        """Ray directions (vx/vz, vy/vz) of every pixel centre, shape (H, W, 2), float64."""
        return _ray_grid_cached(self)


@dataclass(frozen=True)
class VisCamera(Camera):
    """The colour camera, with the rigid transform X_vis = R · X_ir + t."""

    rotation: tuple[tuple[float, float, float], ...] = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    """Rotation R from IR-camera to VIS-camera coordinates, row-major 3×3."""
    translation_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Translation t from IR-camera to VIS-camera coordinates, metres."""

    @property
    def R(self) -> np.ndarray:
        return np.asarray(self.rotation, dtype=np.float64)

    @property
    def t(self) -> np.ndarray:
        return np.asarray(self.translation_m, dtype=np.float64)

    def from_ir(self, points_ir: np.ndarray) -> np.ndarray:
        """Transform points (..., 3) from IR-camera to VIS-camera coordinates."""
        p = np.asarray(points_ir, dtype=np.float64)
        return p @ self.R.T + self.t

    def to_ir(self, points_vis: np.ndarray) -> np.ndarray:
        """Transform points (..., 3) from VIS-camera to IR-camera coordinates."""
        p = np.asarray(points_vis, dtype=np.float64)
        return (p - self.t) @ self.R


@dataclass(frozen=True)
class StripeLight:
    """The point source S behind the screen of vertical stripes."""

    position_m: tuple[float, float, float]
    """S in IR-camera coordinates, metres; the method uses only Sx (Eq. 1–6)."""

    @property
    def sx_m(self) -> float:
        return float(self.position_m[0])


@dataclass(frozen=True)
class Laser:
    """The line laser and its polygon mirror; the mirror axis is parallel to x."""

    mirror_position_m: tuple[float, float, float]
    """A point M on the mirror axis, IR-camera coordinates, metres; the method uses My."""
    sweep_hz: float | None = None
    """Nominal sweep frequency in hertz (one up-and-down cycle), used for prediction only."""

    @property
    def my_m(self) -> float:
        return float(self.mirror_position_m[1])


@dataclass(frozen=True)
class ReferenceStrip:
    """The vertical strip of known depth that gives each frame's laser plane."""

    columns_px: tuple[int, int]
    """First and last IR image column (inclusive) where the strip is seen."""
    plane: tuple[float, float, float, float]
    """The strip's plane n·X + d = 0 (nx, ny, nz, d) in IR-camera coordinates, d in metres."""

    def depth_m(self, rays: np.ndarray) -> np.ndarray:
        """Depth z (m) where rays (..., 3) with vz = 1 meet the strip's plane (NaN if parallel)."""
        n = np.asarray(self.plane[:3], dtype=np.float64)
        d = float(self.plane[3])
        den = np.asarray(rays, dtype=np.float64) @ n
        with np.errstate(divide="ignore", invalid="ignore"):
            z = -d / den
        return np.where((den != 0) & (z > 0), z, np.nan)


@dataclass(frozen=True)
class Timing:
    """Frame rates and the IR↔VIS pairing: VIS frame k ↔ IR frame vis_every·k + vis_offset."""

    ir_fps_hz: float = 30.0
    """IR frame rate, hertz."""
    vis_every: int = 3
    """One VIS frame is exposed with every vis_every-th IR frame."""
    vis_offset: int = 0
    """The IR frame exposed with VIS frame 0."""

    def ir_frame_of_vis(self, k: int) -> int:
        return self.vis_every * k + self.vis_offset

    def vis_count(self, n_ir: int) -> int:
        """Number of VIS frames that pair with n_ir IR frames."""
        return len(range(self.vis_offset, n_ir, self.vis_every))

    def vis_frame_of_ir(self, i: int) -> int | None:
        """The VIS frame exposed with IR frame i, or None."""
        j = i - self.vis_offset
        return j // self.vis_every if j >= 0 and j % self.vis_every == 0 else None


@dataclass(frozen=True)
class Rig:
    """The whole rig, as ``rig.toml`` describes it."""

    ir_camera: Camera
    vis_camera: VisCamera
    stripe_light: StripeLight
    laser: Laser
    reference_strip: ReferenceStrip
    timing: Timing = field(default_factory=Timing)
    format: str = FORMAT

    @property
    def sx_m(self) -> float:
        """Sx, the horizontal baseline to the stripe light (Eq. 2)."""
        return self.stripe_light.sx_m

    @property
    def my_m(self) -> float:
        """My, the vertical baseline to the mirror axis (H-plane)."""
        return self.laser.my_m

    def replace(self, **changes: Any) -> "Rig":
        return dataclasses.replace(self, **changes)


# ----------------------------------------------------------------------------------------------
# Cached ray grids (a frozen dataclass is hashable, so it can key a cache)
# ----------------------------------------------------------------------------------------------

_RAY_CACHE: dict[Camera, np.ndarray] = {}


def _ray_grid_cached(cam: Camera) -> np.ndarray:
    grid = _RAY_CACHE.get(cam)
    if grid is None:
        vv, uu = np.mgrid[0:cam.height_px, 0:cam.width_px].astype(np.float64)
        rays = cam.pixel_to_ray(np.stack([uu, vv], axis=-1))[..., :2]
        grid = np.ascontiguousarray(rays)
        grid.setflags(write=False)
        if len(_RAY_CACHE) > 8:
            _RAY_CACHE.clear()
        _RAY_CACHE[cam] = grid
    return grid


# ----------------------------------------------------------------------------------------------
# Parsing and validation
# ----------------------------------------------------------------------------------------------

class _Section:
    """Typed access to one TOML table with error messages that name file and key."""

    def __init__(self, data: dict, name: str, source: str):
        self.data, self.name, self.source = data, name, source
        self.used: set[str] = set()

    def fail(self, key: str, problem: str) -> RigError:
        return RigError(f"{self.source}: [{self.name}] {key}: {problem}")

    def get(self, key: str, default: Any = ..., *, required: bool = True) -> Any:
        self.used.add(key)
        if key not in self.data:
            if default is not ...:
                return default
            raise self.fail(key, "missing required key")
        return self.data[key]

    def number(self, key: str, default: Any = ..., *, positive: bool = False,
               non_negative: bool = False) -> float:
        v = self.get(key, default)
        if v is None and default is None:
            return None  # type: ignore[return-value]
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise self.fail(key, f"expected a number, got {type(v).__name__} {v!r}")
        v = float(v)
        if not math.isfinite(v):
            raise self.fail(key, f"must be finite, got {v}")
        if positive and v <= 0:
            raise self.fail(key, f"must be positive, got {v:g}")
        if non_negative and v < 0:
            raise self.fail(key, f"must not be negative, got {v:g}")
        return v

    def integer(self, key: str, default: Any = ..., *, positive: bool = False,
                non_negative: bool = False) -> int:
        v = self.get(key, default)
        if isinstance(v, bool) or not isinstance(v, int):
            if isinstance(v, float) and v.is_integer():
                v = int(v)
            else:
                raise self.fail(key, f"expected an integer, got {type(v).__name__} {v!r}")
        if positive and v <= 0:
            raise self.fail(key, f"must be positive, got {v}")
        if non_negative and v < 0:
            raise self.fail(key, f"must not be negative, got {v}")
        return int(v)

    def vector(self, key: str, n: int, default: Any = ..., *, integer: bool = False) -> tuple:
        v = self.get(key, default)
        if not isinstance(v, (list, tuple)) or len(v) != n:
            raise self.fail(key, f"expected a list of {n} numbers, got {v!r}")
        out = []
        for x in v:
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(float(x)):
                raise self.fail(key, f"expected a list of {n} finite numbers, got {v!r}")
            if integer:
                if not float(x).is_integer():
                    raise self.fail(key, f"expected integers, got {v!r}")
                out.append(int(x))
            else:
                out.append(float(x))
        return tuple(out)

    def matrix(self, key: str, rows: int, cols: int, default: Any = ...) -> tuple:
        v = self.get(key, default)
        if not isinstance(v, (list, tuple)) or len(v) != rows or any(
                not isinstance(r, (list, tuple)) or len(r) != cols for r in v):
            raise self.fail(key, f"expected a {rows}×{cols} list of lists, got {v!r}")
        out = []
        for r in v:
            row = []
            for x in r:
                if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(float(x)):
                    raise self.fail(key, f"expected finite numbers, got {v!r}")
                row.append(float(x))
            out.append(tuple(row))
        return tuple(out)

    def warn_unknown(self) -> None:
        for k in self.data:
            if k not in self.used:
                close = difflib.get_close_matches(k, sorted(self.used), n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                warnings.warn(f"{self.source}: [{self.name}] {k}: unknown key, ignored{hint}",
                              stacklevel=4)


def _camera_fields(s: _Section) -> dict:
    f = dict(
        width_px=s.integer("width_px", positive=True),
        height_px=s.integer("height_px", positive=True),
        fx_px=s.number("fx_px", positive=True),
        fy_px=s.number("fy_px", positive=True),
        cx_px=s.number("cx_px"),
        cy_px=s.number("cy_px"),
        distortion=s.vector("distortion", 5, (0.0, 0.0, 0.0, 0.0, 0.0)),
    )
    if not -0.5 * f["width_px"] <= f["cx_px"] <= 1.5 * f["width_px"]:
        raise s.fail("cx_px", f"{f['cx_px']:g} is far outside the image width {f['width_px']}")
    if not -0.5 * f["height_px"] <= f["cy_px"] <= 1.5 * f["height_px"]:
        raise s.fail("cy_px", f"{f['cy_px']:g} is far outside the image height {f['height_px']}")
    fold = _radial_fold(f)
    if fold is not None:
        raise s.fail("distortion", f"{list(f['distortion'])} folds the image over: the radial term "
                                   f"r·(1 + k1·r² + k2·r⁴ + k3·r⁶) stops growing at r = {fold[0]:.3g}, "
                                   f"short of the image corner's r = {fold[1]:.3g} (normalised "
                                   f"radius); no lens maps the image so")
    return f


def _radial_fold(f: dict) -> tuple[float, float] | None:
    """Where the radial distortion of camera fields ``f`` stops increasing before it reaches the
    image's farthest corner: (r where it turns, the corner's distorted r), normalised
    coordinates; None if it increases all the way (every pixel is one ray). Tangential terms
    are left out (they are small wherever a calibration is meaningful)."""
    k1, k2, _, _, k3 = f["distortion"]
    if k1 >= 0 and k2 >= 0 and k3 >= 0:
        return None
    w, h = f["width_px"], f["height_px"]
    corner = max(math.hypot((u - f["cx_px"]) / f["fx_px"], (v - f["cy_px"]) / f["fy_px"])
                 for u in (-0.5, w - 0.5) for v in (-0.5, h - 0.5))
    r = np.linspace(0.0, 3.0 * corner + 0.5, 6001)
    r2 = r * r
    rd = r * (1.0 + r2 * (k1 + r2 * (k2 + r2 * k3)))
    reach = np.flatnonzero(rd >= corner)
    stop = int(reach[0]) if reach.size else len(r) - 1
    turn = np.flatnonzero(np.diff(rd[:stop + 1]) <= 0)
    if turn.size == 0:
        return None
    return float(r[turn[0]]), float(corner)


def _section(data: dict, name: str, source: str) -> _Section:
    if name not in data:
        raise RigError(f"{source}: [{name}]: missing required table")
    if not isinstance(data[name], dict):
        raise RigError(f"{source}: [{name}]: expected a table, got {type(data[name]).__name__}")
    return _Section(data[name], name, source)


_SECTIONS = ("ir_camera", "vis_camera", "stripe_light", "laser", "reference_strip", "timing")
"""The tables of ``rig.toml`` (RECORDING.md); any other top-level key or table is ignored with a warning."""


def rig_from_dict(data: dict, source: str = "rig.toml") -> Rig:
    """Build and validate a :class:`Rig` from parsed TOML.

    Parameters
    ----------
    data : dict
        The parsed ``rig.toml``.
    source : str
        The file name used in error messages.

    Raises
    ------
    RigError
        One line naming ``source``, the key and what is wrong with it.
    """
    if not isinstance(data, dict):
        raise RigError(f"{source}: expected a TOML document")
    fmt = data.get("format")
    if fmt is None:
        raise RigError(f"{source}: format: missing required key (expected {FORMAT!r})")
    if fmt != FORMAT:
        raise RigError(f"{source}: format: unsupported format {fmt!r} (expected {FORMAT!r})")

    s = _section(data, "ir_camera", source)
    ir = Camera(**_camera_fields(s))
    s.warn_unknown()

    s = _section(data, "vis_camera", source)
    vf = _camera_fields(s)
    rot = s.matrix("rotation", 3, 3)
    R = np.asarray(rot)
    err = np.abs(R @ R.T - np.eye(3)).max()
    if err > 1e-6 or np.linalg.det(R) < 0:
        what = f"R·Rᵀ differs from I by {err:.2g}" if err > 1e-6 else "determinant is negative (a reflection)"
        raise s.fail("rotation", f"not a rotation matrix ({what})")
    vis = VisCamera(**vf, rotation=rot, translation_m=s.vector("translation_m", 3))
    s.warn_unknown()

    s = _section(data, "stripe_light", source)
    light = StripeLight(position_m=s.vector("position_m", 3))
    if light.sx_m == 0.0:
        raise s.fail("position_m", "Sx is 0: the stripe light needs a horizontal baseline to triangulate")
    s.warn_unknown()

    s = _section(data, "laser", source)
    mirror = s.vector("mirror_position_m", 3)
    sweep = s.get("sweep_hz", None)
    if sweep is not None:
        sweep = s.number("sweep_hz", positive=True)
    laser = Laser(mirror_position_m=mirror, sweep_hz=sweep)
    if laser.my_m == 0.0:
        raise s.fail("mirror_position_m", "My is 0: the mirror needs a vertical baseline to triangulate")
    s.warn_unknown()

    s = _section(data, "reference_strip", source)
    cols = s.vector("columns_px", 2, integer=True)
    if not (0 <= cols[0] <= cols[1] < ir.width_px):
        raise s.fail("columns_px", f"{list(cols)} is not a column range inside the IR image (0..{ir.width_px - 1})")
    plane = s.vector("plane", 4)
    nrm = math.sqrt(sum(c * c for c in plane[:3]))
    if nrm < 1e-9:
        raise s.fail("plane", "normal (first three numbers) is zero")
    strip = ReferenceStrip(columns_px=cols, plane=plane)
    # The strip must lie in front of the camera where it is seen.
    mid = ir.pixel_to_ray(np.array([0.5 * (cols[0] + cols[1]), ir.cy_px]))
    z = strip.depth_m(mid)
    if not np.isfinite(z):
        raise s.fail("plane", f"{list(plane)} is not in front of the camera at columns {list(cols)}")
    s.warn_unknown()

    if "timing" in data:
        s = _section(data, "timing", source)
        timing = Timing(ir_fps_hz=s.number("ir_fps_hz", positive=True),
                        vis_every=s.integer("vis_every", positive=True),
                        vis_offset=s.integer("vis_offset", non_negative=True))
        # vis_offset ≥ vis_every is a rig too: the VIS camera started vis_offset IR frames late.
        s.warn_unknown()
    else:
        raise RigError(f"{source}: [timing]: missing required table")

    known = {"format", *_SECTIONS}
    for k in data:
        if k not in known:
            close = difflib.get_close_matches(k, sorted(known), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            what = f"[{k}]: unknown table" if isinstance(data[k], dict) else f"{k}: unknown key"
            warnings.warn(f"{source}: {what}, ignored{hint}", stacklevel=2)

    return Rig(ir_camera=ir, vis_camera=vis, stripe_light=light, laser=laser,
               reference_strip=strip, timing=timing, format=FORMAT)


def rig_to_dict(rig: Rig) -> dict:
    """The TOML document of a rig (what :func:`save_rig` writes)."""
    def cam(c: Camera) -> dict:
        return dict(width_px=c.width_px, height_px=c.height_px, fx_px=c.fx_px, fy_px=c.fy_px,
                    cx_px=c.cx_px, cy_px=c.cy_px, distortion=list(c.distortion))

    vis = cam(rig.vis_camera)
    vis["rotation"] = [list(r) for r in rig.vis_camera.rotation]
    vis["translation_m"] = list(rig.vis_camera.translation_m)
    laser: dict = dict(mirror_position_m=list(rig.laser.mirror_position_m))
    if rig.laser.sweep_hz is not None:
        laser["sweep_hz"] = rig.laser.sweep_hz
    return {
        "format": FORMAT,
        "ir_camera": cam(rig.ir_camera),
        "vis_camera": vis,
        "stripe_light": dict(position_m=list(rig.stripe_light.position_m)),
        "laser": laser,
        "reference_strip": dict(columns_px=list(rig.reference_strip.columns_px),
                                plane=list(rig.reference_strip.plane)),
        "timing": dict(ir_fps_hz=rig.timing.ir_fps_hz, vis_every=rig.timing.vis_every,
                       vis_offset=rig.timing.vis_offset),
    }


def load_rig(path: str | Path) -> Rig:
    """Read and validate a ``rig.toml``.

    Raises
    ------
    RigError
        If the file is missing, is not TOML, or does not describe a rig.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise RigError(f"{path}: file not found") from None
    except OSError as e:
        raise RigError(f"{path}: cannot read ({e.strerror})") from None
    except UnicodeDecodeError as e:
        raise RigError(f"{path}: not a text file (byte {e.start} is not UTF-8; rig.toml is "
                       f"UTF-8 TOML)") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise RigError(f"{path}: not valid TOML ({e})") from None
    return rig_from_dict(data, str(path))


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v)  # shortest round-trip representation
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def rig_to_toml(rig: Rig) -> str:
    """The text of ``rig.toml`` for a rig: flat tables, one key per line, exact floats."""
    lines = []
    for key, value in rig_to_dict(rig).items():
        if isinstance(value, dict):
            lines.append(f"\n[{key}]")
            lines.extend(f"{k} = {_toml_value(v)}" for k, v in value.items())
        else:
            lines.append(f"{key} = {_toml_value(value)}")
    return "\n".join(lines) + "\n"


def save_rig(rig: Rig, path: str | Path) -> None:
    """Write a rig to ``rig.toml`` (atomically: a temporary file, then a rename)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(rig_to_toml(rig), encoding="utf-8")
    tmp.replace(path)


def rotation_deg(x_deg: float, y_deg: float, z_deg: float) -> tuple[tuple[float, ...], ...]:
    """The rotation R = Rz · Ry · Rx of the given angles about the IR camera's axes, in degrees,
    as ``vis_camera.rotation`` holds it (rows of a 3×3 matrix)."""
    ax, ay, az = np.radians([x_deg, y_deg, z_deg])
    rx = np.array([[1, 0, 0], [0, np.cos(ax), -np.sin(ax)], [0, np.sin(ax), np.cos(ax)]])
    ry = np.array([[np.cos(ay), 0, np.sin(ay)], [0, 1, 0], [-np.sin(ay), 0, np.cos(ay)]])
    rz = np.array([[np.cos(az), -np.sin(az), 0], [np.sin(az), np.cos(az), 0], [0, 0, 1]])
    return tuple(tuple(float(x) for x in row) for row in rz @ ry @ rx)


def default_rig(width_px: int = 640, height_px: int = 480) -> Rig:
    """A paper-like rig (RECORDING.md's example), scaled to the given image size.

    The focal lengths scale with the width so that the field of view stays the same.
    """
    s = width_px / 640.0
    ir = Camera(width_px=width_px, height_px=height_px, fx_px=580.0 * s, fy_px=580.0 * s,
                cx_px=(width_px - 1) / 2.0, cy_px=(height_px - 1) / 2.0)
    vis = VisCamera(width_px=width_px, height_px=height_px, fx_px=600.0 * s, fy_px=600.0 * s,
                    cx_px=(width_px - 1) / 2.0, cy_px=(height_px - 1) / 2.0,
                    translation_m=(0.08, 0.0, 0.0))
    c0, c1 = int(round(8 * s)), int(round(40 * s))
    return Rig(ir_camera=ir, vis_camera=vis,
               stripe_light=StripeLight(position_m=(0.45, 0.0, 0.0)),
               laser=Laser(mirror_position_m=(0.0, -0.35, 0.0), sweep_hz=2.0),
               reference_strip=ReferenceStrip(columns_px=(c0, c1), plane=(0.0, 0.0, 1.0, -2.2)),
               timing=Timing())
