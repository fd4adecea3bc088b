"""Bad input at every entry point: one clear line naming the file, key or option, exit code 2 at
the command line, and no output that passes for complete.

One simulated 160×120 walk capture of 12 IR frames (4 VIS) and its reconstruction are made
once; each test breaks a copy in one way. Every case here was a traceback, a silently wrong
result or an accepted half-written output before the fixes of this file's commit.
"""
from __future__ import annotations

import json
import re
import shutil

import cv2
import numpy as np
import pytest

from irdepth.cli import main
from irdepth.errors import InputError
from irdepth.output import OutputWriter, ReconstructionReader
from irdepth.recording import Recording, RecordingWriter
from irdepth.rig import RigError, Timing, default_rig, load_rig

W, H = 160, 120
N_IR = 12


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    """(recording, reconstruction) of a 12-frame 160×120 walk, made once."""
    from irdepth.sim.simulate import simulate

    root = tmp_path_factory.mktemp("bad_input")
    rec = root / "rec"
    simulate(rec, scene="walk", n_frames=N_IR, rig=default_rig(W, H), seed=0, n_background=3)
    out = root / "out"
    assert main(["reconstruct", str(rec), "-o", str(out), "-q"]) == 0
    return rec, out


@pytest.fixture
def rec(base, tmp_path):
    """A fresh copy of the recording, to break."""
    return shutil.copytree(base[0], tmp_path / "rec")


@pytest.fixture
def out(base, tmp_path):
    """A fresh copy of the reconstruction, to break."""
    return shutil.copytree(base[1], tmp_path / "out")


def _cli(capsys, *argv) -> tuple[int, str]:
    """Exit code and the last line of stderr of ``irdepth ARGV``."""
    rc = main([str(a) for a in argv])
    err = [ln for ln in re.split(r"[\r\n]", capsys.readouterr().err) if ln.strip()]
    return rc, (err[-1] if err else "")


def _truncate(path) -> None:
    b = path.read_bytes()
    path.write_bytes(b[: len(b) // 2])


# -- rig.toml ----------------------------------------------------------------------------------

def test_rig_that_is_not_text_is_one_line_exit_2(rec, capsys):
    """A binary rig.toml was a UnicodeDecodeError traceback."""
    (rec / "rig.toml").write_bytes(b"\xff\xfe\x00garbage")
    rc, last = _cli(capsys, "inspect", rec)
    assert rc == 2
    assert re.search(r"rig\.toml: not a text file \(byte 0 is not UTF-8", last), last


def test_rig_distortion_that_folds_the_image_is_refused(rec):
    """k1 = −50 turns the radial term over at r ≈ 0.08, far inside the image (corner r ≈ 0.69):
    it was accepted, and the reconstruction ran on rays that are not the pixels'."""
    p = rec / "rig.toml"
    p.write_text(p.read_text().replace("distortion = [0.0, 0.0, 0.0, 0.0, 0.0]",
                                       "distortion = [-50.0, 0.0, 0.0, 0.0, 0.0]", 1))
    with pytest.raises(RigError, match=r"rig\.toml: \[ir_camera\] distortion: .* folds the image "
                                       r"over: .* stops growing at r = 0\.08\d+, short of the "
                                       r"image corner's r = 0\.69"):
        load_rig(p)


# -- ground truth --------------------------------------------------------------------------------

@pytest.mark.parametrize("part, index", [("ir_laser", 4), ("vis_shadow", 1)])
def test_broken_extra_truth_mask_is_an_error_not_skipped(rec, part, index):
    """A truncated gt/ir_laser or gt/vis_shadow PNG was read as 'no mask' by evaluation
    (required=False), silently changing the H-line and shadow figures."""
    _truncate(rec / "gt" / part / f"{index:06d}.png")
    r = Recording(rec)
    with pytest.raises(InputError, match=rf"gt/{part}/{index:06d}\.png: truncated PNG"):
        r.gt_extra_mask(part, index, required=False)


def test_eval_with_a_broken_extra_truth_mask_exits_2(base, rec, capsys):
    (rec / "gt" / "ir_laser" / "000004.png").write_bytes(b"not a png")
    rc, last = _cli(capsys, "eval", base[1], rec, "-o", rec.parent / "ev")
    assert rc == 2 and re.search(r"gt/ir_laser/000004\.png: not a PNG file", last), last


def test_vplane_alpha_that_is_not_finite_is_refused(rec):
    lines = (rec / "gt" / "vplanes.csv").read_text().splitlines()
    edge, pol, _ = lines[2].split(",")
    lines[2] = f"{edge},{pol},inf"
    (rec / "gt" / "vplanes.csv").write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=r"vplanes\.csv: line 3: alpha must be a finite number, got 'inf'"):
        Recording(rec)


def test_hplane_beta_that_is_infinite_is_refused(rec):
    lines = (rec / "gt" / "hplane.csv").read_text().splitlines()
    lines[4] = lines[4].split(",")[0] + ",-inf"
    (rec / "gt" / "hplane.csv").write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=r"hplane\.csv: line 5: beta must be finite"):
        Recording(rec)


