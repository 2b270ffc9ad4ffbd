"""Leader paths: piecewise-constant commands ``(duration, v, omega)`` (sections 5.1 and 5.2).

The chapter describes its leader paths only in words; the built-in paths below are the readings of
docs/theory.md §9.1 and §9.2 (v = 1 m/s throughout).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from formationlab._typing import FloatArray

__all__ = ["BUILTIN_PATHS", "Path", "builtin_path"]


@dataclass(frozen=True)
class Path:
    """A leader path as segments of constant command.

    Attributes
    ----------
    segments : ndarray, shape (S, 3)
        Rows ``(duration [s], v [m/s], omega [rad/s])``; durations > 0.
    name : str
    """

    segments: FloatArray
    name: str = "custom"

    def __post_init__(self) -> None:
        seg = np.asarray(self.segments, dtype=float).reshape(-1, 3)
        if seg.shape[0] == 0:
            raise ValueError("a path needs at least one segment")
        if not np.all(np.isfinite(seg)):
            raise ValueError("path segments must be finite")
        if np.any(seg[:, 0] <= 0):
            raise ValueError("every segment duration must be > 0")
        seg.setflags(write=False)
        object.__setattr__(self, "segments", seg)

    @property
    def duration(self) -> float:
        """Total duration in seconds."""
        return float(self.segments[:, 0].sum())

    @property
    def boundaries(self) -> FloatArray:
        """Segment start times followed by the end time, shape (S + 1,)."""
        return np.concatenate([[0.0], np.cumsum(self.segments[:, 0])])

    def mean_command(self, t0: ArrayLike, t1: ArrayLike) -> FloatArray:
        """Average command over ``[t0, t1)``; after the end the last segment continues.

        Holding this average over a step keeps the leader's heading exact at the step ends even when a
        segment boundary falls inside the step.

        Returns
        -------
        ndarray, shape (..., 2)
        """
        a = np.asarray(t0, dtype=float)
        b = np.asarray(t1, dtype=float)
        start = self.boundaries[:-1]
        end = self.boundaries[1:].copy()
        end[-1] = np.inf
        overlap = np.clip(np.minimum(b[..., None], end) - np.maximum(a[..., None], start), 0.0, None)
        width = np.where(b > a, b - a, 1.0)[..., None]
        weights = overlap / width
        return np.stack([weights @ self.segments[:, 1], weights @ self.segments[:, 2]], axis=-1)

    def command_at(self, t: ArrayLike) -> FloatArray:
        """Command in force at time ``t`` (the last segment continues after the end), shape (..., 2)."""
        tt = np.asarray(t, dtype=float)
        idx = np.clip(np.searchsorted(self.boundaries, tt, side="right") - 1, 0, len(self.segments) - 1)
        return self.segments[idx, 1:]


#: The built-in leader paths (docs/theory.md §9.1, §9.2).
BUILTIN_PATHS: dict[str, tuple[str, list[tuple[float, float, float]]]] = {
    # Section 5.1(a): from the centre to the right, a turn upward, then straight to the left.
    # Turns at pi/20 rad/s: inside the existence limit (2.18) of every follower of sl-column-2.
    "5.1a": (
        "right, a 90 deg left turn upward, up, a 90 deg left turn, left (turns at pi/20 rad/s)",
        [
            (20.0, 1.0, 0.0),
            (10.0, 1.0, np.pi / 20),
            (20.0, 1.0, 0.0),
            (10.0, 1.0, np.pi / 20),
            (30.0, 1.0, 0.0),
        ],
    ),
    # Section 5.1(b): the same shape with sharp turns (0.5 rad/s) and a third, moderate turn (pi/40
    # rad/s) on the left of the work space.
    "5.1b": (
        "as 5.1a with sharp turns (0.5 rad/s) and a third, moderate left turn (pi/40 rad/s) on the left",
        [
            (20.0, 1.0, 0.0),
            (np.pi, 1.0, 0.5),
            (20.0, 1.0, 0.0),
            (np.pi, 1.0, 0.5),
            (20.0, 1.0, 0.0),
            (20.0, 1.0, np.pi / 40),
            (20.0, 1.0, 0.0),
        ],
    ),
    # Section 5.2 (docs/theory.md §9.2 table): right, up, a sharp 135 deg corner at the top, down-left, a
    # final turn toward the right-bottom.
    "5.2": (
        "docs/theory.md §9.2: right, +90 deg, up, sharp +135 deg at 0.3 rad/s, down-left, +90 deg, "
        "right-bottom",
        [
            (15.0, 1.0, 0.0),
            (10.0, 1.0, np.pi / 20),
            (20.0, 1.0, 0.0),
            (0.75 * np.pi / 0.3, 1.0, 0.3),
            (75.0 - 15.0 - 10.0 - 20.0 - 0.75 * np.pi / 0.3, 1.0, 0.0),
            (20.0, 1.0, np.pi / 40),
            (45.0, 1.0, 0.0),
        ],
    ),
}


def builtin_path(name: str) -> Path:
    """Return a built-in path of :data:`BUILTIN_PATHS` by name."""
    if name not in BUILTIN_PATHS:
        raise ValueError(f"unknown path {name!r}; allowed: {', '.join(BUILTIN_PATHS)}")
    return Path(segments=np.asarray(BUILTIN_PATHS[name][1], dtype=float), name=name)
