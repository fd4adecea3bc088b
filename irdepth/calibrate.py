"""Calibration of the rig from captures a user can make: every number in ``rig.toml``.

The method needs (METHOD.md, "The rig") the IR and VIS intrinsics, the IR→VIS rigid transform,
the stripe light's horizontal baseline Sx, the mirror axis' vertical baseline My, and the
reference strip's plane and columns. This module measures all of them from images of a planar
chessboard, in four steps that each take arrays and return a result and a report:

1. :func:`calibrate_intrinsics` — each camera from 10–20 views of the board (OpenCV's
   ``calibrateCamera``); views where the board is not found, blurred, too oblique, or with an
   outlying reprojection error are rejected with a reason.
2. :func:`calibrate_extrinsics` — the IR→VIS transform from boards seen by both cameras at once
   (``stereoCalibrate`` with the intrinsics fixed), cross-checked by a PnP pose per view.
3. :func:`calibrate_strip` — the reference strip's plane from a board laid flat on it (PnP), and
   its column range (given, or the columns the board's corners cover).
4. :func:`calibrate_baselines` — Sx and My from a board at several poses, its plane known from
   the chessboard, lit by the stripe light and the laser. Every V-plane is vertical and contains
   S, so the 3D points of one stripe edge on the board satisfy x = Sx − α·z (Eq. 3), a line with
   a common intercept Sx for all edges; every laser plane contains the mirror axis, so the laser
   line's points satisfy y = My + β·z (H-plane), with a common intercept My for all frames. One
   robust least-squares fit of "common intercept, one slope per line" gives each (see
   :func:`fit_common_intercept`). Sx is observable only where z varies along a stripe edge (a
   board pitched about the horizontal axis), My only where z varies along the laser line (a
   board yawed about the vertical axis).

:func:`calibrate_captures` runs the four on a :class:`CaptureSet`; :func:`calibrate_rig` reads a
capture folder (layout in docs/calibration.md and :func:`load_captures`) and returns the
:class:`irdepth.rig.Rig`. :func:`rig_errors` compares a calibrated rig with a known one.

Conventions are the project's: IR-camera coordinates (x right, y down, z forward, metres),
pixel centres at integer coordinates (OpenCV's), the board's plane as n·X + d = 0 with d < 0.
Pure array functions up to :func:`calibrate_captures`; only :func:`load_captures`,
:func:`save_captures` and :func:`calibrate_rig` touch files.

Not measured here: S's y and z and M's x and z (the method assumes S and the mirror axis lie in
the camera's z = 0 plane, and only uses Sx and My), the frame timing, and a "gravity" rotation for
a camera that is not level.
"""
from __future__ import annotations

import difflib
import math
import tomllib
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from scipy.ndimage import gaussian_filter1d

from irdepth.errors import InputError
from irdepth.rig import (Camera, Laser, ReferenceStrip, Rig, StripeLight, Timing, VisCamera,
                         rig_from_dict, rig_to_dict)

__all__ = [
    "Board", "LightPose", "CaptureSet", "ViewResult", "IntrinsicsReport", "ExtrinsicsReport",
    "StripReport", "BaselinesReport", "RigReport", "detect_board", "calibrate_intrinsics",
    "calibrate_extrinsics", "calibrate_strip", "calibrate_baselines", "fit_common_intercept",
    "calibrate_captures", "load_captures", "save_captures", "calibrate_rig", "rig_errors",
    "CALIB_TOML",
]

CALIB_TOML = "calib.toml"
"""Name of the capture folder's settings file (board size, optional strip columns, timing)."""


# ----------------------------------------------------------------------------------------------
# The board and the captures
# ----------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Board:
    """A planar chessboard target.

    Board coordinates: origin at the first inner corner, X along the side with ``cols`` inner
    corners, Y along the other, Z into the board (away from a camera that sees its printed
    face), metres. Inner corner (i, j) is at (i·square_m, j·square_m, 0). The square diagonally
    outside corner (0, 0) — the one spanning X, Y ∈ [−square_m, 0] — is black; with one side odd
    and the other even (9×6) that fixes the corners' order in every image.
    """

    cols: int = 9
    """Inner corners along the board's X axis."""
    rows: int = 6
    """Inner corners along the board's Y axis."""
    square_m: float = 0.04
    """Side of one square, metres."""
    border_m: float = 0.0
    """Width of the plain white margin printed around the outer squares, metres (0 if none)."""
    thickness_m: float = 0.0
    """Thickness of the board, metres: its printed face is this far in front of what it rests on."""

    def __post_init__(self) -> None:
        if not (isinstance(self.cols, int) and isinstance(self.rows, int)) or self.cols < 2 or self.rows < 2:
            raise InputError(f"board: needs at least 2×2 inner corners, got {self.cols}×{self.rows}")
        if self.cols == self.rows:
            raise InputError(f"board: {self.cols}×{self.rows} is square, so its orientation is ambiguous; "
                             "use a board with one side odd and the other even (e.g. 9×6)")
        if not self.square_m > 0:
            raise InputError(f"board: square size must be positive, got {self.square_m!r} m")
        if self.border_m < 0 or self.thickness_m < 0:
            raise InputError("board: border and thickness must not be negative")

    @property
    def pattern_size(self) -> tuple[int, int]:
        """(cols, rows), as OpenCV's chessboard functions take it."""
        return (self.cols, self.rows)

    @property
    def n_corners(self) -> int:
        return self.cols * self.rows

    @property
    def orientable(self) -> bool:
        """True if the pattern has no 180° symmetry (one side odd, the other even)."""
        return (self.cols + self.rows) % 2 == 1

    @property
    def centre_m(self) -> np.ndarray:
        """Centre of the inner-corner grid, board coordinates, shape (3,)."""
        return np.array([(self.cols - 1) * self.square_m / 2, (self.rows - 1) * self.square_m / 2, 0.0])

    def object_points(self) -> np.ndarray:
        """Inner corners in board coordinates, shape (rows·cols, 3), float64, row by row."""
        jj, ii = np.mgrid[0:self.rows, 0:self.cols]
        return np.stack([ii.ravel() * self.square_m, jj.ravel() * self.square_m,
                         np.zeros(self.n_corners)], axis=1)

    def extent_m(self, *, white_border: bool = True) -> tuple[float, float, float, float]:
        """(x0, x1, y0, y1) of the printed area in board coordinates, metres."""
        b = self.border_m if white_border else 0.0
        s = self.square_m
        return (-s - b, self.cols * s + b, -s - b, self.rows * s + b)

    def __str__(self) -> str:
        return f"{self.cols}×{self.rows} inner corners, {self.square_m * 1000:g} mm squares"


@dataclass
class LightPose:
    """One pose of the board for the stripe/laser step (:func:`calibrate_baselines`)."""

    board_image: np.ndarray
    """The board under ambient IR light, stripe light and laser off, shape (H, W)."""
    lit_images: dict = field(default_factory=dict)
    """Frames with the stripe light and the laser on, the board untouched, the laser at another
    height in each: name → (H, W) image. At least 2 (3 or more is better)."""


@dataclass
class CaptureSet:
    """Everything a calibration needs, in memory (what :func:`load_captures` reads).

    Every image dictionary maps a name (the file's stem) to an array.
    """

    board: Board
    ir_board: dict = field(default_factory=dict)
    """IR views of the board, for the IR intrinsics."""
    vis_board: dict = field(default_factory=dict)
    """VIS views of the board (RGB or gray), for the VIS intrinsics."""
    stereo: dict = field(default_factory=dict)
    """name → (IR image, VIS image) taken at the same instant; also used for the intrinsics."""
    strip: dict = field(default_factory=dict)
    """IR views of the board laid flat on the reference strip."""
    lights: dict = field(default_factory=dict)
    """name → :class:`LightPose`, the stripe/laser captures."""
    strip_columns_px: tuple[int, int] | None = None
    """The strip's first and last IR column, if the user knows them."""
    timing: Timing = field(default_factory=Timing)
    """Frame timing, copied into the rig (not measured)."""
    sweep_hz: float | None = None
    """Nominal laser sweep rate, copied into the rig (not measured)."""


# ----------------------------------------------------------------------------------------------
# Reports
# ----------------------------------------------------------------------------------------------

@dataclass
class ViewResult:
    """What happened to one image in a step."""

    name: str
    used: bool
    reason: str = ""
    """Why the view was rejected (empty if used)."""
    rms_px: float = math.nan
    """RMS reprojection error of the view's corners, pixels."""
    tilt_deg: float = math.nan
    """Angle between the board's normal and the line of sight to it, degrees."""

    def line(self) -> str:
        figs = []
        if np.isfinite(self.rms_px):
            figs.append(f"rms {self.rms_px:.3f} px")
        if np.isfinite(self.tilt_deg):
            figs.append(f"tilt {self.tilt_deg:.0f}°")
        state = "ok" if self.used else f"rejected: {self.reason}"
        return f"  {self.name}: {state}" + (f" ({', '.join(figs)})" if figs else "")


@dataclass
class IntrinsicsReport:
    camera_name: str
    views: list[ViewResult]
    rms_px: float
    """Overall RMS reprojection error of the used views, pixels."""
    camera: Camera
    std_px: tuple[float, float, float, float] = (math.nan,) * 4
    """One-sigma uncertainty of fx, fy, cx, cy from OpenCV, pixels."""

    @property
    def n_used(self) -> int:
        return sum(v.used for v in self.views)

    def lines(self) -> list[str]:
        c = self.camera
        out = [f"{self.camera_name} intrinsics: {self.n_used} of {len(self.views)} views used, "
               f"RMS reprojection {self.rms_px:.3f} px",
               f"  fx {c.fx_px:.2f} ± {self.std_px[0]:.2f}  fy {c.fy_px:.2f} ± {self.std_px[1]:.2f}  "
               f"cx {c.cx_px:.2f} ± {self.std_px[2]:.2f}  cy {c.cy_px:.2f} ± {self.std_px[3]:.2f} px",
               "  distortion k1 k2 p1 p2 k3 = " + " ".join(f"{d:.4f}" for d in c.distortion)]
        out += [v.line() for v in self.views if not v.used]
        return out