def test_vplanes_table_without_rows_is_refused(rec):
    """A header alone was read as 'the light casts no plane': truth features came out empty."""
    (rec / "gt" / "vplanes.csv").write_text("edge,polarity,alpha\n")
    with pytest.raises(InputError, match=r"vplanes\.csv: no rows under its header"):
        Recording(rec)


def test_one_colour_frame_among_grey_ones_is_named(rec):
    """One IR frame saved as RGB is converted with the rest; the note named the folder only."""
    p = rec / "ir" / "000005.png"
    cv2.imwrite(str(p), cv2.cvtColor(cv2.imread(str(p), cv2.IMREAD_UNCHANGED), cv2.COLOR_GRAY2BGR))
    with pytest.warns(UserWarning, match=r"ir: IR frames stored as RGB, converted to gray "
                                         r"\(first: 000005\.png\)"):
        Recording(rec)


# -- unfinished or unwritable recordings ----------------------------------------------------------

def test_unfinished_writer_folder_is_not_a_recording(rec):
    """A writer killed half-way leaves REC.partial; when its counts happened to agree it opened
    as a complete recording."""
    partial = rec.rename(rec.with_name("rec.partial"))
    with pytest.raises(InputError, match=r"rec\.partial: an unfinished recording .* rename it"):
        Recording(partial)


def test_recording_writer_names_a_folder_it_cannot_create(tmp_path):
    (tmp_path / "afile").write_text("x")
    with pytest.raises(InputError, match=r"afile/rec: cannot create the recording folder \(Not a directory"):
        RecordingWriter(tmp_path / "afile" / "rec", default_rig(W, H))


def test_recording_writer_refuses_a_recording_without_vis_frames(tmp_path):
    """vis_offset 2 with 2 IR frames pairs no VIS frame: the writer closed it as complete, and
    no reader could open it."""
    rig = default_rig(W, H).replace(timing=Timing(vis_offset=2))
    w = RecordingWriter(tmp_path / "rec", rig)
    for i in range(2):
        w.write_ir(i, np.zeros((H, W), np.uint8))
    w.write_background_ir(0, np.zeros((H, W), np.uint8))
    w.write_background_vis(0, np.zeros((H, W, 3), np.uint8))
    with pytest.raises(InputError, match=r"rec\.partial/vis: no VIS frame pairs with the 2 IR frames"):
        w.close()
    assert not (tmp_path / "rec").exists() and (tmp_path / "rec.partial").is_dir()


# -- outputs -------------------------------------------------------------------------------------

def test_reconstruct_names_an_output_folder_it_cannot_create(base, tmp_path, capsys):
    (tmp_path / "afile").write_text("x")
    rc, last = _cli(capsys, "reconstruct", base[0], "-o", tmp_path / "afile" / "out", "-q")
    assert rc == 2 and re.search(r"afile/out: cannot create the output folder \(Not a directory", last), last


