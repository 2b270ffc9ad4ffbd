"""Which samples of a run become frames, and what each frame shows besides the poses.

Shared by the animations (:mod:`formationlab.viz.animate`) and the HTML viewer
(:mod:`formationlab.viz.viewer`): the frame plan, one colour per robot (:mod:`formationlab.viz.palette`,
the same as the plots'), the robots' states at each frame, and the event marks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from formationlab._errors import Param, naming
from formationlab._typing import FloatArray, IntArray
from formationlab.results.trajectory import Trajectory
from formationlab.viz.palette import colors_hex, robot_colors, run_colors

__all__ = [
    "DEFAULT_FPS",
    "FROZEN",
    "GUARDED",
    "MAX_FRAMES",
    "MAX_HTML_FRAMES",
    "RELEASING",
    "SATURATED",
    "FramePlan",
    "colors_hex",
    "event_log",
    "event_marks",
    "event_text",
    "frame_states",
    "parse_window",
    "plan_frames",
    "robot_colors",
    "robot_labels",
    "run_colors",
]

DEFAULT_FPS = 20.0
#: The default speed is the larger of this and ``span / DEFAULT_PLAYBACK``: a 60 s run plays in 12 s.
MIN_DEFAULT_SPEED = 5.0
DEFAULT_PLAYBACK = 15.0
#: Frame caps: a GIF or MP4 (each frame a picture) and the HTML viewer (each frame a few numbers a robot).
MAX_FRAMES = 400
MAX_HTML_FRAMES = 1000

#: State bits of :func:`frame_states`.
FROZEN, RELEASING, GUARDED, SATURATED = 1, 2, 4, 8


@dataclass(frozen=True)
class FramePlan:
    """Which samples become frames: ``indices`` into ``result.t``, shown at ``fps`` frames per second.

    ``speed`` is simulated seconds per second of playback.
    """

    indices: IntArray
    fps: float
    speed: float

    @property
    def n_frames(self) -> int:
        """Number of frames."""
        return int(self.indices.size)


def parse_window(text: str) -> tuple[float | None, float | None]:
    """``"T0:T1"`` (either side may be empty) as ``(t0, t1)``; ValueError naming ``--window``."""
    parts = text.split(":")
    if len(parts) != 2:
        raise naming(
            ValueError, Param("window"), f" = {text!r}: expected T0:T1 in seconds, e.g. 10:40, 10: or :40"
        )
    out: list[float | None] = []
    for part in parts:
        if not part.strip():
            out.append(None)
            continue
        try:
            value = float(part)
        except ValueError:
            raise naming(
                ValueError, Param("window"), f" = {text!r}: {part!r} is not a number of seconds"
            ) from None
        if not math.isfinite(value):
            raise naming(
                ValueError, Param("window"), f" = {text!r}: {part!r} is not a finite number of seconds"
            )
        out.append(value)
    if out[0] is not None and out[1] is not None and out[0] >= out[1]:
        raise naming(ValueError, Param("window"), f" = {text!r}: T0 must be less than T1")
    return out[0], out[1]


def plan_frames(
    t: FloatArray,
    *,
    fps: float = DEFAULT_FPS,
    speed: float | None = None,
    window: tuple[float | None, float | None] = (None, None),
    max_frames: int = MAX_FRAMES,
) -> FramePlan:
    """Choose the frames of a playback of the samples ``t`` (see the module's docstring).

    Raises
    ------
    ValueError
        For a non-positive ``fps``, ``speed`` or ``max_frames``, or a window outside the run.
    """
    t = np.asarray(t, dtype=float)
    if not (math.isfinite(fps) and fps > 0):
        raise naming(ValueError, Param("fps"), f" = {fps:g}: expected a number > 0")
    if speed is not None and not (math.isfinite(speed) and speed > 0):
        raise naming(ValueError, Param("speed"), f" = {speed:g}: expected a number > 0")
    if max_frames < 2:
        raise ValueError(f"max_frames = {max_frames}: expected at least 2")
    lo = float(t[0]) if window[0] is None else window[0]
    hi = float(t[-1]) if window[1] is None else window[1]
    if lo < t[0] - 1e-9 or hi > t[-1] + 1e-9 or lo >= hi:
        raise naming(
            ValueError,
            Param("window"),
            f" = {_w(window)}: must lie inside the run's {t[0]:g}..{t[-1]:g} s with T0 < T1",
        )
    first = int(np.searchsorted(t, lo - 1e-9))
    last = int(np.searchsorted(t, hi + 1e-9)) - 1
    if last <= first:
        raise naming(ValueError, Param("window"), f" = {_w(window)}: holds fewer than two samples of the run")
    span = float(t[last] - t[first])
    if speed is None:
        speed = max(MIN_DEFAULT_SPEED, span / DEFAULT_PLAYBACK)
    playback = span / speed
    n = max(2, round(playback * fps) + 1)
    n = min(n, max_frames, last - first + 1)
    times = np.linspace(float(t[first]), float(t[last]), n)
    indices = np.unique(np.clip(np.searchsorted(t, times - 1e-9), first, last)).astype(np.int64)
    eff_fps = fps if playback <= 0 else min(fps, max(1.0, (indices.size - 1) / playback))
    return FramePlan(indices=indices, fps=float(eff_fps), speed=float(speed))


def _w(window: tuple[float | None, float | None]) -> str:
    return ":".join("" if v is None else f"{v:g}" for v in window)


def robot_labels(result: Trajectory) -> list[str]:
    """``leader``/``follower j`` for leader-follower runs, ``vehicle r`` for swarms."""
    if result.controller == "leader-follower":
        return ["leader", *(f"follower {j}" for j in range(1, result.n_robots))]
    return [f"vehicle {r}" for r in range(result.n_robots)]


def _channel(result: Trajectory, name: str, shape: tuple[int, int]) -> np.ndarray[Any, Any]:
    """A boolean per-step channel (T - 1, N), all False when the run does not have it."""
    if name not in result:
        return np.zeros(shape, dtype=bool)
    a = np.asarray(result[name], dtype=bool)
    return np.asarray(a.any(axis=-1) if a.ndim == 3 else a)


def frame_states(result: Trajectory, indices: IntArray) -> np.ndarray[Any, Any]:
    """State bits (F, N) of each robot at each frame: what held on any step since the previous frame.

    Bits: :data:`FROZEN`, :data:`RELEASING`, :data:`GUARDED`, :data:`SATURATED`. Frame ``f`` covers the
    steps ``indices[f-1] .. indices[f] - 1`` (the first frame its own step), so a freeze shorter than the
    gap between frames still shows.
    """
    steps = result.commands.shape[0]
    shape = (steps, result.n_robots)
    bits = np.zeros(shape, dtype=np.uint8)
    for name, bit in (
        ("frozen", FROZEN),
        ("released", RELEASING),
        ("guarded", GUARDED),
        ("saturated", SATURATED),
    ):
        bits |= np.where(_channel(result, name, shape), bit, 0).astype(np.uint8)
    if steps == 0:
        return np.zeros((indices.size, result.n_robots), dtype=np.uint8)
    idx = np.clip(np.asarray(indices, dtype=np.int64), 0, steps - 1)
    starts = np.concatenate([[idx[0]], np.minimum(idx[:-1] + 1, idx[1:])])
    out = np.zeros((idx.size, result.n_robots), dtype=np.uint8)
    for f in range(idx.size):
        out[f] = np.bitwise_or.reduce(bits[starts[f] : idx[f] + 1], axis=0)
    return out


def _rising(a: np.ndarray[Any, Any]) -> tuple[IntArray, IntArray]:
    """Steps and robots where a boolean (T - 1, N) channel turns on."""
    prev = np.vstack([np.zeros((1, a.shape[1]), dtype=bool), a[:-1]])
    k, r = np.nonzero(a & ~prev)
    return k.astype(np.int64), r.astype(np.int64)


def event_marks(result: Trajectory) -> list[tuple[int, str, int, float, float]]:
    """Marks of a run as ``(sample, kind, robot, x, y)``, in time order.

    Freezes, releases and guard interventions come from the channels ``frozen``, ``released`` and
    ``guarded`` (where each turns on); dead-locks (and starvations) from ``events``.
    """
    steps = result.commands.shape[0]
    shape = (steps, result.n_robots)
    marks: list[tuple[int, str, int, float, float]] = []
    for name, kind in (("frozen", "freeze"), ("released", "release"), ("guarded", "guard")):
        ks, rs = _rising(_channel(result, name, shape))
        for k, r in zip(ks.tolist(), rs.tolist(), strict=True):
            x, y = (float(c) for c in result.poses[k, r, :2])
            marks.append((k, kind, r, x, y))
    for e in result.events:
        if e.get("type") in ("deadlock", "starvation") and e.get("robots"):
            k = min(int(np.searchsorted(result.t, float(e["t"]) - 1e-9)), result.t.size - 1)
            r = int(e["robots"][0])
            if 0 <= r < result.n_robots:
                x, y = (float(c) for c in result.poses[k, r, :2])
                marks.append((k, "deadlock", r, x, y))
    marks.sort(key=lambda m: (m[0], m[2]))
    return marks


def event_text(e: dict[str, Any]) -> str:
    """One line for an event of ``events.json``, e.g. ``deadlock 0 by 1`` or ``freeze 3 (by 2)``."""
    robots = [int(r) for r in e.get("robots", ())]
    kind = str(e.get("type", "?"))
    if kind in ("deadlock", "starvation") and len(robots) >= 2:
        return f"{kind} {robots[0]} by {robots[1]}"
    if kind == "freeze" and robots:
        return f"freeze {robots[0]}" + (f" (by {', '.join(map(str, robots[1:]))})" if robots[1:] else "")
    return f"{kind} {', '.join(map(str, robots))}".rstrip()


def event_log(result: Trajectory, first: float, last: float, cap: int = 5000) -> list[list[Any]]:
    """The run's events between ``first`` and ``last`` as ``[t, text]``, at most ``cap`` of them."""
    rows: list[list[Any]] = [
        [round(float(e.get("t", 0.0)), 3), event_text(e)]
        for e in result.events
        if first - 1e-9 <= float(e.get("t", 0.0)) <= last + 1e-9
    ]
    rows.sort(key=lambda r: float(r[0]))
    return rows[:cap]
