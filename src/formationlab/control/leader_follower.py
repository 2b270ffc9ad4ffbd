"""The generic leader-follower controller of section 2, corrected (docs/theory.md §2, §3 and §5).

Every function is batched: ``leader`` and ``follower`` poses are ``(..., 3)``, commands ``(..., 2)``,
``offsets`` ``(..., 4)`` = ``H, K, L, R`` and ``lam`` ``(..., 2)`` = ``lambda_x, lambda_y``, all
broadcast together. The leader ``i`` may be any robot (in chains it is the follower's predecessor).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np
from numpy.typing import ArrayLike

from formationlab._typing import BoolArray, FloatArray
from formationlab.control.protocol import Event, StepRecord
from formationlab.control.safety.guard import Guard
from formationlab.control.safety.protocol import PassThrough, SafetyContext, SafetyFilter
from formationlab.control.trigger import PathTrigger, TriggerSettings, lateral_span, path_ahead
from formationlab.core.formations import Formation
from formationlab.core.geometry import offset_point, wrap_angle
from formationlab.core.models import Bounds, saturate
from formationlab.core.paths import Path

__all__ = [
    "Law",
    "LeaderFollowerController",
    "TreeTrigger",
    "drive_command",
    "error_matrices",
    "header_velocity",
    "steady_turn",
    "tracking_error",
    "turn_margins",
    "zero_dynamics",
    "zero_dynamics_printed",
]

Law = Literal["corrected", "printed"]


def _split(offsets: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    o = np.asarray(offsets, dtype=float)
    return o[..., 0], o[..., 1], o[..., 2], o[..., 3]


def tracking_error(leader: ArrayLike, follower: ArrayLike, offsets: ArrayLike) -> FloatArray:
    """Errors (2.6): ``e_x, e_y`` = virtual point (2.5) minus header point (2.4); ``e_theta`` wrapped.

    Returns
    -------
    ndarray, shape (..., 3)
        ``[e_x, e_y, e_theta]`` with ``e_theta = wrap(theta_j - theta_i)``.
    """
    H, K, L, R = _split(offsets)
    li = np.asarray(leader, dtype=float)
    fj = np.asarray(follower, dtype=float)
    e = offset_point(fj, L, R) - offset_point(li, H, K)
    e_th = wrap_angle(fj[..., 2] - li[..., 2])
    e_th = np.broadcast_to(e_th, e.shape[:-1])
    return np.concatenate([e, e_th[..., None]], axis=-1)


def error_matrices(
    leader: ArrayLike, follower: ArrayLike, offsets: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """Matrices ``A`` and ``B`` of the error dynamics (2.9), ``e_dot = A u_j + B u_i``.

    Returns
    -------
    A, B : ndarray, shape (..., 2, 2)
        ``det A = L`` (docs/theory.md §2).
    """
    H, K, L, R = _split(offsets)
    ti = np.asarray(leader, dtype=float)[..., 2]
    tj = np.asarray(follower, dtype=float)[..., 2]
    cj, sj, ci, si = np.cos(tj), np.sin(tj), np.cos(ti), np.sin(ti)
    A = np.stack(
        [np.stack([cj, -L * sj - R * cj], axis=-1), np.stack([sj, L * cj - R * sj], axis=-1)], axis=-2
    )
    B = np.stack(
        [np.stack([-ci, H * si + K * ci], axis=-1), np.stack([-si, -H * ci + K * si], axis=-1)], axis=-2
    )
    return A, B


def header_velocity(leader: ArrayLike, u_i: ArrayLike, offsets: ArrayLike) -> FloatArray:
    """Header-point velocity ``(v_i - K omega_i) t_i + H omega_i n_i`` (= ``-B u_i``), shape (..., 2)."""
    H, K, _, _ = _split(offsets)
    th = np.asarray(leader, dtype=float)[..., 2]
    u = np.asarray(u_i, dtype=float)
    a = u[..., 0] - K * u[..., 1]
    b = H * u[..., 1]
    c, s = np.cos(th), np.sin(th)
    return np.stack([a * c - b * s, a * s + b * c], axis=-1)


def _drive_kernel(
    xi: FloatArray,
    yi: FloatArray,
    ci: FloatArray,
    si: FloatArray,
    vi: FloatArray,
    wi: FloatArray,
    xj: FloatArray,
    yj: FloatArray,
    cj: FloatArray,
    sj: FloatArray,
    off: tuple[FloatArray, FloatArray, FloatArray, FloatArray],
    lx: FloatArray,
    ly: FloatArray,
    printed: bool,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """Core of (2.11) on unpacked arrays; returns ``v_j, omega_j, e_x, e_y, q_x, q_y``.

    Shared by :func:`drive_command` and the controller's hot loop (which precomputes the cosines).
    """
    H, K, L, R = off
    ex = (xj + L * cj - R * sj) - (xi + H * ci - K * si)
    ey = (yj + L * sj + R * cj) - (yi + H * si + K * ci)
    a = vi - K * wi
    b = H * wi
    hx = a * ci - b * si
    hy = a * si + b * ci
    qx = hx - lx * ex
    qy = hy - ly * ey
    omega = (qy * cj - qx * sj) / L
    # E2: the printed v_bar has "- lambda_y e_y cos(theta_j)" where "sin(theta_j)" is right.
    v_bar = (hx * cj + hy * sj - lx * ex * cj - ly * ey * cj) if printed else (qx * cj + qy * sj)
    return v_bar + R * omega, omega, ex, ey, qx, qy


def drive_command(
    leader: ArrayLike,
    u_i: ArrayLike,
    follower: ArrayLike,
    offsets: ArrayLike,
    lam: ArrayLike,
    *,
    law: Law = "corrected",
) -> FloatArray:
    """Drive command (2.11) ``u_j = -A^-1 (B u_i + Lambda e)``, i.e. closed-form (2.12-omega), (2.13).

    With ``q = p_h_dot - Lambda e`` (the desired virtual-point velocity, docs/theory.md §3.1):
    ``v_bar = q . t_j``, ``omega_j = (q . n_j) / L`` and ``v_j = v_bar + R omega_j``, which makes the
    closed loop exactly ``e_dot = -Lambda e`` (2.10).

    Parameters
    ----------
    leader : array_like, shape (..., 3)
        Pose of the robot tracked (the physical leader or, in chains, the predecessor).
    u_i : array_like, shape (..., 2)
        Command applied to that robot.
    follower : array_like, shape (..., 3)
    offsets : array_like, shape (..., 4)
        ``H, K, L, R``; ``L`` must be non-zero.
    lam : array_like, shape (..., 2)
        ``lambda_x, lambda_y > 0``.
    law : {"corrected", "printed"}
        ``"printed"`` reproduces the chapter's (2.12)-(2.13) with ``-lambda_y e_y cos theta_j`` in
        ``v_bar`` (erratum E2), to show that it does not give the designed exponential decay.

    Returns
    -------
    ndarray, shape (..., 2)
        ``[v_j, omega_j]``.

    Raises
    ------
    ValueError
        If any ``L`` is zero (det A = L, docs/theory.md §3.3) or ``law`` is unknown.
    """
    off = _split(offsets)
    if np.any(off[2] == 0):
        raise ValueError(
            "L = 0 makes eq. (2.11) singular (det A = L); for a line use H = L != 0 (docs/theory.md §4.2)"
        )
    if law not in ("corrected", "printed"):
        raise ValueError(f"law = {law!r}: allowed 'corrected' or 'printed'")
    li = np.asarray(leader, dtype=float)
    fj = np.asarray(follower, dtype=float)
    u = np.asarray(u_i, dtype=float)
    lm = np.asarray(lam, dtype=float)
    v, w, *_ = _drive_kernel(
        li[..., 0],
        li[..., 1],
        np.cos(li[..., 2]),
        np.sin(li[..., 2]),
        u[..., 0],
        u[..., 1],
        fj[..., 0],
        fj[..., 1],
        np.cos(fj[..., 2]),
        np.sin(fj[..., 2]),
        off,
        lm[..., 0],
        lm[..., 1],
        law == "printed",
    )
    return np.stack(np.broadcast_arrays(v, w), axis=-1)


def _zero_dynamics_pq(
    leader: ArrayLike,
    u_i: ArrayLike,
    follower: ArrayLike,
    offsets: ArrayLike,
    lam: ArrayLike,
    q_sign: float,
) -> tuple[FloatArray, FloatArray]:
    """``P`` and ``Q`` of (2.15); ``q_sign``: sign of ``a sin theta_i`` in ``Q`` (+1 right, -1 printed)."""
    H, K, _, _ = _split(offsets)
    e = tracking_error(leader, follower, offsets)
    u = np.asarray(u_i, dtype=float)
    lm = np.asarray(lam, dtype=float)
    th = np.asarray(leader, dtype=float)[..., 2]
    a = u[..., 0] - u[..., 1] * K
    b = u[..., 1] * H
    P = lm[..., 0] * e[..., 0] - a * np.cos(th) + b * np.sin(th)
    Q = -lm[..., 1] * e[..., 1] + q_sign * a * np.sin(th) + b * np.cos(th)
    return P, Q


def zero_dynamics(
    leader: ArrayLike, u_i: ArrayLike, follower: ArrayLike, offsets: ArrayLike, lam: ArrayLike
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Zero-dynamics quantities (2.15), corrected (E6, E7), and the stability margin of (2.18).

    ``L omega_j = J cos(theta_j - phi)`` with ``P = lambda_x e_x - a cos theta_i + b sin theta_i``,
    ``Q = -lambda_y e_y + a sin theta_i + b cos theta_i``, ``a = v_i - omega_i K``, ``b = omega_i H``,
    ``J = sqrt(P^2 + Q^2)`` (equal to ``|p_h_dot - Lambda e|``) and ``phi = atan2(P, Q)``.

    Returns
    -------
    J, phi, margin : ndarray, shape (...)
        ``margin = J - |omega_i L|``; asymptotic stability of the forward branch needs ``L > 0`` and
        ``margin > 0`` (strict, erratum E14).
    """
    P, Q = _zero_dynamics_pq(leader, u_i, follower, offsets, lam, +1.0)
    J = np.hypot(P, Q)
    L = _split(offsets)[2]
    return J, np.arctan2(P, Q), J - np.abs(np.asarray(u_i, dtype=float)[..., 1] * L)


