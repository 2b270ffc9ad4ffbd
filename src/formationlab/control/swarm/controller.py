"""Direct swarm-based cooperative control of section 4 (docs/theory.md §8.1-8.8).

Every robot searches its next command ``(v, gamma)`` with its own particle swarm; all robots' swarms are
one batched PSO call per control step, positions ``(m, P, 2)``. A particle's fitness is the predicted pose
one step ahead through the robot model, scored against a pseudo target behind the robot's moving slot
(4.4)-(4.6) (minimised, erratum E11). The collision check freezes blocked robots (4.15) and dead-locks are
released by reversing (4.16).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from formationlab._typing import BoolArray, FloatArray
from formationlab.control.protocol import Event, StepRecord
from formationlab.control.safety.freeze import FreezeFilter, FreezeRules, SafetyParams
from formationlab.control.safety.guard import Guard, GuardSettings
from formationlab.control.safety.protocol import Blocking, SafetyContext, SafetyFilter
from formationlab.control.swarm import kernel as _swarm_kernel
from formationlab.control.swarm.fitness import (
    World,
    cost_function,
    intercept_ahead,
    step_terms,
    world_near,
)
from formationlab.control.swarm.fused import FusedStep
from formationlab.control.swarm.passage import Passage, PatternTrigger
from formationlab.control.swarm.settings import SWARM, Aim, Backend, Math, Objective, Steering
from formationlab.core.assignment import Assignment, assign
from formationlab.core.geometry import wrap_angle
from formationlab.core.settings import literal_values
from formationlab.optim.pso import CLERC_KENNEDY, PSOOptions, check_stability, minimize

log = logging.getLogger(__name__)

__all__ = [
    "AIMS",
    "BACKENDS",
    "MATH",
    "OBJECTIVES",
    "SPEED_PROFILES",
    "STEERING",
    "MovingFormation",
    "SwarmController",
    "SwarmParams",
    "pattern_slots",
    "slot_speeds",
    "terminal_commands",
]

STEERING: tuple[str, ...] = literal_values(Steering)
BACKENDS: tuple[str, ...] = literal_values(Backend)
OBJECTIVES: tuple[str, ...] = literal_values(Objective)
PATTERNS: tuple[str, ...] = ("line", "wedge", "column", "diamond", "grid")
SpeedProfile = Literal["lateral", "index", "uniform"]
SPEED_PROFILES: tuple[str, ...] = literal_values(SpeedProfile)
NUMBA_MISSING = _swarm_kernel.NUMBA_MISSING
MATH: tuple[str, ...] = literal_values(Math)
AIMS: tuple[str, ...] = literal_values(Aim)
#: Steps a repeated dead-lock's release lasts longer per repeat on static or slow slots, and at most.
ESCALATE = 4
ESCALATE_MAX = 40
#: ``starvation_steps`` of a run with static or slow slots where it is 0 (off): nothing else moves the
#: blockers of a robot there (they stand on their slots, or the guard stops them short of them).
STATIC_STARVATION = 20
#: Steps in a row the guard stops a robot on a static or slow slot before it escapes, and the escape's length.
GUARD_STALL = 8
ESCAPE_STEPS = 8
#: The defaults of :class:`SwarmParams`: those of the ``[swarm]`` declaration (the chapter's where it keeps
#: another value for code that builds the parameters directly, ``swap_steps`` and ``swap_tolerance``).
_DEFAULT = SWARM.defaults(for_class=True)


def pattern_slots(pattern: str, m: int, spacing: float = 10.0) -> FloatArray:
    """Slot offsets ``(m, 2)`` of a pattern at the formation's start (docs/theory.md §9.3), slot 1 on top.

    * ``line``: abreast, ``y_f = spacing (m - 1) / 2 - spacing (f - 1)``, ``x_f = 0`` (30 ... -30 m for 7).
    * ``wedge``: apex at the middle slot, arms ``(-spacing |f - c|, spacing (c - f))``.
    * ``column``: ``(-spacing (f - 1), 0)``.
    * ``diamond``: four per ring around the centre, rings ``spacing`` apart (the first slot at the front).
    * ``grid``: ``ceil(sqrt(m))`` slots a row, rows ``spacing`` apart from the top down (the last row may be
      short), the bounding box centred on the origin.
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
    if pattern == "grid":
        cols = max(1, math.ceil(math.sqrt(m)))
        col, row = np.arange(m) % cols, np.arange(m) // cols
        grid: FloatArray = np.column_stack([spacing * col, -spacing * row]).astype(float)
        centred: FloatArray = grid - 0.5 * (grid.min(axis=0) + grid.max(axis=0))
        return centred
    raise ValueError(f"pattern {pattern!r}: allowed {', '.join(PATTERNS)}")


def slot_speeds(slots: ArrayLike, first: float, last: float, profile: str = "lateral") -> FloatArray:
    """Speed of each slot along +x (m,), from ``first`` (slot 1, on top) to ``last`` (docs/swarm-control.md).

    * ``index``: the chapter's profile, linear in the slot's number, ``first`` ... ``last``. Slots that
      lie one behind the other (a column, a diamond's middle row) then move at different speeds and drive
      into each other.
    * ``lateral``: linear in the slot's lateral position ``y``: the top slot moves at ``first``, the
      bottom one at ``last``, and slots with the same ``y`` at the same speed, so that no two slots of
      one row close up. All slots on one row (a column): all at ``(first + last) / 2``. For the line and
      the wedge this is the chapter's profile, and then the chapter's values are returned as they are.
    * ``uniform``: every slot at ``(first + last) / 2``.
    """
    y = np.asarray(slots, dtype=float)[:, 1]
    m = y.shape[0]
    chapter = np.linspace(first, last, m)
    if profile == "index":
        return chapter
    if profile not in SPEED_PROFILES:
        raise ValueError(f"speed profile {profile!r}: allowed {', '.join(SPEED_PROFILES)}")
    mean = np.full(m, 0.5 * (first + last))
    span = float(y.max() - y.min()) if m else 0.0
    if profile == "uniform" or span <= 1e-9 * max(1.0, float(np.abs(y).max())):
        return mean
    lateral = first + (y.max() - y) / span * (last - first)
    return chapter if np.allclose(lateral, chapter, rtol=0.0, atol=1e-12) else lateral


