"""Run a scenario end to end: the loop, then its claims, then the summary."""

from __future__ import annotations

from collections.abc import Mapping
from functools import cache
from typing import Any

import numpy as np

from formationlab.experiments.provenance import provenance
from formationlab.results.claims import evaluate_claims
from formationlab.results.summary import summarize
from formationlab.results.trajectory import Trajectory
from formationlab.scenarios import AnyScenario, Scenario, load_scenario
from formationlab.sim.loop import ProgressCallback
from formationlab.sim.simulation import Simulation

__all__ = ["judge", "run_scenario"]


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


def run_scenario(
    scenario: AnyScenario,
    *,
    rng: int | np.random.Generator | None = None,
    t_final: float | None = None,
    callback: ProgressCallback | None = None,
) -> tuple[Trajectory, dict[str, Any]]:
    """Simulate a scenario (:class:`~formationlab.sim.simulation.Simulation`) and evaluate its claims.

    Claims that compare with a reference scenario (``reference = "fig5.1a"``) run that built-in scenario
    with the same seed, and with the same ``t_final`` override when one is given (otherwise with its own
    duration; the built-in pairs share their leader path and hence their duration).

    Returns
    -------
    result : Trajectory
    summary : dict
        The content of ``summary.json`` (:func:`formationlab.results.summary.summarize`), with the claims,
        the scenario's figure, description and source.
    """
    result = Simulation(scenario, rng, t_final=t_final, callback=callback).run()
    return result, judge(scenario, result, t_final=t_final)


def judge(scenario: AnyScenario, result: Trajectory, *, t_final: float | None = None) -> dict[str, Any]:
    """The ``summary.json`` of a recorded run of ``scenario``: its metrics and its claims' verdicts.

    Used for simulated runs and for live ones (``formationlab drive``) alike. A claim's reference
    scenario is simulated with the run's seed and ``t_final``. ``provenance`` records where the run came
    from (:func:`formationlab.experiments.provenance.provenance`).
    """
    seed = result.seed if result.seed is not None else scenario.seed

    @cache
    def reference(name: str) -> Trajectory:
        return Simulation(_reference_scenario(name, scenario.overrides), seed, t_final=t_final).run()

    claims = evaluate_claims(result, list(scenario.claims), reference)
    summary = summarize(result, claims)
    summary.update({"figure": scenario.figure, "description": scenario.description})
    if isinstance(scenario, Scenario):
        summary["scheme"] = scenario.formation.name
    summary["source"] = scenario.source
    summary["provenance"] = provenance(scenario, result.seed, t_final)
    return summary
