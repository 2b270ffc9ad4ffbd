"""What a ROS 2 node using ``rmw_zenoh`` puts on the wire, built without a ROS 2 install.

* Topic key expressions: ``<domain>/<topic without the leading slash>/<pkg::msg::dds_::Type_>/<hash>``,
  the hash being the message type's ``RIHS01_<64 hex>`` hash (``*`` in a subscriber's key matches any).
* Payloads: CDR with the 4-byte encapsulation header ``00 01 00 00`` (little-endian), through the message
  classes and serializer of ``rosbags`` (``geometry_msgs/msg/Twist``, ``nav_msgs/msg/Odometry``,
  ``geometry_msgs/msg/PoseStamped``).
* The attachment of every sample: int64 sequence number, int64 source timestamp [ns] and the 16-byte
  publisher GID, in Zenoh's own serialization (``zenoh.ext.z_serialize``): 8 + 8 + (1 + 16) = 33 bytes,
  the GID going as a sequence with a one-byte length prefix.
* Liveliness tokens, by which ROS 2 tools discover nodes (``NN``), publishers (``MP``) and subscribers
  (``MS``): ``@ros2_lv/<domain>/<zenoh id>/<node id>/<entity id>/<kind>/<enclave>/<namespace>/<node>``
  and, for topics, ``/<topic>/<type>/<hash>/<qos>``, each ``/`` inside a name written as ``%``.

``rosbags`` and ``zenoh`` are imported on first use (:func:`typestore`, :func:`encode_attachment`), so this
module imports without them.
"""

from __future__ import annotations

import hashlib
import math
import re
import struct
from dataclasses import dataclass
from functools import cache
from typing import Any

from formationlab.robots.link import LinkError, require_extra

__all__ = [
    "DEFAULT_NODE",
    "DEFAULT_QOS",
    "ODOMETRY",
    "POSE_STAMPED",
    "TWIST",
    "Attachment",
    "NonFinite",
    "OdomReport",
    "PoseReport",
    "check_name",
    "dds_type_name",
    "decode_attachment",
    "decode_odometry",
    "decode_pose_stamped",
    "decode_twist",
    "encode_attachment",
    "encode_odometry",
    "encode_pose_stamped",
    "encode_twist",
    "entity_token",
    "gid",
    "node_token",
    "pose_topic",
    "quaternion_to_yaw",
    "topic_key",
    "topic_name",
    "type_hash",
    "typestore",
    "yaw_to_quaternion",
]

TWIST = "geometry_msgs/msg/Twist"
ODOMETRY = "nav_msgs/msg/Odometry"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"

#: The node name the live loop's link declares.
DEFAULT_NODE = "formationlab_drive"
#: The QoS field of a liveliness token: reliable, volatile, keep-last 10 (rmw_zenoh writes defaults as empty).
DEFAULT_QOS = "::,10:,:,:,,"

_WHAT = "--link ros2"
_TOKEN = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


@cache
def typestore() -> Any:
    """The ROS 2 Jazzy message types of ``rosbags`` (built once)."""
    require_extra("rosbags", _WHAT)
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


@cache
def type_hash(typename: str) -> str:
    """The type's ``RIHS01_<64 hex>`` hash, e.g. for ``geometry_msgs/msg/Twist``."""
    return str(typestore().hash_rihs01(typename))


def dds_type_name(typename: str) -> str:
    """``geometry_msgs/msg/Twist`` → ``geometry_msgs::msg::dds_::Twist_``."""
    pkg, kind, name = typename.split("/")
    return f"{pkg}::{kind}::dds_::{name}_"


# --- names -----------------------------------------------------------------------------------------


