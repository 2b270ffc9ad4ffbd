"""Assignment of robots to formation slots (section 4, eqs. (4.2)-(4.3); docs/theory.md §8.2).

* ``nearest``: the chapter's rule (4.3), each robot takes its nearest slot. It can give two robots the same
  slot (erratum E10); the duplicates are reported.
* ``hungarian`` (default): one robot per slot with the least total distance (``linear_sum_assignment``).
* ``bottleneck``: one robot per slot with the least largest distance, which bounds the time to establish
  the formation; among those, the least total distance.
* ``given``: robot r takes slot r, as a high-level planner may prescribe (used to stage a head-on pair).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import linear_sum_assignment

__all__ = ["ASSIGNMENTS", "Assignment", "assign"]

AssignmentRule = Literal["nearest", "hungarian", "bottleneck", "given"]
ASSIGNMENTS: tuple[str, ...] = ("nearest", "hungarian", "bottleneck", "given")


@dataclass(frozen=True)
class Assignment:
    """Slot of each robot.

    Attributes
    ----------
    slot : ndarray of int, shape (m,)
        ``slot[r]`` is robot r's slot.
    distance : ndarray, shape (m,)
        Robot-to-slot distances.
    duplicates : list of (slot, robots)
        Slots given to more than one robot (only ``nearest`` can produce them).
    rule : str
    """

    slot: NDArray[np.int64]
    distance: NDArray[np.float64]
    duplicates: list[tuple[int, list[int]]]
    rule: str

    @property
    def total(self) -> float:
        """Sum of the robot-to-slot distances."""
        return float(self.distance.sum())

    @property
    def bottleneck(self) -> float:
        """Largest robot-to-slot distance."""
        return float(self.distance.max())


def _distances(robots: ArrayLike, slots: ArrayLike) -> NDArray[np.float64]:
    p = np.asarray(robots, dtype=float)[:, :2]
    s = np.asarray(slots, dtype=float)[:, :2]
    if p.shape[0] != s.shape[0]:
        raise ValueError(f"{p.shape[0]} robots and {s.shape[0]} slots: one slot per robot is needed")
    d = p[:, None, :] - s[None, :, :]
    return np.asarray(np.hypot(d[..., 0], d[..., 1]), dtype=float)


def assign(robots: ArrayLike, slots: ArrayLike, rule: str = "hungarian") -> Assignment:
    """Assign robots ``(m, 2|3)`` to slots ``(m, 2)`` with one of :data:`ASSIGNMENTS`.

    Raises
    ------
    ValueError
        Unknown rule, or different numbers of robots and slots.
    """
    if rule not in ASSIGNMENTS:
        raise ValueError(f"assignment {rule!r}: allowed {', '.join(ASSIGNMENTS)}")
    dist = _distances(robots, slots)
    m = dist.shape[0]
    if rule == "nearest":
        slot = np.argmin(dist, axis=1)  # (4.3) per robot
    elif rule == "given":
        slot = np.arange(m)
    elif rule == "hungarian":
        _, slot = linear_sum_assignment(dist)
    else:
        # The smallest threshold for which a perfect matching using only edges <= threshold exists, found
        # by bisection over the sorted distances; then the least total distance under that threshold.
        values = np.unique(dist)
        lo, hi = 0, len(values) - 1
        while lo < hi:
            mid = (lo + hi) // 2
            big = np.where(dist <= values[mid], 0.0, 1.0)
            rows, cols = linear_sum_assignment(big)
            if big[rows, cols].sum() == 0:
                hi = mid
            else:
                lo = mid + 1
        penalty = dist.max() * m + 1.0
        _, slot = linear_sum_assignment(np.where(dist <= values[lo], dist, penalty))
    slot = np.asarray(slot, dtype=np.int64)
    counts = np.bincount(slot, minlength=m)
    dup = [(int(f), [int(r) for r in np.flatnonzero(slot == f)]) for f in np.flatnonzero(counts > 1)]
    return Assignment(slot=slot, distance=dist[np.arange(m), slot], duplicates=dup, rule=rule)
