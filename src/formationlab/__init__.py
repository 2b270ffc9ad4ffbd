"""formationlab: cooperative control of groups of mobile robots.

Reproduces and extends the chapter "Swarm-Based Cooperative Control for a Group of Mobile Robots":
unicycle robots, the generic leader-follower controller with its (H, K, L, R) configuration parameters,
formation schemes, PSO tuning of the attenuation rates, the direct swarm-based controller, and the
chapter's simulations.

``import formationlab`` is quick: it imports none of the package's modules (nor numpy, scipy or
matplotlib); each name below is imported from its module when it is first used (PEP 562).

The layout (each package imports only from those before it): ``core`` (geometry, robot model, paths,
formations, assignment), ``optim`` (PSO), ``control`` (the Controller protocol, the leader-follower and
swarm controllers, the SafetyFilter seam), ``results`` (one Trajectory, its summary, claims and files),
``scenarios``, ``sim`` (the one time loop), ``viz``, ``experiments`` (run, compare), then the CLI.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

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
    from formationlab.control.safety.check import check_safety_filter
    from formationlab.control.safety.freeze import FreezeFilter, SafetyParams, blocking_pairs, deadlocked
    from formationlab.control.safety.guard import Guard, GuardSettings, start_conflicts
    from formationlab.control.safety.protocol import PassThrough, SafetyContext, SafetyFilter, SafetyOutcome
    from formationlab.control.swarm.controller import (
        MovingFormation,
        SwarmController,
        SwarmParams,
        pattern_slots,
    )
    from formationlab.core.assignment import assign
    from formationlab.core.formations import (
        SCHEMES,
        SIDED_SCHEMES,
        Formation,
        build_scheme,
        formation_from_rows,
    )
    from formationlab.core.geometry import min_separation, offset_point, wrap_angle
    from formationlab.core.models import Bounds, saturate, unicycle_rates, unicycle_step
    from formationlab.core.paths import BUILTIN_PATHS, Path, builtin_path
    from formationlab.core.shapes import Circle, Polygon, rectangle
    from formationlab.experiments.runner import run_scenario
    from formationlab.optim.pso import PSOOptions, minimize, stability
    from formationlab.results.claims import ClaimSpec, evaluate_claims
    from formationlab.results.io import load_result, save_result
    from formationlab.results.summary import SUMMARY_KEYS, summarize
    from formationlab.results.trajectory import Trajectory
    from formationlab.scenarios import (
        Scenario,
        ScenarioError,
        SwarmScenario,
        builtin_names,
        load_scenario,
        parse_scenario,
    )
    from formationlab.sim.build import controller_for, guard_for, initial_poses
    from formationlab.sim.loop import Loop, Progress
    from formationlab.sim.simulation import Simulation, simulate_formation

__version__ = "0.1.0"

#: Where each public name lives: imported from there on first use (a module-level __getattr__).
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
    "formationlab.control.safety.check": ("check_safety_filter",),
    "formationlab.control.safety.freeze": ("FreezeFilter", "SafetyParams", "blocking_pairs", "deadlocked"),
    "formationlab.control.safety.guard": ("Guard", "GuardSettings", "start_conflicts"),
    "formationlab.control.safety.protocol": ("PassThrough", "SafetyContext", "SafetyFilter", "SafetyOutcome"),
    "formationlab.control.swarm.controller": (
        "MovingFormation",
        "SwarmController",
        "SwarmParams",
        "pattern_slots",
    ),
    "formationlab.core.assignment": ("assign",),
    "formationlab.core.formations": (
        "SCHEMES",
        "SIDED_SCHEMES",
        "Formation",
        "build_scheme",
        "formation_from_rows",
    ),
    "formationlab.core.geometry": ("min_separation", "offset_point", "wrap_angle"),
    "formationlab.core.models": ("Bounds", "saturate", "unicycle_rates", "unicycle_step"),
    "formationlab.core.paths": ("BUILTIN_PATHS", "Path", "builtin_path"),
    "formationlab.core.shapes": ("Circle", "Polygon", "rectangle"),
    "formationlab.experiments.runner": ("run_scenario",),
    "formationlab.optim.pso": ("PSOOptions", "minimize", "stability"),
    "formationlab.results.claims": ("ClaimSpec", "evaluate_claims"),
    "formationlab.results.io": ("load_result", "save_result"),
    "formationlab.results.summary": ("SUMMARY_KEYS", "summarize"),
    "formationlab.results.trajectory": ("Trajectory",),
    "formationlab.scenarios": (
        "Scenario",
        "ScenarioError",
        "SwarmScenario",
        "builtin_names",
        "load_scenario",
        "parse_scenario",
    ),
    "formationlab.sim.build": ("controller_for", "guard_for", "initial_poses"),
    "formationlab.sim.loop": ("Loop", "Progress"),
    "formationlab.sim.simulation": ("Simulation", "simulate_formation"),
}
_WHERE = {name: module for module, names in _LAZY.items() for name in names}

__all__ = [
    "BUILTIN_PATHS",
    "SCHEMES",
    "SIDED_SCHEMES",
    "SUMMARY_KEYS",
    "Bounds",
    "Circle",
    "ClaimSpec",
    "Controller",
    "Event",
    "Formation",
    "FreezeFilter",
    "Guard",
    "GuardSettings",
    "LeaderFollowerController",
    "Loop",
    "MovingFormation",
    "PSOOptions",
    "PassThrough",
    "Path",
    "Polygon",
    "Progress",
    "SafetyContext",
    "SafetyFilter",
    "SafetyOutcome",
    "SafetyParams",
    "Scenario",
    "ScenarioError",
    "Simulation",
    "StepRecord",
    "SwarmController",
    "SwarmParams",
    "SwarmScenario",
    "Trajectory",
    "__version__",
    "assign",
    "blocking_pairs",
    "build_scheme",
    "builtin_names",
    "builtin_path",
    "check_safety_filter",
    "controller_for",
    "deadlocked",
    "drive_command",
    "error_matrices",
    "evaluate_claims",
    "formation_from_rows",
    "guard_for",
    "header_velocity",
    "initial_poses",
    "load_result",
    "load_scenario",
    "min_separation",
    "minimize",
    "offset_point",
    "parse_scenario",
    "pattern_slots",
    "rectangle",
    "run_scenario",
    "saturate",
    "save_result",
    "simulate_formation",
    "stability",
    "start_conflicts",
    "steady_turn",
    "summarize",
    "tracking_error",
    "unicycle_rates",
    "unicycle_step",
    "wrap_angle",
    "zero_dynamics",
]


def __getattr__(name: str) -> Any:
    """A public name, imported from its module on first use and then kept in this module."""
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module 'formationlab' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_WHERE})
