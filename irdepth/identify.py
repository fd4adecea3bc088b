"""Identification of every V-line's plane, and depth along the lines (paper Section III.C).

A V-line is the image of one stripe-edge plane x = Sx − α·z (Eq. 1–3); identifying it means
finding its α, after which every pixel of it has a depth (Eq. 6). The methods, in the paper's
order (METHOD.md, step 4):

1. **intra-frame** — where the line crosses the frame's H-line, the H-plane (β, see
   :mod:`irdepth.hplane`) gives the depth of the crossing, and Eq. 4 its α. A crossing counts only
   where the H-line runs on across the V-line and the V-line runs on above and below the band
   (occluding contours and shadow boundaries are vertical edges too); the crossing's position is
   a line fit to several H-line columns and several V-line rows around it.
2. **inter-frame**, forward then backward in time — an unidentified line inherits the α of the
   line of the same polarity, in the neighbouring frame, that shares its rows at nearly the same
   columns (within a fraction of the line spacing); the score (shared fraction of its rows ×
   proximity) must pass a credibility threshold, and a second candidate with another α nearly as
   good makes it refuse.
3. **line counting** — (a) both row neighbours identified and implying the same α: the line
   takes it; (b) one neighbour identified and that neighbour's other-side neighbour too,
   consistently, with the line of similar length, parallel to the neighbour and at the spacing
   the pair shows: the line takes the next plane's α. Neighbours must run side by side along
   most of both lines, and the depth that the α gives must continue the neighbour's.
4. **inter-frame again**, forward and backward, to carry the counted lines across frames.

The ways this goes wrong were found on the simulator's ground truth, and each has a check:

* *surface swaps* — an arm moving in front of the torso puts a line of another plane, a whole
  period away, where a torso line was: a parent whose children lie side by side in the same rows
  passes its α to none but the best (:func:`_no_split`);
* *disagreeing chains* — backward tracking overrides what forward tracking gave when its chain of
  frames back to a crossing is shorter, and leaves the line unidentified when the two chains are
  about as long (``link_hop_margin``);
* *occluding contours* — where the H-line jumps right at a V-line the line is an occluder's
  outline, not a stripe edge: it is marked, the mark is tracked, and it is never identified;
* *duplicates* — two lines of one α side by side in the same rows cannot both be right; the one
  with the weaker evidence loses its α (``unique_planes``).
* *lines that leave their stripe edge* — a segment that follows a stripe edge and then the
  subject's outline or an occluding contour has one α; the rows whose depth departs from every
  prediction its identified row neighbours give are cut off, unidentified (``cut_off_plane``);
* *lines that end near the band* — a crossing that leaves fewer than ``cross_vline_margin_px``
  rows on one side is *weak*: it teaches neither the catalogue nor the step (a few wrong ones
  break the catalogue's lattice) and identifies its line only if it snaps to a trusted plane
  (``cross_weak_margin_px``);
* *lines that grow or shrink between frames* — a fragment cut by the band, a stripe edge running
  farther along a turning limb: a link whose shorter line lies along the longer one scores the
  shorter one's coverage (``link_cover``), so that the chain back to a crossing holds;
* *drifting onto contours* — a line with weak support (no row neighbour, or a small share of
  its parent) inherits α only if it lines up closely with the parent: a stripe edge moves between frames only as its surface moves in depth, an occluding
  contour moves sideways with the subject (``link_weak_shift``).

Beyond the paper, each switchable (:class:`IdentifyConfig`):

* a **plane catalogue** (:class:`PlaneCatalogue`): α of the crossings cluster at one value per
  stripe edge over the sequence; the catalogue is learnt on the fly (per polarity; clusters with
  support, and a smooth lattice α(k) over the stripe index k fitted to them), identified α are
  snapped to (and so refined by) its planes — averaging many crossings removes the row error of a
  single one —, identifications that fit no plane are refused, and counting steps to the
  neighbour's next catalogue plane;
* **sweep prediction** (:class:`irdepth.hplane.SweepTracker`): β predicted from the fitted sweep
  when the subject hides the reference strip (flagged ``beta_predicted``), and a strip reading
  that contradicts a well-fitted sweep replaced by the prediction.

Streaming, bounded memory: :class:`Identifier` holds a window of ``lag`` frames (about one sweep
period offline, 0 in ``causal`` mode), re-solves it every ``solve_every`` frames (every frame in
causal mode), and emits the oldest frames once they leave the window; an emitted frame's α stay
fixed and seed the next frames. The inner loops of the solve are compiled (numba, at the end of
the module); the NumPy code they replace stays as the reference (``_FAST = False``), and
``tests/test_identify_fast.py`` checks that both give the same results bit for bit.
"""
from __future__ import annotations

import dataclasses
import math
import numbers
from collections import deque
from dataclasses import dataclass, field, fields

import cv2
import numba
import numpy as np

from irdepth.errors import InputError
from irdepth.hline import band_gap_px
from irdepth.hplane import SweepTracker, hline_depth_m, rays_at, strip_beta
from irdepth.rig import Rig
from irdepth.types import (METHOD_COUNTING, METHOD_INTER_AGAIN, METHOD_INTER_BACKWARD, METHOD_MOTION,
                           METHOD_INTER_FORWARD, METHOD_INTRA, METHOD_NAMES, METHOD_NONE, HLine,
                           VLines)

__all__ = ["IdentifyConfig", "FrameLines", "Identifier", "PlaneCatalogue", "line_depth_m",
           "hline_depth_m", "sparse_depth_image", "frame_counts", "identify_sequence"]


_NO_HOPS = 1 << 20
"""Hop count of an unidentified line."""

# ----------------------------------------------------------------------------------------------
# Configuration and result
# ----------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class IdentifyConfig:
    """Every switch and threshold of the identification.

    Lengths are in IR pixels; "spacing" is the median column distance between neighbouring lines
    of one polarity, measured on the frames themselves; "step" is the α difference between
    neighbouring stripe edges, learnt from the identified lines.
    """

    # -- methods (paper order), and what goes beyond the paper --------------------------------
    intra: bool = True
    """Intra-frame identification from H-line crossings (Eq. 4)."""
    inter: bool = True
    """Inter-frame tracking, forward then backward in time (backward only offline)."""
    counting: bool = True
    """Line counting from identified neighbours."""
    inter_again: bool = True
    """Inter-frame tracking once more after counting."""
    catalogue: bool = True
    """Learn the catalogue of V-planes; snap, refine and check identified α against it."""
    sweep_prediction: bool = True
    """Fit the mirror's sweep; predict β when the reference strip is hidden."""
    learn_background: bool = True
    """Learn the step estimates and the catalogue from the background frames' crossings
    (:meth:`Identifier.learn_background`) before the first frame, where the caller gives them:
    the empty scene shows every stripe edge the laser crosses, so the first frames start with a
    full catalogue instead of waiting a sweep period for one. Measured (detected features, 4 s
    captures, the five background frames of the simulator; identified / gross, without → with):
    causal walk 0.751 / 1.86 % → 0.784 / 1.85 %, occlude 0.811 / 2.43 % → 0.814 / 3.36 % (one
    group of lines on a wrong plane, frames 34–43), objects 0.949 / 0.40 % → 0.953 / 0.40 %;
    offline occlude 0.936 / 2.16 % → 0.939 / 1.62 %, walk and objects unchanged; two frames of
    lag: walk 0.846 / 2.16 % → 0.856 / 2.08 %, occlude 0.896 / 3.80 % → 0.903 / 3.31 %,
    objects 0.969 / 0.49 % → 0.974 / 0.48 %."""
    causal: bool = False
    """Live mode: use only past frames (no backward tracking, no lag)."""
    lag_frames: int | None = None
    """Frames held before a frame is final (offline); None: one sweep period,
    ceil(ir_fps / sweep_hz), or 15 if the rig gives no sweep rate. Ignored when causal."""
    sweep_wait_frames: int | None = None
    """Offline, at the start of a capture: while no sweep model fits yet and a frame of the
    window has no measured β (the subject hides the reference strip), hold up to this many
    frames more than ``lag`` before emitting, so that the model, once it fits, also predicts β
    for the first frames (it needs about one and a half sweep periods of measured β). None: two
    sweep periods, 2 ceil(ir_fps / sweep_hz), with the default lag, and no wait with an explicit
    ``lag_frames`` (a latency asked for; with lag 1 a wait also raised the walk's gross fraction
    1.7 → 2.9 %: the frames held back from frame 12 on, β predicted exactly, came out one plane
    off for ten frames — solving on every push while waiting changed nothing, the cause is not
    found); 0: never wait. Ignored when causal or without ``sweep_prediction``; bounded, so
    memory stays bounded. Measured end to end (640×480,
    ``irdepth reconstruct`` + ``evaluate_sequence``; 0 → default): the occlude capture
    reconstructed from IR frame 18 on, the strip hidden until frame ~48, dense p90 250 → 21 mm,
    identified 0.774 → 0.937, gross 10.5 → 2.3 % (from frame 24: 363 → 30 mm, 20.4 → 2.9 %);
    the punch clip (strip hidden for frames 0–10) p90 269 → 247 mm, identified 0.831 → 0.894,
    gross 9.3 → 10.7 % (its arm, one plane off from frame 17 on, now reaches the first frames
    too); the walk, objects and walk with the light on the left unchanged (β at the start)."""
    solve_every: int = 1
    """Offline: re-solve the window (and emit the frames that left it) only every this many
    pushes, so that the window passes cost 1/solve_every of a per-push solve; every emitted
    frame still has at least ``lag`` later frames behind it. 1 = re-solve on every push (the
    window holds up to ``lag`` frames between pushes, otherwise up to lag + solve_every − 1).
    Ignored when causal. Measured on the simulated walk (640×480, 120 frames, oracle
    features): 2 and 4 lose 0.02 and 0.05 of the identified fraction (cause not found yet),
    hence the default 1."""

    # -- H-plane --------------------------------------------------------------------------------
    strip_agree_px: float = 1.0
    """A strip column agrees with the others if its β is within this many rows (Δβ·fy)."""
    strip_min_columns: int = 3
    """Fewest agreeing strip columns for a measured β."""
    strip_min_fraction: float = 0.3
    """Fewest agreeing strip columns, as a fraction of the strip's width."""
    sweep_max_rms_px: float = 1.0
    """A sweep fit whose robust RMS residual exceeds this many rows is not used."""
    sweep_check_px: float = 4.0
    """A measured β farther than this many rows from a good sweep fit is replaced by the
    prediction (the subject in front of the strip but outside the silhouette)."""
    sweep_refit_every: int = 10
    """Refit the sweep after this many new measurements."""
    sweep_max_samples: int = 600
    """Measurements held for the sweep fit (bounded memory)."""

    # -- intra-frame crossings ------------------------------------------------------------------
    cross_vline_margin_px: float = 5.0
    """The V-line must run on at least this many rows above and below the crossing."""
    cross_weak_margin_px: float | None = 2.0
    """A *weak* crossing: the V-line runs on at least this many rows (fewer than
    ``cross_vline_margin_px``) above and below the crossing. A weak crossing teaches neither the
    catalogue nor the step, and identifies its line only where its α snaps to a trusted
    catalogue plane; a line with a strong crossing uses only its strong ones. None: no weak
    crossings. Why the split: with every crossing at a 2-row margin (cross_vline_margin_px 2)
    the walk's identified fraction fell from 0.645 to 0.411 — a few wrong crossings at line ends
    near the band (17 of 281 on true stripe edges, > 0.5 step off) entered the catalogue, and its
    +1 lattice failed while the −1 lattice locked onto a third of the true period (α step 0.0137
    → 0.0047), which broke snapping and counting. Measured with weak crossings at 2 rows
    (``bench/bench_identify.py``, 640×480, 4 s, real features, full variant; identified fraction
    / gross): walk 0.645 / 2.24 % → 0.647 / 2.23 %, objects 0.930 / 0.51 % → 0.930 / 0.51 %,
    occlude 0.811 / 1.29 % → 0.832 / 1.23 %."""
    cross_hline_margin_px: int = 3
    """The H-line must be found in this many columns on each side of the crossing."""
    cross_hline_max_step_px: float = 1.0
    """…with row steps between neighbouring columns no larger than this (no depth edge)."""
    cross_fit_cols: int = 3
    """H-line columns on each side fitted by a line to place the crossing."""
    cross_fit_rows: int = 4
    """V-line rows on each side fitted by a line to place the crossing."""
    bridge_gap_px: int | None = None
    """V-line pieces above and below the laser band are one line across a gap up to this many
    rows; None: :func:`irdepth.hline.band_gap_px` of the default band, 12 (``irdepth reconstruct``
    sets it from the band height it measures)."""
    bridge_col_px: float = 1.0
    """…if the lower piece starts within this many columns of the upper piece's extrapolation."""
    rejoin_col_px: float | None = 0.5
    """V-line pieces of one polarity in consecutive rows, in one silhouette region, are one line
    for the identification where each piece's end, continued along its own slope, meets the
    other's within this many columns (the mean of the two misses); None: off. The V-line
    detector splits a segment where its column kinks, so that a stripe edge that runs on into
    an outline or a shadow border does not give the rest one plane; on a curved limb it also
    splits true edges, and the pieces, each short, were identified only in part. On the
    simulated walk (2 s, 640×480) 99.6 % of such pairs within 0.3 px and 98.7 % within
    0.3–0.6 px lie on one stripe edge's plane, against 97.7 % at 0.6–1 px. Measured
    (identification on the detected features of 2 s captures; identified / gross / identified
    and not gross): walk 0.744 / 2.21 % / 0.727 → 0.798 / 2.33 % / 0.779, walk with the light on
    the left 0.717 / 2.17 % / 0.702 → 0.738 / 2.46 % / 0.720, objects 0.956 / 0.26 % / 0.954 →
    0.962 / 0.34 % / 0.958; at 1.0 px (and 2 rows apart): walk 0.809 / 3.09 % / 0.784, objects
    0.966 / 0.38 %; up to 4 rows apart at 0.5 px: walk 0.804 / 2.44 %, objects 0.963 / 0.44 %."""

    # -- inter-frame ----------------------------------------------------------------------------
    link_max_shift: float = 0.3
    """Largest column shift of a line between frames, as a fraction of the spacing. A stripe edge
    moves in the image only as its surface moves in depth (the pattern is static): with the
    default rig (fx 580 px, Sx 0.45 m) 0.3 spacings (about 4.8 px) is a depth change of about
    11 cm per frame at 2.5 m, 3.4 m/s. Occluding contours inside the subject (an arm's side against the torso) move with
    the limb's sideways motion, mostly farther: a tighter limit keeps them from inheriting a
    stripe edge's plane. Measured on the simulated walk (640×480, 4 s, real features): 0.4 →
    0.3 takes gross errors from 5.7 % to 4.6 % for 1.4 points of identified fraction."""
    link_mean_shift: float = 0.5
    """Largest mean column shift over the shared rows, as a fraction of ``link_max_shift``."""
    link_min_overlap: int = 3
    """Fewest shared rows for a parent."""
    link_min_score: float = 0.5
    """Credibility threshold of a parent's score: the shared rows as a fraction of the child's
    rows, times 1 − (mean shift / largest shift)², 0..1."""
    link_ambiguity: float = 0.8
    """A parent is refused if a candidate with another α scores at least this fraction of it."""
    link_weak_shift: float | None = 0.08
    """A link with weak support — the child has no row neighbour on either side, or the rows it
    shares cover less than ``link_weak_reverse`` of the parent (score in the other direction) —
    must line up closely: mean column shift at most this fraction of the spacing (0.08 is
    1.3 px at the default 16 px period, the default); None: off. A stripe edge moves between
    frames only as its surface moves in depth, an occluding contour or a stripe cut by the
    subject's outline moves with the subject sideways; the isolated fragments and pieces of
    outline that took a true line's α this way were many of the gross errors on the simulated
    walk. Measured without ``cut_off_plane`` (``bench/bench_identify.py``, 640×480, 4 s, real
    features, full variant; identified fraction / gross): walk 0.666 / 4.55 % → 0.644 / 3.38 %, objects 0.940 / 1.09 % →
    0.930 / 0.73 %, occlude 0.831 / 2.15 % → 0.805 / 1.72 %; 0.0625: walk 0.635 / 3.10 %,
    objects 0.924 / 0.61 %, occlude 0.799 / 1.68 %; 0.1 (with ``link_weak_reverse`` 0.6):
    walk 0.650 / 3.58 %. With ``cut_off_plane`` (the default) 0.08 takes walk 0.645 / 2.24 % →
    0.629 / 1.60 %, objects 0.930 / 0.51 % → 0.922 / 0.37 %, occlude 0.811 / 1.29 % → 0.790 /
    1.02 %: it cost 0.7–1.9 points of correct pixels, and was off. Since the V-lines drop the
    short segments crowded against a neighbour (``vlines.link_edges(crowded_gap=…)``), it is
    on: end to end (``irdepth reconstruct`` + ``evaluate_sequence``, 640×480; dense p90 /
    identified / gross line pixels, off → 0.08) walk 2 s 19.1 → 19.0 mm / 0.928 → 0.920 /
    2.23 → 2.07 %, walk with the light on the left 31.0 → 29.9 mm / 0.883 → 0.877 / 2.21 →
    2.04 %, walk 4 s 24.9 → 24.1 mm / 0.920 → 0.913 / 2.40 → 2.20 %, the 3 s demo walk 22.1
    → 21.9 mm, occlude 4 s 16.9 → 17.1 mm / 0.944 → 0.936 / 2.25 → 2.16 %, objects 4 s 12.1
    mm / 0.977 → 0.974 / 0.54 → 0.48 % (2 s 0.46 → 0.42 %, the 3 s demo 0.51 → 0.45 %); the
    run clip, whose stripe edges move fast sideways, loses: p90 143 → 195 mm."""
    link_weak_reverse: float = 0.4
    """See ``link_weak_shift`` (0: only isolated children count as weak; walk with 0.08, without
    the cut: 0.649 / 3.59 %)."""
    link_cover: float | None = 0.8
    """A line that grew or shrank between two frames (a fragment cut by the band, a stripe edge
    that runs farther down a limb as it turns): where the rows the two lines share cover at least
    this fraction of the shorter line (times the proximity factor of ``link_min_score``), and the
    shorter has at least ``link_cover_rows`` rows, the link scores that coverage in both
    directions instead of the shared fraction of the child alone. None: off. On the simulated
    walk the unidentified lines on true stripe edges are mostly tracked from an unidentified
    parent (their chain breaks before a crossing comes); the break was, for a sixth of them, a
    true parent a third to half the child's length. Measured (``bench/bench_identify.py``,
    640×480, 4 s, real features, full variant, with ``cross_weak_margin_px`` 2; identified
    fraction / gross / identified and not gross): walk 0.647 / 2.23 % / 0.632 → 0.687 / 2.39 % /
    0.670, objects 0.930 / 0.51 % / 0.925 → 0.934 / 0.57 % / 0.929, occlude 0.832 / 1.23 % /
    0.822 → 0.833 / 1.21 % / 0.823; with 0 rows: walk 0.702 / 2.53 %, occlude 0.834 / 1.75 %;
    10 rows: walk 0.682 / 2.46 %; 20 rows: walk 0.669 / 2.33 %."""
    link_cover_rows: int = 14
    """See ``link_cover``."""
    link_hop_margin: int = 1
    """Backward tracking overrides a forward-tracked α it disagrees with when its chain of frames
    from a crossing is shorter by at least this many frames; chains closer than that leave the
    line unidentified."""

    # -- line counting --------------------------------------------------------------------------
    count_max_gap: float = 0.8
    """Two lines are row neighbours if their column gap is below this fraction of the spacing."""
    count_min_shared: float = 0.5
    """…and they share at least this fraction of the longer line's rows."""
    count_consistency: float = 0.3
    """Two α implied for one line agree within this fraction of a step."""
    count_extrapolate: bool = True
    """Rule (b): extrapolate from one identified neighbour and its other-side neighbour (rule
    (a), both neighbours, is always used)."""
    count_length_ratio: float = 0.5
    """Rule (b): the line and its neighbour differ in length by at most this factor."""
    count_parallel: float = 0.2
    """Rule (b): standard deviation of the column gap to the neighbour, fraction of the spacing."""
    count_spacing_tol: float = 0.35
    """Rule (b): relative difference between the line's gap and the neighbours' gap, after
    scaling by the ratio of the two stripes' steps (one gap is a bright stripe, the other a dark
    one: on a screen whose bright stripes are narrower than its dark ones the gaps alternate)."""
    count_continuity: float = 0.5
    """The line's depth with the implied α must lie within this fraction of one plane step's
    depth change from the neighbour's depth."""
    count_max_iter: int = 100
    """Counting sweeps outward from identified lines at most this many times per frame."""

    contours: bool = True
    """Mark lines where the H-line jumps right at the line (occluding contours: vertical edges
    that are no stripe edges), carry the mark along the tracking, and identify none of them."""
    hline_check: bool = True
    """Refuse a tracked or counted α where the line passes the H-line and the depth that α gives
    there agrees with the H-line's depth at none of the columns beside the line (a line that
    took a nearby stripe edge's α — an occluding contour, an arm's outline — lies off that
    plane, and the H-line, which measures depth directly, says so)."""
    hline_check_tol: float = 0.25
    """…agreement within this fraction of a step in α (a step is half a stripe period; 0.25 is
    about 2 px of column, 5 cm of depth at 2.5 m with the default rig)."""
    hline_check_cols: int = 2
    """…H-line columns on each side of the line that the depth is compared with."""
    spike_check: bool = True
    """Refuse a tracked or counted α that puts the line's depth in front of (or behind) both its
    identified row neighbours, which lie on one surface with it: a depth spike of one line
    is a line on the wrong plane (a contour that took a stripe edge's α), not a surface."""
    spike_rel: float = 0.02
    """…the line's depth differs from each neighbour's, in the same direction, by more than this
    fraction of the depth (2 % is 5 cm at 2.5 m, the gross-error limit)."""
    cut_off_plane: bool = True
    """Cut off, as unidentified segments of their own, the pixels of an identified line whose
    depth departs from every prediction its identified row neighbours give — the depth between
    the two neighbours, each neighbour's own line (with the next one) continued, each
    neighbour's depth. A segment that follows a stripe edge and then the subject's outline or an
    occluding contour (a stripe cut short by it) gets one α, and the rows off the edge get depths
    that drift away from the surface's. Measured (``bench/bench_identify.py``, 640×480, 4 s,
    real features, full variant; identified fraction / gross / identified and not gross): walk
    0.666 / 4.55 % / 0.636 → 0.645 / 2.24 % / 0.631, objects 0.940 / 1.09 % / 0.930 → 0.930 /
    0.51 % / 0.925, occlude 0.831 / 2.15 % / 0.813 → 0.811 / 1.29 % / 0.801. With only the
    neighbours' depths as predictions (no slope) objects lose 3.4 points of correct pixels
    (slanted surfaces)."""
    cut_tol: float = 0.3
    """…departs by more than this fraction of one plane step's depth change, z²·step/|Sx| (0.3
    is 5.7 cm at 2.5 m with the default rig; 0.25: walk 0.640 / 2.01 %, objects 0.927 /
    0.43 %; 0.5: walk 0.649 / 3.23 %, objects 0.937 / 0.84 %)."""
    cut_max_gap: float = 0.75
    """Row neighbours for the cut: the next line pixel of the other polarity in the row, in the
    same silhouette region, closer than this fraction of the spacing."""
    unique_planes: bool = True
    """Refuse one of two lines of the same α side by side in the same rows (see
    ``Identifier._unique``)."""
    unique_min_shared: float = 0.5
    """…where the rows they share are at least this fraction of the shorter line's rows. One
    plane does light two surfaces in one row where one occludes the other: a limb's edge above
    the knee and the shin's below meet end to end, a few rows side by side, columns apart. 0:
    any two shared rows (as before). Measured (identification on the detected features of 2 s
    captures; identified / gross / identified and not gross): walk 0.798 / 2.33 % / 0.779 →
    0.809 / 2.35 % / 0.790, light on the left 0.738 / 2.46 % / 0.720 → 0.744 / 2.48 % / 0.726,
    objects unchanged (0.962 / 0.34 %); 0.3: walk 0.787 correct, 0.8: 0.791."""

    # -- motion-compensated identification ------------------------------------------------------
    motion: bool = True
    """Identify a line that tracking could not carry (the subject moved sideways faster than the
    link allows, so no line of the neighbouring frame lies near it) by the depth the same part of
    the subject had in the neighbouring frame: the silhouette around the line is matched to the
    neighbouring frame's (horizontal shifts only), giving the part's sideways shift; the depth of
    the neighbouring frame's identified lines, interpolated along each row, is read at the
    shifted pixels, and each trusted catalogue plane's depth along the line is compared with it.
    A stripe edge on a moving surface keeps the surface's depth, so one plane fits; the line
    takes it where the fit is clear in every neighbouring frame that has evidence (see
    ``Identifier._motion``). Needs the catalogue. Tracking alone cannot be replaced by this: on
    a smooth surface a shift of one period and the next plane fit as well, hence the shift comes
    from the silhouette, not from the lines. Recorded as ``METHOD_MOTION``. Measured
    (identification on the detected features of 2 s captures, 640×480; identified / gross /
    identified and not gross): walk 0.809 / 2.35 % / 0.790 → 0.851 / 2.70 % / 0.828, light on
    the left 0.744 / 2.48 % / 0.726 → 0.792 / 2.59 % / 0.772, objects 0.962 / 0.34 % / 0.958 →
    0.963 / 0.38 % / 0.960, running 0.474 / 3.37 % / 0.458 → 0.571 / 3.54 % / 0.551; occlude
    (4 s) 0.890 / 1.59 % → 0.908 / 1.68 %; dense p90 of the walk 37 → 32 mm. The pass runs on
    every solve of the window, compiled (``_shift_kernel``, ``_motion_vote_kernel``): about 6 ms
    of CPU per IR frame offline on a 300-frame walk with ``motion_search_px`` (identification
    12.6 ms, 7 ms without the step)."""
    motion_causal: bool = True
    """The motion step in causal mode too (on the previous frame only), once the identifier has
    seen ``motion_causal_warmup`` frames. With only the past to check it, a wrong plane it picks
    is tracked on and never corrected; in the first sweep period the catalogue has not yet seen
    every stripe edge the subject shows, and the step then picks wrong planes. Measured (causal,
    detected features, 4 s captures, identified / gross; off → from the first frame → after one
    sweep period): walk 0.667 / 1.52 % → 0.754 / 1.90 % → 0.751 / 1.86 %, occlude 0.774 / 2.28 %
    → 0.822 / 4.22 % → 0.811 / 2.43 %, objects 0.943 / 0.33 % → 0.949 / 0.41 % → 0.949 /
    0.40 %."""
    motion_causal_warmup: int | None = None
    """Frames pushed (the current one included) before the causal motion step runs; None: one sweep
    period, ceil(ir_fps / sweep_hz) (15 if the rig gives no sweep rate), after which the H-line
    has crossed every row at least once whatever the waveform (twice for a triangle). Measured as for ``motion_causal``: 8 frames gives occlude
    0.823 / 3.73 %, 30 frames 0.792 / 2.31 % (walk 0.738 / 1.82 %)."""
    motion_max_shift_px: int = 40
    """Largest sideways shift of the subject between frames searched, pixels."""
    motion_margin_px: int = 24
    """Columns of silhouette on each side of the line matched for the shift."""
    motion_tol: float = 0.2
    """A line pixel fits a plane where the plane's depth and the neighbouring frame's depth agree
    within this fraction of one plane step's depth change, z²·step/|Sx| (below 0.5, a pixel
    fits one plane at most). Measured (identification on the detected features of 2 s captures;
    identified / gross / identified and not gross; without the motion step → with it): walk
    0.809 / 2.35 % / 0.790 → 0.851 / 2.72 % / 0.828, punch 0.740 / 5.50 % / 0.699 → 0.752 /
    5.52 % / 0.711, run 0.474 / 3.37 % / 0.458 → 0.575 / 3.44 % / 0.555, objects 0.962 /
    0.34 % / 0.958 → 0.963 / 0.39 % / 0.960. At 0.3 punch gained 1.5 points of correct pixels
    for 1.9 of gross ones (0.774 / 7.70 %); at 0.15 run gained only 6.6 points."""
    motion_min_fit: float = 0.5
    """…the best plane must fit more than this fraction of the line's pixels (0.6: walk 0.823,
    run 0.535 identified and not gross; 0.7: 0.819, 0.501)."""
    motion_min_cover: float = 0.5
    """A neighbouring frame is evidence only where its depth is known at this fraction of the
    line's (shifted) pixels."""
    motion_min_rows: int = 5
    """Shortest line identified this way, rows."""
    motion_search_px: int = 12
    """Where the silhouette's shift does not carry a line — a limb that moves across the
    subject's own body, inside the silhouette, where the outline says nothing of its motion —
    the line's own shift is searched too: every shift within this many pixels of the
    silhouette's, in steps of ``motion_search_step_px``, each voted on as above; the shift whose
    plane fits most pixels wins if it passes the fit and cover tests, and the line takes its
    plane if no other shift's best plane is a rival (``motion_search_ambiguity``). 0: no search.
    On a smooth surface nearby shifts read nearby depths and vote for the same plane; a limb
    that slid sideways reads its own depth of the neighbouring frame at its own shift and
    another surface's elsewhere, which fits no plane of the line as well. Measured
    (identification on the detected features of 2 s captures, 640×480; identified / gross /
    identified and not gross; without → with, search ±12 px): walk 0.851 / 2.70 % / 0.828 →
    0.888 / 2.89 % / 0.862, light on the left 0.792 / 2.59 % / 0.772 → 0.835 / 2.65 % / 0.813,
    objects 0.963 / 0.38 % / 0.960 → 0.967 / 0.52 % / 0.962, running 0.571 / 3.54 % / 0.551 →
    0.751 / 4.13 % / 0.720, punching 0.752 / 5.52 % / 0.711 → 0.787 / 8.08 % / 0.723. ±20 px:
    walk gross 4.3 %; ±8 px: walk 0.860, running 0.709 identified and not gross."""
    motion_search_step_px: int = 2
    """Step of the searched shifts, pixels (3: walk 0.852 identified and not gross)."""
    motion_search_ambiguity: float = 0.6
    """A searched plane is refused where another shift's best plane fits at least this fraction
    as many pixels."""
    motion_search_min_rows: int = 20
    """Shortest line whose shift is searched, rows (a short piece finds a fitting shift by
    chance: of the searched verdicts on the walk, lines under 10 rows were right 31 % of the
    time, lines of 20 rows or more 83 %; 0: walk 0.867 identified and not gross, objects gross
    0.78 %; 30: 0.848, 0.44 %)."""
    motion_max_gap: float = 2.2
    """Depth is interpolated along a row between identified line pixels at most this many
    spacings apart (both polarities: two such pixels are about half a spacing apart)."""

    # -- plane catalogue ------------------------------------------------------------------------
    cat_join: float = 0.3
    """A crossing joins a catalogue plane within this fraction of a step."""
    cat_snap: float = 0.3
    """An identified α is snapped to a trusted plane within this fraction of a step."""
    cat_min_support: int = 4
    """Crossings a catalogue plane needs to be trusted."""
    cat_buffer: int = 64
    """Crossings remembered per plane (its α is their median)."""
    cat_max_planes: int = 1024
    """Planes remembered per polarity (the least supported are forgotten first)."""
    cat_lattice: bool = True
    """Fit the catalogue's planes of each polarity as a smooth function of their index (the
    screen's stripes are equally spaced): every plane then gets the precision of all
    crossings, and clusters off the lattice are not trusted (see :class:`PlaneCatalogue`)."""
    cat_lattice_tol: float = 0.15
    """Largest residual of a cluster on the lattice, fraction of a step."""
    cat_extend: int = 2
    """Planes beyond the crossed range that the lattice vouches for, on each side."""
    steps_min_samples: int = 5
    """Neighbouring identified pairs needed, per polarity, before the α step is trusted
    (line counting waits until then)."""

    # -- confidence -----------------------------------------------------------------------------
    outline_px: float = 3.0
    """Line pixels closer than this to the silhouette's outline get a lower confidence."""
    outline_min_confidence: float = 0.1
    """Confidence of a line pixel right on the outline."""
    method_confidence: tuple[float, ...] = (0.0, 1.0, 0.95, 0.95, 0.8, 0.9, 0.9, 0.8)
    """Confidence factor of each METHOD_* (none, intra, forward, backward, counting, again,
    catalogue, motion)."""

    def __post_init__(self) -> None:
        def fail(name, why):
            raise InputError(f"IdentifyConfig.{name}: {why}, got {getattr(self, name)!r}")

        for f in fields(self):
            v = getattr(self, f.name)
            if f.type in ("bool",) and not isinstance(v, bool):
                fail(f.name, "expected true or false")
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                if not math.isfinite(v) or v < 0:
                    fail(f.name, "must be a finite non-negative number")
        if self.lag_frames is not None and (isinstance(self.lag_frames, bool) or not isinstance(self.lag_frames, numbers.Integral)
                                           or self.lag_frames < 0):
            fail("lag_frames", "expected an integer >= 0 or None")
        for name in ("motion_causal_warmup", "sweep_wait_frames"):
            w = getattr(self, name)
            if w is not None and (isinstance(w, bool) or not isinstance(w, numbers.Integral) or w < 0):
                fail(name, "expected a whole number of frames or None")
        for name in ("link_min_score", "link_ambiguity", "count_min_shared", "outline_min_confidence",
                     "link_cover"):
            if getattr(self, name) is not None and getattr(self, name) > 1:
                fail(name, "must be at most 1")
        if len(self.method_confidence) != len(METHOD_NAMES):
            fail("method_confidence", f"expected {len(METHOD_NAMES)} factors")
        for name in ("cat_min_support", "cat_buffer", "cat_max_planes", "strip_min_columns",
                     "sweep_refit_every", "sweep_max_samples", "solve_every",
                     "motion_search_step_px"):
            if getattr(self, name) < 1:
                fail(name, "must be at least 1")
        if self.motion_search_ambiguity > 1:
            fail("motion_search_ambiguity", "must be at most 1")


