"""Robustness of the whole pipeline across rigs: simulate → reconstruct → eval, one variant at a time.

Every variant changes one (or a few) of the things a real rig or another simulator changes:
which side the stripe light is on (Sx < 0), where the reference strip is, the sweep waveform
and rate, the resolution, the stripe period, the laser band height, the IR bit depth, the VIS
offset, the noise, and the side of the mirror (the default My is −0.35 m, above the camera; my_pos puts it below). For each variant the script runs the
three commands a user runs::

    irdepth simulate --scene objects --seconds 2 [variant flags] -o REC
    python /work/shared/tools/check_recording.py REC --gt
    irdepth reconstruct REC -o OUT [variant flags] -q
    irdepth eval OUT REC -o EV --json

(each in its own process, so a crash is a failed row, not a failed benchmark) and prints one
table row: dense coverage / spill / median / p90 (mm), line identified fraction / gross
fraction / median relative error, H-line recall / false fraction / |β error| (px), whether the
recording passed check_recording.py, and wall time. A row's ``flags`` column marks figures
that degrade clearly against the default of the same scene (coverage −2 points, identified
fraction −2 points, gross or p90 ×2). The last line is one JSON object with every figure.

usage::

    python bench/bench_rigs.py                          # all variants, 2 s captures
    python bench/bench_rigs.py --quick                  # 1 s captures
    python bench/bench_rigs.py --variants default,sx_neg,combo --keep /tmp/rigs
    python bench/bench_rigs.py --list                   # the variants and their flags
    python bench/bench_rigs.py --snapshot HEAD --keep /tmp/rigs --reuse   # frozen code, recordings kept

Others edit the package while benchmarks run: ``--snapshot REF`` (or ``--code DIR``) makes every
variant run the same code, so that the rows can be compared.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

# The contract's checker, next to the repository (../shared/tools) unless IRDEPTH_CHECKER says.
CHECK_RECORDING = Path(os.environ.get(
    "IRDEPTH_CHECKER", Path(__file__).resolve().parents[2] / "shared" / "tools" / "check_recording.py"))

@dataclass(frozen=True)
class Variant:
    scene: str = "objects"
    simulate: tuple[str, ...] = ()
    """Flags of ``irdepth simulate``."""
    reconstruct: tuple[str, ...] = ()
    """Flags of ``irdepth reconstruct``."""
    seconds: float | None = None
    """Capture length (None: the run's, 2 s or 1 s with --quick)."""
    base: str | None = None
    """Variant compared with (None: ``default``, or ``walk_default`` for the walk scene)."""
    seed: int | None = None
    """Seed of the capture (None: the run's)."""
    drop_rig_keys: tuple[str, ...] = ()
    """Keys ``section.key`` removed from REC/rig.toml before reconstructing (a rig that does not
    give them); the edited copy is passed with ``--rig``."""
    rig: str | None = None
    """A key of :data:`RIG_EDITS`: the simulator renders with that edit of the default rig
    (written to ``work/NAME/rig_sim.toml`` and passed with ``--rig``)."""
    transform: str | None = None
    """A key of :data:`TRANSFORMS`: the recording is rewritten the way a third party stores it
    (``work/NAME/rec_tr``, truth kept) and that copy is reconstructed and evaluated."""


# -- rigs unlike the simulator's default (RECORDING.md allows them) ---------------------------

def _rotation(x_deg: float, y_deg: float, z_deg: float) -> tuple:
    from irdepth.rig import rotation_deg  # imported late, like the rest of the package here

    return rotation_deg(x_deg, y_deg, z_deg)


def _vis_size(rig, w: int, h: int):
    import dataclasses

    s = 600.0 * w / 640.0  # the default VIS camera's field of view (fx 600 px at 640 wide)
    return rig.replace(vis_camera=dataclasses.replace(rig.vis_camera, width_px=w, height_px=h, fx_px=s, fy_px=s,
                                                      cx_px=(w - 1) / 2.0, cy_px=(h - 1) / 2.0))


def _edit(section: str, **changes):
    def f(rig):
        import dataclasses

        return rig.replace(**{section: dataclasses.replace(getattr(rig, section), **changes)})
    return f


def _strip_tilt(rig):
    import math

    from irdepth.rig import ReferenceStrip

    a = math.radians(-25.0)  # the strip's plane turned 25° about y, 2.2 m on the optical axis
    return rig.replace(reference_strip=ReferenceStrip(columns_px=rig.reference_strip.columns_px,
                                                      plane=(math.sin(a), 0.0, math.cos(a), -2.2 * math.cos(a))))


RIG_EDITS = {
    "vis_1280": lambda r: _vis_size(r, 1280, 960),
    "vis_800": lambda r: _vis_size(r, 800, 600),           # 1.25 × the IR size: a non-integer ratio
    "vis_rot": _edit("vis_camera", rotation=_rotation(1.5, -3.0, 2.0), translation_m=(0.20, 0.03, -0.02)),
    "ir_dist": _edit("ir_camera", distortion=(-0.25, 0.08, 0.001, -0.001, 0.0)),
    "vis_dist": _edit("vis_camera", distortion=(0.15, -0.05, 0.0, 0.0, 0.0)),
    "every_1": _edit("timing", vis_every=1),
    "every_4": _edit("timing", vis_every=4, vis_offset=3),
    "vis_late": _edit("timing", vis_every=1, vis_offset=2),  # the VIS camera started 2 frames late
    "ir_60": _edit("timing", ir_fps_hz=60.0, vis_every=6),   # a 60 Hz IR camera, VIS at 10 Hz
    "strip_tilt": _strip_tilt,
}
"""Edits of the default rig the simulator renders with (``Variant.rig``)."""


# -- recordings stored the ways other tools store them ---------------------------------------

def _tr_copy(src: Path, dst: Path, skip: tuple[str, ...] = ()) -> None:
    if dst.exists():
        shutil.rmtree(dst)
    dst.mkdir(parents=True)
    for name in ("rig.toml", "ir", "vis", "background", "gt"):
        if name not in skip and (src / name).exists():
            os.symlink((src / name).resolve(), dst / name)


def _tr_map(src: Path, dst: Path, fn) -> None:
    import cv2

    dst.mkdir(parents=True, exist_ok=True)
    for p in sorted(src.glob("*.png")):
        cv2.imwrite(str(dst / p.name), fn(cv2.imread(str(p), cv2.IMREAD_UNCHANGED)))


def _tr_video(fourcc: str, suffix: str, quality: float | None = None):
    def f(src: Path, dst: Path) -> None:
        import cv2

        _tr_copy(src, dst, skip=("ir", "vis"))
        for sub in ("ir", "vis"):
            files = sorted((src / sub).glob("*.png"))
            h, w = cv2.imread(str(files[0]), cv2.IMREAD_UNCHANGED).shape[:2]
            path, cc = str(dst / (sub + suffix)), cv2.VideoWriter_fourcc(*fourcc)
            vw = (cv2.VideoWriter(path, cv2.CAP_OPENCV_MJPEG, cc, 30.0, (w, h), isColor=True) if fourcc == "MJPG"
                  else cv2.VideoWriter(path, cc, 30.0, (w, h), isColor=True))
            if not vw.isOpened():
                raise RuntimeError(f"no {fourcc} encoder in this OpenCV build")
            if quality is not None:
                vw.set(cv2.VIDEOWRITER_PROP_QUALITY, quality)
            for p in files:
                vw.write(cv2.imread(str(p), cv2.IMREAD_COLOR))
            vw.release()
    return f


def _tr_ir_rgb(src: Path, dst: Path) -> None:
    import cv2

    _tr_copy(src, dst, skip=("ir",))
    _tr_map(src / "ir", dst / "ir", lambda g: cv2.cvtColor(g, cv2.COLOR_GRAY2BGR))


def _tr_low_bits(shift: int):
    def f(src: Path, dst: Path) -> None:  # a 16-bit capture as a (16 − shift)-bit camera stores it
        _tr_copy(src, dst, skip=("ir", "background"))
        _tr_map(src / "ir", dst / "ir", lambda im: im >> shift)
        _tr_map(src / "background" / "ir", dst / "background" / "ir", lambda im: im >> shift)
        os.symlink((src / "background" / "vis").resolve(), dst / "background" / "vis")
    return f


def _tr_bg1(src: Path, dst: Path) -> None:
    _tr_copy(src, dst, skip=("background",))
    for sub in ("ir", "vis"):
        (dst / "background" / sub).mkdir(parents=True)
        shutil.copy(sorted((src / "background" / sub).glob("*.png"))[1], dst / "background" / sub / "000000.png")


def _tr_from1(src: Path, dst: Path) -> None:  # numbered from 1, as ffmpeg writes image sequences
    _tr_copy(src, dst, skip=("ir", "vis"))
    for sub in ("ir", "vis"):
        (dst / sub).mkdir()
        for p in sorted((src / sub).glob("*.png")):
            os.symlink(p.resolve(), dst / sub / f"{int(p.stem) + 1:06d}.png")


def _tr_extras(src: Path, dst: Path) -> None:
    _tr_copy(src, dst, skip=("rig.toml",))
    text = (src / "rig.toml").read_text().replace("[ir_camera]\n", "[ir_camera]\nserial = \"IR-0042\"\n")
    (dst / "rig.toml").write_text("comment = \"third party\"\n" + text + "\n[vendor]\nname = \"acme\"\n")
    (dst / "README.txt").write_text("captured elsewhere\n")


TRANSFORMS = {
    "video_mkv": _tr_video("FFV1", ".mkv"),            # lossless
    "video_mjpg": _tr_video("MJPG", ".avi", 95.0),     # JPEG quality 95
    "video_mp4": _tr_video("mp4v", ".mp4"),            # MPEG-4 part 2 at OpenCV's default bit rate
    "ir_rgb": _tr_ir_rgb,
    "ir_12bit": _tr_low_bits(4),
    "ir_10bit": _tr_low_bits(6),
    "bg1": _tr_bg1,
    "from1": _tr_from1,
    "extras": _tr_extras,
}
"""Rewrites of a simulated recording (``Variant.transform``): src folder → dst folder."""


_COMBO = ("--sx", "-0.45", "--strip-columns", "600:632", "--waveform", "sawtooth")
VARIANTS: dict[str, Variant] = {
    "default": Variant(),
    "default_seed1": Variant(seed=1),
    "sx_neg": Variant(simulate=("--sx", "-0.45")),
    "strip_right": Variant(simulate=("--strip-columns", "600:632")),
    "sawtooth": Variant(simulate=("--waveform", "sawtooth")),
    "sine": Variant(simulate=("--waveform", "sine")),        # a resonant mirror's sweep
    "sweep_1.5": Variant(simulate=("--sweep-hz", "1.5")),
    "sweep_3.0": Variant(simulate=("--sweep-hz", "3.0")),
    "sweep_1.5_nohz": Variant(simulate=("--sweep-hz", "1.5"), drop_rig_keys=("laser.sweep_hz",)),
    "sweep_3.0_nohz": Variant(simulate=("--sweep-hz", "3.0"), drop_rig_keys=("laser.sweep_hz",)),
    "period_12": Variant(simulate=("--stripe-period", "12")),
    "period_24": Variant(simulate=("--stripe-period", "24")),
    "duty_0.35": Variant(simulate=("--stripe-duty", "0.35")),    # narrower bright stripes
    "duty_0.65": Variant(simulate=("--stripe-duty", "0.65")),
    "duty_0.25": Variant(simulate=("--stripe-duty", "0.25")),
    "duty_0.75": Variant(simulate=("--stripe-duty", "0.75")),
    "period_12_duty_0.35": Variant(simulate=("--stripe-period", "12", "--stripe-duty", "0.35")),
    "period_24_duty_0.25": Variant(simulate=("--stripe-period", "24", "--stripe-duty", "0.25")),
    "walk_duty_0.35": Variant(scene="walk", simulate=("--stripe-duty", "0.35")),
    "laser_5": Variant(simulate=("--laser-height", "5")),
    "laser_5_told": Variant(simulate=("--laser-height", "5"), reconstruct=("--laser-height", "5")),
    "laser_11": Variant(simulate=("--laser-height", "11")),
    "laser_11_told": Variant(simulate=("--laser-height", "11"), reconstruct=("--laser-height", "11")),
    "res_320": Variant(simulate=("--width", "320", "--height", "240")),
    "default_1s": Variant(seconds=1.0),
    "res_1024": Variant(simulate=("--width", "1024", "--height", "768"), seconds=1.0, base="default_1s"),
    "bit16": Variant(simulate=("--bit-depth", "16")),
    "vis_off1": Variant(simulate=("--vis-offset", "1")),
    "vis_off2": Variant(simulate=("--vis-offset", "2")),
    "noise_2": Variant(simulate=("--noise", "2")),
    "my_pos": Variant(simulate=("--my", "0.35")),  # the default My is −0.35 m (above the camera)
    "combo": Variant(simulate=_COMBO),
    "walk_default": Variant(scene="walk"),
    "walk_sx_neg": Variant(scene="walk", simulate=("--sx", "-0.45")),
    "walk_combo": Variant(scene="walk", simulate=_COMBO),
    "walk_sine": Variant(scene="walk", simulate=("--waveform", "sine")),
    # other motion-capture clips: faster limbs, the body sideways faster (run), in depth (punch)
    **{f"walk_{m}": Variant(scene="walk", simulate=("--motion", m)) for m in ("run", "punch", "dance_a", "spin")},
    # rigs and stores of other simulators and rigs (RECORDING.md allows them all)
    **{k: Variant(rig=k) for k in RIG_EDITS},
    "walk_vis_800": Variant(scene="walk", rig="vis_800"),
    "walk_ir_dist": Variant(scene="walk", rig="ir_dist"),
    "bg_laser_off": Variant(simulate=("--background-laser-off",)),
    **{k: Variant(transform=k) for k in ("video_mkv", "video_mjpg", "video_mp4", "ir_rgb", "bg1", "from1", "extras")},
    "ir_12bit": Variant(simulate=("--bit-depth", "16"), transform="ir_12bit", base="bit16"),
    "ir_10bit": Variant(simulate=("--bit-depth", "16"), transform="ir_10bit", base="bit16"),
}


def _drop_rig_keys(src: Path, dst: Path, keys: tuple[str, ...]) -> None:
    """Copy a rig.toml without the given ``section.key`` lines (flat TOML as the writer makes it)."""
    drop = {tuple(k.split(".", 1)) for k in keys}
    section, out = "", []
    for line in src.read_text().splitlines():
        t = line.strip()
        if t.startswith("[") and t.endswith("]"):
            section = t[1:-1].strip()
        elif "=" in t and (section, t.split("=", 1)[0].strip()) in drop:
            continue
        out.append(line)
    dst.write_text("\n".join(out) + "\n")



CODE_DIR: Path | None = None  # run the commands with this copy of the package (--code / --snapshot)


def _run(cmd: list[str], timeout_s: float = 1800) -> tuple[int, float, str, str]:
    env = cwd = None
    if CODE_DIR is not None:
        # `python -m` puts the working directory first on sys.path: run in the copy itself.
        env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(CODE_DIR), os.environ.get("PYTHONPATH", "")]))
        cwd = str(CODE_DIR)
    t0 = time.perf_counter()
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s, env=env, cwd=cwd)
        rc, out, err = p.returncode, p.stdout, p.stderr
    except subprocess.TimeoutExpired as e:
        rc, out, err = -9, e.stdout or "", f"timeout after {timeout_s:.0f} s"
    return rc, time.perf_counter() - t0, out if isinstance(out, str) else out.decode(), \
        err if isinstance(err, str) else err.decode()


