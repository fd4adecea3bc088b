"""The small typed containers that pass between the pipeline's stages.

Stages are pure functions on arrays; these containers only name the arrays and their units so
that a stage's output can be read without opening the stage. Polarity convention throughout
the project: ``+1`` is a dark→bright edge read left to right (positive horizontal gradient),
``-1`` is bright→dark.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

RISING = np.int8(1)
"""Polarity of a dark→bright edge, read left to right."""
FALLING = np.int8(-1)
"""Polarity of a bright→dark edge, read left to right."""


@dataclass(frozen=True)
class HLine:
    """The laser line found in one IR frame.

    Attributes
    ----------
    row_px : ndarray, shape (W,), float64
        Sub-pixel centre row of the line in each image column; NaN where none was found.
    """

    row_px: np.ndarray

    @property
    def found(self) -> np.ndarray:
        """Boolean mask (W,) of the columns where the line was found."""
        return np.isfinite(self.row_px)


@dataclass(frozen=True)
class VLines:
    """The V-line segments of one IR frame, their pixels stored flat and grouped by segment.

    Segment ``s`` owns pixels ``start[s]:start[s + 1]``, one per image row, rows increasing.

    Attributes
    ----------
    row : ndarray, shape (N,), int32
        Image row of each line pixel.
    col_px : ndarray, shape (N,), float64
        Sub-pixel column of the edge in that row.
    start : ndarray, shape (S + 1,), int64
        Offsets of the segments into ``row`` and ``col_px``; ``start[0] == 0``, ``start[-1] == N``.
    polarity : ndarray, shape (S,), int8
        ``+1`` dark→bright, ``-1`` bright→dark, read left to right.
    """

    row: np.ndarray
    col_px: np.ndarray
    start: np.ndarray
    polarity: np.ndarray

    @property
    def n_segments(self) -> int:
        return int(len(self.start) - 1)

    @property
    def length(self) -> np.ndarray:
        """Number of pixels (rows) of each segment, shape (S,)."""
        return np.diff(self.start)

    @property
    def segment_of_pixel(self) -> np.ndarray:
        """Segment index of each pixel, shape (N,), int64."""
        return np.repeat(np.arange(self.n_segments), self.length)

    def segment(self, s: int) -> tuple[np.ndarray, np.ndarray]:
        """(rows, cols) of segment ``s``."""
        a, b = self.start[s], self.start[s + 1]
        return self.row[a:b], self.col_px[a:b]

    @staticmethod
    def empty() -> "VLines":
        return VLines(row=np.zeros(0, np.int32), col_px=np.zeros(0, np.float64),
                      start=np.zeros(1, np.int64), polarity=np.zeros(0, np.int8))


# Identification methods, in the paper's order (Section III.C); stored per segment as int8.
METHOD_NONE = 0
METHOD_INTRA = 1
METHOD_INTER_FORWARD = 2
METHOD_INTER_BACKWARD = 3
METHOD_COUNTING = 4
METHOD_INTER_AGAIN = 5
METHOD_CATALOGUE = 6
METHOD_MOTION = 7
"""Beyond the paper: from the depth of the neighbouring frame, moved with the silhouette
(``IdentifyConfig.motion``)."""
METHOD_NAMES = {
    METHOD_NONE: "none", METHOD_INTRA: "intra", METHOD_INTER_FORWARD: "inter_forward",
    METHOD_INTER_BACKWARD: "inter_backward", METHOD_COUNTING: "counting",
    METHOD_INTER_AGAIN: "inter_again", METHOD_CATALOGUE: "catalogue", METHOD_MOTION: "motion",
}
