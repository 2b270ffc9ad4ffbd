"""PSO engine quality and speed: ``pso.minimize`` with each boundary rule against pyswarms' GlobalBestPSO.

Four 30-D test functions (Rastrigin, Rosenbrock, Sphere, Griewank), P = 30 particles, 1000 iterations,
the same coefficients (w = 0.7298, c1 = c2 = 1.49618, Clerc-Kennedy) in both, ``--seeds`` seeds. For each
function it prints the median best value of every rule, with our velocity clamp (``v_clamp`` 0.5 of the
box, the default) and without one (``inf``, as pyswarms by default), starting at rest (the default) and
with initial velocities up to 0.1 of the box (``v_init``; pyswarms draws them in [0, 1)), and of every
pyswarms boundary strategy; and the time of each as a ratio to the pyswarms strategy with the best
median (the anchor), for both engines (``numpy``, ``numba``; their results are the same bit for bit).
The runs of one seed are timed one after the other, seed by seed, so that a change in the machine's load
hits all of them alike. Then ``--batch`` swarms on Rastrigin in one batched ``minimize`` call against as
many pyswarms runs, with the time the cost function alone takes for that batch (no engine can beat the
ratio it leaves), once with the numpy Rastrigin and once with a numba-compiled one
(``compiled_rastrigin``, within 1e-15 of it) on both sides. pyswarms (``pip install -e '.[bench]'``)
draws from numpy's global random state, which is seeded per run here; ``minimize`` uses its own
generators.

    python benchmarks/bench_pso.py [--seeds 10] [--iters 1000] [--batch 100] [--functions rastrigin ...]
"""

from __future__ import annotations

import argparse
import logging
import math
import time
from collections.abc import Callable

import numpy as np

from formationlab.optim.pso import BOUNDARIES, CLERC_KENNEDY, PSOOptions, minimize, numba_available

W, C1, C2 = CLERC_KENNEDY
DIM, PARTICLES = 30, 30


def rastrigin(x: np.ndarray) -> np.ndarray:
    return 10.0 * x.shape[-1] + (x**2 - 10.0 * np.cos(2.0 * np.pi * x)).sum(axis=-1)


def rosenbrock(x: np.ndarray) -> np.ndarray:
    return (100.0 * (x[..., 1:] - x[..., :-1] ** 2) ** 2 + (1.0 - x[..., :-1]) ** 2).sum(axis=-1)


def sphere(x: np.ndarray) -> np.ndarray:
    return (x**2).sum(axis=-1)


def griewank(x: np.ndarray) -> np.ndarray:
    i = np.sqrt(np.arange(1, x.shape[-1] + 1))
    return 1.0 + (x**2).sum(axis=-1) / 4000.0 - np.cos(x / i).prod(axis=-1)


#: Taylor coefficients of sin on [-pi/2, pi/2] (the last term is below 3e-16 there).
SIN_TAYLOR = np.array([(-1.0) ** k / math.factorial(2 * k + 1) for k in range(12)])


def _rastrigin_rows(x: np.ndarray) -> np.ndarray:
    """Rastrigin of each row of ``x`` (n, D), cos(2 pi v) as 1 - 2 sin(pi t)^2 with t = v - round(v).

    Within 1e-15 of :func:`rastrigin` relative to the value; compiled by numba (:func:`compiled_rastrigin`).
    """
    n, d = x.shape
    out = np.empty(n)
    for i in range(n):
        acc = 10.0 * d
        for k in range(d):
            v = x[i, k]
            y = np.pi * (v - np.floor(v + 0.5))
            y2 = y * y
            s = SIN_TAYLOR[11]
            for q in range(10, -1, -1):
                s = s * y2 + SIN_TAYLOR[q]
            s *= y
            acc += v * v - 10.0 * (1.0 - 2.0 * s * s)
        out[i] = acc
    return out


_COMPILED: list[Callable[[np.ndarray], np.ndarray]] = []


def compiled_rastrigin(x: np.ndarray) -> np.ndarray:
    """Rastrigin over the last axis of ``x`` (any leading shape) with the numba-compiled row loop."""
    if not _COMPILED:
        import numba

        _COMPILED.append(numba.njit(cache=True)(_rastrigin_rows))
    flat = np.ascontiguousarray(x).reshape(-1, x.shape[-1])
    return _COMPILED[0](flat).reshape(x.shape[:-1])


