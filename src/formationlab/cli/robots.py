"""``formationlab drive`` and ``formationlab robots``: parse, call ``formationlab.robots.session``, print."""

from __future__ import annotations

import argparse
from pathlib import Path as FsPath
from typing import TYPE_CHECKING, Any

from formationlab.cli._common import (
    InputError,
    _arg,
    _overrides,
    _positive_int,
    _tables,
    _user_input,
)
from formationlab.robots.links import DEFAULT_ZENOH, LINKS, emulated, link_kind, with_option

if TYPE_CHECKING:
    from rich.console import Console


def _of(option: str, emulator: bool = False) -> str:
    """The links that read an option, for its help (``"ros2, local"``), from the table of links."""
    return ", ".join(with_option(option, emulator=emulator))


def _add_drive(sub: Any) -> None:
    drv = sub.add_parser("drive", help="drive real (or emulated) robots with a scenario's controller, live")
    drv.add_argument("scenario", help="built-in name or FILE.toml")
    drv.add_argument(
        "--link",
        required=True,
        choices=[k.name for k in LINKS],
        help="how to reach the robots: " + "; ".join(f"{k.name}: {k.summary}" for k in LINKS),
    )
    drv.add_argument(
        "--robots",
        help="comma-separated, one per vehicle in order: HOST:PORT or /dev/ttyUSB0 (arcos), namespaces"
        " (ros2)",
    )
    drv.add_argument(
        "--baud", type=_arg(_positive_int("--baud")), default=9600, help=f"serial baud rate ({_of('--baud')})"
    )
    drv.add_argument("--zenoh", default=DEFAULT_ZENOH, help=f"Zenoh router endpoint ({_of('--zenoh')})")
    drv.add_argument(
        "--domain",
        type=_arg(_positive_int("--domain", 0)),
        default=0,
        help=f"ROS 2 domain id ({_of('--domain')})",
    )
    drv.add_argument(
        "--robot-limits",
        metavar="V,OMEGA",
        help=f"{_of('--robot-limits')}: the robots' own speed limits [m/s, rad/s]"
        " (ARCOS robots report theirs)",
    )
    drv.add_argument(
        "--pose-topic",
        help=f"take poses from PoseStamped on this topic ('{{ns}}' = namespace; {_of('--pose-topic')})",
    )
    drv.add_argument(
        "--seed", type=_arg(_overrides("seed_value")), help="seed of the controller (default: the file's)"
    )
    drv.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE", help="override a field")
    drv.add_argument(
        "--duration", type=_arg(_overrides("duration_value")), help="seconds to drive (default: t_final)"
    )
    drv.add_argument(
        "--stale",
        type=_arg(_overrides("number_value", "--stale")),
        default=1.0,
        help="max pose age [s] (default 1)",
    )
    drv.add_argument(
        "--pose-noise",
        type=_arg(_overrides("number_value", "--pose-noise")),
        default=0.1,
        help="bound on a reported pose's error [m, rad] (default 0.1): a pose that moved farther than the"
        " robot can, by more than twice this, stops every robot",
    )
    drv.add_argument(
        "--latency",
        type=_arg(_overrides("number_value", "--latency")),
        help="a command's and a pose's delay over the link [ms] (default: the link's; ARCOS and local 0):"
        " the guard checks the motion under it",
    )
    _add_start(drv)
    drv.add_argument(
        "--connect-timeout",
        type=_arg(_overrides("number_value", "--connect-timeout")),
        default=5.0,
        help="handshake [s]",
    )
    drv.add_argument("--out", type=FsPath, help="output folder (default: runs/NAME-live-sSEED-DATE-TIME)")
    drv.add_argument("--mcap", type=FsPath, help="also write the run as an MCAP file (ROS 2 types)")
    drv.add_argument("--no-plots", action="store_true", help="write result.npz and summary.json only")
    drv.add_argument("--check", action="store_true", help="exit with code 1 if a claim fails")
    drv.add_argument("--force", action="store_true", help="replace a folder that holds another run")


def _add_start(drv: Any) -> None:
    """The options of ``drive`` on where the robots start (docs/robots.md, section 3)."""
    drv.add_argument(
        "--initial",
        help="FILE (.json/.toml poses) or SCENARIO: where each robot starts, as measured (no start check)",
    )
    drv.add_argument(
        "--place",
        action="store_true",
        help="arcos, simulators only: move each robot to its start (SIM_SET_POSE) and use the pose it took",
    )
    drv.add_argument(
        "--pose-source",
        choices=("odometry", "simstat"),
        default="odometry",
        help="where poses come from: the robots' odometry, or (arcos, simulators) their true pose (SIMSTAT)",
    )
    drv.add_argument(
        "--start-tolerance",
        metavar="M,DEG",
        default="0.1,5",
        help="refuse to drive robots farther than M metres or DEG degrees from their start (default 0.1,5)",
    )


