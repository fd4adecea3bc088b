"""The whole pipeline on a short simulated capture: outputs, figures against the truth, errors."""
from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from irdepth.cli import main as cli_main
from irdepth.evaluate import depth_edge_mask, evaluate_sequence, line_depth_split, line_pixel_truth
from irdepth.output import OutputWriter, ReconstructionReader, read_ply
from irdepth.pipeline import ReconstructConfig, reconstruct
from irdepth.recording import Recording
from irdepth.rig import default_rig
from irdepth.sim.simulate import simulate

W, H = 320, 240
N = 24


@pytest.fixture(scope="module")
def rec_path(tmp_path_factory):
    p = tmp_path_factory.mktemp("pipe") / "objects"
    simulate(p, scene="objects", n_frames=N, rig=default_rig(W, H), n_background=3)
    return p


@pytest.fixture(scope="module")
def offline(rec_path, tmp_path_factory):
    out = tmp_path_factory.mktemp("pipe") / "out"
    summary = reconstruct(Recording(rec_path), OutputWriter(out), config=ReconstructConfig(ply=True))
    return out, summary


def test_outputs_follow_the_contract(rec_path, offline):
    out, summary = offline
    rec = Recording(rec_path)
    assert summary["complete"] and summary["n_ir"] == N and summary["n_vis"] == rec.n_vis
    depth = sorted(p.name for p in (out / "depth").glob("*.png"))
    assert depth == [f"{k:06d}.png" for k in range(rec.n_vis)]
    lines = sorted(p.name for p in (out / "ir_lines").glob("*.png"))
    assert lines == [f"{i:06d}.png" for i in range(N)]
    d = cv2.imread(str(out / "depth" / "000003.png"), cv2.IMREAD_UNCHANGED)
    assert d.dtype == np.uint16 and d.shape == (H, W)
    li = cv2.imread(str(out / "ir_lines" / "000005.png"), cv2.IMREAD_UNCHANGED)
    assert li.dtype == np.uint16 and li.shape == (H, W)
    # Sparse depths are metric depths of the scene (1.5–4 m), not garbage.
    assert (li > 0).sum() > 200 and 1500 < np.median(li[li > 0]) < 4000
    s = json.loads((out / "summary.json").read_text())
    assert len(s["frames"]) == N and "lines" in s["frames"][0]
    assert not list(out.rglob(".*.tmp"))  # no half-written file left behind


def test_point_cloud_matches_depth(offline, rec_path):
    out, _ = offline
    rec = Recording(rec_path)
    pts, rgb = read_ply(out / "cloud" / "000002.ply")
    d = cv2.imread(str(out / "depth" / "000002.png"), cv2.IMREAD_UNCHANGED)
    assert len(pts) == int((d > 0).sum())
    # Re-projecting the cloud lands on the pixels it came from, at their depth.
    uv = rec.rig.vis_camera.project(pts.astype(np.float64))
    u, v = np.round(uv[:, 0]).astype(int), np.round(uv[:, 1]).astype(int)
    assert np.abs(pts[:, 2] - d[v, u] / 1000.0).max() < 1e-3
    assert (rgb == rec.vis_frame(2)[v, u]).all()


def test_causal_mode_writes_every_frame(rec_path, tmp_path):
    s = reconstruct(Recording(rec_path), OutputWriter(tmp_path / "c"), config=ReconstructConfig(causal=True, preview=False))
    assert s["complete"] and s["causal"]
    assert len(list((tmp_path / "c" / "depth").glob("*.png"))) == Recording(rec_path).n_vis


def test_live_with_a_short_delay_keeps_most_of_the_offline_identification(rec_path, offline, tmp_path):
    # Measured on this capture (objects, 320x240, 24 frames): identified 0.954 offline (lag 15),
    # 0.944 with a 3-frame delay, 0.847 causal; gross 2.1-2.2 % in all three.
    assert cli_main(["reconstruct", str(rec_path), "-o", str(tmp_path / "d"), "--lag-frames", "3", "-q"]) == 0
    s = json.loads((tmp_path / "d" / "summary.json").read_text())
    assert s["lag_frames"] == 3 and offline[1]["lag_frames"] > 3
    rec = Recording(rec_path)
    delayed = evaluate_sequence(ReconstructionReader(tmp_path / "d"), rec)["lines"]
    full = evaluate_sequence(ReconstructionReader(offline[0]), rec)["lines"]
    assert delayed["identified_fraction"] >= 0.92
    assert delayed["identified_fraction"] >= full["identified_fraction"] - 0.03
    assert delayed["gross_fraction"] <= 0.03
    assert cli_main(["reconstruct", str(rec_path), "-o", str(tmp_path / "e"), "--lag-frames", "-1", "-q"]) == 2


