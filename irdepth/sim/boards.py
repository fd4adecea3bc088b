"""Simulated calibration captures: a chessboard seen by the rig's cameras, with the IR lights on.

Everything here is rendered analytically from a known rig, so that :mod:`irdepth.calibrate` can
be measured against the truth it must recover. The truth is computed from the geometry alone:
each camera's pixel rays come from OpenCV's own undistortion of the pixel grid
(``cv2.undistortPoints``), never from :mod:`irdepth.rig`'s back-projection, which the calibration
itself may use.

Image formation, per sub-pixel sample (``supersample`` × ``supersample`` per pixel, averaged):

* the ray meets the board (a planar chessboard with a white margin) or else a matte wall, the
  plane z = ``wall_z_m`` in IR-camera coordinates. Every edge — the squares, the board's
  outline, the stripes, the laser band — is anti-aliased analytically: each sample sees the
  step through a box filter as wide as its footprint on the board, which is symmetric about the
  true edge and so moves no edge and no corner (uniform sub-samples alone would quantise an edge
  to 1/supersample of a pixel);
* **ambient** captures (IR or VIS): albedo × a smooth illumination falloff;
* **lights** captures (IR only): albedo × (stripe light + laser line + a little ambient). The
  stripe light is a point source S behind a screen of vertical stripes: a surface point P is lit
  when its α = (Sx − x)/z (Eq. 4) falls in a bright stripe of a pattern periodic in α, with soft
  edges, and dimmed by 1/|P − S|² and the cosine of incidence. The laser lights the points whose
  β = (y − My)/z lies within a thin band around the frame's β (the H-plane y − My = β·z);
* a Gaussian blur (the lens; :func:`render_captures` uses 0.6 px, more for a defocused view),
  Gaussian noise, 8-bit quantisation. The rendering loop is compiled with numba.

Shadows are not rendered (the board's shadow falls on the wall, which calibration ignores).

Board poses are board → IR-camera rigid transforms ``X_ir = R · X_board + t``
(:class:`BoardPose`); :func:`board_pose` builds one from yaw (about the vertical y axis, positive
brings the board's right side nearer), pitch (about x, positive brings its bottom edge nearer)
and roll (about the optical axis), and a distance.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import cv2
import numba
import numpy as np

from irdepth.calibrate import Board, CaptureSet, LightPose
from irdepth.rig import Camera, Rig

__all__ = [
    "BoardPose", "StripePattern", "LaserLine", "board_pose", "board_for_rig", "render_view", "random_poses",
    "light_poses", "strip_poses", "LIGHT_TILTS", "SimCaptures", "render_captures", "DEFAULT_BOARD",
]

DEFAULT_BOARD = Board(cols=9, rows=6, square_m=0.04, border_m=0.04)
"""The simulated board: 9×6 inner corners, 40 mm squares, a 40 mm white margin."""

_BLACK, _WHITE, _WALL = 0.06, 0.85, 0.42  # albedos (laser-printed toner is black in the IR)


def board_for_rig(rig: Rig, *, min_square_px: float = 8.0, min_square_m: float = 0.04) -> Board:
    """A 9×6 board (white margin one square wide, at most 40 mm) whose squares span at least
    ``min_square_px`` pixels at the reference strip's depth — what a user would print for the
    rig — in steps of 5 mm, and no smaller than ``min_square_m``."""
    cam = rig.ir_camera
    c0, c1 = rig.reference_strip.columns_px
    n = np.asarray(rig.reference_strip.plane[:3], np.float64)
    ray = np.array([(0.5 * (c0 + c1) - cam.cx_px) / cam.fx_px, 0.0, 1.0])
    z = abs(rig.reference_strip.plane[3] / (n @ ray))
    sq = max(min_square_m, math.ceil(min_square_px * z / cam.fx_px / 0.005) * 0.005)
    return Board(cols=9, rows=6, square_m=round(sq, 3), border_m=min(sq, 0.04))


# ----------------------------------------------------------------------------------------------
# Poses
# ----------------------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class BoardPose:
    """A board's pose in IR-camera coordinates: ``X_ir = R · X_board + t`` (metres)."""

    R: np.ndarray
    """Rotation, shape (3, 3), float64."""
    t: np.ndarray
    """Translation, shape (3,), float64, metres."""

    def plane(self) -> tuple[np.ndarray, float]:
        """The board's plane n·X + d = 0 in IR coordinates, n the board's Z axis (away from the
        camera that sees its face)."""
        n = self.R[:, 2].copy()
        return n, -float(n @ self.t)

    def in_camera(self, cam_R: np.ndarray, cam_t: np.ndarray) -> "BoardPose":
        """The same pose in another camera's coordinates, X_cam = cam_R · X_ir + cam_t."""
        return BoardPose(cam_R @ self.R, cam_R @ self.t + cam_t)


