"""``irdepth reconstruct``: a recording in, dense depth for every colour frame out."""
from __future__ import annotations

import argparse

from irdepth.errors import InputError


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "reconstruct", help="reconstruct depth from a recording (IR lines and dense VIS depth)",
        description="Reconstruct a recording: detect the laser line and the stripe edges in every IR "
                    "frame, identify each stripe edge's plane, triangulate depth along the lines, and "
                    "interpolate it inside the subject's silhouette in every colour frame. Writes "
                    "OUT/depth/, OUT/ir_lines/, OUT/summary.json (and extras, see docs/format.md).")
    p.add_argument("recording", help="recording folder (RECORDING.md layout)")
    p.add_argument("-o", "--output", required=True, help="output folder")
    p.add_argument("--rig", default=None, help="use this rig.toml instead of the recording's (e.g. a calibrated one)")
    p.add_argument("--frames", default=None, help="IR frame range A:B (Python slice, B exclusive)")
    p.add_argument("--causal", action="store_true", help="live mode: use only past frames")
    p.add_argument("--lag-frames", type=int, default=None, metavar="N",
                   help="live with a delay: a frame is final once N later IR frames are seen "
                        "(default: one sweep period, about 15; ignored with --causal)")
    p.add_argument("--densify", default=None, help="interpolator (guided, membrane, rowwise; default guided)")
    p.add_argument("--dense-reach", default="auto", metavar="N",
                   help="dense depth only within N line spacings of a line sample; 'none': everywhere "
                        "in the silhouette; 'auto' (default): 3 with --causal, everywhere offline")
    p.add_argument("--keep-shadow", action="store_true", help="do not remove the cast shadow from the VIS silhouette")
    p.add_argument("--no-catalogue", action="store_true", help="switch off the learned V-plane catalogue")
    p.add_argument("--no-sweep-prediction", action="store_true", help="switch off β prediction when the strip is hidden")
    p.add_argument("--no-motion", action="store_true",
                   help="switch off the motion step (lines identified from the neighbouring frame's depth; "
                        "faster, fewer lines identified on moving limbs)")
    p.add_argument("--laser-height", type=float, default=None,
                   help="laser band height in IR pixels (default: measured on the first 30 frames)")
    p.add_argument("--ply", action="store_true", help="write a coloured point cloud per VIS frame (OUT/cloud/)")
    p.add_argument("--preview-video", action="store_true", help="write OUT/preview.mp4 (colour | depth)")
    p.add_argument("--overwrite", action="store_true", help="replace the outputs in a non-empty OUT")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    return p


def parse_range(text: str | None, n: int) -> tuple[int, int]:
    if not text:
        return 0, n
    try:
        a, b = text.split(":")
        a = int(a) if a else 0
        b = int(b) if b else n
    except ValueError:
        raise InputError(f"--frames: expected A:B, got {text!r}") from None
    if a < 0:
        a += n
    if b < 0:
        b += n
    b = min(b, n)
    if not 0 <= a < b:
        raise InputError(f"--frames: {text} selects no frame of the {n} IR frames")
    return a, b


def config_from_args(args):
    import dataclasses
    import math

    from irdepth.identify import IdentifyConfig
    from irdepth.pipeline import ReconstructConfig

    ic = IdentifyConfig()
    changes = {}
    if args.no_catalogue and hasattr(ic, "catalogue"):
        changes["catalogue"] = False
    if args.no_sweep_prediction and hasattr(ic, "sweep_prediction"):
        changes["sweep_prediction"] = False
    if args.no_motion:
        changes["motion"] = False
    if args.lag_frames is not None:
        if args.lag_frames < 0:
            raise InputError(f"--lag-frames: must be 0 or more, got {args.lag_frames}")
        changes["lag_frames"] = args.lag_frames
    ic = dataclasses.replace(ic, **changes)
    if args.densify is not None:
        from irdepth.densify import DENSIFY_METHODS as INTERPOLATORS

        if args.densify not in INTERPOLATORS:
            raise InputError(f"--densify: unknown interpolator {args.densify!r}; known: {', '.join(INTERPOLATORS)}")
    if args.laser_height is not None and not args.laser_height > 0:
        raise InputError("--laser-height: must be positive")
    reach = args.dense_reach
    if reach not in ("auto", "none"):
        try:
            reach = float(reach)
        except ValueError:
            reach = -1.0
        if not (math.isfinite(reach) and reach > 0):
            raise InputError(f"--dense-reach: expected a positive number of line spacings, 'none' or 'auto', got {args.dense_reach!r}")
    elif reach == "none":
        reach = None
    return ReconstructConfig(causal=args.causal, identify=ic, laser_height_px=args.laser_height,
                             densify_method=args.densify, dense_reach_lines=reach,
                             remove_shadow=not args.keep_shadow, ply=args.ply,
                             preview_video=args.preview_video)


def run_reconstruct(recording, output, config, *, rig_path=None, frames=None, overwrite=False, quiet=False) -> dict:
    from irdepth.output import OutputWriter
    from irdepth.pipeline import reconstruct
    from irdepth.recording import Recording
    from irdepth.rig import load_rig

    rig = load_rig(rig_path) if rig_path else None
    rec = Recording(recording, rig=rig)
    a, b = parse_range(frames, rec.n_ir)
    out = OutputWriter(output, overwrite=overwrite)
    bar = None
    if not quiet:
        from tqdm import tqdm

        bar = tqdm(total=b - a, unit="IR frame", desc="reconstruct")
    try:
        summary = reconstruct(rec, out, config=config, start=a, stop=b,
                              on_frame=(lambda i: bar.update(1)) if bar else None)
    except BaseException as e:
        out.write_summary(dict(complete=False, recording=str(rec.path), error=f"{type(e).__name__}: {e}"))
        raise
    finally:
        if bar is not None:
            bar.close()
        rec.close()
    return summary


def run(args) -> int:
    config = config_from_args(args)
    s = run_reconstruct(args.recording, args.output, config, rig_path=args.rig, frames=args.frames,
                        overwrite=args.overwrite, quiet=args.quiet)
    print(f"reconstructed {s['n_ir']} IR frames and {s['n_vis']} VIS frames in {s['seconds']:.1f} s "
          f"({s['ir_fps']:.1f} IR frames/s); outputs in {args.output}")
    return 0