@dataclass(frozen=True)
class MovingFormation:
    """Virtual robots (4.1) moving along +x, each slot at its own speed (docs/theory.md §9.3).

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
    later : tuple of (float, ndarray), optional
        Further changes ``(time, offsets)`` after the first, in time order; each pattern is placed around
        the centre of the one before at its time.
    """

    slots: FloatArray
    speeds: FloatArray
    change_time: float = np.inf
    new_slots: FloatArray | None = None
    later: tuple[tuple[float, FloatArray], ...] = ()

    @property
    def change_times(self) -> tuple[float, ...]:
        """The times of every pattern change, in order (empty: none)."""
        if self.new_slots is None or not np.isfinite(self.change_time):
            return ()
        return (float(self.change_time), *(float(tk) for tk, _ in self.later))

    def speed_at(self, t: float) -> FloatArray:
        """Speed of each slot along +x at time ``t`` (m,): its own before the first change, the mean after."""
        if t < self.change_time or self.new_slots is None:
            return np.asarray(self.speeds, dtype=float)
        return np.full(len(self.speeds), float(self.speeds.mean()))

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
        t0, offsets = self.change_time, self.new_slots
        for tk, sk in self.later:
            if t < tk:
                break
            centre = centre + offsets.mean(axis=0) + [mean_speed * (tk - t0), 0.0]
            t0, offsets = tk, np.asarray(sk, dtype=float)
        return np.asarray(centre + offsets + [mean_speed * (t - t0), 0.0])

    def changed_at(self, t: float, offsets: FloatArray) -> MovingFormation:
        """The formation with one more pattern change, at ``t`` to ``offsets`` (after every other one)."""
        if self.new_slots is None or not np.isfinite(self.change_time):
            return replace(self, change_time=t, new_slots=offsets)
        return replace(self, later=(*self.later, (t, offsets)))


def _slow_anywhere(formation: MovingFormation, speed: float) -> bool:
    """Whether any slot of ``formation`` moves at most ``speed`` at some time (before or after a change)."""
    if bool((np.asarray(formation.speeds, dtype=float) <= speed).any()):
        return True
    return bool(formation.change_times) and float(np.mean(formation.speeds)) <= speed


