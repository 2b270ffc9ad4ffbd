"""Checks of the section 5.3 claims (spec 9.3) on swarm runs; same layout as :mod:`formationlab.results.claims`."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from formationlab.results.claims import ClaimKind, ClaimSpec, evaluate_claims
from formationlab.core.geometry import wrap_angle
from formationlab.results.swarm import SwarmResult, overlap_steps

__all__ = ["SWARM_CLAIM_KINDS", "evaluate_swarm_claims"]

SwarmReference = Callable[[str], SwarmResult]


def reach_error(result: SwarmResult, params: Mapping[str, Any], ref: Any) -> float:
    """Mean distance to the slots over the last window [m] (C5.3-1: reach, then track).

    Infinite if the vehicles never were all within the reach radius at once.
    """
    inside = np.all(result.slot_distance < result.radius, axis=1)
    if not inside.any():
        return math.inf
    last = result.t >= result.t[-1] - params["window"]
    return float(result.slot_distance[last].mean())


def heading_change_excess(result: SwarmResult, params: Mapping[str, Any], ref: Any) -> float:
    """Largest heading change per step outside releases, over ``gamma_max dt`` (C5.3-2: smooth paths)."""
    dth = np.abs(wrap_angle(np.diff(result.poses[..., 2], axis=0)))
    dth = np.where(result.released, 0.0, dth)
    bound = float(params["gamma_max"]) or float(result.extra.get("omega_max", 0.0))
    limit = bound * result.dt
    return float(dth.max() / limit) if limit > 0 else math.inf


def overlaps(result: SwarmResult, params: Mapping[str, Any], ref: Any) -> float:
    """Samples with overlapping vehicle rectangles (C5.3-3: no collisions)."""
    length, width = result.vehicle
    return float(overlap_steps(result.poses, length, width))


def unreleased_deadlocks(result: SwarmResult, params: Mapping[str, Any], ref: Any) -> float:
    """Dead-locks not released by a reverse move, plus vehicles still frozen at the end (C5.3-4).

    Every dead-lock must be released by a backward move and none may persist.
    """
    bad = 0
    for e in result.events:
        if e["type"] == "release":
            r = int(e["robots"][0])
            k = round(e["t"] / result.dt)
            if not (result.commands[k:, r, 0] < 0).any():
                bad += 1
    return float(bad + int(result.frozen[-1].sum()))


def deadlocks(result: SwarmResult, params: Mapping[str, Any], ref: Any) -> float:
    """Number of dead-locks detected (4.16)."""
    return float(sum(e["type"] == "deadlock" for e in result.events))


def reference_reaches(result: SwarmResult, params: Mapping[str, Any], ref: SwarmReference | None) -> float:
    """1 if both this run and the reference scenario (same seed) reach their formation (C5.3-5).

    Success should not depend on the formation type.
    """
    if ref is None:
        raise ValueError("this claim compares with a reference scenario; pass a reference runner")
    other = ref(str(params["reference"]))
    both = [np.all(r.slot_distance < r.radius, axis=1).any() for r in (result, other)]
    return 1.0 if all(both) else 0.0


SWARM_CLAIM_KINDS: dict[str, ClaimKind] = {
    "reach_error": ClaimKind(
        reach_error, "<", {"window": 30.0}, "mean slot distance over the last window [m]"
    ),
    "heading_change_excess": ClaimKind(
        heading_change_excess,
        "<",
        {"gamma_max": 0.0},
        "max heading change per step / (gamma_max dt), no releases",
    ),
    "overlaps": ClaimKind(overlaps, "<", {}, "samples with overlapping vehicle rectangles"),
    "unreleased_deadlocks": ClaimKind(unreleased_deadlocks, "<", {}, "dead-locks not released by reversing"),
    "deadlocks": ClaimKind(deadlocks, ">", {}, "number of dead-locks detected"),
    "reference_reaches": ClaimKind(
        reference_reaches, ">", {"reference": ""}, "1 if this and the reference reach"
    ),
}


def evaluate_swarm_claims(
    result: SwarmResult, claims: list[ClaimSpec], reference: SwarmReference | None = None
) -> list[dict[str, Any]]:
    """Evaluate swarm claims; same output as :func:`formationlab.results.claims.evaluate_claims`."""
    return evaluate_claims(result, claims, reference, kinds=SWARM_CLAIM_KINDS)
