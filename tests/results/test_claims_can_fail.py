"""Every claim kind fails under a setting it exists to catch (docs/swarm-control.md, docs/theory.md §9).

Each case runs a built-in scenario with a deliberately bad setting (mostly shortened, the PSO-tuned ones
with ``tuning.mode = "fixed"``) and evaluates the built-in's own claim, threshold included. The printed
readings of the errata get their own cases: E2 (``law = "printed"``), E4 (the printed column case 1),
E11 (the swarm fitness maximised) and E15 (no reverse in the release, ``v_rev = 0``).
"""

from dataclasses import replace
from functools import cache
from typing import Any

import numpy as np
import pytest

from formationlab.control.swarm import kernel as swarm_kernel
from formationlab.control.swarm.controller import SwarmParams
from formationlab.experiments.runner import run_scenario
from formationlab.results.claims import CLAIM_KINDS, evaluate_claims
from formationlab.results.trajectory import Trajectory
from formationlab.scenarios import ScenarioError, load_scenario
from formationlab.sim.simulation import Simulation

FIXED = {"tuning.mode": "fixed"}


@cache
def _run(name: str, overrides: tuple[tuple[str, Any], ...] = ()) -> tuple[Trajectory, dict[str, Any]]:
    return run_scenario(load_scenario(name, overrides=dict(overrides)))


@cache
def _sim(name: str, overrides: tuple[tuple[str, Any], ...] = ()) -> Trajectory:
    return Simulation(load_scenario(name, overrides=dict(overrides))).run()


def _claims(name: str, **overrides: Any) -> dict[str, dict[str, Any]]:
    _, summary = _run(name, tuple(sorted(overrides.items())))
    return {c["id"]: c for c in summary["claims"]}


def _claim_of(name: str, claim_id: str) -> Any:
    return next(c for c in load_scenario(name).claims if c.id == claim_id)


# (kind, scenario, claim id, bad overrides, why it must fail)
CASES = [
    (
        "straight_slot_error",
        "fig5.1a",
        "C5.1-1",
        {"bounds.v_max": 0.5, "t_final": 40.0},
        "slower than the leader",
    ),
    ("last_follower_speed_in_turns", "fig5.1b", "C5.1-2", {"bounds.omega_max": 0.05}, "cannot turn inside"),
    ("moderate_turn_curvature", "fig5.1b", "C5.1-3", {"bounds.v_max": 0.5}, "left behind in the turn"),
    (
        "final_slot_error",
        "sl-line-2",
        "slots",
        {"gains.lambda_x": 0.01, "gains.lambda_y": 0.01, "t_final": 20.0},
        "gains too weak to converge",
    ),
    ("min_separation", "sl-column-1", "apart", {"formation.scheme": "sl-column-1-printed"}, "erratum E4"),
    ("decay_rate_error", "fig5.1a", "decay", {"law": "printed", "t_final": 30.0}, "erratum E2"),
    (
        "max_position_error",
        "fig5.3",
        "C5.2-1a",
        {**FIXED, "gains.lambda_x": 0.02, "gains.lambda_y": 0.02, "t_final": 60.0},
        "gains too weak",
    ),
    (
        "max_heading_error",
        "fig5.3",
        "C5.2-1b",
        {**FIXED, "gains.lambda_x": 0.02, "gains.lambda_y": 0.02, "t_final": 60.0},
        "gains too weak",
    ),
    (
        "speed_saturation_fraction",
        "fig5.4",
        "C5.2-2a",
        {**FIXED, "bounds.v_max": 100.0, "bounds.v_min": -100.0, "t_final": 60.0},
        "no bound to saturate",
    ),
    (
        "min_speed_ratio",
        "fig5.6",
        "C5.2-4a",
        {**FIXED, "bounds.v_min": 0.5, "t_final": 60.0},
        "cannot slow down",
    ),
    (
        "violations_in_turns",
        "fig5.5",
        "C5.2-3b",
        {**FIXED, "formation.scheme": "ml-column", "t_final": 60.0},
        "a chain has no (2.18) violations",
    ),
    (
        "path_length_ratio",
        "fig5.2a",
        "C5.1-4a",
        {"formation.scheme": "sl-column-2", "t_final": 40.0},
        "the chain replaced by the reference's single-leader column",
    ),
    (
        "loss_time_ratio",
        "fig5.2a",
        "C5.1-4b",
        {"formation.scheme": "sl-column-2", "t_final": 40.0},
        "the chain replaced by the reference's single-leader column",
    ),
    ("reach_error", "fig5.8a", "C5.3-1", {"swarm.objective": "printed", "t_final": 40.0}, "erratum E11"),
    (
        "reference_reaches",
        "fig5.9a",
        "C5.3-5",
        {"swarm.objective": "printed", "t_final": 40.0},
        "erratum E11",
    ),
    (
        "turn_rate_variation",
        "fig5.8a",
        "C5.3-2",
        {"swarm.particles": 5, "swarm.iterations": 2, "t_final": 40.0},
        "a half-converged swarm",
    ),
    # the guard keeps overlaps at 0 whatever the freeze does: the bad setting here is the guard taken out
    (
        "overlaps",
        "deadlock-headon",
        "C5.3-3",
        {"swarm.s_safe": 0.0, "swarm.close_range": 0.0, "unguarded": True},
        "no blocking at all, no guard",
    ),
    (
        "deadlocks",
        "deadlock-headon",
        "dead-lock",
        {"swarm.s_safe": 0.0, "swarm.close_range": 0.0},
        "no safety radius, nobody blocks",
    ),
    ("unreleased_deadlocks", "deadlock-headon", "C5.3-4", {"swarm.v_rev": 0.0}, "erratum E15"),
    # the doorway of passage-lf3 with the world-triggered change off (docs/theory.md §13)
    (
        "change_before_passage",
        "passage-lf3",
        "P-1",
        {"formation.trigger.enabled": False},
        "no trigger, no change",
    ),
    (
        "return_after_passage",
        "passage-lf3",
        "P-5",
        {"formation.trigger.enabled": False},
        "no trigger, no return",
    ),
    (
        "obstacle_clearance",
        "passage-lf3",
        "P-3",
        {"formation.trigger.enabled": False},
        "the guard holds the wedge 4 mm from the wall",
    ),
    # the navigation built-ins: a freeze radius of 15 m (twice the chapter's) makes the vehicles wait for
    # each other; a terminal phase that stops 0.3 m short leaves vehicles off their slots
    ("establishment_ratio", "static-7", "N7-1", {"swarm.static_s_safe": 5.0}, "vehicles wait"),
    ("unsettled", "static-7", "N7-2", {"swarm.arrive_tolerance": 0.3}, "the terminal phase stops short"),
]


