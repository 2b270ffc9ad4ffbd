"""The live loop: a scenario's controller in real time against robots behind a :class:`Link`.

Each control period (the scenario's ``dt``) the loop reads the newest pose of every robot, steps the
controller (:func:`formationlab.controller_for`) and sends its commands. The controller's guard clips them
to the scenario's bounds and to each robot's own limits before it checks them, and checks the motion each
robot will make: the link's latency, the robot's acceleration limits and the link's rounding, from poses
as old as measured and as uncertain as ``pose_noise`` (docs/theory.md §12.4).
It records what really happened (measured poses, sent commands, the
controller's channels, per-cycle timing) in the same :class:`~formationlab.results.trajectory.Trajectory`
a simulation returns, so the claims, ``show`` and ``plot`` work on it. docs/robots.md describes it.

Timing: cycle ``k`` is due at ``t0 + k dt`` on the monotonic clock. A cycle that starts after its deadline
is counted as late; when the loop has fallen more than a whole period behind, the missed cycles are
skipped (counted, recorded as repeats of the previous sample and flagged in ``cycle_skipped``), never
queued up.

Safety: every cycle, before the controller runs, the loop checks what it is about to act on. Any of these
faults commands every robot to stop and ends the run with :attr:`DriveResult.status` and a one-line
:attr:`DriveResult.reason` naming the robot (exit 3 on the command line):

* ``stale``: a robot's newest pose is older than ``stale`` seconds (or it never reported);
* ``link lost``: the link saw a robot's connection close (or its reader fail);
* ``implausible``: a pose that is not finite, that is stamped earlier than the one before it, or that moved
  or turned farther than the robot can between two reports (:class:`_Plausibility`);
* ``contact``: two vehicles' footprints (the scenario's, at the measured poses) touch.

However the loop ends (the duration is over, a stale pose, Ctrl-C or SIGTERM, an error), every robot is
sent a stop and the links are closed.

Start: before the first command the loop makes sure of where the robots stand
(:mod:`formationlab.robots.start`: ``--place``, a pose source's first reports or a simulator's SIMSTAT) and
refuses a start that is off the scenario's (:class:`~formationlab.robots.start.StartRefused`, exit 2).
"""

from __future__ import annotations

import dataclasses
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
from formationlab._typing import BoolArray, FloatArray
from formationlab.control.protocol import STATE_CHANNELS
from formationlab.control.safety.guard import Guard, start_conflicts
from formationlab.control.safety.motion import MotionModel
from formationlab.core.neighbours import candidate_pairs
from formationlab.core.shapes import footprint_corners, polygon_distance
from formationlab.results.trajectory import Trajectory
from formationlab.robots.link import Link, LinkError, PoseSample, PoseSource, RobotLimits, compose, relative
from formationlab.robots.start import StartCheck, check_start, known_start
from formationlab.scenarios import AnyScenario, SwarmScenario
from formationlab.sim.simulation import Simulation

__all__ = ["DELIVERY_SLACK", "FAULTS", "DriveResult", "Interrupted", "command_bounds", "drive"]

#: What ends a run with exit 3: the :attr:`DriveResult.status` of each fault the loop checks.
FAULTS = ("stale", "link lost", "implausible", "contact")
#: Seconds added to the time between two reports when bounding how far a robot can have moved: a report
#: may be delivered late by up to this much (a status packet held back by the network or a busy computer).
DELIVERY_SLACK = 0.2

#: When in its period a cycle sends, in periods after its deadline: the cycle's own time to read, compute
#: and check. The guard checks each command acting from then (plus the link's latency) for one period.
GUARD_SLACK = 0.8
#: Seconds a send may come after that phase before the cycle counts as beyond what the guard assumed.
SEND_TOLERANCE = 0.01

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
        ``"done"`` (the duration is over), ``"interrupted"``, or one of :data:`FAULTS` (exit 3): ``"stale"``,
        ``"link lost"``, ``"implausible"``, ``"contact"``.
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


