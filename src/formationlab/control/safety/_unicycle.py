"""What the velocity-level baselines (ORCA, barrier certificates) share: a unicycle seen as a point ahead.

A unicycle at ``(x, y, theta)`` with command ``(v, omega)`` moves the point ``q = p + l h`` that lies
``l`` ahead of its reference point (``h = (cos theta, sin theta)``, ``h_perp = (-sin theta, cos theta)``)
with velocity ``q_dot = v h + l omega h_perp``: a point that can move in any direction, a single
integrator. A disk of radius ``R + l`` around ``q`` contains the disk of radius ``R`` around ``p``, and
``R`` is the circumscribed radius of the ``length x width`` footprint centred on ``p``. So two points ahead
that stay ``R_i + R_j + 2 l`` apart keep the footprints apart. docs/theory.md §8.6 places both baselines
beside the chapter's freeze.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass

import numpy as np

from formationlab._typing import FloatArray
from formationlab.control.safety.methods import SafetySettings, SafetySettingsError

__all__ = ["SAFETY_EXTRA", "PointAhead", "circumscribed_radius", "missing", "point_ahead"]

#: The install hint of a missing optional dependency.
SAFETY_EXTRA = "pip install 'formationlab[safety]'"


def importable(*modules: str) -> bool:
    """Whether every one of these modules (an optional extra's) can be imported."""
    try:
        for name in modules:
            importlib.import_module(name)
    except ImportError:
        return False
    return True


def missing(method: str, module: str) -> str:
    """One-line message for a ``[safety] method`` whose package is not installed."""
    return f"safety.method = {method!r} needs the optional package {module}: {SAFETY_EXTRA}"


def circumscribed_radius(footprints: FloatArray) -> FloatArray:
    """Radius (N,) of the circle around each ``length x width`` rectangle centred on its pose."""
    foot = np.asarray(footprints, dtype=float)
    return np.asarray(0.5 * np.hypot(foot[:, 0], foot[:, 1]), dtype=float)


@dataclass(frozen=True)
class PointAhead:
    """The command box and the point-ahead map of one group of unicycles.

    Attributes
    ----------
    v_max : float
        Largest forward speed [m/s].
    omega_max : float
        Largest turn rate [rad/s].
    v_rev : float
        Largest reverse speed the filter may command [m/s] (0: never reverse).
    projection : float
        ``l``, how far ahead of the pose the controlled point lies [m].
    """

    v_max: float
    omega_max: float
    v_rev: float = 0.0
    projection: float = 1.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.v_max) and self.v_max > 0):
            raise ValueError(f"v_max = {self.v_max}: a finite speed bound > 0 is required")
        if not (np.isfinite(self.omega_max) and self.omega_max > 0):
            raise ValueError(f"omega_max = {self.omega_max}: a finite turn-rate bound > 0 is required")
        if not (self.v_rev >= 0 and self.projection > 0):
            raise ValueError(f"v_rev = {self.v_rev}, projection = {self.projection}: need v_rev >= 0, l > 0")

    @property
    def lower(self) -> FloatArray:
        """Lower bounds of ``(v, omega)``."""
        return np.array([-self.v_rev, -self.omega_max])

    @property
    def upper(self) -> FloatArray:
        """Upper bounds of ``(v, omega)``."""
        return np.array([self.v_max, self.omega_max])

    @property
    def point_speed(self) -> float:
        """The largest speed of a point ahead within the command box."""
        return float(np.hypot(max(self.v_max, self.v_rev), self.projection * self.omega_max))

    def points(self, poses: FloatArray) -> FloatArray:
        """The points ahead ``q`` (N, 2)."""
        c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
        return np.stack([poses[:, 0] + self.projection * c, poses[:, 1] + self.projection * s], axis=1)

    def maps(self, poses: FloatArray) -> FloatArray:
        """``M`` (N, 2, 2) with ``q_dot = M @ (v, omega)``."""
        c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
        ell = self.projection
        return np.stack([np.stack([c, -ell * s], axis=1), np.stack([s, ell * c], axis=1)], axis=1)

    def to_point(self, poses: FloatArray, commands: FloatArray) -> FloatArray:
        """Velocities (N, 2) of the points ahead under commands ``(v, omega)`` (N, 2)."""
        return np.asarray(np.einsum("nij,nj->ni", self.maps(poses), commands), dtype=float)

    def to_command(self, poses: FloatArray, velocity: FloatArray) -> FloatArray:
        """The commands (N, 2) that give the points these velocities, clipped to the box."""
        c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
        v = velocity[:, 0] * c + velocity[:, 1] * s
        omega = (-velocity[:, 0] * s + velocity[:, 1] * c) / self.projection
        return np.clip(np.stack([v, omega], axis=1), self.lower, self.upper)

    def grid(self, k: int = 9) -> FloatArray:
        """``k x k`` commands spread over the box (k*k, 2), in a fixed order."""
        v = np.unique(np.linspace(-self.v_rev, self.v_max, k))
        w = np.linspace(-self.omega_max, self.omega_max, k)
        vv, ww = np.meshgrid(v, w, indexing="ij")
        return np.stack([vv.ravel(), ww.ravel()], axis=1)


def point_ahead(settings: SafetySettings) -> tuple[PointAhead, float]:
    """The command box and the margin [m] of a baseline (ORCA, barrier certificates) built from settings.

    Defaults of the optional fields: the point ahead at a third of the vehicle length, a margin of a tenth
    of it. :class:`SafetySettingsError` for car-like steering or unbounded commands.
    """
    m = settings.method
    if not settings.turn_rate:
        raise SafetySettingsError(f'safety.method = {m!r} supports steering = "turn-rate" only')
    if not (np.isfinite(settings.v_max) and np.isfinite(settings.omega_max)):
        raise SafetySettingsError(f"safety.method = {m!r} needs finite bounds v_max and omega_max")
    opt, length = settings.options, settings.vehicle_length
    box = PointAhead(settings.v_max, settings.omega_max, settings.v_rev, opt.get("projection", length / 3.0))
    return box, opt.get("margin", 0.1 * length)
