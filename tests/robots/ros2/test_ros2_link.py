"""Ros2Link against Ros2Emulator on loopback: poses, exact arcs, stop, watchdog, faults and bad input."""

import json
import math
import time
from collections.abc import Callable, Iterator

import numpy as np
import pytest
from robot_helpers import Lateness

pytest.importorskip("zenoh", reason="the ROS 2 link needs the [robots] extra (eclipse-zenoh)")
pytest.importorskip("rosbags", reason="the ROS 2 link needs the [robots] extra (rosbags)")

import zenoh

from formationlab.robots.kinematics import SUBSTEP, arc
from formationlab.robots.link import Link, LinkError, PoseSource, RobotLimits
from formationlab.robots.ros2 import PoseStampedSource, Ros2Emulator, Ros2Link
from formationlab.robots.ros2 import messages as m

#: real time against emulated robots: on one test worker at a time, and run again under load in CI
pytestmark = [pytest.mark.realtime, pytest.mark.xdist_group("realtime")]


def wait_for(cond: Callable[[], bool], timeout: float = 3.0) -> bool:
    """Poll ``cond`` every 10 ms until it holds or ``timeout`` s pass; whether it held."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.01)
    return cond()


STARTS = [(1.0, 2.0, 0.5), (-1.0, 0.0, -1.0)]
NS = ["robot0", "robot1"]


def _client(endpoint: str):  # a plain Zenoh client, as another ROS 2 node would be
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(conf)


def _drive(link: Ros2Link, cmd: list[list[float]], seconds: float, rate: float = 20.0) -> None:
    t0 = time.monotonic()
    while time.monotonic() - t0 < seconds:
        link.send(np.array(cmd))
        time.sleep(1.0 / rate)


@pytest.fixture
def emu_link(endpoint: str) -> Iterator[tuple[Ros2Emulator, Ros2Link]]:
    with Ros2Emulator(2, endpoint=endpoint, starts=STARTS, accel=1e6, rot_accel=1e6) as emu:
        link = Ros2Link(NS, endpoint=endpoint)
        link.open(3.0)
        try:
            yield emu, link
        finally:
            link.close()


def _still(emu: Ros2Emulator, link: Ros2Link) -> bool:
    emu.truth()
    lat = link.latest()
    return all(r.v == 0 and r.omega == 0 for r in emu.robots) and all(
        p is not None and p.v == 0 and p.omega == 0 and p.stamp is not None and p.stamp > time.time() - 0.05
        for p in lat
    )


def test_it_is_a_link_and_its_first_poses_are_the_origin(emu_link: tuple[Ros2Emulator, Ros2Link]) -> None:
    _, link = emu_link
    assert isinstance(link, Link)
    assert link.kind == "ros2"
    assert link.names == ("robot0", "robot1")
    assert link.limits() == [RobotLimits(1.0, 2.0)] * 2
    first = link.latest()
    assert all(
        p is not None and p.pose == (0.0, 0.0, 0.0) for p in first
    )  # odometry starts at the start pose
    assert all(p is not None and abs(p.stamp - time.time()) < 1.0 for p in first)  # type: ignore[operator]


def test_constant_command_gives_the_truth_and_the_exact_arc(emu_link: tuple[Ros2Emulator, Ros2Link]) -> None:
    emu, link = emu_link
    cmd = [[0.3, 0.6], [0.2, -0.5]]
    _drive(link, cmd, 1.0)
    link.stop()
    assert wait_for(lambda: _still(emu, link))
    # the link reports the emulator's truth relative to the start pose, to float precision
    odom = emu.truth_odom()
    for i, p in enumerate(link.latest()):
        assert p is not None
        assert p.pose == pytest.approx(tuple(odom[i]), abs=1e-9)
    # ... and that lies on the exact arc of the commanded (v, omega) (its circle of radius v/omega, to float
    # precision), turned by omega times the time from the first command to the stop (within one integration
    # sub-step, by which the emulator's speed steps are resolved; accelerations of 1e6 make the ramps short)
    log = list(emu.command_log)
    for i, (v, w) in enumerate(cmd):
        times = [t for j, _, t, _ in log if j == i]
        duration = times[-1] - times[0]
        assert 0.9 < duration < 1.5
        x, y, th = odom[i]
        r = v / w
        assert (x, y) == pytest.approx((r * math.sin(th), r * (1 - math.cos(th))), abs=1e-9)
        assert th / w == pytest.approx(duration, abs=SUBSTEP)
        ax, ay, ath = arc(0.0, 0.0, 0.0, v, w, duration)
        assert (x, y) == pytest.approx((ax, ay), abs=abs(v) * SUBSTEP)  # one sub-step of travel
        assert th == pytest.approx(ath, abs=abs(w) * SUBSTEP)  # one sub-step of turn
    # the world truth is the start pose composed with the odometry pose
    world = emu.truth()
    assert world[0, 2] == pytest.approx(STARTS[0][2] + odom[0, 2])


def test_finite_acceleration_leaves_the_arc(endpoint: str) -> None:
    # the same check with the default acceleration limits fails: the arc test above can fail
    with Ros2Emulator(1, endpoint=endpoint, accel=0.5, rot_accel=1.0) as emu:
        link = Ros2Link(["robot0"], endpoint=endpoint)
        link.open(3.0)
        _drive(link, [[0.3, 0.6]], 0.6)
        link.stop()
        times = [e[2] for e in emu.command_log]
        odom = emu.truth_odom(times[-1])
        link.close()
    assert math.dist(odom[0, :2], arc(0.0, 0.0, 0.0, 0.3, 0.6, times[-1] - times[0])[:2]) > 0.02


def test_stop_stops_the_robots(emu_link: tuple[Ros2Emulator, Ros2Link]) -> None:
    emu, link = emu_link
    _drive(link, [[0.3, 0.0], [0.0, 1.0]], 0.3)
    emu.truth()
    assert any(r.moving for r in emu.robots)
    link.stop()
    assert wait_for(lambda: _still(emu, link), 1.0)
    assert emu.stats["watchdog_stops"] == 0  # the stop command did it, not the 0.5 s watchdog


@pytest.mark.parametrize("watchdog", [0.3, 0.0])
def test_watchdog(endpoint: str, watchdog: float) -> None:
    with Ros2Emulator(1, endpoint=endpoint, watchdog=watchdog, accel=1e6, rot_accel=1e6) as emu:
        link = Ros2Link(["robot0"], endpoint=endpoint)
        link.open(3.0)
        link.send(np.array([[0.2, 0.0]]))
        time.sleep(0.7)
        emu.truth()
        robot = emu.robots[0]
        link._open = False  # close without the stop command, so only the watchdog can have stopped it
        link._node.release()
    if watchdog > 0:
        assert robot.v == 0.0
        assert robot.watchdog_stops == 1
        assert robot.x == pytest.approx(0.2 * 0.3, abs=0.01)
    else:
        assert robot.v == 0.2
        assert robot.watchdog_stops == 0


def test_no_router_names_the_endpoint_within_the_timeout(endpoint: str) -> None:
    ep = endpoint  # nothing listens there
    link = Ros2Link(["robot0"], endpoint=ep)
    with Lateness() as late:
        t = time.monotonic()
        with pytest.raises(LinkError, match=f"no Zenoh router answered at {ep} within 0.5 s"):
            link.open(0.5)
        assert time.monotonic() - t < 1.5 + 2 * late.worst()
    link.close()  # closing a link that never opened is fine
    link.stop()


def test_a_silent_namespace_is_named(endpoint: str) -> None:
    with Ros2Emulator(1, endpoint=endpoint), Lateness() as late:
        link = Ros2Link(["robot0", "ghost"], endpoint=endpoint)
        t = time.monotonic()
        with pytest.raises(
            LinkError, match=r"no odometry from robot 'ghost' \(/ghost/odom\) within 0.8 s"
        ) as err:
            link.open(0.8)
        assert time.monotonic() - t < 1.5 + 2 * late.worst()
        assert "robot0" not in str(err.value)
        # the failed open closed the link: opening again works the same way
        with pytest.raises(LinkError, match="'ghost'"):
            link.open(0.3)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"namespaces": ["robot-1"]}, r"robot namespace 'robot-1' is not a valid ROS 2 name: allowed"),
        ({"namespaces": ["a", "/a"]}, "robot namespace '/a' is given twice"),
        ({"namespaces": []}, "at least one robot namespace"),
        ({"namespaces": ["a"], "endpoint": "bogus"}, "Zenoh endpoint 'bogus' is not valid"),
        ({"namespaces": ["a"], "domain_id": 300}, "domain id 300"),
        ({"namespaces": ["a"], "node": "my-node"}, "node name 'my-node'"),
        ({"namespaces": ["a"], "limits": [RobotLimits(1, 1)] * 2}, "2 robot limits given for 1"),
    ],
)
def test_bad_input(kwargs: dict, match: str) -> None:
    with pytest.raises(LinkError, match=match):
        Ros2Link(**kwargs)


def test_limits_per_robot() -> None:
    lims = [RobotLimits(0.5, 1.0, 0.3, 0.6), RobotLimits(0.2, 0.4)]
    assert Ros2Link(NS, limits=lims).limits() == lims


def test_send_checks_shape_and_openness(emu_link: tuple[Ros2Emulator, Ros2Link]) -> None:
    emu, link = emu_link
    with pytest.raises(ValueError, match=r"shape \(3, 2\) for 2 robots"):
        link.send(np.zeros((3, 2)))
    link.send(np.array([[math.nan, 1.0], [0.1, 0.0]]))  # a non-finite command goes out as a stop
    assert wait_for(lambda: emu.stats["commands"] >= 2)
    assert (emu.robots[0].v_cmd, emu.robots[0].omega_cmd) == (0.0, 0.0)
    assert emu.robots[1].v_cmd == 0.1
    link.close()
    with pytest.raises(LinkError, match="not open"):
        link.send(np.zeros((2, 2)))
    link.close()
    link.stop()


def test_malformed_payloads_are_counted_and_ignored(emu_link: tuple[Ros2Emulator, Ros2Link]) -> None:
    emu, link = emu_link
    other = _client(emu.endpoint)
    try:
        odom_key = m.topic_key(0, "/robot1/odom", m.ODOMETRY)
        good = m.encode_odometry(0, 0, 0, 0, 0, 0)
        for bad in (b"garbage", good[:200], good + bytes(8), m.encode_odometry(0, math.inf, 0, 0, 0, 0)):
            other.put(odom_key, bad)
        other.put(m.topic_key(0, "/robot0/cmd_vel", m.TWIST), b"\x00\x01\x00\x00short")
        assert wait_for(lambda: link.stats()["bad_packets"] == 4 and emu.stats["bad_packets"] == 1)
    finally:
        other.close()
    before = link.stats()["received"]
    assert wait_for(lambda: link.stats()["received"] > before + 5)  # still receiving
    assert all(p is not None and math.isfinite(p.y) for p in link.latest())
    assert emu.stats["commands"] == 0


def test_liveliness_tokens_are_visible(emu_link: tuple[Ros2Emulator, Ros2Link]) -> None:
    emu, link = emu_link
    other = _client(emu.endpoint)
    try:
        keys = [str(r.ok.key_expr) for r in other.liveliness().get("@ros2_lv/**", timeout=2.0) if r.ok]
    finally:
        other.close()
    zid = link._node.zid
    assert f"@ros2_lv/0/{zid}/0/0/NN/%/%/formationlab_drive" in keys
    mine = [k for k in keys if f"/{zid}/" in k]
    assert any(
        "/MP/%/%/formationlab_drive/%robot1%cmd_vel/geometry_msgs::msg::dds_::Twist_/RIHS01_" in k
        for k in mine
    )
    odom_hash = m.type_hash(m.ODOMETRY)
    assert any(
        f"/MS/%/%/formationlab_drive/%robot0%odom/nav_msgs::msg::dds_::Odometry_/{odom_hash}/" in k
        for k in mine
    )
    assert (sum("/MS/" in k for k in mine), sum("/MP/" in k for k in mine)) == (2, 2)
    # the emulated robots show up as nodes in their namespaces
    assert sum("/NN/%/%robot" in k for k in keys) == 2


def test_latency_is_injected(endpoint: str) -> None:
    with Ros2Emulator(1, endpoint=endpoint, latency=0.2) as emu:
        link = Ros2Link(["robot0"], endpoint=endpoint)
        link.open(3.0)
        t = time.monotonic()
        link.send(np.array([[0.1, 0.0]]))
        assert wait_for(lambda: len(emu.command_log) == 1)
        robot, seq, applied_at, delay = emu.command_log[0]
        applied = applied_at - t
        assert (robot, seq) == (0, 1)  # the attachment's sequence number of the link's first Twist
        assert 0.2 <= delay < 0.5  # measured from the attachment's source timestamp
        ages = []
        for _ in range(10):
            p = link.latest()[0]
            assert p is not None
            assert p.stamp is not None
            ages.append(time.time() - p.stamp)
            time.sleep(0.02)
        link.close()
    assert 0.2 <= applied < 0.5
    assert min(ages) > 0.19
    assert max(ages) < 0.5


def test_loss_is_injected(endpoint: str) -> None:
    with Ros2Emulator(1, endpoint=endpoint, loss=0.5, odom_rate=100.0, seed=1) as emu:
        link = Ros2Link(["robot0"], endpoint=endpoint)
        link.open(3.0)
        for _ in range(100):
            link.send(np.array([[0.0, 0.0]]))
        assert wait_for(lambda: emu.stats["commands"] + emu.stats["commands_dropped"] == 100)
        time.sleep(1.0)
        s = emu.stats
        link.close()
    assert 30 <= s["commands_dropped"] <= 70
    assert 0.35 < s["odom_dropped"] / (s["odom_dropped"] + s["odom_published"]) < 0.65


def test_no_loss_drops_nothing(emu_link: tuple[Ros2Emulator, Ros2Link]) -> None:
    emu, link = emu_link
    for _ in range(50):
        link.send(np.zeros((2, 2)))
    assert wait_for(lambda: emu.stats["commands"] == 100)
    assert emu.stats["commands_dropped"] == emu.stats["odom_dropped"] == 0


@pytest.mark.parametrize("noise", [0.05, 0.0])
def test_noise_is_injected(endpoint: str, noise: float) -> None:
    with Ros2Emulator(1, endpoint=endpoint, noise=noise, odom_rate=100.0, seed=3) as emu:
        link = Ros2Link(["robot0"], endpoint=endpoint)
        link.open(3.0)
        seen: dict[float, tuple[float, float, float]] = {}
        wait_for(lambda: bool(seen.update({p.stamp: p.pose for p in link.latest() if p}) or len(seen) >= 40))
        link.close()
    xs = np.array(list(seen.values()))
    assert len(xs) >= 40
    assert emu.robots[0].x == 0.0  # the truth stands still
    if noise:
        assert 0.5 * noise < xs[:, 0].std() < 2 * noise
        assert 0.5 * noise < xs[:, 2].std() < 2 * noise
    else:
        assert np.all(xs == 0.0)


@pytest.mark.parametrize("shared", [True, False])
def test_pose_source_gets_the_true_world_poses(endpoint: str, shared: bool) -> None:
    with Ros2Emulator(
        2, endpoint=endpoint, starts=STARTS, pose_topic="/mocap/{ns}/pose", accel=1e6, rot_accel=1e6
    ) as emu:
        link = Ros2Link(NS, endpoint=endpoint)
        link.open(3.0)
        src = (
            link.pose_source("/mocap/{ns}/pose")
            if shared
            else PoseStampedSource(NS, "/mocap/{ns}/pose", endpoint=endpoint)
        )
        assert isinstance(src, PoseSource)
        src.open(3.0)
        assert src.topics == ("/mocap/robot0/pose", "/mocap/robot1/pose")
        first = src.latest()
        for p, start in zip(first, STARTS, strict=True):
            assert p is not None
            assert p.pose == pytest.approx(start, abs=1e-12)
        _drive(link, [[0.3, 0.4], [0.1, 0.0]], 0.4)
        link.stop()
        assert wait_for(lambda: _still(emu, link))
        time.sleep(0.05)
        world = emu.truth()
        poses = src.latest()
        assert (src._node is link._node) == shared
        src.close()
        src.close()
        assert link._node.session is not None  # the link keeps its session
        link.close()
    for i, p in enumerate(poses):
        assert p is not None
        assert math.isnan(p.v)
        assert p.pose == pytest.approx(tuple(world[i]), abs=1e-9)
    assert world[0, 0] != pytest.approx(STARTS[0][0], abs=0.05)  # it did move


def test_pose_source_on_a_silent_topic_names_the_robot(endpoint: str) -> None:
    with Ros2Emulator(1, endpoint=endpoint, pose_topic="pose"):
        src = PoseStampedSource(["robot0"], "mocap", endpoint=endpoint)
        with pytest.raises(LinkError, match=r"no pose from robot 'robot0' \(/robot0/mocap\) within 0.5 s"):
            src.open(0.5)
        ok = PoseStampedSource(["robot0"], "pose", endpoint=endpoint)
        ok.open(2.0)
        assert ok.latest()[0] is not None
        ok.close()


def test_closing_after_the_router_is_gone_does_not_raise(endpoint: str) -> None:
    emu = Ros2Emulator(1, endpoint=endpoint).start()
    link = Ros2Link(["robot0"], endpoint=endpoint)
    link.open(3.0)
    emu.close()
    emu.close()
    link.stop()
    link.close()
    link.close()
