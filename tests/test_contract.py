"""Captures as third parties write them (RECORDING.md): every form the contract allows reconstructs.

One small simulation with a rig unlike the simulator's default — a VIS camera of another size
(400×300 beside a 320×240 IR camera: a non-integer ratio), rotated by a few degrees and further
away, lens distortion in both cameras, one VIS frame every 2nd IR frame from IR frame 1, an IR
frame count that is not a multiple of it — is reconstructed and measured against its truth. Copies
of it stored the ways other tools store frames (video files, 3-channel or alpha PNGs, 16-bit PNGs
of a 12-bit camera, frames numbered from 1, a single background frame, extra files and keys) must
read as the same frames, or reconstruct to the same figures.
"""
from __future__ import annotations

import dataclasses
import re
import shutil
import struct
import warnings
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest

from irdepth.errors import InputError
from irdepth.evaluate import evaluate_sequence
from irdepth.hline import to_float_frame
from irdepth.output import OutputWriter, ReconstructionReader
from irdepth.pipeline import ReconstructConfig, reconstruct
from irdepth.recording import Recording, RecordingWarning
from irdepth.rig import Timing, default_rig, load_rig, rig_from_dict, rig_to_dict, rotation_deg
from irdepth.sim.simulate import simulate

W, H = 320, 240
N_IR = 19                       # odd: not a multiple of vis_every
VIS_W, VIS_H = 400, 300         # 1.25 × the IR size


def third_party_rig():
    """A rig no default of the simulator gives."""
    rig = default_rig(W, H)
    s = VIS_W / 640.0
    vis = dataclasses.replace(
        rig.vis_camera, width_px=VIS_W, height_px=VIS_H, fx_px=600.0 * s, fy_px=600.0 * s,
        cx_px=(VIS_W - 1) / 2.0 + 3.0, cy_px=(VIS_H - 1) / 2.0 - 2.0,
        distortion=(0.08, -0.02, 0.0, 0.0, 0.0), rotation=rotation_deg(1.5, -3.0, 2.0),
        translation_m=(0.12, 0.01, -0.01))
    return rig.replace(vis_camera=vis, timing=Timing(vis_every=2, vis_offset=1))


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    p = tmp_path_factory.mktemp("contract") / "rec"
    simulate(p, scene="objects", n_frames=N_IR, rig=third_party_rig(), n_background=3, seed=0)
    return p


def _run(path: Path, out: Path, **open_kw) -> dict:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RecordingWarning)
        rec = Recording(path, **open_kw)
    reconstruct(rec, OutputWriter(out, overwrite=True), config=ReconstructConfig(preview=False))
    return evaluate_sequence(ReconstructionReader(out), rec)


@pytest.fixture(scope="module")
def base_figures(base, tmp_path_factory):
    out = tmp_path_factory.mktemp("contract") / "out"
    return out, _run(base, out)


def _copy(base: Path, dst: Path, skip: tuple[str, ...] = ()) -> Path:
    """A copy of the recording without the parts in ``skip`` (ir, vis, background, gt, rig.toml)."""
    dst.mkdir(parents=True)
    for name in ("rig.toml", "ir", "vis", "background", "gt"):
        if name in skip:
            continue
        src = base / name
        (shutil.copytree if src.is_dir() else shutil.copy)(src, dst / name)
    return dst


def _frames(folder: Path) -> list[Path]:
    return sorted(folder.glob("*.png"))


def _map_pngs(src: Path, dst: Path, fn) -> None:
    dst.mkdir(parents=True, exist_ok=True)
    for p in _frames(src):
        out = fn(cv2.imread(str(p), cv2.IMREAD_UNCHANGED))
        if isinstance(out, bytes):
            (dst / p.name).write_bytes(out)
        else:
            assert cv2.imwrite(str(dst / p.name), out)


def _png_gray_alpha(g: np.ndarray) -> bytes:
    """An 8-bit gray+alpha PNG (colour type 4), which cv2.imwrite cannot write."""
    h, w = g.shape
    ga = np.dstack([g, np.full_like(g, 255)]).astype(np.uint8)
    raw = b"".join(b"\0" + ga[y].tobytes() for y in range(h))

    def chunk(tag: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data))

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 4, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))


def re_search(pattern: str, text: str) -> bool:
    return re.search(pattern, text) is not None


def _open(path: Path, **kw) -> tuple[Recording, list[str]]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rec = Recording(path, **kw)
    return rec, [str(w.message) for w in caught]


