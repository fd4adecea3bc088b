"""The writer of a reconstruction's outputs (RECORDING.md, "Outputs of a reconstruction").

::

    OUT/
      depth/000000.png       uint16 mm, dense depth aligned to VIS frame 000000, 0 = unknown
      ir_lines/000000.png    uint16 mm, sparse depth of identified lines and the H-line, IR frame 000000
      summary.json           per-frame counts and timings; ``"complete": true`` once every frame is written
      lines/000000.npz       (extra) the IR frame's line pixels: rows, cols_px, depth_m, method,
                             confidence, segment; the H-line rows, β and whether β was predicted
      vis_mask/000000.png    (extra) the VIS foreground silhouette used for densification
      cloud/000000.ply       (extra, on request) coloured point cloud of the VIS frame
      preview.mp4 / preview.png  (extra, on request) colour | depth side by side

Every file is written under a temporary name and renamed, so a file under its final name is always
whole. ``summary.json`` is written last; an interrupted run leaves a summary with
``"complete": false`` and the reason.
"""
from __future__ import annotations

import io
import json
import math
import os
from pathlib import Path

import cv2
import numba
import numpy as np

from irdepth.errors import InputError


def _atomic_bytes(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as f:
        f.write(data)
    os.replace(tmp, path)


# PNG without per-row filtering: the outputs are mostly flat (zero outside the lines or the
# subject), where filtering gains nothing, and choosing a filter per row costs a fifth of the
# encoding (640×480: ir_lines 3.0 → 2.4 ms and 13 → 8.5 KiB; depth 3.5 → 3.0 ms, 19 → 29 KiB).
# PNG is lossless: the decoded arrays are the same whatever the settings.
_PNG_PARAMS = [cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_NONE]


def _npz_bytes(arrays: dict) -> bytes:
    """An ``.npz`` archive (what :func:`numpy.load` reads) of named arrays.

    Members of 8-byte floats (sub-pixel positions, α) are stored: their mantissas barely
    compress (by a tenth) and deflating them was most of the file's cost. The others (integer
    rows, polarities, methods, float32 depth and confidence) are deflated at level 1, which
    compresses them as much as level 6 does. The members carry a fixed time stamp, so equal
    arrays give equal bytes."""
    import zipfile

    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", allowZip64=True) as zf:
        for name, value in arrays.items():
            a = np.asanyarray(value)
            member = io.BytesIO()
            np.lib.format.write_array(member, a, allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            if a.dtype.kind == "f" and a.dtype.itemsize >= 8:
                info.compress_type = zipfile.ZIP_STORED
                zf.writestr(info, member.getvalue())
            else:
                info.compress_type = zipfile.ZIP_DEFLATED
                zf.writestr(info, member.getvalue(), compresslevel=1)
    return buf.getvalue()


def depth_to_png16(depth_m: np.ndarray) -> np.ndarray:
    """Depth in metres (0 or NaN = unknown) → uint16 millimetres (rounded half to even),
    clipped to 65535; a depth that is not finite gives 0."""
    d = np.asarray(depth_m)
    if d.dtype.kind != "f":
        d = d.astype(np.float64)
    out = np.empty(d.shape, np.uint16)
    _mm16_kernel(np.ascontiguousarray(d).ravel(), out.ravel())
    return out


@numba.njit(cache=True, nogil=True)
def _mm16_kernel(d, out):
    """out = clip(rint(1000·d), 0, 65535) in float64, 0 where d is not finite (one pass for
    what ``np.clip(np.round(np.nan_to_num(d) * 1000), 0, 65535)`` computes in five)."""
    for i in range(len(d)):
        x = np.float64(d[i])
        if not math.isfinite(x):
            out[i] = 0
        else:
            out[i] = np.uint16(np.rint(min(max(x * 1000.0, 0.0), 65535.0)))


class OutputWriter:
    """Writes the outputs of one reconstruction into ``out``.

    Parameters
    ----------
    out : path
        Output folder; created if needed. A non-empty folder is refused unless ``overwrite``.
    overwrite : bool
        Allow writing into a non-empty folder (only one that holds a previous reconstruction's
        ``summary.json`` or is otherwise one of ours).
    """

    def __init__(self, out: str | Path, *, overwrite: bool = False):
        self.out = Path(out)
        if self.out.exists() and not self.out.is_dir():
            raise InputError(f"{self.out}: exists and is not a folder")
        if self.out.exists() and any(self.out.iterdir()):
            if not overwrite:
                raise InputError(f"{self.out}: output folder is not empty (use --overwrite to replace it)")
            if not (self.out / "summary.json").exists() and not (self.out / "depth").exists():
                raise InputError(f"{self.out}: not overwriting a non-empty folder that is not a reconstruction")
            # The old summary first: a run stopped while cleaning up must not leave it
            # vouching for the files that are gone.
            (self.out / "summary.json").unlink(missing_ok=True)
            for sub in ("depth", "ir_lines", "lines", "vis_mask", "cloud"):
                d = self.out / sub
                if d.is_dir():
                    for f in d.iterdir():
                        f.unlink()
            for f in ("summary.json", "preview.mp4", "preview.png",
                      "eval/metrics.json", "eval/report.html"):  # an old report is not of these outputs
                (self.out / f).unlink(missing_ok=True)
        try:
            for sub in ("depth", "ir_lines", "lines", "vis_mask"):
                (self.out / sub).mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise InputError(f"{self.out}: cannot create the output folder ({e.strerror}: "
                             f"{e.filename})") from None

    def _png(self, sub: str, index: int, img: np.ndarray) -> None:
        ok, buf = cv2.imencode(".png", img, _PNG_PARAMS)
        if not ok:
            raise RuntimeError(f"{self.out / sub}: PNG encoding failed for frame {index}")
        _atomic_bytes(self.out / sub / f"{index:06d}.png", buf.tobytes())

    def write_depth(self, k: int, depth_m: np.ndarray) -> None:
        self._png("depth", k, depth_to_png16(depth_m))

    def write_ir_lines(self, i: int, depth_mm: np.ndarray) -> None:
        self._png("ir_lines", i, np.asarray(depth_mm, np.uint16))

    def write_vis_mask(self, k: int, mask: np.ndarray) -> None:
        self._png("vis_mask", k, np.where(mask, 255, 0).astype(np.uint8))

    def write_lines(self, i: int, **arrays: np.ndarray) -> None:
        _atomic_bytes(self.out / "lines" / f"{i:06d}.npz", _npz_bytes(arrays))

    def write_ply(self, k: int, points_m: np.ndarray, rgb: np.ndarray) -> None:
        """A binary little-endian PLY of points (N, 3) float32 with colours (N, 3) uint8."""
        (self.out / "cloud").mkdir(exist_ok=True)
        n = len(points_m)
        head = ("ply\nformat binary_little_endian 1.0\n"
                f"element vertex {n}\nproperty float x\nproperty float y\nproperty float z\n"
                "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n").encode()
        rec = np.empty(n, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("r", "u1"), ("g", "u1"), ("b", "u1")])
        rec["x"], rec["y"], rec["z"] = points_m[:, 0], points_m[:, 1], points_m[:, 2]
        rec["r"], rec["g"], rec["b"] = rgb[:, 0], rgb[:, 1], rgb[:, 2]
        _atomic_bytes(self.out / "cloud" / f"{k:06d}.ply", head + rec.tobytes())

    def write_bytes(self, rel: str, data: bytes) -> None:
        p = self.out / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        _atomic_bytes(p, data)

    def write_summary(self, summary: dict) -> None:
        """``summary.json``: strict JSON, a number that is not finite written as null."""
        _atomic_bytes(self.out / "summary.json",
                      json.dumps(_finite_json(summary), indent=1, default=_json_default,
                                 allow_nan=False).encode())


def _finite_json(o):
    """A copy of nested dicts/lists with NaN and ±inf floats replaced by None."""
    if isinstance(o, dict):
        return {k: _finite_json(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_finite_json(v) for v in o]
    if isinstance(o, (float, np.floating)):
        return float(o) if np.isfinite(o) else None
    return o


def _json_default(o):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def read_ply(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read a PLY written by :meth:`OutputWriter.write_ply` → (points (N,3) float32, rgb (N,3) uint8)."""
    data = Path(path).read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    n = int([ln for ln in data[:end].decode().splitlines() if ln.startswith("element vertex")][0].split()[-1])
    rec = np.frombuffer(data[end:], dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("r", "u1"), ("g", "u1"), ("b", "u1")], count=n)
    return np.stack([rec["x"], rec["y"], rec["z"]], 1), np.stack([rec["r"], rec["g"], rec["b"]], 1)


LINES_KEYS = ("row", "col_px", "start", "method", "depth_m", "hline_row_px", "beta")
"""Members of ``lines/NNNNNN.npz`` that :class:`ReconstructionReader` requires (evaluation uses them)."""


class ReconstructionReader:
    """Reads a reconstruction folder written by :class:`OutputWriter` (for evaluation and tools).

    Opening checks ``summary.json`` (a JSON object that says ``"complete": true``; its ``frames``
    and ``ir_frames``, where given, must be what a reconstruction writes, and every frame it
    lists must have its files) and the header of every PNG of ``depth/``, ``ir_lines/`` and
    ``vis_mask/``: whole (the end chunk is there), 16-bit gray (a mask 8-bit), of the size given
    here or else of the folder's first frame. Frames are checked again as they are decoded, and
    a line archive must hold :data:`LINES_KEYS` of matching lengths. Any fault is an
    :class:`~irdepth.errors.InputError` naming the file.

    Parameters
    ----------
    out : path
        The reconstruction folder.
    ir_shape, vis_shape : (H, W), optional
        The IR and VIS cameras' image shapes the frames must have (e.g. the recording's).
    """

    def __init__(self, out: str | Path, *, ir_shape: tuple[int, int] | None = None,
                 vis_shape: tuple[int, int] | None = None):
        self.out = Path(out)
        self._shapes: dict[str, tuple[int, int] | None] = {
            "depth": tuple(vis_shape) if vis_shape else None,
            "vis_mask": tuple(vis_shape) if vis_shape else None,
            "ir_lines": tuple(ir_shape) if ir_shape else None}
        if not self.out.is_dir():
            raise InputError(f"{self.out}: reconstruction folder not found")
        sp = self.out / "summary.json"
        if not sp.is_file():
            raise InputError(f"{sp}: missing (not a reconstruction, or one that did not finish)")
        try:
            self.summary = json.loads(sp.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise InputError(f"{sp}: not valid JSON ({e})") from None
        except OSError as e:
            raise InputError(f"{sp}: cannot read ({e.strerror})") from None
        if not isinstance(self.summary, dict):
            raise InputError(f"{sp}: expected a JSON object, got {type(self.summary).__name__}")
        if not self.summary.get("complete", False):
            raise InputError(f"{sp}: the reconstruction did not complete ({self.summary.get('error', 'no reason given')})")
        self.depth_frames = sorted(int(p.stem) for p in (self.out / "depth").glob("*.png") if p.stem.isdigit())
        self.ir_frames = sorted(int(p.stem) for p in (self.out / "ir_lines").glob("*.png") if p.stem.isdigit())
        self._check_frames(sp)
        self._check_headers()

    def _check_headers(self) -> None:
        """Every PNG of depth/, ir_lines/ and vis_mask/ is whole (its end chunk is there), of the
        bit depth written and of one size per folder: checked at open from the headers alone."""
        from irdepth.recording import _png_header

        for sub, frames, bits in (("depth", self.depth_frames, 16), ("ir_lines", self.ir_frames, 16),
                                  ("vis_mask", None, 8)):
            folder = self.out / sub
            paths = ([folder / f"{i:06d}.png" for i in frames] if frames is not None else
                     sorted(folder.glob("[0-9]*.png")) if folder.is_dir() else [])
            for p in paths:
                w, h, bd, colour = _png_header(p)
                if bd != bits or colour != 0:
                    raise InputError(f"{p}: {bd}-bit {'gray' if colour == 0 else 'colour'} PNG, "
                                     f"expected {bits}-bit gray")
                want = self._shapes.get(sub)
                if want is None:
                    self._shapes[sub] = (h, w)
                elif (h, w) != want:
                    raise InputError(f"{p}: {w}×{h} image, expected {want[1]}×{want[0]}")

    def _check_frames(self, sp: Path) -> None:
        """The frames ``summary.json`` lists (``frames``: one entry per IR frame, with
        ``vis_frame`` where a VIS frame was densified) must all be there: a reconstruction
        whose files were lost or removed is refused, not evaluated on what is left."""
        rng = self.summary.get("ir_frames")
        if rng is not None and not (isinstance(rng, list) and len(rng) == 2
                                    and all(isinstance(v, int) and not isinstance(v, bool) for v in rng)
                                    and 0 <= rng[0] < rng[1]):
            raise InputError(f"{sp}: ir_frames: expected [first, stop) IR frame numbers, got {rng!r}")
        frames = self.summary.get("frames")
        if frames is None:
            return  # a summary that lists nothing (hand-written): take the folders as they are
        if not isinstance(frames, list) or not all(isinstance(f, dict) for f in frames):
            raise InputError(f"{sp}: frames: expected a list of objects")
        n_ir = self.summary.get("n_ir")
        if isinstance(n_ir, int) and len(frames) != n_ir:
            raise InputError(f"{sp}: lists {len(frames)} IR frames but n_ir is {n_ir}")
        have_ir, have_vis = set(self.ir_frames), set(self.depth_frames)
        for f in frames:
            i, k = f.get("ir_frame"), f.get("vis_frame")
            if isinstance(i, int) and i not in have_ir:
                raise InputError(f"{self.out / 'ir_lines' / f'{i:06d}.png'}: missing, but "
                                 f"{sp.name} lists IR frame {i} (files lost or removed since)")
            if isinstance(k, int) and k not in have_vis:
                raise InputError(f"{self.out / 'depth' / f'{k:06d}.png'}: missing, but "
                                 f"{sp.name} lists VIS frame {k} (files lost or removed since)")
        lines = self.out / "lines"
        if lines.is_dir() and any(lines.glob("*.npz")):  # written by irdepth: one per IR frame
            for f in frames:
                i = f.get("ir_frame")
                if isinstance(i, int) and not (lines / f"{i:06d}.npz").is_file():
                    raise InputError(f"{lines / f'{i:06d}.npz'}: missing, but {sp.name} lists IR "
                                     f"frame {i} (files lost or removed since)")

    def _png(self, sub: str, index: int, dtype=np.uint16) -> np.ndarray:
        """Frame ``index`` of ``sub/``: whole PNG, single channel of ``dtype``, the folder's size."""
        from irdepth.recording import _decode_png, _png_header

        p = self.out / sub / f"{index:06d}.png"
        if not p.is_file():
            raise InputError(f"{p}: missing")
        _png_header(p)
        img = _decode_png(p)
        if img.ndim != 2 or img.dtype != dtype:
            chans = 1 if img.ndim == 2 else img.shape[2]
            raise InputError(f"{p}: {chans}-channel {img.dtype} image, expected single-channel "
                             f"{np.dtype(dtype).name}")
        want = self._shapes.get(sub)
        if want is None:
            self._shapes[sub] = img.shape  # every frame of the folder must match the first read
        elif img.shape != want:
            raise InputError(f"{p}: {img.shape[1]}×{img.shape[0]} image, expected "
                             f"{want[1]}×{want[0]}")
        return img

    def depth_m(self, k: int) -> np.ndarray:
        return self._png("depth", k).astype(np.float64) / 1000.0

    def ir_lines_m(self, i: int) -> np.ndarray:
        return self._png("ir_lines", i).astype(np.float64) / 1000.0

    def vis_mask(self, k: int) -> np.ndarray | None:
        p = self.out / "vis_mask" / f"{k:06d}.png"
        return self._png("vis_mask", k, np.uint8) > 0 if p.exists() else None

    def lines(self, i: int) -> dict | None:
        """The arrays of ``lines/NNNNNN.npz`` (None if the file is absent)."""
        import zipfile

        p = self.out / "lines" / f"{i:06d}.npz"
        if not p.exists():
            return None
        try:
            with open(p, "rb") as fh, np.load(fh, allow_pickle=False) as z:
                got = {k: z[k] for k in z.files}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as e:
            raise InputError(f"{p}: corrupt line archive ({type(e).__name__}: {e})") from None
        missing = [k for k in LINES_KEYS if k not in got]
        if missing:
            raise InputError(f"{p}: lacks {', '.join(missing)} (a line archive holds "
                             f"{', '.join(LINES_KEYS)})")
        n, start = len(got["row"]), got["start"]
        if len(got["col_px"]) != n or len(got["depth_m"]) != n:
            raise InputError(f"{p}: row, col_px and depth_m differ in length "
                             f"({n}, {len(got['col_px'])}, {len(got['depth_m'])})")
        if (start.ndim != 1 or len(start) < 1 or start[0] != 0 or start[-1] != n
                or np.any(np.diff(start) < 0) or len(got["method"]) != len(start) - 1):
            raise InputError(f"{p}: start does not split the {n} pixels into the "
                             f"{len(got['method'])} segments of method")
        return got
