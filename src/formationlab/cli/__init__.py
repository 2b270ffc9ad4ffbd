"""Command-line interface: a thin layer that parses, calls the library and prints; nothing else.

Here: the parser (``build_parser``), ``list``, ``run``, ``pso-stability``, ``show``, ``plot`` and
``main``; one module per other group of commands: ``compare.py``, ``sweep.py`` (with the sweep's text
table), ``robots.py`` (``drive``, ``robots``: the ``--link`` choices and options come from
``robots/links.py``), ``seeing.py`` (``animate``, ``export``), ``listing.py`` (``list``, from the
built-ins' text alone); ``_common.py`` what they share (``InputError``, argument types, tables, the
progress bar). A command imports rich, numpy and the library when it runs, so that ``--version`` and
``list`` start quickly (tests/test_startup.py).

Exit codes: 0 success; 1 with ``run --check`` or ``drive --check`` when a claim fails; 2 bad input (one
line, no traceback); 3 when ``drive`` stopped the robots on a fault (stale, link lost, implausible,
contact); 130 when interrupted (``drive`` still stops the robots and writes its run folder). A new
command is an ``_add_NAME(sub)`` in its module, called from ``build_parser``; tests/test_architecture.py
keeps each module under 350 lines, tests/test_doc_commands.py runs the commands the docs show.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path as FsPath
from typing import TYPE_CHECKING

from formationlab import __version__
from formationlab.cli._common import (
    InputError,
    _arg,
    _named_input,
    _overrides,
    _Parser,
    _positive_int,
    _ProgressBar,
    _run_folder,
    _table,
    _tables,
    _user_input,
    flagged,
)
from formationlab.cli.compare import _add_compare
from formationlab.cli.robots import _add_drive, _add_robots
from formationlab.cli.seeing import _add_animate
from formationlab.cli.sweep import _add_sweep

# Only what parsing needs is imported here (the command modules above import nothing heavy at their
# top): each command imports rich's console, numpy and the library itself when it runs, so that
# 'formationlab --version' and 'formationlab list' start quickly.
if TYPE_CHECKING:
    from rich.console import Console

    from formationlab.sim.loop import Progress as SimProgress

__all__ = ["DEFAULT_SCENARIO", "InputError", "build_parser", "entry", "main"]

DEFAULT_SCENARIO = "fig5.1a"


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for the docs and tests)."""
    parser = _Parser(prog="formationlab", description="Formation control of groups of mobile robots.")
    parser.add_argument("--version", action="version", version=f"formationlab {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    listing = sub.add_parser("list", help="list the built-in scenarios")
    listing.add_argument(
        "--long", "-l", action="store_true", help="every built-in's figure and whole description, wrapped"
    )

    run = sub.add_parser("run", help="run a scenario, write results and plots, check its claims")
    run.add_argument("scenario", nargs="?", default=DEFAULT_SCENARIO, help="built-in name or FILE.toml")
    run.add_argument(
        "--seed",
        type=_arg(_overrides("seed_value")),
        help="seed for the random initial poses (default: the file's)",
    )
    run.add_argument(
        "--out", type=FsPath, help="output folder (default: runs/NAME-sSEED[-HASH of overrides])"
    )
    run.add_argument("--t-final", type=_arg(_overrides("duration_value")), help="override the duration [s]")
    run.add_argument("--no-plots", action="store_true", help="write result.npz and summary.json only")
    run.add_argument("--check", action="store_true", help="exit with code 1 if a claim fails")
    run.add_argument("--force", action="store_true", help="replace a folder that holds another run")
    run.add_argument(
        "--animate",
        nargs="?",
        const="gif",
        choices=("gif", "mp4", "html"),
        help="also write animation.gif (or .mp4, .html) into the run folder",
    )
    run.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="override a scenario field, e.g. --set tuning=literal --set tuning.box=[0.2,2] --set dt=0.02",
    )

    stab = sub.add_parser("pso-stability", help="order-1 and order-2 stability of PSO settings (3.7)-(3.10)")
    # default None: Clerc and Kennedy's settings (optim.pso.CLERC_KENNEDY), filled in when the command runs
    stab.add_argument("--w", type=_arg(_overrides("number_value", "--w")), help="inertia weight")
    stab.add_argument("--c1", type=_arg(_overrides("number_value", "--c1")), help="c1_max (group best)")
    stab.add_argument("--c2", type=_arg(_overrides("number_value", "--c2")), help="c2_max (personal best)")
    stab.add_argument("--plot", type=FsPath, help="draw both regions with the point marked into this PNG")
    _add_compare(sub)

    export = sub.add_parser(
        "export", help="print a built-in scenario's TOML, or write a run folder as MCAP (Foxglove) or CSV"
    )
    export.add_argument("name", help="built-in name, or a run folder written by 'formationlab run'")
    export.add_argument(
        "--format", choices=("mcap", "csv"), help="write the run in this format (run folders)"
    )
    export.add_argument("--out", type=FsPath, help="output file (default RUN/result.mcap or RUN/result.csv)")

    show = sub.add_parser("show", help="print a run's summary and claims")
    show.add_argument("run_dir", type=FsPath)
    show.add_argument("--json", action="store_true", help="print summary.json (or a sweep's rows) as JSON")
    show.add_argument(
        "--truth",
        type=FsPath,
        metavar="FILE.csv",
        help="a live run only: judge its claims on the true poses that 'formationlab robots --truth' wrote",
    )

    plot = sub.add_parser("plot", help="(re)draw a run's plots")
    plot.add_argument("run_dir", type=FsPath)
    plot.add_argument("--window", metavar="T0:T1", help="only this time span [s], e.g. 20:60")
    plot.add_argument("--zoom", metavar="F|X0:X1,Y0:Y1", help="a factor around the motion, or a box [m]")
    plot.add_argument("--dpi", type=_arg(_positive_int("--dpi", 10)), default=120, help="dots per inch")
    plot.add_argument("--format", choices=("png", "svg", "pdf"), default="png", help="file format")
    _add_drive(sub)
    _add_robots(sub)
    _add_sweep(sub)
    _add_animate(sub)
    return parser