@dataclass
class ExtrinsicsReport:
    pairs: list[ViewResult]
    rms_px: float
    """RMS reprojection error of stereoCalibrate over both cameras, pixels."""
    rotation_spread_deg: float
    """Median angle between the per-pair PnP rotation and the fitted one, degrees."""
    translation_spread_m: float
    """Median distance between the per-pair PnP translation and the fitted one, metres."""
    R: np.ndarray
    t: np.ndarray

    @property
    def n_used(self) -> int:
        return sum(v.used for v in self.pairs)

    def lines(self) -> list[str]:
        ang = math.degrees(math.acos(min(1.0, max(-1.0, (np.trace(self.R) - 1) / 2))))
        out = [f"IR→VIS extrinsics: {self.n_used} of {len(self.pairs)} pairs used, RMS reprojection "
               f"{self.rms_px:.3f} px",
               f"  t = ({self.t[0]:+.4f}, {self.t[1]:+.4f}, {self.t[2]:+.4f}) m (baseline "
               f"{np.linalg.norm(self.t) * 1000:.1f} mm), rotation {ang:.3f}°",
               f"  per-pair PnP spread: rotation {self.rotation_spread_deg:.3f}°, translation "
               f"{self.translation_spread_m * 1000:.2f} mm (median)"]
        out += [v.line() for v in self.pairs if not v.used]
        return out


@dataclass
class StripReport:
    views: list[ViewResult]
    plane: tuple[float, float, float, float]
    columns_px: tuple[int, int]
    columns_source: str
    """"given" or "board" (the columns the board's corners cover)."""
    depth_m: float
    """Depth of the plane at the strip's middle column on the principal row, metres."""
    residual_mm: float
    """RMS distance of all corners (every view) to the fitted plane, millimetres."""

    def lines(self) -> list[str]:
        n = self.plane[:3]
        tilt = math.degrees(math.acos(min(1.0, abs(n[2]) / float(np.linalg.norm(n)))))
        src = "given" if self.columns_source == "given" else \
            "from the board's corners; give the strip's own columns if it is narrower than the board"
        out = [f"reference strip: {sum(v.used for v in self.views)} of {len(self.views)} views used, "
               f"corners off the plane {self.residual_mm:.2f} mm RMS",
               f"  plane n = ({n[0]:+.4f}, {n[1]:+.4f}, {n[2]:+.4f}), d = {self.plane[3]:+.4f} m "
               f"(tilt {tilt:.1f}° from fronto-parallel); depth {self.depth_m:.4f} m at the strip's centre",
               f"  columns {self.columns_px[0]}..{self.columns_px[1]} ({src})"]
        out += [v.line() for v in self.views if not v.used]
        return out


@dataclass
class PoseFigures:
    """What one lights pose contributed to :func:`calibrate_baselines`."""

    name: str
    used: bool
    reason: str = ""
    pitch_deg: float = math.nan
    """Tilt of the board about the horizontal axis (what makes Sx observable), degrees."""
    yaw_deg: float = math.nan
    """Tilt of the board about the vertical axis (what makes My observable), degrees."""
    n_edges: int = 0
    n_edge_points: int = 0
    n_laser_frames: int = 0
    n_laser_points: int = 0

    def line(self) -> str:
        if not self.used:
            return f"  {self.name}: rejected: {self.reason}"
        return (f"  {self.name}: pitch {self.pitch_deg:.0f}°, yaw {self.yaw_deg:.0f}°; "
                f"{self.n_edges} stripe edges ({self.n_edge_points} points), laser in "
                f"{self.n_laser_frames} frames ({self.n_laser_points} points)")


@dataclass
class BaselinesReport:
    poses: list[PoseFigures]
    sx_m: float
    sx_std_m: float
    """Formal one-sigma uncertainty of Sx from the fit's residuals, metres."""
    stripe_rms_mm: float
    """RMS of the inliers' x residuals to their V-planes, millimetres."""
    stripe_inliers: float
    """Fraction of stripe-edge points kept by the robust fit."""
    my_m: float
    my_std_m: float
    laser_rms_mm: float
    """RMS of the inliers' y residuals to their H-planes, millimetres."""
    laser_inliers: float

    def lines(self) -> list[str]:
        out = [f"stripe light: Sx = {self.sx_m:+.4f} ± {self.sx_std_m * 1000:.2f} mm, residual "
               f"{self.stripe_rms_mm:.2f} mm RMS, {self.stripe_inliers * 100:.0f} % inliers",
               f"mirror axis:  My = {self.my_m:+.4f} ± {self.my_std_m * 1000:.2f} mm, residual "
               f"{self.laser_rms_mm:.2f} mm RMS, {self.laser_inliers * 100:.0f} % inliers"]
        return out + [p.line() for p in self.poses]


@dataclass
class RigReport:
    ir: IntrinsicsReport
    vis: IntrinsicsReport
    extrinsics: ExtrinsicsReport
    strip: StripReport
    baselines: BaselinesReport

    def lines(self) -> list[str]:
        return (self.ir.lines() + self.vis.lines() + self.extrinsics.lines() + self.strip.lines()
                + self.baselines.lines())


# ----------------------------------------------------------------------------------------------
# Board detection
# ----------------------------------------------------------------------------------------------

def _gray8(image: np.ndarray, what: str) -> np.ndarray:
    """An image as 8-bit grayscale (RGB is converted, 16-bit is scaled to its maximum)."""
    img = np.asarray(image)
    if img.ndim == 3 and img.shape[2] in (3, 4):
        img = cv2.cvtColor(np.ascontiguousarray(img[..., :3]), cv2.COLOR_RGB2GRAY)
    if img.ndim != 2 or img.size == 0:
        raise InputError(f"{what}: expected a grayscale or RGB image, got an array of shape {img.shape}")
    if img.dtype != np.uint8:
        f = np.nan_to_num(img.astype(np.float64))
        hi = f.max()
        img = np.clip(f * (255.0 / hi) if hi > 0 else f, 0, 255).astype(np.uint8)
    return np.ascontiguousarray(img)


def _float_gray(image: np.ndarray, what: str) -> np.ndarray:
    """An image as float64 grayscale in its own units (for the radiometric lights step)."""
    img = np.asarray(image)
    if img.ndim == 3 and img.shape[2] in (3, 4):
        img = img[..., :3].astype(np.float64) @ np.array([0.299, 0.587, 0.114])
    if img.ndim != 2 or img.size == 0:
        raise InputError(f"{what}: expected a grayscale image, got an array of shape {img.shape}")
    return img.astype(np.float64)


def _canonical_order(corners: np.ndarray, gray: np.ndarray, board: Board) -> np.ndarray:
    """Reorder detected corners to :class:`Board` order: right-handed axes (the printed face seen
    from the front) and corner (0, 0) next to the black corner square."""
    g = corners.reshape(board.rows, board.cols, 2)
    ex = g[0, 1] - g[0, 0]
    ey = g[1, 0] - g[0, 0]
    if ex[0] * ey[1] - ex[1] * ey[0] < 0:  # a mirrored ordering: run X the other way
        g = g[:, ::-1]
    if board.orientable:
        def outside(gg: np.ndarray) -> float:  # brightness of the square diagonally outside (0, 0)
            p = gg[0, 0] - 0.5 * (gg[0, 1] - gg[0, 0]) - 0.5 * (gg[1, 0] - gg[0, 0])
            x = int(round(min(max(p[0], 0), gray.shape[1] - 1)))
            y = int(round(min(max(p[1], 0), gray.shape[0] - 1)))
            return float(gray[max(y - 1, 0):y + 2, max(x - 1, 0):x + 2].mean())
        half_turn = g[::-1, ::-1]
        if outside(half_turn) < outside(g):
            g = half_turn
    return np.ascontiguousarray(g.reshape(-1, 2), dtype=np.float64)


def _local_residuals(corners: np.ndarray, board: Board) -> tuple[np.ndarray, np.ndarray]:
    """Each corner's distance (px) from where its neighbours put it, and that prediction; shapes
    (N,) and (N, 2).

    The prediction is a cubic polynomial in the grid indices fitted to the other corners of the
    corner's 5×5 neighbourhood (shifted inside the grid at the edges): it follows perspective and
    lens distortion to within 0.1 px (simulated: k1 = −0.25 at 640×480), so that a corner the
    detector misplaced by a pixel or more stands out.
    """
    g = corners.reshape(board.rows, board.cols, 2)
    jj, ii = np.mgrid[0:board.rows, 0:board.cols]
    res = np.zeros(board.n_corners)
    pred = corners.copy()
    nr, nc = min(5, board.rows), min(5, board.cols)
    deg = 3 if nr * nc - 1 >= 12 else 1
    for k in range(board.n_corners):
        j, i = divmod(k, board.cols)
        j0 = min(max(j - 2, 0), board.rows - nr)
        i0 = min(max(i - 2, 0), board.cols - nc)
        sel = np.zeros((board.rows, board.cols), bool)
        sel[j0:j0 + nr, i0:i0 + nc] = True
        sel[j, i] = False
        x, y = (ii[sel] - i).astype(np.float64), (jj[sel] - j).astype(np.float64)
        A = np.stack([x ** p * y ** q for p in range(deg + 1) for q in range(deg + 1 - p)], axis=1)
        coef = np.linalg.lstsq(A, g[sel], rcond=None)[0]
        pred[k] = coef[0]  # the polynomial at the corner itself (x = y = 0)
        res[k] = float(np.linalg.norm(pred[k] - corners[k]))
    return res, pred


