"""Unicycle barrier certificates as a baseline filter, ``[safety] method = "cbf"``.

Each unicycle is a single integrator at its point ahead ``q_i``
(:mod:`formationlab.control.safety._unicycle`), ``q_dot_i = M_i u_i`` with ``u_i = (v_i, omega_i)``.
For two robots the barrier is

    h_ij = |q_i - q_j|^2 - D_ij^2,   D_ij = R_i + R_j + 2 l + margin,

with ``R`` the footprints' circumscribed radii, so ``h_ij >= 0`` keeps the footprints apart. The safe
commands are the solution of one quadratic programme per step over all robots that have a neighbour near
enough to matter:

    minimise    sum_i (v_i - v_i^nom)^2 + l^2 (omega_i - omega_i^nom)^2
    subject to  -2 (q_i - q_j) . (M_i u_i - M_j u_j) <= gamma h_ij   for every such pair,
                -v_rev <= v_i <= v_max,  |omega_i| <= omega_max,

solved with ``qpsolvers`` and its ``clarabel`` back end. The objective is the change of each point's
velocity, expressed in the robot's frame. For a single integrator ``h(t + dt) >= h(t) + dt h_dot(t)``
(the neglected term is a square), so with ``gamma dt <= 1`` the constraint keeps ``h >= 0`` from step to
step up to the small error of the point's arc; ``margin`` covers that error. A pair is left out when no
commands in the box can break its constraint. When the programme is infeasible (a pair already inside
``D`` that cannot separate fast enough), the filter falls back: first to the same programme with
``gamma h`` replaced by ``gamma max(h, 0)`` (no pair may get closer; stopping satisfies it), and if the
solver fails even so, every robot of a constrained pair stops. Each fallback is an event.

Not the chapter's method: a baseline to compare the freeze of (4.11)-(4.16) with.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from formationlab._typing import FloatArray, IntArray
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

__all__ = ["CbfFilter", "CbfParams", "available", "build"]

_TOL = 1e-7


def available() -> bool:
    """Whether ``qpsolvers`` and ``clarabel`` (the ``[safety]`` extra) can be imported."""
    return importable("clarabel", "qpsolvers")


@dataclass(frozen=True)
class CbfParams:
    """Settings of :class:`CbfFilter`.

    Attributes
    ----------
    dt : float
        Control step [s].
    box : PointAhead
        Command bounds and the point ahead.
    gamma : float
        Class-K gain of the barrier condition ``h_dot >= -gamma h`` [1/s]; ``gamma dt <= 1``.
    margin : float
        Extra clearance [m] added to ``D_ij``.
    """

    dt: float
    box: PointAhead
    gamma: float = 1.0
    margin: float = 0.2

    def __post_init__(self) -> None:
        if not (self.dt > 0 and self.margin >= 0):
            raise ValueError("the barrier filter needs dt > 0 and margin >= 0")
        if not (self.gamma > 0 and self.gamma * self.dt <= 1.0):
            raise ValueError(f"safety.gamma = {self.gamma}: need 0 < gamma <= 1 / dt = {1.0 / self.dt:g}")


class CbfFilter:
    """``[safety] method = "cbf"``: pairwise barrier certificates on the points ahead (module docstring).

    Events: ``cbf_adjust`` when the programme starts changing a robot's command, ``cbf_adjust_end`` when it
    stops, and ``cbf_fallback`` (``data["stage"]``: ``"relaxed"`` or ``"stop"``) for the robots of the
    constrained pairs when the programme is infeasible. A robot brought to ``v = 0`` against a nominal
    forward command counts as frozen.
    """

    def __init__(self, params: CbfParams) -> None:
        try:
            import clarabel  # noqa: F401
            import qpsolvers
        except ImportError as exc:
            raise ValueError(missing("cbf", exc.name or "qpsolvers")) from None
        self._qp: Any = qpsolvers
        self.params = params
        self.reset(0)

    def reset(self, n_robots: int) -> None:
        """A new run: nobody adjusted."""
        self.was_adjusted = np.zeros(n_robots, dtype=bool)

    def pairs(self, q: FloatArray, half: FloatArray) -> tuple[IntArray, IntArray]:
        """Index pairs ``(i, j)``, ``i < j``, whose constraint some commands in the box could break.

        ``half`` (N,): each robot's share of ``D_ij``.

        ``|h_dot| <= 2 |q_i - q_j| (s_i + s_j)`` with ``s`` the point's top speed, so a pair with
        ``4 s |d| <= gamma (|d|^2 - D^2)`` is safe whatever the robots do.
        """
        from scipy.spatial import cKDTree

        prm = self.params
        s2 = 2.0 * prm.box.point_speed
        d_max = 2.0 * float(half.max(initial=0.0))
        # the root of 2 r s2 = gamma (r^2 - D^2): farther pairs are safe
        r = (s2 + np.sqrt(s2 * s2 + (prm.gamma * d_max) ** 2)) / prm.gamma
        ij = np.array(sorted(cKDTree(q).query_pairs(r)), dtype=np.int64).reshape(-1, 2)
        i, j = ij[:, 0], ij[:, 1]
        d = np.hypot(*(q[i] - q[j]).T)
        keep = 2.0 * s2 * d >= prm.gamma * (d * d - (half[i] + half[j]) ** 2)
        return i[keep], j[keep]

    def filter(self, t: float, poses: ArrayLike, nominal: ArrayLike, context: SafetyContext) -> SafetyOutcome:
        """Barrier-certified commands for the step ``[t, t + dt)``; see the module docstring."""
        prm, box = self.params, self.params.box
        p = np.asarray(poses, dtype=float)
        nom = np.asarray(nominal, dtype=float)
        cmd = nom.copy()
        m = p.shape[0]
        q = box.points(p)
        half = circumscribed_radius(context.footprints) + box.projection + 0.5 * prm.margin  # D_ij / 2 each
        i, j = self.pairs(q, half) if m > 1 else (np.zeros(0, np.int64), np.zeros(0, np.int64))
        events: list[Event] = []
        adjusted = np.zeros(m, dtype=bool)
        if i.size:
            robots = np.unique(np.concatenate([i, j]))
            col = np.full(m, -1)
            col[robots] = np.arange(robots.size)
            d = q[i] - q[j]
            h = (d * d).sum(axis=1) - (half[i] + half[j]) ** 2
            maps = box.maps(p)
            # row k: -2 d_k^T M_i u_i + 2 d_k^T M_j u_j <= gamma h_k
            gi = -2.0 * np.einsum("kx,kxy->ky", d, maps[i])
            gj = 2.0 * np.einsum("kx,kxy->ky", d, maps[j])
            u, stage = self._solve(nom[robots], col[i], col[j], gi, gj, h)
            if stage:
                events.append(Event(t, "cbf_fallback", tuple(robots.tolist()), {"stage": stage}))
            if u is None:
                cmd[robots] = 0.0
            else:
                near = np.abs(u - nom[robots]).max(axis=1) <= _TOL  # solver noise: keep the nominal
                cmd[robots] = np.where(near[:, None], nom[robots], u)
            adjusted[robots] = np.abs(cmd[robots] - nom[robots]).max(axis=1) > _TOL
        frozen = adjusted & (np.abs(cmd[:, 0]) <= 1e-9) & (nom[:, 0] > 1e-9)
        for r in np.flatnonzero(adjusted & ~self.was_adjusted[:m]):
            events.append(Event(t, "cbf_adjust", (int(r),)))
        for r in np.flatnonzero(~adjusted & self.was_adjusted[:m]):
            events.append(Event(t, "cbf_adjust_end", (int(r),)))
        self.was_adjusted = adjusted
        return SafetyOutcome(
            commands=cmd, frozen=frozen, released=np.zeros(m, dtype=bool), events=tuple(events)
        )

    def _solve(
        self,
        nom: FloatArray,
        ci: FloatArray,
        cj: FloatArray,
        gi: FloatArray,
        gj: FloatArray,
        h: FloatArray,
    ) -> tuple[FloatArray | None, str]:
        """The programme's commands (n, 2) for the robots of the pairs, and the fallback stage taken."""
        from scipy import sparse

        prm, box = self.params, self.params.box
        n, k = nom.shape[0], h.size
        weight = np.tile([1.0, box.projection**2], n)
        big_p = sparse.diags(weight, format="csc")
        lin = -weight * nom.ravel()
        rows = np.repeat(np.arange(k), 4)
        cols = np.stack([2 * ci, 2 * ci + 1, 2 * cj, 2 * cj + 1], axis=1).ravel()
        vals = np.concatenate([gi, gj], axis=1).ravel()
        big_g = sparse.csc_matrix((vals, (rows, cols)), shape=(k, 2 * n))
        lb, ub = np.tile(box.lower, n), np.tile(box.upper, n)
        for stage, rhs in (("", prm.gamma * h), ("relaxed", prm.gamma * np.maximum(h, 0.0))):
            if stage and (h >= 0).all():
                break  # relaxing changes nothing
            with warnings.catch_warnings():  # an infeasible programme is reported as an event instead
                warnings.simplefilter("ignore", UserWarning)
                x = self._qp.solve_qp(big_p, lin, big_g, rhs, lb=lb, ub=ub, solver="clarabel")
            if x is not None and np.all(np.isfinite(x)):
                return np.clip(np.asarray(x, dtype=float).reshape(n, 2), box.lower, box.upper), stage
        return None, "stop"


def build(settings: SafetySettings) -> CbfFilter:
    """``[safety] method = "cbf"`` (:mod:`~formationlab.control.safety.methods`).

    The box and margin of :func:`~formationlab.control.safety._unicycle.point_ahead`; the barrier
    gain ``gamma`` is ``min(1, 1 / dt)`` per second unless given.
    """
    box, margin = point_ahead(settings)
    gamma = settings.options.get("gamma", min(1.0, 1.0 / settings.dt))
    return CbfFilter(CbfParams(settings.dt, box, gamma, margin))
