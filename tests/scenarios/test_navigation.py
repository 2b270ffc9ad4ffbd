"""The navigation built-ins: static slots from random starts, claims on the time and the final error."""

from __future__ import annotations

import numpy as np
import pytest

from formationlab.control.swarm import kernel as swarm_kernel
from formationlab.experiments.runner import run_scenario
from formationlab.scenarios import load_scenario

SIZES = {"static-7": 7, "static-50": 50, "static-200": 200, "static-1k": 1000}


@pytest.mark.parametrize("name", SIZES)
def test_the_built_in_is_a_static_grid_from_random_starts(name: str) -> None:
    sc = load_scenario(name)
    assert sc.n_vehicles == SIZES[name]
    assert not np.asarray(sc.formation.speeds).any()  # slots that stand still
    assert sc.poses is None  # starts drawn from the seed in the region
    assert (sc.radius, sc.params.arrive_tolerance) == (0.5, 0.05)
    assert {c.kind for c in sc.claims} >= {"establishment_ratio", "unsettled", "overlaps"}
    assert (sc.assignment, sc.params.aim, sc.params.min_release_steps) == ("bottleneck", "intercept", 4)


def _check(name: str, seed: int) -> None:
    result, summary = run_scenario(load_scenario(name), rng=seed)
    claims = {c["kind"]: c for c in summary["claims"]}
    assert all(c["passed"] for c in claims.values()), {k: c["value"] for k, c in claims.items()}
    assert float(result.slot_distance[-1].max()) <= 0.05
    # the claim's ratio is the summary's: time until all are within 0.5 m over the lower bound
    assert claims["establishment_ratio"]["value"] == pytest.approx(summary["establishment_ratio"])
    assert summary["establishment_ratio"] >= 1.0 - result.dt / summary["lower_bound_time"]


@pytest.mark.parametrize("name", ["static-7", "static-50"])
def test_the_claims_pass_at_the_file_seed(name: str) -> None:
    _check(name, load_scenario(name).seed)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("name", "seed"),
    [(n, s) for n in ("static-7", "static-50") for s in (0, 2, 3, 4)] + [("static-200", s) for s in range(5)],
)
def test_the_claims_pass_over_seeds(name: str, seed: int) -> None:
    _check(name, seed)


@pytest.mark.slow
@pytest.mark.skipif(
    not swarm_kernel.available(), reason="static-1k runs on the numba backend (the fast extra)"
)
def test_every_one_of_1000_vehicles_arrives() -> None:
    _check("static-1k", 1)
