"""``irdepth calibrate``: every number of rig.toml from board captures (irdepth.calibrate)."""
from __future__ import annotations

import argparse
import re
from pathlib import Path

from irdepth.errors import InputError

PROCEDURE = """\
what to capture (details: docs/calibration.md)
  Print a chessboard with a laser printer (inkjet black can be invisible in the IR), one side
  odd and the other even (9×6 inner corners), squares of at least 8 px in the image at the
  reference strip's distance, a plain white margin around it; glue it to something flat and
  stiff. Put its size in CAPTURE_DIR/calib/calib.toml:
      [board]
      inner_corners = [9, 6]
      square_mm = 40
      border_mm = 40           # the white margin (optional)
      thickness_mm = 0         # how far its face stands off what it lies on (optional)
      [reference_strip]
      columns_px = [8, 40]     # optional; else the columns the board covers in strip/
  Light: a halogen or incandescent lamp (it shows in the IR and in colour); stripe light and
  laser off except in step 4. Every image: the whole board in view and sharp.

  1  calib/ir_board/*.png, calib/vis_board/*.png — 10–20 views per camera: board at 0.5–2 m,
     tilted up to 45° left, right, up and down, rolled a little, reaching into every corner of
     the image. Good: RMS reprojection below 0.3 px, no view above 1 px.
  2  calib/stereo/ir/NAME.png + calib/stereo/vis/NAME.png — 5–10 poses seen by both cameras
     at the same instant (board still, or a hardware-synchronised pair). Also used in step 1.
     Good: per-pair PnP spread below 0.1° and a few mm.
  3  calib/strip/*.png — 1–3 IR views of the board laid flat on the reference strip (e.g. at
     its top and bottom). Good: corners off the plane below 1 mm.
  4  calib/lights/POSE/board.png + calib/lights/POSE/lit_*.png — 4–6 poses of the board on a
     stand at 0.7–1.5 m, each pitched (top or bottom edge turned away, 20–40°) AND yawed
     (left or right edge turned away, 20–40°), in different combinations: board.png with the
     room light on, stripe light and laser off; then, without touching the board, room light
     off, stripe light and laser on, 3–5 frames with the laser at different heights on the
     board (the sweep running). Pitch shows Sx, yaw shows My. Good: Sx and My uncertainty
     below 2 mm, residuals below 2 mm.

try it on simulated captures
  irdepth calibrate --simulate-captures /tmp/cal        (writes /tmp/cal/calib and the truth)
  irdepth calibrate /tmp/cal -o /tmp/cal/rig.toml --compare /tmp/cal/truth_rig.toml
"""


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "calibrate", help="calibrate the rig (rig.toml) from chessboard captures",
        description="Measure every number of rig.toml from images of a chessboard — both\n"
                    "cameras' intrinsics, the IR→VIS transform, the reference strip's plane, the\n"
                    "stripe light's baseline Sx and the mirror axis' height My — printing each\n"
                    "step's figures, then write rig.toml. Frame timing and the laser's sweep rate\n"
                    "are copied from calib.toml (they cannot be seen in still images).",
        epilog=PROCEDURE, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("capture_dir", metavar="CAPTURE_DIR", nargs="?",
                   help="folder holding calib/ (layout below)")
    p.add_argument("-o", "--output", metavar="RIG_TOML",
                   help="rig file to write (default: CAPTURE_DIR/rig.toml)")
    p.add_argument("--board", metavar="COLSxROWS",
                   help="inner corners of the board, e.g. 9x6 (overrides calib.toml; needs --square-mm)")
    p.add_argument("--square-mm", type=float, metavar="MM", help="square size, millimetres")
    p.add_argument("--border-mm", type=float, default=0.0, metavar="MM",
                   help="white margin around the squares, millimetres (with --board; default 0)")
    p.add_argument("--thickness-mm", type=float, default=0.0, metavar="MM",
                   help="board thickness, millimetres (with --board; default 0)")
    p.add_argument("--strip-columns", metavar="FIRST:LAST",
                   help="the reference strip's IR columns (overrides calib.toml)")
    p.add_argument("--compare", metavar="TRUE_RIG_TOML",
                   help="print the calibrated rig's errors against a known rig (e.g. a simulator's)")
    p.add_argument("--simulate-captures", metavar="DIR",
                   help="render a capture folder DIR/calib from the default rig (and DIR/truth_rig.toml) "
                        "instead of calibrating")
    p.add_argument("--size", default="640x480", metavar="WxH",
                   help="image size of --simulate-captures (default 640x480)")
    p.add_argument("--seed", type=int, default=0, help="seed of --simulate-captures (default 0)")
    return p


