"""PSO tuning from the command line: ``pso-stability``, ``run --set``, ``compare``.

The library parts have their own tests: the ``[tuning]`` table in tests/scenarios/test_tuning_table.py,
tuned runs in tests/experiments/test_run_scenario.py, ``--set`` parsing in
tests/experiments/test_overrides.py, seeds and aggregates in tests/experiments/test_compare.py, and the
coefficient limits of ``stability`` in tests/optim/test_stability_limits.py.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import formationlab
from formationlab.cli import main
from formationlab.experiments.compare import METRICS, aggregate
from formationlab.optim.pso import CLERC_KENNEDY, stability
from formationlab.results.io import EVENTS_FILE, RESULT_FILE, SUMMARY_FILE
from formationlab.scenarios import ScenarioError, builtin_text, load_scenario

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
ERROR_PREFIX = "formationlab: error:"
# events.json is in every run folder, leader-follower runs included
RUN_FILES = {RESULT_FILE, SUMMARY_FILE, EVENTS_FILE, "trajectories.png", "errors.png"}
TUNED_RUN_FILES = RUN_FILES | {"lambda.png"}
RUN_KEYS = {"variant", "seed", *METRICS, "claims_passed", "claims_total"}
SUMMARY_ROW_KEYS = {
    "variant",
    "runs",
    "settled",
    "settle_time_median",
    "iae_median",
    "max_error_after_settle_median",
    "zero_dynamics_violations",
    "tuning_fallbacks",
    "claims_passed",
    "claims_total",
}

# fig5.6 (wedge, one tree level, dt = 0.05) is the cheapest tuned figure; T_FINAL seconds keep a run short.
TUNED = "fig5.6"
T_FINAL = 5
FIG56_DT = 0.05


@pytest.fixture(autouse=True)
def _wide_console(monkeypatch: pytest.MonkeyPatch) -> None:
    """Rich tables one row per line, so that a row can be read back cell by cell."""
    monkeypatch.setenv("COLUMNS", "240")


def _main(capsys: pytest.CaptureFixture[str], *argv: str | Path) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def _main_quiet(*argv: str | Path) -> tuple[int, str]:
    """``main`` outside a test function (module fixtures have no capsys): returns the code and stdout."""
    buf = io.StringIO()
    with pytest.MonkeyPatch.context() as mp, contextlib.redirect_stdout(buf):
        mp.setenv("COLUMNS", "240")
        code = main([str(a) for a in argv])
    return code, buf.getvalue()


def _snapshot(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def _load(run_dir: Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    with np.load(run_dir / "result.npz", allow_pickle=False) as data:
        arrays = {k: np.array(data[k]) for k in data.files}
    summary = json.loads((run_dir / "summary.json").read_text(encoding="utf-8"))
    return arrays, summary


def _assert_one_error_line(code: int, out: str, err: str, fragments: list[str]) -> str:
    assert code == 2, (out, err)
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"{ERROR_PREFIX} "), err
    assert "Traceback" not in err
    assert "Traceback" not in out
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    return lines[0]


# --- pso-stability ---------------------------------------------------------------------------------


def _stability_rows(out: str) -> dict[str, list[str]]:
    """``{"1": cells, "2": cells}`` of the printed table (order, condition, spectral radius, verdict)."""
    rows = {}
    for line in out.splitlines():
        cells = [c.strip() for c in line.split("│")[1:-1]]
        if len(cells) == 4 and cells[0][:1] in ("1", "2"):
            rows[cells[0][:1]] = cells
    assert set(rows) == {"1", "2"}, out
    return rows


def test_pso_stability_defaults_are_the_constriction_point(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = _main(capsys, "pso-stability")
    assert code == 0
    assert err == ""
    rows = _stability_rows(out)
    assert rows["1"][3] == "stable"
    assert rows["2"][3] == "stable"
    assert out.count("stable") == 2
    assert "UNSTABLE" not in out
    assert f"w = {CLERC_KENNEDY[0]:g}" in out
    assert f"c1_max = {CLERC_KENNEDY[1]:g}" in out
    assert float(rows["1"][2]) < 1.0
    assert float(rows["2"][2]) < 1.0


def test_pso_stability_chapter_c2_is_mean_square_unstable(capsys: pytest.CaptureFixture[str]) -> None:
    # theory §6.3: at w = 0.7298 the chapter's c_max = 2 is stable in the mean but not in the mean square.
    code, out, _ = _main(capsys, "pso-stability", "--w", "0.7298", "--c1", "2", "--c2", "2")
    assert code == 0
    rows = _stability_rows(out)
    assert rows["1"][3] == "stable"
    assert rows["2"][3] == "UNSTABLE"
    assert rows["2"][2] == "1.147"
    assert "1.674" in rows["2"][1]  # Poli's bound 12(1 - w^2)/(7 - 5w) printed in the condition


def test_pso_stability_negative_inertia_is_unstable(capsys: pytest.CaptureFixture[str]) -> None:
    # erratum E9: w < 0 with c = 2 leaves 0 < c < 2(1 + w) = 1.6; the mean recursion has |lambda| = 1.348.
    code, out, _ = _main(capsys, "pso-stability", "--w", "-0.2", "--c1", "2", "--c2", "2")
    assert code == 0
    rows = _stability_rows(out)
    assert rows["1"][3] == "UNSTABLE"
    assert rows["1"][2] == "1.348"
    assert rows["2"][3] == "UNSTABLE"


@pytest.mark.parametrize(
    ("w", "c1", "c2"),
    [(0.7298, 1.49618, 1.49618), (0.7298, 2.0, 2.0), (-0.2, 2.0, 2.0), (0.5, 0.3, 2.5), (0.9, 1.0, 1.0)],
)
def test_pso_stability_prints_the_library_values(
    capsys: pytest.CaptureFixture[str], w: float, c1: float, c2: float
) -> None:
    code, out, _ = _main(capsys, "pso-stability", "--w", str(w), "--c1", str(c1), "--c2", str(c2))
    assert code == 0
    rows = _stability_rows(out)
    v = stability(w, c1, c2)
    assert rows["1"][2] == f"{v.order1_radius:.4g}"
    assert rows["2"][2] == f"{v.order2_radius:.4g}"
    assert rows["1"][3] == ("stable" if v.order1_stable else "UNSTABLE")
    assert rows["2"][3] == ("stable" if v.order2_stable else "UNSTABLE")
    # Independently: the mean recursion x(k+1) = (1 + w - c) x(k) - w x(k-1), c = (c1 + c2) / 2.
    c = (c1 + c2) / 2
    assert float(rows["1"][2]) == pytest.approx(np.abs(np.roots([1.0, -(1 + w - c), w])).max(), rel=1e-3)


def test_pso_stability_plot(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    target = tmp_path / "new" / "regions.png"  # a missing folder is created
    code, out, err = _main(capsys, "pso-stability", "--w", "-0.2", "--c1", "2", "--c2", "2", "--plot", target)
    assert code == 0
    assert err == ""
    assert "UNSTABLE" in out
    assert "wrote" in out
    assert str(target) in out
    data = target.read_bytes()
    assert data.startswith(PNG_MAGIC)
    assert len(data) > 5000
    assert [p.name for p in target.parent.iterdir()] == ["regions.png"]  # no temporary file left


Setup = Callable[[Path], tuple[list[str], list[str]]]


def _args(*argv: str, fragments: tuple[str, ...] = ()) -> Setup:
    return lambda tmp: (list(argv), list(fragments))


def _plot_not_png(tmp: Path) -> tuple[list[str], list[str]]:
    path = tmp / "out.txt"
    return ["pso-stability", "--plot", str(path)], ["--plot", str(path), ".png"]


def _plot_below_file(tmp: Path) -> tuple[list[str], list[str]]:
    taken = tmp / "taken"
    taken.write_text("a regular file", encoding="utf-8")
    path = taken / "regions.png"
    return ["pso-stability", "--plot", str(path)], ["--plot", str(taken), "not a folder"]


def _plot_is_folder(tmp: Path) -> tuple[list[str], list[str]]:
    path = tmp / "folder.png"
    path.mkdir()
    return ["pso-stability", "--plot", str(path)], ["--plot", str(path), "folder"]


STABILITY_BAD = [
    pytest.param(_args("pso-stability", "--w", "abc", fragments=("--w", "abc")), id="w-abc"),
    pytest.param(_args("pso-stability", "--w", "nan", fragments=("--w", "finite")), id="w-nan"),
    pytest.param(_args("pso-stability", "--w", "inf", fragments=("--w", "finite")), id="w-inf"),
    pytest.param(_args("pso-stability", "--c1", "two", fragments=("--c1", "two")), id="c1-word"),
    pytest.param(_args("pso-stability", "--c2", "-inf", fragments=("--c2",)), id="c2-minus-inf"),
    pytest.param(_args("pso-stability", "--plot", fragments=("--plot",)), id="plot-without-file"),
    pytest.param(_plot_not_png, id="plot-not-png"),
    pytest.param(_plot_below_file, id="plot-below-a-file"),
    pytest.param(_plot_is_folder, id="plot-is-a-folder"),
]


@pytest.mark.parametrize("setup", STABILITY_BAD)
def test_pso_stability_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str], setup: Setup) -> None:
    argv, fragments = setup(tmp_path)
    before = _snapshot(tmp_path)
    code, out, err = _main(capsys, *argv)
    _assert_one_error_line(code, out, err, fragments)
    assert _snapshot(tmp_path) == before  # no plot, no temporary file


@pytest.mark.parametrize("argv", [["--w", "1e200"], ["--c1", "1e200"], ["--c2", "1e308"]])
def test_pso_stability_huge_values_are_handled(capsys: pytest.CaptureFixture[str], argv: list[str]) -> None:
    code, out, err = _main(capsys, "pso-stability", *argv)
    assert "Traceback" not in err
    if code == 0:  # either reported as unstable in both senses ...
        rows = _stability_rows(out)
        assert rows["1"][3] == rows["2"][3] == "UNSTABLE"
    else:  # ... or refused as bad input
        _assert_one_error_line(code, out, err, ["--"])


def test_pso_stability_bad_input_as_a_subprocess(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "formationlab", "pso-stability", "--w", "abc"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 2
    assert proc.stdout == ""
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(ERROR_PREFIX)
    assert "--w" in lines[0]


# --- run --set -------------------------------------------------------------------------------------


def _run_tuned(out_dir: Path, *sets: str, plots: bool = True) -> None:
    argv: list[str | Path] = ["run", TUNED, "--out", out_dir, "--set", f"t_final={T_FINAL}"]
    for s in sets:
        argv += ["--set", s]
    if not plots:
        argv.append("--no-plots")
    code, _ = _main_quiet(*argv)
    assert code == 0


@pytest.fixture(scope="module")
def literal_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("literal") / "run"
    _run_tuned(out, "tuning=literal")
    return out


@pytest.fixture(scope="module")
def fixed_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("fixed") / "run"
    _run_tuned(out, "tuning=fixed")
    return out


def _lambda(run_dir: Path) -> np.ndarray:
    arrays, _ = _load(run_dir)
    lam = arrays["lambda"]
    n_steps = round(T_FINAL / FIG56_DT)
    assert arrays["t"].shape == (n_steps + 1,)
    assert lam.shape == (n_steps, 5, 2)  # (T - 1, N, 2)
    assert np.all(np.isnan(lam[:, 0])), "the leader has no lambda"
    assert np.all(np.isfinite(lam[:, 1:]))
    return lam


def test_run_set_literal_writes_lambda(literal_dir: Path) -> None:
    assert {p.name for p in literal_dir.iterdir()} == TUNED_RUN_FILES
    assert (literal_dir / "lambda.png").read_bytes().startswith(PNG_MAGIC)
    _, summary = _load(literal_dir)
    assert summary["tuning"] == "literal"
    assert summary["t_final"] == pytest.approx(T_FINAL)
    lam = _lambda(literal_dir)
    assert lam[:, 1:].min() >= 0.1
    assert lam[:, 1:].max() <= 2.0
    assert np.unique(lam[:, 1:]).size > 10  # tuned per step, not a constant
    fallbacks = summary["tuning_fallbacks"]
    assert isinstance(fallbacks, int)
    assert 0 <= fallbacks <= lam[:, 1:, 0].size
    # lambda_mean is what result.npz holds, averaged over time
    assert summary["lambda_mean"][0] is None
    np.testing.assert_allclose(summary["lambda_mean"][1:], lam[:, 1:].mean(axis=0))


def test_run_set_box(tmp_path: Path) -> None:
    out = tmp_path / "box"
    _run_tuned(out, "tuning.box=[0.3,0.4]", plots=False)
    _, summary = _load(out)
    assert summary["tuning"] == "one-step"  # the file's mode, only the box overridden
    lam = _lambda(out)
    assert lam[:, 1:].min() >= 0.3
    assert lam[:, 1:].max() <= 0.4
    for row in summary["lambda_mean"][1:]:
        assert all(0.3 <= x <= 0.4 for x in row)


def test_run_set_fixed_uses_the_gains(fixed_dir: Path) -> None:
    assert {p.name for p in fixed_dir.iterdir()} == RUN_FILES  # no lambda.png for an untuned run
    _, summary = _load(fixed_dir)
    assert summary["tuning"] == "fixed"
    assert summary["tuning_fallbacks"] == 0
    lam = _lambda(fixed_dir)
    gains = load_scenario(TUNED).lam
    np.testing.assert_array_equal(lam[:, 1:, 0], gains[0])
    np.testing.assert_array_equal(lam[:, 1:, 1], gains[1])


def test_run_set_fixed_with_other_gains(tmp_path: Path) -> None:
    out = tmp_path / "gains"
    _run_tuned(out, "tuning=fixed", "gains.lambda_x=0.8", "gains.lambda_y=1.25", plots=False)
    lam = _lambda(out)
    np.testing.assert_array_equal(lam[:, 1:, 0], 0.8)
    np.testing.assert_array_equal(lam[:, 1:, 1], 1.25)


def test_run_set_tuning_differs_from_fixed(literal_dir: Path, fixed_dir: Path) -> None:
    a_lit, _ = _load(literal_dir)
    a_fix, _ = _load(fixed_dir)
    np.testing.assert_array_equal(a_lit["poses"][0], a_fix["poses"][0])  # same seed, same start
    assert not np.allclose(a_lit["poses"][-1], a_fix["poses"][-1])  # the tuning changed the run


def test_run_set_tuning_on_a_scenario_without_tuning_table(tmp_path: Path) -> None:
    assert "[tuning]" not in builtin_text("sl-line-2")
    out = tmp_path / "sl"
    argv: list[str | Path] = [
        "run",
        "sl-line-2",
        "--out",
        out,
        "--t-final",
        "2",
        "--set",
        "tuning=one-step",
        "--set",
        "dt=0.05",
    ]
    code, _ = _main_quiet(*argv)
    assert code == 0
    assert {p.name for p in out.iterdir()} == TUNED_RUN_FILES
    arrays, summary = _load(out)
    assert summary["tuning"] == "one-step"
    assert summary["dt"] == 0.05
    lam = arrays["lambda"]
    assert lam.shape == (40, 5, 2)
    assert 0.1 <= np.nanmin(lam[:, 1:]) <= np.nanmax(lam[:, 1:]) <= 2.0


SET_BAD = [
    pytest.param(["tuning=bogus"], ["tuning.mode", '"bogus"', '"one-step"', '"literal"'], id="mode-bogus"),
    pytest.param(["tuning.mode=3"], ["tuning.mode = 3", "string"], id="mode-number"),
    pytest.param(["tuning.box=[2,1]"], ["tuning.box", "lambda_min <= lambda_max"], id="box-reversed"),
    pytest.param(["tuning.box=[0,1]"], ["tuning.box", "0 < lambda_min"], id="box-zero"),
    pytest.param(["tuning.box=0.3"], ["tuning.box = 0.3", "list of 2"], id="box-scalar"),
    pytest.param(["tuning.particles=0"], ["tuning.particles = 0", ">= 1"], id="particles-zero"),
    pytest.param(["tuning.particles=2.5"], ["tuning.particles = 2.5"], id="particles-float"),
    pytest.param(["tuning.iterations=0"], ["tuning.iterations = 0"], id="iterations-zero"),
    pytest.param(["tuning.w=abc"], ["tuning.w", '"abc"'], id="w-word"),
    pytest.param(["tuning.c1_max=-1"], ["tuning.c1_max = -1", ">= 0"], id="c1-negative"),
    pytest.param(["tuning.nope=1"], ["tuning.nope", "unknown field", "particles"], id="unknown-tuning-key"),
    pytest.param(["nosuch=1"], ["nosuch", "unknown field"], id="unknown-top-key"),
    pytest.param(["nokey"], ["--set", "nokey", "FIELD=VALUE"], id="no-equals"),
    pytest.param(["=3"], ["--set", "FIELD=VALUE"], id="empty-key"),
    pytest.param(["tuning..box=[1,2]"], ["--set", "FIELD=VALUE"], id="empty-key-part"),
    pytest.param(["dt=-1"], ["dt = -1", "> 0"], id="dt-negative"),
    pytest.param(["t_final=0"], ["t_final = 0"], id="t-final-zero"),
    pytest.param(["gains=3"], ["gains = 3", "table"], id="gains-not-a-table"),
    pytest.param(["gains=3", "gains.lambda_x=1"], ["gains.lambda_x", "not a table"], id="below-a-scalar"),
    pytest.param(["gains.lambda_x=-1"], ["gains.lambda_x = -1"], id="gain-negative"),
]


@pytest.mark.parametrize(("sets", "fragments"), SET_BAD)
def test_run_set_bad(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], sets: list[str], fragments: list[str]
) -> None:
    out_dir = tmp_path / "out"
    argv: list[str | Path] = ["run", TUNED, "--out", out_dir]
    for s in sets:
        argv += ["--set", s]
    code, out, err = _main(capsys, *argv)
    _assert_one_error_line(code, out, err, fragments)
    assert not out_dir.exists()
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("tuning.mode", '"bogus"'),
        ("tuning.box", "[2,1]"),
        ("tuning.box", "[0.5]"),
        ("tuning.particles", "0"),
        ("tuning.iterations", "10001"),
        ("tuning.w", '"fast"'),
        ("tuning.c1_max", "-0.5"),
        ("tuning.c2_max", "true"),
        ("tuning.max_reinit", "-1"),
        ("dt", "-1"),
        ("t_final", "0.01"),
    ],
)
def test_set_is_validated_like_the_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], tuned, field: str, value: str
) -> None:
    """``--set FIELD=VALUE`` and the same value written in the file give the same message."""
    key = field.rpartition(".")[2]
    edited = tuned.write(tmp_path, {field: f"{key} = {value}"}, "edited.toml")
    with pytest.raises(ScenarioError) as info:
        load_scenario(edited)
    from_file = str(info.value)
    assert from_file.startswith(f"{edited}: {field} = "), from_file

    plain = tuned.write(tmp_path, name="plain.toml")
    load_scenario(plain)  # valid without the edit
    code, out, err = _main(capsys, "run", plain, "--out", tmp_path / "out", "--set", f"{field}={value}")
    line = _assert_one_error_line(code, out, err, [str(plain), f"{field} = "])
    assert line == f"{ERROR_PREFIX} {plain}: " + from_file.removeprefix(f"{edited}: ")
    assert not (tmp_path / "out").exists()


# --- compare ---------------------------------------------------------------------------------------


def test_compare_huge_seed_range(tmp_path: Path) -> None:
    # In a child process with an address-space limit, so that a missing cap cannot exhaust this machine.
    code = (
        "import resource, sys\n"
        "soft, hard = resource.getrlimit(resource.RLIMIT_AS)\n"
        "cap = 4 << 30 if hard == resource.RLIM_INFINITY else min(hard, 4 << 30)\n"
        "resource.setrlimit(resource.RLIMIT_AS, (cap, hard))\n"
        "from formationlab.cli import main\n"
        "sys.exit(main(sys.argv[1:]))\n"
    )
    argv = ["compare", TUNED, "--seeds", "0-99999999999", "--set", "t_final=1", "--out", "cmp"]
    proc = subprocess.run(
        [sys.executable, "-c", code, *argv],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
        env={**os.environ, "OPENBLAS_NUM_THREADS": "1"},
    )
    assert proc.returncode == 2, proc.stderr[-500:]
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr[-500:]
    assert lines[0].startswith(f"{ERROR_PREFIX} ")
    assert "--seeds" in lines[0]
    assert "more than 10000 seeds" in lines[0]
    assert "Traceback" not in proc.stderr
    assert list(tmp_path.iterdir()) == []  # nothing written


CMP_SEEDS = (0, 1)
CMP_T_FINAL = 6


@pytest.fixture(scope="module")
def compare_dir(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    out = tmp_path_factory.mktemp("compare") / "cmp"
    argv = ["compare", TUNED, "--tuning", "fixed,one-step", "--seeds", "0-1"]
    code, stdout = _main_quiet(*argv, "--set", f"t_final={CMP_T_FINAL}", "--out", out)
    assert code == 0, stdout
    return out, stdout


def _compare_json(out: Path) -> dict[str, Any]:
    data = json.loads((out / "compare.json").read_text(encoding="utf-8"))
    assert isinstance(data, dict)
    assert set(data) == {"runs", "summary"}
    return data


def test_compare_cli_writes_json(compare_dir: tuple[Path, str]) -> None:
    out, stdout = compare_dir
    assert {p.name for p in out.iterdir()} == {"compare.json", "compare.csv"}
    # the varied field heads its column, the rows give its values
    assert "tuning.mode" in stdout
    assert "fixed" in stdout
    assert "one-step" in stdout
    assert "wrote" in stdout
    data = _compare_json(out)
    runs = data["runs"]
    assert len(runs) == 4
    for run in runs:
        assert set(run) == RUN_KEYS
        assert set(run) == {
            "variant",
            "seed",
            "settle_time",
            "iae",
            "max_error_after_settle",
            "zero_dynamics_violations",
            "tuning_fallbacks",
            "claims_passed",
            "claims_total",
        }
        assert isinstance(run["tuning_fallbacks"], int)
        assert run["tuning_fallbacks"] >= 0
        assert run["claims_total"] == 2  # fig5.6 has two claims
        assert 0 <= run["claims_passed"] <= run["claims_total"]
        assert math.isfinite(run["iae"])
    assert [(r["variant"], r["seed"]) for r in runs] == [
        ("tuning.mode=fixed", 0),
        ("tuning.mode=fixed", 1),
        ("tuning.mode=one-step", 0),
        ("tuning.mode=one-step", 1),
    ]
    assert all(r["tuning_fallbacks"] == 0 for r in runs[:2])  # no tuner, no fallback
    assert data["summary"] == aggregate(runs)
    assert [a["variant"] for a in data["summary"]] == ["tuning.mode=fixed", "tuning.mode=one-step"]
    for a in data["summary"]:
        assert set(a) == SUMMARY_ROW_KEYS
        assert a["runs"] == len(CMP_SEEDS)


def test_compare_cli_csv_matches_json(compare_dir: tuple[Path, str]) -> None:
    out, _ = compare_dir
    runs = _compare_json(out)["runs"]
    with (out / "compare.csv").open(encoding="utf-8", newline="") as fh:
        reader = csv.DictReader(fh)
        assert reader.fieldnames == list(runs[0])
        rows = list(reader)
    assert len(rows) == 4
    for row, run in zip(rows, runs, strict=True):
        assert row == {k: "" if v is None else str(v) for k, v in run.items()}


def test_compare_cli_rows_are_the_runs(compare_dir: tuple[Path, str]) -> None:
    out, _ = compare_dir
    runs = _compare_json(out)["runs"]
    sc = load_scenario(TUNED, overrides={"tuning.mode": "fixed", "t_final": CMP_T_FINAL})
    _, summary = formationlab.run_scenario(sc, rng=1)
    (row,) = [r for r in runs if r["variant"] == "tuning.mode=fixed" and r["seed"] == 1]
    for metric in METRICS:
        assert row[metric] == summary[metric], metric


def test_compare_cli_vary_box(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "cmp"
    code, stdout, err = _main(
        capsys,
        "compare",
        TUNED,
        "--vary",
        "tuning.box=[0.1,2],[0.5,0.6]",
        "--seeds",
        "0",
        "--set",
        "t_final=2",
        "--out",
        out,
    )
    assert code == 0, err
    assert "Traceback" not in err
    data = _compare_json(out)
    labels = [a["variant"] for a in data["summary"]]
    assert len(labels) == 2
    assert len(set(labels)) == 2
    assert all(label.startswith("tuning.box=") for label in labels), labels
    assert "0.5" in labels[1]
    assert "0.6" in labels[1]
    assert "tuning.box" in stdout  # the varied field heads its column, the rows give its values
    for label in labels:
        assert label.split("=", 1)[1] in stdout
    assert [r["variant"] for r in data["runs"]] == labels
    assert data["summary"] == aggregate(data["runs"])


def test_compare_cli_without_variants_is_as_given(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "cmp"
    code, stdout, err = _main(capsys, "compare", TUNED, "--seeds", "0", "--set", "t_final=2", "--out", out)
    assert code == 0, err
    assert "as given" in stdout
    data = _compare_json(out)
    assert [r["variant"] for r in data["runs"]] == ["as given"]
    assert [a["variant"] for a in data["summary"]] == ["as given"]
    assert data["runs"][0]["seed"] == 0


def _out_below_file(tmp: Path) -> tuple[list[str], list[str]]:
    taken = tmp / "taken"
    taken.write_text("a regular file", encoding="utf-8")
    argv = ["compare", TUNED, "--seeds", "0", "--set", "t_final=1", "--out", str(taken / "cmp")]
    return argv, ["--out", str(taken), "not a folder"]


def _cmp(*argv: str, fragments: tuple[str, ...] = ()) -> Setup:
    """``compare`` with a cheap run and ``--out cmp`` below the test's folder."""

    def setup(tmp: Path) -> tuple[list[str], list[str]]:
        head = ["compare", *argv] if argv and argv[0] == "nosuch" else ["compare", TUNED, *argv]
        return [*head, "--set", "t_final=1", "--out", str(tmp / "cmp")], list(fragments)

    return setup


