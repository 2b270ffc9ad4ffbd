"""Run one scenario under several settings and seeds side by side: the comparison the chapter lacks."""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from formationlab.experiments.sweep import execute, sweep_spec
from formationlab.experiments.sweep import parse_seeds as sweep_seeds
from formationlab.results.io import atomic_write

__all__ = [
    "METRICS",
    "SWARM_METRICS",
    "aggregate",
    "compare",
    "compare_columns",
    "parse_seeds",
    "write_compare",
]

#: Most seeds one comparison may run.
MAX_SEEDS = 10_000
#: Per-run metrics collected from ``summary.json`` (leader-follower scenarios).
METRICS = ("settle_time", "iae", "max_error_after_settle", "zero_dynamics_violations", "tuning_fallbacks")
#: The same for swarm scenarios (section 4).
SWARM_METRICS = (
    "establishment_time",
    "lower_bound_time",
    "mean_error_last_30s",
    "overlaps",
    "min_separation",
    "deadlocks",
    "duplicate_slots",
)


def parse_seeds(text: str) -> list[int]:
    """``"0-9"``, ``"1,4,7"`` or ``"0-3,10"`` to a list of seeds >= 0 (at most :data:`MAX_SEEDS`).

    Raises
    ------
    ValueError
        For anything else, or an empty range.
    """
    return sweep_seeds(text, MAX_SEEDS)


def compare(
    scenario: str | FsPath,
    variants: Sequence[Mapping[str, Any]],
    seeds: Sequence[int],
    *,
    overrides: Mapping[str, Any] | None = None,
    callback: Callable[[int, int], None] | None = None,
    jobs: int = 1,
) -> list[dict[str, Any]]:
    """Run ``scenario`` for every variant (a dict of field overrides) and seed: a sweep without folders.

    The runs are those of :func:`formationlab.experiments.sweep.sweep_spec` (each one equal to
    ``formationlab run`` with that seed and those overrides), on ``jobs`` local processes.

    Returns
    -------
    list of dict
        One row per run, variant by variant and seed by seed: ``variant`` (a label), ``seed``, the
        :data:`METRICS` (or :data:`SWARM_METRICS`), ``claims_passed`` and ``claims_total``.
    """
    cases = [{**(overrides or {}), **variant} for variant in variants]
    spec = sweep_spec(scenario, cases, list(seeds))
    labels = [", ".join(f"{k}={v}" for k, v in variant.items()) or "as given" for variant in variants]
    found: dict[int, dict[str, Any]] = {}
    for task, (_, summary) in execute(spec.tasks, jobs=jobs):
        claims = summary["claims"]
        metrics = SWARM_METRICS if summary.get("controller") == "swarm" else METRICS
        found[task.index] = {
            "variant": labels[task.case],
            "seed": task.seed,
            **{m: summary.get(m) for m in metrics},
            "claims_passed": sum(bool(c["passed"]) for c in claims),
            "claims_total": len(claims),
        }
        if callback is not None:
            callback(len(found), len(spec.tasks))
    return [found[i] for i in range(len(spec.tasks))]


