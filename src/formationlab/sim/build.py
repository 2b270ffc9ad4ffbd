"""Build what a run needs from a scenario: its random streams, start poses and controller.

The one seeding boundary: a seed ``K`` becomes ``numpy.random.SeedSequence(K)``, spawned into three
independent streams, used for the initial poses, the controller (the swarm's PSO) and the tuner (the
lambda swarms, online or offline). A Generator given instead is spawned the same way. So the
controller's stream does not depend on how many numbers the start poses took.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from formationlab._typing import FloatArray
from formationlab.control.leader_follower import LeaderFollowerController
from formationlab.control.protocol import Controller
from formationlab.control.safety.guard import Guard, GuardSettings, start_conflicts
from formationlab.control.safety.methods import SafetySettings, SafetySettingsError, safety_method
from formationlab.control.safety.motion import MotionModel
from formationlab.control.safety.protocol import SafetyFilter
from formationlab.control.swarm.controller import SwarmController
from formationlab.control.tuning import OnlineTuner
from formationlab.core.geometry import wrap_angle
from formationlab.scenarios import AnyScenario, Scenario, ScenarioError, SwarmScenario
from formationlab.sim.offline import tune_offline

__all__ = [
    "Streams",
    "controller_for",
    "guard_for",
    "initial_poses",
    "motion_for",
    "safety_for",
    "streams",
    "swarm_initial_poses",
]


class Streams(NamedTuple):
    """The independent random streams of one run."""

    initial: np.random.Generator
    controller: np.random.Generator
    tuner: np.random.Generator


def streams(rng: int | np.random.Generator | None, default: int) -> tuple[int | None, Streams]:
    """``(seed to report, Streams)``: None means the scenario's seed; a Generator reports no seed."""
    if isinstance(rng, np.random.Generator):
        seed = None
        a, b, c = rng.spawn(3)
    else:
        seed = default if rng is None else int(rng)
        a, b, c = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(3))
    return seed, Streams(a, b, c)


def start_poses(scenario: AnyScenario, rng: np.random.Generator) -> FloatArray:
    """A scenario's start poses (N, 3), drawn from the initial-pose stream.

    Raises
    ------
    ScenarioError
        When footprints overlap at the start, or meet an obstacle or the site border.
    """
    if isinstance(scenario, SwarmScenario):
        out = swarm_initial_poses(scenario, rng)
        site: float | None = scenario.site
    else:
        out, site = initial_poses(scenario, rng), None
    conflicts = start_conflicts(out, scenario.vehicle_footprints, scenario.obstacles, site)
    if conflicts:
        from formationlab.scenarios._world import check_start

        check_start(scenario.source, conflicts)
    return out


def motion_for(scenario: AnyScenario) -> MotionModel | None:
    """How a scenario's robots carry out commands: ``[vehicles] accel``, ``[plant]``, ``pose_margin``.

    None: at once and exactly (the default, and every leader-follower scenario).
    """
    motion = getattr(scenario, "motion", None)
    return None if motion is None or motion.ideal else motion


def guard_for(scenario: AnyScenario) -> Guard:
    """The hard guard of a scenario's runs: its obstacles, for a swarm its site border and motion model."""
    if isinstance(scenario, SwarmScenario):
        turn = scenario.params.steering == "turn-rate"
        settings = GuardSettings(
            obstacles=scenario.obstacles,
            site=scenario.site,
            turn_in_place=turn,
            reverse=scenario.params.v_rev,
        )
        return Guard(scenario.dt, settings, motion_for(scenario))
    return Guard(scenario.dt, GuardSettings(obstacles=scenario.obstacles))


def build(
    scenario: AnyScenario, rng: int | np.random.Generator | None = None, t_final: float | None = None
) -> tuple[int | None, FloatArray, Controller, dict[str, Any]]:
    """``(seed, start poses, controller, run information)`` of a scenario run with this seed.

    Offline tuning (an experiment that uses the loop) runs here, before the run, and hands the
    controller a fixed lambda; the run information then holds its outcome.
    """
    seed, s = streams(rng, scenario.seed)
    start = start_poses(scenario, s.initial)
    info: dict[str, Any] = {}
    if isinstance(scenario, SwarmScenario):
        ctrl: Controller = SwarmController(
            scenario.params,
            scenario.formation,
            scenario.assignment,
            s.controller,
            safety=safety_for(scenario),  # None: the chapter's freeze
            footprints=scenario.vehicle_footprints,
            guard=guard_for(scenario),
            trigger=scenario.trigger,
        )
        return seed, start, ctrl, info
    spec = scenario.tuning
    info["tuning"] = spec.mode
    lam: Any = scenario.lam
    tuner = None
    if spec.mode == "offline":
        horizon = scenario.t_final if t_final is None else float(t_final)
        lam, info["offline"] = tune_offline(
            scenario.formation,
            scenario.path,
            start,
            dt=scenario.dt,
            t_final=horizon,
            bounds=scenario.bounds,
            spec=spec,
            rng=s.tuner,
            integrator=scenario.integrator,
            law=scenario.law,
        )
    elif spec.mode in ("literal", "one-step"):
        printed = scenario.law == "printed"
        tuner = OnlineTuner(spec.mode, spec.box, spec.options, scenario.bounds, scenario.dt, printed=printed)
    ctrl = LeaderFollowerController(
        scenario.formation,
        lam,
        scenario.bounds,
        scenario.law,
        tuner,
        path=scenario.path,
        dt=scenario.dt,
        rng=s.tuner,
        safety=safety_for(scenario),
        footprints=scenario.vehicle_footprints,
        guard=guard_for(scenario),
        trigger=scenario.trigger,
    )
    return seed, start, ctrl, info


