"""What drive stops on besides a stale pose: touching footprints, impossible motion, time going backwards.

Against in-process emulated robots (``--link local``) whose reports a test bends on purpose; the attacks
over the wire are in test_attacks.py.
"""

import dataclasses
import math
import re
import time

import numpy as np
import pytest

import formationlab as fl
from formationlab.robots.drive import DELIVERY_SLACK, FAULTS, drive, touching_pairs
from formationlab.robots.link import RobotLimits, relative
from formationlab.robots.local import LocalLink
from formationlab.robots.session import DriveOutcome

#: real time against emulated robots: on one test worker at a time, and run again under load in CI
pytestmark = [pytest.mark.realtime, pytest.mark.xdist_group("realtime")]

AMIGO = RobotLimits(0.75, 5.2, 0.5, 2.0)
FIG = "fig5.10c"


def _start():
    return fl.Simulation(fl.load_scenario(FIG), 1).start


class BentLink(LocalLink):
    """Robot ``who``'s reports bent by ``bend(cycle, sample)`` from cycle ``after`` on (cycles = sends)."""

    def __init__(self, who, after, bend, limits=AMIGO):
        super().__init__(_start(), limits)
        self.who, self.after, self.bend, self.cycles, self.bent = who, after, bend, 0, 0

    def latest(self):
        out = super().latest()
        if self.cycles >= self.after:
            out[self.who] = self.bend(self.cycles - self.after, out[self.who])
            self.bent += 1
        return out

    def send(self, commands):
        self.cycles += 1
        super().send(commands)


def _stopped(link):
    return all(r.v_cmd == 0.0 and r.omega_cmd == 0.0 for r in link.robots)


def test_touching_pairs_is_the_exact_rectangle_test():
    foot = np.array([[0.6, 0.4], [0.6, 0.4], [0.0, 0.0]])
    # a vehicle without area (the point robot 2) touches nothing
    assert touching_pairs([[0, 0, 0], [0.599, 0, 0], [0.3, 0, 0]], foot) == [(0, 1)]
    assert touching_pairs([[0, 0, 0], [0.601, 0, 0], [9, 9, 0]], foot) == []
    # turned a quarter: the half-width 0.2 now faces the other's half-length 0.3
    assert touching_pairs([[0, 0, 0], [0.499, 0, math.pi / 2], [9, 9, 0]], foot) == [(0, 1)]
    assert touching_pairs([[0, 0, 0], [0.501, 0, math.pi / 2], [9, 9, 0]], foot) == []


def test_measured_footprints_that_touch_stop_every_robot_naming_the_pair():
    """Robot 2's reports close in on robot 0 at 0.5 m/s (a speed it has); once the footprints touch, all stop.

    Robot 0 is held to 5 cm/s, so that the guard cannot take it out of the way.
    """
    scenario = fl.load_scenario(FIG)
    start = _start()
    at = {"pose": start[2].copy()}

    def close_in(k, s):
        target = np.array([link.robots[0].x, link.robots[0].y])  # where robot 0 truly is now
        gap = target - at["pose"][:2]
        at["pose"][:2] += 0.05 * gap / np.linalg.norm(gap)  # 5 cm a cycle of 0.1 s
        x, y, th = relative(tuple(start[2]), tuple(at["pose"]))  # the report is odometry: from its start
        return dataclasses.replace(s, x=x, y=y, theta=th)

    link = BentLink(2, 5, close_in, limits=[RobotLimits(0.05, 5.2, 0.5, 2.0), AMIGO, AMIGO])
    run = drive(scenario, link, seed=1, duration=20.0)
    assert run.status == "contact", run.reason
    assert run.reason.startswith("robots 0 (local0) and 2 (local2) touch at t = "), run.reason
    assert "footprints at the measured poses overlap" in run.reason
    assert _stopped(link)
    # it stopped on the first cycle whose measured footprints touch: the record ends with that sample, so
    # that the run's own summary counts the contact, and no command was recorded (or sent) for it
    poses = run.result.poses
    assert touching_pairs(poses[-1], scenario.vehicle_footprints) == [(0, 2)]
    assert touching_pairs(poses[-2], scenario.vehicle_footprints) == []
    assert run.result.commands.shape[0] == poses.shape[0] - 1
    assert run.live["cycles"] == poses.shape[0]
    assert run.live["cycles"] < 5 + np.linalg.norm(start[0, :2] - start[2, :2]) / 0.05 + 2
    assert DriveOutcome(run, {}, []).exit_code == 3


