"""The only time loop of formationlab: fixed step, zero-order hold (or RK4 for the continuous law)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from formationlab.core.assignment import assign
from formationlab.core.formations import Formation
from formationlab.core.geometry import wrap_angle
from formationlab.control.leader_follower import Law, LeaderFollowerController
from formationlab.core.models import Bounds, unicycle_rates, unicycle_step
from formationlab.core.paths import Path
from formationlab.results.leader import Result
from formationlab.control.swarm.controller import MovingFormation, SwarmController, SwarmParams
from formationlab.results.swarm import SwarmResult
from formationlab.control.tuning import OnlineTuner, TuningSpec, tune_offline

if TYPE_CHECKING:
    from formationlab.scenarios import Scenario, SwarmScenario

__all__ = [
    "MAX_ROBOT_SAMPLES",
    "Integrator",
    "Progress",
    "check_run_size",
    "initial_poses",
    "simulate",
    "simulate_formation",
    "simulate_swarm",
]

FloatArray = NDArray[np.float64]
Integrator = Literal["zoh", "rk4"]


#: Largest run accepted, in robot-samples (steps x robots): about 4 GiB of recorded arrays.
MAX_ROBOT_SAMPLES = 50_000_000


def check_run_size(n_robots: int, t_final: float, dt: float) -> int:
    """Number of steps of a run, or ValueError when the recorded arrays would not fit in memory.

    The limit is :data:`MAX_ROBOT_SAMPLES` robot-samples (each one 11 floats recorded).
    """
    steps = t_final / dt
    if not steps * n_robots <= MAX_ROBOT_SAMPLES:
        raise ValueError(
            f"t_final / dt = {steps:.3g} steps for {n_robots} robots is more than the "
            f"{MAX_ROBOT_SAMPLES:.0e} robot-samples a run may record; use a larger dt or a shorter t_final"
        )
    return max(1, round(steps))


@dataclass(frozen=True)
class Progress:
    """What a progress callback receives: step ``k`` of ``n_steps`` at simulated time ``t``."""

    k: int
    n_steps: int
    t: float


ProgressCallback = Callable[[Progress], None]


def simulate_formation(
    formation: Formation,
    path: Path,
    initial: ArrayLike,
    *,
    dt: float,
    t_final: float | None = None,
    lam: ArrayLike = (0.5, 0.5),
    bounds: Bounds | None = None,
    integrator: Integrator = "zoh",
    law: Law = "corrected",
    tolerance: float = 0.05,
    name: str = "custom",
    seed: int | None = None,
    callback: ProgressCallback | None = None,
    tuning: TuningSpec | None = None,
    rng: np.random.Generator | None = None,
) -> Result:
    """Simulate a leader-follower formation along a leader path.

    Parameters
    ----------
    formation : Formation
    path : Path
        The leader's commands; the leader's command over a step is the path's average over that step.
    initial : array_like, shape (N, 3)
        Initial poses, leader first.
    dt : float
        Step [s], > 0.
    t_final : float, optional
        Duration [s]; default the path's duration. The run has ``round(t_final / dt)`` steps.
    lam : array_like, shape (2,) or (N, 2)
        Error attenuation rates ``lambda_x, lambda_y`` (2.10).
    bounds : Bounds, optional
        Actuator limits; default none.
    integrator : {"zoh", "rk4"}
        ``"zoh"``: commands held over each step and integrated exactly (a digital controller).
        ``"rk4"``: the continuous-time closed loop (the law re-evaluated at every Runge-Kutta stage),
        for checking the continuous-time theory (2.10); the leader's command is still held per step.
    law : {"corrected", "printed"}
        Drive-command law, see :func:`formationlab.control.leader_follower.drive_command`.
    tolerance : float
        Position-error tolerance for the settling metrics [m].
    callback : callable, optional
        Called with a :class:`Progress` about 200 times over the run.
    tuning : TuningSpec, optional
        How lambda is chosen (section 3.5); default fixed ``lam``.
    rng : Generator, optional
        Random stream of the tuner's swarms; required for the ``literal``, ``one-step`` and ``offline``
        modes.

    Returns
    -------
    Result
    """
    if not dt > 0:
        raise ValueError(f"dt = {dt} must be > 0")
    horizon = path.duration if t_final is None else float(t_final)
    if not horizon > 0:
        raise ValueError(f"t_final = {horizon} must be > 0")
    if integrator not in ("zoh", "rk4"):
        raise ValueError(f"integrator = {integrator!r}: allowed 'zoh' or 'rk4'")
    n = formation.n_robots
    p0 = np.asarray(initial, dtype=float)
    if p0.shape != (n, 3):
        raise ValueError(f"initial poses must have shape ({n}, 3), got {p0.shape}")
    lim = bounds or Bounds()
    spec = tuning or TuningSpec()
    tuner: OnlineTuner | None = None
    extra: dict[str, object] = {"tuning": spec.mode}
    if spec.mode != "fixed" and rng is None:
        raise ValueError(f"tuning mode {spec.mode!r} needs rng")
    if spec.mode == "offline" and rng is not None:
        lam, extra["offline"] = tune_offline(
            formation,
            path,
            p0,
            dt=dt,
            t_final=horizon,
            bounds=lim,
            spec=spec,
            rng=rng,
            integrator=integrator,
            law=law,
        )
    elif spec.mode in ("literal", "one-step"):
        tuner = OnlineTuner(spec.mode, spec.box, spec.options, lim, dt, printed=law == "printed")
    ctrl = LeaderFollowerController(formation, lam, lim, law, tuner)
    n_steps = check_run_size(n, horizon, dt)
    t: FloatArray = np.arange(n_steps + 1, dtype=np.float64) * float(dt)
    lead_cmd = path.mean_command(t[:-1], t[1:])

    poses = np.empty((n_steps + 1, n, 3))
    commands = np.empty((n_steps, n, 2))
    errors = np.empty((n_steps + 1, n, 3))
    margin = np.empty((n_steps + 1, n))
    saturated = np.empty((n_steps, n, 2), dtype=bool)
    lam_used = np.empty((n_steps, n, 2))
    fallback = np.empty((n_steps, n), dtype=bool)
    fitness = np.empty((n_steps, n))
    poses[0] = p0
    every = max(1, n_steps // 200)

    for k in range(n_steps + 1):
        u0 = lead_cmd[min(k, n_steps - 1)]
        cmd, info = ctrl.step(float(t[k]), poses[k], u0, rng=rng)
        errors[k] = info["errors"]
        margin[k] = info["margin"]
        if k == n_steps:
            break
        commands[k] = cmd
        saturated[k] = info["saturated"]
        lam_used[k] = info["lam"]
        fallback[k] = info["tune_fallback"]
        fitness[k] = info["tune_fitness"]
        if integrator == "zoh":
            poses[k + 1] = unicycle_step(poses[k], cmd, dt)
        else:
            poses[k + 1] = _rk4(ctrl, float(t[k]), poses[k], cmd, u0, dt, lam_used[k])
        if callback is not None and (k % every == 0 or k == n_steps - 1):
            callback(Progress(k + 1, n_steps, float(t[k + 1])))

    return Result(
        scenario=name,
        seed=seed,
        dt=float(dt),
        tolerance=float(tolerance),
        t=t,
        poses=poses,
        commands=commands,
        errors=errors,
        margin=margin,
        saturated=saturated,
        parent=np.asarray(formation.parent, dtype=np.int64),
        offsets=np.asarray(formation.offsets, dtype=float),
        slots=formation.slots(),
        segments=np.asarray(path.segments, dtype=float),
        lam=lam_used,
        tune_fallback=fallback,
        tune_fitness=fitness,
        extra=extra,
    )


def _rk4(
    ctrl: LeaderFollowerController,
    t: float,
    pose: FloatArray,
    cmd0: FloatArray,
    u0: FloatArray,
    dt: float,
    lam: FloatArray,
) -> FloatArray:
    """One classical Runge-Kutta step of the closed loop; headings are integrated unwrapped.

    The rates chosen at the start of the step (by a tuner, if any) are held over its stages.
    """

    def rates(tt: float, p: FloatArray) -> FloatArray:
        c, _ = ctrl.step(tt, p, u0, info=False, lam=lam)
        return unicycle_rates(p, c)

    k1 = unicycle_rates(pose, cmd0)
    k2 = rates(t + dt / 2, pose + dt / 2 * k1)
    k3 = rates(t + dt / 2, pose + dt / 2 * k2)
    k4 = rates(t + dt, pose + dt * k3)
    out = pose + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    out[:, 2] = wrap_angle(out[:, 2])
    return out


def initial_poses(scenario: Scenario, rng: np.random.Generator) -> FloatArray:
    """Initial poses of a scenario, shape (N, 3); random parts drawn from ``rng``.

    Modes (``scenario.initial.mode``): ``"poses"`` uses the given follower poses; ``"slots"`` puts each
    follower on its slot behind the leader's start pose, displaced uniformly by up to
    ``position_jitter`` in x and y and ``heading_jitter`` in heading; ``"random"`` draws each follower
    at a distance ``U[d_min, d_max]`` from the leader in a uniform direction, heading ``U[lo, hi]``.
    """
    init = scenario.initial
    form = scenario.formation
    n = form.n_robots
    lead = np.asarray(scenario.leader_pose, dtype=float)
    out = np.empty((n, 3))
    out[0] = lead
    if init.mode == "poses":
        out[1:] = init.poses
    elif init.mode == "slots":
        slots = form.world_slots(lead)[1:]
        out[1:, :2] = slots + rng.uniform(-1.0, 1.0, (n - 1, 2)) * init.position_jitter
        out[1:, 2] = lead[2] + rng.uniform(-1.0, 1.0, n - 1) * init.heading_jitter
    else:
        d_min, d_max = init.distance
        r = rng.uniform(d_min, d_max, n - 1)
        ang = rng.uniform(-np.pi, np.pi, n - 1)
        out[1:, 0] = lead[0] + r * np.cos(ang)
        out[1:, 1] = lead[1] + r * np.sin(ang)
        out[1:, 2] = rng.uniform(init.heading[0], init.heading[1], n - 1)
    out[:, 2] = wrap_angle(out[:, 2])
    return out


def _seeded(rng: int | np.random.Generator | None, default: int) -> tuple[int | None, np.random.Generator]:
    """The one seeding boundary: ``(seed to report, Generator)``; None means the scenario's seed."""
    if rng is None:
        return default, np.random.default_rng(default)
    if isinstance(rng, np.random.Generator):
        return None, rng
    return int(rng), np.random.default_rng(int(rng))