def safety_for(scenario: AnyScenario) -> SafetyFilter | None:
    """The filter of a scenario's ``[safety] method``, built by its entry of ``control/safety/methods.py``.

    None: a swarm's freeze, which the controller builds itself from ``[swarm]``.
    """
    try:
        return safety_method(scenario.safety.method).build(_safety_settings(scenario))
    except SafetySettingsError as exc:
        raise ScenarioError(str(exc)) from None


def _safety_settings(scenario: AnyScenario) -> SafetySettings:
    """What the filter reads: a swarm's step, bounds and steering, a leader-follower's ``[bounds]``."""
    spec = scenario.safety
    if isinstance(scenario, SwarmScenario):
        p = scenario.params
        turn_rate = p.steering == "turn-rate"
        args = (p.dt, p.v_max, p.omega_max, p.v_rev, p.safety.vehicle_length)
        return SafetySettings(spec.method, "swarm", *args, turn_rate=turn_rate, options=spec.options)
    b = scenario.bounds
    rev = max(0.0, min(spec.v_rev, -b.v_min))  # the reverse speed within [bounds]
    args = (scenario.dt, b.v_max, b.omega_max, rev, spec.params.vehicle_length)
    return SafetySettings(
        spec.method,
        "leader-follower",
        *args,
        options=spec.options,
        freeze=spec.params,
        release_speed=spec.v_rev,
    )


def controller_for(
    scenario: AnyScenario, seed: int | np.random.Generator | None = None, *, t_final: float | None = None
) -> Controller:
    """The controller that ``formationlab run SCENARIO --seed K`` uses, in the state before its first step.

    Call ``reset(poses)`` with the start poses, then ``step(t, poses)``. Fed the poses that run recorded,
    in order, it returns the commands that run recorded. ``t_final`` matters only for offline tuning (it
    tunes over the run's duration).
    """
    return build(scenario, seed, t_final)[2]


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


def swarm_initial_poses(scenario: SwarmScenario, rng: np.random.Generator) -> FloatArray:
    """Start poses of a swarm scenario, shape (m, 3): given, or drawn in its start region.

    Positions are drawn uniformly in the region, at least ``min_start_separation`` from each other and
    ``slot_clearance`` from every slot (rejection sampling, docs/theory.md §9.3); headings ``U(-pi, pi)``.

    Raises
    ------
    ValueError
        When ``max(10000, 20 m)`` draws do not fit the vehicles in the region under these distances.
    """
    m = scenario.n_vehicles
    if scenario.poses is not None:
        out = np.array(scenario.poses, dtype=float)
        out[:, 2] = wrap_angle(out[:, 2])
        return out
    x0, x1, y0, y1 = scenario.region
    slots = scenario.formation.at(0.0)
    foot = scenario.vehicle_footprints
    rho = 0.5 * np.hypot(foot[:, 0], foot[:, 1])  # a vehicle of any heading lies in this disc
    clear = _clearance(scenario)
    pts: list[FloatArray] = []
    # placed points by grid cell: a point that can reject a draw lies in the 3 x 3 cells around it
    cell = 1.001 * max(scenario.min_start_separation, 2.0 * float(rho.max()), 1e-9)
    cells: dict[tuple[int, int], list[int]] = {}
    for _ in range(max(10_000, 20 * m)):
        p = np.array([rng.uniform(x0, x1), rng.uniform(y0, y1)])
        if scenario.slot_clearance > 0 and np.hypot(*(slots - p).T).min() < scenario.slot_clearance:
            continue
        k = len(pts)
        cx, cy = int(np.floor(p[0] / cell)), int(np.floor(p[1] / cell))
        near = [i for a in (-1, 0, 1) for b in (-1, 0, 1) for i in cells.get((cx + a, cy + b), ())]
        if near:
            idx = np.asarray(near, dtype=np.int64)
            d = np.hypot(*(np.asarray([pts[i] for i in near]) - p).T)
            if d.min() < scenario.min_start_separation or (d <= rho[idx] + rho[k]).any():
                continue
        if clear(p) <= rho[k]:
            continue
        pts.append(p)
        cells.setdefault((cx, cy), []).append(k)
        if len(pts) == m:
            break
    if len(pts) < m:
        raise ScenarioError(
            f"{scenario.source}: initial: cannot place {m} vehicles "
            f"{scenario.min_start_separation:g} m apart "
            f"in x {x0:g}..{x1:g}, y {y0:g}..{y1:g}; enlarge the region or lower min_separation"
        )
    return np.column_stack([np.asarray(pts), rng.uniform(-np.pi, np.pi, m)])


def _clearance(scenario: SwarmScenario) -> Any:
    """``point -> distance`` to the nearest obstacle or the site border (the start region's rejection)."""
    from formationlab.core.shapes import Circle, point_polygon_distance

    def clear(p: FloatArray) -> float:
        best = scenario.site - float(np.abs(p).max())
        for ob in scenario.obstacles:
            if isinstance(ob, Circle):
                d = float(np.hypot(p[0] - ob.x, p[1] - ob.y)) - ob.radius
            else:
                d = float(point_polygon_distance(p, ob.vertices))
            best = min(best, d)
        return best

    return clear