def detect_board(image: np.ndarray, board: Board, *, what: str = "image",
                 window_frac: float = 0.35, max_corner_error_px: float = 0.75
                 ) -> tuple[np.ndarray | None, float, str]:
    """Find the board's inner corners in one image, to sub-pixel precision.

    OpenCV's ``findChessboardCorners`` (falling back on ``findChessboardCornersSB``) finds the
    grid; ``cornerSubPix`` refines every corner with a window of ``window_frac`` of the corner
    spacing (2–7 px half-size); the corners are then put in :class:`Board` order.

    Parameters
    ----------
    image : ndarray, shape (H, W) or (H, W, 3)
        8- or 16-bit grayscale, or RGB.
    board : Board
    what : str
        Name of the image, for error messages.
    window_frac : float
        Half-size of the refinement window as a fraction of the smallest corner spacing.
    max_corner_error_px : float
        A corner further than this from where its neighbours put it (a cubic through the others
        of its 5×5 neighbourhood) is refined again from that prediction; if it still disagrees,
        the detection is refused.

    Returns
    -------
    corners : ndarray, shape (rows·cols, 2), float64, or None
        Corner positions (u, v), row by row from the corner next to the black corner square, the
        board's X axis first; None if the board was not found.
    edge_width_px : float
        Mean 10–90 % width of the board's black/white transitions (OpenCV's
        ``estimateChessboardSharpness``): about 1.5–2.5 px in focus, more when blurred; NaN if
        it cannot be measured.
    problem : str
        Empty if the board was found; else why not ("board not found", or "corners
        inconsistent …" when a corner stays off where its neighbours put it).
    """
    gray = _gray8(image, what)
    found, corners = cv2.findChessboardCorners(
        gray, board.pattern_size, flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
    if not found:
        found, corners = cv2.findChessboardCorners(gray, board.pattern_size, flags=0)
    if not found:
        found, corners = cv2.findChessboardCornersSB(
            gray, board.pattern_size, flags=cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_EXHAUSTIVE)
    if not found:
        return None, math.nan, "board not found"
    c = corners.reshape(board.rows, board.cols, 2).astype(np.float64)
    spacing = min(np.linalg.norm(np.diff(c, axis=1), axis=-1).min(),
                  np.linalg.norm(np.diff(c, axis=0), axis=-1).min())
    win = int(max(2, min(7, round(window_frac * spacing))))
    crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 100, 1e-4)
    corners = cv2.cornerSubPix(gray, np.ascontiguousarray(corners, dtype=np.float32), (win, win), (-1, -1), crit)
    corners = _canonical_order(corners.reshape(-1, 2).astype(np.float64), gray, board)
    # A corner the detector misplaced: refine it again from where its neighbours put it.
    for _ in range(board.n_corners):
        res, pred = _local_residuals(corners, board)
        k = int(np.argmax(res))
        if res[k] <= max_corner_error_px:
            break
        again = cv2.cornerSubPix(gray, pred[k].astype(np.float32).reshape(1, 1, 2), (win, win), (-1, -1), crit)
        new = again.reshape(2).astype(np.float64)
        if np.linalg.norm(new - pred[k]) > max_corner_error_px:
            return None, math.nan, (f"corners inconsistent (corner {k} is {res[k]:.1f} px off where its "
                                    "neighbours put it)")
        corners[k] = new
    try:
        width = float(cv2.estimateChessboardSharpness(
            gray, board.pattern_size, corners.astype(np.float32).reshape(-1, 1, 2))[0][0])
    except cv2.error:
        width = math.nan
    if not 0 < width < 1000:  # OpenCV returns 9999 when it cannot measure
        width = math.nan
    return corners, width, ""


def _as_named(images, what: str) -> dict:
    if isinstance(images, Mapping):
        return dict(images)
    return {f"{what}[{k}]": im for k, im in enumerate(images)}


def _pnp(board: Board, corners: np.ndarray, cam: Camera) -> tuple[np.ndarray, np.ndarray, float]:
    """Board pose (R, t) in the camera's coordinates from its corners, and the RMS error (px)."""
    obj = board.object_points()
    ok, rvec, tvec = cv2.solvePnP(obj, corners, cam.K, cam.dist, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        ok, rvec, tvec = cv2.solvePnP(obj, corners, cam.K, cam.dist, flags=cv2.SOLVEPNP_ITERATIVE)
    rvec, tvec = cv2.solvePnPRefineLM(obj, corners, cam.K, cam.dist, rvec, tvec)
    proj, _ = cv2.projectPoints(obj, rvec, tvec, cam.K, cam.dist)
    rms = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - corners) ** 2, axis=1))))
    return cv2.Rodrigues(rvec)[0], tvec.ravel(), rms


def _tilt_deg(R: np.ndarray, t: np.ndarray, board: Board) -> float:
    """Angle between the board's normal and the line of sight to its centre, degrees."""
    c = R @ board.centre_m + t
    return math.degrees(math.acos(min(1.0, abs(R[:, 2] @ c) / np.linalg.norm(c))))


# ----------------------------------------------------------------------------------------------
# 1. Intrinsics
# ----------------------------------------------------------------------------------------------

def calibrate_intrinsics(images: Mapping[str, np.ndarray] | Sequence[np.ndarray], board: Board, *,
                         camera_name: str = "camera", min_views: int = 5,
                         max_edge_width_px: float = 3.5, max_tilt_deg: float = 70.0,
                         min_spread_deg: float = 10.0, outlier_factor: float = 3.0,
                         outlier_floor_px: float = 0.25, fix_k3: bool = True,
                         zero_tangential: bool = True) -> tuple[Camera, IntrinsicsReport]:
    """A camera's intrinsics and lens distortion from views of the board.

    Parameters
    ----------
    images : mapping name → ndarray (H, W) or (H, W, 3), or a sequence of arrays
        Views of the whole board at different poses, all from the camera, all the same size.
    board : Board
    camera_name : str
        Name used in the report and in error messages ("IR", "VIS").
    min_views : int
        Fewest good views accepted; 10–20 are recommended.
    max_edge_width_px : float
        Views whose black/white transitions are wider than this (pixels, 10–90 %) are rejected
        as blurred.
    max_tilt_deg : float
        Views whose board normal is further than this from the line of sight are rejected as too
        oblique (their corners are unreliable).
    min_spread_deg : float
        At least one used view must be tilted by this much: fronto-parallel views alone cannot
        tell the focal length from the distance.
    outlier_factor, outlier_floor_px : float
        A view whose RMS reprojection error exceeds ``max(outlier_factor × median,
        outlier_floor_px)`` is rejected as an outlier (the worst one at a time, then the
        calibration is redone).
    fix_k3 : bool
        Hold k3 at 0 (recommended for ordinary lenses; free it only for wide angles and many
        views).
    zero_tangential : bool
        Hold the tangential (decentring) terms p1, p2 at 0. They are negligible in ordinary
        lenses and trade off against the principal point: freeing them on 20 views moved the
        simulated principal point by 0.4–0.8 px instead of < 0.15 px, and the IR→VIS rotation
        with it.

    Returns
    -------
    camera : irdepth.rig.Camera
    report : IntrinsicsReport
        Per-view status (with the reason of every rejection) and the overall RMS.

    Raises
    ------
    InputError
        No images, images of different sizes, the board found in fewer than ``min_views``
        sharp views, or every view nearly fronto-parallel.
    """
    named = _as_named(images, camera_name)
    if not named:
        raise InputError(f"{camera_name} intrinsics: no board images; capture 10–20 views of the board ({board})")
    shapes = {np.asarray(im).shape[:2] for im in named.values()}
    if len(shapes) > 1:
        raise InputError(f"{camera_name} intrinsics: images of different sizes {sorted(shapes)}; "
                         "all must come from the one camera at one resolution")
    h, w = shapes.pop()
    views: list[ViewResult] = []
    pts: dict[str, np.ndarray] = {}
    for name, im in named.items():
        corners, width, problem = detect_board(im, board, what=f"{camera_name} {name}")
        if corners is None:
            views.append(ViewResult(name, False, problem))
        elif np.isfinite(width) and width > max_edge_width_px:
            views.append(ViewResult(name, False, f"blurred (edges {width:.1f} px wide > {max_edge_width_px:g})"))
        else:
            views.append(ViewResult(name, True))
            pts[name] = corners
    n_found = len(pts)
    if n_found < min_views:
        raise InputError(
            f"{camera_name} intrinsics: the board ({board}) was found sharp in {n_found} of {len(named)} "
            f"images, need at least {min_views}: capture 10–20 sharp views of the whole board, tilted "
            "up to 45° in every direction and reaching into the image corners")
    by_name = {v.name: v for v in views}
    obj = board.object_points().astype(np.float32)
    flags = (cv2.CALIB_FIX_K3 if fix_k3 else 0) | (cv2.CALIB_ZERO_TANGENT_DIST if zero_tangential else 0)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-12)
    used = list(pts)
    while True:
        if len(used) < min_views:
            raise InputError(
                f"{camera_name} intrinsics: only {len(used)} views left after rejecting blurred, oblique "
                f"and outlying ones, need at least {min_views}: capture more sharp views of the board")
        try:
            rms, K, dist, rvecs, tvecs, std_in, _, per_view = cv2.calibrateCameraExtended(
                [obj] * len(used), [pts[n].astype(np.float32).reshape(-1, 1, 2) for n in used], (w, h),
                None, None, flags=flags, criteria=crit)
        except cv2.error as e:
            raise InputError(f"{camera_name} intrinsics: OpenCV's calibration failed on these views "
                             f"({str(e).strip().splitlines()[-1]}); capture views with the board tilted "
                             "20–45° in every direction") from None
        per_view = np.asarray(per_view).ravel()
        tilts = []
        for name, rv, tv, e in zip(used, rvecs, tvecs, per_view):
            R = cv2.Rodrigues(rv)[0]
            by_name[name].rms_px = float(e)
            by_name[name].tilt_deg = _tilt_deg(R, np.asarray(tv).ravel(), board)
            tilts.append(by_name[name].tilt_deg)
        oblique = [n for n in used if by_name[n].tilt_deg > max_tilt_deg]
        if oblique:
            for n in oblique:
                by_name[n].used = False
                by_name[n].reason = f"too oblique ({by_name[n].tilt_deg:.0f}° > {max_tilt_deg:g}°)"
            used = [n for n in used if n not in oblique]
            continue
        med = float(np.median(per_view))
        limit = max(outlier_factor * med, outlier_floor_px)
        worst = int(np.argmax(per_view))
        if per_view[worst] > limit:
            n = used[worst]
            by_name[n].used = False
            by_name[n].reason = (f"outlier reprojection error ({per_view[worst]:.2f} px > "
                                 f"{limit:.2f} px, median {med:.2f} px)")
            used = [m for m in used if m != n]
            continue
        break
    if max(tilts) < min_spread_deg:
        raise InputError(
            f"{camera_name} intrinsics: every view is nearly fronto-parallel (largest tilt {max(tilts):.0f}°), "
            "so the focal length is not observable: capture views with the board tilted 20–45° "
            "left, right, up and down")
    d = np.zeros(5)
    d[:min(5, dist.size)] = dist.ravel()[:5]
    cam = Camera(width_px=w, height_px=h, fx_px=float(K[0, 0]), fy_px=float(K[1, 1]),
                 cx_px=float(K[0, 2]), cy_px=float(K[1, 2]), distortion=tuple(float(x) for x in d))
    std = tuple(float(x) for x in np.asarray(std_in).ravel()[:4])
    return cam, IntrinsicsReport(camera_name, views, float(rms), cam, std)


