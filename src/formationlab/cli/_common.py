"""What the command modules share: input errors, argument types, tables and the progress bar."""

from __future__ import annotations

import argparse
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any, NoReturn

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table

from formationlab.results.summary import claim_rows, formation_rows, live_rows, summary_rows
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
