"""Neighbour lists: the pairs of points within a distance, in O(N) memory (a k-d tree, never N x N).

Every caller applies its own exact test to the pairs found here (``hypot(...) < radius``, a separating
axis test, ...). The tree's search radius is widened by a relative ``1e-9`` so that the candidates are a
superset of the pairs that pass such a test even when the tree's own distance and ``numpy.hypot`` round
differently; the caller's test, computed exactly as a dense computation would, then decides. The pairs
come sorted as ``numpy.triu_indices`` lists them (by ``i``, then ``j``), so that a sum or a first match
over them is taken in the order the dense code used.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial import cKDTree

from formationlab._typing import IntArray

__all__ = ["VerletPairs", "candidate_pairs", "nearest_distance", "widen"]

#: Below this many points, all ``n (n - 1) / 2`` pairs are listed directly (faster than a tree).
SMALL = 48


def widen(r: float) -> float:
    """The tree's search radius for an exact test at distance ``r``: a hair larger, never smaller."""
    return float(r) * (1.0 + 1e-9) + 1e-12


def _sorted(i: IntArray, j: IntArray) -> tuple[IntArray, IntArray]:
    order = np.lexsort((j, i))
    return i[order], j[order]


def candidate_pairs(
    points: ArrayLike, radius: float, tree: cKDTree | None = None
) -> tuple[IntArray, IntArray]:
    """Pairs ``i < j`` that may lie within ``radius`` of each other; every pair that does is among them.

    Parameters
    ----------
    points : array_like, shape (n, 2)
    radius : float
        The largest interaction distance [m] of the caller's exact test.
    tree : cKDTree, optional
        A tree already built on ``points``.

    Returns
    -------
    (i, j) : two int64 arrays
        Sorted by ``i``, then ``j``. For fewer than :data:`SMALL` points, all pairs.
    """
    p = np.asarray(points, dtype=float)
    n = p.shape[0]
    if n < 2 or not radius >= 0:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty.copy()
    if n < SMALL and tree is None:
        a, b = np.triu_indices(n, k=1)
        return a.astype(np.int64), b.astype(np.int64)
    t = cKDTree(p) if tree is None else tree
    pairs = t.query_pairs(r=widen(radius), output_type="ndarray").astype(np.int64)
    lo = np.minimum(pairs[:, 0], pairs[:, 1])
    hi = np.maximum(pairs[:, 0], pairs[:, 1])
    return _sorted(lo, hi)


def nearest_distance(points: ArrayLike) -> float:
    """Smallest ``hypot(p_i - p_j)`` over the pairs ``i < j``, bit for bit what the dense pass computes.

    ``inf`` for fewer than two points.
    """
    p = np.asarray(points, dtype=float)[:, :2]
    if p.shape[0] < 2:
        return float("inf")
    if p.shape[0] < SMALL:
        i, j = np.triu_indices(p.shape[0], k=1)
    else:
        tree = cKDTree(p)
        near = float(tree.query(p, k=2)[0][:, 1].min())  # the tree's own distance: within an ulp
        i, j = candidate_pairs(p, near, tree)
    d = p[i] - p[j]
    return float(np.hypot(d[:, 0], d[:, 1]).min())


class VerletPairs:
    """Candidate pairs for a sequence of frames, from one list that is rebuilt only when points moved far.

    The list holds the pairs within ``radius + skin`` of the frame it was built on
    (:func:`candidate_pairs`). While no point has moved ``skin / 2`` from where it was then, no two points
    have come closer by ``skin``, so every pair within ``radius`` of the current frame is in the list: a
    superset of what :func:`candidate_pairs` gives at ``radius``, in the same order, for one tree every few
    frames instead of one a frame (the Verlet list of molecular dynamics).

    Parameters
    ----------
    radius : float
        The largest interaction distance [m] of the caller's exact test, ``>= 0``.
    skin : float
        Extra distance [m] listed, ``> 0``: larger lists, fewer rebuilds.
    """

    def __init__(self, radius: float, skin: float) -> None:
        if not (radius >= 0 and skin > 0):
            raise ValueError(f"radius = {radius}, skin = {skin}: radius >= 0 and skin > 0 are required")
        self.radius = float(radius)
        self.skin = float(skin)
        self._ref: np.ndarray | None = None
        empty = np.zeros(0, dtype=np.int64)
        self._pairs: tuple[IntArray, IntArray] = (empty, empty.copy())
        self.rebuilds = 0

    def pairs(self, points: ArrayLike) -> tuple[IntArray, IntArray]:
        """Pairs ``i < j``, sorted by ``i`` then ``j``, among which is every pair within ``radius`` now."""
        p = np.asarray(points, dtype=float)[:, :2]
        ref = self._ref
        if ref is not None and ref.shape == p.shape:
            moved = np.hypot(p[:, 0] - ref[:, 0], p[:, 1] - ref[:, 1])
            # a hair under half the skin, far above the rounding of the distances compared later
            if moved.size == 0 or float(moved.max()) < 0.5 * self.skin * (1.0 - 1e-9):
                return self._pairs
        self._ref = p.copy()
        self._pairs = candidate_pairs(p, self.radius + self.skin)
        self.rebuilds += 1
        return self._pairs
