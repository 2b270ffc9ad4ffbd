"""The fitness (4.4)-(4.6) of the section-4 controller, in its two forms.

:func:`cost_function` is the batched numpy form: all robots' candidate commands ``(m, P, 2)`` at once.
:func:`scalar_cost` is the same arithmetic for one candidate, operation by operation, which the numba
kernel (:mod:`formationlab.control.swarm.kernel`) compiles. Both predict the pose one step ahead with
the exact arc of :mod:`formationlab.core.models` and score it against the pseudo target behind the slot
(4.4); the angle (4.5) is wrapped as :func:`formationlab.core.geometry.wrap_angle` wraps. The parity
tests check that the two forms agree.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from formationlab._typing import FloatArray
from formationlab.core.models import arc_chord_half, arc_chord_scalar

__all__ = ["cost_function", "scalar_cost", "step_terms"]


def step_terms(
    poses: FloatArray, target: FloatArray, d_now: FloatArray, k_back: float, k_lat: float
) -> FloatArray:
    """Per-robot terms of a step's fitness, (7, m): pose, slot at ``t_{k+1}``, offsets of (4.4)."""
    terms = np.empty((7, len(d_now)))
    terms[0:3] = poses[:, :3].T
    terms[3:5] = target[:, :2].T
    terms[5] = k_back * d_now  # pseudo target behind the slot (4.4)
    terms[6] = k_lat * d_now
    return terms


def cost_function(
    terms: FloatArray, n_particles: int, dt: float, length: float, weight: float, bicycle: bool
) -> Callable[[FloatArray], FloatArray]:
    """The fitness of one control step as a function of the candidates ``u`` (m, P, 2) = ``(v, gamma)``.

    ``terms`` from :func:`step_terms`. The per-robot terms are spread to (m, P) once, so that the PSO's
    G + 1 evaluations do no broadcasting (which numpy runs several times slower than same-shape
    operations on arrays this small).
    """
    px, py, th0, tx, ty, back, lat = terms[:, :, None].repeat(n_particles, axis=2)
    two_pi = 2.0 * np.pi

    def cost(u: FloatArray) -> FloatArray:
        v, gamma = u[..., 0], u[..., 1]
        dth = (v * np.tan(gamma) / length if bicycle else gamma) * dt
        half = 0.5 * dth
        chord = arc_chord_half(v, half, dt)  # the exact arc of (2.1) over dt
        mid = th0 + half
        dx = tx - (px + chord * np.cos(mid))
        dy = ty - (py + chord * np.sin(mid))
        d = np.hypot(dx, dy)
        dxv = dx - back
        dyv = dy - lat * np.sign(dy)
        # |wrap(.)| of the angle (4.5), wrap as in geometry.wrap_angle
        theta = np.abs(np.pi - np.mod(np.pi - (th0 + dth - np.arctan2(dyv, dxv + length)), two_pi))
        out: FloatArray = d + weight * theta if weight != 1.0 else d + theta
        return out

    return cost


def scalar_cost(
    v: float,
    gamma: float,
    px: float,
    py: float,
    th0: float,
    tx: float,
    ty: float,
    back: float,
    lat: float,
    dt: float,
    length: float,
    weight: float,
    bicycle: bool,
) -> float:
    """:func:`cost_function` for one candidate ``(v, gamma)`` of one robot, the same operations in order."""
    dth = (v * math.tan(gamma) / length if bicycle else gamma) * dt
    chord = arc_chord_scalar(v, dth, dt)
    mid = th0 + 0.5 * dth
    dx = tx - (px + chord * math.cos(mid))
    dy = ty - (py + chord * math.sin(mid))
    dist = math.hypot(dx, dy)
    dxv = dx - back
    sign = 1.0 if dy > 0.0 else (-1.0 if dy < 0.0 else 0.0)
    dyv = dy - lat * sign
    a = math.pi - (th0 + dth - math.atan2(dyv, dxv + length))
    # Python's float modulo, which numpy's mod also follows (fmod, then the divisor's sign)
    theta = abs(math.pi - a % (2.0 * math.pi))
    return dist + weight * theta if weight != 1.0 else dist + theta
