"""``irdepth simulate``: render a simulated capture with ground truth."""
from __future__ import annotations

import argparse
import dataclasses
import math

from irdepth.errors import InputError

MAX_SIZE_PX = 8192
"""Largest --width / --height: a frame of the renderer's buffers must fit in memory."""


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "simulate", help="render a simulated capture (IR, VIS, background, ground truth)",
        description="Render a simulated capture of the rig as a recording folder (RECORDING.md), "
                    "ground truth included. The rig written to REC/rig.toml is the one rendered.")
    p.add_argument("-o", "--output", required=True, help="recording folder to create")
    p.add_argument("--scene", default="walk", help="walk (default), objects, planes, occlude")
    p.add_argument("--motion", default="walk", help="motion-capture clip for the person (walk, run, dance_a, punch, spin, ...)")
    p.add_argument("--speed", type=float, default=None, help="playback speed of the clip (default per scene)")
    p.add_argument("--seconds", type=float, default=4.0, help="length of the capture (default 4)")
    p.add_argument("--frames", type=int, default=None, help="number of IR frames (overrides --seconds)")
    p.add_argument("--width", type=int, default=640, help="IR and VIS width in pixels (default 640)")
    p.add_argument("--height", type=int, default=480, help="IR and VIS height in pixels (default 480)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--rig", default=None, help="render with this rig.toml instead of the default rig")
    p.add_argument("--sx", type=float, default=None, help="stripe light baseline Sx in metres (negative: light on the left)")
    p.add_argument("--my", type=float, default=None, help="mirror axis My in metres (negative: above the camera)")
    p.add_argument("--strip-columns", default=None, help="reference strip columns A:B (e.g. 600:632 for the right side)")
    p.add_argument("--strip-depth", type=float, default=None, help="reference strip depth in metres (fronto-parallel)")
    p.add_argument("--vis-offset", type=int, default=None, help="timing.vis_offset")
    p.add_argument("--vis-translation", default=None, help="IR→VIS translation tx,ty,tz in metres")
    p.add_argument("--waveform", default="triangle", choices=["triangle", "sawtooth", "sine"], help="laser sweep waveform")
    p.add_argument("--sweep-hz", type=float, default=2.13, help="laser sweep cycles per second (default 2.13: about 2 Hz, free-running)")
    p.add_argument("--noise", type=float, default=1.0, help="scale of shot and read noise (0 = none)")
    p.add_argument("--stripe-period", type=float, default=16.0, help="stripe period in IR pixels")
    p.add_argument("--stripe-duty", type=float, default=0.5,
                   help="bright fraction of a stripe period (default 0.5)")
    p.add_argument("--laser-height", type=float, default=7.5, help="laser band height in IR pixels")
    p.add_argument("--bit-depth", type=int, default=8, choices=[8, 16], help="IR PNG bit depth")
    p.add_argument("--background", type=int, default=5, help="number of background frames")
    p.add_argument("--background-laser-off", action="store_true",
                   help="render the background IR frames with the laser off (default: on, at several sweep positions)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing recording")
    return p


def rig_from_args(args):
    from irdepth.rig import ReferenceStrip, default_rig, load_rig

    rig = load_rig(args.rig) if args.rig else default_rig(args.width, args.height)
    if args.sx is not None:
        rig = rig.replace(stripe_light=dataclasses.replace(rig.stripe_light, position_m=(args.sx, 0.0, 0.0)))
    if args.my is not None:
        p = rig.laser.mirror_position_m
        rig = rig.replace(laser=dataclasses.replace(rig.laser, mirror_position_m=(p[0], args.my, p[2])))
    strip = rig.reference_strip
    if args.strip_columns:
        try:
            a, b = (int(x) for x in args.strip_columns.split(":"))
        except ValueError:
            raise InputError(f"--strip-columns: expected A:B, got {args.strip_columns!r}") from None
        if not 0 <= a <= b < rig.ir_camera.width_px:
            raise InputError(f"--strip-columns: {a}:{b} is not inside the image width {rig.ir_camera.width_px}")
        strip = ReferenceStrip(columns_px=(a, b), plane=strip.plane)
    if args.strip_depth is not None:
        if args.strip_depth <= 0:
            raise InputError(f"--strip-depth: must be positive, got {args.strip_depth}")
        strip = ReferenceStrip(columns_px=strip.columns_px, plane=(0.0, 0.0, 1.0, -args.strip_depth))
    rig = rig.replace(reference_strip=strip)
    if args.vis_offset is not None:
        if not 0 <= args.vis_offset < rig.timing.vis_every:
            raise InputError(f"--vis-offset: must be in 0..{rig.timing.vis_every - 1}")
        rig = rig.replace(timing=dataclasses.replace(rig.timing, vis_offset=args.vis_offset))
    if args.vis_translation:
        try:
            t = tuple(float(x) for x in args.vis_translation.split(","))
            assert len(t) == 3
        except (ValueError, AssertionError):
            raise InputError(f"--vis-translation: expected tx,ty,tz, got {args.vis_translation!r}") from None
        rig = rig.replace(vis_camera=dataclasses.replace(rig.vis_camera, translation_m=t))
    # Re-validate the whole rig exactly as a reader would.
    from irdepth.rig import rig_from_dict, rig_to_dict

    return rig_from_dict(rig_to_dict(rig), "rig (from the command line)")


