"""Claims C5.1-1 to C5.1-4 of docs/theory.md §9.1 on the built-in fig5.1a/b and fig5.2a/b scenarios.

Each scenario file carries its claims with thresholds and the reason for each tolerance in a comment
(src/formationlab/scenarios/builtin/fig5.*.toml). Here they are run for several seeds (random starts
near the slots), and the main quantities are also checked directly.
"""

import numpy as np
import pytest

from formationlab.experiments.runner import run_scenario
from formationlab.results.claims import follower_path_length, loss_time
from formationlab.scenarios import load_scenario
from formationlab.sim.simulation import Simulation

EXPECTED = {
    "fig5.1a": {"C5.1-1", "C5.1-2", "decay"},
    "fig5.1b": {"C5.1-1", "C5.1-2", "C5.1-3", "decay"},
    "fig5.2a": {"C5.1-1", "C5.1-4a", "C5.1-4b"},
    "fig5.2b": {"C5.1-1", "C5.1-3", "C5.1-4a", "C5.1-4b"},
}


@pytest.mark.slow
@pytest.mark.parametrize("seed", [2, 3, 4])
@pytest.mark.parametrize("name", list(EXPECTED))
def test_claims_pass(name, seed):
    _, summary = run_scenario(load_scenario(name), rng=seed)
    claims = {c["id"]: c for c in summary["claims"]}
    assert set(claims) == EXPECTED[name]
    failed = {k: (c["value"], c["threshold"]) for k, c in claims.items() if not c["passed"]}
    assert not failed
    assert summary["settle_time"] is not None
    assert summary["saturated_fraction"] == 0.0


@pytest.mark.slow
def test_sharp_turns_violate_2_18_only_for_far_single_leader_followers():
    """Path (b) turns at 0.5 rad/s, past the existence limit of L_j >= 3 (0.354, 0.258, 0.204; §4.5)."""
    res = Simulation(load_scenario("fig5.1b"), 5).run()
    violated = (res["margin"][:, 1:] <= 0).any(axis=0)
    assert violated.tolist() == [False, True, True, True]
    chain = Simulation(load_scenario("fig5.2b"), 5).run()
    assert not (chain["margin"][:, 1:] <= 0).any()


@pytest.mark.slow
def test_chain_travels_further_and_loses_column_for_less_time():
    """C5.1-4 directly: chain vs single leader, same starts."""
    sl = Simulation(load_scenario("fig5.1b"), 6).run()
    ml = Simulation(load_scenario("fig5.2b"), 6).run()
    np.testing.assert_array_equal(sl.poses[0], ml.poses[0])
    assert follower_path_length(ml) > follower_path_length(sl)
    assert loss_time(ml, 0.5) < 0.8 * loss_time(sl, 0.5)


def test_claims_can_fail():
    """A claim whose threshold cannot be met is reported as failed with its value."""
    from dataclasses import replace

    from formationlab.results.claims import ClaimSpec

    sc = load_scenario("sl-line-2")
    strict = ClaimSpec(
        id="x", text="impossible", kind="final_slot_error", threshold=0.0, params={"window": 5.0}
    )
    _, summary = run_scenario(replace(sc, claims=(strict,)), t_final=10.0)
    (c,) = summary["claims"]
    assert c["passed"] is False
    assert c["value"] > 0
