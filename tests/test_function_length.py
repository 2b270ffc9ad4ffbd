"""Small functions: outside compiled kernels, no function of the library is longer than MAX_LINES lines.

A function's length is counted from its ``def`` line to its last line, docstring included (what an editor
shows). Compiled kernels are exempt, each named below with the function that compiles it: numba turns one
into a single loop nest, and splitting it would add calls that numba must inline (changing what its disk
cache keys on) or pay for at every iteration. The few long functions other work is removing are listed
with the reason they are still long; a function shortened below the limit must leave the list.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "formationlab"
MAX_LINES = 80

#: (module path under src/formationlab, function) -> (the function that jits it, why it stays one piece).
COMPILED: dict[tuple[str, str], tuple[str, str]] = {
    ("core/assignment.py", "_auction"): (
        "_kernels",
        "the eps-scaled forward auction over a k-d tree of slots",
    ),
    ("core/assignment.py", "_match_within"): (
        "_kernels",
        "a maximum matching on the pairs within a length, by augmenting paths",
    ),
    ("control/swarm/kernel.py", "_pso_iterations"): ("_kernel", "every robot's PSO iterations (prange)"),
    ("control/swarm/fused.py", "_step"): ("_compile", "the whole swarm step of every robot (prange)"),
    ("control/swarm/fused.py", "_search"): ("_compile", "one robot's particle swarm, inlined into the step"),
    ("control/swarm/fused.py", "_freeze"): ("_compile", "the freeze filter on the step's arrays, in place"),
    ("control/swarm/fused.py", "_strong_groups"): (
        "_compile",
        "Tarjan's strongly connected groups, iterative",
    ),
}

#: (module path, function) -> why it is still longer than MAX_LINES (none today). Each entry is work in
#: progress elsewhere; remove it with the change that shortens the function.
KNOWN_LONG: dict[tuple[str, str], str] = {}


def function_lengths(source: str) -> dict[str, int]:
    """Lines of every function and method in ``source``, by qualified name (``Class.method``)."""
    out: dict[str, int] = {}

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef):
                name = f"{prefix}{child.name}"
                out[name] = (child.end_lineno or child.lineno) - child.lineno + 1
                visit(child, f"{name}.")
            elif isinstance(child, ast.ClassDef):
                visit(child, f"{prefix}{child.name}.")
            else:
                visit(child, prefix)

    visit(ast.parse(source), "")
    return out


def too_long(root: Path, exempt: set[tuple[str, str]]) -> dict[tuple[str, str], int]:
    """Every function under ``root`` longer than MAX_LINES and not in ``exempt``: (file, name) -> lines."""
    found = {}
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root).as_posix()
        for name, n in function_lengths(path.read_text(encoding="utf-8")).items():
            if n > MAX_LINES and (rel, name) not in exempt:
                found[(rel, name)] = n
    return found


def test_no_function_outside_compiled_kernels_is_longer_than_80_lines() -> None:
    assert too_long(SRC, set(COMPILED) | set(KNOWN_LONG)) == {}


def test_the_known_long_functions_are_still_long() -> None:
    """An entry of KNOWN_LONG whose function got short (or went away) leaves the list."""
    lengths = {
        key: function_lengths((SRC / key[0]).read_text(encoding="utf-8")).get(key[1], 0) for key in KNOWN_LONG
    }
    assert {key: n for key, n in lengths.items() if n <= MAX_LINES} == {}


def test_the_exempt_kernels_are_compiled_by_numba() -> None:
    """Each exempt function is named in the function of its module that jits it (which calls numba.njit)."""
    for (rel, name), (compiler, _reason) in COMPILED.items():
        tree = ast.parse((SRC / rel).read_text(encoding="utf-8"))
        defs = {n.name: n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}
        assert name in defs, f"{rel}: no function {name}"
        body = ast.unparse(defs[compiler])
        assert "numba.njit" in body, f"{rel}: {compiler} does not call numba.njit"
        assert name in body, f"{rel}: {compiler} does not compile {name}"


def _lines(n: int, indent: str) -> str:
    return "".join(f"{indent}x{i} = {i}\n" for i in range(n))


def test_the_check_fails_on_a_planted_long_function(tmp_path: Path) -> None:
    (tmp_path / "pkg").mkdir()
    planted = tmp_path / "pkg" / "mod.py"
    # a method of MAX_LINES + 1 lines: its def, MAX_LINES - 1 assignments, its return
    method = "    def planted(self):\n" + _lines(MAX_LINES - 1, "        ") + "        return 0\n"
    planted.write_text(f"def short():\n    return 1\n\n\nclass Robot:\n{method}", encoding="utf-8")
    assert too_long(tmp_path, set()) == {("pkg/mod.py", "Robot.planted"): MAX_LINES + 1}
    assert too_long(tmp_path, {("pkg/mod.py", "Robot.planted")}) == {}
    # a function of exactly MAX_LINES lines passes
    planted.write_text("def edge():\n" + _lines(MAX_LINES - 2, "    ") + "    return 0\n", encoding="utf-8")
    assert function_lengths(planted.read_text(encoding="utf-8")) == {"edge": MAX_LINES}
    assert too_long(tmp_path, set()) == {}
