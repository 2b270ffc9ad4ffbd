"""Every script of examples/ runs from the repository root, as its docstring says, and prints its check
line."""

import ast
import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples").glob("*.py"))

#: The line each example prints once its own checks (asserts) have passed; a new example adds its own.
EXPECTED = {
    "drive_emulated_robots.py": "drive emulated robots: OK",
    "envs_random_and_scripted.py": "parallel, scripted: ",
    "gym_training_loop.py": "gym training loop: OK",
    "own_controller.py": "own controller: OK",
    "own_safety_filter.py": "own safety filter: OK",
    "sweep_from_python.py": "sweep from python: OK",
}
#: Optional packages an example needs (its extra), so that a base install skips it with the reason.
NEEDS = {
    "envs_random_and_scripted.py": ("gymnasium", "pettingzoo"),
    "gym_training_loop.py": ("gymnasium",),
}


def test_every_example_is_listed_and_documented():
    assert {p.name for p in EXAMPLES} == set(EXPECTED)
    for path in EXAMPLES:
        doc = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8")))
        assert doc, f"{path.name}: no docstring at the top"
        assert "python examples/" in doc or "Run:" in doc, f"{path.name}: the docstring says how to run it"


@pytest.mark.slow
@pytest.mark.parametrize("path", EXAMPLES, ids=[p.name for p in EXAMPLES])
def test_example_runs(path):
    for module in NEEDS.get(path.name, ()):
        if importlib.util.find_spec(module) is None:
            pytest.skip(f"{path.name} needs {module} (the [gym] extra)")
    done = subprocess.run(
        [sys.executable, str(path.relative_to(ROOT))],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert done.returncode == 0, f"{path.name} exited {done.returncode}:\n{done.stdout}\n{done.stderr}"
    assert "Traceback" not in done.stderr
    lines = done.stdout.splitlines()
    assert any(line.startswith(EXPECTED[path.name]) for line in lines), done.stdout
