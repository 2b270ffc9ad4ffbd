"""Static-slot measurements of docs/swarm-control.md section 10 and benchmarks/README.md.

``python benchmarks/static_slots/measure_static.py SCENARIO SEEDS [FIELD=VALUE ...]`` runs the scenario
(a built-in such as ``static-50``, or a file) for each seed (comma-separated) with ``swarm.radius = 0.5``
and prints one JSON line per run, then one row of the docs' table: the runs in which every vehicle ends
within 0.05 m and 3 deg of heading 0, the share of vehicles within 0.05 m, the time until all vehicles
are within 0.5 m over the lower bound (``establishment_ratio``: median and worst), the largest final
distance, contacts and dead-locks per run. The seeds of the docs' tables (101-120, 201-220, 301-320,
401-402) are used in no test.
"""

from __future__ import annotations

import json
import sys
import time
from typing import Any

import numpy as np

import formationlab as fl
from formationlab.results.summary import summarize


def _value(text: str) -> Any:
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def main(argv: list[str]) -> None:
    """Run and print; see the module docstring."""
    path, seeds = argv[0], [int(s) for s in argv[1].split(",")]
    overrides: dict[str, Any] = {"swarm.radius": 0.5}
    overrides.update({k: _value(v) for k, v in (a.split("=", 1) for a in argv[2:])})
    rows = []
    for seed in seeds:
        t0 = time.time()
        result, _ = fl.run_scenario(fl.load_scenario(path, overrides=overrides), rng=seed)
        s = summarize(result)
        final = result.slot_error()[-1]
        theta = result.poses[-1, :, 2]
        heading = np.degrees(np.abs((theta + np.pi) % (2 * np.pi) - np.pi))
        row = {
            "seed": seed,
            "est": s["establishment_time"],
            "lb": s["lower_bound_time"],
            "ratio": s["establishment_ratio"],
            "within005": float((final < 0.05).mean()),
            "within005h": float(((final < 0.05) & (heading < 3.0)).mean()),
            "maxerr": float(final.max()),
            "maxhead": float(heading.max()),
            "overlaps": s["overlaps"],
            "deadlocks": s["deadlocks"],
            "wall": round(time.time() - t0, 1),
        }
        rows.append(row)
        print(json.dumps(row), flush=True)
    print(_row(rows))


def _row(rows: list[dict[str, Any]]) -> str:
    """The docs' table row of these runs (from the starts column on)."""
    ratios = [np.inf if r["ratio"] is None else r["ratio"] for r in rows]

    def shown(x: float) -> str:
        return "never" if x == np.inf else f"{x:.2f}"

    cells = [
        len(rows),
        sum(r["within005h"] == 1 for r in rows),
        f"{100 * np.mean([r['within005'] for r in rows]):.1f} %",
        shown(float(np.median(ratios))),
        shown(max(ratios)),
        f"{max(r['maxerr'] for r in rows):.4f}",
        sum(r["overlaps"] for r in rows),
        f"{np.mean([r['deadlocks'] for r in rows]):.1f}",
    ]
    return "| " + " | ".join(str(c) for c in cells) + " |"


if __name__ == "__main__":
    main(sys.argv[1:])