FUNCTIONS: dict[str, tuple[Callable[[np.ndarray], np.ndarray], float]] = {
    "rastrigin": (rastrigin, 5.12),
    "rosenbrock": (rosenbrock, 5.0),
    "sphere": (sphere, 5.12),
    "griewank": (griewank, 600.0),
}
PYSWARMS_MODES = ("periodic", "reflective", "nearest", "random")
#: Our velocity clamps: the default (half the box width per iteration) and none.
CLAMPS = (0.5, math.inf)
#: Our initial velocities (fractions of the box width): at rest (the default) and up to 0.1.
V_INITS = (0.0, 0.1)
#: (boundary rule, v_clamp, v_init)
Config = tuple[str, float, float]
CONFIGS: list[Config] = [(r, c, v) for r in BOUNDARIES for c in CLAMPS for v in V_INITS]


def label(cfg: Config) -> str:
    return f"{cfg[0]} {cfg[1]:g} {cfg[2]:g}"


def ours(
    fn: Callable[[np.ndarray], np.ndarray], half: float, cfg: Config, engine: str, seed: int, iters: int
) -> float:
    rule, clamp, v_init = cfg
    opt = PSOOptions(
        n_particles=PARTICLES,
        max_iter=iters,
        max_reinit=0,
        boundary=rule,
        v_clamp=clamp,
        v_init=v_init,
        engine=engine,
    )
    return float(minimize(fn, -half * np.ones(DIM), half * np.ones(DIM), options=opt, rng=seed).fun)


def theirs(fn: Callable[[np.ndarray], np.ndarray], half: float, mode: str, seed: int, iters: int) -> float:
    import pyswarms as ps

    np.random.seed(seed)  # noqa: NPY002 (pyswarms draws from the global state; only here)
    bounds = (-half * np.ones(DIM), half * np.ones(DIM))
    opt = ps.single.GlobalBestPSO(
        n_particles=PARTICLES,
        dimensions=DIM,
        options={"c1": C2, "c2": C1, "w": W},
        bounds=bounds,
        bh_strategy=mode,
    )
    cost, _ = opt.optimize(fn, iters=iters, verbose=False)
    return float(cost)


def interleaved(runs: dict[str, Callable[[int], float]], seeds: int) -> dict[str, tuple[float, float]]:
    """Median best over the seeds and mean time per run of every entry, timed seed by seed."""
    vals: dict[str, list[float]] = {k: [] for k in runs}
    secs = dict.fromkeys(runs, 0.0)
    for s in range(seeds):
        for k, run in runs.items():
            t0 = time.perf_counter()
            vals[k].append(run(s))
            secs[k] += time.perf_counter() - t0
    return {k: (float(np.median(vals[k])), secs[k] / seeds) for k in runs}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--iters", type=int, default=1000)
    ap.add_argument("--batch", type=int, default=100)
    ap.add_argument("--functions", nargs="*", choices=list(FUNCTIONS), default=list(FUNCTIONS))
    args = ap.parse_args()
    logging.getLogger("pyswarms").setLevel(logging.ERROR)
    logging.disable(logging.INFO)
    engines = ("numpy", "numba") if numba_available() else ("numpy",)
    if "numba" in engines:  # compile (or load from the disk cache) outside the timings
        ours(sphere, 1.0, ("clip", 0.5, 0.0), "numba", 0, 3)
    print(
        f"30-D, P = {PARTICLES}, {args.iters} iterations, {args.seeds} seeds; speed = anchor time / run time"
    )
    summary: dict[Config, list[tuple[str, bool, bool]]] = {cfg: [] for cfg in CONFIGS}
    for name in args.functions:
        fn, half = FUNCTIONS[name]
        runs: dict[str, Callable[[int], float]] = {}
        for mode in PYSWARMS_MODES:
            runs[f"pyswarms {mode}"] = lambda s, f=fn, h=half, m=mode: theirs(f, h, m, s, args.iters)
        for cfg in CONFIGS:
            for engine in engines:
                runs[f"{label(cfg)} {engine}"] = lambda s, f=fn, h=half, c=cfg, e=engine: ours(
                    f, h, c, e, s, args.iters
                )
        rows = interleaved(runs, args.seeds)
        anchor = min((k for k in rows if k.startswith("pyswarms")), key=lambda k: rows[k][0])
        a_val, a_time = rows[anchor]
        print(f"\n{name} (anchor: {anchor}, median {a_val:.4g}, {a_time * 1e3:.0f} ms per run)")
        head = f"{'run':<22}{'v_clamp':>8}{'v_init':>7}{'median best':>13}"
        print(head + "".join(f"{e + ' speed':>13}" for e in engines))
        for mode in PYSWARMS_MODES:
            val, sec = rows[f"pyswarms {mode}"]
            print(f"{'pyswarms ' + mode:<22}{'none':>8}{'U[0,1)':>7}{val:>13.4g}{a_time / sec:>12.2f}x")
        for cfg in CONFIGS:
            val = rows[f"{label(cfg)} {engines[0]}"][0]
            speed = {e: a_time / rows[f"{label(cfg)} {e}"][1] for e in engines}
            text = "".join(f"{speed[e]:>12.2f}x" for e in engines)
            print(f"{'minimize ' + cfg[0]:<22}{cfg[1]:>8g}{cfg[2]:>7g}{val:>13.4g}{text}")
            summary[cfg].append((name, val <= a_val, speed[engines[-1]] >= 3.0))
    if args.functions:
        print(f"\nmedian <= pyswarms' best (ok/worse), speed >= 3x (ok/slow), {engines[-1]} engine:")
        for cfg, hits in summary.items():
            text = ", ".join(f"{n} {'ok' if q else 'worse'}/{'ok' if t else 'slow'}" for n, q, t in hits)
            print(f"  {cfg[0]:<9} v_clamp {cfg[1]:<4g} v_init {cfg[2]:<4g} {text}")
    if args.batch > 0:
        batched(args.batch, args.iters, engines)


