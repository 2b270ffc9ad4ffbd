"""Run a scenario end to end: simulate, check its claims, summarise."""

from __future__ import annotations

from collections.abc import Mapping
from functools import cache
from typing import Any

import numpy as np

from formationlab.results.claims import evaluate_claims
from formationlab.results.leader import Result, summarize
from formationlab.scenarios import Scenario, SwarmScenario, load_scenario
from formationlab.sim.loop import ProgressCallback, simulate, simulate_swarm_scenario
from formationlab.results.swarm_claims import evaluate_swarm_claims
from formationlab.results.swarm import SwarmResult, summarize_swarm

__all__ = ["run_scenario"]


def _reference_scenario(name: str, overrides: Mapping[str, Any]) -> Any:
    """A claim's reference scenario, with the same field overrides as the run (except ``name``).

    A compared variant is then judged against the same variant; if the reference rejects the overrides,
    it runs as built in.
    """
    kept = {k: v for k, v in overrides.items() if k != "name"}
    try:
        return load_scenario(name, overrides=kept)
    except ValueError:
        return load_scenario(name)


def _run_swarm(
    scenario: SwarmScenario,
    *,
    rng: int | np.random.Generator | None,
    t_final: float | None,
    callback: ProgressCallback | None,
) -> tuple[Any, dict[str, Any]]:
    result = simulate_swarm_scenario(scenario, rng=rng, t_final=t_final, callback=callback)
    seed = result.seed if result.seed is not None else scenario.seed

    @cache
    def reference(name: str) -> SwarmResult:
        return simulate_swarm_scenario(
            _reference_scenario(name, scenario.overrides), rng=seed, t_final=t_final
        )

    claims = evaluate_swarm_claims(result, list(scenario.claims), reference)
    summary = summarize_swarm(result, claims)
    summary.update(
        {"figure": scenario.figure, "description": scenario.description, "source": scenario.source}
    )
    return result, summary


def run_scenario(
    scenario: Scenario | SwarmScenario,
    *,
    rng: int | np.random.Generator | None = None,
    t_final: float | None = None,
    callback: ProgressCallback | None = None,
) -> tuple[Any, dict[str, Any]]:
    """Simulate a scenario and evaluate its claims.

    A leader-follower scenario gives a :class:`Result`, a swarm scenario a ``SwarmResult``.

    Claims that compare with a reference scenario (``reference = "fig5.1a"``) run that built-in scenario
    with the same seed, and with the same ``t_final`` override when one is given (otherwise with its own
    duration; the built-in pairs share their leader path and hence their duration).

    Returns
    -------
    result : Result
    summary : dict
        The content of ``summary.json`` (see :func:`formationlab.results.leader.summarize`), with the claims.
    """
    if isinstance(scenario, SwarmScenario):
        return _run_swarm(scenario, rng=rng, t_final=t_final, callback=callback)
    result = simulate(scenario, rng=rng, t_final=t_final, callback=callback)
    seed = result.seed if result.seed is not None else scenario.seed

    @cache
    def reference(name: str) -> Result:
        return simulate(_reference_scenario(name, scenario.overrides), rng=seed, t_final=t_final)

    claims = evaluate_claims(result, list(scenario.claims), reference)
    summary = summarize(result, claims)
    summary.update(
        {
            "figure": scenario.figure,
            "description": scenario.description,
            "scheme": scenario.formation.name,
            "source": scenario.source,
        }
    )
    return result, summary
