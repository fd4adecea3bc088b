"""Render a whole simulated capture and write it as a recording (RECORDING.md), truth included.

IR frame i is exposed around t_i = i / ir_fps (mid-exposure); VIS frame k is exposed with IR frame
``timing.vis_every * k + timing.vis_offset``. Background frames render the scene without its
moving foreground, at several sweep positions (the laser is on, as it often is in a real capture;
``background_laser=False`` turns it off).
Every frame's noise comes from its own seeded generator, so a recording is reproducible for a
given seed whatever the order of rendering.
"""
from __future__ import annotations

import concurrent.futures as cf
import contextlib
import dataclasses
import json
import time
from pathlib import Path

import cv2
import numpy as np

from irdepth.recording import RecordingWriter
from irdepth.rig import Rig, default_rig
from irdepth.sim.render import Renderer, SimParams
from irdepth.sim.scene import build_scene


def _png(img: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", img)
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return buf.tobytes()


def _mask_png(mask: np.ndarray) -> bytes:
    return _png(np.where(mask, 255, 0).astype(np.uint8))


def _rng(seed: int, kind: int, i: int) -> np.random.Generator:
    return np.random.default_rng([seed, kind, i])


def simulate(out: str | Path, *, scene: str = "walk", seconds: float = 4.0, rig: Rig | None = None,
             params: SimParams = SimParams(), seed: int = 0, motion: str = "walk",
             n_background: int = 5, n_frames: int | None = None, overwrite: bool = False,
             progress: bool = False, speed: float | None = None,
             background_laser: bool = True) -> dict:
    """Simulate a capture and write it to ``out``.

    Parameters
    ----------
    out : path
        The recording folder to create (written as ``out.partial`` until complete).
    scene : str
        A preset of :func:`irdepth.sim.scene.build_scene`.
    seconds : float
        Length of the capture; ``n_frames`` overrides it.
    rig : Rig, optional
        The rig to render with (default: :func:`irdepth.rig.default_rig`).
    params : SimParams
        Physical and sensor parameters.
    seed : int
        Seed of textures and noise.
    background_laser : bool, default True
        Render the background IR frames with the laser on (at several sweep positions, as a
        free-running rig gives them) or, False, with the laser off (stripes only).

    Returns
    -------
    dict
        Figures of the run: frames written, seconds, IR frames per second.
    """
    rig = rig or default_rig()
    # The rig written is the one rendered: its nominal sweep rate is the simulated one.
    rig = rig.replace(laser=dataclasses.replace(rig.laser, sweep_hz=params.sweep_hz))
    fps = rig.timing.ir_fps_hz
    n_ir = int(n_frames if n_frames is not None else round(seconds * fps))
    if n_ir < 1:
        raise ValueError("a capture needs at least one IR frame")
    sc = build_scene(scene, rig, seed=seed, motion=motion, speed=speed)
    renderer = Renderer(rig, sc, params)
    # A second renderer of the same scene renders every other frame in a second thread
    # (Embree and the numba kernels release the GIL).
    renderer2 = Renderer(rig, build_scene(scene, rig, seed=seed, motion=motion, speed=speed), params)
    background = Renderer(rig, sc.without_foreground(), params)
    vplanes = renderer.vplanes()
    t0 = time.perf_counter()
    betas = []
    pool = cf.ThreadPoolExecutor(max_workers=2)  # PNG encoding overlaps rendering
    pending: list[cf.Future] = []

    def submit(fn, *a):
        pending.append(pool.submit(fn, *a))
        if len(pending) > 4:
            pending.pop(0).result()

    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=n_ir, unit="IR frame", desc=f"simulate {scene}")
    # The bar is closed (its line ended) before an error leaves, so the message has a line of its own.
    with bar if bar is not None else contextlib.nullcontext(), \
            RecordingWriter(out, rig, overwrite=overwrite) as w:
        # Background: the empty scene, laser at several sweep positions. Which VIS pixels the
        # lamp lights in the empty scene tells the subject's cast shadow apart from static ones.
        bg_lit = background.render_vis(0.0, _rng(seed, 3, 10**6)).lit
        for j in range(n_background):
            tb = (j + 0.5) / max(n_background, 1) / params.sweep_hz
            f = background.render_ir(tb, _rng(seed, 2, j), laser=background_laser)
            submit(w.write_background_ir, j, f.image)
            v = background.render_vis(tb, _rng(seed, 3, j))
            submit(w.write_background_vis, j, v.rgb)
        def render(i):
            r = renderer if i % 2 == 0 else renderer2
            t = i / fps
            f = r.render_ir(t, _rng(seed, 0, i))
            k = rig.timing.vis_frame_of_ir(i)
            v = r.render_vis(t, _rng(seed, 1, i)) if k is not None else None
            return i, f, k, v

        def write(i, f, k, v):
            w.write_ir(i, f.image)
            w.write_gt_ir(i, f.depth_m, f.mask)
            w.write_extra(f"gt/ir_laser/{i:06d}.png", _mask_png(f.laser_lit))
            w.write_extra(f"gt/ir_stripe_lit/{i:06d}.png", _mask_png(f.stripe_lit))
            if v is not None:
                w.write_vis(k, v.rgb)
                w.write_gt_vis(k, v.depth_m, v.mask)
                shadow = bg_lit & ~v.lit & ~v.mask & (v.depth_m > 0)
                w.write_extra(f"gt/vis_shadow/{k:06d}.png", _mask_png(shadow))

        frames = cf.ThreadPoolExecutor(max_workers=2)
        inflight: list[cf.Future] = []
        nxt = 0
        while nxt < n_ir or inflight:
            while nxt < n_ir and len(inflight) < 2:  # bounded: memory does not grow with length
                inflight.append(frames.submit(render, nxt))
                nxt += 1
            i, f, k, v = inflight.pop(0).result()
            betas.append((i, f.beta))
            submit(write, i, f, k, v)
            if bar is not None:
                bar.update(1)
        frames.shutdown()
        for fut in pending:
            fut.result()
        w.write_hplane(betas)
        w.write_vplanes(vplanes)
        meta = dict(
            simulator="irdepth", scene=scene, description=sc.description, motion=motion, seed=seed,
            seconds=n_ir / fps, n_ir=n_ir, params=dataclasses.asdict(params),
            n_background=n_background, background_laser=background_laser,
            sweep=dict(waveform=renderer.sweep.waveform, sweep_hz=renderer.sweep.sweep_hz,
                       beta_min=renderer.sweep.beta_min, beta_max=renderer.sweep.beta_max,
                       phase=renderer.sweep.phase),
            exposure_s=renderer.exposure_s, stripe_alpha_period=renderer.screen.alpha_period,
        )
        w.write_extra("gt/meta.json", json.dumps(meta, indent=2))
    pool.shutdown()
    if bar is not None:
        bar.close()
    dt = time.perf_counter() - t0
    return dict(n_ir=n_ir, n_vis=rig.timing.vis_count(n_ir), seconds=dt, ir_fps=n_ir / dt)
