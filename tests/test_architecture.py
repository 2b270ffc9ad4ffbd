"""The layout is the architecture: packages by concern, imports only downward, no circles, a thin CLI."""

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

import formationlab as fl

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "formationlab"
#: Packages from the bottom up: each may import only from those before it.
LAYERS = [
    "_typing",
    "_errors",
    "_lazy",
    "core",
    "optim",
    "control",
    "results",
    "scenarios",
    "sim",
    "viz",
    "experiments",
    "robots",
    "envs",
    "cli",
]


def _module_name(path: Path) -> str:
    rel = path.relative_to(SRC.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in SRC.rglob("*.py")}


def _imports(path: Path, known: set[str]) -> set[str]:
    """Every formationlab module a file imports, at module level or inside functions."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("formationlab")}
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("formationlab"):
            for a in node.names:
                sub = f"{node.module}.{a.name}"
                out.add(sub if sub in known else node.module)
    return out


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    known = set(mods)
    return {m: _imports(p, known) - {m} for m, p in mods.items()}


def _layer(module: str) -> int | None:
    parts = module.split(".")
    return LAYERS.index(parts[1]) if len(parts) > 1 and parts[1] in LAYERS else None


def _cycles(graph):
    """Strongly connected groups of more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in graph:
                continue
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                out.append(sorted(group))

    for v in graph:
        if v not in index:
            visit(v)
    return out


def test_no_import_circles():
    assert _cycles(_graph()) == []


def test_the_circle_check_can_fail():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == [["a", "b", "c"]]


def test_packages_import_only_from_below():
    bad = []
    for module, deps in _graph().items():
        own = _layer(module)
        if own is None:
            continue  # the top-level __init__ gathers the public API from every package
        for dep in deps:
            theirs = _layer(dep)
            if theirs is not None and theirs > own:
                bad.append(f"{module} -> {dep}")
    assert bad == []


def test_every_module_belongs_to_a_layer():
    loose = [
        m for m in _modules() if m != "formationlab" and _layer(m) is None and m != "formationlab.__main__"
    ]
    assert loose == []


def test_cli_is_thin():
    """The command line parses, calls the library and prints: no module of it grows past 350 lines."""
    for path in (SRC / "cli").glob("*.py"):
        lines = path.read_text(encoding="utf-8").count("\n")
        assert lines <= 350, f"{path.name}: {lines} lines"


def test_public_api_has_both_controllers():
    for name in (
        "controller_for",
        "Simulation",
        "run_scenario",
        "load_result",
        "load_scenario",
        "SafetyFilter",
        "Controller",
        "StepRecord",
        "SwarmController",
        "SwarmParams",
        "LeaderFollowerController",
        "MovingFormation",
        "FreezeFilter",
        "Trajectory",
    ):
        assert name in fl.__all__, name
        assert hasattr(fl, name), name
    assert sorted(fl.__all__) == sorted(set(fl.__all__))
    missing = [n for n in fl.__all__ if not hasattr(fl, n)]
    assert missing == []


def test_import_does_not_pull_in_matplotlib():
    code = "import sys, formationlab, formationlab.cli; print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_no_backend_is_chosen_at_import():
    for path in SRC.rglob("*.py"):
        assert "matplotlib.use(" not in path.read_text(encoding="utf-8"), path


@pytest.mark.parametrize("pattern", [r"\.\./shared", r"spec\.md", r"\bspec (section )?\d"])
def test_nothing_refers_outside_the_repository(pattern):
    files = [p for p in ROOT.rglob("*") if p.is_file() and p.suffix in {".py", ".md", ".toml", ".txt"}]
    files = [
        p for p in files if not any(part.startswith(".") or part.endswith(".egg-info") for part in p.parts)
    ]
    hits = [
        str(p.relative_to(ROOT))
        for p in files
        if p.name != "test_architecture.py"
        and re.search(pattern, p.read_text(encoding="utf-8", errors="replace"))
    ]
    assert hits == []
