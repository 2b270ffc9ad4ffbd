"""Batched particle swarm optimisation (docs/theory.md §6.1) and its convergence analysis (§6.2, §6.3).

The engine knows no robots. It minimises ``B`` independent problems at once: positions ``(B, P, D)``,
a vectorised cost ``(B, P, D) -> (B, P)``, box bounds per swarm, and an optional feasibility test
``(B, P, D) -> (B, P)`` bool. Update (3.1)-(3.2), with the chapter's labels (``c1`` pulls toward the
group best, ``c2`` toward the personal best) and coefficients drawn per particle and per dimension at
every iteration:

    v <- w v + U[0, c1_max] (g_best - x) + U[0, c2_max] (p_best - x),   x <- clip(x + v, box).

``v`` is clamped to ``v_clamp`` of the box width first (``inf``: not at all); ``PSOOptions.boundary``
replaces the final clip by a reflection, a re-draw or a wrap-around, and ``PSOOptions.engine = "numba"``
runs the updates in compiled loops with the same results bit for bit.

Only feasible particles may become personal or group best; infeasible ones are re-drawn uniformly
(docs/theory.md §7.2, §7.3 items 3, 5). Defaults are the Clerc-Kennedy constriction point ``w = 0.7298``,
``c1_max = c2_max = 1.49618``, stable in mean and in mean square (docs/theory.md §6.3); the chapter's
``c_max = 2`` is mean-square stable only for ``1/3 < w < 1/2`` (erratum E9).
"""

from __future__ import annotations

import functools
import logging
import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from formationlab._typing import BoolArray, FloatArray, RngLike

__all__ = [
    "BOUNDARIES",
    "CHAPTER_C_MAX",
    "CLERC_KENNEDY",
    "ENGINES",
    "PSOOptions",
    "PSOResult",
    "PSOStability",
    "minimize",
    "numba_available",
    "stability",
]

log = logging.getLogger(__name__)

Cost = Callable[[FloatArray], FloatArray]
Feasible = Callable[[FloatArray], BoolArray]

#: Clerc & Kennedy (2002) constriction: phi = 4.1 gives chi = 0.72984 and c = chi * 2.05 = 1.49618.
CLERC_KENNEDY = (0.7298, 1.49618, 1.49618)
#: Unstable settings already warned about in this process.
_WARNED: set[tuple[float, float, float]] = set()
#: The chapter's acceleration bound (section 3.3).
CHAPTER_C_MAX = 2.0
#: What happens to a particle component that leaves the box (``PSOOptions.boundary``): ``clip`` puts it
#: on the bound; ``reflect`` mirrors it back into the box and reverses that velocity component;
#: ``random`` re-draws it uniformly in the box; ``periodic`` wraps it around (the box is a torus).
BOUNDARIES: tuple[str, ...] = ("clip", "reflect", "random", "periodic")
#: How :func:`minimize` runs the update between two cost evaluations (``PSOOptions.engine``): ``numpy``
#: (array operations, the default), ``numba`` (one compiled loop over swarms, particles and dimensions;
#: needs the ``fast`` extra) or ``auto`` (``numba`` when it can be imported, else ``numpy``). Both engines
#: give the same particles bit for bit.
ENGINES: tuple[str, ...] = ("numpy", "numba", "auto")


@dataclass(frozen=True)
class PSOOptions:
    """Swarm settings.

    Attributes
    ----------
    n_particles : int
        Particles per swarm ``P``.
    max_iter : int
        Iterations (cost evaluations per particle).
    w : float
        Inertia weight (the "omega" of (3.7)-(3.10), erratum E8).
    c1_max, c2_max : float
        Bounds of the uniform acceleration coefficients toward the group and personal best (3.1).
    v_clamp : float
        Velocity limit per dimension as a fraction of the box width; ``math.inf`` turns the clamp off.
    max_reinit : int
        How many times infeasible initial particles are re-drawn before the run starts (the chapter's
        "until all satisfy" needs a cap, docs/theory.md §7.3 item 5).
    boundary : str
        One of :data:`BOUNDARIES`. ``clip`` (the default) is what every built-in scenario uses.
    engine : str
        One of :data:`ENGINES`; changes the speed, not the result.
    v_init : float
        Initial velocities are drawn uniformly in ``[-v_init, v_init]`` times the box width per dimension;
        0 (the default) starts every particle at rest and draws nothing.
    """

    n_particles: int = 20
    max_iter: int = 50
    w: float = CLERC_KENNEDY[0]
    c1_max: float = CLERC_KENNEDY[1]
    c2_max: float = CLERC_KENNEDY[2]
    v_clamp: float = 0.5
    max_reinit: int = 10
    boundary: str = "clip"
    engine: str = "numpy"
    v_init: float = 0.0

    def __post_init__(self) -> None:
        if self.boundary not in BOUNDARIES:
            raise ValueError(f"boundary = {self.boundary!r}: allowed {', '.join(BOUNDARIES)}")
        if self.engine not in ENGINES:
            raise ValueError(f"engine = {self.engine!r}: allowed {', '.join(ENGINES)}")
        if self.n_particles < 1:
            raise ValueError(f"n_particles = {self.n_particles} must be >= 1")
        if self.max_iter < 1:
            raise ValueError(f"max_iter = {self.max_iter} must be >= 1")
        if not (self.c1_max >= 0 and self.c2_max >= 0):
            raise ValueError(f"c1_max = {self.c1_max}, c2_max = {self.c2_max} must be >= 0")
        if not self.v_clamp > 0:
            raise ValueError(f"v_clamp = {self.v_clamp} must be > 0")
        if not 0.0 <= self.v_init <= 1e6:
            raise ValueError(f"v_init = {self.v_init} must be within [0, 1e6]")
        if self.max_reinit < 0:
            raise ValueError(f"max_reinit = {self.max_reinit} must be >= 0")
        if not all(abs(x) <= 1e6 for x in (self.w, self.c1_max, self.c2_max)):
            raise ValueError(
                f"w = {self.w:g}, c1_max = {self.c1_max:g}, c2_max = {self.c2_max:g} must be within 1e6"
            )


