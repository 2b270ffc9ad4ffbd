import logging

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from formationlab.optim.pso import CLERC_KENNEDY, PSOOptions, minimize, second_moment_matrix, stability


def sphere(x):
    return (x**2).sum(axis=-1)


def rosenbrock(x):
    return (1 - x[..., 0]) ** 2 + 100 * (x[..., 1] - x[..., 0] ** 2) ** 2


def test_sphere_2d():
    r = minimize(sphere, [-5, -5], [5, 5], rng=0)
    assert r.success
    assert r.fun < 1e-4  # 20 particles, 50 iterations
    assert np.linalg.norm(r.x) < 1e-2
    assert r.nit == 50
    assert r.nfev == 50 * 20
    assert r.x.shape == (2,)


def test_sphere_30d():
    r = minimize(
        sphere, -5 * np.ones(30), 5 * np.ones(30), rng=1, options=PSOOptions(n_particles=40, max_iter=400)
    )
    assert r.fun < 1e-3  # from about 250 at a random start


def test_rosenbrock_2d():
    r = minimize(rosenbrock, [-2, -2], [2, 2], rng=2, options=PSOOptions(n_particles=30, max_iter=300))
    np.testing.assert_allclose(r.x, [1.0, 1.0], atol=1e-2)
    assert r.fun < 1e-4


def test_bounds_are_never_left():
    seen = []

    def cost(x):
        seen.append(x.copy())
        return -x.sum(axis=-1)  # pushes every particle against the upper bounds

    lo, hi = np.array([-1.0, 0.5]), np.array([2.0, 0.75])
    r = minimize(cost, lo, hi, rng=3, options=PSOOptions(max_iter=30))
    allx = np.concatenate(seen)
    assert np.all(allx >= lo)
    assert np.all(allx <= hi)
    np.testing.assert_allclose(r.x, hi)


def test_infeasible_particles_never_become_best():
    """The unconstrained optimum (0, 0) is infeasible; the best feasible point lies on x0 = 1."""

    def feasible(x):
        return x[..., 0] >= 1.0

    history = []
    r = minimize(
        sphere,
        [-3, -3],
        [3, 3],
        rng=4,
        feasible=feasible,
        options=PSOOptions(max_iter=200),
        callback=lambda it, g, f: history.append(g.copy()),
    )
    assert r.success
    assert r.x[0] >= 1.0
    assert 1.0 <= r.fun < 1.01  # the optimum sits on the boundary, which re-drawn particles approach slowly
    for g in history:
        assert g[0, 0] >= 1.0


def test_no_feasible_point_gives_reported_fallback():
    r = minimize(sphere, [-1, -1], [1, 1], rng=5, feasible=lambda x: np.zeros(x.shape[:-1], dtype=bool))
    assert not r.success
    assert r.fallback
    assert "fallback" in r.message
    assert np.isfinite(r.fun)  # the lowest-cost point evaluated, feasible or not


def _batched_problem(b):
    rng = np.random.default_rng(10)
    centres = rng.uniform(-2, 2, size=(b, 3))
    lo = np.full((b, 3), -4.0)
    hi = np.full((b, 3), 4.0)

    def cost(x):
        return ((x - centres[:, None]) ** 2).sum(axis=-1)

    return centres, lo, hi, cost


def test_batch_equals_separate_calls_with_the_same_streams():
    b = 4
    centres, lo, hi, cost = _batched_problem(b)
    opts = PSOOptions(n_particles=12, max_iter=80)
    streams = np.random.default_rng(99).spawn(b)
    batch = minimize(
        cost, lo, hi, options=opts, rng=[np.random.default_rng(s.bit_generator.seed_seq) for s in streams]
    )
    for k in range(b):
        single = minimize(
            lambda x, k=k: ((x - centres[k]) ** 2).sum(axis=-1),
            lo[k],
            hi[k],
            options=opts,
            rng=np.random.default_rng(streams[k].bit_generator.seed_seq),
        )
        np.testing.assert_array_equal(batch.x[k], single.x)
        assert batch.fun[k] == single.fun
    assert batch.x.shape == (b, 3)
    np.testing.assert_allclose(batch.x, centres, atol=0.05)


def test_same_seed_same_result():
    _, lo, hi, cost = _batched_problem(3)
    a = minimize(cost, lo, hi, rng=7)
    b = minimize(cost, lo, hi, rng=7)
    c = minimize(cost, lo, hi, rng=8)
    np.testing.assert_array_equal(a.x, b.x)
    assert not np.array_equal(a.x, c.x)


