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
from formationlab.core.geometry import min_separation as geometry_min_separation
from formationlab.core.geometry import wrap_angle
from formationlab.core.shapes import footprint_corners, obstacle_distance, obstacle_from_dict
from formationlab.results.bounds import swarm_lower_bound
from formationlab.results.summary import obstacle_steps, pair_metrics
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
    coincide with the turns. A turn peak below ``params["floor"]`` [rad] gives 0 (the claim fails): a ratio
    of two round-off errors says nothing about the turns.
    """
    turn, straight = _turn_mask(result, result.t, second_half_straights=True)
    after = result.t >= params["t_start"]
    eth = np.abs(result["errors"][:, 1:, 2])
    a, b = eth[turn & after], eth[straight & after]
    if not a.size or not b.size:
        return math.nan
    if float(a.max()) < float(params["floor"]):
        return 0.0  # the peak in the turns is too small to be a tracking error (numerical noise)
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


def min_separation(result: Trajectory, params: Mapping[str, Any], ref: ReferenceRunner | None) -> float:
    """Smallest distance [m] between two robots (the leader included) over the last ``window`` seconds.

    The slots of a scheme are apart by construction (docs/theory.md §4.4), so converged robots must be
    too; the printed column case 1 (erratum E4, ``L_j = L``) stacks every follower on one point and gives 0.
    """
    mask = result.t >= result.t[-1] - params["window"]
    p = result.poses[mask, :, :2]
    if p.shape[1] < 2:
        return math.nan
    return geometry_min_separation(p)


def _decay_segments(result: Trajectory, params: Mapping[str, Any]) -> list[float]:
    """Observed over predicted e-folds of ``|e_x|``, ``|e_y|`` per follower (see :func:`decay_rate_error`)."""
    err = np.abs(result["errors"][:, 1:, :2])
    lam = result["lam"][:, 1:, :]
    n_steps = lam.shape[0]
    free = ~result["saturated"][:, 1:, :].any(axis=2) & (result.t[:-1] >= float(params["t_start"]))[:, None]
    norm = np.hypot(err[..., 0], err[..., 1])
    ratios = []
    for j in range(err.shape[1]):
        for c in range(2):
            e = err[:, j, c]
            big = e[:n_steps] >= float(params["min_share"]) * norm[:n_steps, j]
            good = free[:, j] & (e[:n_steps] > float(params["floor"])) & big
            k = 0
            while k < n_steps:
                if not good[k]:
                    k += 1
                    continue
                k0 = k
                while k < n_steps and good[k]:
                    k += 1
                predicted = float(lam[k0:k, j, c].sum()) * result.dt
                if predicted >= float(params["min_efolds"]):
                    ratios.append(math.log(e[k0] / e[k]) / predicted)
    return ratios


def decay_rate_error(result: Trajectory, params: Mapping[str, Any], ref: ReferenceRunner | None) -> float:
    """Largest relative miss of the rates ``lambda`` (2.16)-(2.17) by the decay of the tracking error.

    With the law of (2.12)-(2.13) the errors obey ``e_x' = -lambda_x e_x``, ``e_y' = -lambda_y e_y`` while
    no bound clips the command (docs/theory.md §5). For every follower and component, over each stretch
    of samples after ``t_start`` that are unsaturated with ``|e| > floor`` [m], the observed e-folds
    ``ln(|e(t_0)| / |e(t_1)|)`` are divided by the predicted ``sum lambda dt``. Stretches with fewer than
    ``min_efolds`` predicted e-folds are skipped, and a stretch also ends where the component falls below
    ``min_share`` of ``|(e_x, e_y)|``: the held command of a sampled run (ZOH) leaks a small part of the
    larger component into the smaller one, which the floor alone does not hide. The value is the
    largest ``|ratio - 1|`` (NaN if no stretch qualifies). The printed speed command (erratum E2,
    ``law = "printed"``) couples ``e_y`` into ``v`` and misses the rates by tens of per cent.
    """
    ratios = _decay_segments(result, params)
    return max(abs(r - 1.0) for r in ratios) if ratios else math.nan


def reach_error(result: Trajectory, params: Mapping[str, Any], ref: Any) -> float:
    """Mean distance to the slots over the last window [m] (C5.3-1: reach, then track).

    Infinite if the vehicles never were all within the reach radius at once.
    """
    inside = np.all(result.slot_distance < float(result.meta["radius"]), axis=1)
    if not inside.any():
        return math.inf
    last = result.t >= result.t[-1] - params["window"]
    return float(result.slot_distance[last].mean())


def establishment_ratio(result: Trajectory, params: Mapping[str, Any], ref: Any) -> float:
    """Time until every vehicle is within ``radius`` of its slot, over the run's lower bound.

    The bound is :func:`~formationlab.results.bounds.swarm_lower_bound` (docs/theory.md §8.10): no
    admissible control brings every vehicle within ``radius`` of a distinct slot sooner, so the value is
    at least 1 (up to a sample). Infinite (the claim fails) when they never are all within it.
    """
    inside = np.all(result.slot_distance < float(result.meta["radius"]), axis=1)
    bound = swarm_lower_bound(result)
    if not inside.any() or not 0 < bound < math.inf:
        return math.inf
    return float(result.t[int(np.argmax(inside))]) / bound


def unsettled(result: Trajectory, params: Mapping[str, Any], ref: Any) -> float:
    """Vehicles not on their slots at the end.

    A vehicle is not on its slot when it is farther than ``tolerance`` [m] from it, or turned more than
    ``heading`` [deg] from the formation's heading (0: it moves along +x). Give the file's
    ``[swarm] arrive_tolerance`` and ``arrive_heading``, where the terminal phase stops
    (docs/swarm-control.md §10).
    """
    far = result.slot_distance[-1] > float(params["tolerance"])
    turned = np.abs(np.degrees(wrap_angle(result.poses[-1, :, 2]))) > float(params["heading"])
    return float((far | turned).sum())


def _steady_steps(result: Trajectory) -> NDArray[np.bool_]:
    """(T - 2, N): the command changes from step k to k + 1 that no release, freeze or unfreeze explains."""
    rel, fr = result["released"], result["frozen"]
    steady: NDArray[np.bool_] = ~(rel[1:] | rel[:-1] | (fr[1:] != fr[:-1]))
    return steady


def turn_rate_variation(result: Trajectory, params: Mapping[str, Any], ref: Any) -> float:
    """Mean change of the turn-rate command per step over its bound, for the roughest vehicle (C5.3-2).

    ``max_j mean_k |omega_{k+1,j} - omega_{k,j}| / omega_max`` over the steps whose change is not explained
    by a release or by the vehicle freezing or unfreezing (both switch the command by rule, (4.15)-(4.16)).
    The clamp (4.10) bounds it by 2 only (full turns alternating left and right); commands drawn at
    random within the clamp give 2/3. ``omega_max`` is ``gamma_max`` for turn-rate steering and
    ``v_max tan(gamma_max) / L_v`` for the bicycle; ``params["omega_max"] = 0`` takes the run's.
    """
    w = result.commands[..., 1]
    if w.shape[0] < 2:
        return math.nan
    steady = _steady_steps(result)
    change = np.where(steady, np.abs(np.diff(w, axis=0)), 0.0).sum(axis=0)
    per_vehicle = change / np.maximum(steady.sum(axis=0), 1)
    bound = float(params["omega_max"]) or float(result.meta.get("omega_max", 0.0))
    return float(per_vehicle.max() / bound) if bound > 0 else math.inf


def overlaps(result: Trajectory, params: Mapping[str, Any], ref: Any) -> float:
    """Samples with overlapping vehicle rectangles, plus steps that touch only between two clear samples.

    C5.3-3: no collisions, at any time (the swept motion of each step,
    :func:`~formationlab.results.summary.inside_steps`).
    """
    return float(pair_metrics(result)[0])


def unreleased_deadlocks(result: Trajectory, params: Mapping[str, Any], ref: Any) -> float:
    """Dead-locks not released by a backward move, plus vehicles still frozen at the end (C5.3-4).

    Counted from the record, not from the controller's intent: a ``deadlock`` (or ``starvation``) event
    whose robots get no ``release`` event at the same time; a ``release`` of robot ``r`` whose recorded
    speed command is never negative from that step until its ``release_end`` (or the end of the run),
    which is what the printed ``v >= 0`` (erratum E15, ``v_rev = 0``) or a stopping safety stage gives;
    and every vehicle frozen at the last step.
    """
    bad = 0
    n_steps = result.commands.shape[0]
    released_at: dict[int, set[int]] = {}
    for e in result.events:
        if e["type"] == "release":
            released_at.setdefault(round(e["t"] / result.dt), set()).add(int(e["robots"][0]))
    for e in result.events:
        k = round(e["t"] / result.dt)
        if e["type"] in ("deadlock", "starvation"):
            bad += not released_at.get(k, set()) & {int(r) for r in e["robots"]}
        elif e["type"] == "release":
            r = int(e["robots"][0])
            ends = [
                round(x["t"] / result.dt)
                for x in result.events
                if x["type"] == "release_end" and int(x["robots"][0]) == r and x["t"] > e["t"]
            ]
            stop = min(ends, default=n_steps)
            bad += not (result.commands[k:stop, r, 0] < 0).any()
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


def obstacle_overlaps(result: Trajectory, params: Mapping[str, Any], ref: Any) -> float:
    """Samples where a vehicle's footprint meets an obstacle of the run."""
    return float(obstacle_steps(result.poses, result.footprints, list(result.meta.get("obstacles") or [])))


