"""The compiled step (control/swarm/fused.py) against the stage-by-stage step, and the fast fitness.

The compiled step must give the same commands, records, events, slot assignment and random stream as the
stage-by-stage numba step (whose PSO is the numpy backend's, value for value) on crowds built to freeze,
dead-lock, starve, swap slots and meet obstacles and the site border.
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys

import numpy as np
import pytest

from formationlab.control.safety.freeze import SafetyParams
from formationlab.control.safety.guard import Guard, GuardSettings
from formationlab.control.swarm import fused as _fused
from formationlab.control.swarm import kernel as _swarm_kernel
from formationlab.control.swarm.controller import MovingFormation, SwarmController, SwarmParams
from formationlab.control.swarm.fitness import (
    FAST_HALF_TURN,
    cost_function,
    scalar_cost,
    scalar_cost_fast,
    step_terms,
)
from formationlab.core.models import unicycle_step
from formationlab.core.shapes import Circle, Polygon

# one worker compiles numba's kernels once (cold, about a minute each), not every worker at once
pytestmark = pytest.mark.xdist_group("numba")

needs_numba = pytest.mark.skipif(
    not _swarm_kernel.available(), reason="numba (the 'fast' extra) is not installed"
)


def _crowd(m: int, seed: int, spread: float) -> tuple[np.ndarray, np.ndarray]:
    """Start poses (m, 3) packed ``spread`` m apart on a jittered lattice, and slots across them."""
    draw = np.random.default_rng(seed)
    k = int(np.ceil(np.sqrt(m)))
    grid = np.stack(np.meshgrid(np.arange(k), np.arange(k)), axis=-1).reshape(-1, 2)[:m] * spread
    poses = np.column_stack([grid + draw.uniform(-0.2, 0.2, (m, 2)) * spread, draw.uniform(-np.pi, np.pi, m)])
    slots = poses[draw.permutation(m), :2] + draw.uniform(-1.0, 1.0, (m, 2)) * spread
    return poses, slots


def _pair(
    params: SwarmParams,
    slots: np.ndarray,
    poses: np.ndarray,
    seed: int,
    guard: Guard | None = None,
    form: MovingFormation | None = None,
):
    out = []
    for compiled in (True, False):
        form = form or MovingFormation(slots=slots, speeds=np.full(len(slots), 0.3))
        ctrl = SwarmController(
            params,
            form,
            "hungarian",
            np.random.default_rng(seed),
            guard=guard,
            compiled_step=compiled,
            footprints=np.column_stack([np.linspace(2.0, 3.5, len(slots)), np.full(len(slots), 1.5)]),
        )
        ctrl.reset(poses)
        out.append(ctrl)
    assert out[0]._fused is not None
    assert out[1]._fused is None
    return out


def _run_both(params, slots, poses, seed, steps, guard=None, form=None):
    """Drive both controllers ``steps`` steps from ``poses``; assert equality at every step."""
    fused, staged = _pair(params, slots, poses, seed, guard, form)
    p = poses.copy()
    counts = {"freeze": 0, "deadlock": 0, "starvation": 0, "swap": 0, "guard": 0, "release_end": 0}
    for k in range(steps):
        t = k * params.dt
        cmd_a, rec_a = fused.step(t, p)
        cmd_b, rec_b = staged.step(t, p)
        np.testing.assert_array_equal(cmd_a, cmd_b)
        np.testing.assert_array_equal(rec_a.nominal, rec_b.nominal)
        np.testing.assert_array_equal(rec_a.frozen, rec_b.frozen)
        np.testing.assert_array_equal(rec_a.released, rec_b.released)
        np.testing.assert_array_equal(rec_a.guarded, rec_b.guarded)
        np.testing.assert_array_equal(rec_a.slots, rec_b.slots)
        assert rec_a.events == rec_b.events
        np.testing.assert_array_equal(fused.slot_of, staged.slot_of)
        for ev in rec_a.events:
            if ev.kind in counts:
                counts[ev.kind] += 1
        p = unicycle_step(p, cmd_a, params.dt)
    assert fused.rng.random() == staged.rng.random()  # the same numbers were drawn
    assert fused.guard.interventions == staged.guard.interventions
    return counts


SETTINGS = [
    # (robots, spread [m], steering, extensions)
    (7, 6.0, "turn-rate", {}),
    (12, 5.0, "turn-rate", {"cycles": True, "starvation_steps": 3, "min_release_steps": 2}),
    (20, 5.0, "bicycle", {"starvation_steps": 4}),
    (30, 6.0, "turn-rate", {"swap_steps": 2, "cycles": True}),
    (60, 5.0, "turn-rate", {"swap_steps": 3, "starvation_steps": 5}),  # a grid neighbour list from 48 on
    (_fused.PARALLEL_FROM + 40, 6.0, "turn-rate", {"cycles": True, "swap_steps": 2}),  # threads may run
]


@needs_numba
@pytest.mark.parametrize(("m", "spread", "steering", "ext"), SETTINGS)
def test_compiled_step_equals_the_staged_step(m, spread, steering, ext):
    params = SwarmParams(
        steering=steering,
        gamma_max=0.5 if steering == "bicycle" else 0.4,
        angle_weight=3.0 / np.tan(0.5) if steering == "bicycle" else 1.0,
        particles=12,
        iterations=5,
        backend="numba",
        safety=SafetyParams(vehicle_length=3.0, close_range=4.0 if m == 12 else 0.0),
        **ext,
    )
    total = {"freeze": 0, "deadlock": 0, "starvation": 0, "swap": 0, "guard": 0, "release_end": 0}
    for seed in range(2):
        poses, slots = _crowd(m, 40 + seed, spread)
        counts = _run_both(params, slots, poses, seed, steps=12)
        total = {k: total[k] + counts[k] for k in total}
    # the crowds exercise what they are built for (else the equality above would prove little)
    assert total["freeze"] > 0
    if ext.get("starvation_steps"):
        assert total["starvation"] > 0
    if ext.get("swap_steps"):
        assert total["swap"] > 0


@needs_numba
def test_compiled_step_equals_the_staged_step_near_obstacles_and_the_border():
    # a small freeze radius (s_safe 0.8), slots beyond a wall and a tight site: the guard must act
    prm = SwarmParams(
        particles=10, iterations=4, backend="numba", safety=SafetyParams(vehicle_length=3.0, s_safe=0.8)
    )
    poses, slots = _crowd(16, 1, 5.0)
    wall = Polygon(((20.0, -2.0), (22.0, -2.0), (22.0, 30.0), (20.0, 30.0)))
    guard = Guard(prm.dt, GuardSettings(obstacles=(Circle(-6.0, 8.0, 2.0), wall), site=26.0))
    counts = _run_both(prm, slots + np.array([30.0, 0.0]), poses, 3, steps=30, guard=guard)
    assert counts["guard"] > 0  # the guard acted, so the staged guard ran behind the compiled step
    assert counts["deadlock"] > 0


@needs_numba
@pytest.mark.parametrize("math", ["exact", "fast"])
def test_compiled_step_equals_the_staged_step_when_aiming_at_the_intercept(math):
    # slots at different speeds that change pattern (and speed: the mean) half-way through the steps
    prm = SwarmParams(particles=12, iterations=5, backend="numba", aim="intercept", math=math, swap_steps=2)
    poses, slots = _crowd(14, 5, 5.0)
    form = MovingFormation(
        slots=slots + np.array([25.0, 0.0]),
        speeds=np.linspace(0.3, 1.2, 14),
        change_time=10 * prm.dt,
        new_slots=slots[::-1] - slots.mean(axis=0),
    )
    counts = _run_both(prm, slots, poses, 4, steps=20, form=form)
    assert counts["freeze"] > 0
    # the aim changes the commands (else the equality above could not tell the two aims apart)
    behind, intercept = (
        _pair(dataclasses.replace(prm, aim=aim), slots, poses, 4, form=form)[0]
        for aim in ("behind", "intercept")
    )
    assert not np.array_equal(behind.step(0.0, poses)[0], intercept.step(0.0, poses)[0])


@needs_numba
@pytest.mark.parametrize(("gamma_max", "dt"), [(0.4, 0.25), (6.0, 1.0)])
def test_the_fast_math_is_the_same_in_both_backends(gamma_max, dt):
    """Value for value. With 6 rad/s over 1 s most candidates turn too far for the half-turn series (up
    to 3 rad, where it is off by 1e-2), and the compiled step recomputes them with sin and cos; without
    that the two backends choose other commands."""
    params = SwarmParams(particles=15, iterations=6, math="fast", gamma_max=gamma_max, dt=dt)
    assert (gamma_max * dt / 2 >= FAST_HALF_TURN) == (gamma_max > 1.0)
    poses, slots = _crowd(9, 11, 7.0)
    for backend in ("numba", "numpy"):
        assert dataclasses.replace(params, backend=backend).math == "fast"
    runs = []
    for backend in ("numba", "numpy"):
        form = MovingFormation(slots=slots, speeds=np.full(9, 0.3))
        ctrl = SwarmController(
            dataclasses.replace(params, backend=backend), form, "hungarian", np.random.default_rng(2)
        )
        ctrl.reset(poses)
        p, cmds = poses.copy(), []
        for k in range(10):
            cmd, _ = ctrl.step(k * params.dt, p)
            cmds.append(cmd)
            p = unicycle_step(p, cmd, params.dt)
        runs.append(np.array(cmds))
    np.testing.assert_array_equal(runs[0], runs[1])


def _candidates(seed: int, m: int = 50, n_p: int = 40) -> tuple[np.ndarray, np.ndarray]:
    draw = np.random.default_rng(seed)
    poses = np.column_stack([draw.uniform(-50, 50, (m, 2)), draw.uniform(-np.pi, np.pi, m)])
    target = draw.uniform(-50, 50, (m, 2))
    terms = step_terms(poses, target, np.hypot(*(target - poses[:, :2]).T), 0.85, 0.05)
    u = np.stack([draw.uniform(0, 2, (m, n_p)), draw.uniform(-0.4, 0.4, (m, n_p))], axis=-1)
    return terms, u


#: The stated tolerance of the fast fitness against the exact one: relative to the cost, plus an
#: absolute term for costs near 0 (docs/swarm-control.md §7).
FAST_RTOL, FAST_ATOL = 1e-13, 1e-13


@pytest.mark.parametrize("bicycle", [False, True])
def test_fast_fitness_agrees_with_the_exact_one_within_the_stated_tolerance(bicycle):
    for seed in range(4):
        terms, u = _candidates(seed)
        exact = cost_function(terms, u.shape[1], 0.25, 3.0, 1.3, bicycle)(u)
        fast = cost_function(terms, u.shape[1], 0.25, 3.0, 1.3, bicycle, fast=True)(u)
        np.testing.assert_allclose(fast, exact, rtol=FAST_RTOL, atol=FAST_ATOL)
        # the scalar forms, which the kernels compile, are the batched forms value for value
        b, q = seed, 2 * seed + 1
        args = (*u[b, q], *terms[:2, b])
        assert scalar_cost(*args, *terms[2:, b], 0.25, 3.0, 1.3, bicycle) == exact[b, q]
        c0, s0 = np.cos(terms[2, b]), np.sin(terms[2, b])
        assert scalar_cost_fast(*args, c0, s0, *terms[3:, b], 0.25, 3.0, 1.3, bicycle, False) == fast[b, q]


def test_the_tolerance_check_would_catch_a_wrong_fast_fitness():
    terms, u = _candidates(0)
    exact = cost_function(terms, u.shape[1], 0.25, 3.0, 1.0, False)(u)
    broken = terms.copy()
    broken[6] *= 1.001  # a slightly different lateral offset of the pseudo target (4.4)
    fast = cost_function(broken, u.shape[1], 0.25, 3.0, 1.0, False, fast=True)(u)
    assert not np.allclose(fast, exact, rtol=FAST_RTOL, atol=FAST_ATOL)


@needs_numba
def test_small_groups_keep_no_step_timings():
    # below PARALLEL_FROM there is nothing to choose: no timing, and no list that grows with the run
    prm = SwarmParams(particles=6, iterations=3, backend="numba")
    poses, slots = _crowd(7, 2, 8.0)
    fused, _ = _pair(prm, slots, poses, 0)
    for k in range(30):
        fused.step(k * prm.dt, poses)
    assert fused._fused is not None
    assert fused._fused.choice._times == {}


@needs_numba
def test_a_one_thread_numba_pool_is_respected():
    # NUMBA_NUM_THREADS=1 on a machine of several cores: the thread choice must never ask numba for more
    # threads than its pool has (numba raises ValueError then); it did before usable_cores() took the pool
    # into account. A subprocess, since the pool size is fixed when numba starts.
    code = (
        "import numpy as np\n"
        "from formationlab.control.swarm import fused\n"
        "from formationlab.control.swarm.controller import MovingFormation, SwarmController, SwarmParams\n"
        "m = 2 * fused.PARALLEL_FROM\n"
        "g = np.stack(np.meshgrid(np.arange(16), np.arange(8)), -1).reshape(-1, 2)[:m] * 12.0\n"
        "poses = np.column_stack([g, np.zeros(m)])\n"
        # static slots, with the terminal phase off: that phase runs stage by stage, not fused
        "prm = SwarmParams(particles=4, iterations=2, backend='numba', terminal_radius=0.0)\n"
        "form = MovingFormation(slots=g[::-1] + 3.0, speeds=np.zeros(m))\n"
        "c = SwarmController(prm, form, 'hungarian', np.random.default_rng(0))\n"
        "c.reset(poses)\n"
        "for k in range(12):\n"
        "    c.step(k * prm.dt, poses)\n"
        "print(fused.usable_cores(), c._fused.cores)\n"
    )
    env = {**os.environ, "NUMBA_NUM_THREADS": "1"}
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.split() == ["1", "1"]


def test_thread_choice_keeps_the_faster_and_asks_again():
    choice = _fused.ThreadChoice(probes=2, recheck=10)
    m = _fused.PARALLEL_FROM
    assert choice.threads(m, 1) == 1  # one usable core: one thread
    assert choice.threads(m - 1, 2) == 1  # small groups: one thread, no probing
    seen = []
    for _ in range(4):  # probing alternates; the two-thread steps are made slower here
        k = choice.threads(m, 2)
        seen.append(k)
        choice.record(k, 1.0 if k > 1 else 0.5)
    assert seen == [1, 2, 1, 2]
    assert choice.threads(m, 2) == 1  # one thread was faster
    for _ in range(10):  # `recheck` steps with the choice
        assert choice.threads(m, 2) == 1
        choice.record(1, 0.5)
    probe = [choice.threads(m, 2)]  # after `recheck` steps it probes again
    choice.record(probe[0], 0.9)
    probe.append(choice.threads(m, 2))
    choice.record(probe[1], 0.1)
    assert probe == [1, 2]
    for _ in range(2):
        k = choice.threads(m, 2)
        choice.record(k, 0.9 if k == 1 else 0.1)
    assert choice.threads(m, 2) == 2  # now the threads win


def test_thread_choice_chooses_again_when_the_machine_gets_busy():
    choice = _fused.ThreadChoice(probes=2, recheck=1000)
    m = _fused.PARALLEL_FROM
    for _ in range(4):
        k = choice.threads(m, 2)
        choice.record(k, 0.5 if k > 1 else 1.0)
    assert choice.threads(m, 2) == 2  # threads won while the machine was quiet
    choice.record(2, 0.6)
    choice.record(2, 0.7)  # within the slack: kept
    assert choice.threads(m, 2) == 2
    choice.record(2, 2.0)
    choice.record(2, 2.5)  # now much slower than when chosen: probe again at once
    assert choice.threads(m, 2) == 1
    # without the slack rule (an infinite one) the stale choice would be kept until `recheck`
    stale = _fused.ThreadChoice(probes=2, recheck=1000, slack=float("inf"))
    for _ in range(4):
        k = stale.threads(m, 2)
        stale.record(k, 0.5 if k > 1 else 1.0)
    for t in (2.0, 2.5, 3.0):
        stale.record(2, t)
    assert stale.threads(m, 2) == 2


def _angle_error(coeffs=None) -> float:
    """Largest |fast angle - numpy's arctan2| over a spread of magnitudes, signs and quadrants."""
    from formationlab.control.swarm import fitness

    draw = np.random.default_rng(5)
    y = np.abs(draw.normal(size=50_000)) * 10.0 ** draw.uniform(-8, 3, 50_000)
    x = draw.normal(size=50_000) * 10.0 ** draw.uniform(-8, 3, 50_000)
    saved = fitness._A10
    if coeffs is not None:
        fitness._A10 = coeffs
    try:
        return float(np.abs(fitness._angle(y, x) - np.arctan2(y, x)).max())
    finally:
        fitness._A10 = saved


