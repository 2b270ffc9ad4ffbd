"""Sweep files for the establishment rates of docs/swarm-control.md (section 9), and their table.

``write`` makes one ``formationlab sweep`` file per group size: every pattern (line, column, wedge,
diamond, grid and a custom ring) from the chapter's four start regions over the given seeds, and a second
file per size with random start regions (one region per case, drawn from a fixed key, one seed each).
Every run is ``fig5.8a`` with the pattern, the number of vehicles and the start region replaced; the
region, the site and ``t_final`` scale with the group (``scale = "auto"``, section 9)::

    python benchmarks/establishment_sweeps.py write --out runs/est --sizes 7 12 20 --seeds 7000-7009
    (cd runs/est && for f in *.toml; do nice -n 19 formationlab sweep "$f" --jobs 2; done)
    python benchmarks/establishment_sweeps.py table runs/est

``--regions`` keeps only some of the four regions, ``--set '"t_final" = 84'`` adds a line to ``[set]`` (a
``t_final`` there is used as given: an override is never scaled). docs/swarm-control.md (section 9) lists
the commands of its table.

``table`` reads every ``results.csv`` under the folder and prints one row per pattern and size: runs,
established %, runs with overlaps, median and worst establishment time, guard interventions.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import statistics
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

# the chapter's four start regions (fig5.8a-d, fig5.9a-d) for 7 vehicles, scaled with the group here
from bench_patterns import REGIONS
from formationlab.control.swarm.controller import pattern_slots
from formationlab.scenarios import size_scale

PATTERNS = ("line", "column", "wedge", "diamond", "grid", "ring")


def ring_points(m: int, spacing: float = 10.0) -> list[list[float]]:
    """``m`` slots on a circle, ``spacing`` apart along it (a custom-points pattern)."""
    radius = m * spacing / (2.0 * math.pi)
    a = 2.0 * math.pi * np.arange(m) / m
    return [[round(radius * math.cos(t), 6), round(radius * math.sin(t), 6)] for t in a]


def random_region(rng: np.random.Generator) -> tuple[list[float], list[float]]:
    """A box inside the chapter's +-68 m start area with at least the area of its first region (1380 m^2)."""
    w = float(rng.uniform(23.0, 136.0))
    h = float(min(136.0, max(1380.0 / w, rng.uniform(23.0, 136.0))))
    x0 = float(rng.uniform(-68.0, 68.0 - w))
    y0 = float(rng.uniform(-68.0, 68.0 - h))
    return [round(x0, 3), round(x0 + w, 3)], [round(y0, 3), round(y0 + h, 3)]


def _toml(v: Any) -> str:
    return json.dumps(v)


def _case(pattern: str, m: int, region: str, xr: list[float], yr: list[float]) -> list[str]:
    # a region given for 7 vehicles, scaled here as scale = "auto" scales the file's (an override is not)
    k = size_scale(m, np.asarray(ring_points(m)) if pattern == "ring" else pattern_slots(pattern, m, 10.0))
    xr, yr = [k * v for v in xr], [k * v for v in yr]
    lines = ["[[cases]]", f"# {pattern}-{m}-{region}", f'"vehicles.count" = {m}']
    lines += [f'"initial.x" = {_toml(xr)}', f'"initial.y" = {_toml(yr)}']
    if pattern == "ring":
        lines += ['"formation.pattern" = "custom"', f'"formation.points" = {_toml(ring_points(m))}']
    else:
        lines.append(f'"formation.pattern" = {_toml(pattern)}')
    return [*lines, ""]


def write(
    out: Path,
    sizes: list[int],
    seeds: str,
    random_regions: int,
    patterns: list[str],
    sets: list[str],
    regions: list[str],
) -> None:
    out.mkdir(parents=True, exist_ok=True)
    head = ['scenario = "fig5.8a"', "plots = false", "", "[set]", '"swarm.backend" = "numba"', *sets, ""]
    for m in sizes:
        body = [f'seeds = "{seeds}"', *head]
        for p in patterns:
            for r in regions:
                body += _case(p, m, r, *REGIONS[r])
        (out / f"est-{m}.toml").write_text("\n".join(body), encoding="utf-8")
        if random_regions:
            body = ["seeds = [1]", *head]
            rng = np.random.default_rng([9, m])
            for p in patterns:
                for i in range(random_regions):
                    body += _case(p, m, f"random{i}", *random_region(rng))
            (out / f"est-{m}-random.toml").write_text("\n".join(body), encoding="utf-8")


