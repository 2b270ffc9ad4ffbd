"""The one summary builder: the metrics of any run (the content of ``summary.json``).

Every summary has the common keys of :data:`COMMON_KEYS`; a leader-follower run adds
:data:`LEADER_FOLLOWER_KEYS`, a swarm run :data:`SWARM_KEYS` (:data:`SUMMARY_KEYS` maps the controller
to its keys). Callers read the keys; they need not know the kind of run.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from formationlab._typing import FloatArray, IntArray
from formationlab.core.geometry import min_separation, rectangles_overlap, wrap_angle
from formationlab.core.models import unicycle_step
from formationlab.core.neighbours import SMALL, VerletPairs, candidate_pairs, nearest_distance
from formationlab.core.shapes import (
    footprint_corners,
    obstacle_distance,
    obstacle_from_dict,
    polygon_distance,
)
from formationlab.results.bounds import swarm_lower_bound
from formationlab.results.trajectory import Trajectory

__all__ = [
    "COMMON_KEYS",
    "LEADER_FOLLOWER_KEYS",
    "SUMMARY_KEYS",
    "SWARM_KEYS",
    "claim_rows",
    "formation_rows",
    "inside_steps",
    "lower_bound_time",
    "overlap_steps",
    "pair_metrics",
    "pair_pass",
    "summarize",
    "summary_rows",
]

#: Keys of every summary.
COMMON_KEYS: tuple[str, ...] = (
    "scenario",
    "seed",
    "controller",
    "n_robots",
    "dt",
    "t_final",
    "min_separation",
    "guard_interventions",
    "obstacle_overlaps",
    "claims",
)
#: What a leader-follower summary adds.
LEADER_FOLLOWER_KEYS: tuple[str, ...] = (
    "tolerance",
    "settle_time",
    "max_error_after_settle",
    "rms_error_after_settle",
    "final_max_error",
    "zero_dynamics_violations",
    "saturated_fraction",
    "iae",
    "tuning",
    "tuning_fallbacks",
    "offline_tuning",
    "lambda_mean",
    "parent",
    "offsets",
    "slots",
)
#: What a swarm summary adds.
SWARM_KEYS: tuple[str, ...] = (
    "establishment_time",
    "radius",
    "lower_bound_time",
    "lower_bound_straight",
    "establishment_ratio",
    "mean_error_last_30s",
    "max_error_last_30s",
    "overlaps",
    "freezes",
    "deadlocks",
    "releases",
    "swaps",
    "duplicate_slots",
    "site_departures",
    "path_length_total",
    "assignment",
)
SUMMARY_KEYS: dict[str, tuple[str, ...]] = {
    "leader-follower": COMMON_KEYS + LEADER_FOLLOWER_KEYS,
    "swarm": COMMON_KEYS + SWARM_KEYS,
}
#: Keys left out of the table ``formationlab show`` prints (they are long, or in another table).
_NOT_SHOWN = frozenset(
    {"controller", "claims", "tolerance", "final_max_error", "offline_tuning", "lambda_mean", "parent"}
    | {"offsets", "slots", "radius", "max_error_last_30s", "assignment"}
)
#: The rows ``formationlab show`` prints, by controller (the rest is in summary.json).
_SHOWN: dict[str, tuple[str, ...]] = {
    kind: tuple(k for k in keys if k not in _NOT_SHOWN) for kind, keys in SUMMARY_KEYS.items()
}


def _finite(x: float) -> float | None:
    return None if not math.isfinite(x) else float(x)


def _settle_index(err: FloatArray, tol: float) -> int | None:
    """First index after which every follower's error stays below ``tol``; None if never."""
    bad = np.any(~(err < tol), axis=1)  # NaN counts as bad
    if bad[-1]:
        return None
    idx = np.flatnonzero(bad)
    return 0 if idx.size == 0 else int(idx[-1]) + 1


def _nanmean_rows(lam: FloatArray) -> FloatArray:
    """Mean lambda of each robot over the run, shape (N, 2); NaN rows for the leader."""
    out = np.full(lam.shape[1:], np.nan)
    has = ~np.isnan(lam).all(axis=(0, 2))
    out[has] = lam[:, has].mean(axis=0)
    return out