@dataclass(frozen=True)
class PSOResult:
    """Outcome of :func:`minimize`.

    For a single problem (1-D bounds) ``x`` is ``(D,)`` and ``fun``, ``success``, ``fallback`` are
    scalars; for ``B`` problems they are ``(B, D)`` and ``(B,)`` arrays.

    Attributes
    ----------
    x : ndarray
        Best feasible point found (the fallback point where none was feasible).
    fun : float or ndarray
        Its cost.
    nit : int
        Iterations run.
    nfev : int
        Cost evaluations per swarm (``nit * n_particles``).
    success : bool or ndarray
        A feasible point was found.
    fallback : bool or ndarray
        No feasible point: ``x`` is the point of lowest cost among all evaluated, feasible or not.
    message : str
    stable : bool
        The settings are stable in mean and mean square (:func:`stability`).
    """

    x: FloatArray
    fun: FloatArray | float
    nit: int
    nfev: int
    success: BoolArray | bool
    fallback: BoolArray | bool
    message: str
    stable: bool


class _Streams:
    """Uniform draws from one generator for all swarms, or one generator per swarm."""

    def __init__(self, rng: RngLike, n_swarms: int) -> None:
        self.n_swarms = n_swarms
        if isinstance(rng, Sequence) and not isinstance(rng, str | bytes):
            gens = list(rng)
            if len(gens) != n_swarms or not all(isinstance(g, np.random.Generator) for g in gens):
                raise ValueError(f"rng: a sequence must hold one Generator per swarm ({n_swarms})")
            self.per_swarm: list[np.random.Generator] | None = gens
            self.shared = gens[0]
        else:
            self.per_swarm = None
            self.shared = np.random.default_rng(rng)

    def random(self, shape: tuple[int, ...]) -> FloatArray:
        """Uniform [0, 1) draws of shape ``(B, *shape)``."""
        if self.per_swarm is None:
            return self.shared.random((self.n_swarms, *shape))
        return np.stack([g.random(shape) for g in self.per_swarm])

    def random_block(self, n: int, shape: tuple[int, ...]) -> FloatArray:
        """``n`` successive :meth:`random` draws at once, shape ``(n, B, *shape)``.

        Each generator hands out its doubles in order, so the block holds exactly the numbers that ``n``
        calls of :meth:`random` would give, and leaves every generator in the same state.
        """
        if self.per_swarm is None:
            return self.shared.random((n, self.n_swarms, *shape))
        return np.stack([g.random((n, *shape)) for g in self.per_swarm], axis=1)


def _as_batch(lower: ArrayLike, upper: ArrayLike) -> tuple[FloatArray, FloatArray, bool]:
    lo = np.asarray(lower, dtype=float)
    hi = np.asarray(upper, dtype=float)
    if lo.shape != hi.shape or lo.ndim not in (1, 2) or lo.shape[-1] < 1:
        raise ValueError(f"lower and upper must both be (D,) or (B, D); got {lo.shape} and {hi.shape}")
    if not (np.isfinite(lo).all() and np.isfinite(hi).all()):
        raise ValueError("bounds must be finite")
    if (hi < lo).any():
        raise ValueError("every upper bound must be >= its lower bound")
    single = lo.ndim == 1
    return (lo[None], hi[None], True) if single else (lo, hi, False)


#: The most random numbers drawn ahead at once (8 MB), so that memory does not grow with the iterations.
CHUNK_DOUBLES = 1 << 20


