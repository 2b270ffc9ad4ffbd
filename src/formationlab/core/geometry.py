"""Planar geometry shared by every module: angle wrapping, rigid offsets, separations.

Conventions (docs/theory.md §0): x right, y up, angles from +x counter-clockwise; a pose is ``(..., 3)``
``[x, y, theta]``; the left normal of heading theta is ``(-sin theta, cos theta)``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from formationlab._typing import FloatArray
from formationlab.core.neighbours import SMALL, nearest_distance

__all__ = ["min_separation", "offset_point", "rectangles_overlap", "wrap_angle"]


def wrap_angle(angle: ArrayLike) -> FloatArray:
    """Map angles to the interval (-pi, pi] (docs/theory.md §0, ``wrap``).

    Parameters
    ----------
    angle : array_like
        Angles in radians, any shape.

    Returns
    -------
    ndarray
        Same shape, wrapped; ``pi`` stays ``pi`` and ``-pi`` becomes ``pi``.
    """
    a = np.asarray(angle, dtype=float)
    out: FloatArray = np.pi - np.mod(np.pi - a, 2.0 * np.pi)
    return out


def offset_point(pose: ArrayLike, forward: ArrayLike, lateral: ArrayLike) -> FloatArray:
    """Point ``forward`` ahead of and ``lateral`` to the left of a pose.

    With ``(H, K)`` on the leader this is the header point (2.4); with ``(L, R)`` on the follower it is
    the virtual point (2.5).

    Parameters
    ----------
    pose : array_like, shape (..., 3)
        Poses ``[x, y, theta]``.
    forward, lateral : array_like, broadcastable to ``pose[..., 0]``
        Offsets along the heading and along the left normal.

    Returns
    -------
    ndarray, shape (..., 2)
    """
    p = np.asarray(pose, dtype=float)
    c, s = np.cos(p[..., 2]), np.sin(p[..., 2])
    f = np.asarray(forward, dtype=float)
    lat = np.asarray(lateral, dtype=float)
    return np.stack([p[..., 0] + f * c - lat * s, p[..., 1] + f * s + lat * c], axis=-1)


def min_separation(positions: ArrayLike, max_pairs: int = 4_000_000) -> float:
    """Smallest centre-to-centre distance between any two robots over a whole run.

    Parameters
    ----------
    positions : array_like, shape (T, N, 2) or (T, N, 3)
        Positions (a pose's heading is ignored).
    max_pairs : int
        Memory bound of the small-group path: all pairs of several samples at once, at most this many
        pair distances. From :data:`~formationlab.core.neighbours.SMALL` robots on, each sample's nearest
        pairs come from a k-d tree (:func:`~formationlab.core.neighbours.nearest_distance`), O(N) memory.

    Returns
    -------
    float
        ``inf`` when there are fewer than two robots. Either way the distance is ``hypot`` of the
        difference of the two positions, the same value for the same pair.
    """
    p = np.asarray(positions, dtype=float)[..., :2]
    n = p.shape[1]
    if n < 2:
        return float("inf")
    if n >= SMALL:
        return float(min(nearest_distance(frame) for frame in p))
    iu = np.triu_indices(n, k=1)
    chunk = max(1, max_pairs // (n * n))
    best = np.inf
    for start in range(0, p.shape[0], chunk):
        block = p[start : start + chunk]
        diff = block[:, :, None, :] - block[:, None, :, :]
        dist = np.hypot(diff[..., 0], diff[..., 1])[:, iu[0], iu[1]]
        best = min(best, float(dist.min()))
    return best


def rectangles_overlap(
    a: ArrayLike,
    b: ArrayLike,
    length: ArrayLike,
    width: ArrayLike,
    length_b: ArrayLike | None = None,
    width_b: ArrayLike | None = None,
) -> NDArray[np.bool_]:
    """Whether oriented rectangles centred on poses ``a`` and ``b`` overlap (separating-axis test).

    Parameters
    ----------
    a, b : array_like, shape (..., 3)
        Poses; each rectangle is ``length`` along its heading and ``width`` across, centred on the pose.
    length, width : float or array_like broadcast to ``a[..., 0]``
        Vehicle footprint [m] (3 m x 2 m in the chapter's section 5.3).
    length_b, width_b : float or array_like, optional
        The footprints of ``b`` when they differ from those of ``a``.

    Returns
    -------
    ndarray of bool, shape (...)
        True where the interiors intersect (touching edges do not count).
    """
    pa = np.asarray(a, dtype=float)
    pb = np.asarray(b, dtype=float)
    h1, h2 = 0.5 * np.asarray(length, dtype=float), 0.5 * np.asarray(width, dtype=float)
    g1 = h1 if length_b is None else 0.5 * np.asarray(length_b, dtype=float)
    g2 = h2 if width_b is None else 0.5 * np.asarray(width_b, dtype=float)
    axes = []
    for p in (pa, pb):
        c, s = np.cos(p[..., 2]), np.sin(p[..., 2])
        axes += [np.stack([c, s], axis=-1), np.stack([-s, c], axis=-1)]
    ua, va, ub, vb = axes
    d = pb[..., :2] - pa[..., :2]
    overlap = np.ones(np.broadcast_shapes(pa.shape[:-1], pb.shape[:-1]), dtype=bool)
    for n in axes:
        ra = h1 * np.abs((ua * n).sum(-1)) + h2 * np.abs((va * n).sum(-1))
        rb = g1 * np.abs((ub * n).sum(-1)) + g2 * np.abs((vb * n).sum(-1))
        overlap &= np.abs((d * n).sum(-1)) < ra + rb
    return overlap
