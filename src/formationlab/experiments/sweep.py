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
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import io
import itertools
import json
import math
import os
import shutil
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from formationlab.experiments.provenance import MAX_SEED, canonical, default_folder, run_key
from formationlab.experiments.rundir import write_run
from formationlab.experiments.runner import run_scenario
from formationlab.results.io import RunFileError, atomic_write, write_json
from formationlab.results.trajectory import Trajectory
from formationlab.scenarios import (
    AnyScenario,
    ScenarioError,
    builtin_names,
    load_scenario,
    parse_scenario,
)
from formationlab.scenarios._reader import read_text_file

__all__ = [
    "DEFAULT_MAX_RUNS",
    "EXECUTORS",
    "MAX_RUNS",
    "RunTask",
    "SweepSpec",
    "execute",
    "format_sweep",
    "load_sweep",
    "parse_seeds",
    "read_sweep",
    "run_sweep",
    "sweep_spec",
]

#: Where the runs of a sweep execute.
EXECUTORS = ("local", "dask")
#: Most runs one sweep may hold unless its file raises the limit (``max_runs = N``).
DEFAULT_MAX_RUNS = 10_000
#: Most runs one sweep may hold at all (and most seeds of one case); ``max_runs`` may not exceed it.
MAX_RUNS = 100_000
SPEC_FILE = "sweep.json"
ROWS = "rows"
RUNS = "runs"
TABLE_CSV = "results.csv"
TABLE_PARQUET = "results.parquet"
#: Summary fields that describe rather than measure a run: not columns of the table.
_NOT_METRICS = ("scenario", "seed", "controller", "figure", "description", "scheme", "source", "tuning")


def parse_seeds(text: str, limit: int = MAX_RUNS) -> list[int]:
    """``"0-9"``, ``"1,4,7"`` or ``"0-3,10"`` to a list of seeds >= 0.

    Raises
    ------
    ValueError
        For anything else, an empty range, or more than ``limit`` seeds.
    """
    seeds: list[int] = []
    for part in text.split(","):
        part = part.strip()
        lo, sep, hi = part.partition("-")
        if not (lo.isascii() and lo.isdigit()) or (sep and not (hi.isascii() and hi.isdigit())):
            raise ValueError(f"{text!r}: expected seeds like 0-9 or 1,4,7 (integers >= 0)")
        if len(lo) > 20 or len(hi) > 20:
            raise ValueError(f"{text!r}: seeds must be <= {MAX_SEED}")
        a, b = int(lo), int(hi) if sep else int(lo)
        if max(a, b) > MAX_SEED:
            raise ValueError(f"{text!r}: seeds must be <= {MAX_SEED}")
        if b < a:
            raise ValueError(f"{text!r}: empty range {part}")
        if len(seeds) + (b - a + 1) > limit:
            raise ValueError(f"{text!r}: more than {limit} seeds")
        seeds.extend(range(a, b + 1))
    return seeds


@dataclass(frozen=True)
class RunTask:
    """One run of a sweep, all a worker needs: picklable, and the same whichever process runs it.

    ``scenario`` is a built-in name, or ``text`` holds the scenario file (so that a remote Dask worker
    needs no shared file system); ``source`` and ``name`` are what loading that file would record.
    """

    index: int
    scenario: str
    overrides: Mapping[str, Any]
    seed: int
    text: str | None = None
    source: str = ""
    name: str = ""
    case: int = 0

    def load(self) -> AnyScenario:
        """The scenario with this run's overrides."""
        if self.text is None:
            loaded: AnyScenario = load_scenario(self.scenario, overrides=dict(self.overrides))
            return loaded
        scenario: AnyScenario = parse_scenario(
            self.text, source=self.source, default_name=self.name, overrides=dict(self.overrides)
        )
        return scenario


