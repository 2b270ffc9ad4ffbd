"""Seeds: a run is a function of its scenario and seed (formationlab.sim.build streams)."""

import numpy as np

from formationlab.scenarios import load_scenario
from formationlab.sim.build import initial_poses, start_poses, streams
from formationlab.sim.simulation import Simulation


def _assert_same_run(a, b):
    for name in ("t", "poses", "commands", "footprints"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert set(a.channels) == set(b.channels)
    for name in a.channels:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    assert a.events == b.events


def test_same_seed_gives_identical_arrays():
    sc = load_scenario("fig5.2a")
    a = Simulation(sc, 42, t_final=20.0).run()
    b = Simulation(sc, 42, t_final=20.0).run()
    _assert_same_run(a, b)
    assert a.seed == b.seed == 42


def test_different_seeds_give_different_starts():
    sc = load_scenario("fig5.1a")
    a = Simulation(sc, 1, t_final=1.0).run()
    b = Simulation(sc, 2, t_final=1.0).run()
    assert not np.array_equal(a.poses[0], b.poses[0])
    np.testing.assert_array_equal(a.poses[0, 0], b.poses[0, 0])  # the leader starts where the file says


def test_default_seed_is_the_scenarios():
    sc = load_scenario("fig5.1a")
    assert Simulation(sc, t_final=1.0).run().seed == sc.seed
    np.testing.assert_array_equal(
        Simulation(sc, t_final=1.0).run().poses, Simulation(sc, sc.seed, t_final=1.0).run().poses
    )


def test_generator_is_used_as_given():
    sc = load_scenario("fig5.1a")
    g1, g2 = np.random.default_rng(9), np.random.default_rng(9)
    np.testing.assert_array_equal(initial_poses(sc, g1), initial_poses(sc, g2))
    assert Simulation(sc, np.random.default_rng(3), t_final=1.0).run().seed is None
    _assert_same_run(
        Simulation(sc, np.random.default_rng(3), t_final=1.0).run(),
        Simulation(sc, np.random.default_rng(3), t_final=1.0).run(),
    )


def test_start_poses_come_from_the_initial_pose_stream():
    # SeedSequence(K).spawn(3): the first stream draws the start poses, whatever the controller draws.
    sc = load_scenario("fig5.1a")
    run = Simulation(sc, 5, t_final=1.0).run()
    seed, s = streams(5, sc.seed)
    assert seed == 5
    np.testing.assert_array_equal(run.poses[0], start_poses(sc, s.initial))


def test_random_region_draws_within_annulus():
    from dataclasses import replace

    from formationlab.scenarios import InitialSpec

    sc = replace(load_scenario("wedge"), initial=InitialSpec(mode="random", distance=(8.0, 20.0)))
    p = initial_poses(sc, np.random.default_rng(0))
    d = np.hypot(*(p[1:, :2] - p[0, :2]).T)
    assert np.all((d >= 8.0) & (d <= 20.0))
    assert np.all((p[1:, 2] > -np.pi) & (p[1:, 2] <= np.pi))
