"""formationlab against navground and IR-SIM on the same static-slot and moving-slot tasks (issue 23, item 5).

Run from the repository root (``pip install -e '.[peers]'`` for the two peers; without them only
formationlab runs and each peer is reported as skipped, with the reason)::

    python benchmarks/compare_peers.py [--sizes 7 50 200] [--tasks static moving] [--seeds 3] [--quick]
        [--json runs/peers.json]

**The tasks.** The navigation built-ins ``static-7``, ``static-50``, ``static-200`` (7 vehicles on a line,
50 and 200 on a grid, slots 10 m apart, random starts at least 8 m apart, 3 m x 2 m unicycles at 2 m/s and
0.4 rad/s, dt 0.25 s): ``static`` as they are, ``moving`` with the chapter's slot speeds 0.40-0.55 m/s
along +x (and a site and duration that fit the drift). formationlab runs the scenario; its start poses and
its slot assignment at t = 0 are handed to each peer, which drives every vehicle to that slot (static) or
chases it (moving: the target is moved to the slot's place at every step). Seeds 401 on (used by no test
and no other table).

**The peers.** navground 0.7 (its ORCA behaviour in its own ``World``, ``Ahead`` kinematics: forward
speed up to 2 m/s, turn rate up to 0.4 rad/s) and IR-SIM 2.12 (a ``diff`` robot group under its ``orca``
group behaviour, headless, ``collision_mode = "unobstructed"`` so that its simulator does not stop a
robot that touches another and the judge sees what the planner did; reverse speed down to -0.5 m/s as
formationlab's ``v_rev``). Both see each vehicle as a disc of the rectangle's half diagonal (1.80 m).
navground stops within 0.1 m of its target (its tolerance). IR-SIM's ORCA group never stops at a goal by
itself, so the loop holds a robot within 0.3 m of its slot (:data:`IRSIM_TOLERANCE`).

**One judge** (:func:`judge`) for every tool, from the recorded samples only: each step is rebuilt as the
motion the tool's own integrator applies (:func:`motion_track`: an arc of constant speed and turn rate for
formationlab and navground, whose poses move along the chord at the mid-step heading; a straight move at the
start heading and then a turn in place for IR-SIM, whose update is Euler's), and formationlab's own checks
run on it: :func:`~formationlab.results.summary.pair_pass` for rectangle overlaps at the samples and
:func:`~formationlab.results.summary.inside_steps` for contact inside the steps. Then the time until every
vehicle is within 0.5 m of its slot (and within 3 m, the chapter's radius), the final mean and largest
distance, and the cost per robot-step of each tool's simulation loop, timed in this process.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import io
import json
import math
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import formationlab as fl
from formationlab.core.geometry import wrap_angle
from formationlab.core.models import unicycle_step
from formationlab.results.bounds import swarm_lower_bound
from formationlab.results.summary import inside_steps, pair_pass
from formationlab.sim.simulation import Simulation

HERE = Path(__file__).resolve().parent
#: The navigation built-ins (docs/scenarios.md, "Navigation: static slots from random starts").
FILES = {7: "static-7", 50: "static-50", 200: "static-200"}
#: The moving task: the chapter's slot speeds; the site leaves room for the slots' drift over t_final.
MOVING = {"formation.speed_first": 0.40, "formation.speed_last": 0.55}
MOVING_SITE = {7: 160.0, 50: 160.0, 200: 210.0}
MOVING_T = {7: 120.0, 50: 150.0, 200: 180.0}
QUICK_T = 20.0
RADII = (0.5, 3.0)
#: The disc each peer plans with: half the diagonal of the 3 m x 2 m rectangle.
DISC = 0.5 * math.hypot(3.0, 2.0)
TOLERANCE = 0.1
#: IR-SIM's ORCA group drives at full speed (0.5 m a step) until its goal and never stops there by itself:
#: the loop clears the goal of a robot within this distance (ORCA then holds it, and only moves it to let
#: others pass) and gives it back once the robot is farther (pushed off, or its slot moved on).
IRSIM_TOLERANCE = 0.3
SEED0 = 401


@dataclass
class Task:
    """One task as formationlab set it up: what every tool starts from and drives to."""

    name: str
    size: int
    seed: int
    t: np.ndarray  # (T,)
    start: np.ndarray  # (N, 3)
    targets: np.ndarray  # (T, N, 2): each vehicle's slot at t = 0, carried along with the formation
    footprints: np.ndarray  # (N, 2)
    v_max: float
    omega_max: float
    v_rev: float
    bound: float  # formationlab's lower bound on the time until all are within 0.5 m


@dataclass
class Run:
    """One tool's recorded run: samples, the slot each vehicle was driving to, and its loop's time."""

    tool: str
    poses: np.ndarray  # (T, N, 3)
    slots: np.ndarray  # (T, N, 2)
    model: str  # "arc" or "euler": how the tool integrates a step
    seconds: float


def overrides(task: str, size: int, quick: bool) -> dict[str, Any]:
    """The scenario overrides of a task: radius 0.5 m for the bound, and the moving task's settings."""
    out: dict[str, Any] = {"swarm.radius": 0.5}
    if task == "moving":
        out.update(MOVING)
        out.update({"swarm.site": MOVING_SITE[size], "t_final": MOVING_T[size]})
    if quick:
        out["t_final"] = QUICK_T
    return out