def _rot(axis: str, deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    if axis == "x":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]], dtype=np.float64)
    if axis == "y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]], dtype=np.float64)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], dtype=np.float64)


def board_pose(board: Board, *, distance_m: float, yaw_deg: float = 0.0, pitch_deg: float = 0.0,
               roll_deg: float = 0.0, offset_m: tuple[float, float] = (0.0, 0.0)) -> BoardPose:
    """The pose of a board whose centre is at (offset_x, offset_y, distance_m) in IR coordinates.

    Parameters
    ----------
    board : Board
    distance_m : float
        z of the board's centre (the middle of its squares), metres.
    yaw_deg, pitch_deg, roll_deg : float
        Rotations about the camera's y, x and z axes, degrees, applied as R = R_y · R_x · R_z to a
        fronto-parallel board (R_y(yaw), R_x(−pitch)). yaw > 0 brings the board's right side (+X) nearer, pitch > 0 its
        bottom edge (+Y) nearer.
    offset_m : (float, float)
        x and y of the board's centre, metres.
    """
    R = _rot("y", yaw_deg) @ _rot("x", -pitch_deg) @ _rot("z", roll_deg)
    centre_b = np.array([(board.cols - 1) * board.square_m / 2, (board.rows - 1) * board.square_m / 2, 0.0])
    c = np.array([offset_m[0], offset_m[1], distance_m], dtype=np.float64)
    return BoardPose(R, c - R @ centre_b)


def _outline(board: Board) -> np.ndarray:
    """The printed area's four corners, board coordinates, shape (4, 3)."""
    x0, x1, y0, y1 = board.extent_m()
    return np.array([[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0]], dtype=np.float64)


def _project(cam: Camera, pts_cam: np.ndarray) -> np.ndarray:
    """Project camera-frame points with OpenCV (independent of irdepth.rig)."""
    uv, _ = cv2.projectPoints(pts_cam.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), cam.K, cam.dist)
    return uv.reshape(-1, 2)


def _cam_transform(rig: Rig, which: str) -> tuple[np.ndarray, np.ndarray]:
    if which == "ir":
        return np.eye(3), np.zeros(3)
    return rig.vis_camera.R, rig.vis_camera.t


def _visible(board: Board, pose: BoardPose, cams: list[tuple[Camera, np.ndarray, np.ndarray]],
             margin_px: float) -> bool:
    pts = _outline(board) @ pose.R.T + pose.t  # (4, 3) IR coordinates
    # Densify the outline so that distortion cannot hide a corner outside the image.
    dense = np.concatenate([pts[i] + np.linspace(0, 1, 9)[:, None] * (pts[(i + 1) % 4] - pts[i])
                            for i in range(4)])
    for cam, R, t in cams:
        pc = dense @ R.T + t
        if np.any(pc[:, 2] <= 0.1):
            return False
        uv = _project(cam, pc)
        if (uv.min(0) < margin_px).any() or uv[:, 0].max() > cam.width_px - 1 - margin_px \
                or uv[:, 1].max() > cam.height_px - 1 - margin_px:
            return False
        # The printed face must look at the camera.
        n_cam = R @ pose.R[:, 2]
        if n_cam @ (R @ pose.t + t) <= 0:
            return False
    return True