def test_overwrite_drops_the_old_summary_before_the_files(out):
    """Stopped while clearing an old reconstruction (here: an entry of depth/ it cannot delete),
    the writer left the old summary.json vouching for files already deleted."""
    (out / "depth" / "000009.png").mkdir()  # unlink() of a folder fails
    with pytest.raises(OSError):
        OutputWriter(out, overwrite=True)
    with pytest.raises(InputError, match=r"summary\.json: missing"):
        ReconstructionReader(out)


@pytest.mark.parametrize("text, message", [
    (b"[1, 2]", r"summary\.json: expected a JSON object, got list"),
    (b"\xff\xfe{}", r"summary\.json: not valid JSON \('utf-8' codec"),
])
def test_summary_that_is_not_a_json_object_is_refused(out, text, message):
    (out / "summary.json").write_bytes(text)
    with pytest.raises(InputError, match=message):
        ReconstructionReader(out)


@pytest.mark.parametrize("sub, name, message", [
    ("depth", "000002.png", r"depth/000002\.png: missing, but summary\.json lists VIS frame 2"),
    ("lines", "000004.npz", r"lines/000004\.npz: missing, but summary\.json lists IR frame 4"),
])
def test_reconstruction_missing_a_listed_frame_is_refused(out, sub, name, message):
    """A depth or line file lost after the run: evaluation went on with what was left."""
    (out / sub / name).unlink()
    with pytest.raises(InputError, match=message):
        ReconstructionReader(out)


@pytest.mark.parametrize("sub, name, bad, message", [
    ("depth", "000001.png", "truncate", r"depth/000001\.png: truncated PNG"),
    ("depth", "000001.png", np.zeros((H, W), np.uint8), r"depth/000001\.png: 8-bit gray PNG, expected 16-bit gray"),
    ("depth", "000001.png", np.zeros((60, 80), np.uint16), r"depth/000001\.png: 80×60 image, expected 160×120"),
    ("ir_lines", "000002.png", np.zeros((60, 80), np.uint16), r"ir_lines/000002\.png: 80×60 image, expected 160×120"),
    ("vis_mask", "000001.png", "truncate", r"vis_mask/000001\.png: truncated PNG"),
])
def test_reconstruction_frame_that_is_broken_is_refused_at_open(out, sub, name, bad, message):
    """A cut, 8-bit or wrong-size output image: tracebacks (broadcast, NoneType) or, for the
    8-bit depth, millimetres silently read as 0..255."""
    p = out / sub / name
    if isinstance(bad, str):
        _truncate(p)
    else:
        cv2.imwrite(str(p), bad)
    with pytest.raises(InputError, match=message):
        ReconstructionReader(out)


def test_line_archive_that_is_corrupt_is_refused(out):
    _truncate(out / "lines" / "000004.npz")
    r = ReconstructionReader(out)
    with pytest.raises(InputError, match=r"lines/000004\.npz: corrupt line archive \(BadZipFile"):
        r.lines(4)


def test_line_archive_without_depth_is_refused(out):
    p = out / "lines" / "000004.npz"
    with np.load(p) as z:
        arrays = {k: z[k] for k in z.files if k != "depth_m"}
    np.savez(p, **arrays)
    r = ReconstructionReader(out)
    with pytest.raises(InputError, match=r"lines/000004\.npz: lacks depth_m"):
        r.lines(4)


def test_summary_with_a_bad_frame_range_is_refused(out):
    s = json.loads((out / "summary.json").read_text())
    s["ir_frames"] = "all"
    (out / "summary.json").write_text(json.dumps(s))
    with pytest.raises(InputError, match=r"summary\.json: ir_frames: expected \[first, stop\) IR "
                                         r"frame numbers, got 'all'"):
        ReconstructionReader(out)


# -- eval ----------------------------------------------------------------------------------------

