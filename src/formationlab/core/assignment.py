"""Assignment of robots to formation slots (section 4, eqs. (4.2)-(4.3); docs/theory.md §8.2).

* ``nearest``: the chapter's rule (4.3), each robot takes its nearest slot. It can give two robots the same
  slot (erratum E10); the duplicates are reported.
* ``hungarian`` (default): one robot per slot with the least total distance (``linear_sum_assignment``).
* ``bottleneck``: one robot per slot with the least largest distance, which bounds the time to establish
  the formation; among those, the least total distance.
* ``given``: robot r takes slot r, as a high-level planner may prescribe (used to stage a head-on pair).

Up to :data:`EXACT_MAX` robots every rule works on the dense ``m x m`` distance matrix and is exact. Above
it no dense matrix is formed (10,000 robots would need 800 MB and the exact least-total assignment many
minutes); both rules search a k-d tree over the slots instead:

* ``hungarian`` is a forward auction with eps-scaling: a robot bids for the slot of least distance +
  price and raises its price by its margin over the second best plus eps. The last eps is
  :data:`REL_EPS` (1 %) times the mean distance from a robot to its nearest slot; ``m`` times that mean
  is at most the optimum. Below :data:`GRAPH_FROM` robots the bids search all slots on the tree
  (:func:`_auction`), so the total exceeds the optimum by at most ``m`` times the last eps, 1 %. From
  :data:`GRAPH_FROM` on, a problem of every fourth robot and slot is solved first (the same way, down
  to below :data:`GRAPH_FROM`); its prices start the auction, and its answer says where each robot is
  likely to go, so the bids run on a fixed candidate graph (:func:`_graph_auction`): each robot's
  nearest slots, the slots nearest to that point, and one bijection, so that the graph holds a perfect
  matching. A bid then costs a few dozen additions instead of a search of the tree. The bound holds
  on the graph only: a pair that is not in it is never taken. Measured, the total is within 0.2 % of
  the optimum at 3000 and 10,000 robots (benchmarks/README.md); if the graph auction gives up, the tree
  auction runs. ``Assignment.exact`` is False.
* ``bottleneck`` bisects a threshold, growing a maximum matching on the pairs under it at each probe
  (:func:`_match_within`, augmenting paths found breadth-first on the tree), until the least length with
  a perfect matching is known within a relative :data:`BOTTLENECK_REL` (0.1 %); then it lowers the
  total under that length with the auction (on the candidate graph when there is one) if that ends
  soon. ``exact`` is False. With ``BOTTLENECK_REL = 0`` the bisection runs down to adjacent floats and
  gives the dense rule's value, float for float.
* ``nearest`` uses a k-d tree; among slots at exactly the same distance it may pick another one than the
  dense rule.

The three kernels are compiled by numba when it is installed (the ``fast`` extra); without it they run as
plain Python, with the same answer, 100 to 200 times slower (about 10 minutes at 10,000 robots). The
first compiled call takes some seconds (cached on disk after). Everything is deterministic: no random
numbers, ties go to the first found in a fixed order.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree

from formationlab._typing import FloatArray, IntArray

__all__ = ["ASSIGNMENTS", "EXACT_MAX", "LAYOUTS", "Assignment", "assign", "layout"]

AssignmentRule = Literal["nearest", "hungarian", "bottleneck", "given"]
ASSIGNMENTS: tuple[str, ...] = ("nearest", "hungarian", "bottleneck", "given")

#: Largest number of robots assigned on the dense distance matrix (exactly). Every built-in scenario has
#: far fewer, so their assignments do not depend on the sparse path.
EXACT_MAX = 1000
#: Auction above EXACT_MAX: the last eps is this fraction of the mean distance from a robot to its nearest
#: slot, which bounds the relative excess of the total over the optimum (module notes).
REL_EPS = 1e-2
#: Ratio of successive eps in the auction's eps-scaling.
EPS_FACTOR = 5.0
#: The bisection for the least largest distance above EXACT_MAX stops once its upper end (a length with a
#: perfect matching) is within this fraction of its lower end (one without): the largest distance is then
#: within it of the least one.
BOTTLENECK_REL = 1e-3
#: Bids per robot and per eps after which the auction under a length limit gives up (bottleneck only).
MAX_BIDS = 20
#: Best slots each robot keeps between its searches in the auction.
CANDIDATES = 32
#: Directions of the projection bounds on the slot tree (auction).
DIRECTIONS = 16
#: From this many robots on, the auction starts from the prices of a smaller problem (every
#: COARSE_STEP-th robot and slot).
COARSE_FROM = 2000
COARSE_STEP = 4
#: ... and the eps-scaling starts at this many times the mean distance from a slot to its nearest slot
#: in the smaller problem.
COARSE_EPS = 1.0
#: Points per leaf of the slot tree.
LEAF_SIZE = 32
#: From GRAPH_FROM robots on the least-total auction runs on a fixed candidate graph instead of the tree:
#: each robot's NEAR_CANDIDATES nearest slots and the AHEAD_CANDIDATES slots nearest to where the smaller
#: problem's answer sends it (each of its LEADS nearest robots there, moved as that robot is).
NEAR_CANDIDATES = 16
AHEAD_CANDIDATES = 24
LEADS = 3
GRAPH_FROM = COARSE_FROM
#: ... and its eps-scaling starts at this many times the mean distance from a slot to its nearest slot in
#: the smaller problem: the interpolated prices are further off than the tree auction's start assumes
#: (COARSE_EPS); with 1 the clustered layout took 128 bids per robot at 10,000, with 5 it takes 24.
GRAPH_EPS = 5.0
#: Bids per robot and per eps after which the auction on the candidate graph gives up (then the tree
#: auction, on all slots, runs instead).
GRAPH_MAX_BIDS = 100

_compiled: list[Callable[..., int]] = []
_compiled_graph: list[Callable[..., int]] = []


@dataclass(frozen=True)
class Assignment:
    """Slot of each robot.

    Attributes
    ----------
    slot : ndarray of int, shape (m,)
        ``slot[r]`` is robot r's slot.
    distance : ndarray, shape (m,)
        Robot-to-slot distances.
    duplicates : list of (slot, robots)
        Slots given to more than one robot (only ``nearest`` can produce them).
    rule : str
    exact : bool
        The assignment is optimal for its rule. False above :data:`EXACT_MAX` robots for ``hungarian``
        (the auction, within ``REL_EPS`` of the optimal total on the pairs it considers) and ``bottleneck``
        (its largest distance within ``BOTTLENECK_REL`` of the optimal one, its total only improved, not
        minimised); see the module notes.
    """

    slot: NDArray[np.int64]
    distance: NDArray[np.float64]
    duplicates: list[tuple[int, list[int]]]
    rule: str
    exact: bool = True

    @property
    def total(self) -> float:
        """Sum of the robot-to-slot distances."""
        return float(self.distance.sum())

    @property
    def bottleneck(self) -> float:
        """Largest robot-to-slot distance."""
        return float(self.distance.max())


#: Test and benchmark problems of :func:`layout`.
LAYOUTS: tuple[str, ...] = ("uniform", "ring", "clustered")


def layout(m: int, kind: str, seed: int = 0) -> tuple[FloatArray, FloatArray]:
    """Robots and slots ``(m, 2)`` of a test problem (the tests and ``benchmarks/bench_assignment.py``).

    ``uniform``: both uniform in one 100 m square. ``ring``: a square grid of slots 3 m apart, with the
    robots on a ring around it, 1.2 to 2 grid widths from its centre (robots far from their slots, as when
    a swarm gathers from around a site). ``clustered``: robots in 8 groups and slots in 8 other groups
    (normal, 5 m standard deviation, centres uniform in the middle 80 m of a 100 m square), so that whole
    groups move between groups.

    Raises
    ------
    ValueError
        Unknown kind.
    """
    if kind not in LAYOUTS:
        raise ValueError(f"layout {kind!r}: allowed {', '.join(LAYOUTS)}")
    rng = np.random.default_rng(seed)
    if kind == "uniform":
        return rng.uniform(0, 100, (m, 2)), rng.uniform(0, 100, (m, 2))
    if kind == "clustered":
        centres = rng.uniform(10, 90, (16, 2))
        group = rng.integers(0, 8, (2, m)) + np.array([[0], [8]])
        pts = centres[group] + rng.normal(0.0, 5.0, (2, m, 2))
        return pts[0], pts[1]
    n = math.ceil(math.sqrt(m))
    grid = np.stack(np.meshgrid(np.arange(n), np.arange(n)), -1).reshape(-1, 2)[:m] * 3.0
    a, rad = rng.uniform(0, 2 * np.pi, m), rng.uniform(1.2, 2.0, m) * n * 3
    return np.c_[np.cos(a) * rad, np.sin(a) * rad] + n * 1.5, np.asarray(grid, dtype=float)


def _points(robots: ArrayLike, slots: ArrayLike) -> tuple[FloatArray, FloatArray]:
    p = np.asarray(robots, dtype=float)[:, :2]
    s = np.asarray(slots, dtype=float)[:, :2]
    if p.shape[0] != s.shape[0]:
        raise ValueError(f"{p.shape[0]} robots and {s.shape[0]} slots: one slot per robot is needed")
    return p, s


def _distances(p: FloatArray, s: FloatArray) -> FloatArray:
    d = p[:, None, :] - s[None, :, :]
    return np.asarray(np.hypot(d[..., 0], d[..., 1]), dtype=float)


def assign(
    robots: ArrayLike, slots: ArrayLike, rule: str = "hungarian", *, exact_max: int = EXACT_MAX
) -> Assignment:
    """Assign robots ``(m, 2|3)`` to slots ``(m, 2)`` with one of :data:`ASSIGNMENTS`.

    Parameters
    ----------
    robots, slots : array_like
    rule : str
    exact_max : int
        Up to this many robots the dense exact rule is used; above it the auction (``hungarian``) or the
        thresholded matching (``bottleneck``) of the module notes.

    Raises
    ------
    ValueError
        Unknown rule, or different numbers of robots and slots.
    """
    if rule not in ASSIGNMENTS:
        raise ValueError(f"assignment {rule!r}: allowed {', '.join(ASSIGNMENTS)}")
    p, s = _points(robots, slots)
    m = p.shape[0]
    exact = True
    if m > exact_max and rule != "given":
        if rule == "nearest":
            slot = np.asarray(cKDTree(s).query(p, k=1)[1], dtype=np.int64)
        elif rule == "hungarian":
            found = _sparse_least_total(p, s)
            if found is None:  # pragma: no cover - the unrestricted auction always ends
                raise RuntimeError("auction did not end")
            slot, exact = found, False
        else:
            slot, exact = _sparse_bottleneck(p, s), False
        dist = np.hypot(*(p - s[slot]).T)
    else:
        dist_all = _distances(p, s)
        slot = _dense(dist_all, rule)
        dist = dist_all[np.arange(m), slot]
    counts = np.bincount(slot, minlength=m)
    dup = [(int(f), [int(r) for r in np.flatnonzero(slot == f)]) for f in np.flatnonzero(counts > 1)]
    return Assignment(
        slot=slot, distance=np.asarray(dist, dtype=float), duplicates=dup, rule=rule, exact=exact
    )


def _dense(dist: FloatArray, rule: str) -> IntArray:
    m = dist.shape[0]
    if rule == "nearest":
        slot = np.argmin(dist, axis=1)  # (4.3) per robot
    elif rule == "given":
        slot = np.arange(m)
    elif rule == "hungarian":
        _, slot = linear_sum_assignment(dist)
    else:
        # The smallest threshold for which a perfect matching using only edges <= threshold exists, found
        # by bisection over the sorted distances; then the least total distance under that threshold.
        values = np.unique(dist)
        lo, hi = 0, len(values) - 1
        while lo < hi:
            mid = (lo + hi) // 2
            big = np.where(dist <= values[mid], 0.0, 1.0)
            rows, cols = linear_sum_assignment(big)
            if big[rows, cols].sum() == 0:
                hi = mid
            else:
                lo = mid + 1
        penalty = dist.max() * m + 1.0
        _, slot = linear_sum_assignment(np.where(dist <= values[lo], dist, penalty))
    return np.asarray(slot, dtype=np.int64)


# --- above EXACT_MAX: a k-d tree over the slots and two kernels on it -----------------------------------
#
# Both kernels are plain Python over numpy arrays, written so that numba can compile them (the ``fast``
# extra); without numba they run as they are, with the same results, only much slower. Distances are
# ``np.hypot`` of the coordinate differences in both, as in the dense rules, so a threshold compares the
# same numbers in every path.


@dataclass(frozen=True)
class _Tree:
    """Balanced k-d tree over points: node ``k`` holds ``perm[start[k]:stop[k]]``.

    ``left``/``right`` are the children (-1 at a leaf), ``parent`` the parent (-1 at the root), ``box`` the
    bounding box ``(x0, x1, y0, y1)``, ``leaf`` the leaf of each point.
    """

    perm: IntArray
    start: IntArray
    stop: IntArray
    left: IntArray
    right: IntArray
    parent: IntArray
    box: FloatArray
    leaf: IntArray

    def arrays(
        self,
    ) -> tuple[IntArray, IntArray, IntArray, IntArray, IntArray, IntArray, FloatArray, IntArray]:
        return self.perm, self.start, self.stop, self.left, self.right, self.parent, self.box, self.leaf


def _build_tree(pts: FloatArray, leaf_size: int = LEAF_SIZE) -> _Tree:
    """Split at the median of the wider side until at most ``leaf_size`` points are left (deterministic)."""
    m = len(pts)
    perm = np.arange(m, dtype=np.int64)
    start, stop, left, right, parent, box = [0], [m], [-1], [-1], [-1], []
    k = 0
    while k < len(start):
        idx = perm[start[k] : stop[k]]
        xy = pts[idx]
        lo, hi = xy.min(axis=0), xy.max(axis=0)
        box.append((lo[0], hi[0], lo[1], hi[1]))
        n = len(idx)
        if n > leaf_size:
            axis = int(np.argmax(hi - lo))
            order = np.argsort(xy[:, axis], kind="stable")
            perm[start[k] : stop[k]] = idx[order]
            half = start[k] + n // 2
            for a, b in ((start[k], half), (half, stop[k])):
                start.append(a)
                stop.append(b)
                left.append(-1)
                right.append(-1)
                parent.append(k)
            left[k], right[k] = len(start) - 2, len(start) - 1
        k += 1
    start_a, stop_a = np.array(start, dtype=np.int64), np.array(stop, dtype=np.int64)
    left_a = np.array(left, dtype=np.int64)
    leaf = np.empty(m, dtype=np.int64)
    for node in np.flatnonzero(left_a < 0):
        leaf[perm[start_a[node] : stop_a[node]]] = node
    return _Tree(
        perm,
        start_a,
        stop_a,
        left_a,
        np.array(right, dtype=np.int64),
        np.array(parent, dtype=np.int64),
        np.array(box, dtype=float),
        leaf,
    )


def _box_distance(qx: float, qy: float, box: FloatArray, k: int) -> float:
    """Distance from ``(qx, qy)`` to node ``k``'s box (0 inside), shrunk so as never to exceed a point's."""
    dx = max(box[k, 0] - qx, 0.0, qx - box[k, 1])
    dy = max(box[k, 2] - qy, 0.0, qy - box[k, 3])
    return float(np.sqrt(dx * dx + dy * dy)) * (1.0 - 1e-12)


def _refresh(
    low: FloatArray,
    k: int,
    perm: IntArray,
    start: IntArray,
    stop: IntArray,
    left: IntArray,
    right: IntArray,
    price: FloatArray,
    proj: FloatArray,
) -> None:
    """Recompute node ``k``'s row of ``low`` (see :func:`_auction`) from its points or its children."""
    n_dir = proj.shape[1]
    if left[k] >= 0:
        for a in range(n_dir + 1):
            low[k, a] = min(low[left[k], a], low[right[k], a])
        return
    for a in range(n_dir + 1):
        low[k, a] = np.inf
    for q in range(start[k], stop[k]):
        j = perm[q]
        low[k, 0] = min(low[k, 0], price[j])
        for a in range(n_dir):
            low[k, a + 1] = min(low[k, a + 1], price[j] - proj[j, a])


