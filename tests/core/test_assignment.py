"""Assignment above the dense size (core/assignment.py): the auction and the thresholded bottleneck matching
against the exact dense rules, on the shared test layouts."""

import math

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree

from formationlab.core import assignment as A
from formationlab.core.assignment import EXACT_MAX, assign, layout


def _dense(robots: np.ndarray, slots: np.ndarray) -> np.ndarray:
    return np.hypot(*(robots[:, None, :] - slots[None, :, :]).transpose(2, 0, 1))


def _exact_total(robots: np.ndarray, slots: np.ndarray) -> float:
    d = _dense(robots, slots)
    r, c = linear_sum_assignment(d)
    return float(d[r, c].sum())


def _is_bijection(slot: np.ndarray, m: int) -> bool:
    return sorted(slot.tolist()) == list(range(m))


def _total(robots: np.ndarray, slots: np.ndarray, slot: np.ndarray) -> float:
    return float(np.hypot(*(robots - slots[slot]).T).sum())


CASES = [(kind, seed) for kind in A.LAYOUTS for seed in range(3)]


# --- least total (auction) -----------------------------------------------------------------------------


@pytest.mark.parametrize(("kind", "seed"), CASES)
def test_auction_is_a_bijection_within_its_gap_bound(kind, seed):
    """The total exceeds the exact one by at most REL_EPS (m times the last eps, module notes)."""
    m = 60 + 50 * seed
    robots, slots = layout(m, kind, seed)
    a = assign(robots, slots, "hungarian", exact_max=0)
    assert _is_bijection(a.slot, m)
    assert a.duplicates == []
    assert not a.exact
    best = _exact_total(robots, slots)
    assert best * (1 - 1e-12) <= a.total <= best * (1 + A.REL_EPS)


@pytest.mark.parametrize("kind", A.LAYOUTS)
def test_the_gap_bound_rejects_a_coarse_auction(kind):
    """The same auction stopped at a large eps (a site's diagonal) is a bijection outside the bound."""
    robots, slots = layout(150, kind, 1)
    diag = float(np.hypot(*np.ptp(np.vstack([robots, slots]), axis=0)))
    slot, _ = A._auction_solve(robots, slots, math.inf, True, eps=np.array([diag]))
    assert slot is not None
    assert _is_bijection(slot, 150)
    assert _total(robots, slots, slot) > _exact_total(robots, slots) * (1 + A.REL_EPS)


def test_the_candidate_graph_stays_within_rel_eps(monkeypatch):
    """From GRAPH_FROM robots on (here 100) the auction runs on the candidate graph: within 1 % measured."""
    monkeypatch.setattr(A, "GRAPH_FROM", 100)
    for kind in A.LAYOUTS:
        robots, slots = layout(240, kind, 2)
        slot, _, graph = A._least_total(robots, slots, True)
        assert graph is not None
        assert _is_bijection(slot, 240)
        assert _total(robots, slots, slot) <= _exact_total(robots, slots) * (1 + A.REL_EPS)


def test_candidate_graph_holds_a_bijection_and_its_pairs_lengths():
    robots, slots = layout(150, "ring", 3)
    ahead = slots[::-1, None, :].copy()
    g = A._candidates(robots, slots, ahead)
    rows = np.repeat(np.arange(150), np.diff(g.indptr))
    keys = rows * 150 + g.cols
    assert (np.diff(keys) > 0).all()  # rows in order, each row's slots ascending and distinct
    assert set((np.arange(150) * 151).tolist()) <= set(keys.tolist())  # robot r, slot r
    np.testing.assert_array_equal(g.cost, np.hypot(*(robots[rows] - slots[g.cols]).T))
    short = g.within(float(np.median(g.cost)))
    assert (short.cost <= np.median(g.cost)).all()
    assert len(short.cols) == int((g.cost <= np.median(g.cost)).sum())


def test_when_the_graph_auction_gives_up_the_tree_auction_answers(monkeypatch):
    """No bid allowed on the graph: the answer is the tree auction's, from its own smaller problem."""
    monkeypatch.setattr(A, "COARSE_FROM", 100)
    monkeypatch.setattr(A, "GRAPH_FROM", 100)
    robots, slots = layout(240, "uniform", 4)
    on_graph = A._sparse_least_total(robots, slots)
    monkeypatch.setattr(A, "GRAPH_MAX_BIDS", 0)
    slot, _, graph = A._least_total(robots, slots, True)
    assert graph is None
    tree, _ = A._auction_solve(robots, slots, math.inf, True)
    assert tree is not None
    np.testing.assert_array_equal(slot, tree)
    assert (slot != on_graph).any()
    assert _total(robots, slots, slot) <= _exact_total(robots, slots) * (1 + A.REL_EPS)