def _same_frames(a: Recording, b: Recording) -> None:
    assert (a.n_ir, a.n_vis) == (b.n_ir, b.n_vis)
    for i in range(a.n_ir):
        np.testing.assert_array_equal(a.ir_frame(i), b.ir_frame(i))
    for k in range(a.n_vis):
        np.testing.assert_array_equal(a.vis_frame(k), b.vis_frame(k))
    np.testing.assert_array_equal(a.background_ir(), b.background_ir())
    np.testing.assert_array_equal(a.background_vis(), b.background_vis())


# ----------------------------------------------------------------------------------------------
# The rig itself: figures against the truth
# ----------------------------------------------------------------------------------------------

# Measured on this capture (seed 0): coverage 0.9997, p90 45 mm, identified 0.857, gross 3.4 % —
# the figures of the default rig on a capture this short and small (0.6 s, 320×240). A VIS
# camera scaled, rotated or offset wrongly would miss the subject by tens of pixels.
MIN_COVERAGE = 0.95
MAX_P90_M = 0.080
MIN_IDENTIFIED = 0.80
MAX_GROSS = 0.06


def test_a_rig_unlike_the_simulators_default_reconstructs(base, base_figures):
    rec = Recording(base)
    assert rec.rig.vis_camera.shape == (VIS_H, VIS_W) and rec.rig.vis_camera.has_distortion
    assert rec.n_vis == len(range(1, N_IR, 2)) == 9
    out, m = base_figures
    d = ReconstructionReader(out).depth_m(0)
    assert d.shape == (VIS_H, VIS_W)
    assert m["dense"]["coverage"] >= MIN_COVERAGE
    assert m["dense"]["p90_abs_error_m"] <= MAX_P90_M
    assert m["lines"]["identified_fraction"] >= MIN_IDENTIFIED
    assert m["lines"]["gross_fraction"] <= MAX_GROSS


# ----------------------------------------------------------------------------------------------
# Other ways to store the same frames
# ----------------------------------------------------------------------------------------------

def _lossless_video(src: Path, path: Path) -> bool:
    files = _frames(src)
    h, w = cv2.imread(str(files[0]), cv2.IMREAD_UNCHANGED).shape[:2]
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"FFV1"), 30.0, (w, h), isColor=True)
    if not vw.isOpened():
        return False
    for p in files:
        vw.write(cv2.imread(str(p), cv2.IMREAD_COLOR))
    vw.release()
    return True


def test_lossless_video_files_give_the_same_depth_as_png_folders(base, base_figures, tmp_path):
    rec = _copy(base, tmp_path / "video", skip=("ir", "vis"))
    if not (_lossless_video(base / "ir", rec / "ir.mkv") and _lossless_video(base / "vis", rec / "vis.mkv")):
        pytest.skip("this OpenCV build has no FFV1 encoder")
    r, _ = _open(rec)
    assert r.storage == {"ir": "video", "vis": "video"}
    _same_frames(r, Recording(base))
    _run(rec, tmp_path / "out")
    a, b = ReconstructionReader(base_figures[0]), ReconstructionReader(tmp_path / "out")
    for k in range(r.n_vis):
        np.testing.assert_array_equal(a.depth_m(k), b.depth_m(k))


@pytest.mark.parametrize("kind,note", [
    ("rgb", r"IR frames stored as RGB, converted to gray"),
    ("rgba", r"IR frames stored as RGBA, converted to gray"),
    ("gray_alpha", r"IR frames stored as gray\+alpha, converted to gray"),
])
def test_ir_pngs_with_colour_or_alpha_read_as_the_gray_frames(base, tmp_path, kind, note):
    rec = _copy(base, tmp_path / kind, skip=("ir",))
    fn = {"rgb": lambda g: cv2.cvtColor(g, cv2.COLOR_GRAY2BGR),
          "rgba": lambda g: cv2.cvtColor(g, cv2.COLOR_GRAY2BGRA),
          "gray_alpha": _png_gray_alpha}[kind]
    _map_pngs(base / "ir", rec / "ir", fn)
    r, notes = _open(rec)
    assert any(re_search(note, n) and str(rec / "ir") in n for n in notes), notes
    _same_frames(r, Recording(base))


