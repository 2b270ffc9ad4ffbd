"""Footprints and obstacles as polygons and circles, and the distances between them.

A vehicle's footprint is the rectangle ``length`` along its heading by ``width`` across, centred on its
pose. Obstacles are circles or polygons (a rectangle is a polygon). The distances here are exact
Euclidean distances between closed sets, 0 when they touch or overlap; the safety guard
(:mod:`formationlab.control.safety.guard`) builds its proof on them (docs/theory.md §12).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from formationlab._typing import BoolArray, FloatArray

__all__ = [
    "Circle",
    "Obstacle",
    "Polygon",
    "footprint_corners",
    "obstacle_distance",
    "obstacle_from_dict",
    "point_polygon_distance",
    "polygon_distance",
    "rectangle",
    "site_clearance",
]


@dataclass(frozen=True)
class Circle:
    """A disc obstacle: centre ``(x, y)`` [m] and ``radius`` [m]."""

    x: float
    y: float
    radius: float

    def as_dict(self) -> dict[str, object]:
        """The obstacle as it is written to a run (``events.json``/``summary.json`` style)."""
        return {"shape": "circle", "center": [self.x, self.y], "radius": self.radius}


@dataclass(frozen=True)
class Polygon:
    """A polygon obstacle: ``vertices`` (k, 2) in order (either sense), simple (edges do not cross)."""

    vertices: FloatArray

    def as_dict(self) -> dict[str, object]:
        """The obstacle as it is written to a run."""
        return {"shape": "polygon", "vertices": np.asarray(self.vertices, dtype=float).tolist()}


Obstacle = Circle | Polygon


def obstacle_from_dict(data: dict[str, Any]) -> Obstacle:
    """The obstacle of its stored form (:meth:`Circle.as_dict`, :meth:`Polygon.as_dict`)."""
    if data.get("shape") == "circle":
        x, y = data["center"]
        return Circle(float(x), float(y), float(data["radius"]))
    return Polygon(np.asarray(data["vertices"], dtype=float))


def rectangle(x: float, y: float, length: float, width: float, heading: float = 0.0) -> Polygon:
    """The rectangle ``length`` along ``heading`` by ``width`` across, centred on ``(x, y)``, as a Polygon."""
    return Polygon(footprint_corners(np.array([x, y, heading]), np.array([length, width])))


def footprint_corners(poses: ArrayLike, dims: ArrayLike) -> FloatArray:
    """Corners ``(..., 4, 2)`` of the footprints of poses ``(..., 3)`` with ``dims`` ``(..., 2)``.

    The corners go counter-clockwise from the front left: front left, rear left, rear right, front right.
    """
    p = np.asarray(poses, dtype=float)
    d = np.asarray(dims, dtype=float)
    hl, hw = 0.5 * d[..., 0], 0.5 * d[..., 1]
    c, s = np.cos(p[..., 2]), np.sin(p[..., 2])
    fx, fy = hl * c, hl * s  # half length along the heading
    lx, ly = -hw * s, hw * c  # half width along the left normal
    x, y = p[..., 0], p[..., 1]
    out = np.stack(
        [
            np.stack([x + fx + lx, y + fy + ly], axis=-1),
            np.stack([x - fx + lx, y - fy + ly], axis=-1),
            np.stack([x - fx - lx, y - fy - ly], axis=-1),
            np.stack([x + fx - lx, y + fy - ly], axis=-1),
        ],
        axis=-2,
    )
    return out


def _point_segment(p: FloatArray, a: FloatArray, b: FloatArray) -> FloatArray:
    """Distance of points ``p`` to segments ``a``-``b`` (all ``(..., 2)``, broadcast)."""
    ab = b - a
    ap = p - a
    den = (ab * ab).sum(-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        u = np.where(den > 0, (ap * ab).sum(-1) / np.where(den > 0, den, 1.0), 0.0)
    u = np.clip(u, 0.0, 1.0)
    q = a + u[..., None] * ab
    dist: FloatArray = np.hypot(p[..., 0] - q[..., 0], p[..., 1] - q[..., 1])
    return dist


def _cross(o: FloatArray, a: FloatArray, b: FloatArray) -> FloatArray:
    out: FloatArray = (a[..., 0] - o[..., 0]) * (b[..., 1] - o[..., 1]) - (a[..., 1] - o[..., 1]) * (
        b[..., 0] - o[..., 0]
    )
    return out


def _segments_cross(a: FloatArray, b: FloatArray, c: FloatArray, d: FloatArray) -> BoolArray:
    """Whether segments ``a``-``b`` and ``c``-``d`` meet (touching counts), broadcast over ``(..., 2)``."""
    d1, d2 = _cross(c, d, a), _cross(c, d, b)
    d3, d4 = _cross(a, b, c), _cross(a, b, d)
    proper = ((d1 > 0) & (d2 < 0) | (d1 < 0) & (d2 > 0)) & ((d3 > 0) & (d4 < 0) | (d3 < 0) & (d4 > 0))
    # collinear or touching cases are caught by the point-segment distances being 0
    out: BoolArray = proper
    return out


def _inside(points: FloatArray, poly: FloatArray) -> BoolArray:
    """Whether ``points`` (..., 2) lie inside polygons ``poly`` (..., k, 2) (crossing number)."""
    px, py = points[..., None, 0], points[..., None, 1]
    a = poly
    b = np.roll(poly, -1, axis=-2)
    ay, by = a[..., 1], b[..., 1]
    straddle = (ay > py) != (by > py)
    with np.errstate(invalid="ignore", divide="ignore"):
        xcross = a[..., 0] + (py - ay) * (b[..., 0] - a[..., 0]) / np.where(by != ay, by - ay, 1.0)
    hits = straddle & (px < xcross)
    out: BoolArray = hits.sum(-1) % 2 == 1
    return out


def polygon_distance(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Euclidean distance between polygons ``a`` (..., k, 2) and ``b`` (..., l, 2); 0 where they meet.

    Exact for simple polygons, convex or not: the distance between two disjoint polygons is attained
    between a vertex of one and an edge of the other, and they meet when edges cross or one contains the
    other.
    """
    pa = np.asarray(a, dtype=float)
    pb = np.asarray(b, dtype=float)
    a0, a1 = pa, np.roll(pa, -1, axis=-2)
    b0, b1 = pb, np.roll(pb, -1, axis=-2)
    # vertices of a against edges of b, and the other way: (..., k, l)
    d_ab = _point_segment(pa[..., :, None, :], b0[..., None, :, :], b1[..., None, :, :])
    d_ba = _point_segment(pb[..., :, None, :], a0[..., None, :, :], a1[..., None, :, :])
    dist = np.minimum(d_ab.min(axis=(-2, -1)), d_ba.min(axis=(-2, -1)))
    cross = _segments_cross(
        a0[..., :, None, :], a1[..., :, None, :], b0[..., None, :, :], b1[..., None, :, :]
    ).any(axis=(-2, -1))
    contain = _inside(pa[..., 0, :], pb) | _inside(pb[..., 0, :], pa)
    out: FloatArray = np.where(cross | contain, 0.0, dist)
    return out