def test_warm_start_and_callback_stop():
    calls = []
    r = minimize(
        sphere,
        [-5, -5],
        [5, 5],
        rng=0,
        init=[[0.0, 0.0]],
        callback=lambda it, g, f: calls.append(it) or f[0] < 1e-12,
    )
    assert r.fun == 0.0  # the seed particle is the optimum
    assert r.nit == 1
    assert calls == [0]
    assert r.message == "stopped by callback"


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (([0, 0], [1]), "lower and upper"),
        (([1, 0], [0, 1]), "upper bound"),
        (([0, -np.inf], [1, 1]), "finite"),
        ((np.zeros((2, 2, 2)), np.ones((2, 2, 2))), "lower and upper"),
    ],
)
def test_bad_bounds(args, match):
    with pytest.raises(ValueError, match=match):
        minimize(sphere, *args, rng=0)


def test_bad_cost_shape():
    with pytest.raises(ValueError, match="cost returned shape"):
        minimize(lambda x: x, [0, 0], [1, 1], rng=0)


def test_bad_options():
    with pytest.raises(ValueError, match="n_particles"):
        PSOOptions(n_particles=0)
    _, lo, hi, cost = _batched_problem(2)
    with pytest.raises(ValueError, match="one Generator per swarm"):
        minimize(cost, lo, hi, rng=[np.random.default_rng(0)])


def test_unstable_settings_are_flagged_and_logged(caplog):
    with caplog.at_level(logging.WARNING, logger="formationlab.optim.pso"):
        r = minimize(sphere, [-1, -1], [1, 1], rng=0, options=PSOOptions(w=0.7298, c1_max=2.0, c2_max=2.0))
    assert not r.stable
    assert "not stable" in caplog.text
    assert minimize(sphere, [-1, -1], [1, 1], rng=0).stable


# --- convergence analysis (theory §6.2, §6.3) -------------------------------------------------------------


def test_constriction_point_is_stable_in_both_senses():
    v = stability(*CLERC_KENNEDY)
    assert v.order1_stable
    assert v.order2_stable
    assert v.order1_radius == pytest.approx(0.854, abs=1e-3)
    assert v.order2_radius == pytest.approx(0.944, abs=1e-3)
    assert v.order2_bound == pytest.approx(1.6736, abs=5e-4)  # spec: 1.6736 at w = chi = 0.72984


@pytest.mark.parametrize(("w", "rho2"), [(0.4, 0.981), (0.7298, 1.147), (0.9, 1.294)])
def test_chapter_c_max_2_values(w, rho2):
    """Spec 6.3: with c_max = 2 mean-square stability needs 1/3 < w < 1/2."""
    v = stability(w, 2.0, 2.0)
    assert v.order2_radius == pytest.approx(rho2, abs=1e-3)
    assert v.order2_stable == (1 / 3 < w < 1 / 2)
    assert v.order1_stable


def test_E9_negative_inertia_with_c_2_is_unstable():
    v = stability(-0.2, 2.0, 2.0)
    assert not v.order1_stable
    assert v.order1_radius == pytest.approx(1.348, abs=1e-3)
    assert stability(0.0, 2.0, 2.0).order1_radius == pytest.approx(1.0)  # marginal at w = 0


@given(w=st.floats(-1.4, 1.4), c=st.floats(-0.9, 5.9))
def test_order1_verdict_matches_eigenvalues(w, c):
    v = stability(w, c, c)
    A = np.array([[1 - c, -w], [c, w]])
    rho = np.abs(np.linalg.eigvals(A)).max()
    if abs(rho - 1) > 1e-6:  # away from the boundary the Jury conditions and the roots agree
        assert v.order1_stable == (rho < 1)
    np.testing.assert_allclose(
        np.sort_complex(v.eigenvalues), np.sort_complex(np.roots([1, -(1 + w - c), w])), atol=1e-9
    )


@given(w=st.floats(-0.99, 0.99), c=st.floats(0.01, 4.0))
def test_order2_bound_matches_moment_matrix(w, c):
    """Poli's bound c < 12 (1 - w^2) / (7 - 5 w) is the boundary rho(M) = 1 for c1_max = c2_max = c."""
    v = stability(w, c, c)
    rho = np.abs(np.linalg.eigvals(second_moment_matrix(w, c, c))).max()
    assert v.order2_radius == pytest.approx(rho)
    bound = 12 * (1 - w**2) / (7 - 5 * w)
    if abs(c - bound) > 1e-6 and abs(rho - 1) > 1e-6:
        assert v.order2_stable == (c < bound)


def test_moment_matrix_matches_monte_carlo():
    """Second moment of x under stagnation (g = p = 0): the recursion M and a simulation agree."""
    w, c = 0.6, 1.7
    rng = np.random.default_rng(0)
    n = 200_000
    x_prev = np.ones(n)
    x = np.ones(n)
    M = second_moment_matrix(w, c, c)
    m = np.array([1.0, 1.0, 1.0])
    for _ in range(6):
        phi = rng.uniform(0, c, n) + rng.uniform(0, c, n)
        x, x_prev = (1 + w - phi) * x - w * x_prev, x
        m = M @ m
    assert np.mean(x**2) == pytest.approx(m[0], rel=0.05)


