"""Checks of the chapter's claims (docs/theory.md §9) on any run: one registry, one entry point.

Each claim kind is a function ``(result, params, context) -> value``; the claim passes when ``value``
compares with the scenario's ``threshold`` as the kind says (``<`` or ``>``). Scenarios list their claims
in ``[[claims]]`` tables; :data:`CLAIM_KINDS` says which parameters each kind takes.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from formationlab._typing import FloatArray
from formationlab.core.geometry import wrap_angle
from formationlab.results.summary import overlap_steps
from formationlab.results.trajectory import Trajectory

__all__ = [
    "CLAIM_KINDS",
    "ClaimKind",
    "ClaimSpec",
    "evaluate_claims",
    "follower_path_length",
    "kinds_for",
    "loss_time",
]

ReferenceRunner = Callable[[str], Trajectory]


@dataclass(frozen=True)
class ClaimSpec:
    """One claim to check: ``id``, ``text``, ``kind`` (a key of :data:`CLAIM_KINDS`), threshold, params."""

    id: str
    text: str
    kind: str
    threshold: float
    params: Mapping[str, Any]
    compare: str | None = None


@dataclass(frozen=True)
class ClaimKind:
    """A claim kind: its check, its comparison, its parameters with defaults, and a description."""

    check: Callable[..., float]  # (result, params, reference runner) -> value
    compare: str
    params: Mapping[str, Any]
    description: str
    controller: str = "leader-follower"


def _segment_windows(result: Trajectory, turning: bool) -> list[tuple[float, float, float]]:
    """``(start, end, omega)`` of the leader path's turn (or straight) segments within the run."""
    seg = result["segments"]
    bounds = np.concatenate([[0.0], np.cumsum(seg[:, 0])])
    t_end = float(result.t[-1])
    out = []
    for s in range(seg.shape[0]):
        is_turn = seg[s, 2] != 0.0
        if is_turn == turning and bounds[s] < t_end:
            out.append((float(bounds[s]), float(min(bounds[s + 1], t_end)), float(seg[s, 2])))
    return out


def straight_slot_error(result: Trajectory, params: Mapping[str, Any], ref: ReferenceRunner | None) -> float:
    """Largest follower distance from its slot over the second half of every straight leader segment.

    NaN (the claim fails) when the run contains no straight segment.
    """
    err = result.slot_error()[:, 1:]
    worst = math.nan
    for start, end, _ in _segment_windows(result, turning=False):
        mask = (result.t >= 0.5 * (start + end)) & (result.t <= end)
        if mask.any():
            value = float(err[mask].max())
            worst = value if math.isnan(worst) else max(worst, value)
    return worst


def final_slot_error(result: Trajectory, params: Mapping[str, Any], ref: ReferenceRunner | None) -> float:
    """Largest follower distance from its slot over the last ``params["window"]`` seconds of the run."""
    mask = result.t >= result.t[-1] - params["window"]
    return float(result.slot_error()[mask, 1:].max())


def last_follower_speed_in_turns(
    result: Trajectory, params: Mapping[str, Any], ref: ReferenceRunner | None
) -> float:
    """Largest ratio, over the leader's turns, of the last follower's mean speed to the leader's.

    Only turns with ``|omega_i| >= params["omega_min"]`` count.
    """
    t = result.t[:-1]
    v = result.commands[..., 0]
    ratios = []
    for start, end, omega in _segment_windows(result, turning=True):
        if abs(omega) < params["omega_min"]:
            continue
        mask = (t >= start) & (t < end)
        lead = float(np.mean(np.abs(v[mask, 0]))) if mask.any() else 0.0
        if lead > 0:  # a turn on the spot has no speed to compare with
            ratios.append(float(np.mean(np.abs(v[mask, -1]))) / lead)
    return max(ratios) if ratios else math.nan


def moderate_turn_curvature(
    result: Trajectory, params: Mapping[str, Any], ref: ReferenceRunner | None
) -> float:
    """Largest relative deviation of a follower's mean turn rate from the leader's in a moderate turn.

    Turn rates, not path curvatures, are compared: in a steady turn every follower turns at ``omega_i``
    (the zero-dynamics equilibrium, eq. (2.16)), while column followers drive a smaller radius and hence a
    larger curvature ``omega / v``. The check is that each follower reaches that equilibrium.

    Taken over the second half of every turn with ``|omega| <= params["omega_max"]`` (the moderate
    turns), so that the entry transient is excluded; NaN if the path has no such turn.
    """
    t = result.t[:-1]
    w = result.commands[..., 1]
    worst = math.nan
    for start, end, omega in _segment_windows(result, turning=True):
        if abs(omega) > params["omega_max"]:
            continue
        mask = (t >= 0.5 * (start + end)) & (t < end)
        if mask.any() and w[mask, 0].mean() != 0:
            dev = float(np.max(np.abs(w[mask, 1:].mean(axis=0) / w[mask, 0].mean() - 1.0)))
            worst = dev if math.isnan(worst) else max(worst, dev)
    return worst


