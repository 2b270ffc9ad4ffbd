"""Twelve small vehicles formed 0.3 m apart by robots that ramp: no contact, in a simulation and on robots.

The file (tests/robots/data/dense-12.toml) is the one on which the instant guard let the robots of
``formationlab drive`` touch. Contact is judged here on the robots' true motion, with this test's own
geometry (tests/control/safety/motion_helpers.py), not on the run's summary.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path

import numpy as np
import pytest

import formationlab as fl
from formationlab.robots.drive import drive
from formationlab.robots.kinematics import SUBSTEP, EmulatedRobot, arc
from formationlab.robots.local import DEFAULT_LIMITS, LocalLink
from formationlab.sim import build

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "control" / "safety"))
from motion_helpers import STEP, first_contact, ramp_path

DENSE = Path(__file__).with_name("data") / "dense-12.toml"
#: The robots of the simulation: 1 m/s² and 3 rad/s², commands 0.1 s late, ARCOS's rounding.
PLANT = {
    "vehicles.accel": 1.0,
    "vehicles.rot_accel": 3.0,
    "plant.latency": 0.1,
    "plant.quantize": [0.001, 1.0],
}


def _swept_contact(result, latency: float, accel: tuple[float, float]) -> int | None:
    """The first step at which two footprints touch on the way, replayed by this test's own integration.

    Each step starts from the recorded poses with the speeds the commands so far give (every command
    acts ``latency`` after its step begins and the speeds ramp at ``accel``).
    """
    dt, n = result.dt, result.poses.shape[1]
    per = round(dt / STEP)
    targets: list[list[tuple[float, float, float]]] = [[] for _ in range(n)]
    speeds = [(0.0, 0.0)] * n
    for k in range(result.commands.shape[0]):
        t = k * dt
        runs = []
        for i in range(n):
            targets[i].append((t + latency, *result.commands[k, i]))
            runs.append(ramp_path(result.poses[k, i], targets[i], accel, t + dt, (t, *speeds[i])))
        if first_contact([r[0] for r in runs], [r[1] for r in runs], result.footprints) is not None:
            return k
        speeds = [tuple(r[1][per]) for r in runs]
    return None


def _formed(result, within: float = 0.1) -> float:
    """The first time every vehicle is within ``within`` of its slot (inf: never)."""
    err = np.hypot(*(result.poses[:, :, :2] - result.channels["slots"][:, :, :2]).transpose(2, 0, 1))
    ok = (err < within).all(axis=1)
    return float(result.t[np.argmax(ok)]) if ok.any() else math.inf


@pytest.mark.slow
def test_the_simulated_plant_ramps_and_the_guard_keeps_every_step_clear():
    scenario = fl.load_scenario(DENSE, overrides=PLANT)
    result, summary = fl.run_scenario(scenario)
    assert _swept_contact(result, 0.1, (1.0, 3.0)) is None
    assert summary["overlaps"] == 0
    # the commands are what the robots take: whole mm/s and deg/s
    assert np.allclose(result.commands[..., 0] * 1e3, np.round(result.commands[..., 0] * 1e3))
    deg = np.degrees(result.commands[..., 1])
    assert np.allclose(deg, np.round(deg))
    assert _formed(result) < 40.0


@pytest.mark.slow
def test_with_the_instant_guard_the_ramping_plant_makes_contact(monkeypatch):
    """The guard told nothing of the plant's ramps (the guard before): contact."""
    monkeypatch.setattr(build, "motion_for", lambda scenario: None)  # the guard's; the plant keeps its own
    scenario = fl.load_scenario(DENSE, overrides=PLANT)
    sim = fl.Simulation(scenario, None)
    assert sim.motion is not None
    assert not sim.controller.guard.modelled
    result = sim.run()
    assert _swept_contact(result, 0.1, (1.0, 3.0)) is not None


def test_default_files_have_no_motion_model_and_keep_the_instant_plant():
    scenario = fl.load_scenario(DENSE)
    assert scenario.motion is None
    sim = fl.Simulation(scenario, None)
    assert sim.motion is None
    assert not sim.controller.guard.modelled
    modelled = fl.load_scenario(DENSE, overrides={"vehicles.accel": 1.0})
    assert modelled.motion is not None
    assert modelled.motion.latency == 0.0
    assert fl.Simulation(modelled, None).controller.guard.modelled