@dataclass
class FrameLines:
    """The identified V-lines and the H-line of one IR frame.

    Attributes
    ----------
    index : int
        IR frame index.
    hline : HLine
    beta : float
        The frame's H-plane (y − My = β·z); NaN if neither measured nor predicted.
    beta_predicted : bool
        Whether β comes from the sweep model rather than the reference strip.
    vlines : VLines
        The segments as detected (S segments, N pixels), where ``cut_off_plane`` cut pixels off
        a line split into pieces: the pieces cut off are segments of their own, unidentified.
    alpha : ndarray (S,) float64
        α of each segment's plane (Eq. 3), NaN = unidentified.
    method : ndarray (S,) int8
        How each segment was identified (``METHOD_*`` of :mod:`irdepth.types`).
    confidence : ndarray (N,) float32
        Per line pixel, 0..1: the method's factor times a factor that falls towards the
        silhouette's outline (where pixels mix depths); 0 where unidentified.
    rejected : dict
        Counts of refusals: ``crossings`` (crossings that failed the checks), ``catalogue``
        (identifications that fit no catalogue plane), ``counting`` (counting candidates that
        failed the checks), ``conflicts`` (lines whose forward and backward chains disagreed),
        ``duplicates`` (lines that lost their α to a line of the same α beside them), ``beta``
        (strip readings replaced by the sweep prediction), ``hline`` (tracked or counted α that
        the H-line's depth beside the line contradicts, ``hline_check``), ``spikes`` (lines
        refused as depth spikes between their neighbours, ``spike_check``), ``cut_pixels`` (line
        pixels cut off their line, ``cut_off_plane``).

    Notes
    -----
    The catalogue snaps and refines α but the method recorded is the one that identified the
    line; ``METHOD_CATALOGUE`` is not produced.
    """

    index: int
    hline: HLine
    beta: float
    beta_predicted: bool
    vlines: VLines
    alpha: np.ndarray
    method: np.ndarray
    confidence: np.ndarray
    rejected: dict = field(default_factory=dict)


# ----------------------------------------------------------------------------------------------
# Depth on lines
# ----------------------------------------------------------------------------------------------

def _check_vlines(vlines: VLines, rig: Rig, what: str = "vlines") -> None:
    st = np.asarray(vlines.start)
    n = len(vlines.row)
    if st.ndim != 1 or len(st) < 1 or st[0] != 0 or st[-1] != n or np.any(np.diff(st) < 0):
        raise InputError(f"{what}: start offsets must rise from 0 to the pixel count {n}")
    if len(vlines.col_px) != n:
        raise InputError(f"{what}: {len(vlines.col_px)} columns for {n} rows")
    if len(vlines.polarity) != len(st) - 1:
        raise InputError(f"{what}: {len(vlines.polarity)} polarities for {len(st) - 1} segments")
    H, W = rig.ir_camera.shape
    if n:
        r = np.asarray(vlines.row)
        c = np.asarray(vlines.col_px, np.float64)
        if r.min() < 0 or r.max() >= H:
            raise InputError(f"{what}: rows outside the IR image (0..{H - 1})")
        if not np.all(np.isfinite(c)) or c.min() < -0.5 or c.max() > W - 0.5:
            raise InputError(f"{what}: columns outside the IR image or not finite (0..{W - 1})")
    if len(vlines.polarity) and not np.all(np.isin(vlines.polarity, (-1, 1))):
        raise InputError(f"{what}: polarity must be +1 or -1")


def line_depth_m(vlines: VLines, alpha: np.ndarray, rig: Rig) -> np.ndarray:
    """Depth of every line pixel from its segment's plane: z = Sx / (vx/vz + α) (Eq. 6).

    Parameters
    ----------
    vlines : VLines
        S segments, N pixels.
    alpha : ndarray (S,) float
        α per segment, NaN = unidentified.
    rig : Rig

    Returns
    -------
    ndarray (N,) float64
        z in metres; NaN for unidentified segments and where the ray misses the plane in front
        of the camera.
    """
    a = np.asarray(alpha, np.float64)
    if a.shape != (vlines.n_segments,):
        raise InputError(f"alpha: shape {a.shape} does not match the {vlines.n_segments} segments")
    n = len(vlines.row)
    if n == 0:
        return np.zeros(0)
    vx = rays_at(rig, vlines.col_px, vlines.row)[:, 0]
    ap = a[vlines.segment_of_pixel]
    with np.errstate(divide="ignore", invalid="ignore"):
        z = rig.sx_m / (vx + ap)
    return np.where(np.isfinite(z) & (z > 0), z, np.nan)


def sparse_depth_image(frame_lines: FrameLines, rig: Rig) -> np.ndarray:
    """The sparse depth of a frame as a depth image (RECORDING.md ``ir_lines/``).

    Identified line pixels (at their rounded column) and H-line pixels (at their rounded row)
    get their depth in millimetres; where both fall on one pixel the V-line wins.

    Returns
    -------
    ndarray (H, W) uint16
        Depth in mm (scale 1000), 0 = none.
    """
    H, W = rig.ir_camera.shape
    out = np.zeros((H, W), np.uint16)
    fl = frame_lines
    if np.isfinite(fl.beta):
        zh = hline_depth_m(fl.hline, fl.beta, rig)
        c = np.flatnonzero(np.isfinite(zh))
        r = np.clip(np.round(fl.hline.row_px[c]).astype(np.int64), 0, H - 1)
        out[r, c] = np.clip(np.round(zh[c] * 1000.0), 1, 65535).astype(np.uint16)
    z = line_depth_m(fl.vlines, fl.alpha, rig)
    ok = np.isfinite(z)
    if ok.any():
        r = fl.vlines.row[ok].astype(np.int64)
        c = np.clip(np.round(fl.vlines.col_px[ok]).astype(np.int64), 0, W - 1)
        out[r, c] = np.clip(np.round(z[ok] * 1000.0), 1, 65535).astype(np.uint16)
    return out


def frame_counts(frame_lines: FrameLines) -> dict:
    """Per-frame counts for ``summary.json``.

    Returns
    -------
    dict
        ``lines`` (segments found), ``line_pixels``, ``identified`` (segments),
        ``identified_pixels``, ``by_method`` (segments per method name), ``rejected`` (see
        :class:`FrameLines`), ``hline_columns``, ``beta_known``, ``beta_predicted``.
    """
    fl = frame_lines
    m = np.asarray(fl.method)
    ident = np.isfinite(np.asarray(fl.alpha))
    lengths = fl.vlines.length
    by = {METHOD_NAMES[k]: int((m == k).sum()) for k in METHOD_NAMES if k != METHOD_NONE}
    return dict(lines=int(fl.vlines.n_segments), line_pixels=int(len(fl.vlines.row)),
                identified=int(ident.sum()), identified_pixels=int(lengths[ident].sum()),
                by_method=by, rejected={k: int(v) for k, v in fl.rejected.items()},
                hline_columns=int(np.isfinite(fl.hline.row_px).sum()),
                beta_known=bool(np.isfinite(fl.beta)), beta_predicted=bool(fl.beta_predicted))


# ----------------------------------------------------------------------------------------------
# Plane catalogue
# ----------------------------------------------------------------------------------------------

class _Plane:
    __slots__ = ("values", "count", "centre")

    def __init__(self, alpha: float, buffer: int):
        self.values: deque[float] = deque([alpha], maxlen=buffer)
        self.count = 1
        self.centre = alpha

    def add(self, alpha: float) -> None:
        self.values.append(alpha)
        self.count += 1
        self.centre = float(np.median(self.values))


@dataclass(frozen=True)
class _Lattice:
    """α of the planes of one polarity as a smooth function of their index: a + b·k + c·k²."""

    coef: tuple[float, float, float]
    k_lo: int
    k_hi: int
    rms: float
    n_planes: int

    def alpha(self, k: np.ndarray) -> np.ndarray:
        a, b, c = self.coef
        k = np.asarray(k, np.float64)
        return a + b * k + c * k * k