def zero_dynamics_printed(
    leader: ArrayLike, u_i: ArrayLike, follower: ArrayLike, offsets: ArrayLike, lam: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """J and phi as printed in (2.15): ``-(v_i - omega_i K) sin theta_i`` (E6) and ``arctan(P/Q)`` (E7).

    Kept only to show that the printed form predicts the wrong equilibrium.
    """
    P, Q = _zero_dynamics_pq(leader, u_i, follower, offsets, lam, -1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        phi = np.arctan(P / Q)
    return np.hypot(P, Q), phi


def steady_turn(v_i: ArrayLike, omega_i: ArrayLike, offsets: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Steady-turn equilibrium at zero error (docs/theory.md §4.5, §5.2), eq. (2.16).

    ``e_theta* = beta + arccos(omega_i L / J0)`` with ``J0 = sqrt((v_i - K omega_i)^2 + (H omega_i)^2)``
    and ``beta = atan2(-(v_i - K omega_i), H omega_i)``; ``v_j* = R omega_i + (v_i - K omega_i) cos e_theta*
    + H omega_i sin e_theta*``.

    Returns
    -------
    e_theta_star, v_star : ndarray
        NaN where no equilibrium exists (``|omega_i L| > J0``, condition (2.18) violated).
    """
    H, K, L, R = _split(offsets)
    v = np.asarray(v_i, dtype=float)
    w = np.asarray(omega_i, dtype=float)
    a = v - K * w
    b = H * w
    J0 = np.hypot(a, b)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(J0 > 0, w * L / J0, np.nan)
    ratio = np.where(np.abs(ratio) <= 1.0, ratio, np.nan)
    e_star = wrap_angle(np.arctan2(-a, b) + np.arccos(ratio))
    v_star = R * w + a * np.cos(e_star) + b * np.sin(e_star)
    return e_star, v_star


def turn_margins(formation: Formation, segments: ArrayLike) -> FloatArray:
    """Zero-dynamics margins ``J0 - |omega_i L|`` of (2.18) per leader segment and follower, (S, N).

    For each segment ``(duration, v, omega)`` of the leader's path, every follower tracks a parent in the
    steady turn of that segment: the leader at ``(v, omega)``, a deeper parent at its own steady speed
    (:func:`~formationlab.control.leader_follower.steady_turn`) and the same turn rate. ``J0`` is the
    parent's header speed ``sqrt((v_i - K omega)^2 + (H omega)^2)`` (docs/theory.md §5.2). NaN where a
    parent has no steady turn (its own condition fails); the leader's column is NaN.
    """
    seg = np.asarray(segments, dtype=float).reshape(-1, 3)
    n = formation.n_robots
    out = np.full((seg.shape[0], n), np.nan)
    for k, (_, v, w) in enumerate(seg):
        speed = np.full(n, np.nan)
        speed[0] = v
        for idx in formation.levels:
            off = formation.offsets[idx]
            vi = speed[formation.parent[idx]]
            j0 = np.hypot(vi - off[:, 1] * w, off[:, 0] * w)
            out[k, idx] = j0 - np.abs(w * off[:, 2])
            speed[idx] = steady_turn(vi, np.full(idx.shape, w), off)[1]
    return out


@dataclass(frozen=True)
class LevelState:
    """What a lambda tuner sees for the B followers of one tree level: unpacked arrays of shape (B,).

    ``(xi, yi, ci, si, vi, wi)`` are the parents' positions, heading cosines and sines and applied
    commands; ``(xj, yj, cj, sj)`` the followers'; ``off`` their ``(H, K, L, R)``; ``e_theta`` (2.6).
    """

    xi: FloatArray
    yi: FloatArray
    ci: FloatArray
    si: FloatArray
    vi: FloatArray
    wi: FloatArray
    xj: FloatArray
    yj: FloatArray
    cj: FloatArray
    sj: FloatArray
    off: tuple[FloatArray, FloatArray, FloatArray, FloatArray]
    e_theta: FloatArray


@dataclass(frozen=True)
class TuneChoice:
    """A tuner's choice for B followers: ``lam`` (B, 2), its ``fitness`` (B,), ``fallback`` (B,) bool."""

    lam: FloatArray
    fitness: FloatArray
    fallback: BoolArray


class Tuner(Protocol):
    """Chooses (lambda_x, lambda_y) for the followers of one level at one step."""

    def choose(self, state: LevelState, rng: np.random.Generator) -> TuneChoice:
        """Rates for the B followers of ``state``."""
        ...


@dataclass(frozen=True)
class TreeTrigger:
    """A leader-follower formation's world-triggered change (docs/theory.md §13): when, and to which tree.

    ``narrow`` has the same robots as the first formation; robot ``j`` keeps its number and gets the
    narrow tree's parent and offsets.
    """

    settings: TriggerSettings
    narrow: Formation


class LeaderFollowerController:
    """One control step of a whole formation tree, level by level (docs/theory.md §4.3).

    Followers of one tree level are computed in one batched call; their parents' commands, already
    saturated, are the ``u_i`` of (2.11). A step therefore costs one call per level, not one per robot.

    Parameters
    ----------
    formation : Formation
    lam : array_like, shape (2,) or (N, 2)
        ``lambda_x, lambda_y`` per follower (the leader's row is ignored).
    bounds : Bounds
    law : {"corrected", "printed"}
    tuner : object with ``choose(LevelState, rng) -> TuneChoice``, optional
        Chooses ``lambda`` per follower at every step (``formationlab.control.tuning.OnlineTuner``,
        section 3.5); without it the fixed ``lam`` is used.
    trigger : TreeTrigger, optional
        Change to its narrow tree while the leader's path ahead is narrower than the first formation, and
        back after the passage (docs/theory.md §13); needs ``path``.
    """

    kind = "leader-follower"

    def __init__(
        self,
        formation: Formation,
        lam: ArrayLike,
        bounds: Bounds,
        law: Law = "corrected",
        tuner: Tuner | None = None,
        *,
        path: Path | None = None,
        dt: float = 0.02,
        rng: np.random.Generator | None = None,
        safety: SafetyFilter | None = None,
        footprints: ArrayLike | None = None,
        guard: Guard | None = None,
        trigger: TreeTrigger | None = None,
    ) -> None:
        n = formation.n_robots
        lm = np.broadcast_to(np.asarray(lam, dtype=float), (n, 2)).copy()
        if np.any(lm[1:] <= 0) or not np.all(np.isfinite(lm[1:])):
            raise ValueError(f"lambda_x, lambda_y must be finite and > 0, got {lm[1:].tolist()}")
        if law not in ("corrected", "printed"):
            raise ValueError(f"law = {law!r}: allowed 'corrected' or 'printed'")
        self.formation = formation
        self.lam = lm
        self.bounds = bounds
        self.law: Law = law
        self.tuner = tuner
        if not dt > 0:
            raise ValueError(f"dt = {dt} must be > 0")
        if tuner is not None and rng is None:
            raise ValueError("a tuned controller needs rng")
        self.path = path
        self.dt = float(dt)
        self.rng = rng
        self.safety: SafetyFilter = PassThrough() if safety is None else safety
        self.footprints = np.zeros((n, 2)) if footprints is None else np.asarray(footprints, dtype=float)
        if self.footprints.shape != (n, 2):
            raise ValueError(f"footprints must have shape ({n}, 2), got {self.footprints.shape}")
        self.guard = Guard(self.dt) if guard is None else guard
        self.first = formation
        self._set_formation(formation)
        self.trigger = trigger
        self._switch: PathTrigger | None = None
        if trigger is not None:
            if path is None or trigger.narrow.n_robots != n:
                raise ValueError(f"a tree trigger needs the leader's path and a narrow tree of {n} robots")
            span = lateral_span(formation.slots()[:, 1], self.footprints[:, 1])
            self._switch = PathTrigger(trigger.settings, span)

    def _set_formation(self, formation: Formation) -> None:
        """Hold this tree from now on: its parents and offsets, level by level, with the robots' rates."""
        self.formation = formation
        off, lm = formation.offsets, self.lam
        self._levels = [
            (
                idx,
                formation.parent[idx],
                (off[idx, 0], off[idx, 1], off[idx, 2], off[idx, 3]),
                lm[idx, 0],
                lm[idx, 1],
            )
            for idx in formation.levels
        ]

    def _world_trigger(self, t: float, p: FloatArray) -> tuple[Event, ...]:
        """Change the tree when the path ahead says so (docs/theory.md §13); the change's event, if any."""
        if self._switch is None or self.trigger is None or self.path is None:
            return ()
        reach = self._switch.settings.lookahead
        fastest = float(np.abs(self.path.segments[:, 1]).max()) or 1.0
        # samples 5 steps apart, or farther: then about 100 of them cover the look-ahead at top speed
        ahead = path_ahead(self.path, t, p[0], reach, max(5.0 * self.dt, reach / (100.0 * fastest)))
        c, s = np.cos(p[0, 2]), np.sin(p[0, 2])
        behind = -((p[:, 0] - p[0, 0]) * c + (p[:, 1] - p[0, 1]) * s) + 0.5 * self.footprints[:, 0]
        if not self._switch.update(ahead, float(behind.max())):
            return ()
        form = self.trigger.narrow if self._switch.narrow else self.first
        self._set_formation(form)
        why = "narrow" if self._switch.narrow else "clear"
        return (Event(t, "formation_change", (), {"to": form.name, "path": why}),)

    def reset(self, poses: ArrayLike) -> None:
        """Start a run from poses ``(N, 3)`` (leader first); the safety filter forgets its state."""
        p = np.asarray(poses, dtype=float)
        n = self.formation.n_robots
        if p.shape != (n, 3):
            raise ValueError(f"initial poses must have shape ({n}, 3), got {p.shape}")
        self.safety.reset(n)
        self.guard.reset(n)
        if self._switch is not None:
            self._switch.reset()
            self._set_formation(self.first)

    def leader_command(self, t: float) -> FloatArray:
        """The path's command to the leader over ``[t, t + dt)``: its average over the step.

        When ``t`` is a whole number ``k`` of steps, the step ends at ``(k + 1) dt`` exactly, as the
        simulation's clock has it.
        """
        if self.path is None:
            raise ValueError("this controller has no leader path: pass path= or call drive() directly")
        k = round(t / self.dt)
        end = (k + 1) * self.dt if k * self.dt == t else t + self.dt
        return np.asarray(self.path.mean_command(np.array([t]), np.array([end]))[0], dtype=float)

    def step(self, t: float, poses: ArrayLike) -> tuple[FloatArray, StepRecord]:
        """Commands ``(N, 2)`` over ``[t, t + dt)``: the leader's from the path, the followers' from the law.

        The tuner (if any) chooses lambda first; the commands then pass the safety filter (``none`` by
        default, as in the chapter) and the bounds.
        """
        p = np.asarray(poses, dtype=float)
        events: tuple[Event, ...] = self._world_trigger(t, p) if self._switch is not None else ()
        u0 = self.leader_command(t)
        cmd, info = self.drive(t, p, u0, rng=self.rng)
        n = p.shape[0]
        saturated = np.asarray(info["saturated"], dtype=bool)
        safe, frozen, released = cmd, np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
        context = SafetyContext(self.footprints)
        if not isinstance(self.safety, PassThrough):
            out = self.safety.filter(t, p, cmd, context)
            safe, sat = saturate(out.commands, self.bounds)
            saturated = saturated | sat
            frozen, released, events = out.frozen, out.released, (*events, *out.events)
        # the hard guard comes last, after the bounds: its stop may break a positive v_min, never safety
        guarded = self.guard.filter(t, p, safe, context)
        safe = guarded.commands
        events = (*events, *guarded.events)
        record = StepRecord(
            t=t,
            nominal=cmd,
            saturated=saturated,
            frozen=frozen,
            released=released,
            events=events,
            errors=np.asarray(info["errors"], dtype=float),
            margin=np.asarray(info["margin"], dtype=float),
            lam=np.asarray(info["lam"], dtype=float),
            tune_fallback=np.asarray(info["tune_fallback"], dtype=bool),
            tune_fitness=np.asarray(info["tune_fitness"], dtype=float),
            leader_command=u0,
            guarded=guarded.changed,
            tree_slots=None if self._switch is None else self.formation.slots(),
        )
        return safe, record

    def closed_loop(self, t: float, poses: ArrayLike, record: StepRecord) -> FloatArray:
        """The law at ``(t, poses)`` with a step's leader command and rates held (for Runge-Kutta stages)."""
        if record.leader_command is None or record.lam is None:
            raise ValueError("the record lacks the leader command or lambda")
        cmd, _ = self.drive(t, poses, record.leader_command, info=False, lam=record.lam)
        return cmd

    def _choice(self, state: LevelState, rng: np.random.Generator | None) -> TuneChoice:
        """The tuner's rates for the followers of one level (``rng``: its swarms' stream, required)."""
        if self.tuner is None or rng is None:
            raise ValueError("a tuned controller needs rng")
        return self.tuner.choose(state, rng)

    def drive(
        self,
        t: float,
        poses: ArrayLike,
        leader_command: ArrayLike,
        *,
        info: bool = True,
        rng: np.random.Generator | None = None,
        lam: ArrayLike | None = None,
    ) -> tuple[FloatArray, dict[str, FloatArray | BoolArray]]:
        """Commands for every robot at poses ``(N, 3)``; the leader's command is given.

        Parameters
        ----------
        t : float
            Time (the fixed-gain law does not use it; tuned laws will).
        poses : array_like, shape (N, 3)
        leader_command : array_like, shape (2,)
        info : bool
            Also return errors, zero-dynamics margin and saturation flags.
        rng : Generator, optional
            For the tuner's swarms (required with a tuner).
        lam : array_like, shape (N, 2), optional
            Use these rates instead of the fixed ones or the tuner's (e.g. within a Runge-Kutta step).

        Returns
        -------
        commands : ndarray, shape (N, 2)
            Saturated commands, the ones to apply.
        info : dict
            ``errors`` (N, 3), ``margin`` (N,), ``saturated`` (N, 2) bool, ``lam`` (N, 2) the rates used,
            ``tune_fallback`` (N,) bool (no feasible lambda was found) and ``tune_fitness`` (N,);
            NaN / False for the leader. With ``info`` False only ``lam``.
        """
        p = np.asarray(poses, dtype=float)
        n = self.formation.n_robots
        x, y = p[:, 0], p[:, 1]
        c, s = np.cos(p[:, 2]), np.sin(p[:, 2])
        v, w = np.empty(n), np.empty(n)
        lead = np.asarray(leader_command, dtype=float)
        b = self.bounds
        v[0] = min(max(lead[0], b.v_min), b.v_max)
        w[0] = min(max(lead[1], -b.omega_max), b.omega_max)
        sat = np.zeros((n, 2), dtype=bool)
        sat[0] = (v[0] != lead[0], w[0] != lead[1])
        err, margin = (np.full((n, 3), np.nan), np.full(n, np.nan)) if info else (None, None)
        printed = self.law == "printed"
        used = np.full((n, 2), np.nan)
        fallback, fitness = np.zeros(n, dtype=bool), np.full(n, np.nan)
        given = None if lam is None else np.asarray(lam, dtype=float)
        for idx, par, off, lx, ly in self._levels:
            # parents' and followers' states, gathered once for the tuner and the drive command
            gathered = (x[par], y[par], c[par], s[par], v[par], w[par], x[idx], y[idx], c[idx], s[idx])
            if given is not None:
                lx, ly = given[idx, 0], given[idx, 1]
            elif self.tuner is not None:
                choice = self._choice(LevelState(*gathered, off, wrap_angle(p[idx, 2] - p[par, 2])), rng)
                lx, ly = choice.lam[:, 0], choice.lam[:, 1]
                fallback[idx], fitness[idx] = choice.fallback, choice.fitness
            used[idx, 0], used[idx, 1] = lx, ly
            vj, wj, ex, ey, qx, qy = _drive_kernel(*gathered, off, lx, ly, printed)
            v[idx] = np.minimum(np.maximum(vj, b.v_min), b.v_max)
            w[idx] = np.minimum(np.maximum(wj, -b.omega_max), b.omega_max)
            if err is not None and margin is not None:
                sat[idx, 0], sat[idx, 1] = v[idx] != vj, w[idx] != wj
                err[idx, 0], err[idx, 1] = ex, ey
                # J = |q| (docs/theory.md §5.1); margin of (2.18) uses the parent's applied turn rate.
                margin[idx] = np.hypot(qx, qy) - np.abs(w[par] * off[2])
        cmd = np.stack([v, w], axis=-1)
        if err is None or margin is None:
            return cmd, {"lam": used}
        err[1:, 2] = wrap_angle(p[1:, 2] - p[self.formation.parent[1:], 2])
        return cmd, {
            "errors": err,
            "margin": margin,
            "saturated": sat,
            "lam": used,
            "tune_fallback": fallback,
            "tune_fitness": fitness,
        }