def test_the_fast_angle_is_atan2_to_a_few_units_in_the_last_place():
    from formationlab.control.swarm.fitness import _angle, _angle_scalar

    assert _angle_error() <= 1e-15
    # a last coefficient off by 1 % is caught
    assert _angle_error(coeffs=-0.019127189917849566 * 1.01) > 1e-15
    ys = np.array([0.0, 1.0, 0.0, 2.0, 0.5])
    xs = np.array([0.0, 0.0, -1.0, -2.0, 3.0])
    out = _angle(ys, xs)
    assert out.tolist() == [_angle_scalar(a, b) for a, b in zip(ys, xs, strict=True)]
    np.testing.assert_allclose(out[1:], np.arctan2(ys[1:], xs[1:]), rtol=0, atol=1e-15)
    assert out[0] == 0.0  # both zero: 0 (the one input where it differs from arctan2's sign rules)


def test_the_fast_half_turn_series_are_sin_and_cos_to_one_unit_in_the_last_place():
    from formationlab.control.swarm.fitness import FAST_HALF_TURN, _sinc_cos

    h = np.linspace(-1.0, 1.0, 40_001) * FAST_HALF_TURN * 0.9999
    h = h + np.copysign(1e-300, h)
    sinc, cos = _sinc_cos(h)
    assert np.abs(sinc - np.sin(h) / h).max() <= 2.3e-16
    assert np.abs(cos - np.cos(h)).max() <= 2.3e-16
    wide = np.array([0.5, -1.2])  # beyond the series: the library's sin and cos
    sinc, cos = _sinc_cos(wide)
    assert sinc.tolist() == (np.sin(wide) / wide).tolist()
    assert cos.tolist() == np.cos(wide).tolist()
    # one term fewer would be visible: the truncation is not hidden by the tolerance
    h2 = h * h
    short = 1.0 - h2 / 6.0 * (1.0 - h2 / 20.0 * (1.0 - h2 / 42.0))
    assert np.abs(short - np.sin(h) / h).max() > 1e-15