def run_task(task: RunTask) -> tuple[Trajectory, dict[str, Any]]:
    """Run one task (in a worker process): ``(result, summary)`` as ``formationlab run`` makes them."""
    return run_scenario(task.load(), rng=task.seed)


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep: the base scenario, the overrides, the varied cases and the seeds."""

    scenario: str
    base: Mapping[str, Any]
    cases: Sequence[Mapping[str, Any]]
    seeds: Sequence[int]
    plots: bool = False
    source: str = "<sweep>"
    text: str | None = None
    scenario_source: str = ""
    scenario_name: str = ""
    seeds_doc: Any = None
    tasks: Sequence[RunTask] = field(default_factory=tuple)
    keys: Sequence[str] = field(default_factory=tuple)
    folders: Sequence[str] = field(default_factory=tuple)
    sha256: str = ""
    sweep_text: str | None = None

    @property
    def varied(self) -> list[str]:
        """The fields that differ between cases, in their order of appearance."""
        return list(dict.fromkeys(k for case in self.cases for k in case))

    def record(self) -> dict[str, Any]:
        """What ``sweep.json`` holds: the resolved spec, and its fingerprint over what decides results."""
        spec = {
            "scenario": self.scenario_source or self.scenario,
            "scenario_sha256": self.sha256,
            "set": dict(self.base),
            "cases": [dict(c) for c in self.cases],
            "seeds": list(self.seeds),
            "plots": self.plots,
        }
        fingerprint = hashlib.sha256(canonical(spec).encode()).hexdigest()[:16]
        runs = [
            {
                "index": t.index,
                "run_key": k,
                "folder": f,
                "overrides": dict(c),
                "seed": t.seed,
            }
            for t, k, f, c in zip(self.tasks, self.keys, self.folders, self._case_of_task(), strict=True)
        ]
        return {
            "format": 1,
            "fingerprint": fingerprint,
            "source": self.source,
            "spec": spec,
            "seeds": self.seeds_doc,
            "varied": self.varied,
            "runs": runs,
        }

    def _case_of_task(self) -> list[Mapping[str, Any]]:
        return [self.cases[t.case] for t in self.tasks]


def _flatten(value: Any, prefix: str, leaf_lists: bool) -> dict[str, Any]:
    """``{"tuning": {"mode": x}}`` to ``{"tuning.mode": x}``; a list ends the descent."""
    if isinstance(value, dict) and not value and not prefix:
        return {}
    if isinstance(value, dict) and value:
        out: dict[str, Any] = {}
        for k, v in value.items():
            out.update(_flatten(v, f"{prefix}.{k}" if prefix else str(k), leaf_lists))
        return out
    return {prefix: value}


def _derived_seeds(raw: Mapping[str, Any], source: str, case: Mapping[str, Any]) -> list[int]:
    """``[seeds] count, key, per_case``: seed i is drawn from SeedSequence(key, spawn_key=(i, ...))."""
    count, key, per_case = raw.get("count"), raw.get("key", 0), raw.get("per_case", False)
    unknown = sorted(set(raw) - {"count", "key", "per_case"})
    if unknown:
        raise ScenarioError(f"{source}: seeds.{unknown[0]}: unknown field; allowed: count, key, per_case")
    if isinstance(count, bool) or not isinstance(count, int) or not 1 <= count <= MAX_RUNS:
        raise ScenarioError(f"{source}: seeds.count = {count}: expected an integer in 1..{MAX_RUNS}")
    if isinstance(key, bool) or not isinstance(key, int) or not 0 <= key <= MAX_SEED:
        raise ScenarioError(f"{source}: seeds.key = {key}: expected an integer in 0..{MAX_SEED}")
    if not isinstance(per_case, bool):
        raise ScenarioError(f"{source}: seeds.per_case = {per_case}: expected true or false")
    tag = (int(hashlib.sha256(canonical(dict(case)).encode()).hexdigest()[:8], 16),) if per_case else ()
    return [
        int(np.random.SeedSequence(key, spawn_key=(i, *tag)).generate_state(1, np.uint64)[0])
        for i in range(count)
    ]


def _seeds(raw: Any, source: str) -> list[int] | dict[str, Any]:
    if isinstance(raw, str):
        try:
            return parse_seeds(raw)
        except ValueError as exc:
            raise ScenarioError(f"{source}: seeds = {exc}") from None
    if isinstance(raw, list) and raw:
        ok = all(isinstance(s, int) and not isinstance(s, bool) and 0 <= s <= MAX_SEED for s in raw)
        if ok and len(set(raw)) == len(raw) and len(raw) <= MAX_RUNS:
            return [int(s) for s in raw]
    if isinstance(raw, dict):
        return raw
    raise ScenarioError(
        f'{source}: seeds = {raw!r}: expected "0-9", a list of distinct integers in 0..{MAX_SEED}, '
        "or a table {count = N, key = K}"
    )


def sweep_spec(
    scenario: str | FsPath,
    cases: Sequence[Mapping[str, Any]],
    seeds: Sequence[int] | Mapping[str, Any],
    *,
    base: Mapping[str, Any] | None = None,
    plots: bool = False,
    source: str = "<sweep>",
    max_runs: int = DEFAULT_MAX_RUNS,
) -> SweepSpec:
    """Resolve and validate a sweep: every case is loaded (so a bad value fails before the first run).

    ``seeds`` is a list, or ``{"count": N, "key": K, "per_case": false}`` for seeds drawn from
    ``SeedSequence(K)`` keyed by the replicate's index (and the case, with ``per_case``): the same
    replicate gets the same seed in every case unless ``per_case`` is true. More than ``max_runs`` runs
    (at most :data:`MAX_RUNS`) are refused.
    """
    base = dict(base or {})
    ref = str(scenario)
    text: str | None = None
    scen_source, name = "", ""
    if ref in builtin_names():
        first = load_scenario(ref, overrides=base)
    else:
        path = FsPath(ref)
        text = read_text_file(path)
        scen_source, name = str(path), path.stem
        first = parse_scenario(text, source=scen_source, default_name=name, overrides=base)
    if not cases:
        cases = [{}]
    for i, case in enumerate(cases):
        clash = sorted(set(case) & set(base))
        if clash:
            raise ScenarioError(f"{source}: cases[{i}]: {clash[0]} is also in [set]; give it in one place")
    if len({canonical(dict(c)) for c in cases}) != len(cases):
        raise ScenarioError(f"{source}: the same case is given twice; every case must differ")
    tasks: list[RunTask] = []
    keys: list[str] = []
    folders: list[str] = []
    seeds_doc: dict[str, Any] | None = None
    shared: list[int] | None = None
    if isinstance(seeds, Mapping):
        seeds_doc = dict(seeds)
        first_seeds = _derived_seeds(seeds, source, {})  # validates the table
        shared = None if seeds.get("per_case", False) else first_seeds
        total = len(cases) * len(first_seeds)
    else:
        shared = list(seeds)
        total = len(cases) * len(shared)
    limit = min(max_runs, MAX_RUNS)
    if total > limit:
        raise ScenarioError(
            f"{source}: {total} runs ({_count(len(cases), 'case')} x {_count(total // len(cases), 'seed')}); "
            f"{_allowed(limit)}"
        )
    seen: set[str] = set()
    for index, case in enumerate(cases):
        overrides = {**base, **case}
        if text is None:
            sc = load_scenario(ref, overrides=overrides)
        else:
            sc = parse_scenario(text, source=scen_source, default_name=name, overrides=overrides)
        case_seeds = shared if shared is not None else _derived_seeds(seeds_doc or {}, source, case)
        for seed in case_seeds:
            key = run_key(sc, seed)
            if key in seen:
                raise ScenarioError(f"{source}: two runs are the same ({dict(case)}, seed {seed})")
            seen.add(key)
            tasks.append(RunTask(len(tasks), ref, overrides, seed, text, scen_source, name, index))
            keys.append(key)
            folders.append(f"{RUNS}/{default_folder(sc, seed).name}")
    return SweepSpec(
        scenario=ref,
        base=base,
        cases=[dict(c) for c in cases],
        seeds=shared if shared is not None else [],
        plots=plots,
        source=source,
        text=text,
        scenario_source=scen_source,
        scenario_name=first.name,
        seeds_doc=seeds_doc,
        tasks=tuple(tasks),
        keys=tuple(keys),
        folders=tuple(folders),
        sha256=first.source_sha256,
    )


def load_sweep(path: FsPath) -> SweepSpec:
    """Read a sweep file: ``scenario``, ``seeds``, ``plots``, ``[set]``, ``[grid]``, ``[[cases]]``.

    A ``scenario`` that is not a built-in name is a file path relative to the sweep file.
    """
    import tomllib

    text = read_text_file(path)
    src = str(path)
    try:
        data = tomllib.loads(text.removeprefix("\ufeff"))
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{src}: invalid TOML: {exc}") from None
    except RecursionError:
        raise ScenarioError(f"{src}: invalid TOML: nested too deeply") from None
    allowed = ("scenario", "seeds", "plots", "set", "grid", "cases", "max_runs")
    unknown = [k for k in data if k not in allowed]
    if unknown:
        raise ScenarioError(f"{src}: {unknown[0]}: unknown field; allowed: {', '.join(allowed)}")
    scenario = data.get("scenario")
    if not isinstance(scenario, str) or not scenario:
        raise ScenarioError(f"{src}: scenario = {scenario!r}: expected a built-in name or a .toml path")
    if scenario not in builtin_names():
        if not scenario.lower().endswith(".toml"):
            raise ScenarioError(
                f"{src}: scenario = {scenario!r}: not a built-in scenario and not a .toml file; "
                f"built-in: {', '.join(builtin_names())}"
            )
        scenario = str(path.parent / scenario)
    plots = data.get("plots", False)
    if not isinstance(plots, bool):
        raise ScenarioError(f"{src}: plots = {plots!r}: expected true or false")
    base = data.get("set", {})
    if not isinstance(base, dict):
        raise ScenarioError(f"{src}: set: expected a table of FIELD = VALUE")
    grid_raw = data.get("grid", {})
    if not isinstance(grid_raw, dict):
        raise ScenarioError(f"{src}: grid: expected a table of FIELD = [V1, V2, ...]")
    grid = _flatten(grid_raw, "", True) if grid_raw else {}
    for key, values in grid.items():
        if not isinstance(values, list) or not values:
            raise ScenarioError(f"{src}: grid.{key} = {values!r}: expected a non-empty list of values")
    cases_raw = data.get("cases", [])
    if not isinstance(cases_raw, list) or not all(isinstance(c, dict) for c in cases_raw):
        raise ScenarioError(f"{src}: cases: expected an array of tables ([[cases]])")
    max_runs = data.get("max_runs", DEFAULT_MAX_RUNS)
    if isinstance(max_runs, bool) or not isinstance(max_runs, int) or not 1 <= max_runs <= MAX_RUNS:
        raise ScenarioError(f"{src}: max_runs = {max_runs!r}: expected an integer in 1..{MAX_RUNS}")
    _check_count(src, grid, len(cases_raw), data.get("seeds"), max_runs)  # before anything is expanded
    listed = [_flatten(c, "", False) for c in cases_raw] or [{}]
    points = [dict(zip(grid, combo, strict=True)) for combo in itertools.product(*grid.values())]
    for c in listed:
        both = sorted(set(c) & set(grid))
        if both:
            raise ScenarioError(f"{src}: {both[0]}: in [grid] and in [[cases]]; give it in one place")
    cases = [{**c, **p} for c in listed for p in points]
    if "seeds" not in data:
        raise ScenarioError(f'{src}: seeds = (missing): give seeds, e.g. seeds = "0-9" or {{count = 10}}')
    seeds = _seeds(data["seeds"], src)
    spec = sweep_spec(
        scenario, cases, seeds, base=_flatten(base, "", False), plots=plots, source=src, max_runs=max_runs
    )
    return dataclasses.replace(spec, sweep_text=text)


def _count(n: int, what: str) -> str:
    return f"{n} {what}{'s' * (n != 1)}"


def _allowed(limit: int) -> str:
    if limit < MAX_RUNS:
        return f"at most {limit} allowed (max_runs = N in the sweep file allows up to {MAX_RUNS})"
    return f"at most {MAX_RUNS} allowed in one sweep"


def _seed_count(raw: Any) -> int | None:
    """How many seeds ``seeds`` gives, without making them; None when it is malformed (reported later)."""
    if isinstance(raw, list):
        return len(raw)
    if isinstance(raw, dict):
        count = raw.get("count")
        return count if isinstance(count, int) and not isinstance(count, bool) and count >= 1 else None
    if not isinstance(raw, str):
        return None
    total = 0
    for part in raw.split(","):
        lo, sep, hi = part.strip().partition("-")
        if not (lo.isascii() and lo.isdigit()) or (sep and not (hi.isascii() and hi.isdigit())):
            return None
        if len(lo) > 30 or len(hi) > 30:
            return None
        total += max(0, int(hi) - int(lo) + 1) if sep else 1
    return total


def _check_count(src: str, grid: Mapping[str, Any], n_cases: int, seeds: Any, max_runs: int) -> None:
    """ScenarioError when the sweep asks for more than ``max_runs`` runs: counted, never expanded."""
    n_seeds = _seed_count(seeds)
    if n_seeds is None:
        return
    sizes = [len(v) for v in grid.values()]
    total = math.prod(sizes) * max(1, n_cases) * n_seeds
    if total <= max_runs:
        return
    parts = []
    if sizes:
        parts.append(f"grid {' x '.join(map(str, sizes))} ({_count(len(sizes), 'field')})")
    if n_cases:
        parts.append(_count(n_cases, "case"))
    parts.append(_count(n_seeds, "seed"))
    raise ScenarioError(f"{src}: {total} runs ({' x '.join(parts)}); {_allowed(max_runs)}")


# --- executors ---------------------------------------------------------------------------------------


def _local(
    tasks: Sequence[RunTask], jobs: int
) -> Iterator[tuple[RunTask, tuple[Trajectory, dict[str, Any]]]]:
    if jobs <= 1 or len(tasks) <= 1:
        for task in tasks:
            yield task, run_task(task)
        return
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait

    context = multiprocessing.get_context("forkserver" if os.name == "posix" else "spawn")
    if os.name == "posix":  # workers fork from a server that imported the package once
        context.set_forkserver_preload([__name__])
    with ProcessPoolExecutor(max_workers=min(jobs, len(tasks)), mp_context=context) as pool:
        pending: dict[Future[tuple[Trajectory, dict[str, Any]]], RunTask] = {}
        queue = iter(tasks)
        for task in itertools.islice(queue, 2 * jobs):  # a bounded queue: results are written as they come
            pending[pool.submit(run_task, task)] = task
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                task = pending.pop(future)
                yield task, future.result()
                for nxt in itertools.islice(queue, 1):
                    pending[pool.submit(run_task, nxt)] = nxt


def _dask(
    tasks: Sequence[RunTask], jobs: int, scheduler: str | None
) -> Iterator[tuple[RunTask, tuple[Trajectory, dict[str, Any]]]]:
    import importlib

    try:
        dist: Any = importlib.import_module("distributed")
    except ImportError:
        raise ScenarioError(
            "--executor dask: needs dask.distributed: pip install 'formationlab[dask]'"
        ) from None
    import logging

    if not tasks:  # everything finished already: no cluster to start
        return
    cluster = None
    if scheduler is None:
        cluster = dist.LocalCluster(
            n_workers=max(1, min(jobs, len(tasks))),  # never more workers than runs
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
            silence_logs=logging.ERROR,
        )
        client = dist.Client(cluster)
    else:
        try:
            client = dist.Client(scheduler, timeout="10s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise ScenarioError(
                f"--scheduler = {scheduler}: cannot reach the Dask scheduler ({exc})"
            ) from None
    try:
        futures = {
            client.submit(run_task, t, key=f"formationlab-run-{t.index}-{os.getpid()}", pure=False): t
            for t in tasks
        }
        for future in dist.as_completed(futures):
            yield futures[future], future.result()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def execute(
    tasks: Sequence[RunTask], *, jobs: int = 1, executor: str = "local", scheduler: str | None = None
) -> Iterator[tuple[RunTask, tuple[Trajectory, dict[str, Any]]]]:
    """Run the tasks, yielding ``(task, (result, summary))`` as each finishes (in any order)."""
    if executor == "dask":
        return _dask(tasks, jobs, scheduler)
    if scheduler is not None:
        raise ScenarioError(f"--scheduler = {scheduler}: only with --executor dask")
    return _local(tasks, jobs)


# --- the sweep folder --------------------------------------------------------------------------------


def _cell(value: Any) -> Any:
    return value if isinstance(value, str | int | float | bool) or value is None else canonical(value)


def row_of(
    task: RunTask, key: str, folder: str, case: Mapping[str, Any], summary: Mapping[str, Any]
) -> dict[str, Any]:
    """One row of the table: the run, its case's fields, seed, scalar metrics and claim verdicts."""
    row: dict[str, Any] = {"run": task.index, "run_key": key, "folder": folder}
    row.update({f: _cell(v) for f, v in case.items()})
    row["seed"] = task.seed
    for k, v in summary.items():
        if k in _NOT_METRICS or k in row:
            continue
        if isinstance(v, bool | int | float) or v is None:
            row[k] = v
    claims = summary.get("claims", [])
    row["claims_passed"] = sum(bool(c["passed"]) for c in claims)
    row["claims_total"] = len(claims)
    for c in claims:
        row[f"claim:{c['id']}"] = "pass" if c["passed"] else "fail"
    return row