def test_python_and_compiled_graph_kernels_agree(monkeypatch):
    monkeypatch.setattr(A, "GRAPH_FROM", 100)
    robots, slots = layout(230, "ring", 5)
    np.testing.assert_array_equal(
        A._sparse_least_total(robots, slots, compiled=False), A._sparse_least_total(robots, slots)
    )
    np.testing.assert_array_equal(
        A._sparse_bottleneck(robots, slots, compiled=False), A._sparse_bottleneck(robots, slots)
    )


def test_python_and_compiled_kernels_agree():
    """Without numba the kernels run as Python with the same answer; a different eps changes it."""
    robots, slots = layout(70, "uniform", 4)
    compiled = A._sparse_least_total(robots, slots, compiled=True)
    np.testing.assert_array_equal(A._sparse_least_total(robots, slots, compiled=False), compiled)
    np.testing.assert_array_equal(
        A._sparse_bottleneck(robots, slots, compiled=False), A._sparse_bottleneck(robots, slots)
    )
    coarse, _ = A._auction_solve(robots, slots, math.inf, False, eps=np.array([50.0]))
    assert coarse is not None
    assert (coarse != compiled).any()


# --- bottleneck (thresholded matching) -----------------------------------------------------------------


@pytest.mark.parametrize(("kind", "seed"), CASES)
def test_bottleneck_within_its_tolerance_of_the_dense_bottleneck(kind, seed):
    m = 50 + 60 * seed
    robots, slots = layout(m, kind, seed)
    b = assign(robots, slots, "bottleneck", exact_max=0)
    assert _is_bijection(b.slot, m)
    assert not b.exact
    exact = assign(robots, slots, "bottleneck").bottleneck
    assert exact <= b.bottleneck <= exact * (1 + A.BOTTLENECK_REL)


@pytest.mark.parametrize("kind", A.LAYOUTS)
def test_bottleneck_without_tolerance_is_the_dense_one_float_for_float(kind, monkeypatch):
    """With BOTTLENECK_REL = 0 the bisection runs down to adjacent floats: the dense rule's value."""
    monkeypatch.setattr(A, "BOTTLENECK_REL", 0.0)
    robots, slots = layout(170, kind, 3)
    assert (
        assign(robots, slots, "bottleneck", exact_max=0).bottleneck
        == assign(robots, slots, "bottleneck").bottleneck
    )


def test_bottleneck_without_matching_stays_at_the_least_total_one(monkeypatch):
    """A matching kernel that never finds a perfect matching leaves the auction's largest pair: too long."""
    robots, slots = layout(120, "uniform", 5)
    exact = assign(robots, slots, "bottleneck").bottleneck
    _, match = A._kernels(True)
    monkeypatch.setattr(A, "_kernels", lambda compiled: (A._compiled[0], lambda *a: match(*a) - 1))
    broken = A._sparse_bottleneck(robots, slots)
    assert _is_bijection(broken, 120)
    assert float(np.hypot(*(robots - slots[broken]).T).max()) > exact


@pytest.mark.parametrize("kind", A.LAYOUTS)
def test_matching_is_perfect_exactly_from_the_bottleneck_on(kind):
    """At the exact bottleneck length a perfect matching exists; one float below it none does."""
    robots, slots = layout(90, kind, 6)
    t = assign(robots, slots, "bottleneck").bottleneck
    tree = A._build_tree(slots)
    _, match = A._kernels(True)
    for thr, full in ((t, True), (float(np.nextafter(t, 0.0)), False)):
        slot, robot = np.full(90, -1), np.full(90, -1)
        n = match(*robots.T, *slots.T, *tree.arrays(), thr, slot, robot)
        assert (n == 90) is full
        held = slot >= 0
        assert held.sum() == n
        assert _is_bijection(np.r_[slot[held], np.flatnonzero(robot < 0)], 90)
        assert (np.hypot(*(robots[held] - slots[slot[held]]).T) <= thr).all()
        assert (robot[slot[held]] == np.flatnonzero(held)).all()