def test_eval_refuses_a_file_as_report_folder(base, tmp_path, capsys):
    (tmp_path / "afile").write_text("x")
    rc, last = _cli(capsys, "eval", base[1], base[0], "-o", tmp_path / "afile")
    assert rc == 2 and re.search(r"afile: exists and is not a folder", last), last


def test_eval_refuses_a_reconstruction_that_holds_nothing(base, tmp_path, capsys):
    """A summary.json saying complete, and no frame: evaluation 'passed' on zero pixels."""
    (tmp_path / "o").mkdir()
    (tmp_path / "o" / "summary.json").write_text('{"complete": true}')
    rc, last = _cli(capsys, "eval", tmp_path / "o", base[0])
    assert rc == 2 and re.search(r"o: holds no ir_lines/ or depth/ frames; nothing to evaluate", last), last


def test_os_error_at_the_command_line_is_one_line_naming_the_path(base, tmp_path, capsys):
    """A report folder under a file: a NotADirectoryError traceback."""
    (tmp_path / "afile").write_text("x")
    rc, last = _cli(capsys, "eval", base[1], base[0], "-o", tmp_path / "afile" / "ev")
    assert rc == 2 and re.search(r"irdepth eval: error: .*afile/ev: Not a directory$", last), last


# -- simulate ------------------------------------------------------------------------------------

@pytest.mark.parametrize("args, message", [
    (["--noise", "nan"], r"--noise: must be a number, 0 or more, got nan"),
    (["--sweep-hz", "inf"], r"--sweep-hz: must be a positive number, got inf"),
    (["--stripe-period", "0"], r"--stripe-period: must be at least 2 IR pixels"),
    (["--laser-height", "0"], r"--laser-height: must be a positive number of IR pixels"),
    (["--speed", "0"], r"--speed: must be a positive playback speed"),
    (["--background", "0"], r"--background: a recording needs at least 1 background frame"),
    (["--frames", "0"], r"--frames: must be 1 or more, got 0"),
    (["--width", "100000", "--height", "100000"], r"--width/--height: 100000x100000 is too large"),
])
def test_simulate_refuses_impossible_options(tmp_path, capsys, args, message):
    """Each was a recording written as complete (noise, sweep, laser height, speed), a
    traceback (stripe period, size), or an error only after rendering, naming no option."""
    argv = ["simulate", "--frames", "3", "--width", "160", "--height", "120", "-o", tmp_path / "r", *args]
    if "--frames" in args:
        argv[1:3] = []
    rc, last = _cli(capsys, *argv)
    assert rc == 2 and re.search(message, last), last
    assert not (tmp_path / "r").exists()


# -- calibrate -----------------------------------------------------------------------------------

def test_calib_settings_that_are_not_text_are_one_line_exit_2(tmp_path, capsys):
    """A binary calib.toml was a UnicodeDecodeError traceback."""
    (tmp_path / "calib").mkdir()
    (tmp_path / "calib" / "calib.toml").write_bytes(b"\xff\xfe[board]")
    rc, last = _cli(capsys, "calibrate", tmp_path, "-o", tmp_path / "rig.toml")
    assert rc == 2 and re.search(r"calib/calib\.toml: not a text file \(byte 0 is not UTF-8\)", last), last


def test_calib_board_key_misspelt_is_named(tmp_path):
    """border_m for border_mm was dropped in silence (the board read as borderless)."""
    from irdepth.calibrate import load_captures

    (tmp_path / "calib").mkdir()
    (tmp_path / "calib" / "calib.toml").write_text(
        "[board]\ninner_corners = [9, 6]\nsquare_mm = 40\nborder_m = 40\n")
    with pytest.warns(UserWarning, match=r"calib\.toml: \[board\] border_m: unknown key, ignored "
                                         r"\(did you mean 'border_mm'\?\)"):
        cs = load_captures(tmp_path)
    assert cs.board.border_m == 0.0


# -- the reconstruction's settings ---------------------------------------------------------------

