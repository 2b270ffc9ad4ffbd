"""A run as an MCAP file with ROS 2 message types, to open in Foxglove or any rosbag2-aware tool.

Topics, for each robot ``i`` (``robotI``):

* ``/robotI/odom`` (``nav_msgs/msg/Odometry``): the recorded pose at every sample, in the frame ``map``
  (the scenario's frame), with the body-frame speeds estimated from the next sample;
* ``/robotI/cmd_vel`` (``geometry_msgs/msg/Twist``): the command applied over each step;
* ``/robotI/slot`` (``geometry_msgs/msg/PoseStamped``): the robot's slot (its virtual vehicle) in ``map``;

and ``/formationlab/events`` (``std_msgs/msg/String``): each event of the run as one JSON object. With
``markers=True`` also ``/formationlab/footprints`` (``visualization_msgs/msg/MarkerArray``): at every
sample one flat box per vehicle of its footprint's length and width (a small sphere for a point vehicle),
in the robot's colour, which Foxglove's 3D panel draws.

The message definitions come from the ROS 2 (Jazzy) definitions that ``rosbags`` ships, so nothing is
fetched at run time. Writing needs the ``mcap`` and ``mcap-ros2-support`` packages (``[robots]`` extra).
"""

from __future__ import annotations

import importlib
import json
import math
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from formationlab._typing import FloatArray
from formationlab.results.io import atomic_write
from formationlab.results.trajectory import Trajectory

__all__ = ["TOPIC_TYPES", "require_packages", "write_mcap"]

#: ROS 2 type of each topic kind.
TOPIC_TYPES = {
    "odom": "nav_msgs/msg/Odometry",
    "cmd_vel": "geometry_msgs/msg/Twist",
    "slot": "geometry_msgs/msg/PoseStamped",
    "events": "std_msgs/msg/String",
    "footprints": "visualization_msgs/msg/MarkerArray",
}


def _need(module: str, dist: str, flag: str = "--mcap") -> Any:
    try:
        return importlib.import_module(module)
    except ImportError:
        raise ValueError(
            f"{flag} needs the Python package {dist!r}: pip install 'formationlab[robots]'"
        ) from None


def require_packages(flag: str = "--mcap") -> None:
    """ValueError (one line naming ``formationlab[robots]``) unless the packages MCAP writing needs import.

    For commands to say so before they start (``drive --mcap`` before driving), not after.
    """
    _need("mcap_ros2.writer", "mcap-ros2-support", flag)
    _need("mcap", "mcap", flag)
    _need("rosbags.typesys", "rosbags", flag)


def _stamp(ns: int) -> dict[str, int]:
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def _quat(yaw: float) -> dict[str, float]:
    return {"x": 0.0, "y": 0.0, "z": math.sin(0.5 * yaw), "w": math.cos(0.5 * yaw)}


