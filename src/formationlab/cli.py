"""Command-line interface: a thin layer that parses, calls the library and prints; nothing else.

Exit codes: 0 success; 1 with ``run --check`` or ``drive --check`` when a claim fails; 2 bad input (one
line, no traceback); 3 when ``drive`` stopped the robots because a pose went stale; 130 when interrupted
(``drive`` still stops the robots and writes its run folder).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path as FsPath
from typing import Any, NoReturn

from rich.console import Console
from rich.progress import BarColumn, Progress, ProgressColumn, TextColumn, TimeRemainingColumn
from rich.table import Table
from rich.text import Text

from formationlab import __version__
from formationlab.experiments.overrides import (
    duration_value,
    number_value,
    parse_overrides,
    parse_variants,
    seed_value,
    tuning_variants,
)
from formationlab.experiments.rundir import (
    check_duration,
    check_folder,
    check_output_file,
    check_reuse,
    titled,
    write_run,
)
from formationlab.optim.pso import CLERC_KENNEDY
from formationlab.results.io import SUMMARY_FILE, load_result, read_summary
from formationlab.results.summary import claim_rows, formation_rows, live_rows, summary_rows
from formationlab.scenarios import ScenarioError, builtin_names, builtin_text, load_scenario
from formationlab.sim.loop import Progress as SimProgress

DEFAULT_SCENARIO = "fig5.1a"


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


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for the docs and tests)."""
    parser = _Parser(prog="formationlab", description="Formation control of groups of mobile robots.")
    parser.add_argument("--version", action="version", version=f"formationlab {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    sub.add_parser("list", help="list the built-in scenarios")

    run = sub.add_parser("run", help="run a scenario, write results and plots, check its claims")
    run.add_argument("scenario", nargs="?", default=DEFAULT_SCENARIO, help="built-in name or FILE.toml")
    run.add_argument(
        "--seed", type=_arg(seed_value), help="seed for the random initial poses (default: the file's)"
    )
    run.add_argument(
        "--out", type=FsPath, help="output folder (default: runs/NAME-sSEED[-HASH of overrides])"
    )
    run.add_argument("--t-final", type=_arg(duration_value), help="override the duration [s]")
    run.add_argument("--no-plots", action="store_true", help="write result.npz and summary.json only")
    run.add_argument("--check", action="store_true", help="exit with code 1 if a claim fails")
    run.add_argument("--force", action="store_true", help="replace a folder that holds another run")
    run.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="override a scenario field, e.g. --set tuning=literal --set tuning.box=[0.2,2] --set dt=0.02",
    )

    stab = sub.add_parser("pso-stability", help="order-1 and order-2 stability of PSO settings (3.7)-(3.10)")
    stab.add_argument("--w", type=_arg(number_value("--w")), default=CLERC_KENNEDY[0], help="inertia weight")
    stab.add_argument(
        "--c1", type=_arg(number_value("--c1")), default=CLERC_KENNEDY[1], help="c1_max (group best)"
    )
    stab.add_argument(
        "--c2", type=_arg(number_value("--c2")), default=CLERC_KENNEDY[2], help="c2_max (personal best)"
    )
    stab.add_argument("--plot", type=FsPath, help="draw both regions with the point marked into this PNG")

    cmp_ = sub.add_parser("compare", help="run a scenario under several tunings or settings and seeds")
    cmp_.add_argument("scenario", help="built-in name or FILE.toml")
    cmp_.add_argument(
        "--tuning",
        help="comma-separated tuning modes, e.g. fixed,literal,one-step,offline (default: the file's)",
    )
    cmp_.add_argument(
        "--vary",
        metavar="FIELD=V1,V2",
        help="compare values of another field instead, e.g. --vary tuning.box=[0.1,2],[0.2,2]",
    )
    cmp_.add_argument("--seeds", default="0-4", help="seeds, e.g. 0-9 or 1,4,7 (default 0-4)")
    cmp_.add_argument(
        "--set", action="append", default=[], metavar="FIELD=VALUE", help="override for every run"
    )
    cmp_.add_argument(
        "--out", type=_folder, help="folder for compare.json and compare.csv (default runs/compare-NAME)"
    )
    cmp_.add_argument(
        "--jobs", type=_arg(_positive_int("--jobs")), default=1, help="local processes (default 1)"
    )

    export = sub.add_parser("export", help="print a built-in scenario's TOML, to start one's own")
    export.add_argument("name")

    show = sub.add_parser("show", help="print a run's summary and claims")
    show.add_argument("run_dir", type=FsPath)

    plot = sub.add_parser("plot", help="(re)draw a run's plots")
    plot.add_argument("run_dir", type=FsPath)
    _add_drive(sub)
    _add_robots(sub)
    _add_sweep(sub)
    return parser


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


