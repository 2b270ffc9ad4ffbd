"""Assignment above the dense size (core/assignment.py): local search against the exact rules."""

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from formationlab.core import assignment as A
from formationlab.core.assignment import EXACT_MAX, assign

#: Largest relative excess of the local-search total over the exact one tested here (measured: at most
#: 0.3 % on these cases, benchmarks/README.md).
GAP = 0.02


def _exact_total(robots: np.ndarray, slots: np.ndarray) -> float:
    d = np.hypot(*(robots[:, None, :] - slots[None, :, :]).transpose(2, 0, 1))
    r, c = linear_sum_assignment(d)
    return float(d[r, c].sum())


def _is_bijection(slot: np.ndarray, m: int) -> bool:
    return sorted(slot.tolist()) == list(range(m))


def _case(seed: int, m: int, kind: str) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    if kind == "uniform":
        return rng.uniform(0, 100, (m, 2)), rng.uniform(0, 100, (m, 2))
    n = int(np.ceil(np.sqrt(m)))
    grid = np.stack(np.meshgrid(np.arange(n), np.arange(n)), -1).reshape(-1, 2)[:m] * 3.0
    a, rad = rng.uniform(0, 2 * np.pi, m), rng.uniform(1.2, 2.0, m) * n * 3
    return np.c_[np.cos(a) * rad, np.sin(a) * rad] + n * 1.5, grid


@pytest.mark.parametrize("kind", ["uniform", "ring"])
@pytest.mark.parametrize("seed", range(4))
def test_local_search_is_a_bijection_within_the_gap(seed, kind):
    m = 60 + 40 * seed
    robots, slots = _case(seed, m, kind)
    a = assign(robots, slots, "hungarian", exact_max=0)
    assert _is_bijection(a.slot, m)
    assert a.duplicates == []
    assert not a.exact
    best = _exact_total(robots, slots)
    assert best <= a.total <= best * (1 + GAP)


@pytest.mark.parametrize("seed", range(3))
def test_the_gap_bound_rejects_a_bad_assignment(seed):
    """The Hilbert-rank pairing alone (the local search's fallback seed) is far outside the bound."""
    robots, slots = _case(seed, 150, "uniform")
    seed_slot = np.empty(150, dtype=np.int64)
    seed_slot[A._hilbert_rank(robots)] = A._hilbert_rank(slots)
    assert _is_bijection(seed_slot, 150)
    total = float(np.hypot(*(robots - slots[seed_slot]).T).sum())
    assert total > _exact_total(robots, slots) * (1 + GAP)


def test_up_to_exact_max_the_dense_rule_is_used():
    robots, slots = _case(7, 120, "uniform")
    a = assign(robots, slots)
    assert a.exact
    assert a.total == pytest.approx(_exact_total(robots, slots), rel=1e-12)
    assert EXACT_MAX >= 50  # every built-in scenario stays on the dense rule


@pytest.mark.parametrize("rule", ["hungarian", "bottleneck"])
def test_ties_all_slots_at_one_point(rule):
    rng = np.random.default_rng(3)
    robots = rng.uniform(-5, 5, (80, 2))
    slots = np.zeros((80, 2))
    a = assign(robots, slots, rule, exact_max=0)
    assert _is_bijection(a.slot, 80)
    assert a.total == pytest.approx(np.hypot(*robots.T).sum())


@pytest.mark.parametrize("rule", ["hungarian", "bottleneck", "nearest"])
def test_coincident_robots(rule):
    robots = np.repeat([[1.0, 2.0], [4.0, -1.0]], 40, axis=0)
    slots = np.random.default_rng(4).uniform(-10, 10, (80, 2))
    a = assign(robots, slots, rule, exact_max=0)
    if rule == "nearest":
        np.testing.assert_allclose(a.distance, assign(robots, slots, rule).distance)
        assert a.duplicates  # 80 robots at two points take at most two slots
    else:
        assert _is_bijection(a.slot, 80)
        assert a.total <= _exact_total(robots, slots) * (1 + GAP)


@pytest.mark.parametrize("seed", range(3))
def test_bottleneck_local_search_never_exceeds_its_start(seed):
    robots, slots = _case(seed, 150, "uniform")
    b = assign(robots, slots, "bottleneck", exact_max=0)
    h = assign(robots, slots, "hungarian", exact_max=0)
    exact = assign(robots, slots, "bottleneck")
    assert _is_bijection(b.slot, 150)
    assert exact.bottleneck <= b.bottleneck <= h.bottleneck


def test_nearest_above_the_dense_size_matches_the_dense_distances():
    robots, slots = _case(5, 200, "uniform")
    np.testing.assert_allclose(
        assign(robots, slots, "nearest", exact_max=0).distance, assign(robots, slots, "nearest").distance
    )
    given = assign(robots, slots, "given", exact_max=0)
    assert given.slot.tolist() == list(range(200))
