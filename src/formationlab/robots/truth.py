"""The emulator's truth: written as it happens (``formationlab robots --truth``), read beside a live run.

A drive records what the robots *reported*; an emulator knows where they *were*. :class:`TruthWriter`
writes every emulated robot's true pose every ``period`` seconds to a CSV file that any tool opens::

    wall_time,robot,name,x,y,theta
    1767350400.100213,0,127.0.0.1:8101,0.000000,0.000000,0.000000

``wall_time`` is ``time.time()`` [s] when the pose was taken, ``robot`` the robot's index in the emulator,
``name`` what a drive's ``--robots`` calls it (``HOST:PORT`` for ARCOS, the namespace for ROS 2), ``x``,
``y`` [m] and ``theta`` [rad] its pose in the emulator's world frame.

:func:`judge_on_truth` (``formationlab show RUN --truth FILE``) takes a live run folder, finds each of its
robots in the file, interpolates their true poses at the wall-clock time of every sample of the run (its
``live.wall_start`` plus the sample's time and lateness), and judges the scenario's claims on them: the
record as the robots really drove it. Both clocks are ``time.time()`` of one computer (or of computers
whose clocks agree).
"""

from __future__ import annotations

import csv
import dataclasses
import math
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path as FsPath
from typing import Any, Protocol, TextIO

import numpy as np

from formationlab._errors import Param, naming
from formationlab._typing import FloatArray
from formationlab.results.trajectory import Trajectory
from formationlab.scenarios import AnyScenario, Scenario, load_scenario

__all__ = ["COLUMNS", "Truth", "TruthWriter", "judge_on_truth", "read_truth", "replay"]

#: The columns of a truth file, in order.
COLUMNS = ("wall_time", "robot", "name", "x", "y", "theta")
#: Seconds by which a run may reach past either end of its truth file (one writer period and some slack).
_SLACK = 0.25


class _Truthful(Protocol):
    def truth(self) -> FloatArray: ...


