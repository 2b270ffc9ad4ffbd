"""``--link local``: emulated robots inside the driving process, for a rehearsal without any network.

The robots move as the emulators' do (:class:`~formationlab.robots.kinematics.EmulatedRobot`, in real
time on the monotonic clock), and report their odometry: the pose relative to their start, like a robot
that was switched on where it stands.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from formationlab._errors import Param, naming
from formationlab._typing import FloatArray
from formationlab.robots.kinematics import EmulatedRobot
from formationlab.robots.link import PoseSample, RobotLimits, relative

if TYPE_CHECKING:
    from formationlab.robots.links import LinkOptions

__all__ = ["DEFAULT_LIMITS", "LocalLink"]

#: Limits of a local robot unless given: 1 m/s, 2 rad/s, 1 m/s², 3 rad/s².
DEFAULT_LIMITS = RobotLimits(1.0, 2.0, 1.0, 3.0)


class LocalLink:
    """``N`` emulated robots in this process, behind the :class:`~formationlab.robots.link.Link` interface.

    Parameters
    ----------
    starts : array_like, shape (N, 3)
        The robots' true start poses (world frame).
    limits : RobotLimits or sequence of them
        The robots' own limits (one for all, or one each).
    watchdog : float
        Seconds without a command after which a robot brakes to a stop.
    """

    kind = "local"

    @classmethod
    def from_options(cls, options: LinkOptions) -> LocalLink:
        """``--link local``: robots at ``options.starts`` with ``--robot-limits`` (or the defaults)."""
        if options.starts is None:
            raise naming(ValueError, Param("link", "local"), ": the robots' start poses are needed")
        return cls(options.starts, options.limits or DEFAULT_LIMITS)

    def __init__(
        self,
        starts: ArrayLike,
        limits: RobotLimits | Sequence[RobotLimits] = DEFAULT_LIMITS,
        *,
        watchdog: float = 0.5,
    ) -> None:
        p = np.asarray(starts, dtype=float)
        if p.ndim != 2 or p.shape[1] != 3:
            raise ValueError(f"starts: expected shape (N, 3), got {p.shape}")
        lims = [limits] * p.shape[0] if isinstance(limits, RobotLimits) else list(limits)
        self._limits = lims
        self._start = [(float(a), float(b), float(c)) for a, b, c in p]
        self.names = tuple(f"local{i}" for i in range(p.shape[0]))
        self.robots: list[EmulatedRobot] = []
        self.watchdog = watchdog
        self._lock = threading.Lock()
        self._sent = 0

    def open(self, timeout: float) -> None:
        """Power the robots on where they stand."""
        now = time.monotonic()
        self.robots = [
            EmulatedRobot(
                s[0],
                s[1],
                s[2],
                v_max=lim.v_max,
                omega_max=lim.omega_max,
                accel=lim.accel or math.inf,
                rot_accel=lim.rot_accel or math.inf,
                watchdog=self.watchdog,
                now=now,
            )
            for s, lim in zip(self._start, self._limits, strict=True)
        ]

    def latest(self) -> list[PoseSample | None]:
        """Every robot's odometry now (relative to its start)."""
        now = time.monotonic()
        out: list[PoseSample | None] = []
        with self._lock:
            for r, s in zip(self.robots, self._start, strict=True):
                r.advance(now)
                x, y, th = relative(s, (r.x, r.y, r.theta))
                out.append(PoseSample(x, y, th, r.v, r.omega, received=now))
        return out

    def limits(self) -> list[RobotLimits]:
        """The robots' own limits."""
        return list(self._limits)

    def send(self, commands: FloatArray) -> None:
        """Command every robot."""
        now = time.monotonic()
        with self._lock:
            for r, (v, w) in zip(self.robots, np.asarray(commands, dtype=float), strict=True):
                r.command(float(v), float(w), now)
            self._sent += len(self.robots)

    def stop(self) -> None:
        """Target (0, 0) for every robot."""
        now = time.monotonic()
        with self._lock:
            for r in self.robots:
                r.stop(now)

    def close(self) -> None:
        """Stop the robots (they stay where they are, for a test to inspect)."""
        self.stop()

    def stats(self) -> dict[str, int]:
        """``sent``: commands sent."""
        return {"sent": self._sent}