def _pair(text: str, sep: str, what: str) -> tuple[int, int]:
    m = re.fullmatch(rf"\s*(\d+)\s*{sep}\s*(\d+)\s*", text or "")
    if not m:
        raise InputError(f"{what}: expected two integers like 9{sep}6, got {text!r}")
    return int(m.group(1)), int(m.group(2))


def run(args: argparse.Namespace) -> int:
    from irdepth import calibrate as cal
    from irdepth.rig import default_rig, load_rig, save_rig

    if args.simulate_captures:
        from irdepth.sim.boards import board_for_rig, render_captures

        w, h = _pair(args.size, "x", "--size")
        if w < 160 or h < 120:
            raise InputError(f"--size: {w}x{h} is too small for a chessboard; use at least 320x240")
        rig = default_rig(w, h)
        board = board_for_rig(rig)
        print(f"rendering calibration captures of the default {w}×{h} rig with a {board} board "
              f"(seed {args.seed}) …")
        sim = render_captures(rig, board, seed=args.seed)
        root = cal.save_captures(args.simulate_captures, sim.captures)
        truth = Path(args.simulate_captures) / "truth_rig.toml"
        save_rig(rig, truth)
        cs = sim.captures
        print(f"wrote {root}: {len(cs.ir_board)} IR and {len(cs.vis_board)} VIS board views, "
              f"{len(cs.stereo)} stereo pairs, {len(cs.strip)} strip views, {len(cs.lights)} lights poses")
        print(f"wrote {truth} (the rig they were rendered from)")
        print(f"next: irdepth calibrate {args.simulate_captures} --compare {truth}")
        return 0

    if not args.capture_dir:
        raise InputError("CAPTURE_DIR: missing (or give --simulate-captures DIR)")
    board = None
    if args.board:
        if args.square_mm is None:
            raise InputError("--board: needs --square-mm, the square size")
        cols, rows = _pair(args.board, "x", "--board")
        board = cal.Board(cols=cols, rows=rows, square_m=args.square_mm / 1000.0,
                          border_m=args.border_mm / 1000.0, thickness_m=args.thickness_mm / 1000.0)
    elif args.square_mm is not None:
        raise InputError("--square-mm: give --board COLSxROWS with it")
    columns = _pair(args.strip_columns, ":", "--strip-columns") if args.strip_columns else None
    out = Path(args.output) if args.output else Path(args.capture_dir) / "rig.toml"
    rig, _ = cal.calibrate_rig(args.capture_dir, board=board, strip_columns_px=columns, log=print)
    save_rig(rig, out)
    print(f"wrote {out}")
    if args.compare:
        truth = load_rig(args.compare)
        errs = cal.rig_errors(rig, truth)
        print(f"errors against {args.compare}:")
        for cam in ("ir", "vis"):
            print(f"  {cam.upper():3s} fx {errs[f'{cam}_fx_rel'] * 100:+.3f} %  fy {errs[f'{cam}_fy_rel'] * 100:+.3f} %  "
                  f"cx {errs[f'{cam}_cx_px']:+.2f} px  cy {errs[f'{cam}_cy_px']:+.2f} px  "
                  f"rays ≤ {errs[f'{cam}_ray_px']:.2f} px")
        print(f"  IR→VIS rotation {errs['rotation_deg']:.3f}°, translation {errs['translation_m'] * 1000:.2f} mm")
        print(f"  Sx {errs['sx_m'] * 1000:+.2f} mm, My {errs['my_m'] * 1000:+.2f} mm, "
              f"strip depth ≤ {errs['strip_depth_m'] * 1000:.2f} mm")
    return 0
