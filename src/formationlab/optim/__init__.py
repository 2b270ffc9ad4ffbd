"""Batched particle swarm optimisation: the one engine every tuner and the swarm controller call.

``pso.py`` minimises ``B`` independent problems at once (positions ``(B, P, D)``, a vectorised cost, box
bounds per swarm, an optional feasibility test) with the update (3.1)-(3.2): ``minimize`` with its
``PSOOptions`` returns a ``PSOResult``; ``stability`` is the convergence analysis of the coefficients
(docs/theory.md §6.2, §6.3). Two engines give the same particles bit for bit: numpy, and compiled loops
(``PSOOptions.engine = "numba"``, the ``[fast]`` extra). It knows no robots and imports no other package.

To add a boundary rule: its name in ``BOUNDARIES`` and its handling in both engines of ``pso.py``;
tests/optim/test_pso_engine.py keeps the engines equal and tests/optim/test_pso.py the update itself.
docs/pso-and-tuning.md describes the engine and its readings.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from formationlab import _lazy

if TYPE_CHECKING:
    from formationlab.optim.pso import (
        BOUNDARIES,
        CLERC_KENNEDY,
        PSOOptions,
        PSOResult,
        PSOStability,
        minimize,
        stability,
    )

_LAZY: dict[str, tuple[str, ...]] = {
    "formationlab.optim.pso": (
        "BOUNDARIES",
        "CLERC_KENNEDY",
        "PSOOptions",
        "PSOResult",
        "PSOStability",
        "minimize",
        "stability",
    ),
}

__all__ = ["BOUNDARIES", "CLERC_KENNEDY", "PSOOptions", "PSOResult", "PSOStability", "minimize", "stability"]

__getattr__, __dir__ = _lazy.attach(__name__, _LAZY)