def run_formationlab(task: str, size: int, seed: int, quick: bool) -> tuple[Task, Run]:
    """formationlab on the task; its start, assignment and slot motion define the task for the peers."""
    scenario = fl.load_scenario(FILES[size], overrides=overrides(task, size, quick))
    t0 = time.perf_counter()
    result = Simulation(scenario, seed).run()
    seconds = time.perf_counter() - t0
    slots = np.asarray(result["slots"], dtype=float)
    speeds = np.asarray(result["slot_speeds"], dtype=float)
    t = np.asarray(result.t, dtype=float)
    targets = np.repeat(slots[:1], t.size, axis=0)
    targets[..., 0] += speeds[None, :] * (t - t[0])[:, None]
    meta = result.meta
    spec = Task(
        name=task,
        size=size,
        seed=seed,
        t=t,
        start=np.asarray(result.poses[0], dtype=float),
        targets=targets,
        footprints=np.asarray(result.footprints, dtype=float),
        v_max=float(meta["v_max"]),
        omega_max=float(meta["omega_max"]),
        v_rev=float(meta["v_rev"]),
        bound=swarm_lower_bound(result),
    )
    return spec, Run("formationlab", np.asarray(result.poses, float), result.world_slots(), "arc", seconds)


def _navground_world(task: Task) -> tuple[Any, list[Any]]:
    """A navground ``World`` with one ORCA agent per vehicle at formationlab's start."""
    from navground import core, sim

    world = sim.World()
    agents = []
    for pose, goal in zip(task.start, task.targets[0], strict=True):
        behavior = core.Behavior.make_type("ORCA")
        kinematics = core.Kinematics.make_type("Ahead")
        kinematics.max_speed, kinematics.max_angular_speed = task.v_max, task.omega_max
        sensing = sim.state_estimations.BoundedStateEstimation(range=30.0)
        agent = sim.Agent(radius=DISC, behavior=behavior, kinematics=kinematics, state_estimations=[sensing])
        agent.pose = core.Pose2((float(pose[0]), float(pose[1])), float(pose[2]))
        behavior.optimal_speed = task.v_max
        behavior.target = core.Target.Point((float(goal[0]), float(goal[1])), TOLERANCE)
        world.add_agent(agent)
        agents.append(agent)
    return world, agents


