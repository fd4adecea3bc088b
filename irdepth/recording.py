"""Reading and writing recordings: the folder layout of RECORDING.md.

A recording is a folder ``REC/`` with ``rig.toml``, the IR frames (``ir/000000.png`` … or one
video file ``ir.mp4`` / ``ir.avi`` / ``ir.mkv``), the VIS frames (``vis/`` or ``vis.*``), the
background frames of the empty scene (``background/ir/*.png``, ``background/vis/*.png``) and,
for simulated captures, the ground truth under ``gt/``. docs/format.md is the full statement.

This module and the CLI are the only places that touch the disk. :class:`Recording` opens and
checks a recording cheaply (PNG headers only, no decoding) and then streams its frames;
:class:`RecordingWriter` writes one, atomically: into ``REC.partial`` first, renamed to ``REC``
only on a clean close.

Colour images are RGB in memory (OpenCV's BGR order stays inside this module). Depth PNGs hold
millimetres (scale 1000, 0 = no surface); in memory depth is float metres.
"""
from __future__ import annotations

import csv
import io
import math
import os
import re
import shutil
import struct
import warnings
from pathlib import Path
from typing import Iterable, Iterator

import cv2
import numpy as np

from irdepth.errors import InputError
from irdepth.rig import Rig, load_rig, save_rig

__all__ = ["Recording", "RecordingWriter", "VIDEO_SUFFIXES", "VPLANE_DTYPE", "RecordingWarning",
           "WHITE_LEVELS"]

VIDEO_SUFFIXES = (".mp4", ".avi", ".mkv")
"""File suffixes accepted for ``ir.*`` / ``vis.*`` video files, in order of preference."""

VPLANE_DTYPE = np.dtype([("edge", np.int64), ("polarity", np.int8), ("alpha", np.float64)])
"""Row type of :meth:`Recording.gt_vplanes`: edge index, polarity (+1 / −1), α (unitless)."""

GT_PARTS = ("ir_depth", "ir_mask", "vis_depth", "vis_mask", "hplane", "vplanes")
"""The parts of ``gt/`` that the contract names; any of them may be absent."""

_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_PNG_COLOUR = {0: "gray", 2: "RGB", 3: "palette", 4: "gray+alpha", 6: "RGBA"}
_NUMBERED = re.compile(r"^(\d+)\.png$", re.IGNORECASE)

WHITE_LEVELS = (255, 1023, 4095, 16383, 65535)
"""White levels a 16-bit IR PNG's samples may stop at: cameras of 8, 10, 12, 14 or 16 bits that
store their samples in the low bits of a 16-bit PNG (see :attr:`Recording.ir_white_level`)."""


class RecordingWarning(UserWarning):
    """Something odd about a recording that the reader can work around (it says how)."""


# ----------------------------------------------------------------------------------------------
# PNG helpers
# ----------------------------------------------------------------------------------------------

def _png_header(path: Path) -> tuple[int, int, int, int]:
    """Check a PNG file cheaply and return (width, height, bit depth, colour type).

    Reads the first 33 bytes (signature and IHDR chunk) and the last 64 bytes (the IEND chunk
    must be there: a file cut short loses it). Nothing is decoded.
    """
    try:
        size = path.stat().st_size
        if size == 0:
            raise InputError(f"{path}: empty file (0 bytes)")
        with open(path, "rb") as f:
            head = f.read(33)
            f.seek(max(0, size - 64))
            tail = f.read()
    except OSError as e:
        raise InputError(f"{path}: cannot read ({e.strerror})") from None
    if head[:8] != _PNG_SIGNATURE:
        raise InputError(f"{path}: not a PNG file (no PNG signature)")
    if len(head) < 33 or head[12:16] != b"IHDR":
        raise InputError(f"{path}: corrupt PNG (no IHDR header)")
    width, height, bit_depth, colour = struct.unpack(">IIBB", head[16:26])
    if b"IEND" not in tail:
        raise InputError(f"{path}: truncated PNG (no IEND chunk at the end of its {size} bytes)")
    return int(width), int(height), int(bit_depth), int(colour)


def _decode_png(path: Path) -> np.ndarray:
    """Decode a PNG as stored (IMREAD_UNCHANGED), BGR order for colour; InputError if corrupt."""
    try:
        buf = np.fromfile(path, dtype=np.uint8)
    except OSError as e:
        raise InputError(f"{path}: cannot read ({e.strerror})") from None
    img = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED) if buf.size else None
    if img is None or img.size == 0:
        raise InputError(f"{path}: corrupt or unreadable PNG (decoding failed)")
    return img


def _to_gray(img: np.ndarray) -> np.ndarray:
    if img.ndim == 2:
        return img
    if img.shape[2] == 4:
        return cv2.cvtColor(img, cv2.COLOR_BGRA2GRAY)
    if img.shape[2] == 3:
        return cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    return img[..., 0]


def _to_rgb(img: np.ndarray) -> np.ndarray:
    if img.ndim == 2:
        return cv2.cvtColor(img, cv2.COLOR_GRAY2RGB)
    if img.shape[2] == 4:
        return cv2.cvtColor(img, cv2.COLOR_BGRA2RGB)
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as f:
        f.write(data)
    os.replace(tmp, path)


def _fmt_shape(shape: tuple[int, int]) -> str:
    return f"{shape[1]}×{shape[0]}"


def _numbered_pngs(folder: Path, what: str) -> tuple[list[Path], list[str]]:
    """The files ``folder/N.png`` as a gap-free list indexed by N; other PNGs are reported.

    Frames numbered from another start than 0 without a gap (``000001.png`` …, as ffmpeg
    writes them) are taken in order, with a note. Returns the list and the warnings to give.
    Raises InputError on a gap (naming the first missing file) or a duplicate number.
    """
    found: dict[int, Path] = {}
    others: list[str] = []
    for p in folder.iterdir():
        if p.name.startswith("."):
            continue  # hidden files, including our own temporary ones
        m = _NUMBERED.match(p.name)
        if m is None:
            if p.suffix.lower() == ".png":
                others.append(p.name)
            continue
        i = int(m.group(1))
        if i in found:
            raise InputError(f"{folder}: {found[i].name} and {p.name} both claim {what} frame {i}")
        found[i] = p
    notes = []
    if others:
        notes.append(f"{folder}: {len(others)} PNG file(s) not named by a frame number "
                     f"(e.g. {sorted(others)[0]}) ignored")
    if not found:
        return [], notes
    lo = min(found)
    if lo > 0 and len(found) == max(found) - lo + 1:
        # Numbered from 1 (as ffmpeg's image2 muxer writes them) or another start, without gaps:
        # frame k is the k-th file.
        notes.append(f"{folder}: {what} frames numbered from {lo} ({found[lo].name}), not 0; "
                     f"{found[lo].name} is read as frame 0")
        found = {i - lo: p for i, p in found.items()}
    n = max(found) + 1
    if len(found) != n:
        first = next(i for i in range(n) if i not in found)
        raise InputError(f"{folder / f'{first:06d}.png'}: missing {what} frame {first} "
                         f"(frames must be numbered from 0 without gaps; {len(found)} found, "
                         f"highest {n - 1})")
    return [found[i] for i in range(n)], notes


