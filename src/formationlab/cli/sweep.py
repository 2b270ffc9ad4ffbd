"""``formationlab sweep``, and ``show`` of a sweep folder: parse, call the sweep library, print."""

from __future__ import annotations

import argparse
import json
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
    from formationlab.experiments.sweep import format_sweep, load_sweep, run_sweep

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
    from formationlab.experiments.sweep import format_sweep, read_sweep

    with _user_input():  # a tampered sweep.json or row: one line naming the file
        record, rows = read_sweep(run_dir)
    if as_json:
        print(json.dumps({"sweep": record, "rows": rows}, indent=2, default=str))
        return True
    for line in format_sweep(record, rows, width=min(out.width, 120)):
        out.print(line, markup=False, highlight=False, overflow="ignore", crop=False)
    return True