def test_every_claim_kind_has_a_failing_case():
    # passage and obstacle_overlaps fail in tests/scenarios/test_world_runs.py (narrow-passage built-ins),
    # zero_dynamics_violations in tests/scenarios/test_passage_trigger.py (a leader turn beyond (2.18))
    covered = {c[0] for c in CASES} | {"turn_heading_peak_ratio", "iae_ratio", "passage", "obstacle_overlaps"}
    covered |= {"zero_dynamics_violations"}
    assert covered == set(CLAIM_KINDS)


@pytest.mark.parametrize(("kind", "name", "claim_id", "bad", "why"), CASES, ids=[c[0] for c in CASES])
def test_claim_fails_under_a_bad_setting(kind, name, claim_id, bad, why, unguarded_run):
    fields = dict(bad)
    if fields.pop("unguarded", False):
        _, summary = unguarded_run(name, None, tuple(sorted(fields.items())))
        claim = {c["id"]: c for c in summary["claims"]}[claim_id]
    else:
        claim = _claims(name, **fields)[claim_id]
    assert claim["kind"] == kind
    assert claim["passed"] is False, (why, claim)


# --- the same claims pass where they should (the controls of the cases above) ----------------------


@pytest.mark.parametrize(
    ("name", "overrides", "ids"),
    [
        ("fig5.1a", {"t_final": 30.0}, {"decay"}),
        ("sl-column-1", {}, {"slots", "apart"}),
        ("deadlock-headon", {}, {"dead-lock", "C5.3-1", "C5.3-3", "C5.3-4"}),
        ("fig5.8a", {"t_final": 40.0}, {"C5.3-2", "C5.3-3", "C5.3-4"}),
        ("static-7", {}, {"N7-1", "N7-2", "N7-3", "N7-4"}),
    ],
)
def test_the_same_claims_pass_with_the_built_in_settings(name, overrides, ids):
    claims = _claims(name, **overrides)
    assert all(claims[i]["passed"] for i in ids), {i: claims[i]["value"] for i in ids}


def test_E4_printed_column_reaches_its_slots_but_fails_the_separation():
    claims = _claims("sl-column-1", **{"formation.scheme": "sl-column-1-printed"})
    assert claims["slots"]["passed"]  # every follower reaches the one shared slot
    assert claims["apart"]["value"] < 1e-3