COMPARE_BAD = [
    pytest.param(_cmp("--seeds", "5-1", fragments=("--seeds", "'5-1'", "empty range")), id="seeds-reversed"),
    pytest.param(_cmp("--seeds", "x", fragments=("--seeds", "'x'")), id="seeds-word"),
    pytest.param(
        _cmp("--seeds", "0-10000", fragments=("--seeds", "more than 10000 seeds")), id="seeds-10001"
    ),
    pytest.param(_cmp("--tuning", "nope", fragments=("--tuning", "'nope'", "one-step")), id="tuning-nope"),
    pytest.param(_cmp("--tuning", "", fragments=("--tuning", "''")), id="tuning-empty"),
    pytest.param(_cmp("--tuning", "fixed,", fragments=("--tuning", "'fixed,'")), id="tuning-trailing-comma"),
    pytest.param(
        _cmp("--tuning", "fixed", "--vary", "dt=0.1", fragments=("--tuning", "--vary")), id="tuning-and-vary"
    ),
    pytest.param(_cmp("--vary", "nokey", fragments=("--vary", "'nokey'", "FIELD=")), id="vary-no-equals"),
    pytest.param(_cmp("--vary", "=1,2", fragments=("--vary",)), id="vary-empty-key"),
    pytest.param(_cmp("--vary", "dt=", fragments=("--vary", "'dt='")), id="vary-no-values"),
    pytest.param(_cmp("--tuning", "fixed,bogus", fragments=("--tuning", "bogus")), id="second-mode-bad"),
    pytest.param(
        _cmp("--vary", "tuning.box=[0.1,2],[2,1]", fragments=("tuning.box = [2", "lambda_min")),
        id="second-box-bad",
    ),
    pytest.param(_cmp("--vary", "dt=0.05,-1", fragments=("dt = -1",)), id="second-dt-bad"),
    pytest.param(_cmp("--set", "tuning=bogus", fragments=("tuning.mode", '"bogus"')), id="set-bad"),
    pytest.param(_cmp("nosuch", "--seeds", "0", fragments=("nosuch", "built-in")), id="unknown-scenario"),
    pytest.param(_out_below_file, id="out-below-a-file"),
]