def _leader_follower_metrics(result: Trajectory) -> dict[str, Any]:
    """Metrics of a leader-follower run.

    ``settle_time`` is the first time after which every follower's position error ``|(e_x, e_y)|`` stays
    below ``result.tolerance`` (None if never); the ``*_after_settle`` metrics are taken from then on.
    ``zero_dynamics_violations`` counts follower-steps (samples ``t_0 .. t_{T-2}``, each the start of a
    step) with ``margin <= 0``; ``saturated_fraction`` is the fraction of follower-steps where a limit
    changed a command.
    """
    err = result.position_error[:, 1:]
    tol = float(result.meta["tolerance"])
    k = _settle_index(err, tol) if err.shape[1] else None
    after = err[k:] if k is not None else np.empty((0, err.shape[1]))
    follower_sat = result["saturated"][:, 1:].any(axis=-1)
    return {
        "tolerance": tol,
        "settle_time": None if k is None else float(result.t[k]),
        "max_error_after_settle": None if k is None else float(after.max()),
        "rms_error_after_settle": None if k is None else float(np.sqrt(np.mean(after**2))),
        "final_max_error": _finite(float(np.nanmax(err[-1]))) if err.size else None,
        # follower-steps: the margin at t_k belongs to the command applied over [t_k, t_k+1)
        "zero_dynamics_violations": int(np.sum(~(result["margin"][:-1, 1:] > 0))),
        "saturated_fraction": float(follower_sat.mean()) if follower_sat.size else 0.0,
        "iae": float(np.abs(result["errors"][:-1, 1:]).sum() * result.dt),
        "tuning": result.meta.get("tuning", "fixed"),
        "tuning_fallbacks": int(result["tune_fallback"][:, 1:].sum()),
        "offline_tuning": result.meta.get("offline"),
        "lambda_mean": [
            None if np.isnan(row).all() else row.tolist() for row in _nanmean_rows(result["lam"])
        ],
        "parent": result["parent"].tolist(),
        "offsets": [None if np.isnan(row).all() else row.tolist() for row in result["offsets"]],
        "slots": result["slots"].tolist(),
    }


def _frame_overlaps(
    frame: FloatArray,
    foot: FloatArray,
    rho: FloatArray,
    solid: NDArray[np.bool_],
    pairs: tuple[IntArray, IntArray],
) -> bool:
    """Whether two solid footprints of one sample overlap (exact test on ``pairs``, a neighbour list)."""
    i, j = pairs
    keep = solid[i] & solid[j]
    i, j = i[keep], j[keep]
    d = frame[j, :2] - frame[i, :2]
    near = np.hypot(d[:, 0], d[:, 1]) < rho[i] + rho[j]
    if not near.any():
        return False
    a, b = i[near], j[near]
    return bool(rectangles_overlap(frame[a], frame[b], foot[a, 0], foot[a, 1], foot[b, 0], foot[b, 1]).any())


def pair_pass(poses: FloatArray, footprints: ArrayLike) -> tuple[int, float]:
    """One pass over the samples for the pair metrics: ``(overlap steps, minimum separation)``.

    From :data:`~formationlab.core.neighbours.SMALL` robots on, the pairs come from one Verlet list
    (:class:`~formationlab.core.neighbours.VerletPairs`) over the samples, memory O(N + pairs): it lists
    every pair within the contact distance ``2 max(rho)`` and within the first sample's nearest distance,
    the most any later nearest pair can be apart to lower the minimum. The overlap count is
    :func:`overlap_steps`; the separation is :func:`~formationlab.core.geometry.min_separation`, the same
    values bit for bit.
    """
    p = np.asarray(poses, dtype=float)
    n = p.shape[1]
    foot = np.asarray(footprints, dtype=float)
    if n < SMALL or p.shape[0] == 0:
        return overlap_steps(p, foot), min_separation(p)
    rho = 0.5 * np.hypot(foot[:, 0], foot[:, 1])
    solid: NDArray[np.bool_] = np.asarray((foot > 0).all(axis=1))
    first = nearest_distance(p[0])
    radius = max(2.0 * float(rho[solid].max()) if solid.any() else 0.0, first)
    if not math.isfinite(radius):  # a sample without a finite pose: the exact passes, sample by sample
        return overlap_steps(p, foot), min_separation(p)
    lists = VerletPairs(radius, 0.5 * radius + 1e-6)
    count, best = 0, first
    for frame in p:
        i, j = pairs = lists.pairs(frame)
        if i.size:
            d = frame[i, :2] - frame[j, :2]
            best = min(best, float(np.hypot(d[:, 0], d[:, 1]).min()))
        if solid.sum() > 1:
            count += _frame_overlaps(frame, foot, rho, solid, pairs)
    return count, best


