"""An independent model of the motion a robot makes: delayed, ramped, rounded, braking to rest.

Written apart from :mod:`formationlab.control.safety.motion` (its own time stepping, its own integration,
its own separating-axis test), so the tests that use it check the guard against another reading of the
model of docs/theory.md §12.4.
"""

from __future__ import annotations

import math

import numpy as np

#: The time step [s] of the independent integration.
STEP = 2e-3


def rounded(u: float, q: float) -> float:
    """``u`` on the grid of step ``q`` (0: unchanged)."""
    return q * round(u / q) if q > 0 else u


def ramp_path(
    pose: np.ndarray,
    targets: list[tuple[float, float, float]],
    accel: tuple[float, float],
    end: float,
    start: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> tuple[np.ndarray, np.ndarray]:
    """Poses (T, 3) and speeds (T, 2) of one robot every :data:`STEP` from time ``start[0]`` until ``end``.

    At ``start = (t0, v0, w0)`` the robot is at ``pose`` with speeds ``v0``, ``w0`` (default: at rest at
    time 0). ``targets``: ``(from time, v, omega)`` in order of time. Each step the speeds move toward the
    target of the moment by at most ``accel * STEP`` and the pose follows the mean speeds (the chord
    along the mid heading).
    """
    t0, v, w = start
    n = max(1, math.ceil((end - t0) / STEP - 1e-9))
    x, y, th = (float(c) for c in pose)
    poses, speeds = [(x, y, th)], [(v, w)]
    j = -1
    for k in range(n):
        t = t0 + k * STEP
        while j + 1 < len(targets) and targets[j + 1][0] <= t + 1e-9:
            j += 1
        tv, tw = (0.0, 0.0) if j < 0 else targets[j][1:]
        dv, dw = accel[0] * STEP, accel[1] * STEP
        v1 = tv if math.isinf(dv) else v + max(-dv, min(dv, tv - v))
        w1 = tw if math.isinf(dw) else w + max(-dw, min(dw, tw - w))
        vm, wm = 0.5 * (v + v1), 0.5 * (w + w1)
        mid = th + 0.5 * wm * STEP
        x, y, th = x + vm * STEP * math.cos(mid), y + vm * STEP * math.sin(mid), th + wm * STEP
        v, w = v1, w1
        poses.append((x, y, th))
        speeds.append((v, w))
    return np.array(poses), np.array(speeds)


def box(pose: np.ndarray, length: float, width: float) -> np.ndarray:
    """Corners (4, 2) of a rectangle ``length`` along the heading, ``width`` across, centred on the pose."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    local = 0.5 * np.array([[length, width], [-length, width], [-length, -width], [length, -width]])
    return pose[:2] + local @ np.array([[c, s], [-s, c]])


def sat_gap(a: np.ndarray, b: np.ndarray) -> float:
    """The largest gap between two convex polygons along their edge normals (positive: apart).

    Positive exactly when they are apart (the separating-axis theorem), never more than their distance.
    """
    best = -np.inf
    for poly in (a, b):
        for e in np.roll(poly, -1, axis=0) - poly:
            n = np.array([-e[1], e[0]]) / np.hypot(*e)
            pa, pb = a @ n, b @ n
            best = max(best, pb.min() - pa.max(), pa.min() - pb.max())
    return float(best)


def boxes(poses: np.ndarray, length: float, width: float) -> np.ndarray:
    """Corners (T, 4, 2) of the rectangle at each of the poses (T, 3)."""
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    local = 0.5 * np.array([[length, width], [-length, width], [-length, -width], [length, -width]])
    x = poses[:, None, 0] + local[None, :, 0] * c[:, None] - local[None, :, 1] * s[:, None]
    y = poses[:, None, 1] + local[None, :, 0] * s[:, None] + local[None, :, 1] * c[:, None]
    return np.stack([x, y], axis=-1)


def sat_gaps(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """:func:`sat_gap` of each pair of polygons (T, 4, 2), (T, 4, 2) at once."""
    edges = np.concatenate([np.roll(a, -1, axis=1) - a, np.roll(b, -1, axis=1) - b], axis=1)  # (T, 8, 2)
    normals = np.stack([-edges[..., 1], edges[..., 0]], axis=-1)
    normals /= np.hypot(normals[..., 0], normals[..., 1])[..., None]
    pa = np.einsum("tkd,tvd->tkv", normals, a)
    pb = np.einsum("tkd,tvd->tkv", normals, b)
    gap = np.maximum(pb.min(axis=2) - pa.max(axis=2), pa.min(axis=2) - pb.max(axis=2))
    out: np.ndarray = gap.max(axis=1)
    return out


def first_contact(
    paths: list[np.ndarray], speeds: list[np.ndarray], dims: np.ndarray, step: float | np.ndarray = STEP
) -> int | None:
    """The first sample at which two robots' rectangles may touch, else None.

    ``step``: the time between samples [s], one for all or one per interval.

    A sample touches when its gap is not positive; an interval between two samples touches when their gaps
    do not prove clearance by the speed bound (each point of a footprint moves at most at
    ``|v| + |omega| rho``, the larger of the interval's ends, so the gap falls at most by the sum of the
    pair's bounds times the step).
    """
    rho = 0.5 * np.hypot(dims[:, 0], dims[:, 1])
    for i in range(len(paths)):
        for j in range(i + 1, len(paths)):
            gap = sat_gaps(boxes(paths[i], *dims[i]), boxes(paths[j], *dims[j]))
            s = np.abs(speeds[i]) @ np.array([1.0, rho[i]]) + np.abs(speeds[j]) @ np.array([1.0, rho[j]])
            bound = np.maximum(s[1:], s[:-1]) * step
            bad = np.flatnonzero((gap[1:] <= 0) | (gap[:-1] + gap[1:] <= bound))
            if bad.size:
                return int(bad[0])
    return None
