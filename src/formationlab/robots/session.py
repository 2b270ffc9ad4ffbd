"""What ``formationlab drive`` and ``formationlab robots`` do, as library calls the command line wraps.

* :func:`make_link` builds the link a ``--link`` / ``--robots`` pair names;
* :func:`read_poses` reads per-robot poses from a file or takes a scenario's start poses;
* :func:`drive_to_folder` drives, judges the claims on what happened and writes the run folder;
* :func:`make_emulator` builds the emulator of ``formationlab robots``.
"""

from __future__ import annotations

import json
import math
import threading
import time
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path as FsPath
from typing import Any, Protocol

import numpy as np

from formationlab._typing import FloatArray
from formationlab.experiments.rundir import write_run
from formationlab.experiments.runner import judge
from formationlab.robots.drive import FAULTS, DriveResult, drive
from formationlab.robots.link import Link, PoseSource, RobotLimits
from formationlab.robots.links import (
    DEFAULT_ZENOH,
    EmulatorOptions,
    LinkOptions,
    emulated,
    link_kind,
    with_option,
)
from formationlab.robots.links import LINKS as LINK_KINDS
from formationlab.robots.start import StartCheck
from formationlab.robots.truth import TruthWriter
from formationlab.scenarios import AnyScenario, load_scenario

__all__ = [
    "LINKS",
    "DriveOutcome",
    "Emulator",
    "drive_to_folder",
    "live_folder",
    "make_emulator",
    "make_link",
    "make_pose_source",
    "parse_limits",
    "parse_robots",
    "parse_start_check",
    "read_poses",
    "serve",
]

#: The ``--link`` kinds: the names of the table in :mod:`formationlab.robots.links`.
LINKS = tuple(k.name for k in LINK_KINDS)
#: Largest number of robots one link or emulator serves.
MAX_ROBOTS = 1000


def parse_robots(text: str, flag: str = "--robots") -> list[str]:
    """A comma-separated robot list (addresses, serial devices or namespaces); ValueError when empty."""
    items = [s.strip() for s in text.split(",")]
    if not text.strip() or any(not s for s in items):
        raise ValueError(f"{flag} = {text!r}: expected a comma-separated list of robots, none empty")
    if len(set(items)) != len(items):
        dup = next(s for s in items if items.count(s) > 1)
        raise ValueError(f"{flag} = {text!r}: robot {dup!r} is given twice")
    if len(items) > MAX_ROBOTS:
        raise ValueError(f"{flag}: {len(items)} robots given, at most {MAX_ROBOTS} allowed")
    return items


def parse_start_check(text: str, *, place: bool = False, measured: bool = False) -> StartCheck:
    """``--start-tolerance M,DEG`` (metres, degrees) with ``--place`` and ``--initial`` as a start check."""
    parts = text.split(",")
    try:
        metres, degrees = (float(p) for p in parts)
    except ValueError:
        raise ValueError(
            f"--start-tolerance = {text!r}: expected M,DEG (metres, degrees), e.g. 0.1,5"
        ) from None
    if not (0 < metres <= 1e6 and 0 < degrees <= 180):
        raise ValueError(f"--start-tolerance = {text!r}: allowed are 0 < M <= 1e6 and 0 < DEG <= 180")
    return StartCheck(place, metres, math.radians(degrees), measured=measured)


def parse_limits(text: str, flag: str = "--robot-limits") -> RobotLimits:
    """``"V,OMEGA"`` as the robots' own limits [m/s, rad/s]; ValueError unless two positive numbers."""
    parts = text.split(",")
    try:
        v, w = (float(p) for p in parts)
    except ValueError:
        raise ValueError(
            f"{flag} = {text!r}: expected V_MAX,OMEGA_MAX in m/s and rad/s, e.g. 0.5,1.5"
        ) from None
    if not (0 < v <= 100 and 0 < w <= 100):
        raise ValueError(f"{flag} = {text!r}: both limits must be in (0, 100]")
    return RobotLimits(v, w)


def make_link(
    kind: str,
    robots: Sequence[str],
    *,
    baud: int = 9600,
    zenoh: str = DEFAULT_ZENOH,
    domain: int = 0,
    limits: RobotLimits | None = None,
    starts: FloatArray | None = None,
) -> Link:
    """The link of ``--link KIND --robots ...``; ``local`` emulates the robots at ``starts`` in-process.

    The entry of :mod:`formationlab.robots.links` builds it (``from_options`` of its link class).
    """
    options = LinkOptions(tuple(robots), baud=baud, zenoh=zenoh, domain=domain, limits=limits, starts=starts)
    return link_kind(kind).make(options)