def _cmd_run(args: argparse.Namespace, out: Console, err: Console) -> int:
    from formationlab.cli.seeing import _animate
    from formationlab.experiments.overrides import parse_overrides
    from formationlab.experiments.rundir import write_run
    from formationlab.experiments.runner import run_scenario
    from formationlab.scenarios import load_scenario

    with _named_input():
        scenario = load_scenario(args.scenario, overrides=parse_overrides(args.set))
        seed = scenario.seed if args.seed is None else args.seed
        out_dir = _run_folder(args, scenario, seed)
    scaled = getattr(scenario, "scaled", "")  # a swarm file's sizes multiplied for its group (scale)
    if scaled and args.t_final is not None:
        scaled += f"; this run lasts --t-final {args.t_final:g} s"
    if args.animate is not None:
        from formationlab.viz.animate import require_extra

        with _user_input():
            require_extra(args.animate)
    bar = _ProgressBar(err, scenario.name)

    def progress(p: SimProgress) -> None:  # the scaled line once the start is placed (a refused one: why)
        nonlocal scaled
        if scaled:
            err.print(scaled, markup=False, highlight=False)
            scaled = ""
        bar(p)

    try:
        with _named_input():  # a start region too small for the vehicles, found while drawing
            result, summary = run_scenario(scenario, rng=seed, t_final=args.t_final, callback=progress)
    finally:
        bar.close()
    written = write_run(result, summary, out_dir, plots=not args.no_plots)
    if args.animate is not None:
        from formationlab.viz.animate import write_animation

        path = out_dir / f"animation.{args.animate}"
        written.append(_animate(err, scenario.name, write_animation, result=result, path=path).path)
    for table in _tables(summary):
        out.print(table)
    out.print(f"wrote {', '.join(str(p) for p in written)}")
    failed = [c["id"] for c in summary["claims"] if not c["passed"]]
    return 1 if args.check and failed else 0


def _cmd_show(args: argparse.Namespace, out: Console) -> int:
    from formationlab.cli.sweep import _show_sweep
    from formationlab.results.io import SUMMARY_FILE, read_summary

    if args.truth is not None:
        from formationlab.cli.seeing import _show_truth

        return _show_truth(args, out)
    if _show_sweep(args.run_dir, out, as_json=args.json):
        return 0
    with _user_input():
        summary = read_summary(args.run_dir)
    if args.json:  # for scripts: plain JSON on stdout, no table, no markup
        print(json.dumps(summary, indent=2, allow_nan=False))
        return 0
    try:
        tables = _tables(summary)
    except (TypeError, KeyError, ValueError, IndexError) as exc:
        path = args.run_dir / SUMMARY_FILE
        raise InputError(
            f"{path}: not a summary written by 'formationlab run' ({type(exc).__name__}: {exc})"
        ) from None
    for table in tables:
        out.print(table)
    return 0