def check_name(name: str, what: str, *, allow_root: bool = False) -> str:
    """Validate a ROS 2 namespace or topic name; return it absolute, without a trailing ``/``.

    Allowed: tokens of letters, digits and ``_`` (not starting with a digit, no ``__``), separated by
    single ``/``, an optional leading ``/`` (the name is absolute either way). ``allow_root`` admits the
    root namespace ``/`` (a robot whose topics are ``/cmd_vel`` and ``/odom``). Anything else raises
    :class:`LinkError` naming ``what`` and the value.
    """
    allowed = "letters, digits and '_' in tokens separated by '/', a token not starting with a digit, no '__'"
    stripped = name[1:] if name.startswith("/") else name
    if stripped == "" and allow_root:
        return "/"
    tokens = stripped.split("/")
    if not stripped or any(not _TOKEN.fullmatch(t) or "__" in t for t in tokens):
        raise LinkError(f"{what} {name!r} is not a valid ROS 2 name: allowed are {allowed}")
    return "/" + stripped


def topic_name(namespace: str, relative: str) -> str:
    """The absolute topic ``relative`` in ``namespace``: ``("robot1", "cmd_vel")`` → ``/robot1/cmd_vel``."""
    ns = check_name(namespace, "namespace", allow_root=True)
    return (ns.rstrip("/") + "/" + relative.lstrip("/")) if ns != "/" else "/" + relative.lstrip("/")


def topic_key(domain_id: int, topic: str, typename: str, *, any_hash: bool = False) -> str:
    """The key expression of ``topic`` (absolute) with messages of ``typename``.

    ``any_hash`` puts ``*`` in the hash's place, as a subscriber that accepts every version of the type.
    """
    h = "*" if any_hash else type_hash(typename)
    return f"{domain_id}/{topic.lstrip('/')}/{dds_type_name(typename)}/{h}"


def _mangle(name: str) -> str:
    return name.replace("/", "%")


def node_token(
    domain_id: int, zid: str, node_id: int, node: str, namespace: str = "/", enclave: str = "/"
) -> str:
    """The liveliness key expression a node declares (``NN``); its entity id is its node id."""
    return f"@ros2_lv/{domain_id}/{zid}/{node_id}/{node_id}/NN/{_mangle(enclave)}/{_mangle(namespace)}/{node}"


def entity_token(
    domain_id: int,
    zid: str,
    node_id: int,
    entity_id: int,
    kind: str,
    node: str,
    topic: str,
    typename: str,
    *,
    namespace: str = "/",
    enclave: str = "/",
    qos: str = DEFAULT_QOS,
) -> str:
    """The liveliness key expression of a publisher (``kind="MP"``) or subscriber (``"MS"``) of a node."""
    if kind not in ("MP", "MS"):
        raise ValueError(f"entity kind {kind!r}: allowed are 'MP' (publisher) and 'MS' (subscriber)")
    return (
        f"@ros2_lv/{domain_id}/{zid}/{node_id}/{entity_id}/{kind}/{_mangle(enclave)}/{_mangle(namespace)}/"
        f"{node}/{_mangle(topic)}/{dds_type_name(typename)}/{type_hash(typename)}/{qos}"
    )


def gid(zid: str, entity_id: int) -> bytes:
    """A 16-byte publisher GID, stable for one session's entity."""
    return hashlib.blake2b(f"{zid}/{entity_id}".encode(), digest_size=16).digest()


# --- attachment ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Attachment:
    """The attachment of one sample: ``seq``, ``stamp_ns`` (source time, ns since the epoch), ``gid``."""

    seq: int
    stamp_ns: int
    gid: bytes


def encode_attachment(att: Attachment) -> bytes:
    """The attachment in Zenoh's serialization (33 bytes for a 16-byte GID)."""
    if len(att.gid) != 16:
        raise ValueError(f"a publisher GID has 16 bytes, not {len(att.gid)}")
    ext = require_extra("zenoh.ext", _WHAT)
    return bytes(ext.z_serialize((ext.Int64(att.seq), ext.Int64(att.stamp_ns), att.gid)).to_bytes())


