"""The built-ins of the physical world: ``mixed-sizes`` (vehicles of seven sizes), ``narrow-passage`` (a
swarm line through a gap as a column) and ``narrow-passage-lf`` (a single-leader column through a 1 m gap).

Their claims pass on two seeds each, and each claim fails under a setting it exists to catch.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import Any

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest
from matplotlib.patches import Polygon as PolygonPatch

from formationlab.control.safety.guard import Guard
from formationlab.experiments.runner import run_scenario
from formationlab.results.claims import evaluate_claims
from formationlab.results.trajectory import Trajectory
from formationlab.scenarios import load_scenario
from formationlab.sim.simulation import Simulation
from formationlab.viz.plots import plot_swarm_trajectories

Run = Callable[..., tuple[Trajectory, dict[str, Any]]]

MIXED_LENGTHS = [3.0, 1.5, 4.5, 2.0, 3.5, 2.5, 4.0]
MIXED_WIDTHS = [2.0, 1.0, 3.0, 1.5, 2.5, 1.5, 2.5]


def _claims(summary: dict[str, Any]) -> dict[str, dict[str, Any]]:
    return {c["id"]: c for c in summary["claims"]}


def _failed(summary: dict[str, Any]) -> dict[str, Any]:
    return {c["id"]: c["value"] for c in summary["claims"] if not c["passed"]}


# --- mixed-sizes ------------------------------------------------------------------------------------


def test_mixed_sizes_has_seven_sizes() -> None:
    s = load_scenario("mixed-sizes")
    np.testing.assert_array_equal(s.vehicle_footprints, np.column_stack([MIXED_LENGTHS, MIXED_WIDTHS]))
    assert s.vehicle_footprints.min(axis=0).tolist() == [1.5, 1.0]
    assert s.vehicle_footprints.max(axis=0).tolist() == [4.5, 3.0]
    assert {c.kind for c in s.claims} == {
        "reach_error",
        "turn_rate_variation",
        "overlaps",
        "unreleased_deadlocks",
    }


@pytest.mark.parametrize("seed", [1, 4])
def test_mixed_sizes_passes_its_claims(scenario_run: Run, seed: int) -> None:
    result, summary = scenario_run("mixed-sizes", seed)
    assert set(_claims(summary)) == {"C5.3-1", "C5.3-2", "C5.3-3", "C5.3-4"}
    assert not _failed(summary), _failed(summary)
    assert summary["establishment_time"] is not None
    np.testing.assert_array_equal(result.footprints, np.column_stack([MIXED_LENGTHS, MIXED_WIDTHS]))


def test_mixed_sizes_plot_draws_each_vehicle_at_its_size(scenario_run: Run) -> None:
    result, _ = scenario_run("mixed-sizes", 1)
    n_marks = 6
    ax = plot_swarm_trajectories(result, n_marks=n_marks)
    rects = [p for p in ax.patches if isinstance(p, PolygonPatch)]
    assert len(rects) == 7 * (n_marks + 1)  # no obstacles: only the vehicles' rectangles
    for r in range(7):
        for patch in rects[r * (n_marks + 1) : (r + 1) * (n_marks + 1)]:
            nose, _, rear_left, rear_right, _ = np.asarray(patch.get_xy())[:5]
            # the drawn footprint: a rectangle with its front corners cut toward the nose
            width = np.hypot(*(rear_left - rear_right))
            length = np.hypot(*(nose - (rear_left + rear_right) / 2))
            np.testing.assert_allclose([length, width], [MIXED_LENGTHS[r], MIXED_WIDTHS[r]])


def test_mixed_sizes_overlap_claim_counts_the_larger_vehicles(scenario_run: Run) -> None:
    """C5.3-3 judges each pair at its own size: the same record with every vehicle 4 times larger overlaps
    (the line's slots are 10 m apart), at the recorded sizes it does not."""
    result, _ = scenario_run("mixed-sizes", 1)
    claim = next(c for c in load_scenario("mixed-sizes").claims if c.id == "C5.3-3")
    (ok,) = evaluate_claims(result, [claim])
    (big,) = evaluate_claims(replace(result, footprints=4.0 * result.footprints), [claim])
    assert ok["passed"]
    assert not big["passed"]


# --- narrow-passage (swarm) --------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2])
def test_narrow_passage_passes_its_claims(scenario_run: Run, seed: int) -> None:
    result, summary = scenario_run("narrow-passage", seed)
    assert set(_claims(summary)) == {"NP-1", "NP-2", "NP-3", "NP-4"}
    assert not _failed(summary), _failed(summary)
    assert summary["obstacle_overlaps"] == 0
    # it went through as a column: at the wall (x = 80..82) the vehicles are within the 8 m gap
    at_wall = (result.poses[..., 0] > 78.0) & (result.poses[..., 0] < 84.0)
    assert at_wall.any(axis=0).all()
    assert (np.abs(result.poses[..., 1])[at_wall] < 4.0).all()


@pytest.mark.slow
def test_narrow_passage_without_the_column_cannot_pass() -> None:
    """No column (the line stays a line): the line is wider than the gap, so the vehicles stay before the
    wall; the passage (NP-1) and the line after it (NP-4) fail, and still nothing touches the wall."""
    bad = {"formation.change_to": ["line", "line"], "t_final": 110.0}
    _, summary = run_scenario(load_scenario("narrow-passage", overrides=bad), rng=1)
    claims = _claims(summary)
    assert not claims["NP-1"]["passed"]
    assert claims["NP-1"]["value"] >= 3  # at most the vehicles in front of the gap get through
    assert not claims["NP-4"]["passed"]
    assert claims["NP-2"]["passed"]
    assert claims["NP-3"]["passed"]
    assert summary["obstacle_overlaps"] == 0


@pytest.mark.slow
def test_narrow_passage_overlap_and_wall_claims_can_fail(scenario_run: Run) -> None:
    """NP-3 and NP-2 measure what they say, on the passing record: vehicles 9 m long in a column 8 m apart
    overlap, and a wall moved into the gap is met."""
    result, _ = scenario_run("narrow-passage", 1)
    claims = {c.id: c for c in load_scenario("narrow-passage").claims}
    long = replace(result, footprints=result.footprints * [3.0, 1.0])
    (np3,) = evaluate_claims(long, [claims["NP-3"]])
    assert not np3["passed"]
    block = {"shape": "circle", "center": [81.0, 0.0], "radius": 1.0}
    blocked = replace(result, meta={**result.meta, "obstacles": [*result.meta["obstacles"], block]})
    (np2,) = evaluate_claims(blocked, [claims["NP-2"]])
    assert not np2["passed"]
    assert np2["value"] > 0


# --- narrow-passage-lf -------------------------------------------------------------------------------

LF_LINE = (("formation.scheme", "sl-line-1"), ("t_final", 20.0))


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2])
def test_narrow_passage_lf_passes_its_claims(scenario_run: Run, seed: int) -> None:
    result, summary = scenario_run("narrow-passage-lf", seed)
    assert set(_claims(summary)) == {"NP-1", "NP-2", "NP-3", "slots"}
    assert not _failed(summary), _failed(summary)
    assert summary["obstacle_overlaps"] == 0
    np.testing.assert_array_equal(result.footprints, [[0.4, 0.3]] * 5)


