"""The command-line interface (formationlab.cli), in process and as a subprocess."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from formationlab.cli import main
from formationlab.results.io import EVENTS_FILE, RESULT_FILE, SUMMARY_FILE
from formationlab.results.summary import SUMMARY_KEYS
from formationlab.scenarios import builtin_names, builtin_text, parse_scenario

PNG_FILES = {"trajectories.png", "errors.png"}
DATA_FILES = {RESULT_FILE, SUMMARY_FILE, EVENTS_FILE}  # events.json in every run folder, leader-follower too
RUN_FILES = DATA_FILES | PNG_FILES
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
NPZ_KEYS = {"t", "poses", "commands", "errors", "parent", "offsets", "margin"}
CLAIM_KEYS = {"id", "text", "passed", "value", "threshold"}
ERROR_PREFIX = "formationlab: error:"


def _main(capsys: pytest.CaptureFixture[str], *argv: str | Path) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def _snapshot(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def _load(run_dir: Path) -> tuple[dict[str, np.ndarray], dict[str, object]]:
    with np.load(run_dir / "result.npz", allow_pickle=False) as data:
        arrays = {k: np.array(data[k]) for k in data.files}
    summary = json.loads((run_dir / "summary.json").read_text(encoding="utf-8"))
    return arrays, summary


def _user_file(tmp_path: Path, old: str, new: str, name: str = "user.toml") -> Path:
    """An exported built-in scenario with exactly one edit, written to ``tmp_path / name``."""
    text = builtin_text("sl-line-2")
    assert text.count(old) == 1
    path = tmp_path / name
    path.write_text(text.replace(old, new), encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One full run of sl-line-2 (5 s, with plots), shared by the read-only tests."""
    out = tmp_path_factory.mktemp("run") / "sl-line-2"
    assert main(["run", "sl-line-2", "--out", str(out), "--t-final", "5"]) == 0
    return out


# --- list and export -------------------------------------------------------------------------------


