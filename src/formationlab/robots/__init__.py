"""Driving robots: the link interface, the links (ARCOS, ROS 2 over Zenoh, local), their emulators, the loop.

``link.py`` is the one interface every link implements (``Link``: ``open``, ``latest``, ``send``, ``stop``,
``close``); ``arcos/``, ``ros2/`` and ``local.py`` are the links and emulators; ``drive.py`` the real-time
loop; ``session.py`` what ``formationlab drive`` and ``formationlab robots`` call. ``links.py`` holds the
table of ``--link`` choices (``LINKS``: name, link class, emulator, extra, options), from which the
command line takes its choices.

To add a link: write its module, with a class that implements ``Link`` (its ``kind`` is the table
name) and a classmethod ``from_options(options: LinkOptions)``, and an emulator class with
``from_options(count, options: EmulatorOptions)`` if it has one; add one ``LinkKind`` entry to ``LINKS``
in ``links.py``. tests/robots/test_links.py then checks the entry against its classes and the command
line. The links need the ``[robots]`` extra; they are imported only when asked for.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from formationlab.robots.link import Link, LinkError, PoseSample, PoseSource, RobotLimits
    from formationlab.robots.links import LINKS, LinkKind, LinkOptions

#: Where each public name lives, imported on first use (so that the command line reads the table quickly).
_LAZY: dict[str, tuple[str, ...]] = {
    "formationlab.robots.link": ("Link", "LinkError", "PoseSample", "PoseSource", "RobotLimits"),
    "formationlab.robots.links": ("LINKS", "LinkKind", "LinkOptions"),
}
_WHERE = {name: module for module, names in _LAZY.items() for name in names}

__all__ = ["LINKS", "Link", "LinkError", "LinkKind", "LinkOptions", "PoseSample", "PoseSource", "RobotLimits"]


def __getattr__(name: str) -> Any:
    """A public name, imported from its module on first use and then kept in this package."""
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
