"""The one small interface every robot link implements, and what it reports.

A link connects to ``N`` robots (``open``), reports the newest pose each robot sent (``latest``), sends
body-frame commands ``(v, omega)`` (``send``) and stops them (``stop``, ``close``). The live loop
(:mod:`formationlab.robots.drive`) sees only this interface, so ARCOS over TCP or serial, ROS 2 over Zenoh
and any later link look the same to it.

Two methods are optional, and the live loop uses them where a link or pose source has them: ``lost()``
gives, per robot, why its connection is gone (``""`` while it is fine; ARCOS), ``faults()`` why its reports
can no longer be trusted, such as a non-finite pose that the link could not report as a sample (ROS 2).
On either the loop stops every robot (statuses ``link lost`` and ``implausible``).

Units are SI throughout: metres, radians, seconds, m/s and rad/s. Times are ``time.monotonic()`` seconds.
"""

from __future__ import annotations

import importlib
import math
from dataclasses import dataclass
from types import ModuleType
from typing import Protocol, runtime_checkable

from formationlab._typing import FloatArray

__all__ = [
    "Link",
    "LinkError",
    "PoseSample",
    "PoseSource",
    "RobotLimits",
    "compose",
    "relative",
    "require_extra",
]


class LinkError(ValueError):
    """A robot cannot be reached or refused the connection: a one-line message that names the robot.

    It is a ``ValueError`` so that the command line reports it as bad input (exit 2): the address, port or
    namespace the user gave does not lead to a working robot.
    """


@dataclass(frozen=True)
class PoseSample:
    """One pose report of one robot.

    Attributes
    ----------
    x, y, theta : float
        The pose [m, m, rad] in the source's frame: the robot's odometry frame for a link (its first report
        is its origin for ARCOS), the shared frame for an external pose source.
    v, omega : float
        The measured speeds [m/s, rad/s] (NaN when the source does not report them).
    received : float
        ``time.monotonic()`` when the report arrived.
    stamp : float or None
        The source's own timestamp [s], when it sends one.
    """

    x: float
    y: float
    theta: float
    v: float = math.nan
    omega: float = math.nan
    received: float = 0.0
    stamp: float | None = None

    @property
    def pose(self) -> tuple[float, float, float]:
        """``(x, y, theta)``."""
        return (self.x, self.y, self.theta)


@dataclass(frozen=True)
class RobotLimits:
    """A robot's own bounds, which every command sent to it respects.

    ``v_max`` [m/s] bounds ``|v|`` and ``omega_max`` [rad/s] bounds ``|omega|``; ``accel`` [m/s²] and
    ``rot_accel`` [rad/s²] are the robot's acceleration limits (``None`` when unknown).
    """

    v_max: float
    omega_max: float
    accel: float | None = None
    rot_accel: float | None = None


@runtime_checkable
class PoseSource(Protocol):
    """Something that reports robot poses: a link's odometry, or an external source (motion capture)."""

    names: tuple[str, ...]

    def open(self, timeout: float) -> None:
        """Connect; :class:`LinkError` naming the robot when one does not answer within ``timeout`` s."""
        ...

    def latest(self) -> list[PoseSample | None]:
        """The newest report of every robot, in order (``None`` before a robot's first report)."""
        ...

    def close(self) -> None:
        """Release the connection. Idempotent; never raises."""
        ...


@runtime_checkable
class Link(PoseSource, Protocol):
    """A link to ``N`` robots that reports their odometry and drives them.

    Attributes
    ----------
    kind : str
        ``"arcos"`` or ``"ros2"``.
    names : tuple of str
        One name per robot (an address, a port, a namespace) used in every message about it.
    """

    kind: str

    def limits(self) -> list[RobotLimits]:
        """Every robot's own limits (known after :meth:`open`)."""
        ...

    def send(self, commands: FloatArray) -> None:
        """Send one command ``(v, omega)`` per robot, shape ``(N, 2)``, already within :meth:`limits`."""
        ...

    def stop(self) -> None:
        """Command every robot to stand still. Best effort: never raises."""
        ...

    def stats(self) -> dict[str, int]:
        """Counters of the link (``bad_packets``, ``received``, ``sent``, ...)."""
        ...


def compose(a: tuple[float, float, float], b: tuple[float, float, float]) -> tuple[float, float, float]:
    """The pose ``b`` (given in the frame of pose ``a``) in the frame ``a`` is given in: ``a ⊕ b``."""
    c, s = math.cos(a[2]), math.sin(a[2])
    th = a[2] + b[2]
    return (a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], math.atan2(math.sin(th), math.cos(th)))


def relative(a: tuple[float, float, float], b: tuple[float, float, float]) -> tuple[float, float, float]:
    """The pose ``b`` in the frame of pose ``a`` (both in one frame): ``a⁻¹ ⊕ b``."""
    c, s = math.cos(a[2]), math.sin(a[2])
    dx, dy = b[0] - a[0], b[1] - a[1]
    th = b[2] - a[2]
    return (c * dx + s * dy, -s * dx + c * dy, math.atan2(math.sin(th), math.cos(th)))


def require_extra(module: str, what: str, extra: str = "robots") -> ModuleType:
    """Import an optional dependency, or raise :class:`LinkError` naming the extra that provides it.

    ``what`` says what needs it (``"--link ros2"``); the message reads ``--link ros2 needs the Python
    package 'zenoh' (eclipse-zenoh): pip install 'formationlab[robots]'``.
    """
    try:
        return importlib.import_module(module)
    except ImportError:
        dist = {"zenoh": "eclipse-zenoh", "serial": "pyserial", "mcap_ros2": "mcap-ros2-support"}.get(
            module, module
        )
        raise LinkError(
            f"{what} needs the Python package {module!r} ({dist}): pip install 'formationlab[{extra}]'"
        ) from None