@dataclass
class SweepOutcome:
    """What a sweep did: ``rows`` (all of them, in spec order), how many ran now and were skipped."""

    rows: list[dict[str, Any]]
    ran: int
    skipped: int
    written: list[FsPath]


def _prepare(out_dir: FsPath, record: dict[str, Any], spec_text: str | None, force: bool) -> None:
    path = out_dir / SPEC_FILE
    if path.is_file():
        try:
            held = json.loads(read_text_file(path, 64 << 20)).get("fingerprint")
        except (ValueError, AttributeError):
            held = None
        if held != record["fingerprint"]:
            if not force:
                raise ScenarioError(
                    f"--out = {out_dir}: holds another sweep (fingerprint {held}, this one "
                    f"{record['fingerprint']}); give --force to start it over, or another --out"
                )
            for name in (ROWS, RUNS):
                shutil.rmtree(out_dir / name, ignore_errors=True)
            for name in (TABLE_CSV, TABLE_PARQUET, SPEC_FILE, "sweep.toml"):
                (out_dir / name).unlink(missing_ok=True)
    elif out_dir.is_dir() and any(out_dir.iterdir()):
        raise ScenarioError(f"--out = {out_dir}: exists and is not a sweep folder (no {SPEC_FILE})")
    (out_dir / ROWS).mkdir(parents=True, exist_ok=True)
    if not path.is_file():
        write_json(path, record)
        if spec_text is not None:
            saved = spec_text
            atomic_write(out_dir / "sweep.toml", lambda tmp: _write_text(tmp, saved))


