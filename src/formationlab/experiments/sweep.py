"""Sweeps: one scenario over a grid or list of field overrides and seeds, on local processes or Dask.

A sweep file (TOML) names a base ``scenario``, overrides for every run (``[set]``), the varied fields
(``[grid]``: every combination; ``[[cases]]``: a list; both: every case with every grid point) and the
``seeds``. docs/sweeps.md describes it. Each run is exactly ``formationlab run SCENARIO --seed K --set
...`` with that seed and those overrides, so a row of the table can be reproduced on its own; which
executor ran it, how many jobs there were and in what order they finished does not change a bit.

A sweep folder holds ``sweep.json`` (the resolved spec and its fingerprint), ``rows/KEY.json`` (one per
finished run, written after its run folder), ``runs/NAME-sSEED-HASH/`` (the run folders) and the table
``results.csv`` (and ``results.parquet`` when pyarrow is installed). A row exists only for a run whose
folder is complete, and the table is rebuilt from the rows in the order of the spec: a sweep killed at
any moment and run again skips what finished, redoes what did not, and duplicates nothing.

This module is the entry point, :func:`run_sweep`, and gathers the sweep's API from where each part lives:

* :mod:`.sweepspec`: :func:`sweep_spec` resolves and validates the runs (:class:`SweepSpec`);
* :mod:`.sweepfile`: :func:`load_sweep` reads a sweep file, :func:`parse_seeds` seeds as text;
* :mod:`.executors`: :func:`execute` runs :class:`RunTask` s in this process, worker processes or Dask;
* :mod:`.sweepdir`: the folder's rows and table, and :func:`read_sweep` to read one back.

The text table that ``formationlab sweep`` and ``formationlab show`` print is the command line's
(formationlab.cli.sweep).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path as FsPath

from formationlab.experiments.executors import EXECUTORS, RunTask, execute, run_task
from formationlab.experiments.rundir import write_run
from formationlab.experiments.sweepdir import (
    ROWS,
    SPEC_FILE,
    TABLE_CSV,
    TABLE_PARQUET,
    SweepOutcome,
    _finished,
    _prepare,
    read_sweep,
    row_of,
    table_csv,
    write_table,
)
from formationlab.experiments.sweepfile import load_sweep, parse_seeds
from formationlab.experiments.sweepspec import DEFAULT_MAX_RUNS, MAX_RUNS, RUNS, SweepSpec, sweep_spec
from formationlab.results.io import write_json

__all__ = [
    "DEFAULT_MAX_RUNS",
    "EXECUTORS",
    "MAX_RUNS",
    "ROWS",
    "RUNS",
    "SPEC_FILE",
    "TABLE_CSV",
    "TABLE_PARQUET",
    "RunTask",
    "SweepOutcome",
    "SweepSpec",
    "execute",
    "load_sweep",
    "parse_seeds",
    "read_sweep",
    "row_of",
    "run_sweep",
    "run_task",
    "sweep_spec",
    "table_csv",
    "write_table",
]


def run_sweep(
    spec: SweepSpec,
    out_dir: FsPath,
    *,
    jobs: int = 1,
    executor: str = "local",
    scheduler: str | None = None,
    force: bool = False,
    on_progress: Callable[[int, int, int], None] | None = None,
) -> SweepOutcome:
    """Run (or resume) a sweep into ``out_dir``; ``on_progress(done, total, skipped)`` after each run."""
    record = spec.record()
    _prepare(out_dir, record, spec.sweep_text, force)
    done = _finished(out_dir, spec.keys)
    by_index = {
        t.index: (k, f, c)
        for t, k, f, c in zip(spec.tasks, spec.keys, spec.folders, spec._case_of_task(), strict=True)
    }
    todo = [t for t, k in zip(spec.tasks, spec.keys, strict=True) if k not in done]
    total, skipped = len(spec.tasks), len(spec.tasks) - len(todo)
    if on_progress is not None:
        on_progress(skipped, total, skipped)
    count = skipped
    for task, (result, summary) in execute(todo, jobs=jobs, executor=executor, scheduler=scheduler):
        key, folder, case = by_index[task.index]
        write_run(result, summary, out_dir / folder, plots=spec.plots)
        row = row_of(task, key, folder, case, summary)
        write_json(out_dir / ROWS / f"{key}.json", row)
        done[key] = row
        count += 1
        if on_progress is not None:
            on_progress(count, total, skipped)
    rows = [done[k] for k in spec.keys]
    written = write_table(out_dir, rows)
    return SweepOutcome(rows=rows, ran=len(todo), skipped=skipped, written=written)