def _scaled_from(region: list[float], chapter: list[float]) -> bool:
    """Whether ``region`` is ``chapter`` times one factor (the start region scaled with the group)."""
    return bool(np.allclose(region, np.asarray(chapter) * (region[0] / chapter[0]), rtol=1e-12, atol=0.0))


def table(folder: Path) -> str:
    groups: dict[tuple[int, str], list[dict[str, str]]] = defaultdict(list)
    for f in sorted(folder.rglob("results.csv")):
        with f.open(encoding="utf-8") as fh:
            for row in csv.DictReader(fh):
                pattern = "ring" if row["formation.pattern"] == "custom" else row["formation.pattern"]
                region = next(
                    (
                        k
                        for k, (xr, yr) in REGIONS.items()
                        if _scaled_from(json.loads(row["initial.x"]) + json.loads(row["initial.y"]), xr + yr)
                    ),
                    "random",
                )
                row["label"] = f"{pattern}-{row['vehicles.count']}-{region}"
                row["where"] = str(f.parent / row["folder"])
                groups[(int(row["vehicles.count"]), pattern)].append(row)
    order = {p: i for i, p in enumerate(PATTERNS)}
    lines = [
        "| pattern | vehicles | runs | established | runs with overlaps | median time [s] | latest [s] "
        "| t_final [s] | guard interventions |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for (n, p), rows in sorted(groups.items(), key=lambda kv: (kv[0][0], order.get(kv[0][1], 99))):
        times = [float(r["establishment_time"]) for r in rows if r["establishment_time"]]
        over = sum(float(r["overlaps"]) > 0 for r in rows)
        guard = sum(float(r.get("guard_interventions") or 0) for r in rows)
        tf = sorted({float(r["t_final"]) for r in rows})
        med = f"{statistics.median(times):.1f}" if times else "-"
        worst = f"{max(times):.1f}" if times else "-"
        lines.append(
            f"| {p} | {n} | {len(rows)} | {len(times)} ({100 * len(times) / len(rows):.0f} %) | {over} | "
            f"{med} | {worst} | {'/'.join(f'{t:g}' for t in tf)} | {guard:g} |"
        )
    fails = [
        f"{r['label']} seed {r['seed']}: est {r['establishment_time'] or '-'}, overlaps {r['overlaps']}, "
        f"dead-locks {r['deadlocks']}, freezes {r['freezes']}: {r['where']}"
        for rows in groups.values()
        for r in rows
        if not r["establishment_time"] or float(r["overlaps"]) > 0
    ]
    return "\n".join([*lines, "", "not established or overlapping:", *fails])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    w = sub.add_parser("write")
    w.add_argument("--out", type=Path, default=Path("runs/est"))
    w.add_argument("--sizes", nargs="+", type=int, default=[7, 12, 20])
    w.add_argument("--seeds", default="7000-7009")
    w.add_argument("--random-regions", type=int, default=5)
    w.add_argument("--patterns", nargs="+", default=list(PATTERNS), choices=PATTERNS)
    w.add_argument("--regions", nargs="+", default=list(REGIONS), choices=list(REGIONS))
    w.add_argument("--set", action="append", default=[], help="an extra [set] line, e.g. '\"t_final\" = 100'")
    t = sub.add_parser("table")
    t.add_argument("folder", type=Path)
    args = ap.parse_args(argv)
    if args.cmd == "write":
        write(args.out, args.sizes, args.seeds, args.random_regions, args.patterns, args.set, args.regions)
    else:
        sys.stdout.write(table(args.folder) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