class PlaneCatalogue:
    """The V-planes seen so far, per polarity, learnt from intra-frame crossings.

    Crossings are clustered per polarity: each cluster (one stripe edge) keeps its last
    ``buffer`` α and their median. With ``lattice`` the clusters of one polarity are also fitted
    by a smooth function of their index k (α = a + b·k + c·k²: the stripes of the screen are
    equally spaced, and the quadratic term absorbs a screen that is not parallel to the image
    plane); then every plane's α comes from all crossings of its polarity at once, which removes
    the row error of single crossings even for planes crossed only a few times, and planes the
    crossings have not yet reached (up to ``extend`` indices beyond) are known too. Clusters the
    lattice does not fit are spurious (crossings at contours) and are not trusted. Without a
    valid lattice, a cluster with at least ``min_support`` crossings is trusted.

    Parameters
    ----------
    join, snap : float
        Fractions of a step (see :class:`IdentifyConfig` ``cat_join``, ``cat_snap``).
    min_support, buffer, max_planes : int
    lattice : bool
        Fit the lattice (see above).
    lattice_tol : float
        Largest residual of a cluster that the lattice fits, fraction of a step.
    extend : int
        Planes beyond the crossed range that the lattice vouches for, on each side.
    """

    def __init__(self, *, join: float = 0.3, snap: float = 0.3, min_support: int = 4,
                 buffer: int = 64, max_planes: int = 1024, lattice: bool = True,
                 lattice_tol: float = 0.15, extend: int = 2):
        self.join, self.snap_frac = join, snap
        self.min_support, self.buffer, self.max_planes = min_support, buffer, max_planes
        self.use_lattice, self.lattice_tol, self.extend = lattice, lattice_tol, extend
        self.planes: dict[int, list[_Plane]] = {1: [], -1: []}
        self.lattice: dict[int, _Lattice | None] = {1: None, -1: None}
        self._trusted: dict[int, np.ndarray] = {1: np.zeros(0), -1: np.zeros(0)}

    # -- learning ---------------------------------------------------------------------------
    def add(self, alpha: np.ndarray, polarity: np.ndarray, step: float,
            period: float | None = None) -> None:
        """Add crossing α (K,) of polarities (K,); ``step`` is the current plane step (the
        smaller of the two polarities'), ``period`` the current guess of the stripe period in α
        (default 2 ``step``: bright and dark stripes equally wide)."""
        if not (np.isfinite(step) and step > 0):
            return
        if period is None or not (np.isfinite(period) and period > 0):
            period = 2.0 * step
        tol = self.join * step
        for a, p in zip(np.asarray(alpha, float), np.asarray(polarity, int)):
            if not np.isfinite(a):
                continue
            lst = self.planes[1 if p > 0 else -1]
            best, bd = None, tol
            for pl in lst:
                d = abs(pl.centre - a)
                if d <= bd:
                    best, bd = pl, d
            if best is None:
                lst.append(_Plane(float(a), self.buffer))
            else:
                best.add(float(a))
        for p in (1, -1):
            self._tidy(p, tol)
            self.lattice[p] = self._fit_lattice(p, step, period) if self.use_lattice else None
            self._trusted[p] = self._trusted_of(p)

    def _tidy(self, p: int, tol: float) -> None:
        lst = sorted(self.planes[p], key=lambda pl: pl.centre)
        merged: list[_Plane] = []
        for pl in lst:
            if merged and pl.centre - merged[-1].centre <= tol:
                keep, other = (merged[-1], pl) if merged[-1].count >= pl.count else (pl, merged[-1])
                for v in other.values:
                    keep.values.append(v)
                keep.count += other.count
                keep.centre = float(np.median(keep.values))
                merged[-1] = keep
            else:
                merged.append(pl)
        if len(merged) > self.max_planes:
            merged.sort(key=lambda pl: -pl.count)
            merged = sorted(merged[:self.max_planes], key=lambda pl: pl.centre)
        self.planes[p] = merged

    def _fit_lattice(self, p: int, step: float, period: float) -> _Lattice | None:
        # Planes crossed at least twice (a single crossing may be an outline's).
        pls = [pl for pl in self.planes[p] if pl.count >= 2]
        if len(pls) < 4:
            return None
        c = np.array([pl.centre for pl in pls])
        w = np.sqrt(np.minimum([pl.count for pl in pls], 50.0))
        d = np.diff(c)
        near = d[(d > 0.6 * period) & (d < 1.4 * period)]
        if len(near) >= 2:
            period = float(np.median(near))
        # The anchor: the most crossed plane. Not the first of the largest weights (which are
        # capped, so many tie): that is the plane of lowest α, the rightmost, and the fit would
        # depend on which side of the camera the stripe light is. Of equal counts, the middle one.
        cnt = np.array([pl.count for pl in pls])
        top = np.flatnonzero(cnt == cnt.max())
        i0 = int(top[len(top) // 2])
        coef = np.array([c[i0], -period, 0.0])   # α falls as k rises: k counts to the right
        ks_all = np.arange(-200, 201)
        used = np.zeros(len(c), bool)

        def index_of(coef):
            # k of each cluster: the nearest lattice plane where α still falls with k (a
            # quadratic turns back beyond its vertex; planes there would alias the real ones)
            ks = ks_all[coef[1] + 2.0 * coef[2] * ks_all < 0]
            grid = coef[0] + coef[1] * ks + coef[2] * ks * ks
            return ks[np.argmin(np.abs(c[:, None] - grid[None, :]), axis=1)]

        for radius in (3, 6, 12, 24, 400):
            k = index_of(coef)
            pred = coef[0] + coef[1] * k + coef[2] * k * k
            res = np.abs(c - pred)
            used = (np.abs(k - k[i0]) <= radius) & (res <= 0.35 * period)
            if used.sum() < 3:
                return None
            coef = self._lattice_coef(k[used], c[used], w[used], step)
        k = index_of(coef)
        res = np.abs(c - (coef[0] + coef[1] * k + coef[2] * k * k))
        inl = res <= self.lattice_tol * step
        if inl.sum() < 4 or np.ptp(k[inl]) < 3 or len(np.unique(k[inl])) < 4:
            return None
        rms = float(np.sqrt(np.average(res[inl] ** 2, weights=w[inl] ** 2)))
        if not coef[1] < 0 or rms > 0.5 * self.lattice_tol * step:
            return None
        return _Lattice(coef=(float(coef[0]), float(coef[1]), float(coef[2])),
                        k_lo=int(k[inl].min()), k_hi=int(k[inl].max()), rms=rms,
                        n_planes=int(inl.sum()))

    def _lattice_coef(self, k: np.ndarray, c: np.ndarray, w: np.ndarray, step: float) -> np.ndarray:
        """Weighted least-squares a + b·k (+ c·k²) through clusters at indices k with α c.

        The quadratic term (a screen that is not parallel to the image plane) is used only over
        at least 6 indices and where the straight line leaves more than max(1, K/5) of the K
        clusters further than ``lattice_tol`` steps: equally spaced stripes give a straight
        lattice, and a free quadratic fitted to a few noisy or spurious clusters (crossings at
        contours) bent the extrapolated planes by up to a step a few indices away (a distorted
        640×480 objects capture: identified 0.670 → 0.932 with this rule).

        Returns
        -------
        ndarray (3,) float64
            (a, b, c), c = 0 for a straight lattice.
        """
        kf = k.astype(np.float64)
        out = np.zeros(3)
        for deg in (1, 2):
            if deg == 2 and not (np.ptp(k) >= 6 and len(k) >= 5):
                break
            A = np.vander(kf, deg + 1, increasing=True)
            sol, *_ = np.linalg.lstsq(A * w[:, None], c * w, rcond=None)
            out = np.zeros(3)
            out[:deg + 1] = sol
            res = np.abs(c - A @ sol)
            if np.sum(res > self.lattice_tol * step) <= max(1, len(k) // 5):
                break  # the straight lattice fits all but a few (spurious) clusters
        return out

    def _trusted_of(self, p: int) -> np.ndarray:
        lat = self.lattice[p]
        if lat is not None:
            k = np.arange(lat.k_lo - self.extend, lat.k_hi + self.extend + 1)
            return np.sort(lat.alpha(k))
        return np.array(sorted(pl.centre for pl in self.planes[p] if pl.count >= self.min_support))

    # -- use --------------------------------------------------------------------------------
    def trusted(self, polarity: int) -> np.ndarray:
        """Sorted α of the trusted planes of one polarity."""
        return self._trusted[1 if polarity > 0 else -1]

    @property
    def n_trusted(self) -> int:
        return len(self._trusted[1]) + len(self._trusted[-1])

    def steps(self) -> dict[int, float] | None:
        """α steps from an edge of each polarity to the next edge on its right, from the
        trusted planes (None if there are too few)."""
        a = [(c, 1) for c in self.trusted(1)] + [(c, -1) for c in self.trusted(-1)]
        if len(a) < 6:
            return None
        a.sort()
        out: dict[int, list[float]] = {1: [], -1: []}
        for (lo, plo), (hi, phi) in zip(a[:-1], a[1:]):
            if plo != phi:
                out[phi].append(hi - lo)  # the edge at hi has the edge at lo on its right
        res = {}
        for p in (1, -1):
            if len(out[p]) < 2:
                return None
            res[p] = float(np.median(out[p]))
        # Consecutive trusted planes of alternating polarity one step apart; a gap (a plane not
        # yet trusted) shows as a step three times too long, which the median ignores.
        return res

    def snap(self, alpha: np.ndarray, polarity: np.ndarray, step: float, period: float
             ) -> tuple[np.ndarray, np.ndarray]:
        """Snap α to trusted planes.

        Returns
        -------
        alpha : ndarray (K,)
            The plane's α where snapped, the input elsewhere (NaN where rejected).
        status : ndarray (K,) int8
            1 snapped; 0 no trusted plane near and none excluded (kept as is); −1 rejected:
            no plane of that polarity fits although the catalogue covers that α (its two
            neighbouring trusted planes leave no room for another), or it fits a plane of the
            other polarity.
        """
        a = np.asarray(alpha, np.float64).copy()
        pol = np.asarray(polarity)
        status = np.zeros(len(a), np.int8)
        tol = self.snap_frac * step
        if _FAST and len(a):  # the same, compiled (_snap_kernel)
            return _snap_kernel(a, pol.astype(np.int64), self.trusted(1), self.trusted(-1),
                                float(tol), float(period))
        for p in (1, -1):
            sel = np.flatnonzero((pol == p) & np.isfinite(a))
            if len(sel) == 0:
                continue
            c = self.trusted(p)
            other = self.trusted(-p)
            x = a[sel]
            if len(c):
                k = np.searchsorted(c, x)
                lo = np.clip(k - 1, 0, len(c) - 1)
                hi = np.clip(k, 0, len(c) - 1)
                dlo, dhi = np.abs(x - c[lo]), np.abs(x - c[hi])
                near = np.where(dlo <= dhi, lo, hi)
                d = np.minimum(dlo, dhi)
                snapped = d <= tol
                covered = (k > 0) & (k < len(c)) & ((c[hi] - c[lo]) <= 1.5 * period)
            else:
                snapped = np.zeros(len(x), bool)
                covered = np.zeros(len(x), bool)
                near = np.zeros(len(x), np.int64)
            wrong = np.zeros(len(x), bool)
            if len(other):
                j = np.clip(np.searchsorted(other, x), 1, len(other)) - 1
                d_o = np.minimum(np.abs(x - other[j]), np.abs(x - other[np.minimum(j + 1, len(other) - 1)]))
                wrong = (d_o <= tol) & ~snapped
            rej = (~snapped & covered) | wrong
            if len(c):
                a[sel[snapped]] = c[near[snapped]]
            a[sel[rej]] = np.nan
            status[sel[snapped]] = 1
            status[sel[rej]] = -1
        return a, status

    def next_plane(self, alpha: np.ndarray, polarity: np.ndarray, direction: int,
                   step: float) -> np.ndarray:
        """α of the trusted plane of ``polarity`` next to ``alpha`` towards the right
        (direction +1: lower α) or the left (−1), NaN if none within two steps."""
        out = np.full(len(alpha), np.nan)
        for p in (1, -1):
            sel = np.flatnonzero(np.asarray(polarity) == p)
            c = self.trusted(p)
            if len(sel) == 0 or len(c) == 0:
                continue
            x = np.asarray(alpha, np.float64)[sel] - direction * 0.5 * step
            if direction > 0:   # largest c below x
                k = np.searchsorted(c, x) - 1
                ok = k >= 0
            else:               # smallest c above x
                k = np.searchsorted(c, x, side="right")
                ok = k < len(c)
            v = np.where(ok, c[np.clip(k, 0, len(c) - 1)], np.nan)
            v = np.where(np.abs(v - x) <= 2.0 * step, v, np.nan)
            out[sel] = v
        return out


# ----------------------------------------------------------------------------------------------
# One frame's prepared data
# ----------------------------------------------------------------------------------------------

class _Frame:
    """A frame's lines prepared for identification: internal lines (segments bridged across the
    laser band), per-line and per-pixel data, row neighbours, the link to the previous frame."""

    def __init__(self, index: int, hline: HLine, vlines: VLines, silhouette: np.ndarray,
                 rig: Rig, cfg: IdentifyConfig):
        self.index = index
        self.hline = hline
        self.vlines = vlines
        self.beta = float("nan")
        self.beta_predicted = False
        self.rejected = dict(crossings=0, catalogue=0, counting=0, conflicts=0, duplicates=0, beta=0,
                             hline=0, spikes=0, cut_pixels=0)
        H, W = rig.ir_camera.shape
        sil = silhouette
        S = vlines.n_segments
        rows = np.asarray(vlines.row, np.int64)
        cols = np.asarray(vlines.col_px, np.float64)
        seg = vlines.segment_of_pixel
        ci = np.clip(np.round(cols).astype(np.int64), 0, W - 1)

        # Silhouette regions and distance to the outline of every line pixel.
        sil8 = sil.astype(np.uint8)
        _, lab = cv2.connectedComponents(sil8, connectivity=8)
        pix_label = lab[rows, ci] if len(rows) else np.zeros(0, np.int64)
        if len(rows) and _FAST:
            # The same distances, on the box around the line pixels only: a distance below
            # outline_px (all the confidence uses) is a chamfer path shorter than outline_px /
            # 0.955 pixels, inside the box; beyond that only ">= outline_px" is kept.
            m = int(math.ceil(max(cfg.outline_px, 0.0) / 0.95)) + 3
            r0, r1 = max(int(rows.min()) - m, 0), min(int(rows.max()) + m + 1, H)
            c0, c1 = max(int(ci.min()) - m, 0), min(int(ci.max()) + m + 1, W)
            box = np.ascontiguousarray(sil8[r0:r1, c0:c1])
            rr, cc = rows - r0, ci - c0
            d_in = cv2.distanceTransform(box, cv2.DIST_L2, 3)
            d_out = cv2.distanceTransform(1 - box, cv2.DIST_L2, 3)
            outline = np.where(sil[rows, ci], d_in[rr, cc], d_out[rr, cc])
        elif len(rows):
            d_in = cv2.distanceTransform(sil8, cv2.DIST_L2, 3)
            d_out = cv2.distanceTransform(1 - sil8, cv2.DIST_L2, 3)
            outline = np.where(sil[rows, ci], d_in[rows, ci], d_out[rows, ci])
        else:
            outline = np.zeros(0)

        # Bridge segments cut by the laser band into one internal line.
        line_of_seg = self._bridge(vlines, hline, pix_label, cfg)
        L = int(line_of_seg.max()) + 1 if S else 0
        self.line_of_seg = line_of_seg
        pl = line_of_seg[seg] if len(rows) else np.zeros(0, np.int64)
        order = np.lexsort((rows, pl))
        self.p_line = pl[order]
        self.p_row = rows[order]
        self.p_col = cols[order]
        self.p_seg = seg[order]
        self.p_label = pix_label[order]
        self.p_outline = outline[order]
        self.p_vx = rays_at(rig, self.p_col, self.p_row)[:, 0] if len(rows) else np.zeros(0)
        self.order = order
        self.n_lines = L
        self.l_start = np.searchsorted(self.p_line, np.arange(L + 1)) if L else np.zeros(1, np.int64)
        self.l_n = np.diff(self.l_start)
        pol_seg = np.asarray(vlines.polarity, np.int8)
        self.l_pol = np.zeros(L, np.int8)
        if S:
            self.l_pol[line_of_seg] = pol_seg
        self.l_rmin = np.full(L, 0, np.int64)
        self.l_rmax = np.full(L, -1, np.int64)
        if L:
            self.l_rmin = self.p_row[self.l_start[:-1]]
            self.l_rmax = self.p_row[self.l_start[1:] - 1]
            mid = self.l_start[:-1] + self.l_n // 2
            self.l_label = self.p_label[mid]
            self.l_col = np.bincount(self.p_line, self.p_col, minlength=L) / np.maximum(self.l_n, 1)
        else:
            self.l_label = np.zeros(0, np.int64)
            self.l_col = np.zeros(0)
        self.spacing_px = self._spacing()
        # State
        self.alpha_intra = np.full(L, np.nan)
        self.weak_intra = np.zeros(L, bool)          # crossing at a short margin (see config)
        self.contour_intra = np.zeros(L, bool)
        self.alpha_check = None                      # (L, C) α the H-line allows, NaN = none
        self.alpha = np.full(L, np.nan)
        self.method = np.zeros(L, np.int8)
        self.hops = np.full(L, _NO_HOPS, np.int32)   # frames to the nearest crossing
        self.blocked = np.zeros(L, bool)             # chains disagreed: no tracking into it
        self.link = None  # set by the identifier (to the previous frame)
        self.nb = None    # row neighbours, set by the identifier (needs the spacing)
        self.sil = sil8 if cfg.motion else None      # for the motion step (dropped when final)

    # -- preparation ------------------------------------------------------------------------
    @staticmethod
    def _bridge(vl: VLines, hl: HLine, pix_label: np.ndarray, cfg: IdentifyConfig) -> np.ndarray:
        S = vl.n_segments
        parent = np.arange(S)
        if S < 2 or cfg.bridge_gap_px <= 0:
            return parent
        st = vl.start
        r0 = vl.row[st[:-1]].astype(np.int64)
        r1 = vl.row[st[1:] - 1].astype(np.int64)
        c0 = vl.col_px[st[:-1]]
        c1 = vl.col_px[st[1:] - 1]
        k = np.minimum(4, vl.length - 1)
        with np.errstate(invalid="ignore", divide="ignore"):
            slope_end = np.where(k > 0, (c1 - vl.col_px[st[1:] - 1 - k]) / np.maximum(k, 1), 0.0)
            slope_beg = np.where(k > 0, (vl.col_px[st[:-1] + k] - c0) / np.maximum(k, 1), 0.0)
        lab_beg = pix_label[st[:-1]]
        lab_end = pix_label[st[1:] - 1]
        W = len(hl.row_px)
        hrow = hl.row_px[np.clip(np.round(c1).astype(np.int64), 0, W - 1)]
        gap = r0[None, :] - r1[:, None]                                       # (upper, lower)
        ok = (gap > 1) & (gap <= cfg.bridge_gap_px + 1)
        ok &= np.isfinite(hrow)[:, None] & (hrow[:, None] >= r1[:, None] - 1) & (hrow[:, None] <= r0[None, :] + 1)
        pred = c1[:, None] + slope_end[:, None] * gap
        pred2 = c0[None, :] - slope_beg[None, :] * gap
        err = 0.5 * (np.abs(pred - c0[None, :]) + np.abs(pred2 - c1[:, None]))
        ok &= err <= cfg.bridge_col_px + 0.05 * gap
        if cfg.rejoin_col_px is not None:
            # Pieces in consecutive rows: the V-line splitter cut a smooth edge at a kink.
            ok |= (gap == 1) & (err <= cfg.rejoin_col_px)
        ok &= vl.polarity[:, None] == vl.polarity[None, :]
        ok &= lab_end[:, None] == lab_beg[None, :]
        if not ok.any():
            return parent
        err = np.where(ok, err, np.inf)
        if _FAST:  # the same, compiled (_bridge_kernel)
            parent = _bridge_kernel(np.argsort(err.min(axis=1)), err)
            _, line = np.unique(parent, return_inverse=True)
            return line.astype(np.int64)
        used_lower = set()
        for u in np.argsort(err.min(axis=1)):
            if not np.isfinite(err[u].min()):
                break
            lo = int(np.argmin(err[u]))
            if lo in used_lower:
                continue
            used_lower.add(lo)
            # union
            a, b = u, lo
            while parent[a] != a:
                a = parent[a]
            while parent[b] != b:
                b = parent[b]
            parent[b] = a
        for s in range(S):
            a = s
            while parent[a] != a:
                a = parent[a]
            parent[s] = a
        _, line = np.unique(parent, return_inverse=True)
        return line.astype(np.int64)

    def _spacing(self) -> float:
        """Median column distance between neighbouring lines of one polarity in one row (also
        sets ``spacing_vx``, the median of the same gaps in vx/vz: the lens undone)."""
        self.spacing_vx = float("nan")
        if len(self.p_row) < 4:
            return float("nan")
        pol = self.l_pol[self.p_line].astype(np.int64)
        o = np.lexsort((self.p_col, self.p_row, self.p_label, pol))
        same = ((pol[o][1:] == pol[o][:-1]) & (self.p_row[o][1:] == self.p_row[o][:-1])
                & (self.p_label[o][1:] == self.p_label[o][:-1]))
        d = np.diff(self.p_col[o])[same]
        dvx = np.diff(self.p_vx[o])[same]        # the same gaps in ray units (lens undone)
        keep = d > 1.0
        d, dvx = d[keep], dvx[keep]
        if len(d) < 10:
            return float("nan")
        med = np.median(d)
        keep = d < 1.5 * med  # gaps of missing lines would bias it up
        if not keep.any():
            keep[:] = True
        self.spacing_vx = float(np.median(dvx[keep]))
        return float(np.median(d[keep]))

    def neighbours(self, spacing: float, cfg: IdentifyConfig) -> None:
        """Row neighbours: for each line the line most often next to it on the left and the
        right in the same row (same silhouette region, gap below ``count_max_gap``·spacing)."""
        L = self.n_lines
        nbl = np.full(L, -1, np.int64)
        nbr = np.full(L, -1, np.int64)
        self.nb = dict(left=nbl, right=nbr, pairs=None)
        if L < 2:
            return
        o = np.lexsort((self.p_col, self.p_row))
        ln, rw, cl, lb, vx = self.p_line[o], self.p_row[o], self.p_col[o], self.p_label[o], self.p_vx[o]
        adj = (rw[1:] == rw[:-1]) & (lb[1:] == lb[:-1]) & (ln[1:] != ln[:-1])
        gap = cl[1:] - cl[:-1]
        adj &= gap <= cfg.count_max_gap * spacing
        k = np.flatnonzero(adj)
        if len(k) == 0:
            return
        left, right, g = ln[k], ln[k + 1], gap[k]
        key = left * L + right
        uk, inv, cnt = np.unique(key, return_inverse=True, return_counts=True)
        pl, pr = uk // L, uk % L
        gsum = np.bincount(inv, g)
        g2 = np.bincount(inv, g * g)
        vxl = np.bincount(inv, vx[k]) / cnt
        vxr = np.bincount(inv, vx[k + 1]) / cnt
        gmean = gsum / cnt
        gsd = np.sqrt(np.maximum(g2 / cnt - gmean ** 2, 0.0))
        # Neighbours must run side by side along most of both lines: a line that the detector
        # ran on across a depth edge (a head joined to the torso below it) is no neighbour of
        # the lines beside only one of its parts.
        shared_ok = cnt >= np.maximum(cfg.link_min_overlap,
                                      cfg.count_min_shared * np.maximum(self.l_n[pl], self.l_n[pr]))
        pairs = dict(left=pl, right=pr, count=cnt, gap=gmean, gap_sd=gsd, vx_left=vxl,
                     vx_right=vxr, ok=shared_ok)
        # Best partner on each side: most shared rows, then the nearer (the smaller mean gap).
        # Not the lower line index: lines are numbered by their first pixel, row then column,
        # so an index tie-break would prefer the left partner and make the result depend on
        # which side of the camera the stripe light is (a mirrored capture would differ).
        idx = np.flatnonzero(shared_ok)
        for side, me, other in (("right", pl, pr), ("left", pr, pl)):
            arr = nbr if side == "right" else nbl
            pidx = np.full(L, -1, np.int64)
            o2 = idx[np.lexsort((gmean[idx], -cnt[idx], me[idx]))]
            first = np.ones(len(o2), bool)
            first[1:] = me[o2][1:] != me[o2][:-1]
            arr[me[o2][first]] = other[o2][first]
            pidx[me[o2][first]] = o2[first]
            self.nb[side + "_pair"] = pidx
        self.nb["pairs"] = pairs

    # -- results ----------------------------------------------------------------------------
    def segment_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        S = self.vlines.n_segments
        if S == 0:
            return np.zeros(0), np.zeros(0, np.int8)
        return self.alpha[self.line_of_seg].copy(), self.method[self.line_of_seg].astype(np.int8)


def _link(prev: _Frame, cur: _Frame, max_shift_px: float, mean_shift: float = 0.5,
          cover: float | None = None, cover_rows: int = 0) -> dict | None:
    """Pixel-to-pixel matches of the same polarity in the same row between two frames,
    aggregated per (previous line, current line) pair."""
    if prev.n_lines == 0 or cur.n_lines == 0 or not max_shift_px > 0:
        return None
    W = max(prev.p_col.max(initial=0), cur.p_col.max(initial=0)) + 4 * max_shift_px + 10
    pa = prev.l_pol[prev.p_line].astype(np.int64)
    pb = cur.l_pol[cur.p_line].astype(np.int64)
    ka = ((pa + 1) * 100000 + prev.p_row) * W + prev.p_col
    kb = ((pb + 1) * 100000 + cur.p_row) * W + cur.p_col
    o = np.argsort(ka)
    ks = ka[o]
    pos = np.searchsorted(ks, kb)
    best_d = np.full(len(kb), np.inf)
    best_j = np.full(len(kb), -1, np.int64)
    for off in (-1, 0):
        j = np.clip(pos + off, 0, len(ks) - 1)
        d = np.abs(ks[j] - kb)
        better = d < best_d
        best_d[better] = d[better]
        best_j[better] = o[j[better]]
    ok = best_d <= max_shift_px
    if not ok.any():
        return None
    a_line = prev.p_line[best_j[ok]]
    b_line = cur.p_line[ok]
    d = best_d[ok]
    La = prev.n_lines
    key = b_line * La + a_line
    uk, inv, cnt = np.unique(key, return_inverse=True, return_counts=True)
    dsum = np.bincount(inv, d)
    b, a = uk // La, uk % La
    shift = (dsum / cnt) / max_shift_px                  # mean shift, fraction of the largest
    prox = np.where(shift <= mean_shift, 1.0 - shift * shift, 0.0)
    rank = cnt * prox
    fwd, bwd = cnt / cur.l_n[b] * prox, cnt / prev.l_n[a] * prox
    if cover is not None:
        # A line that grew or shrank between the frames: the shorter one lies along the longer.
        short = np.minimum(cur.l_n[b], prev.l_n[a])
        sym = cnt / short * prox
        use = (sym >= cover) & (short >= cover_rows)
        fwd = np.where(use, np.maximum(fwd, sym), fwd)
        bwd = np.where(use, np.maximum(bwd, sym), bwd)
    return dict(a=a, b=b, count=cnt, fwd=fwd, bwd=bwd,
                shift_px=dsum / cnt,
                fwd_ok=_no_split(a, b, rank, cur.l_rmin, cur.l_rmax),
                bwd_ok=_no_split(b, a, rank, prev.l_rmin, prev.l_rmax))


def _no_split(parent: np.ndarray, child: np.ndarray, score: np.ndarray, rmin: np.ndarray,
              rmax: np.ndarray, max_overlap: int = 1) -> np.ndarray:
    """Links that do not split a parent into children side by side.

    One plane meets a continuous surface in one line per row: a parent whose children overlap in
    rows has met a surface that moved in front of another (an arm swinging across the torso),
    and the child that lines up with it by chance lies on a plane a whole period away. Of the
    children of one parent that overlap each other in more than ``max_overlap`` rows, only the
    best-scoring keeps the link; children above and below each other (a line cut in pieces) all
    keep it. ``score`` ranks the children (shared rows × proximity: a long child outranks a
    fragment).
    """
    ok = np.ones(len(parent), bool)
    if len(parent) < 2:
        return ok
    o = np.lexsort((-score, parent))
    if _FAST:  # the same, compiled (_no_split_kernel)
        return _no_split_kernel(o, parent, child, rmin, rmax, int(max_overlap))
    ps = parent[o]
    brk = np.flatnonzero(np.diff(ps)) + 1
    for grp in np.split(o, brk):
        if len(grp) < 2:
            continue
        kept: list[int] = []
        for j in grp:
            c = child[j]
            if any(min(rmax[c], rmax[child[k]]) - max(rmin[c], rmin[child[k]]) + 1 > max_overlap
                   for k in kept):
                ok[j] = False
            else:
                kept.append(j)
    return ok


# ----------------------------------------------------------------------------------------------
# The identifier
# ----------------------------------------------------------------------------------------------

def _search_offsets(cfg: "IdentifyConfig") -> np.ndarray:
    """The searched shifts of the motion step besides the silhouette's, nearest first (negative
    before positive at one distance): the order ties are resolved in."""
    m, st = int(cfg.motion_search_px), int(cfg.motion_search_step_px)
    if m <= 0:
        return np.zeros(0, np.int64)
    d = np.arange(st, m + 1, st, dtype=np.int64)
    return np.stack([-d, d], axis=1).ravel()


class Identifier:
    """Streaming identification of V-lines over a bounded window of frames.

    Parameters
    ----------
    rig : Rig
    config : IdentifyConfig

    Examples
    --------
    >>> ident = Identifier(rig)                                    # doctest: +SKIP
    >>> for i, (hl, vl, sil) in enumerate(features):               # doctest: +SKIP
    ...     for fl in ident.push(i, hl, vl, sil):
    ...         depth = line_depth_m(fl.vlines, fl.alpha, rig)
    >>> rest = ident.flush()                                       # doctest: +SKIP
    """

    def __init__(self, rig: Rig, config: IdentifyConfig = IdentifyConfig()):
        if not isinstance(config, IdentifyConfig):
            raise InputError(f"Identifier: config must be an IdentifyConfig, got {type(config).__name__}")
        if config.bridge_gap_px is None:
            config = dataclasses.replace(config, bridge_gap_px=band_gap_px())
        self.rig, self.cfg = rig, config
        sweep_frames = (int(math.ceil(rig.timing.ir_fps_hz / rig.laser.sweep_hz))
                        if rig.laser.sweep_hz else 15)   # one sweep period
        if config.causal:
            self.lag = 0
        elif config.lag_frames is not None:
            self.lag = int(config.lag_frames)
        else:
            self.lag = sweep_frames
        self.motion_warmup = (sweep_frames if config.motion_causal_warmup is None
                              else int(config.motion_causal_warmup))
        if config.causal or not config.sweep_prediction:
            self.sweep_wait = 0
        elif config.sweep_wait_frames is not None:
            self.sweep_wait = int(config.sweep_wait_frames)
        else:   # an explicit lag is a latency asked for: no waiting beyond it
            self.sweep_wait = 2 * sweep_frames if config.lag_frames is None else 0
        self._n_pushed = 0
        self._n_emitted = 0
        self.window: deque[_Frame] = deque()
        self._last: _Frame | None = None
        self._anchor_alpha: np.ndarray | None = None   # final α of the last emitted frame
        self._anchor_hops: np.ndarray | None = None
        self._anchor_contour: np.ndarray | None = None
        self._anchor_index: int | None = None
        self._anchor_frame: _Frame | None = None       # the last emitted frame (motion evidence)
        self.sweep = SweepTracker(rig, max_samples=config.sweep_max_samples,
                                  refit_every=config.sweep_refit_every,
                                  max_rms_px=config.sweep_max_rms_px) if config.sweep_prediction else None
        self.catalogue = PlaneCatalogue(join=config.cat_join, snap=config.cat_snap,
                                        min_support=config.cat_min_support, buffer=config.cat_buffer,
                                        max_planes=config.cat_max_planes, lattice=config.cat_lattice,
                                        lattice_tol=config.cat_lattice_tol,
                                        extend=config.cat_extend) if config.catalogue else None
        self._spacings: deque[float] = deque(maxlen=31)
        self._spacings_vx: deque[float] = deque(maxlen=31)
        self._learnt = 0                       # bumps whenever the step estimates may change
        self._steps_cache: tuple | None = None
        self._pair_steps: dict[int, deque] = {1: deque(maxlen=400), -1: deque(maxlen=400)}

    # -- running estimates --------------------------------------------------------------------
    @property
    def spacing_px(self) -> float:
        """Median same-polarity line spacing over the recent frames, pixels (NaN if unknown)."""
        key = tuple(self._spacings)   # the same float objects until the next push
        cached = getattr(self, "_spacing_cache", None)
        if cached is not None and cached[0] == key:
            return cached[1]
        v = [s for s in self._spacings if np.isfinite(s)]
        out = float(np.median(v)) if v else float("nan")
        self._spacing_cache = (key, out)
        return out

    def period_guess(self) -> float:
        """A rough stripe period in α: the sum of the two polarities' steps (a bright and a dark
        stripe, whatever their widths), else the same-polarity line spacing in ray units."""
        st = self.steps()
        if st is not None:
            return float(st[1] + st[-1])
        if self._pair_steps[1] and self._pair_steps[-1]:
            return float(np.median(self._pair_steps[1]) + np.median(self._pair_steps[-1]))
        v = [s for s in self._spacings_vx if np.isfinite(s)]
        return float(np.median(v)) if v else float("nan")

    def step_guess(self) -> float:
        """A rough α step for tolerances: the learnt one, or half the line spacing in ray units
        vx/vz (exact on surfaces facing the camera; the spacing in pixels over fx would be off by
        the lens distortion's local scale)."""
        st = self.steps()
        if st is not None:
            return min(st.values())
        for p in (1, -1):
            if self._pair_steps[p]:
                return float(np.median(self._pair_steps[p]))
        v = [s for s in self._spacings_vx if np.isfinite(s)]
        return 0.5 * float(np.median(v)) if v else float("nan")

    def steps(self) -> dict[int, float] | None:
        """α step from an edge of each polarity to the next edge on its right; None until
        enough neighbouring identified pairs (or the catalogue) say."""
        if self._steps_cache is not None and self._steps_cache[0] == self._learnt:
            return self._steps_cache[1]
        st = self._steps()
        self._steps_cache = (self._learnt, st)
        return st

    def _steps(self) -> dict[int, float] | None:
        if self.catalogue is not None:
            s = self.catalogue.steps()
            if s is not None:
                return s
        if all(len(self._pair_steps[p]) >= self.cfg.steps_min_samples for p in (1, -1)):
            return {p: float(np.median(self._pair_steps[p])) for p in (1, -1)}
        return None

    def _learn_steps(self, left_alpha, right_alpha, left_pol) -> None:
        self._learnt += 1
        d = np.asarray(left_alpha) - np.asarray(right_alpha)
        g = self.step_guess()
        # Neighbours are less than a stripe period apart, whatever the two stripes' widths
        # (2.5 steps before: a dark stripe three times a bright one's width was never learnt).
        per = self.period_guess()
        lim = per if np.isfinite(per) else (2.5 * g if np.isfinite(g) else np.inf)
        lo = 0.3 * g if np.isfinite(g) else 0.0
        for p in (1, -1):
            v = d[(np.asarray(left_pol) == p) & (d > lo) & (d < lim)]
            self._pair_steps[p].extend(v.tolist())

    # -- input checks -------------------------------------------------------------------------
    def _check(self, index, hline, vlines, silhouette) -> np.ndarray:
        if isinstance(index, bool) or not isinstance(index, (int, np.integer)):
            raise InputError(f"Identifier.push: frame index must be an integer, got {index!r}")
        if self._last is not None and index <= self._last.index:
            raise InputError(f"Identifier.push: frame {index} after frame {self._last.index} "
                             f"(frames must come in increasing order)")
        self._check_lines(hline, vlines, f"frame {index}")
        sil = np.asarray(silhouette)
        if sil.shape != self.rig.ir_camera.shape:
            raise InputError(f"frame {index}: silhouette has shape {sil.shape}, expected "
                             f"{self.rig.ir_camera.shape}")
        return sil.astype(bool)

    def _check_lines(self, hline, vlines, what: str) -> None:
        """One-line InputError, naming the frame (``what``), for features of the wrong kind or size."""
        if not isinstance(hline, HLine):
            raise InputError(f"{what}: hline must be an HLine, got {type(hline).__name__}")
        if np.shape(hline.row_px) != (self.rig.ir_camera.width_px,):
            raise InputError(f"{what}: HLine.row_px has shape {np.shape(hline.row_px)}, "
                             f"expected ({self.rig.ir_camera.width_px},)")
        if not isinstance(vlines, VLines):
            raise InputError(f"{what}: vlines must be a VLines, got {type(vlines).__name__}")
        _check_vlines(vlines, self.rig, f"{what}: vlines")

    # -- the stream ---------------------------------------------------------------------------
    def push(self, index: int, hline: HLine, vlines: VLines, silhouette: np.ndarray
             ) -> list[FrameLines]:
        """Add one IR frame's features; return the frames that are now final (oldest first).

        Parameters
        ----------
        index : int
            IR frame index (increasing; a gap breaks the tracking between the two frames).
        hline : HLine
        vlines : VLines
        silhouette : ndarray (H, W) bool
            The IR silhouette the lines were clipped to.

        Returns
        -------
        list of FrameLines
            Empty until the window is full (offline); one frame per push afterwards, and always
            exactly this frame in causal mode.
        """
        cfg = self.cfg
        sil = self._check(index, hline, vlines, silhouette)
        self._n_pushed += 1
        f = _Frame(int(index), hline, vlines, sil, self.rig, cfg)
        self._spacings.append(f.spacing_px)
        self._spacings_vx.append(f.spacing_vx)
        spacing = self.spacing_px
        if not np.isfinite(spacing):
            spacing = 2.0 * max(cfg.bridge_gap_px, 8)  # no lines seen yet: any scale will do
        f.neighbours(spacing, cfg)
        prev = self._last
        if prev is not None and prev.index == f.index - 1:
            f.link = _link(prev, f, cfg.link_max_shift * spacing, cfg.link_mean_shift,
                           cfg.link_cover, cfg.link_cover_rows)
        f.link_parent = prev.index if prev is not None else None

        # H-plane: measure on the strip, check against the sweep, predict if hidden.
        beta, _ = strip_beta(hline, self.rig, sil, agree_px=cfg.strip_agree_px,
                             min_columns=cfg.strip_min_columns, min_fraction=cfg.strip_min_fraction)
        if np.isfinite(beta) and self.sweep is not None and self.sweep.model is not None:
            pred = self.sweep.predict(f.index)
            if np.isfinite(pred) and abs(beta - pred) * self.rig.ir_camera.fy_px > cfg.sweep_check_px:
                f.rejected["beta"] += 1
                beta = float("nan")
        if np.isfinite(beta):
            f.beta = beta
            if self.sweep is not None:
                self.sweep.add(f.index, beta)
            if cfg.intra:
                self._intra(f, learn=True)
        self.window.append(f)
        self._last = f
        if self.sweep is not None:
            for g in self.window:
                if not np.isfinite(g.beta) and np.isfinite(g.hline.row_px).any():
                    b = self.sweep.predict(g.index)
                    if np.isfinite(b) and _plausible_beta(g.hline, b, self.rig):
                        g.beta, g.beta_predicted = b, True
                        if cfg.intra:
                            self._intra(g, learn=False)
        every = 1 if cfg.causal else int(cfg.solve_every)
        if len(self.window) < self.lag + every:
            return []
        if len(self.window) < self.lag + every + self.sweep_wait and self._waiting_for_sweep():
            return []
        self._solve()
        out = []
        while len(self.window) > self.lag:
            out.append(self._finalize(self.window.popleft()))
        self._n_emitted += len(out)
        return out

    def _waiting_for_sweep(self) -> bool:
        """At the capture's start (fewer than ``sweep_wait`` frames emitted), no sweep model
        yet, and the oldest frame has no β though it shows the H-line."""
        if (self.sweep is None or self.sweep.model is not None or not self.window
                or self._n_emitted >= self.sweep_wait):
            return False
        g = self.window[0]
        return not np.isfinite(g.beta) and bool(np.isfinite(g.hline.row_px).any())

    def flush(self) -> list[FrameLines]:
        """Finish the stream: solve what is left and return the remaining frames."""
        if self.window:
            self._solve()
        out = []
        while self.window:
            out.append(self._finalize(self.window.popleft()))
        return out

    def learn_background(self, hline: HLine, vlines: VLines, *, what: str = "background frame") -> int:
        """Learn from one frame of the empty scene before the first :meth:`push`.

        The frame's crossings (Eq. 4, with β from the reference strip, which nothing hides in
        the empty scene) go into the step estimates and the plane catalogue; the frame is not
        identified, not emitted and not tracked from, its line spacing is not kept, and the
        sweep fit does not see it (a background frame's time is unknown). Changes nothing, and
        returns 0, with ``learn_background`` or ``intra`` off, after the first push, or where
        the frame's H-line misses the strip (laser off).

        Parameters
        ----------
        hline : HLine
            The background frame's H-line.
        vlines : VLines
            Its V-lines, detected on the whole frame (no silhouette to clip to).
        what : str
            How error messages name the frame.

        Returns
        -------
        int
            The crossings learnt from.
        """
        H, W = self.rig.ir_camera.shape
        self._check_lines(hline, vlines, what)
        if not (self.cfg.learn_background and self.cfg.intra) or self._n_pushed:
            return 0
        beta, _ = strip_beta(hline, self.rig, np.zeros((H, W), bool),
                             agree_px=self.cfg.strip_agree_px, min_columns=self.cfg.strip_min_columns,
                             min_fraction=self.cfg.strip_min_fraction)
        if not np.isfinite(beta):
            return 0
        f = _Frame(-1, hline, vlines, np.ones((H, W), bool), self.rig, self.cfg)
        f.beta = beta
        # The frame's own spacing scales the neighbour search and the crossings' step checks,
        # for this frame only: the empty scene's spacing is not the subject's.
        self._spacings.append(f.spacing_px)
        self._spacings_vx.append(f.spacing_vx)
        try:
            sp = self.spacing_px
            f.neighbours(sp if np.isfinite(sp) else 2.0 * max(self.cfg.bridge_gap_px, 8), self.cfg)
            self._intra(f, learn=True)
        finally:
            self._spacings.pop()
            self._spacings_vx.pop()
        return int((np.isfinite(f.alpha_intra) & ~f.weak_intra).sum())

    # -- intra-frame ----------------------------------------------------------------------------
    def _intra(self, f: _Frame, *, learn: bool) -> None:
        alpha, ucol, n_rej, contour, check, weak = _crossings(f, self.rig, self.cfg)
        f.alpha_intra = alpha
        f.weak_intra = weak
        f.alpha_check = check if self.cfg.hline_check else None
        f.contour_intra = contour
        f.rejected["crossings"] = n_rej
        if not learn:
            return
        good = np.flatnonzero(np.isfinite(alpha) & ~weak)
        if len(good) >= 2:
            # Steps from crossings next to each other along the H-line.
            o = good[np.argsort(ucol[good])]
            sp = self.spacing_px
            # Adjacent lines of opposite polarity lie less than a period apart, the next pair
            # more than one (0.75 before: a dark stripe 0.75 of the period was never a pair).
            gap_ok = np.diff(ucol[o]) <= sp if np.isfinite(sp) else np.ones(len(o) - 1, bool)
            adj = gap_ok & (f.l_label[o][1:] == f.l_label[o][:-1]) & (f.l_pol[o][1:] != f.l_pol[o][:-1])
            self._learn_steps(alpha[o][:-1][adj], alpha[o][1:][adj], f.l_pol[o][:-1][adj])
        if self.catalogue is not None and len(good):
            self.catalogue.add(alpha[good], f.l_pol[good], self.step_guess(), self.period_guess())
            self._learnt += 1

    # -- solving the window -----------------------------------------------------------------
    def _catalogue_check(self, alpha: np.ndarray, pol: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        st = self.steps() if self.catalogue is not None else None
        if st is None:
            return alpha, np.zeros(len(alpha), np.int8)
        return self.catalogue.snap(alpha, pol, min(st.values()), st[1] + st[-1])

    def _solve(self) -> None:
        cfg = self.cfg
        W = list(self.window)
        for f in W:
            a, status = self._catalogue_check(f.alpha_intra.copy(), f.l_pol)
            weak = f.weak_intra & np.isfinite(a) & (status != 1)
            a[weak] = np.nan                         # a weak crossing must snap to a plane
            f.rejected["catalogue"] = int((status < 0).sum()) + int(weak.sum())
            f.alpha = a
            f.method = np.where(np.isfinite(a), METHOD_INTRA, METHOD_NONE).astype(np.int8)
            f.hops = np.where(np.isfinite(a), 0, _NO_HOPS).astype(np.int32)
            f.blocked = f.contour_intra.copy() if cfg.contours else np.zeros(f.n_lines, bool)
            f.rejected["hline"] = 0
        if cfg.contours and cfg.inter:
            self._track_contours(W)
        if cfg.inter:
            self._forward(W, METHOD_INTER_FORWARD)
            if not cfg.causal:
                self._backward(W, METHOD_INTER_BACKWARD)
        if cfg.counting:
            for f in W:
                self._count(f)
        if cfg.inter_again:
            self._forward(W, METHOD_INTER_AGAIN)
            if not cfg.causal:
                self._backward(W, METHOD_INTER_AGAIN)
        motion_now = not cfg.causal or (cfg.motion_causal and self._n_pushed >= self.motion_warmup)
        if cfg.motion and self.catalogue is not None and motion_now:
            self._motion_pass(W)
        if cfg.spike_check:
            for f in W:
                self._spikes(f)
        if cfg.unique_planes:
            for f in W:
                self._unique(f)

    def _track_contours(self, W: list[_Frame]) -> None:
        """Carry the occluding-contour mark along the links, forward then backward, like α: a
        contour moves with the occluder, and its line must not take a stripe edge's α."""
        cfg = self.cfg

        def carry(link, parent_mark, child, forward):
            if link is None or parent_mark is None:
                return
            p_idx, c_idx = (link["a"], link["b"]) if forward else (link["b"], link["a"])
            score = link["fwd"] if forward else link["bwd"]
            valid = link["fwd_ok"] if forward else link["bwd_ok"]
            if len(p_idx) == 0 or p_idx.max() >= len(parent_mark):
                return
            sel = parent_mark[p_idx] & valid & (score >= cfg.link_min_score)
            sel &= ~np.isfinite(child.alpha_intra[c_idx])
            child.blocked[c_idx[sel]] = True

        first = self._anchor_contour if (self._anchor_contour is not None and W
                                         and W[0].link_parent == self._anchor_index) else None
        if W:
            carry(W[0].link, first, W[0], True)
        for k in range(1, len(W)):
            carry(W[k].link, W[k - 1].blocked, W[k], True)
        if not cfg.causal:
            for k in range(len(W) - 2, -1, -1):
                carry(W[k + 1].link, W[k + 1].blocked, W[k], False)

    def _hline_agrees(self, f: _Frame, lines: np.ndarray, alpha: np.ndarray) -> np.ndarray:
        """Whether α (K,) for lines (K,) agrees with what the H-line allows where they pass it
        (True where the line does not pass it, or nothing is known)."""
        ok = np.ones(len(lines), bool)
        chk = f.alpha_check
        if chk is None or len(lines) == 0:
            return ok
        g = self.step_guess()
        if not np.isfinite(g):
            return ok
        c = chk[lines]
        known = np.isfinite(c).any(axis=1)
        with np.errstate(invalid="ignore"):
            d = np.nanmin(np.where(np.isfinite(c), np.abs(c - alpha[:, None]), np.inf), axis=1)
        return ~known | (d <= self.cfg.hline_check_tol * g)

    def _spikes(self, f: _Frame) -> None:
        """Refuse lines whose depth is a spike between their two identified row neighbours
        (``spike_check``); lines identified at a crossing are kept."""
        nb = f.nb
        if nb is None or nb.get("pairs") is None or f.n_lines < 3:
            return
        pr = nb["pairs"]
        lp, rp = nb["left_pair"], nb["right_pair"]
        a = f.alpha
        sel = np.flatnonzero((lp >= 0) & (rp >= 0) & np.isfinite(a) & (f.method != METHOD_INTRA))
        if len(sel) == 0:
            return
        li, ri = nb["left"][sel], nb["right"][sel]
        ok = np.isfinite(a[li]) & np.isfinite(a[ri])
        sel, li, ri = sel[ok], li[ok], ri[ok]
        if len(sel) == 0:
            return
        pl, pq = lp[sel], rp[sel]
        sx = self.rig.sx_m
        with np.errstate(divide="ignore", invalid="ignore"):
            z_l = sx / (pr["vx_left"][pl] + a[li])
            z_ma = sx / (pr["vx_right"][pl] + a[sel])
            z_mb = sx / (pr["vx_left"][pq] + a[sel])
            z_r = sx / (pr["vx_right"][pq] + a[ri])
            d1 = z_ma - z_l          # step up from the left neighbour
            d2 = z_mb - z_r          # step up from the right neighbour
            tol = self.cfg.spike_rel * 0.5 * (z_ma + z_mb)
            spike = (np.sign(d1) == np.sign(d2)) & (np.abs(d1) > tol) & (np.abs(d2) > tol)
        drop = sel[spike & np.isfinite(tol)]
        if len(drop):
            f.alpha[drop] = np.nan
            f.method[drop] = METHOD_NONE
            f.hops[drop] = _NO_HOPS
            f.rejected["spikes"] = int(len(drop))

    def _unique(self, f: _Frame) -> None:
        """One plane meets a continuous surface once per row: two lines of one α side by side in
        the same rows (closer than the spacing) cannot both be right — one is an edge that is no
        stripe edge (texture, outline) or a line tracked onto the wrong plane. The one with the
        weaker evidence (not a crossing; more frames from one; shorter) loses its α, and both
        do when neither is weaker."""
        idf = np.flatnonzero(np.isfinite(f.alpha))
        if len(idf) < 2:
            return
        g = self.step_guess()
        if not np.isfinite(g):
            return
        sp = self.spacing_px
        near_px = 0.75 * sp if np.isfinite(sp) else np.inf
        o = idf[np.argsort(f.alpha[idf])]
        a = f.alpha[o]
        drop = np.zeros(f.n_lines, bool)
        if _FAST:  # the same, compiled (_unique_kernel)
            _unique_kernel(o, a, float(0.3 * g), f.l_pol, f.l_label, f.l_rmin, f.l_rmax, f.l_col,
                           float(near_px), f.method, f.hops, f.l_n, METHOD_INTRA,
                           float(self.cfg.unique_min_shared), drop)
            if drop.any():
                f.alpha[drop] = np.nan
                f.method[drop] = METHOD_NONE
                f.hops[drop] = _NO_HOPS
                f.rejected["duplicates"] = int(drop.sum())
            return
        # Every pair of lines whose α agree (sorted by α, so they are close in the order; all of
        # them, not the nearest few in the order: lines that inherited one α tie, and which of
        # them are nearest in the order would depend on their numbering, i.e. on the side).
        for k in range(1, len(o)):
            close = (a[k:] - a[:-k]) <= 0.3 * g
            if not close.any():
                break
            i, j = o[:-k], o[k:]
            same = close & (f.l_pol[i] == f.l_pol[j])
            same &= f.l_label[i] == f.l_label[j]
            shared = np.minimum(f.l_rmax[i], f.l_rmax[j]) - np.maximum(f.l_rmin[i], f.l_rmin[j])
            same &= shared >= 2
            shorter = np.minimum(f.l_rmax[i] - f.l_rmin[i], f.l_rmax[j] - f.l_rmin[j]) + 1
            same &= ~(shared < self.cfg.unique_min_shared * shorter)
            same &= np.abs(f.l_col[i] - f.l_col[j]) < near_px
            for x, y in zip(i[same], j[same]):
                kx = (f.method[x] == METHOD_INTRA, -f.hops[x], f.l_n[x])
                ky = (f.method[y] == METHOD_INTRA, -f.hops[y], f.l_n[y])
                # Neither has the better evidence: both lose (not the one of larger α, which
                # is the one on the left, a preference for one side of the image).
                if kx == ky:
                    drop[x] = drop[y] = True
                else:
                    drop[y if kx > ky else x] = True
        if drop.any():
            f.alpha[drop] = np.nan
            f.method[drop] = METHOD_NONE
            f.hops[drop] = _NO_HOPS
            f.rejected["duplicates"] = int(drop.sum())

    def _propagate(self, link: dict | None, parent: tuple[np.ndarray, np.ndarray] | None,
                   child: _Frame, *, forward: bool, method: int) -> None:
        """Children inherit α from their best parent (score above the credibility threshold,
        no competitor with another α nearly as good, no split).

        Backward, a child already identified through a longer chain of frames than the parent
        offers (``hops``) is overridden when they disagree, and left unidentified when the two
        chains are about as long: the nearer crossing is the better evidence, and two chains that
        disagree mean that one of them jumped to a neighbouring plane somewhere.
        """
        if link is None or parent is None:
            return
        parent_alpha, parent_hops = parent
        cfg = self.cfg
        p_idx, c_idx = (link["a"], link["b"]) if forward else (link["b"], link["a"])
        score = link["fwd"] if forward else link["bwd"]
        valid = link["fwd_ok"] if forward else link["bwd_ok"]
        if len(p_idx) == 0 or p_idx.max() >= len(parent_alpha):
            return
        if _FAST:  # the same, compiled (_propagate_kernel)
            g = self.step_guess()
            use_weak = cfg.link_weak_shift is not None
            weak = self._weak_link(link, child, c_idx, forward) if use_weak else np.zeros(0, bool)
            use_check = bool(cfg.hline_check and child.alpha_check is not None and np.isfinite(g))
            n_bad, n_clash, arbitrated = _propagate_kernel(
                p_idx, c_idx, score, valid, link["count"], parent_alpha, parent_hops, child.alpha,
                child.method, child.hops, child.blocked, weak, use_weak, int(cfg.link_min_overlap),
                float(0.3 * g if np.isfinite(g) else 0.0), float(cfg.link_min_score),
                float(cfg.link_ambiguity), use_check,
                child.alpha_check if use_check else np.zeros((0, 0)),
                float(cfg.hline_check_tol * g) if use_check else 0.0, bool(forward), int(method),
                METHOD_INTRA, METHOD_NONE, int(cfg.link_hop_margin), _NO_HOPS)
            if n_bad:
                child.rejected["hline"] = child.rejected.get("hline", 0) + int(n_bad)
            if arbitrated:
                child.rejected["conflicts"] = child.rejected.get("conflicts", 0) + int(n_clash)
            return
        pa = parent_alpha[p_idx]
        ok = (np.isfinite(pa) & valid & (link["count"] >= cfg.link_min_overlap)
              & ~child.blocked[c_idx] & (child.method[c_idx] != METHOD_INTRA))
        if cfg.link_weak_shift is not None:
            ok &= ~self._weak_link(link, child, c_idx, forward)
        if not ok.any():
            return
        c, s, a, h = c_idx[ok], score[ok], pa[ok], parent_hops[p_idx[ok]]
        o = np.lexsort((-s, c))
        c, s, a, h = c[o], s[o], a[o], h[o]
        first = np.ones(len(c), bool)
        first[1:] = c[1:] != c[:-1]
        g = self.step_guess()
        same_tol = 0.3 * g if np.isfinite(g) else 0.0
        # Ambiguity: the best competitor with another α, per child.
        grp = np.cumsum(first) - 1
        best_a = a[first][grp]
        other = np.abs(a - best_a) > same_tol
        comp = np.zeros(first.sum())
        np.maximum.at(comp, grp[other], s[other])
        accept = (s[first] >= cfg.link_min_score) & (comp < cfg.link_ambiguity * s[first])
        if cfg.hline_check and accept.any():
            cf = c[first]
            agree = self._hline_agrees(child, cf, a[first])
            n_bad = int((accept & ~agree).sum())
            if n_bad:
                child.rejected["hline"] = child.rejected.get("hline", 0) + n_bad
                child.blocked[cf[accept & ~agree]] = True
            accept &= agree
        tgt, ta, th = c[first][accept], a[first][accept], h[first][accept] + 1
        cur = child.alpha[tgt]
        free = ~np.isfinite(cur)
        child.alpha[tgt[free]] = ta[free]
        child.method[tgt[free]] = method
        child.hops[tgt[free]] = th[free]
        if forward or free.all():
            return
        # Backward: arbitrate against what the forward chain gave.
        t2, a2, h2 = tgt[~free], ta[~free], th[~free]
        agree = np.abs(child.alpha[t2] - a2) <= same_tol
        child.hops[t2[agree]] = np.minimum(child.hops[t2[agree]], h2[agree])
        t2, a2, h2 = t2[~agree], a2[~agree], h2[~agree]
        hc = child.hops[t2]
        m = cfg.link_hop_margin
        over = h2 + m <= hc
        keep = hc + m <= h2
        clash = ~over & ~keep
        child.alpha[t2[over]] = a2[over]
        child.method[t2[over]] = method
        child.hops[t2[over]] = h2[over]
        child.alpha[t2[clash]] = np.nan
        child.method[t2[clash]] = METHOD_NONE
        child.hops[t2[clash]] = _NO_HOPS
        child.blocked[t2[clash]] = True
        child.rejected["conflicts"] = child.rejected.get("conflicts", 0) + int(clash.sum())

    def _weak_link(self, link: dict, child: _Frame, c_idx: np.ndarray, forward: bool) -> np.ndarray:
        """Which links (of ``link``, child lines ``c_idx``) have weak support — an isolated child
        or a small share of the parent — and a mean shift above ``link_weak_shift`` spacings."""
        cfg = self.cfg
        rev = link["bwd"] if forward else link["fwd"]
        weak = rev < cfg.link_weak_reverse
        nb = child.nb
        if nb is not None:
            weak |= (nb["left"][c_idx] < 0) & (nb["right"][c_idx] < 0)
        sp = self.spacing_px
        if not np.isfinite(sp):
            return np.zeros(len(c_idx), bool)
        return weak & (link["shift_px"] > cfg.link_weak_shift * sp)

    def _parent_of_first(self, W: list[_Frame]):
        f = W[0]
        if self._anchor_alpha is not None and f.link_parent == self._anchor_index:
            return self._anchor_alpha, self._anchor_hops
        return None

    def _forward(self, W: list[_Frame], method: int) -> None:
        if not W:
            return
        self._propagate(W[0].link, self._parent_of_first(W), W[0], forward=True, method=method)
        for k in range(1, len(W)):
            self._propagate(W[k].link, (W[k - 1].alpha, W[k - 1].hops), W[k], forward=True,
                            method=method)

    def _backward(self, W: list[_Frame], method: int) -> None:
        for k in range(len(W) - 2, -1, -1):
            self._propagate(W[k + 1].link, (W[k + 1].alpha, W[k + 1].hops), W[k], forward=False,
                            method=method)

    # -- motion-compensated identification ---------------------------------------------------
    def _motion_pass(self, W: list[_Frame]) -> None:
        """The motion step on every frame of the window, forward then backward (a line it
        identifies is evidence for the next frame), each frame with its neighbours in time
        (the last emitted frame for the first)."""
        if self.steps() is None:
            return
        prev0 = self._anchor_frame
        if prev0 is not None and (not W or prev0.index != W[0].index - 1 or prev0.sil is None):
            prev0 = None
        seq = [prev0] + W + [None]
        n = len(W)
        for k in list(range(n)) + list(range(n - 2, -1, -1)):
            f = W[k]
            nbrs = [g for g in (seq[k], seq[k + 2]) if g is not None and abs(g.index - f.index) == 1]
            if self.cfg.causal:
                nbrs = [g for g in nbrs if g.index < f.index]
            if nbrs:
                self._motion(f, nbrs)

    def _depth_rows(self, g: _Frame) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The identified pixels of frame ``g``, sorted by (row, column): row, column, depth,
        hops (compiled, ``_FAST``: also each row's first pixel and the largest column, for
        ``_motion_vote_kernel``)."""
        state = (g.alpha.tobytes(), g.hops.tobytes())
        cached = getattr(g, "depth_rows_cache", None)
        if cached is not None and cached[0] == state and len(cached[1]) == (6 if _FAST else 4):
            return cached[1]
        o = getattr(g, "rc_order", None)
        if o is None:
            o = g.rc_order = np.lexsort((g.p_col, g.p_row))
        if _FAST:  # the same, compiled (_depth_rows_kernel), on the pixels in (row, column) order
            rc = getattr(g, "rc_pixels", None)
            if rc is None:
                rc = g.rc_pixels = (g.p_line[o], g.p_vx[o], g.p_row[o], g.p_col[o])
            out = _depth_rows_kernel(*rc, g.alpha, g.hops, float(self.rig.sx_m))
            g.depth_rows_cache = (state, out)
            return out
        a = g.alpha[g.p_line[o]] if g.n_lines else np.zeros(0)
        ok = np.isfinite(a)
        o = o[ok]
        with np.errstate(divide="ignore", invalid="ignore"):
            z = self.rig.sx_m / (g.p_vx[o] + a[ok])
        good = np.isfinite(z) & (z > 0)
        o = o[good]
        out = (g.p_row[o], g.p_col[o], z[good], g.hops[g.p_line[o]])
        g.depth_rows_cache = (state, out)
        return out

    @staticmethod
    def _depth_at(ref, rows: np.ndarray, cols: np.ndarray, max_gap_px: float
                  ) -> tuple[np.ndarray, np.ndarray]:
        """Depth (and the larger hops) interpolated along the row between the identified pixels
        of ``ref`` on either side of (rows, cols), where they are at most ``max_gap_px`` apart;
        NaN elsewhere."""
        r, c, z, h = ref
        out = np.full(len(rows), np.nan)
        hops = np.zeros(len(rows), np.int64)
        if len(r) < 2:
            return out, hops
        span = float(max(c.max(initial=0.0), cols.max(initial=0.0)) + 2.0 * max_gap_px + 10.0)
        key = r * span + c
        q = rows * span + cols
        j = np.searchsorted(key, q)
        j0 = np.clip(j - 1, 0, len(key) - 1)
        j1 = np.clip(j, 0, len(key) - 1)
        ok = (j > 0) & (j < len(key)) & (r[j0] == rows) & (r[j1] == rows)
        ok &= c[j1] - c[j0] <= max_gap_px
        t = (cols - c[j0]) / np.maximum(c[j1] - c[j0], 1e-9)
        out[ok] = (z[j0] + t * (z[j1] - z[j0]))[ok]
        hops[ok] = np.maximum(h[j0], h[j1])[ok]
        return out, hops

    def _silhouette_shift(self, f: _Frame, g: _Frame, r0: int, r1: int, c0: int, c1: int) -> int:
        """Sideways shift s (pixels) of the silhouette around rows r0..r1, columns c0..c1 of
        frame ``f`` since frame ``g``: what is at column c in ``f`` was at c − s in ``g``
        (least squared difference of the two masks over the patch)."""
        cfg = self.cfg
        Wd = f.sil.shape[1]
        m, smax = int(cfg.motion_margin_px), int(cfg.motion_max_shift_px)
        a0, a1 = max(c0 - m, 0), min(c1 + m, Wd - 1)
        tpl = f.sil[r0:r1 + 1, a0:a1 + 1].astype(np.float32)
        x0, x1 = a0 - smax, a1 + smax
        img = np.zeros((r1 - r0 + 1, x1 - x0 + 1), np.float32)
        lo, hi = max(x0, 0), min(x1, Wd - 1)
        img[:, lo - x0:hi - x0 + 1] = g.sil[r0:r1 + 1, lo:hi + 1]
        cost = cv2.matchTemplate(img, tpl, cv2.TM_SQDIFF)[0]
        # Ties (a patch without outline) go to the smallest shift.
        k = np.arange(len(cost))
        best = np.flatnonzero(cost <= cost.min() + 1e-6)
        kb = best[np.argmin(np.abs(k[best] - smax))]
        if kb != smax and (2 * smax - kb) in best:
            kb = smax                                # +s and −s tie: no side preferred, no shift
        return int(smax - kb)

    def _motion_vote(self, ref, rows, cols, vx, line, pos, step, planes, n_pos, pa_pos, pa_neg,
                     L: int):
        """One neighbour's vote for the candidate pixels (rows, cols already shifted; their
        ``line``): per line the plane with most hits (ties: the lower index), its hits, the
        pixels with the neighbour's depth, and the largest hops of the hits' reference pixels
        (-1 / 0 where none)."""
        cfg = self.cfg
        sx = self.rig.sx_m
        zr, hr = self._depth_at(ref, rows, cols, cfg.motion_max_gap * self.spacing_px)
        have = np.isfinite(zr)
        cover = np.bincount(line, have, minlength=L)
        # The plane whose depth is nearest the neighbour's at each pixel.
        with np.errstate(divide="ignore", invalid="ignore"):
            a_ref = sx / zr - vx
        k = np.full(len(rows), -1, np.int64)
        for sel, pa, off in ((pos, pa_pos, 0), (~pos, pa_neg, n_pos)):
            if len(pa) == 0:
                continue
            j = np.clip(np.searchsorted(pa, a_ref[sel]), 1, max(len(pa) - 1, 1))
            j0 = np.clip(j - 1, 0, len(pa) - 1)
            pick = np.where(np.abs(pa[j0] - a_ref[sel]) <= np.abs(pa[j] - a_ref[sel]) if len(pa) > 1
                            else True, j0, np.minimum(j, len(pa) - 1))
            k[sel] = pick + off
        with np.errstate(divide="ignore", invalid="ignore"):
            zk = sx / (vx + planes[np.maximum(k, 0)])
            tol = cfg.motion_tol * zr * zr * step / abs(sx)
            hit = have & (k >= 0) & (np.abs(zk - zr) < tol)
        best = np.full(L, -1, np.int64)
        bcnt = np.zeros(L, np.int64)
        hmax = np.zeros(L, np.int64)
        tie = np.zeros(L, bool)
        if hit.any():
            key = line[hit] * len(planes) + k[hit]
            uk, cnt = np.unique(key, return_counts=True)
            ul, up = uk // len(planes), uk % len(planes)
            o = np.lexsort((-cnt, ul))
            first = np.ones(len(o), bool)
            first[1:] = ul[o][1:] != ul[o][:-1]
            best[ul[o][first]] = up[o][first]
            bcnt[ul[o][first]] = cnt[o][first]
            # Another plane with as many hits: the winner is one side's choice only.
            second = np.flatnonzero(~first)
            sec = second[np.r_[True, ul[o][second][1:] != ul[o][second][:-1]]] if len(second) else second
            ls = ul[o][sec]
            tie[ls] = cnt[o][sec] == bcnt[ls]
            np.maximum.at(hmax, line[hit], hr[hit])
        return best, bcnt, cover, hmax, tie

    def _motion(self, f: _Frame, nbrs: list[_Frame]) -> None:
        """Identify the unidentified lines of ``f`` from the depth of the neighbouring frames
        ``nbrs`` (``motion``): for each neighbour with depth known at enough of the line's
        shifted pixels, the trusted plane that fits most of the line's pixels, if it fits at
        least ``motion_min_fit`` of them; the line takes the plane all such neighbours agree on.
        The shifts depend on the silhouettes only and are kept with the frame.
        """
        cfg = self.cfg
        st = self.steps()
        if st is None or f.n_lines == 0 or f.sil is None:
            return
        sp = self.spacing_px
        if not np.isfinite(sp):
            return
        cand = ~np.isfinite(f.alpha) & ~f.blocked & (f.l_n >= cfg.motion_min_rows)
        if not cand.any():
            return
        pa_pos, pa_neg = self.catalogue.trusted(1), self.catalogue.trusted(-1)
        if len(pa_pos) == 0 and len(pa_neg) == 0:
            return
        if not hasattr(f, "motion_shift"):
            f.motion_shift = {}
        sx = self.rig.sx_m
        L = f.n_lines
        # One plane step for both polarities in the tolerance: the step from a line to the next
        # on its right differs between a bright and a dark stripe's width, and a mirrored
        # capture swaps them.
        st_m = 0.5 * (float(st[1]) + float(st[-1]))
        if not _FAST:
            pix = np.flatnonzero(cand[f.p_line])
            line = f.p_line[pix]
            rows, cols, vx = f.p_row[pix], f.p_col[pix], f.p_vx[pix]
            pos = f.l_pol[line] > 0
            step = np.full(len(pix), st_m)
            n = f.l_n.astype(np.float64)
        else:
            cand_lines = np.flatnonzero(cand)
        verdict = np.full(L, -1, np.int64)      # -1: no evidence, -2: neighbours disagree
        hop = np.zeros(L, np.int64)
        # Planes of both polarities in one index: positive ones first.
        planes = np.concatenate([pa_pos, pa_neg])
        for g in nbrs:
            if g.sil is None:
                continue
            ref = self._depth_rows(g)
            if len(ref[0]) < 2:
                continue
            sh = f.motion_shift.get(g.index)
            if sh is None:
                sh = np.zeros(L, np.int64)
                have_sh = np.zeros(L, bool)
                f.motion_shift[g.index] = sh = (sh, have_sh)
            sh, have_sh = sh
            if _FAST:  # the same, compiled (_shift_kernel, _motion_vote_kernel)
                need = np.flatnonzero(cand & ~have_sh)
                if len(need):
                    sh[need] = _shift_kernel(f.sil, g.sil, need, f.l_start, f.p_row, f.p_col,
                                             int(cfg.motion_margin_px), int(cfg.motion_max_shift_px))
                    have_sh[need] = True
                _motion_vote_kernel(cand_lines, f.l_start, f.p_row, f.p_col, f.p_vx, f.l_pol, f.l_n,
                                    sh, *ref, float(cfg.motion_max_gap * sp), pa_pos, pa_neg,
                                    float(sx), st_m, st_m, float(cfg.motion_tol),
                                    float(cfg.motion_min_fit), float(cfg.motion_min_cover), verdict,
                                    hop, _search_offsets(cfg), int(cfg.motion_search_min_rows),
                                    float(cfg.motion_search_ambiguity))
                continue
            for l in np.flatnonzero(cand & ~have_sh):
                i0, i1 = f.l_start[l], f.l_start[l + 1]
                c = f.p_col[i0:i1]
                sh[l] = self._silhouette_shift(f, g, int(f.p_row[i0]), int(f.p_row[i1 - 1]),
                                               int(np.floor(c.min())), int(np.ceil(c.max())))
                have_sh[l] = True
            b0, c0, cov0, h0, t0 = self._motion_vote(ref, rows, cols - sh[line], vx, line, pos, step,
                                                 planes, len(pa_pos), pa_pos, pa_neg, L)
            need_cov = np.maximum(3, cfg.motion_min_cover * n)
            ok0 = (b0 >= 0) & (c0 > cfg.motion_min_fit * n) & (cov0 >= need_cov)
            bl, bp = np.flatnonzero(ok0), b0[ok0]
            prev = verdict[bl]
            verdict[bl] = np.where(prev == -1, bp, np.where(prev == bp, bp, -2))
            hop[bl] = np.maximum(hop[bl], h0[bl] + 1)
            srch = cand & ~ok0 & (f.l_n >= cfg.motion_search_min_rows)
            offs = _search_offsets(cfg)
            if len(offs) == 0 or not srch.any():
                continue
            best_p = np.full(L, -1, np.int64)
            best_c = np.zeros(L, np.int64)
            best_h = np.zeros(L, np.int64)
            votes = [(b0, c0, cov0, t0, h0)]
            for o in offs:
                bo, co, covo, ho, to = self._motion_vote(ref, rows, cols - sh[line] - o, vx, line, pos, step,
                                                     planes, len(pa_pos), pa_pos, pa_neg, L)
                votes.append((bo, co, covo, to, ho))
                up = (bo >= 0) & (co > cfg.motion_min_fit * n) & (covo >= need_cov) & (co > best_c)
                best_p[up], best_c[up], best_h[up] = bo[up], co[up], ho[up]
            rival = np.zeros(L, np.int64)
            for bo, co, covo, to, _ in votes:
                r_ = (bo >= 0) & (covo >= need_cov) & ((bo != best_p) | to)
                rival[r_] = np.maximum(rival[r_], co[r_])
            # Shifts tied with the winner on its plane give their largest hops too (no side
            # preferred: a mirrored capture ties the same shifts the other way round).
            for bo, co, covo, _, ho in votes[1:]:
                t_ = (bo >= 0) & (bo == best_p) & (co == best_c) & (covo >= need_cov)
                best_h[t_] = np.maximum(best_h[t_], ho[t_])
            acc = srch & (best_p >= 0) & (rival < cfg.motion_search_ambiguity * best_c)
            bl, bp = np.flatnonzero(acc), best_p[acc]
            prev = verdict[bl]
            verdict[bl] = np.where(prev == -1, bp, np.where(prev == bp, bp, -2))
            hop[bl] = np.maximum(hop[bl], best_h[bl] + 1)
        lines = np.flatnonzero(verdict >= 0)
        if len(lines) == 0:
            return
        a = planes[verdict[lines]]
        g = self.step_guess() if _FAST and f.alpha_check is not None else float("nan")
        if np.isfinite(g):  # the same as _hline_agrees, compiled (_agrees_kernel)
            agree = _agrees_kernel(f.alpha_check, lines, a, self.cfg.hline_check_tol * g)
        else:
            agree = self._hline_agrees(f, lines, a)
        f.rejected["hline"] += int((~agree).sum())
        lines, a = lines[agree], a[agree]
        f.alpha[lines] = a
        f.method[lines] = METHOD_MOTION
        f.hops[lines] = np.minimum(hop[lines], _NO_HOPS - 1)

    # -- line counting ------------------------------------------------------------------------
    def _count(self, f: _Frame) -> None:
        cfg = self.cfg
        nb = f.nb
        if nb is None or nb.get("pairs") is None or f.n_lines < 2:
            return
        st = self.steps()
        if st is None:
            return
        s_min = min(st.values())
        spacing = self.spacing_px
        pr = nb["pairs"]
        L = f.n_lines
        left, right = nb["left"], nb["right"]
        lp, rp = nb["left_pair"], nb["right_pair"]
        pol = f.l_pol.astype(np.int64)
        s_of = np.where(pol > 0, st[1], st[-1])      # step from a line to the next on its right
        sx = self.rig.sx_m
        cat = self.catalogue
        n_refused = 0
        if _FAST:  # the same, compiled (_count_kernel)
            g = self.step_guess()
            use_check = bool(cfg.hline_check and f.alpha_check is not None and np.isfinite(g))
            chk = f.alpha_check if use_check else np.zeros((0, 0))
            empty = np.zeros(0)
            alpha = np.array(f.alpha, np.float64)
            method = np.array(f.method, np.int8)
            hops = np.array(f.hops, np.int32)
            n_refused = _count_kernel(
                alpha, method, hops, pol, f.l_n, left, right, lp, rp, pr["gap"], pr["gap_sd"],
                pr["vx_left"], pr["vx_right"], float(st[1]), float(st[-1]), float(s_min),
                float(st[1] + st[-1]), float(spacing), float(sx), cat is not None,
                cat.trusted(1) if cat is not None else empty,
                cat.trusted(-1) if cat is not None else empty,
                float(cat.snap_frac * s_min) if cat is not None else 0.0, use_check, chk,
                float(cfg.hline_check_tol * g) if use_check else 0.0, int(cfg.count_max_iter),
                float(cfg.count_consistency), bool(cfg.count_extrapolate),
                float(cfg.count_length_ratio), float(cfg.count_parallel),
                float(cfg.count_spacing_tol), float(cfg.count_continuity), METHOD_COUNTING, _NO_HOPS)
            f.alpha, f.method, f.hops = alpha, method, hops
            f.rejected["counting"] = int(n_refused)
            return
        A_ok = left >= 0
        B_ok = right >= 0
        Ai = np.where(A_ok, left, 0)
        Bi = np.where(B_ok, right, 0)
        AAi = np.where(A_ok, left[Ai], -1)
        BBi = np.where(B_ok, right[Bi], -1)
        lpi = np.where(lp >= 0, lp, 0)
        rpi = np.where(rp >= 0, rp, 0)
        for _ in range(cfg.count_max_iter):
            a = f.alpha
            idf = np.isfinite(a)
            un = ~idf
            # What each identified neighbour implies: the next plane towards the line.
            okA = un & A_ok & idf[Ai] & (pol[Ai] != pol)
            okB = un & B_ok & idf[Bi] & (pol[Bi] != pol)
            if not (okA.any() or okB.any()):
                break
            impA = a[Ai] - s_of[Ai]
            impB = a[Bi] + s_of
            if cat is not None:
                ca = cat.next_plane(a[Ai], pol, +1, s_min)
                cb = cat.next_plane(a[Bi], pol, -1, s_min)
                use_a = np.isfinite(ca) & (np.abs(ca - impA) <= cfg.count_consistency * s_min)
                use_b = np.isfinite(cb) & (np.abs(cb - impB) <= cfg.count_consistency * s_min)
                impA = np.where(use_a, ca, impA)
                impB = np.where(use_b, cb, impB)
            tol = cfg.count_consistency * s_min
            cand = np.full(L, np.nan)
            # (a) both neighbours, consistent
            both = okA & okB
            cons = both & (np.abs(impA - impB) <= tol)
            cand[cons] = 0.5 * (impA[cons] + impB[cons])
            refused = both & ~cons
            # (b) one neighbour and its other-side neighbour
            for ok, N, NN, pidx, imp, sign in ((okA & ~both, Ai, AAi, lpi, impA, +1),
                                               (okB & ~both, Bi, BBi, rpi, impB, -1)):
                if not ok.any() or not cfg.count_extrapolate:
                    continue
                NNc = np.where(NN >= 0, NN, 0)
                has_nn = ok & (NN >= 0) & np.isfinite(a[NNc]) & (pol[NNc] != pol[N])
                if sign > 0:   # NN, N, L from left to right: α_NN − s(NN) should be α_N
                    cons_nn = np.abs(a[NNc] - s_of[NNc] - a[N]) <= tol
                    pp = lp[N]            # pair (NN, N)
                else:          # L, N, NN: α_N − s(N) should be α_NN
                    cons_nn = np.abs(a[N] - s_of[N] - a[NNc]) <= tol
                    pp = rp[N]            # pair (N, NN)
                good = has_nn & cons_nn & (pp >= 0)
                ppi = np.where(pp >= 0, pp, 0)
                my = pidx
                # length, parallelism, spacing
                ln_ratio = f.l_n / np.maximum(f.l_n[N], 1)
                good &= (ln_ratio >= cfg.count_length_ratio) & (ln_ratio <= 1.0 / cfg.count_length_ratio)
                if np.isfinite(spacing):
                    good &= pr["gap_sd"][my] <= cfg.count_parallel * spacing
                # The two gaps are a bright and a dark stripe: their widths are in the ratio of
                # the two steps (1 where bright and dark stripes are equally wide).
                ratio = s_of[N] / s_of[NNc] if sign > 0 else s_of / s_of[N]
                good &= np.abs(pr["gap"][my] / np.maximum(pr["gap"][ppi], 1e-6) / ratio - 1.0) <= cfg.count_spacing_tol
                cand = np.where(good & ~np.isfinite(cand), imp, cand)
                refused |= ok & ~good
            # Depth continuity with the neighbour(s) used.
            new = np.isfinite(cand)
            for ok, N, pidx, mine_is_right in ((okA, Ai, lpi, True), (okB, Bi, rpi, False)):
                chk = new & ok
                if not chk.any():
                    continue
                vx_me = np.where(mine_is_right, pr["vx_right"][pidx], pr["vx_left"][pidx])
                vx_n = np.where(mine_is_right, pr["vx_left"][pidx], pr["vx_right"][pidx])
                with np.errstate(divide="ignore", invalid="ignore"):
                    z_me = sx / (vx_me + cand)
                    z_n = sx / (vx_n + a[N])
                    dz_step = z_n * z_n * s_min / abs(sx)
                    bad = chk & ~(np.abs(z_me - z_n) <= cfg.count_continuity * dz_step)
                bad &= z_n > 0
                bad |= chk & ~(z_me > 0)
                cand[bad] = np.nan
                refused |= bad
                new = np.isfinite(cand)
            if cfg.hline_check and new.any():
                sel = np.flatnonzero(new)
                bad = ~self._hline_agrees(f, sel, cand[sel])
                cand[sel[bad]] = np.nan
                refused[sel[bad]] = True
                new = np.isfinite(cand)
            if cat is not None and new.any():
                sel = np.flatnonzero(new)
                snapped, status = self._catalogue_check(cand[sel], pol[sel])
                cand[sel] = snapped
                refused[sel[status < 0]] = True
                new = np.isfinite(cand)
            if not new.any():
                n_refused = int(refused.sum())
                break
            hc = np.minimum(np.where(okA, f.hops[Ai], _NO_HOPS), np.where(okB, f.hops[Bi], _NO_HOPS)) + 1
            f.alpha = np.where(new, cand, f.alpha)
            f.method = np.where(new, METHOD_COUNTING, f.method).astype(np.int8)
            f.hops = np.where(new, np.minimum(hc, _NO_HOPS), f.hops).astype(np.int32)
            n_refused = int(refused.sum())
        f.rejected["counting"] = n_refused

    # -- output ---------------------------------------------------------------------------------
    def _off_plane(self, f: _Frame) -> np.ndarray:
        """Identified line pixels (N,), in the VLines' pixel order, whose depth departs from every
        prediction their identified row neighbours give (``cut_off_plane``)."""
        cfg = self.cfg
        N = len(f.p_row)
        out = np.zeros(N, bool)
        g, sp = self.step_guess(), self.spacing_px
        if N < 2 or not (np.isfinite(g) and np.isfinite(sp)):
            return out
        with np.errstate(divide="ignore", invalid="ignore"):
            z = self.rig.sx_m / (f.p_vx + f.alpha[f.p_line])
        z = np.where(z > 0, z, np.nan)
        o = np.lexsort((f.p_col, f.p_row))
        ln, rw, cl, lb, zz = f.p_line[o], f.p_row[o], f.p_col[o], f.p_label[o], z[o]
        pol = f.l_pol[ln]
        adj = ((rw[1:] == rw[:-1]) & (lb[1:] == lb[:-1]) & (ln[1:] != ln[:-1])
               & (pol[1:] != pol[:-1]) & (cl[1:] - cl[:-1] <= cfg.cut_max_gap * sp)
               & np.isfinite(zz[1:]) & np.isfinite(zz[:-1]))
        tol = cfg.cut_tol * zz * zz * g / abs(self.rig.sx_m)      # of one plane step's depth
        n = len(o)
        k = np.arange(n)
        q = np.r_[adj, False]                 # q[k]: pixel k and k + 1 are row neighbours
        has_l = np.r_[False, q[:-1]]
        has_r = q.copy()
        has_ll = has_l & np.r_[False, False, q[:-2]]
        has_rr = has_r & np.r_[q[1:], False]
        km1, km2 = np.maximum(k - 1, 0), np.maximum(k - 2, 0)
        kp1, kp2 = np.minimum(k + 1, n - 1), np.minimum(k + 2, n - 1)

        def line_at(k0, k1):
            # depth at my column on the line through neighbours k0 and k1 (columns, depths)
            with np.errstate(divide="ignore", invalid="ignore"):
                return zz[k0] + (zz[k1] - zz[k0]) * (cl - cl[k0]) / (cl[k1] - cl[k0])

        # Predictions of my depth from the neighbours: between the two, each neighbour's own
        # line continued (the surface's slope), each neighbour's depth.
        pred = [np.where(has_l & has_r, line_at(km1, kp1), np.nan),
                np.where(has_ll, line_at(km2, km1), np.nan),
                np.where(has_rr, line_at(kp2, kp1), np.nan)]
        pred += [np.where(has_l, zz[km1], np.nan), np.where(has_r, zz[kp1], np.nan)]
        P = np.stack(pred)
        known = np.isfinite(P)
        with np.errstate(invalid="ignore"):
            off = ~known | (np.abs(P - zz) > tol)
        bad = np.isfinite(zz) & known.any(axis=0) & off.all(axis=0)
        res = np.zeros(N, bool)
        res[o] = bad
        out[f.order] = res
        return out

    def _finalize(self, f: _Frame) -> FrameLines:
        cfg = self.cfg
        if self.catalogue is not None and f.n_lines:
            a, status = self._catalogue_check(f.alpha, f.l_pol)
            keep = np.isfinite(a) | ~np.isfinite(f.alpha)
            f.rejected["catalogue"] += int((~keep).sum())
            f.alpha = a
            f.method = np.where(np.isfinite(a), f.method, METHOD_NONE).astype(np.int8)
        self._anchor_alpha = f.alpha.copy()
        self._anchor_hops = f.hops.copy()
        self._anchor_contour = f.blocked & ~np.isfinite(f.alpha) if self.cfg.contours else None
        self._anchor_index = f.index
        if self._anchor_frame is not None:
            self._anchor_frame.sil = None
        self._anchor_frame = f
        # Steps from neighbouring pairs identified without counting (counting uses the steps).
        if f.nb is not None and f.nb.get("pairs") is not None:
            pr = f.nb["pairs"]
            direct = np.isfinite(f.alpha) & (f.method != METHOD_COUNTING)
            sel = pr["ok"] & direct[pr["left"]] & direct[pr["right"]] & (f.l_pol[pr["left"]] != f.l_pol[pr["right"]])
            self._learn_steps(f.alpha[pr["left"][sel]], f.alpha[pr["right"][sel]], f.l_pol[pr["left"][sel]])
        alpha_s, method_s = f.segment_arrays()
        vlines = f.vlines
        if cfg.cut_off_plane and f.n_lines:
            vlines, alpha_s, method_s, n_cut = _cut_pixels(vlines, alpha_s, method_s,
                                                          self._off_plane(f))
            f.rejected["cut_pixels"] = n_cut
        # Confidence per pixel (in the VLines' own pixel order).
        N = len(vlines.row)
        conf = np.zeros(N, np.float32)
        if N:
            outline = np.empty(N)
            outline[f.order] = f.p_outline
            fac = np.clip(outline / max(cfg.outline_px, 1e-6), cfg.outline_min_confidence, 1.0)
            mc = np.asarray(cfg.method_confidence, np.float64)[method_s]
            seg = vlines.segment_of_pixel
            conf = (fac * mc[seg] * np.isfinite(alpha_s[seg])).astype(np.float32)
        fl = FrameLines(index=f.index, hline=f.hline, beta=float(f.beta),
                        beta_predicted=bool(f.beta_predicted), vlines=vlines, alpha=alpha_s,
                        method=method_s, confidence=conf, rejected=dict(f.rejected))
        # Keep only what the next frame's link needs.
        f.alpha_intra = None
        return fl


# ----------------------------------------------------------------------------------------------
# Intra-frame crossings
# ----------------------------------------------------------------------------------------------

def _cut_pixels(vl: VLines, alpha: np.ndarray, method: np.ndarray, cut: np.ndarray
                ) -> tuple[VLines, np.ndarray, np.ndarray, int]:
    """Split every segment into runs of rows with and without ``cut`` (N,); the cut runs become
    segments of their own, unidentified. Returns the new VLines, α, method and the number of
    cut pixels."""
    n_cut = int(cut.sum())
    if n_cut == 0:
        return vl, alpha, method, 0
    seg = vl.segment_of_pixel
    new = np.ones(len(seg), bool)
    new[1:] = (seg[1:] != seg[:-1]) | (cut[1:] != cut[:-1])
    first = np.flatnonzero(new)
    old_of = seg[first]
    start = np.r_[first, len(seg)].astype(np.int64)
    a = np.where(cut[first], np.nan, alpha[old_of])
    m = np.where(cut[first], METHOD_NONE, method[old_of]).astype(np.int8)
    out = VLines(row=vl.row, col_px=vl.col_px, start=start,
                 polarity=np.asarray(vl.polarity, np.int8)[old_of])
    return out, a, m, n_cut


def _plausible_beta(hline: HLine, beta: float, rig: Rig, *, z_range_m=(0.2, 50.0),
                    min_fraction: float = 0.9) -> bool:
    """Whether a (predicted) β puts most of the frame's H-line at sensible depths."""
    z = hline_depth_m(hline, beta, rig)
    found = np.isfinite(hline.row_px)
    ok = np.isfinite(z) & (z >= z_range_m[0]) & (z <= z_range_m[1])
    return bool(ok.sum() >= min_fraction * max(found.sum(), 1))


def _crossings(f: _Frame, rig: Rig, cfg: IdentifyConfig) -> tuple[np.ndarray, np.ndarray, int]:
    """α of every line from its crossing with the H-line (Eq. 4), NaN where none is accepted.

    Returns α (L,), the crossing's column (L,), the number of crossings refused by the checks,
    and which lines look like occluding contours (L,) bool: the H-line jumps right at them.
    """
    L = f.n_lines
    alpha = np.full(L, np.nan)
    ucol = np.full(L, np.nan)
    h = np.asarray(f.hline.row_px, np.float64)
    W = len(h)
    if L == 0 or not np.isfinite(f.beta) or not np.isfinite(h).any():
        return alpha, ucol, 0, np.zeros(L, bool), None, np.zeros(L, bool)
    # H-line row at each line pixel's column (linear between columns).
    c = f.p_col
    c0 = np.clip(np.floor(c).astype(np.int64), 0, W - 1)
    c1 = np.clip(c0 + 1, 0, W - 1)
    t = c - c0
    hr = h[c0] * (1 - t) + h[c1] * t
    d = f.p_row - hr
    # Consecutive pixels of one line on both sides of the H-line.
    same = (f.p_line[1:] == f.p_line[:-1]) & (f.p_row[1:] - f.p_row[:-1] <= cfg.bridge_gap_px + 1)
    sc = same & np.isfinite(d[1:]) & np.isfinite(d[:-1]) & (
        ((d[:-1] <= 0) & (d[1:] > 0)) | ((d[:-1] >= 0) & (d[1:] < 0)))
    k = np.flatnonzero(sc)
    if len(k) == 0:
        return alpha, ucol, 0, np.zeros(L, bool), None, np.zeros(L, bool)
    line = f.p_line[k]
    den = d[k] - d[k + 1]
    tt = np.where(den != 0, d[k] / np.where(den != 0, den, 1), 0.0)
    vx_row = f.p_row[k] + tt * (f.p_row[k + 1] - f.p_row[k])
    ux = f.p_col[k] + tt * (f.p_col[k + 1] - f.p_col[k])
    K = len(k)
    ok = np.ones(K, bool)
    # The V-line runs on above and below the crossing.
    m = cfg.cross_vline_margin_px
    mw = m if cfg.cross_weak_margin_px is None else min(m, cfg.cross_weak_margin_px)
    strong = (f.l_rmin[line] <= vx_row - m) & (f.l_rmax[line] >= vx_row + m)
    ok &= (f.l_rmin[line] <= vx_row - mw) & (f.l_rmax[line] >= vx_row + mw)
    # The H-line runs on across the V-line: found, no jumps.
    kh = int(cfg.cross_hline_margin_px)
    uc = np.round(ux).astype(np.int64)
    offs = np.arange(-kh, kh + 1)
    cc = uc[:, None] + offs[None, :]
    inside = (cc >= 0) & (cc < W)
    hv = np.where(inside, h[np.clip(cc, 0, W - 1)], np.nan)
    ok &= np.all(np.isfinite(hv), axis=1)
    contour = np.zeros(L, bool)
    if kh > 0:
        with np.errstate(invalid="ignore"):
            steps = np.abs(np.diff(hv, axis=1))                       # (K, 2kh)
        smooth = np.all(steps <= cfg.cross_hline_max_step_px, axis=1)
        # An occluding contour: the H-line jumps right where the V-line is (the two surfaces
        # meet there), and is found on both sides.
        jump_at = np.argmax(np.nan_to_num(steps, nan=-1.0), axis=1)  # between cc[j], cc[j+1]
        big = np.nanmax(np.where(np.isfinite(steps), steps, -1.0), axis=1) > cfg.cross_hline_max_step_px
        at_line = np.abs(cc[np.arange(K), jump_at] + 0.5 - ux) <= 1.0
        both_sides = np.isfinite(hv[:, 0]) & np.isfinite(hv[:, -1])
        runs = (f.l_rmin[line] <= vx_row - m) & (f.l_rmax[line] >= vx_row + m)
        contour[line[big & at_line & both_sides & runs]] = True
        ok &= smooth
    # Place the crossing by line fits: the H-line over a few columns, the V-line over a few rows.
    kf = int(cfg.cross_fit_cols)
    mf = int(cfg.cross_fit_rows)
    u, v = ux.copy(), vx_row.copy()
    H = rig.ir_camera.height_px
    key = f.p_line * (H + 1) + f.p_row
    for _ in range(2):
        # H-line: rows at columns round(u) + j, fitted as a line in (column − u).
        ucen = np.round(u).astype(np.int64)
        cj = ucen[:, None] + np.arange(-kf, kf + 1)[None, :]
        hj = np.where((cj >= 0) & (cj < W), h[np.clip(cj, 0, W - 1)], np.nan)
        x = cj - u[:, None]
        v = _line_fit_at_zero(x, hj, fallback=v)
        # V-line: columns at rows round(v) + j of the same line.
        vcen = np.round(v).astype(np.int64)
        rj = vcen[:, None] + np.arange(-mf, mf + 1)[None, :]
        kk = (line[:, None] * (H + 1) + rj)
        pos = np.clip(np.searchsorted(key, kk), 0, len(key) - 1)
        hit = key[pos] == kk
        colj = np.where(hit, f.p_col[pos], np.nan)
        u = _line_fit_at_zero(rj - v[:, None], colj, fallback=u)
    ray = rays_at(rig, u, v)
    with np.errstate(divide="ignore", invalid="ignore"):
        z = rig.my_m / (ray[:, 1] - f.beta)
        a = rig.sx_m / z - ray[:, 0]
    ok &= np.isfinite(a) & (z > 0)
    n_rej = int((~ok).sum())
    weak = np.zeros(L, bool)
    if ok.any():
        # Several accepted crossings of one line: keep the median of the strong ones, or of the
        # weak ones where there is no strong one.
        li, av, uv, sv = line[ok], a[ok], u[ok], strong[ok]
        o = np.lexsort((~sv, li))
        li, av, uv, sv = li[o], av[o], uv[o], sv[o]
        brk = np.flatnonzero(np.diff(li)) + 1
        for grp_l, grp_a, grp_u, grp_s in zip(np.split(li, brk), np.split(av, brk),
                                              np.split(uv, brk), np.split(sv, brk)):
            use = grp_s if grp_s[0] else np.ones(len(grp_s), bool)
            alpha[grp_l[0]] = float(np.median(grp_a[use]))
            ucol[grp_l[0]] = float(np.median(grp_u[use]))
            weak[grp_l[0]] = not grp_s[0]
    contour &= ~np.isfinite(alpha)
    # What the H-line allows: α of the H-line's depth at the columns beside every crossing
    # (accepted or not), seen from the crossing's ray; one crossing per line (the first).
    check = None
    if cfg.hline_check:
        kc = int(cfg.hline_check_cols)
        ccol = np.round(ux).astype(np.int64)[:, None] + np.arange(-kc, kc + 1)[None, :]
        inside = (ccol >= 0) & (ccol < W)
        cc2 = np.clip(ccol, 0, W - 1)
        hr2 = h[cc2]
        fin = inside & np.isfinite(hr2)
        ry = rays_at(rig, cc2.ravel(), np.where(fin, hr2, 0.0).ravel())[:, 1].reshape(cc2.shape)
        ray0 = rays_at(rig, ux, vx_row)[:, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            zc = rig.my_m / (ry - f.beta)
            ac = rig.sx_m / zc - ray0[:, None]
        ac = np.where(fin & (zc > 0) & np.isfinite(ac), ac, np.nan)
        check = np.full((L, 2 * kc + 1), np.nan)
        first_of = np.unique(line, return_index=True)[1]
        check[line[first_of]] = ac[first_of]
    return alpha, ucol, n_rej, contour, check, weak


def _line_fit_at_zero(x: np.ndarray, y: np.ndarray, *, fallback: np.ndarray) -> np.ndarray:
    """Least-squares line through (x, y) per row of the arrays, evaluated at x = 0 (NaN y ignored);
    ``fallback`` where fewer than two points."""
    w = np.isfinite(y)
    n = w.sum(1)
    xs = np.where(w, x, 0.0)
    ys = np.where(w, y, 0.0)
    sx, sy = xs.sum(1), ys.sum(1)
    sxx, sxy = (xs * xs).sum(1), (xs * ys).sum(1)
    den = n * sxx - sx * sx
    with np.errstate(divide="ignore", invalid="ignore"):
        b = (n * sxy - sx * sy) / den
        a0 = (sy - b * sx) / n
    good = (n >= 2) & (np.abs(den) > 1e-9)
    return np.where(good, a0, fallback)


# ----------------------------------------------------------------------------------------------
# Convenience: a whole sequence at once
# ----------------------------------------------------------------------------------------------

def identify_sequence(rig: Rig, frames, config: IdentifyConfig = IdentifyConfig(),
                      background=()) -> list[FrameLines]:
    """Identify an iterable of ``(index, hline, vlines, silhouette)``; all frames, in order.

    ``background``: ``(hline, vlines)`` of the empty scene's frames, learnt from first
    (:meth:`Identifier.learn_background`). Memory holds the results (not the window): use
    :class:`Identifier` directly to stream.
    """
    ident = Identifier(rig, config)
    if background is None or isinstance(background, np.ndarray):
        raise InputError("identify_sequence: background must be a sequence of (HLine, VLines) pairs "
                         f"(pipeline.background_lines), got {type(background).__name__}")
    for k, item in enumerate(background):
        if not (isinstance(item, tuple) and len(item) == 2):
            raise InputError(f"identify_sequence: background[{k}] must be an (HLine, VLines) pair, "
                             f"got {type(item).__name__}")
        ident.learn_background(*item, what=f"background frame {k}")
    out: list[FrameLines] = []
    for index, hl, vl, sil in frames:
        out.extend(ident.push(index, hl, vl, sil))
    out.extend(ident.flush())
    return out


# ----------------------------------------------------------------------------------------------
# Compiled kernels (the window is re-solved on every push: these are the inner loops)
# ----------------------------------------------------------------------------------------------
#
# Each kernel does, line by line, exactly what the NumPy code it replaces does array by array,
# in the same floating-point operations and order, so that the results are identical bit for
# bit (tests/test_identify_fast.py runs both on a simulated capture and compares every output).
# The NumPy code stays the reference: with ``_FAST = False`` it runs instead.

_FAST = True
"""Use the compiled kernels (False: the NumPy reference code, for the tests)."""


@numba.njit(cache=True, nogil=True)
def _search_left(c, x):
    """np.searchsorted(c, x) (side left) for a sorted float array and a finite x."""
    lo, hi = 0, len(c)
    while lo < hi:
        mid = (lo + hi) >> 1
        if c[mid] < x:
            lo = mid + 1
        else:
            hi = mid
    return lo


@numba.njit(cache=True, nogil=True)
def _search_right(c, x):
    """np.searchsorted(c, x, side="right") for a sorted float array and a finite x."""
    lo, hi = 0, len(c)
    while lo < hi:
        mid = (lo + hi) >> 1
        if c[mid] <= x:
            lo = mid + 1
        else:
            hi = mid
    return lo


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _next_plane1(c, alpha, direction, step):
    """One element of :meth:`PlaneCatalogue.next_plane` (c: the trusted planes of the line's
    polarity; α finite)."""
    n = len(c)
    if n == 0:
        return np.nan
    x = alpha - direction * 0.5 * step
    if direction > 0:
        k = _search_left(c, x) - 1
        if k < 0:
            return np.nan
    else:
        k = _search_right(c, x)
        if k >= n:
            return np.nan
    v = c[k]
    if np.abs(v - x) <= 2.0 * step:
        return v
    return np.nan


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _snap1(c, other, x, tol, period):
    """One element of :meth:`PlaneCatalogue.snap` (c: the trusted planes of its polarity, other:
    of the other; x finite). Returns (α, status)."""
    n = len(c)
    snapped = False
    covered = False
    near = 0
    if n:
        k = _search_left(c, x)
        lo = min(max(k - 1, 0), n - 1)
        hi = min(max(k, 0), n - 1)
        dlo = np.abs(x - c[lo])
        dhi = np.abs(x - c[hi])
        near = lo if dlo <= dhi else hi
        d = min(dlo, dhi)
        snapped = d <= tol
        covered = (k > 0) and (k < n) and ((c[hi] - c[lo]) <= 1.5 * period)
    wrong = False
    m = len(other)
    if m:
        j = min(max(_search_left(other, x), 1), m) - 1
        d_o = min(np.abs(x - other[j]), np.abs(x - other[min(j + 1, m - 1)]))
        wrong = (d_o <= tol) and not snapped
    if snapped:
        return c[near], 1
    if (covered and not snapped) or wrong:
        return np.nan, -1
    return x, 0


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _agrees1(check, i, alpha, lim):
    """One line of :meth:`Identifier._hline_agrees`: row i of the (L, C) check array."""
    known = False
    d = np.inf
    for j in range(check.shape[1]):
        cj = check[i, j]
        if np.isfinite(cj):
            known = True
            e = np.abs(cj - alpha)
            if e < d:
                d = e
    return (not known) or d <= lim



@numba.njit(cache=True, nogil=True)
def _discontinuous(vx_me, alpha_me, vx_n, alpha_n, sx, s_min, lim):
    """Counting's depth-continuity test for one line and the neighbour it was counted from:
    their depths beside each other differ by more than ``lim`` plane steps' depth change (the
    same operations as :meth:`Identifier._count`'s NumPy code)."""
    z_me = sx / (vx_me + alpha_me)
    z_n = sx / (vx_n + alpha_n)
    dz_step = z_n * z_n * s_min / np.abs(sx)
    bad = not (np.abs(z_me - z_n) <= lim * dz_step)
    bad = bad and z_n > 0
    return bad or not (z_me > 0)

@numba.njit(cache=True, nogil=True, error_model="numpy")
def _count_kernel(alpha, method, hops, pol, l_n, left, right, lp, rp, gap, gap_sd, vx_left,
                  vx_right, step_pos, step_neg, s_min, period, spacing, sx, use_cat, c_pos, c_neg,
                  snap_tol, use_check, check, check_lim, max_iter, consistency, extrapolate,
                  length_ratio, parallel, spacing_tol, continuity, m_counting, no_hops):
    """:meth:`Identifier._count` (the NumPy reference), line by line. Updates α (L,) float64,
    method (L,) int8 and hops (L,) int32 in place; returns the refused count."""
    L = len(alpha)
    s_of = np.empty(L)
    for i in range(L):
        s_of[i] = step_pos if pol[i] > 0 else step_neg
    tol = consistency * s_min
    lim_cont = continuity
    n_refused = 0
    cand = np.empty(L)
    hc = np.empty(L, np.int64)
    for _ in range(max_iter):
        any_ok = False
        any_new = False
        n_ref = 0
        for i in range(L):
            cand[i] = np.nan
            if np.isfinite(alpha[i]):
                continue
            A = left[i]
            B = right[i]
            okA = A >= 0 and np.isfinite(alpha[A]) and pol[A] != pol[i]
            okB = B >= 0 and np.isfinite(alpha[B]) and pol[B] != pol[i]
            if not (okA or okB):
                continue
            any_ok = True
            pi = pol[i]
            c_me = c_pos if pi == 1 else c_neg
            c_ot = c_neg if pi == 1 else c_pos
            impA = 0.0
            impB = 0.0
            if okA:
                impA = alpha[A] - s_of[A]
                if use_cat and (pi == 1 or pi == -1):
                    ca = _next_plane1(c_me, alpha[A], 1, s_min)
                    if np.isfinite(ca) and np.abs(ca - impA) <= consistency * s_min:
                        impA = ca
            if okB:
                impB = alpha[B] + s_of[i]
                if use_cat and (pi == 1 or pi == -1):
                    cb = _next_plane1(c_me, alpha[B], -1, s_min)
                    if np.isfinite(cb) and np.abs(cb - impB) <= consistency * s_min:
                        impB = cb
            refused = False
            c = np.nan
            if okA and okB:
                if np.abs(impA - impB) <= tol:
                    c = 0.5 * (impA + impB)
                else:
                    refused = True
            elif extrapolate:
                # (b) one neighbour N and its other-side neighbour NN
                if okA:
                    N = A
                    NN = left[A]
                    my = lp[i]
                    pp = lp[N]
                    imp = impA
                else:
                    N = B
                    NN = right[B]
                    my = rp[i]
                    pp = rp[N]
                    imp = impB
                if my < 0:
                    my = 0
                good = NN >= 0
                if good:
                    good = np.isfinite(alpha[NN]) and pol[NN] != pol[N]
                if good:
                    if okA:
                        good = np.abs(alpha[NN] - s_of[NN] - alpha[N]) <= tol
                    else:
                        good = np.abs(alpha[N] - s_of[N] - alpha[NN]) <= tol
                good = good and pp >= 0
                ppi = pp if pp >= 0 else 0
                ln_ratio = l_n[i] / max(l_n[N], 1)
                good = good and (ln_ratio >= length_ratio) and (ln_ratio <= 1.0 / length_ratio)
                if np.isfinite(spacing):
                    good = good and gap_sd[my] <= parallel * spacing
                ratio = s_of[N] / s_of[NN] if okA else s_of[i] / s_of[N]
                good = good and np.abs(gap[my] / max(gap[ppi], 1e-6) / ratio - 1.0) <= spacing_tol
                if good:
                    c = imp
                else:
                    refused = True
            # Depth continuity with the neighbour(s) used.
            if np.isfinite(c) and okA:
                q = lp[i] if lp[i] >= 0 else 0
                if _discontinuous(vx_right[q], c, vx_left[q], alpha[A], sx, s_min, lim_cont):
                    c = np.nan
                    refused = True
            if np.isfinite(c) and okB:
                q = rp[i] if rp[i] >= 0 else 0
                if _discontinuous(vx_left[q], c, vx_right[q], alpha[B], sx, s_min, lim_cont):
                    c = np.nan
                    refused = True
            if use_check and np.isfinite(c):
                if not _agrees1(check, i, c, check_lim):
                    c = np.nan
                    refused = True
            if use_cat and np.isfinite(c) and (pi == 1 or pi == -1):
                c, status = _snap1(c_me, c_ot, c, snap_tol, period)
                if status < 0:
                    refused = True
            cand[i] = c
            if refused:
                n_ref += 1
            if np.isfinite(c):
                any_new = True
                h = no_hops
                if okA:
                    h = hops[A]
                if okB and hops[B] < h:
                    h = hops[B]
                hc[i] = h + 1
        if not any_ok:
            break
        n_refused = n_ref
        if not any_new:
            break
        for i in range(L):
            if np.isfinite(cand[i]):
                alpha[i] = cand[i]
                method[i] = m_counting
                hops[i] = min(hc[i], no_hops)
    return n_refused


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _snap_kernel(alpha, pol, c_pos, c_neg, tol, period):
    """:meth:`PlaneCatalogue.snap`, element by element. Returns (α, status)."""
    n = len(alpha)
    out = alpha.copy()
    status = np.zeros(n, np.int8)
    for i in range(n):
        x = alpha[i]
        if not np.isfinite(x):
            continue
        if pol[i] == 1:
            out[i], status[i] = _snap1(c_pos, c_neg, x, tol, period)
        elif pol[i] == -1:
            out[i], status[i] = _snap1(c_neg, c_pos, x, tol, period)
    return out, status


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _propagate_kernel(p_idx, c_idx, score, valid, count, parent_alpha, parent_hops, c_alpha,
                      c_method, c_hops, c_blocked, weak, use_weak, min_overlap, same_tol,
                      min_score, ambiguity, use_check, check, check_lim, forward, method,
                      m_intra, m_none, hop_margin, no_hops):
    """:meth:`Identifier._propagate` (the NumPy reference) after its early returns, link by link.
    Updates the child's α, method, hops and blocked in place; returns (hline refusals,
    conflicts, whether the backward arbitration ran)."""
    K = len(p_idx)
    Lc = len(c_alpha)
    best_s = np.full(Lc, -np.inf)
    best_j = np.full(Lc, -1, np.int64)
    ok = np.zeros(K, np.bool_)
    any_ok = False
    for j in range(K):
        c = c_idx[j]
        pa = parent_alpha[p_idx[j]]
        o = (np.isfinite(pa) and valid[j] and count[j] >= min_overlap and not c_blocked[c]
             and c_method[c] != m_intra)
        if use_weak and weak[j]:
            o = False
        ok[j] = o
        if o:
            any_ok = True
            if score[j] > best_s[c]:   # the best score, the first of equal ones (lexsort)
                best_s[c] = score[j]
                best_j[c] = j
    if not any_ok:
        return 0, 0, False
    comp = np.zeros(Lc)
    for j in range(K):
        if ok[j]:
            c = c_idx[j]
            if np.abs(parent_alpha[p_idx[j]] - parent_alpha[p_idx[best_j[c]]]) > same_tol:
                if score[j] > comp[c]:
                    comp[c] = score[j]
    n_bad = 0
    tgt = np.empty(Lc, np.int64)
    ta = np.empty(Lc)
    th = np.empty(Lc, np.int64)
    nt = 0
    for c in range(Lc):
        j = best_j[c]
        if j < 0:
            continue
        s = score[j]
        if not (s >= min_score and comp[c] < ambiguity * s):
            continue
        a = parent_alpha[p_idx[j]]
        if use_check and not _agrees1(check, c, a, check_lim):
            n_bad += 1
            c_blocked[c] = True
            continue
        tgt[nt] = c
        ta[nt] = a
        th[nt] = parent_hops[p_idx[j]] + 1
        nt += 1
    all_free = True
    free = np.zeros(nt, np.bool_)
    for q in range(nt):
        c = tgt[q]
        if not np.isfinite(c_alpha[c]):
            free[q] = True
            c_alpha[c] = ta[q]
            c_method[c] = method
            c_hops[c] = th[q]
        else:
            all_free = False
    if forward or all_free:
        return n_bad, 0, False
    # Backward: arbitrate against what the forward chain gave.
    n_clash = 0
    for q in range(nt):
        if free[q]:
            continue
        c = tgt[q]
        a2, h2 = ta[q], th[q]
        if np.abs(c_alpha[c] - a2) <= same_tol:
            c_hops[c] = min(c_hops[c], h2)
            continue
        hc = c_hops[c]
        if h2 + hop_margin <= hc:
            c_alpha[c] = a2
            c_method[c] = method
            c_hops[c] = h2
        elif not (hc + hop_margin <= h2):
            c_alpha[c] = np.nan
            c_method[c] = m_none
            c_hops[c] = no_hops
            c_blocked[c] = True
            n_clash += 1
    return n_bad, n_clash, True


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _unique_kernel(o, a, thr, pol, label, rmin, rmax, col, near_px, method, hops, n_rows, m_intra,
                   min_shared, drop):
    """The pairs loop of :meth:`Identifier._unique`: lines ``o`` sorted by their α ``a``; sets
    ``drop`` (L,) bool. Every pair whose α differ by at most ``thr`` is visited (α sorted: the
    pairs of one line end at the first that differs more)."""
    n = len(o)
    for i in range(n):
        x = o[i]
        for j in range(i + 1, n):
            if not (a[j] - a[i] <= thr):
                break
            y = o[j]
            if pol[x] != pol[y] or label[x] != label[y]:
                continue
            shared = min(rmax[x], rmax[y]) - max(rmin[x], rmin[y])
            if shared < 2 or shared < min_shared * (min(rmax[x] - rmin[x], rmax[y] - rmin[y]) + 1):
                continue
            if not (np.abs(col[x] - col[y]) < near_px):
                continue
            ix, iy = method[x] == m_intra, method[y] == m_intra
            hx, hy = -hops[x], -hops[y]
            nx, ny = n_rows[x], n_rows[y]
            if ix == iy and hx == hy and nx == ny:
                drop[x] = True
                drop[y] = True
            elif (ix > iy) or (ix == iy and (hx > hy or (hx == hy and nx > ny))):
                drop[y] = True
            else:
                drop[x] = True


@numba.njit(cache=True, nogil=True)
def _no_split_kernel(o, parent, child, rmin, rmax, max_overlap):
    """The greedy loop of :func:`_no_split`, links ``o`` in (parent, −score) order."""
    ok = np.ones(len(parent), np.bool_)
    kept = np.empty(len(o), np.int64)
    n = len(o)
    s = 0
    while s < n:
        e = s
        while e < n and parent[o[e]] == parent[o[s]]:
            e += 1
        nk = 0
        if e - s >= 2:
            for q in range(s, e):
                j = o[q]
                c = child[j]
                hit = False
                for t in range(nk):
                    k = kept[t]
                    if min(rmax[c], rmax[child[k]]) - max(rmin[c], rmin[child[k]]) + 1 > max_overlap:
                        hit = True
                        break
                if hit:
                    ok[j] = False
                else:
                    kept[nk] = j
                    nk += 1
        s = e
    return ok


@numba.njit(cache=True, nogil=True)
def _bridge_kernel(order, err):
    """The union loop of :meth:`_Frame._bridge`: upper segments in ``order`` (by their best
    error), each joined to its best free lower segment; returns every segment's root."""
    S = err.shape[0]
    parent = np.arange(S)
    used = np.zeros(S, np.bool_)
    for u in order:
        row = err[u]
        lo = 0
        best = row[0]
        for j in range(1, S):
            if row[j] < best:       # np.argmin: the first of equal minima
                best = row[j]
                lo = j
        if not np.isfinite(best):
            break
        if used[lo]:
            continue
        used[lo] = True
        a, b = u, lo
        while parent[a] != a:
            a = parent[a]
        while parent[b] != b:
            b = parent[b]
        parent[b] = a
    for k in range(S):
        a = k
        while parent[a] != a:
            a = parent[a]
        parent[k] = a
    return parent


@numba.njit(cache=True, nogil=True)
def _shift_kernel(f_sil, g_sil, lines, l_start, p_row, p_col, margin, smax):
    """:meth:`Identifier._silhouette_shift` of each line in ``lines`` of frame f since frame g
    (f_sil, g_sil: the (H, W) 0/1 silhouettes). The squared difference of two 0/1 masks is
    counted exactly, row by row, from the prefix sums of g's row: Σt + Σi − 2·Σt·i, the template
    taken as its runs of ones (a row equal to the one above adds what that one added); the
    smallest count wins, ties to the smallest shift, and a tie of +s and −s to no shift, as
    the reference's. cv2.matchTemplate's float32 sums are these counts to within 1e-13 on the
    captures checked (38,000 patches), far inside the reference's 1e-6 tie margin."""
    Wd = f_sil.shape[1]
    ns = 2 * smax + 1
    out = np.zeros(len(lines), np.int64)
    cost = np.zeros(ns, np.int64)
    row_cost = np.zeros(ns, np.int64)
    for q in range(len(lines)):
        l = lines[q]
        i0, i1 = l_start[l], l_start[l + 1]
        cmin, cmax = p_col[i0], p_col[i0]
        for i in range(i0 + 1, i1):
            if p_col[i] < cmin:
                cmin = p_col[i]
            if p_col[i] > cmax:
                cmax = p_col[i]
        c0, c1 = int(np.floor(cmin)), int(np.ceil(cmax))
        r0, r1 = p_row[i0], p_row[i1 - 1]
        a0, a1 = max(c0 - margin, 0), min(c1 + margin, Wd - 1)
        wt = a1 - a0 + 1
        x0 = a0 - smax
        wi = wt + 2 * smax
        lo, hi = max(x0, 0), min(x0 + wi, Wd)       # g's columns inside the image
        pre = np.zeros(wi + 1, np.int64)
        starts = np.empty(wt, np.int64)
        ends = np.empty(wt, np.int64)
        cost[:] = 0
        for r in range(r0, r1 + 1):
            if r > r0:
                same = True
                for x in range(a0, a1 + 1):
                    if f_sil[r, x] != f_sil[r - 1, x]:
                        same = False
                        break
                if same:
                    for x in range(lo, hi):
                        if g_sil[r, x] != g_sil[r - 1, x]:
                            same = False
                            break
                if same:
                    for k in range(ns):
                        cost[k] += row_cost[k]
                    continue
            for x in range(wi):
                xc = x0 + x
                v = 1 if (xc >= 0 and xc < Wd and g_sil[r, xc] != 0) else 0
                pre[x + 1] = pre[x] + v
            nr = 0
            nt = 0
            inside = False
            for x in range(wt):
                if f_sil[r, a0 + x] != 0:
                    nt += 1
                    if not inside:
                        starts[nr] = x
                        inside = True
                else:
                    if inside:
                        ends[nr] = x
                        nr += 1
                        inside = False
            if inside:
                ends[nr] = wt
                nr += 1
            for k in range(ns):
                row_cost[k] = nt + pre[k + wt] - pre[k]
            for u in range(nr):
                e, b = ends[u], starts[u]
                for k in range(ns):
                    row_cost[k] -= 2 * (pre[k + e] - pre[k + b])
            for k in range(ns):
                cost[k] += row_cost[k]
        best = cost[0]
        for k in range(1, ns):
            if cost[k] < best:
                best = cost[k]
        kb = -1
        for k in range(ns):
            if cost[k] == best and (kb < 0 or abs(k - smax) < abs(kb - smax)):
                kb = k
        if kb != smax and cost[2 * smax - kb] == best:
            kb = smax                            # +s and −s tie: no side preferred, no shift
        out[q] = smax - kb
    return out


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _depth_rows_kernel(line_o, vx_o, row_o, col_o, alpha, hops, sx):
    """:meth:`Identifier._depth_rows` from the frame's pixels in (row, column) order (their
    line, vx, row, column), and for the motion vote: ``row_start`` (the first identified pixel
    of each row; row y's are row_start[y]:row_start[y + 1]) and the largest column (at least 0)."""
    m = len(line_o)
    n = 0
    rr = np.empty(m, row_o.dtype)
    cc = np.empty(m, col_o.dtype)
    zz = np.empty(m)
    hh = np.empty(m, hops.dtype)
    c_max = 0.0
    for q in range(m):
        a = alpha[line_o[q]]
        if not np.isfinite(a):
            continue
        z = sx / (vx_o[q] + a)
        if np.isfinite(z) and z > 0:
            rr[n] = row_o[q]
            cc[n] = col_o[q]
            zz[n] = z
            hh[n] = hops[line_o[q]]
            if cc[n] > c_max:
                c_max = cc[n]
            n += 1
    rr, cc, zz, hh = rr[:n], cc[:n], zz[:n], hh[:n]
    n_rows = rr[n - 1] + 2 if n else 1
    row_start = np.empty(n_rows, np.int64)
    j = 0
    for y in range(n_rows):
        while j < n and rr[j] < y:
            j += 1
        row_start[y] = j
    return rr, cc, zz, hh, row_start, c_max


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _motion_span(lines, l_start, p_col, sh, off, c_max, max_gap):
    """The key span :meth:`Identifier._depth_at` uses for the shifted columns (p_col − sh) − off
    of the candidate ``lines``."""
    qmax = 0.0                                   # the shifted columns' max(initial=0.0)
    for l in lines:
        for i in range(l_start[l], l_start[l + 1]):
            x = p_col[i] - sh[l] - off
            if x > qmax:
                qmax = x
    top = qmax if qmax > c_max else c_max        # Python's max(c_max, cols_max)
    return top + 2.0 * max_gap + 10.0


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _motion_vote1(l, shift, extra, span, l_start, p_row, p_col, p_vx, l_pol, r, c, z, h, row_start,
                  max_gap, pa_pos, pa_neg, sx, step_pos, step_neg, tol_k, cnt):
    """Line ``l``'s vote at column shift ``shift`` + ``extra`` (see :func:`_motion_vote_kernel`;
    the column is (p_col − shift) − extra, as the NumPy code rounds it): the plane
    with most hits (ties: the lower index; −1 without hits), its hits, the pixels with the
    neighbour's depth, the largest hops of the hits' reference pixels. ``cnt`` is zero on entry
    and left zero."""
    n_rows = len(row_start) - 1
    n_pos = len(pa_pos)
    pos = l_pol[l] > 0
    pa = pa_pos if pos else pa_neg
    off = 0 if pos else n_pos
    step = step_pos if pos else step_neg
    npa = len(pa)
    abs_sx = np.abs(sx)
    cover = 0
    nhit = 0
    hmax = 0
    for i in range(l_start[l], l_start[l + 1]):
        row = p_row[i]
        if row < 0 or row >= n_rows:
            continue
        col = p_col[i] - shift - extra
        key = row * span + col
        lo, hi = row_start[row], row_start[row + 1]
        e = hi
        while lo < hi:                       # the first key >= key in the row
            mid = (lo + hi) >> 1
            if r[mid] * span + c[mid] < key:
                lo = mid + 1
            else:
                hi = mid
        if lo <= row_start[row] or lo >= e:
            continue
        j0, j1 = lo - 1, lo
        dc = c[j1] - c[j0]
        if not dc <= max_gap:
            continue
        t = (col - c[j0]) / max(dc, 1e-9)
        zr = z[j0] + t * (z[j1] - z[j0])
        if not np.isfinite(zr):
            continue
        cover += 1
        if npa == 0:
            continue
        a_ref = sx / zr - p_vx[i]
        jj = min(max(_search_left(pa, a_ref), 1), max(npa - 1, 1))
        jj0 = min(max(jj - 1, 0), npa - 1)
        pick = jj0
        if npa > 1 and not np.abs(pa[jj0] - a_ref) <= np.abs(pa[jj] - a_ref):
            pick = min(jj, npa - 1)
        zk = sx / (p_vx[i] + pa[pick])
        tol = tol_k * zr * zr * step / abs_sx
        if np.abs(zk - zr) < tol:
            cnt[pick + off] += 1
            nhit += 1
            hr = max(h[j0], h[j1])
            if hr > hmax:
                hmax = hr
    if nhit == 0:
        return -1, 0, cover, hmax, False
    best, bc = -1, 0
    tie = False
    for k in range(off, off + npa):          # the most hits, ties to the lower index
        if cnt[k] > bc:
            best, bc = k, cnt[k]
            tie = False
        elif cnt[k] == bc and bc > 0:
            tie = True
        cnt[k] = 0
    return best, bc, cover, hmax, tie


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _motion_vote_kernel(lines, l_start, p_row, p_col, p_vx, l_pol, l_n, sh, r, c, z, h,
                        row_start, c_max, max_gap, pa_pos, pa_neg, sx, step_pos, step_neg, tol_k,
                        min_fit, min_cover, verdict, hop, offs, min_rows, ambiguity):
    """One neighbour's vote of :meth:`Identifier._motion` for the candidate ``lines``: each
    pixel's depth interpolated in the neighbour's rows (r, c, z, h, row_start, c_max:
    :meth:`_depth_rows`) after the line's shift ``sh``, the nearest trusted plane of the line's
    polarity, the hits within the tolerance; the plane with most hits (ties: the lower index,
    positive planes first) if it passes the fit and cover tests updates ``verdict`` and ``hop``
    in place. A line that does not pass, of at least ``min_rows`` rows, is voted on again at
    the shifts sh + ``offs`` (``motion_search_px``): the first shift of most hits that passes
    wins unless another shift's best plane (the silhouette's included) has at least
    ``ambiguity`` times its hits. The same operations as the NumPy code, pixel by pixel; the
    search for the pixel's key r·span + c runs in its row only, which finds the same pair of
    pixels of the row (keys rise with the row, then the column), and none where the NumPy code
    finds none in the row."""
    cnt = np.zeros(len(pa_pos) + len(pa_neg), np.int64)
    span0 = _motion_span(lines, l_start, p_col, sh, 0, c_max, max_gap)
    n_off = len(offs)
    spans = np.empty(n_off)
    for j in range(n_off):
        spans[j] = _motion_span(lines, l_start, p_col, sh, offs[j], c_max, max_gap)
    ob = np.empty(n_off + 1, np.int64)
    oc = np.empty(n_off + 1, np.int64)
    ov = np.empty(n_off + 1, np.int64)
    oh = np.zeros(n_off + 1, np.int64)
    ot = np.zeros(n_off + 1, np.bool_)
    for l in lines:
        nl = float(l_n[l])
        need = max(3.0, min_cover * nl)
        best, bc, cover, hmax, tie = _motion_vote1(l, sh[l], 0, span0, l_start, p_row, p_col, p_vx,
                                              l_pol, r, c, z, h, row_start, max_gap, pa_pos,
                                              pa_neg, sx, step_pos, step_neg, tol_k, cnt)
        if best >= 0 and bc > min_fit * nl and cover >= need:
            prev = verdict[l]
            verdict[l] = best if (prev == -1 or prev == best) else -2
            if hmax + 1 > hop[l]:
                hop[l] = hmax + 1
            continue
        if n_off == 0 or l_n[l] < min_rows:
            continue
        ob[0], oc[0], ov[0], ot[0] = best, bc, cover, tie
        sb, sc, shm = -1, 0, 0
        for j in range(n_off):
            b2, c2, v2, h2, t2 = _motion_vote1(l, sh[l], offs[j], spans[j], l_start, p_row, p_col, p_vx, l_pol, r, c, z,
                                           h, row_start, max_gap, pa_pos, pa_neg, sx, step_pos,
                                           step_neg, tol_k, cnt)
            ob[j + 1], oc[j + 1], ov[j + 1], oh[j + 1], ot[j + 1] = b2, c2, v2, h2, t2
            if b2 >= 0 and c2 > min_fit * nl and v2 >= need and c2 > sc:
                sb, sc, shm = b2, c2, h2
        if sb < 0:
            continue
        for j in range(1, n_off + 1):            # ties on the winner's plane: their largest hops
            if ob[j] == sb and oc[j] == sc and ov[j] >= need and oh[j] > shm:
                shm = oh[j]
        rival = 0
        for j in range(n_off + 1):
            if ob[j] >= 0 and ov[j] >= need and (ob[j] != sb or ot[j]) and oc[j] > rival:
                rival = oc[j]
        if rival < ambiguity * sc:
            prev = verdict[l]
            verdict[l] = sb if (prev == -1 or prev == sb) else -2
            if shm + 1 > hop[l]:
                hop[l] = shm + 1


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _agrees_kernel(check, lines, alpha, lim):
    """:meth:`Identifier._hline_agrees` of α (K,) for ``lines`` (K,), with lim = hline_check_tol
    · the step guess (finite)."""
    ok = np.empty(len(lines), np.bool_)
    for k in range(len(lines)):
        ok[k] = _agrees1(check, lines[k], alpha[k], lim)
    return ok
