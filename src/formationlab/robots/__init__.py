"""Driving robots: the link interface, the links (ARCOS, ROS 2 over Zenoh, local), their emulators, the loop.

``link.py`` is the one interface every link implements (``Link``: ``open``, ``latest``, ``send``, ``stop``,
``close``); ``arcos/``, ``ros2/`` and ``local.py`` are the links and emulators; ``drive.py`` the real-time
loop; ``start.py`` how the loop makes sure of the robots' start (placing simulated robots, or refusing a
start that is off); ``truth.py`` the emulators' truth file and a live run judged on it; ``session.py``
what ``formationlab drive`` and ``formationlab robots`` call. ``links.py`` holds the
table of ``--link`` choices (``LINKS``: name, link class, emulator, extra, options), from which the
command line takes its choices.

To add a link: write its module, with a class that implements ``Link`` (its ``kind`` is the table
name) and a classmethod ``from_options(options: LinkOptions)``, and an emulator class with
``from_options(count, options: EmulatorOptions)`` if it has one; add one ``LinkKind`` entry to ``LINKS``
in ``links.py``. tests/robots/test_links.py then checks the entry against its classes and the command
line. The links need the ``[robots]`` extra; they are imported only when asked for.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from formationlab import _lazy

if TYPE_CHECKING:
    from formationlab.robots.link import Link, LinkError, PoseSample, PoseSource, RobotLimits
    from formationlab.robots.links import LINKS, LinkKind, LinkOptions

#: Where each public name lives, imported on first use (so that the command line reads the table quickly).
_LAZY: dict[str, tuple[str, ...]] = {
    "formationlab.robots.link": ("Link", "LinkError", "PoseSample", "PoseSource", "RobotLimits"),
    "formationlab.robots.links": ("LINKS", "LinkKind", "LinkOptions"),
}

__all__ = ["LINKS", "Link", "LinkError", "LinkKind", "LinkOptions", "PoseSample", "PoseSource", "RobotLimits"]

__getattr__, __dir__ = _lazy.attach(__name__, _LAZY)
