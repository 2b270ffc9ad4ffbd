"""Assignment of robots to formation slots (section 4, eqs. (4.2)-(4.3); docs/theory.md §8.2).

* ``nearest``: the chapter's rule (4.3), each robot takes its nearest slot. It can give two robots the same
  slot (erratum E10); the duplicates are reported.
* ``hungarian`` (default): one robot per slot with the least total distance (``linear_sum_assignment``).
* ``bottleneck``: one robot per slot with the least largest distance, which bounds the time to establish
  the formation; among those, the least total distance.
* ``given``: robot r takes slot r, as a high-level planner may prescribe (used to stage a head-on pair).

Up to :data:`EXACT_MAX` robots every rule works on the dense ``m x m`` distance matrix and is exact. Above
it no dense matrix is formed (10,000 robots would need 800 MB and the exact least-total assignment many
minutes):

* ``hungarian`` seeds a bijection greedily (the shortest of each robot's and each slot's
  :data:`K_NEAREST` nearest pairs first, the rest again, then exactly or along a Hilbert curve), then
  improves it by local search: the robots are cut into tiles of about :data:`GROUP_SIZE`, by their
  position and by their slot's in turn, and each tile's slots are re-assigned exactly among its robots.
  The total never grows; the answer is a bijection but not always the optimum (``Assignment.exact`` is
  False). Its gap to the exact total is measured in ``benchmarks/bench_assignment.py``.
* ``bottleneck`` starts from that assignment and re-solves, tile by tile, the tiles that hold the longest
  pair with the dense bottleneck rule (and the others with the least-total rule under that length), until
  the longest pair stops shrinking; ``exact`` is False.
* ``nearest`` uses a k-d tree; among slots at exactly the same distance it may pick another one than the
  dense rule.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree

from formationlab._typing import FloatArray, IntArray

__all__ = ["ASSIGNMENTS", "EXACT_MAX", "Assignment", "assign"]

AssignmentRule = Literal["nearest", "hungarian", "bottleneck", "given"]
ASSIGNMENTS: tuple[str, ...] = ("nearest", "hungarian", "bottleneck", "given")

#: Largest number of robots assigned on the dense distance matrix (exactly). Every built-in scenario has
#: far fewer, so their assignments do not depend on the sparse path.
EXACT_MAX = 1000
#: Neighbours per robot and per slot in the sparse candidate pairs.
K_NEAREST = 8
#: Robots per tile of the local search.
GROUP_SIZE = 128
#: Most rounds of the local search.
MAX_ROUNDS = 6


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
    exact : bool
        The assignment is optimal for its rule. False for ``hungarian`` and ``bottleneck`` above
        :data:`EXACT_MAX` robots (local search, see the module notes).
    """

    slot: NDArray[np.int64]
    distance: NDArray[np.float64]
    duplicates: list[tuple[int, list[int]]]
    rule: str
    exact: bool = True

    @property
    def total(self) -> float:
        """Sum of the robot-to-slot distances."""
        return float(self.distance.sum())

    @property
    def bottleneck(self) -> float:
        """Largest robot-to-slot distance."""
        return float(self.distance.max())


def _points(robots: ArrayLike, slots: ArrayLike) -> tuple[FloatArray, FloatArray]:
    p = np.asarray(robots, dtype=float)[:, :2]
    s = np.asarray(slots, dtype=float)[:, :2]
    if p.shape[0] != s.shape[0]:
        raise ValueError(f"{p.shape[0]} robots and {s.shape[0]} slots: one slot per robot is needed")
    return p, s


def _distances(p: FloatArray, s: FloatArray) -> FloatArray:
    d = p[:, None, :] - s[None, :, :]
    return np.asarray(np.hypot(d[..., 0], d[..., 1]), dtype=float)


