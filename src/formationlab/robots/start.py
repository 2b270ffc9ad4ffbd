"""Where the robots stand before the first command: place them, read their true start, or refuse.

``formationlab drive`` believes odometry only relative to where each robot started; a start it assumes but
that is wrong shifts every recorded pose, and the claims are then judged on poses the robots never had
(against AMRISim: every claim passing while the true formation was 2 m off). So before the first command
:func:`known_start` finds the robots' true start where anything can tell it:

* ``--place``: the link moves each simulated robot to its start (ARCOS ``SIM_SET_POSE``) and reads back the
  pose it really took (whole mm, whole degrees), which becomes its odometry origin;
* a pose source in the scenario frame (ROS 2 ``PoseStamped``, ARCOS ``--pose-source simstat``): its first
  reports;
* a link to a simulator (ARCOS robots that say they are MobileSim or AMRISim): one SIMSTAT each.

and :func:`check_start` refuses the drive (a :class:`StartRefused`, exit 2, one line per robot) when that
start differs from the scenario's by more than the tolerance, unless the user says the start is measured
(``--initial``). Real robots on odometry alone cannot tell: they are assumed to stand where the scenario (or
``--initial``) says. docs/robots.md, "Where the robots start".
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from formationlab._errors import Param, naming
from formationlab._typing import FloatArray
from formationlab.robots.link import Link, PoseSample, PoseSource

__all__ = ["StartCheck", "StartRefused", "check_start", "known_start", "off_start"]


@dataclass(frozen=True)
class StartCheck:
    """How ``drive`` makes sure of the robots' start.

    Attributes
    ----------
    place : bool
        Move the simulated robots to their start first (``--place``; the link needs a ``place`` method).
    distance, heading : float
        The tolerance [m, rad]: a robot farther than ``distance`` from its start, or turned more than
        ``heading`` from it, refuses the drive (``--start-tolerance``, default 0.1 m and 5 degrees).
    measured : bool
        The user gave the start (``--initial``): it is taken as measured and never refused.
    """

    place: bool = False
    distance: float = 0.1
    heading: float = math.radians(5.0)
    measured: bool = False

    def __post_init__(self) -> None:
        for name, value in (("distance", self.distance), ("heading", self.heading)):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"start tolerance {name} = {value!r}: must be a positive number")


class StartRefused(ValueError):
    """The robots do not stand where the run would start them: one line per robot that is off."""


@dataclass(frozen=True)
class KnownStart:
    """What :func:`known_start` found: the true start (if anything told it), where from, and the placement."""

    truth: FloatArray | None
    source: str
    placement: FloatArray


def known_start(
    link: Link,
    poses: PoseSource | None,
    first: Sequence[PoseSample],
    placement: FloatArray,
    check: StartCheck,
    timeout: float,
) -> KnownStart:
    """The robots' true start and the odometry placement the run uses (the read-back one after a place).

    ``first`` is every robot's first report of the run's pose source (``poses``, else the link's
    odometry); ``placement`` where their odometry origins are believed to lie.
    """
    if check.place:
        place = getattr(link, "place", None)
        if not callable(place):
            raise naming(
                ValueError,
                Param("place", True),
                f": the {link.kind} link cannot place robots (only ARCOS simulators can)",
            )
        placed = np.asarray(place(placement, timeout), dtype=float)
        return KnownStart(placed, "read back after --place", placed)
    if poses is not None:
        return KnownStart(np.array([s.pose for s in first]), "the pose source", placement)
    truth = getattr(link, "truth", None)
    if callable(truth):
        got = truth(min(1.0, timeout))
        if all(g is not None for g in got):
            return KnownStart(np.array(got, dtype=float), "the simulator's SIMSTAT", placement)
    return KnownStart(None, "", placement)


def off_start(truth: FloatArray, start: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Per robot, how far ``truth`` is from ``start``: distance [m] and absolute heading difference [rad]."""
    d = np.hypot(truth[:, 0] - start[:, 0], truth[:, 1] - start[:, 1])
    th = np.abs(np.remainder(truth[:, 2] - start[:, 2] + math.pi, math.tau) - math.pi)
    return d, th


def check_start(
    names: Sequence[str], known: KnownStart, start: FloatArray, check: StartCheck, scenario: str
) -> None:
    """:class:`StartRefused` with one line per robot off its start by more than the tolerance.

    Nothing is checked when the true start is unknown or the user gave it as measured.
    """
    if known.truth is None or check.measured:
        return
    dist, turn = off_start(known.truth, start)
    off = [i for i in range(len(names)) if dist[i] > check.distance or turn[i] > check.heading]
    if not off:
        return
    tol = f"{check.distance:g} m, {math.degrees(check.heading):g} deg"
    parts: list[str | Param] = []
    for i in off:
        parts += [
            "\n" if parts else "",
            f"robot {i} ({names[i]}) stands at {_pose(known.truth[i])} ({known.source}), {scenario} starts it"
            f" at {_pose(start[i])}: {dist[i]:.3f} m and {math.degrees(turn[i]):.1f} deg off,"
            f" allowed {tol} (",
            Param("start_tolerance"),
            "); ",
            Param("place", True),
            " moves simulated robots, ",
            Param("initial"),
            " gives a measured start",
        ]
    raise naming(StartRefused, *parts)


def _pose(p: FloatArray) -> str:
    return f"({p[0]:.3f} m, {p[1]:.3f} m, {math.degrees(p[2]):.1f} deg)"
