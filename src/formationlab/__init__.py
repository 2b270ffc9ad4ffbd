"""formationlab: cooperative control of groups of mobile robots.

Reproduces and extends the chapter "Swarm-Based Cooperative Control for a Group of Mobile Robots":
unicycle robots, the generic leader-follower controller with its (H, K, L, R) configuration parameters,
formation schemes, and the chapter's simulations. ``import formationlab`` does not import matplotlib.
"""

from formationlab.results.claims import ClaimSpec, evaluate_claims
from formationlab.core.formations import SCHEMES, SIDED_SCHEMES, Formation, build_scheme, formation_from_rows
from formationlab.core.geometry import min_separation, offset_point, wrap_angle
from formationlab.control.leader_follower import (
    LeaderFollowerController,
    drive_command,
    error_matrices,
    header_velocity,
    steady_turn,
    tracking_error,
    zero_dynamics,
)
from formationlab.core.models import Bounds, saturate, unicycle_rates, unicycle_step
from formationlab.core.paths import BUILTIN_PATHS, Path, builtin_path
from formationlab.results.leader import Result, load_result, save_result, summarize
from formationlab.experiments.runner import run_scenario
from formationlab.scenarios import Scenario, ScenarioError, builtin_names, load_scenario, parse_scenario
from formationlab.sim.loop import Progress, initial_poses, simulate, simulate_formation

__version__ = "0.1.0"

__all__ = [
    "BUILTIN_PATHS",
    "SCHEMES",
    "SIDED_SCHEMES",
    "Bounds",
    "ClaimSpec",
    "Formation",
    "LeaderFollowerController",
    "Path",
    "Progress",
    "Result",
    "Scenario",
    "ScenarioError",
    "__version__",
    "build_scheme",
    "builtin_names",
    "builtin_path",
    "drive_command",
    "error_matrices",
    "evaluate_claims",
    "formation_from_rows",
    "header_velocity",
    "initial_poses",
    "load_result",
    "load_scenario",
    "min_separation",
    "offset_point",
    "parse_scenario",
    "run_scenario",
    "saturate",
    "save_result",
    "simulate",
    "simulate_formation",
    "steady_turn",
    "summarize",
    "tracking_error",
    "unicycle_rates",
    "unicycle_step",
    "wrap_angle",
    "zero_dynamics",
]
