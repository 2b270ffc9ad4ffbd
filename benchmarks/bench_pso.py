"""PSO engine quality and speed: ``pso.minimize`` with each boundary rule against pyswarms' GlobalBestPSO.

Four 30-D test functions (Rastrigin, Rosenbrock, Sphere, Griewank), P = 30 particles, 1000 iterations,
the same coefficients (w = 0.7298, c1 = c2 = 1.49618, Clerc-Kennedy) in both, ``--seeds`` seeds. For each
function it prints the median best value of every rule and of every pyswarms boundary strategy, and the
time of each as a ratio to the pyswarms strategy with the best median (the anchor, timed in the same
process). Then ``--batch`` swarms on Rastrigin in one batched ``minimize`` call against as many pyswarms
runs. pyswarms (``pip install -e '.[bench]'``) draws from numpy's global random state, which is seeded
per run here; ``minimize`` uses its own generators.

    python benchmarks/bench_pso.py [--seeds 10] [--iters 1000] [--batch 100]
"""

from __future__ import annotations

import argparse
import logging
import time
from collections.abc import Callable

import numpy as np

from formationlab.optim.pso import BOUNDARIES, CLERC_KENNEDY, PSOOptions, minimize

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


FUNCTIONS: dict[str, tuple[Callable[[np.ndarray], np.ndarray], float]] = {
    "rastrigin": (rastrigin, 5.12),
    "rosenbrock": (rosenbrock, 5.0),
    "sphere": (sphere, 5.12),
    "griewank": (griewank, 600.0),
}
PYSWARMS_MODES = ("periodic", "reflective", "nearest", "random")


def ours(fn: Callable[[np.ndarray], np.ndarray], half: float, rule: str, seed: int, iters: int) -> float:
    opt = PSOOptions(n_particles=PARTICLES, max_iter=iters, max_reinit=0, boundary=rule)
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


def timed(run: Callable[[int], float], seeds: int) -> tuple[float, float]:
    """Median best over the seeds and the mean time per run."""
    t0 = time.perf_counter()
    vals = [run(s) for s in range(seeds)]
    return float(np.median(vals)), (time.perf_counter() - t0) / seeds


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--iters", type=int, default=1000)
    ap.add_argument("--batch", type=int, default=100)
    args = ap.parse_args()
    logging.getLogger("pyswarms").setLevel(logging.ERROR)
    logging.disable(logging.INFO)
    print(f"30-D, P = {PARTICLES}, {args.iters} iterations, {args.seeds} seeds; time ratio = anchor / run")
    for name, (fn, half) in FUNCTIONS.items():
        rows: dict[str, tuple[float, float]] = {}
        for mode in PYSWARMS_MODES:
            rows[f"pyswarms {mode}"] = timed(
                lambda s, f=fn, h=half, m=mode: theirs(f, h, m, s, args.iters), args.seeds
            )
        for rule in BOUNDARIES:
            rows[f"minimize {rule}"] = timed(
                lambda s, f=fn, h=half, r=rule: ours(f, h, r, s, args.iters), args.seeds
            )
        anchor = min((k for k in rows if k.startswith("pyswarms")), key=lambda k: rows[k][0])
        a_val, a_time = rows[anchor]
        print(f"\n{name} (anchor: {anchor}, median {a_val:.4g}, {a_time * 1e3:.0f} ms per run)")
        print(f"{'run':<22}{'median best':>14}{'ms/run':>9}{'speed vs anchor':>17}")
        for k, (val, sec) in rows.items():
            print(f"{k:<22}{val:>14.4g}{sec * 1e3:>9.1f}{a_time / sec:>16.2f}x")
    if args.batch > 0:
        b, half = args.batch, 5.12
        t0 = time.perf_counter()
        for s in range(b):
            theirs(rastrigin, half, "periodic", s, args.iters)
        t_theirs = time.perf_counter() - t0
        print(f"\n{b} swarms on Rastrigin-30: {b} pyswarms runs (periodic) {t_theirs:.2f} s")
        for rule in BOUNDARIES:
            opt = PSOOptions(n_particles=PARTICLES, max_iter=args.iters, max_reinit=0, boundary=rule)
            lo, hi = -half * np.ones((b, DIM)), half * np.ones((b, DIM))
            t0 = time.perf_counter()
            res = minimize(rastrigin, lo, hi, options=opt, rng=0)
            t_ours = time.perf_counter() - t0
            med = float(np.median(np.asarray(res.fun)))
            ratio = t_theirs / t_ours
            print(f"  one batched call, {rule:<9} {t_ours:6.2f} s  ratio {ratio:6.1f}x  median {med:.4g}")


if __name__ == "__main__":
    main()
