"""Assignment at scale: the local search above ``EXACT_MAX`` against the exact dense rules.

Two kinds of problem: robots and slots uniform in the same 100 m square, and a square grid of slots
(3 m apart) with the robots on a ring around it (1.2 to 2 grid widths from its centre). For each size it
times ``assign(..., exact_max=0)`` (the local search) and, up to ``--exact-up-to`` robots, the exact dense
rule timed in the same run, and prints the ratio of the times and the gap of the total (hungarian) or of
the largest distance (bottleneck).

    python benchmarks/bench_assignment.py [--sizes 1000,3000,10000] [--exact-up-to 3000]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from formationlab.core.assignment import assign


def problem(m: int, kind: str, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    if kind == "uniform":
        return rng.uniform(0, 100, (m, 2)), rng.uniform(0, 100, (m, 2))
    n = int(np.ceil(np.sqrt(m)))
    grid = np.stack(np.meshgrid(np.arange(n), np.arange(n)), -1).reshape(-1, 2)[:m] * 3.0
    a, rad = rng.uniform(0, 2 * np.pi, m), rng.uniform(1.2, 2.0, m) * n * 3
    return np.c_[np.cos(a) * rad, np.sin(a) * rad] + n * 1.5, grid


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="1000,3000,10000")
    ap.add_argument("--exact-up-to", type=int, default=3000)
    ap.add_argument("--rules", default="hungarian,bottleneck")
    args = ap.parse_args()
    print(f"{'m':>6} {'kind':<8} {'rule':<11} {'local s':>8} {'exact s':>8} {'speed':>7} {'gap':>9}")
    for m in (int(x) for x in args.sizes.split(",")):
        for kind in ("uniform", "ring"):
            robots, slots = problem(m, kind)
            for rule in args.rules.split(","):
                t0 = time.perf_counter()
                fast = assign(robots, slots, rule, exact_max=0)
                t_fast = time.perf_counter() - t0
                line = f"{m:>6} {kind:<8} {rule:<11} {t_fast:>8.2f}"
                if m <= args.exact_up_to:
                    t0 = time.perf_counter()
                    best = assign(robots, slots, rule, exact_max=m)
                    t_best = time.perf_counter() - t0
                    f, b = (
                        (fast.total, best.total)
                        if rule == "hungarian"
                        else (fast.bottleneck, best.bottleneck)
                    )
                    line += f" {t_best:>8.2f} {t_best / t_fast:>6.1f}x {100 * (f / b - 1):>8.3f}%"
                print(line, flush=True)


if __name__ == "__main__":
    main()
