"""The swarm lower bound (formationlab.results.bounds, docs/theory.md §8.10): valid, tight, can fail."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
import pytest
from hypothesis import Phase, find, given, settings
from hypothesis import strategies as st

import formationlab as fl
from formationlab.core.geometry import wrap_angle
from formationlab.core.models import unicycle_step
from formationlab.results.bounds import (
    establishment_lower_bound,
    reach_distance,
    reachable,
    swarm_lower_bound,
)
from formationlab.results.summary import SUMMARY_KEYS
from formationlab.results.trajectory import Trajectory

Bound = Callable[[np.ndarray, float, float], np.ndarray]  # (t, heading, direction) -> reach along it
Piece = tuple[float, float, float]  # (duration, v fraction, omega fraction), fractions in [-1, 1]

# --- D against its defining integral and against simulated controls ----------------------------------


def _integral(t: float, a: float, vf: float, vb: float, w: float, n: int = 20001) -> float:
    """The integral that defines D, by the trapezoid rule on a fine grid."""
    s = np.linspace(0.0, t, n)
    a = abs(float(wrap_angle(a)))
    fwd = vf * np.maximum(np.cos(np.maximum(a - w * s, 0.0)), 0.0)
    rev = vb * np.maximum(np.cos(np.maximum(np.pi - a - w * s, 0.0)), 0.0)
    return float(np.trapezoid(np.maximum(fwd, rev), s))


speeds = st.floats(0.0, 3.0)
LIMITS = st.tuples(st.floats(0.1, 3.0), speeds, st.floats(0.05, 3.0))  # v_max, v_rev, omega_max


@given(t=st.floats(0.0, 30.0), a=st.floats(-8.0, 8.0), lim=LIMITS)
def test_closed_form_is_the_integral(t, a, lim):
    vf, vb, w = lim
    assert reach_distance(t, a, vf, vb, w) == pytest.approx(_integral(t, a, vf, vb, w), rel=1e-6, abs=1e-6)


def test_closed_form_special_cases():
    # aligned: straight ahead at v_max; opposite: straight back at v_rev until the forward turn pays
    assert reach_distance(10.0, 0.0, 2.0, 0.5, 0.4) == pytest.approx(20.0)
    assert reach_distance(2.0, np.pi, 2.0, 0.5, 0.4) == pytest.approx(1.0)
    assert reach_distance(5.0, 1.0, 2.0, 0.5, math.inf) == pytest.approx(10.0)  # turns at once
    assert reach_distance(0.0, 2.0, 2.0, 0.5, 0.4) == 0.0
    # the heading is wrapped: 2 pi - 0.1 off is 0.1 off
    assert reach_distance(7.0, 2 * np.pi - 0.1, 2.0, 0.5, 0.4) == pytest.approx(
        reach_distance(7.0, 0.1, 2, 0.5, 0.4)
    )
    with pytest.raises(ValueError, match="omega_max"):
        reach_distance(1.0, 0.0, 2.0, 0.5, 0.0)


def _simulate(
    pose: Sequence[float], pieces: Sequence[Piece], vf: float, vb: float, w: float, h: float = 0.05
):
    """Poses and times of a unicycle under piecewise-constant admissible commands, sampled every ``h``.

    Each sample is the exact arc (:func:`unicycle_step`) from the start of its piece.
    """
    p = np.asarray(pose, dtype=float)
    times, poses, t0 = [np.zeros(1)], [p[None]], 0.0
    for dur, fv, fw in pieces:
        u = np.array([fv * (vf if fv > 0 else vb), fw * w])
        s = dur * np.arange(1, max(1, math.ceil(dur / h)) + 1) / max(1, math.ceil(dur / h))
        along = unicycle_step(np.broadcast_to(p, (s.size, 3)), np.broadcast_to(u, (s.size, 2)), s)
        times.append(t0 + s)
        poses.append(along)
        p, t0 = along[-1], t0 + dur
    return np.concatenate(times), np.concatenate(poses)


def _excess(
    bound: Bound, heading: float, phi: float, pieces: Sequence[Piece], vf: float, vb: float, w: float
):
    """Largest ``projection - bound`` over the samples of the simulated run (> 0: the run beats the bound)."""
    t, poses = _simulate((0.0, 0.0, heading), pieces, vf, vb, w)
    proj = poses[:, 0] * math.cos(phi) + poses[:, 1] * math.sin(phi)
    return float((proj - bound(t, heading, phi)).max())


fraction = st.one_of(st.sampled_from([-1.0, 0.0, 1.0]), st.floats(-1.0, 1.0))  # extremes are likely
PIECES = st.lists(st.tuples(st.floats(0.0, 6.0), fraction, fraction), min_size=1, max_size=6)
ANGLE = st.floats(-np.pi, np.pi)


@settings(max_examples=300)
@given(heading=ANGLE, phi=ANGLE, pieces=PIECES, lim=LIMITS)
def test_no_admissible_control_beats_the_reach_distance(heading, phi, pieces, lim):
    vf, vb, w = lim

    def bound(t: float, th: float, ph: float) -> float:
        return reach_distance(t, ph - th, vf, vb, w)

    assert _excess(bound, heading, phi, pieces, vf, vb, w) <= 1e-9


@pytest.mark.parametrize("a", [0.0, 0.5, 1.5, 2.5, 3.1])
def test_forward_only_bound_is_attained(a):
    """Without reversing, turning in place until 90 degrees off and then driving while turning attains D."""
    vf, w = 2.0, 0.4
    turn_in_place = max(a - np.pi / 2, 0.0) / w
    pieces = [(turn_in_place, 0.0, -1.0), (min(a, np.pi / 2) / w, 1.0, -1.0), (5.0, 1.0, 0.0)]
    t, poses = _simulate((0.0, 0.0, a), pieces, vf, 0.0, w, h=0.01)
    np.testing.assert_allclose(poses[:, 0], reach_distance(t, -a, vf, 0.0, w), atol=1e-6)


# The invalid variants: each is beaten by some admissible control, and the search above finds it.


def _no_wrap(vf: float, vb: float, w: float) -> Bound:
    """Heading wrap forgotten: the raw difference, capped at pi, is taken as the angle to turn."""
    return lambda t, th, ph: reach_distance(t, min(abs(ph - th), np.pi), vf, vb, w)


def _no_reverse(vf: float, vb: float, w: float) -> Bound:
    """Reversing forgotten: v_rev = 0."""
    return lambda t, th, ph: reach_distance(t, ph - th, vf, 0.0, w)


@pytest.mark.parametrize(
    ("variant", "heading", "phi", "pieces"),
    [
        (_no_wrap, 3.0, -3.0, [(5.0, 1.0, 0.0)]),  # nearly aligned across the +-pi seam, straight ahead
        (_no_reverse, 0.0, np.pi, [(3.0, -1.0, 0.0)]),  # straight back
    ],
)
def test_invalid_variants_are_beaten(variant, heading, phi, pieces):
    vf, vb, w = 2.0, 0.5, 0.4
    assert _excess(variant(vf, vb, w), heading, phi, pieces, vf, vb, w) > 0.5
    valid = _excess(lambda t, th, ph: reach_distance(t, ph - th, vf, vb, w), heading, phi, pieces, vf, vb, w)
    assert valid <= 1e-9


@pytest.mark.parametrize("variant", [_no_wrap, _no_reverse])
def test_the_random_search_finds_a_control_that_beats_an_invalid_variant(variant):
    vf, vb, w = 2.0, 0.5, 0.4
    found = find(
        st.tuples(ANGLE, ANGLE, PIECES),
        lambda c: _excess(variant(vf, vb, w), c[0], c[1], c[2], vf, vb, w) > 1e-6,
        settings=settings(max_examples=2000, database=None, phases=[Phase.generate]),
    )
    assert _excess(variant(vf, vb, w), *found, vf, vb, w) > 1e-6


# --- the establishment bound ------------------------------------------------------------------------


def test_assignment_is_one_to_one():
    """Two vehicles next to one slot: one of them must reach the far slot, which takes longer."""
    start = np.array([[0.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    t = np.arange(0.0, 40.0, 0.25)
    slots = np.broadcast_to(np.array([[1.0, 0.0], [41.0, 0.0]]), (t.size, 2, 2))
    one_to_one = establishment_lower_bound(start, t, slots, 3.0, 2.0, 0.5, 0.4)
    assert one_to_one == pytest.approx(19.0, abs=0.25)  # 38 m at 2 m/s, already aligned
    both_near = np.broadcast_to(np.array([[1.0, 0.0], [1.0, 0.0]]), (t.size, 2, 2))
    assert establishment_lower_bound(start, t, both_near, 3.0, 2.0, 0.5, 0.4) == 0.0
    assert establishment_lower_bound(start, t[:10], slots[:10], 3.0, 2.0, 0.5, 0.4) == math.inf


def test_a_slot_jump_counts():
    """A slot that jumps away (a formation change) makes the bound later than the first reach."""
    start = np.array([[0.0, 0.0, 0.0]])
    t = np.arange(0.0, 60.0, 0.5)
    near = np.where(t[:, None] < 1.0, [[50.0, 0.0]], [[100.0, 0.0]])[:, None, :]
    assert establishment_lower_bound(start, t, near, 3.0, 2.0, 0.5, 0.4) == pytest.approx(48.5)


# --- recorded runs never beat it --------------------------------------------------------------------

FIGURES = [f"fig5.{fig}{region}" for fig in (8, 9) for region in "abcd"]
#: Runs the swarm tests also make (the session cache shares them): the figures on their seeds, a formation
#: change (a reassignment at 70 s), the car-like vehicle, the head-on pair and absolute bearing.
RUNS = [pytest.param(n, s, (), id=f"{n}-{s}") for n in FIGURES for s in (2, 3)] + [
    pytest.param("formation-change", 1, (), id="formation-change-1"),
    pytest.param("formation-change", 2, (), id="formation-change-2"),
    pytest.param("fig5.8c-bicycle", 3, (), id="bicycle-3"),
    pytest.param("deadlock-headon", None, (), id="deadlock-headon"),
    pytest.param("fig5.9c", 3, (("swarm.bearing", "absolute"),), id="fig5.9c-3-absolute"),
]


def _limits(result: Trajectory) -> tuple[float, float, float]:
    meta = result.meta
    return float(meta["v_max"]), float(meta["v_rev"]), float(meta["omega_max"])


def _run_excess(result: Trajectory, vf: float, vb: float, w: float, wrap: bool = True) -> float:
    """Largest ``|p(t) - p(0)| - D`` over vehicles and samples, along each vehicle's own displacement."""
    d = result.poses[:, :, :2] - result.poses[0, :, :2]
    dist = np.hypot(d[..., 0], d[..., 1])
    angle = np.arctan2(d[..., 1], d[..., 0]) - result.poses[0, :, 2]
    if not wrap:
        angle = np.minimum(np.abs(angle), np.pi)
    return float((dist - reach_distance(result.t[:, None], angle, vf, vb, w)).max())


