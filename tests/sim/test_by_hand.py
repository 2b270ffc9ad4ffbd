"""Stepping fl.Simulation by hand gives what fl.run_scenario gives."""

import numpy as np
import pytest

import formationlab as fl


@pytest.mark.parametrize(
    ("name", "overrides"), [("fig5.3", {}), ("fig5.8c", {}), ("fig5.1b", {"integrator": "rk4"})]
)
def test_stepping_by_hand_equals_run_scenario(name, overrides):
    scenario = fl.load_scenario(name, overrides=overrides)
    sim = fl.Simulation(scenario, 4, t_final=5.0)
    start = sim.reset()
    steps = 0
    while not sim.done:
        poses = sim.step()
        steps += 1
        assert poses.shape == start.shape
    by_hand = sim.result()
    result, summary = fl.run_scenario(scenario, rng=4, t_final=5.0)
    assert steps == sim.n_steps + 1 or steps == sim.n_steps  # the last call records the final sample
    for name_ in ("t", "poses", "commands", "footprints"):
        np.testing.assert_array_equal(getattr(by_hand, name_), getattr(result, name_))
    assert by_hand.channels.keys() == result.channels.keys()
    for key in result.channels:
        np.testing.assert_array_equal(by_hand[key], result[key], err_msg=key)
    assert by_hand.events == result.events
    assert fl.summarize(by_hand)["controller"] == summary["controller"]


def test_step_after_done_is_an_error():
    sim = fl.Simulation(fl.load_scenario("fig5.1a"), 0, t_final=0.04)
    sim.reset()
    while not sim.done:
        sim.step()
    with pytest.raises(RuntimeError, match="over"):
        sim.step()


def test_step_before_reset_is_an_error():
    sim = fl.Simulation(fl.load_scenario("fig5.1a"), 0, t_final=0.04)
    with pytest.raises(RuntimeError, match="reset"):
        sim.step()


def test_seed_streams_are_independent():
    # the controller's stream does not depend on how many numbers the start poses took
    from formationlab.sim.build import streams

    _, a = streams(3, 0)
    _, b = streams(3, 0)
    a.initial.random(1000)
    assert a.controller.random() == b.controller.random()
    assert a.tuner.random() == b.tuner.random()
    _, c = streams(4, 0)
    assert c.controller.random() != streams(3, 0)[1].controller.random()
