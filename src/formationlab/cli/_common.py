"""What the command modules share: input errors, argument types, tables and the progress bar."""

from __future__ import annotations

import argparse
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path as FsPath
from typing import Any, NoReturn

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table

from formationlab.experiments.rundir import check_duration, check_folder, check_reuse
from formationlab.results.summary import claim_rows, formation_rows, live_rows, summary_rows
from formationlab.scenarios import ScenarioError
from formationlab.sim.loop import Progress as SimProgress


class InputError(Exception):
    """Bad input from the user: printed as one line, exit code 2."""


@contextmanager
def _user_input() -> Iterator[None]:
    """The library's ValueError about what the user gave (a flag, a file) becomes an InputError."""
    try:
        yield
    except ValueError as exc:
        raise InputError(str(exc)) from None


@contextmanager
def _named_input() -> Iterator[None]:
    """Only the package's named input error (ScenarioError) becomes exit 2; any other error is a bug."""
    try:
        yield
    except ScenarioError as exc:
        raise InputError(str(exc)) from None


def _folder(text: str) -> FsPath:
    """An ``--out`` folder: a non-empty name."""
    if not text.strip():
        raise argparse.ArgumentTypeError("expected a folder name, not an empty string")
    return FsPath(text)


def _run_folder(args: argparse.Namespace, scenario: Any, seed: int) -> FsPath:
    """``--out`` or the default folder of the run, checked: never another run's folder without --force."""
    from formationlab.experiments.provenance import default_folder, run_key

    out_dir: FsPath = default_folder(scenario, seed, args.t_final) if args.out is None else args.out
    check_folder(out_dir)
    if args.t_final is not None:
        check_duration(scenario, args.t_final)
    check_reuse(out_dir, run_key(scenario, seed, args.t_final), force=args.force)
    return out_dir


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        raise InputError(f"{self.prog}: {message}")


def _arg(parse: Any) -> Any:
    """An argparse type from a library parser that raises ValueError with the whole message."""

    def wrapped(text: str) -> Any:
        try:
            return parse(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    return wrapped


def _positive_int(flag: str, low: int = 1) -> Any:
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise ValueError(f"{flag} = {text!r}: expected an integer >= {low}") from None
        if value < low or value > 10_000_000:
            raise ValueError(f"{flag} = {text!r}: expected an integer in {low}..10000000")
        return value

    return parse


def _table(title: str, columns: Sequence[str], rows: Sequence[Sequence[str]], **kw: Any) -> Table:
    justify = kw.pop("justify", "left")
    table = Table(title=title, **kw)
    for col in columns:
        table.add_column(col, justify=justify)
    for row in rows:
        table.add_row(*row)
    return table


def _tables(summary: dict[str, Any]) -> list[Table]:
    """The summary, the formation (leader-follower runs) and the claims of a run, as tables."""
    tables = [_table("summary", ("field", "value"), summary_rows(summary), show_header=False)]
    rows = formation_rows(summary)
    if rows is not None:
        cols = ("robot", "parent", "H", "K", "L", "R", "slot lon [m]", "slot lat [m]")
        title = "formation: slots (H - L, K - R) in the leader's frame"
        tables.append(_table(title, cols, rows, justify="right"))
    live = live_rows(summary)
    if live is not None:
        tables.append(_table("live run: timing and link", ("field", "value"), live, show_header=False))
    if summary.get("claims"):
        tables.append(_table("claims", ("id", "claim", "value", "check", "result"), claim_rows(summary)))
    return tables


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
