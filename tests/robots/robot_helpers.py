"""What the robot tests share: the command line as a subprocess, free ports, and fig5.10c's start poses."""

import socket
import sys
from pathlib import Path

import formationlab as fl


def cli(*args):
    """``python -m formationlab ARGS``: a ``str`` is split at spaces, anything else (a Path) is one word."""
    words = []
    for a in args:
        words += a.split() if isinstance(a, str) else [str(a)]
    return [sys.executable, "-m", "formationlab", *words]


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def free_port_range(count):
    """A base port with ``count`` free consecutive ports (robot k of the ARCOS emulator is on base + k)."""
    from formationlab.robots.arcos.emulator import free_port_range as free

    return free(count)


def fig510c_start(seed=1):
    """Where fig5.10c wants its three robots for this seed (the default initial poses of drive)."""
    return fl.Simulation(fl.load_scenario("fig5.10c"), seed).start


__all__ = ["Path", "cli", "fig510c_start", "free_port", "free_port_range"]
