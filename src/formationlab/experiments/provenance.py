"""Where a run came from: its identity (scenario text, overrides, seed), the software, the folder name.

A run's *key* is a hash of what determines its result: the scenario file's text (its SHA-256), the
field overrides, the seed and a ``--t-final`` given on the command line. Two runs with the same key give
bit-identical results; ``formationlab run`` replaces a folder holding a run with the same key and
needs ``--force`` to replace one holding another run.
"""

from __future__ import annotations

import hashlib
import json
import platform
import sys
from collections.abc import Mapping
from importlib import metadata
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from formationlab.scenarios import AnyScenario

__all__ = [
    "canonical",
    "default_folder",
    "overrides_hash",
    "overrides_label",
    "provenance",
    "run_key",
    "versions",
]

#: Longest seed accepted on the command line and in sweep files: a SeedSequence takes any integer, but a
#: folder name must stay short.
MAX_SEED = 2**64 - 1


def canonical(value: Any) -> str:
    """Compact JSON with sorted keys: the same value always gives the same text (and hash)."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"))


def overrides_hash(overrides: Mapping[str, Any]) -> str:
    """Six hex digits of the SHA-256 of the overrides' canonical JSON (``""`` when there are none)."""
    if not overrides:
        return ""
    return hashlib.sha256(canonical(dict(overrides)).encode()).hexdigest()[:6]


def overrides_label(overrides: Mapping[str, Any], limit: int = 60) -> str:
    """``"formation.pattern=column, dt=0.1"``, cut to ``limit`` characters with an ellipsis."""
    text = ", ".join(f"{k}={json.dumps(v) if isinstance(v, str) else v}" for k, v in overrides.items())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _identity(scenario: AnyScenario, seed: int | None, t_final: float | None) -> dict[str, Any]:
    return {
        "name": scenario.name,
        "scenario_sha256": scenario.source_sha256,
        "overrides": dict(scenario.overrides),
        "seed": seed,
        "t_final": t_final,
    }


def run_key(scenario: AnyScenario, seed: int | None, t_final: float | None = None) -> str:
    """Sixteen hex digits that identify a run: same key, same result."""
    return hashlib.sha256(canonical(_identity(scenario, seed, t_final)).encode()).hexdigest()[:16]


def versions() -> dict[str, str | None]:
    """The versions of formationlab, Python, numpy and numba (None when numba is not installed)."""
    package = sys.modules.get(__name__.partition(".")[0])  # imported already: this module is inside it
    try:
        numba: str | None = metadata.version("numba")
    except metadata.PackageNotFoundError:
        numba = None
    return {
        "formationlab": getattr(package, "__version__", None),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numba": numba,
    }


def provenance(scenario: AnyScenario, seed: int | None, t_final: float | None = None) -> dict[str, Any]:
    """What ``summary.json`` and ``result.npz`` record about a run's origin.

    ``run_key``, the ``overrides``, ``t_final_override`` (``--t-final``), the ``scenario_source`` (a
    path, or ``builtin:NAME``) and its ``scenario_sha256``, and the :func:`versions`.
    """
    return {
        "run_key": run_key(scenario, seed, t_final),
        "overrides": dict(scenario.overrides),
        "t_final_override": t_final,
        "scenario_source": scenario.source,
        "scenario_sha256": scenario.source_sha256,
        **versions(),
    }


def default_folder(
    scenario: AnyScenario, seed: int, t_final: float | None = None, *, kind: str = ""
) -> FsPath:
    """``runs/NAME-sSEED``, with ``-HASH`` of the overrides (and ``--t-final``) when there are any.

    ``kind`` is inserted after the name (``"live"`` gives ``runs/NAME-live-sSEED``).
    """
    changes = dict(scenario.overrides)
    if t_final is not None:
        changes["--t-final"] = t_final
    tag = overrides_hash(changes)
    name = f"{scenario.name}-{kind + '-' if kind else ''}s{seed}{'-' + tag if tag else ''}"
    return FsPath("runs") / name
