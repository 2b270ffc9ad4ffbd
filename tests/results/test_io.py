"""Run folders on disk (formationlab.results.io): result.npz, summary.json, events.json."""

import json

import numpy as np
import pytest

from formationlab.results.io import (
    EVENTS_FILE,
    RESULT_FILE,
    SUMMARY_FILE,
    atomic_write,
    load_result,
    save_result,
)
from formationlab.results.summary import summarize


def test_save_and_load_round_trip(tmp_path, toy_trajectory):
    r = toy_trajectory([1.0, 0.05, 0.01])
    paths = save_result(r, summarize(r), tmp_path)
    assert sorted(p.name for p in paths) == sorted([RESULT_FILE, SUMMARY_FILE, EVENTS_FILE])
    assert sorted(p.name for p in paths) == ["events.json", "result.npz", "summary.json"]
    back = load_result(tmp_path)
    for name in ("t", "poses", "commands", "footprints"):
        np.testing.assert_array_equal(getattr(back, name), getattr(r, name), err_msg=name)
    assert set(back.channels) == set(r.channels)
    for name in r.channels:
        np.testing.assert_array_equal(back[name], r[name], err_msg=name)
    assert back.scenario == "toy"
    assert back.seed == r.seed
    assert back.dt == r.dt
    assert back.controller == "leader-follower"
    assert back.meta["tolerance"] == r.meta["tolerance"]
    assert back.events == r.events == []
    assert json.loads((tmp_path / EVENTS_FILE).read_text(encoding="utf-8")) == []
    assert summarize(back) == summarize(r)
    assert not list(tmp_path.glob(".*"))  # no temporary files left


def test_lambda_is_saved_under_its_file_name(tmp_path, toy_trajectory):
    r = toy_trajectory([1.0, 0.05, 0.01])
    save_result(r, summarize(r), tmp_path)
    with np.load(tmp_path / RESULT_FILE, allow_pickle=False) as data:
        assert "lambda" in data.files
        assert "lam" not in data.files
        np.testing.assert_array_equal(data["lambda"], r["lam"])


def test_atomic_write_leaves_old_file_on_failure(tmp_path):
    target = tmp_path / "x.json"
    target.write_text("old")

    def boom(tmp):
        tmp.write_text("half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        atomic_write(target, boom)
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["x.json"]


def test_load_result_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"result\.npz"):
        load_result(tmp_path)
    np.savez(tmp_path / "result.npz", t=np.zeros(3))
    with pytest.raises(ValueError, match="missing"):
        load_result(tmp_path)
