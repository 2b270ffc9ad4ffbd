"""Sparse against dense: the neighbour-list versions of the pair computations agree with all-pairs ones.

Each dense reference below examines every pair of an (m, m) array, as the code did before the neighbour
lists; the library's versions only examine the pairs a k-d tree returns. Crowds below 300 robots, seeded,
with layouts that put many pairs exactly at the radius of the test.
"""

from __future__ import annotations

import math
import tracemalloc

import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from formationlab.control.safety.freeze import SafetyParams, blocking_graph, blocking_pairs, deadlocked
from formationlab.control.safety.guard import Guard, GuardSettings, start_conflicts
from formationlab.control.safety.protocol import Blocking
from formationlab.core.geometry import min_separation, rectangles_overlap, wrap_angle
from formationlab.core.neighbours import SMALL, VerletPairs, candidate_pairs, nearest_distance
from formationlab.results import summary
from formationlab.results.summary import inside_steps, overlap_steps, pair_pass

# -- dense references ------------------------------------------------------------------------------


def dense_blocking(poses, f, prm: SafetyParams, lengths=None) -> np.ndarray:
    """B[i, j] from (m, m) arrays of every pair (the all-pairs form of (4.11)-(4.14))."""
    m = len(poses)
    x, y = poses[:, 0], poses[:, 1]
    dx = x[None, :] - x[:, None]
    dy = y[None, :] - y[:, None]
    dist = np.hypot(dx, dy)
    bearing = np.arctan2(dy, dx)
    if prm.bearing == "relative":
        bearing = wrap_angle(bearing - poses[:, 2:3])
    if lengths is None:
        limit = (prm.s_safe * prm.vehicle_length + prm.k_f * f)[:, None]
    else:
        half = 0.5 * prm.s_safe * np.asarray(lengths)
        limit = half[:, None] + half[None, :] + prm.k_f * f[:, None]
    out = (dist < limit) & (np.abs(bearing) < prm.cone)
    if prm.close_range > 0:
        out |= (dist < prm.close_range) & (np.abs(bearing) < prm.close_cone)
    out[np.arange(m), np.arange(m)] = False
    return out


def dense_deadlocked(B: np.ndarray, cycles: bool) -> list[list[int]]:
    """Mutual pairs from the upper triangle of ``B & B.T``; cycles as strong components of ``B``."""
    if not cycles:
        return [[int(i), int(j)] for i, j in zip(*np.nonzero(np.triu(B & B.T, 1)), strict=True)]
    n_comp, labels = connected_components(csr_matrix(B), directed=True, connection="strong")
    groups = [sorted(np.flatnonzero(labels == c).tolist()) for c in range(n_comp)]
    return sorted((g for g in groups if len(g) > 1), key=lambda g: g[0])


def dense_overlaps(poses: np.ndarray, foot: np.ndarray) -> int:
    """Samples with an overlapping pair, every pair tested with the exact rectangle test."""
    n = poses.shape[1]
    i, j = np.triu_indices(n, k=1)
    solid = (foot[i] > 0).all(axis=1) & (foot[j] > 0).all(axis=1)
    i, j = i[solid], j[solid]
    return sum(
        bool(rectangles_overlap(fr[i], fr[j], foot[i, 0], foot[i, 1], foot[j, 0], foot[j, 1]).any())
        for fr in poses
    )


def dense_min_separation(poses: np.ndarray) -> float:
    p = poses[..., :2]
    d = p[:, :, None, :] - p[:, None, :, :]
    i, j = np.triu_indices(p.shape[1], k=1)
    return float(np.hypot(d[..., 0], d[..., 1])[:, i, j].min())


# -- crowds ----------------------------------------------------------------------------------------


def random_crowd(rng: np.random.Generator, m: int, spread: float = 4.0) -> np.ndarray:
    side = spread * math.sqrt(m) + 5.0
    return np.column_stack([rng.uniform(0, side, (m, 2)), rng.uniform(-math.pi, math.pi, m)])