def decode_attachment(raw: bytes) -> Attachment:
    """The inverse of :func:`encode_attachment`; ``ValueError`` when ``raw`` is not such an attachment."""
    zenoh = require_extra("zenoh", _WHAT)
    ext = require_extra("zenoh.ext", _WHAT)
    try:
        layout: Any = tuple[ext.Int64, ext.Int64, bytes]  # type: ignore[name-defined]
        seq, stamp, g = ext.z_deserialize(layout, zenoh.ZBytes(raw))
    except Exception as exc:  # zenoh.ZDeserializeError
        raise ValueError(f"not an rmw_zenoh attachment ({len(raw)} bytes): {exc}") from None
    if len(g) != 16:
        raise ValueError(f"an rmw_zenoh attachment has a 16-byte GID, not {len(g)}")
    return Attachment(int(seq), int(stamp), bytes(g))


# --- payloads --------------------------------------------------------------------------------------


def yaw_to_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """The rotation by ``yaw`` about z as a quaternion ``(x, y, z, w)``."""
    return (0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw))


def quaternion_to_yaw(x: float, y: float, z: float, w: float) -> float:
    """The heading (rotation about z) of a quaternion ``(x, y, z, w)``, in ``(-π, π]``; any non-zero norm."""
    n2 = x * x + y * y + z * z + w * w
    return math.atan2(2.0 * (w * z + x * y), n2 - 2.0 * (y * y + z * z))


def _stamp(t: float) -> tuple[int, int]:
    sec = math.floor(t)
    return int(sec), min(999_999_999, round((t - sec) * 1e9))


# The encoders write CDR with struct directly (tests check them byte for byte against rosbags): building
# rosbags' message objects costs ~100 µs per Odometry, too much for 50 robots at 50 Hz in one thread.
_HEADER = b"\x00\x01\x00\x00"  # CDR, little-endian, no options
_ZERO_COV = bytes(36 * 8)


def _cdr_string(body: bytearray, text: str) -> None:
    """Append a CDR string (aligned uint32 length with the NUL, the bytes, NUL) to ``body``."""
    body += bytes(-len(body) % 4)
    raw = text.encode() + b"\x00"
    body += struct.pack("<I", len(raw)) + raw


def _cdr_header(stamp: float, frame: str) -> bytearray:
    body = bytearray(struct.pack("<iI", *_stamp(stamp)))
    _cdr_string(body, frame)
    return body


def _align8(body: bytearray) -> None:
    body += bytes(-len(body) % 8)


def _decode(raw: bytes, typename: str) -> Any:
    """Deserialize, or ``ValueError`` for bad CDR (rosbags also rejects more than 3 bytes of padding)."""
    try:
        return typestore().deserialize_cdr(raw, typename)
    except Exception as exc:  # rosbags.serde.SerdeError, struct.error, UnicodeDecodeError, ...
        raise ValueError(f"bad CDR for {typename} ({len(raw)} bytes): {exc}") from None


def encode_twist(v: float, omega: float) -> bytes:
    """A ``geometry_msgs/msg/Twist`` with ``linear.x = v``, ``angular.z = omega`` (52 bytes)."""
    return _HEADER + struct.pack("<6d", v, 0.0, 0.0, 0.0, 0.0, omega)


def decode_twist(raw: bytes) -> tuple[float, float]:
    """``(linear.x, angular.z)`` of a Twist; ``ValueError`` for a malformed or non-finite one."""
    msg = _decode(raw, TWIST)
    v, w = float(msg.linear.x), float(msg.angular.z)
    if not (math.isfinite(v) and math.isfinite(w)):
        raise ValueError(f"non-finite Twist ({v}, {w})")
    return v, w


@dataclass(frozen=True)
class OdomReport:
    """The parts of a ``nav_msgs/msg/Odometry`` a link uses."""

    x: float
    y: float
    yaw: float
    v: float
    omega: float
    stamp: float
    frame_id: str
    child_frame_id: str


@dataclass(frozen=True)
class PoseReport:
    """The parts of a ``geometry_msgs/msg/PoseStamped`` a pose source uses."""

    x: float
    y: float
    yaw: float
    stamp: float
    frame_id: str