def _add_drive(sub: Any) -> None:
    drv = sub.add_parser("drive", help="drive real (or emulated) robots with a scenario's controller, live")
    drv.add_argument("scenario", help="built-in name or FILE.toml")
    drv.add_argument(
        "--link", required=True, choices=("arcos", "ros2", "local"), help="how to reach the robots"
    )
    drv.add_argument(
        "--robots",
        help="comma-separated, one per vehicle in order: HOST:PORT or /dev/ttyUSB0 (arcos), namespaces"
        " (ros2)",
    )
    drv.add_argument(
        "--baud", type=_arg(_positive_int("--baud")), default=9600, help="serial baud rate (arcos)"
    )
    drv.add_argument("--zenoh", default="tcp/127.0.0.1:7447", help="Zenoh router endpoint (ros2)")
    drv.add_argument("--domain", type=_arg(_positive_int("--domain", 0)), default=0, help="ROS 2 domain id")
    drv.add_argument(
        "--robot-limits",
        metavar="V,OMEGA",
        help="ros2, local: the robots' own speed limits [m/s, rad/s] (ARCOS robots report theirs)",
    )
    drv.add_argument(
        "--pose-topic", help="take poses from PoseStamped on this topic ('{ns}' = namespace; ros2)"
    )
    drv.add_argument("--seed", type=_arg(seed_value), help="seed of the controller (default: the file's)")
    drv.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE", help="override a field")
    drv.add_argument("--duration", type=_arg(duration_value), help="seconds to drive (default: t_final)")
    drv.add_argument("--stale", type=_arg(number_value("--stale")), default=0.5, help="max pose age [s]")
    drv.add_argument("--initial", help="FILE (.json/.toml poses) or SCENARIO: where each robot starts")
    drv.add_argument(
        "--connect-timeout", type=_arg(number_value("--connect-timeout")), default=5.0, help="handshake [s]"
    )
    drv.add_argument("--out", type=FsPath, help="output folder (default: runs/NAME-live-sSEED)")
    drv.add_argument("--mcap", type=FsPath, help="also write the run as an MCAP file (ROS 2 types)")
    drv.add_argument("--no-plots", action="store_true", help="write result.npz and summary.json only")
    drv.add_argument("--check", action="store_true", help="exit with code 1 if a claim fails")


def _add_robots(sub: Any) -> None:
    emu = sub.add_parser("robots", help="emulate robots that speak ARCOS or ROS 2 over Zenoh, until Ctrl-C")
    emu.add_argument("--link", required=True, choices=("arcos", "ros2"), help="the protocol to speak")
    emu.add_argument(
        "--count", type=_arg(_positive_int("--count", 1)), required=True, help="number of robots"
    )
    emu.add_argument(
        "--port", type=_arg(_positive_int("--port", 1)), default=8101, help="arcos: robot k on PORT+k"
    )
    emu.add_argument("--zenoh", default="tcp/127.0.0.1:7447", help="ros2: endpoint the router listens on")
    emu.add_argument("--latency", type=_arg(number_value("--latency")), default=0.0, help="added delay [ms]")
    emu.add_argument("--loss", type=_arg(number_value("--loss")), default=0.0, help="packet loss probability")
    emu.add_argument(
        "--noise", type=_arg(number_value("--noise")), default=0.0, help="pose noise sigma [m, rad]"
    )
    emu.add_argument("--start", help="FILE (.json/.toml poses) or SCENARIO: where the robots stand")
    emu.add_argument("--seed", type=_arg(seed_value), help="seed of the start draw and the noise")
    emu.add_argument("--watchdog", type=_arg(number_value("--watchdog")), default=0.5, help="stop after [s]")
    emu.add_argument("--subtypes", default="p3dx", help="arcos: robot subtypes, e.g. p3dx,amigo,amigo")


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


def _cmd_list(out: Console) -> int:
    rows = [(n, (s := load_scenario(n)).figure, s.description) for n in builtin_names()]
    out.print(_table("built-in scenarios", ("name", "figure", "description"), rows))
    return 0


