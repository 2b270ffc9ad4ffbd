"""Results of the section-4 swarm controller: :class:`SwarmResult`, metrics, events, save."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path as FsPath
from typing import Any

import numpy as np
from numpy.typing import NDArray

from formationlab.core.geometry import min_separation, rectangles_overlap
from formationlab.results.leader import RESULT_FILE, SUMMARY_FILE, _finite, write_json, write_npz

__all__ = [
    "EVENTS_FILE",
    "SwarmResult",
    "lower_bound_time",
    "overlap_steps",
    "save_swarm_result",
    "summarize_swarm",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
EVENTS_FILE = "events.json"


@dataclass(frozen=True)
class SwarmResult:
    """What a swarm run recorded; ``T`` samples, ``N`` vehicles.

    Attributes
    ----------
    t : (T,)
    poses : (T, N, 3)
    commands : (T - 1, N, 2)
        Applied ``(v, omega)`` over each step.
    slots : (T, N, 2)
        Each vehicle's assigned virtual vehicle.
    frozen, released : (T - 1, N) bool
        Frozen by the collision check (4.15); reversing in a dead-lock release (4.16).
    assignment : (N,) int
        Slot index of each vehicle.
    events : list of dict
        ``{"t", "type", "robots"}`` with type ``freeze``, ``unfreeze``, ``deadlock``, ``release``,
        ``release_end``, ``duplicate_slot``.
    """

    scenario: str
    seed: int | None
    dt: float
    vehicle: tuple[float, float]
    radius: float
    v_max: float
    site: float
    t: FloatArray
    poses: FloatArray
    commands: FloatArray
    slots: FloatArray
    frozen: BoolArray
    released: BoolArray
    assignment: NDArray[np.int64]
    slot_speeds: FloatArray  # of each vehicle's slot in the assignment at t = 0
    events: list[dict[str, Any]] = field(default_factory=list)
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def slot_distance(self) -> FloatArray:
        """Distance of each vehicle from its virtual vehicle, shape (T, N)."""
        d = self.poses[..., :2] - self.slots
        return np.hypot(d[..., 0], d[..., 1])


def overlap_steps(poses: FloatArray, length: float, width: float) -> int:
    """Number of samples with at least one pair of overlapping vehicle rectangles."""
    n = poses.shape[1]
    if n < 2:
        return 0
    i, j = np.triu_indices(n, k=1)
    reach = math.hypot(length, width)
    count = 0
    for frame in poses:
        d = frame[j, :2] - frame[i, :2]
        near = np.hypot(d[:, 0], d[:, 1]) < reach
        if near.any() and rectangles_overlap(frame[i[near]], frame[j[near]], length, width).any():
            count += 1
    return count


def lower_bound_time(
    start: FloatArray, slots0: FloatArray, speeds: FloatArray, v_max: float, radius: float
) -> float:
    """A lower bound on the establishment time: each vehicle driving straight at ``v_max`` to its moving slot.

    For vehicle r the first ``t`` with ``|p_r(0) - F_r(t)| - radius <= v_max t``; the bound is the largest.
    Turning limits only make it later, so this is a true lower bound (a Dubins bound would be tighter).
    ``inf`` when a slot moves away at least as fast as ``v_max``. It uses the assignment at ``t = 0`` and
    ignores a later change of the formation.
    """
    worst = 0.0
    for p, s, v in zip(start[:, :2], slots0, speeds, strict=True):

        def gap(t: float, p: FloatArray = p, s: FloatArray = s, v: float = float(v)) -> float:
            return float(np.hypot(p[0] - s[0] - v * t, p[1] - s[1]) - radius - v_max * t)

        if gap(0.0) <= 0:
            continue
        lo, hi = 0.0, 1.0
        while gap(hi) > 0 and hi < 1e7:
            hi *= 2
        if gap(hi) > 0:  # the slot runs away at least as fast as the vehicle: never reached
            return math.inf
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if gap(mid) > 0 else (lo, mid)
        worst = max(worst, hi)
    return worst


def summarize_swarm(result: SwarmResult, claims: list[dict[str, Any]] | None = None) -> dict[str, Any]:
    """Metrics of a swarm run (``summary.json``)."""
    dist = result.slot_distance
    inside = np.all(dist < result.radius, axis=1)
    k = int(np.argmax(inside)) if inside.any() else None
    last = result.t >= result.t[-1] - 30.0
    steps = np.diff(result.poses[..., :2], axis=0)
    length, width = result.vehicle
    types = [e["type"] for e in result.events]
    outside = np.abs(result.poses[..., :2]).max(axis=-1) > result.site
    return {
        "scenario": result.scenario,
        "seed": result.seed,
        "n_robots": int(result.poses.shape[1]),
        "dt": result.dt,
        "t_final": float(result.t[-1]),
        "establishment_time": None if k is None else float(result.t[k]),
        "radius": result.radius,
        "lower_bound_time": _finite(
            lower_bound_time(
                result.poses[0], result.slots[0], result.slot_speeds, result.v_max, result.radius
            )
        ),
        "mean_error_last_30s": float(dist[last].mean()),
        "max_error_last_30s": float(dist[last].max()),
        "min_separation": _finite(min_separation(result.poses)),
        "overlaps": overlap_steps(result.poses, length, width),
        "freezes": types.count("freeze"),
        "deadlocks": types.count("deadlock"),
        "releases": types.count("release"),
        "duplicate_slots": types.count("duplicate_slot"),
        "site_departures": int(outside.any(axis=1).sum()),
        "path_length_total": float(np.hypot(steps[..., 0], steps[..., 1]).sum()),
        "assignment": result.assignment.tolist(),
        "controller": "swarm",
        "claims": claims or [],
    }


def save_swarm_result(result: SwarmResult, summary: dict[str, Any], out_dir: FsPath) -> list[FsPath]:
    """Write ``result.npz``, ``summary.json`` and ``events.json`` (atomically)."""
    out = FsPath(out_dir)
    arrays: dict[str, Any] = {
        "t": result.t,
        "poses": result.poses,
        "commands": result.commands,
        "slots": result.slots,
        "frozen": result.frozen,
        "released": result.released,
        "assignment": result.assignment,
        "slot_speeds": result.slot_speeds,
    }
    meta = {
        "controller": "swarm",
        "scenario": result.scenario,
        "seed": result.seed,
        "dt": result.dt,
        "vehicle": list(result.vehicle),
        "radius": result.radius,
        "v_max": result.v_max,
        "site": result.site,
    }

    write_npz(out / RESULT_FILE, meta, arrays)
    write_json(out / SUMMARY_FILE, summary)
    write_json(out / EVENTS_FILE, result.events)
    return [out / RESULT_FILE, out / SUMMARY_FILE, out / EVENTS_FILE]


def load_swarm_result(run_dir: FsPath) -> SwarmResult:
    """Read a swarm run written by :func:`save_swarm_result`."""
    path = FsPath(run_dir) / RESULT_FILE
    with open(path, "rb") as fh, np.load(fh, allow_pickle=False) as data:
        meta = json.loads(str(data["meta"]))
        arrays = {k: np.array(data[k]) for k in data.files if k != "meta"}
    events_path = FsPath(run_dir) / EVENTS_FILE
    events = json.loads(events_path.read_text(encoding="utf-8")) if events_path.is_file() else []
    return SwarmResult(
        scenario=str(meta["scenario"]),
        seed=meta.get("seed"),
        dt=float(meta["dt"]),
        vehicle=(float(meta["vehicle"][0]), float(meta["vehicle"][1])),
        radius=float(meta["radius"]),
        v_max=float(meta["v_max"]),
        site=float(meta["site"]),
        t=arrays["t"],
        poses=arrays["poses"],
        commands=arrays["commands"],
        slots=arrays["slots"],
        frozen=arrays["frozen"].astype(bool),
        released=arrays["released"].astype(bool),
        assignment=arrays["assignment"].astype(np.int64),
        slot_speeds=arrays["slot_speeds"],
        events=events,
    )
