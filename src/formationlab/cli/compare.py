"""``formationlab compare``: one scenario under several tunings or settings and seeds, as one table."""

from __future__ import annotations

import argparse
from pathlib import Path as FsPath
from typing import TYPE_CHECKING, Any

from formationlab.cli._common import (
    InputError,
    _arg,
    _fitted_table,
    _folder,
    _named_input,
    _positive_int,
    _user_input,
)

if TYPE_CHECKING:
    from rich.console import Console


def _add_compare(sub: Any) -> None:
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


def _cmd_compare(args: argparse.Namespace, out: Console, err: Console) -> int:
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    from formationlab.experiments.compare import (
        aggregate,
        compare,
        compare_columns,
        parse_seeds,
        write_compare,
    )
    from formationlab.experiments.overrides import parse_overrides, parse_variants, tuning_variants
    from formationlab.experiments.rundir import check_folder
    from formationlab.scenarios import load_scenario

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
        disable=not err.is_terminal,  # piped: no bar, and no blank line where it was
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
    out.print(_fitted_table(title, headers, cells, width=out.width))
    written = write_compare(out_dir, rows, summary)
    out.print(f"wrote {', '.join(str(p) for p in written)}")
    return 0
