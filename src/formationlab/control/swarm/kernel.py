"""Compiled PSO step of the section-4 controller, for the optional ``numba`` backend (docs/theory.md §8.8).

:func:`swarm_pso` runs every robot's swarm for one control step: the initial evaluation and ``G`` PSO
iterations of (3.1) on the fitness (4.4)-(4.6), with loops over robots and particles compiled by numba.
The random numbers are drawn with numpy in exactly the order and chunks
:func:`formationlab.optim.pso.minimize` draws them; the fitness is
:func:`formationlab.control.swarm.fitness.scalar_cost`, the twin of ``cost_function``, and the updates
follow ``minimize`` operation by operation. The two backends therefore pick the same commands unless a
last-bit difference between numpy's and the C library's ``sin``, ``cos``, ``tan``, ``arctan2`` or
``hypot`` changes which particle is best, and the generator is left in the same state.

numba is an optional dependency (``pip install 'formationlab[fast]'``); :func:`available` says whether it
can be imported. The kernel is compiled on first use (about a minute) and cached on disk. From
``PARALLEL_FROM`` robots on, a multi-threaded variant spreads the robots over all cores; the robots do not
interact within the PSO, so the output is the same.
"""

from __future__ import annotations

import hashlib
import logging
import math
import types
from collections.abc import Callable
from pathlib import Path
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray

from formationlab._typing import FloatArray, RngLike
from formationlab.control.swarm import fitness as _fitness
from formationlab.control.swarm.fitness import (
    World,
    compile_scalars,
    scalar_cost,
    scalar_cost_fast,
    scalar_world,
    scalar_world_fast,
)
from formationlab.core import models as _models
from formationlab.optim.pso import _Streams, initial_swarm, moves_per_chunk

__all__ = ["available", "swarm_pso"]


try:
    from numba import prange
except ImportError:  # the kernel is only compiled with numba; without it this module only says so
    prange = range  # type: ignore[misc]

_compiled: dict[bool, Callable[..., None]] = {}
#: The fitness the kernel calls: replaced by its compiled form before the kernel is compiled.
_scalar_cost: Callable[..., float] = scalar_cost
_scalar_world: Callable[..., float] = scalar_world
_scalar_cost_fast: Callable[..., float] = scalar_cost_fast
_scalar_world_fast: Callable[..., float] = scalar_world_fast
#: What the first compiled run prints while numba compiles (once; nothing when the cache is warm).
COMPILING = (
    "formationlab: compiling the swarm step with numba, once: 1 to 3 minutes (later runs load it from"
    " numba's disk cache)"
)
_announced = False
log = logging.getLogger(__name__)
NUMBA_MISSING = "backend 'numba' needs numba, which is not installed: pip install 'formationlab[fast]'"
#: From this many robots on, the kernel runs its robots on all cores.
PARALLEL_FROM = 64


