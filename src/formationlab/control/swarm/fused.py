"""The whole section-4 control step in one compiled call for the ``numba`` backend (docs/swarm-control.md §7).

:class:`FusedStep` runs, inside one numba function: the slots of the step, every robot's PSO (its random
numbers drawn from the controller's generator in the order :func:`formationlab.optim.pso.minimize` draws
them), the blocking relation (4.11)-(4.14) on a uniform-grid neighbour list, the freeze, dead-lock and
starvation rules of :class:`~formationlab.control.safety.freeze.FreezeFilter`, the slot swaps of
:meth:`~formationlab.control.swarm.controller.SwarmController._swap_blocked`, and the hard guard's
pre-check (no swept discs meet, nothing near an obstacle or the border: the guard then provably lets every
command through). Python only builds the step's events, and calls the guard itself in the rare steps the
pre-check cannot clear. The controller uses it when the backend is ``numba`` and its safety filter is the
chapter's freeze (``[safety] method = "freeze"``); the results are those of the step-by-step path, value
for value (tests/control/swarm/test_fused.py).

From :data:`PARALLEL_FROM` robots on, the PSO of the robots runs on several threads; the robots do not
interact within it, so the output does not depend on the thread count. :class:`ThreadChoice` times one
thread against all usable cores on a few steps, keeps the faster and checks again every
``ThreadChoice.recheck`` steps, so that a busy machine never makes the threaded kernel the slower one.
"""

from __future__ import annotations

import math
import os
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from formationlab._typing import BoolArray, FloatArray, IntArray
from formationlab.control.swarm import fitness as _fitness
from formationlab.control.swarm import kernel as _kernel
from formationlab.control.swarm.fitness import (
    FAST_HALF_TURN,
    _half_turn,
    compile_scalars,
    scalar_cost,
    scalar_cost_fast,
    scalar_world,
    scalar_world_fast,
)
from formationlab.core import models as _models

__all__ = ["PARALLEL_FROM", "FusedStep", "ThreadChoice", "fill_uniform"]

try:
    from numba import prange
except ImportError:  # the step is only compiled with numba
    prange = range  # type: ignore[misc]

#: From this many robots on, the PSO may run on several threads (:class:`ThreadChoice` decides).
PARALLEL_FROM = 64
#: Indices of the float constants handed to the kernel.
F_NAMES = (
    "dt",
    "length",
    "weight",
    "w",
    "c1",
    "c2",
    "v_clamp",
    "k_back",
    "k_lat",
    "v_max",
    "gamma_max",
    "s_safe",
    "k_f",
    "cone",
    "close_range",
    "close_cone",
    "v_rev",
    "swap_tol",
    "margin",
    "world_site",
    "world_weight",
    "look",
    "guard_site",
)
I_NAMES = (
    "n_p",
    "n_moves",
    "bicycle",
    "fast",
    "relative",
    "cycles",
    "starvation",
    "min_release",
    "hold",
    "swap_steps",
    "per_vehicle",
    "world",
    "intercept",
)
_compiled: dict[bool, Callable[..., Any]] = {}

# -- the pieces (compiled with the step; plain Python functions otherwise) -------------------------------


def _wrap(a: float) -> float:
    """geometry.wrap_angle for one angle (Python's float modulo, which numpy's mod follows)."""
    return math.pi - (math.pi - a) % (2.0 * math.pi)