@pytest.mark.parametrize("graph_from", [A.GRAPH_FROM, 100])
def test_bottleneck_total_is_lowered_under_its_length(monkeypatch, graph_from):
    """The auction under the bottleneck length (on the tree, or from 100 robots on the candidate graph)
    lowers the total; with no bids allowed it is skipped."""
    monkeypatch.setattr(A, "GRAPH_FROM", graph_from)
    robots, slots = layout(150, "ring", 7)
    b = A._sparse_bottleneck(robots, slots)
    monkeypatch.setattr(A, "MAX_BIDS", 0)
    plain = A._sparse_bottleneck(robots, slots)
    lengths, plain_lengths = np.hypot(*(robots - slots[b]).T), np.hypot(*(robots - slots[plain]).T)
    assert lengths.max() <= plain_lengths.max()  # never above the bisection's length
    assert lengths.sum() < plain_lengths.sum()


# --- ties, coincident points, sizes --------------------------------------------------------------------


@pytest.mark.parametrize("rule", ["hungarian", "bottleneck"])
def test_ties_all_slots_at_one_point(rule):
    robots = np.random.default_rng(3).uniform(-5, 5, (80, 2))
    slots = np.zeros((80, 2))
    a = assign(robots, slots, rule, exact_max=0)
    assert _is_bijection(a.slot, 80)
    assert a.total == pytest.approx(np.hypot(*robots.T).sum())
    assert a.bottleneck == assign(robots, slots, rule).bottleneck


@pytest.mark.parametrize("rule", ["hungarian", "bottleneck", "nearest"])
def test_coincident_robots(rule):
    robots = np.repeat([[1.0, 2.0], [4.0, -1.0]], 40, axis=0)
    slots = np.random.default_rng(4).uniform(-10, 10, (80, 2))
    a = assign(robots, slots, rule, exact_max=0)
    if rule == "nearest":
        np.testing.assert_allclose(a.distance, assign(robots, slots, rule).distance)
        assert a.duplicates  # 80 robots at two points take at most two slots
        return
    assert _is_bijection(a.slot, 80)
    assert a.total <= _exact_total(robots, slots) * (1 + A.REL_EPS)
    if rule == "bottleneck":
        assert a.bottleneck == assign(robots, slots, rule).bottleneck


@pytest.mark.parametrize("rule", ["hungarian", "bottleneck"])
def test_robots_on_their_slots_and_all_at_one_point(rule):
    grid = layout(64, "ring")[1]
    on = assign(grid, grid, rule, exact_max=0)
    assert on.total == 0.0
    assert _is_bijection(on.slot, 64)
    point = np.ones((30, 2))
    assert assign(point, point, rule, exact_max=0).slot.tolist() == list(range(30))
    assert assign(point[:1], point[:1] + 1.0, rule, exact_max=0).slot.tolist() == [0]


def test_up_to_exact_max_the_dense_rule_is_used():
    robots, slots = layout(120, "uniform", 7)
    a = assign(robots, slots)
    assert a.exact
    assert a.total == pytest.approx(_exact_total(robots, slots), rel=1e-12)
    assert EXACT_MAX >= 50  # every built-in scenario stays on the dense rule
    assert not assign(robots, slots, exact_max=119).exact


def test_nearest_above_the_dense_size_matches_the_dense_distances():
    robots, slots = layout(200, "uniform", 5)
    np.testing.assert_allclose(
        assign(robots, slots, "nearest", exact_max=0).distance, assign(robots, slots, "nearest").distance
    )
    given = assign(robots, slots, "given", exact_max=0)
    assert given.slot.tolist() == list(range(200))


def test_layouts():
    robots, slots = layout(50, "ring", 1)
    assert robots.shape == slots.shape == (50, 2)
    assert np.hypot(*(robots - slots.mean(axis=0)).T).min() > np.hypot(*(slots - slots.mean(axis=0)).T).max()
    np.testing.assert_array_equal(layout(50, "uniform", 2)[0], layout(50, "uniform", 2)[0])
    robots, slots = layout(400, "clustered", 1)
    assert robots.shape == slots.shape == (400, 2)
    # robots and slots in different groups: a robot's nearest slot is farther than its nearest robot
    assert np.median(cKDTree(slots).query(robots)[0]) > 2 * np.median(
        cKDTree(robots).query(robots, k=2)[0][:, 1]
    )
    with pytest.raises(ValueError, match="layout 'grid': allowed uniform, ring, clustered"):
        layout(50, "grid")
