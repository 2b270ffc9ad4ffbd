"""``formationlab sweep``, and ``show`` of a sweep folder: parse, call the sweep library, print."""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path as FsPath
from typing import TYPE_CHECKING, Any

from formationlab.cli._common import _arg, _folder, _positive_int, _user_input

if TYPE_CHECKING:
    from rich.console import Console
    from rich.progress import ProgressColumn


def _add_sweep(sub: Any) -> None:
    swp = sub.add_parser("sweep", help="run a scenario over a grid of overrides and seeds (docs/sweeps.md)")
    swp.add_argument("spec", type=FsPath, help="the sweep file, SWEEP.toml")
    swp.add_argument(
        "--jobs", type=_arg(_positive_int("--jobs")), help="processes or Dask workers (default: all cores)"
    )
    swp.add_argument("--executor", choices=("local", "dask"), default="local", help="where the runs execute")
    swp.add_argument(
        "--scheduler", metavar="tcp://HOST:PORT", help="a running Dask scheduler (--executor dask)"
    )
    swp.add_argument("--out", type=_folder, help="sweep folder (default: runs/sweep-NAME, NAME of the file)")
    swp.add_argument("--force", action="store_true", help="start over a folder that holds another sweep")


def _cmd_sweep(args: argparse.Namespace, out: Console, err: Console) -> int:
    import os

    from rich.progress import BarColumn, Progress, TextColumn

    from formationlab.experiments.rundir import check_folder
    from formationlab.experiments.sweep import load_sweep, run_sweep

    spec = load_sweep(args.spec)
    out_dir: FsPath = args.out or FsPath("runs") / f"sweep-{args.spec.stem}"
    check_folder(out_dir)
    jobs = args.jobs or (len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count())
    bar = Progress(
        TextColumn(f"sweep {spec.scenario_name}"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total} runs"),
        _steady_eta(),
        console=err,
        transient=True,
        disable=not err.is_terminal,  # piped: no bar, and no blank line where it was
    )
    with bar:
        task = bar.add_task("runs", total=len(spec.tasks), start_done=0)

        def progress(done: int, total: int, skipped: int) -> None:
            bar.update(task, completed=done, total=total, start_done=skipped)

        outcome = run_sweep(
            spec,
            out_dir,
            jobs=jobs or 1,
            executor=args.executor,
            scheduler=args.scheduler,
            force=args.force,
            on_progress=progress,
        )
    record = json.loads((out_dir / "sweep.json").read_text(encoding="utf-8"))
    for line in format_sweep(record, outcome.rows):
        out.print(line, markup=False, highlight=False, overflow="ignore", crop=False)
    out.print(
        f"ran {outcome.ran}, skipped {outcome.skipped} finished; wrote {', '.join(map(str, outcome.written))}"
    )
    return 0


def _steady_eta() -> ProgressColumn:
    """A progress column: the time left from the mean time per run of this session.

    It moves smoothly, runs finishing in bursts. (A class made here: rich is imported when a sweep runs.)
    """
    from rich.progress import ProgressColumn
    from rich.text import Text

    class _SteadyEta(ProgressColumn):
        def render(self, task: Any) -> Text:
            done = task.completed - task.fields.get("start_done", 0)
            if task.total is None or done <= 0 or task.elapsed is None:
                return Text("eta -:--:--")
            left = task.elapsed / done * (task.total - task.completed)
            return Text(f"eta {int(left) // 3600}:{int(left) // 60 % 60:02d}:{int(left) % 60:02d}")

    return _SteadyEta()


def _show_sweep(run_dir: FsPath, out: Console, *, as_json: bool = False) -> bool:
    """Print a sweep folder's table, grouped by the varied fields; False when ``run_dir`` is not one.

    With ``as_json``: the sweep's record and rows as one JSON object instead.
    """
    if not (run_dir / "sweep.json").is_file():
        return False
    from formationlab.experiments.sweep import read_sweep

    with _user_input():  # a tampered sweep.json or row: one line naming the file
        record, rows = read_sweep(run_dir)
    if as_json:
        print(json.dumps({"sweep": record, "rows": rows}, indent=2, default=str))
        return True
    for line in format_sweep(record, rows, width=min(out.width, 120)):
        out.print(line, markup=False, highlight=False, overflow="ignore", crop=False)
    return True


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
    import numpy as np

    from formationlab.experiments.sweepdir import TABLE_CSV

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
