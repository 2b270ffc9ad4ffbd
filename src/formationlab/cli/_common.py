"""What the command modules share: input errors, argument types, tables and the progress bar."""

from __future__ import annotations

import argparse
import importlib
import math
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path as FsPath
from typing import TYPE_CHECKING, Any, NoReturn

# rich's tables and the library are imported where they are used: 'formationlab --version' and
# 'formationlab list' start without numpy, scipy or matplotlib
if TYPE_CHECKING:
    from rich.console import Console
    from rich.progress import Progress
    from rich.table import Table

    from formationlab.sim.loop import Progress as SimProgress


class InputError(Exception):
    """Bad input from the user: printed as one line, exit code 2."""


#: The flag that sets each library parameter a library error names (formationlab._errors.Param).
FLAGS = {
    "executor": "--executor",
    "scheduler": "--scheduler",
    "out_dir": "--out",
    "out": "--out",
    "path": "--out",
    "force": "--force",
    "t_final": "--t-final",
    "fmt": "--format",
    "format": "--format",
    "follow": "--follow",
    "zoom": "--zoom",
    "window": "--window",
    "dpi": "--dpi",
    "fps": "--fps",
    "speed": "--speed",
    "stale": "--stale",
    "pose_noise": "--pose-noise",
    "latency": "--latency",
    "link.names": "--robots",
    "initial": "--initial",
    "link": "--link",
    "port": "--port",
    "subtypes": "--subtypes",
    "place": "--place",
    "start_tolerance": "--start-tolerance",
    "truth": "--truth",
}


def flagged(exc: BaseException) -> str:
    """``exc``'s message as the command line says it: each parameter it names as the flag that sets it.

    ``out_dir`` reads ``--out``, ``executor="dask"`` reads ``--executor dask`` and ``force=True`` reads
    ``--force``; any other error's message is unchanged.
    """
    from formationlab._errors import Param, message_parts

    parts = message_parts(exc)
    if parts is None:
        return str(exc)
    out = []
    for part in parts:
        flag = FLAGS.get(part.name) if isinstance(part, Param) else None
        if not isinstance(part, Param) or flag is None:
            out.append(str(part))
        elif part.value is None or part.value is True:
            out.append(flag)
        else:
            out.append(f"{flag} {part.value}")
    return "".join(out)


@contextmanager
def _user_input() -> Iterator[None]:
    """The library's ValueError about what the user gave (a flag, a file) becomes an InputError."""
    try:
        yield
    except ValueError as exc:
        raise InputError(flagged(exc)) from None


@contextmanager
def _named_input() -> Iterator[None]:
    """Only the package's named input error (ScenarioError) becomes exit 2; any other error is a bug."""
    from formationlab.scenarios import ScenarioError

    try:
        yield
    except ScenarioError as exc:
        raise InputError(flagged(exc)) from None


def _folder(text: str) -> FsPath:
    """An ``--out`` folder: a non-empty name."""
    if not text.strip():
        raise argparse.ArgumentTypeError("expected a folder name, not an empty string")
    return FsPath(text)


def _run_folder(args: argparse.Namespace, scenario: Any, seed: int) -> FsPath:
    """``--out`` or the default folder of the run, checked: never another run's folder without --force."""
    from formationlab.experiments.provenance import default_folder, run_key
    from formationlab.experiments.rundir import check_duration, check_folder, check_reuse

    out_dir: FsPath = default_folder(scenario, seed, args.t_final) if args.out is None else args.out
    check_folder(out_dir)
    if args.t_final is not None:
        check_duration(scenario, args.t_final)
    check_reuse(out_dir, run_key(scenario, seed, args.t_final), force=args.force)
    return out_dir


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        # one line, "formationlab: error: run: argument --seed: ...": the command once, not twice
        command = self.prog.removeprefix("formationlab").strip()
        raise InputError(f"{command}: {message}" if command else message)


