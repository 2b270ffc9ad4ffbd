"""Packages that explain themselves: each package docstring says in 5-15 lines what lives there, and the
package that owns each recipe of docs/extending.md names its file, its table and its test."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "formationlab"
INITS = sorted(SRC.rglob("__init__.py"))
#: (package, file, table, test) of the four recipes.
RECIPES = [
    ("formationlab.control.safety", "methods.py", "METHODS", "tests/control/safety/test_check.py"),
    ("formationlab.robots", "links.py", "LINKS", "tests/robots/test_links.py"),
    ("formationlab.results", "claims.py", "CLAIM_KINDS", "tests/results/test_claims_can_fail.py"),
    ("formationlab.control.swarm", "settings.py", "SWARM", "tests/scenarios/test_schema.py"),
]


def _name(init: Path) -> str:
    return ".".join(init.parent.relative_to(SRC.parent).parts)


def _doc(package: str) -> str:
    init = SRC.parent / package.replace(".", "/") / "__init__.py"
    return ast.get_docstring(ast.parse(init.read_text(encoding="utf-8"))) or ""


@pytest.mark.parametrize("package", [_name(p) for p in INITS])
def test_every_package_docstring_has_5_to_15_lines(package: str) -> None:
    lines = len(_doc(package).splitlines())
    assert 5 <= lines <= 15, f"{package}: {lines} lines"


@pytest.mark.parametrize(("package", "file", "table", "test"), RECIPES, ids=[r[2] for r in RECIPES])
def test_the_owner_of_each_recipe_names_its_file_table_and_test(
    package: str, file: str, table: str, test: str
) -> None:
    doc = _doc(package)
    for part in (f"``{file}``", f"``{table}``", test):
        assert part in doc, f"{package} does not name {part}"


def test_the_top_level_names_where_each_recipe_starts() -> None:
    doc = _doc("formationlab")
    for part in ("docs/extending.md", "control/safety/methods.py", "robots/links.py", "results/claims.py"):
        assert part in doc
    assert "``Setting``" in doc


def test_the_tests_a_docstring_names_exist() -> None:
    named = {t for p in INITS for t in re.findall(r"tests/[\w/]+\.py", _doc(_name(p)))}
    assert "tests/robots/test_links.py" in named
    assert sorted(t for t in named if not (ROOT / t).is_file()) == []