def test_vis_pngs_with_alpha_or_16_bits_read_as_the_8_bit_rgb_frames(base, tmp_path):
    rec = _copy(base, tmp_path / "vis", skip=("vis", "background"))
    _map_pngs(base / "vis", rec / "vis", lambda bgr: cv2.cvtColor(bgr, cv2.COLOR_BGR2BGRA))
    _map_pngs(base / "background" / "vis", rec / "background" / "vis",
              lambda bgr: bgr.astype(np.uint16) * 257)
    shutil.copytree(base / "background" / "ir", rec / "background" / "ir")
    r, notes = _open(rec)
    assert any("background VIS frames are 16-bit, converted to 8-bit" in n for n in notes), notes
    _same_frames(r, Recording(base))


def _to_12_bit(img: np.ndarray) -> np.ndarray:
    """An 8-bit frame as a 12-bit camera stores it in a 16-bit PNG: values 0..4095."""
    return np.round(img.astype(np.float64) * (4095.0 / 255.0)).astype(np.uint16)


def test_16_bit_pngs_of_a_12_bit_camera_read_on_the_full_scale(base, tmp_path):
    rec = _copy(base, tmp_path / "ir12", skip=("ir", "background"))
    _map_pngs(base / "ir", rec / "ir", _to_12_bit)
    _map_pngs(base / "background" / "ir", rec / "background" / "ir", _to_12_bit)
    shutil.copytree(base / "background" / "vis", rec / "background" / "vis")
    r, notes = _open(rec)
    assert r.ir_bit_depth == 16 and r.ir_white_level == 4095
    assert any(re_search(r"ir: 16-bit IR samples stop at \d+ .*read as a 12-bit camera's, "
                         r"scaled by 65535/4095", n) for n in notes), notes
    plain = Recording(base)
    for i in (0, 9, N_IR - 1):
        # On the 8-bit scale the stages work on, the 12-bit frame is the 8-bit one (to 1/16 DN).
        err = np.abs(to_float_frame(r.ir_frame(i)) - to_float_frame(plain.ir_frame(i)))
        assert err.max() < 1.0 / 16.0
    err = np.abs(to_float_frame(r.background_ir()[0]) - to_float_frame(plain.background_ir()[0]))
    assert err.max() < 1.0 / 16.0
    # Taken as they are (white level 65535), the same samples are 16 times too dark.
    dark, _ = _open(rec, ir_white_level=65535)
    assert to_float_frame(dark.ir_frame(9)).max() < 255.0 / 15.0


def test_a_12_bit_capture_identifies_what_the_8_bit_one_does(base, base_figures, tmp_path):
    rec = _copy(base, tmp_path / "ir12", skip=("ir", "background"))
    _map_pngs(base / "ir", rec / "ir", _to_12_bit)
    _map_pngs(base / "background" / "ir", rec / "background" / "ir", _to_12_bit)
    shutil.copytree(base / "background" / "vis", rec / "background" / "vis")
    m = _run(rec, tmp_path / "out")
    m8 = base_figures[1]
    # Measured: identified 0.859 vs 0.857, gross 3.7 % vs 3.4 % (taken as 16-bit samples: 0).
    assert m["lines"]["identified_fraction"] >= 0.97 * m8["lines"]["identified_fraction"]
    assert m["lines"]["gross_fraction"] <= m8["lines"]["gross_fraction"] + 0.01
    assert abs(m["dense"]["coverage"] - m8["dense"]["coverage"]) < 0.01


def test_16_bit_samples_above_the_white_level_found_are_clipped_with_a_warning(base, tmp_path):
    rec = _copy(base, tmp_path / "ir12", skip=("ir", "background"))
    _map_pngs(base / "ir", rec / "ir", _to_12_bit)
    _map_pngs(base / "background" / "ir", rec / "background" / "ir", _to_12_bit)
    shutil.copytree(base / "background" / "vis", rec / "background" / "vis")
    p = rec / "ir" / "000003.png"           # not one of the frames sampled at open (0, 9, 18)
    img = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    img[0, 0] = 5000
    cv2.imwrite(str(p), img)
    r, _ = _open(rec)
    with pytest.warns(RecordingWarning, match=r"000003\.png: IR samples up to 5000 exceed the "
                                              r"white level 4095 found at open; clipped"):
        f = r.ir_frame(3)
    assert f[0, 0] == 65535