@pytest.mark.slow
@pytest.mark.parametrize(("name", "seed", "overrides"), RUNS)
def test_no_recorded_run_beats_the_bound(scenario_run, name, seed, overrides):
    # called as the swarm tests call it, so that the session cache shares the runs
    result, summary = scenario_run(name, seed, overrides) if overrides else scenario_run(name, seed)
    vf, vb, w = _limits(result)
    v, omega = result.commands[..., 0], result.commands[..., 1]
    assert v.min() >= -vb - 1e-12  # the model the proof assumes
    assert v.max() <= vf + 1e-12
    assert np.abs(omega).max() <= w + 1e-12
    assert _run_excess(result, vf, vb, w) <= 1e-9  # no vehicle gets further than D, at any sample
    assert set(summary) >= set(SUMMARY_KEYS["swarm"])  # run_scenario adds figure, description, source
    est, bound = summary["establishment_time"], summary["lower_bound_time"]
    assert bound == swarm_lower_bound(result) > 0
    assert est is not None
    assert est >= bound
    assert summary["establishment_ratio"] == pytest.approx(est / bound)
    # the bound holds for the assignment the controller used: each vehicle could reach its own slot
    k = int(np.flatnonzero(result.t == est)[0])
    own = reachable(
        result.poses[0], result.t[k : k + 1], result["slots"][k : k + 1], result.meta["radius"], vf, vb, w
    )
    assert own[0].diagonal().all()


