"""``irdepth inspect REC``: what a recording holds, checked as the reader checks it."""
from __future__ import annotations

import argparse
import json
import warnings

from irdepth.recording import Recording, RecordingWarning


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "inspect", help="show what a recording holds (frames, sizes, rig, ground truth)",
        description="Open a recording as the pipeline would (checking its layout, frame headers "
                    "and rig.toml) and print a summary of it.")
    p.add_argument("rec", metavar="REC", help="the recording folder")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--decode", action="store_true",
                   help="also decode every frame (IR, VIS, background, ground truth): finds a corrupt "
                        "PNG or video frame that the headers alone do not show")
    return p


def decode_all(rec: Recording) -> int:
    """Decode every frame of an opened recording; the number decoded. Raises the reader's
    InputError (naming the file) at the first frame that does not decode."""
    n = 0
    for _ in rec.iter_ir():
        n += 1
    for _ in rec.iter_vis():
        n += 1
    n += len(rec.background_ir()) + len(rec.background_vis())
    for part, count in (("ir_depth", rec.n_ir), ("ir_mask", rec.n_ir),
                        ("vis_depth", rec.n_vis_stored), ("vis_mask", rec.n_vis_stored)):
        if part in rec.gt_parts:
            read = getattr(rec, "gt_" + part.replace("_depth", "_depth_m"))
            for i in range(count):
                read(i)
                n += 1
    for part, count in (("ir_laser", rec.n_ir), ("ir_stripe_lit", rec.n_ir),
                        ("vis_shadow", rec.n_vis_stored)):
        for i in range(count):
            n += rec.gt_extra_mask(part, i, required=False) is not None
    return n


def _fmt(v: float | None, spec: str = ".4g") -> str:
    return "n/a" if v is None else format(v, spec)


def format_summary(d: dict) -> str:
    """The text ``irdepth inspect`` prints for a :meth:`Recording.describe` dict."""
    ir, vis, rig, bg, gt = d["ir"], d["vis"], d["rig"], d["background"], d["gt"]
    lines = [f"recording   {d['path']}"]
    lines.append(f"IR          {ir['frames']} frames at {ir['fps_hz']:g} Hz ({ir['duration_s']:.2f} s), "
                 f"{ir['width_px']}×{ir['height_px']}, {ir['bit_depth']}-bit gray, "
                 f"{ir['storage']} ({ir['source']})")
    stored = "" if vis["frames_stored"] == vis["frames"] else f" of {vis['frames_stored']} stored"
    lines.append(f"VIS         {vis['frames']} frames{stored} (expected {vis['frames_expected']}: "
                 f"IR frame {vis['vis_every']}·k + {vis['vis_offset']}), "
                 f"{vis['width_px']}×{vis['height_px']}, 8-bit RGB, {vis['storage']} ({vis['source']})")
    c0, c1 = rig["strip_columns_px"]
    lines.append(f"rig         Sx = {rig['sx_m']:g} m, My = {rig['my_m']:g} m, "
                 f"strip columns {c0}..{c1} at depth {_fmt(rig['strip_depth_m'])} m, "
                 f"VIS baseline {rig['vis_baseline_m']:.4g} m, "
                 f"IR fx = {rig['ir_fx_px']:g} px{', distorted' if rig['ir_distortion'] else ''}")
    lines.append(f"background  {bg['ir']} IR, {bg['vis']} VIS")
    if gt is None:
        lines.append("gt          none")
    else:
        lines.append(f"gt          {', '.join(gt['parts']) or 'empty folder'}")
        if "hplane_rows" in gt:
            lines.append(f"  hplane    {gt['hplane_rows']} rows, β from {_fmt(gt['beta_min'])} "
                         f"to {_fmt(gt['beta_max'])}")
        if "vplanes" in gt:
            lines.append(f"  vplanes   {gt['vplanes']} planes ({gt['vplanes_rising']} rising, "
                         f"{gt['vplanes_falling']} falling)")
    for w in d.get("warnings", []):
        lines.append(f"warning     {w}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    # The reader's warnings are part of the summary; do not print them twice.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RecordingWarning)
        with Recording(args.rec) as rec:
            d = rec.describe()
            if args.decode:
                d["decoded_frames"] = decode_all(rec)
    text = json.dumps(d, indent=2) if args.json else format_summary(d)
    if "decoded_frames" in d and not args.json:
        text += f"\ndecoded     all {d['decoded_frames']} frames"
    print(text)
    return 0