def _grid_pairs(x: FloatArray, y: FloatArray, radius: float) -> tuple[IntArray, IntArray]:
    """Pairs ``i < j`` that may lie within ``radius`` (a uniform grid of cells ``radius`` wide).

    Every pair closer than ``radius`` is among them (cells are widened by a relative 1e-9, as the k-d
    tree's radius is in core/neighbours.py); the caller's exact test decides. Memory O(N + pairs).
    """
    n = x.shape[0]
    cap = 16 * n + 16
    pi = np.empty(cap, dtype=np.int64)
    pj = np.empty(cap, dtype=np.int64)
    k = 0
    if n < 2 or not radius >= 0.0:
        return pi[:0], pj[:0]
    if n < 48:  # all pairs, in (i, j) order: their number is known, nothing grows
        pi = np.empty(n * (n - 1) // 2, dtype=np.int64)
        pj = np.empty(n * (n - 1) // 2, dtype=np.int64)
        for i in range(n):
            for j in range(i + 1, n):
                pi[k] = i
                pj[k] = j
                k += 1
        return pi, pj
    cell = radius * (1.0 + 1e-9) + 1e-12
    x0, y0 = x.min(), y.min()
    cx = np.empty(n, dtype=np.int64)
    cy = np.empty(n, dtype=np.int64)
    for i in range(n):
        cx[i] = math.floor((x[i] - x0) / cell)
        cy[i] = math.floor((y[i] - y0) / cell)
    ny = cy.max() + 3
    key = cx * ny + cy
    order = np.argsort(key, kind="mergesort")
    skey = key[order]
    for i in range(n):
        for ddx in range(-1, 2):
            for ddy in range(-1, 2):
                kk = (cx[i] + ddx) * ny + (cy[i] + ddy)
                a = np.searchsorted(skey, kk, side="left")
                b = np.searchsorted(skey, kk, side="right")
                for q in range(a, b):
                    j = order[q]
                    if j <= i:
                        continue
                    if k == pi.shape[0]:
                        pi = np.concatenate((pi, np.empty(pi.shape[0], dtype=np.int64)))
                        pj = np.concatenate((pj, np.empty(pj.shape[0], dtype=np.int64)))
                    pi[k] = i
                    pj[k] = j
                    k += 1
    return pi[:k], pj[:k]


def _blocking(
    p: FloatArray, f: FloatArray, lengths: FloatArray, fc: FloatArray, ic: NDArray[np.int64]
) -> tuple[IntArray, IntArray]:
    """freeze.blocking_graph as CSR ``(indptr, indices)``: the same per-pair test, value for value."""
    n = p.shape[0]
    s_safe, k_f, cone = fc[11], fc[12], fc[13]
    close_range, close_cone = fc[14], fc[15]
    radius = np.empty(n)
    half = np.empty(n)
    per_vehicle = ic[10] != 0
    if per_vehicle:
        per_vehicle = False
        for i in range(n):
            if lengths[i] != fc[1]:
                per_vehicle = True
    hmax = 0.0
    for i in range(n):
        half[i] = 0.5 * s_safe * lengths[i]
        hmax = max(hmax, half[i])
    reach = 0.0
    for i in range(n):
        radius[i] = (half[i] + hmax + k_f * f[i]) if per_vehicle else (s_safe * fc[1] + k_f * f[i])
        reach = max(reach, max(radius[i], close_range))
    indptr = np.zeros(n + 1, dtype=np.int64)
    if n < 2:
        return indptr, np.zeros(0, dtype=np.int64)
    a, b = _grid_pairs(p[:, 0], p[:, 1], reach)
    hi = np.empty(2 * a.shape[0], dtype=np.int64)
    hj = np.empty(2 * a.shape[0], dtype=np.int64)
    k = 0
    for q in range(2 * a.shape[0]):
        i = a[q] if q < a.shape[0] else b[q - a.shape[0]]
        j = b[q] if q < a.shape[0] else a[q - a.shape[0]]
        dx = p[j, 0] - p[i, 0]
        dy = p[j, 1] - p[i, 1]
        dist = math.hypot(dx, dy)
        limit = (half[i] + half[j] + k_f * f[i]) if per_vehicle else radius[i]
        near = close_range > 0.0 and dist < close_range
        if not (dist < limit or near):
            continue  # too far for either rule: the bearing cannot make it a hit
        bearing = math.atan2(dy, dx)
        if ic[4] != 0:
            bearing = _wrap(bearing - p[i, 2])
        hit = dist < limit and abs(bearing) < cone
        if near and abs(bearing) < close_cone:
            hit = True
        if hit:
            hi[k] = i
            hj[k] = j
            k += 1
    hi, hj = hi[:k], hj[:k]
    order = np.argsort(hi * n + hj)
    indices = hj[order]
    for q in range(k):
        indptr[hi[q] + 1] += 1
    for i in range(n):
        indptr[i + 1] += indptr[i]
    return indptr, indices


def _has(indptr: IntArray, indices: IntArray, i: int, j: int) -> bool:
    """Whether ``j`` blocks ``i`` (a loop: numba compiles it; rows are short)."""
    found = False
    for q in range(indptr[i], indptr[i + 1]):
        found = found or indices[q] == j
    return found


def _strong_groups(indptr: IntArray, indices: IntArray, n: int) -> tuple[IntArray, IntArray]:
    """Strongly connected groups of two or more robots (Tarjan, iterative), as freeze.deadlocked lists them.

    Returns ``(members, starts)``: group ``g`` is ``members[starts[g]:starts[g + 1]]``, each sorted,
    groups ordered by their first robot.
    """
    index = np.full(n, -1, dtype=np.int64)
    low = np.zeros(n, dtype=np.int64)
    on = np.zeros(n, dtype=np.bool_)
    stack = np.empty(n, dtype=np.int64)
    label = np.full(n, -1, dtype=np.int64)
    call_v = np.empty(n, dtype=np.int64)
    call_e = np.empty(n, dtype=np.int64)
    sp = 0
    counter = 0
    n_comp = 0
    for root in range(n):
        if index[root] >= 0:
            continue
        depth = 0
        call_v[0] = root
        call_e[0] = indptr[root]
        index[root] = low[root] = counter
        counter += 1
        stack[sp] = root
        sp += 1
        on[root] = True
        while depth >= 0:
            v = call_v[depth]
            e = call_e[depth]
            if e < indptr[v + 1]:
                call_e[depth] = e + 1
                w = indices[e]
                if index[w] < 0:
                    index[w] = low[w] = counter
                    counter += 1
                    stack[sp] = w
                    sp += 1
                    on[w] = True
                    depth += 1
                    call_v[depth] = w
                    call_e[depth] = indptr[w]
                elif on[w]:
                    low[v] = min(low[v], index[w])
                continue
            if low[v] == index[v]:
                while True:
                    sp -= 1
                    w = stack[sp]
                    on[w] = False
                    label[w] = n_comp
                    if w == v:
                        break
                n_comp += 1
            depth -= 1
            if depth >= 0:
                u = call_v[depth]
                low[u] = min(low[u], low[v])
    size = np.zeros(n_comp, dtype=np.int64)
    for i in range(n):
        size[label[i]] += 1
    first = np.full(n_comp, -1, dtype=np.int64)
    n_big = 0
    for i in range(n):  # robots in index order: each group's first robot is met first
        c = label[i]
        if size[c] > 1 and first[c] < 0:
            first[c] = n_big
            n_big += 1
    starts = np.zeros(n_big + 1, dtype=np.int64)
    for c in range(n_comp):
        if first[c] >= 0:
            starts[first[c] + 1] = size[c]
    for g in range(n_big):
        starts[g + 1] += starts[g]
    members = np.empty(starts[n_big], dtype=np.int64)
    fill = starts[:-1].copy()
    for i in range(n):
        c = label[i]
        if first[c] >= 0:
            members[fill[first[c]]] = i
            fill[first[c]] += 1
    return members, starts


def _freeze(
    p: FloatArray,
    cmd: FloatArray,
    indptr: IntArray,
    indices: IntArray,
    fc: FloatArray,
    ic: NDArray[np.int64],
    release_to: IntArray,
    release_age: IntArray,
    frozen_steps: IntArray,
    new_r: IntArray,
    new_j: IntArray,
    new_why: IntArray,
) -> tuple[int, BoolArray, BoolArray]:
    """FreezeFilter.filter on the arrays: ends and starts releases, freezes, holds; in place on ``cmd``.

    Returns the number of new releases (``new_r``, ``new_j``, ``new_why``: 0 dead-lock, 1 starvation),
    the held robots and the released ones.
    """
    n = p.shape[0]
    nnz = indices.shape[0]
    frozen = np.empty(n, dtype=np.bool_)
    for i in range(n):
        frozen[i] = indptr[i + 1] > indptr[i]
    for r in range(n):  # a release ends when its entry has left the list
        if release_to[r] >= 0:
            release_age[r] += 1
            if not _has(indptr, indices, r, release_to[r]) and release_age[r] >= ic[7]:
                release_to[r] = -1
                release_age[r] = 0
    k = 0
    if nnz > 1:
        if ic[5] != 0:
            members, starts = _strong_groups(indptr, indices, n)
            for g in range(starts.shape[0] - 1):
                busy = False
                for q in range(starts[g], starts[g + 1]):
                    if release_to[members[q]] >= 0:
                        busy = True
                if busy:
                    continue
                r = members[starts[g]]
                for q in range(starts[g], starts[g + 1]):
                    if _has(indptr, indices, r, members[q]):
                        release_to[r] = members[q]
                        break
                release_age[r] = 0
                new_r[k], new_j[k], new_why[k] = r, release_to[r], 0
                k += 1
        else:  # mutual pairs i < j, in (i, j) order
            for i in range(n):
                for q in range(indptr[i], indptr[i + 1]):
                    j = indices[q]
                    if j <= i or not _has(indptr, indices, j, i):
                        continue
                    if release_to[i] >= 0 or release_to[j] >= 0:
                        continue
                    release_to[i] = j
                    release_age[i] = 0
                    new_r[k], new_j[k], new_why[k] = i, j, 0
                    k += 1
    for i in range(n):
        frozen_steps[i] = frozen_steps[i] + 1 if frozen[i] else 0
    if ic[6] > 0:
        for r in range(n):
            if frozen_steps[r] > ic[6] and frozen[r] and release_to[r] < 0:
                release_to[r] = indices[indptr[r]]
                release_age[r] = 0
                new_r[k], new_j[k], new_why[k] = r, release_to[r], 1
                k += 1
                frozen_steps[r] = 0
    released = np.zeros(n, dtype=np.bool_)
    hold = np.zeros(n, dtype=np.bool_)
    gamma_max, v_rev = fc[10], fc[16]
    for r in range(n):
        j = release_to[r]
        if j >= 0:
            released[r] = True
            b = _wrap(math.atan2(p[j, 1] - p[r, 1], p[j, 0] - p[r, 0]) - p[r, 2])
            sign = 1.0 if b > 0.0 else (-1.0 if b < 0.0 else 0.0)
            cmd[r, 0] = -v_rev
            if ic[2] != 0:  # car-like: the steering angle away from the blocker, at the reverse speed
                cmd[r, 1] = -v_rev * math.tan(gamma_max * sign) / fc[1]
            else:
                cmd[r, 1] = -gamma_max * sign
        elif frozen[r]:
            hold[r] = True
            cmd[r, 0] = 0.0
            if ic[8] == 0:
                cmd[r, 1] = 0.0
    return k, hold, released


def _swaps(
    p: FloatArray,
    slots_t: FloatArray,
    slot_of: IntArray,
    hold: BoolArray,
    indptr: IntArray,
    indices: IntArray,
    stuck: IntArray,
    fc: FloatArray,
    ic: NDArray[np.int64],
    swap_i: IntArray,
) -> int:
    """SwarmController._swap_blocked on the arrays (``slot_of``, ``stuck`` in place); pairs in ``swap_i``."""
    n = p.shape[0]
    for i in range(n):
        stuck[i] = stuck[i] + 1 if hold[i] else 0
    done = np.zeros(n, dtype=np.bool_)
    k = 0
    tol = fc[17]
    for i in range(n):
        if stuck[i] < ic[9] or done[i]:
            continue
        for q in range(indptr[i], indptr[i + 1]):
            j = indices[q]
            if done[j]:
                continue
            si0, si1 = slots_t[slot_of[i], 0], slots_t[slot_of[i], 1]
            sj0, sj1 = slots_t[slot_of[j], 0], slots_t[slot_of[j], 1]
            d_ii = math.hypot(p[i, 0] - si0, p[i, 1] - si1)
            d_jj = math.hypot(p[j, 0] - sj0, p[j, 1] - sj1)
            d_ij = math.hypot(p[i, 0] - sj0, p[i, 1] - sj1)
            d_ji = math.hypot(p[j, 0] - si0, p[j, 1] - si1)
            if d_ji < d_ii and d_ij < d_ii and d_ij + d_ji <= d_ii + d_jj + tol:
                a = slot_of[i]
                slot_of[i] = slot_of[j]
                slot_of[j] = a
                stuck[i] = 0
                stuck[j] = 0
                done[i] = True
                done[j] = True
                swap_i[2 * k] = i
                swap_i[2 * k + 1] = j
                k += 1
                break
    return k


def _guard_clear(
    p: FloatArray, cmd: FloatArray, rho: FloatArray, solid: BoolArray, bounds: FloatArray, fc: FloatArray
) -> bool:
    """Guard.filter's first test: no two swept discs may meet and every robot is far from the world.

    When it holds, the guard returns the commands unchanged (guard.py); otherwise the guard runs.
    """
    n = p.shape[0]
    dt, margin, site = fc[0], fc[18], fc[22]
    gap = np.empty(n)
    gmax = 0.0
    for i in range(n):
        gap[i] = rho[i] + abs(cmd[i, 0]) * dt + margin
        gmax = max(gmax, gap[i])
    if n > 1:
        a, b = _grid_pairs(p[:, 0], p[:, 1], 2.0 * gmax)
        for q in range(a.shape[0]):
            i, j = a[q], b[q]
            if solid[i] and solid[j] and math.hypot(p[i, 0] - p[j, 0], p[i, 1] - p[j, 1]) <= gap[i] + gap[j]:
                return False
    for k in range(bounds.shape[0]):
        for i in range(n):
            if math.hypot(p[i, 0] - bounds[k, 0], p[i, 1] - bounds[k, 1]) <= gap[i] + bounds[k, 2]:
                return False
    if math.isfinite(site):
        for i in range(n):
            if not site - max(abs(p[i, 0]), abs(p[i, 1])) > gap[i]:
                return False
    return True


#: Robots whose searches share one scratch in the compiled step (a block is one thread's at a time).
SEARCH_BLOCK = 16


def _move(
    x: FloatArray,
    v: FloatArray,
    pbest: FloatArray,
    g: float,
    rand: FloatArray,
    k1: int,
    k2: int,
    w: float,
    c1: float,
    c2: float,
    vmax: float,
    lo: float,
    hi: float,
) -> None:
    """One dimension of a move (3.1)-(3.2) of every particle of a swarm, in place.

    Its c1 and c2 draws are every other number from ``rand[k1]`` and ``rand[k2]`` (a move's draws lie
    as (particle, dimension) in a row).
    """
    for q in range(x.shape[0]):
        nv = v[q] * w + (c1 * rand[k1 + 2 * q]) * (g - x[q]) + (c2 * rand[k2 + 2 * q]) * (pbest[q] - x[q])
        nv = min(max(nv, -vmax), vmax)
        v[q] = nv
        x[q] = min(max(x[q] + nv, lo), hi)


def _search(
    b: int,
    x0: FloatArray,
    x1: FloatArray,
    v0: FloatArray,
    v1: FloatArray,
    p0: FloatArray,
    p1: FloatArray,
    pf: FloatArray,
    fq: FloatArray,
    rand: FloatArray,
    terms: FloatArray,
    u_prev: FloatArray,
    fc: FloatArray,
    ic: NDArray[np.int64],
    box: FloatArray,
    circles: FloatArray,
    edges: FloatArray,
    reach: float,
    world: bool,
    u_star: FloatArray,
) -> None:
    """Robot ``b``'s particle swarm (the operations of ``minimize``, in its order); its best in ``u_star[b]``.

    ``x0 x1 v0 v1 p0 p1 pf fq`` (P,): scratch for the particles' speeds and turns, their velocities,
    personal bests and the bests' costs, and the move's costs: one array per quantity, so that the cost
    loop runs on several particles at once. ``rand``: the step's draws (see :func:`_step`).
    """
    n_p, n_moves = ic[0], ic[1]
    bicycle, fast = ic[2] != 0, ic[3] != 0
    dt, length, weight, w, c1, c2 = fc[0], fc[1], fc[2], fc[3], fc[4], fc[5]
    lo0, hi0, lo1, hi1, vmax0, vmax1 = box[0], box[1], box[2], box[3], box[4], box[5]
    m = u_prev.shape[0]
    size = m * n_p * 2
    k0 = b * n_p * 2  # the draws of initial_swarm, then particle 0 is the clipped warm start
    for q in range(n_p):
        x0[q] = lo0 + rand[k0 + 2 * q] * (hi0 - lo0)
        x1[q] = lo1 + rand[k0 + 2 * q + 1] * (hi1 - lo1)
    x0[0] = min(max(u_prev[b, 0], lo0), hi0)
    x1[0] = min(max(u_prev[b, 1], lo1), hi1)
    for q in range(n_p):
        v0[q], v1[q] = 0.0, 0.0
        p0[q], p1[q] = x0[q], x1[q]
        pf[q] = np.inf
    fb0, fb1, fb_rank = x0[0], x1[0], np.inf
    g_idx, gfit = 0, np.inf
    px, py, th0, tx, ty = terms[0], terms[1], terms[2], terms[3], terms[4]
    back, lat, cs, sn = terms[5], terms[6], terms[7], terms[8]
    for it in range(n_moves + 1):
        if fast and not bicycle:
            # the costs with the half-turn series whatever the turn: a loop with no call in it, which
            # the compiler runs on several particles at once; then, if any, the few whose half turn is
            # too wide for the series again, the way they would have been
            n_wide = 0
            for q in range(n_p):
                fq[q] = _cost_fast(
                    x0[q], x1[q], px, py, cs, sn, tx, ty, back, lat, dt, length, weight, False, True
                )
                n_wide += abs(_half(x0[q], x1[q], dt, length, False)) >= FAST_HALF_TURN
            if n_wide > 0:
                for q in range(n_p):
                    if abs(_half(x0[q], x1[q], dt, length, False)) >= FAST_HALF_TURN:
                        fq[q] = _cost_fast(
                            x0[q], x1[q], px, py, cs, sn, tx, ty, back, lat, dt, length, weight, False, False
                        )
        k_best = 0
        k_raw = -1
        f_raw = np.inf
        for q in range(n_p):
            if fast and not bicycle:
                f = fq[q]
            elif fast:
                f = _cost_fast(
                    x0[q], x1[q], px, py, cs, sn, tx, ty, back, lat, dt, length, weight, bicycle, False
                )
            else:
                f = _cost(x0[q], x1[q], px, py, th0, tx, ty, back, lat, dt, length, weight, bicycle)
            if world:
                if fast:
                    f = f + _world_fast(
                        x0[q], x1[q], px, py, cs, sn, dt, length, bicycle, fc[19], circles, edges, reach,
                        fc[20], fc[21],
                    )  # fmt: skip
                else:
                    f = f + _world(
                        x0[q], x1[q], px, py, th0, dt, length, bicycle, fc[19], circles, edges, reach,
                        fc[20], fc[21],
                    )  # fmt: skip
            if f < pf[q]:
                pf[q] = f
                p0[q], p1[q] = x0[q], x1[q]
            if pf[q] < pf[k_best]:
                k_best = q
            if f < f_raw:  # the least cost seen, for the fallback (NaN never qualifies)
                f_raw = f
                k_raw = q
        if pf[k_best] < gfit:  # strictly better only, as in minimize
            g_idx = k_best
            gfit = pf[k_best]
        if not math.isfinite(gfit) and k_raw >= 0 and f_raw < fb_rank:
            fb0, fb1, fb_rank = x0[k_raw], x1[k_raw], f_raw
        if it == n_moves:
            break
        # this move's draws: (robot, c1/c2, particle, dimension), read in place; the initial swarm's
        # draws come first
        k1 = size + it * 2 * size + 2 * b * n_p * 2
        k2 = k1 + n_p * 2
        if math.isfinite(gfit):
            _move(x0, v0, p0, p0[g_idx], rand, k1, k2, w, c1, c2, vmax0, lo0, hi0)
            _move(x1, v1, p1, p1[g_idx], rand, k1 + 1, k2 + 1, w, c1, c2, vmax1, lo1, hi1)
        else:  # no usable best yet: the swarm waits (velocity 0)
            for q in range(n_p):
                v0[q], v1[q] = 0.0, 0.0
                x0[q] = min(max(x0[q] + 0.0, lo0), hi0)
                x1[q] = min(max(x1[q] + 0.0, lo1), hi1)
    if math.isfinite(gfit):
        u_star[b, 0], u_star[b, 1] = p0[g_idx], p1[g_idx]
    else:
        u_star[b, 0], u_star[b, 1] = fb0, fb1


def _step(
    p: FloatArray,
    slots_t: FloatArray,
    slots_n: FloatArray,
    speed_n: FloatArray,
    slot_of: IntArray,
    u_prev: FloatArray,
    rand: FloatArray,
    fc: FloatArray,
    ic: NDArray[np.int64],
    robot: FloatArray,
    circles: FloatArray,
    edges: FloatArray,
    reach: FloatArray,
    bounds: FloatArray,
    state: NDArray[np.int64],
) -> tuple[Any, ...]:
    """One control step of every robot; see the module docstring. State arrays are updated in place.

    ``rand``: the step's uniform draws, in the order ``minimize`` consumes them (the initial swarm, then
    each move's ``(robot, c1/c2, particle, dimension)``). ``speed_n``: the slots' speeds along +x over
    the step, for ``aim = "intercept"`` (the operations of fitness.intercept_ahead, in its order).
    """
    m = p.shape[0]
    n_p = ic[0]
    bicycle, world = ic[2] != 0, ic[11] != 0
    lengths, rho, solid = robot[0], robot[1], robot[2] > 0.5
    release_to, release_age, frozen_steps, stuck = state[0], state[1], state[2], state[3]
    length, v_clamp = fc[1], fc[6]
    v_max, gamma_max = fc[9], fc[10]
    here = np.empty((m, 2))
    terms = np.empty((m, 9))  # px, py, th0, tx, ty, back, lat, cos th0, sin th0
    d_now = np.empty(m)
    for b in range(m):
        s = slot_of[b]
        here[b, 0] = slots_t[s, 0]
        here[b, 1] = slots_t[s, 1]
        d_now[b] = math.hypot(here[b, 0] - p[b, 0], here[b, 1] - p[b, 1])
        terms[b, 0], terms[b, 1], terms[b, 2] = p[b, 0], p[b, 1], p[b, 2]
        terms[b, 3], terms[b, 4] = slots_n[s, 0], slots_n[s, 1]
        if ic[12] != 0:  # aim at where a straight drive at v_max meets the slot
            dx = slots_n[s, 0] - p[b, 0]
            dy = slots_n[s, 1] - p[b, 1]
            sp = speed_n[s]
            bb = dx * sp
            a = v_max * v_max - sp * sp
            c = dx * dx + dy * dy
            q = math.sqrt(bb * bb + a * c)
            tau = 0.0
            if a > 0.0:
                tau = c / (q - bb) if bb < 0.0 else (bb + q) / a
            terms[b, 5] = -(sp * tau)
            terms[b, 6] = 0.0
        else:
            terms[b, 5] = fc[7] * d_now[b]
            terms[b, 6] = fc[8] * d_now[b]
        terms[b, 7] = math.cos(p[b, 2])
        terms[b, 8] = math.sin(p[b, 2])
    lo0, hi0, lo1, hi1 = 0.0, v_max, -gamma_max, gamma_max
    vmax0 = v_clamp * (hi0 - lo0)
    vmax1 = v_clamp * (hi1 - lo1)
    box = np.array([lo0, hi0, lo1, hi1, vmax0, vmax1])
    u_star = np.empty((m, 2))
    # robots are independent: one robot's whole search after another, in any order or on several
    # threads, gives the same output; one parallel region per step, one scratch per block of robots
    n_blocks = (m + SEARCH_BLOCK - 1) // SEARCH_BLOCK
    for k in prange(n_blocks):
        x0, x1, v0, v1 = np.empty(n_p), np.empty(n_p), np.empty(n_p), np.empty(n_p)
        p0, p1, pf, fq = np.empty(n_p), np.empty(n_p), np.empty(n_p), np.empty(n_p)
        for b in range(k * SEARCH_BLOCK, min(m, (k + 1) * SEARCH_BLOCK)):
            _search(
                b,
                x0,
                x1,
                v0,
                v1,
                p0,
                p1,
                pf,
                fq,
                rand,
                terms[b],
                u_prev,
                fc,
                ic,
                box,
                circles,
                edges,
                reach[b],
                world,
                u_star,
            )
    nominal = np.empty((m, 2))
    for b in range(m):
        nominal[b, 0] = u_star[b, 0]
        nominal[b, 1] = u_star[b, 0] * math.tan(u_star[b, 1]) / length if bicycle else u_star[b, 1]
    # the chapter's freeze and release (4.11)-(4.16)
    indptr, indices = _blocking(p, d_now, lengths, fc, ic)
    cmd = nominal.copy()
    new_r = np.empty(m, dtype=np.int64)
    new_j = np.empty(m, dtype=np.int64)
    new_why = np.empty(m, dtype=np.int64)
    n_new, hold, released = _freeze(
        p, cmd, indptr, indices, fc, ic, release_to, release_age, frozen_steps, new_r, new_j, new_why
    )
    clear = _guard_clear(p, cmd, rho, solid, bounds, fc)
    swap_i = np.empty(2 * m, dtype=np.int64)
    n_swaps = 0
    if ic[9] > 0:
        n_swaps = _swaps(p, slots_t, slot_of, hold, indptr, indices, stuck, fc, ic, swap_i)
    out = np.empty((m, 9))  # u_star, nominal, commands, slot now (2 columns each), distance to it
    for b in range(m):
        out[b, 0], out[b, 1], out[b, 2], out[b, 3] = u_star[b, 0], u_star[b, 1], nominal[b, 0], nominal[b, 1]
        out[b, 4], out[b, 5], out[b, 6], out[b, 7] = cmd[b, 0], cmd[b, 1], here[b, 0], here[b, 1]
        out[b, 8] = d_now[b]
    # held, released, and the changes since the last step: newly held, no longer held, release ended
    flags = np.zeros((5, m), dtype=np.bool_)
    n_change = n_new
    for b in range(m):
        was_held, was_released = state[4, b] != 0, state[5, b] != 0
        flags[0, b], flags[1, b] = hold[b], released[b]
        flags[2, b] = hold[b] and not was_held
        flags[3, b] = was_held and not hold[b] and not released[b]
        flags[4, b] = was_released and not released[b]
        n_change += int(flags[2, b]) + int(flags[3, b]) + int(flags[4, b])
        state[4, b], state[5, b] = int(hold[b]), int(released[b])
    news = np.empty((3, n_new), dtype=np.int64)
    news[0], news[1], news[2] = new_r[:n_new], new_j[:n_new], new_why[:n_new]
    return out, flags, n_change, indptr, indices, news, swap_i[: 2 * n_swaps], clear


_cost: Callable[..., float] = scalar_cost
_cost_fast: Callable[..., float] = scalar_cost_fast
_world: Callable[..., float] = scalar_world
_world_fast: Callable[..., float] = scalar_world_fast
_half: Callable[..., float] = _half_turn


def _compile(parallel: bool) -> Callable[..., Any]:
    """The compiled step, one thread or several (each cached on disk under its own name)."""
    global _cost, _cost_fast, _world, _world_fast, _half
    if parallel in _compiled:
        return _compiled[parallel]
    import numba

    jit = numba.njit(cache=True, error_model="numpy")
    inline = numba.njit(cache=True, inline="always", error_model="numpy")
    if _cost is scalar_cost:
        compiled = compile_scalars(inline)
        _cost, _cost_fast = compiled["cost"], compiled["cost_fast"]
        _world, _world_fast = compiled["world"], compiled["world_fast"]
        _half = compiled["_half_turn"]
        globals()["_move"] = inline(_move)
        globals()["_search"] = inline(_search)  # inlined: the step's disk cache follows the fitness
        for name in ("_wrap", "_grid_pairs", "_has", "_strong_groups"):
            globals()[name] = jit(globals()[name])
        for name in ("_blocking", "_freeze", "_swaps", "_guard_clear"):
            globals()[name] = jit(globals()[name])
    # one function object per form, so that numba's disk cache keeps the two apart, named with the digest
    # of the modules whose functions it inlines (the cache itself only checks this file)
    fn = _kernel.cache_name(_step, "_step_parallel" if parallel else "_step", _fitness, _models)
    _compiled[parallel] = numba.njit(cache=True, nogil=True, parallel=parallel, error_model="numpy")(fn)
    _kernel.announce_compile(_compiled[parallel])
    return _compiled[parallel]


#: From this many draws on, :func:`fill_uniform` fills the two halves of the buffer on two threads.
SPLIT_FILL_FROM = 200_000


def fill_uniform(rng: np.random.Generator, out: FloatArray, threads: int) -> None:
    """``rng.random(out=out)``: the same numbers and the same final state, on two threads where it pays.

    numpy draws one 64-bit word per double, so the second half is the sequence of a copy of the bit
    generator advanced by the first half's length; filling both halves at once (numpy releases the GIL
    while it fills) and then taking the copy's state leaves ``rng`` as one call would. Only the PCG
    generators split (one ``advance`` step is one word; Philox buffers four words a block), only with
    ``threads > 1`` and from :data:`SPLIT_FILL_FROM` draws on; otherwise it is the one call.
    """
    n = out.shape[0]
    bg = rng.bit_generator
    if threads < 2 or n < SPLIT_FILL_FROM or not isinstance(bg, np.random.PCG64 | np.random.PCG64DXSM):
        rng.random(out=out)
        return
    half = n // 2
    ahead = type(bg)()
    ahead.state = bg.state
    ahead.advance(half)
    other = np.random.Generator(ahead)
    second = threading.Thread(target=other.random, kwargs={"out": out[half:]})
    second.start()
    rng.random(out=out[:half])
    second.join()
    bg.state = ahead.state


def usable_cores() -> int:
    """The cores this process may run on, at most numba's thread pool (``NUMBA_NUM_THREADS``)."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cores = os.cpu_count() or 1
    try:
        import numba
    except ImportError:  # without numba the step is not compiled: nothing to limit
        return max(1, cores)
    pool = int(getattr(numba.config, "NUMBA_NUM_THREADS", cores))  # numba refuses more than its pool
    return max(1, min(cores, pool))


class ThreadChoice:
    """One thread or all usable cores for the PSO, whichever is faster on this machine now.

    Below :data:`PARALLEL_FROM` robots, or with one usable core, always one thread. Otherwise
    ``2 * probes`` steps alternate the two and time them, and the faster median wins. The choice is made
    again every ``recheck`` steps, and at once when the chosen setting's last ``probes`` steps take more
    than ``slack`` times its probing median (the machine got busier: threads that paid may now lose).
    The output does not depend on the choice.
    """

    def __init__(self, probes: int = 3, recheck: int = 400, slack: float = 1.5) -> None:
        self.probes = probes
        self.recheck = recheck
        self.slack = slack
        self.reset()

    def reset(self) -> None:
        """Forget the timings (a new run)."""
        self._times: dict[int, list[float]] = {}
        self._chosen: int | None = None
        self._recent: list[float] = []
        self._steps = 0
        self._since = 0

    def threads(self, m: int, cores: int) -> int:
        """The thread count for the next step of ``m`` robots on ``cores`` usable cores."""
        if m < PARALLEL_FROM or cores < 2:
            return 1
        if self._chosen is not None and self._since < self.recheck:
            return self._chosen
        if self._chosen is not None:
            self._times, self._chosen = {}, None
        done = sum(len(v) for v in self._times.values())
        return 1 if done % 2 == 0 else cores

    def record(self, threads: int, seconds: float) -> None:
        """The time of a step run with ``threads``."""
        self._steps += 1
        self._since += 1
        if self._chosen is not None:
            self._recent = [*self._recent[1 - self.probes :], seconds]
            usual = float(np.median(self._times[self._chosen]))
            if len(self._recent) == self.probes and float(np.median(self._recent)) > self.slack * usual:
                self._since = self.recheck  # slower than when it was chosen: choose again now
            return
        self._times.setdefault(threads, []).append(seconds)
        if len(self._times) == 2 and all(len(v) >= self.probes for v in self._times.values()):
            self._chosen = min(self._times, key=lambda k: float(np.median(self._times[k])))
            self._recent, self._since = [], 0


class FusedStep:
    """The compiled step of one controller: its constants, the freeze filter's state and scratch arrays.

    Parameters
    ----------
    consts : dict
        The float constants named in :data:`F_NAMES` and the integer ones in :data:`I_NAMES`.
    footprints : ndarray, shape (m, 2)
    circles, edges, reach : ndarray
        The fitness's world term (fitness.World), or empty.
    bounds : ndarray, shape (B, 3)
        Bounding circles ``x, y, r`` of the guard's obstacles.
    """

    def __init__(
        self,
        consts: dict[str, float],
        footprints: FloatArray,
        circles: FloatArray,
        edges: FloatArray,
        reach: FloatArray,
        bounds: FloatArray,
    ) -> None:
        if not _kernel.available():
            raise ValueError(_kernel.NUMBA_MISSING)
        self.fc = np.array([float(consts[k]) for k in F_NAMES])
        self.ic = np.array([int(consts[k]) for k in I_NAMES], dtype=np.int64)
        foot = np.asarray(footprints, dtype=float)
        m = foot.shape[0]
        rho = 0.5 * np.hypot(foot[:, 0], foot[:, 1])
        self.robot = np.ascontiguousarray([foot[:, 0], rho, (foot > 0).all(axis=1)], dtype=float)
        self.circles = np.ascontiguousarray(circles, dtype=float).reshape(-1, 3)
        self.edges = np.ascontiguousarray(edges, dtype=float).reshape(-1, 4)
        self.reach = np.ascontiguousarray(reach, dtype=float) if len(reach) else np.zeros(m)
        self.bounds = np.ascontiguousarray(bounds, dtype=float).reshape(-1, 3)
        n_p = int(consts["n_p"])
        #: the freeze filter's and the swaps' memory: release_to (-1: none), release_age, frozen_steps,
        #: stuck, and whether each robot was held and released in the last step
        self.state = np.zeros((6, m), dtype=np.int64)
        self.state[0] = -1
        self.choice = ThreadChoice()
        self.cores = usable_cores()
        # every draw of a step, refilled from the generator each step (what minimize would draw)
        self.rand = np.empty(m * n_p * 2 * (1 + 2 * int(consts["n_moves"])))

    def __call__(
        self,
        poses: FloatArray,
        slots_t: FloatArray,
        slots_n: FloatArray,
        speed_n: FloatArray,
        slot_of: IntArray,
        u_prev: FloatArray,
        rng: np.random.Generator,
        world: bool,
    ) -> tuple[Any, ...]:
        """The kernel's outputs for this step (``slot_of`` is swapped in place)."""
        m = poses.shape[0]
        live = m >= PARALLEL_FROM and self.cores > 1  # else always one thread: nothing to time
        threads = self.choice.threads(m, self.cores) if live else 1
        # one compiled form a run: the threaded one for all of a large group's steps, one thread or many
        # (the output does not depend on the thread count), so that its first run compiles once, not twice
        kernel = _compile(live)
        ic = self.ic
        if bool(ic[11]) != world:
            ic = ic.copy()
            ic[11] = int(world)
        if live:
            import numba

            numba.set_num_threads(threads)
        start = time.perf_counter() if live else 0.0
        fill_uniform(rng, self.rand, threads)
        out = kernel(
            poses,
            slots_t,
            slots_n,
            speed_n,
            slot_of,
            u_prev,
            self.rand,
            self.fc,
            ic,
            self.robot,
            self.circles,
            self.edges,
            self.reach,
            self.bounds,
            self.state,
        )
        if live:
            self.choice.record(threads, time.perf_counter() - start)
        return tuple(out)
