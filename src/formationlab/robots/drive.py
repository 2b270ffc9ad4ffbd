"""The live loop: a scenario's controller in real time against robots behind a :class:`Link`.

Each control period (the scenario's ``dt``) the loop reads the newest pose of every robot, steps the
controller (:func:`formationlab.controller_for`), clips the commands to the scenario's bounds and to each
robot's own limits, and sends them. It records what really happened (measured poses, sent commands, the
controller's channels, per-cycle timing) in the same :class:`~formationlab.results.trajectory.Trajectory`
a simulation returns, so the claims, ``show`` and ``plot`` work on it. docs/robots.md describes it.

Timing: cycle ``k`` is due at ``t0 + k dt`` on the monotonic clock. A cycle that starts after its deadline
is counted as late; when the loop has fallen more than a whole period behind, the missed cycles are
skipped (counted, recorded as repeats of the previous sample and flagged in ``cycle_skipped``), never
queued up.

Safety: when a robot's newest pose is older than ``stale`` seconds (or it never reported), every robot is
commanded to stop and the run ends with :attr:`DriveResult.reason` set (exit 3 on the command line).
However the loop ends (the duration is over, a stale pose, Ctrl-C or SIGTERM, an error), every robot is
sent a stop and the links are closed.
"""

from __future__ import annotations

import math
import signal
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from types import FrameType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from formationlab._errors import Param, naming
from formationlab._typing import FloatArray
from formationlab.control.protocol import STATE_CHANNELS
from formationlab.control.safety.guard import start_conflicts
from formationlab.results.trajectory import Trajectory
from formationlab.robots.link import Link, LinkError, PoseSample, PoseSource, RobotLimits, compose, relative
from formationlab.scenarios import AnyScenario, SwarmScenario
from formationlab.sim.simulation import Simulation

__all__ = ["DriveResult", "Interrupted", "command_bounds", "drive"]

#: Channels of a live run besides the controller's: per cycle, shape (T - 1,) or (T - 1, N).
TIMING_CHANNELS = ("cycle_lateness", "cycle_period", "cycle_compute", "cycle_skipped", "pose_age")


class Interrupted(Exception):
    """Raised inside the loop by SIGINT or SIGTERM: stop the robots, close the links, write the run."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


@dataclass
class DriveResult:
    """What a live run produced.

    Attributes
    ----------
    result : Trajectory
        The recorded run, up to where it ended; its ``meta["live"]`` holds the timing summary.
    status : str
        ``"done"`` (the duration is over), ``"stale"`` (a pose was too old: exit 3) or ``"interrupted"``.
    reason : str
        One line on why the run ended.
    live : dict
        The timing summary: loop period and lateness percentiles [ms], late and skipped cycles, the
        oldest pose used, clipped commands, the link's counters.
    """

    result: Trajectory
    status: str
    reason: str
    live: dict[str, Any] = field(default_factory=dict)


def command_bounds(scenario: AnyScenario, limits: Sequence[RobotLimits]) -> FloatArray:
    """Per robot ``(v_lo, v_hi, omega_max)``, shape (N, 3): the scenario's bounds within the robot's own."""
    if isinstance(scenario, SwarmScenario):
        p = scenario.params
        lo, hi, w = -p.v_rev if p.v_rev > 0 else 0.0, p.v_max, p.omega_max
    else:
        b = scenario.bounds
        lo, hi, w = b.v_min, b.v_max, b.omega_max
    out = np.empty((len(limits), 3))
    for i, lim in enumerate(limits):
        out[i] = (max(lo, -lim.v_max), min(hi, lim.v_max), min(w, lim.omega_max))
    return out


@contextmanager
def _signals_raise() -> Iterator[None]:
    """Within the block SIGINT and SIGTERM raise :class:`Interrupted` (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: FrameType | None) -> None:
        raise Interrupted(signum)

    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def _wait_first(source: PoseSource, timeout: float, clock: Callable[[], float]) -> list[PoseSample]:
    """Every robot's first report, or LinkError naming the robots still silent after ``timeout`` s."""
    end = clock() + timeout
    while True:
        got = source.latest()
        if all(s is not None for s in got):
            return [s for s in got if s is not None]
        if clock() >= end:
            silent = [n for n, s in zip(source.names, got, strict=True) if s is None]
            raise LinkError(f"no pose from {', '.join(silent)} within {timeout:g} s")
        time.sleep(0.005)


class _Frames:
    """Poses from a source into the scenario frame.

    A link reports odometry: robot ``i``'s first report is placed at ``initial[i]`` and later reports
    follow by their motion relative to it. An external source reports in the scenario frame already.
    """

    def __init__(self, first: list[PoseSample], initial: FloatArray | None) -> None:
        self.first = [s.pose for s in first]
        self.initial = None if initial is None else [tuple(map(float, p)) for p in initial]

    def __call__(self, samples: Sequence[PoseSample]) -> FloatArray:
        out = np.empty((len(samples), 3))
        for i, s in enumerate(samples):
            if self.initial is None:
                out[i] = s.pose
            else:
                p0 = self.initial[i]
                out[i] = compose((p0[0], p0[1], p0[2]), relative(self.first[i], s.pose))
        return out