def _sort_key(p: Path):
    m = _NUMBERED.match(p.name)
    return (0, int(m.group(1)), p.name) if m else (1, 0, p.name)


# ----------------------------------------------------------------------------------------------
# Frame sources: a PNG folder or a video file
# ----------------------------------------------------------------------------------------------

class _PngSource:
    """Frames ``folder/000000.png`` …, checked at open by their headers."""

    kind = "png"

    def __init__(self, folder: Path, files: list[Path], *, gray: bool, shape: tuple[int, int],
                 camera: str, what: str, allowed_depths: tuple[int, ...], notes: list[str]):
        self.folder, self.files, self.gray, self.shape = folder, files, gray, shape
        self.what = what
        self.white_level: int | None = None  # 16-bit gray only: stored level that maps to 65535
        self._clipped_warned = False
        first: tuple[int, Path] | None = None
        colours: dict[int, Path] = {}
        for p in files:
            w, h, bd, ct = _png_header(p)
            if (h, w) != shape:
                raise InputError(f"{p}: {what} frame is {w}×{h} but the rig's {camera} is "
                                 f"{_fmt_shape(shape)}")
            if bd not in allowed_depths:
                raise InputError(f"{p}: {what} frame has {bd}-bit samples "
                                 f"(allowed: {', '.join(f'{d}-bit' for d in allowed_depths)})")
            if first is None:
                first = (bd, p)
            elif bd != first[0]:
                raise InputError(f"{p}: {what} frame is {bd}-bit but {first[1].name} is "
                                 f"{first[0]}-bit (all frames of a folder must share one bit depth)")
            colours.setdefault(ct, p)
        self.bit_depth = first[0] if first else 8
        want = {0} if gray else {2, 6}
        odd = sorted(set(colours) - want)
        if odd:
            conv = "converted to gray" if gray else "converted to RGB"
            notes.append(f"{folder}: {what} frames stored as "
                         f"{'/'.join(_PNG_COLOUR.get(c, str(c)) for c in odd)}, {conv} "
                         f"(first: {colours[odd[0]].name})")
        if not gray and self.bit_depth == 16:
            notes.append(f"{folder}: {what} frames are 16-bit, converted to 8-bit")

    def __len__(self) -> int:
        return len(self.files)

    @property
    def name(self) -> str:
        return self.folder.name + "/"

    def read_stored(self, i: int) -> np.ndarray:
        """Frame ``i`` as stored (gray or RGB, its own bit depth), before any rescaling."""
        p = self.files[i]
        img = _decode_png(p)
        img = _to_gray(img) if self.gray else _to_rgb(img)
        if img.shape[:2] != self.shape:
            raise InputError(f"{p}: decoded {self.what} frame is {_fmt_shape(img.shape[:2])}, "
                             f"expected {_fmt_shape(self.shape)}")
        return img

    def read(self, i: int) -> np.ndarray:
        img = self.read_stored(i)
        if img.dtype == np.uint16 and not self.gray:
            return ((img.astype(np.uint32) + 128) // 257).astype(np.uint8)
        if self.white_level is not None and img.dtype == np.uint16 and self.white_level < 65535:
            wl = self.white_level
            if not self._clipped_warned and int(img.max()) > wl:
                self._clipped_warned = True
                warnings.warn(f"{self.files[i]}: {self.what} samples up to {int(img.max())} exceed "
                              f"the white level {wl} found at open; clipped to it (open with "
                              f"ir_white_level=65535 to keep the stored values)",
                              RecordingWarning, stacklevel=3)
            v = np.minimum(img, wl).astype(np.uint32)
            return ((v * 65535 + wl // 2) // wl).astype(np.uint16)
        return img

    def iterate(self, start: int, stop: int) -> Iterator[tuple[int, np.ndarray]]:
        for i in range(start, stop):
            yield i, self.read(i)

    def close(self) -> None:
        pass


class _VideoSource:
    """Frames of one video file, read with cv2.VideoCapture: sequential reads, seeks otherwise."""

    kind = "video"
    bit_depth = 8

    def __init__(self, path: Path, *, gray: bool, shape: tuple[int, int], camera: str,
                 what: str, fps_hz: float | None, notes: list[str]):
        self.path, self.gray, self.shape, self.what = path, gray, shape, what
        if path.stat().st_size == 0:
            raise InputError(f"{path}: empty file (0 bytes)")
        cap = cv2.VideoCapture(str(path))
        if not cap.isOpened():
            raise InputError(f"{path}: cannot open as a video (unknown or corrupt container/codec)")
        w = int(round(cap.get(cv2.CAP_PROP_FRAME_WIDTH)))
        h = int(round(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)))
        if (h, w) != shape:
            cap.release()
            raise InputError(f"{path}: {what} video is {w}×{h} but the rig's {camera} is "
                             f"{_fmt_shape(shape)}")
        n = int(round(cap.get(cv2.CAP_PROP_FRAME_COUNT)))
        if n <= 0 or path.suffix.lower() == ".mkv":
            # Matroska (and streams without a frame count) only estimate it: count by demuxing.
            cap.release()
            cap = cv2.VideoCapture(str(path))
            n = 0
            while cap.grab():
                n += 1
            cap.release()
            cap = cv2.VideoCapture(str(path))
        if n <= 0:
            cap.release()
            raise InputError(f"{path}: video holds no frames")
        vfps = cap.get(cv2.CAP_PROP_FPS)
        if fps_hz and vfps and vfps > 0 and abs(vfps - fps_hz) > 0.01 * fps_hz:
            notes.append(f"{path}: video says {vfps:g} fps; the rig's timing is used "
                         f"(ir_fps_hz = {fps_hz:g})")
        self.n = n
        self._cap = cap
        self._next = 0  # index of the frame the next cap.read() returns

    def __len__(self) -> int:
        return self.n

    @property
    def name(self) -> str:
        return self.path.name

    def _convert(self, frame: np.ndarray, i: int) -> np.ndarray:
        img = _to_gray(frame) if self.gray else _to_rgb(frame)
        if img.shape[:2] != self.shape:
            raise InputError(f"{self.path}: {self.what} frame {i} decodes as "
                             f"{_fmt_shape(img.shape[:2])}, expected {_fmt_shape(self.shape)}")
        return img

    def _seek(self, i: int) -> None:
        if i == self._next:
            return
        if self._cap is None:
            self._cap = cv2.VideoCapture(str(self.path))
        self._cap.set(cv2.CAP_PROP_POS_FRAMES, i)
        if int(round(self._cap.get(cv2.CAP_PROP_POS_FRAMES))) != i:
            # The backend could not seek exactly: reopen and skip forward frame by frame.
            self._cap.release()
            self._cap = cv2.VideoCapture(str(self.path))
            for j in range(i):
                if not self._cap.grab():
                    raise InputError(f"{self.path}: {self.what} frame {j} cannot be decoded "
                                     f"(the video ends early or is corrupt)")
        self._next = i

    def read(self, i: int) -> np.ndarray:
        if self._cap is None:
            self._cap = cv2.VideoCapture(str(self.path))
            self._next = 0
        self._seek(i)
        ok, frame = self._cap.read()
        if not ok or frame is None:
            self._next = -1  # position unknown now
            raise InputError(f"{self.path}: {self.what} frame {i} cannot be decoded "
                             f"(the video ends early or is corrupt)")
        self._next = i + 1
        return self._convert(frame, i)

    def iterate(self, start: int, stop: int) -> Iterator[tuple[int, np.ndarray]]:
        for i in range(start, stop):
            yield i, self.read(i)

    def close(self) -> None:
        if self._cap is not None:
            self._cap.release()
            self._cap = None
        self._next = -1


# ----------------------------------------------------------------------------------------------
# Reader
# ----------------------------------------------------------------------------------------------

class Recording:
    """An opened and checked recording folder (RECORDING.md, docs/format.md).

    Opening reads ``rig.toml`` and the PNG headers (signature, size, bit depth, end chunk) of
    every frame, and the small ground-truth CSV files; frames are decoded only when asked for,
    so a recording of any length opens quickly and is streamed frame by frame.

    Parameters
    ----------
    path : str or Path
        The recording folder.
    rig : Rig, optional
        A rig to use instead of ``path/rig.toml`` (e.g. one calibrated later). Frame sizes are
        checked against it.
    ir_white_level : int, optional
        The stored value of a white 16-bit IR sample. None (default) finds it: a camera of 10,
        12 or 14 bits often stores its samples in the low bits of a 16-bit PNG, so the level is
        the smallest of :data:`WHITE_LEVELS` (1023, 4095, 16383, 65535 …) at or above the
        largest sample of the background frames and of IR frames 0, n/2 and n − 1 (those few
        frames are decoded at open; a note says when the level is below 65535). Pass 65535 to
        take the samples as they are. Ignored for 8-bit IR.

    Attributes
    ----------
    path : Path
    rig : Rig
    n_ir : int
        Number of IR frames.
    n_vis : int
        Number of VIS frames used: ``rig.timing.vis_count(n_ir)``, or fewer if the recording
        holds fewer (with a warning).
    has_gt : bool
        Whether a ``gt/`` folder is present; ``gt_parts`` says which parts it holds.
    gt_parts : tuple of str
        Present parts among ``ir_depth, ir_mask, vis_depth, vis_mask, hplane, vplanes``.
    notes : list of str
        The warnings given at open (each also issued as a :class:`RecordingWarning`).
    ir_white_level : int or None
        16-bit IR only: the stored level read as white; :meth:`ir_frame` and
        :meth:`background_ir` scale samples by 65535 / level (and clip above it, with a
        warning), so a 12-bit camera's frames reach the same 8-bit-scale levels as an 8-bit
        camera's. None for 8-bit IR.

    Raises
    ------
    InputError
        With one line naming the file and the problem: no or invalid ``rig.toml`` (a
        ``RigError``), no IR frames, a gap in the numbering, an empty / non-PNG / truncated
        frame, a frame whose size differs from the rig's, no VIS frames, no background frames,
        or ground truth whose frame counts do not match.
    """

    def __init__(self, path: str | Path, *, rig: Rig | None = None,
                 ir_white_level: int | None = None):
        self.path = Path(path)
        if not self.path.exists():
            raise InputError(f"{self.path}: no such recording folder")
        if not self.path.is_dir():
            raise InputError(f"{self.path}: not a folder (a recording is a folder with rig.toml)")
        if self.path.name.endswith(".partial") and (self.path / "rig.toml").is_file():
            raise InputError(f"{self.path}: an unfinished recording (a writer keeps the .partial "
                             f"name until it closes cleanly); rename it to use what it holds")
        self.notes: list[str] = []
        if rig is not None and not isinstance(rig, Rig):
            raise InputError(f"{self.path}: rig must be a Rig (load_rig(path) reads a rig.toml), "
                             f"got {type(rig).__name__}")
        self.rig = rig if rig is not None else load_rig(self.path / "rig.toml")
        self._ir = self._vis = None
        if ir_white_level is not None and (isinstance(ir_white_level, bool) or not isinstance(
                ir_white_level, (int, np.integer)) or not 1 <= ir_white_level <= 65535):
            raise InputError(f"{self.path}: ir_white_level must be an integer in 1..65535, "
                             f"got {ir_white_level!r}")
        try:
            self._open(ir_white_level)
        except BaseException:
            self.close()  # do not keep a video file open behind an error
            raise
        for msg in self.notes:
            warnings.warn(msg, RecordingWarning, stacklevel=2)

    # -- opening ------------------------------------------------------------------------------
    def _open(self, ir_white_level: int | None) -> None:
        ir_cam, vis_cam = self.rig.ir_camera, self.rig.vis_camera
        timing = self.rig.timing

        # Frames
        self._ir = self._open_source("ir", gray=True, shape=ir_cam.shape, camera="ir_camera",
                                     allowed_depths=(8, 16))
        if self._ir is None:
            raise InputError(f"{self.path}: no IR frames (expected ir/000000.png … or "
                             f"{' / '.join('ir' + s for s in VIDEO_SUFFIXES)})")
        self.n_ir = len(self._ir)
        self._vis = self._open_source("vis", gray=False, shape=vis_cam.shape,
                                      camera="vis_camera", allowed_depths=(8, 16))
        if self._vis is None:
            raise InputError(f"{self.path}: no VIS frames (expected vis/000000.png … or "
                             f"{' / '.join('vis' + s for s in VIDEO_SUFFIXES)})")
        self.n_vis_stored = len(self._vis)
        want = timing.vis_count(self.n_ir)
        vis_name = self.path / self._vis.name
        if self.n_vis_stored > want:
            self._note(f"{vis_name}: {self.n_vis_stored} VIS frames but {self.n_ir} IR frames "
                       f"with vis_every={timing.vis_every}, vis_offset={timing.vis_offset} pair "
                       f"with {want}; the last {self.n_vis_stored - want} are ignored")
            self.n_vis = want
        elif self.n_vis_stored < want:
            self._note(f"{vis_name}: {self.n_vis_stored} VIS frames but {self.n_ir} IR frames "
                       f"with vis_every={timing.vis_every}, vis_offset={timing.vis_offset} need "
                       f"{want}; IR frames after {timing.ir_frame_of_vis(self.n_vis_stored - 1)} "
                       f"have no VIS frame")
            self.n_vis = self.n_vis_stored
        else:
            self.n_vis = want
        if self.n_vis < 1:
            raise InputError(f"{vis_name}: no VIS frame pairs with the {self.n_ir} IR frames "
                             f"(timing.vis_offset = {timing.vis_offset})")

        # Background
        self._bg: dict[str, _PngSource] = {}
        for sub, shape, camera in (("ir", ir_cam.shape, "ir_camera"),
                                   ("vis", vis_cam.shape, "vis_camera")):
            folder = self.path / "background" / sub
            files = sorted(folder.glob("*.png"), key=_sort_key) if folder.is_dir() else []
            files = [p for p in files if not p.name.startswith(".")]
            if not files:
                raise InputError(f"{folder}: no background frames (need at least one PNG of the "
                                 f"empty scene)")
            src = _PngSource(folder, files, gray=(sub == "ir"), shape=shape, camera=camera,
                             what=f"background {sub.upper()}",
                             allowed_depths=(8, 16), notes=self.notes)
            self._bg[sub] = src
        self._set_white_level(ir_white_level)

        # Ground truth
        self.has_gt = (self.path / "gt").is_dir()
        self._gt_src: dict[str, _PngSource] = {}
        self._hplane: np.ndarray | None = None
        self._hplane_rows = 0
        self._vplanes: np.ndarray | None = None
        if self.has_gt:
            self._open_gt()
        self.gt_parts = tuple(p for p in GT_PARTS
                              if p in self._gt_src
                              or (p == "hplane" and self._hplane is not None)
                              or (p == "vplanes" and self._vplanes is not None))

    def _note(self, msg: str) -> None:
        self.notes.append(msg)

    def _set_white_level(self, given: int | None) -> None:
        """Find the white level of 16-bit IR PNGs (see :attr:`ir_white_level`)."""
        srcs = [s for s in (self._ir, self._bg["ir"]) if isinstance(s, _PngSource)
                and s.bit_depth == 16]
        self.ir_white_level = None
        if not srcs:
            return
        if given is None:
            n = len(self._ir)
            sampled = sorted({0, n // 2, n - 1})
            peak = 0
            for s in srcs:
                idx = range(len(s)) if s is self._bg["ir"] else sampled
                for i in idx:
                    peak = max(peak, int(s.read_stored(i).max()))
            level = next(w for w in WHITE_LEVELS if peak <= w)
            if level < 65535:
                bits = level.bit_length()
                self._note(f"{srcs[0].folder}: 16-bit IR samples stop at {peak} (background and "
                           f"frame(s) {', '.join(map(str, sampled))}): read as a {bits}-bit camera's, "
                           f"scaled by 65535/{level}")
        else:
            level = int(given)
        self.ir_white_level = level
        for s in srcs:
            s.white_level = level

    def _open_source(self, name: str, *, gray: bool, shape: tuple[int, int], camera: str,
                     allowed_depths: tuple[int, ...]):
        folder = self.path / name
        videos = [self.path / (name + s) for s in VIDEO_SUFFIXES if (self.path / (name + s)).is_file()]
        files: list[Path] = []
        if folder.is_dir():
            files, notes = _numbered_pngs(folder, name.upper())
            self.notes.extend(notes)
        what = name.upper()
        if files:
            if videos:
                self._note(f"{self.path}: both {name}/ and {videos[0].name}; reading {name}/")
            return _PngSource(folder, files, gray=gray, shape=shape, camera=camera, what=what,
                              allowed_depths=allowed_depths, notes=self.notes)
        if videos:
            if len(videos) > 1:
                self._note(f"{self.path}: several {name} videos; reading {videos[0].name}")
            return _VideoSource(videos[0], gray=gray, shape=shape, camera=camera, what=what,
                                fps_hz=self.rig.timing.ir_fps_hz if name == "ir" else None,
                                notes=self.notes)
        return None

    def _open_gt(self) -> None:
        gt = self.path / "gt"
        ir_shape, vis_shape = self.rig.ir_camera.shape, self.rig.vis_camera.shape
        for part, shape, camera, n, depth in (
                ("ir_depth", ir_shape, "ir_camera", self.n_ir, 16),
                ("ir_mask", ir_shape, "ir_camera", self.n_ir, 8),
                ("vis_depth", vis_shape, "vis_camera", self.n_vis_stored, 16),
                ("vis_mask", vis_shape, "vis_camera", self.n_vis_stored, 8)):
            folder = gt / part
            if not folder.is_dir():
                continue
            files, notes = _numbered_pngs(folder, f"gt {part}")
            self.notes.extend(notes)
            frames = "IR" if part.startswith("ir") else "VIS"
            if len(files) != n:
                raise InputError(f"{folder}: {len(files)} frames but the recording has {n} "
                                 f"{frames} frames (ground truth needs one per frame)")
            self._gt_src[part] = _PngSource(folder, files, gray=True, shape=shape, camera=camera,
                                            what=f"gt {part}", allowed_depths=(depth,),
                                            notes=self.notes)
        hp = gt / "hplane.csv"
        if hp.is_file():
            rows = _read_csv(hp, ("ir_frame", "beta"))
            beta = np.full(self.n_ir, np.nan)
            seen: set[int] = set()
            for line, r in rows:
                i = _csv_int(hp, line, "ir_frame", r["ir_frame"])
                if not 0 <= i < self.n_ir:
                    raise InputError(f"{hp}: line {line}: ir_frame {i} is outside the recording's "
                                     f"IR frames 0..{self.n_ir - 1}")
                if i in seen:
                    raise InputError(f"{hp}: line {line}: a second row for ir_frame {i}")
                seen.add(i)
                b = _csv_float(hp, line, "beta", r["beta"])
                if math.isinf(b):
                    raise InputError(f"{hp}: line {line}: beta must be finite (or nan: unknown), "
                                     f"got {r['beta']!r}")
                beta[i] = b
            missing = self.n_ir - len(seen)
            unknown = len(seen) - int(np.isfinite(beta).sum())  # rows that say nan
            if missing or unknown:
                what = " and ".join(s for s in (f"no row for {missing}" if missing else "",
                                                f"a nan β for {unknown}" if unknown else "") if s)
                self._note(f"{hp}: {what} of the {self.n_ir} IR frames; their β is NaN")
            self._hplane, self._hplane_rows = beta, len(seen)
        vp = gt / "vplanes.csv"
        if vp.is_file():
            rows = _read_csv(vp, ("edge", "polarity", "alpha"))
            if not rows:
                raise InputError(f"{vp}: no rows under its header (the stripe light casts at "
                                 f"least one plane; remove the file if the truth is not known)")
            out = np.zeros(len(rows), VPLANE_DTYPE)
            for k, (line, r) in enumerate(rows):
                pol = _csv_int(vp, line, "polarity", r["polarity"])
                if pol not in (1, -1):
                    raise InputError(f"{vp}: line {line}: polarity must be +1 or -1, got {pol}")
                a = _csv_float(vp, line, "alpha", r["alpha"])
                if not math.isfinite(a):
                    raise InputError(f"{vp}: line {line}: alpha must be a finite number, "
                                     f"got {r['alpha']!r}")
                out[k] = (_csv_int(vp, line, "edge", r["edge"]), pol, a)
            self._vplanes = out

    # -- frames -------------------------------------------------------------------------------
    def _check_index(self, i: int, n: int, what: str) -> int:
        i = int(i)
        if not 0 <= i < n:
            raise IndexError(f"{what} frame {i} out of range 0..{n - 1}")
        return i

    def ir_frame(self, i: int) -> np.ndarray:
        """IR frame ``i``, shape (H, W), uint8 or uint16 (see ``ir_bit_depth``; 16-bit samples
        scaled to the full range by :attr:`ir_white_level`)."""
        return self._ir.read(self._check_index(i, self.n_ir, "IR"))

    def vis_frame(self, k: int) -> np.ndarray:
        """VIS frame ``k``, shape (H, W, 3), uint8, RGB order (16-bit PNGs are rounded to 8 bits)."""
        return self._vis.read(self._check_index(k, self.n_vis, "VIS"))

    def iter_ir(self, start: int = 0, stop: int | None = None) -> Iterator[tuple[int, np.ndarray]]:
        """Yield ``(i, frame)`` for IR frames ``start ≤ i < stop``, one decoded at a time."""
        start, stop, _ = slice(start, stop).indices(self.n_ir)
        return self._ir.iterate(start, stop)

    def iter_vis(self, start: int = 0, stop: int | None = None) -> Iterator[tuple[int, np.ndarray]]:
        """Yield ``(k, rgb)`` for VIS frames ``start ≤ k < stop``, one decoded at a time."""
        start, stop, _ = slice(start, stop).indices(self.n_vis)
        return self._vis.iterate(start, stop)

    @property
    def ir_bit_depth(self) -> int:
        """Bits per IR sample as stored: 8 or 16 (videos are 8)."""
        return self._ir.bit_depth

    @property
    def storage(self) -> dict[str, str]:
        """How the frames are stored: ``{"ir": "png" | "video", "vis": ...}``."""
        return {"ir": self._ir.kind, "vis": self._vis.kind}

    def background_ir(self) -> np.ndarray:
        """The background IR frames, shape (B, H, W), dtype as stored (16-bit scaled as :meth:`ir_frame`)."""
        src = self._bg["ir"]
        return np.stack([src.read(b) for b in range(len(src))])

    def background_vis(self) -> np.ndarray:
        """The background VIS frames, shape (B, H, W, 3), uint8 RGB."""
        src = self._bg["vis"]
        return np.stack([src.read(b) for b in range(len(src))])

    @property
    def n_background(self) -> dict[str, int]:
        return {k: len(v) for k, v in self._bg.items()}

    # -- pairing ------------------------------------------------------------------------------
    def vis_frame_of_ir(self, i: int) -> int | None:
        """The VIS frame exposed with IR frame ``i``, or None (none exposed, or not stored)."""
        self._check_index(i, self.n_ir, "IR")
        k = self.rig.timing.vis_frame_of_ir(int(i))
        return k if k is not None and k < self.n_vis else None

    def ir_frame_of_vis(self, k: int) -> int:
        """The IR frame exposed with VIS frame ``k``."""
        return self.rig.timing.ir_frame_of_vis(self._check_index(k, self.n_vis, "VIS"))

    # -- ground truth -------------------------------------------------------------------------
    def _gt(self, part: str) -> _PngSource:
        src = self._gt_src.get(part)
        if src is None:
            raise InputError(f"{self.path / 'gt' / part}: this recording has no ground truth "
                             f"{part}")
        return src

    def gt_ir_depth_m(self, i: int) -> np.ndarray:
        """True depth z of IR frame ``i`` along the IR camera's axis, (H, W) float64 metres, 0 = none."""
        mm = self._gt("ir_depth").read(self._check_index(i, self.n_ir, "IR"))
        return mm.astype(np.float64) / 1000.0

    def gt_ir_mask(self, i: int) -> np.ndarray:
        """Moving-foreground mask of IR frame ``i``, (H, W) bool."""
        return self._gt("ir_mask").read(self._check_index(i, self.n_ir, "IR")) > 127

    def gt_vis_depth_m(self, k: int) -> np.ndarray:
        """True depth z of VIS frame ``k`` along the VIS camera's axis, (H, W) float64 metres, 0 = none."""
        mm = self._gt("vis_depth").read(self._check_index(k, self.n_vis_stored, "VIS"))
        return mm.astype(np.float64) / 1000.0

    def gt_vis_mask(self, k: int) -> np.ndarray:
        """Moving-foreground mask of VIS frame ``k``, (H, W) bool."""
        return self._gt("vis_mask").read(self._check_index(k, self.n_vis_stored, "VIS")) > 127

    def gt_extra_mask(self, part: str, index: int, *, required: bool = True) -> np.ndarray | None:
        """One of the simulator's truth masks beyond the contract, (H, W) bool.

        ``gt/ir_laser`` (pixels lit by the laser band) and ``gt/ir_stripe_lit`` (pixels that
        see the stripe light) of IR frame ``index``, ``gt/vis_shadow`` (static pixels in the
        subject's cast shadow) of VIS frame ``index``; PNG, non-zero = true.

        Raises
        ------
        InputError
            An unknown part, an index out of range, a mask of the wrong size, or (when
            ``required``) a missing or unreadable file; not required, a missing file gives None.
        """
        parts = {"ir_laser": (self.n_ir, "IR", self.rig.ir_camera.shape),
                 "ir_stripe_lit": (self.n_ir, "IR", self.rig.ir_camera.shape),
                 "vis_shadow": (self.n_vis_stored, "VIS", self.rig.vis_camera.shape)}
        if part not in parts:
            raise InputError(f"gt_extra_mask: unknown part {part!r}; known: {', '.join(parts)}")
        n, what, shape = parts[part]
        i = self._check_index(index, n, what)
        p = self.path / "gt" / part / f"{i:06d}.png"
        if not p.is_file():
            if not required:
                return None
            raise InputError(f"{p}: missing (the simulator's extra truth is needed)")
        _png_header(p)  # empty, not a PNG or cut short: say so rather than skip the mask
        img = _to_gray(_decode_png(p))
        if img.shape != shape:
            raise InputError(f"{p}: mask is {img.shape[1]}×{img.shape[0]}, the {what} camera is "
                             f"{shape[1]}×{shape[0]}")
        return img > 0

    def gt_hplane(self) -> np.ndarray:
        """True β of every IR frame's H-plane (y − My = β·z), shape (n_ir,), float64; NaN if no row."""
        if self._hplane is None:
            raise InputError(f"{self.path / 'gt' / 'hplane.csv'}: this recording has no ground "
                             f"truth H-planes")
        return self._hplane.copy()

    def gt_vplanes(self) -> np.ndarray:
        """Every V-plane the stripe light casts: structured array of :data:`VPLANE_DTYPE`.

        Fields ``edge`` (int64), ``polarity`` (int8, +1 dark→bright / −1 bright→dark read left
        to right) and ``alpha`` (float64, the plane x = Sx − α·z of Eq. 1–3), shape (P,).
        """
        if self._vplanes is None:
            raise InputError(f"{self.path / 'gt' / 'vplanes.csv'}: this recording has no ground "
                             f"truth V-planes")
        return self._vplanes.copy()

    # -- summary ------------------------------------------------------------------------------
    def describe(self) -> dict:
        """A JSON-ready summary: frames, sizes, storage, rig, background and ground truth."""
        rig, t = self.rig, self.rig.timing
        ir_cam, vis_cam = rig.ir_camera, rig.vis_camera
        strip = rig.reference_strip
        c0, c1 = strip.columns_px
        ray = ir_cam.pixel_to_ray(np.array([0.5 * (c0 + c1), ir_cam.cy_px]))
        strip_z = float(strip.depth_m(ray))
        d: dict = {
            "path": str(self.path),
            "ir": {"frames": self.n_ir, "fps_hz": t.ir_fps_hz,
                   "duration_s": self.n_ir / t.ir_fps_hz,
                   "width_px": ir_cam.width_px, "height_px": ir_cam.height_px,
                   "bit_depth": self.ir_bit_depth, "white_level": self.ir_white_level,
                   "storage": self._ir.kind,
                   "source": self._ir.name},
            "vis": {"frames": self.n_vis, "frames_stored": self.n_vis_stored,
                    "frames_expected": t.vis_count(self.n_ir),
                    "vis_every": t.vis_every, "vis_offset": t.vis_offset,
                    "width_px": vis_cam.width_px, "height_px": vis_cam.height_px,
                    "bit_depth": 8, "storage": self._vis.kind, "source": self._vis.name},
            "rig": {"sx_m": rig.sx_m, "my_m": rig.my_m,
                    "strip_columns_px": [int(c0), int(c1)],
                    "strip_depth_m": strip_z if math.isfinite(strip_z) else None,
                    "vis_baseline_m": float(np.linalg.norm(vis_cam.t)),
                    "vis_translation_m": [float(x) for x in vis_cam.translation_m],
                    "ir_fx_px": ir_cam.fx_px, "ir_distortion": ir_cam.has_distortion,
                    "sweep_hz": rig.laser.sweep_hz},
            "background": {"ir": len(self._bg["ir"]), "vis": len(self._bg["vis"])},
            "gt": None,
            "warnings": list(self.notes),
        }
        if self.has_gt:
            g: dict = {"parts": list(self.gt_parts)}
            if self._hplane is not None:
                fin = self._hplane[np.isfinite(self._hplane)]
                g["hplane_rows"] = self._hplane_rows
                g["beta_min"] = float(fin.min()) if fin.size else None
                g["beta_max"] = float(fin.max()) if fin.size else None
            if self._vplanes is not None:
                g["vplanes"] = int(len(self._vplanes))
                g["vplanes_rising"] = int((self._vplanes["polarity"] > 0).sum())
                g["vplanes_falling"] = int((self._vplanes["polarity"] < 0).sum())
            d["gt"] = g
        return d

    def close(self) -> None:
        """Release open video files (PNG folders hold nothing open)."""
        for src in (self._ir, self._vis):
            if src is not None:
                src.close()

    def __enter__(self) -> "Recording":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"Recording({str(self.path)!r}, n_ir={self.n_ir}, n_vis={self.n_vis}, has_gt={self.has_gt})"


def _read_csv(path: Path, columns: tuple[str, ...]) -> list[tuple[int, dict]]:
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"{path}: cannot read ({e})") from None
    reader = csv.DictReader(io.StringIO(text))
    header = [h.strip() for h in (reader.fieldnames or [])]
    missing = [c for c in columns if c not in header]
    if missing:
        raise InputError(f"{path}: missing column(s) {', '.join(missing)} "
                         f"(header must name {','.join(columns)})")
    reader.fieldnames = header
    rows = []
    for r in reader:
        if all((v or "").strip() == "" for v in r.values() if isinstance(v, str)):
            continue  # blank line
        rows.append((reader.line_num, r))
    return rows


def _csv_int(path: Path, line: int, col: str, text) -> int:
    try:
        v = float(str(text).strip())
        if not v.is_integer():
            raise ValueError
        return int(v)
    except (ValueError, TypeError, OverflowError):
        raise InputError(f"{path}: line {line}: {col} must be an integer, got {text!r}") from None


def _csv_float(path: Path, line: int, col: str, text) -> float:
    try:
        return float(str(text).strip())
    except (ValueError, TypeError):
        raise InputError(f"{path}: line {line}: {col} must be a number, got {text!r}") from None


# ----------------------------------------------------------------------------------------------
# Writer
# ----------------------------------------------------------------------------------------------

class RecordingWriter:
    """Writes a recording folder per RECORDING.md. Use as a context manager.

    Everything is written into the sibling folder ``PATH.partial``, which is renamed to
    ``PATH`` by a clean :meth:`close` (the end of a ``with`` block without an exception). If an
    exception leaves the block, the folder keeps its ``.partial`` name, so an interrupted
    recording is never mistaken for a complete one. Each PNG is written under a temporary
    hidden name and then renamed. Frames may be written in any order.

    Parameters
    ----------
    path : str or Path
        The recording folder to create.
    rig : Rig
        The rig; written to ``rig.toml`` at once, and used to check every frame's size.
    overwrite : bool, default False
        Replace an existing non-empty ``path``. Even then, only a folder that holds a
        ``rig.toml`` (i.e. looks like a recording) is replaced.
    check : bool, default True
        On close, refuse (InputError, folder left as ``.partial``) a recording that the
        contract does not allow: IR or VIS frames missing or with gaps, a VIS count other
        than ``rig.timing.vis_count(n_ir)``, no background frame, ground-truth frames whose
        counts differ from the frames'. ``check=False`` writes whatever was given.

    Examples
    --------
    >>> with RecordingWriter(out, rig) as w:                       # doctest: +SKIP
    ...     for i, img in enumerate(ir_frames):
    ...         w.write_ir(i, img)
    """

    def __init__(self, path: str | Path, rig: Rig, *, overwrite: bool = False, check: bool = True):
        if not isinstance(rig, Rig):
            raise InputError(f"{path}: RecordingWriter needs a Rig, got {type(rig).__name__}")
        self.path = Path(path)
        self.rig = rig
        self.overwrite = overwrite
        self.check = check
        self.partial = self.path.with_name(self.path.name + ".partial")
        if self.path.exists():
            if not self.path.is_dir():
                raise InputError(f"{self.path}: exists and is not a folder")
            if any(self.path.iterdir()):
                if not overwrite:
                    raise InputError(f"{self.path}: output folder exists and is not empty "
                                     f"(choose another or allow overwriting)")
                if not (self.path / "rig.toml").is_file():
                    raise InputError(f"{self.path}: not overwriting a non-empty folder that does "
                                     f"not look like a recording (no rig.toml)")
        if self.partial.exists():
            # A leftover of an interrupted writer; only remove it if it looks like one.
            if self.partial.is_dir() and (not any(self.partial.iterdir())
                                          or (self.partial / "rig.toml").is_file()):
                shutil.rmtree(self.partial)
            else:
                raise InputError(f"{self.partial}: exists and does not look like an unfinished "
                                 f"recording; remove it first")
        try:
            self.partial.mkdir(parents=True)
            save_rig(rig, self.partial / "rig.toml")
        except OSError as e:
            raise InputError(f"{self.path}: cannot create the recording folder "
                             f"({e.strerror}: {e.filename})") from None
        self._written: dict[str, set[int]] = {}
        self._closed = False

    # -- context manager ----------------------------------------------------------------------
    def __enter__(self) -> "RecordingWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is None:
            self.close()
        else:
            self._closed = True  # leave PATH.partial as it is
        return False

    # -- frames -------------------------------------------------------------------------------
    def _target(self, sub: str, index: int) -> Path:
        if self._closed:
            raise InputError(f"{self.path}: writer is closed")
        if isinstance(index, bool) or not isinstance(index, (int, np.integer)) or index < 0:
            raise InputError(f"{self.partial / sub}: frame index must be a non-negative integer, "
                             f"got {index!r}")
        folder = self.partial / sub
        folder.mkdir(parents=True, exist_ok=True)
        self._written.setdefault(sub, set()).add(int(index))
        return folder / f"{int(index):06d}.png"

    def _check_image(self, img, what: str, shape: tuple[int, int], camera: str, *,
                     colour: bool, dtypes: tuple) -> np.ndarray:
        img = np.asarray(img)
        want = (shape + (3,)) if colour else shape
        if img.dtype not in dtypes:
            raise InputError(f"{what}: dtype {img.dtype} not allowed "
                             f"(expected {' or '.join(np.dtype(d).name for d in dtypes)})")
        if img.shape != want:
            raise InputError(f"{what}: shape {img.shape} differs from the rig's {camera} "
                             f"{want} (H, W{', 3' if colour else ''})")
        return img

    def _write_png(self, path: Path, img: np.ndarray) -> None:
        ok, buf = cv2.imencode(".png", np.ascontiguousarray(img))
        if not ok:
            raise InputError(f"{path}: PNG encoding failed")
        _atomic_write_bytes(path, buf.tobytes())

    def write_ir(self, i: int, img: np.ndarray) -> None:
        """IR frame ``i``: (H, W) uint8 or uint16 → ``ir/%06d.png``."""
        img = self._check_image(img, f"IR frame {i}", self.rig.ir_camera.shape, "ir_camera",
                                colour=False, dtypes=(np.uint8, np.uint16))
        p = self._target("ir", i)
        self._write_png(p, img)

    def write_vis(self, k: int, rgb: np.ndarray) -> None:
        """VIS frame ``k``: (H, W, 3) uint8, RGB order → ``vis/%06d.png``."""
        rgb = self._check_image(rgb, f"VIS frame {k}", self.rig.vis_camera.shape, "vis_camera",
                                colour=True, dtypes=(np.uint8,))
        p = self._target("vis", k)
        self._write_png(p, cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))

    def write_background_ir(self, j: int, img: np.ndarray) -> None:
        """Background IR frame ``j``: (H, W) uint8 or uint16 → ``background/ir/%06d.png``."""
        img = self._check_image(img, f"background IR frame {j}", self.rig.ir_camera.shape,
                                "ir_camera", colour=False, dtypes=(np.uint8, np.uint16))
        p = self._target("background/ir", j)
        self._write_png(p, img)

    def write_background_vis(self, j: int, rgb: np.ndarray) -> None:
        """Background VIS frame ``j``: (H, W, 3) uint8 RGB → ``background/vis/%06d.png``."""
        rgb = self._check_image(rgb, f"background VIS frame {j}", self.rig.vis_camera.shape,
                                "vis_camera", colour=True, dtypes=(np.uint8,))
        p = self._target("background/vis", j)
        self._write_png(p, cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))

    def _write_gt(self, cam: str, index: int, depth_m, mask, shape, camera: str) -> None:
        what = f"gt {cam.upper()} frame {index}"
        depth = np.asarray(depth_m)
        m = np.asarray(mask)
        if depth.shape != shape:
            raise InputError(f"{what}: depth shape {depth.shape} differs from the rig's {camera} {shape}")
        if m.shape != shape:
            raise InputError(f"{what}: mask shape {m.shape} differs from the rig's {camera} {shape}")
        if not (np.issubdtype(depth.dtype, np.floating) or np.issubdtype(depth.dtype, np.integer)):
            raise InputError(f"{what}: depth dtype {depth.dtype} is not numeric")
        pd = self._target(f"gt/{cam}_depth", index)
        pm = self._target(f"gt/{cam}_mask", index)
        d = depth.astype(np.float64)
        # 0, negative, NaN or inf = no surface; millimetres, rounded, clipped to the PNG's range.
        surface = np.isfinite(d) & (d > 0)
        mm = np.where(surface, np.clip(np.rint(np.where(surface, d, 0.0) * 1000.0), 0, 65535), 0)
        self._write_png(pd, mm.astype(np.uint16))
        self._write_png(pm, np.where(m.astype(bool), 255, 0).astype(np.uint8))

    def write_gt_ir(self, i: int, depth_m: np.ndarray, mask: np.ndarray) -> None:
        """True depth (m, 0 or NaN = no surface) and foreground mask of IR frame ``i``.

        Written as ``gt/ir_depth/%06d.png`` (uint16 mm, rounded, clipped to 65535) and
        ``gt/ir_mask/%06d.png`` (uint8 0/255).
        """
        self._write_gt("ir", i, depth_m, mask, self.rig.ir_camera.shape, "ir_camera")

    def write_gt_vis(self, k: int, depth_m: np.ndarray, mask: np.ndarray) -> None:
        """True VIS-camera depth and foreground mask of VIS frame ``k`` (gt/vis_depth, gt/vis_mask)."""
        self._write_gt("vis", k, depth_m, mask, self.rig.vis_camera.shape, "vis_camera")

    # -- tables and extras --------------------------------------------------------------------
    def write_hplane(self, rows: Iterable[tuple[int, float]]) -> None:
        """``gt/hplane.csv`` from ``(ir_frame, beta)`` rows; β with full (repr) precision."""
        lines = ["ir_frame,beta"]
        for r in rows:
            i, beta = r
            if isinstance(i, bool) or not float(i).is_integer() or i < 0:
                raise InputError(f"gt/hplane.csv: ir_frame must be a non-negative integer, got {i!r}")
            lines.append(f"{int(i)},{float(beta)!r}")
        self._write_text("gt/hplane.csv", "\n".join(lines) + "\n")

    def write_vplanes(self, rows: Iterable[tuple[int, int, float]]) -> None:
        """``gt/vplanes.csv`` from ``(edge, polarity, alpha)`` rows; polarity must be +1 or −1."""
        lines = ["edge,polarity,alpha"]
        for r in rows:
            edge, pol, alpha = r
            if isinstance(edge, bool) or not float(edge).is_integer():
                raise InputError(f"gt/vplanes.csv: edge must be an integer, got {edge!r}")
            if pol not in (1, -1):
                raise InputError(f"gt/vplanes.csv: polarity must be +1 or -1, got {pol!r}")
            lines.append(f"{int(edge)},{int(pol)},{float(alpha)!r}")
        self._write_text("gt/vplanes.csv", "\n".join(lines) + "\n")

    def write_extra(self, relpath: str, data: bytes | str) -> None:
        """Any other file, e.g. ``gt/meta.json``; ``relpath`` is relative to the recording."""
        rel = Path(relpath)
        if rel.is_absolute() or ".." in rel.parts or not rel.parts:
            raise InputError(f"{relpath}: extra file path must be relative and inside the recording")
        if isinstance(data, str):
            data = data.encode("utf-8")
        self._write_bytes(rel, bytes(data))

    def _write_text(self, relpath: str, text: str) -> None:
        self._write_bytes(Path(relpath), text.encode("utf-8"))

    def _write_bytes(self, rel: Path, data: bytes) -> None:
        if self._closed:
            raise InputError(f"{self.path}: writer is closed")
        p = self.partial / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        _atomic_write_bytes(p, data)

    # -- closing ------------------------------------------------------------------------------
    def _validate(self) -> None:
        w = self._written

        def contiguous(sub: str) -> int:
            got = w.get(sub, set())
            n = max(got) + 1 if got else 0
            if len(got) != n:
                first = next(i for i in range(n) if i not in got)
                raise InputError(f"{self.partial / sub / f'{first:06d}.png'}: frame {first} was "
                                 f"never written ({len(got)} written, highest {n - 1})")
            return n

        n_ir = contiguous("ir")
        if n_ir == 0:
            raise InputError(f"{self.partial}: no IR frames were written")
        n_vis = contiguous("vis")
        want = self.rig.timing.vis_count(n_ir)
        if want == 0:
            raise InputError(f"{self.partial / 'vis'}: no VIS frame pairs with the {n_ir} IR "
                             f"frames (timing.vis_offset = {self.rig.timing.vis_offset}); a "
                             f"recording needs at least one")
        if n_vis != want:
            raise InputError(f"{self.partial / 'vis'}: {n_vis} VIS frames written but {n_ir} IR "
                             f"frames need {want} (vis_every={self.rig.timing.vis_every}, "
                             f"vis_offset={self.rig.timing.vis_offset})")
        for sub in ("background/ir", "background/vis"):
            if not w.get(sub):
                raise InputError(f"{self.partial / sub}: no background frame was written")
        for cam, n in (("ir", n_ir), ("vis", n_vis)):
            if f"gt/{cam}_depth" in w:
                got = contiguous(f"gt/{cam}_depth")
                if got != n:
                    raise InputError(f"{self.partial / 'gt' / (cam + '_depth')}: ground truth for "
                                     f"{got} frames but {n} {cam.upper()} frames were written")

    def close(self) -> None:
        """Check the recording (unless ``check=False``) and rename ``PATH.partial`` to ``PATH``.

        Raises
        ------
        InputError
            If the check fails; the folder then stays ``PATH.partial``.
        """
        if self._closed:
            return
        if self.check:
            try:
                self._validate()
            except InputError:
                self._closed = True
                raise
        self._closed = True
        if self.path.exists():
            if any(self.path.iterdir()):
                old = self.path.with_name(self.path.name + ".old")
                if old.exists():
                    shutil.rmtree(old)
                os.replace(self.path, old)
                os.replace(self.partial, self.path)
                shutil.rmtree(old)
                return
            self.path.rmdir()
        os.replace(self.partial, self.path)

    @property
    def counts(self) -> dict[str, int]:
        """Frames written so far per folder (``ir``, ``vis``, ``background/ir`` …)."""
        return {k: len(v) for k, v in self._written.items()}
