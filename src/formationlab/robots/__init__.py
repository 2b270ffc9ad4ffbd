"""Driving robots: the link interface, the links (ARCOS, ROS 2 over Zenoh), their emulators, the live loop.

The links need the ``[robots]`` extra (``pip install formationlab[robots]``); this package imports them
only when they are asked for, so the rest of formationlab works without it.
"""

from __future__ import annotations

from formationlab.robots.link import Link, LinkError, PoseSample, PoseSource, RobotLimits

__all__ = ["Link", "LinkError", "PoseSample", "PoseSource", "RobotLimits"]
