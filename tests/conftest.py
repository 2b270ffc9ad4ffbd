"""Shared test settings (the hypothesis profile) and helpers used by tests in several folders."""

import os
from collections.abc import Callable, Sequence
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, settings

from formationlab.control.safety.protocol import SafetyContext, SafetyFilter, SafetyOutcome
from formationlab.control.swarm.controller import MovingFormation, SwarmController, SwarmParams, freeze_filter
from formationlab.experiments.runner import run_scenario
from formationlab.results.claims import evaluate_claims
from formationlab.results.summary import summarize
from formationlab.results.trajectory import Trajectory
from formationlab.scenarios import load_scenario
from formationlab.sim.simulation import Simulation

# Derandomised so that CI and every developer see the same examples; FORMATIONLAB_HYPOTHESIS=explore
# turns the random search back on.
settings.register_profile("ci", derandomize=True, deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("explore", deadline=None, max_examples=500)
settings.load_profile(os.environ.get("FORMATIONLAB_HYPOTHESIS", "ci"))


# --- shared helpers ---------------------------------------------------------------------------------


def _toy_trajectory(errors_follower: Sequence[float], dt: float = 1.0, tol: float = 0.1) -> Trajectory:
    """A 2-robot leader-follower run whose follower has the given position-error history (e_x only)."""
    T = len(errors_follower)
    errors = np.full((T, 2, 3), np.nan)
    errors[:, 1, 0] = errors_follower
    errors[:, 1, 1:] = 0.0
    poses = np.zeros((T, 2, 3))
    poses[:, 1, 0] = -3.0 - np.arange(T) * 0.1
    return Trajectory(
        scenario="toy",
        seed=0,
        dt=dt,
        t=np.arange(T) * dt,
        poses=poses,
        commands=np.zeros((T - 1, 2, 2)),
        footprints=np.zeros((2, 2)),
        channels={
            "errors": errors,
            "margin": np.column_stack([np.full(T, np.nan), np.linspace(-1, 1, T)]),
            "saturated": np.zeros((T - 1, 2, 2), dtype=bool),
            "parent": np.array([-1, 0]),
            "offsets": np.array([[np.nan] * 4, [0, 0, 1, 0]]),
            "slots": np.array([[0.0, 0.0], [-1.0, 0.0]]),
            "segments": np.array([[10.0, 1.0, 0.0]]),
            "lam": np.stack([np.full((T - 1, 2), np.nan), np.full((T - 1, 2), 0.5)], axis=1),
            "tune_fallback": np.zeros((T - 1, 2), dtype=bool),
            "tune_fitness": np.full((T - 1, 2), np.nan),
        },
        meta={"controller": "leader-follower", "tolerance": tol, "tuning": "fixed"},
    )


@pytest.fixture
def toy_trajectory() -> Callable[..., Trajectory]:
    """``toy_trajectory(errors_follower, dt=1.0, tol=0.1)``: a hand-made 2-robot leader-follower run."""
    return _toy_trajectory


# A tuned scenario file in which every [tuning] field is written out, each line once, so that an edit of
# one line introduces exactly one fault (tests/test_cli_tuning.py, tests/scenarios/test_tuning_table.py,
# tests/experiments/test_run_scenario.py).
TUNED_FILE = """\
name = "tuned"
seed = 2
dt = 0.05
t_final = 3.0
tolerance = 0.05

[formation]
scheme = "wedge"
n_followers = 4
spacing = 1.0

[leader]
pose = [0.0, 0.0, 0.0]
segments = [[3.0, 1.0, 0.0]]

[gains]
lambda_x = 0.5
lambda_y = 0.5

[bounds]
v_min = -1.0
v_max = 2.5
omega_max = 1.5

[initial]
mode = "random"
distance = [8.0, 20.0]

[tuning]
mode = "one-step"
box = [0.1, 2.0]
particles = 8
iterations = 6
w = 0.7298
c1_max = 1.49618
c2_max = 1.49618
max_reinit = 10

[[claims]]
id = "still-gathering"
text = "Three seconds is too short to gather: some follower is still more than 1 m off."
kind = "max_position_error"
t_start = 2.0
compare = ">"
threshold = 1.0
"""

# The line of TUNED_FILE that holds each field (``mode = `` occurs twice, hence the explicit table).
TUNED_LINES = {
    "dt": "dt = 0.05",
    "t_final": "t_final = 3.0",
    "tuning.mode": 'mode = "one-step"',
    "tuning.box": "box = [0.1, 2.0]",
    "tuning.particles": "particles = 8",
    "tuning.iterations": "iterations = 6",
    "tuning.w": "w = 0.7298",
    "tuning.c1_max": "c1_max = 1.49618",
    "tuning.c2_max": "c2_max = 1.49618",
    "tuning.max_reinit": "max_reinit = 10",
}


def edit_once(base: str, old: str, new: str) -> str:
    """Replace the single occurrence of ``old`` in ``base`` (so that a case has exactly one fault)."""
    assert base.count(old) == 1, f"{old!r} must occur exactly once in the base text"
    return base.replace(old, new)


class TunedFile:
    """TUNED_FILE, its field lines, and a writer of edited copies (the ``tuned`` fixture)."""

    text = TUNED_FILE
    lines = TUNED_LINES

    @staticmethod
    def edit(base: str, old: str, new: str) -> str:
        return edit_once(base, old, new)

    def write(self, tmp_path: Path, edits: dict[str, str] | None = None, name: str = "tuned.toml") -> Path:
        """TUNED_FILE with ``{field: new line}`` edits, written to ``tmp_path / name``."""
        text = TUNED_FILE
        for key, line in (edits or {}).items():
            text = edit_once(text, TUNED_LINES[key], line)
        path = tmp_path / name
        path.write_text(text, encoding="utf-8")
        return path


@pytest.fixture(scope="session")
def tuned() -> TunedFile:
    """The fully written-out tuned scenario file of the tuning tests (:class:`TunedFile`)."""
    return TunedFile()


# --- scenario runs shared by several tests ---------------------------------------------------------


@cache
def _scenario_run(
    name: str, seed: int | None, overrides: tuple[tuple[str, Any], ...] = ()
) -> tuple[Trajectory, dict[str, Any]]:
    return run_scenario(load_scenario(name, overrides=dict(overrides)), rng=seed)


class NoGuard:
    """The hard guard taken out, for the tests that show what the chapter's rules alone let happen.

    It keeps the guard's ``settings`` (the obstacles and the site), which the fitness's repulsion reads.
    """

    def __init__(self, settings: Any) -> None:
        self.settings = settings

    def reset(self, n_robots: int) -> None:
        pass

    def filter(self, t: float, poses: Any, nominal: Any, context: SafetyContext) -> SafetyOutcome:
        cmd = np.array(nominal, dtype=float)
        none = np.zeros(cmd.shape[0], dtype=bool)
        return SafetyOutcome(commands=cmd, frozen=none, released=none.copy())


@cache
def _unguarded_run(
    name: str, seed: int | None, overrides: tuple[tuple[str, Any], ...] = ()
) -> tuple[Trajectory, dict[str, Any]]:
    scenario = load_scenario(name, overrides=dict(overrides))
    sim = Simulation(scenario, seed)
    sim.controller.guard = NoGuard(sim.controller.guard.settings)  # type: ignore[attr-defined]
    result = sim.run()
    own = [c for c in scenario.claims if c.kind != "reference_reaches"]
    return result, summarize(result, evaluate_claims(result, own))


@pytest.fixture(scope="session")
def unguarded_run() -> Callable[..., tuple[Trajectory, dict[str, Any]]]:
    """Like ``scenario_run``, with the guard taken out (:class:`NoGuard`) and without reference claims."""
    return _unguarded_run


@pytest.fixture(scope="session")
def scenario_run() -> Callable[..., tuple[Trajectory, dict[str, Any]]]:
    """``scenario_run(name, seed, overrides=((field, value), ...))``: ``run_scenario`` of a built-in
    scenario (claims included), cached for the session; the results are shared, do not modify them."""
    return _scenario_run


# --- the swarm controller stepped by hand (tests/control/swarm) --------------------------------------


class RecordingFilter:
    """A safety filter that delegates to another one and keeps its last outcome (with the blocking matrix)."""

    def __init__(self, inner: SafetyFilter) -> None:
        self.inner = inner
        self.last: SafetyOutcome | None = None

    def reset(self, n_robots: int) -> None:
        self.inner.reset(n_robots)
        self.last = None

    def filter(self, t: float, poses: Any, nominal: Any, context: SafetyContext) -> SafetyOutcome:
        self.last = self.inner.filter(t, poses, nominal, context)
        return self.last


def _swarm_controller(
    params: SwarmParams,
    slots: Any,
    speeds: Any = None,
    *,
    seed: int = 0,
    assignment: str = "given",
) -> tuple[SwarmController, RecordingFilter]:
    """A swarm controller on still (or moving) slots, its stream seeded, its freeze filter recorded."""
    pts = np.asarray(slots, dtype=float)
    vel = np.zeros(len(pts)) if speeds is None else np.asarray(speeds, dtype=float)
    recorder = RecordingFilter(freeze_filter(params))
    ctrl = SwarmController(
        params,
        MovingFormation(slots=pts, speeds=vel),
        assignment,
        np.random.default_rng(seed),
        safety=recorder,
    )
    return ctrl, recorder


@pytest.fixture
def swarm_controller() -> Callable[..., tuple[SwarmController, RecordingFilter]]:
    """``swarm_controller(params, slots, speeds=None, seed=0, assignment="given")`` ->
    ``(SwarmController, RecordingFilter)``: the chapter's freeze filter, its last outcome kept."""
    return _swarm_controller