def test_list(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = _main(capsys, "list")
    assert code == 0
    assert err == ""
    for name in builtin_names():
        assert name in out
    assert "5.1(a)" in out  # the figure column


@pytest.mark.parametrize("name", builtin_names())
def test_export(capsys: pytest.CaptureFixture[str], name: str) -> None:
    code, out, err = _main(capsys, "export", name)
    assert code == 0
    assert err == ""
    assert out == builtin_text(name)
    assert parse_scenario(out, default_name="mine").name == "mine"  # a copy is named after its file


# --- run -------------------------------------------------------------------------------------------


def test_run_writes_exactly_the_run_files(run_dir: Path) -> None:
    assert {p.name for p in run_dir.iterdir()} == RUN_FILES
    for name in PNG_FILES:
        assert (run_dir / name).read_bytes().startswith(PNG_MAGIC)
    assert json.loads((run_dir / EVENTS_FILE).read_text(encoding="utf-8")) == []  # no safety filter


def test_run_result_arrays(run_dir: Path) -> None:
    arrays, _ = _load(run_dir)
    assert set(arrays) >= NPZ_KEYS
    t = arrays["t"]
    n_steps = round(5 / 0.02)
    T, N = n_steps + 1, 5
    assert t.shape == (T,)
    assert t[0] == 0.0
    assert t[-1] == pytest.approx(5.0)
    np.testing.assert_allclose(np.diff(t), 0.02)
    assert arrays["poses"].shape == (T, N, 3)
    assert arrays["commands"].shape == (T - 1, N, 2)
    assert arrays["errors"].shape == (T, N, 3)
    assert arrays["parent"].shape == (N,)
    assert arrays["offsets"].shape == (N, 4)
    assert arrays["margin"].shape == (T, N)
    np.testing.assert_array_equal(arrays["parent"], [-1, 0, 0, 0, 0])
    # The leader has no parent: its rows are NaN, the followers' are finite.
    assert np.all(np.isnan(arrays["errors"][:, 0]))
    assert np.all(np.isnan(arrays["offsets"][0]))
    assert np.all(np.isnan(arrays["margin"][:, 0]))
    assert np.all(np.isfinite(arrays["errors"][:, 1:]))
    assert np.all(np.isfinite(arrays["offsets"][1:]))
    assert np.all(np.isfinite(arrays["margin"][:, 1:]))
    assert np.all(np.isfinite(arrays["poses"]))
    assert np.all(np.isfinite(arrays["commands"]))
    # sl-line-2 offsets (H, K, L, R) = (1, j, 1, 0); the leader starts at the file's pose.
    np.testing.assert_allclose(arrays["offsets"][1:], [[1, j, 1, 0] for j in range(1, 5)])
    np.testing.assert_allclose(arrays["poses"][0, 0], [0.0, 0.0, 0.0])


def test_run_summary(run_dir: Path) -> None:
    _, summary = _load(run_dir)
    assert set(summary) >= set(SUMMARY_KEYS["leader-follower"])
    assert summary["controller"] == "leader-follower"
    assert summary["scenario"] == "sl-line-2"
    assert summary["seed"] == 1  # the file's seed
    assert summary["n_robots"] == 5
    assert summary["dt"] == 0.02
    assert summary["t_final"] == pytest.approx(5.0)
    assert isinstance(summary["zero_dynamics_violations"], int)
    assert 0.0 <= summary["saturated_fraction"] <= 1.0
    assert summary["min_separation"] > 0
    if summary["settle_time"] is not None:
        assert 0.0 <= summary["settle_time"] <= 5.0
        assert summary["max_error_after_settle"] < 0.05  # the file's tolerance
        assert summary["rms_error_after_settle"] <= summary["max_error_after_settle"]
    claims = summary["claims"]
    assert isinstance(claims, list)
    assert [c["id"] for c in claims] == ["slots", "apart"]
    for c in claims:
        assert set(c) >= CLAIM_KEYS
        assert isinstance(c["passed"], bool)
        assert c["threshold"] == {"slots": 0.05, "apart": 0.9}[c["id"]]
        below = c["value"] is not None and c["value"] < c["threshold"]
        assert c["passed"] == (below if c["compare"] == "<" else c["value"] is not None and not below)


def test_run_prints_summary_and_written_files(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out_dir = tmp_path / "out"
    code, out, _ = _main(capsys, "run", "sl-line-2", "--out", out_dir, "--t-final", "3", "--no-plots")
    assert code == 0
    assert "settle_time" in out
    assert "slots" in out  # the claim's id
    assert "wrote" in out
    assert "summary.json" in out


def test_run_no_plots(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out_dir = tmp_path / "out"
    code, _, _ = _main(capsys, "run", "sl-line-2", "--out", out_dir, "--t-final", "3", "--no-plots")
    assert code == 0
    assert {p.name for p in out_dir.iterdir()} == DATA_FILES


def test_run_default_out_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    code, _, _ = _main(capsys, "run", "sl-line-2", "--seed", "4", "--t-final", "3", "--no-plots")
    assert code == 0
    (folder,) = (tmp_path / "runs").iterdir()  # --t-final changes the run: its hash is in the name
    assert re.fullmatch(r"sl-line-2-s4-[0-9a-f]{6}", folder.name)
    assert {p.name for p in folder.iterdir()} == DATA_FILES
    code, _, _ = _main(capsys, "run", "sl-line-2", "--seed", "4", "--set", "t_final=3", "--no-plots")
    assert code == 0
    assert len(list((tmp_path / "runs").iterdir())) == 2  # --set t_final=3: another hash


def test_run_seed(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    def run(seed: str | None, out: str) -> tuple[dict[str, np.ndarray], dict[str, object]]:
        argv = ["run", "sl-line-2", "--out", tmp_path / out, "--t-final", "3", "--no-plots"]
        if seed is not None:
            argv += ["--seed", seed]
        assert _main(capsys, *argv)[0] == 0
        return _load(tmp_path / out)

    a_default, s_default = run(None, "default")
    a2, s2 = run("2", "s2")
    a2_again, _ = run("2", "s2-again")
    a3, s3 = run("3", "s3")
    assert s_default["seed"] == 1
    assert s2["seed"] == 2
    assert s3["seed"] == 3
    p_default, p2, p3 = a_default["poses"][0], a2["poses"][0], a3["poses"][0]
    np.testing.assert_array_equal(p2[0], p3[0])  # the leader's start pose is the file's
    assert not np.allclose(p2[1:], p3[1:])
    assert not np.allclose(p2[1:], p_default[1:])
    np.testing.assert_array_equal(a2["poses"], a2_again["poses"])  # a seed reproduces the run


def test_run_user_toml(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, exported, _ = _main(capsys, "export", "sl-line-2")
    assert code == 0
    edited = (
        exported.replace('# name = "sl-line-2"', 'name = "my-line"')
        .replace("n_followers = 4", "n_followers = 2")
        .replace("seed = 1", "seed = 7")
    )
    assert edited.count("my-line") == 1
    user = tmp_path / "mine.toml"
    user.write_text(edited, encoding="utf-8")
    out_dir = tmp_path / "out"
    code, _, _ = _main(capsys, "run", user, "--out", out_dir, "--t-final", "3")
    assert code == 0
    assert {p.name for p in out_dir.iterdir()} == RUN_FILES
    arrays, summary = _load(out_dir)
    assert summary["scenario"] == "my-line"
    assert summary["seed"] == 7
    assert summary["n_robots"] == 3
    assert arrays["poses"].shape[1:] == (3, 3)
    np.testing.assert_array_equal(arrays["parent"], [-1, 0, 0])


def test_run_refuses_a_folder_that_is_not_a_run_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # a run replaces its folder whole, so a folder with other files is refused, even with --force
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    (out_dir / "notes.txt").write_text("keep me", encoding="utf-8")
    for force in ([], ["--force"]):
        argv = ["run", "sl-line-2", "--out", out_dir, "--t-final", "3", "--no-plots", *force]
        code, _, err = _main(capsys, *argv)
        assert code == 2
        assert "not a run folder" in err
    assert {p.name for p in out_dir.iterdir()} == {"notes.txt"}
    assert (out_dir / "notes.txt").read_text(encoding="utf-8") == "keep me"
    out_dir.joinpath("notes.txt").unlink()  # an empty folder is fine
    assert _main(capsys, "run", "sl-line-2", "--out", out_dir, "--t-final", "3", "--no-plots")[0] == 0


def test_run_replaces_the_same_run_and_needs_force_for_another(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out_dir = tmp_path / "out"
    argv = ["run", "sl-line-2", "--out", out_dir, "--t-final", "3", "--no-plots"]
    assert _main(capsys, *argv)[0] == 0
    assert _main(capsys, *argv)[0] == 0  # the same run again: replaced
    code, _, err = _main(capsys, *argv, "--set", "dt=0.01")
    assert code == 2
    assert "holds another run" in err
    assert "--force" in err
    _, summary = _load(out_dir)
    assert summary["provenance"]["overrides"] == {}
    assert _main(capsys, *argv, "--set", "dt=0.01", "--force")[0] == 0
    _, summary = _load(out_dir)
    assert summary["provenance"]["overrides"] == {"dt": 0.01}


def test_run_files_respect_umask(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out_dir = tmp_path / "out"
    previous = os.umask(0o022)  # a fixed umask, so that 0600 cannot pass by chance (umask 077)
    try:
        code, _, _ = _main(capsys, "run", "sl-line-2", "--out", out_dir, "--t-final", "3")
    finally:
        os.umask(previous)
    assert code == 0
    for name in RUN_FILES:
        assert (out_dir / name).stat().st_mode & 0o777 == 0o644, name


# --- run --check -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("threshold", "check", "expected_code", "passed"),
    [
        pytest.param("1e-12", True, 1, False, id="unmeetable-check"),
        pytest.param("1e-12", False, 0, False, id="unmeetable-no-check"),
        pytest.param("1e6", True, 0, True, id="met-check"),
    ],
)
def test_run_check(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    threshold: str,
    check: bool,
    expected_code: int,
    passed: bool,
) -> None:
    user = _user_file(tmp_path, "threshold = 0.05", f"threshold = {threshold}")
    out_dir = tmp_path / "out"
    # 20 s: long enough for the "apart" claim (the robots start up to 0.5 m off their slots 1 m apart)
    argv = ["run", str(user), "--out", str(out_dir), "--t-final", "20", "--no-plots"]
    code, out, _ = _main(capsys, *argv, *(["--check"] if check else []))
    assert code == expected_code
    _, summary = _load(out_dir)
    claim, apart = summary["claims"]
    assert apart["id"] == "apart"
    assert apart["passed"]
    assert claim["id"] == "slots"
    assert claim["threshold"] == float(threshold)
    assert claim["passed"] is passed
    assert claim["value"] is not None
    assert claim["value"] > 0
    assert ("FAIL" in out) is not passed


def test_run_check_builtin_fails_when_cut_short(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # 3 s is far too short for sl-line-2's 5 cm final-slot claim.
    argv = ["run", "sl-line-2", "--out", tmp_path / "out", "--t-final", "3", "--no-plots", "--check"]
    code, _, _ = _main(capsys, *argv)
    assert code == 1


# --- show and plot ---------------------------------------------------------------------------------


def test_show(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out_dir = tmp_path / "fig"
    assert _main(capsys, "run", "fig5.1a", "--out", out_dir, "--t-final", "3", "--no-plots")[0] == 0
    before = _snapshot(out_dir)
    code, out, err = _main(capsys, "show", out_dir)
    assert code == 0
    assert err == ""
    assert "C5.1-1" in out
    assert "C5.1-2" in out
    assert "fig5.1a" in out
    assert "n/a" in out  # no turn within 3 s: the turn claim has no value
    assert "FAIL" in out
    assert _snapshot(out_dir) == before


def test_show_shared_run(run_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _main(capsys, "show", run_dir)
    assert code == 0
    assert "slots" in out
    assert "sl-line-2" in out
    # the formation table: one row per robot with its parent and slot (H - L, K - R); sl-line-2 puts
    # follower 3 abreast of the leader at (0, 3)
    row = next(line for line in out.splitlines() if line.replace("│", " ").split()[:2] == ["3", "0"])
    assert row.replace("│", " ").split()[-2:] == ["0", "3"]


def test_plot_rewrites_pngs(run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    copy = tmp_path / "copy"
    shutil.copytree(run_dir, copy)
    for name in PNG_FILES:
        (copy / name).unlink()
    data = {name: (copy / name).read_bytes() for name in DATA_FILES}
    code, out, err = _main(capsys, "plot", copy)
    assert code == 0
    assert err == ""
    assert "trajectories.png" in out
    assert {p.name for p in copy.iterdir()} == RUN_FILES
    for name in PNG_FILES:
        assert (copy / name).read_bytes().startswith(PNG_MAGIC)
        assert (copy / name).stat().st_size > 1000
    assert {name: (copy / name).read_bytes() for name in DATA_FILES} == data


def test_plot_after_no_plots(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out_dir = tmp_path / "out"
    assert _main(capsys, "run", "sl-line-2", "--out", out_dir, "--t-final", "3", "--no-plots")[0] == 0
    assert _main(capsys, "plot", out_dir)[0] == 0
    assert {p.name for p in out_dir.iterdir()} == RUN_FILES


# --- bad input -------------------------------------------------------------------------------------

# A case sets up what it needs under tmp_path and returns (argv, fragments the error line must contain).
# "OUT" in argv stands for tmp_path / "out", which must not exist afterwards.
Setup = Callable[[Path], tuple[list[str], list[str]]]


def _unknown_name(tmp: Path) -> tuple[list[str], list[str]]:
    return ["run", "no-such-scenario", "--out", "OUT"], ["no-such-scenario", "built-in"]


def _missing_file(tmp: Path) -> tuple[list[str], list[str]]:
    path = tmp / "missing.toml"
    return ["run", str(path), "--out", "OUT"], [str(path), "no such file"]


def _malformed_toml(tmp: Path) -> tuple[list[str], list[str]]:
    path = _user_file(tmp, "dt = 0.02", "dt = = 0.02", "broken.toml")
    return ["run", str(path), "--out", "OUT"], [str(path), "invalid TOML"]


def _bad_field(tmp: Path) -> tuple[list[str], list[str]]:
    path = _user_file(tmp, "lambda_x = 0.5", "lambda_x = -0.5", "bad.toml")
    return ["run", str(path), "--out", "OUT"], [str(path), "gains.lambda_x = -0.5"]


def _args(*argv: str, fragments: tuple[str, ...] = ()) -> Setup:
    return lambda tmp: (list(argv), list(fragments))


def _show_missing(tmp: Path) -> tuple[list[str], list[str]]:
    return ["show", str(tmp / "nowhere")], [str(tmp / "nowhere"), "summary.json"]


def _show_bad_json(tmp: Path) -> tuple[list[str], list[str]]:
    (tmp / "run").mkdir()
    (tmp / "run" / "summary.json").write_text("{not json", encoding="utf-8")
    return ["show", str(tmp / "run")], [str(tmp / "run" / "summary.json"), "JSON"]


def _plot_without_npz(tmp: Path) -> tuple[list[str], list[str]]:
    (tmp / "empty").mkdir()
    return ["plot", str(tmp / "empty")], [str(tmp / "empty" / "result.npz")]


def _plot_missing(tmp: Path) -> tuple[list[str], list[str]]:
    return ["plot", str(tmp / "nowhere")], ["result.npz"]


def _out_is_file(tmp: Path) -> tuple[list[str], list[str]]:
    path = tmp / "taken"
    path.write_text("not a folder", encoding="utf-8")
    return ["run", "sl-line-2", "--out", str(path), "--t-final", "3"], [str(path), "not a folder"]


def _out_below_file(tmp: Path) -> tuple[list[str], list[str]]:
    path = tmp / "taken"
    path.write_text("not a folder", encoding="utf-8")
    return ["run", "sl-line-2", "--out", str(path / "sub"), "--t-final", "3"], [str(path / "sub")]


def _empty_path_name(tmp: Path) -> tuple[list[str], list[str]]:
    old = "segments = [[20.0, 1.0, 0.0], [15.707963267948966, 1.0, 0.1], [44.29203673205103, 1.0, 0.0]]"
    path = _user_file(tmp, old, 'path = ""', "empty-path.toml")
    return ["run", str(path), "--out", "OUT"], [str(path), "leader.path"]


def _newline_in_value(tmp: Path) -> tuple[list[str], list[str]]:
    path = _user_file(tmp, 'scheme = "sl-line-2"', 'scheme = "sl-line-2\\nx"', "newline.toml")
    return ["run", str(path), "--out", "OUT"], [str(path), "formation.scheme"]


def _plot_truncated_npz(tmp: Path) -> tuple[list[str], list[str]]:
    (tmp / "run").mkdir()
    (tmp / "run" / "result.npz").write_bytes(b"PK\x03\x04 truncated")
    return ["plot", str(tmp / "run")], [str(tmp / "run" / "result.npz")]


def _show_wrong_content(tmp: Path) -> tuple[list[str], list[str]]:
    (tmp / "run").mkdir()
    (tmp / "run" / "summary.json").write_text('{"parent": [0, -1], "slots": [1, 2]}', encoding="utf-8")
    return ["show", str(tmp / "run")], [str(tmp / "run" / "summary.json"), "not a summary"]


def _out_unwritable(tmp: Path) -> tuple[list[str], list[str]]:
    # /proc does not let anyone, root included, create folders
    return ["run", "sl-line-2", "--out", "/proc/formationlab-test/out", "--t-final", "1"], ["/proc"]


BAD_INPUT = [
    pytest.param(_plot_truncated_npz, id="plot-truncated-npz"),
    pytest.param(_show_wrong_content, id="show-wrong-summary-content"),
    pytest.param(
        _out_unwritable,
        id="out-unwritable",
        marks=pytest.mark.skipif(not Path("/proc/self").exists(), reason="needs Linux /proc"),
    ),
    pytest.param(
        _args(
            "run", "sl-line-2", "--t-final", "1e300", "--out", "OUT", fragments=("--t-final", "robot-samples")
        ),
        id="t-final-huge",
    ),
    pytest.param(_unknown_name, id="unknown-scenario-name"),
    pytest.param(_missing_file, id="missing-toml-file"),
    pytest.param(_malformed_toml, id="malformed-toml"),
    pytest.param(_bad_field, id="bad-field-value"),
    pytest.param(
        _args("run", "sl-line-2", "--seed", "-1", "--out", "OUT", fragments=("--seed",)), id="seed-neg"
    ),
    pytest.param(
        _args("run", "sl-line-2", "--seed", "1.5", "--out", "OUT", fragments=("--seed",)), id="seed-float"
    ),
    pytest.param(
        _args("run", "sl-line-2", "--t-final", "0", "--out", "OUT", fragments=("--t-final",)), id="t-zero"
    ),
    pytest.param(
        _args("run", "sl-line-2", "--t-final", "abc", "--out", "OUT", fragments=("abc",)), id="t-abc"
    ),
    pytest.param(
        _args("run", "sl-line-2", "--t-final", "-3", "--out", "OUT", fragments=("--t-final",)), id="t-neg"
    ),
    pytest.param(
        _args("run", "sl-line-2", "--t-final", "nan", "--out", "OUT", fragments=("--t-final",)), id="t-nan"
    ),
    pytest.param(
        _args("run", "sl-line-2", "--t-final", "inf", "--out", "OUT", fragments=("--t-final",)), id="t-inf"
    ),
    pytest.param(
        _args("run", "sl-line-2", "--t-final", "0.01", "--out", "OUT", fragments=("--t-final", "dt")),
        id="t-below-dt",
    ),
    pytest.param(
        _args("run", "sl-line-2", "--out", "OUT", "--bogus", fragments=("--bogus",)), id="unknown-option"
    ),
    pytest.param(_show_missing, id="show-missing-folder"),
    pytest.param(_show_bad_json, id="show-bad-json"),
    pytest.param(_plot_without_npz, id="plot-without-npz"),
    pytest.param(_plot_missing, id="plot-missing-folder"),
    pytest.param(_args("frobnicate", fragments=("frobnicate",)), id="unknown-subcommand"),
    pytest.param(_args("export", "no-such-scenario", fragments=("no-such-scenario",)), id="export-unknown"),
    pytest.param(_out_is_file, id="out-is-a-file"),
    pytest.param(
        _out_below_file,
        id="out-below-a-file",
    ),
    pytest.param(
        _empty_path_name,
        id="empty-path-name",
    ),
    pytest.param(
        _newline_in_value,
        id="newline-in-string-value",
    ),
]


@pytest.mark.parametrize("setup", BAD_INPUT)
def test_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str], setup: Setup) -> None:
    argv, fragments = setup(tmp_path)
    out_dir = tmp_path / "out"
    argv = [str(out_dir) if a == "OUT" else a for a in argv]
    before = _snapshot(tmp_path)
    code, out, err = _main(capsys, *argv)
    assert code == 2
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"{ERROR_PREFIX} "), err
    assert "Traceback" not in err
    assert "Traceback" not in out
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    assert not out_dir.exists()
    assert _snapshot(tmp_path) == before  # nothing written or changed anywhere


# --- as a real subprocess --------------------------------------------------------------------------


def _subprocess(tmp_path: Path, *argv: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "formationlab", *argv],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )


def test_subprocess_run(tmp_path: Path) -> None:
    out_dir = tmp_path / "out"
    proc = _subprocess(tmp_path, "run", "sl-line-2", "--out", str(out_dir), "--t-final", "3", "--no-plots")
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    assert {p.name for p in out_dir.iterdir()} == DATA_FILES
    summary = json.loads((out_dir / "summary.json").read_text(encoding="utf-8"))
    assert summary["scenario"] == "sl-line-2"
    assert summary["t_final"] == pytest.approx(3.0)


def test_subprocess_bad_file(tmp_path: Path) -> None:
    path = _user_file(tmp_path, "dt = 0.02", "dt = -1.0", "bad.toml")
    out_dir = tmp_path / "out"
    proc = _subprocess(tmp_path, "run", str(path), "--out", str(out_dir), "--t-final", "3")
    assert proc.returncode == 2
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(ERROR_PREFIX)
    assert str(path) in lines[0]
    assert "dt = -1.0" in lines[0]
    assert "Traceback" not in proc.stderr
    assert proc.stdout == ""
    assert not out_dir.exists()


def test_progress_bar_appears_only_after_a_second() -> None:
    import io

    from rich.console import Console

    from formationlab.cli import _ProgressBar
    from formationlab.sim.loop import Progress

    buf = io.StringIO()
    bar = _ProgressBar(Console(file=buf, force_terminal=True, width=80), "fig5.1a")
    bar(Progress(k=10, n_steps=100, t=0.2))
    assert bar.bar is None  # a quick run shows nothing
    bar.start -= 2.0  # pretend the run has taken two seconds
    bar(Progress(k=50, n_steps=100, t=1.0))
    assert bar.bar is not None
    assert bar.bar.tasks[0].completed == 50
    bar(Progress(k=100, n_steps=100, t=2.0))
    assert bar.bar.tasks[0].completed == 100
    bar.close()
    assert "fig5.1a" in buf.getvalue()


def test_no_plots_run_removes_stale_plots_and_leaves_no_staging(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out_dir = tmp_path / "out"
    assert _main(capsys, "run", "sl-line-2", "--out", out_dir, "--t-final", "2")[0] == 0
    assert {p.name for p in out_dir.iterdir()} == DATA_FILES | PNG_FILES
    assert (
        _main(capsys, "run", "sl-line-2", "--out", out_dir, "--t-final", "3", "--no-plots", "--force")[0] == 0
    )
    assert {p.name for p in out_dir.iterdir()} == DATA_FILES  # the old plots showed another run
    assert [p.name for p in tmp_path.iterdir()] == ["out"]  # no staging folder left behind


@pytest.mark.slow  # one process per command, about 11 s
def test_every_command_as_a_subprocess(tmp_path: Path) -> None:
    listed = _subprocess(tmp_path, "list")
    assert listed.returncode == 0
    assert "fig5.2b" in listed.stdout
    exported = _subprocess(tmp_path, "export", "ml-line")
    assert exported.returncode == 0
    assert exported.stdout == builtin_text("ml-line")
    (tmp_path / "mine.toml").write_text(
        exported.stdout.replace("t_final = 80.0", "t_final = 2.0"), encoding="utf-8"
    )
    ran = _subprocess(tmp_path, "run", "mine.toml", "--out", "r")
    assert ran.returncode == 0, ran.stderr
    shown = _subprocess(tmp_path, "show", "r")
    assert shown.returncode == 0
    assert "mine" in shown.stdout  # the copy is named after its file
    (tmp_path / "r" / "errors.png").unlink()
    plotted = _subprocess(tmp_path, "plot", "r")
    assert plotted.returncode == 0
    assert (tmp_path / "r" / "errors.png").read_bytes()[:8] == PNG_MAGIC
