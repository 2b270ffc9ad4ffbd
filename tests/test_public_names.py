"""Each package's ``__all__`` is exactly its public names (as httpx checks its own): none missing, none
stale, every one resolving to the object its module defines.

A package's public names are read from its ``__init__.py`` without running it: what it defines at the top
level (functions, classes, assignments) and what it imports from its own public modules (directly or,
for a lazily importing package, under ``TYPE_CHECKING``), leaving out names that start with ``_``. A name
imported from another package or from a private module (``cli/_common.py``) is the package's own use:
``__all__`` may list it but need not.
"""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "formationlab"
PACKAGES = sorted(
    ".".join(p.parent.relative_to(SRC.parent).parts)
    for p in SRC.rglob("__init__.py")
    if "builtin" not in p.parts
)
#: Packages whose ``__all__`` another branch rewrites: each must fail today (strict), so that the mark goes
#: once the package is fixed.
PENDING: dict[str, str] = {}


def _bindings(body: list[ast.stmt]) -> tuple[set[str], dict[str, str], list[str] | None]:
    """Names defined, names imported from formationlab (name -> module), and ``__all__`` of a module body."""
    defined: set[str] = set()
    imported: dict[str, str] = {}
    listed: list[str] | None = None
    for node in body:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            defined.add(node.name)
        elif isinstance(node, ast.Assign | ast.AnnAssign):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            for target in targets:
                for name in ast.walk(target):
                    if isinstance(name, ast.Name):
                        defined.add(name.id)
                        if name.id == "__all__" and node.value is not None:
                            listed = list(ast.literal_eval(node.value))
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("formationlab"):
            for alias in node.names:
                imported[alias.asname or alias.name] = str(node.module)
        elif isinstance(node, ast.If | ast.Try):
            inner = [*node.body, *node.orelse]
            if isinstance(node, ast.Try):
                inner += [s for h in node.handlers for s in h.body] + node.finalbody
            d, i, lst = _bindings(inner)
            defined |= d
            imported |= i
            listed = lst if lst is not None else listed
    return defined, imported, listed


def public_names(source: str, package: str) -> tuple[set[str], set[str], list[str] | None]:
    """``(required, allowed, __all__)`` of a package's ``__init__`` source.

    ``required``: the public names it defines or imports from its own public modules; ``allowed``: those
    and any other public name it imports from formationlab, and the dunders it defines (``__version__``).
    """
    defined, imported, listed = _bindings(ast.parse(source).body)
    own = {
        name
        for name, module in imported.items()
        if module.startswith(f"{package}.")
        and not any(part.startswith("_") for part in module[len(package) + 1 :].split("."))
    }
    required = {n for n in defined | own if not n.startswith("_")}
    dunders = {n for n in defined if n.startswith("__") and n.endswith("__") and n != "__all__"}
    allowed = required | {n for n in imported if not n.startswith("_")} | dunders
    return required, allowed, listed


def _import(module: str) -> object:
    try:
        return importlib.import_module(module)
    except ImportError as exc:  # an optional extra that is not installed
        pytest.skip(f"{module}: {exc}")


def _check(package: str) -> None:
    source = (SRC.parent / package.replace(".", "/") / "__init__.py").read_text(encoding="utf-8")
    required, allowed, listed = public_names(source, package)
    assert listed is not None, f"{package} has no __all__"
    assert len(listed) == len(set(listed)), f"{package}: __all__ lists a name twice"
    missing = sorted(required - set(listed))
    stale = sorted(set(listed) - allowed)
    assert (missing, stale) == ([], []), f"{package}: missing from __all__ {missing}, stale {stale}"
    mod = _import(package)
    _, imported, _ = _bindings(ast.parse(source).body)
    for name in listed:
        try:
            value = getattr(mod, name)
        except ImportError as exc:  # a lazily imported name of an optional extra
            pytest.skip(f"{package}.{name}: {exc}")
        if name in imported:  # a re-export is the very object of its module
            assert value is getattr(_import(imported[name]), name), f"{package}.{name}"
    lazy = getattr(mod, "_LAZY", {})
    assert {n for names in lazy.values() for n in names} <= set(listed), (
        f"{package}: _LAZY serves unlisted names"
    )


@pytest.mark.parametrize(
    "package",
    [
        pytest.param(p, marks=pytest.mark.xfail(strict=True, reason=PENDING[p])) if p in PENDING else p
        for p in PACKAGES
    ],
)
def test_all_is_exactly_the_public_names(package: str) -> None:
    _check(package)


def test_every_package_is_checked() -> None:
    assert {"formationlab", "formationlab.core", "formationlab.control.safety", "formationlab.cli"} <= set(
        PACKAGES
    )
    assert len(PACKAGES) >= 16


PLANTED = """\
from typing import TYPE_CHECKING, Any

from formationlab.pkg._private import helper
from formationlab.other import Borrowed

if TYPE_CHECKING:
    from formationlab.pkg.mod import Served

LIMIT = 3
_hidden = 1


def entry() -> Any: ...


__all__ = ["Borrowed", "Gone", "entry", "helper"]
"""


def test_the_check_finds_a_missing_and_a_stale_name() -> None:
    required, allowed, listed = public_names(PLANTED, "formationlab.pkg")
    assert required == {"LIMIT", "Served", "entry"}  # not Any (typing), _hidden, helper (private), Borrowed
    assert sorted(required - set(listed or ())) == ["LIMIT", "Served"]
    assert sorted(set(listed or ()) - allowed) == ["Gone"]


def test_a_name_the_top_level_dropped_is_still_in_its_package() -> None:
    import formationlab
    import formationlab.control
    import formationlab.core

    assert "wrap_angle" not in formationlab.__all__
    with pytest.raises(AttributeError, match="wrap_angle"):
        formationlab.wrap_angle  # noqa: B018
    assert formationlab.core.wrap_angle is importlib.import_module("formationlab.core.geometry").wrap_angle
    assert "steady_turn" in formationlab.control.__all__