def test_no_motion_switches_the_motion_step_off(rec_path, tmp_path):
    assert cli_main(["reconstruct", str(rec_path), "-o", str(tmp_path / "m"), "--no-motion",
                     "--frames", "0:9", "-q"]) == 0
    s = json.loads((tmp_path / "m" / "summary.json").read_text())
    assert s["config"]["identify"]["motion"] is False
    assert all(c["by_method"].get("motion", 0) == 0 for c in s["frames"])


def test_frame_range(rec_path, tmp_path):
    assert cli_main(["reconstruct", str(rec_path), "-o", str(tmp_path / "r"), "--frames", "6:13", "-q"]) == 0
    s = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert s["ir_frames"] == [6, 13] and s["n_ir"] == 7
    # VIS frames exposed with IR frames 6, 9, 12 -> k = 2, 3, 4
    assert sorted(p.stem for p in (tmp_path / "r" / "depth").glob("*.png")) == ["000002", "000003", "000004"]


def test_refuses_non_empty_output(rec_path, tmp_path, capsys):
    (tmp_path / "o").mkdir()
    (tmp_path / "o" / "notes.txt").write_text("mine")
    assert cli_main(["reconstruct", str(rec_path), "-o", str(tmp_path / "o"), "-q"]) == 2
    err = capsys.readouterr().err
    assert "not empty" in err and len(err.strip().splitlines()) == 1
    assert (tmp_path / "o" / "notes.txt").read_text() == "mine"


