"""ROS 2 robots over ``rmw_zenoh``: the link, an external pose source and an emulator, without ROS 2.

``link.py`` holds the link (:class:`Ros2Link`: ``cmd_vel`` out, ``odom`` in, per robot namespace) and
:class:`PoseStampedSource` (poses from an external tracker); ``emulator.py`` the robots that answer
(:class:`Ros2Emulator`, standing in for ``rmw_zenohd`` and the robots); ``messages.py`` what a ROS 2
node puts on the wire (key expressions, CDR payloads, attachments, liveliness tokens); ``session.py``
the one Zenoh session a node's entities share. The link is the ``ros2`` entry of ``LINKS``
(``robots/links.py``). A message type is added in ``messages.py`` (its type hash included) and tested
in tests/robots/ros2/test_ros2_messages.py.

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