def _last_line(text: str) -> str:
    lines = [ln for ln in text.strip().splitlines() if ln.strip() and not ln.startswith(("  ", "\r"))]
    return lines[-1].strip()[:300] if lines else ""


def run_variant(name: str, work: Path, seconds: float, seed: int, reuse: bool = False) -> dict:
    v = VARIANTS[name]
    scene, sim_flags, rec_flags = v.scene, list(v.simulate), list(v.reconstruct)
    secs = min(seconds, v.seconds) if v.seconds else seconds
    seed = seed if v.seed is None else v.seed
    rec, out, ev = work / name / "rec", work / name / "out", work / name / "eval"
    res: dict = dict(variant=name, scene=scene, simulate=sim_flags, reconstruct=rec_flags, seconds_captured=secs)
    exe = [sys.executable, "-m", "irdepth"]
    if v.rig:
        from irdepth.rig import default_rig, save_rig  # the contract's rig.toml, read by any code

        w_h = [int(sim_flags[sim_flags.index(f) + 1]) if f in sim_flags else d
               for f, d in (("--width", 640), ("--height", 480))]
        (work / name).mkdir(parents=True, exist_ok=True)
        save_rig(RIG_EDITS[v.rig](default_rig(*w_h)), work / name / "rig_sim.toml")
        sim_flags = [*sim_flags, "--rig", str(work / name / "rig_sim.toml")]
    sim_cmd = ["simulate", "--scene", scene, "--seconds", str(secs), "--seed", str(seed), *sim_flags]
    stamp = work / name / "simulate.json"
    b = work / base_name(name)
    if v.transform and not v.rig and (b / "simulate.json").exists() and (b / "rec" / "gt" / "meta.json").exists() \
            and json.loads((b / "simulate.json").read_text()) == sim_cmd:
        rec = b / "rec"  # the base's recording, simulated with the same flags: rewrite that one
        res["t_simulate_s"] = 0.0
    elif reuse and (rec / "gt" / "meta.json").exists() and stamp.exists() and json.loads(stamp.read_text()) == sim_cmd:
        res["t_simulate_s"] = 0.0  # the recording of an earlier run with the same flags
    else:
        stamp.unlink(missing_ok=True)
        rc, dt, so, se = _run(exe + sim_cmd + ["-o", str(rec), "--overwrite"])
        res["t_simulate_s"] = dt
        if rc != 0:
            res.update(status="simulate failed", error=_last_line(se) or _last_line(so))
            return res
        stamp.write_text(json.dumps(sim_cmd))
    # The checker reads PNG folders numbered from 0: a rewritten recording is checked as simulated.
    rc, dt, so, se = _run([sys.executable, str(CHECK_RECORDING), str(rec), "--gt"])
    res["check_ok"] = rc == 0
    res["check"] = [ln for ln in so.splitlines() if ln.startswith("FAIL")] or [_last_line(so)]
    if v.transform:
        tr = work / name / "rec_tr"
        try:
            TRANSFORMS[v.transform](rec, tr)
        except Exception as e:  # noqa: BLE001 — a failed row, not a failed benchmark
            res.update(status="transform failed", error=f"{type(e).__name__}: {e}")
            return res
        rec = tr
    if v.drop_rig_keys:
        edited = work / name / "rig_edited.toml"
        _drop_rig_keys(rec / "rig.toml", edited, v.drop_rig_keys)
        rec_flags = [*rec_flags, "--rig", str(edited)]
        res["reconstruct"] = rec_flags
    rc, dt, so, se = _run(exe + ["reconstruct", str(rec), "-o", str(out), "--overwrite", "-q", *rec_flags])
    res["t_reconstruct_s"] = dt
    if rc != 0:
        res.update(status="reconstruct failed", error=_last_line(se) or _last_line(so))
        return res
    rc, dt, so, se = _run(exe + ["eval", str(out), str(rec), "-o", str(ev), "--json"])
    res["t_eval_s"] = dt
    if rc != 0 or not (ev / "metrics.json").exists():
        res.update(status="eval failed", error=_last_line(se) or _last_line(so))
        return res
    m = json.loads((ev / "metrics.json").read_text())
    res["status"] = "ok"
    for sec in ("lines", "hline", "dense", "vis_mask"):
        res[sec] = {k: v for k, v in m.get(sec, {}).items() if not isinstance(v, (list, dict))}
    res["lines"]["identified_by_method"] = m.get("lines", {}).get("identified_by_method", {})
    try:  # the reconstruction's own account of itself (per-stage time, counts)
        s = json.loads((out / "summary.json").read_text())
        res["summary"] = {k: v for k, v in s.items() if isinstance(v, (int, float, str, bool))}
    except (OSError, ValueError):
        pass
    return res