# ----------------------------------------------------------------------------------------------
# 2. IR → VIS extrinsics
# ----------------------------------------------------------------------------------------------

def _rot_angle_deg(R: np.ndarray) -> float:
    return math.degrees(math.acos(min(1.0, max(-1.0, (np.trace(R) - 1.0) / 2.0))))


def calibrate_extrinsics(pairs: Mapping[str, tuple[np.ndarray, np.ndarray]] | Sequence[tuple[np.ndarray, np.ndarray]],
                         board: Board, ir_cam: Camera, vis_cam: Camera, *, min_pairs: int = 3,
                         outlier_factor: float = 3.0, outlier_floor_px: float = 0.25
                         ) -> tuple[np.ndarray, np.ndarray, ExtrinsicsReport]:
    """The rigid transform X_vis = R · X_ir + t from boards seen by both cameras at once.

    ``cv2.stereoCalibrate`` with both cameras' intrinsics fixed; pairs whose reprojection error
    is an outlier are dropped and the fit redone. A PnP pose of the board in each camera gives
    each pair's own transform, whose spread around the fit is reported.

    Parameters
    ----------
    pairs : mapping name → (IR image, VIS image), or a sequence of such pairs
        Images of the board taken at the same instant (the board held still).
    board : Board
        Must be orientable (one side odd, the other even), so that both cameras order its
        corners alike.
    ir_cam, vis_cam : Camera
        Calibrated intrinsics (:func:`calibrate_intrinsics`).
    min_pairs : int
        Fewest pairs with the board found in both images.
    outlier_factor, outlier_floor_px : float
        As in :func:`calibrate_intrinsics`, on each pair's RMS reprojection error.

    Returns
    -------
    R : ndarray, shape (3, 3), float64
    t : ndarray, shape (3,), float64, metres
    report : ExtrinsicsReport
    """
    if not board.orientable:
        raise InputError(f"stereo: a {board.cols}×{board.rows} board looks the same turned by 180°, so the "
                         "two cameras may order its corners differently; use one side odd and one even (e.g. 9×6)")
    named = _as_named(pairs, "stereo")
    results: list[ViewResult] = []
    data: dict[str, tuple] = {}
    for name, pair in named.items():
        if not (isinstance(pair, (tuple, list)) and len(pair) == 2):
            raise InputError(f"stereo {name}: expected an (IR image, VIS image) pair")
        ir_im, vis_im = pair
        for cam, im, which in ((ir_cam, ir_im, "IR"), (vis_cam, vis_im, "VIS")):
            if np.asarray(im).shape[:2] != cam.shape:
                raise InputError(f"stereo {name}: the {which} image is {np.asarray(im).shape[1]}×"
                                 f"{np.asarray(im).shape[0]}, the {which} camera {cam.width_px}×{cam.height_px}")
        c_ir, _, p_ir = detect_board(ir_im, board, what=f"stereo IR {name}")
        c_vis, _, p_vis = detect_board(vis_im, board, what=f"stereo VIS {name}")
        if c_ir is None or c_vis is None:
            why = "; ".join(f"{w} image: {p}" for w, c, p in (("IR", c_ir, p_ir), ("VIS", c_vis, p_vis))
                            if c is None)
            results.append(ViewResult(name, False, why))
            continue
        results.append(ViewResult(name, True))
        data[name] = (c_ir, c_vis)
    if len(data) < min_pairs:
        raise InputError(
            f"stereo: the board was found in both images of {len(data)} of {len(named)} pairs, need at "
            f"least {min_pairs}: capture 5–10 pairs with the whole board in view of both cameras at once, "
            "lit for both (a halogen lamp shows in IR and in colour)")
    by_name = {v.name: v for v in results}
    obj = board.object_points().astype(np.float32)
    used = list(data)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-12)
    while True:
        if len(used) < min_pairs:
            raise InputError(f"stereo: only {len(used)} pairs left after rejecting outliers, need at least "
                             f"{min_pairs}: capture more pairs")
        try:
            out = cv2.stereoCalibrate(
                [obj] * len(used), [data[n][0].astype(np.float32).reshape(-1, 1, 2) for n in used],
                [data[n][1].astype(np.float32).reshape(-1, 1, 2) for n in used],
                ir_cam.K, ir_cam.dist, vis_cam.K, vis_cam.dist, (ir_cam.width_px, ir_cam.height_px),
                flags=cv2.CALIB_FIX_INTRINSIC, criteria=crit)
        except cv2.error as e:
            raise InputError(f"stereo: OpenCV's stereo calibration failed ({str(e).strip().splitlines()[-1]})"
                             ) from None
        rms, R, T = float(out[0]), out[5], out[6].ravel()
        errs, rot_d, tr_d = [], [], []
        for n in used:
            c_ir, c_vis = data[n]
            R_ir, t_ir, _ = _pnp(board, c_ir, ir_cam)
            R_v, t_v, _ = _pnp(board, c_vis, vis_cam)
            # This pair's own transform, and the reprojection into VIS through the fitted one.
            R_i = R_v @ R_ir.T
            t_i = t_v - R_i @ t_ir
            rot_d.append(_rot_angle_deg(R_i @ R.T))
            tr_d.append(float(np.linalg.norm(t_i - T)))
            P = board.object_points() @ (R @ R_ir).T + (R @ t_ir + T)
            proj, _ = cv2.projectPoints(P, np.zeros(3), np.zeros(3), vis_cam.K, vis_cam.dist)
            e = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - c_vis) ** 2, axis=1))))
            errs.append(e)
            by_name[n].rms_px = e
            by_name[n].tilt_deg = _tilt_deg(R_ir, t_ir, board)
        errs_a = np.asarray(errs)
        med = float(np.median(errs_a))
        limit = max(outlier_factor * med, outlier_floor_px)
        worst = int(np.argmax(errs_a))
        if errs_a[worst] > limit:
            n = used[worst]
            by_name[n].used = False
            by_name[n].reason = f"outlier reprojection error ({errs_a[worst]:.2f} px > {limit:.2f} px)"
            used = [m for m in used if m != n]
            continue
        break
    report = ExtrinsicsReport(results, rms, float(np.median(rot_d)), float(np.median(tr_d)), R, T)
    return R, T, report


# ----------------------------------------------------------------------------------------------
# 3. The reference strip
# ----------------------------------------------------------------------------------------------

def _normalise_plane(n: np.ndarray, d: float) -> tuple[float, float, float, float]:
    """Unit normal, sign chosen so that d < 0 (the camera on the plane's negative side)."""
    s = 1.0 / np.linalg.norm(n)
    n, d = n * s, d * s
    if d > 0:
        n, d = -n, -d
    return (float(n[0]), float(n[1]), float(n[2]), float(d))


