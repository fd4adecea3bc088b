"""Recording writer and reader: round trips (PNG and video), every refusal by message, inspect."""
from __future__ import annotations

import json
import shutil
import warnings

import cv2
import numpy as np
import pytest

from irdepth.cli import main
from irdepth.errors import InputError
from irdepth.recording import VPLANE_DTYPE, Recording, RecordingWarning, RecordingWriter
from irdepth.rig import RigError, Timing, default_rig, load_rig

W, H = 64, 48
N_IR = 7                 # vis_every 3, vis_offset 0 → VIS frames at IR 0, 3, 6
N_VIS = 3
MJPG_MEAN_ERR = 3.0      # grey levels: mean |decoded − written| allowed for MJPG on smooth frames
DEPTH_ROUND_M = 0.0005   # gt depth is stored in whole millimetres


def _ir_image(i: int, dtype=np.uint8) -> np.ndarray:
    """A smooth frame whose mean (30 + 25 i grey levels) identifies its index."""
    x = np.linspace(-10.0, 10.0, W)[None, :] + np.linspace(-5.0, 5.0, H)[:, None]
    img = 30.0 + 25.0 * i + x
    if dtype == np.uint16:
        return (img * 200).astype(np.uint16)
    return img.astype(np.uint8)


def _vis_image(k: int) -> np.ndarray:
    rgb = np.zeros((H, W, 3), np.uint8)
    rgb[..., 0] = 200 - 40 * k          # red decreases with k
    rgb[..., 1] = 60
    rgb[..., 2] = 20 + 50 * k           # blue increases with k
    rgb[:, : W // 2, 1] = 120
    return rgb


def _depth(i: int) -> np.ndarray:
    rng = np.random.default_rng(1234 + i)
    d = rng.uniform(0.5, 4.0, (H, W))
    d[:5] = 0.0
    d[5:8] = np.nan
    return d


def write_recording(path, *, ir_dtype=np.uint8, rig=None, gt=True) -> dict:
    """Write the small test recording; returns what was written."""
    rig = rig or default_rig(W, H)
    truth = {"ir": [], "vis": [], "depth": [], "mask": [], "beta": [], "vplanes": []}
    with RecordingWriter(path, rig) as w:
        for i in reversed(range(N_IR)):                    # any order is allowed
            img = _ir_image(i, ir_dtype)
            w.write_ir(i, img)
            if gt:
                mask = np.zeros((H, W), bool)
                mask[10:20, i:i + 10] = True
                w.write_gt_ir(i, _depth(i), mask)
        for k in range(N_VIS):
            w.write_vis(k, _vis_image(k))
            if gt:
                w.write_gt_vis(k, _depth(100 + k), np.eye(H, W, dtype=bool))
        for j in range(2):
            w.write_background_ir(j, _ir_image(0, ir_dtype))
            w.write_background_vis(j, _vis_image(0))
        if gt:
            betas = [0.1 + 0.01 * i + 1e-13 for i in range(N_IR)]
            planes = [(e, 1 if e % 2 == 0 else -1, 0.3 - 0.0123456789012345 * e) for e in range(9)]
            w.write_hplane(list(enumerate(betas)))
            w.write_vplanes(planes)
            w.write_extra("gt/meta.json", json.dumps({"seed": 1234}))
            truth["beta"], truth["vplanes"] = betas, planes
    return truth


@pytest.fixture
def rec(tmp_path):
    path = tmp_path / "rec"
    write_recording(path)
    return path


# ----------------------------------------------------------------------------------------------
# Round trips
# ----------------------------------------------------------------------------------------------

@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
def test_png_round_trip_is_exact(tmp_path, dtype):
    path = tmp_path / "rec"
    truth = write_recording(path, ir_dtype=dtype)
    assert not (tmp_path / "rec.partial").exists()
    with warnings.catch_warnings():
        warnings.simplefilter("error")                    # a clean recording gives no warning
        r = Recording(path)
    assert (r.n_ir, r.n_vis, r.has_gt) == (N_IR, N_VIS, True)
    assert r.rig == default_rig(W, H) == load_rig(path / "rig.toml")
    assert r.ir_bit_depth == (16 if dtype == np.uint16 else 8)
    for i in range(N_IR):
        f = r.ir_frame(i)
        assert f.dtype == dtype and f.shape == (H, W)
        np.testing.assert_array_equal(f, _ir_image(i, dtype))
    for k in range(N_VIS):
        np.testing.assert_array_equal(r.vis_frame(k), _vis_image(k))
    # RGB in memory, BGR order only on disk as OpenCV stores it.
    on_disk = cv2.imread(str(path / "vis" / "000001.png"), cv2.IMREAD_UNCHANGED)
    assert on_disk[0, 0].tolist() == [70, 120, 160]      # B, G, R of _vis_image(1)
    assert r.vis_frame(1)[0, 0].tolist() == [160, 120, 70]
    # Streaming iterators yield the same frames, in order, within the bounds given.
    got = [(i, f) for i, f in r.iter_ir(2, 5)]
    assert [i for i, _ in got] == [2, 3, 4]
    np.testing.assert_array_equal(got[1][1], _ir_image(3, dtype))
    assert [k for k, _ in r.iter_vis()] == [0, 1, 2]
    # Background stacks.
    assert r.background_ir().shape == (2, H, W) and r.background_ir().dtype == dtype
    np.testing.assert_array_equal(r.background_vis()[1], _vis_image(0))
    # Pairing through rig.timing.
    assert [r.vis_frame_of_ir(i) for i in range(N_IR)] == [0, None, None, 1, None, None, 2]
    assert [r.ir_frame_of_vis(k) for k in range(N_VIS)] == [0, 3, 6]
    # Ground truth: depth to the millimetre, no surface → 0, masks exact, CSVs exact.
    for i in (0, 4):
        want = np.nan_to_num(_depth(i), nan=0.0)
        got_d = r.gt_ir_depth_m(i)
        assert got_d.dtype == np.float64
        assert np.abs(got_d - want).max() <= DEPTH_ROUND_M + 1e-12
        assert (got_d[:8] == 0).all() and (got_d[8:] > 0).all()
        m = r.gt_ir_mask(i)
        assert m.dtype == bool and m.sum() == 100 and m[10, i] and not m[9, i]
    assert np.abs(r.gt_vis_depth_m(2) - np.nan_to_num(_depth(102))).max() <= DEPTH_ROUND_M + 1e-12
    np.testing.assert_array_equal(r.gt_vis_mask(1), np.eye(H, W, dtype=bool))
    assert r.gt_hplane().tolist() == truth["beta"]                       # repr precision
    vp = r.gt_vplanes()
    assert vp.dtype == VPLANE_DTYPE
    assert [tuple(x.item() for x in row) for row in vp] == truth["vplanes"]
    assert (path / "gt" / "meta.json").read_text() == '{"seed": 1234}'
    d = r.describe()
    assert d["ir"]["frames"] == N_IR and d["vis"]["frames"] == N_VIS
    assert d["background"] == {"ir": 2, "vis": 2}
    assert d["gt"]["parts"] == ["ir_depth", "ir_mask", "vis_depth", "vis_mask", "hplane", "vplanes"]
    assert d["gt"]["beta_min"] == truth["beta"][0] and d["gt"]["vplanes"] == 9
    assert d["rig"]["strip_depth_m"] == pytest.approx(2.2, abs=1e-12)
    json.dumps(d, allow_nan=False)                        # JSON-ready


def test_gt_depth_is_rounded_and_clipped(tmp_path):
    rig = default_rig(W, H)
    d = np.full((H, W), 1.0)
    d[0, :4] = [0.0014, 0.0016, -3.0, np.inf]
    d[1, :2] = [70.0, 65.535]
    with RecordingWriter(tmp_path / "r", rig, check=False) as w:
        w.write_gt_ir(0, d, np.zeros((H, W), bool))
    mm = cv2.imread(str(tmp_path / "r" / "gt" / "ir_depth" / "000000.png"), cv2.IMREAD_UNCHANGED)
    assert mm.dtype == np.uint16
    assert mm[0, :4].tolist() == [1, 2, 0, 0] and mm[1, :2].tolist() == [65535, 65535]
    assert mm[2, 0] == 1000


def _to_video(path, name, frames, *, colour):
    vw = cv2.VideoWriter(str(path / name), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (W, H),
                         isColor=True)
    assert vw.isOpened()
    for f in frames:
        vw.write(cv2.cvtColor(f, cv2.COLOR_RGB2BGR) if colour else cv2.cvtColor(f, cv2.COLOR_GRAY2BGR))
    vw.release()


def test_video_round_trip_is_close(rec):
    shutil.rmtree(rec / "ir")
    shutil.rmtree(rec / "vis")
    _to_video(rec, "ir.avi", [_ir_image(i) for i in range(N_IR)], colour=False)
    _to_video(rec, "vis.avi", [_vis_image(k) for k in range(N_VIS)], colour=True)
    with Recording(rec) as r:
        assert (r.n_ir, r.n_vis) == (N_IR, N_VIS)
        assert r.storage == {"ir": "video", "vis": "video"}
        seq = [f for _, f in r.iter_ir()]
        for i, f in enumerate(seq):
            assert f.shape == (H, W) and f.dtype == np.uint8
            err = np.abs(f.astype(float) - _ir_image(i)).mean()
            assert err < MJPG_MEAN_ERR, (i, err)
        # Random access (seeking backwards and forwards) returns the same decoded frames.
        for i in (5, 1, 6, 0, 3):
            np.testing.assert_array_equal(r.ir_frame(i), seq[i])
        for k in (2, 0, 1):
            v = r.vis_frame(k)
            assert v.shape == (H, W, 3)
            err = np.abs(v.astype(float) - _vis_image(k)).mean(axis=(0, 1))
            assert (err < 2 * MJPG_MEAN_ERR).all(), (k, err)   # per channel: RGB order kept
        assert r.describe()["ir"]["source"] == "ir.avi"


def test_video_of_wrong_size_is_refused(rec):
    shutil.rmtree(rec / "ir")
    vw = cv2.VideoWriter(str(rec / "ir.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (32, 24))
    for _ in range(3):
        vw.write(np.zeros((24, 32, 3), np.uint8))
    vw.release()
    with pytest.raises(InputError, match=r"ir\.avi: IR video is 32×24 but the rig's ir_camera is 64×48"):
        Recording(rec)


def test_corrupt_video_is_refused(rec):
    shutil.rmtree(rec / "ir")
    (rec / "ir.mp4").write_bytes(b"this is not a video at all" * 10)
    with pytest.raises(InputError, match=r"ir\.mp4: cannot open as a video"):
        Recording(rec)


# ----------------------------------------------------------------------------------------------
# Refusals, by message
# ----------------------------------------------------------------------------------------------

def test_truncated_png_is_named_at_open(rec):
    p = rec / "ir" / "000003.png"
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match=r"ir/000003\.png: truncated PNG"):
        Recording(rec)


def test_zero_byte_frame_is_named(rec):
    (rec / "vis" / "000002.png").write_bytes(b"")
    with pytest.raises(InputError, match=r"vis/000002\.png: empty file \(0 bytes\)"):
        Recording(rec)


def test_not_a_png_is_named(rec):
    (rec / "ir" / "000001.png").write_bytes(b"GIF89a" + b"\0" * 100)
    with pytest.raises(InputError, match=r"ir/000001\.png: not a PNG file"):
        Recording(rec)


def test_corrupt_png_data_is_named_when_read(rec):
    p = rec / "ir" / "000005.png"
    data = bytearray(p.read_bytes())
    data[60:80] = b"\0" * 20                         # inside IDAT; header and IEND intact
    p.write_bytes(bytes(data))
    r = Recording(rec)                               # cheap checks at open pass
    np.testing.assert_array_equal(r.ir_frame(4), _ir_image(4))
    with pytest.raises(InputError, match=r"ir/000005\.png: corrupt or unreadable PNG"):
        r.ir_frame(5)
    with pytest.raises(InputError, match=r"ir/000005\.png"):
        list(r.iter_ir())


def test_gap_names_the_first_missing_frame(rec):
    (rec / "ir" / "000004.png").unlink()
    (rec / "ir" / "000002.png").unlink()
    with pytest.raises(InputError, match=r"ir/000002\.png: missing IR frame 2 \(frames must be "
                                         r"numbered from 0 without gaps; 5 found, highest 6\)"):
        Recording(rec)


def test_wrong_frame_size_names_frame_and_sizes(rec):
    cv2.imwrite(str(rec / "ir" / "000001.png"), np.zeros((24, 32), np.uint8))
    with pytest.raises(InputError, match=r"ir/000001\.png: IR frame is 32×24 but the rig's "
                                         r"ir_camera is 64×48"):
        Recording(rec)


def test_rig_override_checks_sizes_against_it(rec):
    with pytest.raises(InputError, match=r"ir/000000\.png: IR frame is 64×48 but the rig's "
                                         r"ir_camera is 80×60"):
        Recording(rec, rig=default_rig(80, 60))
    calibrated = default_rig(W, H).replace(timing=Timing(ir_fps_hz=60.0, vis_every=3, vis_offset=0))
    r = Recording(rec, rig=calibrated)
    assert r.rig.timing.ir_fps_hz == 60.0 and r.describe()["ir"]["duration_s"] == N_IR / 60.0


def test_mixed_bit_depths_are_refused(rec):
    cv2.imwrite(str(rec / "ir" / "000002.png"), _ir_image(2, np.uint16))
    with pytest.raises(InputError, match=r"ir/000002\.png: IR frame is 16-bit but 000000\.png is 8-bit"):
        Recording(rec)


def test_fewer_vis_frames_warn_and_reduce(rec):
    for sub in ("vis", "gt/vis_depth", "gt/vis_mask"):
        (rec / sub / "000002.png").unlink()
    with pytest.warns(RecordingWarning, match=r"vis: 2 VIS frames but 7 IR frames with "
                                              r"vis_every=3, vis_offset=0 need 3"):
        r = Recording(rec)
    assert r.n_vis == 2 and r.vis_frame_of_ir(6) is None and r.vis_frame_of_ir(3) == 1
    with pytest.raises(IndexError):
        r.vis_frame(2)


def test_extra_vis_frames_warn_and_are_ignored(rec):
    shutil.copy(rec / "vis" / "000002.png", rec / "vis" / "000003.png")
    shutil.copy(rec / "gt" / "vis_depth" / "000002.png", rec / "gt" / "vis_depth" / "000003.png")
    shutil.copy(rec / "gt" / "vis_mask" / "000002.png", rec / "gt" / "vis_mask" / "000003.png")
    with pytest.warns(RecordingWarning, match=r"pair with 3; the last 1 are ignored"):
        r = Recording(rec)
    assert r.n_vis == 3 and [k for k, _ in r.iter_vis()] == [0, 1, 2]


def test_no_vis_frames_is_an_error(rec):
    shutil.rmtree(rec / "vis")
    with pytest.raises(InputError, match=r"rec: no VIS frames"):
        Recording(rec)


def test_no_ir_frames_is_an_error(rec):
    shutil.rmtree(rec / "ir")
    (rec / "ir").mkdir()
    with pytest.raises(InputError, match=r"rec: no IR frames"):
        Recording(rec)


def test_missing_background_is_an_error(rec):
    shutil.rmtree(rec / "background" / "vis")
    with pytest.raises(InputError, match=r"background/vis: no background frames"):
        Recording(rec)


def test_missing_rig_is_an_error(rec):
    (rec / "rig.toml").unlink()
    with pytest.raises(RigError, match=r"rig\.toml: file not found"):
        Recording(rec)


def test_invalid_rig_is_an_error(rec):
    text = (rec / "rig.toml").read_text().replace("fx_px = 58.0", "fx_px = -58.0", 1)
    (rec / "rig.toml").write_text(text)
    with pytest.raises(RigError, match=r"rig\.toml: \[ir_camera\] fx_px: must be positive"):
        Recording(rec)


def test_gt_with_wrong_count_is_an_error(rec):
    (rec / "gt" / "ir_depth" / "000006.png").unlink()
    with pytest.raises(InputError, match=r"gt/ir_depth: 6 frames but the recording has 7 IR frames"):
        Recording(rec)


def test_gt_hplane_missing_rows_are_nan_with_a_warning(rec):
    lines = (rec / "gt" / "hplane.csv").read_text().splitlines()
    (rec / "gt" / "hplane.csv").write_text("\n".join(lines[:1] + lines[2:]) + "\n")   # drop frame 0
    with pytest.warns(RecordingWarning, match=r"hplane\.csv: no row for 1 of the 7 IR frames"):
        r = Recording(rec)
    beta = r.gt_hplane()
    assert np.isnan(beta[0]) and np.isfinite(beta[1:]).all()


def test_gt_vplanes_bad_polarity_is_an_error(rec):
    (rec / "gt" / "vplanes.csv").write_text("edge,polarity,alpha\n0,1,0.3\n1,0,0.28\n")
    with pytest.raises(InputError, match=r"vplanes\.csv: line 3: polarity must be \+1 or -1, got 0"):
        Recording(rec)


def test_without_gt(tmp_path):
    write_recording(tmp_path / "r", gt=False)
    r = Recording(tmp_path / "r")
    assert not r.has_gt and r.gt_parts == () and r.describe()["gt"] is None
    with pytest.raises(InputError, match=r"gt/ir_depth: this recording has no ground truth"):
        r.gt_ir_depth_m(0)


# ----------------------------------------------------------------------------------------------
# Writer
# ----------------------------------------------------------------------------------------------

def test_writer_leaves_partial_after_an_exception(tmp_path):
    out = tmp_path / "rec"
    with pytest.raises(RuntimeError, match="simulator crashed"):
        with RecordingWriter(out, default_rig(W, H)) as w:
            w.write_ir(0, _ir_image(0))
            raise RuntimeError("simulator crashed")
    assert not out.exists()
    assert (tmp_path / "rec.partial" / "ir" / "000000.png").is_file()
    assert (tmp_path / "rec.partial" / "rig.toml").is_file()
    with pytest.raises(InputError, match=r"no such recording folder"):
        Recording(out)
    # A new writer replaces the leftover and completes.
    write_recording(out)
    assert Recording(out).n_ir == N_IR and not (tmp_path / "rec.partial").exists()


def test_writer_refuses_non_empty_output(tmp_path):
    out = tmp_path / "rec"
    out.mkdir()
    (out / "notes.txt").write_text("precious")
    with pytest.raises(InputError, match=r"rec: output folder exists and is not empty"):
        RecordingWriter(out, default_rig(W, H))
    with pytest.raises(InputError, match=r"not overwriting a non-empty folder that does not look "
                                         r"like a recording"):
        RecordingWriter(out, default_rig(W, H), overwrite=True)
    assert (out / "notes.txt").read_text() == "precious"
    assert not (tmp_path / "rec.partial").exists()


def test_writer_overwrites_a_recording_when_allowed(rec):
    (rec / "ir" / "000099.png").write_bytes(b"stale")
    with pytest.raises(InputError, match="not empty"):
        write_recording(rec)
    with RecordingWriter(rec, default_rig(W, H), overwrite=True) as w:
        w.write_ir(0, _ir_image(0, np.uint16))
        w.write_vis(0, _vis_image(0))
        w.write_background_ir(0, _ir_image(0))
        w.write_background_vis(0, _vis_image(0))
    r = Recording(rec)
    assert (r.n_ir, r.n_vis, r.has_gt, r.ir_bit_depth) == (1, 1, False, 16)
    assert not (rec / "ir" / "000099.png").exists()


def test_writer_checks_sizes_and_dtypes(tmp_path):
    w = RecordingWriter(tmp_path / "rec", default_rig(W, H))
    with pytest.raises(InputError, match=r"IR frame 3: shape \(48, 63\) differs from the rig's "
                                         r"ir_camera \(48, 64\)"):
        w.write_ir(3, np.zeros((H, W - 1), np.uint8))
    with pytest.raises(InputError, match=r"IR frame 0: dtype float32 not allowed"):
        w.write_ir(0, np.zeros((H, W), np.float32))
    with pytest.raises(InputError, match=r"VIS frame 1: shape \(48, 64\) differs from the rig's "
                                         r"vis_camera \(48, 64, 3\)"):
        w.write_vis(1, np.zeros((H, W), np.uint8))
    with pytest.raises(InputError, match=r"gt IR frame 2: mask shape \(4, 4\) differs"):
        w.write_gt_ir(2, np.zeros((H, W)), np.zeros((4, 4), bool))
    with pytest.raises(InputError, match=r"polarity must be \+1 or -1, got 0"):
        w.write_vplanes([(0, 0, 0.1)])
    with pytest.raises(InputError, match=r"frame index must be a non-negative integer, got -1"):
        w.write_ir(-1, np.zeros((H, W), np.uint8))
    with pytest.raises(InputError, match=r"extra file path must be relative"):
        w.write_extra("../escape.txt", "x")


def test_writer_refuses_an_incomplete_recording_on_close(tmp_path):
    out = tmp_path / "rec"
    with pytest.raises(InputError, match=r"vis: 2 VIS frames written but 7 IR frames need 3"):
        with RecordingWriter(out, default_rig(W, H)) as w:
            for i in range(N_IR):
                w.write_ir(i, _ir_image(i))
            for k in range(2):
                w.write_vis(k, _vis_image(k))
            w.write_background_ir(0, _ir_image(0))
            w.write_background_vis(0, _vis_image(0))
    assert not out.exists() and (tmp_path / "rec.partial").is_dir()
    with pytest.raises(InputError, match=r"ir/000001\.png: frame 1 was never written"):
        with RecordingWriter(out, default_rig(W, H)) as w:
            w.write_ir(0, _ir_image(0))
            w.write_ir(2, _ir_image(2))


def test_csv_floats_keep_full_precision(tmp_path):
    with RecordingWriter(tmp_path / "r", default_rig(W, H), check=False) as w:
        w.write_hplane([(0, 0.1 + 0.2), (1, -1e-17)])
        w.write_vplanes([(3, -1, 1 / 3)])
    assert (tmp_path / "r" / "gt" / "hplane.csv").read_text() == \
        "ir_frame,beta\n0,0.30000000000000004\n1,-1e-17\n"
    assert (tmp_path / "r" / "gt" / "vplanes.csv").read_text() == \
        "edge,polarity,alpha\n3,-1,0.3333333333333333\n"


# ----------------------------------------------------------------------------------------------
# irdepth inspect
# ----------------------------------------------------------------------------------------------

def test_inspect_prints_counts(rec, capsys):
    assert main(["inspect", str(rec)]) == 0
    out = capsys.readouterr().out
    assert "7 frames at 30 Hz (0.23 s), 64×48, 8-bit gray, png" in out
    assert "VIS         3 frames (expected 3: IR frame 3·k + 0)" in out
    assert "background  2 IR, 2 VIS" in out
    assert "9 planes (5 rising, 4 falling)" in out
    assert "strip columns 1..4 at depth 2.2 m" in out


def test_inspect_json(rec, capsys):
    assert main(["inspect", str(rec), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["ir"]["frames"] == N_IR and d["vis"]["frames"] == N_VIS
    assert d["gt"]["hplane_rows"] == N_IR and d["rig"]["sx_m"] == 0.45


def test_inspect_broken_recording_exits_2_with_one_line(rec, capsys):
    (rec / "ir" / "000004.png").unlink()
    assert main(["inspect", str(rec)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("irdepth inspect: error: ") and "\n" not in err
    assert err.endswith("ir/000004.png: missing IR frame 4 (frames must be numbered from 0 "
                        "without gaps; 6 found, highest 6)")