def _bound(
    qx: float,
    qy: float,
    near: float,
    box: FloatArray,
    low: FloatArray,
    k: int,
    dirs: FloatArray,
    enough: float,
) -> float:
    """Lower bound on distance + price from ``(qx, qy)`` over node ``k``'s slots (``near``: to its box).

    The distance to the box plus the least price; when that is below ``enough``, also, for the direction
    u_a nearest to the one from the box's centre to the point, ``u_a . q + min(price - u_a . slot)`` (a
    distance is at least its projection on any unit vector), which is close for far robots. The larger
    counts.
    """
    first: float = near + low[k, 0]
    if first >= enough:
        return first
    n_dir = dirs.shape[0]
    dx = qx - 0.5 * (box[k, 0] + box[k, 1])
    dy = qy - 0.5 * (box[k, 2] + box[k, 3])
    # the "diamond angle" in [0, 4), monotone in the angle and within 0.07 rad of it: any u_a is valid
    r = abs(dx) + abs(dy)
    if r == 0.0:
        return first
    if dy >= 0.0:
        turn = dy / r if dx >= 0.0 else 2.0 - dy / r
    else:
        turn = 4.0 + dy / r if dx >= 0.0 else 2.0 - dy / r
    a = int(turn * (n_dir / 4.0) + 0.5) % n_dir
    second: float = dirs[a, 0] * qx + dirs[a, 1] * qy + low[k, a + 1]
    return max(first, second - 1e-9 * (abs(second) + 1.0))