def assign(
    robots: ArrayLike, slots: ArrayLike, rule: str = "hungarian", *, exact_max: int = EXACT_MAX
) -> Assignment:
    """Assign robots ``(m, 2|3)`` to slots ``(m, 2)`` with one of :data:`ASSIGNMENTS`.

    Parameters
    ----------
    robots, slots : array_like
    rule : str
    exact_max : int
        Up to this many robots the dense exact rule is used; above it the local search (module notes).

    Raises
    ------
    ValueError
        Unknown rule, or different numbers of robots and slots.
    """
    if rule not in ASSIGNMENTS:
        raise ValueError(f"assignment {rule!r}: allowed {', '.join(ASSIGNMENTS)}")
    p, s = _points(robots, slots)
    m = p.shape[0]
    exact = True
    if m > exact_max and rule != "given":
        if rule == "nearest":
            slot = np.asarray(cKDTree(s).query(p, k=1)[1], dtype=np.int64)
        elif rule == "hungarian":
            slot, exact = _sparse_least_total(p, s), False
        else:
            slot, exact = _sparse_bottleneck(p, s), False
        dist = np.hypot(*(p - s[slot]).T)
    else:
        dist_all = _distances(p, s)
        slot = _dense(dist_all, rule)
        dist = dist_all[np.arange(m), slot]
    counts = np.bincount(slot, minlength=m)
    dup = [(int(f), [int(r) for r in np.flatnonzero(slot == f)]) for f in np.flatnonzero(counts > 1)]
    return Assignment(
        slot=slot, distance=np.asarray(dist, dtype=float), duplicates=dup, rule=rule, exact=exact
    )


def _dense(dist: FloatArray, rule: str) -> IntArray:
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
    return np.asarray(slot, dtype=np.int64)


# --- local search above EXACT_MAX ------------------------------------------------------------------


def _hilbert_rank(pts: FloatArray, order: int = 16) -> IntArray:
    """Order of the points along a Hilbert curve through their bounding box (ties by index)."""
    n = 1 << order
    lo, span = pts.min(axis=0), np.ptp(pts, axis=0)
    span = np.where(span > 0, span, 1.0)
    q = np.minimum(((pts - lo) / span * n).astype(np.int64), n - 1)
    x, y = q[:, 0].copy(), q[:, 1].copy()
    d = np.zeros(len(pts), dtype=np.int64)
    s = n >> 1
    while s > 0:
        rx = (x & s) > 0
        ry = (y & s) > 0
        d += s * s * ((3 * rx.astype(np.int64)) ^ ry.astype(np.int64))
        flip = ~ry & rx
        x = np.where(flip, n - 1 - x, x)
        y = np.where(flip, n - 1 - y, y)
        swap = ~ry
        x, y = np.where(swap, y, x), np.where(swap, x, y)
        s >>= 1
    return np.asarray(np.argsort(d, kind="stable"), dtype=np.int64)


def _candidate_pairs(p: FloatArray, s: FloatArray, k: int) -> IntArray:
    """Each robot's ``k`` nearest slots and each slot's ``k`` nearest robots, as ``robot * m + slot``."""
    m = len(p)
    k = min(k, m)
    near_s = cKDTree(s).query(p, k=k)[1].reshape(m, k)
    near_p = cKDTree(p).query(s, k=k)[1].reshape(m, k)
    rows = np.arange(m)[:, None]
    return np.unique(np.concatenate([(rows * m + near_s).ravel(), (near_p * m + rows).ravel()]))


def _greedy(p: FloatArray, s: FloatArray, depth: int = 0) -> IntArray:
    """Seed assignment: the shortest candidate pairs first, then the robots and slots left over again.

    After three levels, or when few are left, the rest are paired exactly (dense) or, when many, by their
    rank along a Hilbert curve (robots far from the slots leave most of them over).
    """
    m = len(p)
    lin = _candidate_pairs(p, s, K_NEAREST)
    r, c = lin // m, lin % m
    order = np.argsort(np.hypot(*(p[r] - s[c]).T), kind="stable")
    slot = np.full(m, -1, dtype=np.int64)
    taken = np.zeros(m, dtype=bool)
    for i, j in zip(r[order].tolist(), c[order].tolist(), strict=True):
        if slot[i] < 0 and not taken[j]:
            slot[i] = j
            taken[j] = True
    free_r, free_s = np.flatnonzero(slot < 0), np.flatnonzero(~taken)
    if len(free_r) == 0:
        return slot
    if len(free_r) <= GROUP_SIZE * 2:
        _, col = linear_sum_assignment(_distances(p[free_r], s[free_s]))
        slot[free_r] = free_s[col]
    elif depth < 2 and len(free_r) < 0.8 * m:
        slot[free_r] = free_s[_greedy(p[free_r], s[free_s], depth + 1)]
    else:
        slot[free_r[_hilbert_rank(p[free_r])]] = free_s[_hilbert_rank(s[free_s])]
    return slot


