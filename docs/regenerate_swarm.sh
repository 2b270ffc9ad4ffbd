#!/usr/bin/env bash
# Regenerates the measured numbers and figures of docs/swarm-control.md, the swarm numbers of
# docs/scenarios.md and the numeric statements of docs/theory.md (sections 8.2, 8.5-8.7, 8.9, 9.3 and the
# E10/E12 rows of 10), with the controller as it is now: the hard guard after the safety method
# (docs/theory.md section 12), slot swaps and the close-range block on by default, lateral slot speeds,
# the enforced site (85 m for the figure built-ins, 110 m for fig5.8c-bicycle), obstacles and mixed sizes.
#
# Run from the repository root with the package installed (pip install -e .):
#
#     bash docs/regenerate_swarm.sh [OUT]            # OUT defaults to runs/regen-swarm
#     bash docs/regenerate_swarm.sh OUT figures      # only step 1 (runs and images), a few minutes
#     bash docs/regenerate_swarm.sh OUT world        # only step 5 (the world built-ins over seeds)
#
# Everything runs sequentially in one process per step (about 550 swarm runs in all); on the 2-core
# development machine, with other jobs running, the whole script takes about 25 minutes (22 at 1abe73c). It writes the
# run folders, JSON files and printed tables into OUT, and copies the figures into docs/img/. The
# numbers in the pages are read off OUT/*.txt by hand. Python steps run the same library calls as
# `formationlab compare` (load_scenario with the overrides, then Simulation and the claims as in
# run_scenario), but keep the per-claim verdicts and values, and reuse a run of fig5.8x as the C5.3-5
# reference of the fig5.9x run with the same seed and overrides instead of simulating it again.
# The rates (step "rates") use seeds 0-19, which also give the lower-bound ratios of swarm-control.md
# section 4 (the same numbers as benchmarks/lower_bound_ratio.py --seeds 0-19, from the same runs).
set -euo pipefail

OUT=${1:-runs/regen-swarm}
ONLY=${2:-all}
mkdir -p "$OUT"
export NUMBA_NUM_THREADS=1  # the default numpy backend is used throughout; keep any numba on one core

if [ "$ONLY" != world ]; then
# ---------------------------------------------------------------------------------------------------
# 1. The file seed (1) of every swarm scenario: the table "The file seed (1)" of swarm-control.md
#    section 5, the fig5.8c-bicycle and formation-change numbers of sections 1 and 8, and the images.
# ---------------------------------------------------------------------------------------------------
for name in fig5.8a fig5.8b fig5.8c fig5.8d fig5.9a fig5.9b fig5.9c fig5.9d deadlock-headon \
    fig5.8c-bicycle formation-change narrow-passage mixed-sizes narrow-passage-lf; do
    formationlab run "$name" --out "$OUT/run-$name" >"$OUT/run-$name.txt"
done
python - "$OUT" >"$OUT/seed1-table.txt" <<'EOF'
import json, sys
out = sys.argv[1]
print("| scenario | establishment [s] | lower bound [s] | mean err last 30 s [m] | min separation [m] "
      "| overlaps | freezes | dead-locks | swaps | guard interventions | obstacle overlaps | site departures "
      "| claims |")
for name in ["fig5.8a", "fig5.8b", "fig5.8c", "fig5.8d", "fig5.9a", "fig5.9b", "fig5.9c", "fig5.9d",
             "deadlock-headon", "fig5.8c-bicycle", "formation-change", "narrow-passage", "mixed-sizes"]:
    s = json.load(open(f"{out}/run-{name}/summary.json"))
    ev = json.load(open(f"{out}/run-{name}/events.json"))
    c = s["claims"]
    lb = s["lower_bound_time"]
    print(f"| {name} | {s['establishment_time']} | {'-' if lb is None else f'{lb:.2f}'} "
          f"| {s['mean_error_last_30s']:.2g} | {s['min_separation']:.2f} | {s['overlaps']} | {s['freezes']} "
          f"| {s['deadlocks']} | {sum(e['type'] == 'swap' for e in ev)} | {s['guard_interventions']} "
          f"| {s['obstacle_overlaps']} | {s['site_departures']} | {sum(x['passed'] for x in c)}/{len(c)} |")
    print("    claims: " + ", ".join(f"{x['id']} {x['value']:.3g} {'pass' if x['passed'] else 'FAIL'}" for x in c))
