"""Tampered run folders: every reading command answers exit 2 and one line naming the file, no traceback.

Real run folders (a leader-follower and a swarm built-in, two seconds each) and a sweep folder are built
once, then copied and broken in one way each: an empty or truncated ``result.npz``, missing arrays, wrong
shapes and types, NaN where none may be, times that go back, meta that is not what a run writes, and
broken ``events.json``, ``summary.json``, ``sweep.json`` and rows. ``show``, ``plot``, ``animate`` and
``export --format mcap|csv`` run on each through :func:`formationlab.cli.main`, and ``load_result`` /
``read_summary`` from Python raise a ValueError naming the file. The untampered copies pass every
command, so a validator that refuses everything fails here too.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from formationlab.cli import main
from formationlab.results.io import RunFileError, load_result, read_summary

pytestmark = pytest.mark.slow  # builds three folders (about 6 s), then about 150 quick commands

Arrays = dict[str, np.ndarray[Any, Any]]


@pytest.fixture(scope="module")
def folders(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    base = tmp_path_factory.mktemp("tampered")
    out = {"lf": base / "lf", "swarm": base / "swarm", "sweep": base / "sweep"}
    assert main(["run", "fig5.1a", "--t-final", "2", "--no-plots", "--out", str(out["lf"])]) == 0
    assert main(["run", "fig5.8a", "--t-final", "2", "--no-plots", "--out", str(out["swarm"])]) == 0
    spec = base / "s.toml"
    spec.write_text('scenario = "fig5.1a"\nseeds = "0"\n[set]\nt_final = 2\n', encoding="utf-8")
    assert main(["sweep", str(spec), "--jobs", "1", "--out", str(out["sweep"])]) == 0
    return out


# --- tampering helpers -------------------------------------------------------------------------------


def _arrays(run: Path) -> Arrays:
    with np.load(run / "result.npz", allow_pickle=False) as data:
        return {n: np.array(data[n]) for n in data.files}


def _save(run: Path, arrays: Arrays) -> None:
    np.savez_compressed(run / "result.npz", **arrays)


def _npz(edit: Callable[[Arrays], None]) -> Callable[[Path], None]:
    def tamper(run: Path) -> None:
        arrays = _arrays(run)
        edit(arrays)
        _save(run, arrays)

    return tamper


def _meta(edit: Callable[[dict[str, Any]], None]) -> Callable[[Path], None]:
    def change(arrays: Arrays) -> None:
        meta = json.loads(str(arrays["meta"]))
        edit(meta)
        arrays["meta"] = np.array(json.dumps(meta))

    return _npz(change)


def _json(name: str, edit: Callable[[Any], Any]) -> Callable[[Path], None]:
    def tamper(run: Path) -> None:
        path = run / name
        path.write_text(json.dumps(edit(json.loads(path.read_text(encoding="utf-8")))), encoding="utf-8")

    return tamper


def _text(name: str, text: str) -> Callable[[Path], None]:
    def tamper(run: Path) -> None:
        (run / name).write_text(text, encoding="utf-8")

    return tamper


def _set(arrays: Arrays, name: str, value: Any) -> None:
    arrays[name] = np.asarray(value)


def _del(arrays: Arrays, name: str) -> None:
    del arrays[name]


def _npy(run: Path) -> None:
    with open(run / "result.npz", "wb") as fh:
        np.save(fh, np.zeros(3))


def _truncate(run: Path) -> None:
    path = run / "result.npz"
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def _claims(edit: Callable[[dict[str, Any]], None]) -> Callable[[Any], Any]:
    def change(summary: Any) -> Any:
        edit(summary["claims"][0])
        return summary

    return change


def _key(mapping: Any, key: str, value: Any) -> Any:
    mapping[key] = value
    return mapping


def _drop(mapping: Any, key: str) -> Any:
    del mapping[key]
    return mapping


def _nan_at(name: str, index: tuple[int, ...]) -> Callable[[Arrays], None]:
    def edit(arrays: Arrays) -> None:
        a = arrays[name].astype(float)
        a[index] = np.nan
        arrays[name] = a

    return edit


def _obstacle(meta: dict[str, Any]) -> None:
    meta["obstacles"] = [{"shape": "circle", "center": ["forty", 0.0], "radius": 2.0}]


def _flip_t(arrays: Arrays) -> None:
    t = arrays["t"].copy()
    t[3], t[4] = t[4], t[3]
    arrays["t"] = t


# (name, folder, tampered file, how)
NPZ_CASES: list[tuple[str, str, str, Callable[[Path], None]]] = [
    # the five measured ones
    ("empty result.npz", "lf", "result.npz", _text("result.npz", "")),
    ("poses with 2 columns", "lf", "result.npz", _npz(lambda a: _set(a, "poses", a["poses"][..., :2]))),
    (
        "swarm slots of the wrong shape",
        "swarm",
        "result.npz",
        _npz(lambda a: _set(a, "slots", a["slots"][0])),
    ),
    ("footprints (1, 2)", "swarm", "result.npz", _npz(lambda a: _set(a, "footprints", a["footprints"][:1]))),
    ("obstacle with a string coordinate", "swarm", "result.npz", _meta(_obstacle)),
    # more of the archive
    ("truncated result.npz", "lf", "result.npz", _truncate),
    ("result.npz is text", "lf", "result.npz", _text("result.npz", "not an archive\n")),
    ("result.npz is one .npy array", "lf", "result.npz", _npy),
    ("poses missing", "lf", "result.npz", _npz(lambda a: _del(a, "poses"))),
    ("meta missing", "swarm", "result.npz", _npz(lambda a: _del(a, "meta"))),
    ("swarm assignment missing", "swarm", "result.npz", _npz(lambda a: _del(a, "assignment"))),
    # shapes, types and values of the arrays
    ("poses 2-D", "lf", "result.npz", _npz(lambda a: _set(a, "poses", a["poses"][:, 0]))),
    ("commands as long as t", "lf", "result.npz", _npz(lambda a: _set(a, "commands", a["poses"][..., :2]))),
    ("t one sample short", "swarm", "result.npz", _npz(lambda a: _set(a, "t", a["t"][:-1]))),
    ("t not increasing", "lf", "result.npz", _npz(_flip_t)),
    ("NaN in t", "swarm", "result.npz", _npz(_nan_at("t", (2,)))),
    ("NaN in poses", "lf", "result.npz", _npz(_nan_at("poses", (5, 1, 0)))),
    ("NaN in commands", "swarm", "result.npz", _npz(_nan_at("commands", (0, 2, 1)))),
    ("poses as text", "lf", "result.npz", _npz(lambda a: _set(a, "poses", a["poses"].astype(str)))),
    (
        "negative footprint",
        "swarm",
        "result.npz",
        _npz(lambda a: _set(a, "footprints", -a["footprints"] - 1)),
    ),
    (
        "errors of the wrong shape",
        "lf",
        "result.npz",
        _npz(lambda a: _set(a, "errors", a["errors"][:, :, :2])),
    ),
    ("lambda of the wrong shape", "lf", "result.npz", _npz(lambda a: _set(a, "lambda", a["lambda"][1:]))),
    ("frozen as numbers", "swarm", "result.npz", _npz(lambda a: _set(a, "frozen", a["frozen"] * 1.5))),
    ("saturated 2-D", "lf", "result.npz", _npz(lambda a: _set(a, "saturated", a["saturated"][..., 0]))),
    ("parent not a tree", "lf", "result.npz", _npz(lambda a: _set(a, "parent", [-1, 0, 7, 0, 0]))),
    ("parent as floats", "lf", "result.npz", _npz(lambda a: _set(a, "parent", a["parent"] + 0.5))),
    ("segments 1-D", "lf", "result.npz", _npz(lambda a: _set(a, "segments", a["segments"][:, 0]))),
    ("an extra channel of text", "swarm", "result.npz", _npz(lambda a: _set(a, "notes", ["x", "y"]))),
    # meta
    ("meta not JSON", "lf", "result.npz", _npz(lambda a: _set(a, "meta", "{scenario: fig"))),
    ("meta a list", "lf", "result.npz", _npz(lambda a: _set(a, "meta", "[1, 2]"))),
    ("meta dt as text", "lf", "result.npz", _meta(lambda m: _key(m, "dt", "0.02"))),
    ("meta dt negative", "swarm", "result.npz", _meta(lambda m: _key(m, "dt", -0.25))),
    ("meta controller unknown", "lf", "result.npz", _meta(lambda m: _key(m, "controller", "flock"))),
    ("meta controller a list", "swarm", "result.npz", _meta(lambda m: _key(m, "controller", ["swarm"]))),
    ("meta scenario a number", "lf", "result.npz", _meta(lambda m: _key(m, "scenario", 51))),
    ("meta seed as text", "swarm", "result.npz", _meta(lambda m: _key(m, "seed", "one"))),
    ("meta radius as text", "swarm", "result.npz", _meta(lambda m: _key(m, "radius", "3 m"))),
    ("meta site missing", "swarm", "result.npz", _meta(lambda m: _drop(m, "site"))),
    ("meta tolerance missing", "lf", "result.npz", _meta(lambda m: _drop(m, "tolerance"))),
    ("meta obstacle of no shape", "swarm", "result.npz", _meta(lambda m: _key(m, "obstacles", [{"r": 1}]))),
    (
        "meta polygon of two vertices",
        "lf",
        "result.npz",
        _meta(lambda m: _key(m, "obstacles", [{"shape": "polygon", "vertices": [[0, 0], [1, 1]]}])),
    ),
    ("meta provenance a list", "lf", "result.npz", _meta(lambda m: _key(m, "provenance", [1]))),
    (
        "meta overrides as text",
        "swarm",
        "result.npz",
        _meta(lambda m: _key(m["provenance"], "overrides", "dt=1")),
    ),
    (
        "meta live wall_start as text",
        "swarm",
        "result.npz",
        _meta(lambda m: _key(m, "live", {"wall_start": "x"})),
    ),
    # events.json
    ("events.json not JSON", "swarm", "events.json", _text("events.json", "[{")),
    ("events.json an object", "swarm", "events.json", _text("events.json", '{"t": 0}')),
    ("event time as text", "swarm", "events.json", _json("events.json", lambda e: [_key(e[0], "t", "0")])),
    ("event time NaN", "swarm", "events.json", _text("events.json", '[{"t": NaN, "type": "freeze"}]')),
    (
        "event robot out of range",
        "swarm",
        "events.json",
        _json("events.json", lambda e: [_key(e[0], "robots", [9])]),
    ),
    ("event of no type", "lf", "events.json", _text("events.json", '[{"t": 1.0, "robots": [0]}]')),
]

SUMMARY_CASES: list[tuple[str, str, str, Callable[[Path], None]]] = [
    ("summary.json empty", "lf", "summary.json", _text("summary.json", "")),
    ("summary.json a list", "swarm", "summary.json", _text("summary.json", "[]")),
    ("summary.json with NaN", "lf", "summary.json", _text("summary.json", '{"settle_time": NaN}')),
    ("claims an object", "lf", "summary.json", _json("summary.json", lambda s: _key(s, "claims", {"a": 1}))),
    (
        "claim threshold as text",
        "lf",
        "summary.json",
        _json("summary.json", _claims(lambda c: _key(c, "threshold", "1"))),
    ),
    (
        "claim without passed",
        "swarm",
        "summary.json",
        _json("summary.json", _claims(lambda c: _drop(c, "passed"))),
    ),
    (
        "claim compare unknown",
        "swarm",
        "summary.json",
        _json("summary.json", _claims(lambda c: _key(c, "compare", "="))),
    ),
    ("parent as text", "lf", "summary.json", _json("summary.json", lambda s: _key(s, "parent", ["a"] * 5))),
    (
        "slots of one number",
        "lf",
        "summary.json",
        _json("summary.json", lambda s: _key(s, "slots", [[1]] * 5)),
    ),
    (
        "live period as text",
        "lf",
        "summary.json",
        _json("summary.json", lambda s: _key(s, "live", {"period_ms": {"p50": "fast"}})),
    ),
]


def _row(folder: Path) -> Path:
    return next((folder / "rows").glob("*.json"))


SWEEP_CASES: list[tuple[str, str, Callable[[Path], None]]] = [
    ("sweep.json not JSON", "sweep.json", _text("sweep.json", "{")),
    ("sweep.json a list", "sweep.json", _text("sweep.json", "[]")),
    ("sweep.json runs an object", "sweep.json", _json("sweep.json", lambda r: _key(r, "runs", {}))),
    (
        "sweep.json run without key",
        "sweep.json",
        _json("sweep.json", lambda r: [_drop(r["runs"][0], "run_key"), r][1]),
    ),
    ("sweep.json varied a number", "sweep.json", _json("sweep.json", lambda r: _key(r, "varied", 3))),
    (
        "row claims_passed as text",
        "rows/",
        lambda d: _row(d).write_text(
            json.dumps(_key(json.loads(_row(d).read_text(encoding="utf-8")), "claims_passed", "x")),
            encoding="utf-8",
        ),
    ),
    (
        "row a list",
        "rows/",
        lambda d: _row(d).write_text("[1, 2]", encoding="utf-8"),
    ),
]


def _commands(run: Path) -> list[list[str]]:
    return [
        ["plot", str(run)],
        ["animate", str(run), "--max-frames", "2"],
        ["export", str(run), "--format", "mcap"],
        ["export", str(run), "--format", "csv"],
    ]


def _one_line_error(capsys: pytest.CaptureFixture[str], argv: list[str], file_name: str) -> str:
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2, (argv, err)
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, (argv, err)
    assert file_name in lines[0], (argv, lines[0])
    return lines[0]


def _copy(folders: dict[str, Path], which: str, dest: Path) -> Path:
    shutil.copytree(folders[which], dest)
    return dest


def test_untampered_folders_pass_every_command(
    folders: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for which in ("lf", "swarm"):
        run = _copy(folders, which, tmp_path / which)
        for argv in [["show", str(run)], *_commands(run)]:
            assert main(argv) == 0, (argv, capsys.readouterr().err)
        assert load_result(run).n_robots == (5 if which == "lf" else 7)
    sweep = _copy(folders, "sweep", tmp_path / "sweep")
    assert main(["show", str(sweep)]) == 0
    assert "1/1 runs finished" in capsys.readouterr().out


@pytest.mark.parametrize(("name", "which", "file_name", "tamper"), NPZ_CASES, ids=[c[0] for c in NPZ_CASES])
def test_tampered_result_or_events(
    folders: dict[str, Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    name: str,
    which: str,
    file_name: str,
    tamper: Callable[[Path], None],
) -> None:
    run = _copy(folders, which, tmp_path / "run")
    tamper(run)
    lines = {_one_line_error(capsys, argv, file_name) for argv in _commands(run)}
    assert len(lines) == 1, lines  # every reader says the same: the library's one message
    with pytest.raises(RunFileError, match=file_name.replace(".", r"\.")) as info:
        load_result(run)
    assert isinstance(info.value, ValueError)
    assert str(info.value) in lines.pop()
    # show reads only summary.json, which is untouched
    assert main(["show", str(run)]) == 0
    capsys.readouterr()


@pytest.mark.parametrize(
    ("name", "which", "file_name", "tamper"), SUMMARY_CASES, ids=[c[0] for c in SUMMARY_CASES]
)
def test_tampered_summary(
    folders: dict[str, Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    name: str,
    which: str,
    file_name: str,
    tamper: Callable[[Path], None],
) -> None:
    run = _copy(folders, which, tmp_path / "run")
    tamper(run)
    _one_line_error(capsys, ["show", str(run)], file_name)
    _one_line_error(capsys, ["show", str(run), "--json"], file_name)
    with pytest.raises(ValueError, match=r"summary\.json"):
        read_summary(run)


@pytest.mark.parametrize(("name", "file_name", "tamper"), SWEEP_CASES, ids=[c[0] for c in SWEEP_CASES])
def test_tampered_sweep_folder(
    folders: dict[str, Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    name: str,
    file_name: str,
    tamper: Callable[[Path], None],
) -> None:
    sweep = _copy(folders, "sweep", tmp_path / "sweep")
    tamper(sweep)
    _one_line_error(capsys, ["show", str(sweep)], file_name)
    _one_line_error(capsys, ["show", str(sweep), "--json"], file_name)


def test_a_genuine_bug_keeps_its_traceback(
    folders: dict[str, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The validation names bad files; it does not swallow errors of the code that reads good ones."""
    run = _copy(folders, "swarm", tmp_path / "run")

    def broken(*args: Any, **kwargs: Any) -> Any:
        raise TypeError("a bug in the writer")

    monkeypatch.setattr("formationlab.results.export.write_csv", broken)
    with pytest.raises(TypeError, match="a bug in the writer"):
        main(["export", str(run), "--format", "csv"])