def _row_problem(row: Any) -> str | None:
    """What is wrong with a row read back from ``rows/KEY.json`` (None: nothing)."""
    if not isinstance(row, dict):
        return f"{_short(row)}: expected a JSON object (one row of the table)"
    if not isinstance(row.get("folder"), str):
        return f"folder = {_short(row.get('folder'))}: expected the run folder's path (text)"
    for k, v in row.items():
        if not (isinstance(v, str | int | float | bool) or v is None):
            return f"{k} = {_short(v)}: expected a number, text, true/false or null"
    for k in ("claims_passed", "claims_total"):
        v = row.get(k, 0)
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            return f"{k} = {_short(v)}: expected an integer >= 0"
    return None


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _finished(out_dir: FsPath, keys: Sequence[str], *, strict: bool = False) -> dict[str, dict[str, Any]]:
    """The rows of the finished runs among ``keys``, by key.

    A row that cannot be read, or is not a row, is a run to redo; with ``strict`` (reading a sweep
    folder to show it) it is a RunFileError naming the file instead.
    """
    rows: dict[str, dict[str, Any]] = {}
    wanted = set(keys)
    for entry in (out_dir / ROWS).glob("*.json"):
        if entry.stem not in wanted:
            continue
        try:
            row = json.loads(entry.read_text(encoding="utf-8"))
        except (OSError, ValueError, RecursionError) as exc:
            if strict:
                raise RunFileError(f"{entry}: not a row written by 'formationlab sweep' ({exc})") from None
            continue  # redone
        problem = _row_problem(row)
        if problem is not None:
            if strict:
                raise RunFileError(f"{entry}: {problem}")
            continue  # redone
        if (out_dir / str(row["folder"]) / "summary.json").is_file():
            rows[entry.stem] = row
    return rows