def passage(result: Trajectory, params: Mapping[str, Any], ref: Any) -> float:
    """Vehicles whose footprint is not wholly beyond ``x`` (the far side of a passage) at the end."""
    corners = footprint_corners(result.poses[-1], result.footprints)
    return float((corners[..., 0].min(axis=-1) <= float(params["x"])).sum())


def _change_times(result: Trajectory, path: str) -> list[float]:
    """Times of the world-triggered formation changes (docs/theory.md §13) to the narrow (or first) one."""
    return [float(e["t"]) for e in result.events if e["type"] == "formation_change" and e.get("path") == path]


def _entry_time(result: Trajectory, x: float) -> float:
    """First sample at which some footprint reaches ``x`` (the near side of a passage); NaN if none does."""
    corners = footprint_corners(result.poses, result.footprints)
    reached = (corners[..., 0].max(axis=-1) >= x).any(axis=1)
    return float(result.t[np.argmax(reached)]) if reached.any() else math.nan


def _exit_time(result: Trajectory, x: float) -> float:
    """First sample from which every footprint lies wholly beyond ``x`` to the end; NaN if never."""
    corners = footprint_corners(result.poses, result.footprints)
    beyond = (corners[..., 0].min(axis=-1) > x).all(axis=1)
    if not beyond[-1]:
        return math.nan
    before = np.flatnonzero(~beyond)
    return float(result.t[before[-1] + 1]) if before.size else float(result.t[0])


