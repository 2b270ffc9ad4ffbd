"""Ros2Emulator on its own: input checks, the port in use, run_until, determinism of its random streams."""

import threading
import time

import pytest

pytest.importorskip("zenoh", reason="the ROS 2 emulator needs the [robots] extra (eclipse-zenoh)")
pytest.importorskip("rosbags", reason="the ROS 2 emulator needs the [robots] extra (rosbags)")

from formationlab.robots.link import LinkError
from formationlab.robots.ros2 import Ros2Emulator

#: real time against emulated robots: on one test worker at a time, and run again under load in CI
pytestmark = [pytest.mark.realtime, pytest.mark.xdist_group("realtime")]


def test_a_port_in_use_names_the_endpoint(endpoint: str) -> None:
    with (
        Ros2Emulator(1, endpoint=endpoint),
        pytest.raises(LinkError, match=f"cannot listen on {endpoint}: the port is in use"),
    ):
        Ros2Emulator(1, endpoint=endpoint).start()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"count": 0}, "count 0"),
        ({"count": 2, "namespaces": ["a"]}, "1 namespaces given for count 2"),
        ({"count": 2, "namespaces": ["a", "/a"]}, "repeat"),
        ({"count": 1, "namespaces": ["bad-name"]}, "'bad-name' is not a valid ROS 2 name"),
        ({"count": 2, "starts": [[0, 0, 0]]}, r"starts of shape \(1, 3\)"),
        ({"count": 1, "odom_rate": 0.0}, "odom_rate = 0.0"),
        ({"count": 1, "loss": 1.0}, r"loss = 1.0: allowed is in \[0, 1\)"),
        ({"count": 1, "latency": -1.0}, "latency = -1.0"),
        ({"count": 1, "noise": float("nan")}, "noise = nan"),
        ({"count": 1, "endpoint": "nowhere"}, "Zenoh endpoint 'nowhere' is not valid"),
    ],
)
def test_bad_parameters(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        Ros2Emulator(**kwargs)


def test_defaults() -> None:
    emu = Ros2Emulator(3)
    assert emu.namespaces == ("robot0", "robot1", "robot2")
    assert emu.odom_topics == ("/robot0/odom", "/robot1/odom", "/robot2/odom")
    assert emu.starts.tolist() == [[0, 0, 0], [0, 1, 0], [0, 2, 0]]
    assert emu.truth().tolist() == emu.starts.tolist()
    emu.close()  # never started: nothing to do


def test_run_until_serves_until_the_event(endpoint: str) -> None:
    emu = Ros2Emulator(1, endpoint=endpoint, odom_rate=100.0)
    done = threading.Event()
    th = threading.Thread(target=emu.run_until, args=(done,))
    th.start()
    time.sleep(0.5)
    done.set()
    th.join(3.0)
    assert not th.is_alive()
    assert emu.stats["odom_published"] >= 20
    # closed: the port is free again
    with Ros2Emulator(1, endpoint=endpoint):
        pass


def test_same_seed_same_noise_streams() -> None:
    a, b, c = Ros2Emulator(2, seed=7), Ros2Emulator(2, seed=7), Ros2Emulator(2, seed=8)
    draw = [e._odom_rng[1].normal(size=3).tolist() for e in (a, b, c)]
    assert draw[0] == draw[1] != draw[2]
    assert a._odom_rng[0].normal() != a._cmd_rng[0].normal()