def simulate(
    scenario: Scenario,
    *,
    rng: int | np.random.Generator | None = None,
    t_final: float | None = None,
    callback: ProgressCallback | None = None,
) -> Result:
    """Run a scenario.

    Parameters
    ----------
    scenario : Scenario
    rng : int, Generator or None
        Seed for the random initial poses; None uses ``scenario.seed``. ``np.random.default_rng`` is
        called once here; the same seed gives bit-identical results.
    t_final : float, optional
        Override of the scenario's duration.
    callback : callable, optional
        Progress callback, see :func:`simulate_formation`.
    """
    seed, gen = _seeded(rng, scenario.seed)
    start = initial_poses(scenario, gen)
    return simulate_formation(
        scenario.formation,
        scenario.path,
        start,
        dt=scenario.dt,
        t_final=scenario.t_final if t_final is None else t_final,
        lam=scenario.lam,
        bounds=scenario.bounds,
        integrator=scenario.integrator,
        law=scenario.law,
        tolerance=scenario.tolerance,
        name=scenario.name,
        seed=seed,
        callback=callback,
        tuning=scenario.tuning,
        rng=gen,
    )


def simulate_swarm(
    params: SwarmParams,
    formation: MovingFormation,
    initial: ArrayLike,
    *,
    t_final: float,
    rng: int | np.random.Generator | None = None,
    assignment: str = "hungarian",
    vehicle_width: float = 2.0,
    radius: float = 3.0,
    site: float = 70.0,
    name: str = "custom",
    seed: int | None = None,
    callback: ProgressCallback | None = None,
) -> SwarmResult:
    """Simulate the section-4 swarm controller: the time loop for :class:`SwarmController`.

    Parameters
    ----------
    params : SwarmParams
    formation : MovingFormation
        The virtual vehicles (4.1).
    initial : array_like, shape (m, 3)
        Start poses.
    t_final : float
    rng : int, Generator or None
        Random stream of the robots' swarms (``np.random.default_rng`` is called once here).
    assignment : {"nearest", "hungarian", "bottleneck"}
        Slot assignment (spec 8.2), computed once at the start.
    vehicle_width, radius, site : float
        Footprint width [m] (the length is ``params.safety.vehicle_length``), the "reached" radius [m] for
        the establishment time, and the site half-width [m] for departures.

    Returns
    -------
    SwarmResult
    """
    gen = np.random.default_rng(rng)
    p0 = np.asarray(initial, dtype=float)
    m = p0.shape[0]
    if formation.slots.shape != (m, 2):
        raise ValueError(f"{m} vehicles need {m} slots, got {formation.slots.shape[0]}")
    n_steps = check_run_size(m, t_final, params.dt)
    chosen = assign(p0, formation.at(0.0), assignment)
    first = chosen
    ctrl = SwarmController(params, formation, chosen.slot)
    mem = ctrl.initial_memory(m)
    t = np.arange(n_steps + 1, dtype=np.float64) * params.dt
    poses = np.empty((n_steps + 1, m, 3))
    commands = np.empty((n_steps, m, 2))
    slots = np.empty((n_steps + 1, m, 2))
    frozen = np.zeros((n_steps, m), dtype=bool)
    released = np.zeros((n_steps, m), dtype=bool)
    poses[0] = p0
    events: list[dict[str, Any]] = [
        {"t": 0.0, "type": "duplicate_slot", "robots": robots, "slot": slot}
        for slot, robots in chosen.duplicates
    ]
    was_frozen = np.zeros(m, dtype=bool)
    was_released = np.zeros(m, dtype=bool)
    every = max(1, n_steps // 200)
    changed = False
    for k in range(n_steps):
        tk = float(t[k])
        if not changed and tk >= formation.change_time:  # the formation changes: assign again (spec 8.2)
            changed = True
            chosen = assign(poses[k], formation.at(tk), assignment)
            ctrl = SwarmController(params, formation, chosen.slot)
            events.append({"t": tk, "type": "reassign", "robots": chosen.slot.tolist()})
            events += [
                {"t": tk, "type": "duplicate_slot", "robots": robots, "slot": slot}
                for slot, robots in chosen.duplicates
            ]
        cmd, mem, info = ctrl.step(tk, poses[k], mem, gen)
        slots[k] = info["slots"]
        frozen[k] = info["frozen"]
        released[k] = info["released"]
        for r in np.flatnonzero(frozen[k] & ~was_frozen):
            blockers = np.flatnonzero(info["block"][r]).tolist()
            events.append({"t": tk, "type": "freeze", "robots": [int(r), *blockers]})
        for r in np.flatnonzero(~frozen[k] & was_frozen & ~released[k]):
            events.append({"t": tk, "type": "unfreeze", "robots": [int(r)]})
        for r, j, why in info["new_releases"]:
            events.append({"t": tk, "type": why, "robots": [int(r), int(j)]})  # "deadlock" or "starvation"
            events.append({"t": tk, "type": "release", "robots": [int(r)], "blocker": int(j)})
        for r in np.flatnonzero(was_released & ~released[k]):
            events.append({"t": tk, "type": "release_end", "robots": [int(r)]})
        was_frozen, was_released = frozen[k], released[k]
        commands[k] = cmd
        poses[k + 1] = unicycle_step(poses[k], cmd, params.dt)
        if callback is not None and (k % every == 0 or k == n_steps - 1):
            callback(Progress(k + 1, n_steps, float(t[k + 1])))
    slots[-1] = formation.at(float(t[-1]))[chosen.slot]
    return SwarmResult(
        scenario=name,
        seed=seed,
        dt=params.dt,
        vehicle=(params.safety.vehicle_length, vehicle_width),
        radius=radius,
        v_max=params.v_max,
        site=site,
        t=t,
        poses=poses,
        commands=commands,
        slots=slots,
        frozen=frozen,
        released=released,
        assignment=chosen.slot,
        slot_speeds=np.asarray(formation.speeds, dtype=float)[first.slot],
        events=events,
        extra={"assignment_rule": assignment, "omega_max": params.omega_max},
    )


def swarm_initial_poses(scenario: SwarmScenario, rng: np.random.Generator) -> FloatArray:
    """Start poses of a swarm scenario, shape (m, 3): given, or drawn in its start region.

    Positions are drawn uniformly in the region, at least ``min_start_separation`` from each other and
    ``slot_clearance`` from every slot (rejection sampling, spec 9.3); headings ``U(-pi, pi)``.

    Raises
    ------
    ValueError
        When 10000 draws do not fit the vehicles in the region under these distances.
    """
    m = scenario.n_vehicles
    if scenario.poses is not None:
        out = np.array(scenario.poses, dtype=float)
        out[:, 2] = wrap_angle(out[:, 2])
        return out
    x0, x1, y0, y1 = scenario.region
    slots = scenario.formation.at(0.0)
    pts: list[FloatArray] = []
    for _ in range(10_000):
        p = np.array([rng.uniform(x0, x1), rng.uniform(y0, y1)])
        if scenario.slot_clearance > 0 and np.hypot(*(slots - p).T).min() < scenario.slot_clearance:
            continue
        if pts and np.hypot(*(np.asarray(pts) - p).T).min() < scenario.min_start_separation:
            continue
        pts.append(p)
        if len(pts) == m:
            break
    if len(pts) < m:
        raise ValueError(
            f"{scenario.source}: initial: cannot place {m} vehicles "
            f"{scenario.min_start_separation:g} m apart "
            f"in x {x0:g}..{x1:g}, y {y0:g}..{y1:g}; enlarge the region or lower min_separation"
        )
    return np.column_stack([np.asarray(pts), rng.uniform(-np.pi, np.pi, m)])


def simulate_swarm_scenario(
    scenario: SwarmScenario,
    *,
    rng: int | np.random.Generator | None = None,
    t_final: float | None = None,
    callback: ProgressCallback | None = None,
) -> SwarmResult:
    """Run a swarm scenario; the seed draws the start poses and then drives the robots' swarms."""
    seed, gen = _seeded(rng, scenario.seed)
    start = swarm_initial_poses(scenario, gen)
    return simulate_swarm(
        scenario.params,
        scenario.formation,
        start,
        t_final=scenario.t_final if t_final is None else t_final,
        rng=gen,
        assignment=scenario.assignment,
        vehicle_width=scenario.vehicle_width,
        radius=scenario.radius,
        site=scenario.site,
        name=scenario.name,
        seed=seed,
        callback=callback,
    )