def follower_path_length(result: Trajectory) -> float:
    """Total distance travelled by all followers [m]."""
    d = np.diff(result.poses[:, 1:, :2], axis=0)
    return float(np.hypot(d[..., 0], d[..., 1]).sum())


def loss_time(result: Trajectory, tolerance: float) -> float:
    """Time [s] during which some follower is farther than ``tolerance`` from its slot."""
    lost = result.slot_error()[:, 1:].max(axis=1) > tolerance
    return float(lost[:-1].sum() * result.dt)


def _reference(params: Mapping[str, Any], ref: ReferenceRunner | None) -> Trajectory:
    if ref is None:
        raise ValueError("this claim compares with a reference scenario; pass a reference runner")
    return ref(str(params["reference"]))


def path_length_ratio(result: Trajectory, params: Mapping[str, Any], ref: ReferenceRunner | None) -> float:
    """Followers' total path length divided by that of the reference scenario."""
    return follower_path_length(result) / follower_path_length(_reference(params, ref))


def loss_time_ratio(result: Trajectory, params: Mapping[str, Any], ref: ReferenceRunner | None) -> float:
    """Time with the formation lost (a follower off its slot) divided by the reference scenario's."""
    other = loss_time(_reference(params, ref), params["slot_tolerance"])
    own = loss_time(result, params["slot_tolerance"])
    return own / other if other > 0 else (math.inf if own > 0 else 0.0)


def _window(t: FloatArray, params: Mapping[str, Any]) -> NDArray[np.bool_]:
    return (t >= float(params["t_start"])) & (t <= float(params["t_end"]))


def _followers(result: Trajectory, params: Mapping[str, Any]) -> slice | list[int]:
    """``follower = 0`` means every follower, ``k`` follower k, ``-1`` the last one."""
    k = int(params["follower"])
    if k == 0:
        return slice(1, None)
    return [result.n_robots - 1 if k < 0 else k]


def max_position_error(result: Trajectory, params: Mapping[str, Any], ref: ReferenceRunner | None) -> float:
    """Largest position error ``|(e_x, e_y)|`` [m] in the window ``[t_start, t_end]``."""
    mask = _window(result.t, params)
    err = result.position_error[:, _followers(result, params)][mask]
    return float(err.max()) if err.size else math.nan


def max_heading_error(result: Trajectory, params: Mapping[str, Any], ref: ReferenceRunner | None) -> float:
    """Largest ``|e_theta|`` [rad] in the window ``[t_start, t_end]``."""
    mask = _window(result.t, params)
    err = np.abs(result["errors"][:, _followers(result, params), 2][mask])
    return float(err.max()) if err.size else math.nan


def speed_saturation_fraction(
    result: Trajectory, params: Mapping[str, Any], ref: ReferenceRunner | None
) -> float:
    """Fraction of steps in the window where a speed limit clipped the follower's command."""
    mask = _window(result.t[:-1], params)
    sat = result["saturated"][mask][:, _followers(result, params), 0]
    return float(sat.mean()) if sat.size else math.nan


def min_speed_ratio(result: Trajectory, params: Mapping[str, Any], ref: ReferenceRunner | None) -> float:
    """Lowest speed of the follower(s) in the window divided by the leader's mean speed there."""
    mask = _window(result.t[:-1], params)
    v = result.commands[mask]
    if not v.size:
        return math.nan
    lead = float(np.mean(np.abs(v[:, 0, 0])))
    return float(v[:, _followers(result, params), 0].min()) / lead if lead > 0 else math.nan