def pair_metrics(result: Trajectory) -> tuple[int, float]:
    """``(overlaps, minimum separation)`` of a run, computed once and shared by the summary and the claims.

    ``overlaps`` counts the samples with contact (:func:`pair_pass`) plus the steps that make contact only
    between two clear samples (:func:`inside_steps`).
    """
    got = result.memo.get("pairs")
    if got is None:
        count, best = pair_pass(result.poses, result.footprints)
        inside = inside_steps(result.t, result.poses, result.commands, result.footprints)
        got = result.memo["pairs"] = (count + inside, best)
    count, best = got
    return int(count), float(best)


#: Largest error [m, rad] of the zero-order hold's end pose against the recorded next sample for a step
#: to count as that motion (a simulated step reproduces it to rounding; a live one does not).
HOLD_TOLERANCE = 1e-6

#: Bisections of a step before two footprints closer than the motion over the rest are taken as touching.
_DEPTH = 40


def inside_steps(t: ArrayLike, poses: ArrayLike, commands: ArrayLike, footprints: ArrayLike) -> int:
    """Steps with contact between two samples at which no footprints meet (the swept motion).

    Over step ``k`` the recorded command is held and the robot moves along the plant's arc
    (:func:`~formationlab.core.models.unicycle_step`), when that arc ends at the next sample within
    :data:`HOLD_TOLERANCE` (every simulated step does); a robot whose step does not (a live drive, whose
    poses are measured) is checked at the samples only. Every point of
    a footprint moves at most at ``S = |v| + |omega| rho``, so two footprints ``d_0`` and ``d_1`` apart at
    the ends of an interval of length ``h`` stay apart when ``d_0 + d_1 > (S_i + S_j) h``
    (docs/theory.md §12.2); an interval where that fails is halved until it passes everywhere or a
    midpoint shows contact (exact polygon distance), and after :data:`_DEPTH` halvings the pair is taken as
    touching. Only pairs whose swept discs ``rho + |v| h`` meet are examined.
    """
    p = np.asarray(poses, dtype=float)
    u = np.asarray(commands, dtype=float)
    tt = np.asarray(t, dtype=float)
    foot = np.asarray(footprints, dtype=float)
    n = p.shape[1] if p.ndim == 3 else 0
    solid: NDArray[np.bool_] = np.asarray((foot > 0).all(axis=1)) if n else np.zeros(0, dtype=bool)
    if n < 2 or solid.sum() < 2 or u.shape[0] == 0:
        return 0
    rho = 0.5 * np.hypot(foot[:, 0], foot[:, 1])
    # every pair the step's test examines is within twice the largest swept disc, rho + |v| h
    widest = float(rho[solid].max()) + float(np.abs(u[..., 0]).max()) * float(np.diff(tt).max())
    lists = VerletPairs(2.0 * widest, widest + 1e-6) if math.isfinite(widest) else None
    count = 0
    for k in range(u.shape[0]):
        h = float(tt[k + 1] - tt[k])
        count += _step_touches(p[k], p[k + 1], u[k], h, foot, rho, solid, lists)
    return count