def random_poses(board: Board, rig: Rig, n: int, rng: np.random.Generator, *,
                 cameras: tuple[str, ...] = ("ir",), max_angle_deg: float = 40.0,
                 fill: tuple[float, float] = (0.35, 0.7), margin_px: float = 4.0) -> list[BoardPose]:
    """Random board poses fully visible in every named camera ("ir", "vis"), for intrinsics and
    stereo captures: yaw and pitch uniform in ±max_angle_deg, roll in ±20°, distance such that
    the board spans ``fill`` of the first camera's image width, its centre anywhere the whole
    board stays in view (so that views reach into the image corners, where distortion shows)."""
    cams = [((rig.ir_camera if c == "ir" else rig.vis_camera), *_cam_transform(rig, c)) for c in cameras]
    cam0 = cams[0][0]
    x0, x1, y0, y1 = board.extent_m()
    width_m = x1 - x0
    out: list[BoardPose] = []
    tries = 0
    while len(out) < n:
        tries += 1
        if tries > 5000 * max(n, 1):
            raise RuntimeError("random_poses: cannot place the board in view; shrink it or widen the camera")
        f = rng.uniform(*fill)
        dist = cam0.fx_px * width_m / (f * cam0.width_px)
        half_w = 0.5 * cam0.width_px / cam0.fx_px * dist
        half_h = 0.5 * cam0.height_px / cam0.fy_px * dist
        pose = board_pose(board, distance_m=dist,
                          yaw_deg=rng.uniform(-max_angle_deg, max_angle_deg),
                          pitch_deg=rng.uniform(-max_angle_deg, max_angle_deg),
                          roll_deg=rng.uniform(-20, 20),
                          offset_m=(rng.uniform(-0.9, 0.9) * half_w, rng.uniform(-0.9, 0.9) * half_h))
        if _visible(board, pose, cams, margin_px):
            out.append(pose)
    return out


LIGHT_TILTS = ((30.0, 30.0), (-30.0, -30.0), (30.0, -30.0), (-30.0, 30.0), (30.0, 0.0), (0.0, 30.0))
"""(pitch, yaw) of the default lights poses, degrees: both tilts in four combinations, then
pitched only and yawed only."""


def light_poses(board: Board, rig: Rig, *, tilts: tuple[tuple[float, float], ...] = LIGHT_TILTS,
                fill: float = 0.62) -> list[BoardPose]:
    """Board poses for the stripe/laser captures, one per (pitch, yaw) in ``tilts`` (degrees),
    centred in the IR image and spanning about ``fill`` of its width (moved back until the
    whole board is in view). ``tilts=((0, 0),) * 4`` gives the degenerate capture, four
    fronto-parallel boards, on which neither Sx nor My is observable."""
    cam = rig.ir_camera
    x0, x1, _, _ = board.extent_m()
    dist = cam.fx_px * (x1 - x0) / (fill * cam.width_px)
    out = []
    cams = [(cam, np.eye(3), np.zeros(3))]
    for k, (pitch, yaw) in enumerate(tilts):
        for f in (1.0, 1.1, 1.25, 1.4, 1.6):
            pose = board_pose(board, distance_m=dist * f + 0.03 * k, yaw_deg=yaw, pitch_deg=pitch)
            if _visible(board, pose, cams, 4.0):
                out.append(pose)
                break
    return out


def strip_poses(board: Board, rig: Rig, n: int = 2, *, margin_px: float = 4.0) -> list[BoardPose]:
    """Poses of a board laid flat on the rig's reference-strip plane (printed face on the plane's
    camera side, offset by the board's thickness), long side vertical, as close to the strip's
    columns as the image allows, at ``n`` heights."""
    cam = rig.ir_camera
    plane = np.asarray(rig.reference_strip.plane, dtype=np.float64)
    nrm = plane[:3] / np.linalg.norm(plane[:3])
    d = plane[3] / np.linalg.norm(plane[:3])
    if nrm[2] < 0:
        nrm, d = -nrm, -d
    # Board axes: Z along the normal (away from the camera), X down the plane (long side vertical).
    down = np.array([0.0, 1.0, 0.0]) - nrm[1] * nrm
    X = down / np.linalg.norm(down)
    Y = np.cross(nrm, X)
    R = np.stack([X, Y, nrm], axis=1)
    if np.linalg.det(R) < 0:
        R[:, 1] *= -1
    centre_b = np.array([(board.cols - 1) * board.square_m / 2, (board.rows - 1) * board.square_m / 2, 0.0])
    c0, c1 = rig.reference_strip.columns_px
    cams = [(cam, np.eye(3), np.zeros(3))]
    out = []
    vs = np.linspace(0.3, 0.7, n) * (cam.height_px - 1) if n > 1 else [0.5 * (cam.height_px - 1)]
    for v in vs:
        for u in np.arange(0.5 * (c0 + c1), cam.width_px, 2.0):
            ray = np.array([(u - cam.cx_px) / cam.fx_px, (v - cam.cy_px) / cam.fy_px, 1.0])
            z = -d / (nrm @ ray)
            if not z > 0:
                continue
            c = z * ray - nrm * board.thickness_m  # the printed face sits in front of the strip
            pose = BoardPose(R, c - R @ centre_b)
            if _visible(board, pose, cams, margin_px):
                out.append(pose)
                break
    return out


