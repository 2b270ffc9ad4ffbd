"""formationlab: cooperative control of groups of mobile robots.

Reproduces and extends the chapter "Swarm-Based Cooperative Control for a Group of Mobile Robots": the
generic leader-follower controller with its (H, K, L, R) parameters, formation schemes, PSO tuning of the
attenuation rates, the direct swarm-based controller, and the chapter's simulations. The names here are
the entry points (load a scenario, run it, read its result; the protocols and controllers one implements
or drives); every other name is in its package, which says what it holds: ``core`` (geometry, robot
model, paths, formations), ``optim`` (PSO), ``control`` (controllers, safety filters), ``results``,
``scenarios``, ``sim`` (the one time loop), ``viz``, ``experiments``, ``robots``, ``envs``, ``cli``, each
importing only from those before it. Extending it (docs/extending.md): a safety method is a module and an
entry of ``METHODS`` (control/safety/methods.py), a robot link one of ``LINKS`` (robots/links.py), a
claim kind one of ``CLAIM_KINDS`` (results/claims.py), a scenario field a ``Setting`` in its table's
declaration (``formationlab.scenarios`` says where).

``import formationlab`` imports none of these modules (nor numpy): a name is imported on first use.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from formationlab import _lazy

if TYPE_CHECKING:
    from formationlab.control.leader_follower import LeaderFollowerController
    from formationlab.control.protocol import Controller, Event, StepRecord
    from formationlab.control.safety.check import check_safety_filter
    from formationlab.control.safety.freeze import FreezeFilter
    from formationlab.control.safety.protocol import PassThrough, SafetyContext, SafetyFilter, SafetyOutcome
    from formationlab.control.swarm.controller import MovingFormation, SwarmController, SwarmParams
    from formationlab.core.formations import Formation, build_scheme, formation_from_rows
    from formationlab.core.models import Bounds, unicycle_step
    from formationlab.core.paths import Path, builtin_path
    from formationlab.experiments.runner import run_scenario
    from formationlab.results.io import load_result, save_result
    from formationlab.results.summary import summarize
    from formationlab.results.trajectory import Trajectory
    from formationlab.scenarios import (
        Scenario,
        ScenarioError,
        SwarmScenario,
        builtin_names,
        load_scenario,
        parse_scenario,
    )
    from formationlab.sim.build import controller_for, guard_for
    from formationlab.sim.loop import Loop, Progress
    from formationlab.sim.simulation import Simulation, simulate_formation

__version__ = "0.1.0"

#: Where each public name lives: imported from there on first use.
_LAZY: dict[str, tuple[str, ...]] = {
    "formationlab.control.leader_follower": ("LeaderFollowerController",),
    "formationlab.control.protocol": ("Controller", "Event", "StepRecord"),
    "formationlab.control.safety.check": ("check_safety_filter",),
    "formationlab.control.safety.freeze": ("FreezeFilter",),
    "formationlab.control.safety.protocol": ("PassThrough", "SafetyContext", "SafetyFilter", "SafetyOutcome"),
    "formationlab.control.swarm.controller": ("MovingFormation", "SwarmController", "SwarmParams"),
    "formationlab.core.formations": ("Formation", "build_scheme", "formation_from_rows"),
    "formationlab.core.models": ("Bounds", "unicycle_step"),
    "formationlab.core.paths": ("Path", "builtin_path"),
    "formationlab.experiments.runner": ("run_scenario",),
    "formationlab.results.io": ("load_result", "save_result"),
    "formationlab.results.summary": ("summarize",),
    "formationlab.results.trajectory": ("Trajectory",),
    "formationlab.scenarios": (
        "Scenario",
        "ScenarioError",
        "SwarmScenario",
        "builtin_names",
        "load_scenario",
        "parse_scenario",
    ),
    "formationlab.sim.build": ("controller_for", "guard_for"),
    "formationlab.sim.loop": ("Loop", "Progress"),
    "formationlab.sim.simulation": ("Simulation", "simulate_formation"),
}

__all__ = [
    "Bounds",
    "Controller",
    "Event",
    "Formation",
    "FreezeFilter",
    "LeaderFollowerController",
    "Loop",
    "MovingFormation",
    "PassThrough",
    "Path",
    "Progress",
    "SafetyContext",
    "SafetyFilter",
    "SafetyOutcome",
    "Scenario",
    "ScenarioError",
    "Simulation",
    "StepRecord",
    "SwarmController",
    "SwarmParams",
    "SwarmScenario",
    "Trajectory",
    "__version__",
    "build_scheme",
    "builtin_names",
    "builtin_path",
    "check_safety_filter",
    "controller_for",
    "formation_from_rows",
    "guard_for",
    "load_result",
    "load_scenario",
    "parse_scenario",
    "run_scenario",
    "save_result",
    "simulate_formation",
    "summarize",
    "unicycle_step",
]

__getattr__, __dir__ = _lazy.attach(__name__, _LAZY)