def _vec(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> dict[str, float]:
    return {"x": x, "y": y, "z": z}


def _colour(i: int, n: int) -> dict[str, float]:
    """A distinct opaque colour for robot ``i`` of ``n`` (hue spread around the circle)."""
    import colorsys

    golden = 0.618033988749895
    r, g, b = colorsys.hsv_to_rgb((i * golden) % 1.0 if n > 10 else i / max(n, 1), 0.75, 0.9)
    return {"r": r, "g": g, "b": b, "a": 1.0}


def _marker(header: dict[str, Any], i: int, pose: Any, dims: Any, colour: dict[str, float]) -> dict[str, Any]:
    """A ``visualization_msgs/msg/Marker`` of robot ``i``'s footprint at ``pose`` (all fields set)."""
    length, width = (float(c) for c in dims)
    point = length <= 0 or width <= 0
    x, y, th = (float(c) for c in pose)
    return {
        "header": header,
        "ns": "footprints",
        "id": i,
        "type": 2 if point else 1,  # SPHERE or CUBE
        "action": 0,
        "pose": {"position": _vec(x, y, 0.1), "orientation": _quat(th)},
        "scale": _vec(0.2, 0.2, 0.2) if point else _vec(length, width, 0.2),
        "color": colour,
        "lifetime": {"sec": 0, "nanosec": 0},
        "frame_locked": False,
        "points": [],
        "colors": [],
        "texture_resource": "",
        "texture": {"header": header, "format": "", "data": []},
        "uv_coordinates": [],
        "text": f"robot{i}",
        "mesh_resource": "",
        "mesh_file": {"filename": "", "data": []},
        "mesh_use_embedded_materials": False,
    }


def write_mcap(
    result: Trajectory,
    path: FsPath | str,
    *,
    start_time: float | None = None,
    markers: bool = False,
    flag: str = "--mcap",
) -> FsPath:
    """Write ``result`` as an MCAP file at ``path`` (atomically) and return the path.

    ``start_time`` is the wall-clock time [s since the epoch] of the first sample; default the run's
    ``meta["live"]["wall_start"]`` for a live run, else 0 (the simulation's time). ``markers`` adds the
    footprint markers; ``flag`` names the option in the error about a missing package.
    """
    writer_mod = _need("mcap_ros2.writer", "mcap-ros2-support", flag)
    _need("mcap", "mcap", flag)
    typesys = _need("rosbags.typesys", "rosbags", flag)
    store = typesys.get_typestore(typesys.Stores.ROS2_JAZZY)
    out = FsPath(path)
    if start_time is None:
        start_time = float(result.meta.get("live", {}).get("wall_start", 0.0))
    t0 = round(start_time * 1e9)

    def write(tmp: FsPath) -> None:
        with open(tmp, "wb") as fh:
            w = writer_mod.Writer(fh)
            schema = {
                kind: w.register_msgdef(name, store.generate_msgdef(name, ros_version=2)[0])
                for kind, name in TOPIC_TYPES.items()
                if markers or kind != "footprints"
            }
            _write_samples(w, schema, result, t0, markers)
            for e in result.events:
                ns = t0 + round(float(e["t"]) * 1e9)
                w.write_message(
                    "/formationlab/events",
                    schema["events"],
                    {"data": json.dumps(e)},
                    log_time=ns,
                    publish_time=ns,
                )
            w.finish()

    atomic_write(out, write)
    return out


def _write_samples(w: Any, schema: dict[str, Any], result: Trajectory, t0: int, markers: bool) -> None:
    """Every sample's messages, in time order: per robot odometry, command and slot, then the markers."""
    times = [t0 + round(float(t) * 1e9) for t in result.t]
    poses = np.asarray(result.poses, dtype=float)
    slots = result.world_slots() if "slots" in result else None
    n = result.n_robots
    colours = [_colour(i, n) for i in range(n)]
    for k, ns in enumerate(times):
        for i in range(n):
            for topic, kind, message in _robot_messages(result, poses, slots, k, i, ns):
                w.write_message(topic, schema[kind], message, log_time=ns, publish_time=ns)
        if markers:
            header = {"stamp": _stamp(ns), "frame_id": "map"}
            array = {
                "markers": [
                    _marker(header, i, poses[k, i], result.footprints[i], colours[i]) for i in range(n)
                ]
            }
            w.write_message(
                "/formationlab/footprints", schema["footprints"], array, log_time=ns, publish_time=ns
            )


def _robot_messages(
    result: Trajectory, poses: FloatArray, slots: FloatArray | None, k: int, i: int, ns: int
) -> list[tuple[str, str, dict[str, Any]]]:
    """Robot ``i``'s messages of sample ``k`` (time stamp ``ns``): ``(topic, kind, message)`` each.

    The odometry's twist is the motion to the next sample (zero at the last); the command exists for every
    sample but the last; the slot where the run has one.
    """
    x, y, th = (float(c) for c in poses[k, i])
    if k + 1 < len(result.t):
        dx, dy = poses[k + 1, i, :2] - poses[k, i, :2]
        dth = math.remainder(float(poses[k + 1, i, 2]) - th, 2 * math.pi)
        v = float(dx * math.cos(th) + dy * math.sin(th)) / result.dt
        w_ = dth / result.dt
    else:
        v = w_ = 0.0
    header = {"stamp": _stamp(ns), "frame_id": "map"}
    odom = {
        "header": header,
        "child_frame_id": f"robot{i}/base_link",
        "pose": {"pose": {"position": _vec(x, y), "orientation": _quat(th)}, "covariance": [0.0] * 36},
        "twist": {"twist": {"linear": _vec(v), "angular": _vec(z=w_)}, "covariance": [0.0] * 36},
    }
    out: list[tuple[str, str, dict[str, Any]]] = [(f"/robot{i}/odom", "odom", odom)]
    if k < result.commands.shape[0]:
        cv, cw = (float(c) for c in result.commands[k, i])
        out.append((f"/robot{i}/cmd_vel", "cmd_vel", {"linear": _vec(cv), "angular": _vec(z=cw)}))
    if slots is not None and np.isfinite(slots[k, i]).all():
        sx, sy = (float(c) for c in slots[k, i])
        yaw = float(poses[k, 0, 2]) if result.controller == "leader-follower" else 0.0
        slot = {"header": header, "pose": {"position": _vec(sx, sy), "orientation": _quat(yaw)}}
        out.append((f"/robot{i}/slot", "slot", slot))
    return out
