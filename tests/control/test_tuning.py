import numpy as np
import pytest

from formationlab.control.leader_follower import LevelState, drive_command, zero_dynamics
from formationlab.control.tuning import OnlineTuner, TuningSpec
from formationlab.core.models import Bounds
from formationlab.core.paths import builtin_path
from formationlab.experiments.runner import run_scenario
from formationlab.optim.pso import PSOOptions
from formationlab.scenarios import load_scenario
from formationlab.sim.build import initial_poses
from formationlab.sim.offline import _replicate, tune_offline
from formationlab.sim.simulation import Simulation, simulate_formation

BOUNDS = Bounds(v_min=-1.0, v_max=2.5, omega_max=1.5)
OPTS = PSOOptions(n_particles=10, max_iter=10)


def _states(n, seed):
    """Random parent/follower pairs with line offsets (H = L = 1, R = +-1), some far, some close."""
    rng = np.random.default_rng(seed)
    parent = np.column_stack([rng.uniform(-5, 5, n), rng.uniform(-5, 5, n), rng.uniform(-np.pi, np.pi, n)])
    scale = rng.choice([0.3, 3.0, 12.0], n)[:, None]
    follower = parent + np.column_stack([rng.normal(size=(n, 2)) * scale, rng.uniform(-np.pi, np.pi, n)])
    u_i = np.column_stack([np.ones(n), rng.choice([0.0, 0.3, -0.3], n)])
    off = np.column_stack([np.ones(n), np.zeros(n), np.ones(n), rng.choice([-1.0, 1.0], n)])
    state = LevelState(
        parent[:, 0], parent[:, 1], np.cos(parent[:, 2]), np.sin(parent[:, 2]), u_i[:, 0], u_i[:, 1],
        follower[:, 0], follower[:, 1], np.cos(follower[:, 2]), np.sin(follower[:, 2]),
        (off[:, 0], off[:, 1], off[:, 2], off[:, 3]),
        np.angle(np.exp(1j * (follower[:, 2] - parent[:, 2]))),
    )  # fmt: skip
    return state, parent, follower, u_i, off


def _feasible(parent, u_i, follower, off, lam):
    cmd = drive_command(parent, u_i, follower, off, lam)
    _, _, margin = zero_dynamics(parent, u_i, follower, off, lam)
    return (margin > 0) & (cmd[..., 0] >= -1.0) & (cmd[..., 0] <= 2.5) & (np.abs(cmd[..., 1]) <= 1.5)


@pytest.mark.parametrize("mode", ["literal", "one-step"])
def test_tuner_never_picks_infeasible_lambda_when_a_feasible_one_exists(mode):
    state, parent, follower, u_i, off = _states(60, seed=1)
    tuner = OnlineTuner(mode, (0.1, 2.0), OPTS, BOUNDS, dt=0.05)
    choice = tuner.choose(state, np.random.default_rng(0))
    grid = np.stack(np.meshgrid(np.linspace(0.1, 2, 40), np.linspace(0.1, 2, 40)), axis=-1).reshape(-1, 2)
    checked = 0
    for k in range(60):
        any_feasible = _feasible(parent[k], u_i[k], follower[k], off[k], grid).any()
        chosen_ok = bool(_feasible(parent[k], u_i[k], follower[k], off[k], choice.lam[k]))
        assert choice.lam[k].min() >= 0.1
        assert choice.lam[k].max() <= 2.0
        if any_feasible and not choice.fallback[k]:
            assert chosen_ok, k
            checked += 1
        if choice.fallback[k]:
            assert not chosen_ok
    assert checked > 30  # most random states have a feasible lambda