def calibrate_strip(images: Mapping[str, np.ndarray] | Sequence[np.ndarray], board: Board,
                    ir_cam: Camera, *, columns_px: tuple[int, int] | None = None,
                    column_margin_px: int = 2) -> tuple[tuple[float, float, float, float], tuple[int, int], StripReport]:
    """The reference strip's plane from the board laid flat on it, and its IR columns.

    The board's pose in each view (PnP with the calibrated IR camera) gives its corners in 3D;
    one plane is fitted to the corners of every view (so several views, e.g. the board at the
    strip's top and bottom, average out), then moved back by the board's thickness onto the
    surface it rests on.

    Parameters
    ----------
    images : mapping name → ndarray (H, W), or a sequence of arrays
        IR views of the board lying flat on the strip, whole board in view.
    board : Board
    ir_cam : Camera
    columns_px : (int, int), optional
        The strip's first and last IR column. If None, the columns the board's inner corners
        cover in every view (shrunk by ``column_margin_px``) — right only if the board is not
        wider than the strip.
    column_margin_px : int
        Columns dropped at each side of the board's span when the columns come from the board.

    Returns
    -------
    plane : (nx, ny, nz, d)
        n·X + d = 0 in IR-camera coordinates, unit normal, d < 0, metres.
    columns_px : (int, int)
    report : StripReport
    """
    named = _as_named(images, "strip")
    if not named:
        raise InputError("strip: no images; lay the board flat on the reference strip and capture it with the IR camera")
    views, pts3, spans = [], [], []
    for name, im in named.items():
        if np.asarray(im).shape[:2] != ir_cam.shape:
            raise InputError(f"strip {name}: image is {np.asarray(im).shape[1]}×{np.asarray(im).shape[0]}, "
                             f"the IR camera {ir_cam.width_px}×{ir_cam.height_px}")
        corners, _, problem = detect_board(im, board, what=f"strip {name}")
        if corners is None:
            views.append(ViewResult(name, False, problem))
            continue
        R, t, rms = _pnp(board, corners, ir_cam)
        views.append(ViewResult(name, True, rms_px=rms, tilt_deg=_tilt_deg(R, t, board)))
        pts3.append(board.object_points() @ R.T + t)
        spans.append((float(corners[:, 0].min()), float(corners[:, 0].max())))
    if not pts3:
        raise InputError(f"strip: the board ({board}) was not found in any of the {len(named)} images: lay "
                         "the board flat on the reference strip, whole board in view and sharp")
    P = np.concatenate(pts3)
    c = P.mean(axis=0)
    _, _, vt = np.linalg.svd(P - c)
    n = vt[2]
    if n[2] < 0:
        n = -n  # away from the camera
    resid = (P - c) @ n
    # The printed face is the board's thickness in front of the strip.
    d = -float(n @ c) - board.thickness_m
    plane = _normalise_plane(n, d)
    if columns_px is None:
        lo = max(s[0] for s in spans)  # the columns the inner corners span in every view
        hi = min(s[1] for s in spans)
        lo_i = max(int(math.ceil(lo)) + column_margin_px, 0)
        hi_i = min(int(math.floor(hi)) - column_margin_px, ir_cam.width_px - 1)
        if hi_i < lo_i:
            raise InputError("strip: the board covers too few columns to give the strip's columns; give them")
        columns, source = (lo_i, hi_i), "board"
    else:
        columns = (int(columns_px[0]), int(columns_px[1]))
        if not 0 <= columns[0] <= columns[1] < ir_cam.width_px:
            raise InputError(f"strip: columns {list(columns)} are not a column range inside the IR image "
                             f"(0..{ir_cam.width_px - 1})")
        source = "given"
    ray = ir_cam.pixel_to_ray(np.array([0.5 * (columns[0] + columns[1]), ir_cam.cy_px]))
    den = float(np.asarray(plane[:3]) @ ray)
    depth = -plane[3] / den if den > 0 else math.nan
    if not depth > 0:
        raise InputError(f"strip: the fitted plane is not in front of the camera at columns {list(columns)}")
    report = StripReport(views, plane, columns, source, float(depth),
                         float(np.sqrt(np.mean(resid ** 2)) * 1000))
    return plane, columns, report


# ----------------------------------------------------------------------------------------------
# 4. Sx and My
# ----------------------------------------------------------------------------------------------

def fit_common_intercept(z: np.ndarray, w: np.ndarray, group: np.ndarray, *, huber_k: float = 1.5,
                         reject_sigma: float = 4.0, iterations: int = 8,
                         min_points: int = 3) -> tuple[float, float, dict, np.ndarray, np.ndarray]:
    """Robust least squares for lines w = c + s_g·z that share one intercept c.

    With a V-plane's points (z, x) this is x = Sx − α·z (Eq. 3; c = Sx, s = −α); with an
    H-plane's points (z, y) it is y = My + β·z (c = My, s = β). For a fixed c each group's slope
    has a closed form, so c solves a one-dimensional weighted least-squares problem; weights come
    from a Huber loss on the residuals (scale: 1.4826 × their median absolute deviation), and
    points beyond ``reject_sigma`` scales are dropped.

    Parameters
    ----------
    z, w : ndarray, shape (N,), float64
        Depth and the horizontal (or vertical) coordinate of each point, metres.
    group : ndarray, shape (N,), int
        The line each point belongs to.
    huber_k, reject_sigma : float
        Huber threshold and hard-rejection threshold, in robust scales.
    iterations : int
        Reweighting iterations.
    min_points : int
        Groups with fewer inliers take no part.

    Returns
    -------
    c : float
        The common intercept, metres.
    c_std : float
        Its formal one-sigma uncertainty from the inliers' residuals, metres.
    slopes : dict group → float
    residual : ndarray, shape (N,)
        w − c − s_g·z, metres (NaN for points of dropped groups).
    inlier : ndarray of bool, shape (N,)
    """
    z = np.asarray(z, np.float64)
    w = np.asarray(w, np.float64)
    _, g = np.unique(np.asarray(group), return_inverse=True)
    G = int(g.max()) + 1 if g.size else 0
    omega = np.ones_like(z)
    inlier = np.ones(z.shape, bool)
    c = 0.0
    c_std = math.inf
    for _ in range(max(1, iterations)):
        om = omega * inlier
        cnt = np.bincount(g, weights=inlier.astype(float), minlength=G)
        om = om * (cnt[g] >= min_points)
        Szz = np.bincount(g, weights=om * z * z, minlength=G)
        Sz = np.bincount(g, weights=om * z, minlength=G)
        Szw = np.bincount(g, weights=om * z * w, minlength=G)
        ok = Szz > 0
        with np.errstate(divide="ignore", invalid="ignore"):
            pz = np.where(ok, Sz / Szz, 0.0)[g]
            pw = np.where(ok, Szw / Szz, 0.0)[g]
        # residual r = b − c·a with a = 1 − z·Sz/Szz, b = w − z·Szw/Szz (per group)
        a = 1.0 - z * pz
        b = w - z * pw
        den = float(np.sum(om * a * a))
        if not den > 0:
            return math.nan, math.inf, {}, np.full_like(z, np.nan), np.zeros(z.shape, bool)
        c = float(np.sum(om * a * b) / den)
        r = b - c * a
        use = om > 0
        scale = 1.4826 * float(np.median(np.abs(r[use]))) if use.any() else 0.0
        scale = max(scale, 1e-9)
        inlier = np.abs(r) <= reject_sigma * scale
        omega = np.minimum(1.0, huber_k * scale / np.maximum(np.abs(r), 1e-15))
        dof = max(int(use.sum()) - int((cnt >= min_points).sum()) - 1, 1)
        sigma2 = float(np.sum(om * r * r) / dof)
        c_std = math.sqrt(sigma2 / den)
    slopes = {}
    with np.errstate(divide="ignore", invalid="ignore"):
        sl = (Szw - c * Sz) / Szz
    keys = np.unique(np.asarray(group))
    residual = np.full_like(z, np.nan)
    keep = ok[g]
    residual[keep] = (w - c - sl[g] * z)[keep]
    for k in range(G):
        if ok[k]:
            slopes[keys[k].item() if hasattr(keys[k], "item") else keys[k]] = float(sl[k])
    return c, c_std, slopes, residual, inlier & keep


def _region_mask(board: Board, R: np.ndarray, t: np.ndarray, cam: Camera, margin_m: float,
                 erode_px: int) -> np.ndarray:
    """The board's printed area (less margin_m) as a uint8 mask of the camera's image."""
    x0, x1, y0, y1 = board.extent_m()
    x0, x1, y0, y1 = x0 + margin_m, x1 - margin_m, y0 + margin_m, y1 - margin_m
    s = np.linspace(0.0, 1.0, 33)[:-1, None]
    corners = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
    outline = np.concatenate([corners[i] + s * (corners[(i + 1) % 4] - corners[i]) for i in range(4)])
    pts = np.concatenate([outline, np.zeros((len(outline), 1))], axis=1)
    uv, _ = cv2.projectPoints(pts, cv2.Rodrigues(R)[0], t, cam.K, cam.dist)
    mask = np.zeros(cam.shape, np.uint8)
    cv2.fillPoly(mask, [np.round(uv.reshape(-1, 2) * 16).astype(np.int32)], 1, lineType=cv2.LINE_8, shift=4)
    if erode_px > 0:
        mask = cv2.erode(mask, np.ones((2 * erode_px + 1, 2 * erode_px + 1), np.uint8))
    return mask.astype(bool)


def _on_plane(cam: Camera, uv: np.ndarray, n: np.ndarray, d: float) -> np.ndarray:
    """3D points (N, 3) where the pixels' rays meet the plane n·X + d = 0."""
    rays = cam.pixel_to_ray(uv)
    lam = -d / (rays @ n)
    return rays * lam[:, None]


