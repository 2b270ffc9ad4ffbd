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
import tomllib
from collections.abc import Callable, Sequence
from pathlib import Path as FsPath
from typing import Any, NoReturn

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table

from formationlab import __version__
from formationlab.optim.pso import CLERC_KENNEDY
from formationlab.results.leader import PLOT_FILES, SUMMARY_FILE, load_result, save_result
from formationlab.scenarios import ScenarioError, SwarmScenario, builtin_names, builtin_text, load_scenario
from formationlab.sim.loop import Progress as SimProgress
from formationlab.sim.loop import check_run_size
from formationlab.results.swarm import SwarmResult, load_swarm_result, save_swarm_result
from formationlab.control.tuning import TUNING_MODES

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


def _finite_float(flag: str) -> Any:
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{flag} = {text!r}: expected a number") from None
        if not (math.isfinite(value) and abs(value) <= 1e6):
            raise argparse.ArgumentTypeError(f"{flag} = {text}: expected a finite number within +-1e6")
        return value

    return parse


def _toml_value(text: str) -> Any:
    """A command-line value read as TOML (numbers, booleans, arrays), else as a plain string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def _split_top_level(text: str) -> list[str]:
    """Split on commas that are not inside brackets or quotes."""
    parts, depth, quote, cur = [], 0, "", ""
    for ch in text:
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch == "[":
            depth += 1
        elif ch == "]":
            depth -= 1
        elif ch == "," and depth == 0:
            parts.append(cur)
            cur = ""
            continue
        cur += ch
    parts.append(cur)
    return parts


def parse_overrides(items: Sequence[str]) -> dict[str, Any]:
    """``["tuning=literal", "dt=0.02"]`` to field overrides; ``tuning=MODE`` means ``tuning.mode=MODE``."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key or any(not part for part in key.split(".")):
            raise InputError(f"--set {item!r}: expected FIELD=VALUE, e.g. tuning.mode=literal")
        out["tuning.mode" if key == "tuning" else key] = _toml_value(value.strip())
    return out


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
    run.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="override a scenario field, e.g. --set tuning=literal --set tuning.box=[0.2,2] --set dt=0.02",
    )

    stab = sub.add_parser("pso-stability", help="order-1 and order-2 stability of PSO settings (3.7)-(3.10)")
    stab.add_argument("--w", type=_finite_float("--w"), default=CLERC_KENNEDY[0], help="inertia weight")
    stab.add_argument(
        "--c1", type=_finite_float("--c1"), default=CLERC_KENNEDY[1], help="c1_max (group best)"
    )
    stab.add_argument(
        "--c2", type=_finite_float("--c2"), default=CLERC_KENNEDY[2], help="c2_max (personal best)"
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
        "--out", type=FsPath, help="folder for compare.json and compare.csv (default runs/compare-NAME)"
    )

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
    "iae",
    "tuning",
    "tuning_fallbacks",
)


_SWARM_KEYS = (
    "scenario",
    "seed",
    "n_robots",
    "dt",
    "t_final",
    "establishment_time",
    "lower_bound_time",
    "mean_error_last_30s",
    "min_separation",
    "overlaps",
    "freezes",
    "deadlocks",
    "releases",
    "duplicate_slots",
    "site_departures",
    "path_length_total",
)


def _summary_table(summary: dict[str, Any]) -> Table:
    table = Table(title="summary", show_header=False)
    table.add_column("field")
    table.add_column("value")
    keys = _SWARM_KEYS if summary.get("controller") == "swarm" else _SUMMARY_KEYS
    for key in keys:
        v = summary.get(key)
        missing = "never" if key in ("settle_time", "establishment_time") else "n/a"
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
    from formationlab.experiments.runner import run_scenario

    scenario = load_scenario(args.scenario, overrides=parse_overrides(args.set))
    seed = scenario.seed if args.seed is None else args.seed
    out_dir: FsPath = args.out or FsPath("runs") / f"{scenario.name}-s{seed}"
    for folder in (out_dir, *out_dir.parents):
        if folder.exists() and not folder.is_dir():
            raise InputError(f"--out = {out_dir}: {folder} exists and is not a folder")
    if args.t_final is not None and args.t_final < scenario.dt:
        raise InputError(f"--t-final = {args.t_final:g}: must be >= the scenario's dt = {scenario.dt:g}")
    if args.t_final is not None:
        try:
            robots = (
                scenario.n_vehicles if isinstance(scenario, SwarmScenario) else scenario.formation.n_robots
            )
            check_run_size(robots, args.t_final, scenario.dt)
        except ValueError as exc:
            raise InputError(f"--t-final = {args.t_final:g}: {exc}") from None
    bar = _ProgressBar(err, scenario.name)
    try:
        result, summary = run_scenario(scenario, rng=seed, t_final=args.t_final, callback=bar)
    except ValueError as exc:  # a start region too small for the vehicles, found while drawing
        raise InputError(str(exc)) from None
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