@pytest.mark.slow
def test_recorded_runs_beat_invalid_variants(scenario_run):
    """Recorded vehicles get further than D computed with half the turn rate, or without the heading wrap,
    and some run is established before the bound with half the turn rate: the checks above can fail."""
    half_turn = no_wrap = early = 0
    for name in FIGURES:
        result, summary = scenario_run(name, 2)
        vf, vb, w = _limits(result)
        half_turn += _run_excess(result, vf, vb, 0.5 * w) > 0.5
        no_wrap += _run_excess(result, vf, vb, w, wrap=False) > 0.5
        radius = float(result.meta["radius"])
        slow = establishment_lower_bound(result.poses[0], result.t, result["slots"], radius, vf, vb, 0.5 * w)
        early += summary["establishment_time"] < slow
    assert half_turn >= 4
    assert no_wrap >= 2
    assert early >= 1


@pytest.mark.slow  # a 50-vehicle run, about 6 s
def test_the_summary_counts_the_slot_swaps():
    """fig5.9d seed 13 swaps slots twice (docs/swarm-control.md): the summary says so; seed 1 has none."""
    result, summary = fl.run_scenario(fl.load_scenario("fig5.9d"), rng=13)
    assert summary["swaps"] == sum(e["type"] == "swap" for e in result.events) == 2
    off = fl.load_scenario("fig5.9d", overrides={"swarm.swap_steps": 0})
    assert fl.run_scenario(off, rng=13)[1]["swaps"] == 0


