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


_COMBO = ("--sx", "-0.45", "--strip-columns", "600:632", "--waveform", "sawtooth")
VARIANTS: dict[str, Variant] = {
    "default": Variant(),
    "default_seed1": Variant(seed=1),
    "sx_neg": Variant(simulate=("--sx", "-0.45")),
    "strip_right": Variant(simulate=("--strip-columns", "600:632")),
    "sawtooth": Variant(simulate=("--waveform", "sawtooth")),
    "sweep_1.5": Variant(simulate=("--sweep-hz", "1.5")),
    "sweep_3.0": Variant(simulate=("--sweep-hz", "3.0")),
    "sweep_1.5_nohz": Variant(simulate=("--sweep-hz", "1.5"), drop_rig_keys=("laser.sweep_hz",)),
    "sweep_3.0_nohz": Variant(simulate=("--sweep-hz", "3.0"), drop_rig_keys=("laser.sweep_hz",)),
    "period_12": Variant(simulate=("--stripe-period", "12")),
    "period_24": Variant(simulate=("--stripe-period", "24")),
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
    sim_cmd = ["simulate", "--scene", scene, "--seconds", str(secs), "--seed", str(seed), *sim_flags]
    stamp = work / name / "simulate.json"
    if reuse and (rec / "gt" / "meta.json").exists() and stamp.exists() and json.loads(stamp.read_text()) == sim_cmd:
        res["t_simulate_s"] = 0.0  # the recording of an earlier run with the same flags
    else:
        stamp.unlink(missing_ok=True)
        rc, dt, so, se = _run(exe + sim_cmd + ["-o", str(rec), "--overwrite"])
        res["t_simulate_s"] = dt
        if rc != 0:
            res.update(status="simulate failed", error=_last_line(se) or _last_line(so))
            return res
        stamp.write_text(json.dumps(sim_cmd))
    rc, dt, so, se = _run([sys.executable, str(CHECK_RECORDING), str(rec), "--gt"])
    res["check_ok"] = rc == 0
    res["check"] = [ln for ln in so.splitlines() if ln.startswith("FAIL")] or [_last_line(so)]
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