def _auction(
    px: FloatArray,
    py: FloatArray,
    sx: FloatArray,
    sy: FloatArray,
    perm: IntArray,
    start: IntArray,
    stop: IntArray,
    left: IntArray,
    right: IntArray,
    parent: IntArray,
    box: FloatArray,
    leaf: IntArray,
    proj: FloatArray,
    dirs: FloatArray,
    eps: FloatArray,
    limit: float,
    max_bids: int,
    price: FloatArray,
    slot: IntArray,
) -> int:
    """Forward auction with eps-scaling for the least total distance (pairs longer than ``limit`` barred).

    For each ``eps`` in turn every robot starts unassigned and bids, in first-in first-out order, for the
    slot of least ``distance + price`` (found exactly over all slots on the tree, whose nodes keep the
    least price below them), raising its price by the margin to the second best plus ``eps``. At the end
    every pair is within ``eps[-1]`` of its robot's best, so the total exceeds the optimum by at most
    ``m * eps[-1]``. Writes ``slot`` and ``price``; returns the number of bids, or -1 when ``max_bids``
    was reached or a robot had no slot within ``limit``.
    """
    m = len(px)
    n_nodes = len(start)
    n_c = min(CANDIDATES, m)
    # Per node, the least price below it and, for each direction u_a, the least price - u_a . slot: prices
    # only rise, so these stay lower bounds.
    low = np.empty((n_nodes, proj.shape[1] + 1))
    for k in range(n_nodes - 1, -1, -1):
        _refresh(low, k, perm, start, stop, left, right, price, proj)
    # Each robot keeps its n_c best slots (by distance + price) from its last search, with their distances,
    # and the next best value then: prices only rise, so no other slot can be better than that value.
    cand = np.full((m, n_c), -1, dtype=np.int64)
    cand_d = np.zeros((m, n_c))
    beyond = np.full(m, -np.inf)
    top_w = np.empty(n_c + 1)
    top_j = np.empty(n_c + 1, dtype=np.int64)
    top_d = np.empty(n_c + 1)
    owner = np.empty(m, dtype=np.int64)
    queue = np.empty(m, dtype=np.int64)
    stack = np.empty(128, dtype=np.int64)
    stack_b = np.empty(128)
    bids = 0
    for e in eps:
        owner[:] = -1
        slot[:] = -1
        for i in range(m):
            queue[i] = i
        head, size = 0, m
        while size > 0:
            i = queue[head]
            head = (head + 1) % m
            size -= 1
            j1, w1, w2 = -1, np.inf, np.inf
            for c in range(n_c):
                j = cand[i, c]
                if j < 0:
                    break
                w = cand_d[i, c] + price[j]
                if w < w1:
                    j1, w1, w2 = j, w, w1
                elif w < w2:
                    w2 = w
            if w2 > beyond[i] or j1 < 0:  # search all slots on the tree
                qx, qy = px[i], py[i]
                n_top = 0
                stack[0] = 0
                stack_b[0] = -np.inf
                top = 1
                while top > 0:
                    top -= 1
                    k = stack[top]
                    full = n_top > n_c
                    if full and stack_b[top] >= top_w[n_c]:
                        continue
                    if left[k] < 0:
                        for q in range(start[k], stop[k]):
                            j = perm[q]
                            dx, dy = qx - sx[j], qy - sy[j]
                            d = np.sqrt(dx * dx + dy * dy)
                            if d > limit * (1.0 - 1e-12) and np.hypot(dx, dy) > limit:
                                continue
                            w = d + price[j]
                            if n_top > n_c and w >= top_w[n_c]:
                                continue
                            pos = min(n_top, n_c)
                            while pos > 0 and top_w[pos - 1] > w:
                                top_w[pos], top_j[pos], top_d[pos] = (
                                    top_w[pos - 1],
                                    top_j[pos - 1],
                                    top_d[pos - 1],
                                )
                                pos -= 1
                            top_w[pos], top_j[pos], top_d[pos] = w, j, d
                            n_top = min(n_top + 1, n_c + 1)
                        continue
                    worst = top_w[n_c] if full else np.inf
                    a, b = left[k], right[k]
                    near_a, near_b = _box_distance(qx, qy, box, a), _box_distance(qx, qy, box, b)
                    bound_a = _bound(qx, qy, near_a, box, low, a, dirs, worst) if near_a <= limit else np.inf
                    bound_b = _bound(qx, qy, near_b, box, low, b, dirs, worst) if near_b <= limit else np.inf
                    if bound_a < bound_b:
                        a, b, bound_a, bound_b = b, a, bound_b, bound_a
                    if bound_a < worst:  # the farther child first, so that the nearer is taken next
                        stack[top], stack_b[top] = a, bound_a
                        top += 1
                    if bound_b < worst:
                        stack[top], stack_b[top] = b, bound_b
                        top += 1
                if n_top == 0:
                    return -1
                for c in range(n_c):
                    cand[i, c] = top_j[c] if c < n_top else -1
                    cand_d[i, c] = top_d[c] if c < n_top else 0.0
                beyond[i] = top_w[n_c] if n_top > n_c else np.inf
                j1, w1 = top_j[0], top_w[0]
                w2 = top_w[1] if n_top > 1 else np.inf
            price[j1] += (w2 - w1) + e if w2 < np.inf else e
            k = leaf[j1]
            while k >= 0:
                _refresh(low, k, perm, start, stop, left, right, price, proj)
                k = parent[k]
            prev = owner[j1]
            owner[j1] = i
            slot[i] = j1
            if prev >= 0:
                slot[prev] = -1
                queue[(head + size) % m] = prev
                size += 1
            bids += 1
            if bids >= max_bids:
                return -1
    return bids