@pytest.mark.slow
def test_narrow_passage_lf_line_is_stopped_by_the_guard(scenario_run: Run) -> None:
    """sl-line-1 puts the followers beside the leader, 4 m wide: they cannot pass the 1 m gap. The guard
    stops them at the wall, so the passage (NP-1) and the slots fail while nothing touches the wall."""
    _, summary = scenario_run("narrow-passage-lf", 1, LF_LINE)
    claims = _claims(summary)
    assert not claims["NP-1"]["passed"]
    assert claims["NP-1"]["value"] == 4  # every follower is held before the wall, the leader passes
    assert not claims["slots"]["passed"]
    assert claims["NP-2"]["passed"]
    assert claims["NP-3"]["passed"]
    assert summary["obstacle_overlaps"] == 0
    assert summary["guard_interventions"] > 0


@pytest.mark.slow
def test_narrow_passage_lf_line_without_the_guards_obstacles_touches_the_wall() -> None:
    """The same line with a guard that does not know the wall: the followers drive through it and NP-2
    fails. So obstacle_overlaps = 0 above is the guard's work, not the claim's blindness."""
    scenario = load_scenario("narrow-passage-lf", overrides=dict(LF_LINE))
    sim = Simulation(scenario, 1)
    sim.controller.guard = Guard(scenario.dt)  # type: ignore[attr-defined]
    result = sim.run()
    claims = {c["id"]: c for c in evaluate_claims(result, list(scenario.claims))}
    assert not claims["NP-2"]["passed"]
    assert claims["NP-2"]["value"] > 10


@pytest.mark.slow
def test_narrow_passage_lf_overlap_claim_can_fail(scenario_run: Run) -> None:
    """NP-3 on the passing record with robots 1.2 m long: the column's robots are 1 m apart and overlap."""
    result, _ = scenario_run("narrow-passage-lf", 1)
    claim = next(c for c in load_scenario("narrow-passage-lf").claims if c.id == "NP-3")
    (ok,) = evaluate_claims(result, [claim])
    (long,) = evaluate_claims(replace(result, footprints=result.footprints * [3.0, 1.0]), [claim])
    assert ok["passed"]
    assert not long["passed"]
