"""A recording mirrored left to right: the control for "does anything depend on the side?".

The mirror x → −x of IR-camera coordinates maps a capture onto another valid capture of a mirrored
world: every image (IR, VIS, background, truth) flipped about its vertical axis, the stripe light on
the other side (Sx → −Sx), the VIS camera and the reference strip mirrored, every V-plane x = Sx − α·z
onto x = −Sx + α·z (α → −α, and its edge read left to right with the opposite polarity), the H-planes
unchanged (the mirror axis is parallel to x). Unlike a simulation with the light on the other side,
which is a mirrored light but not a mirrored scene (the person's arms, the room light and the
shadows stay where they were), the mirrored recording is the same scene seen in a mirror: code
without a side preference reconstructs it to the mirror image of the original's reconstruction, and
its figures against its (mirrored) truth are the original's.

The image is flipped about its centre column, which is the principal point's mirror only when
cx = (W − 1)/2; the mirrored rig therefore takes cx → W − 1 − cx (and the VIS camera's likewise), so
the mirrored rig describes the flipped images exactly for any cx. Lens distortion is mirrored too
(OpenCV's p2 changes sign; k1, k2, k3 and p1 do not).

Used by ``tests/test_symmetry.py`` and described in ``docs/simulator.md``.
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import cv2
import numpy as np

from irdepth.errors import InputError
from irdepth.recording import Recording, RecordingWriter
from irdepth.rig import Rig

__all__ = ["mirror_rig", "mirror_recording"]

_M = np.diag([-1.0, 1.0, 1.0])


def _mirror_distortion(d) -> tuple[float, ...]:
    d = [float(x) for x in d]
    if len(d) >= 4:
        d[3] = -d[3]  # p2: x' gains 2·p2·x² + p2·r², y' gains 2·p2·x·y (odd in x, even in x)
    return tuple(d)


def mirror_rig(rig: Rig) -> Rig:
    """The rig seen in a mirror x → −x: the rig of the left-right flipped images.

    ``cx → W − 1 − cx`` (both cameras), distortion p2 → −p2, VIS rotation R → M·R·M and
    translation tx → −tx (M = diag(−1, 1, 1)), stripe light and mirror axis x → −x, reference
    strip columns (c0, c1) → (W − 1 − c1, W − 1 − c0) and plane nx → −nx. Applied twice it gives
    the rig back.
    """
    ir, vis = rig.ir_camera, rig.vis_camera
    ir2 = dataclasses.replace(ir, cx_px=(ir.width_px - 1) - ir.cx_px,
                              distortion=_mirror_distortion(ir.distortion))
    R = _M @ np.asarray(vis.rotation, np.float64) @ _M
    t = np.asarray(vis.translation_m, np.float64) * np.array([-1.0, 1.0, 1.0])
    vis2 = dataclasses.replace(vis, cx_px=(vis.width_px - 1) - vis.cx_px,
                               distortion=_mirror_distortion(vis.distortion),
                               rotation=tuple(tuple(float(x) for x in r) for r in R),
                               translation_m=tuple(float(x) for x in t))
    S = rig.stripe_light.position_m
    M = rig.laser.mirror_position_m
    c0, c1 = rig.reference_strip.columns_px
    p = rig.reference_strip.plane
    W = ir.width_px
    return rig.replace(
        ir_camera=ir2, vis_camera=vis2,
        stripe_light=dataclasses.replace(rig.stripe_light, position_m=(-S[0], S[1], S[2])),
        laser=dataclasses.replace(rig.laser, mirror_position_m=(-M[0], M[1], M[2])),
        reference_strip=dataclasses.replace(rig.reference_strip,
                                            columns_px=(W - 1 - int(c1), W - 1 - int(c0)),
                                            plane=(-p[0], p[1], p[2], p[3])))


def _flip(img: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(img[:, ::-1])


def _png(mask: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", np.where(mask, 255, 0).astype(np.uint8))
    if not ok:
        raise InputError("mirror_recording: could not encode a truth mask as PNG")
    return buf.tobytes()


def mirror_recording(src: str | Path, dst: str | Path, *, overwrite: bool = False) -> Path:
    """Write the left-right mirror of recording ``src`` to ``dst`` (RECORDING.md layout).

    Parameters
    ----------
    src : path
        Any recording (PNG folders or videos); its ground truth, when present, is mirrored too:
        depths and masks flipped, ``vplanes`` (edge, polarity, α) → (−edge, −polarity, −α),
        ``hplane`` unchanged, the simulator's extra masks (``ir_laser``, ``ir_stripe_lit``,
        ``vis_shadow``) flipped, ``meta.json`` copied with ``"mirrored_from"`` added and the VIS
        lamp's x negated.
    dst : path
        The new recording folder (PNG folders, 8- or 16-bit IR as the source).
    overwrite : bool, keyword-only
        Replace an existing ``dst``.

    Returns
    -------
    Path
        ``dst``.
    """
    rec = Recording(src)
    dst = Path(dst)
    if dst.resolve() == rec.path.resolve():
        raise InputError(f"{dst}: mirror_recording cannot write over its source")
    with RecordingWriter(dst, mirror_rig(rec.rig), overwrite=overwrite) as w:
        for i, f in rec.iter_ir():
            w.write_ir(i, _flip(f))
        for k, f in rec.iter_vis():
            w.write_vis(k, _flip(f))
        for j, f in enumerate(rec.background_ir()):
            w.write_background_ir(j, _flip(f))
        for j, f in enumerate(rec.background_vis()):
            w.write_background_vis(j, _flip(f))
        if rec.has_gt:
            for i in range(rec.n_ir):
                w.write_gt_ir(i, _flip(rec.gt_ir_depth_m(i)), _flip(rec.gt_ir_mask(i)))
                for part in ("ir_laser", "ir_stripe_lit"):
                    m = rec.gt_extra_mask(part, i, required=False)
                    if m is not None:
                        w.write_extra(f"gt/{part}/{i:06d}.png", _png(_flip(m)))
            for k in range(rec.n_vis_stored):
                w.write_gt_vis(k, _flip(rec.gt_vis_depth_m(k)), _flip(rec.gt_vis_mask(k)))
                m = rec.gt_extra_mask("vis_shadow", k, required=False)
                if m is not None:
                    w.write_extra(f"gt/vis_shadow/{k:06d}.png", _png(_flip(m)))
            b = rec.gt_hplane()
            w.write_hplane((i, float(b[i])) for i in range(len(b)))
            vp = rec.gt_vplanes()
            w.write_vplanes((-int(e), -int(p), -float(a))
                            for e, p, a in zip(vp["edge"], vp["polarity"], vp["alpha"]))
            meta = rec.path / "gt" / "meta.json"
            if meta.is_file():
                try:
                    m = json.loads(meta.read_text())
                except (OSError, ValueError) as e:
                    raise InputError(f"{meta}: unreadable ({e})") from None
                m["mirrored_from"] = str(rec.path)
                light = m.get("params", {}).get("vis_light_m") if isinstance(m, dict) else None
                if isinstance(light, list) and light:
                    light[0] = -float(light[0])
                w.write_extra("gt/meta.json", json.dumps(m, indent=2))
    rec.close()
    return dst