def test_literal_fitness_is_the_zero_dynamics_margin():
    state, parent, follower, u_i, off = _states(8, seed=2)
    tuner = OnlineTuner("literal", (0.1, 2.0), OPTS, BOUNDS, dt=0.05)
    z = np.random.default_rng(3).uniform(0.1, 2.0, (8, 5, 2))
    fit, ok = tuner.evaluate(state, z)
    for k in range(8):
        _, _, margin = zero_dynamics(parent[k], u_i[k], follower[k], off[k], z[k])
        np.testing.assert_allclose(fit[k], margin, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(ok[k], _feasible(parent[k], u_i[k], follower[k], off[k], z[k]))


def test_batched_tuner_equals_per_follower_loop():
    state, *_ = _states(6, seed=4)
    tuner = OnlineTuner("one-step", (0.1, 2.0), OPTS, BOUNDS, dt=0.05)
    seeds = np.random.SeedSequence(5).spawn(6)
    batch = tuner.choose(state, [np.random.default_rng(s) for s in seeds])
    for k in range(6):
        one = LevelState(*(a[k : k + 1] for a in (state.xi, state.yi, state.ci, state.si, state.vi, state.wi,
                                                     state.xj, state.yj, state.cj, state.sj)),
                         tuple(o[k : k + 1] for o in state.off), state.e_theta[k : k + 1])  # fmt: skip
        single = tuner.choose(one, [np.random.default_rng(seeds[k])])
        np.testing.assert_array_equal(batch.lam[k], single.lam[0])
        assert batch.fitness[k] == single.fitness[0]


def test_replicated_formation_gives_each_particle_its_own_run():
    """Offline tuning simulates P copies that share one leader; each copy equals a separate fixed run."""
    sc = load_scenario("fig5.6")
    start = initial_poses(sc, np.random.default_rng(1))
    form = sc.formation
    big = _replicate(form, 3)
    assert big.n_robots == 1 + 3 * 4
    lams = np.array([[0.3, 0.6], [1.0, 1.0], [1.8, 0.4]])
    lam_big = np.vstack([[1.0, 1.0], np.repeat(lams, 4, axis=0)])
    path = builtin_path("5.2")
    start_big = np.vstack([start[:1], np.tile(start[1:], (3, 1))])
    rb = simulate_formation(big, path, start_big, dt=0.05, t_final=20.0, lam=lam_big, bounds=sc.bounds)
    for c in range(3):
        r = simulate_formation(form, path, start, dt=0.05, t_final=20.0, lam=lams[c], bounds=sc.bounds)
        np.testing.assert_allclose(rb.poses[:, 1 + 4 * c : 5 + 4 * c], r.poses[:, 1:], atol=1e-12)


def test_offline_tuning_picks_one_feasible_pair_in_the_box():
    # starts near the slots, so that some pairs keep every command inside the bounds (feasible)
    sc = load_scenario("fig5.6", overrides={"initial.mode": "slots", "initial.position_jitter": 0.5})
    start = initial_poses(sc, np.random.default_rng(2))
    spec = TuningSpec(mode="offline", box=(0.1, 2.0), options=PSOOptions(n_particles=6, max_iter=4))
    lam, info = tune_offline(
        sc.formation,
        sc.path,
        start,
        dt=0.05,
        t_final=25.0,
        bounds=sc.bounds,
        spec=spec,
        rng=np.random.default_rng(0),
    )
    assert lam.shape == (2,)
    assert np.all((lam >= 0.1) & (lam <= 2.0))
    assert info["feasible"]
    fixed = simulate_formation(sc.formation, sc.path, start, dt=0.05, t_final=25.0, lam=lam, bounds=sc.bounds)
    iae = np.abs(fixed["errors"][:-1, 1:]).sum() * 0.05
    assert info["fitness"] == pytest.approx(iae, rel=1e-9)
    slow = simulate_formation(
        sc.formation, sc.path, start, dt=0.05, t_final=25.0, lam=(0.1, 0.1), bounds=sc.bounds
    )
    assert iae < np.abs(slow["errors"][:-1, 1:]).sum() * 0.05  # better than the slowest corner of the box
    assert (fixed["margin"][:-1, 1:] > 0).all()  # feasible means (2.18) held at every step


def test_offline_tuning_falls_back_to_the_least_violating_pair():
    """fig5.5's far followers violate (2.18) in the sharp corner whatever lambda: no pair is feasible."""
    sc = load_scenario("fig5.5")
    start = initial_poses(sc, np.random.default_rng(2))
    spec = TuningSpec(mode="offline", box=(0.1, 2.0), options=PSOOptions(n_particles=4, max_iter=3))
    lam, info = tune_offline(
        sc.formation,
        sc.path,
        start,
        dt=0.05,
        t_final=60.0,
        bounds=sc.bounds,
        spec=spec,
        rng=np.random.default_rng(0),
    )
    assert not info["feasible"]
    assert np.all((lam >= 0.1) & (lam <= 2.0))


def test_tuned_run_records_lambda_and_is_deterministic():
    sc = load_scenario("fig5.6")
    a = Simulation(sc, 3, t_final=5.0).run()
    b = Simulation(sc, 3, t_final=5.0).run()
    np.testing.assert_array_equal(a["lam"], b["lam"])
    np.testing.assert_array_equal(a.poses, b.poses)
    assert a["lam"].shape == (100, 5, 2)
    assert np.isnan(a["lam"][:, 0]).all()
    assert np.all((a["lam"][:, 1:] >= 0.1) & (a["lam"][:, 1:] <= 2.0))
    assert np.ptp(a["lam"][:, 1:, 0]) > 0  # it is tuned, not constant
    assert a.meta["tuning"] == "one-step"


def test_tuned_rk4_holds_lambda_over_the_step():
    sc = load_scenario("fig5.6", overrides={"integrator": "rk4", "t_final": 2.0})
    r = Simulation(sc, 1).run()
    assert np.all(np.isfinite(r.poses))
    assert np.all((r["lam"][:, 1:] >= 0.1) & (r["lam"][:, 1:] <= 2.0))


@pytest.mark.slow
def test_literal_reading_settles_later_than_one_step():
    """Spec 7.4: with the literal fitness the settling time is set by lambda_min (about 45 s for a box
    [0.1, 2]); the one-step reading settles in 7-13 s to 0.1 m."""
    settle = {}
    for mode in ("literal", "one-step"):
        res, _ = run_scenario(
            load_scenario("fig5.3", overrides={"tuning.mode": mode, "tolerance": 0.1}), rng=5
        )
        err = res.position_error[:, 1:].max(axis=1)
        settle[mode] = res.t[np.flatnonzero(err >= 0.1)[-1] + 1]
    assert settle["one-step"] < 20.0
    assert settle["literal"] > 35.0
    assert settle["literal"] > 2 * settle["one-step"]


C52 = {
    "fig5.3": {"C5.2-1a", "C5.2-1b", "decay"},
    "fig5.4": {"C5.2-2a", "C5.2-2b", "C5.2-2c"},
    "fig5.5": {"C5.2-3a", "C5.2-3b"},
    "fig5.6": {"C5.2-4a", "C5.2-4b"},
    "fig5.7": {"C5.2-5a", "C5.2-5b", "C5.2-5c", "decay"},
}


@pytest.mark.slow
@pytest.mark.parametrize("seed", [4, 5])
@pytest.mark.parametrize("name", list(C52))
def test_claims_C52_pass(name, seed):
    _, summary = run_scenario(load_scenario(name), rng=seed)
    claims = {c["id"]: c for c in summary["claims"]}
    assert set(claims) == C52[name]
    failed = {k: (c["value"], c["threshold"]) for k, c in claims.items() if not c["passed"]}
    assert not failed
    assert summary["tuning"] == "one-step"


def test_fallback_is_the_least_violating_lambda():
    """Spec 7.2 step 8: with no feasible candidate the tuner takes the least-violating one, not the one of
    lowest fitness (for the literal reading that would be the most violating margin)."""
    state, *_ = _states(40, seed=7)
    tuner = OnlineTuner("literal", (0.1, 2.0), PSOOptions(n_particles=20, max_iter=15), BOUNDS, dt=0.05)
    choice = tuner.choose(state, np.random.default_rng(1))
    grid = np.stack(np.meshgrid(np.linspace(0.1, 2, 30), np.linspace(0.1, 2, 30)), axis=-1).reshape(1, -1, 2)
    checked = 0
    for k in np.flatnonzero(choice.fallback):
        one = LevelState(*(a[k : k + 1] for a in (state.xi, state.yi, state.ci, state.si, state.vi, state.wi,
                                                     state.xj, state.yj, state.cj, state.sj)),
                         tuple(o[k : k + 1] for o in state.off), state.e_theta[k : k + 1])  # fmt: skip
        base = tuner._base(one)
        _, _, viol_grid = tuner._evaluate(base, grid)
        if viol_grid.min() == 0:  # a feasible lambda exists but the swarm missed it: not this test's case
            continue
        _, _, viol_chosen = tuner._evaluate(base, choice.lam[k].reshape(1, 1, 2))
        # the least-violating particle the swarm saw: better than most candidates of the box
        assert viol_chosen[0, 0] <= np.quantile(viol_grid, 0.2), k
        checked += 1
    assert checked >= 2  # the far starts of _states leave some followers without any feasible lambda


@pytest.mark.parametrize(("mode", "top"), [("literal", 2.0), ("one-step", 2.0), ("one-step", 1e6)])
def test_fallback_ranks_the_zero_dynamics_condition_first(mode, top):
    """Any candidate with a positive (2.18) margin ranks before every candidate without one, whatever the
    bound excesses (a huge box makes them huge); and when the swarm saw such a candidate, its fallback
    keeps the margin positive."""
    state, parent, follower, u_i, off = _states(60, seed=11)
    tuner = OnlineTuner(mode, (0.1, top), PSOOptions(n_particles=20, max_iter=15), BOUNDS, dt=0.05)
    base = tuner._base(state)
    z = np.exp(np.random.default_rng(5).uniform(np.log(0.1), np.log(top), (60, 400, 2)))  # small and huge
    _, ok, violation = tuner._evaluate(base, z)
    margin = np.stack([zero_dynamics(parent[k], u_i[k], follower[k], off[k], z[k])[2] for k in range(60)])
    mixed = 0
    for k in range(60):
        keep, lose = violation[k][margin[k] > 0], violation[k][margin[k] <= 0]
        if keep.size and lose.size:
            assert keep.max() < lose.min(), k
            mixed += 1
        assert np.all(violation[k][ok[k]] == 0)
    assert mixed >= 5  # some states have candidates on both sides of the (2.18) boundary
    choice = tuner.choose(state, np.random.default_rng(2))
    kept = 0
    for k in np.flatnonzero(choice.fallback):
        has_positive = (margin[k] > 0).any()  # a stand-in for the swarm having seen one
        _, _, chosen_margin = zero_dynamics(parent[k], u_i[k], follower[k], off[k], choice.lam[k])
        if has_positive and (margin[k] > 0).mean() > 0.2:
            assert chosen_margin > 0, k
            kept += 1
    assert kept >= 1
