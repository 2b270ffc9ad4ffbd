"""Compiled PSO step of the section-4 controller, for the optional ``numba`` backend (spec 8.8).

One call runs every robot's swarm for one control step: the initial evaluation and ``G`` PSO iterations
of (3.1) on the fitness (4.4)-(4.6), with loops over robots and particles compiled by numba. The random
numbers are drawn by the caller with numpy in exactly the order :func:`formationlab.pso.minimize` draws
them, and the arithmetic follows :meth:`SwarmController.cost_function` and ``minimize`` operation by
operation. The two backends therefore pick the same commands unless a last-bit difference between
numpy's and the C library's ``sin``, ``cos``, ``arctan2`` or ``hypot`` changes which particle is best,
and the generator is left in the same state.

numba is an optional dependency (``pip install 'formationlab[fast]'``); :func:`available` says whether it
can be imported. The kernel is compiled on first use (a few seconds) and cached on disk. From
``PARALLEL_FROM`` robots on, a multi-threaded variant spreads the robots over all cores; the robots do not
interact within the PSO, so the output is the same.
"""

from __future__ import annotations

import math
import types
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["available", "swarm_pso"]

FloatArray = NDArray[np.float64]

try:
    from numba import prange
except ImportError:  # the kernel is only compiled with numba; without it this module only says so
    prange = range  # type: ignore[misc]

_compiled: dict[bool, Callable[..., None]] = {}
#: From this many robots on, the kernel runs its robots on all cores.
PARALLEL_FROM = 64


def available() -> bool:
    """Whether numba can be imported."""
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def _pso_all_robots(
    terms: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    init: FloatArray,
    r0: FloatArray,
    block: FloatArray,
    consts: FloatArray,
    bicycle: bool,
    out: FloatArray,
) -> None:
    """Every robot's PSO for one step; the best command of robot ``b`` is written to ``out[b]``.

    ``terms`` (7, m): x, y, theta of the robot, x, y of its slot at ``t_{k+1}``, ``k_back d`` and ``k_lat d``.
    ``init`` (m, 2) the warm start, ``r0`` (m, P, 2) the draws of the initial swarm, ``block``
    (G, m, 2, P, 2) the draws of (3.1). ``consts``: dt, vehicle length, angle weight, w, c1_max, c2_max,
    velocity clamp (as a fraction of the box width).
    """
    dt, length, weight, w, c1, c2, v_clamp = (
        consts[0],
        consts[1],
        consts[2],
        consts[3],
        consts[4],
        consts[5],
        consts[6],
    )
    m = r0.shape[0]
    n_p = r0.shape[1]
    n_moves = block.shape[0]
    two_pi = 2.0 * math.pi
    for b in prange(m):  # robots are independent: any order, or several threads, gives the same output
        x = np.empty((n_p, 2))
        vel = np.empty((n_p, 2))
        pbest = np.empty((n_p, 2))
        pfit = np.empty(n_p)
        px, py, th0 = terms[0, b], terms[1, b], terms[2, b]
        tx, ty, back, lat = terms[3, b], terms[4, b], terms[5, b], terms[6, b]
        for d in range(2):
            width = hi[b, d] - lo[b, d]
            for p in range(n_p):
                x[p, d] = lo[b, d] + r0[b, p, d] * width
            # the warm start replaces particle 0, clipped to the box
            x[0, d] = min(max(init[b, d], lo[b, d]), hi[b, d])
        vel[:, :] = 0.0
        pfit[:] = np.inf
        pbest[:, :] = x
        g_idx = 0
        gfit = np.inf
        fb0, fb1, fb_rank = x[0, 0], x[0, 1], np.inf
        for it in range(n_moves + 1):
            k_best = 0
            k_raw = -1
            f_raw = np.inf
            for p in range(n_p):
                v = x[p, 0]
                gamma = x[p, 1]
                dth = (v * math.tan(gamma) / length if bicycle else gamma) * dt
                half = 0.5 * dth
                h = half + 1e-300
                chord = v * dt * (math.sin(h) / h)
                mid = th0 + half
                dx = tx - (px + chord * math.cos(mid))
                dy = ty - (py + chord * math.sin(mid))
                dist = math.hypot(dx, dy)
                dxv = dx - back
                sign = 1.0 if dy > 0.0 else (-1.0 if dy < 0.0 else 0.0)
                dyv = dy - lat * sign
                a = math.pi - (th0 + dth - math.atan2(dyv, dxv + length))
                # Python's float modulo, which numpy's mod also follows (fmod, then the divisor's sign)
                theta = abs(math.pi - a % two_pi)
                f = dist + weight * theta if weight != 1.0 else dist + theta
                if f < pfit[p]:
                    pfit[p] = f
                    pbest[p, 0] = x[p, 0]
                    pbest[p, 1] = x[p, 1]
                if pfit[p] < pfit[k_best]:
                    k_best = p
                if f < f_raw:  # the least cost seen, for the fallback (NaN never qualifies)
                    f_raw = f
                    k_raw = p
            if pfit[k_best] < gfit:  # strictly better only, as in minimize
                g_idx = k_best
                gfit = pfit[k_best]
            if not math.isfinite(gfit) and k_raw >= 0 and f_raw < fb_rank:
                fb0, fb1, fb_rank = x[k_raw, 0], x[k_raw, 1], f_raw
            if it == n_moves:
                break
            g0, g1 = pbest[g_idx, 0], pbest[g_idx, 1]
            for d in range(2):
                g = g0 if d == 0 else g1
                vmax = v_clamp * (hi[b, d] - lo[b, d])
                for p in range(n_p):
                    c1r = c1 * block[it, b, 0, p, d]
                    c2r = c2 * block[it, b, 1, p, d]
                    nv = vel[p, d] * w + c1r * (g - x[p, d]) + c2r * (pbest[p, d] - x[p, d])
                    nv = min(max(nv, -vmax), vmax)
                    if not math.isfinite(gfit):  # no usable best yet: the swarm waits
                        nv = 0.0
                    vel[p, d] = nv
                    x[p, d] = min(max(x[p, d] + nv, lo[b, d]), hi[b, d])
        if math.isfinite(gfit):
            out[b, 0] = pbest[g_idx, 0]
            out[b, 1] = pbest[g_idx, 1]
        else:
            out[b, 0] = fb0
            out[b, 1] = fb1