def run_navground(task: Task) -> Run:
    """navground's ORCA behaviour on the task; the targets move with the slots (moving task)."""
    from navground import core

    world, agents = _navground_world(task)
    poses = np.empty((task.t.size, task.size, 3))
    moving = task.name == "moving"
    seconds = 0.0
    for k in range(task.t.size):
        poses[k] = [(a.position[0], a.position[1], a.orientation) for a in agents]
        if k + 1 == task.t.size:
            break
        if moving:
            for a, goal in zip(agents, task.targets[k], strict=True):
                a.behavior.target = core.Target.Point((float(goal[0]), float(goal[1])), TOLERANCE)
        t0 = time.perf_counter()
        world.update(float(task.t[k + 1] - task.t[k]))
        seconds += time.perf_counter() - t0
    poses[..., 2] = wrap_angle(poses[..., 2])
    return Run("navground", poses, task.targets, "arc", seconds)


def _irsim_world(task: Task, folder: str) -> Any:
    """An IR-SIM environment (headless) with one ``diff`` robot group under its ``orca`` behaviour."""
    import yaml

    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        import irsim  # it tries (and reports) window toolkits for its plots; none is needed headless

    half = float(np.abs(task.targets[..., :2]).max() + np.abs(task.start[:, :2]).max()) + 50.0
    robot = {
        "number": task.size,
        "distribution": {"name": "manual"},
        "kinematics": {"name": "diff"},
        "shape": {"name": "circle", "radius": DISC},
        "state": task.start.tolist(),
        "goal": [[float(x), float(y), 0.0] for x, y in task.targets[0]],
        "vel_max": [task.v_max, task.omega_max],
        "vel_min": [-task.v_rev, -task.omega_max],
        "goal_threshold": IRSIM_TOLERANCE,
        "group_behavior": {"name": "orca"},
    }
    dt = float(task.t[1] - task.t[0])
    world = {"height": 2 * half, "width": 2 * half, "offset": [-half, -half], "step_time": dt}
    world["collision_mode"] = "unobstructed"
    path = Path(folder) / "world.yaml"
    path.write_text(yaml.safe_dump({"world": world, "robot": [robot]}))
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        return irsim.make(str(path), display=False, headless=True, log_level="ERROR")


def run_irsim(task: Task) -> Run:
    """IR-SIM's ORCA group behaviour on the task; the goals move with the slots (moving task)."""
    with tempfile.TemporaryDirectory() as folder:
        env = _irsim_world(task, folder)
    robots = env.robot_list
    poses = np.empty((task.t.size, task.size, 3))
    seconds = 0.0
    for k in range(task.t.size):
        poses[k] = [r.state[:3, 0] for r in robots]
        if k + 1 == task.t.size:
            break
        near = np.hypot(*(poses[k, :, :2] - task.targets[k]).T) < IRSIM_TOLERANCE
        for r, goal, held in zip(robots, task.targets[k], near, strict=True):
            r.set_goal(None if held else [float(goal[0]), float(goal[1]), 0.0])
        t0 = time.perf_counter()
        env.step()
        seconds += time.perf_counter() - t0
    return Run("IR-SIM", poses, task.targets, "euler", seconds)


def arc_commands(poses: np.ndarray, dt: np.ndarray) -> np.ndarray:
    """The constant (v, omega) of each step whose arc joins its two samples in heading and chord length.

    ``poses`` (T, N, 3), ``dt`` (T-1,); the result (T-1, N, 2). The sign of v is that of the chord along
    the mid-step heading.
    """
    a, b = poses[:-1], poses[1:]
    h = dt[:, None]
    dtheta = wrap_angle(b[..., 2] - a[..., 2])
    d = b[..., :2] - a[..., :2]
    mid = a[..., 2] + 0.5 * dtheta
    along = d[..., 0] * np.cos(mid) + d[..., 1] * np.sin(mid)
    half = 0.5 * dtheta
    sinc = np.where(np.abs(half) > 1e-12, np.sin(half) / np.where(half == 0, 1.0, half), 1.0)
    return np.stack([along / (h * sinc), dtheta / h], axis=-1)