# --- the neighbour-list bound's shortcuts (bounds._sparse_lower_bound) -------------------------------


def _random_graph(draw: np.random.Generator, n: int, density: float) -> np.ndarray:
    return draw.random((n, n)) < density


def _warm(draw: np.random.Generator, g: np.ndarray) -> np.ndarray:
    """A random matching of ``g`` (vehicle -> slot, -1: none), greedy in a random order, then thinned."""
    n = g.shape[0]
    slot = np.full(n, -1, dtype=np.int64)
    taken = np.zeros(n, dtype=bool)
    for i in draw.permutation(n):
        free = np.flatnonzero(g[i] & ~taken)
        if free.size and draw.random() < 0.8:
            slot[i] = draw.choice(free)
            taken[slot[i]] = True
    return slot


@pytest.mark.parametrize("compiled", [False, True])
def test_grown_matchings_are_maximum_and_name_a_set_with_too_few_slots(compiled):
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import maximum_bipartite_matching

    from formationlab.results import bounds

    grow = bounds._matcher(True) if compiled else bounds._grow_matching
    if compiled and grow is None:
        pytest.skip("numba (the 'fast' extra) is not installed")
    draw = np.random.default_rng(11)
    perfect = short = grew = 0
    for _ in range(300):
        n = int(draw.integers(1, 30))
        g = _random_graph(draw, n, float(draw.uniform(0.03, 0.3)))
        graph = csr_matrix(g.astype(np.int8))
        best = int((maximum_bipartite_matching(graph, perm_type="column") >= 0).sum())
        slot = _warm(draw, g)
        before = int((slot >= 0).sum())
        robot = np.full(n, -1, dtype=np.int64)
        robot[slot[slot >= 0]] = np.flatnonzero(slot >= 0)
        queue = np.empty(n, dtype=np.int64)
        indptr, indices = graph.indptr.astype(np.int64), graph.indices.astype(np.int64)
        matched, size = grow(indptr, indices, slot, robot, queue)
        assert matched == best == int((slot >= 0).sum())
        on = np.flatnonzero(slot >= 0)
        assert g[on, slot[on]].all()  # every pair is an edge
        assert np.unique(slot[on]).size == on.size
        assert (robot[slot[on]] == on).all()
        grew += matched > before
        if matched == n:
            perfect += 1
            continue
        short += 1
        hall = queue[:size]
        assert np.unique(hall).size == size
        assert g[hall].any(axis=0).sum() < size  # Hall's condition fails on them: no perfect matching
    assert perfect >= 20
    assert short >= 20
    assert grew >= 100