def _g(r: dict, sec: str, key: str) -> float:
    v = r.get(sec, {}).get(key, float("nan"))
    return float(v) if isinstance(v, (int, float)) and v is not None else float("nan")


def base_name(name: str) -> str:
    """The variant ``name`` is compared with."""
    v = VARIANTS[name]
    if v.base:
        return v.base
    return "default" if v.scene == "objects" else f"{v.scene}_default"


def degradation_flags(r: dict, base: dict | None) -> list[str]:
    """Which figures of ``r`` are clearly worse than ``base`` (the default of the same scene)."""
    if r.get("status") != "ok":
        return [r.get("status", "?")]
    flags = []
    if not r.get("check_ok", True):
        flags.append("check")
    if base is None or base.get("status") != "ok":
        return flags
    if _g(r, "dense", "coverage") < _g(base, "dense", "coverage") - 0.02:
        flags.append("cov")
    if _g(r, "dense", "spill") > max(2 * _g(base, "dense", "spill"), _g(base, "dense", "spill") + 0.01):
        flags.append("spill")
    if _g(r, "dense", "p90_abs_error_m") > 2 * _g(base, "dense", "p90_abs_error_m"):
        flags.append("p90")
    if _g(r, "lines", "identified_fraction") < _g(base, "lines", "identified_fraction") - 0.02:
        flags.append("ident")
    if _g(r, "lines", "gross_fraction") > max(2 * _g(base, "lines", "gross_fraction"), 0.002):
        flags.append("gross")
    if _g(r, "hline", "recall") < _g(base, "hline", "recall") - 0.05:
        flags.append("hrecall")
    if _g(r, "hline", "beta_median_abs_error_px") > max(2 * _g(base, "hline", "beta_median_abs_error_px"), 0.5):
        flags.append("beta")
    return flags