# --- boundary rules ------------------------------------------------------------------------------------


def _positions(rule, rng=5, lo=(-1.0, 0.5), hi=(2.0, 0.75)):
    seen = []

    def cost(x):
        seen.append(x.copy())
        return -x.sum(axis=-1)  # drives every particle against the upper bounds

    r = minimize(cost, lo, hi, rng=rng, options=PSOOptions(max_iter=30, boundary=rule))
    return r, np.concatenate(seen)


@pytest.mark.parametrize("rule", ["clip", "reflect", "random", "periodic"])
def test_every_boundary_rule_keeps_particles_in_the_box(rule):
    r, allx = _positions(rule)
    assert np.all(allx >= [-1.0, 0.5])
    assert np.all(allx <= [2.0, 0.75])
    assert r.fun <= -2.6  # the corner (2, 0.75) gives -2.75


def test_only_clip_parks_particles_on_the_bound():
    """Pushed outward, clipping leaves many particles exactly on the bound; the other rules do not."""
    on_bound = {}
    for rule in ("clip", "reflect", "random", "periodic"):
        _, allx = _positions(rule)
        on_bound[rule] = float(np.mean(allx[:, 0] == 2.0))
    assert on_bound["clip"] > 0.3
    for rule in ("reflect", "random", "periodic"):
        assert on_bound[rule] < 0.05, (rule, on_bound)


def test_boundary_argument_overrides_the_options_and_clip_is_the_default():
    opt = PSOOptions(max_iter=40)
    assert opt.boundary == "clip"
    base = minimize(sphere, [-5, -5], [5, 5], rng=8, options=opt)
    same = minimize(sphere, [-5, -5], [5, 5], rng=8, options=opt, boundary="clip")
    other = minimize(sphere, [-5, -5], [5, 5], rng=8, options=PSOOptions(max_iter=40, boundary="periodic"))
    again = minimize(sphere, [-5, -5], [5, 5], rng=8, options=opt, boundary="periodic")
    np.testing.assert_array_equal(base.x, same.x)
    np.testing.assert_array_equal(other.x, again.x)
    assert not np.array_equal(base.x, other.x)


def test_unknown_boundary_rule_raises():
    with pytest.raises(ValueError, match="boundary = 'wrap'"):
        PSOOptions(boundary="wrap")
    with pytest.raises(ValueError, match="allowed clip, reflect, random, periodic"):
        minimize(sphere, [-1], [1], boundary="bounce")


def test_periodic_wraps_and_reflect_mirrors():
    from formationlab.optim.pso import _bounded

    lo, hi = np.zeros((1, 1, 3)), np.full((1, 1, 3), 2.0)
    width, flat = hi - lo, np.zeros((1, 1, 3), dtype=bool)
    y = np.array([[[2.5, -0.5, 5.5]]])
    np.testing.assert_allclose(
        _bounded("periodic", y, np.ones_like(y), lo, hi, width, flat, None), [[[0.5, 1.5, 1.5]]]
    )
    vel = np.ones_like(y)
    np.testing.assert_allclose(_bounded("reflect", y, vel, lo, hi, width, flat, None), [[[1.5, 0.5, 1.5]]])
    np.testing.assert_array_equal(vel, -1.0)
    u = np.full_like(y, 0.25)
    np.testing.assert_allclose(_bounded("random", y, vel, lo, hi, width, flat, u), [[[0.5, 0.5, 0.5]]])
    np.testing.assert_allclose(_bounded("clip", y, vel, lo, hi, width, flat, None), [[[2.0, 0.0, 2.0]]])


@pytest.mark.parametrize("rule", ["reflect", "random", "periodic"])
def test_zero_width_dimension_stays_on_its_bound(rule):
    r = minimize(sphere, [-3.0, 1.0], [3.0, 1.0], rng=2, options=PSOOptions(max_iter=30, boundary=rule))
    assert r.x[1] == 1.0
    assert np.isfinite(r.fun)


@pytest.mark.parametrize("rule", ["reflect", "random", "periodic"])
def test_batch_with_one_generator_per_swarm_equals_separate_calls(rule):
    opt = PSOOptions(max_iter=25, boundary=rule)
    lo, hi = np.array([[-5.0, -5.0], [-1.0, -2.0]]), np.array([[5.0, 5.0], [3.0, 2.0]])
    batch = minimize(sphere, lo, hi, options=opt, rng=[np.random.default_rng(s) for s in (1, 2)])
    for k, s in enumerate((1, 2)):
        alone = minimize(sphere, lo[k], hi[k], options=opt, rng=np.random.default_rng(s))
        np.testing.assert_array_equal(batch.x[k], alone.x)
