"""What the robot tests share: the command line as a subprocess, free ports, fig5.10c's start poses, and the
timing this machine gives right now.

The robot tests are real-time: a loop runs at 10 Hz against emulated robots. Their bounds on time are the
nominal ones plus what the machine measurably added during the test (:class:`Lateness`: how late a thread
woke; :func:`python_start`: how long a Python process takes to start), so that they hold on a busy machine
without being loose on an idle one.
"""

import socket
import subprocess
import sys
import threading
import time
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


class Lateness:
    """How late a thread of this process wakes up now: a probe thread sleeps ``period`` again and again and
    keeps the worst oversleep. Use as a context manager around the timed part of a test; :meth:`worst` [s]."""

    def __init__(self, period=0.005):
        self.period = period
        self._worst = 0.0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._probe, daemon=True)

    def _probe(self):
        while not self._stop.is_set():
            t0 = time.monotonic()
            time.sleep(self.period)
            self._worst = max(self._worst, time.monotonic() - t0 - self.period)

    def worst(self):
        """The worst oversleep seen so far [s]."""
        return self._worst

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join(1.0)


#: What a ``formationlab drive`` process imports before it connects: the CLI, the scenario, the controller.
DRIVE_IMPORTS = ", ".join(
    f"formationlab.{m}" for m in ("cli", "robots.session", "sim.simulation", "results.summary")
)


def python_start(modules=DRIVE_IMPORTS):
    """Seconds for a Python process that imports ``modules`` to start and exit, measured now.

    The default is what ``formationlab drive`` loads before it talks to a robot (numpy, scipy and the
    controller's modules), so that a bound of a few such starts follows how busy the machine is."""
    t0 = time.monotonic()
    subprocess.run([sys.executable, "-c", f"import {modules}"], check=True, timeout=120)
    return time.monotonic() - t0


__all__ = ["Lateness", "Path", "cli", "fig510c_start", "free_port", "free_port_range", "python_start"]