def encode_odometry(
    x: float,
    y: float,
    yaw: float,
    v: float,
    omega: float,
    stamp: float,
    frame_id: str = "odom",
    child_frame_id: str = "base_link",
) -> bytes:
    """A ``nav_msgs/msg/Odometry``: planar pose in ``frame_id``, body-frame twist, ``stamp`` [s]."""
    body = _cdr_header(stamp, frame_id)
    _cdr_string(body, child_frame_id)
    _align8(body)
    body += struct.pack("<7d", x, y, 0.0, *yaw_to_quaternion(yaw)) + _ZERO_COV
    body += struct.pack("<6d", v, 0.0, 0.0, 0.0, 0.0, omega) + _ZERO_COV
    return _HEADER + bytes(body)


class NonFinite(ValueError):
    """A well-formed message whose pose is not finite: not a bad packet but a robot that cannot be trusted."""


def _planar(pose: Any, typename: str) -> tuple[float, float, float]:
    p, q = pose.position, pose.orientation
    vals = (float(p.x), float(p.y), float(q.x), float(q.y), float(q.z), float(q.w))
    if not all(math.isfinite(c) for c in vals):
        shown = ", ".join(
            f"{n} = {v:g}" for n, v in zip(("x", "y", "qx", "qy", "qz", "qw"), vals, strict=True)
        )
        raise NonFinite(f"non-finite pose in {typename} ({shown})")
    n2 = sum(c * c for c in vals[2:])
    if n2 < 1e-12:
        raise ValueError(f"zero quaternion in {typename}")
    return vals[0], vals[1], quaternion_to_yaw(*vals[2:])


def _seconds(stamp: Any) -> float:
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def decode_odometry(raw: bytes) -> OdomReport:
    """Decode an Odometry; ``ValueError`` for bad CDR, a wrong length, a non-finite pose or quaternion 0."""
    msg = _decode(raw, ODOMETRY)
    x, y, yaw = _planar(msg.pose.pose, ODOMETRY)
    tw = msg.twist.twist
    return OdomReport(
        x,
        y,
        yaw,
        float(tw.linear.x),
        float(tw.angular.z),
        _seconds(msg.header.stamp),
        str(msg.header.frame_id),
        str(msg.child_frame_id),
    )


def encode_pose_stamped(x: float, y: float, yaw: float, stamp: float, frame_id: str = "map") -> bytes:
    """A ``geometry_msgs/msg/PoseStamped`` of the planar pose ``(x, y, yaw)`` in ``frame_id``."""
    body = _cdr_header(stamp, frame_id)
    _align8(body)
    body += struct.pack("<7d", x, y, 0.0, *yaw_to_quaternion(yaw))
    return _HEADER + bytes(body)


def decode_pose_stamped(raw: bytes) -> PoseReport:
    """Decode a PoseStamped; ``ValueError`` like :func:`decode_odometry`."""
    msg = _decode(raw, POSE_STAMPED)
    x, y, yaw = _planar(msg.pose, POSE_STAMPED)
    return PoseReport(x, y, yaw, _seconds(msg.header.stamp), str(msg.header.frame_id))


def pose_topic(namespace: str, topic: str) -> str:
    """The pose topic of the robot in ``namespace``: ``topic`` with ``{ns}`` filled in, or ``/<ns>/<topic>``.

    ``("robot1", "/mocap/{ns}/pose")`` → ``/mocap/robot1/pose``; ``("robot1", "pose")`` →
    ``/robot1/pose``. The result is checked as a ROS 2 name (:class:`LinkError` when it is not one).
    """
    ns = check_name(namespace, "namespace", allow_root=True)
    if "{ns}" in topic:
        name = topic.replace("{ns}", ns.strip("/"))
        return check_name(name.replace("//", "/"), "pose topic")
    return check_name(topic_name(ns, topic), "pose topic")