def motion_track(t: np.ndarray, poses: np.ndarray, model: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Samples, times and commands of the motion a tool applies between its samples.

    ``arc``: each step is the arc of :func:`arc_commands` from the step's first sample, over the whole
    step; its end (the recorded next sample to rounding: navground keeps float32, about 5e-5 m) follows,
    then a hold of zero length to the recorded sample. ``euler``: each step is a straight move at the start
    heading to the next position, then a turn in place to the next heading, each over half the step (so
    each at twice the step's speed: the same path). Every other row of the result is a recorded sample,
    and each sub-step's command ends exactly at the row after it, so that
    :func:`~formationlab.results.summary.inside_steps` checks the whole motion.
    """
    dt = np.diff(t)
    if model == "arc":
        u = arc_commands(poses, dt)
        mid = _held(poses[:-1], u, dt)
        second = np.zeros_like(u)
        gaps = (dt, np.zeros_like(dt))
    elif model == "euler":
        d = poses[1:, :, :2] - poses[:-1, :, :2]
        head = poses[:-1, :, 2]
        v = d[..., 0] * np.cos(head) + d[..., 1] * np.sin(head)
        u = np.stack([2.0 * v / dt[:, None], np.zeros_like(v)], axis=-1)
        mid = np.concatenate([poses[1:, :, :2], head[..., None]], axis=-1)
        turn = 2.0 * wrap_angle(poses[1:, :, 2] - head) / dt[:, None]
        second = np.stack([np.zeros_like(turn), turn], axis=-1)
        gaps = (0.5 * dt, 0.5 * dt)
    else:
        raise ValueError(f"unknown motion model {model!r}")
    return _interleave(t, poses, mid, u, second, gaps)


def _held(start: np.ndarray, u: np.ndarray, dt: np.ndarray) -> np.ndarray:
    """The end of each step's arc, ``start`` (T-1, N, 3) under ``u`` for ``dt`` (T-1,)."""
    return np.stack([unicycle_step(start[k], u[k], float(dt[k])) for k in range(dt.size)])


def _interleave(
    t: np.ndarray,
    poses: np.ndarray,
    mid: np.ndarray,
    first: np.ndarray,
    second: np.ndarray,
    gaps: tuple[np.ndarray, np.ndarray],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sample k, the step's middle pose, sample k + 1, ...: times, poses and the two commands per step."""
    n_steps = t.size - 1
    track = np.empty((2 * n_steps + 1, *poses.shape[1:]))
    track[0::2], track[1::2] = poses, mid
    cmds = np.empty((2 * n_steps, *first.shape[1:]))
    cmds[0::2], cmds[1::2] = first, second
    times = np.empty(2 * n_steps + 1)
    times[0] = t[0]
    times[1::2] = t[:-1] + gaps[0]
    times[2::2] = times[1::2] + gaps[1]
    return times, track, cmds


def _first_within(dist: np.ndarray, t: np.ndarray, radius: float) -> float | None:
    """The first sample's time at which every vehicle is within ``radius`` (None: never)."""
    inside = np.all(dist < radius, axis=1)
    return float(t[int(np.argmax(inside))]) if inside.any() else None


def judge(t: np.ndarray, run: Run, footprints: np.ndarray) -> dict[str, Any]:
    """The one judge of every tool's run: contacts, time to form, final distances (module docstring)."""
    times, track, cmds = motion_track(t, run.poses, run.model)
    samples, separation = pair_pass(run.poses, footprints)
    middles = pair_pass(track[1::2], footprints)[0] if run.model == "euler" else 0
    inside = inside_steps(times, track, cmds, footprints)
    dist = np.hypot(*(run.poses[..., :2] - run.slots).transpose(2, 0, 1))
    final = dist[-1]
    out: dict[str, Any] = {
        "overlap_samples": int(samples + middles),
        "inside_steps": int(inside),
        "min_separation": float(separation),
        "final_mean": float(final.mean()),
        "final_max": float(final.max()),
        "within_0.5_at_end": int((final < 0.5).sum()),
    }
    for radius in RADII:
        out[f"time_{radius}"] = _first_within(dist, t, radius)
    return out


def _peers() -> dict[str, Callable[[Task], Run] | str]:
    """Each peer's runner, or the reason it cannot run here."""
    out: dict[str, Callable[[Task], Run] | str] = {}
    for name, module, runner in (
        ("navground", "navground.sim", run_navground),
        ("IR-SIM", "irsim", run_irsim),
    ):
        try:
            importlib.import_module(module)
            out[name] = runner
        except ImportError as exc:
            out[name] = f"not installed ({exc}); pip install -e '.[peers]'"
    return out


def measure(task: str, size: int, seed: int, quick: bool) -> list[dict[str, Any]]:
    """Every tool on one task and seed, judged by :func:`judge`: one row per tool."""
    spec, own = run_formationlab(task, size, seed, quick)
    runs: list[Run | tuple[str, str]] = [own]
    for name, runner in _peers().items():
        runs.append((name, runner) if isinstance(runner, str) else runner(spec))
    rows = []
    for run in runs:
        row: dict[str, Any] = {"task": task, "size": size, "seed": seed, "bound": spec.bound}
        if isinstance(run, tuple):
            rows.append({**row, "tool": run[0], "skipped": run[1]})
            continue
        steps = (spec.t.size - 1) * size
        row.update(tool=run.tool, us_per_robot_step=1e6 * run.seconds / steps)
        rows.append({**row, **judge(spec.t, run, spec.footprints)})
    return rows


def _cell(values: list[float | None], fmt: str) -> str:
    """Median (and worst) of a column over seeds; ``never`` counts as infinite."""
    xs = [math.inf if v is None else v for v in values]
    med, worst = float(np.median(xs)), max(xs)
    text = "never" if math.isinf(med) else format(med, fmt)
    if len(xs) > 1:
        text += " (" + ("never" if math.isinf(worst) else format(worst, fmt)) + ")"
    return text


def table(rows: list[dict[str, Any]]) -> str:
    """The Markdown table of the rows: one line per task, size and tool, medians (worst) over seeds."""
    head = (
        "| task | vehicles | tool | seeds | bound [s] | all within 0.5 m [s] | all within 3 m [s] "
        "| final mean [m] | final max [m] | overlap samples | contact inside steps | µs per robot-step |"
    )
    lines = [head, "|" + "---|" * 12]
    order = {"formationlab": 0, "navground": 1, "IR-SIM": 2}
    keys = sorted({(r["task"], r["size"], r["tool"]) for r in rows}, key=lambda k: (k[0], k[1], order[k[2]]))
    for task, size, tool in keys:
        group = [r for r in rows if (r["task"], r["size"], r["tool"]) == (task, size, tool)]
        if "skipped" in group[0]:
            lines.append(f"| {task} | {size} | {tool} | skipped: {group[0]['skipped']} |" + " |" * 8)
            continue
        col = {key: [r[key] for r in group] for key in group[0]}
        lines.append(
            f"| {task} | {size} | {tool} | {len(group)} | {_cell(col['bound'], '.2f')} "
            f"| {_cell(col['time_0.5'], '.2f')} | {_cell(col['time_3.0'], '.2f')} "
            f"| {_cell(col['final_mean'], '.3f')} | {_cell(col['final_max'], '.3f')} "
            f"| {sum(col['overlap_samples'])} | {sum(col['inside_steps'])} "
            f"| {_cell(col['us_per_robot_step'], '.1f')} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    """Run, print each row as JSON and the table; see the module docstring."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[7, 50, 200], choices=sorted(FILES))
    parser.add_argument("--tasks", nargs="+", default=["static", "moving"], choices=["static", "moving"])
    parser.add_argument("--seeds", type=int, default=3, help="seeds 401, 402, ...")
    parser.add_argument("--quick", action="store_true", help=f"{QUICK_T:g} s runs (a smoke test)")
    parser.add_argument("--json", type=Path, help="also write every row to this file")
    args = parser.parse_args(argv)
    rows: list[dict[str, Any]] = []
    for task in args.tasks:
        for size in args.sizes:
            for seed in range(SEED0, SEED0 + args.seeds):
                for row in measure(task, size, seed, args.quick):
                    print(json.dumps(row), flush=True)
                    rows.append(row)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    print(table(rows))
    return rows


if __name__ == "__main__":
    main()