def test_E2_printed_law_misses_the_decay_rate_the_corrected_law_keeps():
    good = _claims("fig5.1a", t_final=30.0)["decay"]["value"]
    bad = _claims("fig5.1a", law="printed", t_final=30.0)["decay"]["value"]
    assert good < 0.02 < 0.1 < bad


# --- E11: the fitness maximised as printed --------------------------------------------------------


def test_E11_printed_objective_never_reaches_and_the_default_is_unchanged():
    short = {"t_final": 40.0}
    printed = _claims("fig5.8a", **{**short, "swarm.objective": "printed"})
    assert printed["C5.3-1"]["value"] is None  # never all within the reach radius
    default, _ = _run("fig5.8a", tuple(sorted(short.items())))
    explicit, _ = _run("fig5.8a", tuple(sorted({**short, "swarm.objective": "min"}.items())))
    np.testing.assert_array_equal(default.poses, explicit.poses)
    far = Simulation(load_scenario("fig5.8a", overrides={**short, "swarm.objective": "printed"}), 1).run()
    assert far.slot_distance[-1].mean() > default.slot_distance[-1].mean() + 10.0


def test_E11_printed_objective_is_checked():
    with pytest.raises(ValueError, match="objective"):
        SwarmParams(objective="max")  # type: ignore[arg-type]
    with pytest.raises(ScenarioError, match="objective"):
        load_scenario("fig5.8a", overrides={"swarm.objective": "max"})
    if swarm_kernel.available():
        with pytest.raises(ValueError, match="numpy"):
            SwarmParams(objective="printed", backend="numba")
        with pytest.raises(ScenarioError, match="objective"):
            load_scenario("fig5.8a", overrides={"swarm.objective": "printed", "swarm.backend": "numba"})


# --- E15: no reverse in the release ----------------------------------------------------------------


def test_E15_printed_v_nonnegative_releases_without_a_backward_move():
    """With v >= 0 always (v_rev = 0) the head-on pair still untangles by turning in place, but no release
    moves backward: C5.3-4 counts every release, the other claims still pass."""
    result, summary = _run("deadlock-headon", (("swarm.v_rev", 0.0),))
    claims = {c["id"]: c for c in summary["claims"]}
    releases = sum(e["type"] == "release" for e in result.events)
    assert releases >= 1
    assert (result.commands[..., 0] >= 0).all()
    assert claims["C5.3-4"]["value"] == releases
    assert claims["C5.3-1"]["passed"]
    assert claims["C5.3-3"]["passed"]
    corrected, _ = _run("deadlock-headon")
    assert (corrected.commands[corrected["released"], 0] < 0).all()


# --- the kinds whose bad setting is made on the record --------------------------------------------


def test_turn_heading_peak_ratio_needs_the_absolute_floor():
    """C5.2-3a on a fixed-gain fig5.5 run, then on the same run with every error scaled to round-off: the
    ratio is the same, and only the floor makes the second fail."""
    result, _ = _run("fig5.5", tuple(sorted({**FIXED, "t_final": 60.0}.items())))
    claim = replace(_claim_of("fig5.5", "C5.2-3a"), threshold=1.5)
    (real,) = evaluate_claims(result, [claim])
    tiny = replace(result, channels={**result.channels, "errors": result["errors"] * 1e-6})
    (noise,) = evaluate_claims(tiny, [claim])
    (no_floor,) = evaluate_claims(tiny, [replace(claim, params={**claim.params, "floor": 0.0})])
    assert real["passed"]
    assert no_floor["passed"]
    assert no_floor["value"] == pytest.approx(real["value"])
    assert not noise["passed"]


def test_iae_ratio_fails_for_a_badly_tuned_diamond():
    """C5.2-5a (diamond IAE below the column's) with the column's reference at the fixed gains and the
    diamond at gains 25 times weaker."""
    short = {**FIXED, "t_final": 60.0}
    weak = _sim("fig5.7", tuple(sorted({**short, "gains.lambda_x": 0.02, "gains.lambda_y": 0.02}.items())))
    good = _sim("fig5.7", tuple(sorted(short.items())))
    column = _sim("fig5.5", tuple(sorted(short.items())))
    claim = _claim_of("fig5.7", "C5.2-5a")
    (ok,) = evaluate_claims(good, [claim], lambda name: column)
    (bad,) = evaluate_claims(weak, [claim], lambda name: column)
    assert ok["passed"]
    assert not bad["passed"]
