"""Compare the safety methods on the swarm scenarios: the chapter's freeze against ORCA and barriers.

Each method (``[safety] method`` = freeze, orca, cbf) runs twice on the same seeds (same start poses,
same PSO stream):

* **with the guard**, the normal run: the hard guard (``control/safety/guard.py``) behind the method. Its
  reach rate, establishment ratio, guard interventions, overlaps (which must be 0), smallest centre
  distance and path length are reported.
* **without the guard**: the same controller, its ``guard`` replaced by :class:`OpenGuard`, which keeps
  the guard's settings (the fitness still sees the site border) but lets every command through. This
  shows how often the method alone lets vehicles overlap.

The default suite (``SUITE``) is the built-in swarm scenarios fig5.8a-d and fig5.9a-d, and fig5.8a as a
column, as a diamond and with 20 vehicles (scaled up by ``scale = "auto"``), on seeds 101-110. Rows are
labelled by scenario and overrides. With ``--json`` the runs accumulate in that file: runs already there
are not repeated, so an interrupted measurement goes on where it stopped, and the table covers every run
in the file. The baselines need the ``[safety]`` extra (``pip install -e '.[safety]'``).

    python benchmarks/compare_safety.py [--json benchmarks/compare_safety.json] [--table]
    python benchmarks/compare_safety.py --scenarios fig5.8a ... [--set FIELD=VALUE ...] [--seeds 101 ...]

``--table`` prints the table of the JSON file without running anything. The table is markdown, so the
docs' comparison table is this script's output.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

import formationlab as fl
from formationlab.control.safety.guard import Guard

METHODS = ("freeze", "orca", "cbf")
#: ``--methods`` may add ``none`` (no method, only the guard): a check that the guard and the runs without
#: it see collisions when there are some.
CHOICES = (*METHODS, "none")
SCENARIOS = ("fig5.8a", "fig5.8b", "fig5.8c", "fig5.8d", "fig5.9a", "fig5.9b", "fig5.9c", "fig5.9d")
SEEDS = tuple(range(101, 111))
#: ``(scenario, overrides, seeds)`` of the default measurement.
SUITE: tuple[tuple[str, dict[str, Any], tuple[int, ...]], ...] = (
    *((name, {}, SEEDS) for name in SCENARIOS),
    ("fig5.8a", {"formation.pattern": "column"}, SEEDS),
    ("fig5.8a", {"formation.pattern": "diamond"}, SEEDS),
    ("fig5.8a", {"vehicles.count": 20}, SEEDS),
)


class OpenGuard(Guard):
    """A guard that never intervenes: the commands pass unchanged (for the runs without the guard)."""

    def filter(
        self, t: float, poses: ArrayLike, nominal: ArrayLike, context: fl.SafetyContext
    ) -> fl.SafetyOutcome:
        """The commands as given; nobody stopped or changed."""
        cmd = np.array(nominal, dtype=float)
        none = np.zeros(cmd.shape[0], dtype=bool)
        return fl.SafetyOutcome(commands=cmd, frozen=none, released=none.copy(), changed=none.copy())


def label(name: str, overrides: dict[str, Any]) -> str:
    """A row's scenario label: the name and its overrides."""
    return ", ".join([name, *(f"{k}={v}" for k, v in sorted(overrides.items()))])


def one_run(name: str, overrides: dict[str, Any], method: str, seed: int, guarded: bool) -> dict[str, Any]:
    """The metrics of one run, with the hard guard or with :class:`OpenGuard` in its place."""
    sc = fl.load_scenario(name, overrides={**overrides, "safety.method": method})
    start = time.perf_counter()
    sim = fl.Simulation(sc, seed)
    ctrl = sim.controller
    if not isinstance(ctrl, fl.SwarmController):
        raise ValueError(f"{name}: not a swarm scenario")
    if not guarded:
        ctrl.guard = OpenGuard(ctrl.guard.dt, ctrl.guard.settings)
    result = sim.run()
    summary = fl.summarize(result)
    kinds = [e["type"] for e in result.events]
    return {
        "scenario": label(name, overrides),
        "method": method,
        "seed": seed,
        "guard": guarded,
        "n_vehicles": result.n_robots,
        "reached": summary["establishment_time"] is not None,
        "establishment_time": summary["establishment_time"],
        "lower_bound_time": summary["lower_bound_time"],
        "ratio": summary["establishment_ratio"],
        "overlaps": summary["overlaps"],
        "obstacle_overlaps": summary["obstacle_overlaps"],
        "site_departures": summary["site_departures"],
        "min_separation": summary["min_separation"],
        "guard_interventions": summary["guard_interventions"],
        "filter_events": sum(kinds.count(k) for k in ("freeze", "orca_adjust", "cbf_adjust")),
        "fallbacks": kinds.count("cbf_fallback"),
        "path_length_total": summary["path_length_total"],
        "seconds": time.perf_counter() - start,
    }


