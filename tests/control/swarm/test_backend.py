"""The compiled (numba) backend of the section-4 controller against the numpy one, and its error paths."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from formationlab.cli import main
from formationlab.control.safety.freeze import SafetyParams
from formationlab.control.swarm import kernel as _swarm_kernel
from formationlab.control.swarm.controller import MovingFormation, SwarmController, SwarmParams, pattern_slots

# one worker compiles numba's kernels once (cold, about a minute each), not every worker at once
pytestmark = pytest.mark.xdist_group("numba")

needs_numba = pytest.mark.skipif(
    not _swarm_kernel.available(), reason="numba (the 'fast' extra) is not installed"
)


def _pair(
    make, params: SwarmParams, poses: np.ndarray, warm: np.ndarray, seed: int
) -> tuple[SwarmController, SwarmController]:
    """A numpy and a numba controller on the same moving wedge (slot r for robot r), streams seeded alike,
    reset with ``poses`` and warm-started from ``warm`` (m, 2)."""
    m = len(poses)
    slots, speeds = pattern_slots("wedge", m, 10.0), np.linspace(0.4, 0.55, m)
    pair = []
    for prm in (params, dataclasses.replace(params, backend="numba")):
        ctrl, _ = make(prm, slots, speeds, seed=seed)
        ctrl.reset(poses)
        ctrl.u_prev = warm.copy()
        pair.append(ctrl)
    return pair[0], pair[1]


CASES = [
    # (robots, steering, particles, iterations, angle weight)
    (1, "turn-rate", 20, 10, 1.0),
    (3, "turn-rate", 1, 1, 1.0),
    (7, "turn-rate", 20, 10, 1.0),
    (7, "bicycle", 20, 10, 3.0 / np.tan(0.5)),
    (40, "turn-rate", 7, 4, 2.5),
    (40, "bicycle", 13, 3, 0.0),
    (_swarm_kernel.PARALLEL_FROM + 36, "turn-rate", 10, 3, 1.0),  # the multi-threaded kernel
]


@needs_numba
@pytest.mark.parametrize(("m", "steering", "particles", "iterations", "weight"), CASES)
def test_backends_choose_the_same_commands(swarm_controller, m, steering, particles, iterations, weight):
    params = SwarmParams(
        steering=steering,
        gamma_max=0.5 if steering == "bicycle" else 0.4,
        particles=particles,
        iterations=iterations,
        angle_weight=weight,
        safety=SafetyParams(vehicle_length=3.0),
    )
    agree = total = 0
    for seed in range(8):
        draw = np.random.default_rng(100 + seed)
        poses = np.column_stack([draw.uniform(-60, 60, (m, 2)), draw.uniform(-np.pi, np.pi, m)])
        # warm starts partly outside the box, so that the clipping is exercised
        warm = draw.uniform([-1.0, -1.0], [3.0, 1.0], (m, 2))
        slow, fast = _pair(swarm_controller, params, poses, warm, seed)
        cmd_slow, rec_slow = slow.step(5.0, poses)
        cmd_fast, rec_fast = fast.step(5.0, poses)
        # the same numbers were drawn: both generators are in the same state afterwards
        assert slow.rng.random() == fast.rng.random()
        box_lo = np.array([0.0, -params.gamma_max])
        box_hi = np.array([params.v_max, params.gamma_max])
        u_star = fast.u_prev  # the PSO's (v, gamma) of this step
        assert np.all(u_star >= box_lo)
        assert np.all(u_star <= box_hi)
        agree += int(np.all(cmd_slow == cmd_fast, axis=1).sum())
        assert np.array_equal(rec_slow.frozen, rec_fast.frozen)
        total += m
    # Bit-identical here; a last-bit difference of the math library may flip a rare choice elsewhere.
    assert agree >= 0.98 * total


@needs_numba
def test_backends_agree_on_the_fallback_of_a_robot_with_no_finite_cost(swarm_controller):
    params = SwarmParams(particles=10, iterations=5)
    poses = np.array([[-50.0, 0.0, 0.0], [np.nan, 0.0, 0.0], [-50.0, 20.0, 0.5]])
    warm = np.array([[1.0, 0.1], [1.5, -0.2], [0.5, 0.3]])
    slow, fast = _pair(swarm_controller, params, poses, warm, 4)
    cmd_slow, _ = slow.step(0.0, poses)
    cmd_fast, _ = fast.step(0.0, poses)
    np.testing.assert_array_equal(cmd_fast, cmd_slow)
    # every cost of robot 1 is NaN: both keep its warm start
    np.testing.assert_array_equal(cmd_fast[1], [1.5, -0.2])


@needs_numba
@pytest.mark.parametrize("name", ["fig5.8a", "fig5.8c-bicycle"])
def test_a_numba_run_equals_the_numpy_run(scenario_run, name):
    slow, slow_summary = scenario_run(name, 5, (("t_final", 40.0),))
    fast, fast_summary = scenario_run(name, 5, (("t_final", 40.0), ("swarm.backend", "numba")))
    np.testing.assert_array_equal(fast.poses[0], slow.poses[0])  # the same start
    np.testing.assert_allclose(fast.poses, slow.poses, rtol=0, atol=1e-9)
    assert [c["passed"] for c in fast_summary["claims"]] == [c["passed"] for c in slow_summary["claims"]]
    assert fast_summary["freezes"] == slow_summary["freezes"]


@needs_numba
@pytest.mark.parametrize("dt", [1, 2])
def test_the_backends_agree_bit_for_bit_where_the_guard_backs_off(dt):
    # the compiled step's first test of the guard, then the guard's candidates with their own reach
    from formationlab.scenarios import load_scenario
    from formationlab.sim.simulation import Simulation

    path = Path(__file__).parents[1] / "safety" / "data" / f"guard-hole-dt{dt}.toml"
    slow = Simulation(load_scenario(path)).run()
    fast = Simulation(load_scenario(path, overrides={"swarm.backend": "numba"})).run()
    np.testing.assert_array_equal(fast.poses, slow.poses)
    np.testing.assert_array_equal(fast.commands, slow.commands)
    assert fast.events == slow.events
    actions = [a for e in slow.events if e["type"] == "guard" for a in e["action"]]
    assert "stop" in actions  # the guard refused the back-off toward the vehicle behind
    assert ("back" in actions) == (dt == 2)  # and took it where that vehicle had turned away


@needs_numba
def test_cli_runs_the_numba_backend(tmp_path: Path):
    out = tmp_path / "fast"
    argv = ["run", "deadlock-headon", "--set", "swarm.backend=numba", "--no-plots", "--out", str(out)]
    assert main(argv) == 0
    assert main(["run", "deadlock-headon", "--no-plots", "--out", str(tmp_path / "slow")]) == 0
    fast = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    slow = json.loads((tmp_path / "slow" / "summary.json").read_text(encoding="utf-8"))
    for key in ("establishment_time", "deadlocks", "releases", "min_separation"):
        assert fast[key] == pytest.approx(slow[key], abs=1e-9)


def test_missing_numba_is_a_clear_error(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
):
    monkeypatch.setattr(_swarm_kernel, "available", lambda: False)
    with pytest.raises(ValueError, match=r"pip install 'formationlab\[fast\]'"):
        SwarmParams(backend="numba")
    SwarmParams()  # the default backend needs nothing
    out = tmp_path / "out"
    code = main(["run", "fig5.8a", "--set", "swarm.backend=numba", "--no-plots", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1
    assert "swarm.backend" in err
    assert "formationlab[fast]" in err
    assert not out.exists()


def test_unknown_backend_is_rejected(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    with pytest.raises(ValueError, match="allowed numpy, numba"):
        SwarmParams(backend="gpu")  # type: ignore[arg-type]
    code = main(["run", "fig5.8a", "--set", "swarm.backend=gpu", "--no-plots", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2
    assert "swarm.backend" in err
    assert "numba" in err


@needs_numba
def test_backends_choose_the_same_commands_for_2000_robots():
    # issue 11: parity up to 2000 robots; a jittered lattice 10 m apart (no start overlaps) with each slot
    # near its robot, so that the step is the PSO and the freeze, not the guard untangling a random crowd
    m, k = 2000, 45
    draw = np.random.default_rng(7)
    grid = np.stack(np.meshgrid(np.arange(k), np.arange(k)), axis=-1).reshape(-1, 2)[:m] * 10.0
    poses = np.column_stack([grid + draw.uniform(-2.0, 2.0, (m, 2)), draw.uniform(-np.pi, np.pi, m)])
    slots = grid + draw.uniform(-15.0, 15.0, (m, 2))
    params = SwarmParams(particles=6, iterations=3, safety=SafetyParams(vehicle_length=3.0))
    cmds, frozen, states = [], [], []
    for prm in (params, dataclasses.replace(params, backend="numba")):
        ctrl = SwarmController(
            prm, MovingFormation(slots=slots, speeds=np.full(m, 0.4)), "given", np.random.default_rng(3)
        )
        ctrl.reset(poses)
        cmd, rec = ctrl.step(0.0, poses)
        cmds.append(cmd)
        frozen.append(rec.frozen)
        states.append(ctrl.rng.random())
    assert states[0] == states[1]  # the same numbers were drawn
    assert np.array_equal(frozen[0], frozen[1])
    assert frozen[0].any()  # the freeze is exercised
    assert np.all(cmds[0] == cmds[1], axis=1).mean() >= 0.98