@pytest.mark.parametrize("setup", COMPARE_BAD)
def test_compare_cli_bad_input(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], setup: Setup
) -> None:
    monkeypatch.chdir(tmp_path)  # a default runs/ folder would show up in the snapshot
    argv, fragments = setup(tmp_path)
    before = _snapshot(tmp_path)
    code, out, err = _main(capsys, *argv)
    _assert_one_error_line(code, out, err, fragments)
    assert out == ""  # refused before the first run
    assert _snapshot(tmp_path) == before
    assert not (tmp_path / "cmp").exists()
    assert not (tmp_path / "runs").exists()


# --- huge PSO coefficients -------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("tuning.w", "1e200"),
        ("tuning.w", "-1e200"),
        ("tuning.c1_max", "1e200"),
        ("tuning.c2_max", "1e200"),
        ("tuning.c1_max", "1e308"),
    ],
)
def test_run_set_huge_pso_coefficient(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], field: str, value: str
) -> None:
    out_dir = tmp_path / "OUT"
    argv = ["run", TUNED, "--set", f"{field}={value}", "--set", "t_final=1", "--out", out_dir]
    code, out, err = _main(capsys, *argv)
    _assert_one_error_line(code, out, err, [f"builtin:{TUNED}", f"{field} = {float(value)}"])
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "argv",
    [["--w", "1e200"], ["--w=-1e200"], ["--c1", "1e200"], ["--c2", "1e308"], ["--w", "1000001"]],
)
def test_pso_stability_huge_values_are_refused(capsys: pytest.CaptureFixture[str], argv: list[str]) -> None:
    code, out, err = _main(capsys, "pso-stability", *argv)
    flag, _, value = argv[0].partition("=")
    value = value or argv[1]
    line = _assert_one_error_line(code, out, err, [flag, "1e6"])
    assert out == ""
    assert f"{flag} = {value}" in line


def test_pso_stability_at_the_limit_is_accepted(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = _main(capsys, "pso-stability", "--w", "1e6", "--c1=-1e6", "--c2", "1e6")
    assert code == 0, err
    rows = _stability_rows(out)
    assert rows["1"][3] == rows["2"][3] == "UNSTABLE"
