"""A lower bound on a swarm run's establishment time that no run can beat (docs/theory.md §8.10).

A vehicle obeys (2.1) with a speed ``v`` in ``[-v_rev, v_max]`` and a turn rate ``|omega| <= omega_max``
(for bicycle steering ``omega_max = v_max tan(gamma_max) / L_v``). :func:`reach_distance` bounds how far
such a vehicle can get along a fixed direction within ``t``, from the angle between its start heading and
that direction. :func:`establishment_lower_bound` turns this into a bound on the first sample at which
every vehicle can be within ``radius`` of a distinct slot: with any heading, any one-to-one assignment
(also one that changes over time) and slots that jump at a formation change.
"""

from __future__ import annotations

import math
import types
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import maximum_bipartite_matching
from scipy.spatial import cKDTree

from formationlab._typing import BoolArray, FloatArray, IntArray
from formationlab.core import assignment as _assignment
from formationlab.core.assignment import flip_paths, unmatched_roots
from formationlab.core.geometry import wrap_angle
from formationlab.core.neighbours import SMALL
from formationlab.results.trajectory import Trajectory

__all__ = ["establishment_lower_bound", "reach_distance", "reachable", "swarm_lower_bound"]

#: Pairs ``(vehicle, slot)`` times samples evaluated at once.
_CHUNK = 200_000
#: Slots per vehicle in the first, small graph of a sample (:func:`_nearest_pairs`).
_NEAREST = 12


def _clip(x: FloatArray, lo: FloatArray | float, hi: FloatArray | float) -> FloatArray:
    return np.minimum(np.maximum(x, lo), hi)


def reach_distance(
    t: ArrayLike, angle: ArrayLike, v_max: float, v_rev: float, omega_max: float
) -> FloatArray:
    """Upper bound ``D(t, a)`` on the displacement along a direction ``a`` radians off the start heading.

    Any admissible control (``-v_rev <= v <= v_max``, ``|omega| <= omega_max``) moves the vehicle, within
    time ``t``, by at most ``D`` along a direction whose angle to the start heading is ``a`` (any real;
    it is wrapped). ``D`` is the integral over ``[0, t]`` of the larger of ``v_max cos+ max(|a| - omega_max
    s, 0)`` (driving forwards, the heading turned towards the direction as fast as it can) and ``v_rev cos+
    max(pi - |a| - omega_max s, 0)`` (reversing); docs/theory.md §8.10 gives the proof and this closed form.

    Parameters
    ----------
    t : array_like
        Times [s], ``>= 0``.
    angle : array_like
        Angle between the start heading and the direction [rad]; broadcast with ``t``.
    v_max, v_rev : float
        Largest forward and reverse speed [m/s], ``>= 0`` (not both 0).
    omega_max : float
        Largest turn rate [rad/s], ``> 0`` (``inf``: the vehicle turns at once).

    Returns
    -------
    ndarray
        ``D`` [m], the broadcast shape of ``t`` and ``angle``.
    """
    if not (v_max >= 0 and v_rev >= 0 and v_max + v_rev > 0 and omega_max > 0):
        raise ValueError(
            f"v_max = {v_max}, v_rev = {v_rev}, omega_max = {omega_max}: "
            "speeds >= 0 (not both 0) and omega_max > 0 are required"
        )
    tt = np.asarray(t, dtype=float)
    a = np.abs(wrap_angle(angle))
    vf, vb = float(v_max), float(v_rev)
    if vb > vf:  # reversing is the faster way: the same integral with the roles and the angle swapped
        vf, vb, a = vb, vf, np.pi - a
    if math.isinf(omega_max):
        out: FloatArray = np.broadcast_to(vf * tt, np.broadcast(tt, a).shape).copy()
        return out
    x = omega_max * tt  # the integral runs over the turned angle x = omega_max s
    m = np.minimum(a, np.pi - a)  # the first of the two angle bounds to reach 0
    delta = np.arctan2((vf - vb) * np.sin(a), (vf + vb) * np.cos(a))
    x_star = _clip(delta - np.pi / 2, 0.0, m)  # reversing is the better bound before x_star
    x_c = _clip(a - np.arccos(vb / vf), m, a)  # a > pi/2: reversing straight back until x_c
    y1 = _clip(x, 0.0, x_star)
    y2 = _clip(x, x_star, m)
    y3 = _clip(x, m, x_c)
    y4 = _clip(x, x_c, a)
    y5 = np.maximum(x, a)
    integral = (
        vb * (np.sin(a) - np.sin(a + y1))  # reversing, heading turning towards the back
        + vf * (np.sin(a - x_star) - np.sin(a - y2))  # forwards, heading turning towards the direction
        + vb * (y3 - m)  # reversing straight back
        + vf * (np.sin(a - x_c) - np.sin(a - y4))  # forwards again, still turning
        + vf * (y5 - a)  # forwards, aligned
    )
    out = np.asarray(integral / omega_max, dtype=float)
    return out