def _step_touches(
    start: FloatArray,
    end: FloatArray,
    cmd: FloatArray,
    h: float,
    foot: FloatArray,
    rho: FloatArray,
    solid: NDArray[np.bool_],
    lists: VerletPairs | None,
) -> bool:
    """Whether two footprints touch inside one step whose two samples are clear (see :func:`inside_steps`).

    ``lists`` gives the step's candidate pairs: every pair within twice the largest swept disc; only their
    vehicles are looked at (None: every vehicle, and a neighbour list of this step alone).
    """
    if lists is None:
        used = np.arange(start.shape[0])
        pairs = None
    else:
        i, j = lists.pairs(start)
        if i.size == 0:
            return False
        used = np.unique(np.concatenate([i, j]))
        pairs = np.searchsorted(used, i), np.searchsorted(used, j)
    return _touch(start[used], end[used], cmd[used], h, foot[used], rho[used], solid[used], pairs)


def _touch(
    start: FloatArray,
    end: FloatArray,
    u: FloatArray,
    h: float,
    foot: FloatArray,
    rho: FloatArray,
    solid: NDArray[np.bool_],
    pairs: tuple[IntArray, IntArray] | None,
) -> bool:
    """:func:`_step_touches` on the vehicles given, with their candidate pairs (None: a neighbour list)."""
    held = unicycle_step(start, u, h)
    err = np.maximum(np.hypot(*(held[:, :2] - end[:, :2]).T), np.abs(wrap_angle(held[:, 2] - end[:, 2])))
    known = solid & (err <= HOLD_TOLERANCE)  # the others: only their samples are known
    speed = np.abs(u[:, 0]) + np.abs(u[:, 1]) * rho
    moving = speed > 0
    if not (moving & known).any():
        return False
    reach = rho + np.abs(u[:, 0]) * h
    i, j = pairs if pairs is not None else candidate_pairs(start[:, :2], 2.0 * float(reach[known].max()))
    near = known[i] & known[j] & (moving[i] | moving[j])
    near &= np.hypot(*(start[i, :2] - start[j, :2]).T) <= reach[i] + reach[j]
    i, j = i[near], j[near]
    if i.size == 0:
        return False
    c0, c1 = footprint_corners(start, foot), footprint_corners(end, foot)
    d0 = polygon_distance(c0[i], c0[j])
    d1 = polygon_distance(c1[i], c1[j])
    clear = (d0 > 0) & (d1 > 0)  # contact at a sample is counted with the samples
    i, j, d0, d1 = i[clear], j[clear], d0[clear], d1[clear]
    a, b = np.zeros(i.size), np.full(i.size, h)  # pending intervals [a, b] of pairs (i, j)
    for _ in range(_DEPTH):
        bad = d0 + d1 <= (speed[i] + speed[j]) * (b - a)
        if not bad.any():
            return False
        i, j, a, b, d0, d1 = i[bad], j[bad], a[bad], b[bad], d0[bad], d1[bad]
        m = 0.5 * (a + b)
        pi = unicycle_step(start[i], u[i] * m[:, None], 1.0)  # the arc at time m of the step
        pj = unicycle_step(start[j], u[j] * m[:, None], 1.0)
        dm = polygon_distance(footprint_corners(pi, foot[i]), footprint_corners(pj, foot[j]))
        if (dm <= 0).any():
            return True
        i, j = np.concatenate([i, i]), np.concatenate([j, j])
        a, b = np.concatenate([a, m]), np.concatenate([m, b])
        d0, d1 = np.concatenate([d0, dm]), np.concatenate([dm, d1])
    return True


def overlap_steps(poses: FloatArray, footprints: ArrayLike) -> int:
    """Number of samples with at least one pair of overlapping vehicle rectangles.

    ``footprints`` (N, 2): length and width of each vehicle; a vehicle without area (a point robot)
    overlaps nothing. Only pairs within reach of each other are tested (a neighbour list per sample).
    """
    p = np.asarray(poses, dtype=float)
    foot = np.asarray(footprints, dtype=float)
    solid: NDArray[np.bool_] = np.asarray((foot > 0).all(axis=1))
    if p.shape[1] < 2 or solid.sum() < 2:
        return 0
    rho = 0.5 * np.hypot(foot[:, 0], foot[:, 1])
    reach = 2.0 * float(rho[solid].max())
    return sum(_frame_overlaps(frame, foot, rho, solid, candidate_pairs(frame[:, :2], reach)) for frame in p)


