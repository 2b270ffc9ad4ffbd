"""Run folders, replaced whole: a reader (or a crash) sees the previous run or the new one, never a mix.

:func:`write_run` writes every file into a staging folder beside the target (``.NAME.stage-PID-XXXX``),
moves a previous folder aside (``.NAME.old-PID-XXXX``), renames the staging folder into place, and only
then removes the previous one. A process killed at any point leaves the target complete (old or new) or,
between the two renames, absent with the previous run aside; the next :func:`write_run` (or
:func:`recover`) puts that back and removes the staging folders of dead processes.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import tempfile
from pathlib import Path as FsPath
from typing import Any

from formationlab._errors import Param, naming
from formationlab.core.budget import check_run_size
from formationlab.experiments.provenance import overrides_label
from formationlab.results.io import RESULT_FILE, SUMMARY_FILE, read_summary, save_result
from formationlab.results.trajectory import Trajectory
from formationlab.scenarios import AnyScenario, ScenarioError, SwarmScenario

__all__ = [
    "check_duration",
    "check_folder",
    "check_output_file",
    "check_reuse",
    "recover",
    "titled",
    "write_run",
]


def check_duration(scenario: AnyScenario, t_final: float) -> None:
    """ScenarioError (naming ``t_final``) unless a run of ``t_final`` seconds is possible for the scenario."""
    if t_final < scenario.dt:
        raise naming(
            ScenarioError, Param("t_final"), f" = {t_final:g}: must be >= the scenario's dt = {scenario.dt:g}"
        )
    robots = scenario.n_vehicles if isinstance(scenario, SwarmScenario) else scenario.formation.n_robots
    try:
        check_run_size(robots, t_final, scenario.dt)
    except ValueError as exc:
        raise naming(ScenarioError, Param("t_final"), f" = {t_final:g}: {exc}") from None


def check_folder(out_dir: FsPath) -> None:
    """ScenarioError when ``out_dir`` is empty, or it or a folder above it exists and is not a folder."""
    name = Param("out_dir")
    if not str(out_dir) or str(out_dir) == ".":
        raise naming(ScenarioError, name, f" = {str(out_dir)!r}: expected a folder name (not empty, not '.')")
    if len(FsPath(out_dir).name) > 200:
        raise naming(
            ScenarioError, name, f" = {str(out_dir)[:40]}...: the folder name is longer than 200 characters"
        )
    for folder in (out_dir, *out_dir.parents):
        if folder.exists() and not folder.is_dir():
            raise naming(ScenarioError, name, f" = {out_dir}: {folder} exists and is not a folder")


def check_reuse(out_dir: FsPath, key: str, *, force: bool) -> None:
    """ScenarioError unless ``out_dir`` may receive the run with this key.

    A new or empty folder, or one holding the same run (same ``provenance.run_key``), may; one holding
    another run only with ``force``; a folder with other files (not a run folder) never: it would be
    replaced whole.
    """
    if not out_dir.is_dir() or not any(out_dir.iterdir()):
        return
    if not (out_dir / SUMMARY_FILE).is_file() or not (out_dir / RESULT_FILE).is_file():
        raise naming(
            ScenarioError,
            Param("out_dir"),
            f" = {out_dir}: exists and is not a run folder (no {SUMMARY_FILE} and {RESULT_FILE}); "
            "a run replaces its folder whole: give a new or empty folder",
        )
    try:
        held = read_summary(out_dir).get("provenance", {}).get("run_key")
    except (ValueError, AttributeError):
        held = None
    if held != key and not force:
        raise naming(
            ScenarioError,
            Param("out_dir"),
            f" = {out_dir}: holds another run (run key {held or 'unknown'}, this one {key}); give ",
            Param("force", True),
            " to replace it, or another ",
            Param("out_dir"),
        )


def check_output_file(path: FsPath, flag: str, suffix: str = ".png") -> None:
    """ValueError unless ``path`` can be written as a ``suffix`` file."""
    if path.suffix.lower() != suffix:
        raise ValueError(f"{flag} = {path}: expected a {suffix} file name")
    for folder in path.parents:
        if folder.exists() and not folder.is_dir():
            raise ValueError(f"{flag} = {path}: {folder} exists and is not a folder")
    if path.is_dir():
        raise ValueError(f"{flag} = {path}: is a folder")


def titled(result: Trajectory) -> Trajectory:
    """The result with its overrides in the scenario name, for plot titles (``fig5.8a [dt=0.1]``)."""
    prov = result.meta.get("provenance")
    changes = dict(prov.get("overrides") or {}) if isinstance(prov, dict) else {}
    if isinstance(prov, dict) and prov.get("t_final_override") is not None:
        changes["--t-final"] = prov["t_final_override"]
    if not changes:
        return result
    return dataclasses.replace(result, scenario=f"{result.scenario} [{overrides_label(changes)}]")


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _leftovers(out_dir: FsPath, kind: str) -> list[tuple[FsPath, int]]:
    """Staging (``kind = "stage"``) or set-aside (``"old"``) folders of ``out_dir``, with the writer's pid."""
    prefix = f".{out_dir.name}.{kind}-"
    found = []
    if not out_dir.parent.is_dir():
        return []
    for entry in out_dir.parent.iterdir():
        if entry.name.startswith(prefix) and entry.is_dir() and not entry.is_symlink():
            pid_text = entry.name[len(prefix) :].partition("-")[0]
            found.append((entry, int(pid_text) if pid_text.isdigit() else -1))
    return sorted(found, key=lambda item: item[0].stat().st_mtime)