def unmatched_roots(slot: IntArray, root: IntArray, queue: IntArray) -> int:
    """Start a round of breadth-first matching: each unmatched robot ``i`` roots its own tree.

    Writes ``root[i] = i`` and puts ``i`` in ``queue``; returns how many there are.
    """
    size = 0
    for i in range(slot.shape[0]):
        if slot[i] < 0:
            root[i] = i
            queue[size] = i
            size += 1
    return size


def flip_paths(done: IntArray, via: IntArray, slot: IntArray, robot: IntArray) -> int:
    """End a round: flip the augmenting path of every tree that reached an unmatched slot.

    ``done[r]`` is the unmatched slot that the tree of root ``r`` reached (-1: none), ``via[j]`` the robot
    that reached slot ``j``; the path runs back from ``done[r]`` through the robots' old slots to ``r``.
    Returns the number of paths flipped (the matching grows by as many).
    """
    grown = 0
    for r in range(done.shape[0]):
        j = done[r]
        if j < 0:
            continue
        grown += 1
        while True:
            u = via[j]
            nxt = slot[u]
            slot[u] = j
            robot[j] = u
            if u == r:
                break
            j = nxt
    return grown


#: The two helpers as :func:`_match_within` calls them: replaced by compiled forms before it is compiled.
_unmatched_roots: Callable[..., int] = unmatched_roots
_flip_paths: Callable[..., int] = flip_paths


