"""Direct swarm-based cooperative control of section 4 (spec 8.1-8.8).

Every robot searches its next command ``(v, gamma)`` with its own particle swarm; all robots' swarms are
one batched PSO call per control step, positions ``(m, P, 2)``. A particle's fitness is the predicted pose
one step ahead through the robot model, scored against a pseudo target behind the robot's moving slot
(4.4)-(4.6) (minimised, erratum E11). The collision check freezes blocked robots (4.15) and dead-locks are
released by reversing (4.16).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from formationlab.control.swarm import kernel as _swarm_kernel
from formationlab.core.geometry import wrap_angle
from formationlab.optim.pso import CLERC_KENNEDY, PSOOptions, check_stability, minimize
from formationlab.control.safety.freeze import SafetyParams, blocking_pairs, deadlocked

log = logging.getLogger(__name__)

__all__ = ["BACKENDS", "STEERING", "MovingFormation", "SwarmController", "SwarmParams", "pattern_slots"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
Steering = Literal["turn-rate", "bicycle"]
STEERING: tuple[str, ...] = ("turn-rate", "bicycle")
Backend = Literal["numpy", "numba"]
BACKENDS: tuple[str, ...] = ("numpy", "numba")
PATTERNS: tuple[str, ...] = ("line", "wedge", "column", "diamond")
NUMBA_MISSING = "backend 'numba' needs numba, which is not installed: pip install 'formationlab[fast]'"


def pattern_slots(pattern: str, m: int, spacing: float = 10.0) -> FloatArray:
    """Slot offsets ``(m, 2)`` of a pattern at the formation's start (spec 9.3), slot 1 on top.

    * ``line``: abreast, ``y_f = spacing (m - 1) / 2 - spacing (f - 1)``, ``x_f = 0`` (30 ... -30 m for 7).
    * ``wedge``: apex at the middle slot, arms ``(-spacing |f - c|, spacing (c - f))``.
    * ``column``: ``(-spacing (f - 1), 0)``.
    * ``diamond``: four per ring around the centre, rings ``spacing`` apart (the first slot at the front).
    """
    f = np.arange(m, dtype=float)
    c = (m - 1) / 2.0
    if pattern == "line":
        return np.column_stack([np.zeros(m), spacing * (c - f)])
    if pattern == "wedge":
        return np.column_stack([-spacing * np.abs(f - c), spacing * (c - f)])
    if pattern == "column":
        return np.column_stack([-spacing * f, np.zeros(m)])
    if pattern == "diamond":
        ring = np.ceil(f / 4.0)
        ang = (f - 1) % 4 * (np.pi / 2)
        out = np.column_stack([ring * spacing * np.cos(ang), ring * spacing * np.sin(ang)])
        out[0] = 0.0
        return out
    raise ValueError(f"pattern {pattern!r}: allowed {', '.join(PATTERNS)}")


@dataclass(frozen=True)
class MovingFormation:
    """Virtual robots (4.1) moving along +x, each slot at its own speed (spec 9.3).

    Attributes
    ----------
    slots : ndarray, shape (m, 2)
        Slot positions at ``t = 0``.
    speeds : ndarray, shape (m,)
        Speed of each slot along +x [m/s].
    change_time : float
        Time of a pattern change (``inf``: none).
    new_slots : ndarray, shape (m, 2), optional
        Slot offsets after the change, relative to the formation's centre at that time.
    """

    slots: FloatArray
    speeds: FloatArray
    change_time: float = np.inf
    new_slots: FloatArray | None = None

    def at(self, t: float) -> FloatArray:
        """Slot positions at time ``t``, shape (m, 2)."""
        if t < self.change_time or self.new_slots is None:
            pos = np.array(self.slots, dtype=float)  # a copy
            pos[:, 0] += self.speeds * t
            pos[:, 1] += 0.0  # as adding the zero y-velocity would (a -0.0 becomes 0.0)
            return pos
        at_change = self.slots + np.column_stack([self.speeds * self.change_time, 0 * self.speeds])
        centre = at_change.mean(axis=0)
        mean_speed = float(self.speeds.mean())
        return np.asarray(centre + self.new_slots + [mean_speed * (t - self.change_time), 0.0])


@dataclass(frozen=True)
class SwarmParams:
    """Settings of the section-4 controller (spec 8.8); the chapter's constants are named fields.

    Attributes
    ----------
    dt : float
        Control step [s].
    v_max : float
        Speed bound (4.9) [m/s]; normal motion has ``0 <= v <= v_max``.
    gamma_max : float
        Steering bound (4.10): a turn rate [rad/s] for ``turn-rate``, a steering angle [rad] for ``bicycle``.
    steering : {"turn-rate", "bicycle"}
        ``turn-rate`` (default, M2): ``theta_dot = gamma``. ``bicycle`` (M1, beyond the chapter's claims):
        ``theta_dot = v tan(gamma) / L_v``; it needs ``angle_weight >= L_v / tan(gamma_max)``, cycle and
        starvation release (spec 8.5).
    k_back, k_lat : float
        Pseudo-target offsets behind and beside the slot, 0.85 and 0.05 in (4.4).
    angle_weight : float
        Weight of ``|theta|`` in the fitness (4.6); 1 in the chapter [m/rad].
    v_rev : float
        Reverse speed of the dead-lock release manoeuvre [m/s].
    particles, iterations : int
        ``P`` and ``G`` of spec 8.8.
    rotate_when_frozen : bool
        ``turn-rate`` only: a frozen robot may turn in place with its PSO command (spec 8.6).
    cycles : bool
        Extension: release cycles of any length in the wait-for graph, not only mutual pairs.
    starvation_steps : int
        Extension: release a robot frozen for more than this many steps (0: off).
    min_release_steps : int
        Extension: a release lasts at least this many steps.
    safety : SafetyParams
    backend : {"numpy", "numba"}
        How the PSO of a step is computed: batched numpy operations (default), or one compiled loop over
        robots and particles (needs the optional numba, ``pip install 'formationlab[fast]'``). Both draw
        the same random numbers and do the same arithmetic, so they give the same commands up to rare
        last-bit differences of the math library.
    """

    dt: float = 0.25
    v_max: float = 2.0
    gamma_max: float = 0.4
    steering: Steering = "turn-rate"
    k_back: float = 0.85
    k_lat: float = 0.05
    angle_weight: float = 1.0
    v_rev: float = 0.5
    particles: int = 20
    iterations: int = 10
    w: float = CLERC_KENNEDY[0]
    c1_max: float = CLERC_KENNEDY[1]
    c2_max: float = CLERC_KENNEDY[2]
    rotate_when_frozen: bool = True
    cycles: bool = False
    starvation_steps: int = 0
    min_release_steps: int = 0
    safety: SafetyParams = field(default_factory=SafetyParams)
    backend: Backend = "numpy"

    def __post_init__(self) -> None:
        if self.steering not in STEERING:
            raise ValueError(f"steering {self.steering!r}: allowed {', '.join(STEERING)}")
        if self.backend not in BACKENDS:
            raise ValueError(f"backend {self.backend!r}: allowed {', '.join(BACKENDS)}")
        if self.backend == "numba" and not _swarm_kernel.available():
            raise ValueError(NUMBA_MISSING)
        if not (self.dt > 0 and self.v_max > 0 and self.gamma_max > 0 and self.v_rev >= 0):
            raise ValueError("dt, v_max and gamma_max must be > 0 and v_rev >= 0")
        if self.steering == "bicycle" and not self.gamma_max < np.pi / 2:
            raise ValueError(f"gamma_max = {self.gamma_max}: a steering angle must be < pi/2")
        if self.steering == "bicycle":
            r_min = self.safety.vehicle_length / np.tan(self.gamma_max)
            if self.angle_weight < r_min:
                log.warning(
                    "bicycle steering with angle_weight %g below the minimum turning radius %.3g m: vehicles "
                    "pointing away from their slots stall at v = 0 (spec 8.5)",
                    self.angle_weight,
                    r_min,
                )

    @property
    def omega_max(self) -> float:
        """The largest turn rate of normal motion [rad/s]."""
        if self.steering == "turn-rate":
            return self.gamma_max
        return float(self.v_max * np.tan(self.gamma_max) / self.safety.vehicle_length)

    def turn_rate(self, v: FloatArray, gamma: FloatArray) -> FloatArray:
        """``omega`` of the steering model for commands ``(v, gamma)``."""
        if self.steering == "turn-rate":
            return np.asarray(gamma, dtype=float)
        return np.asarray(v * np.tan(gamma) / self.safety.vehicle_length, dtype=float)


@dataclass
class SwarmMemory:
    """What the controller carries from one step to the next."""

    u_prev: FloatArray
    release: dict[int, int] = field(default_factory=dict)
    release_age: dict[int, int] = field(default_factory=dict)
    frozen_steps: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))


class SwarmController:
    """One control step for ``m`` robots at once: batched PSO, collision freeze, dead-lock release."""

    def __init__(self, params: SwarmParams, formation: MovingFormation, slot_of: ArrayLike) -> None:
        self.p = params
        self.formation = formation
        self.slot_of = np.asarray(slot_of, dtype=np.int64)
        self.options = PSOOptions(
            n_particles=params.particles,
            max_iter=params.iterations + 1,  # the initial evaluation plus G iterations
            w=params.w,
            c1_max=params.c1_max,
            c2_max=params.c2_max,
            max_reinit=0,
        )
        self._box_cache: tuple[FloatArray, FloatArray] | None = None

    def _box(self, m: int) -> tuple[FloatArray, FloatArray]:
        """The search box (4.9)-(4.10) for ``m`` robots, ``(m, 2)`` lower and upper bounds."""
        if self._box_cache is None or self._box_cache[0].shape[0] != m:
            prm = self.p
            lo = np.tile([0.0, -prm.gamma_max], (m, 1))
            hi = np.tile([prm.v_max, prm.gamma_max], (m, 1))
            lo.flags.writeable = hi.flags.writeable = False
            self._box_cache = (lo, hi)
        return self._box_cache

    def _numba_pso(
        self,
        poses: FloatArray,
        target: FloatArray,
        d_now: FloatArray,
        lo: FloatArray,
        hi: FloatArray,
        u_prev: FloatArray,
        rng: np.random.Generator,
    ) -> FloatArray:
        """The step's PSO by the compiled kernel: the same draws and arithmetic as ``minimize``."""
        prm, opt = self.p, self.options
        check_stability(opt)
        consts = (
            prm.dt,
            prm.safety.vehicle_length,
            prm.angle_weight,
            opt.w,
            opt.c1_max,
            opt.c2_max,
            opt.v_clamp,
        )
        terms = self._terms(poses, target, d_now)
        return _swarm_kernel.swarm_pso(
            terms, lo, hi, u_prev, rng, opt.n_particles, opt.max_iter, consts, prm.steering == "bicycle"
        )

    def initial_memory(self, m: int) -> SwarmMemory:
        """Empty memory for ``m`` robots."""
        return SwarmMemory(u_prev=np.zeros((m, 2)), frozen_steps=np.zeros(m, dtype=np.int64))

    def fitness(self, poses: FloatArray, u: FloatArray, target: FloatArray, d_now: FloatArray) -> FloatArray:
        """Cost (4.6) of candidate commands ``u`` (m, P, 2): distance to the slot plus weighted angle.

        ``target`` (m, 2) is each robot's slot at ``t_{k+1}``, ``d_now`` (m,) its current distance (4.2).
        """
        return self.cost_function(poses, target, d_now, u.shape[1])(u)

    def _terms(self, poses: FloatArray, target: FloatArray, d_now: FloatArray) -> FloatArray:
        """Per-robot terms of a step's fitness, (7, m): pose, slot at ``t_{k+1}``, offsets of (4.4)."""
        prm = self.p
        terms = np.empty((7, len(d_now)))
        terms[0:3] = poses[:, :3].T
        terms[3:5] = target[:, :2].T
        terms[5] = prm.k_back * d_now  # pseudo target behind the slot (4.4)
        terms[6] = prm.k_lat * d_now
        return terms

    def cost_function(
        self, poses: FloatArray, target: FloatArray, d_now: FloatArray, n_particles: int
    ) -> Callable[[FloatArray], FloatArray]:
        """The fitness (4.4)-(4.6) of one control step as a function of the candidates ``u`` (m, P, 2).

        The per-robot terms of the step are spread to (m, P) once, so that the PSO's G + 1 evaluations
        do no broadcasting (which numpy runs several times slower than same-shape operations on arrays
        this small).
        """
        prm = self.p
        terms = self._terms(poses, target, d_now)
        px, py, th0, tx, ty, back, lat = terms[:, :, None].repeat(n_particles, axis=2)
        dt, length, weight = prm.dt, prm.safety.vehicle_length, prm.angle_weight
        bicycle = prm.steering == "bicycle"
        two_pi = 2.0 * np.pi

        def cost(u: FloatArray) -> FloatArray:
            v, gamma = u[..., 0], u[..., 1]
            # the exact arc of (2.1) over dt, written out (the chord form of models.unicycle_step)
            dth = (v * np.tan(gamma) / length if bicycle else gamma) * dt
            half = 0.5 * dth
            # sin(h) / h with the limit 1 at h = 0: adding 1e-300 leaves every |h| > 1e-284 unchanged and
            # turns h = 0 into a tiny h, where sin(h) = h exactly
            h = half + 1e-300
            sinc = np.sin(h) / h
            chord = v * dt * sinc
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

    def step(
        self, t: float, poses: ArrayLike, memory: SwarmMemory, rng: np.random.Generator
    ) -> tuple[FloatArray, SwarmMemory, dict[str, Any]]:
        """Commands ``(m, 2)`` as ``(v, omega)`` to apply over ``[t, t + dt)``, new memory, and info.

        ``info``: ``u_star`` (m, 2) the PSO's ``(v, gamma)``, ``slots`` (m, 2) the assigned virtual robots
        at ``t``, ``distance`` (m,), ``block`` (m, m), ``frozen`` (m,), ``released`` (m,), ``deadlocks``
        (groups found at this step), ``new_releases`` (robot, blocker, reason) with reason ``deadlock`` or
        ``starvation``.
        """
        prm = self.p
        p = np.asarray(poses, dtype=float)
        m = p.shape[0]
        here = self.formation.at(t)[self.slot_of]
        nxt = self.formation.at(t + prm.dt)[self.slot_of]
        d_now = np.hypot(here[:, 0] - p[:, 0], here[:, 1] - p[:, 1])  # d^fi = f^ii (4.2), (4.13)
        lo, hi = self._box(m)
        if prm.backend == "numba":
            u_star = self._numba_pso(p, nxt, d_now, lo, hi, memory.u_prev, rng)
        else:
            res = minimize(
                self.cost_function(p, nxt, d_now, prm.particles),
                lo,
                hi,
                options=self.options,
                rng=rng,
                init=memory.u_prev[:, None, :],  # warm start from the previous command (clipped to the box)
            )
            u_star = np.asarray(res.x, dtype=float)

        block = blocking_pairs(p, d_now, prm.safety)
        frozen = block.any(axis=1)
        release = dict(memory.release)
        age = dict(memory.release_age)
        for r in list(release):  # a release ends when its entry has left the list
            age[r] = age.get(r, 0) + 1
            if not block[r, release[r]] and age[r] >= prm.min_release_steps:
                del release[r]
                del age[r]
        new: list[tuple[int, int, str]] = []
        groups: list[list[int]] = []
        if block.sum() > 1:
            groups = deadlocked(block, cycles=prm.cycles)
            for g in groups:
                if any(r in release for r in g):
                    continue
                r = g[0]  # the first-listed robot is controlled reactively (4.16)
                j = int(next(k for k in g if block[r, k]))
                release[r] = j
                age[r] = 0
                new.append((r, j, "deadlock"))
        frozen_steps = np.where(frozen, memory.frozen_steps + 1, 0)
        if prm.starvation_steps > 0:
            for starved in np.flatnonzero((frozen_steps > prm.starvation_steps) & frozen):
                r = int(starved)
                if r not in release:
                    j = int(np.flatnonzero(block[r])[0])
                    release[r] = j
                    age[r] = 0
                    new.append((r, j, "starvation"))
                    frozen_steps[r] = 0

        cmd = u_star.copy()  # (v, gamma), gamma turned into omega below
        released = np.zeros(m, dtype=bool)
        for r, j in release.items():
            released[r] = True
            b = wrap_angle(np.arctan2(p[j, 1] - p[r, 1], p[j, 0] - p[r, 0]) - p[r, 2])
            cmd[r, 0] = -prm.v_rev
            # turn the nose away from the blocker while reversing
            cmd[r, 1] = (
                -prm.gamma_max * np.sign(b) if prm.steering == "turn-rate" else prm.gamma_max * np.sign(b)
            )
        hold = frozen & ~released
        if hold.any():
            cmd[hold, 0] = 0.0
        if prm.steering == "turn-rate":
            if not prm.rotate_when_frozen:
                cmd[hold, 1] = 0.0
        else:
            cmd[:, 1] = prm.turn_rate(cmd[:, 0], cmd[:, 1])
        mem = SwarmMemory(u_prev=u_star, release=release, release_age=age, frozen_steps=frozen_steps)
        info = {
            "u_star": u_star,
            "slots": here,
            "distance": d_now,
            "block": block,
            "frozen": hold,
            "released": released,
            "deadlocks": groups,
            "new_releases": new,
        }
        return cmd, mem, info
