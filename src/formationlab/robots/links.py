"""The table of robot links: ``--link NAME`` -> its link class, its emulator, its extra and its options.

``formationlab drive --link`` and ``formationlab robots --link`` take their choices and their options'
help from :data:`LINKS`; :func:`formationlab.robots.session.make_link` and ``make_emulator`` build what an
entry names. Each link class has a ``from_options(options: LinkOptions)`` classmethod, each emulator
class a ``from_options(count, options: EmulatorOptions)``: they take what they need and check it.

This module imports only the standard library: the command line builds its parser from it quickly.
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from formationlab._errors import Param, naming

if TYPE_CHECKING:
    from formationlab._typing import FloatArray
    from formationlab.robots.link import Link, RobotLimits

__all__ = ["LINKS", "EmulatorOptions", "LinkKind", "LinkOptions", "emulated", "link_kind", "with_option"]

#: The Zenoh router endpoint of the ROS 2 link and emulator unless given.
DEFAULT_ZENOH = "tcp/127.0.0.1:7447"


@dataclass(frozen=True)
class LinkOptions:
    """What ``formationlab drive`` hands a link class (``from_options``); each takes the fields it needs.

    Attributes
    ----------
    robots : sequence of str
        ``--robots``: one address, device or namespace per vehicle, in order.
    baud : int
        ``--baud``: serial baud rate.
    zenoh : str
        ``--zenoh``: the Zenoh router endpoint.
    domain : int
        ``--domain``: the ROS 2 domain id.
    limits : RobotLimits or None
        ``--robot-limits``: the robots' own speed limits, where the link cannot ask the robots.
    starts : ndarray, shape (N, 3), or None
        Where the robots stand (an in-process emulation puts them there).
    """

    robots: Sequence[str]
    baud: int = 9600
    zenoh: str = DEFAULT_ZENOH
    domain: int = 0
    limits: RobotLimits | None = None
    starts: FloatArray | None = None


@dataclass(frozen=True)
class EmulatorOptions:
    """What ``formationlab robots`` hands an emulator class (``from_options``), already range-checked.

    ``port``, ``subtypes`` and ``mode`` (``--port``, ``--subtypes``, ``--mode``) and ``zenoh`` are per
    protocol; the rest, :attr:`common`, every emulator takes: ``starts``, ``latency`` [s], ``loss``,
    ``noise``, ``watchdog`` [s] and ``seed``.
    """

    port: int = 8101
    zenoh: str = DEFAULT_ZENOH
    subtypes: Sequence[str] = ("p3dx",)
    starts: FloatArray | None = None
    latency: float = 0.0
    loss: float = 0.0
    noise: float = 0.0
    watchdog: float = 0.5
    seed: int | None = None
    mode: str = "formationlab"

    @property
    def common(self) -> dict[str, Any]:
        """The keyword arguments every emulator class takes."""
        return {
            "starts": self.starts,
            "latency": self.latency,
            "loss": self.loss,
            "noise": self.noise,
            "watchdog": self.watchdog,
            "seed": self.seed,
        }


@dataclass(frozen=True)
class LinkKind:
    """One ``--link`` choice.

    Attributes
    ----------
    name : str
        The ``--link`` value, and the ``kind`` of the link objects it makes.
    summary : str
        One line on how it reaches the robots.
    link : str
        ``"module:Class"`` of its :class:`~formationlab.robots.link.Link` (with ``from_options``).
    emulator : str or None
        ``"module:Class"`` of its emulator for ``formationlab robots`` (None: none).
    where : str
        Where the emulator serves, as ``formationlab robots`` prints it (``str.format`` with ``port``,
        ``last`` port and ``zenoh``).
    extra : str or None
        The optional extra (``pip install 'formationlab[EXTRA]'``) its packages come with.
    packages : tuple of str
        The modules of that extra it may import (ARCOS: ``serial`` for serial devices only).
    options : tuple of str
        The ``formationlab drive`` options it reads, besides ``--link``.
    emulator_options : tuple of str
        The ``formationlab robots`` options its emulator reads, besides the common ones.
    names_robots : bool
        Whether ``--robots`` names the robots (False: the link names them itself).
    """

    name: str
    summary: str
    link: str
    emulator: str | None = None
    where: str = ""
    extra: str | None = None
    packages: tuple[str, ...] = ()
    options: tuple[str, ...] = ()
    emulator_options: tuple[str, ...] = ()
    names_robots: bool = True

    def make(self, options: LinkOptions) -> Link:
        """The link, not yet open."""
        made: Any = _load(self.link).from_options(options)
        return made  # type: ignore[no-any-return]

    def emulate(self, count: int, options: EmulatorOptions) -> Any:
        """The emulator of ``count`` robots, not yet started (ValueError: no emulator for this link)."""
        if self.emulator is None:
            speaks = " or ".join(emulated())
            raise naming(ValueError, Param("link"), f" = {self.name!r}: the emulator speaks {speaks}")
        return _load(self.emulator).from_options(count, options)


def _load(path: str) -> Any:
    module, _, name = path.partition(":")
    return getattr(importlib.import_module(module), name)


#: Every ``--link`` choice, in the order the command line lists them.
LINKS: tuple[LinkKind, ...] = (
    LinkKind(
        "arcos",
        "ARCOS over TCP or serial (Pioneer, AmigoBot, MobileSim)",
        "formationlab.robots.arcos.link:ArcosLink",
        "formationlab.robots.arcos.emulator:ArcosEmulator",
        where="127.0.0.1:{port}..{last}",
        extra="robots",
        packages=("serial",),
        options=("--robots", "--baud"),
        emulator_options=("--port", "--subtypes", "--mode"),
    ),
    LinkKind(
        "ros2",
        "ROS 2 over a Zenoh router",
        "formationlab.robots.ros2.link:Ros2Link",
        "formationlab.robots.ros2.emulator:Ros2Emulator",
        where="router {zenoh}",
        extra="robots",
        packages=("zenoh", "rosbags"),
        options=("--robots", "--zenoh", "--domain", "--robot-limits", "--pose-topic"),
        emulator_options=("--zenoh",),
    ),
    LinkKind(
        "local",
        "emulated robots in this process",
        "formationlab.robots.local:LocalLink",
        options=("--robot-limits",),
        names_robots=False,
    ),
)


def link_kind(name: str) -> LinkKind:
    """The entry of ``--link name``; ValueError naming the choices for any other name."""
    for entry in LINKS:
        if entry.name == name:
            return entry
    raise naming(ValueError, Param("link"), f" = {name!r}: allowed {', '.join(k.name for k in LINKS)}")


def emulated() -> tuple[str, ...]:
    """The links that ``formationlab robots`` can emulate."""
    return tuple(k.name for k in LINKS if k.emulator is not None)


def with_option(option: str, *, emulator: bool = False) -> tuple[str, ...]:
    """The links that read a ``formationlab drive`` option (or, ``emulator``, a ``robots`` option)."""
    return tuple(k.name for k in LINKS if option in (k.emulator_options if emulator else k.options))