def test_a_bad_plant_field_names_file_field_value_and_what_is_allowed():
    with pytest.raises(fl.ScenarioError) as got:
        fl.load_scenario(DENSE, overrides={"plant.quantize": [0.001, -1.0]})
    assert str(got.value).count("\n") == 0
    assert "plant.quantize" in str(got.value)
    assert "-1" in str(got.value)
    with pytest.raises(fl.ScenarioError, match=r"plant\.latency = -0\.1: must be >= 0"):
        fl.load_scenario(DENSE, overrides={"plant.latency": -0.1})


# --- on emulated robots, in real time ------------------------------------------------------------------


class TrueRobot(EmulatedRobot):
    """An emulated robot that keeps its true motion: time, pose and speeds after every sub-step."""

    truth: list[tuple[float, ...]]

    def _integrate(self, until: float) -> None:
        span = until - self.now
        if span <= 0:
            return
        n = max(1, math.ceil(span / SUBSTEP))
        h = span / n
        tv, tw = self._target(self.now)
        for k in range(n):
            v1 = self.v + max(-self.accel * h, min(self.accel * h, tv - self.v))
            w1 = self.omega + max(-self.rot_accel * h, min(self.rot_accel * h, tw - self.omega))
            mean = (0.5 * (self.v + v1), 0.5 * (self.omega + w1))
            self.x, self.y, self.theta = arc(self.x, self.y, self.theta, *mean, h)
            self.v, self.omega = v1, w1
            self.truth.append((self.now + (k + 1) * h, self.x, self.y, self.theta, self.v, self.omega))
        self.theta = math.atan2(math.sin(self.theta), math.cos(self.theta))
        self.now = until


class TrueLink(LocalLink):
    """``--link local`` whose robots keep their truth."""

    def open(self, timeout: float) -> None:
        super().open(timeout)
        fields = [f.name for f in dataclasses.fields(EmulatedRobot)]
        self.robots = [TrueRobot(**{f: getattr(r, f) for f in fields}) for r in self.robots]
        for r in self.robots:
            r.truth = [(r.now, r.x, r.y, r.theta, r.v, r.omega)]


def _truth_contacts(link: TrueLink, dims: np.ndarray) -> int | None:
    """The first sub-step at which two robots' true footprints may touch (None: never)."""
    rows = [np.array(r.truth) for r in link.robots]
    assert len({r.shape[0] for r in rows}) == 1  # every robot advanced at the same instants
    assert all(np.array_equal(rows[0][:, 0], r[:, 0]) for r in rows)
    paths = [r[:, 1:4] for r in rows]
    speeds = [r[:, 4:6] for r in rows]
    return first_contact(paths, speeds, dims, np.diff(rows[0][:, 0]))


def _dense_drive(monkeypatch=None, ideal=False):
    scenario = fl.load_scenario(DENSE)
    start = fl.Simulation(scenario, None).start
    link = TrueLink(start, DEFAULT_LIMITS)
    if ideal:  # the guard as it was: told nothing of the robots' motion
        from formationlab.robots import drive as drive_module

        def told_nothing(self, link, pose_noise, latency):
            limits = link.limits()
            return limits, drive_module.command_bounds(self.sim.scenario, limits)

        monkeypatch.setattr(drive_module._LiveRun, "guard_sees", told_nothing)
    run = drive(scenario, link, duration=40.0, pose_noise=0.02)
    return scenario, link, run


@pytest.mark.realtime
@pytest.mark.slow
@pytest.mark.xdist_group("realtime")
def test_driving_the_dense_file_on_ramping_robots_makes_no_contact():
    scenario, link, run = _dense_drive()
    assert run.status == "done", run.reason
    assert _truth_contacts(link, scenario.vehicle_footprints) is None
    assert run.live["clipped_commands"] == 0
    assert _formed(run.result) < 40.0


@pytest.mark.realtime
@pytest.mark.slow
@pytest.mark.xdist_group("realtime")
def test_driving_it_with_the_instant_guard_makes_contact(monkeypatch):
    scenario, link, run = _dense_drive(monkeypatch, ideal=True)
    assert run.status == "contact", run.reason
    assert _truth_contacts(link, scenario.vehicle_footprints) is not None