class TruthWriter:
    """Writes an emulator's true poses to ``path`` every ``period`` s from a background thread.

    An emulator with an ``on_move`` list (ARCOS: ``SIM_SET_POSE``) also gets a row per robot just before
    and just after it moves a robot, so that a placement is a jump in the file, not a glide between two
    rows.

    Parameters
    ----------
    emulator : object with ``truth()``
        Returns rows ``(x, y, theta, ...)``, one per robot, as of now (both emulators do).
    path : path
        The CSV file, replaced if it exists; written line by line and flushed each period.
    names : sequence of str
        Each robot's name in the file (what ``--robots`` of a drive calls it).
    period : float
        Seconds between two rows of one robot.
    """

    def __init__(self, emulator: _Truthful, path: FsPath, names: Sequence[str], period: float = 0.1) -> None:
        if not (math.isfinite(period) and period > 0):
            raise ValueError(f"truth period = {period!r}: must be a positive number of seconds")
        self.emulator, self.path, self.names, self.period = emulator, FsPath(path), list(names), period
        self.rows = 0
        #: The error that ended the writer (None while it runs or after a clean stop).
        self.error: OSError | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._file: TextIO | None = None
        # rows come from the writer's thread and (on_move) the emulator's: one lock, the emulator's own
        # where it has one (its server thread holds it when it calls on_move), so that rows stay in order
        self._lock: Any = getattr(emulator, "lock", None) or threading.RLock()

    def start(self) -> TruthWriter:
        """Create the file (OSError when it cannot be), write its header and start writing rows."""
        self._file = self.path.open("w", encoding="utf-8", newline="")
        self._file.write(",".join(COLUMNS) + "\n")
        self._file.flush()
        hooks = getattr(self.emulator, "on_move", None)
        if isinstance(hooks, list):
            hooks.append(self.write_now)
        self._thread = threading.Thread(target=self._run, name="truth-writer", daemon=True)
        self._thread.start()
        return self

    def _run(self) -> None:
        next_at = time.monotonic()
        try:
            while not self._stop.is_set():
                self.write_now()
                next_at += self.period
                self._stop.wait(max(0.0, next_at - time.monotonic()))
        except OSError as exc:
            self.error = exc

    def write_now(self) -> None:
        """One row per robot: the true poses now."""
        with self._lock:
            poses = np.asarray(self.emulator.truth(), dtype=float)
            wall = time.time()
            f = self._file
            if f is None:
                return
            for i, p in enumerate(poses):
                f.write(f"{wall:.6f},{i},{self.names[i]},{p[0]:.6f},{p[1]:.6f},{p[2]:.6f}\n")
            f.flush()
            self.rows += len(poses)

    def close(self) -> None:
        """Stop the thread, write a last row per robot and close the file. Idempotent."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        hooks = getattr(self.emulator, "on_move", None)
        if isinstance(hooks, list) and self.write_now in hooks:
            hooks.remove(self.write_now)
        if self._file is not None:
            try:
                if self.error is None:
                    self.write_now()
            finally:
                with self._lock:
                    self._file.close()
                    self._file = None


@dataclass(frozen=True)
class Truth:
    """A truth file read: per robot name, its wall times [s] (increasing) and poses (x, y, theta)."""

    path: FsPath
    times: dict[str, FloatArray]
    poses: dict[str, FloatArray]

    def find(self, robot: str) -> str:
        """The name in the file of a run's ``robot``: the same name, else the same ``:PORT``."""
        if robot in self.times:
            return robot
        port = robot.rpartition(":")[2]
        same = [n for n in self.times if port.isdigit() and n.rpartition(":")[2] == port]
        if len(same) == 1:
            return same[0]
        raise _bad(self.path, f": robot {robot!r} of the run is not in it (it holds {', '.join(self.times)})")

    def at(self, robots: Sequence[str], wall: FloatArray) -> FloatArray:
        """The true poses of ``robots`` at wall times ``wall``, shape (T, N, 3), linearly interpolated.

        ``wall`` is (T,) for one time per sample, or (T, N) for one per sample and robot.
        """
        times = np.broadcast_to(wall[:, None] if wall.ndim == 1 else wall, (wall.shape[0], len(robots)))
        out = np.empty((wall.shape[0], len(robots), 3))
        for i, robot in enumerate(robots):
            name = self.find(robot)
            t, p = self.times[name], self.poses[name]
            w = times[:, i]
            if w.min() < t[0] - _SLACK or w.max() > t[-1] + _SLACK:
                raise _bad(
                    self.path,
                    f": robot {name} is known from wall time {t[0]:.3f} to {t[-1]:.3f} s, the run lasts"
                    f" from {w.min():.3f} to {w.max():.3f} s (written by another session?)",
                )
            out[:, i, 0] = np.interp(w, t, p[:, 0])
            out[:, i, 1] = np.interp(w, t, p[:, 1])
            out[:, i, 2] = np.remainder(np.interp(w, t, np.unwrap(p[:, 2])) + math.pi, math.tau) - math.pi
        return out


def read_truth(path: FsPath | str) -> Truth:
    """The truth file at ``path``; ValueError with one line naming the file, the line and the field."""
    path = FsPath(path)
    if not path.is_file():
        raise _bad(path, ": no such file")
    times: dict[str, list[float]] = {}
    poses: dict[str, list[tuple[float, float, float]]] = {}
    try:
        with path.open(encoding="utf-8", newline="") as f:
            reader = csv.reader(f)
            header = next(reader, None)
            if header is None or tuple(h.strip() for h in header[: len(COLUMNS)]) != COLUMNS:
                raise _bad(path, f": line 1 must be the header {','.join(COLUMNS)}, got {header!r}")
            for row in reader:
                t, name, pose = _row(row, path, reader.line_num)
                if times.get(name) and t < times[name][-1]:
                    raise _bad(
                        path,
                        f": line {reader.line_num}, wall_time = {t}: earlier than the row before of robot"
                        f" {name} ({times[name][-1]}); allowed: increasing times",
                    )
                times.setdefault(name, []).append(t)
                poses.setdefault(name, []).append(pose)
    except UnicodeDecodeError as exc:
        raise _bad(path, f": not a text (UTF-8) file ({exc.reason})") from None
    except csv.Error as exc:
        raise _bad(path, f": not a CSV file ({exc})") from None
    short = [n for n, t in times.items() if len(t) < 2]
    if not times or short:
        raise _bad(path, f": needs at least two rows per robot ({', '.join(short) or 'no rows'})")
    return Truth(
        path,
        {n: np.asarray(t, dtype=float) for n, t in times.items()},
        {n: np.asarray(p, dtype=float) for n, p in poses.items()},
    )