def aggregate(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """One line per variant.

    Medians of the metrics (the settle time over the runs that settle), totals of zero-dynamics
    violations, fallbacks and claims, and how many runs settled.
    """
    out = []
    for label in dict.fromkeys(r["variant"] for r in rows):
        sub = [r for r in rows if r["variant"] == label]

        def med(key: str, sub: Sequence[Mapping[str, Any]] = sub) -> float | None:
            vals = [float(r[key]) for r in sub if r[key] is not None and math.isfinite(float(r[key]))]
            return float(np.median(vals)) if vals else None

        if "establishment_time" in sub[0]:
            out.append(
                {
                    "variant": label,
                    "runs": len(sub),
                    "reached": sum(r["establishment_time"] is not None for r in sub),
                    "establishment_time_median": med("establishment_time"),
                    "lower_bound_time_median": med("lower_bound_time"),
                    "mean_error_last_30s_median": med("mean_error_last_30s"),
                    "overlap_runs": sum(int(r["overlaps"]) > 0 for r in sub),
                    "min_separation": min(float(r["min_separation"]) for r in sub),
                    "deadlocks": sum(int(r["deadlocks"]) for r in sub),
                    "duplicate_slots": sum(int(r["duplicate_slots"]) for r in sub),
                    "claims_passed": sum(int(r["claims_passed"]) for r in sub),
                    "claims_total": sum(int(r["claims_total"]) for r in sub),
                }
            )
            continue
        out.append(
            {
                "variant": label,
                "runs": len(sub),
                "settled": sum(r["settle_time"] is not None for r in sub),
                "settle_time_median": med("settle_time"),
                "iae_median": med("iae"),
                "max_error_after_settle_median": med("max_error_after_settle"),
                "zero_dynamics_violations": sum(int(r["zero_dynamics_violations"]) for r in sub),
                "tuning_fallbacks": sum(int(r["tuning_fallbacks"]) for r in sub),
                "claims_passed": sum(int(r["claims_passed"]) for r in sub),
                "claims_total": sum(int(r["claims_total"]) for r in sub),
            }
        )
    return out


def _fmt(x: float | None, spec: str = ".3g") -> str:
    return "n/a" if x is None else format(x, spec)


def _of_runs(key: str) -> Callable[[dict[str, Any]], str]:
    return lambda a: f"{a[key]}/{a['runs']}"


#: The columns of the compare table, (header, cell of an aggregate row), for each controller.
CompareColumns = tuple[tuple[str, Callable[[dict[str, Any]], str]], ...]
SWARM_COLUMNS: CompareColumns = (
    ("variant", lambda a: str(a["variant"])),
    ("reached", _of_runs("reached")),
    ("establishment [s]", lambda a: _fmt(a["establishment_time_median"], ".1f")),
    ("lower bound [s]", lambda a: _fmt(a["lower_bound_time_median"], ".1f")),
    ("mean err last 30 s [m]", lambda a: _fmt(a["mean_error_last_30s_median"])),
    ("overlap runs", _of_runs("overlap_runs")),
    ("min separation [m]", lambda a: _fmt(a["min_separation"], ".2f")),
    ("dead-locks", lambda a: str(a["deadlocks"])),
    ("duplicate slots", lambda a: str(a["duplicate_slots"])),
    ("claims passed", lambda a: f"{a['claims_passed']}/{a['claims_total']}"),
)
LEADER_FOLLOWER_COLUMNS: CompareColumns = (
    ("variant", lambda a: str(a["variant"])),
    ("settled", _of_runs("settled")),
    ("settle time [s]", lambda a: _fmt(a["settle_time_median"], ".1f")),
    ("IAE", lambda a: _fmt(a["iae_median"], ".1f")),
    ("max err after settle [m]", lambda a: _fmt(a["max_error_after_settle_median"])),
    ("(2.18) violations", lambda a: str(a["zero_dynamics_violations"])),
    ("fallbacks", lambda a: str(a["tuning_fallbacks"])),
    ("claims passed", lambda a: f"{a['claims_passed']}/{a['claims_total']}"),
)


def compare_columns(summary: Sequence[Mapping[str, Any]]) -> tuple[list[str], list[list[str]]]:
    """Headers and cells of the comparison table for the aggregate rows (either controller)."""
    spec = SWARM_COLUMNS if summary and "reached" in summary[0] else LEADER_FOLLOWER_COLUMNS
    return [h for h, _ in spec], [[cell(dict(a)) for _, cell in spec] for a in summary]


def write_compare(out_dir: FsPath, rows: list[dict[str, Any]], summary: list[dict[str, Any]]) -> list[FsPath]:
    """Write ``compare.json`` (runs and summary) and ``compare.csv`` (runs) atomically."""

    def write_json(tmp: FsPath) -> None:
        tmp.write_text(json.dumps({"runs": rows, "summary": summary}, indent=2) + "\n", encoding="utf-8")

    def write_csv(tmp: FsPath) -> None:
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
        tmp.write_text(buf.getvalue(), encoding="utf-8")

    atomic_write(out_dir / "compare.json", write_json)
    atomic_write(out_dir / "compare.csv", write_csv)
    return [out_dir / "compare.json", out_dir / "compare.csv"]