def obstacle_steps(poses: FloatArray, footprints: ArrayLike, obstacles: list[dict[str, Any]]) -> int:
    """Number of samples where a footprint meets an obstacle (``obstacles`` as a run stores them)."""
    if not obstacles:
        return 0
    corners = footprint_corners(poses, np.asarray(footprints, dtype=float))
    hit = np.zeros(poses.shape[0], dtype=bool)
    for ob in obstacles:
        hit |= (obstacle_distance(corners, obstacle_from_dict(ob)) <= 0.0).any(axis=1)
    return int(hit.sum())


def _guard_count(events: list[dict[str, Any]]) -> int:
    """Commands the hard guard changed over a run: one per robot of each ``guard`` event."""
    return sum(len(e.get("robots", ())) for e in events if e.get("type") == "guard")


def lower_bound_time(
    start: FloatArray, slots0: FloatArray, speeds: FloatArray, v_max: float, radius: float
) -> float:
    """The straight-line bound (``lower_bound_straight``): each vehicle drives straight at v_max to its slot.

    For vehicle r the first ``t`` with ``|p_r(0) - F_r(t)| - radius <= v_max t``; the bound is the largest.
    It ignores the headings and the turn-rate limit, uses the assignment at ``t = 0`` and ignores a later
    change of the formation; ``inf`` when a slot moves away at least as fast as ``v_max``. The summary's
    ``lower_bound_time`` is the tighter :func:`~formationlab.results.bounds.swarm_lower_bound`.
    """
    p = np.asarray(start, dtype=float)[:, :2]
    s = np.asarray(slots0, dtype=float)
    v = np.asarray(speeds, dtype=float)

    def gap(t: FloatArray) -> FloatArray:  # all vehicles at once, each at its own time
        out: FloatArray = np.hypot(p[:, 0] - s[:, 0] - v * t, p[:, 1] - s[:, 1]) - radius - v_max * t
        return out

    active = gap(np.zeros(p.shape[0])) > 0  # the others are within radius at the start
    if not active.any():
        return 0.0
    p, s, v = p[active], s[active], v[active]
    lo, hi = np.zeros(p.shape[0]), np.ones(p.shape[0])
    while True:
        grow = (gap(hi) > 0) & (hi < 1e7)
        if not grow.any():
            break
        hi = np.where(grow, 2.0 * hi, hi)
    if (gap(hi) > 0).any():  # a slot runs away at least as fast as its vehicle: never reached
        return math.inf
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        out = gap(mid) > 0
        lo, hi = np.where(out, mid, lo), np.where(out, hi, mid)
    return max(0.0, float(hi.max()))


def _swarm_metrics(result: Trajectory) -> dict[str, Any]:
    """Metrics of a swarm run."""
    dist = result.slot_error()
    radius = float(result.meta["radius"])
    inside = np.all(dist < radius, axis=1)
    k = int(np.argmax(inside)) if inside.any() else None
    last = result.t >= result.t[-1] - 30.0
    steps = np.diff(result.poses[..., :2], axis=0)
    types = [e["type"] for e in result.events]
    outside = np.abs(result.poses[..., :2]).max(axis=-1) > float(result.meta["site"])
    bound = swarm_lower_bound(result)  # docs/theory.md §8.10
    return {
        "establishment_time": None if k is None else float(result.t[k]),
        "radius": radius,
        "lower_bound_time": _finite(bound),
        "lower_bound_straight": _finite(
            lower_bound_time(
                result.poses[0],
                result["slots"][0],
                result["slot_speeds"],
                float(result.meta["v_max"]),
                radius,
            )
        ),
        "establishment_ratio": None if k is None or not 0 < bound < math.inf else float(result.t[k]) / bound,
        "mean_error_last_30s": float(dist[last].mean()),
        "max_error_last_30s": float(dist[last].max()),
        "overlaps": pair_metrics(result)[0],
        "freezes": types.count("freeze"),
        "deadlocks": types.count("deadlock"),
        "releases": types.count("release"),
        "swaps": types.count("swap"),
        "duplicate_slots": types.count("duplicate_slot"),
        "site_departures": int(outside.any(axis=1).sum()),
        "path_length_total": float(np.hypot(steps[..., 0], steps[..., 1]).sum()),
        "assignment": result["assignment"].tolist(),
    }