def lattice_crowd(rng: np.random.Generator, m: int, spacing: float) -> np.ndarray:
    """Robots on a square lattice: many pairs exactly ``spacing`` (and ``spacing * sqrt 2``) apart."""
    k = math.ceil(math.sqrt(m))
    cells = rng.permutation(k * k)[:m]
    xy = spacing * np.column_stack([cells % k, cells // k]).astype(float) - 1000.0
    heading = rng.choice(np.radians([0.0, 90.0, 180.0, -90.0, 45.0, 30.0]), m)
    return np.column_stack([xy, heading])


SIZES = [2, 7, SMALL - 1, SMALL, 120, 299]


@pytest.mark.parametrize("m", SIZES)
@pytest.mark.parametrize("layout", ["random", "lattice"])
def test_blocking_graph_matches_the_dense_reference(m: int, layout: str) -> None:
    rng = np.random.default_rng(100 + m)
    prm_list = [
        SafetyParams(),
        SafetyParams(bearing="absolute", close_range=5.0),
        SafetyParams(cone=math.pi, k_f=0.0),  # radius 7.5 m exactly: the lattice puts pairs on it
    ]
    for prm in prm_list:
        if layout == "lattice":
            poses = lattice_crowd(rng, m, spacing=7.5)
            f = np.zeros(m) if prm.k_f == 0.0 else rng.choice([0.0, 10.0, 50.0], m)
        else:
            poses = random_crowd(rng, m)
            f = rng.uniform(0, 60, m)
        lengths = rng.choice([1.5, 3.0, 4.5], m)
        for ln in (None, lengths):
            want = dense_blocking(poses, f, prm, ln)
            got = blocking_graph(poses, f, prm, ln)
            np.testing.assert_array_equal(got.toarray(), want)
            np.testing.assert_array_equal(blocking_pairs(poses, f, prm, ln), want)
            np.testing.assert_array_equal(got.blocked(), want.any(axis=1))
            for cycles in (False, True):
                assert deadlocked(got, cycles) == dense_deadlocked(want, cycles)
                assert deadlocked(want, cycles) == dense_deadlocked(want, cycles)  # dense input too
    if layout == "lattice" and m >= 7:
        # pairs exactly at 7.5 m do not block (strict <); the tree must still have offered them: one
        # step closer and they do
        prm = SafetyParams(cone=math.pi, k_f=0.0)
        assert not dense_blocking(poses, np.zeros(m), prm).any()
        closer = poses.copy()
        closer[:, :2] = (poses[:, :2] + 1000.0) * (1 - 1e-12)  # every distance a few ulps below 7.5 m
        want = dense_blocking(closer, np.zeros(m), prm)
        assert want.any()
        np.testing.assert_array_equal(blocking_graph(closer, np.zeros(m), prm).toarray(), want)


def test_deadlocks_of_random_graphs_match_the_dense_reference() -> None:
    rng = np.random.default_rng(7)
    for m in (2, 5, 30, 150, 299):
        for density in (0.5 / m, 2.0 / m, 0.3):
            B = rng.random((m, m)) < density
            np.fill_diagonal(B, False)
            g = Blocking.from_dense(B)
            assert g.nnz == B.sum()
            np.testing.assert_array_equal(g.toarray(), B)
            for cycles in (False, True):
                assert deadlocked(g, cycles) == dense_deadlocked(B, cycles)
            i, j = np.argwhere(B)[0] if B.any() else (0, 0)
            assert g[int(i), int(j)] == bool(B[i, j])


@pytest.mark.parametrize("m", SIZES)
def test_overlaps_and_min_separation_match_the_dense_reference(m: int) -> None:
    rng = np.random.default_rng(m)
    frames = np.stack([random_crowd(rng, m, spread=2.0) for _ in range(4)])
    # a lattice of 3 m x 2 m rectangles exactly 3 m apart: edges touch, which is no overlap
    touching = lattice_crowd(rng, m, spacing=3.0)
    touching[:, 2] = 0.0
    frames = np.concatenate([frames, touching[None]])
    foot = np.column_stack([rng.choice([1.5, 3.0, 4.5], m), rng.choice([1.0, 2.0], m)])
    foot[rng.random(m) < 0.1] = 0.0  # a few point robots: they overlap nothing
    for fp in (foot, np.tile([3.0, 2.0], (m, 1))):
        want = dense_overlaps(frames, fp)
        assert overlap_steps(frames, fp) == want
        assert pair_pass(frames, fp) == (want, dense_min_separation(frames))
    assert overlap_steps(touching[None], np.tile([3.0, 2.0], (m, 1))) == 0
    assert min_separation(frames) == dense_min_separation(frames)  # bit for bit, not approximately
    assert nearest_distance(touching) == dense_min_separation(touching[None])
    assert m < 7 or nearest_distance(touching) == 3.0
    if m > 20:
        assert dense_overlaps(frames[:4], foot) > 0  # the random crowds are dense enough to overlap


def test_candidate_pairs_hold_every_pair_within_the_radius() -> None:
    rng = np.random.default_rng(3)
    for m in (SMALL, 200):
        xy = lattice_crowd(rng, m, spacing=2.5)[:, :2]
        i, j = candidate_pairs(xy, 2.5)
        a, b = np.triu_indices(m, k=1)
        within = np.hypot(*(xy[a] - xy[b]).T) <= 2.5
        got = set(zip(i.tolist(), j.tolist(), strict=True))
        assert {(int(p), int(q)) for p, q in zip(a[within], b[within], strict=True)} <= got
        assert np.all(i < j)
        assert np.all(np.diff(i * m + j) > 0)  # sorted as triu_indices lists them


def test_start_conflicts_and_guard_pairs_match_all_pairs() -> None:
    rng = np.random.default_rng(11)
    m = 250
    poses = random_crowd(rng, m, spread=2.5)
    dims = np.column_stack([rng.choice([1.5, 3.0], m), rng.choice([1.0, 2.0], m)])
    found = start_conflicts(poses, dims)
    i, j = np.triu_indices(m, k=1)
    from formationlab.core.shapes import footprint_corners, polygon_distance

    corners = footprint_corners(poses, dims)
    hit = polygon_distance(corners[i], corners[j]) <= 0.0
    assert found == [f"vehicles {a} and {b}" for a, b in zip(i[hit], j[hit], strict=True)]
    assert found  # the crowd has overlapping starts
    guard = Guard(0.25, GuardSettings())
    reach = 0.5 * np.hypot(dims[:, 0], dims[:, 1]) + rng.uniform(0, 1, m)
    pi, pj = guard._pairs(poses, reach, np.ones(m, dtype=bool))
    gap = reach + guard.settings.margin
    near = np.hypot(*(poses[i, :2] - poses[j, :2]).T) <= gap[i] + gap[j]
    np.testing.assert_array_equal(pi, i[near])
    np.testing.assert_array_equal(pj, j[near])


def test_memory_per_step_is_linear_in_the_robots() -> None:
    """20,000 robots: an N x N boolean alone would take 400 MB; the neighbour lists take a few MB."""
    rng = np.random.default_rng(5)
    m = 20_000
    poses = random_crowd(rng, m, spread=8.0)
    f = rng.uniform(0, 30, m)
    foot = np.tile([3.0, 2.0], (m, 1))
    tracemalloc.start()
    try:
        g = blocking_graph(poses, f, SafetyParams(close_range=5.0))
        deadlocked(g, cycles=True)
        deadlocked(g, cycles=False)
        pair_pass(poses[None], foot)
        start_conflicts(poses, foot)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert g.nnz > 0
    assert peak < 60e6, f"peak {peak / 1e6:.0f} MB"


def test_lower_bound_on_neighbour_lists_matches_the_dense_reference() -> None:
    from formationlab.results.bounds import _perfect_matching, establishment_lower_bound, reachable

    rng = np.random.default_rng(2)
    m = 60  # above SMALL: the neighbour-list path
    assert m >= SMALL
    t = np.arange(0.0, 120.0, 0.5)
    slots0 = 10.0 * np.column_stack([np.arange(m) % 8, np.arange(m) // 8]).astype(float)
    slots = slots0[None] + np.outer(t, [0.4, 0.0])[:, None, :]
    for spread, omega in ((40.0, 0.4), (120.0, 0.4), (60.0, math.inf)):
        start = np.column_stack([rng.uniform(-spread, spread, (m, 2)) + 35.0, rng.uniform(-3, 3, m)])
        want = math.inf
        for k in range(t.size):
            if _perfect_matching(reachable(start, t[k : k + 1], slots[k : k + 1], 3.0, 2.0, 0.5, omega)[0]):
                want = float(t[k])
                break
        got = establishment_lower_bound(start, t, slots, 3.0, 2.0, 0.5, omega)
        assert got == want
        assert 0.0 < got < math.inf
    assert establishment_lower_bound(start, t[:4], slots[:4], 3.0, 2.0, 0.5, 0.4) == math.inf


def _placed_by_all_pairs(scenario, rng: np.random.Generator) -> np.ndarray:
    """The start placement checked against every placed vehicle (the reference of the cell grid)."""
    x0, x1, y0, y1 = scenario.region
    rho = 0.5 * np.hypot(*scenario.vehicle_footprints.T)
    pts: list[np.ndarray] = []
    while len(pts) < scenario.n_vehicles:
        p = np.array([rng.uniform(x0, x1), rng.uniform(y0, y1)])
        k = len(pts)
        if pts:
            d = np.hypot(*(np.asarray(pts) - p).T)
            if d.min() < scenario.min_start_separation or (d <= rho[:k] + rho[k]).any():
                continue
        if scenario.site - float(np.abs(p).max()) <= rho[k]:
            continue
        pts.append(p)
    return np.column_stack([np.asarray(pts), rng.uniform(-np.pi, np.pi, scenario.n_vehicles)])


@pytest.mark.parametrize(("name", "count"), [("swarm-1k", 120), ("mixed-sizes", 7)])
def test_start_placement_on_cells_matches_all_pairs(name: str, count: int) -> None:
    import formationlab as fl
    from formationlab.sim.build import swarm_initial_poses

    over = {"vehicles.count": count, "initial.x": [-80.0, 80.0], "initial.y": [-80.0, 80.0]}
    scenario = fl.load_scenario(name, overrides=over if name == "swarm-1k" else {})
    for seed in (0, 1):
        got = swarm_initial_poses(scenario, np.random.default_rng(seed))
        np.testing.assert_array_equal(got, _placed_by_all_pairs(scenario, np.random.default_rng(seed)))


# -- Verlet lists over the samples of a run (the judging passes) -----------------------------------


def drifting_crowd(rng: np.random.Generator, m: int, frames: int, step: float) -> np.ndarray:
    """A crowd whose robots each move up to ``step`` a frame in their own direction (and turn a little)."""
    start = random_crowd(rng, m, spread=2.5)
    heading = rng.uniform(-math.pi, math.pi, m)
    speed = rng.uniform(0.0, step, m)
    k = np.arange(frames)[:, None]
    out = np.repeat(start[None], frames, axis=0)
    out[..., 0] += k * speed * np.cos(heading)
    out[..., 1] += k * speed * np.sin(heading)
    out[..., 2] += 0.05 * k * rng.uniform(-1, 1, m)
    return out


def test_a_verlet_list_holds_every_pair_within_its_radius_while_points_move() -> None:
    rng = np.random.default_rng(21)
    for m, step in ((SMALL, 0.1), (150, 0.05), (150, 2.0)):
        frames = drifting_crowd(rng, m, 40, step)
        lists = VerletPairs(3.0, 1.0)
        for frame in frames:
            i, j = lists.pairs(frame)
            assert (i < j).all()
            assert np.all(np.diff(i * m + j) > 0)  # sorted, as candidate_pairs gives them
            a, b = np.triu_indices(m, k=1)
            close = np.hypot(*(frame[a, :2] - frame[b, :2]).T) <= 3.0
            listed = set(zip(i.tolist(), j.tolist(), strict=True))
            assert set(zip(a[close].tolist(), b[close].tolist(), strict=True)) <= listed
        if step < 1.0:
            assert lists.rebuilds <= 10  # the list served several frames
        else:
            assert lists.rebuilds == 40  # each frame moves some robot more than half the skin
    with pytest.raises(ValueError, match=r"skin = 0\.0"):
        VerletPairs(1.0, 0.0)


def test_a_list_kept_beyond_half_its_skin_misses_pairs() -> None:
    """Why the list is rebuilt: two robots that each moved over half the skin towards each other meet."""
    a = np.array([[0.0, 0.0, 0.0], [5.5, 0.0, 0.0]] + [[100.0 + 10 * k, 0.0, 0.0] for k in range(SMALL)])
    b = a.copy()
    b[0, 0], b[1, 0] = 1.25, 4.25  # 3 m apart now, 5.5 m at the build (beyond radius + skin)
    lists = VerletPairs(3.0, 2.0)
    lists.pairs(a)
    assert (0, 1) not in set(zip(*map(np.ndarray.tolist, lists._pairs), strict=True))
    assert (0, 1) in set(zip(*map(np.ndarray.tolist, lists.pairs(b)), strict=True))  # rebuilt: found
    assert lists.rebuilds == 2


@pytest.mark.parametrize("m", [SMALL, 150])
def test_judging_on_verlet_lists_matches_the_dense_reference_on_a_moving_crowd(m: int) -> None:
    rng = np.random.default_rng(m + 1)
    frames = drifting_crowd(rng, m, 30, 0.4)
    foot = np.column_stack([rng.choice([0.6, 1.5, 3.0], m), rng.choice([0.4, 1.0], m)])
    want = dense_overlaps(frames, foot)
    assert want > 0  # the crowd is dense enough to overlap
    assert pair_pass(frames, foot) == (want, dense_min_separation(frames))
    # the steps between the samples: the same count as a neighbour list of each step alone
    frames = drifting_crowd(rng, m, 30, 1.5)  # fast: robots pass through each other between samples
    t = np.arange(frames.shape[0]) * 0.5
    cmds = np.zeros((frames.shape[0] - 1, m, 2))
    cmds[..., 0] = np.hypot(*np.diff(frames[..., :2], axis=0).transpose(2, 0, 1)) / 0.5
    held = frames.copy()  # poses that follow the commands exactly (straight lines, headings held)
    for k in range(cmds.shape[0]):
        held[k + 1] = summary.unicycle_step(held[k], cmds[k], 0.5)
    rho = 0.5 * np.hypot(foot[:, 0], foot[:, 1])
    solid = (foot > 0).all(axis=1)
    alone = sum(
        summary._step_touches(held[k], held[k + 1], cmds[k], 0.5, foot, rho, solid, None)
        for k in range(cmds.shape[0])
    )
    assert inside_steps(t, held, cmds, foot) == alone
    assert alone >= 3