@pytest.mark.parametrize(("jump", "status"), [(0.3, "done"), (0.6, "implausible")])
def test_a_jump_beyond_what_the_robot_can_move_stops_every_robot(jump, status):
    """One report 0.3 m off passes (the bound is 0.75 m/s x 0.3 s + 2 x 0.1 m = 0.425 m); 0.6 m does not."""
    link = BentLink(1, 10, lambda k, s: dataclasses.replace(s, x=s.x + jump) if k == 0 else s)
    run = drive(fl.load_scenario(FIG), link, seed=1, duration=2.0)
    assert run.status == status, run.reason
    if status == "done":
        return
    assert run.reason.startswith("robot 1 (local1) moved 0."), run.reason
    found = re.search(r"in ([0-9.]+) s between two reports; it can move at most ([0-9.]+) m", run.reason)
    assert found, run.reason
    gap, reach = float(found[1]), float(found[2])
    assert abs(gap - 0.1) < 0.05  # reports a cycle apart
    assert reach == pytest.approx(0.75 * (gap + DELIVERY_SLACK) + 2 * 0.1, abs=0.006)
    assert "(0.75 m/s for " in run.reason
    assert _stopped(link)
    assert run.live["cycles"] == 10  # the cycle that saw the jump sent nothing but the stop


def test_a_turn_beyond_what_the_robot_can_turn_stops_every_robot():
    link = BentLink(0, 8, lambda k, s: dataclasses.replace(s, theta=s.theta + 2.5))
    run = drive(fl.load_scenario(FIG), link, seed=1, duration=2.0)
    assert run.status == "implausible"
    assert run.reason.startswith("robot 0 (local0) turned 2.50 rad in "), run.reason
    found = re.search(r"in ([0-9.]+) s between two reports; it can turn at most ([0-9.]+) rad", run.reason)
    assert found, run.reason
    gap, limit = float(found[1]), float(found[2])
    assert limit == pytest.approx(5.2 * (gap + DELIVERY_SLACK) + 2 * 0.1, abs=0.03)
    assert _stopped(link)


def test_a_report_stamped_earlier_than_the_one_before_stops_every_robot():
    t0 = time.monotonic()

    def stamped(k, s):  # robot 2 stamps its reports with their time; its sixth one half a second too early
        return dataclasses.replace(s, stamp=t0 - 0.5 if k == 6 else s.received)

    link = BentLink(2, 0, stamped)
    run = drive(fl.load_scenario(FIG), link, seed=1, duration=2.0)
    assert run.status == "implausible"
    assert run.reason.startswith("robot 2 (local2) reported a pose stamped "), run.reason
    assert "before its previous one (time went backwards)" in run.reason
    assert _stopped(link)


def test_noise_within_the_bound_is_not_a_fault():
    """Reports off by up to the bound, in any direction, every cycle: the run goes to its end."""
    rng = np.random.default_rng(3)

    def noisy(k, s):
        dx, dy, dth = rng.uniform(-0.07, 0.07, 3)  # within 0.1 m and 0.1 rad of the truth
        return dataclasses.replace(s, x=s.x + dx, y=s.y + dy, theta=s.theta + dth)

    link = BentLink(1, 0, noisy)
    run = drive(fl.load_scenario(FIG), link, seed=1, duration=2.0, pose_noise=0.1)
    assert run.status == "done", run.reason
    assert link.bent >= 20
    assert set(FAULTS) == {"stale", "link lost", "implausible", "contact"}


def test_pose_noise_must_be_a_finite_bound():
    with pytest.raises(ValueError, match="pose_noise = -1"):
        drive(fl.load_scenario(FIG), LocalLink(_start(), AMIGO), pose_noise=-1.0)
