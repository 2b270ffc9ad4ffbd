"""The terminal phase on static and slow slots (docs/swarm-control.md §10)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import formationlab as fl
from formationlab.control.swarm import kernel as _swarm_kernel
from formationlab.control.swarm.controller import SwarmParams, terminal_commands
from formationlab.results.summary import summarize

#: Seven 3 m x 2 m vehicles from random starts all around a static line of slots 10 m apart.
STATIC_LINE = """
controller = "swarm"
seed = 1
dt = 0.25
t_final = 70.0
scale = 1.0

[vehicles]
count = 7
length = 3.0
width = 2.0

[formation]
pattern = "line"
spacing = 10.0
speed_first = 0.0
speed_last = 0.0

[initial]
mode = "region"
x = [-50.0, 50.0]
y = [-50.0, 50.0]
min_separation = 8.0

[swarm]
radius = 0.5
site = 85.0
"""


def _run(tmp_path: Path, seed: int, **overrides: object) -> fl.Trajectory:
    path = tmp_path / "static-line.toml"
    path.write_text(STATIC_LINE)
    result, _ = fl.run_scenario(fl.load_scenario(path, overrides=dict(overrides)), rng=seed)
    return result


def _heading_error(result: fl.Trajectory) -> np.ndarray:
    theta = result.poses[-1, :, 2]
    return np.abs(np.degrees((theta + np.pi) % (2 * np.pi) - np.pi))


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_static_line_ends_within_tolerance_and_holds(tmp_path: Path, seed: int):
    result = _run(tmp_path, seed)
    err = result.slot_error()
    assert err[-1].max() < 0.05  # swarm.arrive_tolerance
    assert _heading_error(result).max() < 3.0  # swarm.arrive_heading
    summary = summarize(result)
    assert summary["overlaps"] == 0
    assert summary["establishment_time"] is not None
    last = result.t >= result.t[-1] - 10.0
    # held, not oscillating: nothing moves over the last 10 s and every command there is zero
    assert np.ptp(result.poses[last], axis=0).max() < 1e-9
    assert np.abs(result.commands[last[:-1]]).max() == 0.0  # commands[k] acts over [t_k, t_k+1)


def test_without_the_terminal_phase_the_static_line_stops_short(tmp_path: Path):
    result = _run(tmp_path, 1, **{"swarm.terminal_radius": 0.0})
    err = result.slot_error()
    assert err[-1].max() > 0.05  # the chapter's swarm alone (v >= 0) does not end on static slots
    assert (err[-1] > 0.05).sum() >= 3


def test_moving_slots_never_take_the_terminal_phase(scenario_run):
    on, _ = scenario_run("fig5.8a", 2, (("t_final", 15.0),))
    off, _ = scenario_run("fig5.8a", 2, (("t_final", 15.0), ("swarm.terminal_radius", 0.0)))
    np.testing.assert_array_equal(on.poses, off.poses)
    np.testing.assert_array_equal(on.commands, off.commands)


def test_the_terminal_law_drives_backward_turns_in_place_and_faces_the_formation_heading():
    prm = SwarmParams()
    slots = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
    poses = np.array(
        [
            [1.0, 0.0, 0.0],  # the slot 1 m behind: back up, one deadbeat step of 1 m / 0.25 s, capped
            [0.3, 0.0, 0.0],  # 0.3 m behind: back exactly onto it
            [0.0, -2.0, 0.0],  # the slot abeam: turn in place toward it
            [0.01, 0.0, 0.5],  # on the slot, turned away: stand and turn back toward heading 0
        ]
    )
    cmd = terminal_commands(poses, slots, prm)
    np.testing.assert_array_equal(cmd[0], [-prm.v_max, 0.0])
    np.testing.assert_allclose(cmd[1], [-0.3 / prm.dt, 0.0])
    np.testing.assert_array_equal(cmd[2], [0.0, prm.gamma_max])
    np.testing.assert_array_equal(cmd[3], [0.0, -prm.gamma_max])
    near = terminal_commands(np.array([[0.01, 0.0, 0.05]]), slots[:1], prm)
    np.testing.assert_allclose(near, [[0.0, -0.05 / prm.dt]])  # the last turn lands on the heading


def test_arrive_tolerance_is_read_and_checked(tmp_path: Path):
    path = tmp_path / "static-line.toml"
    path.write_text(STATIC_LINE)
    sc = fl.load_scenario(path, overrides={"swarm.arrive_tolerance": 0.2, "swarm.arrive_heading": 10.0})
    assert sc.params.arrive_tolerance == 0.2
    assert sc.params.arrive_heading == 10.0
    with pytest.raises(ValueError, match="arrive_tolerance"):
        dataclasses.replace(sc.params, arrive_tolerance=0.0)


@pytest.mark.xdist_group("numba")
@pytest.mark.skipif(not _swarm_kernel.available(), reason="numba (the 'fast' extra) is not installed")
def test_numba_runs_the_same_terminal_phase(tmp_path: Path):
    slow = _run(tmp_path, 2, t_final=40.0)
    fast = _run(tmp_path, 2, t_final=40.0, **{"swarm.backend": "numba"})
    np.testing.assert_allclose(fast.poses, slow.poses, rtol=0, atol=1e-9)
    assert fast.slot_error()[-1].max() < 0.05


def test_a_static_grid_of_50_ends_on_its_slots_without_contact(tmp_path: Path):
    grid = (
        STATIC_LINE.replace("count = 7", "count = 50")
        .replace('pattern = "line"', 'pattern = "grid"')
        .replace("x = [-50.0, 50.0]", "x = [-55.0, 55.0]")
        .replace("y = [-50.0, 50.0]", "y = [-55.0, 55.0]")
        .replace("t_final = 70.0", "t_final = 100.0")
    )
    path = tmp_path / "static-grid.toml"
    path.write_text(grid)
    on, _ = fl.run_scenario(fl.load_scenario(path), rng=4)
    off, _ = fl.run_scenario(fl.load_scenario(path, overrides={"swarm.terminal_radius": 0.0}), rng=4)
    assert on.slot_error()[-1].max() < 0.05
    assert summarize(on)["overlaps"] == 0
    # without the phase, vehicles freeze in front of the gaps between parked ones and stay far off
    assert off.slot_error()[-1].max() > 3.0
