"""Controllers: the protocol every one implements, the chapter's two, and what filters their commands.

``protocol.py`` is the seam (``Controller``: ``reset(poses)``, ``step(t, poses) -> (commands,
StepRecord)``; ``Event``); ``leader_follower.py`` the generic leader-follower law of section 2 with its
batched error, command and zero-dynamics functions; ``tuning.py`` the online PSO tuning of the
attenuation rates (section 3.5); ``swarm/`` the section-4 swarm controller (:mod:`.swarm`); ``safety/``
the filters between a nominal command and the robots, and their table of ``[safety] method`` choices
(:mod:`.safety`). Controllers import ``core`` and ``optim`` only; ``sim/build.py`` builds them from a
scenario (``controller_for``).

A controller of one's own implements ``Controller`` and runs in ``formationlab.Simulation(scenario,
controller=mine)`` (examples/own_controller.py, docs/tutorial.md §5). A safety method is added in
:mod:`.safety` (``METHODS`` in ``safety/methods.py``), a ``[swarm]`` field in :mod:`.swarm`
(``swarm/settings.py``); docs/extending.md has both recipes.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from formationlab import _lazy

if TYPE_CHECKING:
    from formationlab.control.leader_follower import (
        LeaderFollowerController,
        drive_command,
        error_matrices,
        header_velocity,
        steady_turn,
        tracking_error,
        zero_dynamics,
    )
    from formationlab.control.protocol import Controller, Event, StepRecord
    from formationlab.control.tuning import TUNING_MODES, OnlineTuner, TuningSpec

_LAZY: dict[str, tuple[str, ...]] = {
    "formationlab.control.leader_follower": (
        "LeaderFollowerController",
        "drive_command",
        "error_matrices",
        "header_velocity",
        "steady_turn",
        "tracking_error",
        "zero_dynamics",
    ),
    "formationlab.control.protocol": ("Controller", "Event", "StepRecord"),
    "formationlab.control.tuning": ("TUNING_MODES", "OnlineTuner", "TuningSpec"),
}

__all__ = [
    "TUNING_MODES",
    "Controller",
    "Event",
    "LeaderFollowerController",
    "OnlineTuner",
    "StepRecord",
    "TuningSpec",
    "drive_command",
    "error_matrices",
    "header_velocity",
    "steady_turn",
    "tracking_error",
    "zero_dynamics",
]

__getattr__, __dir__ = _lazy.attach(__name__, _LAZY)