def _match_within(
    px: FloatArray,
    py: FloatArray,
    sx: FloatArray,
    sy: FloatArray,
    perm: IntArray,
    start: IntArray,
    stop: IntArray,
    left: IntArray,
    right: IntArray,
    parent: IntArray,
    box: FloatArray,
    leaf: IntArray,
    t: float,
    slot: IntArray,
    robot: IntArray,
) -> int:
    """Grow the matching ``slot``/``robot`` (-1: unmatched) to a maximum one on the pairs of length <= ``t``.

    Each round grows a breadth-first forest from all unmatched robots at once, over the slots not yet
    reached in that round (the tree keeps how many are left below each node, so a reached slot is never
    looked at again), and flips one augmenting path per tree that reaches an unmatched slot. The matching
    is maximum when a round finds none (Berge). Returns the number of matched robots.
    """
    m = len(px)
    n_nodes = len(start)
    left_n = np.empty(n_nodes, dtype=np.int64)
    seen = np.empty(m, dtype=np.bool_)
    root = np.empty(m, dtype=np.int64)
    done = np.empty(m, dtype=np.int64)  # per root: the unmatched slot its tree reached, or -1
    via = np.empty(m, dtype=np.int64)  # per slot: the robot that reached it
    queue = np.empty(m, dtype=np.int64)
    stack = np.empty(128, dtype=np.int64)
    while True:
        for k in range(n_nodes):
            left_n[k] = stop[k] - start[k]
        seen[:] = False
        done[:] = -1
        size = _unmatched_roots(slot, root, queue)
        if size == 0:
            return m
        free = size
        head = 0
        while head < size:
            u = queue[head]
            head += 1
            r = root[u]
            if done[r] >= 0:
                continue
            qx, qy = px[u], py[u]
            stack[0] = 0
            top = 1
            while top > 0:
                top -= 1
                k = stack[top]
                if left_n[k] == 0 or _box_distance(qx, qy, box, k) > t:
                    continue
                if left[k] >= 0:
                    stack[top] = left[k]
                    stack[top + 1] = right[k]
                    top += 2
                    continue
                for q in range(start[k], stop[k]):
                    j = perm[q]
                    if seen[j]:
                        continue
                    dx, dy = qx - sx[j], qy - sy[j]
                    d = np.sqrt(dx * dx + dy * dy)  # within a few ulp of hypot, which decides near t
                    if d > t * (1.0 + 1e-12) or (d >= t * (1.0 - 1e-12) and np.hypot(dx, dy) > t):
                        continue
                    seen[j] = True
                    n = leaf[j]
                    while n >= 0:
                        left_n[n] -= 1
                        n = parent[n]
                    via[j] = u
                    w = robot[j]
                    if w < 0:
                        if done[r] < 0:
                            done[r] = j
                    else:
                        root[w] = r
                        queue[size] = w
                        size += 1
        if _flip_paths(done, via, slot, robot) == 0:
            return m - free