@dataclass(frozen=True)
class SwarmParams:
    """Settings of the section-4 controller (docs/theory.md §8.8); the chapter's constants are named fields.

    The defaults, ranges and cross-field rules are those of the ``[swarm]`` table declared in
    :data:`formationlab.control.swarm.settings.SWARM` (``swap_steps`` and ``swap_tolerance`` keep the
    chapter's values here, slot swaps off; scenario files default to 2 and 10 m).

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
        starvation release (docs/theory.md §8.5).
    k_back, k_lat : float
        Pseudo-target offsets behind and beside the slot, 0.85 and 0.05 in (4.4).
    aim : {"behind", "intercept"}
        Where the angle term (4.5) points. ``behind`` (default): the chapter's pseudo target ``k_back d``
        behind and ``k_lat d`` beside the slot (4.4). ``intercept`` (extension): the point where a robot
        driving straight at ``v_max`` meets its moving slot (:func:`~formationlab.control.swarm.fitness.
        intercept_ahead`); ``k_back`` and ``k_lat`` are not used then (docs/swarm-control.md).
    angle_weight : float
        Weight of ``|theta|`` in the fitness (4.6); 1 in the chapter [m/rad].
    v_rev : float
        Reverse speed of the dead-lock release manoeuvre [m/s].
    particles, iterations : int
        ``P`` and ``G`` of docs/theory.md §8.8.
    rotate_when_frozen : bool
        ``turn-rate`` only: a frozen robot may turn in place with its PSO command (docs/theory.md §8.6).
    cycles : bool
        Extension: release cycles of any length in the wait-for graph, not only mutual pairs.
    starvation_steps : int
        Extension: release a robot frozen for more than this many steps (0: off).
    min_release_steps : int
        Extension: a release lasts at least this many steps.
    swap_steps : int
        Extension: a robot frozen for this many steps by a blocker that lies on its way (nearer to the
        robot's slot than the robot) swaps slots with it, when that does not lengthen the two robots'
        distances by more than ``swap_tolerance`` (0: off; docs/swarm-control.md).
    swap_tolerance : float
        Allowed growth of the summed distance of a swap [m].
    safety : SafetyParams
    backend : {"numpy", "numba"}
        How the PSO of a step is computed: batched numpy operations (default), or one compiled loop over
        robots and particles (needs the optional numba, ``pip install 'formationlab[fast]'``). Both draw
        the same random numbers and do the same arithmetic, so they give the same commands up to rare
        last-bit differences of the math library. Where the terminal phase can act (slots at or below
        ``terminal_speed``), the numba backend runs the step stage by stage, as the numpy backend does,
        instead of in one compiled call, so that both apply the same terminal law.
    objective : {"min", "printed"}
        ``min`` (default): the PSO minimises the fitness (4.6), a cost (erratum E11). ``printed``: it
        maximises it, as (4.7)-(4.8) are printed; the robots then drive away from their slots. numpy
        backend only.
    terminal_radius : float
        Extension [m] (0: off): with turn-rate steering, a robot whose slot moves at most
        ``terminal_speed`` and lies nearer than this takes its command from the terminal law
        (:func:`terminal_commands`) instead of its swarm; it leaves that phase beyond twice the radius.
        The freeze filter and the guard act on that command as on any other (docs/swarm-control.md §10).
    terminal_speed : float
        Slots at or below this speed [m/s] are static or slow, the only ones the terminal phase acts on.
    arrive_tolerance : float
        Distance to the slot [m] within which the terminal law stops driving and turns the robot in place
        to the formation's heading.
    arrive_heading : float
        Heading error [deg] from the formation's heading (0: it moves along +x) within which a robot
        on its slot counts as settled (the terminal law turns it to the heading exactly when a step
        allows it). A settled robot counts with length 0 in the freeze radius (4.14) of its pairs.
    static_s_safe : float
        Extension: the safety radius in vehicle lengths (4.14) of a robot whose slot moves at most
        ``terminal_speed``, in place of ``s_safe`` (the freeze filter of the controller only); 2.0
        (6 m for 3 m vehicles instead of 7.5 m) lets the robots still driving pass between those that
        already stand on slots 10 m apart (docs/swarm-control.md §10).
    math : {"exact", "fast"}
        ``exact`` (default): the fitness as written, with ``sin``, ``cos``, ``hypot`` and a wrapped angle
        difference. ``fast``: the same quantities with one ``sin``, two ``sqrt`` and one ``atan2`` per
        candidate (:func:`~formationlab.control.swarm.fitness.scalar_cost_fast`); costs agree with the
        exact form to rounding (about 1e-15 relative), so a run may pick other commands where two
        particles' costs differ by less than that. Both backends follow the setting.
    """

    dt: float = 0.25
    v_max: float = _DEFAULT["v_max"]
    gamma_max: float = _DEFAULT["gamma_max"]
    steering: Steering = _DEFAULT["steering"]
    k_back: float = _DEFAULT["k_back"]
    k_lat: float = _DEFAULT["k_lat"]
    aim: Aim = _DEFAULT["aim"]
    angle_weight: float = _DEFAULT["angle_weight"]
    v_rev: float = _DEFAULT["v_rev"]
    particles: int = _DEFAULT["particles"]
    iterations: int = _DEFAULT["iterations"]
    w: float = CLERC_KENNEDY[0]
    c1_max: float = CLERC_KENNEDY[1]
    c2_max: float = CLERC_KENNEDY[2]
    rotate_when_frozen: bool = _DEFAULT["rotate_when_frozen"]
    cycles: bool = _DEFAULT["cycles"]
    starvation_steps: int = _DEFAULT["starvation_steps"]
    min_release_steps: int = _DEFAULT["min_release_steps"]
    swap_steps: int = _DEFAULT["swap_steps"]
    swap_tolerance: float = _DEFAULT["swap_tolerance"]
    safety: SafetyParams = field(default_factory=SafetyParams)
    backend: Backend = _DEFAULT["backend"]
    objective: Objective = _DEFAULT["objective"]
    math: Math = _DEFAULT["math"]
    terminal_radius: float = _DEFAULT["terminal_radius"]
    terminal_speed: float = _DEFAULT["terminal_speed"]
    arrive_tolerance: float = _DEFAULT["arrive_tolerance"]
    arrive_heading: float = _DEFAULT["arrive_heading"]
    static_s_safe: float = _DEFAULT["static_s_safe"]

    def __post_init__(self) -> None:
        values = {s.name: getattr(self, s.name) for s in SWARM.settings if hasattr(self, s.name)}
        for s in SWARM.settings:  # steering, backend, math, aim, objective: one of their Literal's values
            if s.allowed is not None and s.name in values and values[s.name] not in s.allowed:
                raise ValueError(f"{s.name} {values[s.name]!r}: allowed {', '.join(s.allowed)}")
        SWARM.check(values)  # the [swarm] table's rules: numba installed, printed on numpy, bicycle angle
        if not (self.dt > 0 and self.v_max > 0 and self.gamma_max > 0 and self.v_rev >= 0):
            raise ValueError("dt, v_max and gamma_max must be > 0 and v_rev >= 0")
        if not (self.swap_steps >= 0 and self.swap_tolerance >= 0):
            raise ValueError("swap_steps and swap_tolerance must be >= 0")
        if not (self.terminal_radius >= 0 and self.terminal_speed >= 0):
            raise ValueError("terminal_radius and terminal_speed must be >= 0")
        if not (self.arrive_tolerance > 0 and self.arrive_heading > 0):
            raise ValueError("arrive_tolerance and arrive_heading must be > 0")
        if self.steering == "bicycle":
            r_min = self.safety.vehicle_length / np.tan(self.gamma_max)
            if self.angle_weight < r_min:
                log.warning(
                    "bicycle steering with angle_weight %g below the minimum turning radius %.3g m: vehicles "
                    "pointing away from their slots stall at v = 0 (docs/theory.md §8.5)",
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


def terminal_commands(
    poses: FloatArray,
    slots: FloatArray,
    params: SwarmParams,
    heading: float = 0.0,
) -> FloatArray:
    """The terminal law: commands ``(v, omega)`` (m, 2) that bring turn-rate robots onto nearby slots.

    In the robot's frame the slot lies ``e_x`` ahead and ``e_y`` to the left, at distance ``d``. A robot
    drives forward when the slot is ahead (``e_x >= 0``) and backward when it is behind, with ``beta``
    the bearing of the slot from the nose (from the tail when backing), ``|beta| <= pi/2``:

    * ``d <= arrive_tolerance``: it stands (``v = 0``) and turns to ``heading`` at most ``gamma_max``,
      the exact remaining angle when one step reaches it; nothing moves the position then.
    * the line of the nose passes within ``arrive_tolerance / 2`` of the slot (``d |sin beta|``): it
      drives ``e_x / dt`` (clipped to ``v_max`` either way), so that one step ends on the slot when it
      can, and turns ``beta / dt`` (clipped), which keeps the line on the slot;
    * ``|beta| < pi/4``: it drives and turns, at most ``gamma_max d / (2 |sin beta|)``, the speed at
      which its turning circle still passes through the slot, so that it never circles the slot;
    * otherwise it turns in place toward the slot.

    Every speed it drives is that of a deadbeat step or less, so it does not overshoot and settles
    without oscillating. Only turn-rate steering can stand and turn (docs/swarm-control.md §10).
    """
    prm = params
    dt = prm.dt
    ex_w = slots[:, 0] - poses[:, 0]
    ey_w = slots[:, 1] - poses[:, 1]
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    ex = c * ex_w + s * ey_w
    ey = c * ey_w - s * ex_w
    d = np.hypot(ex, ey)
    beta = np.arctan2(ey, ex)
    back = ex < 0.0
    beta = np.where(back, wrap_angle(beta - np.pi), beta)
    turn = np.clip(beta / dt, -prm.gamma_max, prm.gamma_max)
    lateral = d * np.abs(np.sin(beta))
    along = np.clip(ex / dt, -prm.v_max, prm.v_max)
    curve = prm.gamma_max * d / (2.0 * np.maximum(np.abs(np.sin(beta)), 1e-12))
    v = np.where(
        lateral <= 0.5 * prm.arrive_tolerance,
        along,
        np.where(np.abs(beta) < np.pi / 4, np.sign(ex) * np.minimum(np.abs(along), curve), 0.0),
    )
    there = d <= prm.arrive_tolerance
    face = np.clip(wrap_angle(heading - poses[:, 2]) / dt, -prm.gamma_max, prm.gamma_max)
    return np.column_stack([np.where(there, 0.0, v), np.where(there, face, turn)])


def freeze_filter(params: SwarmParams) -> FreezeFilter:
    """The chapter's freeze and release (4.11)-(4.16) with this controller's steering and extensions."""
    prm = params
    if prm.steering == "turn-rate":

        def release_turn(sign: FloatArray) -> FloatArray:
            return np.asarray(-prm.gamma_max * sign, dtype=float)

        hold: Callable[[FloatArray], FloatArray] | None = (lambda w: w) if prm.rotate_when_frozen else None
    else:

        def release_turn(sign: FloatArray) -> FloatArray:
            # the steering angle away from the blocker, at the reverse speed
            return prm.turn_rate(np.asarray(-prm.v_rev), prm.gamma_max * sign)

        hold = None  # a car cannot turn while it stands
    rules = FreezeRules(
        v_rev=prm.v_rev,
        release_turn=release_turn,
        hold_turn=hold,
        cycles=prm.cycles,
        starvation_steps=prm.starvation_steps,
        min_release_steps=prm.min_release_steps,
    )
    return FreezeFilter(prm.safety, rules, per_vehicle=True)


class SwarmController:
    """The section-4 controller for ``m`` robots: batched PSO proposes, a safety filter disposes.

    It owns its state: the slot assignment (made at :meth:`reset`, made again when the formation
    changes), the warm start of every robot's swarm, the safety filter's memory and its random stream.

    Parameters
    ----------
    params : SwarmParams
    formation : MovingFormation
        The virtual robots (4.1).
    assignment : {"nearest", "hungarian", "bottleneck"}
        Slot assignment rule (docs/theory.md §8.2).
    rng : Generator
        The stream of the robots' swarms.
    safety : SafetyFilter, optional
        Default: the chapter's freeze and release, :func:`freeze_filter`.
    footprints : array_like, shape (m, 2), optional
        Vehicle length and width per robot; default ``params.safety.vehicle_length`` by 2 m.
    guard : Guard, optional
        The hard guard after the safety filter (always on); default: no obstacles, no site border.
    compiled_step : bool
        With the numba backend and the chapter's freeze: run the whole step in one compiled call
        (default, :mod:`~formationlab.control.swarm.fused`), or stage by stage as the numpy backend does
        (the same results; for checks).
    trigger : PatternTrigger, optional
        Change to its narrow pattern while the path ahead is narrower than the formation, and back after
        the passage (:mod:`~formationlab.control.swarm.passage`, docs/theory.md §13).
    """

    kind = "swarm"

    def __init__(
        self,
        params: SwarmParams,
        formation: MovingFormation,
        assignment: str,
        rng: np.random.Generator,
        safety: SafetyFilter | None = None,
        footprints: ArrayLike | None = None,
        guard: Guard | None = None,
        compiled_step: bool = True,
        trigger: PatternTrigger | None = None,
    ) -> None:
        self.p = params
        self.dt = params.dt
        self.formation = formation
        self.assignment_rule = assignment
        self.rng = rng
        #: robots whose slots are static or slow may take the terminal law (docs/swarm-control.md §10);
        #: the compiled step has no such law, so such runs go stage by stage on either backend
        self._terminal_on = params.terminal_radius > 0 and params.steering == "turn-rate"
        if self._terminal_on and not _slow_anywhere(formation, params.terminal_speed):
            self._terminal_on = False
        rules = params
        if self._terminal_on and params.starvation_steps == 0:
            rules = replace(params, starvation_steps=STATIC_STARVATION)
        self.safety: SafetyFilter = freeze_filter(rules) if safety is None else safety
        #: the static-slot changes to the freeze (§10) act on the controller's own freeze filter only; a
        #: filter given by the caller (ORCA, CBF, a test's recorder) is used as it is
        self._own_freeze = safety is None
        # the numba backend with the chapter's freeze runs the whole step in one compiled call
        self._fusable = compiled_step and safety is None and params.backend == "numba"
        self._fusable = self._fusable and not self._terminal_on
        self._terminal = np.zeros(0, dtype=bool)
        self._settled = np.zeros(0, dtype=bool)
        self._slow = np.zeros(0, dtype=bool)
        self._guard_run = np.zeros(0, dtype=np.int64)
        self._escape = np.zeros(0, dtype=np.int64)
        self._escape_dir = np.zeros(0)
        self._repeats: dict[tuple[int, int], int] = {}
        self._fused: FusedStep | None = None
        self._no_flags = (np.zeros(0, dtype=bool), np.zeros((0, 2), dtype=bool))
        self._speeds = np.zeros(0)
        turn = params.steering == "turn-rate"
        self.guard = Guard(params.dt, GuardSettings(turn_in_place=turn)) if guard is None else guard
        self._given_footprints = None if footprints is None else np.asarray(footprints, dtype=float)
        self.footprints = np.zeros((0, 2))
        self.options = PSOOptions(
            n_particles=params.particles,
            max_iter=params.iterations + 1,  # the initial evaluation plus G iterations
            w=params.w,
            c1_max=params.c1_max,
            c2_max=params.c2_max,
            max_reinit=0,
        )
        self._box_cache: tuple[FloatArray, FloatArray] | None = None
        self.slot_of = np.zeros(0, dtype=np.int64)
        self.first_assignment: Assignment | None = None
        self.u_prev = np.zeros((0, 2))
        self._n_changes = 0
        self._pending: list[Event] = []
        self.world: World | None = None
        self._stuck = np.zeros(0, dtype=np.int64)
        self._passage = None if trigger is None else Passage(trigger)
        self._first = formation

    def _assign(self, t: float, poses: FloatArray) -> Assignment:
        chosen = assign(poses, self.formation.at(t), self.assignment_rule)
        self.slot_of = chosen.slot
        self._pending += [
            Event(t, "duplicate_slot", tuple(robots), {"slot": slot}) for slot, robots in chosen.duplicates
        ]
        return chosen

    def reset(self, poses: ArrayLike) -> None:
        """Assign the slots for these start poses ``(m, 3)`` and clear the warm starts and the filter."""
        p = np.asarray(poses, dtype=float)
        m = p.shape[0]
        if self._passage is not None:
            self._passage.reset()
            self.formation = self._first
        if self.formation.slots.shape != (m, 2):
            raise ValueError(f"{m} vehicles need {m} slots, got {self.formation.slots.shape[0]}")
        self._pending = []
        self._n_changes = 0
        self.first_assignment = self._assign(0.0, p)
        self.u_prev = np.zeros((m, 2))
        self._stuck = np.zeros(m, dtype=np.int64)
        self._terminal = np.zeros(m, dtype=bool)
        self._settled = np.zeros(m, dtype=bool)
        self._slow = np.zeros(m, dtype=bool)
        self._guard_run = np.zeros(m, dtype=np.int64)
        self._escape = np.zeros(m, dtype=np.int64)
        self._escape_dir = np.zeros(m)
        self._repeats = {}
        self.safety.reset(m)
        self.guard.reset(m)
        given = self._given_footprints
        self.footprints = np.tile([self.p.safety.vehicle_length, 2.0], (m, 1)) if given is None else given
        g = self.guard.settings
        self.world = World.build(g.obstacles, g.site, self.footprints)  # the fitness keeps away from them
        # the compiled step's guard checks the ideal motion only: a motion model goes stage by stage
        self._fused = self._make_fused(m) if self._fusable and not self.guard.modelled else None
        #: the slot speeds the compiled step reads only when aiming at the intercept
        self._speeds = np.ascontiguousarray(self.formation.speeds, dtype=float)
        none_m, none_m2 = np.zeros(m, dtype=bool), np.zeros((m, 2), dtype=bool)
        none_m.flags.writeable = none_m2.flags.writeable = False
        self._no_flags = (none_m, none_m2)  # the compiled step's "nothing saturated", "nothing guarded"

    def _make_fused(self, m: int) -> FusedStep:
        """The compiled step for ``m`` robots with this controller's settings (fused.py)."""
        prm, opt, sp = self.p, self.options, self.p.safety
        g = self.guard.settings
        world = self.world
        consts = {
            "dt": prm.dt,
            "length": sp.vehicle_length,
            "weight": prm.angle_weight,
            "w": opt.w,
            "c1": opt.c1_max,
            "c2": opt.c2_max,
            "v_clamp": opt.v_clamp,
            "k_back": prm.k_back,
            "k_lat": prm.k_lat,
            "v_max": prm.v_max,
            "gamma_max": prm.gamma_max,
            "s_safe": sp.s_safe,
            "k_f": sp.k_f,
            "cone": sp.cone,
            "close_range": sp.close_range,
            "close_cone": sp.close_cone,
            "v_rev": prm.v_rev,
            "swap_tol": prm.swap_tolerance,
            "margin": g.margin,
            "world_site": math.inf if world is None else world.site,
            "world_weight": 0.0 if world is None else world.weight,
            "look": 0.0 if world is None else world.look,
            "guard_site": math.inf if g.site is None else g.site,
            "n_p": opt.n_particles,
            "n_moves": opt.max_iter - 1,
            "bicycle": prm.steering == "bicycle",
            "fast": prm.math == "fast",
            "relative": sp.bearing == "relative",
            "cycles": prm.cycles,
            "starvation": prm.starvation_steps,
            "min_release": prm.min_release_steps,
            "hold": prm.steering == "turn-rate" and prm.rotate_when_frozen,
            "swap_steps": prm.swap_steps,
            "per_vehicle": True,
            "world": world is not None,
            "intercept": prm.aim == "intercept",
        }
        check_stability(opt)
        empty = np.zeros(0)
        return FusedStep(
            consts,
            self.footprints,
            empty if world is None else world.circles,
            empty if world is None else world.edges,
            empty if world is None else world.reach,
            np.array([[*c, r] for c, r in self.guard.obstacle_bounds]).reshape(-1, 3),
        )

    @property
    def slot_speeds(self) -> FloatArray:
        """Speed of each robot's slot in the first assignment (m,)."""
        if self.first_assignment is None:
            raise RuntimeError("reset() the controller first")
        return np.asarray(self.formation.speeds, dtype=float)[self.first_assignment.slot]

    def _box(self, m: int) -> tuple[FloatArray, FloatArray]:
        """The search box (4.9)-(4.10) for ``m`` robots, ``(m, 2)`` lower and upper bounds."""
        if self._box_cache is None or self._box_cache[0].shape[0] != m:
            prm = self.p
            lo = np.tile([0.0, -prm.gamma_max], (m, 1))
            hi = np.tile([prm.v_max, prm.gamma_max], (m, 1))
            lo.flags.writeable = hi.flags.writeable = False
            self._box_cache = (lo, hi)
        return self._box_cache

    def propose(
        self,
        poses: FloatArray,
        target: FloatArray,
        d_now: FloatArray,
        ahead: FloatArray | None = None,
        on_slot: BoolArray | None = None,
    ) -> FloatArray:
        """Every robot's PSO (one batched call): the best ``(v, gamma)`` (m, 2) for the slots ``target``.

        ``ahead``: the intercept offsets of ``aim = "intercept"`` (:func:`step_terms`). ``on_slot``: the
        robots whose angle term aims at the slot itself, with no offset (static or slow slots).
        """
        prm, opt = self.p, self.options
        lo, hi = self._box(poses.shape[0])
        terms = step_terms(poses, target, d_now, prm.k_back, prm.k_lat, ahead)
        if on_slot is not None:
            terms[5:7, on_slot] = 0.0
        world = self.world
        if world is not None and not world_near(world, poses, prm.v_max * prm.dt):
            world = None  # no candidate can feel it this step: the term would add exactly 0
        length = prm.safety.vehicle_length
        bicycle = prm.steering == "bicycle"
        if prm.backend == "numba":
            check_stability(opt)
            consts = (prm.dt, length, prm.angle_weight, opt.w, opt.c1_max, opt.c2_max, opt.v_clamp)
            return _swarm_kernel.swarm_pso(
                terms,
                lo,
                hi,
                self.u_prev,
                self.rng,
                opt.n_particles,
                opt.max_iter,
                consts,
                bicycle,
                world,
                prm.math == "fast",
            )
        fast = prm.math == "fast"
        cost = cost_function(terms, prm.particles, prm.dt, length, prm.angle_weight, bicycle, world, fast)
        if prm.objective == "printed":  # maximise the fitness as (4.7)-(4.8) are printed (erratum E11)
            fitness = cost

            def cost(u: FloatArray) -> FloatArray:
                return -fitness(u)

        res = minimize(
            cost,
            lo,
            hi,
            options=opt,
            rng=self.rng,
            init=self.u_prev[:, None, :],  # warm start from the previous command (clipped to the box)
        )
        return np.asarray(res.x, dtype=float)

    def _terminal_phase(self, t: float, p: FloatArray, nxt: FloatArray, nominal: FloatArray) -> None:
        """Replace the swarm's answer by the terminal law for the robots near static or slow slots.

        A robot enters the phase nearer than ``terminal_radius`` to its slot at ``t + dt`` while that
        slot moves at most ``terminal_speed``, and leaves it beyond twice the radius or when the slot
        speeds up. ``nominal`` is changed in place.
        """
        prm = self.p
        d = np.hypot(nxt[:, 0] - p[:, 0], nxt[:, 1] - p[:, 1])
        slow = self.formation.speed_at(t + prm.dt)[self.slot_of] <= prm.terminal_speed
        near = d < prm.terminal_radius
        self._slow = slow
        self._terminal = slow & (near | (self._terminal & (d <= 2.0 * prm.terminal_radius)))
        facing = np.abs(wrap_angle(p[:, 2])) <= math.radians(prm.arrive_heading)
        self._settled = self._terminal & (d <= prm.arrive_tolerance) & facing
        idx = np.flatnonzero(self._terminal)
        if idx.size:
            nominal[idx] = terminal_commands(p[idx], nxt[idx], prm)

    def _repeated_deadlocks(self, t: float, p: FloatArray, events: tuple[Event, ...]) -> list[Event]:
        """Escalate a dead-lock of a pair on static or slow slots each time the same pair repeats it.

        On its second and every later dead-lock the pair swaps slots when that makes both robots nearer
        to the other's slot than the released robot is to its own, and lengthens the two distances by at
        most ``swap_tolerance`` (the test of :meth:`_swap_blocked`, tried both ways). When it cannot swap,
        the release runs ``ESCALATE`` steps longer per repeat (at most ``ESCALATE_MAX``) than the freeze
        filter would run it, so that the released robot backs farther out of the other's way each time.
        """
        prm = self.p
        slow = self.formation.speed_at(t + prm.dt)[self.slot_of] <= prm.terminal_speed
        slots = self.formation.at(t)
        out: list[Event] = []
        for e in events:
            if e.kind != "deadlock" or len(e.robots) != 2:
                continue
            r, j = int(e.robots[0]), int(e.robots[1])
            if not (slow[r] and slow[j]):
                continue
            pair = (min(r, j), max(r, j))
            repeat = self._repeats.get(pair, 0)
            self._repeats[pair] = repeat + 1
            if repeat == 0:
                continue
            if self._swap_pair(slots, p, r, j) or self._swap_pair(slots, p, j, r):
                a, b = int(self.slot_of[r]), int(self.slot_of[j])
                self._repeats[pair] = 0
                out.append(Event(t, "swap", (r, j), {"slots": [a, b]}))
            elif isinstance(self.safety, FreezeFilter) and r in self.safety.release_age:  # _own_freeze
                self.safety.release_age[r] = -min(ESCALATE * repeat, ESCALATE_MAX)
        return out

    def _swap_pair(self, slots: FloatArray, p: FloatArray, i: int, j: int) -> bool:
        """Swap the slots of ``i`` and ``j`` if the test of :meth:`_swap_blocked` allows it (from ``i``)."""
        si, sj = slots[self.slot_of[i]], slots[self.slot_of[j]]
        d_ii = float(np.hypot(*(p[i, :2] - si)))
        d_jj = float(np.hypot(*(p[j, :2] - sj)))
        d_ij = float(np.hypot(*(p[i, :2] - sj)))
        d_ji = float(np.hypot(*(p[j, :2] - si)))
        if not (d_ji < d_ii and d_ij < d_ii and d_ij + d_ji <= d_ii + d_jj + self.p.swap_tolerance):
            return False
        self.slot_of = self.slot_of.copy()
        self.slot_of[i], self.slot_of[j] = self.slot_of[j], self.slot_of[i]
        self._stuck[i] = self._stuck[j] = 0
        return True

    def _back_out(
        self,
        p: FloatArray,
        nominal: FloatArray,
        commands: FloatArray,
        frozen: BoolArray,
        block: Blocking | None,
    ) -> FloatArray:
        """Give frozen robots on static or slow slots their own command back where the freeze only stalls.

        * A robot of the terminal phase that backs away (``v < 0``): the freeze (4.15) stops a robot for
          what lies in the cone ahead of it, and a robot whose slot lies behind it backs away from all of
          that (a vehicle that overran its slot, another one settled in front of it).
        * A robot blocked only by settled robots, each at least ``static_s_safe L_i / 2`` away (the radius of
          :meth:`_freeze_context`): the close-range rule (``close_range``, any robot in the front
          half-plane) would hold it for ever beside a robot that stands on its slot.


        The guard checks these moves as any other.
        """
        back = frozen & self._terminal & (nominal[:, 0] < 0.0)
        settled = self._settled
        if block is not None and settled.any():
            sp = self.p.safety
            for i in np.flatnonzero(frozen & ~back & self._slow).tolist():
                row = block.row(i)
                if row.size and settled[row].all():
                    gap = np.hypot(p[row, 0] - p[i, 0], p[row, 1] - p[i, 1])
                    share = 0.5 * sp.s_safe * self._static_scale() * self.footprints[i, 0]
                    back[i] = bool((gap >= share).all())
        if not back.any():
            return commands
        out = commands.copy()
        out[back] = nominal[back]
        return out

    def _escape_guard(self, p: FloatArray, commands: FloatArray) -> FloatArray:
        """Drive a robot the guard has stopped ``GUARD_STALL`` steps in a row away from its neighbour.

        For robots on static or slow slots. Two robots side by side, each on the other's way (one on
        the other's slot), can hold each other for good through the guard alone: neither is frozen, so
        no release starts. The robot then
        drives ``ESCAPE_STEPS`` steps at ``max(v_rev, v_max / 2)`` without turning, forward when its
        nearest neighbour lies behind it and backward otherwise; the guard checks that move too.
        """
        start = np.flatnonzero((self._guard_run >= GUARD_STALL) & (self._escape == 0))
        for i in start.tolist():
            gap = np.hypot(p[:, 0] - p[i, 0], p[:, 1] - p[i, 1])
            gap[i] = np.inf
            j = int(np.argmin(gap))
            b = wrap_angle(math.atan2(p[j, 1] - p[i, 1], p[j, 0] - p[i, 0]) - p[i, 2])
            self._escape_dir[i] = 1.0 if abs(b) > math.pi / 2 else -1.0
            self._escape[i] = ESCAPE_STEPS
            self._guard_run[i] = 0
        active = self._escape > 0
        if not active.any():
            return commands
        out = commands.copy()
        out[active, 0] = self._escape_dir[active] * max(self.p.v_rev, 0.5 * self.p.v_max)
        out[active, 1] = 0.0
        self._escape[active] -= 1
        return out

    def _freeze_context(self, context: SafetyContext) -> SafetyContext:
        """The context of the chapter's freeze on static or slow slots: shorter lengths in (4.14).

        A robot whose slot is static or slow counts with ``static_s_safe / s_safe`` of its length, so
        its share of a pair's radius is ``static_s_safe L_i / 2``; a robot settled on its slot counts
        with length 0. The radius of a pair of two such robots is then ``static_s_safe L + k_f f_i``
        (6 m for 3 m vehicles with 2.0 instead of 7.5 m), of a pair with a settled one half of that: the
        robots that stand on their slots no longer close the 10 m gaps between slots to the others,
        and the guard still keeps every footprint apart. Other filters get the context as it is.
        """
        settled, scale = self._settled, self._static_scale()
        if not (self._terminal_on and self._own_freeze):
            return context
        if not (settled.any() or (scale != 1.0 and self._slow.any())):
            return context
        feet = context.footprints.copy()
        feet[self._slow, 0] *= scale
        feet[settled, 0] = 0.0
        return SafetyContext(feet, context.slot_distance)

    def _static_scale(self) -> float:
        """``static_s_safe / s_safe``: the factor of a static or slow slot's robot's length in (4.14)."""
        s_safe = self.p.safety.s_safe
        return self.p.static_s_safe / s_safe if s_safe > 0 else 1.0

    def _swap_blocked(
        self, t: float, p: FloatArray, frozen: NDArray[np.bool_], block: Blocking | None
    ) -> list[Event]:
        """Swap the slots of robots frozen ``swap_steps`` steps with a blocker on their way (from ``t + dt``).

        Robot ``i``, frozen by ``j``, takes ``j``'s slot and ``j`` takes ``i``'s when ``j`` is nearer to
        ``i``'s slot than ``i`` is, ``j``'s slot is nearer to ``i`` than its own, and the two distances
        together grow by at most ``swap_tolerance``. Robots are examined in order, each swaps at most
        once a step, and the counters of both restart.
        """
        self._stuck = np.where(frozen, self._stuck + 1, 0)
        if block is None:
            return []
        slots = self.formation.at(t)
        events: list[Event] = []
        done: set[int] = set()
        tol = self.p.swap_tolerance
        for i in np.flatnonzero(self._stuck >= self.p.swap_steps).tolist():
            if i in done:
                continue
            for j in block.row(i).tolist():
                if j in done:
                    continue
                si, sj = slots[self.slot_of[i]], slots[self.slot_of[j]]
                d_ii = float(np.hypot(*(p[i, :2] - si)))
                d_jj = float(np.hypot(*(p[j, :2] - sj)))
                d_ij = float(np.hypot(*(p[i, :2] - sj)))
                d_ji = float(np.hypot(*(p[j, :2] - si)))
                if d_ji < d_ii and d_ij < d_ii and d_ij + d_ji <= d_ii + d_jj + tol:
                    a, b = int(self.slot_of[i]), int(self.slot_of[j])
                    self.slot_of = self.slot_of.copy()
                    self.slot_of[i], self.slot_of[j] = b, a
                    self._stuck[i] = self._stuck[j] = 0
                    done |= {i, j}
                    events.append(Event(t, "swap", (i, j), {"slots": [b, a]}))
                    break
        return events

    def step(self, t: float, poses: ArrayLike) -> tuple[FloatArray, StepRecord]:
        """Commands ``(m, 2)`` as ``(v, omega)`` over ``[t, t + dt)``, and the step's record.

        The record's ``slots`` are the assigned virtual robots at ``t``; its events are the assignment's
        (``reassign``, ``duplicate_slot``) and the safety filter's.
        """
        if self.first_assignment is None:
            raise RuntimeError("reset() the controller with the start poses first")
        prm = self.p
        p = np.asarray(poses, dtype=float)
        if self._passage is not None:  # the world may change the pattern now (docs/theory.md §13)
            offsets, change = self._passage.update(t, self.formation.at(t), p, self.footprints)
            if offsets is not None and change is not None:
                self.formation = self.formation.changed_at(t, offsets)
                self._pending.append(change)
        changes = self.formation.change_times
        if self._n_changes < len(changes) and t >= changes[self._n_changes]:  # assign again (§8.2)
            self._n_changes += 1
            self._pending.append(Event(t, "reassign", ()))
            at = len(self._pending) - 1
            chosen = self._assign(t, p)
            self._pending[at] = Event(t, "reassign", tuple(chosen.slot.tolist()))
        if self._fused is not None:
            return self._step_fused(t, p)
        here = self.formation.at(t)[self.slot_of]
        nxt = self.formation.at(t + prm.dt)[self.slot_of]
        d_now = np.hypot(here[:, 0] - p[:, 0], here[:, 1] - p[:, 1])  # d^fi = f^ii (4.2), (4.13)
        ahead = None
        if prm.aim == "intercept":
            ahead = intercept_ahead(p, nxt, self.formation.speed_at(t + prm.dt)[self.slot_of], prm.v_max)
        on_slot = None
        if self._terminal_on:  # static or slow slots: the angle term aims at the slot itself (§10)
            slow = self.formation.speed_at(t + prm.dt)[self.slot_of] <= prm.terminal_speed
            on_slot = slow if slow.any() else None
        u_star = self.propose(p, nxt, d_now, ahead, on_slot)
        self.u_prev = u_star
        nominal = u_star.copy()
        if prm.steering != "turn-rate":
            nominal[:, 1] = prm.turn_rate(u_star[:, 0], u_star[:, 1])
        if self._terminal_on:
            self._terminal_phase(t, p, nxt, nominal)
        context = SafetyContext(self.footprints, d_now)
        out = self.safety.filter(t, p, nominal, self._freeze_context(context))
        commands = out.commands
        if self._terminal_on and self._own_freeze:
            commands = self._back_out(p, nominal, out.commands, out.frozen, out.block)
        if self._terminal_on and self._own_freeze:
            commands = self._escape_guard(p, commands)
        safe = self.guard.filter(t, p, commands, context)  # the last stage, always on
        if self._terminal_on and safe.changed is not None:
            self._guard_run = np.where(safe.changed & self._slow, self._guard_run + 1, 0)
        swaps = self._swap_blocked(t, p, out.frozen, out.block) if prm.swap_steps > 0 else []
        if self._terminal_on and self._own_freeze:
            swaps += self._repeated_deadlocks(t, p, out.events)
        events = (*self._pending, *out.events, *safe.events, *swaps)
        self._pending = []
        m = p.shape[0]
        record = StepRecord(
            t=t,
            nominal=nominal,
            saturated=np.zeros((m, 2), dtype=bool),
            frozen=out.frozen,
            released=out.released,
            events=events,
            slots=here,
            guarded=safe.changed,
        )
        return safe.commands, record

    def _step_fused(self, t: float, p: FloatArray) -> tuple[FloatArray, StepRecord]:
        """:meth:`step` in one compiled call (fused.py), with the same commands, record and events."""
        fused = self._fused
        if fused is None:
            raise RuntimeError("the compiled step is not set up")
        prm = self.p
        world = self.world
        near = world is not None and world_near(world, p, prm.v_max * prm.dt)
        slot_of = np.ascontiguousarray(self.slot_of, dtype=np.int64)
        if prm.swap_steps > 0:
            slot_of = slot_of.copy()  # the kernel swaps in place: our own copy
        slots_t = np.ascontiguousarray(self.formation.at(t))
        slots_n = np.ascontiguousarray(self.formation.at(t + prm.dt))
        speed_n = self._speeds
        if prm.aim == "intercept":
            speed_n = np.ascontiguousarray(self.formation.speed_at(t + prm.dt), dtype=float)
        out = fused(p, slots_t, slots_n, speed_n, slot_of, np.ascontiguousarray(self.u_prev), self.rng, near)
        values, flags, n_change, indptr, indices, news, pairs, clear = out
        u_star, nominal, here, d_now = values[:, 0:2], values[:, 2:4], values[:, 6:8], values[:, 8]
        cmd = values[:, 4:6].copy()
        hold, released = flags[0], flags[1]
        self.u_prev = u_star
        events: list[Event] = []
        if n_change:  # in the order FreezeFilter.filter reports them
            block = Blocking(p.shape[0], indptr, indices)
            for i in np.flatnonzero(flags[2]).tolist():
                events.append(Event(t, "freeze", (i, *block.row(i).tolist())))
            for i in np.flatnonzero(flags[3]).tolist():
                events.append(Event(t, "unfreeze", (i,)))
            for r, j, why in news.T.tolist():
                events.append(Event(t, "starvation" if why else "deadlock", (r, j)))
                events.append(Event(t, "release", (r,), {"blocker": j}))
            for i in np.flatnonzero(flags[4]).tolist():
                events.append(Event(t, "release_end", (i,)))
        none_m, none_m2 = self._no_flags
        guarded: BoolArray | None = none_m
        if not clear:  # the guard's first test failed: the guard decides, as in the staged step
            safe = self.guard.filter(t, p, cmd, SafetyContext(self.footprints, d_now))
            cmd, guarded = safe.commands, safe.changed
            events += safe.events
        if pairs.size:  # each robot swaps at most once a step: its new slot is the other's old one
            for k in range(0, pairs.size, 2):
                i, j = int(pairs[k]), int(pairs[k + 1])
                events.append(Event(t, "swap", (i, j), {"slots": [int(slot_of[i]), int(slot_of[j])]}))
            self.slot_of = slot_of
        record = StepRecord(
            t=t,
            nominal=nominal,
            saturated=none_m2,
            frozen=hold,
            released=released,
            events=(*self._pending, *events),
            slots=here,
            guarded=guarded,
        )
        self._pending = []
        return cmd, record