#: Settings of the batch runs: every rule with the defaults, and Rastrigin's best single-swarm setting.
BATCH_CONFIGS: list[Config] = [(r, 0.5, 0.0) for r in BOUNDARIES] + [("periodic", math.inf, 0.1)]


def batched(b: int, iters: int, engines: tuple[str, ...]) -> None:
    """``b`` swarms on Rastrigin in one call against ``b`` pyswarms runs, with each of the two costs.

    The machine's load drifts, so every batched call gets its own anchor: 10 pyswarms runs with the same
    cost function timed just before it, scaled to ``b``. The cost function's time is measured inside the
    call. With the numpy cost both sides evaluate :func:`rastrigin`; with the compiled one both
    :func:`compiled_rastrigin`. After each setting and cost a line says whether every engine gave the same
    bests.
    """
    half = 5.12
    lo, hi = -half * np.ones((b, DIM)), half * np.ones((b, DIM))
    n_anchor = min(b, 10)
    costs = {"numpy": rastrigin}
    if numba_available():
        compiled_rastrigin(lo[:1, None])  # compile (or load from the cache) outside the timings
        costs["compiled"] = compiled_rastrigin
    print(f"\n{b} swarms on Rastrigin-30: one batched call against {b} pyswarms runs (periodic, the best)")
    print(f"  (the pyswarms time is {n_anchor} runs timed just before each call, times {b / n_anchor:g})")
    print(f"  {'setting':<30}{'cost':>9}{'pyswarms':>9}{'ours':>8}{'ratio':>8}{'in cost':>9}{'median':>8}")
    for cfg in BATCH_CONFIGS:
        for cost_name, fn in costs.items():
            found: list[np.ndarray] = []
            for engine in engines:
                found.append(_batch_row(fn, cost_name, cfg, engine, lo, hi, iters, n_anchor))
            same = all(np.array_equal(found[0], f) for f in found)
            print(f"  {'':<30}{'engines give the same bests' if same else 'ENGINES DIFFER'}")


def _batch_row(
    fn: Callable[[np.ndarray], np.ndarray],
    cost_name: str,
    cfg: Config,
    engine: str,
    lo: np.ndarray,
    hi: np.ndarray,
    iters: int,
    n_anchor: int,
) -> np.ndarray:
    """One batched call and its anchor; prints the row and returns the swarms' best values."""
    b = lo.shape[0]
    t0 = time.perf_counter()
    for s in range(n_anchor):
        theirs(fn, 5.12, "periodic", 1000 + s, iters)
    t_theirs = (time.perf_counter() - t0) * b / n_anchor
    in_cost = [0.0]

    def timed_cost(x: np.ndarray, acc: list[float] = in_cost) -> np.ndarray:
        t = time.perf_counter()
        out = fn(x)
        acc[0] += time.perf_counter() - t
        return out

    rule, clamp, v_init = cfg
    opt = PSOOptions(
        n_particles=PARTICLES,
        max_iter=iters,
        max_reinit=0,
        boundary=rule,
        v_clamp=clamp,
        v_init=v_init,
        engine=engine,
    )
    t0 = time.perf_counter()
    res = minimize(timed_cost, lo, hi, options=opt, rng=0)
    t_ours = time.perf_counter() - t0
    fun = np.asarray(res.fun)
    what = f"{rule} {clamp:g} {v_init:g} {engine}"
    print(
        f"  {what:<30}{cost_name:>9}{t_theirs:>8.1f}s{t_ours:>7.2f}s{t_theirs / t_ours:>7.1f}x"
        f"{in_cost[0] / t_ours:>9.0%}{float(np.median(fun)):>8.4g}",
        flush=True,
    )
    return fun


if __name__ == "__main__":
    main()
