"""Sweeps: the same table whichever executor, job count or order; kill -9 and resume; the sweep file."""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from formationlab.cli import main
from formationlab.cli.sweep import format_sweep
from formationlab.experiments.sweep import (
    execute,
    load_sweep,
    read_sweep,
    run_sweep,
    sweep_spec,
)
from formationlab.scenarios import ScenarioError

SRC = Path(__file__).resolve().parents[2] / "src"
SPEC = """\
scenario = "fig5.1a"
seeds = "0-2"
[set]
t_final = 2
[grid]
"gains.lambda_x" = [0.5, 1.0]
"""


def _cli(cwd: Path, *argv: str, timeout: float = 240) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(SRC)}
    return subprocess.run(
        [sys.executable, "-m", "formationlab", *argv],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
        check=False,
    )


def _spec_file(tmp_path: Path, text: str = SPEC, name: str = "s.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.slow  # three executors, about 13 s
def test_jobs_1_jobs_2_and_dask_give_the_same_table(tmp_path: Path) -> None:
    pytest.importorskip("distributed")
    _spec_file(tmp_path)
    tables = {}
    for label, extra in (("j1", ["--jobs", "1"]), ("j2", ["--jobs", "2"]), ("dask", ["--executor", "dask"])):
        proc = _cli(tmp_path, "sweep", "s.toml", "--out", label, "--jobs", "2", *extra)
        assert proc.returncode == 0, proc.stderr
        assert "Traceback" not in proc.stderr
        tables[label] = (tmp_path / label / "results.csv").read_text(encoding="utf-8")
    assert tables["j1"] == tables["j2"] == tables["dask"]
    lines = tables["j1"].splitlines()
    assert len(lines) == 1 + 6
    header = lines[0].split(",")
    assert header[:6] == ["run", "run_key", "folder", "gains.lambda_x", "seed", "n_robots"]
    assert "iae" in header
    assert "claim:C5.1-1" in header
    # the setting that makes the comparison fail: another seed list is another table
    _spec_file(tmp_path, SPEC.replace('"0-2"', '"1-3"'), "other.toml")
    assert _cli(tmp_path, "sweep", "other.toml", "--out", "other", "--jobs", "1").returncode == 0
    assert (tmp_path / "other" / "results.csv").read_text(encoding="utf-8") != tables["j1"]


def test_a_row_equals_formationlab_run_with_its_seed_and_overrides(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    spec = sweep_spec("fig5.1a", [{"gains.lambda_x": 1.0}], [5], base={"t_final": 2})
    outcome = run_sweep(spec, tmp_path / "sw", jobs=1)
    (row,) = outcome.rows
    argv = ["run", "fig5.1a", "--seed", "5", "--set", "t_final=2", "--set", "gains.lambda_x=1.0"]
    assert main([*argv, "--out", str(tmp_path / "solo"), "--no-plots"]) == 0
    capsys.readouterr()
    with (
        np.load(tmp_path / "sw" / row["folder"] / "result.npz") as a,
        np.load(tmp_path / "solo" / "result.npz") as b,
    ):
        assert sorted(a.files) == sorted(b.files)
        for name in a.files:
            assert a[name].tobytes() == b[name].tobytes(), name
    solo = json.loads((tmp_path / "solo" / "summary.json").read_text(encoding="utf-8"))
    assert row["iae"] == solo["iae"]
    assert row["run_key"] == solo["provenance"]["run_key"]
    # the default folder of that run has the same name as the row's folder
    assert row["folder"].split("/")[-1] == f"fig5.1a-s5-{row['folder'].split('-')[-1]}"


def test_the_order_of_the_runs_does_not_change_them() -> None:
    spec = sweep_spec("fig5.8a", [{}, {"formation.pattern": "column"}], [1, 2], base={"t_final": 3})
    forward = {t.index: s for t, (_, s) in execute(spec.tasks)}
    backward = {t.index: s for t, (_, s) in execute(list(reversed(spec.tasks)))}
    assert forward == backward
    assert forward[0] != forward[1]  # the seeds matter: the check can fail


def test_derived_seeds_are_keyed_by_the_replicate_not_the_order() -> None:
    a = sweep_spec("fig5.1a", [{"dt": 0.02}, {"dt": 0.01}], {"count": 3, "key": 7}, base={"t_final": 1})
    b = sweep_spec("fig5.1a", [{"dt": 0.01}, {"dt": 0.02}], {"count": 3, "key": 7}, base={"t_final": 1})
    seeds_a = {(t.overrides["dt"], t.seed) for t in a.tasks}
    assert seeds_a == {(t.overrides["dt"], t.seed) for t in b.tasks}
    assert [t.seed for t in a.tasks[:3]] == [t.seed for t in a.tasks[3:]]  # common random numbers
    assert len({t.seed for t in a.tasks}) == 3
    other = sweep_spec("fig5.1a", [{}], {"count": 3, "key": 8}, base={"t_final": 1})
    assert {t.seed for t in other.tasks}.isdisjoint({t.seed for t in a.tasks})
    per = sweep_spec("fig5.1a", [{"dt": 0.02}, {"dt": 0.01}], {"count": 3, "per_case": True})
    assert [t.seed for t in per.tasks[:3]] != [t.seed for t in per.tasks[3:]]


def _rows(folder: Path) -> int:
    return len(list((folder / "rows").glob("*.json"))) if (folder / "rows").is_dir() else 0


@pytest.mark.slow  # several killed sweeps, about 14 s
def test_kill_9_at_random_moments_then_resume_equals_an_uninterrupted_sweep(tmp_path: Path) -> None:
    text = SPEC.replace('"0-2"', '"0-5"')  # 12 runs
    _spec_file(tmp_path, text)
    assert _cli(tmp_path, "sweep", "s.toml", "--out", "whole", "--jobs", "1").returncode == 0
    whole = (tmp_path / "whole" / "results.csv").read_text(encoding="utf-8")
    rng = random.Random(12)
    env = {**os.environ, "PYTHONPATH": str(SRC)}
    kills = 0
    for _ in range(3):
        target = rng.randint(1, 11)
        proc = subprocess.Popen(
            [sys.executable, "-m", "formationlab", "sweep", "s.toml", "--out", "cut", "--jobs", "2"],
            cwd=tmp_path,
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
        )
        deadline = time.monotonic() + 120
        while proc.poll() is None and _rows(tmp_path / "cut") < target and time.monotonic() < deadline:
            time.sleep(0.01)
        time.sleep(rng.uniform(0.0, 0.3))  # somewhere inside the next run or write
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            kills += 1
        proc.wait()
    assert kills >= 2
    done = _cli(tmp_path, "sweep", "s.toml", "--out", "cut", "--jobs", "2")
    assert done.returncode == 0, done.stderr
    assert "skipped" in done.stdout
    assert (tmp_path / "cut" / "results.csv").read_text(encoding="utf-8") == whole
    runs = sorted(p.name for p in (tmp_path / "cut" / "runs").iterdir())
    assert len(runs) == 12
    assert not [n for n in runs if n.startswith(".")]  # no staging folder left
    assert _rows(tmp_path / "cut") == 12


def test_a_sweep_folder_refuses_another_spec_unless_force(tmp_path: Path) -> None:
    spec = sweep_spec("fig5.1a", [{}], [0, 1], base={"t_final": 1})
    run_sweep(spec, tmp_path / "sw")
    again = run_sweep(spec, tmp_path / "sw")
    assert (again.ran, again.skipped) == (0, 2)
    other = sweep_spec("fig5.1a", [{}], [0, 2], base={"t_final": 1})
    with pytest.raises(
        ScenarioError,
        match=r"out_dir = .*: holds another sweep.*give force=True to start it over, or another out_dir",
    ):
        run_sweep(other, tmp_path / "sw")
    forced = run_sweep(other, tmp_path / "sw", force=True)
    assert (forced.ran, forced.skipped) == (2, 0)
    assert [r["seed"] for r in forced.rows] == [0, 2]
    assert len(list((tmp_path / "sw" / "runs").iterdir())) == 2  # the old runs went with the old spec


def test_show_prints_the_table_grouped_by_the_varied_fields_at_80_columns(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _spec_file(tmp_path, SPEC + '"tuning.mode" = ["fixed", "literal"]\n')
    spec = load_sweep(path)
    assert spec.varied == ["gains.lambda_x", "tuning.mode"]
    run_sweep(spec, tmp_path / "sw")
    assert main(["show", str(tmp_path / "sw")]) == 0
    out = capsys.readouterr().out
    lines = out.splitlines()
    assert max(len(line) for line in lines) <= 80
    assert "12/12 runs finished" in lines[0]
    assert "gains.lambda_x=0.5, tuning.mode=literal" in lines
    assert sum(line.strip().startswith("median") for line in lines) == 4
    record, rows = read_sweep(tmp_path / "sw")
    narrow = format_sweep(record, rows, width=40)
    assert max(len(line) for line in narrow) <= 40
    assert any("more column(s)" in line for line in narrow)


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ('scenario = "fig5.1a"\nseeds = "0-2"\nbogus = 1\n', "bogus: unknown field"),
        ('scenario = "fig5.1a"\nseeds = "2-0"\n', "seeds = '2-0': empty range"),
        ('scenario = "fig5.1a"\nseeds = [1, 1]\n', "seeds = [1, 1]"),
        ('scenario = "fig5.1a"\n', "seeds = (missing)"),
        ('scenario = "nope"\nseeds = "0"\n', "not a built-in scenario"),
        ('scenario = "fig5.1a"\nseeds = "0"\n[grid]\n"gains.lambda_x" = [0.5, -1]\n', "gains.lambda_x = -1"),
        ('scenario = "fig5.1a"\nseeds = "0"\n[grid]\n"dt" = 0.1\n', "grid.dt = 0.1"),
        ('scenario = "fig5.1a"\nseeds = {count = 0}\n', "seeds.count = 0"),
        ('scenario = "fig5.1a"\nseeds = "0"\n[set]\ndt = 0.02\n[grid]\ndt = [0.01]\n', "dt is also in [set]"),
    ],
)
def test_bad_sweep_files_are_exit_2_naming_the_field(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, fragment: str
) -> None:
    path = _spec_file(tmp_path, text)
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert fragment in err, err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


@pytest.mark.slow  # starts a scheduler and workers, about 25 s
def test_an_existing_dask_cluster_by_its_scheduler_address(tmp_path: Path) -> None:
    """``--scheduler tcp://HOST:PORT``: a cluster that was running before the sweep (here on loopback)."""
    distributed = pytest.importorskip("distributed")
    _spec_file(tmp_path)
    assert _cli(tmp_path, "sweep", "s.toml", "--out", "j1", "--jobs", "1").returncode == 0
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address="127.0.0.1:0", processes=True
    ) as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tcp://127.0.0.1:")
        proc = _cli(
            tmp_path, "sweep", "s.toml", "--out", "remote", "--executor", "dask", "--scheduler", address
        )
    assert proc.returncode == 0, proc.stderr
    table = (tmp_path / "remote" / "results.csv").read_text(encoding="utf-8")
    assert table == (tmp_path / "j1" / "results.csv").read_text(encoding="utf-8")
    # and a scheduler that is not there is a one-line exit 2, not a hang
    proc = _cli(
        tmp_path, "sweep", "s.toml", "--out", "none", "--executor", "dask", "--scheduler", "tcp://127.0.0.1:9"
    )
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr


