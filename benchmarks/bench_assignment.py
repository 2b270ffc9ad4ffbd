"""Assignment at scale (issue 25, item 4): every rule above ``EXACT_MAX`` against the optimum.

Layouts: ``core.assignment.layout``'s (uniform, ring, clustered) and ``swarm-10k``, the built-in's own start
poses and slots (at other sizes its file with ``vehicles.count`` set). For each size, layout and rule it
times ``assign(..., exact_max=0)`` and, in the same run, the path it replaces (the auction on the tree over
all slots; for the bottleneck that auction, then the bisection down to adjacent floats), and prints the
gap to the optimum:

* the bottleneck's optimum is the replaced path's: bisection of the threshold down to adjacent floats, a
  maximum matching on the pairs under it at each probe (``core.assignment._match_within``), float for
  float the dense rule's value (tests/core/test_assignment.py checks this). scipy's
  ``maximum_bipartite_matching`` as the test took 1 s a probe at 1000 robots near the threshold;
* the least total up to ``--exact-up-to`` robots is ``linear_sum_assignment``'s; above, the tree auction
  run to a last eps 100 times smaller (within 0.01 % of the optimum by the auction's bound).

The kernels are compiled (or loaded from numba's cache) before timing. ``--write`` puts the table into
benchmarks/README.md between its ``bench_assignment`` markers.

    python benchmarks/bench_assignment.py [--sizes 3000,10000] [--exact-up-to 3000] [--write]
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np
from scipy.optimize import linear_sum_assignment

from formationlab.core import assignment as A
from formationlab.core.assignment import LAYOUTS, assign, layout

README = Path(__file__).with_name("README.md")
BEGIN, END = "<!-- bench_assignment:begin -->", "<!-- bench_assignment:end -->"


def problem(m: int, kind: str) -> tuple[np.ndarray, np.ndarray]:
    """Robots and slots of one layout."""
    if kind != "swarm-10k":
        return layout(m, kind)
    import formationlab as fl
    from formationlab.sim.build import build

    scenario = fl.load_scenario("swarm-10k", overrides={} if m == 10_000 else {"vehicles.count": m})
    _, start, ctrl, _ = build(scenario, scenario.seed)
    return start[:, :2], np.asarray(ctrl.formation.at(0.0))[:, :2]  # type: ignore[attr-defined]


def timed(robots: np.ndarray, slots: np.ndarray, rule: str) -> tuple[A.Assignment, float]:
    t0 = time.perf_counter()
    a = assign(robots, slots, rule, exact_max=0)
    return a, time.perf_counter() - t0


def replaced(robots: np.ndarray, slots: np.ndarray, rule: str) -> tuple[np.ndarray, float]:
    """The path the candidate graph and the bottleneck tolerance replace: its slots and its time."""
    saved = A.GRAPH_FROM, A.BOTTLENECK_REL
    A.GRAPH_FROM, A.BOTTLENECK_REL = 10**12, 0.0
    t0 = time.perf_counter()
    try:
        solve = A._sparse_least_total if rule == "hungarian" else A._sparse_bottleneck
        slot = solve(robots, slots)
    finally:
        A.GRAPH_FROM, A.BOTTLENECK_REL = saved
    return slot, time.perf_counter() - t0


def reference(robots: np.ndarray, slots: np.ndarray, rule: str, exact: bool, old: np.ndarray) -> float:
    """The value the gap is taken to: the optimum (``exact``) or the tight auction's (module notes)."""
    if rule == "bottleneck":  # the replaced path's bisection runs to adjacent floats: exact
        return float(np.hypot(*(robots - slots[old]).T).max())
    if exact:
        d = np.hypot(*(robots[:, None, :] - slots[None, :, :]).transpose(2, 0, 1))
        r, c = linear_sum_assignment(d)
        return float(d[r, c].sum())
    rel = A.REL_EPS
    A.REL_EPS = rel / 100
    try:
        tight, _ = A._auction_solve(robots, slots, math.inf, True)
    finally:
        A.REL_EPS = rel
    assert tight is not None
    return float(np.hypot(*(robots - slots[tight]).T).sum())


def row(m: int, kind: str, rule: str, robots: np.ndarray, slots: np.ndarray, exact: bool) -> str:
    new, t_new = timed(robots, slots, rule)
    old, t_old = replaced(robots, slots, rule)
    value = new.total if rule == "hungarian" else new.bottleneck
    ref = reference(robots, slots, rule, exact, old)
    what = "optimum" if exact or rule == "bottleneck" else "tight auction"
    return (
        f"| {m} | {kind} | {rule} | {t_new:.2f} | {t_old:.2f} | {t_old / t_new:.1f}x | {value:.7g} "
        f"| {ref:.7g} ({what}) | {100 * (value / ref - 1):.3f} % |"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="3000,10000")
    ap.add_argument("--exact-up-to", type=int, default=3000)
    ap.add_argument("--rules", default="hungarian,bottleneck")
    ap.add_argument("--layouts", default=",".join((*LAYOUTS, "swarm-10k")))
    ap.add_argument("--write", action="store_true", help="put the table into benchmarks/README.md")
    args = ap.parse_args()
    t0 = time.perf_counter()
    for rule in ("hungarian", "bottleneck"):
        assign(*layout(A.GRAPH_FROM + 100, "uniform"), rule, exact_max=0)
    print(f"numba compile or cache load: {time.perf_counter() - t0:.2f} s (not in the times below)")
    lines = [
        "| robots | layout | rule | this s | replaced path s | speed-up | value | reference | gap |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    print("\n".join(lines), flush=True)
    for m in (int(x) for x in args.sizes.split(",")):
        for kind in args.layouts.split(","):
            robots, slots = problem(m, kind)
            for rule in args.rules.split(","):
                lines.append(row(m, kind, rule, robots, slots, m <= args.exact_up_to))
                print(lines[-1], flush=True)
    if args.write:
        text = README.read_text()
        head, rest = text.split(BEGIN)
        _, tail = rest.split(END)
        README.write_text(f"{head}{BEGIN}\n" + "\n".join(lines) + f"\n{END}{tail}")


if __name__ == "__main__":
    main()
