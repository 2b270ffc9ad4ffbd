"""Command-line interface: a thin layer that parses, looks up, calls, writes and prints.

Exit codes: 0 success; 1 with ``run --check`` when a claim fails; 2 bad input (one line, no traceback).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path as FsPath
from typing import Any, NoReturn

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table

from formationlab import __version__
from formationlab.results import PLOT_FILES, SUMMARY_FILE, Result, load_result, save_result
from formationlab.scenarios import ScenarioError, builtin_names, builtin_text, load_scenario
from formationlab.simulate import Progress as SimProgress
from formationlab.simulate import check_run_size

DEFAULT_SCENARIO = "fig5.1a"


class InputError(Exception):
    """Bad input from the user: printed as one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        raise InputError(f"{self.prog}: {message}")


def _nonneg_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--seed = {text!r}: expected an integer >= 0") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"--seed = {value}: expected an integer >= 0")
    return value


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--t-final = {text!r}: expected a number > 0 (seconds)") from None
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"--t-final = {text}: expected a finite number > 0 (seconds)")
    return value


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for the docs and tests)."""
    parser = _Parser(prog="formationlab", description="Formation control of groups of mobile robots.")
    parser.add_argument("--version", action="version", version=f"formationlab {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    sub.add_parser("list", help="list the built-in scenarios")

    run = sub.add_parser("run", help="run a scenario, write results and plots, check its claims")
    run.add_argument("scenario", nargs="?", default=DEFAULT_SCENARIO, help="built-in name or FILE.toml")
    run.add_argument(
        "--seed", type=_nonneg_int, help="seed for the random initial poses (default: the file's)"
    )
    run.add_argument("--out", type=FsPath, help="output folder (default: runs/NAME-sSEED)")
    run.add_argument("--t-final", type=_positive_float, help="override the duration [s]")
    run.add_argument("--no-plots", action="store_true", help="write result.npz and summary.json only")
    run.add_argument("--check", action="store_true", help="exit with code 1 if a claim fails")

    export = sub.add_parser("export", help="print a built-in scenario's TOML, to start one's own")
    export.add_argument("name")

    show = sub.add_parser("show", help="print a run's summary and claims")
    show.add_argument("run_dir", type=FsPath)

    plot = sub.add_parser("plot", help="(re)draw a run's plots")
    plot.add_argument("run_dir", type=FsPath)
    return parser


def _claims_table(claims: list[dict[str, Any]]) -> Table:
    table = Table(title="claims")
    for col in ("id", "claim", "value", "check", "result"):
        table.add_column(col)
    for c in claims:
        value = "n/a" if c["value"] is None else f"{c['value']:.4g}"
        table.add_row(
            c["id"],
            c["text"],
            value,
            f"{c.get('compare', '<')} {c['threshold']:g}",
            "[green]pass[/green]" if c["passed"] else "[red]FAIL[/red]",
        )
    return table


_SUMMARY_KEYS = (
    "scenario",
    "seed",
    "n_robots",
    "dt",
    "t_final",
    "settle_time",
    "max_error_after_settle",
    "rms_error_after_settle",
    "min_separation",
    "zero_dynamics_violations",
    "saturated_fraction",
)


def _summary_table(summary: dict[str, Any]) -> Table:
    table = Table(title="summary", show_header=False)
    table.add_column("field")
    table.add_column("value")
    for key in _SUMMARY_KEYS:
        v = summary.get(key)
        missing = "never" if key == "settle_time" else "n/a"
        table.add_row(key, f"{v:.4g}" if isinstance(v, float) else (missing if v is None else str(v)))
    return table


def _formation_table(summary: dict[str, Any]) -> Table | None:
    """Tree, offsets and slots (spec 4.1) of each robot, when the summary has them."""
    parents, slots = summary.get("parent"), summary.get("slots")
    if not isinstance(parents, list) or not isinstance(slots, list):
        return None
    offsets = summary.get("offsets") or [None] * len(parents)
    table = Table(title="formation: slots (H - L, K - R) in the leader's frame")
    for col in ("robot", "parent", "H", "K", "L", "R", "slot lon [m]", "slot lat [m]"):
        table.add_column(col, justify="right")
    for j, (par, off, slot) in enumerate(zip(parents, offsets, slots, strict=False)):
        cells = ["-"] * 4 if off is None else [f"{x:g}" for x in off]
        table.add_row(str(j), "-" if par < 0 else str(par), *cells, f"{slot[0]:g}", f"{slot[1]:g}")
    return table


class _ProgressBar:
    """Callback that shows a progress bar once a run has taken more than about a second."""

    def __init__(self, console: Console, label: str) -> None:
        self.console = console
        self.label = label
        self.start = time.monotonic()
        self.bar: Progress | None = None
        self.task: Any = None

    def __call__(self, p: SimProgress) -> None:
        if self.bar is None:
            if time.monotonic() - self.start < 1.0 or p.k >= p.n_steps:
                return
            self.bar = Progress(
                TextColumn(self.label),
                BarColumn(),
                TextColumn("t = {task.fields[t]:.1f} s"),
                TimeRemainingColumn(),
                console=self.console,
                transient=True,
            )
            self.bar.start()
            self.task = self.bar.add_task(self.label, total=p.n_steps, t=p.t)
        self.bar.update(self.task, completed=p.k, t=p.t)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.stop()


def _cmd_list(out: Console) -> int:
    table = Table(title="built-in scenarios")
    for col in ("name", "figure", "description"):
        table.add_column(col)
    for name in builtin_names():
        s = load_scenario(name)
        table.add_row(name, s.figure, s.description)
    out.print(table)
    return 0


def _cmd_run(args: argparse.Namespace, out: Console, err: Console) -> int:
    from formationlab.runner import run_scenario

    scenario = load_scenario(args.scenario)
    seed = scenario.seed if args.seed is None else args.seed
    out_dir: FsPath = args.out or FsPath("runs") / f"{scenario.name}-s{seed}"
    for folder in (out_dir, *out_dir.parents):
        if folder.exists() and not folder.is_dir():
            raise InputError(f"--out = {out_dir}: {folder} exists and is not a folder")
    if args.t_final is not None and args.t_final < scenario.dt:
        raise InputError(f"--t-final = {args.t_final:g}: must be >= the scenario's dt = {scenario.dt:g}")
    if args.t_final is not None:
        try:
            check_run_size(scenario.formation.n_robots, args.t_final, scenario.dt)
        except ValueError as exc:
            raise InputError(f"--t-final = {args.t_final:g}: {exc}") from None
    bar = _ProgressBar(err, scenario.name)
    try:
        result, summary = run_scenario(scenario, rng=seed, t_final=args.t_final, callback=bar)
    finally:
        bar.close()
    written = _write_run(result, summary, out_dir, plots=not args.no_plots)
    out.print(_summary_table(summary))
    formation = _formation_table(summary)
    if formation is not None:
        out.print(formation)
    if summary["claims"]:
        out.print(_claims_table(summary["claims"]))
    out.print(f"wrote {', '.join(str(p) for p in written)}")
    failed = [c["id"] for c in summary["claims"] if not c["passed"]]
    return 1 if args.check and failed else 0


def _write_run(result: Result, summary: dict[str, Any], out_dir: FsPath, *, plots: bool) -> list[FsPath]:
    """Write every output file into a staging folder first, then move them into ``out_dir``.

    A failure while writing (a full disk, a plot that cannot be drawn) leaves ``out_dir`` as it was. A run
    without plots removes the plots of an earlier run in the same folder, which would no longer match.
    """
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    stage = FsPath(tempfile.mkdtemp(prefix=f".{out_dir.name}-", dir=out_dir.parent))
    try:
        names = [p.name for p in save_result(result, summary, stage)]
        if plots:
            from formationlab.plotting import save_plots

            names += [p.name for p in save_plots(result, stage)]
        out_dir.mkdir(exist_ok=True)
        for name in names:
            os.replace(stage / name, out_dir / name)
        if not plots:
            for name in PLOT_FILES:
                (out_dir / name).unlink(missing_ok=True)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return [out_dir / name for name in names]


def _read_summary(run_dir: FsPath) -> dict[str, Any]:
    path = run_dir / SUMMARY_FILE
    if not path.is_file():
        raise InputError(f"{path}: no such file (expected a run folder written by 'formationlab run')")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: not valid JSON: {exc}") from None
    if not isinstance(data, dict):
        raise InputError(f"{path}: expected a JSON object")
    return data


def _cmd_show(args: argparse.Namespace, out: Console) -> int:
    summary = _read_summary(args.run_dir)
    try:
        tables = [_summary_table(summary), _formation_table(summary)]
        if summary.get("claims"):
            tables.append(_claims_table(summary["claims"]))
    except (TypeError, KeyError, ValueError, IndexError) as exc:
        path = args.run_dir / SUMMARY_FILE
        raise InputError(
            f"{path}: not a summary written by 'formationlab run' ({type(exc).__name__}: {exc})"
        ) from None
    for table in tables:
        if table is not None:
            out.print(table)
    return 0


def _cmd_plot(args: argparse.Namespace, out: Console) -> int:
    from formationlab.plotting import save_plots

    try:
        result = load_result(args.run_dir)
    except (FileNotFoundError, ValueError) as exc:
        raise InputError(str(exc)) from None
    written = save_plots(result, args.run_dir)
    out.print(f"wrote {', '.join(str(p) for p in written)}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``formationlab`` command; returns the exit code."""
    out = Console()
    err = Console(stderr=True)
    try:
        args = build_parser().parse_args(argv)
        if args.command == "list":
            return _cmd_list(out)
        if args.command == "run":
            return _cmd_run(args, out, err)
        if args.command == "export":
            sys.stdout.write(builtin_text(args.name))
            return 0
        if args.command == "show":
            return _cmd_show(args, out)
        return _cmd_plot(args, out)
    except (InputError, ScenarioError) as exc:
        print(f"formationlab: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a folder that cannot be created, a file that cannot be read or written
        print(f"formationlab: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("formationlab: interrupted", file=sys.stderr)
        return 130


def entry() -> None:
    """Console-script wrapper: exit with :func:`main`'s code."""
    raise SystemExit(main())
