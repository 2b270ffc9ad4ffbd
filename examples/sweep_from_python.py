"""A comparison and a sweep from Python (what ``formationlab compare`` and ``formationlab sweep`` call).

* ``compare(scenario, variants, seeds)`` runs every variant (a dict of ``--set`` overrides) for every seed
  and returns one row per run; ``aggregate(rows)`` gives one line per variant (medians and totals).
* ``sweep_spec(...)`` resolves a sweep (every case is loaded and checked first) and ``run_sweep(spec,
  folder)`` runs it into a folder with one run folder per run and ``results.csv``; run it again and it
  skips what finished.

Each run is exactly ``formationlab run SCENARIO --seed K --set FIELD=VALUE`` (docs/sweeps.md).

Run from the repository root: ``python examples/sweep_from_python.py`` (about 15 seconds).
"""

import tempfile
from pathlib import Path

from formationlab.experiments.compare import aggregate, compare
from formationlab.experiments.sweep import run_sweep, sweep_spec

if __name__ == "__main__":
    # 1. compare two attenuation rates of the leader-follower law over three seeds
    variants = [{"gains.lambda_x": lam, "gains.lambda_y": lam} for lam in (0.5, 1.0)]
    rows = compare("fig5.1a", variants, seeds=[0, 1, 2])
    for line in aggregate(rows):
        print(
            f"{line['variant']:40s} settled {line['settled']}/{line['runs']}, "
            f"median settle time {line['settle_time_median']:.2f} s, "
            f"claims {line['claims_passed']}/{line['claims_total']}"
        )
    slow, fast = aggregate(rows)
    assert fast["settle_time_median"] < slow["settle_time_median"], "larger rates should settle sooner"

    # 2. a sweep of two slot-assignment rules of the swarm controller, 60 s runs, two seeds
    spec = sweep_spec(
        "fig5.8a",
        cases=[{"swarm.assignment": "nearest"}, {"swarm.assignment": "hungarian"}],
        seeds=[0, 1],
        base={"t_final": 60.0},
    )
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "assignment"
        first = run_sweep(spec, out, jobs=1)
        for row in first.rows:
            print(
                f"{row['swarm.assignment']:9s} seed {row['seed']}: establishment_time "
                f"{row['establishment_time']}, min_separation {row['min_separation']:.2f} m"
            )
        again = run_sweep(spec, out)  # resumed: nothing left to run
        print(f"sweep: ran {first.ran}, then again: ran {again.ran}, skipped {again.skipped}")
        assert (first.ran, again.ran, again.skipped) == (4, 0, 4)
        assert (out / "results.csv").is_file()
    print("sweep from python: OK")