def change_before_passage(result: Trajectory, params: Mapping[str, Any], ref: Any) -> float:
    """Seconds from the first change to the narrow formation until a footprint first reaches ``x``.

    NaN (the claim fails) when the formation never changed, or changed only after that.
    """
    changes = [tc for tc in _change_times(result, "narrow") if tc <= _entry_time(result, float(params["x"]))]
    return _entry_time(result, float(params["x"])) - changes[0] if changes else math.nan


def return_after_passage(result: Trajectory, params: Mapping[str, Any], ref: Any) -> float:
    """Seconds from the passage's end (every footprint beyond ``x`` for good) to the first formation's return.

    Negative when the first formation came back while a robot was still short of ``x``; NaN when it
    never came back after the last change to the narrow one.
    """
    narrow, back = _change_times(result, "narrow"), _change_times(result, "clear")
    if not narrow or not back or back[-1] < narrow[-1]:
        return math.nan
    return back[-1] - _exit_time(result, float(params["x"]))


def obstacle_clearance(result: Trajectory, params: Mapping[str, Any], ref: Any) -> float:
    """Smallest distance [m] between a footprint and an obstacle over the samples (0: contact)."""
    obstacles = list(result.meta.get("obstacles") or [])
    if not obstacles:
        return math.inf
    corners = footprint_corners(result.poses, result.footprints)
    return min(float(obstacle_distance(corners, obstacle_from_dict(ob)).min()) for ob in obstacles)


