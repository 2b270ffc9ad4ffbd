"""ROS 2 robots over ``rmw_zenoh``: the link, an external pose source and an emulator, without ROS 2.

The classes are imported on first use, so ``import formationlab.robots.ros2`` works without the optional
``zenoh`` and ``rosbags`` packages; using a class without them raises a
:class:`~formationlab.robots.link.LinkError` that names the ``[robots]`` extra.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from formationlab.robots.ros2.emulator import Ros2Emulator
    from formationlab.robots.ros2.link import PoseStampedSource, Ros2Link

__all__ = ["PoseStampedSource", "Ros2Emulator", "Ros2Link"]


def __getattr__(name: str) -> Any:
    if name in ("Ros2Link", "PoseStampedSource"):
        from formationlab.robots.ros2 import link

        return getattr(link, name)
    if name == "Ros2Emulator":
        from formationlab.robots.ros2 import emulator

        return emulator.Ros2Emulator
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
