"""Compare the safety filters on the built-in swarm scenarios: the chapter's freeze against ORCA and barriers.

Every scenario runs with ``[safety] method`` = freeze, orca and cbf on the same seeds (same start poses,
same PSO stream). For each scenario and method it prints the reach rate (runs that establish the
formation), the median establishment time and its median ratio to ``lower_bound_time``, the runs with
vehicle overlaps and the total overlap samples, the smallest centre distance over all runs, the filter's
interventions (freezes; ``orca_adjust`` or ``cbf_adjust`` events) and barrier fallbacks, and the mean
total path length. The baselines need the ``[safety]`` extra (``pip install -e '.[safety]'``).

    python benchmarks/compare_safety.py [--scenarios fig5.8a ...] [--seeds 101 102 ...] [--json out.json]
        [--set FIELD=VALUE ...]

``--set`` applies to every run (for example ``--set formation.pattern=column``). The rows are a markdown
table, so that the docs' comparison table is this script's output.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import time
from typing import Any

import formationlab as fl

METHODS = ("freeze", "orca", "cbf")
SCENARIOS = ("fig5.8a", "fig5.8b", "fig5.8c", "fig5.8d", "fig5.9a", "fig5.9b", "fig5.9c", "fig5.9d")
SEEDS = (101, 102, 103, 104, 105)
INTERVENTIONS = {"freeze": "freeze", "orca": "orca_adjust", "cbf": "cbf_adjust"}


def one_run(name: str, method: str, seed: int, overrides: dict[str, Any]) -> dict[str, Any]:
    """The metrics of one run."""
    sc = fl.load_scenario(name, overrides={**overrides, "safety.method": method})
    start = time.perf_counter()
    result, summary = fl.run_scenario(sc, rng=seed)
    kinds = [e["type"] for e in result.events]
    est, bound = summary["establishment_time"], summary["lower_bound_time"]
    return {
        "scenario": name,
        "method": method,
        "seed": seed,
        "reached": est is not None,
        "establishment_time": est,
        "ratio": None if est is None or not bound else est / bound,
        "overlaps": summary["overlaps"],
        "min_separation": summary["min_separation"],
        "interventions": kinds.count(INTERVENTIONS[method]),
        "fallbacks": kinds.count("cbf_fallback"),
        "path_length_total": summary["path_length_total"],
        "seconds": time.perf_counter() - start,
    }


def _median(values: list[float]) -> str:
    return f"{statistics.median(values):.1f}" if values else "-"


def table(rows: list[dict[str, Any]]) -> list[str]:
    """Markdown lines: one row per scenario and method."""
    out = [
        "| scenario | method | reached | median T_est [s] | median T_est / bound | runs with overlaps "
        "| overlap samples | min separation [m] | interventions | fallbacks | mean path [m] |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    keys = sorted({(r["scenario"], r["method"]) for r in rows}, key=lambda k: (k[0], METHODS.index(k[1])))
    for name, method in keys:
        rs = [r for r in rows if r["scenario"] == name and r["method"] == method]
        times = [r["establishment_time"] for r in rs if r["reached"]]
        ratios = [r["ratio"] for r in rs if r["ratio"] is not None]
        seps = [r["min_separation"] for r in rs if r["min_separation"] is not None]
        ratio = f"{statistics.median(ratios):.2f}" if ratios else "-"
        cells = [
            name,
            method,
            f"{sum(r['reached'] for r in rs)}/{len(rs)}",
            _median(times),
            ratio,
            str(sum(r["overlaps"] > 0 for r in rs)),
            str(sum(r["overlaps"] for r in rs)),
            f"{min(seps, default=math.inf):.2f}",
            str(sum(r["interventions"] for r in rs)),
            str(sum(r["fallbacks"] for r in rs)),
            f"{statistics.fmean(r['path_length_total'] for r in rs):.0f}",
        ]
        out.append("| " + " | ".join(cells) + " |")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    ap.add_argument("--methods", nargs="+", default=list(METHODS), choices=METHODS)
    ap.add_argument("--seeds", nargs="+", type=int, default=list(SEEDS))
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="FIELD=VALUE")
    ap.add_argument("--json", help="also write every run's metrics here")
    args = ap.parse_args()
    overrides: dict[str, Any] = {}
    for item in args.sets:
        key, _, value = item.partition("=")
        try:
            overrides[key] = json.loads(value)
        except json.JSONDecodeError:
            overrides[key] = value
    rows = []
    for name in args.scenarios:
        for seed in args.seeds:
            for method in args.methods:
                row = one_run(name, method, seed, overrides)
                rows.append(row)
                print(
                    f"# {name} seed {seed} {method}: reached {row['reached']}, "
                    f"T {row['establishment_time']}, overlaps {row['overlaps']}, "
                    f"min sep {row['min_separation']:.2f} ({row['seconds']:.1f} s)",
                    flush=True,
                )
                if args.json:
                    with open(args.json, "w") as fh:
                        json.dump(rows, fh, indent=1)
    print("\n".join(table(rows)))


if __name__ == "__main__":
    main()