def _arg(parse: Any) -> Any:
    """An argparse type from a library parser that raises ValueError with the whole message."""

    def wrapped(text: str) -> Any:
        try:
            return parse(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(flagged(exc)) from None

    return wrapped


def _overrides(name: str, *args: Any) -> Any:
    """The parser ``name`` of :mod:`formationlab.experiments.overrides` (``name(*args)`` with ``args``).

    Imported on its first call: the parser of every command is built for every command line, and this
    module imports the scenario machinery, which an option's parser needs only when the option is given.
    """

    def parse(text: str) -> Any:
        found = getattr(importlib.import_module("formationlab.experiments.overrides"), name)
        return (found(*args) if args else found)(text)

    return parse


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
    from rich.table import Table

    justify = kw.pop("justify", "left")
    table = Table(title=title, **kw)
    for col in columns:
        table.add_column(col, justify=justify)
    for row in rows:
        table.add_row(*row)
    return table


def _holds(value: float, compare: str, threshold: float) -> bool:
    return not math.isnan(value) and (value < threshold if compare == "<" else value > threshold)


def claim_value(value: float | None, compare: str, threshold: float) -> str:
    """A claim's value with the digits that show its verdict: ``0.99996`` against ``< 1``, never ``1``.

    Four significant digits, more while the shown number would read as the other verdict or as the
    threshold itself.
    """
    if value is None:
        return "n/a"
    for digits in range(4, 18):
        text = f"{value:.{digits}g}"
        shown = float(text)
        if _holds(shown, compare, threshold) == _holds(value, compare, threshold) and (
            shown != threshold or value == threshold
        ):
            return text
    return repr(value)


def _claim_rows(summary: dict[str, Any]) -> list[list[str]]:
    """Rows ``id, claim, value, check, result`` of a summary's claims (result with rich markup)."""
    rows = []
    for c in summary.get("claims") or []:
        compare, threshold = str(c.get("compare", "<")), float(c["threshold"])
        value = None if c["value"] is None else float(c["value"])
        verdict = "[green]pass[/green]" if c["passed"] else "[red]FAIL[/red]"
        rows.append(
            [
                str(c["id"]),
                str(c["text"]),
                claim_value(value, compare, threshold),
                f"{compare} {threshold:g}",
                verdict,
            ]
        )
    return rows


#: Short headers for tables too wide for the terminal, with their meaning for the legend below.
SHORT_HEADERS: dict[str, tuple[str, str]] = {
    "reached": ("reach", "runs that reached their slots"),
    "establishment [s]": ("est", "establishment time [s]"),
    "lower bound [s]": ("LB", "its lower bound [s]"),
    "mean err last 30 s [m]": ("err30", "mean error over the last 30 s [m]"),
    "overlap runs": ("ovl", "runs with an overlap"),
    "min separation [m]": ("sep", "minimum separation [m]"),
    "dead-locks": ("DL", "dead-locks"),
    "duplicate slots": ("dup", "duplicate slots"),
    "claims passed": ("claims", "claims passed"),
    "settle time [s]": ("settle", "settling time [s]"),
    "max err after settle [m]": ("maxerr", "max error after settling [m]"),
    "(2.18) violations": ("ZD", "zero-dynamics (2.18) violations"),
    "fallbacks": ("fb", "tuning fallbacks"),
}


def _fitted_table(title: str, headers: Sequence[str], rows: Sequence[Sequence[str]], width: int) -> Table:
    """A table whose cells are never cut to an ellipsis.

    The variants' common ``FIELD=`` goes into the first header; when the full headers do not fit
    ``width``, short ones replace them, explained in a legend below the table.
    """
    from rich import box
    from rich.markup import escape
    from rich.table import Table

    headers, rows = list(headers), [list(r) for r in rows]
    labels = [r[0] for r in rows]
    prefix = labels[0] if labels else ""
    while any(not lab.startswith(prefix) for lab in labels):
        prefix = prefix[:-1]
    prefix = prefix[: prefix.rfind("=") + 1] if "=" in prefix and "," not in prefix else ""
    if prefix:
        headers[0] = prefix[:-1]
        rows = [[r[0][len(prefix) :], *r[1:]] for r in rows]
    cells = [max((len(r[i]) for r in rows), default=0) for i in range(len(headers))]
    full = sum(max(c, len(h)) for c, h in zip(cells, headers, strict=True)) + 3 * len(headers) + 1
    legend = []
    if full > width:
        for i, h in enumerate(headers):
            if h in SHORT_HEADERS:
                headers[i], meaning = SHORT_HEADERS[h]
                legend.append(f"{headers[i]}: {meaning}")
    compact = {"box": box.SIMPLE_HEAD, "show_edge": False, "collapse_padding": True, "pad_edge": False}
    kw: dict[str, Any] = {} if full <= width else compact
    table = Table(title=title, caption=escape("; ".join(legend)) or None, caption_justify="left", **kw)
    for i, (h, c) in enumerate(zip(headers, cells, strict=True)):
        table.add_column(escape(h), overflow="fold", min_width=min(max(c, len(h)) if i == 0 else c, 24))
    for row in rows:
        table.add_row(*row)
    return table


def _tables(summary: dict[str, Any]) -> list[Table]:
    """The summary, the formation (leader-follower runs) and the claims of a run, as tables."""
    from formationlab.results.summary import formation_rows, live_rows, summary_rows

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
        tables.append(_table("claims", ("id", "claim", "value", "check", "result"), _claim_rows(summary)))
    return tables


class _ProgressBar:
    """Callback that shows a progress bar once a run has taken more than about a second.

    Where the console is not a terminal (a log file, a pipe) there is no bar; a run that takes longer
    than :attr:`LINE_EVERY` seconds prints one plain line that often instead, so that a long run in a
    script is not silent until its end.
    """

    #: Seconds between the plain progress lines of a console that is not a terminal.
    LINE_EVERY = 60.0

    def __init__(self, console: Console, label: str) -> None:
        self.console = console
        self.label = label
        self.start = time.monotonic()
        self.last_line = self.start
        self.bar: Progress | None = None
        self.task: Any = None

    def __call__(self, p: SimProgress) -> None:
        if not self.console.is_terminal:
            now = time.monotonic()
            if now - self.last_line >= self.LINE_EVERY and p.k < p.n_steps:
                self.last_line = now
                minutes = (now - self.start) / 60.0
                self.console.print(
                    f"{self.label}: step {p.k} of {p.n_steps}, t = {p.t:.1f} s, {minutes:.1f} min so far",
                    markup=False,
                    highlight=False,
                )
            return
        if self.bar is None:
            if time.monotonic() - self.start < 1.0 or p.k >= p.n_steps:
                return
            from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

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
