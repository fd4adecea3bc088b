"""The streaming reconstruction: a recording in, dense depth for every colour frame out.

Stages, each a pure function of its own module, chained here (paper Sections III–IV):

1. ``hline.hline_candidates``   matched filter for the laser band, per IR frame;
2. ``hline.locate_hline``       the static scene (per-pixel minimum of two other frames: offline
                                the previous and the next, causally the two previous) removed —
                                the XOR step —, band shape tests, one sub-pixel row per column;
3. ``silhouette.ir_silhouette`` background difference → IR foreground;
4. ``vlines.detect_vlines``     stripe edges → V-line segments clipped to the silhouette;
5. ``identify.Identifier``      H-plane β, then α of every V-line (intra, inter, counting, inter
                                again; catalogue and sweep prediction), over a bounded window;
6. depth on the lines (Eq. 6) → ``ir_lines/``;
7. for the IR frame exposed with a VIS frame: ``project.project_lines_to_vis``,
   ``vis_silhouette.vis_silhouette`` (cast shadow removed), ``densify.densify`` → ``depth/``.

Memory is bounded: frames are read one at a time and only the identification window (about one
sweep period) is held, so a long recording costs what a short one does.
"""
from __future__ import annotations

import dataclasses
import itertools
import math
import time
from collections import defaultdict, deque
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from irdepth import __version__
from irdepth.densify import densify
from irdepth.errors import InputError
from irdepth.hline import HEIGHT_PX, THRESHOLD as HLINE_THRESHOLD, band_gap_px, band_mask, estimate_laser_height, hline_candidates, locate_hline
from irdepth.identify import FrameLines, IdentifyConfig, Identifier, frame_counts, line_depth_m, sparse_depth_image
from irdepth.hplane import hline_depth_m
from irdepth.output import OutputWriter
from irdepth.project import project_candidates_to_vis, project_lines_to_vis
from irdepth.recording import Recording
from irdepth.silhouette import CLOSE_PX, THRESHOLD as SIL_THRESHOLD
from irdepth.silhouette import (background_model, background_noise_dn, ir_silhouette,
                                sequence_offset_dn, stripe_period_px)
from irdepth.vis_silhouette import adapt_to_sequence, vis_background, vis_silhouette
from irdepth.vlines import EDGE_THRESHOLD, STRENGTH_WINDOW_PX, detect_vlines, frame_stripe_duty


@dataclass(frozen=True)
class ReconstructConfig:
    """What a reconstruction does; every field has the default the CLI uses."""

    causal: bool = False
    """Live mode: use only past frames (H-line XOR with the previous frame, causal identification)."""
    identify: IdentifyConfig = field(default_factory=IdentifyConfig)
    """Identification switches and thresholds (``causal`` above overrides ``identify.causal``)."""
    laser_height_px: float | None = None
    """Height of the laser band in IR pixels (exposure time × sweep speed); None: measured on
    the first frames of the range (:func:`irdepth.hline.estimate_laser_height`), falling back
    to 7.5 where no clear band is seen."""
    laser_height_frames: int = 30
    """IR frames the band height is measured on when it is not given."""
    adapt: bool = True
    """Scale the detectors to the capture, measured on its background frames: the thresholds in
    DN (H-line, IR silhouette, V-line edges) with the camera's noise where it is above
    ``noise_ref_dn`` (never below their defaults), and the sizes tied to the stripe period
    (the silhouette's closing across dark stripes, the V-lines' strength window) with the
    period (:func:`irdepth.silhouette.background_noise_dn`, :func:`~irdepth.silhouette.stripe_period_px`),
    and the V-lines' stripe widths with the bright share of the period
    (:func:`irdepth.vlines.frame_stripe_duty`)."""
    read_ahead: int = 2
    """IR frames whose features a second thread computes ahead of identification (0: one
    thread)."""
    write_behind: int = 2
    """Identified IR frames queued for a third thread that triangulates them, runs the VIS
    stage (projection, silhouette, dense depth) and writes the outputs, while identification
    goes on (0: in the identifying thread). The outputs are the same either way."""
    noise_ref_dn: float = 2.1
    """Camera noise (8-bit DN) at which the detectors' default thresholds were set: the simulator's
    default, measured by :func:`irdepth.silhouette.background_noise_dn`."""
    densify_method: str | None = None
    """Interpolator of :func:`irdepth.densify.densify` (None: its default)."""
    dense_reach_lines: float | None | str = "auto"
    """Dense depth only within this many line spacings of a sample
    (:func:`irdepth.densify.densify`'s ``max_reach_lines``); None: everywhere in the silhouette;
    "auto": 3 in causal mode, None offline. Live, whole regions wait for the H-line to cross
    them and the fill would give them another surface's depth. Measured (dense coverage / p90,
    640×480, everywhere → 3 spacings): causal walk 2 s 0.989 / 222 mm → 0.915 / 104 mm, causal
    walk with the light on the left 0.979 / 228 mm → 0.888 / 112 mm, causal objects 0.954 / 13.0
    mm → 0.953 / 13.0 mm (before the V-lines' plateau fit: walk 0.984 / 190 → 0.913 / 55 mm);
    offline, measured before the plateau fit, walk 2 s 0.994 / 19.1 mm (unchanged), light on the left 0.991
    / 29.9 → 0.987 / 28.1 mm, run 0.989 / 54 → 0.971 / 32 mm, dance 0.968 / 251 → 0.846 / 119
    mm, occlude 4 s 0.983 / 15.1 → 0.970 / 13.1 mm, objects 0.9998 / 14.1 → 0.998 / 14.0 mm:
    offline, most captures would fall below the 0.98 coverage goal, hence "auto"."""
    remove_shadow: bool = True
    """Remove the subject's cast shadow from the VIS silhouette."""
    line_evidence: bool = True
    """Unidentified V-line pixels (projected at the frame's median line depth) count as
    evidence of the subject in the VIS silhouette."""
    resolve_candidates: bool = True
    """Give the dense stage every catalogue plane of each unidentified V-line as a hypothesis;
    it keeps the one that lies on the surface the identified lines give
    (:func:`irdepth.densify.resolve_candidates`)."""
    ply: bool = False
    """Write a coloured point cloud per VIS frame."""
    preview: bool = True
    """Write ``preview.png``, a contact sheet of colour | depth."""
    preview_video: bool = False
    """Write ``preview.mp4`` of colour | depth for every VIS frame."""