# ----------------------------------------------------------------------------------------------
# Lights
# ----------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class StripePattern:
    """The stripe light's pattern, periodic in α (Eq. 3–4), with linear soft edges."""

    period_alpha: float = 0.04
    """One bright and one dark stripe, in α (unitless)."""
    duty: float = 0.5
    """Bright fraction of a period."""
    phase_alpha: float = 0.013
    """α of a dark→bright boundary."""
    edge_alpha: float = 0.004
    """Width of the soft edge (penumbra of the bulb), in α."""
    dark_level: float = 0.06
    """Relative brightness of a dark stripe."""
    brightness: float = 0.75
    """Irradiance of a bright stripe at 1.5 m, relative to the ambient light of board captures."""


@dataclass(frozen=True)
class LaserLine:
    """The laser's bright band around the H-plane y − My = β·z."""

    width_beta: float = 0.012
    """Full width of the band, in β (≈ 7 px at a 580 px focal length)."""
    edge_beta: float = 0.003
    """Width of the band's soft edges, in β."""
    brightness: float = 0.9
    """Irradiance of the band, relative to the ambient light of board captures."""


# ----------------------------------------------------------------------------------------------
# Rendering
# ----------------------------------------------------------------------------------------------

@functools.lru_cache(maxsize=8)
def _sample_rays(fx, fy, cx, cy, dist, width, height, ss) -> np.ndarray:
    """Undistorted unit-z rays of ss×ss sub-pixel samples, shape (H·ss, W·ss, 2), float64."""
    us = (np.arange(width * ss) + 0.5) / ss - 0.5
    vs = (np.arange(height * ss) + 0.5) / ss - 0.5
    uu, vv = np.meshgrid(us, vs)
    K = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]])
    if any(dist):
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14)
        pts = np.stack([uu.ravel(), vv.ravel()], 1)[:, None, :]
        xy = cv2.undistortPoints(pts, K, np.asarray(dist, np.float64), None, None, None, crit)
        xy = xy.reshape(height * ss, width * ss, 2)
    else:
        xy = np.stack([(uu - cx) / fx, (vv - cy) / fy], axis=-1)
    xy.setflags(write=False)
    return xy


def _rays(cam: Camera, ss: int) -> np.ndarray:
    return _sample_rays(cam.fx_px, cam.fy_px, cam.cx_px, cam.cy_px, tuple(cam.distortion),
                        cam.width_px, cam.height_px, ss)


