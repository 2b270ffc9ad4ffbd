"""The sweep folder: ``sweep.json``, one row per finished run, the run folders and the table.

``sweep.json`` holds the resolved spec and its fingerprint, ``rows/KEY.json`` one row per finished run
(written after its run folder), ``runs/NAME-sSEED-HASH/`` the run folders (:mod:`.rundir`), and
``results.csv`` (and ``results.parquet`` when pyarrow is installed) the table, rebuilt from the rows in the
order of the spec. A row is written only for a run whose folder is complete, so a sweep killed at any moment
resumes without duplicates. What is read back is checked: a row that is not one is a run to redo (or,
shown, a RunFileError naming the file). A new column of the table comes from :func:`row_of`.
"""

from __future__ import annotations

import csv
import io
import json
import shutil
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path as FsPath
from typing import Any

from formationlab._errors import Param, naming
from formationlab.experiments.executors import RunTask
from formationlab.experiments.provenance import canonical
from formationlab.experiments.sweepspec import RUNS
from formationlab.results.io import RunFileError, atomic_write, write_json
from formationlab.scenarios import ScenarioError
from formationlab.scenarios._reader import read_text_file

__all__ = ["TABLE_CSV", "SweepOutcome", "read_sweep", "row_of", "table_csv", "write_table"]

SPEC_FILE = "sweep.json"
ROWS = "rows"
TABLE_CSV = "results.csv"
TABLE_PARQUET = "results.parquet"
#: Summary fields that describe rather than measure a run: not columns of the table.
_NOT_METRICS = ("scenario", "seed", "controller", "figure", "description", "scheme", "source", "tuning")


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
                raise naming(
                    ScenarioError,
                    Param("out_dir"),
                    f" = {out_dir}: holds another sweep (fingerprint {held}, this one "
                    f"{record['fingerprint']}); give ",
                    Param("force", True),
                    " to start it over, or another ",
                    Param("out_dir"),
                )
            for name in (ROWS, RUNS):
                shutil.rmtree(out_dir / name, ignore_errors=True)
            for name in (TABLE_CSV, TABLE_PARQUET, SPEC_FILE, "sweep.toml"):
                (out_dir / name).unlink(missing_ok=True)
    elif out_dir.is_dir() and any(out_dir.iterdir()):
        raise naming(
            ScenarioError,
            Param("out_dir"),
            f" = {out_dir}: exists and is not a sweep folder (no {SPEC_FILE})",
        )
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
