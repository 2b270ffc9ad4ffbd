"""Running a scenario: the one time loop, the plant, the recorder, and what a run is built from.

``loop.py`` is the one time loop (``Loop``: plant, controller and recorder, one fixed step at a time,
with ``Progress`` callbacks); ``simulation.py`` a scenario run through it (``Simulation(scenario,
seed)``, and ``simulate_formation`` for a formation and a path without a file); ``build.py`` what a run
needs from a scenario (the seed's three streams, the start poses, ``controller_for``, ``guard_for``,
and the safety filter asked of the ``METHODS`` table); ``plant.py`` how poses advance over a period
(``INTEGRATORS``: ``zoh``, ``rk4``); ``recorder.py`` the arrays a run fills; ``offline.py`` the offline
lambda tuning, an experiment that uses the loop.

A new kind of controller is wired in ``build.py`` (``controller_for``); an integrator is a name in
``INTEGRATORS`` and its case in ``plant.advance``. Results must stay bit-identical across a refactor:
``python tests/sim/reference_runs.py hash`` before and after, and tests/sim/test_determinism.py and
test_replay.py, say so.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from formationlab import _lazy

if TYPE_CHECKING:
    from formationlab.sim.build import Streams, controller_for, guard_for, initial_poses, safety_for, streams
    from formationlab.sim.loop import Loop, Progress, ProgressCallback
    from formationlab.sim.offline import tune_offline
    from formationlab.sim.plant import INTEGRATORS, advance
    from formationlab.sim.recorder import Recorder
    from formationlab.sim.simulation import Simulation, simulate_formation

_LAZY: dict[str, tuple[str, ...]] = {
    "formationlab.sim.build": (
        "Streams",
        "controller_for",
        "guard_for",
        "initial_poses",
        "safety_for",
        "streams",
    ),
    "formationlab.sim.loop": ("Loop", "Progress", "ProgressCallback"),
    "formationlab.sim.offline": ("tune_offline",),
    "formationlab.sim.plant": ("INTEGRATORS", "advance"),
    "formationlab.sim.recorder": ("Recorder",),
    "formationlab.sim.simulation": ("Simulation", "simulate_formation"),
}

__all__ = [
    "INTEGRATORS",
    "Loop",
    "Progress",
    "ProgressCallback",
    "Recorder",
    "Simulation",
    "Streams",
    "advance",
    "controller_for",
    "guard_for",
    "initial_poses",
    "safety_for",
    "simulate_formation",
    "streams",
    "tune_offline",
]

__getattr__, __dir__ = _lazy.attach(__name__, _LAZY)
