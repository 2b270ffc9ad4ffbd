"""The Controller seam: a controller fed a run's recorded poses returns that run's recorded commands."""

import numpy as np
import pytest

import formationlab as fl

#: Long enough for every kind of step (tuner, freeze, release), short enough for CI.
T_REPLAY = 6.0


def _replay(scenario, seed, t_final):
    result = fl.Simulation(scenario, seed, t_final=t_final).run()
    ctrl = fl.controller_for(scenario, seed, t_final=t_final)
    ctrl.reset(result.poses[0])
    for k in range(result.commands.shape[0]):
        cmd, rec = ctrl.step(float(result.t[k]), result.poses[k])
        assert isinstance(rec, fl.StepRecord)
        np.testing.assert_allclose(cmd, result.commands[k], rtol=0, atol=1e-12, err_msg=f"step {k}")
    return result


@pytest.mark.parametrize("name", fl.builtin_names())
@pytest.mark.parametrize("seed", [11, 2027])
def test_controller_for_replays_every_builtin(name, seed):
    scenario = fl.load_scenario(name)
    if getattr(scenario, "n_vehicles", 0) > 200:  # swarm-1k, swarm-10k: the same file, fewer vehicles
        scenario = fl.load_scenario(name, overrides={"vehicles.count": 40})
    _replay(scenario, seed, min(T_REPLAY, scenario.t_final))


def test_replay_with_offline_tuning():
    scenario = fl.load_scenario("fig5.4", overrides={"tuning.mode": "offline"})
    _replay(scenario, 5, 4.0)


def test_replay_with_a_freezing_swarm():
    # the head-on pair freezes and releases within the first seconds: the filter's state is replayed too
    result = _replay(fl.load_scenario("deadlock-headon"), 0, 40.0)
    assert result["released"].any()


def test_replay_fails_with_another_seed():
    # the claim can fail: a controller of another seed does not reproduce the run
    scenario = fl.load_scenario("fig5.8a")
    result = fl.Simulation(scenario, 1, t_final=5.0).run()
    ctrl = fl.controller_for(scenario, 2)
    ctrl.reset(result.poses[0])
    same = [
        np.allclose(ctrl.step(float(result.t[k]), result.poses[k])[0], result.commands[k], rtol=0, atol=1e-12)
        for k in range(result.commands.shape[0])
    ]
    assert not all(same)


def test_controller_follows_the_protocol():
    for name in ("fig5.1a", "fig5.8a"):
        ctrl = fl.controller_for(fl.load_scenario(name), 0)
        assert isinstance(ctrl, fl.Controller)
        assert ctrl.dt > 0
        assert ctrl.kind in ("leader-follower", "swarm")