def _add_robots(sub: Any) -> None:
    emu = sub.add_parser("robots", help="emulate robots that speak ARCOS or ROS 2 over Zenoh, until Ctrl-C")
    emu.add_argument("--link", required=True, choices=emulated(), help="the protocol to speak")
    emu.add_argument(
        "--count", type=_arg(_positive_int("--count", 1)), required=True, help="number of robots"
    )
    emu.add_argument(
        "--port",
        type=_arg(_positive_int("--port", 1)),
        default=8101,
        help=f"{_of('--port', True)}: robot k on PORT+k",
    )
    emu.add_argument(
        "--zenoh", default=DEFAULT_ZENOH, help=f"{_of('--zenoh', True)}: endpoint the router listens on"
    )
    emu.add_argument(
        "--latency", type=_arg(_overrides("number_value", "--latency")), default=0.0, help="added delay [ms]"
    )
    emu.add_argument(
        "--loss", type=_arg(_overrides("number_value", "--loss")), default=0.0, help="packet loss probability"
    )
    emu.add_argument(
        "--noise",
        type=_arg(_overrides("number_value", "--noise")),
        default=0.0,
        help="pose noise sigma [m, rad]",
    )
    emu.add_argument("--start", help="FILE (.json/.toml poses) or SCENARIO: where the robots stand")
    emu.add_argument(
        "--seed", type=_arg(_overrides("seed_value")), help="seed of the start draw and the noise"
    )
    emu.add_argument(
        "--watchdog", type=_arg(_overrides("number_value", "--watchdog")), default=0.5, help="stop after [s]"
    )
    emu.add_argument(
        "--subtypes", default="p3dx", help=f"{_of('--subtypes', True)}: robot subtypes, e.g. p3dx,amigo,amigo"
    )
    emu.add_argument(
        "--mode",
        choices=("formationlab", "mobilesim"),
        default="formationlab",
        help=f"{_of('--mode', True)}: mobilesim: robots as AMRISim/MobileSim present them (docs/robots.md)",
    )
    emu.add_argument(
        "--truth",
        type=FsPath,
        metavar="FILE.csv",
        help="write every robot's true pose every 0.1 s to this CSV file (wall_time,robot,name,x,y,theta)",
    )


def _drive_setup(args: argparse.Namespace) -> tuple[Any, int, FsPath, Any, Any, Any]:
    """What ``drive`` reads and checks before a robot moves: scenario, seed, folder, link, poses, initial."""
    from formationlab.experiments.overrides import parse_overrides
    from formationlab.experiments.rundir import check_duration, check_folder, check_output_file, check_reuse
    from formationlab.robots.session import (
        live_folder,
        make_link,
        make_pose_source,
        parse_limits,
        parse_robots,
        read_poses,
    )
    from formationlab.scenarios import load_scenario
    from formationlab.sim.build import start_poses, streams

    with _user_input():
        scenario = load_scenario(args.scenario, overrides=parse_overrides(args.set))
        seed = scenario.seed if args.seed is None else args.seed
        out_dir: FsPath = args.out or live_folder(scenario, seed)
        check_folder(out_dir)
        check_reuse(out_dir, "a new live run", force=args.force)
        if args.mcap is not None:
            from formationlab.results.mcap import require_packages

            check_output_file(args.mcap, "--mcap", ".mcap")
            require_packages("--mcap")  # before driving, not after
        if args.duration is not None:
            check_duration(scenario, args.duration)
        start = start_poses(scenario, streams(seed, scenario.seed)[1].initial)  # where the robots should be
        n = start.shape[0]
        initial = None if args.initial is None else read_poses(args.initial, n, seed=seed)
        if not link_kind(args.link).names_robots:  # the link names its robots itself
            robots = [f"{args.link}{i}" for i in range(n)]
        elif args.robots is None:
            raise InputError(f"--link {args.link} needs --robots (one per vehicle, {n} for {scenario.name})")
        else:
            robots = parse_robots(args.robots)
        if len(robots) != n:
            raise InputError(f"--robots: {len(robots)} robot(s) given, {scenario.name} has {n} vehicles")
        limits = None if args.robot_limits is None else parse_limits(args.robot_limits)
        link = make_link(
            args.link,
            robots,
            baud=args.baud,
            zenoh=args.zenoh,
            domain=args.domain,
            limits=limits,
            starts=initial if initial is not None else start,
        )
        pose_source = make_pose_source(link, args.pose_topic, simstat=args.pose_source == "simstat")
    return scenario, seed, out_dir, link, pose_source, initial


def _cmd_drive(args: argparse.Namespace, out: Console, err: Console) -> int:
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    from formationlab.robots.session import drive_to_folder, parse_start_check

    with _user_input():
        check = parse_start_check(args.start_tolerance, place=args.place, measured=args.initial is not None)
    scenario, seed, out_dir, link, pose_source, initial = _drive_setup(args)
    progress = Progress(
        TextColumn(f"drive {scenario.name}"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total} cycles"),
        TimeRemainingColumn(),
        console=err,
        transient=True,
        disable=not err.is_terminal,  # piped: no bar, and no blank line where it was
    )
    with progress:
        task = progress.add_task("cycles", total=None)

        def on_cycle(k: int, n_steps: int) -> None:
            if k == 0:
                err.print(
                    f"driving {len(link.names)} robot(s) over {args.link}: Ctrl-C stops them", highlight=False
                )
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
                pose_noise=args.pose_noise,
                latency=None if args.latency is None else args.latency / 1e3,
                initial=initial,
                poses=pose_source,
                connect_timeout=args.connect_timeout,
                plots=not args.no_plots,
                mcap=args.mcap,
                on_cycle=on_cycle,
                start=check,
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
            mode=args.mode,
        )
        if args.truth is not None:
            from formationlab.experiments.rundir import check_output_file

            check_output_file(args.truth, "--truth", ".csv")
    last = args.port + args.count - 1
    where = link_kind(args.link).where.format(port=args.port, last=last, zenoh=args.zenoh)

    def ready() -> None:
        out.print(f"emulating {args.count} {args.link} robot(s) on {where}; Ctrl-C to stop")

    serve(emulator, threading.Event(), ready, truth=args.truth)
    return 0
