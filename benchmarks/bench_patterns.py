"""Establishment rates of the swarm controller over patterns, group sizes and start regions.

Every run is ``fig5.8a`` with the pattern, the number of vehicles and the start region replaced (the
region, the site and ``t_final`` are scaled with the group, ``scale = "auto"``). A run counts as
established when every vehicle is within the reach radius of its slot at some time
(``establishment_time`` of the summary). Prints one JSON line per run and a table of rates::

    python benchmarks/bench_patterns.py --seeds 1000 1001 --sizes 7 12 --out runs.jsonl
    python benchmarks/bench_patterns.py --set swarm.swap_steps=0   # without the slot swaps

The seeds are not those of the tests (they use 1-4 and 11-14).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections import defaultdict
from typing import Any

import numpy as np

import formationlab as fl
from formationlab.control.swarm.controller import pattern_slots
from formationlab.scenarios import size_scale

PATTERNS = ("line", "column", "wedge", "diamond", "grid")
#: The chapter's four start regions (fig5.8a-d, fig5.9a-d), for 7 vehicles.
REGIONS: dict[str, tuple[list[float], list[float]]] = {
    "left": ([-68.0, -45.0], [-30.0, 30.0]),
    "top-left": ([-68.0, -35.0], [35.0, 68.0]),
    "bottom-left": ([-68.0, -35.0], [-68.0, -35.0]),
    "everywhere": ([-68.0, 68.0], [-68.0, 68.0]),
}


def grid_points(m: int, spacing: float = 10.0) -> list[list[float]]:
    """A near-square grid of ``m`` slots, filled row by row from the front, centred laterally."""
    cols = math.ceil(math.sqrt(m))
    pts = []
    for f in range(m):
        row, col = divmod(f, cols)
        pts.append([-spacing * row, spacing * ((cols - 1) / 2 - col)])
    return pts


def random_region(rng: np.random.Generator) -> tuple[list[float], list[float]]:
    """A box inside the chapter's site with at least the area of its first start region (1380 m^2)."""
    w = float(rng.uniform(23.0, 136.0))
    h = float(min(136.0, max(1380.0 / w, rng.uniform(23.0, 136.0))))
    x0 = float(rng.uniform(-68.0, 68.0 - w))
    y0 = float(rng.uniform(-68.0, 68.0 - h))
    return [x0, x0 + w], [y0, y0 + h]


def overrides(pattern: str, m: int, region: str, seed: int) -> dict[str, Any]:
    if region == "random":
        xr, yr = random_region(np.random.default_rng([seed, m, PATTERNS.index(pattern)]))
    else:
        xr, yr = REGIONS[region]
    # a region given for 7 vehicles, scaled here as scale = "auto" scales the file's (an override is not)
    slots = np.asarray(grid_points(m)) if pattern == "grid" else pattern_slots(pattern, m, 10.0)
    k = size_scale(m, slots)
    out: dict[str, Any] = {
        "vehicles.count": m,
        "initial.x": [k * v for v in xr],
        "initial.y": [k * v for v in yr],
    }
    if pattern == "grid":
        out.update({"formation.pattern": "custom", "formation.points": grid_points(m)})
    else:
        out["formation.pattern"] = pattern
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--patterns", nargs="+", default=list(PATTERNS))
    ap.add_argument("--sizes", nargs="+", type=int, default=[7, 12, 20, 50])
    ap.add_argument("--regions", nargs="+", default=[*REGIONS, "random"])
    ap.add_argument("--seeds", nargs="+", type=int, default=[1000, 1001, 1002])
    ap.add_argument("--set", action="append", default=[], help="extra override FIELD=JSON")
    ap.add_argument("--out", default="", help="append the runs as JSON lines to this file")
    args = ap.parse_args(argv)
    extra = {}
    for item in args.set:
        key, value = item.split("=", 1)
        extra[key] = json.loads(value) if value[:1] in "0123456789-[tf" else value
    rows: dict[tuple[str, int], list[dict[str, Any]]] = defaultdict(list)
    sink = open(args.out, "a", encoding="utf-8") if args.out else None  # noqa: SIM115
    for m in args.sizes:
        for pattern in args.patterns:
            for region in args.regions:
                for seed in args.seeds:
                    ov = {**overrides(pattern, m, region, seed), **extra}
                    t0 = time.perf_counter()
                    _, s = fl.run_scenario(fl.load_scenario("fig5.8a", overrides=ov), rng=seed)
                    run = {
                        "pattern": pattern,
                        "n": m,
                        "region": region,
                        "seed": seed,
                        "established": s["establishment_time"] is not None,
                        "establishment_time": s["establishment_time"],
                        "t_final": s["t_final"],
                        "overlaps": s["overlaps"],
                        "swaps": None,
                        "freezes": s["freezes"],
                        "wall_s": round(time.perf_counter() - t0, 2),
                        "extra": extra,
                    }
                    rows[(pattern, m)].append(run)
                    line = json.dumps(run)
                    sys.stdout.write(line + "\n")
                    sys.stdout.flush()
                    if sink:
                        sink.write(line + "\n")
                        sink.flush()
    sys.stdout.write(f"\n{'pattern':8} {'n':>3} {'runs':>5} {'formed':>7} {'overlap-free':>13}\n")
    for (pattern, m), runs in sorted(rows.items(), key=lambda kv: (kv[0][1], kv[0][0])):
        ok = sum(r["established"] for r in runs)
        clean = sum(r["overlaps"] == 0 for r in runs)
        sys.stdout.write(
            f"{pattern:8} {m:3d} {len(runs):5d} {ok / len(runs):7.1%} {clean / len(runs):13.1%}\n"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