def _kernel(parallel: bool) -> Callable[..., None]:
    """The compiled kernel, serial or multi-threaded (cached on disk under its own name)."""
    if parallel not in _compiled:
        import numba

        fn = _pso_all_robots
        if parallel:  # a second function object, so that numba's disk cache keeps the two apart
            fn = types.FunctionType(fn.__code__, fn.__globals__, "_pso_all_robots_parallel")
            fn.__qualname__ = fn.__name__
        _compiled[parallel] = numba.njit(cache=True, nogil=True, parallel=parallel)(fn)
    return _compiled[parallel]


def swarm_pso(
    terms: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    init: FloatArray,
    rng: np.random.Generator,
    n_particles: int,
    n_iterations: int,
    consts: tuple[float, ...],
    bicycle: bool,
) -> FloatArray:
    """Best command ``(m, 2)`` of every robot's swarm; draws from ``rng`` as ``minimize`` would.

    ``n_iterations`` counts the cost evaluations (``G + 1``), as ``PSOOptions.max_iter`` does.
    """
    m = lo.shape[0]
    r0 = rng.random((m, n_particles, 2))
    n_moves = n_iterations - 1
    block: Any = rng.random((n_moves, m, 2, n_particles, 2)) if n_moves > 0 else np.zeros((0, m, 2, 1, 2))
    out = np.empty((m, 2))
    _kernel(m >= PARALLEL_FROM)(
        np.ascontiguousarray(terms),
        lo,
        hi,
        np.ascontiguousarray(init),
        r0,
        block,
        np.asarray(consts, dtype=float),
        bicycle,
        out,
    )
    return out