# --- temporary files of killed writers ---------------------------------------------------------------


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def _leave_temp(folder: Path, name: str, pid: int, age_s: float = 0.0, tag: str = "k1ll3d") -> Path:
    """A temporary file as a writer of ``name`` with ``pid`` leaves it when killed."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f".{name}.tmp-{pid}-{tag}{Path(name).suffix}"
    path.write_bytes(b"half a file")
    if age_s:
        old = time.time() - age_s
        os.utime(path, (old, old))
    return path


def test_the_next_write_removes_the_temp_files_of_killed_writers(
    folders: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    dead = _dead_pid()
    run = _copy(folders, "swarm", tmp_path / "run")
    sweep = _copy(folders, "sweep", tmp_path / "sweep")
    cases: list[tuple[Path, str, list[str]]] = [
        (run, "animation.gif", ["animate", str(run), "--max-frames", "2"]),
        (run, "animation.html", ["animate", str(run), "--format", "html", "--max-frames", "2"]),
        (run, "result.mcap", ["export", str(run), "--format", "mcap"]),
        (run, "result.csv", ["export", str(run), "--format", "csv"]),
        (run, "trajectories.png", ["plot", str(run)]),
        # a sweep run again: its table is rewritten
        (sweep, "results.csv", ["sweep", str(tmp_path / "s.toml"), "--jobs", "1", "--out", str(sweep)]),
    ]
    shutil.copy(folders["sweep"] / "sweep.toml", tmp_path / "s.toml")
    for folder, name, argv in cases:
        stale = _leave_temp(folder, name, dead)
        other = _leave_temp(folder, "notes.txt", dead)  # any writer's, not only this file's
        busy = _leave_temp(folder, name, os.getppid())  # a writer still at work
        forgotten = _leave_temp(
            folder, name, os.getppid(), age_s=2 * 86400, tag="0ld"
        )  # its pid reused since
        unrelated = folder / ".notes.txt.tmp-backup"  # not the pattern: not ours
        unrelated.write_text("keep", encoding="utf-8")
        assert main(argv) == 0, (argv, capsys.readouterr().err)
        left = {p.name for p in folder.iterdir() if p.name.startswith(".")}
        assert stale.name not in left, argv
        assert other.name not in left, argv
        assert forgotten.name not in left, argv
        assert {busy.name, unrelated.name} <= left, argv
        busy.unlink()
        unrelated.unlink()
    capsys.readouterr()
    # the run writers: summary, result and events go through the same helper
    from formationlab.results.io import save_result

    stale = _leave_temp(run, "summary.json", dead)
    save_result(load_result(run), read_summary(run), run)
    assert not stale.exists()


def test_an_animation_killed_while_writing_leaves_a_temp_file_the_next_write_removes(
    folders: dict[str, Path], tmp_path: Path
) -> None:
    run = _copy(folders, "swarm", tmp_path / "run")
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2] / "src")}
    argv = [sys.executable, "-m", "formationlab", "animate", str(run), "--max-frames", "400", "--fps", "100"]
    proc = subprocess.Popen(argv, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    temps: list[Path] = []
    while proc.poll() is None and not temps and time.monotonic() < deadline:
        temps = list(run.glob(".animation.gif.tmp-*"))
        time.sleep(0.005)
    proc.kill()
    proc.wait()
    if not temps:
        pytest.skip("the writer finished before it could be killed")
    assert all(t.exists() for t in temps)  # kill -9: nothing of the writer ran to clean up
    assert f".tmp-{proc.pid}-" in temps[0].name
    assert main(["export", str(run), "--format", "csv"]) == 0
    assert not [t for t in temps if t.exists()]
    assert not (run / "animation.gif").exists()