def test_reachable_pairs_decide_every_pair_as_the_dense_test():
    from scipy.spatial import cKDTree

    from formationlab.results import bounds

    draw = np.random.default_rng(5)
    shortcut = 0
    for v_max, v_rev, omega in ((2.0, 0.5, 0.4), (0.5, 2.0, 0.3), (1.0, 0.0, 2.0), (2.0, 0.5, math.inf)):
        for tk in (0.5, 5.0, 20.0, 60.0):
            start = np.column_stack([draw.uniform(-60, 60, (40, 2)), draw.uniform(-np.pi, np.pi, 40)])
            here = draw.uniform(-60, 60, (45, 2))
            r_max = (max(v_max, v_rev) * tk + 3.0) * (1.0 + 1e-6) + 1e-6
            limits = (3.0, v_max, v_rev, omega)
            i, j = bounds._reachable_pairs(np.arange(40), start, here, cKDTree(here), tk, r_max, limits)
            dense = reachable(start, np.array([tk]), here[None], 3.0, v_max, v_rev, omega)[0]
            got = np.zeros_like(dense)
            got[i, j] = True
            assert (got == dense).all()
            turn = math.pi / omega if math.isfinite(omega) else 0.0
            near = np.hypot(*(here[j] - start[i, :2]).T) - 3.0 <= max(v_max, v_rev) * (tk - turn)
            shortcut += int(near.sum())
            some = np.array([3, 17, 30])  # a subset of the vehicles: their rows, the same way
            i2, j2 = bounds._reachable_pairs(some, start, here, cKDTree(here), tk, r_max, limits)
            rows, cols = np.nonzero(dense[some])
            assert sorted(zip(i2.tolist(), j2.tolist(), strict=True)) == sorted(
                zip(some[rows].tolist(), cols.tolist(), strict=True)
            )
    assert shortcut > 1000  # the pairs decided without the angle test: the shortcut was taken


