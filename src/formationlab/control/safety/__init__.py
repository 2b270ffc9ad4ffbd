"""Safety filters: what stands between a controller's nominal commands and the robots.

``protocol.py`` is the seam (``SafetyFilter``: ``reset(n)``, ``filter(t, poses, nominal, context) ->
SafetyOutcome``) with ``PassThrough``; ``freeze.py`` the chapter's freeze and dead-lock release
(4.11)-(4.16); ``orca.py`` and ``cbf.py`` two baselines on points ahead (``_unicycle.py``); ``guard.py``
the hard guard every controller applies last. ``methods.py`` holds the table of ``[safety] method``
choices, read by the scenario reader, ``formationlab list`` and ``sim/build.py``; ``check.py`` the
contract check :func:`check_safety_filter` (also ``formationlab.check_safety_filter``).

To add a method: write its module, with the filter class and ``build(settings: SafetySettings)`` that
makes it with the module's own defaults (and ``available()`` if it needs an extra); add one
``SafetyMethod`` entry (name, module, fields, extra) to ``METHODS`` in ``methods.py``. Then
tests/control/safety/test_check.py runs the contract check over it, and ``[safety] method = "NAME"``
works in any scenario; document it in docs/scenarios.md (``[safety]``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from formationlab import _lazy

if TYPE_CHECKING:
    from formationlab.control.safety.check import SafetyCheckError, check_safety_filter
    from formationlab.control.safety.freeze import FreezeFilter, SafetyParams, blocking_pairs, deadlocked
    from formationlab.control.safety.guard import Guard, GuardSettings, start_conflicts
    from formationlab.control.safety.methods import (
        METHODS,
        SafetyField,
        SafetyMethod,
        SafetySettings,
        SafetySettingsError,
        safety_method,
    )
    from formationlab.control.safety.protocol import PassThrough, SafetyContext, SafetyFilter, SafetyOutcome

#: Where each public name lives, imported on first use (so that the table is read without numpy).
_LAZY: dict[str, tuple[str, ...]] = {
    "formationlab.control.safety.check": ("SafetyCheckError", "check_safety_filter"),
    "formationlab.control.safety.freeze": ("FreezeFilter", "SafetyParams", "blocking_pairs", "deadlocked"),
    "formationlab.control.safety.guard": ("Guard", "GuardSettings", "start_conflicts"),
    "formationlab.control.safety.methods": (
        "METHODS",
        "SafetyField",
        "SafetyMethod",
        "SafetySettings",
        "SafetySettingsError",
        "safety_method",
    ),
    "formationlab.control.safety.protocol": ("PassThrough", "SafetyContext", "SafetyFilter", "SafetyOutcome"),
}

__all__ = [
    "METHODS",
    "FreezeFilter",
    "Guard",
    "GuardSettings",
    "PassThrough",
    "SafetyCheckError",
    "SafetyContext",
    "SafetyField",
    "SafetyFilter",
    "SafetyMethod",
    "SafetyOutcome",
    "SafetyParams",
    "SafetySettings",
    "SafetySettingsError",
    "blocking_pairs",
    "check_safety_filter",
    "deadlocked",
    "safety_method",
    "start_conflicts",
]

__getattr__, __dir__ = _lazy.attach(__name__, _LAZY)