def _kernels(compiled: bool) -> tuple[Callable[..., int], Callable[..., int]]:
    """The auction and the matching kernel: compiled by numba when asked for and available."""
    global _box_distance, _bound, _refresh, _unmatched_roots, _flip_paths
    if not compiled:
        return _auction, _match_within
    if not _compiled:
        try:
            import numba
        except ImportError:
            _compiled.extend([_auction, _match_within])
        else:
            _box_distance = numba.njit(cache=True, inline="always")(_box_distance)
            _bound = numba.njit(cache=True, inline="always")(_bound)
            _refresh = numba.njit(cache=True, inline="always")(_refresh)
            _unmatched_roots = numba.njit(cache=True, inline="always")(unmatched_roots)
            _flip_paths = numba.njit(cache=True, inline="always")(flip_paths)
            _compiled.extend(numba.njit(cache=True, nogil=True)(f) for f in (_auction, _match_within))
    return _compiled[0], _compiled[1]


def _graph_auction(
    indptr: IntArray,
    cols: IntArray,
    cost: FloatArray,
    eps: FloatArray,
    max_bids: int,
    price: FloatArray,
    slot: IntArray,
) -> int:
    """Forward auction with eps-scaling on a fixed graph: robot ``i``'s slots ``cols[indptr[i]:indptr[i+1]]``.

    The same bidding as :func:`_auction` (first-in first-out, each robot raises the price of its slot of
    least ``cost + price`` by the margin to its second best plus ``eps``), but over the robot's edges only,
    so that a bid costs a few dozen additions instead of a search of the tree. At the end every pair is
    within ``eps[-1]`` of the best edge of its robot. Writes ``slot`` and ``price``; returns the number of
    bids, or -1 when ``max_bids`` was reached (the graph may hold no perfect matching) or a robot has no
    edge.
    """
    m = len(indptr) - 1
    owner = np.empty(m, dtype=np.int64)
    queue = np.empty(m, dtype=np.int64)
    bids = 0
    for e in eps:
        owner[:] = -1
        slot[:] = -1
        for i in range(m):
            queue[i] = i
        head, size = 0, m
        while size > 0:
            i = queue[head]
            head = (head + 1) % m
            size -= 1
            j1, w1, w2 = -1, np.inf, np.inf
            for q in range(indptr[i], indptr[i + 1]):
                w = cost[q] + price[cols[q]]
                if w < w1:
                    j1, w1, w2 = cols[q], w, w1
                elif w < w2:
                    w2 = w
            if j1 < 0:
                return -1
            price[j1] += (w2 - w1) + e if w2 < np.inf else e
            prev = owner[j1]
            owner[j1] = i
            slot[i] = j1
            if prev >= 0:
                slot[prev] = -1
                queue[(head + size) % m] = prev
                size += 1
            bids += 1
            if bids >= max_bids:
                return -1
    return bids


def _graph_kernel(compiled: bool) -> Callable[..., int]:
    """:func:`_graph_auction`, compiled by numba when asked for and available."""
    if not compiled:
        return _graph_auction
    if not _compiled_graph:
        try:
            import numba
        except ImportError:
            _compiled_graph.append(_graph_auction)
        else:
            _compiled_graph.append(numba.njit(cache=True, nogil=True)(_graph_auction))
    return _compiled_graph[0]


@dataclass(frozen=True)
class _Graph:
    """Candidate pairs in compressed rows: robot ``i``'s slots ``cols[indptr[i]:indptr[i + 1]]``, ascending.

    ``cost`` holds the pairs' lengths.
    """

    indptr: IntArray
    cols: IntArray
    cost: FloatArray

    def within(self, limit: float) -> _Graph:
        """The pairs no longer than ``limit``."""
        keep = self.cost <= limit
        rows = np.repeat(np.arange(len(self.indptr) - 1), np.diff(self.indptr))[keep]
        counts = np.bincount(rows, minlength=len(self.indptr) - 1)
        return _Graph(np.r_[0, np.cumsum(counts)], self.cols[keep], self.cost[keep])


def _pairs(p: FloatArray, s: FloatArray, keys: IntArray) -> _Graph:
    """The graph of the pairs ``robot * m + slot`` in ``keys`` (any order, repeats allowed)."""
    m = len(p)
    keys = np.sort(keys)  # np.unique would hash: several times slower here
    keys = keys[np.r_[True, keys[1:] != keys[:-1]]]
    rows, cols = keys // m, keys % m
    cost = np.hypot(*(p[rows] - s[cols]).T)
    indptr = np.r_[0, np.cumsum(np.bincount(rows, minlength=m))].astype(np.int64)
    return _Graph(indptr, cols, np.asarray(cost, dtype=float))


