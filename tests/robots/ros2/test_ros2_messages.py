"""The rmw_zenoh wire format: key expressions, type hashes, CDR payloads, attachments, liveliness keys."""

import math
import re
import struct

import pytest

pytest.importorskip("zenoh", reason="the ROS 2 link needs the [robots] extra (eclipse-zenoh)")
pytest.importorskip("rosbags", reason="the ROS 2 link needs the [robots] extra (rosbags)")

from formationlab.robots.link import LinkError
from formationlab.robots.ros2 import messages as m

HEX64 = r"[0-9a-f]{64}"


def test_twist_is_52_bytes_of_little_endian_cdr() -> None:
    raw = m.encode_twist(0.25, -1.5)
    assert len(raw) == 52
    assert raw[:4] == b"\x00\x01\x00\x00"
    # linear (x, y, z) then angular (x, y, z), each a little-endian double after the 4-byte header
    assert struct.unpack("<6d", raw[4:]) == (0.25, 0.0, 0.0, 0.0, 0.0, -1.5)
    assert m.decode_twist(raw) == (0.25, -1.5)


@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.0, math.pi - 1e-9, -math.pi + 1e-9])
def test_odometry_round_trip(yaw: float) -> None:
    raw = m.encode_odometry(1.5, -2.25, yaw, 0.3, -0.4, 1234.5, "odom", "base_link")
    assert raw[:4] == b"\x00\x01\x00\x00"
    r = m.decode_odometry(raw)
    assert (r.x, r.y, r.v, r.omega) == (1.5, -2.25, 0.3, -0.4)
    assert r.yaw == pytest.approx(yaw, abs=1e-12)
    assert r.stamp == pytest.approx(1234.5, abs=1e-9)
    assert (r.frame_id, r.child_frame_id) == ("odom", "base_link")


def test_pose_stamped_round_trip() -> None:
    r = m.decode_pose_stamped(m.encode_pose_stamped(-3.0, 4.0, 1.25, 10.000000001, "map"))
    assert (r.x, r.y, r.frame_id) == (-3.0, 4.0, "map")
    assert r.yaw == pytest.approx(1.25, abs=1e-12)
    assert r.stamp == pytest.approx(10.000000001, abs=1e-9)


def test_quaternion_helpers() -> None:
    for yaw in (0.0, 0.5, -1.0, 3.0):
        q = m.yaw_to_quaternion(yaw)
        assert math.hypot(*q) == pytest.approx(1.0)
        assert m.quaternion_to_yaw(*q) == pytest.approx(yaw)
        assert m.quaternion_to_yaw(*(3.0 * c for c in q)) == pytest.approx(yaw)  # any norm
    # a rotation about x only has no heading
    assert m.quaternion_to_yaw(math.sin(0.3), 0.0, 0.0, math.cos(0.3)) == pytest.approx(0.0)


@pytest.mark.parametrize(
    ("raw", "why"),
    [
        (b"garbage", "bad CDR"),
        (m.encode_odometry(0, 0, 0, 0, 0, 0)[:100], "bad CDR"),
        (m.encode_odometry(0, 0, 0, 0, 0, 0) + bytes(8), "size mismatch"),
        (m.encode_twist(0, 0), "bad CDR"),
        (m.encode_odometry(math.nan, 0, 0, 0, 0, 0), "non-finite"),
    ],
)
def test_malformed_odometry_is_a_value_error(raw: bytes, why: str) -> None:
    with pytest.raises(ValueError, match=why):
        m.decode_odometry(raw)


def test_zero_quaternion_is_rejected() -> None:
    store = m.typestore()
    msg = store.deserialize_cdr(m.encode_pose_stamped(0, 0, 0, 0), m.POSE_STAMPED)
    msg.pose.orientation.w = 0.0
    with pytest.raises(ValueError, match="zero quaternion"):
        m.decode_pose_stamped(bytes(store.serialize_cdr(msg, m.POSE_STAMPED)))