def _groups(pts: FloatArray, size: int, shift: float) -> list[IntArray]:
    """Indices of ``pts`` in tiles of about ``size``: strips of equal count in x, cut in y.

    ``shift`` (a fraction of a tile) moves the cuts, so that alternate rounds mix across the previous
    tiles' edges.
    """
    m = len(pts)
    n_x = max(1, round(math.sqrt(m / size)))
    by_x = np.roll(np.argsort(pts[:, 0], kind="stable"), -int(shift * m / n_x))
    tiles: list[IntArray] = []
    for strip in np.array_split(by_x, n_x):
        n_y = max(1, round(len(strip) / size))
        by_y = np.roll(strip[np.argsort(pts[strip, 1], kind="stable")], -int(shift * len(strip) / n_y))
        tiles += np.array_split(by_y, n_y)
    return tiles


def _improve(p: FloatArray, s: FloatArray, slot: IntArray, limit: float = math.inf) -> IntArray:
    """Local search: within each tile of robots, their slots are re-assigned exactly (dense Hungarian).

    Tiles are taken by robot position and by assigned-slot position in turn, with shifted cuts; pairs
    longer than ``limit`` are forbidden (the current assignment must have none). The total never grows;
    the search stops when two rounds in a row gain less than a relative 1e-4, or after MAX_ROUNDS.
    """
    slot = slot.copy()
    total = float(np.hypot(*(p - s[slot]).T).sum())
    still = 0
    for rnd in range(MAX_ROUNDS):
        pts = p if rnd % 2 == 0 else s[slot]
        for idx in _groups(pts, GROUP_SIZE, 0.5 * ((rnd // 2) % 2)):
            if len(idx) < 2:
                continue
            mine = slot[idx]
            d = _distances(p[idx], s[mine])
            if math.isfinite(limit):
                d[d > limit] = np.inf
            _, col = linear_sum_assignment(d)
            slot[idx] = mine[col]
        new = float(np.hypot(*(p - s[slot]).T).sum())
        still = still + 1 if new >= total * (1.0 - 1e-4) else 0
        total = new
        if still >= 2:
            break
    return slot


def _sparse_least_total(p: FloatArray, s: FloatArray) -> IntArray:
    return _improve(p, s, _greedy(p, s))


def _sparse_bottleneck(p: FloatArray, s: FloatArray) -> IntArray:
    """Least-total local search, then rounds of tiles re-solved with the largest pair in mind.

    A tile holding a pair as long as the current largest is re-solved with the dense bottleneck rule,
    every other tile with the dense least-total rule under that length (so the largest never grows).
    """
    slot = _sparse_least_total(p, s)
    for rnd in range(MAX_ROUNDS):
        lengths = np.hypot(*(p - s[slot]).T)
        worst = float(lengths.max())
        pts = p if rnd % 2 == 0 else s[slot]
        for idx in _groups(pts, GROUP_SIZE, 0.5 * ((rnd // 2) % 2)):
            mine = slot[idx]
            d = _distances(p[idx], s[mine])
            if lengths[idx].max() >= worst:
                slot[idx] = mine[_dense(d, "bottleneck")]
            else:
                d[d > worst] = np.inf
                slot[idx] = mine[linear_sum_assignment(d)[1]]
        if float(np.hypot(*(p - s[slot]).T).max()) >= worst and rnd >= 1:
            break
    return slot
