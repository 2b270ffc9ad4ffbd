"""Section 5.4 built-ins: one Pioneer leads two AmigoBots in line, column and wedge (Figure 5.10)."""

import dataclasses

import numpy as np
import pytest

import formationlab as fl
from formationlab.experiments.runner import run_scenario

NAMES = ["fig5.10a", "fig5.10b", "fig5.10c"]


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("seed", [1, 7, 2030])
def test_the_pattern_is_established_and_held_in_simulation(name, seed):
    result, summary = run_scenario(fl.load_scenario(name), rng=seed)
    verdicts = {c["id"]: c for c in summary["claims"]}
    assert set(verdicts) == {"established", "held", "apart"}
    assert all(c["passed"] for c in verdicts.values()), verdicts
    # indoor sizes: the Pioneer leads, the two AmigoBots follow; all inside a 9 m x 12 m hall
    assert np.allclose(result.footprints, [[0.455, 0.381], [0.33, 0.28], [0.33, 0.28]])
    span = result.poses[..., :2].max(axis=(0, 1)) - result.poses[..., :2].min(axis=(0, 1))
    assert (span < [9.0, 12.0]).all()
    assert np.abs(result.commands[..., 0]).max() <= 0.6


@pytest.mark.parametrize(
    ("name", "override", "fails"),
    [
        ("fig5.10c", {"gains.lambda_x": 0.05, "gains.lambda_y": 0.05}, "established"),  # too slow a law
        ("fig5.10b", {"t_final": 30.0}, "held"),  # ends in the turn's wake, before the column is straight
    ],
)
def test_each_claim_fails_where_it_should(name, override, fails):
    _, summary = run_scenario(fl.load_scenario(name, overrides=override), rng=1)
    verdicts = {c["id"]: c["passed"] for c in summary["claims"]}
    assert verdicts[fails] is False, verdicts


def test_apart_fails_when_two_robots_touch():
    """The guard keeps simulated robots apart; on robots, noise or a slipping wheel can still bring two
    together, and the claim must notice: here follower 1 is recorded 20 cm behind the leader for 1 s."""
    from formationlab.results.claims import evaluate_claims

    scenario = fl.load_scenario("fig5.10a")
    result, _ = run_scenario(scenario, rng=1)
    poses = result.poses.copy()
    lead = poses[100:110, 0]
    poses[100:110, 1, :2] = lead[:, :2] - 0.2 * np.stack([np.cos(lead[:, 2]), np.sin(lead[:, 2])], axis=1)
    poses[100:110, 1, 2] = lead[:, 2]
    touched = dataclasses.replace(result, poses=poses)
    verdicts = {c["id"]: c for c in evaluate_claims(touched, list(scenario.claims))}
    assert verdicts["apart"]["passed"] is False
    assert verdicts["apart"]["value"] == 10