def run(args) -> int:
    from irdepth.sim.render import SimParams
    from irdepth.sim.scene import SCENES
    from irdepth.sim.simulate import simulate

    if args.scene not in SCENES:
        raise InputError(f"--scene: unknown scene {args.scene!r}; known: {', '.join(SCENES)}")
    if args.width < 32 or args.height < 24:
        raise InputError(f"--width/--height: {args.width}x{args.height} is too small (at least 32x24)")
    if args.width > MAX_SIZE_PX or args.height > MAX_SIZE_PX:
        raise InputError(f"--width/--height: {args.width}x{args.height} is too large (at most "
                         f"{MAX_SIZE_PX}x{MAX_SIZE_PX})")
    if not (math.isfinite(args.sweep_hz) and args.sweep_hz > 0):
        raise InputError(f"--sweep-hz: must be a positive number, got {args.sweep_hz}")
    if not (math.isfinite(args.noise) and args.noise >= 0):
        raise InputError(f"--noise: must be a number, 0 or more, got {args.noise}")
    if not (math.isfinite(args.stripe_period) and args.stripe_period >= 2):
        raise InputError(f"--stripe-period: must be at least 2 IR pixels (one lit, one dark), "
                         f"got {args.stripe_period}")
    if not (math.isfinite(args.laser_height) and args.laser_height > 0):
        raise InputError(f"--laser-height: must be a positive number of IR pixels, got {args.laser_height}")
    if args.speed is not None and not (math.isfinite(args.speed) and args.speed > 0):
        raise InputError(f"--speed: must be a positive playback speed, got {args.speed}")
    if args.background < 1:
        raise InputError(f"--background: a recording needs at least 1 background frame, got {args.background}")
    if args.frames is not None and args.frames < 1:
        raise InputError(f"--frames: must be 1 or more, got {args.frames}")
    if not (math.isfinite(args.stripe_duty) and 0.1 <= args.stripe_duty <= 0.9):
        raise InputError(f"--stripe-duty: must lie between 0.1 and 0.9, got {args.stripe_duty}")
    if args.frames is None and not (math.isfinite(args.seconds) and args.seconds > 0):
        raise InputError(f"--seconds: must be a positive number, got {args.seconds}")
    rig = rig_from_args(args)
    base = SimParams()
    params = dataclasses.replace(
        base, waveform=args.waveform, sweep_hz=args.sweep_hz,
        read_noise_dn=base.read_noise_dn * args.noise, shot_noise_gain=base.shot_noise_gain * args.noise,
        stripe_period_px=args.stripe_period, stripe_duty=args.stripe_duty,
        laser_height_px=args.laser_height, bit_depth=args.bit_depth)
    try:
        stats = simulate(args.output, scene=args.scene, seconds=args.seconds, rig=rig, params=params,
                         seed=args.seed, motion=args.motion, n_background=args.background,
                         n_frames=args.frames, overwrite=args.overwrite, progress=True, speed=args.speed,
                         background_laser=not args.background_laser_off)
    except ValueError as e:
        if isinstance(e, InputError):
            raise
        raise InputError(str(e)) from None
    print(f"wrote {args.output}: {stats['n_ir']} IR + {stats['n_vis']} VIS frames in {stats['seconds']:.1f} s "
          f"({stats['ir_fps']:.1f} IR frames/s)")
    return 0
