"""The dead-man stop of ``drive``: a cycle that computes past its period still has its robots stopped when
the window their command was checked for ends (docs/theory.md §12.4, docs/robots.md)."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np
import pytest
from robot_helpers import Lateness

import formationlab as fl
from formationlab.control.swarm.controller import SwarmController
from formationlab.robots import drive as drive_module
from formationlab.robots.drive import SEND_TOLERANCE, drive
from formationlab.robots.local import DEFAULT_LIMITS, LocalLink

DENSE = Path(__file__).with_name("data") / "dense-12.toml"
#: The cycle that computes too long, and for how long [s] (the period is 0.1 s).
SLOW_AT, SLOW_FOR = 0.8, 0.35


class LoggedLink(LocalLink):
    """``--link local`` that notes every send and every stop with its time."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.log: list[tuple[str, float]] = []

    def send(self, commands):
        self.log.append(("send", time.monotonic()))
        super().send(commands)

    def stop(self):
        self.log.append(("stop", time.monotonic()))
        super().stop()


def _slow_drive(monkeypatch, dead_man=True):
    real = SwarmController.step

    def slow(self, t, poses):
        out = real(self, t, poses)
        if abs(t - SLOW_AT) < 1e-9:
            time.sleep(SLOW_FOR)
        return out

    monkeypatch.setattr(SwarmController, "step", slow)
    if not dead_man:
        monkeypatch.setattr(drive_module._DeadMan, "arm", lambda self, until: None)
    scenario = fl.load_scenario(DENSE)
    link = LoggedLink(fl.Simulation(scenario, None).start, DEFAULT_LIMITS)
    with Lateness() as late:
        run = drive(scenario, link, duration=2.0, pose_noise=0.02)
    return link, run, late.worst()


def _before_and_after(log):
    """The send before the slow cycle and what came next, up to the next send."""
    sends = [t for kind, t in log if kind == "send"]
    gaps = np.diff(sends)
    k = int(np.argmax(gaps))  # the slow cycle: the longest time between two sends
    between = [(kind, t) for kind, t in log if sends[k] < t < sends[k + 1]]
    return sends[k], sends[k + 1], between


@pytest.mark.realtime
@pytest.mark.xdist_group("realtime")
def test_a_cycle_that_computes_past_its_period_has_its_robots_stopped_when_the_window_ends(monkeypatch):
    link, run, late = _slow_drive(monkeypatch)
    assert run.status == "done", run.reason
    before, after, between = _before_and_after(link.log)
    assert after - before > SLOW_FOR  # the slow cycle sent nothing for longer than a period
    stops = [t for kind, t in between if kind == "stop"]
    assert len(stops) == 2  # the stop, sent twice, before the late cycle's command
    dt = 0.1
    assert stops[0] - before >= dt  # not before the checked window ends ...
    assert stops[0] - before <= dt + SEND_TOLERANCE + late + 0.03  # ... and soon after it
    assert run.live["dead_man_stops"] >= 1
    assert run.live["guard_rechecked"] >= 1  # the late cycle decided anew, from braking robots


@pytest.mark.realtime
@pytest.mark.xdist_group("realtime")
def test_without_the_dead_man_the_robots_drive_on_past_the_checked_window(monkeypatch):
    link, run, _ = _slow_drive(monkeypatch, dead_man=False)
    before, after, between = _before_and_after(link.log)
    assert after - before > SLOW_FOR
    assert between == []  # nothing reached the robots: they ran their command for 0.35 s, checked for 0.1
    assert run.live["dead_man_stops"] == 0


class _Counting:
    def __init__(self):
        self.stops = 0

    def stop(self):
        self.stops += 1


@pytest.mark.realtime
@pytest.mark.xdist_group("realtime")
def test_the_dead_man_fires_once_per_unclaimed_window_and_never_after_a_claim():
    link = _Counting()
    man = drive_module._DeadMan(link, time.monotonic)  # type: ignore[arg-type]
    try:
        now = time.monotonic()
        man.arm(now + 0.05)
        assert man.claim() is None  # claimed in time: nothing sent
        time.sleep(0.15)
        assert link.stops == 0
        man.arm(time.monotonic() + 0.02)
        time.sleep(0.2)
        fired = man.claim()
        assert fired is not None
        assert link.stops == 2  # one stop, sent twice
        assert man.stops == 1
        assert man.claim() is None  # a claim clears it
    finally:
        man.close()
    assert not any(t.name == "formationlab-dead-man" and t.is_alive() for t in threading.enumerate())