def recover(out_dir: FsPath) -> list[FsPath]:
    """Clean up after a writer of ``out_dir`` that was killed; return the folders removed or restored.

    Staging folders of processes that are gone are removed. A previous run set aside is put back when the
    target is missing (the writer died between its two renames), and removed otherwise. Folders of a
    writer still running are left alone.
    """
    touched: list[FsPath] = []
    for stage, pid in _leftovers(out_dir, "stage"):
        if not _pid_alive(pid):
            shutil.rmtree(stage, ignore_errors=True)
            touched.append(stage)
    for old, pid in reversed(_leftovers(out_dir, "old")):  # newest first
        if pid != os.getpid() and _pid_alive(pid):
            continue
        if not out_dir.exists() and any(old.iterdir()):
            os.rename(old, out_dir)
        else:
            shutil.rmtree(old, ignore_errors=True)
        touched.append(old)
    return touched


def write_run(result: Trajectory, summary: dict[str, Any], out_dir: FsPath, *, plots: bool) -> list[FsPath]:
    """Write a run folder: every file into a staging folder, then replace ``out_dir`` with one rename.

    The previous content of ``out_dir`` (a run folder; see :func:`check_reuse`) is moved aside before the
    rename and removed after it, so no file of an earlier run survives. A failure while writing (a full
    disk, a plot that cannot be drawn) leaves ``out_dir`` as it was. ``result.npz`` gets the summary's
    ``provenance`` in its meta, and the plot titles show the overrides.
    """
    out_dir = FsPath(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    recover(out_dir)
    if "provenance" in summary and "provenance" not in result.meta:
        result = dataclasses.replace(result, meta={**result.meta, "provenance": summary["provenance"]})
    pid = os.getpid()
    stage = FsPath(tempfile.mkdtemp(prefix=f".{out_dir.name}.stage-{pid}-", dir=out_dir.parent))
    aside: FsPath | None = None
    try:
        names = [p.name for p in save_result(result, summary, stage)]
        if plots:
            from formationlab.viz.plots import save_plots

            names += [p.name for p in save_plots(titled(result), stage)]
        os.chmod(stage, 0o777 & ~_umask())  # mkdtemp makes 0700; a run folder follows the umask
        if out_dir.exists():
            aside = FsPath(tempfile.mkdtemp(prefix=f".{out_dir.name}.old-{pid}-", dir=out_dir.parent))
            os.rename(out_dir, aside)  # onto the empty folder: the previous run, still whole
        os.rename(stage, out_dir)
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        if aside is not None and not out_dir.exists() and any(aside.iterdir()):
            os.rename(aside, out_dir)
        elif aside is not None:
            shutil.rmtree(aside, ignore_errors=True)
        raise
    if aside is not None:
        shutil.rmtree(aside, ignore_errors=True)
    return [out_dir / name for name in names]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