@pytest.mark.parametrize("change, message", [
    (dict(densify_method="nearest"), r"ReconstructConfig\.densify_method: must be None or one of guided"),
    (dict(identify=None), r"ReconstructConfig\.identify: must be an IdentifyConfig, got None"),
])
def test_reconstruct_refuses_settings_before_writing_a_frame(base, tmp_path, change, message):
    """An unknown interpolator failed at the first VIS frame, with IR frames already written;
    identify=None was a TypeError traceback."""
    from irdepth.pipeline import ReconstructConfig, reconstruct

    out = OutputWriter(tmp_path / "o")
    with pytest.raises(InputError, match=message):
        reconstruct(Recording(base[0]), out, config=ReconstructConfig(**change))
    assert not any((tmp_path / "o" / "ir_lines").iterdir())


@pytest.mark.parametrize("args, message", [
    (["--seconds", "0"], r"--seconds: must be a positive number, got 0\.0"),
    (["--scene", "nosuch"], r"--scene: unknown scene 'nosuch'"),
    (["--width", "10", "--height", "10"], r"--width/--height: 10x10 is outside 32x24"),
])
def test_demo_refuses_impossible_options(tmp_path, capsys, args, message):
    """Seconds and scene were ValueError tracebacks; 10×10 (refused by simulate) ran."""
    rc, last = _cli(capsys, "demo", "-o", tmp_path / "d", "--seconds", "0.1", "--width", "160",
                    "--height", "120", *args)
    assert rc == 2 and re.search(message, last), last
    assert not (tmp_path / "d").exists()


def test_recording_given_a_rig_path_instead_of_a_rig_says_so(base):
    """Recording(rec, rig="rig.toml") was an AttributeError deep in the reader."""
    with pytest.raises(InputError, match=r"rig must be a Rig \(load_rig\(path\) reads a rig\.toml\), got str"):
        Recording(base[0], rig=str(base[0] / "rig.toml"))


def test_simulate_error_has_a_line_of_its_own(base, capsys):
    """The progress bar was left open, and the error was printed at the end of its line."""
    assert main(["simulate", "--frames", "3", "--width", "160", "--height", "120", "-o", str(base[0])]) == 2
    err = capsys.readouterr().err
    assert re.search(r"(^|\n)irdepth simulate: error: .*rec: output folder exists and is not empty", err), err


def test_inspect_decode_finds_a_frame_whose_data_is_corrupt(rec, capsys):
    """Bytes flipped inside a frame's compressed data pass the header checks: inspect said the
    recording was fine, and only a reconstruction stopped at that frame."""
    p = rec / "ir" / "000005.png"
    b = bytearray(p.read_bytes())
    i = b.index(b"IDAT") + 14
    for k in range(i, len(b) - 40, 7):
        b[k] ^= 0x5A
    p.write_bytes(bytes(b))
    assert _cli(capsys, "inspect", rec)[0] == 0  # headers only: whole
    rc, last = _cli(capsys, "inspect", "--decode", rec)
    assert rc == 2 and re.search(r"ir/000005\.png: corrupt or unreadable PNG \(decoding failed\)", last), last


def test_no_stale_report_after_a_new_reconstruction_or_a_failed_eval(base, rec, out, tmp_path, capsys):
    """reconstruct --overwrite kept OUT/eval/report.html and metrics.json of the outputs it
    replaced; an eval that failed half-way kept the previous run's."""
    assert _cli(capsys, "eval", out, base[0])[0] == 0
    assert (out / "eval" / "report.html").is_file()
    OutputWriter(out, overwrite=True)
    assert not (out / "eval" / "report.html").exists() and not (out / "eval" / "metrics.json").exists()
    ev = tmp_path / "ev"
    assert _cli(capsys, "eval", base[1], rec, "-o", ev)[0] == 0
    _truncate(rec / "gt" / "ir_laser" / "000007.png")  # met half-way through the evaluation
    rc, last = _cli(capsys, "eval", base[1], rec, "-o", ev)
    assert rc == 2 and re.search(r"ir_laser/000007\.png: truncated PNG", last), last
    assert not (ev / "report.html").exists() and not (ev / "metrics.json").exists()