def test_topic_keys_and_type_hashes() -> None:
    key = m.topic_key(0, "/robot1/cmd_vel", m.TWIST)
    assert re.fullmatch(rf"0/robot1/cmd_vel/geometry_msgs::msg::dds_::Twist_/RIHS01_{HEX64}", key)
    # the Twist hash rmw_zenoh and ROS 2 Jazzy use
    assert key.endswith("RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a")
    assert (
        m.topic_key(3, "/a/b/odom", m.ODOMETRY, any_hash=True)
        == "3/a/b/odom/nav_msgs::msg::dds_::Odometry_/*"
    )
    hashes = {m.type_hash(t) for t in (m.TWIST, m.ODOMETRY, m.POSE_STAMPED)}
    assert len(hashes) == 3
    assert all(re.fullmatch(rf"RIHS01_{HEX64}", h) for h in hashes)


def test_liveliness_keys() -> None:
    zid = "4d737e7fadf655f8ab418f2b5cf01120"
    assert m.node_token(0, zid, 0, "formationlab_drive") == f"@ros2_lv/0/{zid}/0/0/NN/%/%/formationlab_drive"
    pub = m.entity_token(0, zid, 0, 1, "MP", "formation_ctl", "/robot1/cmd_vel", m.TWIST)
    assert pub == (
        f"@ros2_lv/0/{zid}/0/1/MP/%/%/formation_ctl/%robot1%cmd_vel/geometry_msgs::msg::dds_::Twist_/"
        f"{m.type_hash(m.TWIST)}/::,10:,:,:,,"
    )
    sub = m.entity_token(2, zid, 0, 7, "MS", "n", "/r/odom", m.ODOMETRY, namespace="/team/r")
    assert sub.startswith(
        f"@ros2_lv/2/{zid}/0/7/MS/%/%team%r/n/%r%odom/nav_msgs::msg::dds_::Odometry_/RIHS01_"
    )
    with pytest.raises(ValueError, match="'MX'"):
        m.entity_token(0, zid, 0, 1, "MX", "n", "/t", m.TWIST)


def test_attachment_layout_and_round_trip() -> None:
    g = bytes(range(16))
    att = m.Attachment(seq=5, stamp_ns=1_700_000_000_123_456_789, gid=g)
    raw = m.encode_attachment(att)
    assert len(raw) == 33
    assert struct.unpack("<qq", raw[:16]) == (5, 1_700_000_000_123_456_789)
    assert raw[16] == 16  # the GID's length prefix
    assert raw[17:] == g
    assert m.decode_attachment(raw) == att
    big = m.Attachment(-(2**63), 2**63 - 1, g)
    assert m.decode_attachment(m.encode_attachment(big)) == big


def test_bad_attachments() -> None:
    with pytest.raises(ValueError, match="not an rmw_zenoh attachment"):
        m.decode_attachment(b"abc")
    with pytest.raises(ValueError, match="16-byte GID"):
        m.decode_attachment(m.encode_attachment(m.Attachment(1, 2, bytes(16)))[:16] + b"\x03abc")
    with pytest.raises(ValueError, match="16 bytes, not 4"):
        m.encode_attachment(m.Attachment(1, 2, b"abcd"))


def test_gid_is_stable_and_distinct() -> None:
    assert m.gid("z", 1) == m.gid("z", 1)
    assert len({m.gid("z", 1), m.gid("z", 2), m.gid("y", 1)}) == 3
    assert len(m.gid("z", 1)) == 16


@pytest.mark.parametrize("name", ["robot1", "/robot1", "team_a/robot_1", "/_x"])
def test_valid_names(name: str) -> None:
    assert m.check_name(name, "namespace") == "/" + name.lstrip("/")


@pytest.mark.parametrize("name", ["", "/", "robot-1", "1robot", "a//b", "a/", "a__b", "rob ot", "ä"])
def test_invalid_names_name_the_value_and_the_rule(name: str) -> None:
    with pytest.raises(
        LinkError, match=rf"namespace {re.escape(repr(name))} is not a valid ROS 2 name: allowed"
    ):
        m.check_name(name, "namespace")