def _cornered(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """50 slots on a moving 10 x 5 grid; 44 vehicles over it and a tight cluster of 6 far to its left."""
    draw = np.random.default_rng(seed)
    t = np.arange(0.0, 140.0, 0.5)
    grid = 10.0 * np.column_stack([np.arange(50) % 10, np.arange(50) // 10]).astype(float)
    slots = grid[None] + np.outer(t, [0.4, 0.0])[:, None, :]
    over = np.column_stack([draw.uniform(0, 90, (44, 2)) * [1, 0.45], draw.uniform(-np.pi, np.pi, 44)])
    far = draw.uniform(-1, 1, (6, 2)) + np.array([-120.0, 20.0])
    cluster = np.column_stack([far, draw.uniform(-0.5, 0.5, 6)])
    return np.vstack([over, cluster]), t, slots


# at seeds 4, 8 and 9 the Hall set of the sample before the answer has as many slots as vehicles at the
# answer: ruling a sample out on "not more slots than vehicles" (<= for <) gives a later bound there
@pytest.mark.parametrize("seed", [0, 4, 8, 9])
def test_the_sparse_bound_rules_samples_out_by_hall_sets_and_gives_the_dense_answer(seed, monkeypatch):
    from formationlab.results import bounds
    from formationlab.results.bounds import _perfect_matching

    start, t, slots = _cornered(seed)
    n = start.shape[0]
    want, stalled = math.inf, 0  # stalled: samples where everyone has a pair, yet no perfect matching
    for k in range(t.size):
        r = reachable(start, t[k : k + 1], slots[k : k + 1], 3.0, 2.0, 0.5, 0.4)[0]
        if _perfect_matching(r):
            want = float(t[k])
            break
        stalled += bool(r.any(axis=0).all() and r.any(axis=1).all())
    assert 0.0 < want < math.inf
    assert stalled >= 4  # the case exercises the Hall sets
    calls: list[int] = []
    real = bounds._reachable_pairs

    def counted(which, *args):
        calls.append(len(which))
        return real(which, *args)

    monkeypatch.setattr(bounds, "_reachable_pairs", counted)
    for compiled in (True, False):
        calls.clear()
        assert bounds._sparse_lower_bound(start, t, slots, 3.0, 2.0, 0.5, 0.4, compiled=compiled) == want
        full = sum(c == n for c in calls)
        assert sum(c < n for c in calls) >= 1  # a Hall set was tested
        assert full < stalled + 1  # and it ruled out samples that would otherwise need every pair


def _dense_answer(start, t, slots) -> float:
    from formationlab.results.bounds import _perfect_matching

    for k in range(t.size):
        if _perfect_matching(reachable(start, t[k : k + 1], slots[k : k + 1], 3.0, 2.0, 0.5, 0.4)[0]):
            return float(t[k])
    return math.inf


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_the_sparse_bound_skips_samples_by_the_slots_drift_as_a_set_and_gives_the_dense_answer(
    seed, monkeypatch
):
    """The recorded slots are each vehicle's: swapping vehicles make them jump, the set moves smoothly."""
    from formationlab.results import bounds

    start, t, slots = _cornered(seed)
    draw = np.random.default_rng(seed)
    swapped = slots.copy()
    for k in range(0, t.size, 7):  # two vehicles trade slots every few samples, for the rest of the run
        a, b = draw.choice(slots.shape[1], 2, replace=False)
        swapped[k:, [a, b]] = swapped[k:, [b, a]]
    want = _dense_answer(start, t, slots)
    assert 0.0 < want < math.inf
    jumps: list[int] = []
    real = bounds._skip_to

    def counted(k, *args):
        out = real(k, *args)
        jumps.append(out - k)
        return out

    monkeypatch.setattr(bounds, "_skip_to", counted)
    for compiled in (True, False):
        assert bounds._sparse_lower_bound(start, t, swapped, 3.0, 2.0, 0.5, 0.4, compiled=compiled) == want
    assert max(jumps) >= 10  # far vehicles: many samples skipped unseen
    drift = bounds._slot_drift(swapped)
    assert drift[-1] < 1.5 * 0.4 * t[-1]  # the set's drift (0.4 m/s), not the jumps of swapped slots
    # a skip that ignores how the slots move overshoots: a later sample, a wrong bound
    monkeypatch.setattr(bounds, "_slot_drift", lambda s: np.zeros(s.shape[0]))
    towards = slots[::-1].copy()  # the grid moves towards the far cluster
    honest = _dense_answer(start, t, towards)
    monkeypatch.setattr(bounds, "_skip_to", real)
    assert bounds._sparse_lower_bound(start, t, towards, 3.0, 2.0, 0.5, 0.4) > honest


def test_the_sparse_bound_grows_the_nearest_slots_until_the_matching_is_perfect(monkeypatch):
    """A sample that qualifies only with slots beyond each vehicle's nearest few: the lists grow."""
    from formationlab.results import bounds

    draw = np.random.default_rng(4)
    t = np.arange(0.0, 80.0, 0.5)
    grid = 10.0 * np.column_stack([np.arange(60) % 10, np.arange(60) // 10]).astype(float)
    slots = np.repeat(grid[None], t.size, axis=0)
    # most vehicles crowd one corner of the grid: their nearest slots are the same few
    crowd = draw.uniform(0, 25, (60, 2))
    start = np.column_stack([crowd, draw.uniform(-np.pi, np.pi, 60)])
    want = _dense_answer(start, t, slots)
    assert 0.0 < want < math.inf
    asked: list[int] = []
    real = bounds._nearest_pairs

    def counted(*args):
        asked.append(int(args[-1].max()))
        return real(*args)

    monkeypatch.setattr(bounds, "_nearest_pairs", counted)
    monkeypatch.setattr(bounds, "_NEAREST", 4)
    assert bounds._sparse_lower_bound(start, t, slots, 3.0, 2.0, 0.5, 0.4) == want
    assert max(asked) > 4