def summarize(result: Trajectory, claims: list[dict[str, Any]] | None = None) -> dict[str, Any]:
    """Summary metrics of any run, with the claims' verdicts (see the module docstring for the keys)."""
    out: dict[str, Any] = {
        "scenario": result.scenario,
        "seed": result.seed,
        "controller": result.controller,
        "n_robots": result.n_robots,
        "dt": result.dt,
        "t_final": float(result.t[-1]),
        "min_separation": _finite(
            pair_metrics(result)[1] if result.controller == "swarm" else min_separation(result.poses)
        ),
        "guard_interventions": _guard_count(result.events),
        "obstacle_overlaps": obstacle_steps(
            result.poses, result.footprints, list(result.meta.get("obstacles") or [])
        ),
    }
    out.update(_swarm_metrics(result) if result.controller == "swarm" else _leader_follower_metrics(result))
    out["claims"] = claims or []
    return out


def summary_rows(summary: dict[str, Any]) -> list[tuple[str, str]]:
    """``(field, value)`` rows of a summary for a table: the headline metrics of its controller."""
    keys = _SHOWN.get(str(summary.get("controller", "leader-follower")), _SHOWN["leader-follower"])
    rows = []
    for key in keys:
        v = summary.get(key)
        missing = "never" if key in ("settle_time", "establishment_time") else "n/a"
        rows.append((key, f"{v:.4g}" if isinstance(v, float) else (missing if v is None else str(v))))
    return rows


def live_rows(summary: dict[str, Any]) -> list[tuple[str, str]] | None:
    """``(field, value)`` rows of a live run's timing (``formationlab drive``), None for a simulation."""
    live = summary.get("live")
    if not isinstance(live, dict):
        return None
    rows = [(k, str(live.get(k))) for k in ("status", "reason", "cycles", "late_cycles", "skipped_cycles")]
    rows.append(("clipped_commands", str(live.get("clipped_commands"))))
    for key, label in (("period_ms", "period"), ("lateness_ms", "lateness"), ("pose_age_ms", "pose age")):
        q = live.get(key) or {}
        if isinstance(q, dict) and q:
            rows.append(
                (
                    f"{label} [ms]",
                    f"p50 {q.get('p50', 0):.2f}, p99 {q.get('p99', 0):.2f}, max {q.get('max', 0):.2f}",
                )
            )
    link = live.get("link")
    if isinstance(link, dict) and link:
        rows.append(("link", ", ".join(f"{k} {v}" for k, v in link.items())))
    return rows


def formation_rows(summary: dict[str, Any]) -> list[list[str]] | None:
    """Rows ``robot, parent, H, K, L, R, slot lon, slot lat`` of a leader-follower summary (else None)."""
    parents, slots = summary.get("parent"), summary.get("slots")
    if not isinstance(parents, list) or not isinstance(slots, list):
        return None
    offsets = summary.get("offsets") or [None] * len(parents)
    rows = []
    for j, (par, off, slot) in enumerate(zip(parents, offsets, slots, strict=False)):
        cells = ["-"] * 4 if off is None else [f"{x:g}" for x in off]
        rows.append([str(j), "-" if par < 0 else str(par), *cells, f"{slot[0]:g}", f"{slot[1]:g}"])
    return rows


def claim_rows(summary: dict[str, Any]) -> list[list[str]]:
    """Rows ``id, claim, value, check, result`` of a summary's claims (result with rich markup)."""
    rows = []
    for c in summary.get("claims") or []:
        value = "n/a" if c["value"] is None else f"{c['value']:.4g}"
        check = f"{c.get('compare', '<')} {c['threshold']:g}"
        verdict = "[green]pass[/green]" if c["passed"] else "[red]FAIL[/red]"
        rows.append([str(c["id"]), str(c["text"]), value, check, verdict])
    return rows
