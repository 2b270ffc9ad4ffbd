"""The direct swarm-based controller of section 4: each robot's PSO picks its command (docs/theory.md §8).

``controller.py`` holds ``SwarmController`` (assignment, moving slots, freeze and release, the PSO per
robot), its settings ``SwarmParams``, the moving slots ``MovingFormation`` and the patterns
(``PATTERNS``, ``pattern_slots``); ``settings.py`` declares the ``[swarm]`` table once (``SWARM``: each
field's name, type, default, range and doc, and the cross-field rules), from which ``SwarmParams``
takes its defaults and the scenario reader and docs/scenarios.md their fields; ``fitness.py`` the
fitness (4.4)-(4.6) in its numpy and scalar forms; ``kernel.py`` and ``fused.py`` the compiled step of
the optional ``numba`` backend (``[fast]`` extra).

To add a ``[swarm]`` field: one ``Setting`` in ``SWARM`` (``settings.py``, and a ``Rule`` if it depends on
another field), the attribute of ``SwarmParams`` and its use; tests/scenarios/test_schema.py keeps the
docs table equal to the declaration (docs/extending.md). A pattern is a name in ``PATTERNS`` and its
slots in ``pattern_slots`` (tests/control/swarm/test_patterns.py). Any change to the step must keep
both backends equal: tests/control/swarm/test_backend.py and test_fused.py compare them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from formationlab import _lazy

if TYPE_CHECKING:
    from formationlab.control.swarm.controller import (
        PATTERNS,
        MovingFormation,
        SwarmController,
        SwarmParams,
        pattern_slots,
        slot_speeds,
    )
    from formationlab.control.swarm.settings import SWARM

_LAZY: dict[str, tuple[str, ...]] = {
    "formationlab.control.swarm.controller": (
        "PATTERNS",
        "MovingFormation",
        "SwarmController",
        "SwarmParams",
        "pattern_slots",
        "slot_speeds",
    ),
    "formationlab.control.swarm.settings": ("SWARM",),
}

__all__ = [
    "PATTERNS",
    "SWARM",
    "MovingFormation",
    "SwarmController",
    "SwarmParams",
    "pattern_slots",
    "slot_speeds",
]

__getattr__, __dir__ = _lazy.attach(__name__, _LAZY)