def reachable(
    start: FloatArray,
    t: FloatArray,
    slots: FloatArray,
    radius: float,
    v_max: float,
    v_rev: float,
    omega_max: float,
) -> BoolArray:
    """``R[k, i, j]``: whether vehicle ``i`` may be within ``radius`` of slot ``j`` at time ``t[k]``.

    False means no admissible control can bring it there (docs/theory.md §8.10).

    Parameters
    ----------
    start : ndarray, shape (N, 3)
        Start poses.
    t : ndarray, shape (K,)
        Times since the start.
    slots : ndarray, shape (K, M, 2)
        Slot positions at those times.
    """
    p0 = start[:, :2]
    d = slots[:, None, :, :] - p0[None, :, None, :]  # (K, N, M, 2)
    dist = np.hypot(d[..., 0], d[..., 1])
    angle = np.arctan2(d[..., 1], d[..., 0]) - start[None, :, None, 2]
    reach = reach_distance(t[:, None, None], angle, v_max, v_rev, omega_max)
    # a margin far above rounding keeps a vehicle that drives straight at v_max inside
    out: BoolArray = reach + 1e-9 * (1.0 + dist) >= dist - radius
    return out


def _perfect_matching(r: BoolArray) -> bool:
    """Whether the bipartite graph ``r`` (N vehicles, N slots) has a matching that covers every vehicle."""
    if not (r.any(axis=1).all() and r.any(axis=0).all()):
        return False
    match = maximum_bipartite_matching(csr_matrix(r.astype(np.int8)), perm_type="column")
    return bool((match >= 0).all())