def test_root_namespace_and_topic_names() -> None:
    assert m.check_name("/", "namespace", allow_root=True) == "/"
    assert m.topic_name("/", "odom") == "/odom"
    assert m.topic_name("robot1", "cmd_vel") == "/robot1/cmd_vel"
    assert m.topic_name("/a/b", "odom") == "/a/b/odom"


def test_pose_topics() -> None:
    assert m.pose_topic("robot1", "/mocap/{ns}/pose") == "/mocap/robot1/pose"
    assert m.pose_topic("robot1", "mocap/{ns}") == "/mocap/robot1"
    assert m.pose_topic("robot1", "pose") == "/robot1/pose"
    assert m.pose_topic("/", "/mocap/{ns}/pose") == "/mocap/pose"
    with pytest.raises(LinkError, match="pose topic '/robot1/po-se'"):
        m.pose_topic("robot1", "po-se")


def _rosbags_odometry(x, y, yaw, v, w, stamp, frame, child):  # the reference: rosbags' own message classes
    import numpy as np

    t = m.typestore().types
    sec = math.floor(stamp)
    qx, qy, qz, qw = m.yaw_to_quaternion(yaw)
    vec = t["geometry_msgs/msg/Vector3"]
    msg = t[m.ODOMETRY](
        header=t["std_msgs/msg/Header"](
            stamp=t["builtin_interfaces/msg/Time"](sec=sec, nanosec=round((stamp - sec) * 1e9)),
            frame_id=frame,
        ),
        child_frame_id=child,
        pose=t["geometry_msgs/msg/PoseWithCovariance"](
            pose=t["geometry_msgs/msg/Pose"](
                position=t["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
                orientation=t["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw),
            ),
            covariance=np.zeros(36),
        ),
        twist=t["geometry_msgs/msg/TwistWithCovariance"](
            twist=t[m.TWIST](linear=vec(x=v, y=0.0, z=0.0), angular=vec(x=0.0, y=0.0, z=w)),
            covariance=np.zeros(36),
        ),
    )
    return bytes(m.typestore().serialize_cdr(msg, m.ODOMETRY))


@pytest.mark.parametrize(
    ("frame", "child"), [("odom", "base_link"), ("", ""), ("r1/odom", "r1/base_footprint"), ("abc", "a")]
)
def test_the_encoders_write_what_rosbags_writes(frame: str, child: str) -> None:
    # every string length modulo 8, so that every alignment case is met
    assert m.encode_odometry(1.5, -2.0, 0.7, 0.3, -0.2, 12.25, frame, child) == _rosbags_odometry(
        1.5, -2.0, 0.7, 0.3, -0.2, 12.25, frame, child
    )
    t = m.typestore().types
    ref = t[m.POSE_STAMPED](
        header=t["std_msgs/msg/Header"](
            stamp=t["builtin_interfaces/msg/Time"](sec=3, nanosec=5), frame_id=frame
        ),
        pose=t["geometry_msgs/msg/Pose"](
            position=t["geometry_msgs/msg/Point"](x=1.0, y=2.0, z=0.0),
            orientation=t["geometry_msgs/msg/Quaternion"](*m.yaw_to_quaternion(-1.0)),
        ),
    )
    assert m.encode_pose_stamped(1.0, 2.0, -1.0, 3.000000005, frame) == bytes(
        m.typestore().serialize_cdr(ref, m.POSE_STAMPED)
    )
    vec = t["geometry_msgs/msg/Vector3"]
    twist = t[m.TWIST](linear=vec(x=0.4, y=0.0, z=0.0), angular=vec(x=0.0, y=0.0, z=-0.9))
    assert m.encode_twist(0.4, -0.9) == bytes(m.typestore().serialize_cdr(twist, m.TWIST))
