"""Optimal reciprocal collision avoidance as a baseline filter, ``[safety] method = "orca"``.

Each unicycle is a disk around its point ahead (:mod:`formationlab.control.safety._unicycle`). Its
preferred velocity is the one the nominal command gives that point; its current velocity is the point's
mean velocity over the last step (from the poses, so it is what the robot did, whatever filters followed
this one). ORCA (through the ``pyrvo`` binding of RVO2) chooses a new velocity for every point within the
half-planes that the neighbours' velocity obstacles leave over ``time_horizon`` seconds, and the velocity
is mapped back to ``(v, omega)`` in the command box. When the box's clipping leaves the ORCA half-planes,
the command of a fixed ``9 x 9`` grid over the box that violates them least (then: nearest the ORCA
velocity) is taken. A robot whose nominal command already satisfies its half-planes keeps it unchanged.

Not the chapter's method: a baseline to compare the freeze of (4.11)-(4.16) with.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from formationlab._typing import FloatArray
from formationlab.control.protocol import Event
from formationlab.control.safety._unicycle import (
    PointAhead,
    circumscribed_radius,
    importable,
    missing,
    point_ahead,
)
from formationlab.control.safety.protocol import SafetyContext, SafetyOutcome

if TYPE_CHECKING:
    from formationlab.control.safety.methods import SafetySettings

__all__ = ["OrcaFilter", "OrcaParams", "available", "build"]

_TOL = 1e-6


def available() -> bool:
    """Whether the ``pyrvo`` package (the ``[safety]`` extra) can be imported."""
    return importable("pyrvo")


@dataclass(frozen=True)
class OrcaParams:
    """Settings of :class:`OrcaFilter`.

    Attributes
    ----------
    dt : float
        Control step [s] (ORCA's time step).
    box : PointAhead
        Command bounds and the point ahead.
    time_horizon : float
        How far ahead [s] ORCA looks for collisions between robots.
    margin : float
        Extra clearance [m] added to the sum of two robots' radii.
    max_neighbors : int
        How many nearest neighbours each robot takes into account.
    """

    dt: float
    box: PointAhead
    time_horizon: float = 4.0
    margin: float = 0.2
    max_neighbors: int = 10

    def __post_init__(self) -> None:
        if not (self.dt > 0 and self.time_horizon > 0 and self.margin >= 0 and self.max_neighbors >= 1):
            raise ValueError("ORCA needs dt > 0, time_horizon > 0, margin >= 0 and max_neighbors >= 1")


class OrcaFilter:
    """``[safety] method = "orca"``: reciprocal velocity obstacles on the points ahead (module docstring).

    Events: ``orca_adjust`` when ORCA starts changing a robot's command (``data``: the neighbours whose
    half-planes the nominal command violated), ``orca_adjust_end`` when it stops. A robot that ORCA brings
    to ``v = 0`` against a nominal forward command counts as frozen.
    """

    def __init__(self, params: OrcaParams) -> None:
        try:
            import pyrvo
        except ImportError:
            raise ValueError(missing("orca", "pyrvo")) from None
        self._rvo: Any = pyrvo
        self.params = params
        self.reset(0)

    def reset(self, n_robots: int) -> None:
        """A new run: no previous poses, nobody adjusted."""
        self.prev_points: FloatArray | None = None
        self.prev_t = float("nan")
        self.was_adjusted = np.zeros(n_robots, dtype=bool)

    def filter(self, t: float, poses: ArrayLike, nominal: ArrayLike, context: SafetyContext) -> SafetyOutcome:
        """ORCA commands for the step ``[t, t + dt)``; see the class docstring."""
        prm, box = self.params, self.params.box
        p = np.asarray(poses, dtype=float)
        cmd = np.array(nominal, dtype=float)
        m = p.shape[0]
        q = box.points(p)
        prev = self.prev_points
        if prev is not None and prev.shape == q.shape and abs(t - self.prev_t - prm.dt) < 1e-9:
            current = (q - prev) / prm.dt
        else:
            current = np.zeros_like(q)
        self.prev_points, self.prev_t = q, t
        preferred = box.to_point(p, cmd)
        radius = circumscribed_radius(context.footprints) + box.projection + 0.5 * prm.margin
        speed = box.point_speed
        reach = 2.0 * speed * prm.time_horizon + 2.0 * float(radius.max(initial=0.0))

        sim = self._rvo.RVOSimulator()
        sim.set_time_step(prm.dt)
        for i in range(m):
            sim.add_agent(
                (float(q[i, 0]), float(q[i, 1])),
                reach,
                prm.max_neighbors,
                prm.time_horizon,
                prm.time_horizon,
                float(radius[i]),
                speed,
                (float(current[i, 0]), float(current[i, 1])),
            )
            sim.set_agent_pref_velocity(i, (float(preferred[i, 0]), float(preferred[i, 1])))
        sim.do_step()

        adjusted = np.zeros(m, dtype=bool)
        why: dict[int, list[int]] = {}
        grid = box.grid()
        for i in range(m):
            n_lines = sim.get_agent_num_orca_lines(i)
            if n_lines == 0:
                continue
            lines = np.array([sum(sim.get_agent_orca_line(i, k), ()) for k in range(n_lines)], dtype=float)
            if _violation(lines, preferred[i : i + 1])[0] <= _TOL:
                continue  # the nominal command is already ORCA-safe
            u = sim.get_agent_velocity(i)
            u_orca = np.array([[u.x, u.y]], dtype=float)
            first = box.to_command(p[i : i + 1], u_orca)
            if _violation(lines, box.to_point(p[i : i + 1], first))[0] > _TOL:
                # clipping left the half-planes: the grid command that violates them least, then nearest
                cands = np.vstack([first, grid])
                at = np.repeat(p[i : i + 1], cands.shape[0], axis=0)
                vel = box.to_point(at, cands)
                bad = _violation(lines, vel)
                near = np.hypot(*(vel - u_orca).T)
                ok = bad <= bad.min() + _TOL
                first = cands[np.flatnonzero(ok)[np.argmin(near[ok])]][None, :]
            cmd[i] = first[0]
            adjusted[i] = True
            why[i] = [sim.get_agent_agent_neighbor(i, k) for k in range(sim.get_agent_num_agent_neighbors(i))]
        nom = np.asarray(nominal, dtype=float)
        frozen = adjusted & (np.abs(cmd[:, 0]) <= 1e-9) & (nom[:, 0] > 1e-9)
        events: list[Event] = []
        for r in np.flatnonzero(adjusted & ~self.was_adjusted[:m]):
            events.append(Event(t, "orca_adjust", (int(r),), {"neighbours": why[int(r)]}))
        for r in np.flatnonzero(~adjusted & self.was_adjusted[:m]):
            events.append(Event(t, "orca_adjust_end", (int(r),)))
        self.was_adjusted = adjusted
        return SafetyOutcome(
            commands=cmd, frozen=frozen, released=np.zeros(m, dtype=bool), events=tuple(events)
        )


def _violation(lines: FloatArray, velocity: FloatArray) -> FloatArray:
    """Largest distance (k,) by which each velocity (k, 2) lies outside the ORCA half-planes (n, 4).

    A line is ``(direction, point)``; its allowed side is to the left of the direction, as in RVO2.
    """
    d, pt = lines[:, None, :2], lines[:, None, 2:]
    rel = pt - velocity[None, :, :]
    det = d[..., 0] * rel[..., 1] - d[..., 1] * rel[..., 0]
    return np.asarray(det.max(axis=0), dtype=float)


def build(settings: SafetySettings) -> OrcaFilter:
    """``[safety] method = "orca"`` (:mod:`~formationlab.control.safety.methods`).

    The box and margin of :func:`~formationlab.control.safety._unicycle.point_ahead`; ORCA looks
    ``time_horizon`` seconds ahead, 4 unless given.
    """
    box, margin = point_ahead(settings)
    return OrcaFilter(OrcaParams(settings.dt, box, settings.options.get("time_horizon", 4.0), margin))