def _percentiles(values: FloatArray, scale: float = 1e3) -> dict[str, float]:
    if values.size == 0:
        return {"p50": 0.0, "p99": 0.0, "max": 0.0}
    return {
        "p50": float(np.percentile(values, 50) * scale),
        "p99": float(np.percentile(values, 99) * scale),
        "max": float(values.max() * scale),
    }


def drive(
    scenario: AnyScenario,
    link: Link,
    *,
    seed: int | None = None,
    duration: float | None = None,
    stale: float = 0.5,
    initial: ArrayLike | None = None,
    poses: PoseSource | None = None,
    connect_timeout: float = 5.0,
    stop: threading.Event | None = None,
    on_cycle: Callable[[int, int], None] | None = None,
    clock: Callable[[], float] = time.monotonic,
) -> DriveResult:
    """Drive the robots of ``link`` with the scenario's controller in real time.

    Parameters
    ----------
    scenario : Scenario or SwarmScenario
        Its controller, control period ``dt``, bounds and claims; ``t_final`` unless ``duration`` is given.
    link : Link
        The robots, one per robot of the scenario, in order. Opened and closed here.
    seed : int, optional
        The run's seed (the controller's random streams and the default initial poses).
    duration : float, optional
        Seconds to drive (default: the scenario's ``t_final``).
    stale : float
        A robot whose newest pose is older than this [s] stops the run (every robot is stopped).
    initial : array_like, shape (N, 3), optional
        Where each robot's odometry origin (its first report) lies in the scenario frame. Default: the
        scenario's start poses for ``seed``, where the robots are meant to be placed.
    poses : PoseSource, optional
        An external pose source (motion capture) in the scenario frame, used instead of odometry.
    connect_timeout : float
        Seconds each robot has to answer the handshake and send its first pose.
    stop : threading.Event, optional
        Set it (from another thread) to end the run early, like Ctrl-C.
    on_cycle : callable, optional
        Called with ``(k, n_steps)`` after each cycle (progress).
    """
    if stale <= 0 or not math.isfinite(stale):
        raise naming(ValueError, Param("stale"), f" = {stale}: must be a positive number of seconds")
    horizon = scenario.t_final if duration is None else float(duration)
    sim = Simulation(scenario, seed, t_final=horizon)
    n = sim.start.shape[0]
    if len(link.names) != n:
        raise naming(
            ValueError,
            Param("link.names"),
            f": {len(link.names)} robot(s) given, scenario {scenario.name!r} has {n} vehicles",
        )
    if poses is not None and len(poses.names) != n:
        raise ValueError(f"pose source: {len(poses.names)} robot(s), scenario {scenario.name!r} has {n}")
    placement = sim.start if initial is None else np.asarray(initial, dtype=float)
    if placement.shape != (n, 3) or not np.isfinite(placement).all():
        raise naming(
            ValueError,
            Param("initial"),
            f": expected {n} finite poses (x, y, theta), got shape {placement.shape}",
        )
    dt, n_steps = sim.dt, sim.n_steps
    rec = sim.recorder
    timing = {
        "cycle_lateness": np.zeros(n_steps),
        "cycle_period": np.zeros(n_steps),
        "cycle_compute": np.zeros(n_steps),
        "cycle_skipped": np.zeros(n_steps, dtype=bool),
        "pose_age": np.zeros((n_steps, n)),
    }
    status, reason = "done", f"drove {horizon:g} s"
    stale_age: float | None = None  # how old the stale pose was when the loop stopped the robots
    k_done = 0  # rows of poses recorded
    clipped = late = skipped = 0
    source: PoseSource = link if poses is None else poses
    wall0 = time.time()
    opened: list[PoseSource] = []
    try:
        with _signals_raise():
            try:
                link.open(connect_timeout)
                opened.append(link)
                if poses is not None:
                    poses.open(connect_timeout)
                    opened.append(poses)
                bounds = command_bounds(scenario, link.limits())
                first = _wait_first(source, connect_timeout, clock)
                frames = _Frames(first, None if poses is not None else placement)
                start = frames(first)
                conflicts = start_conflicts(start, scenario.vehicle_footprints, scenario.obstacles, None)
                if conflicts:
                    raise naming(
                        ValueError,
                        f"the measured start overlaps: {'; '.join(conflicts[:3])}; place the robots apart,"
                        " clear of the obstacles, or correct ",
                        Param("initial"),
                    )
                rec.poses[0] = start
                sim.controller.reset(start)
                sim.k = 0
                t0 = clock()
                wall0 = time.time()
                prev_start = t0
                k = 0
                samples: list[PoseSample | None] = list(first)
                while k <= n_steps:
                    deadline = t0 + k * dt
                    now = clock()
                    if deadline > now:
                        time.sleep(deadline - now)
                    begin = clock()
                    if stop is not None and stop.is_set():
                        raise Interrupted(signal.SIGINT)
                    samples = source.latest()
                    ages = np.array(
                        [math.inf if s is None else max(0.0, begin - s.received) for s in samples]
                    )
                    if not (ages <= stale).all():
                        i = int(np.argmax(ages))
                        what = "never reported" if not math.isfinite(ages[i]) else f"is {ages[i]:.2f} s old"
                        stale_age = float(ages[i])
                        status, reason = (
                            "stale",
                            f"pose of robot {i} ({source.names[i]}) {what} at t = {k * dt:.2f} s"
                            f" (--stale {stale:g} s)",
                        )
                        break
                    now_poses = frames([s for s in samples if s is not None])
                    t = k * dt
                    cmd, record = sim.controller.step(t, now_poses)
                    if k == n_steps:  # the last sample: its state only
                        rec.poses[k] = now_poses
                        rec.final(record)
                        k_done = k + 1
                        sim.k = k + 1
                        break
                    sent = np.empty_like(cmd)
                    sent[:, 0] = np.clip(cmd[:, 0], bounds[:, 0], bounds[:, 1])
                    sent[:, 1] = np.clip(cmd[:, 1], -bounds[:, 2], bounds[:, 2])
                    clipped += int((sent != cmd).any(axis=1).sum())
                    link.send(sent)
                    done = clock()
                    rec.poses[k] = now_poses
                    rec.step(k, sent, record)
                    timing["cycle_lateness"][k] = begin - deadline
                    timing["cycle_period"][k] = begin - prev_start
                    timing["cycle_compute"][k] = done - begin
                    timing["pose_age"][k] = ages
                    late += int(begin - deadline > 0.5e-3 + 0.1 * dt)
                    prev_start = begin
                    k_done = k + 1
                    sim.k = k + 1
                    if on_cycle is not None:
                        on_cycle(k, n_steps)
                    nxt = k + 1
                    behind = int((clock() - t0) // dt)
                    while nxt < behind and nxt < n_steps:  # a whole period behind: skip, never queue
                        rec.poses[nxt] = now_poses
                        rec.step(nxt, sent, record)
                        timing["cycle_skipped"][nxt] = True
                        timing["pose_age"][nxt] = ages + (nxt - k) * dt
                        skipped += 1
                        nxt += 1
                        k_done = nxt
                        sim.k = nxt
                    k = nxt
            except Interrupted as exc:
                status, reason = "interrupted", f"stopped by {exc}"
            finally:
                _stop_all(link)
    finally:
        for src in reversed(opened):
            src.close()
        if link not in opened:
            link.close()
    live = {
        "status": status,
        "reason": reason,
        "stale_age_s": stale_age,
        "cycles": int(k_done) - skipped,  # cycles that ran (the record has cycles + skipped samples)
        "late_cycles": late,
        "skipped_cycles": skipped,
        "clipped_commands": clipped,
        "period_ms": _percentiles(timing["cycle_period"][1 : max(1, k_done - 1)]),
        "lateness_ms": _percentiles(timing["cycle_lateness"][: max(0, k_done - 1)]),
        "compute_ms": _percentiles(timing["cycle_compute"][: max(0, k_done - 1)]),
        "pose_age_ms": _percentiles(timing["pose_age"][: max(0, k_done - 1)].ravel()),
        "link": link.stats(),
        "wall_start": wall0,
    }
    return DriveResult(_truncated(sim, k_done, timing, live), status, reason, live)


def _stop_all(link: Link) -> None:
    """Stop every robot: three stop commands a little apart, so that one lost packet does not matter."""
    for _ in range(3):
        link.stop()
        time.sleep(0.02)


def _truncated(sim: Simulation, rows: int, timing: dict[str, Any], live: dict[str, Any]) -> Trajectory:
    """The recorded run cut to its ``rows`` complete pose samples (at least one), with the timing channels.

    State channels keep ``rows`` rows, step channels (and the commands) ``rows - 1``; the static channels
    (the formation, the leader path, the assignment) are kept whole.
    """
    rows = max(1, rows)
    steps = rows - 1
    full = sim.result()
    channels: dict[str, Any] = dict(full.channels)
    for name in sim.recorder.channels:
        channels[name] = full.channels[name][: rows if name in STATE_CHANNELS else steps].copy()
    for name, arr in timing.items():
        channels[name] = arr[:steps].copy()
    t = full.t[:rows].copy()
    events = [e for e in full.events if e["t"] < t[-1] + 1e-9]
    return Trajectory(
        scenario=full.scenario,
        seed=full.seed,
        dt=full.dt,
        t=t,
        poses=full.poses[:rows].copy(),
        commands=full.commands[:steps].copy(),
        footprints=full.footprints,
        channels=channels,
        events=events,
        meta={**full.meta, "live": live, "source": "drive"},
    )