def _bad(path: FsPath, text: str) -> ValueError:
    """The error about the truth file at ``path``: ``truth = PATH`` (``--truth`` on the command line)."""
    return naming(ValueError, Param("truth"), f" = {path}{text}")


def _row(row: Sequence[str], path: FsPath, line: int) -> tuple[float, str, tuple[float, float, float]]:
    """``(wall_time, name, (x, y, theta))`` of one row; ValueError naming the line and the wrong field."""
    if len(row) < len(COLUMNS):
        raise _bad(path, f": line {line}: {len(row)} fields, expected {len(COLUMNS)} ({','.join(COLUMNS)})")
    values: dict[str, float] = {}
    for col in ("wall_time", "x", "y", "theta"):
        text = row[COLUMNS.index(col)].strip()
        try:
            values[col] = float(text)
        except ValueError:
            raise _bad(path, f": line {line}, {col} = {text!r}: not a number") from None
        if not math.isfinite(values[col]):
            raise _bad(path, f": line {line}, {col} = {text!r}: allowed are finite numbers")
    name = row[COLUMNS.index("name")].strip()
    if not name:
        raise _bad(path, f": line {line}, name = '': every row names its robot")
    return values["wall_time"], name, (values["x"], values["y"], values["theta"])


def replay(scenario: AnyScenario, result: Trajectory, poses: FloatArray, t_final: float | None) -> Trajectory:
    """``result`` with other poses (the truth): the controller's state channels recomputed on them.

    A leader-follower controller is stepped through ``poses`` with the recorded commands, so that its
    errors and slots are those of the poses given (its commands are kept as they were sent). A swarm run
    keeps its recorded channels (its slots and assignment) and only takes the poses.
    """
    if not isinstance(scenario, Scenario):
        return dataclasses.replace(result, poses=np.array(poses, dtype=float))
    from formationlab.control.protocol import STATE_CHANNELS
    from formationlab.sim.simulation import Simulation

    sim = Simulation(scenario, result.seed, t_final=t_final)
    rows = min(result.t.size, sim.n_steps + 1)
    sim.controller.reset(poses[0])
    for k in range(rows):
        _, record = sim.controller.step(float(result.t[k]), poses[k])
        sim.recorder.poses[k] = poses[k]
        if k < rows - 1:
            sim.recorder.step(k, result.commands[k], record)
        else:
            sim.recorder.final(record)
    sim.k = rows
    full = sim.result()
    channels: dict[str, Any] = dict(result.channels)
    for name in sim.recorder.channels:
        channels[name] = full.channels[name][: rows if name in STATE_CHANNELS else rows - 1].copy()
    return dataclasses.replace(result, poses=np.array(poses[:rows], dtype=float), channels=channels)