def point_polygon_distance(points: ArrayLike, poly: ArrayLike) -> FloatArray:
    """Distance of ``points`` (..., 2) to polygons ``poly`` (..., k, 2); 0 inside."""
    p = np.asarray(points, dtype=float)
    q = np.asarray(poly, dtype=float)
    d = _point_segment(p[..., None, :], q, np.roll(q, -1, axis=-2)).min(axis=-1)
    out: FloatArray = np.where(_inside(p, q), 0.0, d)
    return out


def obstacle_distance(corners: ArrayLike, obstacle: Obstacle) -> FloatArray:
    """Distance of footprints ``corners`` (..., 4, 2) to one obstacle; 0 where they meet."""
    c = np.asarray(corners, dtype=float)
    if isinstance(obstacle, Circle):
        centre = np.broadcast_to(np.array([obstacle.x, obstacle.y]), (*c.shape[:-2], 2))
        out: FloatArray = np.maximum(point_polygon_distance(centre, c) - obstacle.radius, 0.0)
        return out
    v = np.asarray(obstacle.vertices, dtype=float)
    verts = np.broadcast_to(v, (*c.shape[:-2], *v.shape))
    return polygon_distance(c, verts)


def site_clearance(corners: ArrayLike, site: float) -> FloatArray:
    """Distance of footprints ``corners`` (..., 4, 2) to the outside of the square ``|x|, |y| <= site``.

    Negative when a corner is outside: a convex footprint lies inside a square exactly when its corners
    do, and its distance to each of the four outer half-planes is attained at a corner.
    """
    c = np.asarray(corners, dtype=float)
    out: FloatArray = (site - np.abs(c)).min(axis=(-2, -1))
    return out