def _stripe_edge_points(ratio: np.ndarray, region: np.ndarray, *, smooth_px: float,
                        threshold: float, min_segment_px: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sub-pixel stripe edges in a stripe image normalised by the board's albedo.

    Returns (u, v, segment) of every edge point: u sub-pixel, v the row, segment an id shared by
    the points of one connected edge of one polarity.
    """
    Rs = gaussian_filter1d(ratio, smooth_px, axis=0) if smooth_px > 0 else ratio
    gx = np.zeros_like(Rs)
    gy = np.zeros_like(Rs)
    gx[:, 1:-1] = 0.5 * (Rs[:, 2:] - Rs[:, :-2])
    gy[1:-1, :] = 0.5 * (Rs[2:, :] - Rs[:-2, :])
    inner = cv2.erode(region.astype(np.uint8), np.ones((1, 9), np.uint8)).astype(bool)
    ag = np.abs(gx)
    if not inner.any():
        return np.zeros(0), np.zeros(0), np.zeros(0, int)
    thr = threshold * float(np.percentile(ag[inner], 99))
    # Non-maximum suppression along the row; keep edges closer to vertical than to horizontal.
    nms = np.zeros_like(inner)
    nms[:, 1:-1] = (ag[:, 1:-1] >= ag[:, :-2]) & (ag[:, 1:-1] > ag[:, 2:])
    cand = inner & nms & (ag > thr) & (ag > np.abs(gy))
    vv, uu = np.nonzero(cand)
    if vv.size == 0:
        return np.zeros(0), np.zeros(0), np.zeros(0, int)
    sgn = np.sign(gx[vv, uu])
    # Mid-level crossing on the (unsmoothed along x) profile, within ±3 px.
    offs = np.arange(-3, 4)
    win = Rs[vv[:, None], uu[:, None] + offs[None, :]] * sgn[:, None]  # rising in every row
    lo = win[:, :4].min(axis=1)
    hi = win[:, 3:].max(axis=1)
    mid = 0.5 * (lo + hi)
    u_sub = np.full(vv.shape, np.nan)
    for k in (-1, 0, -2, 1):  # pairs (k, k+1) nearest the gradient peak first
        a = win[:, k + 3]
        b = win[:, k + 4]
        hit = np.isnan(u_sub) & (a <= mid) & (b > mid)
        u_sub[hit] = uu[hit] + k + (mid[hit] - a[hit]) / (b[hit] - a[hit])
    good = np.isfinite(u_sub) & (hi - lo > 0)
    # Connected edges of one polarity.
    seg = np.full(vv.shape, -1)
    next_id = 0
    for pol in (1.0, -1.0):
        m = np.zeros(ratio.shape, np.uint8)
        sel = good & (sgn == pol)
        m[vv[sel], uu[sel]] = 1
        n_lab, lab = cv2.connectedComponents(m, connectivity=8)
        ids = lab[vv[sel], uu[sel]]
        counts = np.bincount(ids, minlength=n_lab)
        ok = counts[ids] >= min_segment_px
        seg_sel = np.where(ok, ids + next_id, -1)
        seg[np.nonzero(sel)[0]] = seg_sel
        next_id += n_lab
    keep = seg >= 0
    return u_sub[keep], vv[keep].astype(np.float64), seg[keep]


def _laser_points(laser: np.ndarray, region: np.ndarray, *, threshold: float, min_snr: float,
                  smooth_px: float = 1.0, max_jump_px: float = 1.5,
                  run_px: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """Sub-pixel centre (u, v) of the laser band in each column of a laser-only image.

    The peak row per column is found on a vertically smoothed copy; its centre is the centroid
    of the unsmoothed profile above 10 % of the peak, over the band's extent (where it exceeds
    30 % of the peak) plus a pixel each side. Dropped: columns whose band runs off the board,
    and columns whose centre jumps by more than ``max_jump_px`` from the median of the
    ``run_px`` detected columns on each side (noise peaks in the dark squares).
    """
    H, W = laser.shape
    Ls = gaussian_filter1d(laser, smooth_px, axis=0) if smooth_px > 0 else laser
    L = np.where(region, Ls, -np.inf)
    v0 = np.argmax(L, axis=0)
    cols = np.arange(W)
    peak = L[v0, cols]
    has = np.isfinite(peak)
    if not has.any():
        return np.zeros(0), np.zeros(0)
    noise = 1.4826 * float(np.median(np.abs(Ls[region] - np.median(Ls[region]))))
    ref = float(np.percentile(peak[has], 90))
    ok = has & (peak >= threshold * ref) & (peak > min_snr * max(noise, 1e-12))
    us, vs = [], []
    for u in np.nonzero(ok)[0]:
        p = laser[:, u]
        half = 0.3 * peak[u]
        a = b = v0[u]
        while a > 0 and p[a - 1] > half:
            a -= 1
        while b < H - 1 and p[b + 1] > half:
            b += 1
        a, b = a - 1, b + 1
        if a < 0 or b >= H or not region[a:b + 1, u].all():
            continue  # the band runs off the board in this column
        wgt = np.maximum(p[a:b + 1] - 0.1 * peak[u], 0.0)
        if wgt.sum() <= 0:
            continue
        us.append(float(u))
        vs.append(float(np.sum(np.arange(a, b + 1) * wgt) / wgt.sum()))
    u_a, v_a = np.asarray(us), np.asarray(vs)
    if u_a.size > 2 * run_px:
        # Continuity: the band is a smooth curve across columns.
        pad = np.pad(v_a, run_px, mode="edge")
        win = np.lib.stride_tricks.sliding_window_view(pad, 2 * run_px + 1)
        keep = np.abs(v_a - np.median(win, axis=1)) <= max_jump_px
        u_a, v_a = u_a[keep], v_a[keep]
    return u_a, v_a


def calibrate_baselines(poses: Mapping[str, LightPose] | Sequence[LightPose], board: Board,
                        ir_cam: Camera, *, min_poses: int = 2, min_tilt_deg: float = 10.0,
                        margin_m: float = 0.006, edge_threshold: float = 0.25,
                        min_segment_px: int = 8, laser_threshold: float = 0.35,
                        laser_min_snr: float = 6.0, albedo_floor: float = 0.03
                        ) -> tuple[float, float, BaselinesReport]:
    """Sx (the stripe light's baseline) and My (the mirror axis' height) from lit boards.

    Per pose: the board's plane from the chessboard in ``board_image`` (PnP); the lit frames'
    per-pixel median (minimum for two frames) is the stripes without the laser, and each frame
    minus it is its laser line alone; both are divided by the board image, which cancels the
    board's black and white squares. Stripe edges (gradient maxima along rows, refined to the
    crossing of the mid-level between the neighbouring dark and bright stripe) are linked into
    connected edges of one polarity; the laser's centre is found per column. Every point is
    back-projected onto the board's plane. Then :func:`fit_common_intercept` fits
    x = Sx − α_e·z over all stripe edges e and y = My + β_f·z over all laser frames f.

    Parameters
    ----------
    poses : mapping name → LightPose, or a sequence
        The board at two or more poses, each both pitched (tilted about the horizontal axis,
        which shows Sx) and yawed (tilted about the vertical axis, which shows My), 20–40°.
    board : Board
        ``border_m`` widens the measured area to the board's white margin.
    ir_cam : Camera
        Calibrated IR camera.
    min_poses : int
        Poses with a tilt of at least ``min_tilt_deg`` needed for each of Sx and My.
    min_tilt_deg : float
        Pitch (for Sx) or yaw (for My) below which a pose does not count.
    margin_m : float
        Band along the board's outline that is ignored, metres.
    edge_threshold : float
        Stripe-edge gradient threshold, a fraction of the 99th percentile on the board.
    min_segment_px : int
        Shortest stripe edge kept, in rows.
    laser_threshold : float
        Laser peak threshold, a fraction of the frame's 90th-percentile column peak.
    laser_min_snr : float
        Laser peak threshold in units of the image noise.
    albedo_floor : float
        Floor of the board image in the normalisation, a fraction of its 95th percentile.

    Returns
    -------
    sx_m : float
    my_m : float
    report : BaselinesReport

    Raises
    ------
    InputError
        A pose without lit frames; the board not found in any pose; Sx or My unobservable
        (fewer than ``min_poses`` poses pitched, or yawed, by ``min_tilt_deg``).
    """
    named = _as_named(poses, "lights")
    if not named:
        raise InputError("lights: no poses; capture the board at 4–6 poses with the stripe light and laser on")
    figs: list[PoseFigures] = []
    st_z, st_x, st_g = [], [], []
    la_z, la_y, la_g = [], [], []
    pitch_ok = yaw_ok = 0
    best_pitch = best_yaw = 0.0
    for pname, lp in named.items():
        if not isinstance(lp, LightPose):
            raise InputError(f"lights {pname}: expected a LightPose")
        if len(lp.lit_images) < 2:
            raise InputError(f"lights {pname}: needs at least 2 lit frames (stripe light and laser on, the "
                             f"laser at different heights), found {len(lp.lit_images)}")
        bimg = _float_gray(lp.board_image, f"lights {pname} board")
        if bimg.shape != ir_cam.shape:
            raise InputError(f"lights {pname}: board image is {bimg.shape[1]}×{bimg.shape[0]}, the IR camera "
                             f"{ir_cam.width_px}×{ir_cam.height_px}")
        corners, _, problem = detect_board(lp.board_image, board, what=f"lights {pname} board")
        if corners is None:
            figs.append(PoseFigures(pname, False, f"board image: {problem}"))
            continue
        R, t, _ = _pnp(board, corners, ir_cam)
        n = R[:, 2]
        d = -float(n @ t)
        pitch = math.degrees(math.atan2(abs(n[1]), abs(n[2])))
        yaw = math.degrees(math.atan2(abs(n[0]), abs(n[2])))
        region = _region_mask(board, R, t, ir_cam, margin_m, 1)
        lit = []
        for fname, im in lp.lit_images.items():
            f = _float_gray(im, f"lights {pname} {fname}")
            if f.shape != bimg.shape:
                raise InputError(f"lights {pname} {fname}: size differs from the board image")
            lit.append(f)
        stack = np.stack(lit)
        stripes = np.median(stack, axis=0) if len(lit) >= 3 else stack.min(axis=0)
        white = float(np.percentile(bimg[region], 95)) if region.any() else 0.0
        if not white > 0:
            figs.append(PoseFigures(pname, False, "the board image is black"))
            continue
        denom = np.maximum(bimg, albedo_floor * white)
        # Stripe edges.
        u, v, seg = _stripe_edge_points(stripes / denom, region, smooth_px=1.0,
                                        threshold=edge_threshold, min_segment_px=min_segment_px)
        fig = PoseFigures(pname, True, pitch_deg=pitch, yaw_deg=yaw)
        if u.size:
            P = _on_plane(ir_cam, np.stack([u, v], 1), n, d)
            st_z.append(P[:, 2])
            st_x.append(P[:, 0])
            st_g.append(np.array([f"{pname}/{s}" for s in seg]))
            fig.n_edges = int(np.unique(seg).size)
            fig.n_edge_points = int(u.size)
        # Laser lines.
        for fname, f in zip(lp.lit_images, lit):
            lu, lv = _laser_points((f - stripes) / denom, region, threshold=laser_threshold,
                                   min_snr=laser_min_snr)
            if lu.size >= 5:
                P = _on_plane(ir_cam, np.stack([lu, lv], 1), n, d)
                la_z.append(P[:, 2])
                la_y.append(P[:, 1])
                la_g.append(np.full(lu.size, f"{pname}/{fname}"))
                fig.n_laser_frames += 1
                fig.n_laser_points += int(lu.size)
        if fig.n_edges and pitch >= min_tilt_deg:
            pitch_ok += 1
        if fig.n_laser_frames and yaw >= min_tilt_deg:
            yaw_ok += 1
        if fig.n_edges:
            best_pitch = max(best_pitch, pitch)
        if fig.n_laser_frames:
            best_yaw = max(best_yaw, yaw)
        figs.append(fig)
    used = [f for f in figs if f.used]
    if not used:
        raise InputError(f"lights: the board ({board}) was not found in the board image of any of the "
                         f"{len(named)} poses: capture each pose's board image with the room's IR light on "
                         "and the stripe light off")
    if not st_z:
        raise InputError("lights: no stripe edges found on the board in any pose: check that the stripe "
                         "light is on in the lit frames and the board is not moved between its frames")
    if not la_z:
        raise InputError("lights: no laser line found on the board in any pose: check that the laser is on "
                         "and moves between a pose's lit frames")
    if pitch_ok < min_poses:
        raise InputError(
            f"lights: Sx is unobservable: {pitch_ok} poses show stripes on a board pitched by {min_tilt_deg:g}° "
            f"or more (largest {best_pitch:.0f}°), need {min_poses}: capture poses with the board tilted "
            "20–40° back or forward about the horizontal axis")
    if yaw_ok < min_poses:
        raise InputError(
            f"lights: My is unobservable: {yaw_ok} poses show the laser on a board yawed by {min_tilt_deg:g}° "
            f"or more (largest {best_yaw:.0f}°), need {min_poses}: capture poses with the board turned "
            "20–40° left or right about the vertical axis")
    # x = Sx − α·z over all stripe edges; y = My + β·z over all laser frames.
    sx, sx_std, _, r_s, in_s = fit_common_intercept(np.concatenate(st_z), np.concatenate(st_x),
                                                    np.concatenate(st_g))
    my, my_std, _, r_l, in_l = fit_common_intercept(np.concatenate(la_z), np.concatenate(la_y),
                                                    np.concatenate(la_g))
    if not (np.isfinite(sx) and np.isfinite(my)):
        raise InputError("lights: the baseline fit failed (no depth variation along the lines): capture "
                         "poses with the board both pitched and yawed 20–40°")
    rep = BaselinesReport(figs, sx, sx_std, float(np.sqrt(np.mean(r_s[in_s] ** 2)) * 1000),
                          float(in_s.mean()), my, my_std, float(np.sqrt(np.mean(r_l[in_l] ** 2)) * 1000),
                          float(in_l.mean()))
    return sx, my, rep


# ----------------------------------------------------------------------------------------------
# The whole rig
# ----------------------------------------------------------------------------------------------

def calibrate_captures(cs: CaptureSet, *, log: Callable[[str], None] | None = None,
                       use_stereo_for_intrinsics: bool = True) -> tuple[Rig, RigReport]:
    """Calibrate every number of the rig from a capture set.

    Parameters
    ----------
    cs : CaptureSet
    log : callable, optional
        Called with each line of each step's report as soon as the step is done.
    use_stereo_for_intrinsics : bool
        Add the stereo pairs' images to each camera's intrinsics views.

    Returns
    -------
    rig : irdepth.rig.Rig
        Validated as :func:`irdepth.rig.load_rig` would validate it.
    report : RigReport
    """
    say = log or (lambda s: None)
    b = cs.board
    ir_views = dict(cs.ir_board)
    vis_views = dict(cs.vis_board)
    if use_stereo_for_intrinsics:
        ir_views.update({f"stereo/{k}": p[0] for k, p in cs.stereo.items()})
        vis_views.update({f"stereo/{k}": p[1] for k, p in cs.stereo.items()})
    ir_cam, ir_rep = calibrate_intrinsics(ir_views, b, camera_name="IR")
    for s in ir_rep.lines():
        say(s)
    vis_cam, vis_rep = calibrate_intrinsics(vis_views, b, camera_name="VIS")
    for s in vis_rep.lines():
        say(s)
    R, t, ext_rep = calibrate_extrinsics(cs.stereo, b, ir_cam, vis_cam)
    for s in ext_rep.lines():
        say(s)
    plane, cols, strip_rep = calibrate_strip(cs.strip, b, ir_cam, columns_px=cs.strip_columns_px)
    for s in strip_rep.lines():
        say(s)
    sx, my, base_rep = calibrate_baselines(cs.lights, b, ir_cam)
    for s in base_rep.lines():
        say(s)
    vis = VisCamera(width_px=vis_cam.width_px, height_px=vis_cam.height_px, fx_px=vis_cam.fx_px,
                    fy_px=vis_cam.fy_px, cx_px=vis_cam.cx_px, cy_px=vis_cam.cy_px,
                    distortion=vis_cam.distortion,
                    rotation=tuple(tuple(float(x) for x in row) for row in R),
                    translation_m=tuple(float(x) for x in t))
    rig = Rig(ir_camera=ir_cam, vis_camera=vis, stripe_light=StripeLight((float(sx), 0.0, 0.0)),
              laser=Laser((0.0, float(my), 0.0), sweep_hz=cs.sweep_hz),
              reference_strip=ReferenceStrip(columns_px=cols, plane=plane), timing=cs.timing)
    rig = rig_from_dict(rig_to_dict(rig), "calibrated rig")  # the checks load_rig makes
    return rig, RigReport(ir_rep, vis_rep, ext_rep, strip_rep, base_rep)


# ----------------------------------------------------------------------------------------------
# The capture folder
# ----------------------------------------------------------------------------------------------

_IMAGE_EXT = (".png", ".tif", ".tiff", ".bmp", ".jpg", ".jpeg")


def _read_image(path: Path) -> np.ndarray:
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise InputError(f"{path}: cannot read the image")
    if img.ndim == 3:
        code = cv2.COLOR_BGRA2RGB if img.shape[2] == 4 else cv2.COLOR_BGR2RGB
        img = cv2.cvtColor(img, code)
    return img


def _images_in(folder: Path) -> dict:
    if not folder.is_dir():
        return {}
    return {p.stem: _read_image(p) for p in sorted(folder.iterdir())
            if p.suffix.lower() in _IMAGE_EXT and p.is_file()}


def _calib_dir(capture_dir: Path) -> Path:
    d = Path(capture_dir)
    if (d / "calib").is_dir():
        return d / "calib"
    return d


def _read_settings(path: Path) -> dict:
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return {}
    except OSError as e:
        raise InputError(f"{path}: cannot read ({e.strerror})") from None
    except UnicodeDecodeError as e:
        raise InputError(f"{path}: not a text file (byte {e.start} is not UTF-8)") from None
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"{path}: not valid TOML ({e})") from None


def _board_from_settings(data: dict, path: Path) -> Board:
    b = data.get("board")
    if not isinstance(b, dict):
        raise InputError(f"{path}: [board]: missing table (inner_corners = [9, 6], square_mm = 40)")
    ic = b.get("inner_corners")
    if not (isinstance(ic, list) and len(ic) == 2 and all(isinstance(x, int) and not isinstance(x, bool) for x in ic)):
        raise InputError(f"{path}: [board] inner_corners: expected two integers like [9, 6], got {ic!r}")
    sq = b.get("square_mm")
    if isinstance(sq, bool) or not isinstance(sq, (int, float)) or not sq > 0:
        raise InputError(f"{path}: [board] square_mm: expected a positive number, got {sq!r}")
    extra = {}
    for key in ("border_mm", "thickness_mm"):
        v = b.get(key, 0.0)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or v < 0:
            raise InputError(f"{path}: [board] {key}: expected a non-negative number, got {v!r}")
        extra[key.replace("_mm", "_m")] = float(v) / 1000.0
    known = ("inner_corners", "square_mm", "border_mm", "thickness_mm")
    for key in b:
        if key not in known:  # a misspelt optional key would silently read as 0
            close = difflib.get_close_matches(key, known, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            warnings.warn(f"{path}: [board] {key}: unknown key, ignored{hint}", stacklevel=2)
    return Board(cols=ic[0], rows=ic[1], square_m=float(sq) / 1000.0, **extra)


def load_captures(capture_dir: str | Path, *, board: Board | None = None,
                  strip_columns_px: tuple[int, int] | None = None) -> CaptureSet:
    """Read a capture folder (``DIR/calib/`` or ``DIR`` itself).

    Layout::

        calib.toml              [board] inner_corners = [9, 6], square_mm = 40,
                                        border_mm = 0, thickness_mm = 0   (the last two optional)
                                [reference_strip] columns_px = [8, 40]    (optional)
                                [timing] ir_fps_hz, vis_every, vis_offset (optional, copied)
                                [laser] sweep_hz                          (optional, copied)
        ir_board/*.png          IR views of the board (intrinsics)
        vis_board/*.png         VIS views of the board (intrinsics)
        stereo/ir/NAME.png      IR and VIS views taken at the same instant, paired by NAME
        stereo/vis/NAME.png
        strip/*.png             IR views of the board laid flat on the reference strip
        lights/POSE/board.png   IR view of the board, room IR light on, stripe light and laser off
        lights/POSE/*.png       (any other name) the same pose, stripe light and laser on

    ``board`` and ``strip_columns_px`` override the settings file.
    """
    root = _calib_dir(Path(capture_dir))
    if not root.is_dir():
        raise InputError(f"{capture_dir}: not a folder")
    settings_path = root / CALIB_TOML
    data = _read_settings(settings_path)
    if board is None:
        if not data:
            raise InputError(f"{settings_path}: file not found (it gives the board: [board] inner_corners = "
                             "[9, 6], square_mm = 40; or pass the board on the command line)")
        board = _board_from_settings(data, settings_path)
    cs = CaptureSet(board=board)
    cs.ir_board = _images_in(root / "ir_board")
    cs.vis_board = _images_in(root / "vis_board")
    ir_st = _images_in(root / "stereo" / "ir")
    vis_st = _images_in(root / "stereo" / "vis")
    unpaired = sorted(set(ir_st) ^ set(vis_st))
    if unpaired:
        raise InputError(f"{root / 'stereo'}: {unpaired[0]} has no partner in the other camera's folder "
                         "(stereo/ir and stereo/vis must hold the same names)")
    cs.stereo = {k: (ir_st[k], vis_st[k]) for k in sorted(ir_st)}
    cs.strip = _images_in(root / "strip")
    lights = root / "lights"
    if lights.is_dir():
        for pose_dir in sorted(p for p in lights.iterdir() if p.is_dir()):
            imgs = _images_in(pose_dir)
            if "board" not in imgs:
                raise InputError(f"{pose_dir}: no board.png (the board with the stripe light and laser off)")
            cs.lights[pose_dir.name] = LightPose(board_image=imgs.pop("board"), lit_images=imgs)
    strip = data.get("reference_strip", {})
    if strip_columns_px is None and isinstance(strip, dict) and "columns_px" in strip:
        cp = strip["columns_px"]
        if not (isinstance(cp, list) and len(cp) == 2 and all(isinstance(x, int) for x in cp)):
            raise InputError(f"{settings_path}: [reference_strip] columns_px: expected two integers, got {cp!r}")
        strip_columns_px = (cp[0], cp[1])
    cs.strip_columns_px = strip_columns_px
    tm = data.get("timing", {})
    if tm:
        try:
            cs.timing = Timing(ir_fps_hz=float(tm.get("ir_fps_hz", 30.0)), vis_every=int(tm.get("vis_every", 3)),
                               vis_offset=int(tm.get("vis_offset", 0)))
        except (TypeError, ValueError):
            raise InputError(f"{settings_path}: [timing]: expected numbers ir_fps_hz, vis_every, vis_offset") from None
    sw = data.get("laser", {}).get("sweep_hz") if isinstance(data.get("laser"), dict) else None
    if sw is not None:
        if isinstance(sw, bool) or not isinstance(sw, (int, float)) or not sw > 0:
            raise InputError(f"{settings_path}: [laser] sweep_hz: expected a positive number, got {sw!r}")
        cs.sweep_hz = float(sw)
    return cs


def save_captures(capture_dir: str | Path, cs: CaptureSet) -> Path:
    """Write a capture set in the layout :func:`load_captures` reads; returns the calib folder."""
    root = Path(capture_dir) / "calib"

    def put(path: Path, img: np.ndarray) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        a = np.asarray(img)
        if a.ndim == 3:
            a = cv2.cvtColor(a, cv2.COLOR_RGB2BGR)
        if not cv2.imwrite(str(path), a):
            raise InputError(f"{path}: cannot write the image")

    root.mkdir(parents=True, exist_ok=True)
    b = cs.board
    lines = ["[board]", f"inner_corners = [{b.cols}, {b.rows}]", f"square_mm = {b.square_m * 1000:g}",
             f"border_mm = {b.border_m * 1000:g}", f"thickness_mm = {b.thickness_m * 1000:g}"]
    if cs.strip_columns_px is not None:
        lines += ["", "[reference_strip]", f"columns_px = [{cs.strip_columns_px[0]}, {cs.strip_columns_px[1]}]"]
    lines += ["", "[timing]", f"ir_fps_hz = {cs.timing.ir_fps_hz!r}", f"vis_every = {cs.timing.vis_every}",
              f"vis_offset = {cs.timing.vis_offset}"]
    if cs.sweep_hz is not None:
        lines += ["", "[laser]", f"sweep_hz = {cs.sweep_hz!r}"]
    (root / CALIB_TOML).write_text("\n".join(lines) + "\n", encoding="utf-8")
    for k, im in cs.ir_board.items():
        put(root / "ir_board" / f"{k}.png", im)
    for k, im in cs.vis_board.items():
        put(root / "vis_board" / f"{k}.png", im)
    for k, (a, v) in cs.stereo.items():
        put(root / "stereo" / "ir" / f"{k}.png", a)
        put(root / "stereo" / "vis" / f"{k}.png", v)
    for k, im in cs.strip.items():
        put(root / "strip" / f"{k}.png", im)
    for k, lp in cs.lights.items():
        put(root / "lights" / k / "board.png", lp.board_image)
        for f, im in lp.lit_images.items():
            put(root / "lights" / k / f"{f}.png", im)
    return root


def calibrate_rig(capture_dir: str | Path, *, board: Board | None = None,
                  strip_columns_px: tuple[int, int] | None = None,
                  log: Callable[[str], None] | None = None) -> tuple[Rig, RigReport]:
    """Read a capture folder (:func:`load_captures`) and calibrate the rig
    (:func:`calibrate_captures`)."""
    cs = load_captures(capture_dir, board=board, strip_columns_px=strip_columns_px)
    return calibrate_captures(cs, log=log)


# ----------------------------------------------------------------------------------------------
# Comparison with a known rig
# ----------------------------------------------------------------------------------------------

def rig_errors(rig: Rig, truth: Rig) -> dict[str, float]:
    """How far a calibrated rig is from a known one (e.g. the simulator's).

    Returns
    -------
    dict
        ``ir_fx_rel``, ``ir_fy_rel``, ``vis_fx_rel``, ``vis_fy_rel`` (relative focal-length
        errors), ``ir_cx_px``, ``ir_cy_px``, ``vis_cx_px``, ``vis_cy_px`` (principal point, px),
        ``ir_ray_px``, ``vis_ray_px`` (largest distance, in pixels, between where the two models
        send one 3D direction, over a 9×9 grid of the image — it folds in the distortion),
        ``rotation_deg``, ``translation_m`` (IR→VIS), ``sx_m``, ``my_m`` (signed errors),
        ``strip_depth_m`` (largest depth difference of the two strip planes along the true rays
        of the true strip columns, every row).

    Notes
    -----
    These are the calibration's own errors. How they grow into depth errors of a reconstruction
    (Eq. 5–6 and the H-plane, with β from the strip) is measured by reconstructing a simulated
    recording with the calibrated rig once the pipeline exists (docs/calibration.md, "Next").
    """
    out: dict[str, float] = {}
    for key, a, b in (("ir", rig.ir_camera, truth.ir_camera), ("vis", rig.vis_camera, truth.vis_camera)):
        out[f"{key}_fx_rel"] = a.fx_px / b.fx_px - 1.0
        out[f"{key}_fy_rel"] = a.fy_px / b.fy_px - 1.0
        out[f"{key}_cx_px"] = a.cx_px - b.cx_px
        out[f"{key}_cy_px"] = a.cy_px - b.cy_px
        gu, gv = np.meshgrid(np.linspace(0, b.width_px - 1, 9), np.linspace(0, b.height_px - 1, 9))
        rays = b.pixel_to_ray(np.stack([gu.ravel(), gv.ravel()], 1))
        out[f"{key}_ray_px"] = float(np.max(np.linalg.norm(a.project(rays) - b.project(rays), axis=1)))
    out["rotation_deg"] = _rot_angle_deg(rig.vis_camera.R @ truth.vis_camera.R.T)
    out["translation_m"] = float(np.linalg.norm(rig.vis_camera.t - truth.vis_camera.t))
    out["sx_m"] = rig.sx_m - truth.sx_m
    out["my_m"] = rig.my_m - truth.my_m
    cam = truth.ir_camera
    c0, c1 = truth.reference_strip.columns_px
    uu, vv = np.meshgrid(np.arange(c0, c1 + 1, dtype=np.float64), np.arange(cam.height_px, dtype=np.float64))
    rays = cam.pixel_to_ray(np.stack([uu.ravel(), vv.ravel()], 1))
    z_true = truth.reference_strip.depth_m(rays)
    z_cal = rig.reference_strip.depth_m(rays)
    out["strip_depth_m"] = float(np.nanmax(np.abs(z_cal - z_true)))
    return out