def _wait_first(
    source: PoseSource, timeout: float, clock: Callable[[], float], after: float = -math.inf
) -> list[PoseSample]:
    """Every robot's first report, or LinkError naming the robots still silent after ``timeout`` s.

    Only reports received at ``after`` or later (``time.monotonic()``) count.
    """
    end = clock() + timeout
    while True:
        got = [s if s is not None and s.received >= after else None for s in source.latest()]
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
    stale: float = 1.0,
    initial: ArrayLike | None = None,
    poses: PoseSource | None = None,
    connect_timeout: float = 5.0,
    stop: threading.Event | None = None,
    on_cycle: Callable[[int, int], None] | None = None,
    clock: Callable[[], float] = time.monotonic,
    pose_noise: float = 0.1,
    latency: float | None = None,
    start: StartCheck | None = None,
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
        A robot whose newest pose is older than this [s] stops the run (every robot is stopped). The
        default, 1 s, is ten ARCOS status cycles: a busy computer can hold one pose back by half a second,
        and a robot's own watchdog (AMRISim's robots report 2 s) still acts after this.
    initial : array_like, shape (N, 3), optional
        Where each robot's odometry origin (its first report) lies in the scenario frame. Default: the
        scenario's start poses for ``seed``, where the robots are meant to be placed.
    poses : PoseSource, optional
        An external pose source (motion capture) in the scenario frame, used instead of odometry.
    connect_timeout : float
        Seconds each robot has to answer the handshake and send its first pose.
    stop : threading.Event, optional
        Set it (from another thread) to end the run early, like Ctrl-C.
    on_cycle, clock : callable, optional
        Called with ``(k, n_steps)`` after each cycle (progress); the monotonic clock of the deadlines.
    pose_noise : float
        A bound on a reported pose's error [m on x, y; rad on heading]: two reports may differ by twice
        this more than the robot can move (else ``implausible``); the guard keeps footprints this apart.
    start : StartCheck, optional
        Whether to place simulated robots first, and the start's tolerance (default: 0.1 m and 5 degrees,
        and no refusal when ``initial`` is given).
    latency : float, optional
        Seconds a command takes to act, a pose to come back (default: the link's ``latency``, else 0).
    """
    _check_bounds(stale, pose_noise, latency)
    horizon = scenario.t_final if duration is None else float(duration)
    sim = Simulation(scenario, seed, t_final=horizon)
    placement = _placement(sim, scenario, link, poses, initial)  # None: the scenario's start
    run = _LiveRun(sim, link, link if poses is None else poses, stale, clock, reason=f"drove {horizon:g} s")
    opened: list[PoseSource] = []
    try:
        with _signals_raise():
            try:
                for src in (link, poses):
                    if src is not None:
                        src.open(connect_timeout)
                        opened.append(src)
                limits, bounds = run.guard_sees(link, pose_noise, latency)
                frames = run.begin(poses, placement, start, (connect_timeout, pose_noise), limits)
                run.loop(frames, bounds, stop, on_cycle)
            except Interrupted as exc:
                run.status, run.reason = "interrupted", f"stopped by {exc}"
            finally:
                _stop_all(link)
    finally:
        for src in reversed(opened):
            src.close()
        if link not in opened:
            link.close()
    live = run.summary()
    return DriveResult(_truncated(sim, run.k_done, run.timing, live), run.status, run.reason, live)


def _check_bounds(stale: float, pose_noise: float, latency: float | None = None) -> None:
    """ValueError naming ``stale``, ``pose_noise`` or ``latency`` when it is not a bound drive can use."""
    if latency is not None and not (math.isfinite(latency) and 0 <= latency <= 10):
        raise naming(ValueError, Param("latency"), f" = {latency * 1e3:g} ms: must be 0..10000 ms")
    if stale <= 0 or not math.isfinite(stale):
        raise naming(ValueError, Param("stale"), f" = {stale}: must be a positive number of seconds")
    if not (math.isfinite(pose_noise) and pose_noise >= 0):
        raise naming(
            ValueError, Param("pose_noise"), f" = {pose_noise}: must be a finite bound >= 0 [m, rad]"
        )


def _placement(
    sim: Simulation, scenario: AnyScenario, link: Link, poses: PoseSource | None, initial: ArrayLike | None
) -> FloatArray | None:
    """Where the robots' odometry origins lie: ``initial`` (None when not given: the run's start poses).

    Checked against the number of robots of the link, of the pose source and of the scenario.
    """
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
    return None if initial is None else placement


class _LiveRun:
    """One live run as it goes: the simulation that records it, its timing, its counters and its end.

    Everything the loop has recorded is kept here as it happens, so that a run ended by Ctrl-C, a stale
    pose or an error is written up to its last complete sample.
    """

    def __init__(
        self,
        sim: Simulation,
        link: Link,
        source: PoseSource,
        stale: float,
        clock: Callable[[], float],
        *,
        reason: str,
    ) -> None:
        self.sim, self.link, self.source, self.stale, self.clock = sim, link, source, stale, clock
        n_steps, n = sim.n_steps, sim.start.shape[0]
        self.timing = {
            "cycle_lateness": np.zeros(n_steps),
            "cycle_period": np.zeros(n_steps),
            "cycle_compute": np.zeros(n_steps),
            "cycle_skipped": np.zeros(n_steps, dtype=bool),
            "pose_age": np.zeros((n_steps, n)),
        }
        self.status, self.reason = "done", reason
        self.stale_age: float | None = None  # how old the stale pose was when the loop stopped the robots
        self.checks: _Plausibility | None = None  # set once the first reports are in
        self.footprints = np.asarray(sim.scenario.vehicle_footprints, dtype=float)
        self.k_done = 0  # rows of poses recorded
        self.late = self.skipped = self.beyond_slack = 0
        self.send_late = 0.0  # the latest send after its phase [s]
        self.rechecked = 0  # cycles whose guard decided again for a later send
        self.latency = 0.0  # the guard's latency bound [s], set with its motion model
        self.start_info: dict[str, Any] = {}  # where the start was known from (known_start)
        self.wall0 = time.time()
        self.dead_man: _DeadMan | None = None  # started with the loop

    def begin(
        self,
        poses: PoseSource | None,
        placement: FloatArray | None,
        start: StartCheck | None,
        timeouts: tuple[float, float],
        limits: Sequence[RobotLimits],
    ) -> _Frames:
        """The run's start: the first reports, the true start checked (or refused), the frames.

        ``placement`` is the user's ``initial`` (None: the scenario's start), which is a measured start;
        ``timeouts`` is ``(connect_timeout, pose_noise)``.
        """
        timeout, pose_noise = timeouts
        check = start or StartCheck()
        if placement is not None and not check.measured:
            check = dataclasses.replace(check, measured=True)
        placement = self.sim.start if placement is None else placement
        first = _wait_first(self.source, timeout, self.clock)
        known = known_start(self.link, poses, first, placement, check, timeout)
        if check.place:  # reports from before the robots were moved are not where they start
            first = _wait_first(self.source, timeout, self.clock, after=time.monotonic())
        check_start(self.link.names, known, self.sim.start, check, self.sim.scenario.name)
        self.start_info = {"source": known.source, "truth": _rows(known.truth), "placed": check.place}
        self.checks = _Plausibility(first, limits, pose_noise)
        return self.place(first, None if poses is not None else known.placement, self.sim.scenario)

    def place(self, first: list[PoseSample], placement: FloatArray | None, scenario: AnyScenario) -> _Frames:
        """The frames of the first reports: the measured start, checked for overlaps, starts the run."""
        frames = _Frames(first, placement)
        start = frames(first)
        conflicts = start_conflicts(start, scenario.vehicle_footprints, scenario.obstacles, None)
        if conflicts:
            raise naming(
                ValueError,
                f"the measured start overlaps: {'; '.join(conflicts[:3])}; place the robots apart,"
                " clear of the obstacles, or correct ",
                Param("initial"),
            )
        self.sim.recorder.poses[0] = start
        self.sim.controller.reset(start)
        self.sim.k = 0
        return frames

    def loop(
        self,
        frames: _Frames,
        bounds: FloatArray,
        stop: threading.Event | None,
        on_cycle: Callable[[int, int], None] | None,
    ) -> None:
        """The cycles, each at its deadline, until the last sample, a stale pose or ``stop``."""
        self.dead_man = _DeadMan(self.link, self.clock)
        try:
            self._cycles(frames, stop, on_cycle)
        finally:
            self.dead_man.close()

    def _cycles(
        self, frames: _Frames, stop: threading.Event | None, on_cycle: Callable[[int, int], None] | None
    ) -> None:
        """The loop's cycles (see :meth:`loop`), the dead-man's stop armed after each send."""
        sim, clock, dt, n_steps = self.sim, self.clock, self.sim.dt, self.sim.n_steps
        t0 = clock()
        self.wall0 = time.time()
        prev_start = t0
        k = 0
        while k <= n_steps:
            deadline = t0 + k * dt
            now = clock()
            if deadline > now:
                time.sleep(deadline - now)
            begin = clock()
            if stop is not None and stop.is_set():
                raise Interrupted(signal.SIGINT)
            samples = self.source.latest()
            ages = np.array([math.inf if s is None else max(0.0, begin - s.received) for s in samples])
            if self._lost(k * dt) or self._went_stale(ages, k * dt) or self._implausible(samples, k * dt):
                break
            now_poses = frames([s for s in samples if s is not None])
            if self._touching(now_poses, k * dt):
                self._record_last(k, now_poses)
                break
            guard = self._guard()  # its clock is the loop's; a pose is as old as measured, and was sent
            guard.now, guard.pose_times = deadline - t0, begin - t0 - ages - self.latency
            cmd, record = sim.controller.step(k * dt, now_poses)
            if k == n_steps:  # the last sample: its state only
                sim.recorder.poses[k] = now_poses
                sim.recorder.final(record)
                self.k_done = sim.k = k + 1
                break
            computed = clock()
            sent = self._send_on_time(guard, np.asarray(cmd, dtype=float), deadline + GUARD_SLACK * dt, t0)
            self._record(k, now_poses, sent, record, ages, (deadline, begin, prev_start, computed))
            prev_start = begin
            if on_cycle is not None:
                on_cycle(k, n_steps)
            k = self._skip_missed(k, t0, now_poses, sent, record, ages)

    def _send_on_time(self, guard: Guard, cmd: FloatArray, at: float, t0: float) -> FloatArray:
        """Send the commands at ``at`` (the phase of the period the guard assumed), not before; the sent.

        A cycle that gets there late (its computing, or a sleep that overslept) has its guard decide
        again for now. A send more than :data:`SEND_TOLERANCE` after the time its guard assumed counts in
        ``beyond_guard_slack``: the robots then acted on a command later than the guard checked.
        """
        now = self.clock()
        if at > now:
            time.sleep(at - now)
        dead_man = self.dead_man
        stopped = None if dead_man is None else dead_man.claim()
        woke = self.clock()
        if (woke - at > SEND_TOLERANCE or stopped is not None) and guard.modelled:  # too late: anew
            slack = GUARD_SLACK * self.sim.dt
            since = None if stopped is None else stopped - t0 - slack  # the stop, as the guard times it
            cmd = guard.refilter(woke - t0 - slack, stopped=since).commands
            self.rechecked += 1
            at = woke
        self.link.send(cmd)  # within the bounds: the guard clipped them before its check
        late = self.clock() - at
        self.beyond_slack += int(late > SEND_TOLERANCE)
        self.send_late = max(self.send_late, late)
        if dead_man is not None:
            dead_man.arm(at + self.sim.dt)
        return cmd

    def _guard(self) -> Guard:
        guard: Guard = getattr(self.sim.controller, "guard")  # noqa: B009
        return guard

    def guard_sees(
        self, link: Link, pose_noise: float, latency: float | None
    ) -> tuple[list[RobotLimits], FloatArray]:
        """Give the controller's guard the motion the robots make (before the controller's reset).

        Their limits and accelerations, the link's latency and rounding, the pose noise. Returns the
        robots' limits and the command bounds (:func:`command_bounds`).
        """
        limits = link.limits()
        bounds = command_bounds(self.sim.scenario, limits)
        self.latency = float(getattr(link, "latency", 0.0) if latency is None else latency)
        quanta = getattr(link, "quanta", None)  # the steps the link rounds to (ARCOS: 1 mm/s, 1 deg/s)
        qv, qw = quanta()[0] if callable(quanta) else (0.0, 0.0)
        self._guard().motion = MotionModel(
            accel=[lim.accel or math.inf for lim in limits],
            rot_accel=[lim.rot_accel or math.inf for lim in limits],
            latency=self.latency + GUARD_SLACK * self.sim.dt,  # sent at that phase, then the link's
            quantize=(float(qv), float(qw)),
            limits=bounds,
            pose_margin=pose_noise,
            heading_margin=pose_noise,
        )
        return limits, bounds

    def _went_stale(self, ages: FloatArray, t: float) -> bool:
        """Whether a pose is older than ``stale`` (the run then ends, its reason says whose and when)."""
        if (ages <= self.stale).all():
            return False
        i = int(np.argmax(ages))
        what = "never reported" if not math.isfinite(ages[i]) else f"is {ages[i]:.2f} s old"
        self.stale_age = float(ages[i])
        self.status = "stale"
        self.reason = (
            f"pose of robot {i} ({self.source.names[i]}) {what} at t = {t:.2f} s (--stale {self.stale:g} s)"
        )
        return True

    def _lost(self, t: float) -> bool:
        """Whether the link (or the pose source) saw a robot's connection close: status ``link lost``.

        Checked before the pose age, so that a closed connection is reported as what it is, not as the
        stale pose it leads to.
        """
        for src in dict.fromkeys((self.link, self.source)):
            lost = getattr(src, "lost", None)
            why = list(lost()) if callable(lost) else []
            i = next((i for i, w in enumerate(why) if w), None)
            if i is not None:
                self.status, self.reason = (
                    "link lost",
                    f"robot {i} ({src.names[i]}): {why[i]} at t = {t:.2f} s",
                )
                return True
        return False

    def _implausible(self, samples: Sequence[PoseSample | None], t: float) -> bool:
        """Whether a report is one the robot cannot have made: status ``implausible``, naming it.

        The source's own ``faults()`` (a report it could not use, such as a non-finite ROS 2 pose) and
        :class:`_Plausibility` on the reports in hand.
        """
        faults = getattr(self.source, "faults", None)
        why = list(faults()) if callable(faults) else []
        found = next(((i, w) for i, w in enumerate(why) if w), None)
        if found is None and self.checks is not None:
            found = self.checks.check([s for s in samples if s is not None])
        if found is None:
            return False
        i, what = found
        self.status, self.reason = (
            "implausible",
            f"robot {i} ({self.source.names[i]}) {what} at t = {t:.2f} s",
        )
        return True

    def _touching(self, poses: FloatArray, t: float) -> bool:
        """Whether two vehicles' footprints touch at the measured poses (the run then ends naming them)."""
        pairs = touching_pairs(poses, self.footprints)
        if not pairs:
            return False
        i, j = pairs[0]
        names = self.source.names
        more = f" (and {len(pairs) - 1} more pair(s))" if len(pairs) > 1 else ""
        self.status = "contact"
        self.reason = (
            f"robots {i} ({names[i]}) and {j} ({names[j]}) touch at t = {t:.2f} s{more}: their footprints"
            " at the measured poses overlap"
        )
        return True

    def _record_last(self, k: int, now_poses: FloatArray) -> None:
        """Cycle ``k``'s measured poses as the record's last sample, without a command.

        The controller's state channels for them are recorded too; the run's own summary then counts the
        contact that ended it.
        """
        _, record = self.sim.controller.step(k * self.sim.dt, now_poses)
        self.sim.recorder.poses[k] = now_poses
        self.sim.recorder.step(k, np.zeros((now_poses.shape[0], 2)), record)  # step channels cut off
        self.k_done = self.sim.k = k + 1

    def _record(
        self,
        k: int,
        now_poses: FloatArray,
        sent: FloatArray,
        record: Any,
        ages: FloatArray,
        times: tuple[float, float, float, float],
    ) -> None:
        """Cycle ``k``'s sample, and its timing: ``times`` is (deadline, start, previous start, sent)."""
        deadline, begin, prev_start, done = times
        self.sim.recorder.poses[k] = now_poses
        self.sim.recorder.step(k, sent, record)
        self.timing["cycle_lateness"][k] = begin - deadline
        self.timing["cycle_period"][k] = begin - prev_start
        self.timing["cycle_compute"][k] = done - begin
        self.timing["pose_age"][k] = ages
        self.late += int(begin - deadline > 0.5e-3 + 0.1 * self.sim.dt)
        self.k_done = self.sim.k = k + 1

    def _skip_missed(
        self, k: int, t0: float, now_poses: FloatArray, sent: FloatArray, record: Any, ages: FloatArray
    ) -> int:
        """The next cycle to run after ``k``.

        A whole period behind, the missed cycles are skipped (recorded as repeats of cycle ``k``), never
        queued.
        """
        dt, n_steps, rec = self.sim.dt, self.sim.n_steps, self.sim.recorder
        nxt = k + 1
        behind = int((self.clock() - t0) // dt)
        while nxt < behind and nxt < n_steps:
            rec.poses[nxt] = now_poses
            rec.step(nxt, sent, record)
            self.timing["cycle_skipped"][nxt] = True
            self.timing["pose_age"][nxt] = ages + (nxt - k) * dt
            self.skipped += 1
            nxt += 1
            self.k_done = self.sim.k = nxt
        return nxt

    def summary(self) -> dict[str, Any]:
        """The run's timing summary (``DriveResult.live``)."""
        timing, k_done = self.timing, self.k_done
        return {
            "status": self.status,
            "reason": self.reason,
            "stale_age_s": self.stale_age,
            "cycles": int(k_done) - self.skipped,  # cycles that ran (the record has cycles + skipped samples)
            "late_cycles": self.late,
            "skipped_cycles": self.skipped,
            "clipped_commands": self._guard().clipped,
            "guard_latency_s": self.latency,
            "beyond_guard_slack": self.beyond_slack,  # commands sent later than the guard assumed
            "send_late_max_ms": 1e3 * self.send_late,
            "guard_rechecked": self.rechecked,
            # stops sent because a checked window ended before the next command (the loop was late)
            "dead_man_stops": 0 if self.dead_man is None else self.dead_man.stops,
            "period_ms": _percentiles(timing["cycle_period"][1 : max(1, k_done - 1)]),
            "lateness_ms": _percentiles(timing["cycle_lateness"][: max(0, k_done - 1)]),
            "compute_ms": _percentiles(timing["cycle_compute"][: max(0, k_done - 1)]),
            "pose_age_ms": _percentiles(timing["pose_age"][: max(0, k_done - 1)].ravel()),
            "link": self.link.stats(),
            "wall_start": self.wall0,
            "start": self.start_info,
        }


def touching_pairs(poses: ArrayLike, footprints: ArrayLike) -> list[tuple[int, int]]:
    """The pairs ``(i, j)``, ``i < j``, whose footprint rectangles touch or overlap at ``poses``.

    The same geometry as the guard's start check (:func:`~formationlab.control.safety.guard.start_conflicts`):
    a neighbour list, then the exact distance of the rectangles; a vehicle without area touches nothing.
    """
    p = np.asarray(poses, dtype=float)
    foot = np.asarray(footprints, dtype=float)
    solid: BoolArray = np.asarray((foot > 0).all(axis=1))
    if p.shape[0] < 2 or solid.sum() < 2:
        return []
    rho = 0.5 * np.hypot(foot[:, 0], foot[:, 1])
    i, j = candidate_pairs(p[:, :2], 2.0 * float(rho.max()))
    near = solid[i] & solid[j] & (np.hypot(*(p[i, :2] - p[j, :2]).T) <= rho[i] + rho[j])
    i, j = i[near], j[near]
    if not i.size:
        return []
    corners = footprint_corners(p, foot)
    hit = polygon_distance(corners[i], corners[j]) <= 0.0
    return sorted((int(a), int(b)) for a, b in zip(i[hit], j[hit], strict=True))


class _Plausibility:
    """Whether each new report is one the robot can have made: finite, not earlier, within its reach.

    Between two reports ``dt`` apart (their stamps when the source sends them, else their arrival) a robot
    moves at most ``v_max (dt + DELIVERY_SLACK)`` and turns at most ``omega_max (dt + DELIVERY_SLACK)``;
    each report may be off by ``pose_noise``, so two may differ by ``2 pose_noise`` more.
    """

    def __init__(self, first: Sequence[PoseSample], limits: Sequence[RobotLimits], pose_noise: float) -> None:
        self.limits = list(limits)
        self.noise = float(pose_noise)
        self.prev: list[PoseSample | None] = list(first)  # the first cycle checks these too (finite)

    def check(self, samples: Sequence[PoseSample]) -> tuple[int, str] | None:
        """``(robot, what)`` for the first implausible report of ``samples`` (one per robot), else None."""
        for i, s in enumerate(samples):
            values = (s.x, s.y, s.theta, s.v, s.omega)
            if not all(math.isfinite(v) for v in values[:3]) or any(math.isinf(v) for v in values[3:]):
                shown = ", ".join(
                    f"{n} = {v:g}" for n, v in zip(("x", "y", "theta", "v", "omega"), values, strict=True)
                )
                return i, f"reported a non-finite pose ({shown})"
            prev, self.prev[i] = self.prev[i], s
            if prev is None or (s.received == prev.received and s.stamp == prev.stamp):
                continue
            if s.stamp is not None and prev.stamp is not None:
                if s.stamp < prev.stamp:
                    return i, (
                        f"reported a pose stamped {prev.stamp - s.stamp:.3f} s before its previous one"
                        " (time went backwards)"
                    )
                gap = s.stamp - prev.stamp
            else:
                gap = s.received - prev.received
            lim, span = self.limits[i], max(0.0, gap) + DELIVERY_SLACK
            moved = math.hypot(s.x - prev.x, s.y - prev.y)
            reach = lim.v_max * span + 2.0 * self.noise
            if moved > reach:
                return i, (
                    f"moved {moved:.2f} m in {gap:.2f} s between two reports; it can move at most"
                    f" {reach:.2f} m"
                    f" ({lim.v_max:g} m/s for {span:.2f} s + 2 x {self.noise:g} m pose noise)"
                )
            turned = abs(math.remainder(s.theta - prev.theta, math.tau))
            turn = lim.omega_max * span + 2.0 * self.noise
            if turned > turn:
                return i, (
                    f"turned {turned:.2f} rad in {gap:.2f} s between two reports; it can turn at most"
                    f" {turn:.2f} rad ({lim.omega_max:g} rad/s for {span:.2f} s + 2 x {self.noise:g} rad pose"
                    " noise)"
                )
        return None


def _rows(poses: FloatArray | None) -> list[list[float]] | None:
    return None if poses is None else [[float(v) for v in p] for p in poses]


class _DeadMan:
    """Stops every robot when a checked window ends and no new command has been sent.

    The guard checks each command for one period from when it acts, and then a stop
    (docs/theory.md §12.4). A cycle that computes for longer than its period cannot send that stop; this
    thread does: :meth:`arm` after each send with the window's end, :meth:`claim` before the next send.
    When the end passes unclaimed (by :data:`SEND_TOLERANCE`, the slack the guard allows any send), every
    robot is sent a stop, and :meth:`claim` says when, so that the cycle's guard decides anew from robots
    that are braking. The lock is held while the stop goes out, so a command is never sent beside it.
    """

    def __init__(self, link: Link, clock: Callable[[], float]) -> None:
        self.link, self.clock = link, clock
        self._cond = threading.Condition()
        self._due: float | None = None
        self._fired: float | None = None
        self._closed = False
        self.stops = 0
        self._thread = threading.Thread(target=self._run, name="formationlab-dead-man", daemon=True)
        self._thread.start()

    def arm(self, until: float) -> None:
        """The command just sent was checked until ``until`` (the loop's clock): stop the robots then."""
        with self._cond:
            self._due, self._fired = until + SEND_TOLERANCE, None
            self._cond.notify()

    def claim(self) -> float | None:
        """Before a send: no stop from here on; the time a stop went out since :meth:`arm`, if one did."""
        with self._cond:
            fired, self._due, self._fired = self._fired, None, None
            return fired

    def close(self) -> None:
        """End the thread (the run's own stop follows)."""
        with self._cond:
            self._closed = True
            self._cond.notify()
        self._thread.join(5.0)

    def _run(self) -> None:
        with self._cond:
            while not self._closed:
                if self._due is None:
                    self._cond.wait()
                    continue
                wait = self._due - self.clock()
                if wait > 0:
                    self._cond.wait(wait)
                    continue
                for _ in range(2):  # twice: one lost packet does not keep a robot moving
                    self.link.stop()
                self._fired, self._due = self.clock(), None
                self.stops += 1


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