def _cmd_plot(args: argparse.Namespace, out: Console) -> int:
    from formationlab.experiments.rundir import titled
    from formationlab.results.io import load_result
    from formationlab.viz.plots import save_plots

    try:
        result = load_result(args.run_dir)
    except (FileNotFoundError, ValueError, KeyError) as exc:
        raise InputError(str(exc)) from None
    from formationlab.viz.frames import parse_window
    from formationlab.viz.plots import parse_zoom

    with _user_input():
        window = (None, None) if args.window is None else parse_window(args.window)
        zoom = None if args.zoom is None else parse_zoom(args.zoom)
        written = save_plots(
            titled(result), args.run_dir, window=window, zoom=zoom, dpi=args.dpi, fmt=args.format
        )
    out.print(f"wrote {', '.join(str(p) for p in written)}")
    return 0


def _cmd_pso_stability(args: argparse.Namespace, out: Console) -> int:
    from formationlab.experiments.rundir import check_output_file
    from formationlab.optim.pso import CLERC_KENNEDY, stability

    for i, key in enumerate(("w", "c1", "c2")):
        if getattr(args, key) is None:
            setattr(args, key, CLERC_KENNEDY[i])
    if args.plot is not None:
        with _user_input():
            check_output_file(args.plot, "--plot")
    v = stability(args.w, args.c1, args.c2)
    rows = [(*r[:3], "stable" if r[3] else "[red]UNSTABLE[/red]") for r in v.rows()]
    title = f"PSO stability: w = {v.w:g}, c1_max = {v.c1_max:g}, c2_max = {v.c2_max:g}"
    table = _table(title, ("order", "condition", "spectral radius", "verdict"), rows)
    out.print(table)
    if args.plot is not None:
        from formationlab.viz.plots import save_pso_stability

        out.print(f"wrote {save_pso_stability(args.w, args.c1, args.c2, args.plot)}")
    return 0


def _scenario_error() -> type[Exception]:
    """The library's ScenarioError, when loaded (none can have been raised before), else InputError."""
    reader = sys.modules.get("formationlab.scenarios._reader")
    return InputError if reader is None else reader.ScenarioError


def _dispatch(args: argparse.Namespace) -> int:
    """Run the parsed command; its module and the library are imported only for it."""
    if args.command == "list":  # plain text: no rich, no numpy, nothing but the built-ins' text
        from formationlab.cli.listing import _cmd_list

        return _cmd_list(args.long)
    from rich.console import Console

    # soft_wrap: a long line (a path, a one-line error) is never broken into several lines; on a pipe rich
    # would otherwise break it at 80 columns, and a script reading "wrote PATH" or the error would see half
    out = Console(soft_wrap=True)
    err = Console(stderr=True, soft_wrap=True)
    command = args.command
    if command == "run":
        return _cmd_run(args, out, err)
    if command == "show":
        return _cmd_show(args, out)
    if command == "pso-stability":
        return _cmd_pso_stability(args, out)
    if command == "plot":
        return _cmd_plot(args, out)
    if command in ("export", "animate"):
        from formationlab.cli import seeing

        return seeing._cmd_export(args, out) if command == "export" else seeing._cmd_animate(args, out, err)
    if command == "compare":
        from formationlab.cli.compare import _cmd_compare

        return _cmd_compare(args, out, err)
    if command in ("drive", "robots"):
        from formationlab.cli import robots

        return robots._cmd_drive(args, out, err) if command == "drive" else robots._cmd_robots(args, out)
    from formationlab.cli.sweep import _cmd_sweep

    return _cmd_sweep(args, out, err)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``formationlab`` command; returns the exit code."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv:  # a bare 'formationlab': what it can do, as argparse would print it
        print(build_parser().format_help(), end="", file=sys.stderr)
        return 2
    try:
        return _dispatch(build_parser().parse_args(argv))
    except InputError as exc:
        print(f"formationlab: error: {exc}", file=sys.stderr)
        return 2
    except ValueError as exc:
        if not isinstance(exc, _scenario_error()):  # any other ValueError is a bug: its traceback
            raise
        print(f"formationlab: error: {flagged(exc)}", file=sys.stderr)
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
