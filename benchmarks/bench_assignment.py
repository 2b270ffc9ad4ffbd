"""Assignment at scale: the auction and the thresholded bottleneck matching against the exact dense rules.

The problems are ``core.assignment.layout``'s: robots and slots uniform in one 100 m square, and a square
grid of slots (3 m apart) with the robots on a ring around it. For each size it times
``assign(..., exact_max=0)`` (the path above ``EXACT_MAX``) and, up to ``--exact-up-to`` robots, the exact
dense rule in the same run, and prints the ratio of the times and the gap: of the total (hungarian) or
of the largest distance (bottleneck). Above ``--exact-up-to`` the hungarian total is compared with the
auction run to a last eps 100 times smaller (``REL_EPS`` / 100: within 0.01 % of the optimum by the
auction's bound), timed too. The kernels are compiled (or loaded from numba's cache) before timing; that
time is printed first.

    python benchmarks/bench_assignment.py [--sizes 1000,3000,10000] [--exact-up-to 3000]
"""

from __future__ import annotations

import argparse
import time

from formationlab.core import assignment as A
from formationlab.core.assignment import LAYOUTS, assign, layout


def _timed(robots, slots, rule: str, exact_max: int) -> tuple[A.Assignment, float]:
    t0 = time.perf_counter()
    a = assign(robots, slots, rule, exact_max=exact_max)
    return a, time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="1000,3000,10000")
    ap.add_argument("--exact-up-to", type=int, default=3000)
    ap.add_argument("--rules", default="hungarian,bottleneck")
    ap.add_argument("--layouts", default=",".join(LAYOUTS))
    args = ap.parse_args()
    t0 = time.perf_counter()
    for rule in ("hungarian", "bottleneck"):
        assign(*layout(50, "uniform"), rule, exact_max=0)
    print(f"numba compile or cache load: {time.perf_counter() - t0:.2f} s (not in the times below)")
    print(
        f"{'m':>6} {'layout':<8} {'rule':<11} {'fast s':>7} {'exact s':>8} {'speed':>7} "
        f"{'value':>12} {'exact':>12} {'gap':>10}"
    )
    for m in (int(x) for x in args.sizes.split(",")):
        for kind in args.layouts.split(","):
            robots, slots = layout(m, kind)
            for rule in args.rules.split(","):
                fast, t_fast = _timed(robots, slots, rule, 0)
                value = fast.total if rule == "hungarian" else fast.bottleneck
                line = f"{m:>6} {kind:<8} {rule:<11} {t_fast:>7.2f}"
                if m <= args.exact_up_to:
                    best, t_best = _timed(robots, slots, rule, m)
                    ref = best.total if rule == "hungarian" else best.bottleneck
                    line += f" {t_best:>8.2f} {t_best / t_fast:>6.1f}x"
                elif rule == "hungarian":
                    rel = A.REL_EPS
                    A.REL_EPS = rel / 100
                    try:
                        tight, t_best = _timed(robots, slots, rule, 0)
                    finally:
                        A.REL_EPS = rel
                    ref = tight.total
                    line += f" {t_best:>8.2f} {t_best / t_fast:>6.1f}x"
                else:
                    print(f"{line} {'':>8} {'':>7} {value:>12.6g}", flush=True)
                    continue
                print(f"{line} {value:>12.6g} {ref:>12.6g} {100 * (value / ref - 1):>9.4f}%", flush=True)


if __name__ == "__main__":
    main()
