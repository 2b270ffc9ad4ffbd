"""The compiled PSO engine, the unclamped velocity and the batch against separate runs."""

import sys
from dataclasses import replace

import numpy as np
import pytest

from formationlab.optim import pso
from formationlab.optim.pso import BOUNDARIES, PSOOptions, minimize

# one worker compiles numba's kernels once (cold, about a minute each), not every worker at once
pytestmark = pytest.mark.xdist_group("numba")

RULES = list(BOUNDARIES)


def rastrigin(x):
    return 10.0 * x.shape[-1] + (x**2 - 10.0 * np.cos(2.0 * np.pi * x)).sum(axis=-1)


def _box(n_swarms):
    # the last dimension is flat (zero width); the one before it is asymmetric
    lo = np.array([-5.12, -5.12, -5.12, -1.0, 1.0])
    hi = np.array([5.12, 5.12, 5.12, 7.0, 1.0])
    if n_swarms == 1:
        return lo, hi
    return np.tile(lo, (n_swarms, 1)), np.tile(hi, (n_swarms, 1))


def _run(engine, rule, v_clamp, n_swarms, case, rng=7, max_iter=40):
    """Every position evaluated and the result, for one setting."""
    seen = []

    def cost(x):
        seen.append(x.copy())
        if case == "flat":  # ties between different points: the first best must stay
            return np.floor(x[..., 0]) + np.floor(x[..., 1])
        if case == "inf":  # no usable cost at first: the swarm waits without re-drawing
            return np.where(x[..., 0] > 4.5, rastrigin(x), np.inf)
        return rastrigin(x)

    kwargs = {}
    if case == "feasible":  # rare enough that some swarms start with no feasible particle and wait
        kwargs["feasible"] = lambda x: x[..., 0] > 4.5
        kwargs["violation"] = lambda x: np.maximum(4.5 - x[..., 0], 0.0)
    elif case == "callback":
        kwargs["callback"] = lambda it, g, f: it == max_iter - 5
    opt = PSOOptions(n_particles=8, max_iter=max_iter, boundary=rule, v_clamp=v_clamp, engine=engine)
    if case == "feasible":
        opt = replace(opt, max_reinit=0)
    lo, hi = _box(n_swarms)
    res = minimize(cost, lo, hi, options=opt, rng=rng, **kwargs)
    return res, np.array(seen)


def _assert_same(a, b):
    (ra, sa), (rb, sb) = a, b
    assert sa.shape == sb.shape
    np.testing.assert_array_equal(sa, sb)
    np.testing.assert_array_equal(ra.x, rb.x)
    np.testing.assert_array_equal(ra.fun, rb.fun)
    np.testing.assert_array_equal(ra.success, rb.success)
    assert (ra.nit, ra.message) == (rb.nit, rb.message)


@pytest.mark.parametrize("rule", RULES)
@pytest.mark.parametrize("v_clamp", [0.5, np.inf])
@pytest.mark.parametrize("case", ["plain", "feasible", "callback", "flat", "inf"])
def test_numba_engine_equals_numpy_bit_for_bit(rule, v_clamp, case):
    pytest.importorskip("numba")
    for n_swarms in (1, 3):
        _assert_same(
            _run("numpy", rule, v_clamp, n_swarms, case), _run("numba", rule, v_clamp, n_swarms, case)
        )


def test_the_feasible_case_makes_swarms_wait_and_redraw():
    """The parity case above must reach the paths it is meant to check: some swarm has no feasible point at
    first (it waits), and infeasible particles are re-drawn later on."""
    waits, infeasible = [], []

    def callback(it, g, f):
        waits.append(int(np.isinf(f).sum()))

    def cost(x):
        infeasible.append(int((x[..., 0] <= 4.5).sum()))
        return rastrigin(x)

    lo, hi = _box(3)
    opt = PSOOptions(n_particles=8, max_iter=40, max_reinit=0)
    minimize(cost, lo, hi, options=opt, rng=7, feasible=lambda x: x[..., 0] > 4.5, callback=callback)
    assert waits[0] > 0
    assert waits[-1] == 0
    assert min(infeasible[-10:]) > 0


@pytest.mark.parametrize("rule", RULES)
def test_loop_form_of_the_engine_equals_numpy_without_numba(rule, monkeypatch):
    """The kernels as plain Python (what numba compiles) give the numpy engine's particles, numba or not."""
    monkeypatch.setattr(pso, "_compiled_kernels", [(pso._best_kernel, pso._move_kernel)])
    for case in ("plain", "feasible"):
        loops = _run("numba", rule, np.inf, 2, case, max_iter=12)
        _assert_same(_run("numpy", rule, np.inf, 2, case, max_iter=12), loops)


def test_auto_engine_falls_back_to_numpy_and_numba_engine_says_what_is_missing(monkeypatch):
    monkeypatch.setattr(pso, "numba_available", lambda: False)
    monkeypatch.setattr(pso, "_compiled_kernels", [])
    monkeypatch.setitem(sys.modules, "numba", None)  # import numba now fails
    _assert_same(_run("numpy", "reflect", 0.5, 2, "plain"), _run("auto", "reflect", 0.5, 2, "plain"))
    with pytest.raises(ValueError, match=r"engine = 'numba' needs numba: pip install 'formationlab\[fast\]'"):
        _run("numba", "clip", 0.5, 1, "plain")


def test_unknown_engine_raises():
    with pytest.raises(ValueError, match="engine = 'cuda': allowed numpy, numba, auto"):
        PSOOptions(engine="cuda")