def _check_record(path: FsPath, record: Any) -> dict[str, Any]:
    """``sweep.json`` as read back: RunFileError naming the file and field unless it is one."""
    if not isinstance(record, dict):
        raise RunFileError(
            f"{path}: {_short(record)}: expected a JSON object written by 'formationlab sweep'"
        )
    runs = record.get("runs")
    if not isinstance(runs, list):
        raise RunFileError(f"{path}: runs = {_short(runs)}: expected a list of runs (run_key, folder, seed)")
    for i, run in enumerate(runs):
        if not isinstance(run, dict):
            raise RunFileError(f"{path}: runs[{i}] = {_short(run)}: expected a run (run_key, folder, seed)")
        for k in ("run_key", "folder"):
            if not isinstance(run.get(k), str):
                raise RunFileError(f"{path}: runs[{i}].{k} = {_short(run.get(k))}: expected text")
    varied = record.get("varied", [])
    if not isinstance(varied, list) or not all(isinstance(v, str) for v in varied):
        raise RunFileError(f"{path}: varied = {_short(varied)}: expected a list of field names")
    spec = record.get("spec", {})
    if not isinstance(spec, dict) or not isinstance(spec.get("scenario", ""), str):
        raise RunFileError(f"{path}: spec = {_short(spec)}: expected an object with the scenario (text)")
    return record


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


