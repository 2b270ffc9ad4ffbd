"""Run folders are replaced whole: a kill between any two write steps never leaves a mixed folder."""

from __future__ import annotations

import json
import multiprocessing
import os
import shutil
import signal
from pathlib import Path
from typing import Any

import pytest

from formationlab.experiments.rundir import recover, write_run
from formationlab.experiments.runner import run_scenario
from formationlab.scenarios import load_scenario

DATA = {"result.npz", "summary.json", "events.json"}


def _run(seed: int) -> tuple[Any, dict[str, Any]]:
    return run_scenario(load_scenario("sl-line-2"), rng=seed, t_final=0.5)


def _content(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in folder.iterdir()}


def _steps(target: Path, run: tuple[Any, dict[str, Any]], kill_at: int | None, count: Any) -> None:
    """In a forked child: write ``run`` into ``target``, SIGKILL before file-system step ``kill_at``."""
    seen = [0]

    def counted(fn: Any) -> Any:
        def wrapper(*args: Any, **kw: Any) -> Any:
            if kill_at is not None and seen[0] == kill_at:
                os.kill(os.getpid(), signal.SIGKILL)
            seen[0] += 1
            return fn(*args, **kw)

        return wrapper

    os.replace = counted(os.replace)  # every file of the staging folder
    os.rename = counted(os.rename)  # moving the previous run aside, renaming the stage in
    shutil.rmtree = counted(shutil.rmtree)  # removing the previous run
    write_run(*run, target, plots=False)
    count.value = seen[0]


def _child(target: Path, run: tuple[Any, dict[str, Any]], kill_at: int | None) -> tuple[int | None, int]:
    ctx = multiprocessing.get_context("fork")
    count = ctx.Value("i", -1)
    proc = ctx.Process(target=_steps, args=(target, run, kill_at, count))
    proc.start()
    proc.join(60)
    return proc.exitcode, count.value


def test_a_kill_between_any_two_write_steps_never_leaves_a_mixed_folder(tmp_path: Path) -> None:
    a, b = _run(1), _run(2)
    template = tmp_path / "template"
    write_run(*a, template, plots=True)  # the earlier run has plots; the new one has none
    old = _content(template)
    assert {"trajectories.png", *DATA} <= set(old)

    root = tmp_path / "first"
    root.mkdir()
    code, steps = _child(root / "run", b, None)
    assert code == 0
    new = _content(root / "run")
    assert set(new) == DATA
    assert steps == 4  # three files and the rename in; into an existing folder also aside and remove

    outcomes = set()
    for k in range(steps + 3):
        parent = tmp_path / f"k{k}"
        target = parent / "run"
        shutil.copytree(template, target)
        code, _ = _child(target, b, k)
        entries = {p.name for p in parent.iterdir()}
        if target.exists():
            now = _content(target)
            assert now in (old, new), f"kill at step {k}: a mixed folder"
        else:  # between the two renames: the previous run is whole, aside
            (aside,) = [p for p in parent.iterdir() if p.name.startswith(".run.old-")]
            assert _content(aside) == old
        outcomes.add("killed" if code == -signal.SIGKILL else "finished")
        recover(target)
        assert {p.name for p in parent.iterdir()} == {"run"}, f"kill at step {k}: {entries}"
        assert _content(target) in (old, new)
        write_run(*a, target, plots=False)  # the next write leaves nothing of the earlier runs
        assert set(_content(target)) == DATA
        assert json.loads((target / "summary.json").read_text(encoding="utf-8"))["seed"] == 1
        assert {p.name for p in parent.iterdir()} == {"run"}
    assert outcomes == {"killed", "finished"}


def test_a_stale_staging_folder_of_a_dead_writer_is_removed_and_a_live_one_kept(tmp_path: Path) -> None:
    target = tmp_path / "run"
    dead = tmp_path / ".run.stage-999999999-abcd"  # no such pid
    dead.mkdir()
    (dead / "summary.json").write_text("{}", encoding="utf-8")
    live = tmp_path / f".run.stage-{os.getppid()}-efgh"  # a process that is running
    live.mkdir()
    write_run(*_run(1), target, plots=False)
    names = {p.name for p in tmp_path.iterdir()}
    assert dead.name not in names
    assert live.name in names
    assert "run" in names


def test_a_failed_write_leaves_the_previous_run(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    target = tmp_path / "run"
    write_run(*_run(1), target, plots=False)
    before = _content(target)

    def broken(*args: Any, **kw: Any) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr("formationlab.experiments.rundir.save_result", broken)
    with pytest.raises(OSError, match="No space"):
        write_run(*_run(2), target, plots=False)
    assert _content(target) == before
    assert [p.name for p in tmp_path.iterdir()] == ["run"]
