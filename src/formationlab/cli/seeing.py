"""``formationlab animate``, ``formationlab export`` and ``show --truth``: parse, call the library, print."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path as FsPath
from typing import TYPE_CHECKING, Any

from formationlab.cli._common import (
    InputError,
    _arg,
    _overrides,
    _positive_int,
    _ProgressBar,
    _user_input,
)

if TYPE_CHECKING:
    from rich.console import Console


def _add_animate(sub: Any) -> None:
    ani = sub.add_parser("animate", help="animate a run folder: GIF, MP4 or a single-file HTML viewer")
    ani.add_argument("run_dir", type=FsPath, help="a run folder written by 'formationlab run'")
    ani.add_argument("--format", choices=("gif", "mp4", "html"), help="default: the --out suffix, else gif")
    ani.add_argument(
        "--fps", type=_arg(_overrides("number_value", "--fps")), default=20.0, help="frames per second"
    )
    ani.add_argument(
        "--speed",
        type=_arg(_overrides("number_value", "--speed")),
        help="simulated s per s (default: at most ~15 s long)",
    )
    ani.add_argument("--window", metavar="T0:T1", help="only this time span [s], e.g. 10:40")
    ani.add_argument(
        "--follow", type=_arg(_positive_int("--follow", 0)), metavar="ROBOT", help="centre on it"
    )
    ani.add_argument(
        "--max-frames", type=_arg(_positive_int("--max-frames", 2)), help="cap (default 400; html 1000)"
    )
    ani.add_argument("--out", type=FsPath, help="output file (default RUN/animation.FORMAT)")


def _animate(err: Console, label: str, run: Any, **kw: Any) -> Any:
    """``run(**kw)`` (an animation writer) with a progress bar on stderr; its AnimationInfo."""
    from formationlab.sim.loop import Progress as SimProgress

    bar = _ProgressBar(err, f"animate {label}")
    try:
        with _user_input():
            return run(callback=lambda k, n, t: bar(SimProgress(k, n, t)), **kw)
    finally:
        bar.close()


def _cmd_animate(args: argparse.Namespace, out: Console, err: Console) -> int:
    from formationlab.viz.animate import animate_run

    kw = {k: getattr(args, k) for k in ("out", "format", "fps", "speed", "window", "follow", "max_frames")}
    info = _animate(err, str(args.run_dir), animate_run, run_dir=args.run_dir, **kw)
    out.print(f"wrote {info.describe()}")
    return 0


def _cmd_export(args: argparse.Namespace, out: Console) -> int:
    from formationlab.results.export import export_run, is_run_folder
    from formationlab.scenarios import builtin_names, builtin_text

    if args.format is None and (args.name in builtin_names() or not is_run_folder(args.name)):
        if args.out is not None:
            raise InputError(f"export {args.name}: --out needs a run folder and --format mcap or csv")
        sys.stdout.write(builtin_text(args.name))
        return 0
    with _user_input():
        path = export_run(args.name, args.format or "mcap", args.out)
    out.print(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB)")
    return 0


def _show_truth(args: argparse.Namespace, out: Console) -> int:
    """``show RUN --truth FILE``: the run's tables, its claims judged on the truth, the true slot errors."""
    import json

    from formationlab.cli._common import _claim_rows, _table, _tables
    from formationlab.results.io import read_summary
    from formationlab.robots.truth import judge_on_truth

    with _user_input():
        recorded = read_summary(args.run_dir)
        truth = judge_on_truth(args.run_dir, args.truth)
    if args.json:
        print(json.dumps({**recorded, "truth": truth}, indent=2, allow_nan=False))
        return 0
    for table in _tables(recorded):
        out.print(table)
    cols = ("id", "claim", "value", "check", "result")
    out.print(_table(f"claims on the truth ({args.truth})", cols, _claim_rows(truth["summary"])))

    def mm(v: float | None) -> str:
        return "-" if v is None else f"{v * 1e3:.1f}"

    rows = [
        [
            r["robot"],
            mm(r["max_pose_error_m"]),
            mm(r["final_slot_error_recorded_m"]),
            mm(r["final_slot_error_true_m"]),
        ]
        for r in truth["robots"]
    ]
    head = ("robot", "recorded vs true, max [mm]", "slot error recorded [mm]", "slot error true [mm]")
    out.print(_table("true poses (slot errors: the largest over the last 5 s)", head, rows, justify="right"))
    return 0