# The leader-follower narrow passage (its summary has the leader-follower keys).
s = json.load(open(f"{out}/run-narrow-passage-lf/summary.json"))
print("narrow-passage-lf: " + json.dumps({k: v for k, v in s.items() if not isinstance(v, (list, dict))}))
print("    claims: " + ", ".join(f"{x['id']} {x['value']:.3g} {'pass' if x['passed'] else 'FAIL'}"
                                 for x in s["claims"]))
EOF
# The images shown in swarm-control.md, from the same runs (the file's seed, 1).
for name in fig5.8a fig5.8b fig5.8c fig5.8d fig5.9a fig5.9b fig5.9c fig5.9d fig5.8c-bicycle \
    narrow-passage mixed-sizes narrow-passage-lf; do
    cp "$OUT/run-$name/trajectories.png" "docs/img/$name-trajectories.png"
done
cp "$OUT/run-narrow-passage/distance.png" docs/img/narrow-passage-distance.png
cp "$OUT/run-mixed-sizes/distance.png" docs/img/mixed-sizes-distance.png
cp "$OUT/run-fig5.8c/distance.png" docs/img/fig5.8c-distance.png
cp "$OUT/run-fig5.9a/distance.png" docs/img/fig5.9a-distance.png
cp "$OUT/run-deadlock-headon/trajectories.png" docs/img/deadlock-headon-trajectories.png
cp "$OUT/run-deadlock-headon/distance.png" docs/img/deadlock-headon-distance.png
# The zoom of the head-on dead-lock is the python block of swarm-control.md section 5 (it also prints the
# numbers quoted there); it writes deadlock-headon-zoom.png into the current folder.
python - "$OUT" >"$OUT/deadlock-headon-block.txt" <<'EOF'
import os, re, sys
page = open("docs/swarm-control.md", encoding="utf-8").read()
block = next(b for b in re.findall(r"```python\n(.*?)```", page, re.S) if "deadlock-headon-zoom.png" in b)
os.chdir(sys.argv[1])
exec(compile(block, "<swarm-control.md>", "exec"), {"__name__": "__doc__"})
EOF
cp "$OUT/deadlock-headon-zoom.png" docs/img/deadlock-headon-zoom.png

# The leader-follower values quoted in scenarios.md (claims with seed 1, the (2.18) violations of fig5.1b).
python - >"$OUT/leader-follower-claims.txt" <<'EOF'
from formationlab import load_scenario, run_scenario
for name in ["fig5.1a", "fig5.1b", "fig5.2a", "fig5.2b", "sl-line-1", "sl-line-2", "sl-column-1", "sl-column-2",
             "ml-line", "ml-column", "wedge", "diamond", "line-left", "line-right", "narrow-passage-lf"]:
    _, s = run_scenario(load_scenario(name))
    claims = ", ".join(f"{c['id']} {c['value']:.3g} {'pass' if c['passed'] else 'FAIL'}" for c in s["claims"])
    print(f"{name}: zero_dynamics_violations {s['zero_dynamics_violations']}; {claims}")
EOF
[ "$ONLY" = figures ] && exit 0

# ---------------------------------------------------------------------------------------------------
# 2-4. The experiments. One python program; its argument picks the step.
# ---------------------------------------------------------------------------------------------------
cat >"$OUT/experiments.py" <<'EOF'
"""Comparisons over seeds for docs/swarm-control.md section 6 and docs/theory.md sections 8-9."""
import json
import sys
from functools import cache

import numpy as np
from scipy.sparse.csgraph import connected_components

from formationlab import Simulation, load_scenario
from formationlab.control.safety.freeze import blocking_pairs
from formationlab.core.assignment import assign
from formationlab.experiments.compare import aggregate, compare_columns
from formationlab.experiments.runner import _reference_scenario
from formationlab.results.claims import evaluate_claims
from formationlab.results.summary import summarize
from formationlab.sim.build import streams, swarm_initial_poses

out, step = sys.argv[1], sys.argv[2]
BICYCLE = {"swarm.steering": "bicycle", "swarm.gamma_max": 0.5235987755982988}  # 30 degrees
EXT = {"swarm.cycles": True, "swarm.starvation_steps": 8, "swarm.min_release_steps": 8}
SCENARIOS = [f"fig5.{f}{r}" for f in "89" for r in "abcd"]