def test_bad_inputs_give_one_line(tmp_path, capsys):
    assert cli_main(["reconstruct", str(tmp_path / "nowhere"), "-o", str(tmp_path / "o")]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert cli_main(["eval", str(tmp_path / "nowhere"), str(tmp_path / "nowhere")]) == 2
    assert "not found" in capsys.readouterr().err


def test_eval_writes_report_and_refuses_mismatch(offline, rec_path, tmp_path, capsys):
    out, _ = offline
    assert cli_main(["eval", str(out), str(rec_path), "-o", str(tmp_path / "ev")]) == 0
    m = json.loads((tmp_path / "ev" / "metrics.json").read_text())
    assert {"lines", "hline", "dense", "vis_mask", "per_ir", "per_vis"} <= set(m)
    assert len(m["per_vis"]) == Recording(rec_path).n_vis
    html = (tmp_path / "ev" / "report.html").read_text()
    assert "dense_curves.png" in html and (tmp_path / "ev" / "dense_curves.png").stat().st_size > 1000
    # A recording of another size does not belong to this reconstruction.
    other = tmp_path / "other"
    simulate(other, scene="planes", n_frames=3, rig=default_rig(160, 120), n_background=1)
    assert cli_main(["eval", str(out), str(other), "-o", str(tmp_path / "ev2")]) == 2
    err = capsys.readouterr().err
    assert "covers IR frames 0:24" in err and len(err.strip().splitlines()) == 1


def test_metrics_are_the_evaluators(offline, rec_path):
    # The figures eval reports are recomputed here from the files, by hand, for one VIS frame.
    out, _ = offline
    rec = Recording(rec_path)
    m = evaluate_sequence(ReconstructionReader(out), rec)
    k = 4
    d = cv2.imread(str(out / "depth" / f"{k:06d}.png"), cv2.IMREAD_UNCHANGED) / 1000.0
    zt, mt = rec.gt_vis_depth_m(k), rec.gt_vis_mask(k)
    fg = mt & (zt > 0)
    cov = ((d > 0) & fg).sum() / fg.sum()
    assert m["per_vis"][k]["coverage"] == pytest.approx(cov, abs=1e-12)
    # The split of the gross line pixels at and away from the true depth steps, recomputed from
    # the files with evaluate.line_depth_split.
    z, zt, near = [], [], []
    recon = ReconstructionReader(out)
    for i in recon.ir_frames:
        L = recon.lines(i)
        d = rec.gt_ir_depth_m(i)
        on, t = line_pixel_truth(L["row"], L["col_px"], d, rec.gt_ir_mask(i))
        keep = t > 0
        z.append(L["depth_m"].astype(np.float64)[on][keep])
        zt.append(t[keep])
        near.append(line_pixel_truth(L["row"], L["col_px"], depth_edge_mask(d),
                                     rec.gt_ir_mask(i))[1][keep])
    sp = line_depth_split(np.concatenate(z), np.concatenate(zt), np.concatenate(near))
    ln = m["lines"]
    assert 0.0 < ln["edge_share"] < 1.0
    assert ln["edge_share"] == pytest.approx(sp["edge_share"], abs=1e-12)
    assert ln["gross_at_edge_fraction"] == pytest.approx(sp["gross_edge"], abs=1e-12)
    assert ln["gross_off_edge_fraction"] == pytest.approx(sp["gross_off_edge"], abs=1e-12)


def test_band_height_is_measured_and_used(tmp_path):
    # A rig whose laser band is 11 px tall (not the simulator's 7.5): the pipeline measures the
    # height on the frames and every stage uses it; given 7.5 instead, the strip's band is lost.
    from irdepth.sim.render import SimParams

    rec_p = tmp_path / "tall"
    simulate(rec_p, scene="objects", n_frames=18, rig=default_rig(W, H), n_background=3,
             params=SimParams(laser_height_px=11.0))
    rec = Recording(rec_p)
    s = reconstruct(rec, OutputWriter(tmp_path / "o"), config=ReconstructConfig(preview=False))
    assert s["laser_height_measured"] and abs(s["laser_height_px"] - 11.0) <= 0.7, s["laser_height_px"]
    m = evaluate_sequence(ReconstructionReader(tmp_path / "o"), rec)
    assert m["lines"]["identified_fraction"] >= 0.8, m["lines"]
    assert m["dense"]["coverage"] >= 0.95, m["dense"]


def test_line_evidence_keeps_edges_inside_the_stripe_pattern():
    # Edges every 8 px (half a 16 px period) in 5 rows, and one edge 40 px beyond the last, like
    # the border of a shadow of the stripe light: only edges with a neighbour within 1.25
    # periods on both sides count as evidence of the subject.
    from irdepth.pipeline import _inside_pattern
    from irdepth.types import VLines

    cols = [100.0 + 8 * j for j in range(6)] + [180.0]
    rows, cc, start = [], [], [0]
    for c in cols:
        rows += list(range(10, 15))
        cc += [c] * 5
        start.append(len(rows))
    vl = VLines(row=np.array(rows, np.int32), col_px=np.array(cc), start=np.array(start),
                polarity=np.array([1, -1] * 3 + [1], np.int8))
    keep = _inside_pattern(vl, 16.0)
    per_line = [bool(keep[start[j]:start[j + 1]].all()) for j in range(len(cols))]
    # the first has no left neighbour, the lone edge none within 20 px, the one before it
    # none on its right
    assert per_line == [False, True, True, True, True, False, False]


def test_summary_is_strict_json_when_nothing_is_measured(rec_path, tmp_path):
    # adapt off: the noise and the stripe period are unknown, written as null (not NaN)
    reconstruct(Recording(rec_path), OutputWriter(tmp_path / "s"),
                config=ReconstructConfig(adapt=False, preview=False))
    text = (tmp_path / "s" / "summary.json").read_text()
    s = json.loads(text, parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}"))
    assert s["capture"]["noise_dn"] is None and s["capture"]["stripe_period_px"] is None


def test_a_frame_that_fails_to_decode_mid_run_stops_it_with_one_line(rec_path, tmp_path, capsys):
    # The IR features run ahead in a second thread: an error there must still reach the
    # caller as the reader's one-line error, and leave no complete-looking output behind.
    import shutil

    bad = tmp_path / "bad"
    shutil.copytree(rec_path, bad)
    f = bad / "ir" / "000010.png"
    data = bytearray(f.read_bytes())
    mid = len(data) // 2
    data[mid:mid + 64] = bytes(64)  # header and tail intact, the image data broken
    f.write_bytes(bytes(data))
    assert cli_main(["reconstruct", str(bad), "-o", str(tmp_path / "o"), "-q"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and ("000010" in err or "frame 10" in err), err
    s = json.loads((tmp_path / "o" / "summary.json").read_text()) if (tmp_path / "o" / "summary.json").exists() else {"complete": False}
    assert s["complete"] is False


def test_threads_do_not_change_the_outputs(rec_path, offline, tmp_path):
    # The features thread (read_ahead) and the outputs thread (write_behind) only overlap the
    # work: with both off, every depth map, line-depth image and mask is byte-identical.
    out, _ = offline
    one = tmp_path / "one"
    reconstruct(Recording(rec_path), OutputWriter(one),
                config=ReconstructConfig(ply=True, read_ahead=0, write_behind=0))
    for sub in ("depth", "ir_lines", "vis_mask"):
        names = sorted(p.name for p in (out / sub).iterdir())
        assert names == sorted(p.name for p in (one / sub).iterdir()) and names
        for n in names:
            assert (out / sub / n).read_bytes() == (one / sub / n).read_bytes(), f"{sub}/{n}"


def test_an_error_in_the_outputs_thread_reaches_the_caller(rec_path, tmp_path, monkeypatch):
    from irdepth.errors import InputError

    def fail(self, k, depth_m):
        if k == 3:
            raise InputError(f"{self.out}: disk full writing depth frame {k}")
        return real(self, k, depth_m)

    real = OutputWriter.write_depth
    monkeypatch.setattr(OutputWriter, "write_depth", fail)
    with pytest.raises(InputError, match="depth frame 3"):
        reconstruct(Recording(rec_path), OutputWriter(tmp_path / "o"), config=ReconstructConfig(preview=False))
    assert not (tmp_path / "o" / "summary.json").exists()
    assert not (tmp_path / "o" / "depth" / "000003.png").exists()
