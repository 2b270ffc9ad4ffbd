"""Measure ``establishment_time / lower_bound_time`` on the built-in 7-vehicle swarm scenarios.

Run from the repository root (the numbers of docs/swarm-control.md, section "lower_bound_time")::

    python benchmarks/lower_bound_ratio.py [--seeds 0-19] [--out runs/lower-bound.json] [--set FIELD=VALUE]

With ``--set swarm.aim=intercept --set swarm.assignment=bottleneck --set swarm.min_release_steps=4`` it
measures the three extensions of docs/swarm-control.md, "Aiming at the intercept".

For each run it prints the ratio and, for the vehicle that entered its radius last (the one that set the
establishment time), its own reach time against its own bound (the first sample at which it could be within
the radius of the slot it was assigned), the angle between its start heading and the direction of that slot,
and the number of samples it was frozen or reversing. ``own`` is the bound for the assignment the controller
chose (the first sample at which every vehicle could be within the radius of its own slot): the gap between
``own`` and ``lower_bound_time`` is what the assignment rule costs, the gap from ``own`` to the establishment
time what the driving costs.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

import formationlab as fl
from formationlab.results.bounds import reachable

SCENARIOS = ("fig5.8a", "fig5.8b", "fig5.8c", "fig5.8d", "fig5.9a", "fig5.9b", "fig5.9c", "fig5.9d")


def _seeds(text: str) -> list[int]:
    lo, _, hi = text.partition("-")
    return list(range(int(lo), int(hi or lo) + 1))


def limiting_vehicle(result: fl.Trajectory) -> dict[str, Any]:
    """The vehicle that set the establishment time, and its own bound against its own assigned slot."""
    dist = result.slot_error()
    radius = float(result.meta["radius"])
    inside = np.all(dist < radius, axis=1)
    k = int(np.argmax(inside))
    # the vehicle that was outside its radius most recently before k
    last_out = [
        int(np.flatnonzero(dist[: k + 1, i] >= radius)[-1]) if (dist[:k, i] >= radius).any() else -1
        for i in range(result.n_robots)
    ]
    i = int(np.argmax(last_out))
    meta = result.meta
    slots = np.asarray(result["slots"], dtype=float)[:, i : i + 1]
    r = reachable(
        result.poses[0, i : i + 1],
        result.t,
        slots,
        radius,
        float(meta["v_max"]),
        float(meta["v_rev"]),
        float(meta["omega_max"]),
    )[:, 0, 0]
    d0 = slots[0, 0] - result.poses[0, i, :2]
    angle = abs(math.remainder(math.atan2(d0[1], d0[0]) - result.poses[0, i, 2], 2 * math.pi))
    return {
        "vehicle": i,
        "own_bound": float(result.t[int(np.argmax(r))]),
        "reached": float(result.t[last_out[i] + 1]),
        "start_angle_deg": math.degrees(angle),
        "frozen_steps": int(result["frozen"][:k, i].sum()),
        "released_steps": int(result["released"][:k, i].sum()),
        "start_distance": float(np.hypot(*d0)),
    }


def own_assignment_bound(result: fl.Trajectory) -> float:
    """The first sample at which every vehicle could be within the radius of the slot it was given."""
    meta = result.meta
    slots = np.asarray(result["slots"], dtype=float)
    for k0 in range(0, result.t.size, 200):
        r = reachable(
            result.poses[0],
            result.t[k0 : k0 + 200],
            slots[k0 : k0 + 200],
            float(meta["radius"]),
            float(meta["v_max"]),
            float(meta["v_rev"]),
            float(meta["omega_max"]),
        )
        ok = np.diagonal(r, axis1=1, axis2=2).all(axis=1)
        if ok.any():
            return float(result.t[k0 + int(np.argmax(ok))])
    return math.inf


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0-19")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--scenarios", nargs="*", default=list(SCENARIOS))
    ap.add_argument("--set", action="append", default=[], help="an override FIELD=VALUE (JSON value)")
    args = ap.parse_args()
    overrides = {
        k: json.loads(v) if v[:1] in "[{0123456789-tfn" else v
        for k, _, v in (o.partition("=") for o in args.set)
    }
    rows = []
    for name in args.scenarios:
        scenario = fl.load_scenario(name, overrides=overrides)
        for seed in _seeds(args.seeds):
            result, summary = fl.run_scenario(scenario, rng=seed)
            row = {
                k: summary[k]
                for k in (
                    "establishment_time",
                    "lower_bound_time",
                    "lower_bound_straight",
                    "establishment_ratio",
                    "freezes",
                    "releases",
                )
            }
            row.update(scenario=name, seed=seed, own=own_assignment_bound(result))
            if summary["establishment_time"] is not None:
                row["limit"] = limiting_vehicle(result)
            rows.append(row)
            lim = row.get("limit", {})
            print(
                f"{name} {seed:3d} est {row['establishment_time']} lb {row['lower_bound_time']:.2f} "
                f"own {row['own']:.2f} straight {row['lower_bound_straight']:.2f} "
                f"ratio {row['establishment_ratio']} {lim}",
                flush=True,
            )
    ratios = np.array([r["establishment_ratio"] for r in rows if r["establishment_ratio"] is not None])
    never = sum(r["establishment_time"] is None for r in rows)
    own = np.array([r["establishment_time"] / r["own"] for r in rows if r["establishment_ratio"] is not None])
    print(f"establishment / own-assignment bound: median {np.median(own):.3f}, worst {own.max():.3f}")
    print(f"runs {len(rows)}, reached {len(ratios)}, never {never}")
    print(
        f"ratio median {np.median(ratios):.3f}, worst {ratios.max():.3f}, "
        f"90th percentile {np.percentile(ratios, 90):.3f}, share <= 1.4: {np.mean(ratios <= 1.4):.2f}"
    )
    for name in args.scenarios:
        sub = np.array(
            [
                r["establishment_ratio"]
                for r in rows
                if r["scenario"] == name and r["establishment_ratio"] is not None
            ]
        )
        print(f"  {name}: median {np.median(sub):.3f}, worst {sub.max():.3f}, reached {sub.size}")
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(rows, indent=1), encoding="utf-8")


if __name__ == "__main__":
    main()