def moves_per_chunk(per_move: int, n_moves: int) -> int:
    """How many iterations' draws (``per_move`` numbers each) go into one chunk of at most CHUNK_DOUBLES."""
    return max(1, min(n_moves, CHUNK_DOUBLES // max(per_move, 1)))


def check_stability(opt: PSOOptions) -> PSOStability:
    """The stability verdict of ``opt``'s coefficients; warns the first time a setting is unstable."""
    verdict = _cached_stability(opt.w, opt.c1_max, opt.c2_max)
    if not verdict.stable and (opt.w, opt.c1_max, opt.c2_max) not in _WARNED:
        _WARNED.add((opt.w, opt.c1_max, opt.c2_max))  # once per setting, not once per control step
        log.warning(
            "PSO settings w=%g, c1_max=%g, c2_max=%g are not stable: %s",
            opt.w,
            opt.c1_max,
            opt.c2_max,
            verdict.summary(),
        )
    return verdict


def initial_swarm(
    lo: FloatArray, hi: FloatArray, n_p: int, streams: _Streams, init: ArrayLike | None
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Uniform particles in the box, the first ones replaced by the clipped ``init``; and the box spread.

    Returns ``x``, ``lo3``, ``hi3`` and ``width3``, all ``(B, P, D)``. Small arrays make numpy's per-call
    cost dominate, and broadcasting a (B, 1, D) operand costs several times a same-shape one, so the
    per-swarm constants are spread to (B, P, D) once.
    """
    n_swarms, dim = lo.shape
    width3 = (hi - lo)[:, None].repeat(n_p, axis=1)
    lo3, hi3 = lo[:, None].repeat(n_p, axis=1), hi[:, None].repeat(n_p, axis=1)
    x = lo3 + streams.random((n_p, dim)) * width3
    if init is not None:
        seeds = np.asarray(init, dtype=float)
        if seeds.ndim == 2:
            seeds = seeds[None]
        if seeds.shape[0] != n_swarms:
            seeds = np.broadcast_to(seeds, (n_swarms, *seeds.shape[-2:]))
        k = min(seeds.shape[1], n_p)
        if seeds.shape[2] != dim:
            raise ValueError(f"init must have {dim} columns, got {seeds.shape[2]}")
        x[:, :k] = np.minimum(np.maximum(seeds[:, :k], lo3[:, :k]), hi3[:, :k])
    return x, lo3, hi3, width3


def minimize(
    cost: Cost,
    lower: ArrayLike,
    upper: ArrayLike,
    *,
    options: PSOOptions | None = None,
    rng: RngLike = None,
    feasible: Feasible | None = None,
    violation: Cost | None = None,
    init: ArrayLike | None = None,
    callback: Callable[[int, FloatArray, FloatArray], bool | None] | None = None,
    boundary: str | None = None,
) -> PSOResult:
    """Minimise ``cost`` over a box with a particle swarm, for one or ``B`` problems at once.

    Parameters
    ----------
    cost : callable
        ``(P, D) -> (P,)`` for a single problem (1-D bounds), ``(B, P, D) -> (B, P)`` for a batch.
    lower, upper : array_like, shape (D,) or (B, D)
        Box bounds; particles never leave them.
    options : PSOOptions, optional
    rng : int, Generator, sequence of Generators, or None
        One generator for all swarms, or one per swarm (then a batch gives the same answer as separate
        calls with the same generators).
    feasible : callable, optional
        Same shapes as ``cost``, returns bool. Infeasible particles never become best and are re-drawn.
    violation : callable, optional
        Same shapes as ``cost``, returns how far each particle is from feasible (>= 0). When no particle
        of a swarm is ever feasible, the fallback is the least-violating particle seen
        (docs/theory.md §7.2 step 8) rather than the one of lowest cost.
    init : array_like, shape (k, D) or (B, k, D), optional
        Seed particles (warm start), clipped to the box; the other ``P - k`` are drawn uniformly.
    callback : callable, optional
        ``callback(iteration, g_best (B, D), g_fit (B,))`` after every iteration; returning True stops.
    boundary : str, optional
        One of :data:`BOUNDARIES`; overrides ``options.boundary``.

    Returns
    -------
    PSOResult
    """
    opt = options or PSOOptions()
    rule = opt.boundary if boundary is None else boundary
    if rule not in BOUNDARIES:
        raise ValueError(f"boundary = {rule!r}: allowed {', '.join(BOUNDARIES)}")
    lo, hi, single = _as_batch(lower, upper)
    problem = _Problem(cost, feasible, violation, single, (lo.shape[0], opt.n_particles))
    streams = _Streams(rng, lo.shape[0])
    verdict = check_stability(opt)
    swarm = _Swarm.start(problem, lo, hi, opt, streams, init)
    engine = _choose_engine(opt, rule, swarm, redraw=feasible is not None)
    # Without a callback every iteration runs, so the draws of several iterations are made at once. Hence a
    # cost must not draw from ``rng`` itself.
    draws = _draws(streams, engine.draw_shape, opt.max_iter - 1, callback is None, engine.prepare)
    message = "maximum number of iterations reached"
    for it in range(opt.max_iter):
        f = problem.costs(swarm.x)  # NaN never compares smaller, so a NaN cost never becomes a best
        ok = problem.feasibility(swarm.x)
        engine.update_bests(swarm, f, ok)
        swarm.track_fallback(problem, f)
        if callback is not None and callback(it, swarm.group_best(), swarm.gfit.copy()):
            message = "stopped by callback"
            break
        if it < opt.max_iter - 1:
            engine.move(swarm, next(draws), ok)
    return swarm.result(single, it + 1, message, verdict.stable)


@dataclass(frozen=True)
class _Problem:
    """What :func:`minimize` evaluates, with each answer checked against the swarm's shape ``(B, P)``."""

    cost: Cost
    feasible: Feasible | None
    violation: Cost | None
    single: bool
    shape: tuple[int, int]

    def checked(self, out: NDArray[np.generic], what: str) -> NDArray[np.generic]:
        """``out`` if it has the swarm's shape, else a ValueError naming ``what``."""
        if out.shape != self.shape:
            n_swarms, n_p = self.shape
            want = f"({n_p},)" if self.single else f"({n_swarms}, {n_p})"
            raise ValueError(
                f"{what} returned shape {out.shape[1:] if self.single else out.shape}, expected {want}"
            )
        return out

    def call(
        self, fn: Callable[[FloatArray], NDArray[np.generic]], x: FloatArray, what: str
    ) -> NDArray[np.generic]:
        """``fn`` of the particles ``x`` (B, P, D) as a (B, P) array (a single problem sees (P, D))."""
        out = np.asarray(fn(x[0]) if self.single else fn(x))
        return self.checked(out[None] if self.single else out, what)

    def costs(self, x: FloatArray) -> FloatArray:
        """The cost of every particle, (B, P)."""
        f = np.asarray(self.cost(x) if not self.single else self.call(self.cost, x, "cost"), dtype=float)
        if f.shape != self.shape:
            self.checked(f, "cost")  # raises with the message
        return f

    def feasibility(self, x: FloatArray) -> BoolArray | None:
        """Which particles are feasible (B, P), or None without a feasibility test."""
        return None if self.feasible is None else self.call(self.feasible, x, "feasible").astype(bool)

    def redraw_infeasible(
        self, x: FloatArray, lo: FloatArray, hi: FloatArray, streams: _Streams, max_reinit: int
    ) -> FloatArray:
        """The initial particles ``x``, infeasible ones re-drawn in the box up to ``max_reinit`` times."""
        if self.feasible is None or max_reinit <= 0:
            return x
        # Candidates for every re-draw come in one block, so that each swarm's stream is consumed the same
        # way whatever the other swarms do (a batch then equals separate calls).
        spare = lo[:, None, None] + streams.random((max_reinit, *x.shape[1:])) * (hi - lo)[:, None, None]
        for attempt in range(max_reinit):
            bad = ~self.call(self.feasible, x, "feasible").astype(bool)
            if not bad.any():
                break
            x = np.where(bad[..., None], spare[:, attempt], x)
        return x

    def ranks(self, x: FloatArray, f: FloatArray) -> FloatArray:
        """What orders the fallback candidates: the violation where one is given, else the cost ``f``."""
        return (
            f
            if self.violation is None
            else np.asarray(self.call(self.violation, x, "violation"), dtype=float)
        )


@dataclass(slots=True)
class _Swarm:
    """The particles of one :func:`minimize` call, their bests and the fallback, all per swarm.

    The group best is always the personal best of particle ``g_idx``; ``lo3``, ``hi3`` and ``width3`` are
    the box spread to (B, P, D) (see :func:`initial_swarm`).
    """

    x: FloatArray
    vel: FloatArray
    lo3: FloatArray
    hi3: FloatArray
    width3: FloatArray
    pbest: FloatArray = field(init=False)
    pfit: FloatArray = field(init=False)
    g_idx: NDArray[np.intp] = field(init=False)
    gfit: FloatArray = field(init=False)
    fb_x: FloatArray = field(init=False)
    fb_f: FloatArray = field(init=False)
    fb_rank: FloatArray = field(init=False)
    all_found: bool = False

    def __post_init__(self) -> None:
        n_swarms, n_p = self.x.shape[:2]
        self.pbest, self.pfit = self.x.copy(), np.full((n_swarms, n_p), np.inf)
        self.g_idx, self.gfit = np.zeros(n_swarms, dtype=np.intp), np.full(n_swarms, np.inf)
        self.fb_x, self.fb_f, self.fb_rank = (
            self.x[:, 0].copy(),
            np.full(n_swarms, np.inf),
            np.full(n_swarms, np.inf),
        )

    @classmethod
    def start(
        cls,
        problem: _Problem,
        lo: FloatArray,
        hi: FloatArray,
        opt: PSOOptions,
        streams: _Streams,
        init: ArrayLike | None,
    ) -> _Swarm:
        """The initial swarm: uniform (or ``init``) particles, infeasible ones re-drawn, at rest or not."""
        x, lo3, hi3, width3 = initial_swarm(lo, hi, problem.shape[1], streams, init)
        x = problem.redraw_infeasible(x, lo, hi, streams, opt.max_reinit)
        if opt.v_init > 0:  # after the re-draw candidates, so that v_init = 0 leaves every stream as it was
            vel = (streams.random(x.shape[1:]) * 2.0 - 1.0) * (opt.v_init * width3)
        else:
            vel = np.zeros(x.shape)
        return cls(x, vel, lo3, hi3, width3)

    def group_best(self) -> FloatArray:
        """The group best of every swarm, (B, D), a new array."""
        return self.pbest[np.arange(len(self.g_idx)), self.g_idx]

    def track_fallback(self, problem: _Problem, f: FloatArray) -> None:
        """After the bests of one evaluation ``f``: the lowest-ranked particle seen while a swarm has no best.

        Only the swarms without a feasible best use the fallback, and they have had none at every iteration
        so far, so nothing is tracked once every swarm has found one.
        """
        if not self.all_found:
            self.all_found = bool(np.isfinite(self.gfit).all())
        if self.all_found:
            return
        rank = problem.ranks(self.x, f)
        rows = np.arange(len(rank))
        k_raw = np.argmin(np.where(np.isnan(rank), np.inf, rank), axis=1)
        better = rank[rows, k_raw] < self.fb_rank
        self.fb_x[better] = self.x[rows, k_raw][better]
        self.fb_f[better] = f[rows, k_raw][better]
        self.fb_rank[better] = rank[rows, k_raw][better]

    def result(self, single: bool, nit: int, message: str, stable: bool) -> PSOResult:
        """The outcome after ``nit`` iterations: the group best, or the fallback where there is none."""
        success = np.isfinite(self.gfit)
        x_out = np.where(success[:, None], self.group_best(), self.fb_x)
        f_out = np.where(success, self.gfit, self.fb_f)
        if not success.all():
            message += (
                f"; no feasible point in {int((~success).sum())} of {len(success)} swarm(s): fallback used"
            )
        nfev = nit * self.x.shape[1]
        if single:
            ok = bool(success[0])
            return PSOResult(x_out[0], float(f_out[0]), nit, nfev, ok, not ok, message, stable)
        return PSOResult(x_out, f_out, nit, nfev, success, ~success, message, stable)


def _draws(
    streams: _Streams,
    shape: tuple[int, ...],
    n_moves: int,
    ahead: bool,
    prepare: Callable[[FloatArray], tuple[FloatArray, ...]],
) -> Iterator[tuple[FloatArray, ...]]:
    """Each move's uniform draws ``(B, *shape)``, with what ``prepare`` forms from them, ``n_moves`` in all.

    ``ahead``: the draws of several moves are made at once, in chunks of at most CHUNK_DOUBLES numbers: the
    same numbers in the same order as one draw per move (the generators end in the same state), and
    ``prepare`` runs once per chunk instead of once per move. Otherwise each move draws when it is asked for
    (a callback may stop the run before). ``prepare`` maps a block ``(n, B, *shape)`` to arrays whose first
    axis is the move.
    """
    chunk = moves_per_chunk(streams.n_swarms * math.prod(shape), n_moves) if ahead else 1
    done = 0
    while done < n_moves:
        n = min(chunk, n_moves - done)
        yield from zip(*prepare(streams.random_block(n, shape)), strict=True)
        done += n


class _Engine(Protocol):
    """How :func:`minimize` updates the bests after an evaluation and moves the particles (3.1)-(3.2)."""

    #: One move's draws per swarm: (r1, r2 of (3.1)[, fresh draws for infeasible particles][, draws for
    #: components leaving the box under the ``random`` rule], P, D).
    draw_shape: tuple[int, int, int]

    def prepare(self, block: FloatArray) -> tuple[FloatArray, ...]:
        """What a move needs from a block of draws ``(n, B, *draw_shape)``, each with the move first."""

    def update_bests(self, s: _Swarm, f: FloatArray, ok: BoolArray | None) -> None:
        """Personal and group bests after the evaluation ``f`` (B, P); ``ok``: the feasible particles."""

    def move(self, s: _Swarm, draw: tuple[FloatArray, ...], ok: BoolArray | None) -> None:
        """One move of every particle, with one element of :func:`_draws`."""


def _choose_engine(opt: PSOOptions, rule: str, s: _Swarm, *, redraw: bool) -> _Engine:
    """The engine ``opt.engine`` asks for; ``redraw``: infeasible particles are re-drawn at every move."""
    n_draws = 2 + redraw + (rule == "random")
    shape = (n_draws, s.x.shape[1], s.x.shape[2])
    kernels = _engine_kernels(opt.engine)
    if kernels is None:
        return _NumpyEngine(opt, rule, s, shape)
    return _CompiledEngine(opt, rule, s, shape, kernels, redraw)


class _NumpyEngine:
    """The updates as numpy array operations."""

    def __init__(self, opt: PSOOptions, rule: str, s: _Swarm, shape: tuple[int, int, int]) -> None:
        self.rule, self.draw_shape, self.random = rule, shape, rule == "random"
        self.w, self.c1_max, self.c2_max = opt.w, opt.c1_max, opt.c2_max
        self.clamp = math.isfinite(opt.v_clamp)  # an infinite clamp is none (and inf * 0 would give NaN)
        self.vmax = opt.v_clamp * s.width3 if self.clamp else s.width3
        self.neg_vmax = -self.vmax
        self.flat = s.width3 <= 0  # a zero-width box dimension: every rule puts the particle on the bound
        self.rows = np.arange(s.x.shape[0])

    def prepare(self, block: FloatArray) -> tuple[FloatArray, ...]:
        # the coefficient products of (3.1) once per chunk rather than twice per move
        return block, self.c1_max * block[:, :, 0], self.c2_max * block[:, :, 1]

    def update_bests(self, s: _Swarm, f: FloatArray, ok: BoolArray | None) -> None:
        fit = f if ok is None else np.where(ok, f, np.inf)
        np.copyto(s.pbest, s.x, where=(fit < s.pfit)[..., None])
        s.pfit = np.fmin(s.pfit, fit)  # fmin ignores a NaN cost
        k_best = s.pfit.argmin(axis=1)
        cand = s.pfit[self.rows, k_best]
        # A strictly better personal best replaces the group best; on a tie the old one stays (ties between
        # different points do occur, e.g. where a tuning cost is flat). The particle holding the group best
        # can only change its personal best by beating it, so the group best stays the personal best of
        # particle g_idx and is read from there.
        s.g_idx = np.where(cand < s.gfit, k_best, s.g_idx)
        s.gfit = np.minimum(s.gfit, cand)

    def move(self, s: _Swarm, draw: tuple[FloatArray, ...], ok: BoolArray | None) -> None:
        r, c1r, c2r = draw
        x, pbest = s.x, s.pbest
        # (3.1) with the clamp; new arrays rather than in-place updates, which numpy runs slower here
        vel = s.vel * self.w + c1r * (pbest[self.rows, s.g_idx][:, None] - x) + c2r * (pbest - x)
        if self.clamp:
            vel = np.minimum(np.maximum(vel, self.neg_vmax), self.vmax)
        if not s.all_found:  # a swarm with no feasible particle yet waits for its re-drawn ones
            vel[~np.isfinite(s.gfit)] = 0.0
        u = r[:, -1] if self.random else None
        x = _bounded(self.rule, x + vel, vel, s.lo3, s.hi3, s.width3, self.flat, u)
        if ok is not None and not ok.all():  # infeasible particles are re-drawn (docs/theory.md §7.2 step 6)
            bad = ~ok
            x[bad] = (s.lo3 + r[:, 2] * s.width3)[bad]
            vel[bad] = 0.0
        s.x, s.vel = x, vel


class _CompiledEngine:
    """The same updates in compiled loops, in place (:func:`_best_kernel`, :func:`_move_kernel`)."""

    def __init__(
        self,
        opt: PSOOptions,
        rule: str,
        s: _Swarm,
        shape: tuple[int, int, int],
        kernels: _KernelPair,
        redraw: bool,
    ) -> None:
        self.draw_shape = shape
        self.best_kernel, self.move_kernel = kernels
        self.ok_all = np.ones(s.x.shape[:2], dtype=bool)
        self.lo, self.hi = np.ascontiguousarray(s.lo3[:, 0]), np.ascontiguousarray(s.hi3[:, 0])
        self.coef = (opt.w, opt.c1_max, opt.c2_max, opt.v_clamp)
        rule_code, k_redraw, clamp = BOUNDARIES.index(rule), shape[0] - 1, math.isfinite(opt.v_clamp)
        # the kernel's flags for swarms still waiting for a feasible best, and for none waiting
        self.flags = [(rule_code, k_redraw, redraw, clamp, found) for found in (False, True)]

    def prepare(self, block: FloatArray) -> tuple[FloatArray, ...]:
        return (block,)

    def update_bests(self, s: _Swarm, f: FloatArray, ok: BoolArray | None) -> None:
        ok_c = self.ok_all if ok is None else ok
        self.best_kernel(np.ascontiguousarray(f), ok_c, s.x, s.pbest, s.pfit, s.g_idx, s.gfit)

    def move(self, s: _Swarm, draw: tuple[FloatArray, ...], ok: BoolArray | None) -> None:
        ok_c = self.ok_all if ok is None else ok
        flags = self.flags[s.all_found]
        self.move_kernel(
            s.x, s.vel, s.pbest, s.g_idx, s.gfit, draw[0], ok_c, self.lo, self.hi, self.coef, flags
        )


def numba_available() -> bool:
    """Whether numba (the ``fast`` extra) can be imported, so that ``engine = "numba"`` can run."""
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


_KernelPair = tuple[Callable[..., None], Callable[..., None]]
_compiled_kernels: list[_KernelPair] = []


def _engine_kernels(engine: str) -> _KernelPair | None:
    """The compiled (best update, move) pair for ``engine``, or None for the numpy operations."""
    if engine == "numpy" or (engine == "auto" and not numba_available()):
        return None
    if not _compiled_kernels:
        try:
            import numba
        except ImportError:
            raise ValueError(
                "engine = 'numba' needs numba: pip install 'formationlab[fast]' (or use engine = 'auto')"
            ) from None
        jit = numba.njit(cache=True, nogil=True)
        _compiled_kernels.append((jit(_best_kernel), jit(_move_kernel)))
    return _compiled_kernels[0]


def _best_kernel(
    f: FloatArray,
    ok: BoolArray,
    x: FloatArray,
    pbest: FloatArray,
    pfit: FloatArray,
    g_idx: NDArray[np.intp],
    gfit: FloatArray,
) -> None:
    """Personal and group bests after the evaluation ``f`` (B, P), in place; the loop form of ``minimize``.

    A particle's fitness is ``f`` where ``ok``, else +inf; only a strictly smaller fitness replaces a best
    (so NaN never does), the first particle of least personal best is the candidate, and a tie keeps the
    old group best: the numpy operations' results exactly.
    """
    n_swarms, n_p, dim = x.shape
    for b in range(n_swarms):
        for p in range(n_p):
            fit = f[b, p] if ok[b, p] else np.inf
            if fit < pfit[b, p]:
                pfit[b, p] = fit
                for d in range(dim):
                    pbest[b, p, d] = x[b, p, d]
        k = 0
        best = pfit[b, 0]
        for p in range(1, n_p):
            if pfit[b, p] < best:
                best = pfit[b, p]
                k = p
        if best < gfit[b]:
            g_idx[b] = k
            gfit[b] = best


def _move_kernel(
    x: FloatArray,
    vel: FloatArray,
    pbest: FloatArray,
    g_idx: NDArray[np.intp],
    gfit: FloatArray,
    r: FloatArray,
    ok: BoolArray,
    lo: FloatArray,
    hi: FloatArray,
    coef: tuple[float, float, float, float],
    flags: tuple[int, int, bool, bool, bool],
) -> None:
    """One move (3.1)-(3.2) of every particle in place, with the boundary rule; the loop form of ``minimize``.

    ``r`` is one iteration's draws ``(B, n_draws, P, D)``, ``coef`` is ``(w, c1_max, c2_max, v_clamp)``
    and ``flags`` ``(index of the rule in BOUNDARIES, row of r for the random rule, re-draw the particles
    that are not ok, clamp, every swarm has a group best)``. Every number is formed by the same operations
    in the same order as in the numpy form, so the two agree bit for bit.
    """
    w, c1_max, c2_max, v_clamp = coef
    rule, k_redraw, redraw, clamp, all_found = flags
    n_swarms, n_p, dim = x.shape
    for b in range(n_swarms):
        wait = not all_found and not np.isfinite(gfit[b])
        g = g_idx[b]
        for p in range(n_p):
            fresh = redraw and not ok[b, p]
            for d in range(dim):
                xo = x[b, p, d]
                lo_d = lo[b, d]
                hi_d = hi[b, d]
                width = hi_d - lo_d
                v = (
                    vel[b, p, d] * w
                    + (c1_max * r[b, 0, p, d]) * (pbest[b, g, d] - xo)
                    + (c2_max * r[b, 1, p, d]) * (pbest[b, p, d] - xo)
                )
                if clamp:
                    vm = v_clamp * width
                    if not v >= -vm:  # np.maximum and np.minimum keep a NaN
                        v = v if v != v else -vm
                    if not v <= vm:
                        v = v if v != v else vm
                if wait:
                    v = 0.0
                y = xo + v
                if rule == 2:  # random
                    xn = lo_d + r[b, k_redraw, p, d] * width if (y < lo_d or y > hi_d) else y
                elif rule == 0:  # clip
                    xn = y
                elif width <= 0:  # a flat dimension: on its bound
                    xn = lo_d
                    if rule == 1 and (y < lo_d or y > hi_d):
                        v = -v
                elif rule == 3:  # periodic
                    t = y - lo_d
                    if not 0.0 <= t < width:  # else t % width is t (or +0.0 for -0.0); skip the fmod
                        t = t % width
                    xn = lo_d + (t if t != 0.0 else 0.0)
                else:  # reflect
                    t = y - lo_d
                    if not 0.0 <= t < 2.0 * width:
                        t = t % (2.0 * width)
                    if t == 0.0:
                        t = 0.0
                    xn = lo_d + (2.0 * width - t if t > width else t)
                    if y < lo_d or y > hi_d:
                        v = -v
                if rule != 2:  # as np.maximum, then np.minimum: a NaN stays, a tie keeps the first
                    xn = xn if xn >= lo_d or xn != xn else lo_d
                    xn = xn if xn <= hi_d or xn != xn else hi_d
                if fresh:
                    xn = lo_d + r[b, 2, p, d] * width
                    v = 0.0
                vel[b, p, d] = v
                x[b, p, d] = xn


def _bounded(
    rule: str,
    y: FloatArray,
    vel: FloatArray,
    lo3: FloatArray,
    hi3: FloatArray,
    width3: FloatArray,
    flat: BoolArray,
    u: FloatArray | None,
) -> FloatArray:
    """New positions ``y`` brought back into the box by ``rule``; ``vel`` is updated in place (reflect)."""
    if rule == "clip":
        return np.minimum(np.maximum(y, lo3), hi3)
    if rule == "random":
        if u is None:
            raise RuntimeError("the random boundary rule needs its uniform draws")
        out = (y < lo3) | (y > hi3)
        return np.where(out, lo3 + u * width3, y)
    safe = np.where(flat, 1.0, width3)
    if rule == "periodic":
        wrapped = lo3 + np.mod(y - lo3, safe)
    else:  # reflect: fold onto [lo, lo + 2 width) and mirror the upper half
        t = np.mod(y - lo3, 2.0 * safe)
        mirrored = t > safe
        wrapped = lo3 + np.where(mirrored, 2.0 * safe - t, t)
        out = (y < lo3) | (y > hi3)
        np.negative(vel, out=vel, where=out)
    return np.where(flat, lo3, np.minimum(np.maximum(wrapped, lo3), hi3))


@dataclass(frozen=True)
class PSOStability:
    """Convergence verdicts of (3.7)-(3.10), corrected (docs/theory.md §6.2, §6.3).

    Attributes
    ----------
    w, c1_max, c2_max : float
    c_mean : float
        ``E[c1 + c2] = (c1_max + c2_max) / 2``.
    eigenvalues : ndarray of complex, shape (2,)
        Of the mean system (3.7): ``[[1 - c, -w], [c, w]]`` with ``c = c_mean``.
    order1_radius : float
        Their largest modulus.
    order1_stable : bool
        ``-1 < w < 1`` and ``0 < c_mean < 2 (1 + w)`` (Jury conditions).
    order2_radius : float
        Spectral radius of the second-moment matrix.
    order2_stable : bool
        Mean-square stability (``order2_radius < 1``).
    order2_bound : float
        Poli's bound on ``c1_max = c2_max = c``: ``c < 12 (1 - w^2) / (7 - 5 w)`` (NaN outside -1 < w < 1).
    """

    w: float
    c1_max: float
    c2_max: float
    c_mean: float
    eigenvalues: NDArray[np.complex128]
    order1_radius: float
    order1_stable: bool
    order2_radius: float
    order2_stable: bool
    order2_bound: float

    @property
    def stable(self) -> bool:
        """Stable in both senses."""
        return self.order1_stable and self.order2_stable

    def summary(self) -> str:
        """One line with both verdicts."""
        one = "stable" if self.order1_stable else "UNSTABLE"
        two = "stable" if self.order2_stable else "UNSTABLE"
        return (
            f"order 1 (mean) {one}, spectral radius {self.order1_radius:.4g}; "
            f"order 2 (mean square) {two}, spectral radius {self.order2_radius:.4g}"
        )

    def rows(self) -> list[tuple[str, str, str, bool]]:
        """``(order, condition, spectral radius, stable)`` of both orders, as text for a table."""
        eig = ", ".join(f"{e.real:.4g}{e.imag:+.4g}j" for e in self.eigenvalues)
        bound = "n/a" if math.isnan(self.order2_bound) else f"{self.order2_bound:.4g}"
        return [
            (
                "1 (mean)",
                f"-1 < w < 1 and 0 < c = {self.c_mean:g} < 2(1 + w) = {2 * (1 + self.w):g}; "
                f"eigenvalues {eig}",
                f"{self.order1_radius:.4g}",
                bool(self.order1_stable),
            ),
            (
                "2 (mean square)",
                f"rho(second-moment matrix) < 1; for c1_max = c2_max: c < 12(1 - w^2)/(7 - 5w) = {bound}",
                f"{self.order2_radius:.4g}",
                bool(self.order2_stable),
            ),
        ]


@functools.lru_cache(maxsize=64)
def _cached_stability(w: float, c1_max: float, c2_max: float) -> PSOStability:
    return stability(w, c1_max, c2_max)


def second_moment_matrix(w: float, c1_max: float, c2_max: float) -> FloatArray:
    """Recursion matrix of ``(E x_k^2, E x_k x_{k-1}, E x_{k-1}^2)`` in stagnation (docs/theory.md §6.3)."""
    e_phi = (c1_max + c2_max) / 2.0
    var_phi = (c1_max**2 + c2_max**2) / 12.0
    e_a = 1.0 + w - e_phi
    e_a2 = var_phi + e_a**2
    return np.array([[e_a2, -2.0 * w * e_a, w**2], [e_a, -w, 0.0], [1.0, 0.0, 0.0]])


def stability(w: float, c1_max: float, c2_max: float) -> PSOStability:
    """Order-1 and order-2 stability of the PSO update for ``(w, c1_max, c2_max)`` (docs/theory.md §6.3)."""
    c = (c1_max + c2_max) / 2.0
    if not all(abs(x) <= 1e6 for x in (w, c1_max, c2_max)):  # NaN fails too
        raise ValueError(f"w = {w:g}, c1_max = {c1_max:g}, c2_max = {c2_max:g}: each must be within +-1e6")
    eig = np.linalg.eigvals(np.array([[1.0 - c, -w], [c, w]]))
    rho1 = float(np.abs(eig).max())
    rho2 = float(np.abs(np.linalg.eigvals(second_moment_matrix(w, c1_max, c2_max))).max())
    bound = 12.0 * (1.0 - w**2) / (7.0 - 5.0 * w) if -1.0 < w < 1.0 else float("nan")
    return PSOStability(
        w=float(w),
        c1_max=float(c1_max),
        c2_max=float(c2_max),
        c_mean=float(c),
        eigenvalues=eig.astype(np.complex128),
        order1_radius=rho1,
        order1_stable=bool(-1.0 < w < 1.0 and 0.0 < c < 2.0 * (1.0 + w)),
        order2_radius=rho2,
        order2_stable=bool(rho2 < 1.0),
        order2_bound=float(bound),
    )
