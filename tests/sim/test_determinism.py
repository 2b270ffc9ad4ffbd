import numpy as np

from formationlab.results.leader import _ARRAYS
from formationlab.scenarios import load_scenario
from formationlab.sim.loop import initial_poses, simulate


def test_same_seed_gives_identical_arrays():
    sc = load_scenario("fig5.2a")
    a = simulate(sc, rng=42, t_final=20.0)
    b = simulate(sc, rng=42, t_final=20.0)
    for name in _ARRAYS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.seed == b.seed == 42


def test_different_seeds_give_different_starts():
    sc = load_scenario("fig5.1a")
    a = simulate(sc, rng=1, t_final=1.0)
    b = simulate(sc, rng=2, t_final=1.0)
    assert not np.array_equal(a.poses[0], b.poses[0])
    np.testing.assert_array_equal(a.poses[0, 0], b.poses[0, 0])  # the leader starts where the file says


def test_default_seed_is_the_scenarios():
    sc = load_scenario("fig5.1a")
    assert simulate(sc, t_final=1.0).seed == sc.seed
    np.testing.assert_array_equal(
        simulate(sc, t_final=1.0).poses, simulate(sc, rng=sc.seed, t_final=1.0).poses
    )


def test_generator_is_used_as_given():
    sc = load_scenario("fig5.1a")
    g1, g2 = np.random.default_rng(9), np.random.default_rng(9)
    np.testing.assert_array_equal(initial_poses(sc, g1), initial_poses(sc, g2))
    assert simulate(sc, rng=np.random.default_rng(3), t_final=1.0).seed is None


def test_random_region_draws_within_annulus():
    from dataclasses import replace

    from formationlab.scenarios import InitialSpec

    sc = replace(load_scenario("wedge"), initial=InitialSpec(mode="random", distance=(8.0, 20.0)))
    p = initial_poses(sc, np.random.default_rng(0))
    d = np.hypot(*(p[1:, :2] - p[0, :2]).T)
    assert np.all((d >= 8.0) & (d <= 20.0))
    assert np.all((p[1:, 2] > -np.pi) & (p[1:, 2] <= np.pi))