def test_the_compiled_cache_name_follows_the_inlined_modules(tmp_path):
    # numba checks a cached kernel against its own file only: the fitness it inlines is in the name
    import types as _types

    def module(text: str) -> _types.ModuleType:
        path = tmp_path / f"m{abs(hash(text))}.py"
        path.write_text(text)
        mod = _types.ModuleType(path.stem)
        mod.__file__ = str(path)
        return mod

    a, b, a_again = module("x = 1\n"), module("x = 2\n"), module("x = 1\n")
    name = _swarm_kernel.cache_name(_fused._step, "_step", a).__name__
    assert name.startswith("_step_")
    assert name == _swarm_kernel.cache_name(_fused._step, "_step", a_again).__name__
    assert name != _swarm_kernel.cache_name(_fused._step, "_step", b).__name__
    renamed = _swarm_kernel.cache_name(_fused._step, "_step", a)
    assert renamed.__qualname__ == renamed.__name__  # numba names the cache file after the qualname
    assert renamed.__code__ is _fused._step.__code__


@pytest.mark.parametrize(
    ("bit_generator", "splits"),
    [
        (np.random.PCG64, True),
        (np.random.PCG64DXSM, True),
        (np.random.Philox, False),
        (np.random.SFC64, False),
    ],
)
@pytest.mark.parametrize("n", [_fused.SPLIT_FILL_FROM - 1, _fused.SPLIT_FILL_FROM, 840_001])
def test_the_two_thread_fill_draws_what_one_call_draws(monkeypatch, bit_generator, splits, n):
    """The split fill gives the numbers of one ``random(out=...)`` and leaves the generator in its state."""
    started = []
    monkeypatch.setattr(
        _fused.threading.Thread,
        "start",
        lambda self, real=_fused.threading.Thread.start: (started.append(1), real(self)),
    )
    one, two = np.random.Generator(bit_generator(11)), np.random.Generator(bit_generator(11))
    one.random(5)
    two.random(5)  # a state part-way through, as in a run
    a, b = np.empty(n), np.empty(n)
    one.random(out=a)
    _fused.fill_uniform(two, b, 2)
    assert np.array_equal(a, b)
    assert np.array_equal(one.random(7), two.random(7))  # the same state after it
    assert one.integers(0, 2**32, 9).tolist() == two.integers(0, 2**32, 9).tolist()
    assert bool(started) == (splits and n >= _fused.SPLIT_FILL_FROM)
    _fused.fill_uniform(two, b, 1)  # one thread: never split
    assert len(started) == int(splits and n >= _fused.SPLIT_FILL_FROM)


def test_a_split_fill_off_by_one_word_would_be_caught():
    """The check above fails if the second half starts one word late (advance by half + 1)."""
    n = 2 * _fused.SPLIT_FILL_FROM
    one, two = np.random.default_rng(3), np.random.default_rng(3)
    a, b = np.empty(n), np.empty(n)
    one.random(out=a)
    ahead = np.random.PCG64()
    ahead.state = two.bit_generator.state
    ahead.advance(n // 2 + 1)
    two.random(out=b[: n // 2])
    np.random.Generator(ahead).random(out=b[n // 2 :])
    assert np.array_equal(a[: n // 2], b[: n // 2])
    assert not np.array_equal(a[n // 2 :], b[n // 2 :])
