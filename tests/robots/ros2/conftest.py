"""Loopback helpers for the ROS 2 tests: a free TCP port per test, so that tests never share a router."""

import socket

import pytest


def free_endpoint() -> str:
    """A Zenoh endpoint on a loopback TCP port that nothing listens on (at the time of asking)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    return f"tcp/127.0.0.1:{port}"


@pytest.fixture
def endpoint() -> str:
    return free_endpoint()