class _Timer:
    """Wall and CPU time (of the thread that runs it) per stage, milliseconds."""

    def __init__(self):
        self.ms = defaultdict(float)
        self.cpu_ms = defaultdict(float)
        self.n = defaultdict(int)

    def __call__(self, name: str):
        return _Span(self, name)


class _Span:
    def __init__(self, timer, name):
        self.t, self.name = timer, name

    def __enter__(self):
        self.t0 = time.perf_counter()
        self.c0 = time.thread_time()

    def __exit__(self, *a):
        self.t.ms[self.name] += 1e3 * (time.perf_counter() - self.t0)
        self.t.cpu_ms[self.name] += 1e3 * (time.thread_time() - self.c0)
        self.t.n[self.name] += 1


def _line_samples(fl: FrameLines, z: np.ndarray, rig, silhouette: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Identified line pixels (depth ``z`` from :func:`line_depth_m`) and H-line pixels with their
    depth: rows, cols, depth_m, confidence.

    H-line pixels are kept only inside the IR silhouette (the subject), as the V-lines are."""
    vl = fl.vlines
    ok = np.isfinite(z) & (z > 0)
    rows, cols, depth, conf = [vl.row[ok]], [vl.col_px[ok]], [z[ok]], [np.asarray(fl.confidence)[ok]]
    if np.isfinite(fl.beta):
        zh = hline_depth_m(fl.hline, fl.beta, rig)
        hc = np.flatnonzero(np.isfinite(zh) & (zh > 0))
        if silhouette is not None and len(hc):
            r = np.clip(np.round(fl.hline.row_px[hc]).astype(np.int64), 0, silhouette.shape[0] - 1)
            hc = hc[silhouette[r, hc]]
        rows.append(fl.hline.row_px[hc])
        cols.append(hc.astype(np.float64))
        depth.append(zh[hc])
        conf.append(np.full(len(hc), 0.8, np.float32))
    return (np.concatenate(rows).astype(np.float64), np.concatenate(cols).astype(np.float64),
            np.concatenate(depth), np.concatenate(conf).astype(np.float32))


def _ahead(stream, *, depth: int):
    """Iterate ``stream`` in a worker thread, ``depth`` items ahead (0: in this thread).

    An exception in the worker is raised here, at the item it stopped at; leaving the loop
    early (an exception here) stops the worker at its next item."""
    if depth <= 0:
        yield from stream
        return
    import queue
    import threading

    q: queue.Queue = queue.Queue(maxsize=depth)
    stop = threading.Event()
    done = object()

    def put(msg) -> bool:
        while not stop.is_set():
            try:
                q.put(msg, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def work():
        try:
            for item in stream:
                if not put(("item", item)):
                    return
            put(("end", done))
        except BaseException as e:  # handed to the consumer
            put(("error", e))

    t = threading.Thread(target=work, name="irdepth-features", daemon=True)
    t.start()
    try:
        while True:
            kind, item = q.get()
            if kind == "item":
                yield item
            elif kind == "error":
                raise item
            else:
                return
    finally:
        stop.set()
        t.join(timeout=5.0)


class _Behind:
    """Run ``fn(item)`` on submitted items, in order, in a worker thread with at most ``depth``
    items waiting (``depth`` 0: at once, in the caller's thread).

    An exception in the worker is raised in the caller at its next :meth:`submit` or at
    :meth:`close`; the items after it are not run. :meth:`cancel` drops what is waiting."""

    _END = object()

    def __init__(self, fn: Callable, *, depth: int, name: str):
        self.fn, self.depth = fn, depth
        self.error: BaseException | None = None
        self.cancelled = False
        if depth > 0:
            import queue
            import threading

            self.q = queue.Queue(maxsize=depth)
            self.t = threading.Thread(target=self._work, name=name, daemon=True)
            self.t.start()

    def _work(self) -> None:
        while True:
            item = self.q.get()
            if item is self._END:
                return
            if self.error is None and not self.cancelled:
                try:
                    self.fn(item)
                except BaseException as e:  # handed to the caller
                    self.error = e

    def _raise(self) -> None:
        if self.error is not None:
            e, self.error = self.error, None
            self.cancelled = True
            raise e

    def submit(self, item) -> None:
        if self.depth <= 0:
            self.fn(item)
            return
        self._raise()
        self.q.put(item)

    def close(self) -> None:
        """Wait until every submitted item has run; raise the worker's exception if any."""
        if self.depth > 0:
            self.q.put(self._END)
            self.t.join()
        self._raise()

    def cancel(self) -> None:
        """Stop the worker without running the items still waiting."""
        if self.depth > 0 and self.t.is_alive():
            self.cancelled = True
            self.q.put(self._END)
            self.t.join()


def recording_features(rec: Recording, *, live: bool = False) -> list[tuple]:
    """The IR features of every frame of a recording with the detectors' default settings, for
    measurement: ``(i, hline, vlines, silhouette)`` per frame, the H-line cleaned with the
    frames :func:`reconstruct` pairs it with (offline the previous and the next frame, the two
    nearest at the ends; ``live``: the two previous). Holds every frame in memory: for short
    captures (tests, benchmarks), not for streaming."""
    bg = background_model(rec.background_ir())
    frames = [rec.ir_frame(i) for i in range(rec.n_ir)]
    cands = [hline_candidates(f) for f in frames]
    n = len(frames)
    out = []
    for i in range(n):
        nb = [j for j in ((i - 1, i - 2) if live else (i - 1, i + 1)) if 0 <= j < n]
        if not live and len(nb) < 2:
            nb = [j for j in (i - 1, i + 1, i + 2, i - 2) if 0 <= j < n][:2]
        mask, resp = cands[i]
        hl = locate_hline(resp, mask, prev_response=cands[nb[0]][1] if nb else None,
                          next_response=cands[nb[1]][1] if len(nb) > 1 else None)
        sil = ir_silhouette(frames[i], bg, hline=hl)
        out.append((i, hl, detect_vlines(frames[i], sil, hline=hl), sil))
    return out


def background_lines(bg_frames, *, height_px: float = HEIGHT_PX, hline_threshold: float = HLINE_THRESHOLD,
                     edge_threshold: float = EDGE_THRESHOLD,
                     strength_window_px: float = STRENGTH_WINDOW_PX, min_frames: int = 3) -> list[tuple]:
    """The H-line and the V-lines of every background frame, for
    :meth:`irdepth.identify.Identifier.learn_background`.

    Each frame's H-line is cleaned (the XOR step) with the two background frames next to it in
    the list, which show the laser at other rows (METHOD.md: background frames may show the
    laser sweeping); the V-lines are detected on the whole frame, as the empty scene has no
    silhouette to clip to. A frame with the laser off gives an H-line with no columns. With fewer
    than ``min_frames`` frames there is nothing to clean an H-line with — the static bright
    horizontal edges of the scene would pass for the laser and put wrong planes into the
    catalogue — and the result is empty (measured on a 24-frame 320×240 objects capture with one
    background frame: gross 2.7 % → 4.0 % when learnt from; two frames, each H-line cleaned with
    the other only, were not measured, and three is also what the silhouette's background band
    asks for).

    Parameters
    ----------
    bg_frames : sequence of ndarray (H, W)
        The background IR frames, in the recording's order.
    height_px, hline_threshold, edge_threshold, strength_window_px : float
        The detectors' settings, as for the sequence's frames.
    min_frames : int
        Fewest background frames to learn from (each H-line is cleaned with two others).

    Returns
    -------
    list of (HLine, VLines)
    """
    frames = list(bg_frames)
    for k, f in enumerate(frames):
        shape = np.shape(f)
        if len(shape) != 2 or shape != np.shape(frames[0]):
            raise InputError(f"background frame {k}: shape {shape}, expected a 2-D IR frame like "
                             f"frame 0's {np.shape(frames[0])}")
    if len(frames) < max(min_frames, 1):
        return []
    cands = [hline_candidates(f, height_px=height_px, threshold=hline_threshold) for f in frames]
    whole = np.ones(frames[0].shape[:2], bool)
    out = []
    for k, frame in enumerate(frames):
        others = sorted((j for j in range(len(frames)) if j != k), key=lambda j: (abs(j - k), j))[:2]
        kw = {}
        if others:
            kw["prev_response"] = cands[others[0]][1]
        if len(others) > 1:
            kw["next_response"] = cands[others[1]][1]
        mask, resp = cands[k]
        hl = locate_hline(resp, mask, height_px=height_px, threshold=hline_threshold, **kw)
        vl = detect_vlines(frame, whole, hline=hl, band_height_px=height_px, threshold=edge_threshold,
                           strength_window_px=strength_window_px)
        out.append((hl, vl))
    return out


def recording_background_lines(rec: Recording) -> list[tuple]:
    """:func:`background_lines` of a recording's background frames with the detectors' default
    settings (as :func:`recording_features`), for measurement with
    ``identify_sequence(..., background=...)``."""
    return background_lines(rec.background_ir())


def _check_config(config: ReconstructConfig) -> None:
    """One-line InputError for a setting no stage can use."""
    def bad(name, why):
        raise InputError(f"ReconstructConfig.{name}: {why}, got {getattr(config, name)!r}")

    h = config.laser_height_px
    if h is not None and not (isinstance(h, (int, float)) and math.isfinite(h) and h >= 0.5):
        bad("laser_height_px", "must be None (measured) or a band height of at least 0.5 px")
    n = config.laser_height_frames
    if isinstance(n, bool) or not isinstance(n, int) or n < 3:
        bad("laser_height_frames", "must be an integer of at least 3")
    for name in ("read_ahead", "write_behind"):
        k = getattr(config, name)
        if isinstance(k, bool) or not isinstance(k, int) or k < 0:
            bad(name, "must be an integer >= 0")
    d = config.dense_reach_lines
    if not (d is None or d == "auto" or (isinstance(d, (int, float)) and not isinstance(d, bool)
                                         and math.isfinite(d) and d > 0)):
        bad("dense_reach_lines", 'must be a positive number of line spacings, None or "auto"')
    r = config.noise_ref_dn
    if not (isinstance(r, (int, float)) and math.isfinite(r) and r > 0):
        bad("noise_ref_dn", "must be a positive number of DN")
    if not isinstance(config.identify, IdentifyConfig):
        bad("identify", "must be an IdentifyConfig")
    from irdepth.densify import DENSIFY_METHODS

    if config.densify_method is not None and config.densify_method not in DENSIFY_METHODS:
        bad("densify_method", f"must be None or one of {', '.join(sorted(DENSIFY_METHODS))}")


def _laser_height(rec: Recording, config: ReconstructConfig, start: int, stop: int
                  ) -> tuple[float, bool, list[np.ndarray]]:
    """The band height to use, whether it was measured (config.laser_height_px None), and the
    frames it was measured on (the first of the range, decoded once: the stream reuses them)."""
    if config.laser_height_px is not None:
        return float(config.laser_height_px), False, []
    n = min(max(int(config.laser_height_frames), 3), stop - start)
    if n < 3:
        return HEIGHT_PX, False, []
    try:
        frames = [rec.ir_frame(i) for i in range(start, start + n)]
        h = estimate_laser_height(frames)
    except InputError:  # the stream meets the bad frame again and says so
        return HEIGHT_PX, False, []
    ok = np.isfinite(h) and 1.0 <= h <= 0.25 * rec.rig.ir_camera.height_px
    return ((float(h), True) if ok else (HEIGHT_PX, False)) + (frames,)


def _background_band(bg_frames, band_height_px: float, *, min_frames: int = 3,
                     contrast_dn: float = 6.0, margin_px: int = 2) -> np.ndarray | None:
    """Pixels of a laser band that the background model keeps, to be ignored by the silhouette.

    The median of three or more background frames taken at different sweep positions removes
    the laser (METHOD.md, pitfalls); with fewer (a single frame, laser on) its band stays in the
    model, and every frame would differ from it along the band's rows. The band is what a
    vertical grey opening with a line ``2·⌈band_height_px⌉ + 3`` rows tall removes from a
    background frame by more than ``contrast_dn`` (8-bit scale), widened by ``margin_px`` rows.
    The vertical stripes survive such an opening; thin bright horizontal things of the scene
    (a shelf's edge) are ignored too, which only costs the silhouette those rows.

    Returns
    -------
    ndarray (H, W) bool, or None with ``min_frames`` frames or more (nothing to ignore).
    """
    import cv2

    from irdepth.hline import to_float_frame

    frames = list(bg_frames)
    if len(frames) >= min_frames:
        return None
    k = 2 * int(math.ceil(float(band_height_px))) + 3
    vert = cv2.getStructuringElement(cv2.MORPH_RECT, (1, k))
    out = None
    for i, f in enumerate(frames):
        g = to_float_frame(f, f"background frame {i}")
        m = (g - cv2.morphologyEx(g, cv2.MORPH_OPEN, vert)) > float(contrast_dn)
        out = m if out is None else out | m
    if margin_px > 0:
        grow = cv2.getStructuringElement(cv2.MORPH_RECT, (1, 2 * int(margin_px) + 1))
        out = cv2.dilate(out.view(np.uint8), grow).astype(bool)
    return out


def _capture_tuning(bg_frames, bg_ir: np.ndarray, config: ReconstructConfig) -> dict:
    """Detector settings scaled to the capture (see ``ReconstructConfig.adapt``); the defaults
    where switched off or where the background frames do not tell (``noise_dn``,
    ``stripe_period_px`` and ``stripe_duty``, the bright share of the period that
    :func:`irdepth.vlines.detect_vlines` then measures in each frame, are then None)."""
    noise = period = duty = float("nan")
    if config.adapt:
        noise = background_noise_dn(bg_frames)
        period = stripe_period_px(bg_ir)
        if np.isfinite(period):   # the bright share of the period (the screen's stripe widths)
            duty = frame_stripe_duty(bg_ir, period_px=period)
    scale = max(1.0, noise / config.noise_ref_dn) if np.isfinite(noise) and config.noise_ref_dn > 0 else 1.0
    close = CLOSE_PX
    window = STRENGTH_WINDOW_PX
    if np.isfinite(period):
        close = int(round(0.5 * period)) + 1   # a little more than a dark stripe
        close += 1 - close % 2
        window = int(round(period))
    return dict(noise_dn=noise if np.isfinite(noise) else None,
                stripe_period_px=period if np.isfinite(period) else None,
                stripe_duty=duty if np.isfinite(duty) else None, threshold_scale=scale,
                hline_threshold=HLINE_THRESHOLD * scale, sil_threshold=SIL_THRESHOLD * scale,
                edge_threshold=EDGE_THRESHOLD * scale, close_px=close, strength_window_px=window)


def _adapt_vis(rec: Recording, bg_vis, start: int, stop: int, n_frames: int = 6):
    """The VIS background model as the sequence shows it (a lossy video, whose codec alters the
    empty scene, :func:`irdepth.vis_silhouette.adapt_to_sequence`), measured on up to
    ``n_frames`` VIS frames spread over the range; unchanged for a lossless sequence."""
    ks = [k for k in range(rec.n_vis) if start <= rec.ir_frame_of_vis(k) < stop]
    if not ks:
        return bg_vis
    pick = sorted(set(ks[int(round(t))] for t in np.linspace(0, len(ks) - 1, min(n_frames, len(ks)))))
    return adapt_to_sequence(bg_vis, np.stack([rec.vis_frame(k) for k in pick]))


def _inside_pattern(vl, period_px: float, max_gap: float = 1.25) -> np.ndarray:
    """Line pixels with another line pixel in the same row within ``max_gap`` stripe periods on
    both sides (default 1.25: one neighbouring edge may be missed): edges inside the stripe
    pattern. The edge of a shadow of the stripe light (the
    stripes end there, the shadow beyond is dark) or of the subject against an unlit background
    has no neighbour on one side. Measured on the simulated walk with the light on the left
    (2 s): spill 2.65 % → 1.72 % for 0.35 points of coverage."""
    n = len(vl.row)
    if n < 3:
        return np.zeros(n, bool)
    W = float(np.max(vl.col_px)) + 2.0 * period_px + 10.0
    key = vl.row.astype(np.float64) * W + vl.col_px
    o = np.argsort(key, kind="stable")
    ks = key[o]
    gap = max_gap * period_px
    d = np.diff(ks)
    left = np.r_[False, d <= gap]          # the previous pixel in order is in the same row, near
    right = np.r_[d <= gap, False]
    out = np.zeros(n, bool)
    out[o] = left & right
    return out


def _unidentified_to_vis(fl: FrameLines, vl, depth_m: np.ndarray,
                         planes: dict[int, np.ndarray] | None, rig, config: ReconstructConfig,
                         period_px: float):
    """The unidentified V-line pixels for the VIS stage: as silhouette evidence (those inside the
    stripe pattern, :func:`_inside_pattern`, at the frame's median line depth) and as plane
    hypotheses (``planes``: the α of the catalogue's trusted planes per polarity, None without
    a catalogue). (None, None) where switched off or where there is nothing to give."""
    un = ~np.isfinite(fl.alpha)
    if vl.n_segments == 0 or not un.any() or not (config.line_evidence or config.resolve_candidates):
        return None, None
    seg = vl.segment_of_pixel
    pix = un[seg]
    if not pix.any():
        return None, None
    extra = cands = None
    if config.line_evidence and len(depth_m) and np.isfinite(period_px) and period_px > 0:
        ev = pix & _inside_pattern(vl, period_px)
        if ev.any():
            z0 = np.full(int(ev.sum()), float(np.median(depth_m)))
            extra, _ = project_lines_to_vis(vl.row[ev], vl.col_px[ev], z0, rig)
    if config.resolve_candidates and planes is not None:
        if any(len(v) for v in planes.values()):
            ids, segn = np.unique(seg[pix], return_inverse=True)
            cands = project_candidates_to_vis(vl.row[pix], vl.col_px[pix], segn, vl.polarity[ids],
                                              planes, rig)
    return extra, cands


def depth_colormap(depth_m: np.ndarray, z_range: tuple[float, float] | None = None) -> np.ndarray:
    """Depth (m, 0 = unknown) → RGB uint8 (near = warm), unknown black."""
    import cv2

    d = np.asarray(depth_m, np.float64)
    ok = d > 0
    if z_range is None:
        z_range = (np.percentile(d[ok], 2), np.percentile(d[ok], 98)) if ok.sum() > 10 else (1.0, 4.0)
    lo, hi = z_range
    t = np.clip((d - lo) / max(hi - lo, 1e-6), 0, 1)
    img = cv2.applyColorMap((255 * (1 - t)).astype(np.uint8), cv2.COLORMAP_TURBO)[..., ::-1]
    img[~ok] = 0
    return img


def reconstruct(rec: Recording, out: OutputWriter, *, config: ReconstructConfig = ReconstructConfig(),
                start: int = 0, stop: int | None = None,
                on_frame: Callable[[int], None] | None = None) -> dict:
    """Reconstruct IR frames [start, stop) of a recording and write the outputs.

    Parameters
    ----------
    rec : Recording
        The opened recording (its rig is the one used).
    out : OutputWriter
        Where the outputs go.
    config : ReconstructConfig
    start, stop : int
        IR frame range; VIS frames whose IR frame lies in it are densified.
    on_frame : callable, optional
        Called with the IR index once each IR frame's outputs are written (progress; from the
        output thread when ``config.write_behind`` > 0, in frame order).

    Returns
    -------
    dict
        The summary also written to ``summary.json``.
    """
    rig = rec.rig
    stop = rec.n_ir if stop is None else min(stop, rec.n_ir)
    if not 0 <= start < stop:
        from irdepth.errors import InputError

        raise InputError(f"{rec.path}: frame range {start}:{stop} is empty (the recording has {rec.n_ir} IR frames)")
    _check_config(config)
    icfg = dataclasses.replace(config.identify, causal=config.causal)
    dense_reach = config.dense_reach_lines
    if dense_reach == "auto":
        dense_reach = 3.0 if config.causal else None
    timer = _Timer()
    t_start = time.perf_counter()
    c_start = time.process_time()

    with timer("background"):
        bg_frames = rec.background_ir()
        bg_ir = background_model(bg_frames)
        bg_vis = vis_background(rec.background_vis())
        if config.adapt:
            bg_vis = _adapt_vis(rec, bg_vis, start, stop)
        laser_h, laser_h_measured, first = _laser_height(rec, config, start, stop)
        tune = _capture_tuning(bg_frames, bg_ir, config)
        if config.adapt:  # a lossy ir.mp4 shifts the levels against lossless background frames
            sample = first[::3] if first else [rec.ir_frame(i) for i in range(start, min(stop, start + 10), 3)]
            shift = sequence_offset_dn(sample, bg_ir)
            if shift:
                bg_ir = bg_ir + np.float32(shift)
        bg_band = _background_band(bg_frames, laser_h)
        bg_lines = (background_lines(bg_frames, height_px=laser_h, hline_threshold=tune["hline_threshold"],
                                     edge_threshold=tune["edge_threshold"],
                                     strength_window_px=tune["strength_window_px"])
                    if icfg.learn_background else [])
        del bg_frames
    if icfg.bridge_gap_px is None:  # the gap the band cuts into a V-line
        icfg = dataclasses.replace(icfg, bridge_gap_px=band_gap_px(laser_h))
    ident = Identifier(rig, icfg)
    with timer("background"):  # once, before the first frame
        n_bg_crossings = sum(ident.learn_background(hl, vl, what=f"{rec.path}: background frame {k}")
                             for k, (hl, vl) in enumerate(bg_lines))
    del bg_lines
    row_step = rig.vis_camera.fy_px / rig.ir_camera.fy_px   # VIS rows per IR row
    per_frame: list[dict] = []
    n_vis_total = sum(1 for k in range(rec.n_vis) if start <= rec.ir_frame_of_vis(k) < stop)
    sheet_every = max(1, n_vis_total // 6)
    sheet: list[np.ndarray] = []
    video = None
    n_vis_done = 0

    def emit(job) -> None:
        """Triangulate one identified frame, run the VIS stage if a VIS frame goes with it, and
        write the outputs. ``job`` holds what the identifier knew when the frame was final (it
        may run in another thread while the identifier goes on)."""
        nonlocal video, n_vis_done
        fl, planes, spacing_px = job
        with timer("triangulate"):
            sparse_mm = sparse_depth_image(fl, rig)
            vl = fl.vlines
            z_lines = line_depth_m(vl, fl.alpha, rig)
            rows, cols, depth, conf = _line_samples(fl, z_lines, rig, silhouettes.pop(fl.index, None))
        with timer("write"):
            out.write_ir_lines(fl.index, sparse_mm)
            out.write_lines(fl.index, row=vl.row, col_px=vl.col_px, start=vl.start, polarity=vl.polarity,
                            alpha=fl.alpha, method=fl.method, depth_m=z_lines.astype(np.float32),
                            confidence=np.asarray(fl.confidence, np.float32), hline_row_px=fl.hline.row_px,
                            beta=np.float64(fl.beta), beta_predicted=np.bool_(fl.beta_predicted))
        counts = frame_counts(fl)
        counts["ir_frame"] = fl.index
        k = rig.timing.vis_frame_of_ir(fl.index)
        if k is not None and k < rec.n_vis:
            with timer("read_vis"):
                rgb = rec.vis_frame(k)
            with timer("project"):
                sp, spc = project_lines_to_vis(rows, cols, depth, rig, confidence=conf)
                period = tune["stripe_period_px"] or spacing_px  # NaN: no evidence
                extra, cands = _unidentified_to_vis(fl, vl, depth, planes, rig, config,
                                                    period_px=period)
            with timer("vis_silhouette"):
                vmask = vis_silhouette(rgb, bg_vis, sparse_depth_m=sp, remove_shadow=config.remove_shadow,
                                       extra_evidence=extra, evidence_row_step_px=row_step)
            with timer("densify"):
                kw = {} if config.densify_method is None else {"method": config.densify_method}
                kw["max_reach_lines"] = dense_reach
                dense = densify(sp, vmask, rgb=rgb, confidence=spc, focal_px=rig.vis_camera.fx_px,
                                candidates=cands, **kw)
            with timer("write"):
                out.write_depth(k, dense)
                out.write_vis_mask(k, vmask)
                if config.ply:
                    vc = rig.vis_camera
                    vv, uu = np.nonzero(dense > 0)
                    rays = vc.pixel_to_ray(np.stack([uu, vv], 1).astype(np.float64))
                    pts = rays * dense[vv, uu][:, None]
                    out.write_ply(k, pts.astype(np.float32), rgb[vv, uu])
                # The colour | depth pair only for the frames that go into a preview (the
                # colour map's percentiles cost a few milliseconds a frame).
                to_sheet = config.preview and n_vis_done % sheet_every == 0 and len(sheet) < 6
                if to_sheet or config.preview_video:
                    side = np.hstack([rgb, depth_colormap(dense)])
                    if to_sheet:
                        sheet.append(side)
                    if config.preview_video:
                        import cv2

                        if video is None:
                            video = cv2.VideoWriter(str(out.out / ".preview.mp4.tmp.mp4"), cv2.VideoWriter_fourcc(*"mp4v"),
                                                    rig.timing.ir_fps_hz / rig.timing.vis_every, (side.shape[1], side.shape[0]))
                        video.write(side[..., ::-1])
            counts["vis_frame"] = k
            counts["vis_depth_px"] = int((dense > 0).sum())
            n_vis_done += 1
        per_frame.append(counts)
        if on_frame is not None:
            on_frame(fl.index)

    def job(fl: FrameLines):
        planes = None
        if config.resolve_candidates and ident.catalogue is not None:
            planes = {p: np.array(ident.catalogue.trusted(p), copy=True) for p in (1, -1)}
        return fl, planes, ident.spacing_px

    # The H-line of frame j is cleaned with two other frames (the XOR step): offline frames j-1
    # and j+1 (at the ends of the range, the two nearest), causally frames j-1 and j-2.
    def features(j, frame, mask, resp, others):
        with timer("hline"):
            kw = {}
            if len(others) >= 1:
                kw["prev_response"] = others[0]
            if len(others) >= 2:
                kw["next_response"] = others[1]
            hl = locate_hline(resp, mask, height_px=laser_h, threshold=tune["hline_threshold"], **kw)
        with timer("silhouette"):
            ignore = hl
            if bg_band is not None:  # the band a single background frame holds, and the frame's
                ignore = bg_band | band_mask(hl, bg_band.shape, height_px=laser_h, margin_px=2.0)
            sil = ir_silhouette(frame, bg_ir, hline=ignore, band_height_px=laser_h,
                                threshold=tune["sil_threshold"], close_px=tune["close_px"])
            silhouettes[j] = sil  # held until the frame leaves the identification window
        with timer("vlines"):
            vl = detect_vlines(frame, sil, hline=hl, band_height_px=laser_h,
                               threshold=tune["edge_threshold"],
                               strength_window_px=tune["strength_window_px"],
                               stripe_duty=tune["stripe_duty"])
        return j, hl, vl, sil

    silhouettes: dict[int, np.ndarray] = {}

    def others_of(j: int, last: int) -> list[int]:
        """The two frames that clean frame j's H-line (nearest first, inside [start, last])."""
        if config.causal:
            cand = [j - 1, j - 2]
        else:
            cand = [j - 1, j + 1] if start < j < last else ([j + 1, j + 2] if j == start else [j - 1, j - 2])
        return [c for c in cand if start <= c <= last]

    def feature_stream():
        """(j, hline, vlines, silhouette) of every IR frame of the range, in order."""
        recent: dict[int, tuple] = {}  # the last few frames: index -> (frame, mask, response)
        pending = deque()              # frames read but not yet processed (offline only)
        # The first frames were decoded for the band height already.
        it = itertools.chain(zip(range(start, start + len(first)), first),
                             rec.iter_ir(start + len(first), stop))
        while True:
            with timer("read_ir"):
                item = next(it, None)
            if item is None:
                break
            i, frame = item
            if first and i < start + len(first):
                first[i - start] = None  # held by `recent` from here on
            with timer("hline"):
                mask, resp = hline_candidates(frame, height_px=laser_h, threshold=tune["hline_threshold"])
            recent[i] = (frame, mask, resp)
            pending.append(i)
            # Offline, frame j is ready once the frames that clean it have been read (j+1, or
            # j+2 for the first frame); causally at once.
            while pending and (config.causal or max(others_of(pending[0], stop - 1), default=-1) <= i):
                j = pending.popleft()
                yield features(j, *recent[j], [recent[o][2] for o in others_of(j, stop - 1)])
            for old in [k for k in recent if k < i - 3]:
                del recent[old]
        last = max(recent) if recent else start
        while pending:  # the last frames of the range
            j = pending.popleft()
            yield features(j, *recent[j], [recent[o][2] for o in others_of(j, last) if o in recent])

    # The IR features of the next frames are computed in a second thread while this one
    # identifies, densifies and writes (the compiled kernels and OpenCV release the GIL); the
    # queue is short, so memory stays bounded, and the frames come in order.
    # Identified frames go on to a third thread (triangulation, the VIS stage, writing).
    behind = _Behind(emit, depth=config.write_behind, name="irdepth-outputs")
    try:
        for j, hl, vl, sil in _ahead(feature_stream(), depth=config.read_ahead):
            with timer("identify"):
                finals = ident.push(j, hl, vl, sil)
            for fl in finals:
                behind.submit(job(fl))
        with timer("identify"):
            finals = ident.flush()
        for fl in finals:
            behind.submit(job(fl))
        behind.close()
    except BaseException:
        behind.cancel()
        raise

    if video is not None:
        import os

        video.release()
        os.replace(out.out / ".preview.mp4.tmp.mp4", out.out / "preview.mp4")
    if sheet:
        import cv2

        ok, buf = cv2.imencode(".png", np.vstack(sheet)[..., ::-1])
        out.write_bytes("preview.png", buf.tobytes())

    elapsed = time.perf_counter() - t_start
    n_ir = stop - start
    per_frame.sort(key=lambda c: c["ir_frame"])
    summary = dict(
        irdepth_version=__version__, recording=str(rec.path), complete=True,
        ir_frames=[start, stop], n_ir=n_ir, n_vis=n_vis_done, causal=config.causal,
        lag_frames=ident.lag, background_crossings=n_bg_crossings,
        config=dataclasses.asdict(config), laser_height_px=laser_h,
        laser_height_measured=laser_h_measured, capture=tune, seconds=elapsed, ir_fps=n_ir / elapsed if elapsed > 0 else None,
        stage_ms_per_ir_frame={k: v / n_ir for k, v in timer.ms.items()},
        stage_cpu_ms_per_ir_frame={k: v / n_ir for k, v in timer.cpu_ms.items()},
        cpu_seconds=time.process_time() - c_start,
        totals=_totals(per_frame), frames=per_frame)
    out.write_summary(summary)
    return summary


def _totals(per_frame: list[dict]) -> dict:
    tot: dict = defaultdict(int)
    for c in per_frame:
        for k, v in c.items():
            if k in ("ir_frame", "vis_frame"):
                continue
            if isinstance(v, (int, np.integer)):
                tot[k] += int(v)
            elif isinstance(v, dict):
                for kk, vv in v.items():
                    if isinstance(vv, (int, np.integer)):
                        tot[f"{k}.{kk}"] += int(vv)
    return dict(tot)