def zero_dynamics_violations(result: Trajectory, params: Mapping[str, Any], ref: Any) -> float:
    """Follower-steps where the zero-dynamics margin ``J - |omega_i L|`` of (2.18) is not positive."""
    return float(np.sum(~(result["margin"][:-1, 1:] > 0)))


#: Kinds that apply to runs of either controller.
_WORLD_KINDS: dict[str, ClaimKind] = {
    "change_before_passage": ClaimKind(
        change_before_passage,
        ">",
        {"x": 0.0},
        "seconds from the first change to the narrow formation to the first footprint reaching x",
        "any",
    ),
    "return_after_passage": ClaimKind(
        return_after_passage,
        ">",
        {"x": 0.0},
        "seconds from every footprint beyond x to the first formation's return",
        "any",
    ),
    "obstacle_clearance": ClaimKind(
        obstacle_clearance, ">", {}, "smallest footprint-obstacle distance over the samples [m]", "any"
    ),
    "obstacle_overlaps": ClaimKind(
        obstacle_overlaps, "<", {}, "samples with a footprint meeting an obstacle", "any"
    ),
    "passage": ClaimKind(passage, "<", {"x": 0.0}, "vehicles not wholly beyond x at the end", "any"),
}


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
        {"t_start": 30.0, "floor": 0.01},
        "peak |e_theta| in the leader's turns / peak in the second halves of its straights, after t_start"
        " (0 if the turn peak is below floor [rad])",
    ),
    "zero_dynamics_violations": ClaimKind(
        zero_dynamics_violations, "<", {}, "follower-steps with a zero-dynamics margin (2.18) <= 0"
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
    "min_separation": ClaimKind(
        min_separation,
        ">",
        {"window": 5.0},
        "smallest distance [m] between two robots over the last `window` seconds",
    ),
    "decay_rate_error": ClaimKind(
        decay_rate_error,
        "<",
        {"t_start": 0.0, "floor": 0.05, "min_efolds": 1.0, "min_share": 0.25},
        "max |observed / predicted e-folds - 1| of |e_x|, |e_y| per follower, unsaturated and above floor",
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
    "turn_rate_variation": ClaimKind(
        turn_rate_variation,
        "<",
        {"omega_max": 0.0},
        "roughest vehicle's mean |change of omega| per step / omega_max, no releases or freeze switches",
        "swarm",
    ),
    "overlaps": ClaimKind(
        overlaps,
        "<",
        {},
        "samples with overlapping vehicle rectangles, and steps touching between clear samples",
        "any",
    ),
    "unreleased_deadlocks": ClaimKind(
        unreleased_deadlocks,
        "<",
        {},
        "dead-locks without a release with v < 0 in the recorded commands, plus vehicles frozen at the end",
        "swarm",
    ),
    "deadlocks": ClaimKind(deadlocks, ">", {}, "number of dead-locks detected", "swarm"),
    "establishment_ratio": ClaimKind(
        establishment_ratio,
        "<",
        {},
        "time until all vehicles are within radius of their slots / the lower bound",
        "swarm",
    ),
    "unsettled": ClaimKind(
        unsettled,
        "<",
        {"tolerance": 0.05, "heading": 3.0},
        "vehicles farther than tolerance [m] from their slot or turned more than heading [deg] at the end",
        "swarm",
    ),
    "reference_reaches": ClaimKind(
        reference_reaches, ">", {"reference": ""}, "1 if this and the reference reach", "swarm"
    ),
}


#: Claim kinds by name, of both controllers (``ClaimKind.controller`` says which).
CLAIM_KINDS: dict[str, ClaimKind] = {**_LEADER_FOLLOWER_KINDS, **_SWARM_KINDS, **_WORLD_KINDS}


def kinds_for(controller: str) -> dict[str, ClaimKind]:
    """The claim kinds a scenario of this controller may use."""
    return {k: v for k, v in CLAIM_KINDS.items() if v.controller in (controller, "any")}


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