def _candidates(p: FloatArray, s: FloatArray, ahead: FloatArray) -> _Graph:
    """Each robot's nearest slots, the slots nearest to its points ``ahead`` (m, L, 2), slot r for robot r.

    The last pairs form a bijection, so the graph holds a perfect matching and the auction on it ends.
    """
    m, n_ahead = len(p), ahead.shape[1]
    tree = cKDTree(s)
    k_near, k_ahead = min(NEAR_CANDIDATES, m), min(AHEAD_CANDIDATES, m)
    near = np.asarray(tree.query(p, k=k_near)[1], dtype=np.int64).reshape(m, k_near)
    far = np.asarray(tree.query(ahead, k=k_ahead)[1], dtype=np.int64).reshape(m, n_ahead * k_ahead)
    own = np.arange(m, dtype=np.int64)
    return _pairs(p, s, (own[:, None] * m + np.c_[near, far, own]).ravel())


def _graph_solve(p: FloatArray, s: FloatArray, compiled: bool) -> tuple[IntArray, FloatArray, _Graph] | None:
    """Least total on a candidate graph (:func:`_candidates`) from a smaller problem's answer.

    The smaller problem (every :data:`COARSE_STEP`-th robot and slot in the order of their k-d trees) gives
    the start prices, as in :func:`_auction_solve` (the eps-scaling from :data:`GRAPH_EPS`), and where
    each robot is likely to go: as far and in the same direction as each of its :data:`LEADS` nearest
    robots there. Returns slots, prices and the graph, or None when the auction on the graph gave up.
    """
    m = len(p)
    sub_p, sub_s = _build_tree(p).perm[::COARSE_STEP], _build_tree(s).perm[::COARSE_STEP]
    sub_slot, sub_price, _ = _least_total(p[sub_p], s[sub_s], compiled)
    gap, near = cKDTree(s[sub_s]).query(s, k=1)
    price = np.asarray(sub_price[near], dtype=float)
    top = GRAPH_EPS * float(gap.mean())
    steps = _eps_steps(p, s)
    steps = steps[steps <= top] if steps[-1] <= top else steps[-1:]
    k_lead = min(LEADS, len(sub_p))
    lead = np.asarray(cKDTree(p[sub_p]).query(p, k=k_lead)[1]).reshape(m, k_lead)
    graph = _candidates(p, s, p[:, None, :] + (s[sub_s][sub_slot] - p[sub_p])[lead])
    slot = np.full(m, -1, dtype=np.int64)
    max_bids = int(GRAPH_MAX_BIDS * m * len(steps))
    bids = _graph_kernel(compiled)(graph.indptr, graph.cols, graph.cost, steps, max_bids, price, slot)
    return (slot, price, graph) if bids >= 0 else None


def _least_total(p: FloatArray, s: FloatArray, compiled: bool) -> tuple[IntArray, FloatArray, _Graph | None]:
    """Slots and prices of the least-total auction, and its candidate graph (None: it ran on the tree).

    From :data:`GRAPH_FROM` robots on on the candidate graph (:func:`_graph_solve`), below it or when that
    gives up on the tree over all slots (:func:`_auction_solve`).
    """
    if len(p) >= GRAPH_FROM:
        found = _graph_solve(p, s, compiled)
        if found is not None:
            return found
    slot, price = _auction_solve(p, s, math.inf, compiled)
    if slot is None:  # pragma: no cover - without a limit the auction always ends
        raise RuntimeError("the auction did not end")
    return slot, price, None