def _grid(n_fields: int, n_values: int) -> str:
    fields = ["gains.lambda_x", "gains.lambda_y", "formation.spacing", "tolerance", "bounds.v_max"]
    rows = [
        f'"{f}" = [{", ".join(f"{1.0 + 0.01 * i:.2f}" for i in range(n_values))}]' for f in fields[:n_fields]
    ]
    return "[grid]\n" + "\n".join(rows) + "\n"


def test_a_huge_sweep_is_refused_by_its_count_before_anything_is_expanded(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    def expanded(*args: object, **kwargs: object) -> None:
        raise AssertionError("the sweep was expanded before its size was checked")

    monkeypatch.setattr("formationlab.experiments.sweepfile.sweep_spec", expanded)
    path = _spec_file(tmp_path, 'scenario = "fig5.1a"\nseeds = "0-99"\n' + _grid(5, 10))
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1
    assert "s.toml: 10000000 runs (grid 10 x 10 x 10 x 10 x 10 (5 fields) x 100 seeds)" in err, err
    assert "at most 10000 allowed (max_runs = N" in err
    assert "Traceback" not in err
    assert not (tmp_path / "out").exists()
    # the count of a seed table and of [[cases]] too; and a seed range far beyond any list
    text = 'scenario = "fig5.1a"\nseeds = {count = 100000}\n[[cases]]\ndt = 0.01\n[[cases]]\ndt = 0.02\n'
    with pytest.raises(ScenarioError, match=r"200000 runs \(2 cases x 100000 seeds\)"):
        load_sweep(_spec_file(tmp_path, text))
    with pytest.raises(ScenarioError, match=r"1000000000000 runs \(1000000000000 seeds\)"):
        load_sweep(_spec_file(tmp_path, 'scenario = "fig5.1a"\nseeds = "0-999999999999"\n'))


def test_max_runs_in_the_sweep_file_moves_the_limit(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match=r"6 runs \(grid 2 \(1 field\) x 3 seeds\); at most 5 allowed"):
        load_sweep(_spec_file(tmp_path, "max_runs = 5\n" + SPEC))
    assert len(load_sweep(_spec_file(tmp_path, "max_runs = 6\n" + SPEC)).tasks) == 6
    for bad, shown in (("0", "0"), ("100001", "100001"), ("true", "True"), ('"many"', "'many'")):
        with pytest.raises(ScenarioError, match=rf"max_runs = {shown}: expected an integer in 1\.\.100000"):
            load_sweep(_spec_file(tmp_path, f"max_runs = {bad}\n" + SPEC))
    # the Python API has the same limit
    with pytest.raises(ScenarioError, match=r"3 runs \(1 case x 3 seeds\); at most 2 allowed"):
        sweep_spec("fig5.1a", [{}], [0, 1, 2], max_runs=2)


@pytest.mark.slow
def test_dask_starts_no_more_workers_than_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    distributed = pytest.importorskip("distributed")
    started: list[int] = []

    class Counted(distributed.LocalCluster):  # type: ignore[misc, name-defined]
        def __init__(self, *args: object, **kwargs: object) -> None:
            super().__init__(*args, **kwargs)
            started.append(len(self.workers))

    monkeypatch.setattr(distributed, "LocalCluster", Counted)
    spec = sweep_spec("fig5.1a", [{}], [0, 1], base={"t_final": 1})
    # dask's default web port taken (as by another cluster on the machine): its warning would be an error
    # here (filterwarnings = error), so the cluster's web server must not ask for it
    import socket

    with socket.socket() as taken:
        try:
            taken.bind(("127.0.0.1", 8787))
            taken.listen()
        except OSError:
            pass  # already taken by someone else: the same situation
        done = sorted(t.index for t, _ in execute(spec.tasks, jobs=8, executor="dask"))
    assert done == [0, 1]
    assert started == [2]  # --jobs 8, two runs: two workers
    assert list(execute([], jobs=8, executor="dask")) == []
    assert started == [2]  # nothing to run: no cluster at all
