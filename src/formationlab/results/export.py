"""A run as a CSV table: one row per sample and robot, for spreadsheets and data-frame libraries.

Columns: ``t`` [s], ``robot``, the pose ``x``, ``y`` [m] and ``theta`` [rad], the command ``v`` [m/s] and
``omega`` [rad/s] applied from this sample to the next (empty at the last sample), the robot's slot
``slot_x``, ``slot_y`` [m] in the world frame (empty where the run has none), and the step's state flags
``frozen``, ``releasing``, ``guarded`` and ``saturated`` (0 or 1; empty at the last sample). Leader-follower
runs add the tracking errors ``e_x``, ``e_y``, ``e_theta`` (2.6) (empty for the leader).
"""

from __future__ import annotations

import csv
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from formationlab._errors import Param, naming
from formationlab.results.io import RESULT_FILE, atomic_write, load_result
from formationlab.results.trajectory import Trajectory

__all__ = ["CSV_COLUMNS", "EXPORT_FORMATS", "csv_columns", "export_run", "is_run_folder", "write_csv"]

EXPORT_FORMATS = ("mcap", "csv")

#: The columns of every run.
CSV_COLUMNS = (
    "t", "robot", "x", "y", "theta", "v", "omega", "slot_x", "slot_y",
    "frozen", "releasing", "guarded", "saturated",
)  # fmt: skip
_FLAGS = (("frozen", "frozen"), ("releasing", "released"), ("guarded", "guarded"), ("saturated", "saturated"))


def csv_columns(result: Trajectory) -> tuple[str, ...]:
    """The header of :func:`write_csv` for ``result``."""
    extra = ("e_x", "e_y", "e_theta") if result.controller == "leader-follower" and "errors" in result else ()
    return (*CSV_COLUMNS, *extra)


def _num(v: float) -> str:
    return "" if not np.isfinite(v) else repr(float(v))


def write_csv(result: Trajectory, path: FsPath | str) -> FsPath:
    """Write ``result`` as CSV at ``path`` (atomically); return the path."""
    out = FsPath(path)
    n, steps = result.n_robots, result.commands.shape[0]
    slots = result.world_slots() if "slots" in result else None
    flags: list[np.ndarray[Any, Any] | None] = []
    for _, channel in _FLAGS:
        if channel in result:
            a = np.asarray(result[channel], dtype=bool)
            flags.append(np.asarray(a.any(axis=-1) if a.ndim == 3 else a))
        else:
            flags.append(None)
    columns = csv_columns(result)
    errors = result["errors"] if len(columns) > len(CSV_COLUMNS) else None

    def write(tmp: FsPath) -> None:
        with open(tmp, "w", encoding="utf-8", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(columns)
            for k, t in enumerate(result.t.tolist()):
                for r in range(n):
                    x, y, th = result.poses[k, r]
                    row = [repr(float(t)), str(r), _num(x), _num(y), _num(th)]
                    if k < steps:
                        row += [_num(result.commands[k, r, 0]), _num(result.commands[k, r, 1])]
                    else:
                        row += ["", ""]
                    row += [_num(slots[k, r, 0]), _num(slots[k, r, 1])] if slots is not None else ["", ""]
                    row += ["" if f is None or k >= steps else str(int(f[k, r])) for f in flags]
                    if errors is not None:
                        row += [_num(errors[k, r, c]) for c in range(3)]
                    w.writerow(row)

    atomic_write(out, write)
    return out


def is_run_folder(name: FsPath | str) -> bool:
    """Whether ``name`` is a folder with a ``result.npz``."""
    return (FsPath(name) / RESULT_FILE).is_file()


def export_run(run_dir: FsPath | str, fmt: str, out: FsPath | str | None = None) -> FsPath:
    """Write the run folder ``run_dir`` as MCAP or CSV to ``out`` (default ``run_dir/result.FORMAT``).

    MCAP time stamps are the simulation's time (a live run's: the wall clock). Every problem (a missing
    run, a wrong file name, a missing package) is a ValueError with one line.
    """
    if fmt not in EXPORT_FORMATS:
        raise naming(ValueError, Param("fmt"), f" = {fmt!r}: allowed {', '.join(EXPORT_FORMATS)}")
    path = FsPath(out) if out is not None else FsPath(run_dir) / f"result.{fmt}"
    if path.suffix.lower() != f".{fmt}" or path.is_dir():
        raise naming(ValueError, Param("out"), f" = {path}: expected a .{fmt} file name")
    try:
        result = load_result(run_dir)
    except FileNotFoundError as exc:
        raise ValueError(str(exc)) from None
    if fmt == "csv":
        return write_csv(result, path)
    from formationlab.results.mcap import write_mcap

    return write_mcap(result, path, markers=True, flag="export --format mcap")