@cache
def simulate(name, overrides, seed):
    """One run (a Trajectory); overrides is a sorted tuple of (field, value)."""
    return Simulation(load_scenario(name, overrides=dict(overrides)), seed).run()


def run(name, overrides, seed, claims=True):
    """What run_scenario(load_scenario(name, overrides), rng=seed) returns, with cached references."""
    key = tuple(sorted(overrides.items()))
    sc = load_scenario(name, overrides=dict(key))
    result = simulate(name, key, seed)
    if not claims:
        return result, summarize(result)

    def reference(ref):
        ref_sc = _reference_scenario(ref, sc.overrides)
        return simulate(ref, tuple(sorted(ref_sc.overrides.items())), seed)

    return result, summarize(result, evaluate_claims(result, list(sc.claims), reference))


def experiment(tag, name, variants, seeds, overrides=None, claims=True):
    """Like `formationlab compare NAME --set ... --vary ... --seeds ...`; prints the table, saves the rows."""
    rows, detail = [], []
    for label, variant in variants:
        for seed in seeds:
            _, s = run(name, {**(overrides or {}), **variant}, seed, claims)
            c = s.get("claims", [])
            row = {"variant": label, "seed": seed, "claims_passed": sum(bool(x["passed"]) for x in c),
                   "claims_total": len(c)}
            row.update({k: s[k] for k in ("establishment_time", "lower_bound_time", "mean_error_last_30s",
                                          "overlaps", "min_separation", "deadlocks", "duplicate_slots")})
            rows.append(row)
            detail.append({**row, "scenario": name, "freezes": s["freezes"], "releases": s["releases"],
                           "site_departures": s["site_departures"],
                           "guard_interventions": s["guard_interventions"],
                           "obstacle_overlaps": s["obstacle_overlaps"],
                           "establishment_ratio": s["establishment_ratio"],
                           "values": {x["id"]: x["value"] for x in c},
                           "failed": [x["id"] for x in c if not x["passed"]]})
    summary = aggregate(rows)
    head, cells = compare_columns(summary)
    with open(f"{out}/{tag}.json", "w") as fh:
        json.dump({"runs": detail, "summary": summary}, fh, indent=1)
    with open(f"{out}/{tag}.txt", "w") as fh:
        print(f"## {tag}: {name}, seeds {seeds[0]}-{seeds[-1]}", file=fh)
        print("| " + " | ".join(head) + " |", file=fh)
        for line in cells:
            print("| " + " | ".join(line) + " |", file=fh)
        for label, _ in variants:
            sub = [d for d in detail if d["variant"] == label]
            fails = {}
            for d in sub:
                for cid in d["failed"]:
                    fails[cid] = fails.get(cid, 0) + 1
            est = [d["establishment_time"] for d in sub if d["establishment_time"] is not None]
            print(f"{label}: failed claims {fails}; establishment "
                  f"{min(est, default=None)}-{max(est, default=None)}; mean err max "
                  f"{max(d['mean_error_last_30s'] for d in sub):.3g}; dead-locks per run "
                  f"{min(d['deadlocks'] for d in sub)}-{max(d['deadlocks'] for d in sub)}; overlap seeds "
                  f"{[d['seed'] for d in sub if d['overlaps']]}; unreached seeds "
                  f"{[d['seed'] for d in sub if d['establishment_time'] is None]}; guard interventions "
                  f"{sum(d['guard_interventions'] for d in sub)} in "
                  f"{sum(d['guard_interventions'] > 0 for d in sub)} runs", file=fh)
    return detail


def long_cycles(name, overrides, seed):
    """Steps at which the wait-for graph (4.14) has a strongly connected group of 3 or more robots."""
    key = tuple(sorted(overrides.items()))
    res = simulate(name, key, seed)
    params = load_scenario(name, overrides=dict(key)).params.safety
    hits = 0
    for k in range(res.commands.shape[0]):
        p = res.poses[k]
        d = np.hypot(*(res["slots"][k] - p[:, :2]).T)
        block = blocking_pairs(p, d, params)
        n, lab = connected_components(block, directed=True, connection="strong")
        hits += int(np.bincount(lab).max() >= 3)
    return hits