def _write_run(result: Any, summary: dict[str, Any], out_dir: FsPath, *, plots: bool) -> list[FsPath]:
    """Write every output file into a staging folder first, then move them into ``out_dir``.

    A failure while writing (a full disk, a plot that cannot be drawn) leaves ``out_dir`` as it was. A run
    without plots removes the plots of an earlier run in the same folder, which would no longer match.
    """
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    stage = FsPath(tempfile.mkdtemp(prefix=f".{out_dir.name}-", dir=out_dir.parent))
    try:
        swarm = isinstance(result, SwarmResult)
        saver = save_swarm_result if swarm else save_result
        names = [p.name for p in saver(result, summary, stage)]
        if plots:
            from formationlab.viz.plots import save_plots, save_swarm_plots

            names += [p.name for p in (save_swarm_plots if swarm else save_plots)(result, stage)]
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
    from formationlab.viz.plots import save_plots, save_swarm_plots

    try:
        if _is_swarm_run(args.run_dir):
            written = save_swarm_plots(load_swarm_result(args.run_dir), args.run_dir)
            out.print(f"wrote {', '.join(str(p) for p in written)}")
            return 0
        result = load_result(args.run_dir)
    except (FileNotFoundError, ValueError, KeyError) as exc:
        raise InputError(str(exc)) from None
    written = save_plots(result, args.run_dir)
    out.print(f"wrote {', '.join(str(p) for p in written)}")
    return 0


def _is_swarm_run(run_dir: FsPath) -> bool:
    """Whether a run folder holds a swarm run (its summary says so)."""
    path = run_dir / SUMMARY_FILE
    try:
        return bool(json.loads(path.read_text(encoding="utf-8")).get("controller") == "swarm")
    except (OSError, ValueError, AttributeError):
        return False


def _cmd_pso_stability(args: argparse.Namespace, out: Console) -> int:
    from formationlab.optim.pso import stability

    if args.plot is not None:
        _check_output_file(args.plot, "--plot")
    v = stability(args.w, args.c1, args.c2)
    table = Table(title=f"PSO stability: w = {v.w:g}, c1_max = {v.c1_max:g}, c2_max = {v.c2_max:g}")
    table.add_column("order")
    table.add_column("condition")
    table.add_column("spectral radius")
    table.add_column("verdict")
    eig = ", ".join(f"{e.real:.4g}{e.imag:+.4g}j" for e in v.eigenvalues)
    table.add_row(
        "1 (mean)",
        f"-1 < w < 1 and 0 < c = {v.c_mean:g} < 2(1 + w) = {2 * (1 + v.w):g}; eigenvalues {eig}",
        f"{v.order1_radius:.4g}",
        "stable" if v.order1_stable else "[red]UNSTABLE[/red]",
    )
    bound = "n/a" if math.isnan(v.order2_bound) else f"{v.order2_bound:.4g}"
    table.add_row(
        "2 (mean square)",
        f"rho(second-moment matrix) < 1; for c1_max = c2_max: c < 12(1 - w^2)/(7 - 5w) = {bound}",
        f"{v.order2_radius:.4g}",
        "stable" if v.order2_stable else "[red]UNSTABLE[/red]",
    )
    out.print(table)
    if args.plot is not None:
        from formationlab.viz.plots import save_pso_stability

        out.print(f"wrote {save_pso_stability(args.w, args.c1, args.c2, args.plot)}")
    return 0


def _check_output_file(path: FsPath, flag: str) -> None:
    if path.suffix.lower() != ".png":
        raise InputError(f"{flag} = {path}: expected a .png file name")
    for folder in path.parents:
        if folder.exists() and not folder.is_dir():
            raise InputError(f"{flag} = {path}: {folder} exists and is not a folder")
    if path.is_dir():
        raise InputError(f"{flag} = {path}: is a folder")


