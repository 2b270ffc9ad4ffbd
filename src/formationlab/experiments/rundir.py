"""Run folders: where a run's files go, written through a staging folder so that a failure leaves none."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path as FsPath
from typing import Any

from formationlab.core.budget import check_run_size
from formationlab.results.io import PLOT_FILES, save_result
from formationlab.results.trajectory import Trajectory
from formationlab.scenarios import AnyScenario, SwarmScenario

__all__ = ["check_duration", "check_folder", "check_output_file", "write_run"]


def check_duration(scenario: AnyScenario, t_final: float) -> None:
    """ValueError (naming ``--t-final``) unless a run of ``t_final`` seconds is possible for the scenario."""
    if t_final < scenario.dt:
        raise ValueError(f"--t-final = {t_final:g}: must be >= the scenario's dt = {scenario.dt:g}")
    robots = scenario.n_vehicles if isinstance(scenario, SwarmScenario) else scenario.formation.n_robots
    try:
        check_run_size(robots, t_final, scenario.dt)
    except ValueError as exc:
        raise ValueError(f"--t-final = {t_final:g}: {exc}") from None


def check_folder(out_dir: FsPath, flag: str = "--out") -> None:
    """ValueError when ``out_dir`` or a folder above it exists and is not a folder."""
    for folder in (out_dir, *out_dir.parents):
        if folder.exists() and not folder.is_dir():
            raise ValueError(f"{flag} = {out_dir}: {folder} exists and is not a folder")


def check_output_file(path: FsPath, flag: str, suffix: str = ".png") -> None:
    """ValueError unless ``path`` can be written as a ``suffix`` file."""
    if path.suffix.lower() != suffix:
        raise ValueError(f"{flag} = {path}: expected a {suffix} file name")
    for folder in path.parents:
        if folder.exists() and not folder.is_dir():
            raise ValueError(f"{flag} = {path}: {folder} exists and is not a folder")
    if path.is_dir():
        raise ValueError(f"{flag} = {path}: is a folder")


def write_run(result: Trajectory, summary: dict[str, Any], out_dir: FsPath, *, plots: bool) -> list[FsPath]:
    """Write every output file into a staging folder first, then move them into ``out_dir``.

    A failure while writing (a full disk, a plot that cannot be drawn) leaves ``out_dir`` as it was. A run
    without plots removes the plots of an earlier run in the same folder, which would no longer match.
    """
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    stage = FsPath(tempfile.mkdtemp(prefix=f".{out_dir.name}-", dir=out_dir.parent))
    try:
        names = [p.name for p in save_result(result, summary, stage)]
        if plots:
            from formationlab.viz.plots import save_plots

            names += [p.name for p in save_plots(result, stage)]
        out_dir.mkdir(exist_ok=True)
        for name in names:
            os.replace(stage / name, out_dir / name)
        if not plots:
            for name in PLOT_FILES:
                (out_dir / name).unlink(missing_ok=True)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return [out_dir / name for name in names]