def _write_text(path: FsPath, text: str) -> None:
    path.write_text(text, encoding="utf-8")


def _columns(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    return list(dict.fromkeys(k for r in rows for k in r))


def table_csv(rows: Sequence[Mapping[str, Any]]) -> str:
    """The table as CSV text; floats are written exactly (``repr``), absent values as empty cells."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=_columns(rows), lineterminator="\n")
    writer.writeheader()
    for r in rows:
        writer.writerow({k: ("" if v is None else v) for k, v in r.items()})
    return buf.getvalue()


def write_table(out_dir: FsPath, rows: Sequence[Mapping[str, Any]]) -> list[FsPath]:
    """Write ``results.csv`` and, when pyarrow can be imported, ``results.parquet`` (atomically)."""
    text = table_csv(rows)
    atomic_write(out_dir / TABLE_CSV, lambda tmp: _write_text(tmp, text))
    written = [out_dir / TABLE_CSV]
    try:
        import pyarrow as pa  # type: ignore[import-not-found, unused-ignore]
        import pyarrow.parquet as pq  # type: ignore[import-not-found, unused-ignore]
    except ImportError:
        return written
    cols = _columns(rows)
    table = pa.table(
        {c: [_cell(r.get(c)) if isinstance(r.get(c), str) else r.get(c) for r in rows] for c in cols}
    )
    atomic_write(out_dir / TABLE_PARQUET, lambda tmp: pq.write_table(table, tmp))
    written.append(out_dir / TABLE_PARQUET)
    return written


def read_sweep(out_dir: FsPath) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """``(sweep.json, rows of the finished runs in spec order)`` of a sweep folder.

    Raises
    ------
    ScenarioError
        When ``sweep.json`` cannot be read (missing, too large, not UTF-8).
    RunFileError
        When ``sweep.json`` or a row is not what ``formationlab sweep`` writes (one line naming the file).
    """
    path = out_dir / SPEC_FILE
    try:
        loaded = json.loads(read_text_file(path, 64 << 20))
    except (json.JSONDecodeError, RecursionError) as exc:
        raise RunFileError(f"{path}: not valid JSON ({exc})") from None
    record = _check_record(path, loaded)
    keys = [r["run_key"] for r in record["runs"]]
    done = _finished(out_dir, keys, strict=True)
    return record, [done[k] for k in keys if k in done]


# --- the table at 80 columns -------------------------------------------------------------------------

#: (column, header) shown by ``formationlab show SWEEP_DIR`` for each controller, most useful first.
SHOWN = {
    "leader-follower": (
        ("settle_time", "settle s"),
        ("iae", "IAE"),
        ("final_max_error", "final m"),
        ("max_error_after_settle", "max err m"),
        ("zero_dynamics_violations", "(2.18)"),
        ("tuning_fallbacks", "fallback"),
    ),
    "swarm": (
        ("establishment_time", "estab s"),
        ("lower_bound_time", "bound s"),
        ("mean_error_last_30s", "err30 m"),
        ("min_separation", "min sep"),
        ("overlaps", "overlap"),
        ("deadlocks", "deadlock"),
    ),
}


def _fmt(v: Any) -> str:
    if v is None or v == "":
        return "-"
    if isinstance(v, float):
        return f"{v:.4g}" if math.isfinite(v) else str(v)
    return str(v)


def format_sweep(record: Mapping[str, Any], rows: Sequence[Mapping[str, Any]], width: int = 80) -> list[str]:
    """The rows as text lines no wider than ``width``: one block per case, its runs, then medians."""
    varied = list(record.get("varied", []))
    total = len(record.get("runs", []))
    spec = record.get("spec", {})
    lines = [f"sweep of {spec.get('scenario', '?')}: {len(rows)}/{total} runs finished"[:width]]
    kind = "swarm" if any("establishment_time" in r for r in rows) else "leader-follower"
    shown = [(c, h) for c, h in SHOWN[kind] if any(c in r for r in rows)]
    cols = [("seed", "seed"), *shown, ("claims", "claims")]

    def cell(r: Mapping[str, Any], c: str) -> str:
        if c == "claims":
            return f"{r.get('claims_passed', 0)}/{r.get('claims_total', 0)}"
        return _fmt(r.get(c))

    groups: dict[str, list[Mapping[str, Any]]] = {}
    for r in rows:
        label = ", ".join(f"{f}={_fmt(r.get(f))}" for f in varied) or "as given"
        groups.setdefault(label, []).append(r)
    cells = {lab: [[cell(r, c) for c, _ in cols] for r in g] for lab, g in groups.items()}
    medians: dict[str, list[str]] = {}
    for lab, g in groups.items():
        med = ["median"]
        for c, _ in shown:
            vals = [
                float(r[c]) for r in g if isinstance(r.get(c), int | float) and math.isfinite(float(r[c]))
            ]
            med.append(_fmt(float(np.median(vals))) if vals else "-")
        passed = sum(int(r.get("claims_passed", 0)) for r in g)
        med.append(f"{passed}/{sum(int(r.get('claims_total', 0)) for r in g)}")
        medians[lab] = med
    every = [row for rows_ in cells.values() for row in rows_] + list(medians.values())
    widths = [max([len(h), *(len(r[i]) for r in every)]) for i, (_, h) in enumerate(cols)]
    keep = list(range(len(cols)))  # drop metrics from the right until the line fits; seed, claims stay
    while len(keep) > 2 and sum(widths[i] for i in keep) + 2 * (len(keep) - 1) > width:
        keep.pop(-2)
    if len(keep) < len(cols):
        lines.append(f"({len(cols) - len(keep)} more column(s) in {TABLE_CSV})"[:width])

    def line(values: Sequence[str]) -> str:
        return "  ".join(values[i].rjust(widths[i]) for i in keep)[:width]

    for lab, block in cells.items():
        lines += ["", lab[:width], line([h for _, h in cols]), line(["-" * w for w in widths])]
        lines += [line(r) for r in block]
        if len(block) > 1:
            lines.append(line(medians[lab]))
    return lines