def _directions(s: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``u_a . slot`` (m, D) and the :data:`DIRECTIONS` unit vectors u_a at angles 2 pi a / D (D, 2)."""
    ang = 2.0 * np.pi * np.arange(DIRECTIONS) / DIRECTIONS
    dirs = np.c_[np.cos(ang), np.sin(ang)]
    return np.ascontiguousarray(s @ dirs.T), np.ascontiguousarray(dirs)


def _eps_steps(p: FloatArray, s: FloatArray) -> FloatArray:
    """Decreasing eps of the auction, by :data:`EPS_FACTOR`.

    From an eighth of the site's diagonal down to :data:`REL_EPS` times the mean distance from a robot to
    its nearest slot; ``m`` times that mean is at most the optimal total, which bounds the relative excess.
    """
    near = float(cKDTree(s).query(p, k=1)[0].mean())
    diag = float(np.hypot(*np.ptp(np.vstack([p, s]), axis=0)))
    final = max(REL_EPS * near, 1e-12 * diag)
    n = max(0, math.ceil(math.log(diag / 8.0 / final, EPS_FACTOR)))
    return np.asarray(final * EPS_FACTOR ** np.arange(n, -1, -1.0), dtype=float)


def _auction_solve(
    p: FloatArray,
    s: FloatArray,
    limit: float,
    compiled: bool,
    price: FloatArray | None = None,
    eps: FloatArray | None = None,
) -> tuple[IntArray | None, FloatArray]:
    """Slots and slot prices from the auction (:func:`_auction`); the slots are None when it gave up.

    Without starting ``price`` and from :data:`COARSE_FROM` robots on, every :data:`COARSE_STEP`-th robot
    and slot (in the order of their k-d trees, so spread over the site) are assigned first, each slot
    starts with the price of the nearest slot of that smaller problem, and the eps-scaling starts at
    :data:`COARSE_EPS` times the mean distance to that slot: the smaller problem's prices already carry
    the long-range part of the answer, which the auction would otherwise build up in many bids.
    """
    m = len(p)
    auction, _ = _kernels(compiled)
    tree = _build_tree(s)
    steps = _eps_steps(p, s) if eps is None else eps
    if price is None:
        price = np.zeros(m)
        if m >= COARSE_FROM:
            sub_p = _build_tree(p).perm[::COARSE_STEP]
            sub_s = tree.perm[::COARSE_STEP]
            _, sub_price = _auction_solve(p[sub_p], s[sub_s], limit, compiled)
            gap, near = cKDTree(s[sub_s]).query(s, k=1)
            price = np.asarray(sub_price[near], dtype=float)
            top = COARSE_EPS * float(gap.mean())
            steps = steps[steps <= top] if steps[-1] <= top else steps[-1:]
    slot = np.full(m, -1, dtype=np.int64)
    max_bids = MAX_BIDS * m * len(steps) if math.isfinite(limit) else np.iinfo(np.int64).max
    bids = auction(*p.T, *s.T, *tree.arrays(), *_directions(s), steps, limit, int(max_bids), price, slot)
    return (slot if bids >= 0 else None), price


def _degenerate(p: FloatArray, s: FloatArray) -> bool:
    """No robots, or all robots and slots at one point (every bijection is then optimal)."""
    return len(p) == 0 or not np.ptp(np.vstack([p, s]), axis=0).any()


def _sparse_least_total(p: FloatArray, s: FloatArray, *, compiled: bool = True) -> IntArray:
    """Least total distance within a relative :data:`REL_EPS` by the auction (module notes)."""
    if _degenerate(p, s):
        return np.arange(len(p), dtype=np.int64)
    return _least_total(p, s, compiled)[0]


def _bits(x: float) -> int:
    return int(np.float64(x).view(np.int64))


def _lower_total(
    p: FloatArray,
    s: FloatArray,
    best: IntArray,
    hi: float,
    price: FloatArray,
    graph: _Graph | None,
    compiled: bool,
) -> IntArray | None:
    """An assignment with no pair longer than ``hi`` and a lower total than ``best``'s, or None.

    The auction from the least-total ``price``, with the last eps only and at most :data:`MAX_BIDS` bids
    per robot: on the least-total candidate graph with ``best``'s pairs added (so that it holds a perfect
    matching within ``hi``) when there is one, else on the tree.
    """
    m = len(p)
    last = _eps_steps(p, s)[-1:]
    if graph is None:
        return _auction_solve(p, s, hi, compiled, price=price, eps=last)[0]
    rows = np.repeat(np.arange(m, dtype=np.int64), np.diff(graph.indptr))
    within = _pairs(p, s, np.r_[rows * m + graph.cols, np.arange(m) * m + best]).within(hi)
    slot = np.full(m, -1, dtype=np.int64)
    bids = _graph_kernel(compiled)(
        within.indptr, within.cols, within.cost, last, int(MAX_BIDS * m), price.copy(), slot
    )
    return slot if bids >= 0 else None


def _sparse_bottleneck(p: FloatArray, s: FloatArray, *, compiled: bool = True) -> IntArray:
    """Least largest distance by thresholded matching, then the least total under it (auction).

    The threshold is bisected over the floats (as 64-bit integers) between a lower bound (the farthest
    nearest slot or robot) and the largest pair of the least-total assignment; each probe grows the best
    matching at hand (the last feasible one without its pairs above the threshold, or the last maximum
    one below) to a maximum matching under the threshold (:func:`_match_within`). Each probe is the
    midpoint or, if lower, ``lo (1 + BOTTLENECK_REL 2^k)`` after ``k`` probes below the bottleneck (the
    lower bound is often within a few tenths of a percent). The search stops when the two ends are within
    :data:`BOTTLENECK_REL`; with 0 it runs to adjacent floats and the least largest distance is exact. The
    total under it is improved by an auction from the least-total prices, with the last eps only, if that
    ends within :data:`MAX_BIDS` bids per robot.
    """
    m = len(p)
    if _degenerate(p, s):
        return np.arange(m, dtype=np.int64)
    start, price, graph = _least_total(p, s, compiled)
    _, match = _kernels(compiled)
    tree = _build_tree(s)
    best, lengths = start, np.hypot(*(p - s[start]).T)
    hi = float(lengths.max())
    bound = max(float(cKDTree(s).query(p, k=1)[0].max()), float(cKDTree(p).query(s, k=1)[0].max()))
    lo = min(bound * (1.0 - 1e-9), float(np.nextafter(hi, -np.inf)))
    short = np.full(m, -1, dtype=np.int64)  # the last maximum matching under lo (valid above it)
    k = 0  # probes below the bottleneck so far
    while _bits(hi) - _bits(lo) > 1 and hi > 0.0 and hi > lo * (1.0 + BOTTLENECK_REL):
        t = float(np.int64((_bits(lo) + _bits(hi)) // 2).view(np.float64))
        if BOTTLENECK_REL > 0.0:  # the lower bound is often close: search up from it first
            t = min(t, lo * (1.0 + BOTTLENECK_REL * 2.0**k))
        keep = lengths <= t
        slot = np.where(keep, best, -1) if keep.sum() >= (short >= 0).sum() else short.copy()
        robot = np.full(m, -1, dtype=np.int64)
        robot[slot[slot >= 0]] = np.flatnonzero(slot >= 0)
        if match(*p.T, *s.T, *tree.arrays(), t, slot, robot) == m:
            best, lengths = slot, np.hypot(*(p - s[slot]).T)
            hi = float(lengths.max())
        else:
            lo, short, k = t, slot, k + 1
    under = _lower_total(p, s, best, hi, price, graph, compiled)
    if under is not None:
        d = np.hypot(*(p - s[under]).T)
        if float(d.max()) <= hi and float(d.sum()) < float(lengths.sum()):
            return under
    return best
