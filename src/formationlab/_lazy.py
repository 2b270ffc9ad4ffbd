"""A package's public names, each imported from its module on first use (PEP 562).

A package lists where its names live, ``{module: (name, ...)}``, and takes its ``__getattr__`` and
``__dir__`` from :func:`attach`; ``import formationlab.core`` then imports none of its modules (nor
numpy), and ``formationlab.core.Bounds`` imports ``core/models.py`` and keeps the class in the package.
The names are also imported under ``TYPE_CHECKING`` in the package, for type checkers and readers.

This module imports only the standard library.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Mapping
from typing import Any

__all__ = ["attach"]


def attach(
    package: str, where: Mapping[str, tuple[str, ...]]
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` of ``package``, serving the names of ``where`` (``{module: names}``).

    A name is imported from its module when first asked for and then kept in the package's namespace,
    so the second access is a plain attribute. Any other name raises ``AttributeError``.
    """
    home = {name: module for module, names in where.items() for name in names}

    def __getattr__(name: str) -> Any:
        module = home.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module), name)
        setattr(sys.modules[package], name, value)
        return value

    def __dir__() -> list[str]:
        return sorted({*vars(sys.modules[package]), *home})

    return __getattr__, __dir__
