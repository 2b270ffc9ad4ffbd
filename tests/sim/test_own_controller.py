"""``Simulation(scenario, controller=...)``: a controller of one's own, from the scenario's start."""

from __future__ import annotations

import numpy as np
import pytest

import formationlab as fl


class Replay:
    """Plays back given commands: a controller of one's own that anyone can predict."""

    def __init__(self, dt: float, kind: str, commands: np.ndarray) -> None:
        self.dt, self.kind, self.commands = dt, kind, commands
        self.k = 0

    def reset(self, poses: np.ndarray) -> None:
        self.k = 0

    def step(self, t: float, poses: np.ndarray) -> tuple[np.ndarray, fl.StepRecord]:
        cmd = self.commands[min(self.k, len(self.commands) - 1)]
        self.k += 1
        no = np.zeros(len(poses), dtype=bool)
        rec = fl.StepRecord(
            t=t, nominal=cmd, saturated=np.zeros_like(cmd, dtype=bool), frozen=no, released=no, events=[]
        )
        return cmd, rec


@pytest.mark.parametrize("name", ["fig5.8a", "fig5.1a"])
def test_the_scenarios_own_controller_replayed_gives_the_same_run(name: str) -> None:
    """Its commands played back by a controller of one's own reproduce the scenario's run bit for bit."""
    scenario = fl.load_scenario(name)
    own_run = fl.Simulation(scenario, seed=2, t_final=6.0).run()
    mine = Replay(scenario.dt, own_run.controller, own_run.commands)
    replayed = fl.Simulation(scenario, seed=2, t_final=6.0, controller=mine).run()
    assert np.array_equal(replayed.poses, own_run.poses)
    assert replayed.controller == own_run.controller
    # and other commands give another run from the same start
    other = Replay(scenario.dt, own_run.controller, 0.5 * own_run.commands)
    moved = fl.Simulation(scenario, seed=2, t_final=6.0, controller=other).run()
    assert np.array_equal(moved.poses[0], own_run.poses[0])
    assert not np.array_equal(moved.poses[-1], own_run.poses[-1])


def test_a_controller_that_breaks_the_contract_is_refused_in_one_line() -> None:
    scenario = fl.load_scenario("fig5.8a")
    none = np.zeros((1, 7, 2))
    with pytest.raises(ValueError, match=r"controller.dt = 0.5: must be the scenario's dt = 0.25"):
        fl.Simulation(scenario, controller=Replay(0.5, "swarm", none))
    with pytest.raises(ValueError, match=r"controller.kind = 'flock': allowed"):
        fl.Simulation(scenario, controller=Replay(0.25, "flock", none))
    with pytest.raises(TypeError, match=r"controller = object: expected the Controller protocol"):
        fl.Simulation(scenario, controller=object())  # type: ignore[arg-type]