HEADER = (f"{'variant':<15} {'cov':>6} {'spill':>6} {'med':>6} {'p90':>6} | {'ident':>6} {'gross':>6} "
          f"{'rel‰':>6} | {'Hrec':>5} {'Hfal':>5} {'β px':>5} | {'chk':>3} {'sim':>5} {'rec':>5} {'eval':>5}  flags")


def row_text(r: dict, flags: list[str]) -> str:
    def f(x, scale=1.0, w=6, d=1):
        return f"{x * scale:{w}.{d}f}" if isinstance(x, float) and math.isfinite(x) else f"{'—':>{w}}"

    if r.get("status") != "ok":
        return f"{r['variant']:<15} {r.get('status')}: {r.get('error', '')}"
    return (f"{r['variant']:<15} {f(_g(r, 'dense', 'coverage'), 100)} {f(_g(r, 'dense', 'spill'), 100)} "
            f"{f(_g(r, 'dense', 'median_abs_error_m'), 1e3)} {f(_g(r, 'dense', 'p90_abs_error_m'), 1e3)} | "
            f"{f(_g(r, 'lines', 'identified_fraction'), 100)} {f(_g(r, 'lines', 'gross_fraction'), 100, d=2)} "
            f"{f(_g(r, 'lines', 'median_rel_error'), 1e3, d=2)} | "
            f"{f(_g(r, 'hline', 'recall'), 100, 5)} {f(_g(r, 'hline', 'false_fraction'), 100, 5)} "
            f"{f(_g(r, 'hline', 'beta_median_abs_error_px'), 1, 5, 2)} | "
            f"{'ok' if r.get('check_ok') else 'NO':>3} {f(r.get('t_simulate_s', float('nan')), 1, 5, 0)} "
            f"{f(r.get('t_reconstruct_s', float('nan')), 1, 5, 0)} {f(r.get('t_eval_s', float('nan')), 1, 5, 0)}  "
            f"{','.join(flags)}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="1 s captures instead of 2 s")
    ap.add_argument("--seconds", type=float, default=None, help="capture length (default 2, --quick 1)")
    ap.add_argument("--variants", default=None, help="comma-separated subset (default: all)")
    ap.add_argument("--keep", default=None, help="keep recordings and outputs under this folder")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--list", action="store_true", help="list the variants and exit")
    ap.add_argument("--reuse", action="store_true",
                    help="with --keep: reuse a variant's recording from an earlier run with the same flags")
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--code", default=None, help="run the commands with the irdepth package under this folder "
                   "(PYTHONPATH), e.g. a frozen copy while others edit the tree")
    g.add_argument("--snapshot", default=None, metavar="REF",
                   help="freeze the package at git REF (git archive REF irdepth) and run with that copy, so that "
                        "every variant runs the same code")
    a = ap.parse_args()
    if a.list:
        for k, v in VARIANTS.items():
            print(f"{k:<15} {v.scene:<8} simulate {' '.join(v.simulate) or '-'}; reconstruct "
                  f"{' '.join(v.reconstruct) or '-'}" + (f"; {v.seconds:g} s" if v.seconds else "")
                  + (f"; seed {v.seed}" if v.seed is not None else "")
                  + (f"; rig.toml without {', '.join(v.drop_rig_keys)}" if v.drop_rig_keys else "")
                  + (f"; rig {v.rig}" if v.rig else "") + (f"; stored as {v.transform}" if v.transform else "")
                  + f"; compared with {base_name(k)}")
        return
    names = a.variants.split(",") if a.variants else list(VARIANTS)
    # Bases first, so that every row can be compared as it is printed.
    names = sorted(dict.fromkeys(names), key=lambda n: (base_name(n) != n, list(VARIANTS).index(n) if n in VARIANTS else 0))
    bad = [n for n in names if n not in VARIANTS]
    if bad:
        sys.exit(f"--variants: unknown {', '.join(bad)}; known: {', '.join(VARIANTS)}")
    seconds = a.seconds or (1.0 if a.quick else 2.0)
    work = (Path(a.keep) if a.keep else Path(tempfile.mkdtemp(prefix="irdepth-rigs-"))).resolve()
    work.mkdir(parents=True, exist_ok=True)
    global CODE_DIR
    code_rev = None
    if a.code:
        CODE_DIR = Path(a.code).resolve()
    elif a.snapshot:
        repo = Path(__file__).resolve().parents[1]
        CODE_DIR = work / "code"
        shutil.rmtree(CODE_DIR, ignore_errors=True)
        CODE_DIR.mkdir(parents=True)
        code_rev = subprocess.run(["git", "-C", str(repo), "rev-parse", a.snapshot], capture_output=True, text=True,
                                  check=True).stdout.strip()
        arch = subprocess.run(["git", "-C", str(repo), "archive", code_rev, "irdepth"], capture_output=True, check=True)
        subprocess.run(["tar", "-x", "-C", str(CODE_DIR)], input=arch.stdout, check=True)
    if CODE_DIR is not None and not (CODE_DIR / "irdepth" / "__init__.py").exists():
        sys.exit(f"--code: {CODE_DIR} holds no irdepth/ package")
    if CODE_DIR is not None:
        rc, _, so, se = _run([sys.executable, "-c", "import irdepth; print(irdepth.__file__)"])
        got = Path(so.strip()).resolve().parent if rc == 0 else None
        if got != (CODE_DIR / "irdepth").resolve():
            sys.exit(f"--code: the commands import irdepth from {got}, not from {CODE_DIR / 'irdepth'}")
        print(f"code: {CODE_DIR / 'irdepth'}" + (f" (git {code_rev})" if code_rev else ""))
    results, by_name = [], {}
    print(HEADER)
    print("(cov, spill: % of VIS foreground / of depth pixels; med, p90: dense |z − z_true| mm; ident, gross: %; "
          "rel‰: median relative line error ×1000; Hrec, Hfal: H-line recall / false %; β px: |β error|·fy)")
    try:
        for n in names:
            r = run_variant(n, work, seconds, a.seed, reuse=a.reuse and bool(a.keep))
            by_name[n] = r
            b = base_name(n)
            r["compared_with"] = b
            r["flags"] = degradation_flags(r, by_name.get(b) if b != n else None)
            results.append(r)
            print(row_text(r, r["flags"]), flush=True)
            if not r.get("check_ok", True):
                print(f"    check_recording: {'; '.join(r['check'])}", flush=True)
            if not a.keep:
                shutil.rmtree(work / n, ignore_errors=True)
    finally:
        if not a.keep:
            shutil.rmtree(work, ignore_errors=True)
    print(json.dumps(dict(bench="rigs", seconds=seconds, seed=a.seed, code=str(CODE_DIR) if CODE_DIR else None,
                          code_rev=code_rev, results=results)))


if __name__ == "__main__":
    main()