def _cmd_run(args: argparse.Namespace, out: Console, err: Console) -> int:
    from formationlab.experiments.runner import run_scenario

    with _named_input():
        scenario = load_scenario(args.scenario, overrides=parse_overrides(args.set))
        seed = scenario.seed if args.seed is None else args.seed
        out_dir = _run_folder(args, scenario, seed)
    bar = _ProgressBar(err, scenario.name)
    try:
        with _named_input():  # a start region too small for the vehicles, found while drawing
            result, summary = run_scenario(scenario, rng=seed, t_final=args.t_final, callback=bar)
    finally:
        bar.close()
    written = write_run(result, summary, out_dir, plots=not args.no_plots)
    for table in _tables(summary):
        out.print(table)
    out.print(f"wrote {', '.join(str(p) for p in written)}")
    failed = [c["id"] for c in summary["claims"] if not c["passed"]]
    return 1 if args.check and failed else 0


def _run_folder(args: argparse.Namespace, scenario: Any, seed: int) -> FsPath:
    """``--out`` or the default folder of the run, checked: never another run's folder without --force."""
    from formationlab.experiments.provenance import default_folder, run_key

    out_dir: FsPath = default_folder(scenario, seed, args.t_final) if args.out is None else args.out
    check_folder(out_dir)
    if args.t_final is not None:
        check_duration(scenario, args.t_final)
    check_reuse(out_dir, run_key(scenario, seed, args.t_final), force=args.force)
    return out_dir