def _turn_mask(
    result: Trajectory, t: FloatArray, second_half_straights: bool = False
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    turn = np.zeros(t.shape, dtype=bool)
    straight = np.zeros(t.shape, dtype=bool)
    for start, end, _ in _segment_windows(result, turning=True):
        turn |= (t >= start) & (t < end)
    for start, end, _ in _segment_windows(result, turning=False):
        straight |= (t >= (0.5 * (start + end) if second_half_straights else start)) & (t < end)
    return turn, straight


def turn_heading_peak_ratio(
    result: Trajectory, params: Mapping[str, Any], ref: ReferenceRunner | None
) -> float:
    """Peak ``|e_theta|`` during the leader's turns over the peak in the second halves of its straights.

    Both after ``t_start`` (past the initial gathering). A ratio well above 1 says the heading-error peaks
    coincide with the turns.
    """
    turn, straight = _turn_mask(result, result.t, second_half_straights=True)
    after = result.t >= params["t_start"]
    eth = np.abs(result["errors"][:, 1:, 2])
    a, b = eth[turn & after], eth[straight & after]
    if not a.size or not b.size:
        return math.nan
    return float(a.max()) / float(b.max()) if b.max() > 0 else math.inf


def violations_in_turns(result: Trajectory, params: Mapping[str, Any], ref: ReferenceRunner | None) -> float:
    """Fraction of the (2.18) violations (follower-steps) that fall in the leader's turns; NaN if none."""
    turn, _ = _turn_mask(result, result.t[:-1])
    viol = ~(result["margin"][:-1, 1:] > 0)
    total = int(viol.sum())
    return float(viol[turn].sum()) / total if total else math.nan


def _iae_after(result: Trajectory, t_start: float) -> float:
    mask = result.t[:-1] >= t_start
    return float(np.abs(result["errors"][:-1][mask, 1:]).sum() * result.dt)


def iae_ratio(result: Trajectory, params: Mapping[str, Any], ref: ReferenceRunner | None) -> float:
    """IAE (sum over followers of |e_x| + |e_y| + |e_theta|) after ``t_start``, over the reference's."""
    own = _iae_after(result, params["t_start"])
    other = _iae_after(_reference(params, ref), params["t_start"])
    return own / other if other > 0 else (math.inf if own > 0 else 1.0)


def reach_error(result: Trajectory, params: Mapping[str, Any], ref: Any) -> float:
    """Mean distance to the slots over the last window [m] (C5.3-1: reach, then track).

    Infinite if the vehicles never were all within the reach radius at once.
    """
    inside = np.all(result.slot_distance < float(result.meta["radius"]), axis=1)
    if not inside.any():
        return math.inf
    last = result.t >= result.t[-1] - params["window"]
    return float(result.slot_distance[last].mean())


def heading_change_excess(result: Trajectory, params: Mapping[str, Any], ref: Any) -> float:
    """Largest heading change per step outside releases, over ``gamma_max dt`` (C5.3-2: smooth paths)."""
    dth = np.abs(wrap_angle(np.diff(result.poses[..., 2], axis=0)))
    dth = np.where(result["released"], 0.0, dth)
    bound = float(params["gamma_max"]) or float(result.meta.get("omega_max", 0.0))
    limit = bound * result.dt
    return float(dth.max() / limit) if limit > 0 else math.inf


def overlaps(result: Trajectory, params: Mapping[str, Any], ref: Any) -> float:
    """Samples with overlapping vehicle rectangles (C5.3-3: no collisions)."""
    return float(overlap_steps(result.poses, result.footprints))


def unreleased_deadlocks(result: Trajectory, params: Mapping[str, Any], ref: Any) -> float:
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
    return float(bad + int(result["frozen"][-1].sum()))


def deadlocks(result: Trajectory, params: Mapping[str, Any], ref: Any) -> float:
    """Number of dead-locks detected (4.16)."""
    return float(sum(e["type"] == "deadlock" for e in result.events))


def reference_reaches(result: Trajectory, params: Mapping[str, Any], ref: ReferenceRunner | None) -> float:
    """1 if both this run and the reference scenario (same seed) reach their formation (C5.3-5).

    Success should not depend on the formation type.
    """
    if ref is None:
        raise ValueError("this claim compares with a reference scenario; pass a reference runner")
    other = ref(str(params["reference"]))
    both = [np.all(r.slot_distance < float(r.meta["radius"]), axis=1).any() for r in (result, other)]
    return 1.0 if all(both) else 0.0


_LEADER_FOLLOWER_KINDS: dict[str, ClaimKind] = {
    "straight_slot_error": ClaimKind(
        straight_slot_error, "<", {}, "max slot error [m], second half of each straight leader segment"
    ),
    "final_slot_error": ClaimKind(
        final_slot_error, "<", {"window": 5.0}, "max slot error [m] over the last `window` seconds"
    ),
    "last_follower_speed_in_turns": ClaimKind(
        last_follower_speed_in_turns,
        "<",
        {"omega_min": 0.0},
        "max over turns with |omega_i| >= omega_min of last follower's mean speed / leader's",
    ),
    "moderate_turn_curvature": ClaimKind(
        moderate_turn_curvature,
        "<",
        {"omega_max": 0.1},
        "max |mean omega_j / omega_i - 1| over the second half of turns with |omega_i| <= omega_max",
    ),
    "max_position_error": ClaimKind(
        max_position_error,
        "<",
        {"t_start": 0.0, "t_end": 1e9, "follower": 0.0},
        "max |(e_x, e_y)| [m] over [t_start, t_end] (follower 0: all, -1: the last, k: follower k)",
    ),
    "max_heading_error": ClaimKind(
        max_heading_error,
        "<",
        {"t_start": 0.0, "t_end": 1e9, "follower": 0.0},
        "max |e_theta| [rad] over [t_start, t_end]",
    ),
    "speed_saturation_fraction": ClaimKind(
        speed_saturation_fraction,
        ">",
        {"t_start": 0.0, "t_end": 1e9, "follower": -1.0},
        "fraction of steps in [t_start, t_end] where a speed limit clipped the follower's command",
    ),
    "min_speed_ratio": ClaimKind(
        min_speed_ratio,
        "<",
        {"t_start": 0.0, "t_end": 1e9, "follower": -1.0},
        "lowest follower speed in [t_start, t_end] / the leader's mean speed there",
    ),
    "turn_heading_peak_ratio": ClaimKind(
        turn_heading_peak_ratio,
        ">",
        {"t_start": 30.0},
        "peak |e_theta| in the leader's turns / peak in the second halves of its straights, after t_start",
    ),
    "violations_in_turns": ClaimKind(
        violations_in_turns, ">", {}, "fraction of the (2.18) violations that fall in the leader's turns"
    ),
    "iae_ratio": ClaimKind(
        iae_ratio,
        "<",
        {"reference": "", "t_start": 30.0},
        "IAE (|e_x| + |e_y| + |e_theta| summed over followers) after t_start / the reference scenario's",
    ),
    "path_length_ratio": ClaimKind(
        path_length_ratio, ">", {"reference": ""}, "followers' path length / the reference scenario's"
    ),
    "loss_time_ratio": ClaimKind(
        loss_time_ratio,
        "<",
        {"reference": "", "slot_tolerance": 0.5},
        "time with a follower farther than slot_tolerance from its slot / the reference scenario's",
    ),
}


_SWARM_KINDS: dict[str, ClaimKind] = {
    "reach_error": ClaimKind(
        reach_error, "<", {"window": 30.0}, "mean slot distance over the last window [m]", "swarm"
    ),
    "heading_change_excess": ClaimKind(
        heading_change_excess,
        "<",
        {"gamma_max": 0.0},
        "max heading change per step / (gamma_max dt), no releases",
        "swarm",
    ),
    "overlaps": ClaimKind(overlaps, "<", {}, "samples with overlapping vehicle rectangles", "swarm"),
    "unreleased_deadlocks": ClaimKind(
        unreleased_deadlocks, "<", {}, "dead-locks not released by reversing", "swarm"
    ),
    "deadlocks": ClaimKind(deadlocks, ">", {}, "number of dead-locks detected", "swarm"),
    "reference_reaches": ClaimKind(
        reference_reaches, ">", {"reference": ""}, "1 if this and the reference reach", "swarm"
    ),
}


#: Claim kinds by name, of both controllers (``ClaimKind.controller`` says which).
CLAIM_KINDS: dict[str, ClaimKind] = {**_LEADER_FOLLOWER_KINDS, **_SWARM_KINDS}


def kinds_for(controller: str) -> dict[str, ClaimKind]:
    """The claim kinds a scenario of this controller may use."""
    return {k: v for k, v in CLAIM_KINDS.items() if v.controller == controller}


def evaluate_claims(
    result: Any,
    claims: list[ClaimSpec],
    reference: Callable[[str], Any] | None = None,
) -> list[dict[str, Any]]:
    """Evaluate claims on a result.

    Returns
    -------
    list of dict
        ``{"id", "text", "passed", "value", "threshold", "compare", "kind"}`` per claim; ``value`` is None
        when it is not finite (then the claim fails).
    """
    out = []
    for c in claims:
        kind = CLAIM_KINDS[c.kind]
        params = {**kind.params, **c.params}
        value = float(kind.check(result, params, reference))
        compare = c.compare or kind.compare
        ok = not math.isnan(value) and (value < c.threshold if compare == "<" else value > c.threshold)
        out.append(
            {
                "id": c.id,
                "text": c.text,
                "passed": bool(ok),
                "value": value if math.isfinite(value) else None,
                "threshold": c.threshold,
                "compare": compare,
                "kind": c.kind,
            }
        )
    return out