def _med(values: list[float], fmt: str) -> str:
    return format(statistics.median(values), fmt) if values else "-"


def table(rows: list[dict[str, Any]]) -> list[str]:
    """Markdown lines: one row per scenario and method."""
    out = [
        "| scenario | method | seeds | reached | median T_est / bound "
        "| overlaps without guard (runs / samples) | overlaps with guard "
        "| guard interventions (median per run) | min separation [m] "
        "| median path [m] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    order = {label(n, o): i for i, (n, o, _) in enumerate(SUITE)}
    keys = sorted(
        {(r["scenario"], r["method"]) for r in rows},
        key=lambda k: (order.get(k[0], len(order)), k[0], CHOICES.index(k[1])),
    )
    for name, method in keys:
        on = [r for r in rows if (r["scenario"], r["method"], r["guard"]) == (name, method, True)]
        off = [r for r in rows if (r["scenario"], r["method"], r["guard"]) == (name, method, False)]
        seps = [r["min_separation"] for r in on if r["min_separation"] is not None]
        seeds = sorted({r["seed"] for r in on} | {r["seed"] for r in off})
        span = f"{seeds[0]}-{seeds[-1]}" if seeds == list(range(seeds[0], seeds[-1] + 1)) else str(seeds)
        cells = [
            name,
            method,
            span,
            f"{sum(r['reached'] for r in on)}/{len(on)}",
            _med([r["ratio"] for r in on if r["ratio"] is not None], ".2f"),
            f"{sum(r['overlaps'] > 0 for r in off)}/{len(off)} / {sum(r['overlaps'] for r in off)}"
            if off
            else "-",
            str(sum(r["overlaps"] for r in on)) if on else "-",
            _med([r["guard_interventions"] for r in on], "g"),
            f"{min(seps, default=math.inf):.2f}",
            _med([r["path_length_total"] for r in on], ".0f"),
        ]
        out.append("| " + " | ".join(cells) + " |")
    return out


def _parse_sets(items: list[str]) -> dict[str, Any]:
    overrides: dict[str, Any] = {}
    for item in items:
        key, _, value = item.partition("=")
        try:
            overrides[key] = json.loads(value)
        except json.JSONDecodeError:
            overrides[key] = value
    return overrides


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--scenarios", nargs="+", help="instead of the default suite: these, with --set")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="FIELD=VALUE")
    ap.add_argument("--seeds", nargs="+", type=int, help="seeds of every row (default: the suite's)")
    ap.add_argument("--methods", nargs="+", default=list(METHODS), choices=CHOICES)
    ap.add_argument("--json", type=Path, help="runs accumulate here; runs already in it are skipped")
    ap.add_argument("--table", action="store_true", help="only print the table of the --json file")
    args = ap.parse_args()
    rows: list[dict[str, Any]] = []
    if args.json is not None and args.json.exists():
        rows = json.loads(args.json.read_text())
    if args.table:
        print("\n".join(table(rows)))
        return
    if args.scenarios:
        extra = _parse_sets(args.sets)
        suite = [(n, extra, tuple(args.seeds or SEEDS)) for n in args.scenarios]
    else:
        suite = [(n, o, tuple(args.seeds) if args.seeds else s) for n, o, s in SUITE]
    done = {(r["scenario"], r["method"], r["seed"], r["guard"]) for r in rows}
    for name, overrides, seeds in suite:
        for seed in seeds:
            for method in args.methods:
                for guarded in (True, False):
                    if (label(name, overrides), method, seed, guarded) in done:
                        continue
                    row = one_run(name, overrides, method, seed, guarded)
                    rows.append(row)
                    print(
                        f"# {row['scenario']} seed {seed} {method} {'guard' if guarded else 'no guard'}: "
                        f"reached {row['reached']}, ratio {row['ratio']}, overlaps {row['overlaps']}, "
                        f"guard {row['guard_interventions']}, min sep {row['min_separation']:.2f} "
                        f"({row['seconds']:.1f} s)",
                        flush=True,
                    )
                    if args.json is not None:
                        args.json.write_text(json.dumps(rows, indent=1) + "\n")
    print("\n".join(table(rows)))


if __name__ == "__main__":
    main()
