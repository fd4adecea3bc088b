"""``irdepth eval``: compare a reconstruction with a recording's ground truth; write a report."""
from __future__ import annotations

import argparse
import json
from pathlib import Path


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "eval", help="evaluate a reconstruction against ground truth (metrics.json, report.html)",
        description="Compare a reconstruction (OUT, from `irdepth reconstruct`) with the ground truth of "
                    "the recording it came from (REC/gt/). Writes DIR/metrics.json and an offline "
                    "DIR/report.html with figures; DIR defaults to OUT/eval.")
    p.add_argument("reconstruction", help="reconstruction folder (OUT)")
    p.add_argument("recording", help="recording folder with gt/ (REC)")
    p.add_argument("-o", "--output", default=None, help="report folder (default OUT/eval)")
    p.add_argument("--json", action="store_true", help="print the headline metrics as JSON")
    return p


def run_eval(reconstruction, recording, output=None):
    from irdepth.errors import InputError
    from irdepth.evaluate import evaluate_sequence
    from irdepth.output import ReconstructionReader
    from irdepth.recording import Recording
    from irdepth.report import write_report

    out = Path(output) if output else Path(reconstruction) / "eval"
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: exists and is not a folder (the report goes into a folder)")
    recon = ReconstructionReader(reconstruction)
    if not recon.ir_frames and not recon.depth_frames:
        raise InputError(f"{recon.out}: holds no ir_lines/ or depth/ frames; nothing to evaluate")
    rec = Recording(recording)
    for f in ("metrics.json", "report.html"):  # an interrupted run must not leave the old ones
        if out.is_dir():
            (out / f).unlink(missing_ok=True)
    metrics = evaluate_sequence(recon, rec)
    report = write_report(metrics, recon, rec, out)
    return metrics, report


def run(args) -> int:
    from irdepth.evaluate import headline

    metrics, report = run_eval(args.reconstruction, args.recording, args.output)
    if args.json:
        print(json.dumps({k: metrics[k] for k in ("lines", "hline", "dense", "vis_mask")}, indent=1))
    else:
        for ln in headline(metrics):
            print(ln)
        print(f"report: {report}")
    return 0