def available() -> bool:
    """Whether numba can be imported."""
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def _pso_iterations(
    terms: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    x: FloatArray,
    vel: FloatArray,
    pbest: FloatArray,
    pfit: FloatArray,
    g_idx: NDArray[np.int64],
    gfit: FloatArray,
    fb: FloatArray,
    fb_rank: FloatArray,
    block: FloatArray,
    consts: FloatArray,
    bicycle: bool,
    final: bool,
    world: bool,
    site: float,
    circles: FloatArray,
    edges: FloatArray,
    reach: FloatArray,
    repulsion: float,
    look: float,
    fast: bool,
) -> None:
    """``len(block)`` PSO iterations of every robot's swarm, then, with ``final``, one more evaluation.

    An iteration evaluates the particles, updates the bests and moves them. The swarms' state is updated
    in place, so a step can be run in chunks of iterations.

    ``terms`` (7, m): x, y, theta of the robot, x, y of its slot at ``t_{k+1}``, ``k_back d`` and ``k_lat d``.
    State: positions ``x``, velocities ``vel``, personal bests ``pbest`` (m, P, 2) and ``pfit`` (m, P),
    the particle ``g_idx`` holding the group best and its cost ``gfit`` (m,), the fallback point ``fb``
    (m, 2) and its cost ``fb_rank``. ``block`` (k, m, 2, P, 2): the draws of (3.1) for the k moves.
    ``consts``: dt, vehicle length, angle weight, w, c1_max, c2_max, velocity clamp (a fraction of the box
    width). With ``world``, the repulsion of :class:`~formationlab.control.swarm.fitness.World` (``site``,
    ``circles``, ``edges``, ``reach`` per robot, weight ``repulsion``) is added to each cost.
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
    m = x.shape[0]
    n_p = x.shape[1]
    n_moves = block.shape[0]
    for b in prange(m):  # robots are independent: any order, or several threads, gives the same output
        px, py, th0 = terms[0, b], terms[1, b], terms[2, b]
        tx, ty, back, lat = terms[3, b], terms[4, b], terms[5, b], terms[6, b]
        cs, sn = math.cos(th0), math.sin(th0)
        for it in range(n_moves + 1):
            if it == n_moves and not final:
                break
            k_best = 0
            k_raw = -1
            f_raw = np.inf
            for p in range(n_p):
                v, gm = x[b, p, 0], x[b, p, 1]
                if fast:
                    f = _scalar_cost_fast(
                        v, gm, px, py, cs, sn, tx, ty, back, lat, dt, length, weight, bicycle, False
                    )
                else:
                    f = _scalar_cost(v, gm, px, py, th0, tx, ty, back, lat, dt, length, weight, bicycle)
                if world and fast:
                    f = f + _scalar_world_fast(
                        v,
                        gm,
                        px,
                        py,
                        cs,
                        sn,
                        dt,
                        length,
                        bicycle,
                        site,
                        circles,
                        edges,
                        reach[b],
                        repulsion,
                        look,
                    )
                elif world:
                    f = f + _scalar_world(
                        v,
                        gm,
                        px,
                        py,
                        th0,
                        dt,
                        length,
                        bicycle,
                        site,
                        circles,
                        edges,
                        reach[b],
                        repulsion,
                        look,
                    )
                if f < pfit[b, p]:
                    pfit[b, p] = f
                    pbest[b, p, 0] = x[b, p, 0]
                    pbest[b, p, 1] = x[b, p, 1]
                if pfit[b, p] < pfit[b, k_best]:
                    k_best = p
                if f < f_raw:  # the least cost seen, for the fallback (NaN never qualifies)
                    f_raw = f
                    k_raw = p
            if pfit[b, k_best] < gfit[b]:  # strictly better only, as in minimize
                g_idx[b] = k_best
                gfit[b] = pfit[b, k_best]
            if not math.isfinite(gfit[b]) and k_raw >= 0 and f_raw < fb_rank[b]:
                fb[b, 0], fb[b, 1], fb_rank[b] = x[b, k_raw, 0], x[b, k_raw, 1], f_raw
            if it == n_moves:
                break
            for d in range(2):
                g = pbest[b, g_idx[b], d]
                vmax = v_clamp * (hi[b, d] - lo[b, d])
                for p in range(n_p):
                    c1r = c1 * block[it, b, 0, p, d]
                    c2r = c2 * block[it, b, 1, p, d]
                    nv = vel[b, p, d] * w + c1r * (g - x[b, p, d]) + c2r * (pbest[b, p, d] - x[b, p, d])
                    nv = min(max(nv, -vmax), vmax)
                    if not math.isfinite(gfit[b]):  # no usable best yet: the swarm waits
                        nv = 0.0
                    vel[b, p, d] = nv
                    x[b, p, d] = min(max(x[b, p, d] + nv, lo[b, d]), hi[b, d])


def cache_name(fn: Callable[..., Any], name: str, *sources: types.ModuleType) -> Callable[..., Any]:
    """A copy of ``fn`` named ``name`` plus a digest of the source files of the modules ``sources``.

    numba's disk cache of a function is checked against that function's own file only; a kernel that
    inlines functions from other modules (the fitness, the arc) would run stale code after those change.
    With their digest in its name, a changed module gives a new cache entry.
    """
    digest = hashlib.sha1()
    for module in sources:
        digest.update(Path(str(module.__file__)).read_bytes())
    full = f"{name}_{digest.hexdigest()[:10]}"
    py = cast(types.FunctionType, fn)
    out = types.FunctionType(py.__code__, py.__globals__, full)
    out.__qualname__ = full
    return out


def is_cached(dispatcher: Any) -> bool:
    """Whether numba's disk cache holds ``dispatcher`` compiled for this machine, numba and source.

    Read from the cache's index the way numba checks it (the source file's stamp, then the code's hash and
    the machine), without loading or compiling anything; False when it cannot tell.
    """
    try:
        cache = dispatcher._cache
        index = cache._cache_file._load_index()  # empty when the source file changed since
        probe = cache._index_key(None, dispatcher.targetctx.codegen())
        return any(key[1:] == probe[1:] for key in index)
    except Exception:  # another numba's internals: say it compiles rather than wait in silence
        return False


def announce_compile(dispatcher: Any) -> None:
    """Say, once a process, that the compiled swarm step compiles (nothing when numba's cache has it)."""
    global _announced
    if _announced or is_cached(dispatcher):
        return
    _announced = True
    log.warning(COMPILING)  # shown on stderr where logging is not configured (the command line)


def _kernel(parallel: bool) -> Callable[..., None]:
    """The compiled kernel, serial or multi-threaded (cached on disk under its own name)."""
    global _scalar_cost, _scalar_world, _scalar_cost_fast, _scalar_world_fast
    if parallel not in _compiled:
        import numba

        if _scalar_cost is scalar_cost:
            compiled = compile_scalars(numba.njit(cache=True, inline="always"))
            _scalar_cost, _scalar_world = compiled["cost"], compiled["world"]
            _scalar_cost_fast, _scalar_world_fast = compiled["cost_fast"], compiled["world_fast"]

        # a name of its own for each form, so that numba's disk cache keeps the two apart, and with the
        # inlined modules' digest
        name = "_pso_iterations_parallel" if parallel else "_pso_iterations"
        fn = cache_name(_pso_iterations, name, _fitness, _models)
        _compiled[parallel] = numba.njit(cache=True, nogil=True, parallel=parallel)(fn)
        announce_compile(_compiled[parallel])
    return _compiled[parallel]


def swarm_pso(
    terms: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    init: FloatArray,
    rng: RngLike,
    n_particles: int,
    n_iterations: int,
    consts: tuple[float, ...],
    bicycle: bool,
    world: World | None = None,
    fast: bool = False,
) -> FloatArray:
    """Best command ``(m, 2)`` of every robot's swarm, drawing from ``rng`` exactly as ``minimize`` does.

    ``init`` (m, 2) or (1, 2): the warm start (particle 0 of each swarm, clipped to the box).
    ``n_iterations`` counts the cost evaluations (``G + 1``), as ``PSOOptions.max_iter`` does.
    ``world``: the repulsion term near obstacles and the site border. ``fast``: the cheaper fitness.
    """
    m = lo.shape[0]
    n_p = n_particles
    streams = _Streams(rng, m)
    x = initial_swarm(lo, hi, n_p, streams, np.asarray(init, dtype=float).reshape(-1, 1, 2))[0]
    state = (
        x,
        np.zeros(x.shape),  # velocities
        x.copy(),  # personal bests
        np.full((m, n_p), np.inf),
        np.zeros(m, dtype=np.int64),  # the particle holding the group best
        np.full(m, np.inf),
        x[:, 0].copy(),  # the fallback point
        np.full(m, np.inf),
    )
    kernel = _kernel(m >= PARALLEL_FROM)
    c = np.asarray(consts, dtype=float)
    t = np.ascontiguousarray(terms, dtype=float)
    n_moves = n_iterations - 1
    near = (False, np.inf, np.zeros((0, 3)), np.zeros((0, 4)), np.zeros(m), 0.0, 0.0)
    if world is not None:
        near = (True, world.site, world.circles, world.edges, world.reach, world.weight, world.look)
    chunk = moves_per_chunk(m * 2 * n_p * 2, n_moves)
    done = 0
    while True:  # the draws of (3.1) in chunks, as minimize makes them
        k = min(chunk, n_moves - done)
        block = streams.random_block(k, (2, n_p, 2)) if k > 0 else np.zeros((0, m, 2, n_p, 2))
        done += k
        kernel(t, lo, hi, *state, block, c, bicycle, done == n_moves, *near, fast)
        if done == n_moves:
            break
    pbest, g_idx, gfit, fb = state[2], state[4], state[5], state[6]
    best = pbest[np.arange(m), g_idx]
    return np.where(np.isfinite(gfit)[:, None], best, fb)