def render_view(cam: Camera, board: Board, pose: BoardPose, *,
                cam_R: np.ndarray | None = None, cam_t: np.ndarray | None = None,
                lights: tuple[float, StripePattern, float, LaserLine, float] | None = None,
                wall_z_m: float = 3.0, supersample: int = 2, ambient_dn: float = 200.0,
                ambient_in_lights: float = 0.03, noise_dn: float = 1.0, blur_px: float = 0.0,
                rgb: bool = False, rng: np.random.Generator | None = None) -> np.ndarray:
    """Render one camera's 8-bit image of the board.

    Parameters
    ----------
    cam : Camera
        The camera (intrinsics and distortion are the truth).
    board : Board
    pose : BoardPose
        The board's pose in IR-camera coordinates.
    cam_R, cam_t : ndarray, optional
        This camera's transform from IR coordinates (X_cam = cam_R · X_ir + cam_t); identity for
        the IR camera.
    lights : (sx_m, StripePattern, my_m, LaserLine, beta) or None
        None renders an ambient capture; otherwise the stripe light at Sx and the laser at My
        with the frame's β (β = None or NaN: laser off).
    wall_z_m : float
        Depth of the matte wall behind the board (IR coordinates), metres.
    supersample : int
        Sub-pixel samples per pixel side (anti-aliasing).
    ambient_dn : float
        Digital number of a white surface under the ambient light at the image centre.
    ambient_in_lights : float
        Ambient light left on in a lights capture, relative to a board capture.
    noise_dn : float
        Standard deviation of the Gaussian noise, digital numbers.
    blur_px : float
        Sigma of a Gaussian blur (defocus), pixels; 0 for a sharp image.
    rgb : bool
        Return an RGB image (H, W, 3) (the VIS camera) instead of grayscale (H, W).
    rng : numpy.random.Generator, optional
        Source of the noise.

    Returns
    -------
    ndarray of uint8, shape (H, W) or (H, W, 3)
    """
    rng = rng if rng is not None else np.random.default_rng(0)
    ss = int(supersample)
    xy = _rays(cam, ss)
    Rc = np.eye(3) if cam_R is None else np.asarray(cam_R, np.float64)
    tc = np.zeros(3) if cam_t is None else np.asarray(cam_t, np.float64)
    n, dpl = pose.plane()
    geo = np.array([*(-Rc.T @ tc), *Rc.T.ravel(), *n, dpl, *pose.R.ravel(), *pose.t,
                    *board.extent_m(), board.square_m, board.cols, board.rows, wall_z_m])
    if lights is None:
        light = np.zeros(13)
    else:
        sx_m, st, my_m, la, beta = lights
        on = beta is not None and np.isfinite(beta)
        light = np.array([1.0, sx_m, st.period_alpha, st.duty, st.phase_alpha, st.edge_alpha,
                          st.dark_level, st.brightness, my_m, beta if on else 0.0,
                          la.width_beta, la.edge_beta, la.brightness if on else 0.0])
    step = np.array([1.0 / (cam.fx_px * ss), 1.0 / (cam.fy_px * ss)])
    img = _shade(xy, ss, step, geo, light, ambient_in_lights, _BLACK, _WHITE, _WALL) * ambient_dn
    if blur_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur_px)
    if rgb:
        img = img[..., None] * np.array([1.0, 0.97, 0.92])
    img = img + rng.normal(0.0, noise_dn, img.shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


@numba.njit(cache=True)
def _ramp(dist: float, width: float) -> float:
    """A unit step at dist = 0 seen through a box filter of the given width (both in one unit)."""
    if width <= 0.0:
        return 1.0 if dist >= 0.0 else 0.0
    return min(max(dist / width + 0.5, 0.0), 1.0)


@numba.njit(cache=True)
def _cell_values(c: float, cols: float) -> tuple[float, float]:
    """(inside, inside·(−1)^i) of the board cell floor(X/s) = c (square i = c + 1)."""
    if c < -1.0 or c > cols - 1.0:
        return 0.0, 0.0
    return 1.0, (1.0 if int(c + 1.0) % 2 == 0 else -1.0)


@numba.njit(cache=True)
def _axis_terms(x: float, s: float, cols: float, w: float) -> tuple[float, float]:
    """Box-filtered (width w) in-squares indicator a and signed parity b along one board axis.

    The chessboard's black fraction is (a_X·a_Y + b_X·b_Y) / 2: 1 in a square with i + j even,
    0 in the others and outside the squares, and the box filter of the step at every boundary —
    an anti-aliasing that is symmetric about the true edge, so that it moves no edge or corner.
    """
    q = x / s
    c = math.floor(q)
    f = q - c
    a0, b0 = _cell_values(c, cols)
    if f < 0.5:
        a1, b1 = _cell_values(c - 1.0, cols)
        d = f * s
    else:
        a1, b1 = _cell_values(c + 1.0, cols)
        d = (1.0 - f) * s
    wo = 0.5 + min(0.5, d / w) if w > 0.0 else 1.0
    return wo * a0 + (1.0 - wo) * a1, wo * b0 + (1.0 - wo) * b1


@numba.njit(cache=True)
def _stripe_level(alpha, phase, per, duty, width, dark):
    phi = alpha - phase - per * math.floor((alpha - phase) / per)
    w = duty * per
    if phi < w:
        dist = min(phi, w - phi)
    else:
        dist = -min(phi - w, per - phi)
    return dark + (1.0 - dark) * _ramp(dist, width)


@numba.njit(cache=True)
def _shade(xy, ss, step, geo, light, ambient_in_lights, black, white, wall):
    """Mean of albedo × irradiance over each pixel's ss×ss samples; see :func:`render_view`.

    ``step`` is the sample spacing in normalised image coordinates (1/(fx·ss), 1/(fy·ss)), the
    width of each sample's box filter. ``geo`` packs the camera centre o (3) and ray rotation A
    (3×3, direction = A·(xn, yn, 1)) in IR coordinates, the board plane n (3), d, the board pose
    R (3×3) and t (3), its printed extent (x0, x1, y0, y1), square, cols, rows, and the wall's
    z. ``light`` packs the lights capture's parameters (all zero for an ambient capture).
    """
    o = geo[0:3]
    A = geo[3:12].reshape(3, 3)
    nb = geo[12:15]
    dpl = geo[15]
    R = geo[16:25].reshape(3, 3)
    t = geo[25:28]
    x0, x1, y0, y1, sq, cols, rows, wall_z = geo[28], geo[29], geo[30], geo[31], geo[32], geo[33], geo[34], geo[35]
    lit, sx, per, duty, phase, s_edge, dark, s_bright, my, beta, l_width, l_edge, l_bright = (
        light[0], light[1], light[2], light[3], light[4], light[5], light[6], light[7], light[8],
        light[9], light[10], light[11], light[12])
    no = nb[0] * o[0] + nb[1] * o[1] + nb[2] * o[2] + dpl
    nA0 = nb[0] * A[0, 0] + nb[1] * A[1, 0] + nb[2] * A[2, 0]
    nA1 = nb[0] * A[0, 1] + nb[1] * A[1, 1] + nb[2] * A[2, 1]
    Hs, Ws = xy.shape[0], xy.shape[1]
    H, W = Hs // ss, Ws // ss
    out = np.zeros((H, W))
    inv = 1.0 / (ss * ss)
    Pb = np.zeros(3)
    Pw = np.zeros(3)
    dPu = np.zeros(3)
    dPv = np.zeros(3)
    for r in range(Hs):
        for c in range(Ws):
            xn, yn = xy[r, c, 0], xy[r, c, 1]
            dx = A[0, 0] * xn + A[0, 1] * yn + A[0, 2]
            dy = A[1, 0] * xn + A[1, 1] * yn + A[1, 2]
            dz = A[2, 0] * xn + A[2, 1] * yn + A[2, 2]
            amb = 1.0 - 0.25 * (xn * xn + yn * yn)  # room light falls off across the view
            # -- the board: coverage and albedo, box-filtered analytically over the sample
            cov = 0.0
            alb_b = white
            den = nb[0] * dx + nb[1] * dy + nb[2] * dz
            lam = -no / den if den != 0.0 else -1.0
            if den > 0.0 and lam > 0.0:  # n points away from the camera: the face is hit from the front
                Pb[0], Pb[1], Pb[2] = o[0] + lam * dx, o[1] + lam * dy, o[2] + lam * dz
                # dP per sample step along u and v (P = λ·d with λ = −no / (n·d))
                for k in range(3):
                    dPu[k] = (-lam * nA0 / den * (A[k, 0] * xn + A[k, 1] * yn + A[k, 2]) + lam * A[k, 0]) * step[0]
                    dPv[k] = (-lam * nA1 / den * (A[k, 0] * xn + A[k, 1] * yn + A[k, 2]) + lam * A[k, 1]) * step[1]
                rx, ry, rz = Pb[0] - t[0], Pb[1] - t[1], Pb[2] - t[2]
                bx = R[0, 0] * rx + R[1, 0] * ry + R[2, 0] * rz
                by = R[0, 1] * rx + R[1, 1] * ry + R[2, 1] * rz
                wx = (abs(R[0, 0] * dPu[0] + R[1, 0] * dPu[1] + R[2, 0] * dPu[2])
                      + abs(R[0, 0] * dPv[0] + R[1, 0] * dPv[1] + R[2, 0] * dPv[2]))
                wy = (abs(R[0, 1] * dPu[0] + R[1, 1] * dPu[1] + R[2, 1] * dPu[2])
                      + abs(R[0, 1] * dPv[0] + R[1, 1] * dPv[1] + R[2, 1] * dPv[2]))
                cov = _ramp(min(bx - x0, x1 - bx), wx) * _ramp(min(by - y0, y1 - by), wy)
                if cov > 0.0:
                    ax, bxs = _axis_terms(bx, sq, cols, wx)
                    ay, bys = _axis_terms(by, sq, rows, wy)
                    alb_b = white - (white - black) * 0.5 * (ax * ay + bxs * bys)
            # -- the wall
            lam_w = (wall_z - o[2]) / dz
            Pw[0], Pw[1], Pw[2] = o[0] + lam_w * dx, o[1] + lam_w * dy, o[2] + lam_w * dz
            alb_w = wall * (1.0 + 0.05 * Pw[0] - 0.03 * Pw[1])
            # -- irradiance
            val = 0.0
            for surf in range(2):
                wgt = cov if surf == 0 else 1.0 - cov
                if wgt <= 0.0:
                    continue
                P = Pb if surf == 0 else Pw
                alb = alb_b if surf == 0 else alb_w
                if lit == 0.0:
                    E = amb
                else:
                    tx, ty, tz = sx - P[0], -P[1], -P[2]  # towards S = (Sx, 0, 0)
                    d2 = tx * tx + ty * ty + tz * tz
                    if surf == 0:
                        ci = -(tx * nb[0] + ty * nb[1] + tz * nb[2]) / math.sqrt(d2)
                    else:
                        ci = -tz / math.sqrt(d2)
                    ci = min(max(ci, 0.0), 1.0)
                    alpha = tx / P[2]  # Eq. 4
                    bp = (P[1] - my) / P[2]
                    wa, wb = s_edge, l_edge
                    if surf == 0:  # widen the soft edges by the sample's footprint in α and β
                        fa = (abs(-dPu[0] * P[2] - tx * dPu[2]) + abs(-dPv[0] * P[2] - tx * dPv[2])) / (P[2] * P[2])
                        fb = (abs(dPu[1] * P[2] - (P[1] - my) * dPu[2])
                              + abs(dPv[1] * P[2] - (P[1] - my) * dPv[2])) / (P[2] * P[2])
                        wa = math.sqrt(wa * wa + fa * fa)
                        wb = math.sqrt(wb * wb + fb * fb)
                    E = s_bright * _stripe_level(alpha, phase, per, duty, wa, dark) * ci * (2.25 / d2)
                    E += ambient_in_lights * amb
                    if l_bright > 0.0:
                        E += l_bright * _ramp(0.5 * l_width - abs(bp - beta), wb)
                val += wgt * alb * E
            out[r // ss, c // ss] += val * inv
    return out


# ----------------------------------------------------------------------------------------------
# A whole capture folder's worth
# ----------------------------------------------------------------------------------------------

@dataclass
class SimCaptures:
    """Rendered captures and the truth they were rendered from."""

    captures: CaptureSet
    rig: Rig
    """The rig used to render (the truth)."""
    poses: dict[str, BoardPose] = field(default_factory=dict)
    """Board pose of every capture, keyed by ``<folder>/<name>``."""
    betas: dict[str, float] = field(default_factory=dict)
    """β of every lights frame, keyed by ``lights/<pose>/<name>``."""


def render_captures(rig: Rig, board: Board = DEFAULT_BOARD, *, n_intrinsics: int = 12,
                    n_stereo: int = 8, n_strip: int = 2, frames_per_pose: int = 3,
                    stripes: StripePattern = StripePattern(), laser: LaserLine = LaserLine(),
                    light_tilts: tuple[tuple[float, float], ...] = LIGHT_TILTS, noise_dn: float = 1.0, blur_px: float = 0.6, supersample: int = 2,
                    strip_columns_known: bool = True, seed: int = 0) -> SimCaptures:
    """Render a complete calibration capture set (see docs/calibration.md) from a known rig.

    Parameters
    ----------
    rig : Rig
        The truth.
    board : Board
    n_intrinsics : int
        Board views per camera for the intrinsics (``ir_board``, ``vis_board``).
    n_stereo : int
        Board poses seen by both cameras (``stereo``).
    n_strip : int
        Views of the board laid on the reference strip (``strip``).
    frames_per_pose : int
        Lights frames per lights pose, each with the laser at another β.
    stripes, laser : StripePattern, LaserLine
        The IR lights' appearance.
    light_tilts : tuple of (pitch_deg, yaw_deg)
        The lights poses (:func:`light_poses`); all zero gives the degenerate capture.
    noise_dn : float
        Image noise, digital numbers.
    blur_px : float
        Sigma of the lens' blur, pixels.
    supersample : int
        Anti-aliasing samples per pixel side.
    strip_columns_known : bool
        Write the rig's strip columns into the captures' settings (as a user would type them).
    seed : int
        Seed of the pose generator and the noise.
    """
    rng = np.random.default_rng(seed)
    ir, vis = rig.ir_camera, rig.vis_camera
    out = SimCaptures(captures=CaptureSet(board=board), rig=rig)
    cs = out.captures
    kw = dict(noise_dn=noise_dn, blur_px=blur_px, supersample=supersample, rng=rng)

    for k, pose in enumerate(random_poses(board, rig, n_intrinsics, rng, cameras=("ir",))):
        name = f"{k:03d}"
        cs.ir_board[name] = render_view(ir, board, pose, **kw)
        out.poses[f"ir_board/{name}"] = pose
    for k, pose in enumerate(random_poses(board, rig, n_intrinsics, rng, cameras=("vis",))):
        name = f"{k:03d}"
        cs.vis_board[name] = render_view(vis, board, pose, cam_R=vis.R, cam_t=vis.t, rgb=True, **kw)
        out.poses[f"vis_board/{name}"] = pose
    for k, pose in enumerate(random_poses(board, rig, n_stereo, rng, cameras=("ir", "vis"),
                                          max_angle_deg=30.0, fill=(0.35, 0.6))):
        name = f"{k:03d}"
        cs.stereo[name] = (render_view(ir, board, pose, **kw),
                           render_view(vis, board, pose, cam_R=vis.R, cam_t=vis.t, rgb=True, **kw))
        out.poses[f"stereo/{name}"] = pose
    for k, pose in enumerate(strip_poses(board, rig, n_strip)):
        name = f"{k:03d}"
        cs.strip[name] = render_view(ir, board, pose, **kw)
        out.poses[f"strip/{name}"] = pose
    for k, pose in enumerate(light_poses(board, rig, tilts=light_tilts)):
        pname = f"pose{k:02d}"
        lp = LightPose(board_image=render_view(ir, board, pose, **kw))
        x0, x1, y0, y1 = board.extent_m()
        top = pose.R @ np.array([(x0 + x1) / 2, y0, 0.0]) + pose.t
        bot = pose.R @ np.array([(x0 + x1) / 2, y1, 0.0]) + pose.t
        b_top = (top[1] - rig.my_m) / top[2]
        b_bot = (bot[1] - rig.my_m) / bot[2]
        for f, q in enumerate(np.linspace(0.25, 0.75, frames_per_pose) if frames_per_pose > 1 else [0.5]):
            # β through the board's middle half, a little off the even spacing
            beta = float(b_top + q * (b_bot - b_top) + rng.uniform(-0.01, 0.01) * (b_bot - b_top))
            name = f"lit_{f:03d}"
            lp.lit_images[name] = render_view(ir, board, pose,
                                              lights=(rig.sx_m, stripes, rig.my_m, laser, beta), **kw)
            out.betas[f"lights/{pname}/{name}"] = beta
        cs.lights[pname] = lp
        out.poses[f"lights/{pname}"] = pose
    if strip_columns_known:
        cs.strip_columns_px = tuple(rig.reference_strip.columns_px)
    cs.timing = rig.timing
    cs.sweep_hz = rig.laser.sweep_hz
    return out
