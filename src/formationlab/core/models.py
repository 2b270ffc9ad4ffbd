"""Robot model: the unicycle (2.1)-(2.3), its exact step, and command saturation.

A command is ``(..., 2)`` ``[v, omega]``. Everything works on any number of leading batch axes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from formationlab._typing import BoolArray, FloatArray
from formationlab.core.geometry import wrap_angle

__all__ = [
    "Bounds",
    "arc_chord",
    "arc_chord_half",
    "arc_chord_scalar",
    "saturate",
    "unicycle_rates",
    "unicycle_step",
]


def unicycle_rates(poses: ArrayLike, commands: ArrayLike) -> FloatArray:
    """Time derivative of the pose, eq. (2.1): ``[v cos theta, v sin theta, omega]``.

    Parameters
    ----------
    poses : array_like, shape (..., 3)
    commands : array_like, shape (..., 2)

    Returns
    -------
    ndarray, shape (..., 3)
    """
    p = np.asarray(poses, dtype=float)
    u = np.asarray(commands, dtype=float)
    v = u[..., 0]
    return np.stack([v * np.cos(p[..., 2]), v * np.sin(p[..., 2]), u[..., 1]], axis=-1)


def arc_chord(v: ArrayLike, dtheta: ArrayLike, dt: float) -> FloatArray:
    """Length of the chord of the exact arc (2.1) over ``dt``: ``v dt sin(h) / h`` with ``h = dtheta / 2``.

    The one exact-arc formula of formationlab: the plant (:func:`unicycle_step`), the swarm fitness's
    one-step prediction (through :func:`arc_chord_half`) and, as :func:`arc_chord_scalar`, the compiled
    kernel use it.
    """
    return arc_chord_half(np.asarray(v, dtype=float), 0.5 * np.asarray(dtheta, dtype=float), dt)


def arc_chord_half(v: FloatArray, half: FloatArray, dt: float) -> FloatArray:
    """:func:`arc_chord` from the half turn ``h = dtheta / 2`` (arrays; for callers that need ``h`` too).

    ``sin(h) / h`` tends to 1 as ``h -> 0``; a signed ``1e-300`` is added to ``h``, which leaves every
    ``|h| > 1e-284`` unchanged and turns ``h = 0`` into a tiny ``h`` for which ``sin(h) = h`` exactly.
    """
    h = half + np.copysign(1e-300, half)
    out: FloatArray = v * dt * (np.sin(h) / h)
    return out


def arc_chord_scalar(v: float, dtheta: float, dt: float) -> float:
    """:func:`arc_chord` for one robot, the same operations in the same order (for compiled kernels)."""
    h = 0.5 * dtheta
    h = h + math.copysign(1e-300, h)
    return v * dt * (math.sin(h) / h)


def unicycle_step(poses: ArrayLike, commands: ArrayLike, dt: float) -> FloatArray:
    """Integrate (2.1) exactly over ``dt`` with the command held constant (zero-order hold).

    The robot moves along a circular arc; its chord has length ``v dt sinc(omega dt / 2)``
    (:func:`arc_chord`) and points along the mid-step heading ``theta + omega dt / 2``. This chord form
    has no ``1/omega`` and no cancellation, so it is exact and stable for ``omega -> 0`` (straight line)
    as well. The rolling and
    non-slip conditions (2.2)-(2.3) hold along the arc by construction.

    Parameters
    ----------
    poses : array_like, shape (..., 3)
    commands : array_like, shape (..., 2)
    dt : float
        Step length in seconds.

    Returns
    -------
    ndarray, shape (..., 3)
        New poses, headings wrapped to (-pi, pi].
    """
    p = np.asarray(poses, dtype=float)
    u = np.asarray(commands, dtype=float)
    dtheta = u[..., 1] * dt
    chord = arc_chord(u[..., 0], dtheta, dt)
    mid = p[..., 2] + 0.5 * dtheta
    return np.stack(
        [p[..., 0] + chord * np.cos(mid), p[..., 1] + chord * np.sin(mid), wrap_angle(p[..., 2] + dtheta)],
        axis=-1,
    )


@dataclass(frozen=True)
class Bounds:
    """Actuator limits: ``v_min <= v <= v_max`` and ``|omega| <= omega_max``.

    Infinite values mean no limit. ``v_min`` may be negative (reverse driving allowed).
    """

    v_min: float = -np.inf
    v_max: float = np.inf
    omega_max: float = np.inf

    def __post_init__(self) -> None:
        if not self.v_max > 0:
            raise ValueError(f"v_max = {self.v_max} must be > 0")
        if not self.omega_max > 0:
            raise ValueError(f"omega_max = {self.omega_max} must be > 0")
        if not self.v_min < self.v_max:
            raise ValueError(f"v_min = {self.v_min} must be < v_max = {self.v_max}")


def saturate(commands: ArrayLike, bounds: Bounds) -> tuple[FloatArray, BoolArray]:
    """Clip commands to the actuator limits, component by component.

    Parameters
    ----------
    commands : array_like, shape (..., 2)
    bounds : Bounds

    Returns
    -------
    clipped : ndarray, shape (..., 2)
    bit : ndarray of bool, shape (..., 2)
        True where the limit changed the component (``[v, omega]``).
    """
    u = np.asarray(commands, dtype=float)
    v = np.clip(u[..., 0], bounds.v_min, bounds.v_max)
    w = np.clip(u[..., 1], -bounds.omega_max, bounds.omega_max)
    out = np.stack([v, w], axis=-1)
    return out, out != u