def _cmd_compare(args: argparse.Namespace, out: Console, err: Console) -> int:
    from formationlab.experiments.compare import aggregate, compare, parse_seeds

    try:
        seeds = parse_seeds(args.seeds)
    except ValueError as exc:
        raise InputError(f"--seeds = {exc}") from None
    overrides = parse_overrides(args.set)
    if args.tuning is not None and args.vary is not None:
        raise InputError("--tuning and --vary: give one of them")
    variants: list[dict[str, Any]]
    if args.tuning is not None:
        modes = [m.strip() for m in args.tuning.split(",")]
        bad = [m for m in modes if m not in TUNING_MODES]
        if bad or not modes:
            raise InputError(f"--tuning = {args.tuning!r}: allowed modes {', '.join(TUNING_MODES)}")
        variants = [{"tuning.mode": m} for m in modes]
    elif args.vary is not None:
        key, sep, values = args.vary.partition("=")
        if not sep or not key.strip():
            raise InputError(f"--vary = {args.vary!r}: expected FIELD=V1,V2,...")
        parsed = _toml_value(f"[{values}]")
        if not isinstance(parsed, list):  # bare words: split on commas outside brackets and quotes
            parsed = [_toml_value(item.strip()) for item in _split_top_level(values)]
        if not parsed or any(isinstance(v, str) and not v for v in parsed):
            raise InputError(f"--vary = {args.vary!r}: expected FIELD=V1,V2,... with non-empty values")
        variants = [{key.strip(): v} for v in parsed]
    else:
        variants = [{}]
    for variant in variants:  # validate every variant before the first run
        load_scenario(args.scenario, overrides={**overrides, **variant})
    name = load_scenario(args.scenario, overrides=overrides).name
    out_dir: FsPath = args.out or FsPath("runs") / f"compare-{name}"
    for folder in (out_dir, *out_dir.parents):
        if folder.exists() and not folder.is_dir():
            raise InputError(f"--out = {out_dir}: {folder} exists and is not a folder")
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
        )
    summary = aggregate(rows)
    table = Table(title=f"{name}: {len(seeds)} seeds ({args.seeds}) per variant; medians over runs")

    columns = _SWARM_COMPARE_COLUMNS if summary and "reached" in summary[0] else _FORMATION_COMPARE_COLUMNS
    for header, _ in columns:
        table.add_column(header)
    for a in summary:
        table.add_row(*(cell(a) for _, cell in columns))
    out.print(table)
    written = _write_compare(out_dir, rows, summary)
    out.print(f"wrote {', '.join(str(p) for p in written)}")
    return 0


def _fmt(x: float | None, spec: str = ".3g") -> str:
    return "n/a" if x is None else format(x, spec)


def _of_runs(key: str) -> Callable[[dict[str, Any]], str]:
    return lambda a: f"{a[key]}/{a['runs']}"


#: The columns of the compare table, (header, cell of an aggregate row), for each controller.
_CompareColumns = tuple[tuple[str, Callable[[dict[str, Any]], str]], ...]
_SWARM_COMPARE_COLUMNS: _CompareColumns = (
    ("variant", lambda a: str(a["variant"])),
    ("reached", _of_runs("reached")),
    ("establishment [s]", lambda a: _fmt(a["establishment_time_median"], ".1f")),
    ("lower bound [s]", lambda a: _fmt(a["lower_bound_time_median"], ".1f")),
    ("mean err last 30 s [m]", lambda a: _fmt(a["mean_error_last_30s_median"])),
    ("overlap runs", _of_runs("overlap_runs")),
    ("min separation [m]", lambda a: _fmt(a["min_separation"], ".2f")),
    ("dead-locks", lambda a: str(a["deadlocks"])),
    ("duplicate slots", lambda a: str(a["duplicate_slots"])),
    ("claims passed", lambda a: f"{a['claims_passed']}/{a['claims_total']}"),
)
_FORMATION_COMPARE_COLUMNS: _CompareColumns = (
    ("variant", lambda a: str(a["variant"])),
    ("settled", _of_runs("settled")),
    ("settle time [s]", lambda a: _fmt(a["settle_time_median"], ".1f")),
    ("IAE", lambda a: _fmt(a["iae_median"], ".1f")),
    ("max err after settle [m]", lambda a: _fmt(a["max_error_after_settle_median"])),
    ("(2.18) violations", lambda a: str(a["zero_dynamics_violations"])),
    ("fallbacks", lambda a: str(a["tuning_fallbacks"])),
    ("claims passed", lambda a: f"{a['claims_passed']}/{a['claims_total']}"),
)


def _write_compare(
    out_dir: FsPath, rows: list[dict[str, Any]], summary: list[dict[str, Any]]
) -> list[FsPath]:
    import csv
    import io

    from formationlab.results.leader import atomic_write

    def write_json(tmp: FsPath) -> None:
        tmp.write_text(json.dumps({"runs": rows, "summary": summary}, indent=2) + "\n", encoding="utf-8")

    def write_csv(tmp: FsPath) -> None:
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
        tmp.write_text(buf.getvalue(), encoding="utf-8")

    atomic_write(out_dir / "compare.json", write_json)
    atomic_write(out_dir / "compare.csv", write_csv)
    return [out_dir / "compare.json", out_dir / "compare.csv"]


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
