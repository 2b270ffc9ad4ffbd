"""Library language in the library: errors name parameters; the command line turns them into its flags.

A Python caller of ``run_sweep(spec, out_dir)`` never typed ``--out``: the library's message says
``out_dir``, and ``formationlab sweep --out DIR`` prints the same message with ``--out`` (the CLI's table
``formationlab.cli._common.FLAGS``). A static check keeps flag names out of the library's raise statements.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

from formationlab._errors import Param, naming
from formationlab.cli import main
from formationlab.cli._common import flagged
from formationlab.experiments.rundir import check_folder
from formationlab.experiments.sweep import execute, run_sweep, sweep_spec
from formationlab.scenarios import ScenarioError
from formationlab.viz.frames import parse_window, plan_frames

SRC = Path(__file__).resolve().parents[1] / "src" / "formationlab"
#: A flag name at the start of a message or after a space or parenthesis: ``--out``, ``(--stale 1 s)``.
FLAG = re.compile(r"(?:^|[\s(`])--[a-z]")
#: Library files whose raise statements may still name flags, and why.
EXEMPT = {
    "experiments/overrides.py": "the command line's own grammar: it parses the text typed after a flag",
    "robots/session.py": "what the CLI calls with its options: its messages name the flags given",
    "robots/ros2/link.py": "its one message is about the --robots list of the link chosen by --link ros2",
    "robots/ros2/session.py": "names a command to start (`formationlab robots --link ros2`), no parameter",
}


def flags_in_raises(root: Path) -> list[str]:
    """``FILE:LINE text`` of every string in a raise statement under ``root`` (but cli/) naming a flag."""
    found = []
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root).as_posix()
        if rel.startswith("cli/") or rel in EXEMPT:
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if not isinstance(node, ast.Raise) or node.exc is None:
                continue
            for sub in ast.walk(node.exc):
                if isinstance(sub, ast.Constant) and isinstance(sub.value, str) and FLAG.search(sub.value):
                    found.append(f"{rel}:{node.lineno} {sub.value!r}")
    return found


def test_library_errors_name_no_flags() -> None:
    assert flags_in_raises(SRC) == []


def test_the_flag_check_fails_on_a_planted_flag(tmp_path: Path) -> None:
    (tmp_path / "lib.py").write_text(
        'def f(out_dir):\n    raise ValueError(f"--out = {out_dir}: exists")\n', encoding="utf-8"
    )
    (tmp_path / "cli").mkdir()
    (tmp_path / "cli" / "cmd.py").write_text('raise SystemExit("--out is fine here")\n', encoding="utf-8")
    assert flags_in_raises(tmp_path) == ["lib.py:2 '--out = '"]


def test_a_message_reads_parameters_in_python_and_flags_on_the_command_line() -> None:
    exc = naming(
        ScenarioError,
        Param("out_dir"),
        " = x: give ",
        Param("force", True),
        " or ",
        Param("executor", "dask"),
    )
    assert isinstance(exc, ScenarioError)
    assert str(exc) == 'out_dir = x: give force=True or executor="dask"'
    assert flagged(exc) == "--out = x: give --force or --executor dask"
    # a parameter the command line has no flag for keeps its name; any other error its message
    assert flagged(naming(ValueError, Param("max_frames"), " = 1")) == "max_frames = 1"
    assert flagged(ValueError("--as typed")) == "--as typed"


def test_a_python_caller_sees_the_parameter_names(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match=r"^out_dir = '\.': expected a folder name"):
        check_folder(Path(""))
    with pytest.raises(ScenarioError, match=r'^scheduler = tcp://x:1: only with executor="dask"$'):
        execute([], scheduler="tcp://x:1")
    with pytest.raises(ValueError, match=r"^window = '5': expected T0:T1"):
        parse_window("5")
    with pytest.raises(ValueError, match=r"^fps = 0: expected a number > 0"):
        plan_frames([0.0, 1.0], fps=0.0)
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine", encoding="utf-8")
    spec = sweep_spec("fig5.1a", [{}], [0], base={"t_final": 1})
    with pytest.raises(ScenarioError, match=r"^out_dir = .*other: exists and is not a sweep folder") as info:
        run_sweep(spec, tmp_path / "other")
    assert "--" not in str(info.value)


def test_the_command_line_says_its_flags(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    sweep = tmp_path / "s.toml"
    sweep.write_text('scenario = "fig5.1a"\nseeds = "0"\n[set]\nt_final = 1\n', encoding="utf-8")
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine", encoding="utf-8")
    assert main(["sweep", str(sweep), "--out", str(tmp_path / "other")]) == 2
    err = capsys.readouterr().err
    assert f"formationlab: error: --out = {tmp_path / 'other'}: exists and is not a sweep folder" in err
    argv = ["sweep", str(sweep), "--out", str(tmp_path / "new"), "--scheduler", "tcp://x:1"]
    assert main(argv) == 2
    assert (
        "formationlab: error: --scheduler = tcp://x:1: only with --executor dask\n" in capsys.readouterr().err
    )
    assert main(["run", "fig5.1a", "--out", "."]) == 2
    assert "formationlab: error: --out = '.': expected a folder name" in capsys.readouterr().err