if step == "section6":
    # swarm-control.md section 6; the `formationlab compare` commands are quoted there.
    for name in ("fig5.8a", "fig5.9a"):  # assignment (E10)
        experiment(f"assignment-{name}", name,
                   [(a, {"swarm.assignment": a}) for a in ("nearest", "hungarian", "bottleneck")], range(10))
    for name in ("fig5.8c", "fig5.9c"):  # bearing (E12)
        experiment(f"bearing-{name}", name,
                   [(b, {"swarm.bearing": b}) for b in ("relative", "absolute")], range(10))
    experiment("release-deadlock-headon", "deadlock-headon",
               [(f"min_release_steps={n}", {"swarm.min_release_steps": n}) for n in (0, 8)], range(3))
    for name in ("fig5.8c", "fig5.9a"):  # bicycle, 30 degrees
        experiment(f"bicycle-{name}", name,
                   [(f"weight {w}, ext {'on' if e else 'off'}", {"swarm.angle_weight": w, **(EXT if e else {})})
                    for w in (1.0, 10.4) for e in (False, True)], range(10), overrides=BICYCLE)

if step == "theory":
    # docs/theory.md section 8.9 (and 8.2, 8.5-8.7, 9.3, 10): line and wedge x 4 start regions x seeds 0-2.
    variants = {
        "M2": {},
        "M2-absolute": {"swarm.bearing": "absolute"},
        "M2-nearest": {"swarm.assignment": "nearest"},
        "M1-literal": dict(BICYCLE),
        "M1-extensions": {**BICYCLE, "swarm.angle_weight": 10.4, **EXT},
        "M2-extensions": dict(EXT),
    }
    with open(f"{out}/theory.txt", "w") as fh:
        print("| variant | reached | time to reach [s] | overlap runs | smallest centre distance [m] "
              "| mean err last 30 s, largest [m] | dead-locks per run | duplicate-slot runs |", file=fh)
        for tag, ov in variants.items():
            runs = []
            for name in SCENARIOS:
                runs += experiment(f"theory-{tag}-{name}", name, [(tag, ov)], range(3))
            est = [r["establishment_time"] for r in runs if r["establishment_time"] is not None]
            span = f"{min(est)}-{max(est)}" if est else "-"
            print(f"| {tag} | {len(est)}/{len(runs)} | {span} | {sum(r['overlaps'] > 0 for r in runs)} "
                  f"| {min(r['min_separation'] for r in runs):.2f} "
                  f"| {max(r['mean_error_last_30s'] for r in runs):.3g} "
                  f"| {min(r['deadlocks'] for r in runs)}-{max(r['deadlocks'] for r in runs)} "
                  f"| {sum(r['duplicate_slots'] > 0 for r in runs)} |", file=fh)
            if tag in ("M2", "M1-literal"):  # dead-lock cycles longer than a pair (without `cycles`)
                cyc = {f"{n}/{s}": long_cycles(n, ov, s) for n in SCENARIOS for s in range(3)}
                print(f"{tag}: runs with a strongly connected blocking group of >= 3 robots: "
                      f"{ {k: v for k, v in cyc.items() if v} }", file=fh)
        lower_left = [r for r in json.load(open(f"{out}/theory-M2-fig5.8c.json"))["runs"]]
        lower_left += json.load(open(f"{out}/theory-M2-fig5.9c.json"))["runs"]
        print(f"M2 lower-left dead-locks per run: {[(r['scenario'], r['seed'], r['deadlocks']) for r in lower_left]}",
              file=fh)
        # Section 8.2: how often the nearest-slot rule (4.3) duplicates a slot, 1000 start draws of fig5.8a.
        sc = load_scenario("fig5.8a")
        slots = sc.formation.at(0.0)
        dup = sum(bool(assign(swarm_initial_poses(sc, streams(k, 0)[1].initial), slots, "nearest").duplicates)
                  for k in range(1000))
        print(f"nearest-slot duplicates in fig5.8a start draws, seeds 0-999: {dup}/1000", file=fh)