def establishment_lower_bound(
    start: FloatArray,
    t: FloatArray,
    slots: FloatArray,
    radius: float,
    v_max: float,
    v_rev: float,
    omega_max: float,
) -> float:
    """The first sample time at which some one-to-one assignment lets every vehicle be within ``radius``.

    No run from these start poses, under these limits, has all vehicles within ``radius`` of distinct
    slots (the recorded slots of each sample, so a formation change is included) at an earlier sample;
    ``inf`` if no sample qualifies. Arguments as in :func:`reachable`; ``slots`` is (T, N, 2).
    """
    n = start.shape[0]
    if n == 0:
        return 0.0
    if n >= SMALL:
        return _sparse_lower_bound(start, t, slots, radius, v_max, v_rev, omega_max)
    chunk = max(1, _CHUNK // (n * n))
    for k0 in range(0, t.shape[0], chunk):
        r = reachable(start, t[k0 : k0 + chunk], slots[k0 : k0 + chunk], radius, v_max, v_rev, omega_max)
        for k in range(r.shape[0]):
            if _perfect_matching(r[k]):
                return float(t[k0 + k])
    return math.inf


def _grow_matching(
    indptr: IntArray, indices: IntArray, slot: IntArray, robot: IntArray, queue: IntArray
) -> tuple[int, int]:
    """Grow the matching ``slot``/``robot`` (-1: unmatched) to a maximum one of the graph in CSR form.

    Row ``i`` of ``(indptr, indices)`` lists the slots vehicle ``i`` may take. Each round grows a
    breadth-first forest from all unmatched vehicles at once, each slot reached at most once a round, and
    flips one augmenting path per tree that reaches an unmatched slot; the matching is maximum when a round
    finds none (Berge). A matching at hand (the last sample's) leaves few vehicles to grow from, where a
    solver that starts from nothing redoes all of them.

    Returns the number of matched vehicles and ``size``: when the matching is not perfect, ``queue[:size]``
    are the vehicles that the last round reached from the unmatched ones by alternating paths. Every slot
    they may take is matched to one of them, so they are more than their slots (Hall's condition fails).
    """
    m = slot.shape[0]
    n = robot.shape[0]
    seen = np.empty(n, dtype=np.bool_)
    via = np.empty(n, dtype=np.int64)  # per slot: the vehicle that reached it
    root = np.empty(m, dtype=np.int64)
    done = np.empty(m, dtype=np.int64)  # per root: the unmatched slot its tree reached, or -1
    while True:
        seen[:] = False
        done[:] = -1
        size = unmatched_roots(slot, root, queue)
        if size == 0:
            return m, 0
        free = size
        head = 0
        while head < size:
            u = queue[head]
            head += 1
            r = root[u]
            if done[r] >= 0:
                continue
            for q in range(indptr[u], indptr[u + 1]):
                j = indices[q]
                if seen[j]:
                    continue
                seen[j] = True
                via[j] = u
                w = robot[j]
                if w < 0:
                    done[r] = j
                    break
                root[w] = r
                queue[size] = w
                size += 1
        if flip_paths(done, via, slot, robot) == 0:
            return m - free, size


_compiled: list[Callable[..., tuple[int, int]] | None] = []


def _matcher(compiled: bool) -> Callable[..., tuple[int, int]] | None:
    """:func:`_grow_matching` compiled by numba; None when not asked for or numba is not installed."""
    if not compiled:
        return None
    if not _compiled:
        try:
            import numba
        except ImportError:
            _compiled.append(None)
        else:
            from formationlab.control.swarm.kernel import cache_name

            inline = numba.njit(cache=True, inline="always")
            env = {"unmatched_roots": inline(unmatched_roots), "flip_paths": inline(flip_paths)}
            fn = types.FunctionType(_grow_matching.__code__, {**_grow_matching.__globals__, **env})
            # named with the digest of core/assignment.py, whose two helpers it inlines (numba's cache
            # checks this file only)
            _compiled.append(
                numba.njit(cache=True, nogil=True)(cache_name(fn, "_grow_matching", _assignment))
            )
    return _compiled[0]


def _reachable_pairs(
    which: IntArray,
    start: FloatArray,
    here: FloatArray,
    slot_tree: cKDTree,
    tk: float,
    r_max: float,
    limits: tuple[float, float, float, float],
) -> tuple[IntArray, IntArray]:
    """The pairs (vehicle in ``which``, slot) of :func:`reachable` at time ``tk``, decided value for value.

    Only pairs within ``r_max`` are listed (a k-d tree); :func:`_keep_reachable` decides each.
    """
    pairs = cKDTree(start[which, :2]).sparse_distance_matrix(slot_tree, r_max, output_type="ndarray")
    i = which[pairs["i"]]
    j = pairs["j"].astype(np.int64)
    del pairs
    return _keep_reachable(i, j, start, here, tk, limits)


def _nearest_pairs(
    start: FloatArray,
    slot_tree: cKDTree,
    here: FloatArray,
    tk: float,
    r_max: float,
    limits: tuple[float, float, float, float],
    many: IntArray,
) -> tuple[IntArray, IntArray, BoolArray]:
    """The reachable pairs among each vehicle's ``many[i]`` nearest slots within ``r_max``.

    A subgraph of :func:`_reachable_pairs`'s, and ``complete``: the vehicles whose nearest slots within
    ``r_max`` were all listed (fewer than asked for), whose pairs are therefore all their reachable ones.
    """
    m = here.shape[0]
    parts_i, parts_j = [], []
    complete = np.zeros(start.shape[0], dtype=bool)
    for k in np.unique(many):
        which = np.flatnonzero(many == k)
        _, jj = slot_tree.query(start[which, :2], k=int(k), distance_upper_bound=r_max)
        jj = np.asarray(jj, dtype=np.int64).reshape(which.size, int(k))
        found = jj < m  # a missing neighbour comes as index M
        complete[which] = ~found[:, -1] | (k >= m)
        parts_i.append(np.broadcast_to(which[:, None], jj.shape)[found])
        parts_j.append(jj[found])
    i, j = _keep_reachable(np.concatenate(parts_i), np.concatenate(parts_j), start, here, tk, limits)
    return i, j, complete


def _keep_reachable(
    i: IntArray, j: IntArray, start: FloatArray, here: FloatArray, tk: float, limits: tuple[float, ...]
) -> tuple[IntArray, IntArray]:
    """The candidate pairs (vehicle ``i``, slot ``j``) that pass :func:`reachable`'s test at ``tk``.

    Every vehicle can turn to any direction within ``pi / omega_max`` and then drive at
    ``max(v_max, v_rev)``, so :func:`reach_distance` is at least that speed times ``t - pi / omega_max``;
    pairs closer than that plus ``radius`` are reachable, and only the ring beyond it takes the test.
    """
    radius, v_max, v_rev, omega_max = limits
    d = here[j] - start[i, :2]
    dist = np.hypot(d[:, 0], d[:, 1])
    turn = math.pi / omega_max if math.isfinite(omega_max) else 0.0
    sure = max(v_max, v_rev) * max(tk - turn, 0.0) * (1.0 - 1e-12)  # far above the formula's rounding
    ring = np.flatnonzero(dist - radius > sure)
    angle = np.arctan2(d[ring, 1], d[ring, 0]) - start[i[ring], 2]
    reach = reach_distance(tk, angle, v_max, v_rev, omega_max)
    ok = np.ones(i.size, dtype=bool)
    ok[ring] = reach + 1e-9 * (1.0 + dist[ring]) >= dist[ring] - radius
    return i[ok], j[ok]


def _slot_drift(slots: FloatArray) -> FloatArray:
    """``D[k]``: every slot of sample ``k`` lies within ``D[k]`` of one of sample 0 and the other way round.

    The slots are a set: a recorded slot that jumps because two vehicles swapped their slots is measured
    by its distance to the nearest slot of the other sample (:func:`_step_drift`). Each step's bound is
    summed and widened far above the rounding of the sum; NaN where a slot is not finite.
    """
    steps = np.zeros(slots.shape[0])
    for k in range(1, slots.shape[0]):
        steps[k] = _step_drift(np.asarray(slots[k - 1], dtype=float), np.asarray(slots[k], dtype=float))
    out: FloatArray = np.cumsum(steps) * (1.0 + 1e-9)
    return out


def _step_drift(before: FloatArray, after: FloatArray) -> float:
    """A bound on the Hausdorff distance between two samples' slot sets.

    Each slot's own move bounds its distance to the other set; the slots that moved far more than most
    (vehicles that swapped slots: each takes a place another left) are measured to the nearest of those
    slots in the other sample instead, also a bound, as the nearest of all can only be nearer.
    """
    d = after - before
    moved = np.hypot(d[:, 0], d[:, 1])
    if moved.size == 0 or not np.isfinite(moved).all():
        return math.nan if moved.size else 0.0
    far = np.flatnonzero(moved > 4.0 * float(np.median(moved)) + 1e-9)
    if far.size == 0:
        return float(moved.max())
    rest = float(np.delete(moved, far).max()) if far.size < moved.size else 0.0
    return max(rest, _set_distance(after[far], before[far]), _set_distance(before[far], after[far]))


def _set_distance(points: FloatArray, others: FloatArray) -> float:
    """The largest distance from one of ``points`` to the nearest of ``others``."""
    if points.shape[0] > 64:
        return float(cKDTree(others).query(points)[0].max()) * (1.0 + 1e-12)
    d = points[:, None, :] - others[None, :, :]
    return float(np.hypot(d[..., 0], d[..., 1]).min(axis=1).max())


class _Gap:
    """How far beyond ``r_max`` the farthest vehicle's nearest slot, or slot's nearest vehicle, lies.

    The vehicles and slots that were farthest at the last full look are tried first (a gap of any one of
    them lets :func:`_skip_to` skip); only when none of them is beyond are all looked at.
    """

    #: Vehicles and slots tried first.
    FEW = 32

    def __init__(self, p0: FloatArray, vehicles: cKDTree) -> None:
        self.p0 = p0
        self.vehicles = vehicles
        few = np.arange(min(self.FEW, p0.shape[0]))
        self.few_vehicles, self.few_slots = few, few.copy()

    def beyond(self, here: FloatArray, r_max: float) -> tuple[float, cKDTree | None]:
        """``(gap, tree of the slots)``; the tree only when every vehicle and slot was looked at."""
        p = self.p0[self.few_vehicles]
        d = here[None, :, :] - p[:, None, :]
        near_slot = np.hypot(d[..., 0], d[..., 1]).min(axis=1)
        near_vehicle = self.vehicles.query(here[self.few_slots])[0]
        gap = max(float(near_slot.max()), float(near_vehicle.max())) - r_max
        if gap > 0:
            return gap, None
        slot_tree = cKDTree(here)
        near_slot = slot_tree.query(self.p0)[0]
        near_vehicle = self.vehicles.query(here)[0]
        few = min(self.FEW, near_slot.size)
        self.few_vehicles = np.argpartition(near_slot, -few)[-few:]
        self.few_slots = np.argpartition(near_vehicle, -few)[-few:]
        return max(float(near_slot.max()), float(near_vehicle.max())) - r_max, slot_tree


def _skip_to(k: int, gap: float, t: FloatArray, reach: FloatArray) -> int:
    """The first sample after ``k`` at which the ``gap`` of sample ``k`` may have closed.

    ``gap`` is how far beyond ``r_max`` of sample ``k`` the farthest vehicle's nearest slot (or slot's
    nearest vehicle) lies; ``reach[k]`` bounds how much nearer it can get by sample ``k`` (the slots'
    drift plus the growth of ``r_max``), nondecreasing. Until ``reach`` has grown by ``gap`` (less a
    margin far above rounding) the sample's cheap test still fails, so those samples are skipped.
    """
    margin = 1e-6 * (1.0 + abs(float(reach[-1])) + abs(float(t[-1])))
    if not (math.isfinite(gap) and math.isfinite(float(reach[-1]))) or gap <= margin:
        return k + 1
    return max(k + 1, int(np.searchsorted(reach, reach[k] + gap - margin, side="left")))


def _match(
    i: IntArray,
    j: IntArray,
    n: int,
    warm: IntArray,
    queue: IntArray,
    grow: Callable[..., tuple[int, int]] | None,
) -> tuple[bool, IntArray, int]:
    """A maximum matching of the pairs ``(i, j)``: ``(perfect, slot of each vehicle, size)``.

    It grows from the pairs of ``warm`` (vehicle -> slot) that are among ``(i, j)``; when it is not
    perfect, ``queue[:size]`` are the vehicles reached by alternating paths from the unmatched ones (more
    than the slots they may take: Hall's condition fails on this graph).
    """
    graph = csr_matrix((np.ones(i.size, dtype=np.int8), (i, j)), shape=(n, n))
    if grow is None:  # without numba: scipy's Hopcroft-Karp, then one round as written for the set
        slot = maximum_bipartite_matching(graph, perm_type="column").astype(np.int64)
        if bool((slot >= 0).all()):
            return True, slot, 0
    else:
        kept = j == warm[i]  # the last matching's pairs that are still reachable
        slot = np.full(n, -1, dtype=np.int64)
        slot[i[kept]] = j[kept]
    robot = np.full(n, -1, dtype=np.int64)
    robot[slot[slot >= 0]] = np.flatnonzero(slot >= 0)
    indptr, indices = graph.indptr.astype(np.int64), graph.indices.astype(np.int64)
    matched, size = (grow or _grow_matching)(indptr, indices, slot, robot, queue)
    return matched == n, slot, size


def _sparse_lower_bound(
    start: FloatArray,
    t: FloatArray,
    slots: FloatArray,
    radius: float,
    v_max: float,
    v_rev: float,
    omega_max: float,
    *,
    compiled: bool = True,
) -> float:
    """:func:`establishment_lower_bound` on neighbour lists: the same answer, memory O(pairs in reach).

    No vehicle gets farther than ``max(v_max, v_rev) t`` within ``t``, so only the pairs (vehicle, slot)
    within ``radius`` plus that distance (and a margin far above rounding) can be reachable
    (:func:`_reachable_pairs`). A sample is ruled out, in order of cost, when

    - some vehicle or some slot has no such pair; the samples until that gap can have closed (the slots'
      drift and the growth of the distance, :func:`_skip_to`) are skipped unseen;
    - the vehicles that ruled out an earlier sample by Hall's condition (more vehicles than slots they
      may take, found by :func:`_grow_matching`) still may take fewer slots than they are.

    Otherwise a matching decides (:func:`_decide`), grown from the last sample's (the first from vehicle
    ``i`` on slot ``i``, the run's own assignment) on each vehicle's nearest reachable slots, more of them
    only for the vehicles that Hall's condition is tested on. Each rule is exact, so the first sample that
    none rules out is the answer of the dense reference.
    """
    n = start.shape[0]
    p0 = start[:, :2]
    vehicles = cKDTree(p0)
    fastest = max(float(v_max), float(v_rev))
    limits = (float(radius), float(v_max), float(v_rev), float(omega_max))
    grow = _matcher(compiled)
    warm = np.arange(n, dtype=np.int64)  # vehicle -> slot of the last maximum matching (-1: none)
    queue = np.empty(n, dtype=np.int64)
    hall = np.empty(0, dtype=np.int64)  # the vehicles of the last sample ruled out by a matching
    reach = _slot_drift(slots) + fastest * (1.0 + 1e-6) * np.asarray(t, dtype=float)
    gaps = _Gap(p0, vehicles)
    k = 0
    while k < t.shape[0]:
        tk = float(t[k])
        r_max = (fastest * tk + radius) * (1.0 + 1e-6) + 1e-6
        here = np.asarray(slots[k], dtype=float)
        far, slot_tree = gaps.beyond(here, r_max)
        if far > 0:
            k = _skip_to(k, far, t, reach)
            continue
        assert slot_tree is not None
        if hall.size:
            _, j = _reachable_pairs(hall, start, here, slot_tree, tk, r_max, limits)
            if np.unique(j).size < hall.size:
                k += 1
                continue
        done, slot, size = _decide(start, here, slot_tree, tk, r_max, limits, warm, queue, grow)
        if done:
            return tk
        warm, hall = slot, np.sort(queue[:size])
        k += 1
    return math.inf


def _decide(
    start: FloatArray,
    here: FloatArray,
    slot_tree: cKDTree,
    tk: float,
    r_max: float,
    limits: tuple[float, float, float, float],
    warm: IntArray,
    queue: IntArray,
    grow: Callable[..., tuple[int, int]] | None,
) -> tuple[bool, IntArray, int]:
    """Whether every vehicle can be matched to a reachable slot at ``tk``; see :func:`_sparse_lower_bound`.

    The graph starts with each vehicle's :data:`_NEAREST` nearest reachable slots; while its maximum
    matching is not perfect, the vehicles reached by alternating paths from the unmatched ones get four
    times as many, until it is perfect (the sample qualifies: the graph is part of the whole one) or those
    vehicles have all their reachable slots listed and are still more than them (Hall's condition fails
    on the whole graph: it does not). Returns ``(qualifies, matching, size)``; when it does not qualify,
    ``queue[:size]`` are those vehicles.
    """
    n, m = start.shape[0], here.shape[0]
    many = np.full(n, min(_NEAREST, m), dtype=np.int64)
    i, j, complete = _nearest_pairs(start, slot_tree, here, tk, r_max, limits, many)
    few = _few_slots(i, j, complete, n, warm, queue, grow)
    if few:
        return False, warm, few
    while True:
        done, slot, size = _match(i, j, n, warm, queue, grow)
        if done:
            return True, slot, 0
        hall = queue[:size]
        grow_these = hall[~complete[hall]]
        if grow_these.size == 0:
            return False, slot, size
        many[grow_these] = np.minimum(4 * many[grow_these], m)
        warm = slot
        i, j, complete = _nearest_pairs(start, slot_tree, here, tk, r_max, limits, many)


def _few_slots(
    i: IntArray,
    j: IntArray,
    complete: BoolArray,
    n: int,
    warm: IntArray,
    queue: IntArray,
    grow: Callable[..., tuple[int, int]] | None,
) -> int:
    """Hall's condition on the vehicles with all their reachable slots listed (few slots, far away).

    Their pairs are their whole neighbourhoods, so a set of them with fewer slots than vehicles rules the
    sample out. Returns the size of such a set, left in ``queue[:size]`` (0: none among them).
    """
    keep = complete[i]
    if not keep.any():
        return 0
    _, slot, size = _match(i[keep], j[keep], n, warm, queue, grow)
    if not (complete & (slot < 0)).any():
        return 0
    # the trees of the unmatched vehicles among them (the others have no pairs here: trees of one)
    hall = queue[:size][complete[queue[:size]]]
    queue[: hall.size] = hall
    return int(hall.size)


def swarm_lower_bound(result: Trajectory) -> float:
    """:func:`establishment_lower_bound` of a recorded swarm run (its start poses, slots and limits).

    The limits come from ``result.meta``: ``v_max``, ``omega_max`` (the run's turn-rate bound; none
    recorded means no limit) and ``v_rev`` (the release speed; none recorded means ``v_max``, which can
    only lower the bound).
    """
    meta = result.meta
    v_max = float(meta["v_max"])
    return establishment_lower_bound(
        result.poses[0],
        result.t,
        np.asarray(result["slots"], dtype=float),
        float(meta["radius"]),
        v_max,
        float(meta.get("v_rev", v_max)),
        float(meta.get("omega_max", math.inf)),
    )