def make_pose_source(link: Link, topic: str | None, simstat: bool = False) -> PoseSource | None:
    """The external pose source of ``--pose-topic`` or ``--pose-source simstat`` (None: odometry).

    ``--pose-topic``: ROS 2 ``PoseStamped`` in the scenario frame; ``simstat``: the simulator's true pose
    (ARCOS SIMSTAT, in the simulator's world frame).
    """
    if simstat:
        if topic is not None:
            raise ValueError(f"--pose-source simstat and --pose-topic = {topic!r}: give one pose source")
        if not callable(getattr(link, "simstat_source", None)):
            raise ValueError(
                f"--pose-source simstat: only with --link arcos (to a simulator), not {link.kind}"
            )
        simstat_source: PoseSource = link.simstat_source()  # type: ignore[attr-defined]
        return simstat_source
    if topic is None:
        return None
    kinds = with_option("--pose-topic")
    if link.kind not in kinds:
        raise ValueError(f"--pose-topic = {topic!r}: only with --link {' or '.join(kinds)}")
    source: PoseSource = link.pose_source(topic)  # type: ignore[attr-defined]
    return source


def _poses_array(data: Any, where: str, n: int | None) -> FloatArray:
    rows = data.get("poses") if isinstance(data, dict) else data
    try:
        arr = np.asarray(rows, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{where}: poses must be a list of [x, y, theta] rows of numbers") from None
    if arr.ndim != 2 or arr.shape[1] != 3 or arr.shape[0] == 0:
        raise ValueError(f"{where}: poses must be a list of [x, y, theta] rows, got shape {arr.shape}")
    if not np.isfinite(arr).all() or np.abs(arr).max() > 1e6:
        raise ValueError(f"{where}: poses must be finite and within +-1e6")
    if n is not None and arr.shape[0] != n:
        raise ValueError(f"{where}: {arr.shape[0]} poses given, {n} robots expected")
    return arr


def read_poses(spec: str, n: int | None, *, seed: int | None = None, flag: str = "--initial") -> FloatArray:
    """Per-robot poses ``(N, 3)`` from ``spec``.

    ``spec`` is a ``.json`` file (a list of ``[x, y, theta]`` rows, or ``{"poses": [...]}``), a ``.toml``
    file with ``poses = [[x, y, theta], ...]``, or a scenario (built-in name or file): its start poses for
    ``seed``.
    """
    path = FsPath(spec)
    if path.suffix.lower() in (".json", ".toml") and not path.is_file():
        raise ValueError(f"{flag} = {spec}: no such file")
    if path.suffix.lower() == ".json":
        if path.stat().st_size > 10_000_000:
            raise ValueError(f"{flag} = {spec}: larger than 10 MB")
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ValueError(f"{flag} = {spec}: not JSON ({exc})") from None
        return _poses_array(data, f"{flag} = {spec}", n)
    if path.suffix.lower() == ".toml":
        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
            raise ValueError(f"{flag} = {spec}: not TOML ({exc})") from None
        if "poses" in data:  # a poses file; anything else is a scenario
            return _poses_array(data, f"{flag} = {spec}", n)
    from formationlab.sim.build import start_poses, streams

    scenario = load_scenario(spec)
    start = start_poses(scenario, streams(seed, scenario.seed)[1].initial)
    if n is not None and start.shape[0] != n:
        raise ValueError(f"{flag} = {spec}: the scenario has {start.shape[0]} vehicles, {n} robots expected")
    return start


@dataclass
class DriveOutcome:
    """A finished ``drive``: the run, its summary (claims included) and the files written."""

    run: DriveResult
    summary: dict[str, Any]
    written: list[FsPath]

    @property
    def exit_code(self) -> int:
        """3 when a fault ended the run (one of ``FAULTS``), 130 when it was interrupted, else 0."""
        if self.run.status in FAULTS:
            return 3
        return 130 if self.run.status == "interrupted" else 0


def live_folder(scenario: AnyScenario, seed: int, started: float | None = None) -> FsPath:
    """The default folder of a live run: ``runs/NAME-live-sSEED-YYYYmmdd-HHMMSS`` (local time of the start).

    Every live run gets its own folder: a robot run cannot be repeated, so none replaces another.
    """
    stamp = time.strftime("%Y%m%d-%H%M%S", time.localtime(started))
    return FsPath("runs") / f"{scenario.name}-live-s{seed}-{stamp}"


def drive_to_folder(
    scenario: AnyScenario,
    link: Link,
    out_dir: FsPath,
    *,
    seed: int | None = None,
    duration: float | None = None,
    stale: float = 1.0,
    pose_noise: float = 0.1,
    latency: float | None = None,
    initial: FloatArray | None = None,
    poses: PoseSource | None = None,
    connect_timeout: float = 5.0,
    plots: bool = True,
    mcap: FsPath | None = None,
    stop: threading.Event | None = None,
    on_cycle: Callable[[int, int], None] | None = None,
    start: StartCheck | None = None,
) -> DriveOutcome:
    """Drive (:func:`formationlab.robots.drive.drive`), judge the claims, write the run folder (and MCAP)."""
    run = drive(
        scenario,
        link,
        seed=seed,
        duration=duration,
        stale=stale,
        pose_noise=pose_noise,
        latency=latency,
        initial=initial,
        poses=poses,
        connect_timeout=connect_timeout,
        stop=stop,
        on_cycle=on_cycle,
        start=start,
    )
    summary = judge(scenario, run.result, t_final=duration)
    summary["live"] = _json_safe(run.live)
    prov = summary.setdefault("provenance", {})
    # a live run is never the same run twice: its key names the link, the robots and the start time
    prov["run_key"] = f"live-{link.kind}-{int(run.live['wall_start'] * 1e3)}-{prov.get('run_key', '')}"
    prov["robots"] = list(link.names)
    written = write_run(run.result, summary, out_dir, plots=plots)
    if mcap is not None:
        from formationlab.results.mcap import write_mcap

        written.append(write_mcap(run.result, mcap))
    return DriveOutcome(run, summary, written)


def _json_safe(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


class Emulator(Protocol):
    """What ``formationlab robots`` runs: emulated robots that serve a link from a background thread."""

    def start(self) -> Any:
        """Listen and serve in the background (an OSError naming the port or endpoint when it cannot)."""
        ...

    def close(self) -> None:
        """Stop serving; the robots' connections close."""
        ...


def serve(
    emulator: Emulator,
    stop: threading.Event,
    on_ready: Callable[[], None] | None = None,
    truth: FsPath | None = None,
) -> None:
    """Start ``emulator``, call ``on_ready``, serve until ``stop`` is set or Ctrl-C, then close it.

    ``truth``: write every robot's true pose there every 0.1 s
    (:class:`~formationlab.robots.truth.TruthWriter`); an error writing it ends the serving (OSError).
    """
    emulator.start()
    writer = None
    try:
        if truth is not None:
            writer = TruthWriter(emulator, truth, _names(emulator)).start()  # type: ignore[arg-type]
        if on_ready is not None:
            on_ready()
        while not stop.wait(0.2):
            if writer is not None and writer.error is not None:
                raise writer.error
    except KeyboardInterrupt:
        pass
    finally:
        try:
            if writer is not None:
                writer.close()
        finally:
            emulator.close()


def _names(emulator: Emulator) -> list[str]:
    """What a drive calls each emulated robot: its address (ARCOS) or its namespace (ROS 2)."""
    for attr in ("addresses", "namespaces"):
        names = getattr(emulator, attr, None)
        if names:
            return list(names)
    raise ValueError("this emulator names no robots: it cannot write a truth file")


def make_emulator(
    kind: str,
    count: int,
    *,
    port: int = 8101,
    zenoh: str = DEFAULT_ZENOH,
    latency: float = 0.0,
    loss: float = 0.0,
    noise: float = 0.0,
    starts: FloatArray | None = None,
    watchdog: float = 0.5,
    seed: int | None = None,
    subtypes: Sequence[str] = ("p3dx",),
    mode: str = "formationlab",
) -> Emulator:
    """The emulator of ``formationlab robots --link KIND --count N ...`` (not started)."""
    if not 1 <= count <= MAX_ROBOTS:
        raise ValueError(f"--count = {count}: must be 1..{MAX_ROBOTS}")
    if not 0.0 <= loss < 1.0:
        raise ValueError(f"--loss = {loss:g}: must be in [0, 1)")
    if not (math.isfinite(latency) and 0.0 <= latency <= 10.0):
        raise ValueError(f"--latency = {latency * 1e3:g} ms: must be 0..10000 ms")
    if not (math.isfinite(noise) and 0.0 <= noise <= 10.0):
        raise ValueError(f"--noise = {noise:g}: must be 0..10 (m and rad)")
    if not (math.isfinite(watchdog) and 0.0 < watchdog <= 60.0):
        raise ValueError(f"--watchdog = {watchdog:g}: must be in (0, 60] s")
    if starts is not None and starts.shape[0] != count:
        raise ValueError(f"--start: {starts.shape[0]} poses for --count {count}")
    entry = next((k for k in LINK_KINDS if k.name == kind and k.emulator is not None), None)
    if entry is None:
        raise ValueError(f"--link = {kind!r}: the emulator speaks {' or '.join(emulated())}")
    if mode != "formationlab" and "--mode" not in entry.emulator_options:
        raise ValueError(
            f"--mode = {mode}: only with --link {' or '.join(with_option('--mode', emulator=True))}"
        )
    options = EmulatorOptions(
        port, zenoh, tuple(subtypes), starts, latency, loss, noise, watchdog, seed, mode
    )
    emulator: Emulator = entry.emulate(count, options)
    return emulator