def judge_on_truth(run_dir: FsPath, truth_path: FsPath) -> dict[str, Any]:
    """The claims of a live run judged on the true poses of ``truth_path``, and how far the record was off.

    Returns ``{"file", "summary", "robots"}``: ``summary`` is the run's ``summary.json`` recomputed on the
    truth; ``robots`` per robot its name, its largest distance between recorded and true position [m], and
    its final slot error recorded and true [m] (the largest over the last 5 s).

    The claims are judged on the true poses at each sample's time (the run's start on the wall clock, plus
    the sample's time and its lateness); a recorded pose is compared with the truth at the moment it was
    received (that time less its ``pose_age``), so that the difference is the pose's error, not its age.
    """
    from formationlab.experiments.runner import judge
    from formationlab.results.io import load_result, read_summary

    summary = read_summary(run_dir)
    live, prov = summary.get("live"), summary.get("provenance") or {}
    if not isinstance(live, dict) or "wall_start" not in live or not prov.get("robots"):
        raise ValueError(f"{run_dir} is not a live run (written by 'formationlab drive')")
    truth = read_truth(truth_path)
    result = load_result(run_dir)
    late = result.channels.get("cycle_lateness")
    wall = float(live["wall_start"]) + result.t
    if late is not None:
        wall[: late.size] += np.asarray(late, dtype=float)[: wall.size]
    robots = list(prov["robots"])
    true_poses = truth.at(robots, wall)
    scenario = _scenario_of(prov)
    t_final = prov.get("t_final_override")
    judged = replay(scenario, result, true_poses, t_final)
    true_summary = judge(scenario, judged, t_final=t_final)
    leader = isinstance(scenario, Scenario)  # its slot is its own pose: no slot error
    recorded_err, true_err = _final_slot_errors(result, leader), _final_slot_errors(judged, leader)
    off = _pose_errors(result, truth.at(robots, _received(result, wall)))
    return {
        "file": str(truth_path),
        "summary": true_summary,
        "robots": _robot_rows(robots, truth, off, recorded_err, true_err),
    }


def _received(result: Trajectory, wall: FloatArray) -> FloatArray:
    """The wall time each recorded pose was received, (T, N): the sample's time less the pose's age.

    Never before the run's first sample: until then the robots stand still, and a placement may have moved
    them (their odometry unchanged) just before it.
    """
    age = result.channels.get("pose_age")
    n = result.poses.shape[1]
    if age is None:
        return np.repeat(wall[:, None], n, axis=1)
    a = np.asarray(age, dtype=float)
    full = np.vstack([a, a[-1:]]) if a.shape[0] == wall.size - 1 else a[: wall.size]
    return np.asarray(np.maximum(wall[:, None] - full, wall[0]))


def _pose_errors(result: Trajectory, truth: FloatArray) -> FloatArray:
    """Each robot's largest distance between its recorded and its true position [m]."""
    d = result.poses[..., :2] - truth[..., :2]
    return np.asarray(np.hypot(d[..., 0], d[..., 1]).max(axis=0))


def _robot_rows(
    robots: Sequence[str],
    truth: Truth,
    off: FloatArray,
    recorded_err: Sequence[float | None],
    true_err: Sequence[float | None],
) -> list[dict[str, Any]]:
    return [
        {
            "robot": name,
            "in_truth": truth.find(name),
            "max_pose_error_m": float(off[i]),
            "final_slot_error_recorded_m": recorded_err[i],
            "final_slot_error_true_m": true_err[i],
        }
        for i, name in enumerate(robots)
    ]


def _final_slot_errors(result: Trajectory, leader: bool, window: float = 5.0) -> list[float | None]:
    """Each robot's largest slot error over the last ``window`` s (None for a leader: it has none)."""
    worst = result.slot_error()[result.t >= result.t[-1] - window].max(axis=0)
    return [None if (leader and i == 0) or not math.isfinite(v) else float(v) for i, v in enumerate(worst)]


def _scenario_of(prov: dict[str, Any]) -> AnyScenario:
    """The scenario a run was driven with: its source (a file or ``builtin:NAME``) and its overrides."""
    source = str(prov.get("scenario_source") or "")
    name = source.removeprefix("builtin:")
    if not name:
        raise ValueError("the run's summary does not name its scenario (provenance.scenario_source)")
    scenario: AnyScenario = load_scenario(name, overrides=dict(prov.get("overrides") or {}))
    return scenario