def test_frames_numbered_from_1_are_read_in_order_with_a_note(base, tmp_path):
    rec = _copy(base, tmp_path / "from1", skip=("ir", "vis"))
    for sub in ("ir", "vis"):
        (rec / sub).mkdir()
        for p in _frames(base / sub):
            shutil.copy(p, rec / sub / f"{int(p.stem) + 1:06d}.png")
    r, notes = _open(rec)
    assert any(f"{rec / 'ir'}: IR frames numbered from 1 (000001.png), not 0; 000001.png is read "
               f"as frame 0" in n for n in notes), notes
    _same_frames(r, Recording(base))


def test_extra_keys_tables_and_files_are_ignored_with_a_warning(base, tmp_path):
    rec = _copy(base, tmp_path / "extras", skip=("rig.toml",))
    text = (base / "rig.toml").read_text()
    text = text.replace("[ir_camera]\n", "[ir_camera]\nserial = \"IR-0042\"\n")
    text = "comment = \"captured elsewhere\"\n" + text + "\n[vendor]\nname = \"acme\"\n"
    (rec / "rig.toml").write_text(text)
    (rec / "notes.txt").write_text("extra\n")
    (rec / "calibration").mkdir()
    shutil.copy(base / "vis" / "000000.png", rec / "calibration" / "board.png")
    shutil.copy(base / "vis" / "000000.png", rec / "vis" / "preview.png")
    r, notes = _open(rec)
    for what in (r"\[ir_camera\] serial: unknown key, ignored", r"comment: unknown key, ignored",
                 r"\[vendor\]: unknown table, ignored"):
        assert any(re_search(r"rig\.toml: " + what, n) for n in notes), (what, notes)
    assert any("1 PNG file(s) not named by a frame number (e.g. preview.png) ignored" in n
               for n in notes), notes
    assert r.rig == load_rig(base / "rig.toml")
    _same_frames(r, Recording(base))


def test_a_single_background_frame_with_the_laser_on_reconstructs(base, base_figures, tmp_path):
    rec = _copy(base, tmp_path / "bg1", skip=("background",))
    for sub in ("ir", "vis"):
        (rec / "background" / sub).mkdir(parents=True)
        shutil.copy(base / "background" / sub / "000001.png", rec / "background" / sub / "000000.png")
    assert Recording(rec).n_background == {"ir": 1, "vis": 1}
    m = _run(rec, tmp_path / "out")
    m0 = base_figures[1]
    # The laser band the frame holds is ignored by the IR silhouette (pipeline._background_band;
    # on the 2 s 640×480 objects capture it moves spill 5.7 % → 0.26 %; this short one shows
    # 0.29 % either way).
    assert m["dense"]["spill"] <= m0["dense"]["spill"] + 0.01
    assert m["dense"]["coverage"] >= m0["dense"]["coverage"] - 0.02
    assert m["dense"]["p90_abs_error_m"] <= 1.5 * m0["dense"]["p90_abs_error_m"]
    assert m["lines"]["identified_fraction"] >= m0["lines"]["identified_fraction"] - 0.02
    assert m["lines"]["gross_fraction"] <= m0["lines"]["gross_fraction"] + 0.01


# ----------------------------------------------------------------------------------------------
# Timing the contract allows, and what is refused
# ----------------------------------------------------------------------------------------------

def test_a_vis_camera_that_starts_later_than_vis_every_is_a_rig():
    d = rig_to_dict(default_rig(160, 120))
    d["timing"] = {"ir_fps_hz": 30.0, "vis_every": 1, "vis_offset": 2}
    t = rig_from_dict(d).timing
    assert t.vis_count(10) == 8 and t.ir_frame_of_vis(0) == 2
    assert t.vis_frame_of_ir(1) is None and t.vis_frame_of_ir(9) == 7


def test_ir_pngs_of_fewer_than_8_bits_are_refused_naming_the_file(base, tmp_path):
    rec = _copy(base, tmp_path / "ir4", skip=())
    p = rec / "ir" / "000002.png"
    # A 4-bit gray PNG (colour type 0, bit depth 4), two pixels per byte.
    g = (cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) >> 4).astype(np.uint8)
    packed = (g[:, 0::2] << 4) | g[:, 1::2]
    raw = b"".join(b"\0" + packed[y].tobytes() for y in range(H))

    def chunk(tag: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data))

    p.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", W, H, 4, 0, 0, 0, 0))
                  + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))
    with pytest.raises(InputError, match=r"ir/000002\.png: IR frame has 4-bit samples "
                                         r"\(allowed: 8-bit, 16-bit\)"):
        Recording(rec)