def _largest_step(rule, v_clamp, engine="numpy"):
    _, seen = _run(engine, rule, v_clamp, 1, "plain", max_iter=30)
    return float(np.abs(np.diff(seen[:, :, 0], axis=0)).max()), seen


@pytest.mark.parametrize("rule", ["clip", "reflect"])
def test_infinite_v_clamp_lets_particles_move_further_than_the_clamp(rule):
    """With the clamp at 0.1 of the box no step in a dimension exceeds 0.1 * width (clip and reflect never
    lengthen a step); without a clamp some step does."""
    width = 10.24
    clamped, _ = _largest_step(rule, 0.1)
    free, seen = _largest_step(rule, np.inf)
    assert clamped <= 0.1 * width + 1e-12
    assert free > 0.1 * width
    assert np.isfinite(seen).all()


@pytest.mark.parametrize("rule", RULES)
@pytest.mark.parametrize("engine", ["numpy", "numba"])
def test_without_clamp_particles_stay_in_the_box_and_the_flat_dimension_on_its_bound(rule, engine):
    if engine == "numba":
        pytest.importorskip("numba")
    res, seen = _run(engine, rule, np.inf, 2, "plain")
    lo, hi = _box(1)
    assert np.all(seen >= lo)
    assert np.all(seen <= hi)
    assert np.all(seen[..., -1] == 1.0)  # never NaN from inf * 0
    assert np.isfinite(res.fun).all()


@pytest.mark.parametrize("engine", ["numpy", "numba"])
@pytest.mark.parametrize("rule", ["periodic", "clip"])
def test_batch_equals_separate_calls_with_the_same_generators(rule, engine):
    if engine == "numba":
        pytest.importorskip("numba")
    lo, hi = _box(3)
    opt = PSOOptions(n_particles=8, max_iter=30, boundary=rule, v_clamp=np.inf, engine=engine)
    seeds = (11, 12, 13)
    batch = minimize(rastrigin, lo, hi, options=opt, rng=[np.random.default_rng(s) for s in seeds])
    for k, s in enumerate(seeds):
        alone = minimize(rastrigin, lo[k], hi[k], options=opt, rng=np.random.default_rng(s))
        np.testing.assert_array_equal(batch.x[k], alone.x)
        assert batch.fun[k] == alone.fun


def test_periodic_kernel_wraps_far_outside_the_box():
    """A particle several widths outside lands where np.mod puts it (the kernel skips the mod only inside)."""
    x = np.zeros((1, 1, 3))
    vel = np.array([[[25.5, -0.5, -7.25]]]) / 0.5  # after w = 0.5 and no pulls: 25.5, -0.5, -7.25
    r = np.zeros((1, 2, 1, 3))
    lo, hi = np.zeros((1, 3)), np.full((1, 3), 2.0)
    for rule, want in ((3, [1.5, 1.5, 0.75]), (1, [1.5, 0.5, 0.75])):
        xx, vv = x.copy(), vel.copy()
        pso._move_kernel(
            xx, vv, xx.copy(), np.zeros(1, np.intp), np.zeros(1), r, np.ones((1, 1), bool), lo, hi,
            (0.5, 1.0, 1.0, 0.5), (rule, 2, False, False, True),
        )  # fmt: skip
        np.testing.assert_allclose(xx[0, 0], want)
        if rule == 1:  # reflect reverses the velocity of every component that left the box
            np.testing.assert_array_equal(vv[0, 0], [-25.5, 0.5, 7.25])


def _first_step(v_init, rng=3):
    """Every evaluated position with no pulls (c = 0), inertia 0.5 and no clamp: x1 - x0 = 0.5 v0."""
    seen = []

    def cost(x):
        seen.append(x.copy())
        return rastrigin(x)

    opt = PSOOptions(n_particles=50, max_iter=2, w=0.5, c1_max=0.0, c2_max=0.0, v_clamp=np.inf, v_init=v_init)
    lo, hi = _box(1)
    minimize(cost, lo, hi, options=opt, rng=rng)  # a clipped step only gets shorter
    return np.array(seen)


def test_v_init_draws_initial_velocities_within_its_fraction_of_the_box():
    at_rest = _first_step(0.0)
    moving = _first_step(0.1)
    np.testing.assert_array_equal(at_rest[0], moving[0])  # the start positions come first, unchanged
    np.testing.assert_array_equal(at_rest[1], at_rest[0])  # at rest and no pulls: nobody moves
    step = (moving[1] - moving[0]) / 0.5
    width = np.array([10.24, 10.24, 10.24, 8.0, 0.0])
    assert np.all(np.abs(step) <= 0.1 * width + 1e-9)
    assert np.all(np.abs(step[:, :4]).max(axis=0) > 0.08 * width[:4])  # the whole range is used
    assert (step[:, :4] < 0).any()
    assert (step[:, :4] > 0).any()
    assert np.all(step[:, 4] == 0.0)  # the flat dimension


def test_v_init_batch_equals_separate_calls_and_bad_values_raise():
    lo, hi = _box(2)
    opt = PSOOptions(n_particles=8, max_iter=20, v_init=0.2, boundary="reflect")
    batch = minimize(rastrigin, lo, hi, options=opt, rng=[np.random.default_rng(s) for s in (4, 5)])
    for k, s in enumerate((4, 5)):
        alone = minimize(rastrigin, lo[k], hi[k], options=opt, rng=np.random.default_rng(s))
        np.testing.assert_array_equal(batch.x[k], alone.x)
    for bad in (-0.1, np.nan, np.inf):
        with pytest.raises(ValueError, match=r"v_init = .* must be within \[0, 1e6\]"):
            PSOOptions(v_init=bad)