if step == "rates":
    # Rates over more seeds (the corrected controller, M2, as built in), the bicycle's reach times, and the
    # lower-bound ratios of swarm-control.md section 4 from the same runs (seeds 0-19; seeds 0-29 before the
    # guard, cut to fit the run time).
    sys.path.insert(0, "benchmarks")
    from lower_bound_ratio import limiting_vehicle, own_assignment_bound

    seeds = range(20)
    ratios = {}
    with open(f"{out}/lower-bound.txt", "w") as fh:
        for name in SCENARIOS:
            runs = experiment(f"rates-{name}", name, [("as built in", {})], seeds)
            for r in runs:
                res = simulate(name, (), r["seed"])
                own = own_assignment_bound(res)
                lim = limiting_vehicle(res) if r["establishment_time"] is not None else None
                print(f"{name} seed {r['seed']}: est {r['establishment_time']} bound {r['lower_bound_time']} "
                      f"ratio {r['establishment_ratio']} own {own} limiting {lim} "
                      f"trv {r['values'].get('C5.3-2')}", file=fh)
                if r["establishment_ratio"] is not None:
                    ratios.setdefault(name, []).append((r["establishment_ratio"], r["establishment_time"] / own))
        print("| scenario | median | worst | best | median over the own-assignment bound |", file=fh)
        allr = [x for v in ratios.values() for x in v]
        for name, v in [*ratios.items(), (f"all {len(allr)}", allr)]:
            a = np.array(v)
            print(f"| {name} | {np.median(a[:, 0]):.2f} | {a[:, 0].max():.2f} | {a[:, 0].min():.2f} "
                  f"| {np.median(a[:, 1]):.2f} |", file=fh)
        a = np.array(allr)[:, 0]
        print(f"share <= 1.15: {np.mean(a <= 1.15):.2f}; share <= 1.4: {np.mean(a <= 1.4):.2f}", file=fh)
    experiment("rates-fig5.8c-bicycle", "fig5.8c-bicycle", [("as built in", {})], seeds)
EOF
python "$OUT/experiments.py" "$OUT" section6
python "$OUT/experiments.py" "$OUT" theory
python "$OUT/experiments.py" "$OUT" rates
fi

# ---------------------------------------------------------------------------------------------------
# 5. The built-ins with sizes and obstacles over the seeds quoted in scenarios.md ("Built-ins with sizes
#    and obstacles") and swarm-control.md section 8: narrow-passage and narrow-passage-lf seeds 1-2,
#    mixed-sizes seeds 1-5; then a few contrasts quoted in swarm-control.md section 5.
# ---------------------------------------------------------------------------------------------------
python - >"$OUT/world.txt" <<'PYEOF'
from formationlab import load_scenario, run_scenario
for name, seeds in (("narrow-passage", (1, 2)), ("narrow-passage-lf", (1, 2)), ("mixed-sizes", range(1, 6))):
    sc = load_scenario(name)
    for seed in seeds:
        _, s = run_scenario(sc, rng=seed)
        keys = ("establishment_time", "settle_time", "min_separation", "overlaps", "obstacle_overlaps",
                "guard_interventions", "freezes", "deadlocks")
        head = ", ".join(f"{k} {s[k]}" for k in keys if k in s)
        claims = ", ".join(f"{c['id']} {c['value']:.3g} {'pass' if c['passed'] else 'FAIL'}" for c in s["claims"])
        print(f"{name} seed {seed}: {head}; {claims}")
PYEOF
# The C5.3-2 contrasts of swarm-control.md section 5 (a half-converged swarm, no angle weight; seeds 1-3) and
# the printed v >= 0 (E15) in deadlock-headon.
python - >"$OUT/contrasts.txt" <<'PYEOF'
from formationlab import load_scenario, run_scenario
for ov in ({"swarm.particles": 5, "swarm.iterations": 2}, {"swarm.angle_weight": 0.0}):
    for name in ("fig5.8a", "fig5.9d"):
        sc = load_scenario(name, overrides=ov)
        vals = [next(c["value"] for c in run_scenario(sc, rng=seed)[1]["claims"] if c["id"] == "C5.3-2")
                for seed in (1, 2, 3)]
        print(f"{ov} {name} C5.3-2 seeds 1-3: {[round(v, 3) for v in vals]}")
_, s = run_scenario(load_scenario("deadlock-headon", overrides={"swarm.v_rev": 0.0}))
print("deadlock-headon v_rev=0:", {k: s[k] for k in ("establishment_time", "deadlocks", "releases", "overlaps")},
      [(c["id"], c["value"], c["passed"]) for c in s["claims"]])
PYEOF
[ "$ONLY" = world ] && exit 0

# ---------------------------------------------------------------------------------------------------
# 6. The python examples of the pages still run (their printed output is in the comments).
# ---------------------------------------------------------------------------------------------------
python -m pytest -q -p no:cacheprovider tests/test_docs.py