def _cmd_sweep(args: argparse.Namespace, out: Console, err: Console) -> int:
    import os

    from formationlab.experiments.sweep import format_sweep, load_sweep, run_sweep

    spec = load_sweep(args.spec)
    out_dir: FsPath = args.out or FsPath("runs") / f"sweep-{args.spec.stem}"
    check_folder(out_dir)
    jobs = args.jobs or (len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count())
    bar = Progress(
        TextColumn(f"sweep {spec.scenario_name}"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total} runs"),
        _SteadyEta(),
        console=err,
        transient=True,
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


class _SteadyEta(ProgressColumn):
    """Time left from the mean time per run of this session: it moves smoothly, runs finishing in bursts."""

    def render(self, task: Any) -> Text:
        done = task.completed - task.fields.get("start_done", 0)
        if task.total is None or done <= 0 or task.elapsed is None:
            return Text("eta -:--:--")
        left = task.elapsed / done * (task.total - task.completed)
        return Text(f"eta {int(left) // 3600}:{int(left) // 60 % 60:02d}:{int(left) % 60:02d}")


def _cmd_show(args: argparse.Namespace, out: Console) -> int:
    if (args.run_dir / "sweep.json").is_file():
        from formationlab.experiments.sweep import format_sweep, read_sweep

        for line in format_sweep(*read_sweep(args.run_dir), width=min(out.width, 120)):
            out.print(line, markup=False, highlight=False, overflow="ignore", crop=False)
        return 0
    with _user_input():
        summary = read_summary(args.run_dir)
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
    from formationlab.viz.plots import save_plots

    try:
        result = load_result(args.run_dir)
    except (FileNotFoundError, ValueError, KeyError) as exc:
        raise InputError(str(exc)) from None
    written = save_plots(titled(result), args.run_dir)
    out.print(f"wrote {', '.join(str(p) for p in written)}")
    return 0


def _cmd_pso_stability(args: argparse.Namespace, out: Console) -> int:
    from formationlab.optim.pso import stability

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


def _cmd_compare(args: argparse.Namespace, out: Console, err: Console) -> int:
    from formationlab.experiments.compare import (
        aggregate,
        compare,
        compare_columns,
        parse_seeds,
        write_compare,
    )

    try:
        seeds = parse_seeds(args.seeds)
    except ValueError as exc:
        raise InputError(f"--seeds = {exc}") from None
    if args.tuning is not None and args.vary is not None:
        raise InputError("--tuning and --vary: give one of them")
    variants: list[dict[str, Any]] = [{}]
    with _named_input():
        overrides = parse_overrides(args.set)
        if args.tuning is not None:
            variants = tuning_variants(args.tuning)
        elif args.vary is not None:
            variants = parse_variants(args.vary)
    for variant in variants:  # validate every variant before the first run
        load_scenario(args.scenario, overrides={**overrides, **variant})
    name = load_scenario(args.scenario, overrides=overrides).name
    out_dir: FsPath = args.out or FsPath("runs") / f"compare-{name}"
    with _user_input():
        check_folder(out_dir)
    progress = Progress(
        TextColumn(f"compare {name}"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total} runs"),
        TimeRemainingColumn(),
        console=err,
        transient=True,
    )
    with progress:
        task = progress.add_task("runs", total=len(variants) * len(seeds))
        rows = compare(
            args.scenario,
            variants,
            seeds,
            overrides=overrides,
            callback=lambda done, total: progress.update(task, completed=done),
            jobs=args.jobs,
        )
    summary = aggregate(rows)
    title = f"{name}: {len(seeds)} seeds ({args.seeds}) per variant; medians over runs"
    headers, cells = compare_columns(summary)
    out.print(_table(title, headers, cells))
    written = write_compare(out_dir, rows, summary)
    out.print(f"wrote {', '.join(str(p) for p in written)}")
    return 0


def _cmd_drive(args: argparse.Namespace, out: Console, err: Console) -> int:
    from formationlab.robots.session import (
        drive_to_folder,
        make_link,
        make_pose_source,
        parse_limits,
        parse_robots,
        read_poses,
    )
    from formationlab.sim.build import start_poses, streams

    with _user_input():
        scenario = load_scenario(args.scenario, overrides=parse_overrides(args.set))
        seed = scenario.seed if args.seed is None else args.seed
        out_dir: FsPath = args.out or FsPath("runs") / f"{scenario.name}-live-s{seed}"
        check_folder(out_dir)
        if args.mcap is not None:
            check_output_file(args.mcap, "--mcap", ".mcap")
        if args.duration is not None:
            check_duration(scenario, args.duration)
        start = start_poses(scenario, streams(seed, scenario.seed)[1].initial)  # where the robots should be
        n = start.shape[0]
        initial = None if args.initial is None else read_poses(args.initial, n, seed=seed)
        if args.link == "local":
            robots = [f"local{i}" for i in range(n)]
        elif args.robots is None:
            raise InputError(f"--link {args.link} needs --robots (one per vehicle, {n} for {scenario.name})")
        else:
            robots = parse_robots(args.robots)
        if len(robots) != n:
            raise InputError(f"--robots: {len(robots)} robot(s) given, {scenario.name} has {n} vehicles")
        starts = initial if initial is not None else start
        limits = None if args.robot_limits is None else parse_limits(args.robot_limits)
        link = make_link(
            args.link,
            robots,
            baud=args.baud,
            zenoh=args.zenoh,
            domain=args.domain,
            limits=limits,
            starts=starts,
        )
        pose_source = make_pose_source(link, args.pose_topic)
    progress = Progress(
        TextColumn(f"drive {scenario.name}"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total} cycles"),
        TimeRemainingColumn(),
        console=err,
        transient=True,
    )
    with progress:
        task = progress.add_task("cycles", total=None)

        def on_cycle(k: int, n_steps: int) -> None:
            if k % 10 == 0:
                progress.update(task, completed=k + 1, total=n_steps)

        with _user_input():  # a robot that does not answer, a start that overlaps
            outcome = drive_to_folder(
                scenario,
                link,
                out_dir,
                seed=seed,
                duration=args.duration,
                stale=args.stale,
                initial=initial,
                poses=pose_source,
                connect_timeout=args.connect_timeout,
                plots=not args.no_plots,
                mcap=args.mcap,
                on_cycle=on_cycle,
            )
    for table in _tables(outcome.summary):
        out.print(table)
    out.print(f"wrote {', '.join(str(p) for p in outcome.written)}")
    if outcome.exit_code:
        err.print(f"formationlab: {outcome.run.status}: {outcome.run.reason}; every robot was sent a stop")
        return outcome.exit_code
    failed = [c["id"] for c in outcome.summary["claims"] if not c["passed"]]
    return 1 if args.check and failed else 0


def _cmd_robots(args: argparse.Namespace, out: Console) -> int:
    import threading

    from formationlab.robots.session import make_emulator, read_poses, serve

    with _user_input():
        starts = (
            None if args.start is None else read_poses(args.start, args.count, seed=args.seed, flag="--start")
        )
        emulator = make_emulator(
            args.link,
            args.count,
            port=args.port,
            zenoh=args.zenoh,
            latency=args.latency / 1e3,
            loss=args.loss,
            noise=args.noise,
            starts=starts,
            watchdog=args.watchdog,
            seed=args.seed,
            subtypes=[s.strip() for s in args.subtypes.split(",")],
        )
    where = (
        f"127.0.0.1:{args.port}..{args.port + args.count - 1}"
        if args.link == "arcos"
        else f"router {args.zenoh}"
    )

    def ready() -> None:
        out.print(f"emulating {args.count} {args.link} robot(s) on {where}; Ctrl-C to stop")

    serve(emulator, threading.Event(), ready)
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
        if args.command == "pso-stability":
            return _cmd_pso_stability(args, out)
        if args.command == "compare":
            return _cmd_compare(args, out, err)
        if args.command == "drive":
            return _cmd_drive(args, out, err)
        if args.command == "robots":
            return _cmd_robots(args, out)
        if args.command == "sweep":
            return _cmd_sweep(args, out, err)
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
