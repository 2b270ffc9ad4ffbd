"""A formation change triggered by the world: a narrower formation while the path ahead is too narrow.

Both controllers use one rule (docs/theory.md §13). The path ahead is the leader's planned path (a
leader-follower formation) or the straight line along +x through the centre of the slots (a swarm
formation), from the group's front over ``lookahead`` metres. Along it the *first* formation sweeps a
strip as wide as its lateral span (every slot's lateral offset, plus half that robot's width, plus
``margin`` on each side). The known obstacles and the site's edge are tested against that strip:

* while the first formation is held, a strip that meets an obstacle or leaves the site switches to the
  narrow one;
* while the narrow one is held, the strip is tested from ``margin`` behind the rearmost robot's back to
  the look-ahead: the first formation comes back once no robot is still inside the narrow part and none
  lies ahead.

The two tests differ only by where the strip begins, so the formation does not switch back and forth at
the entrance (the rear of the group lies behind its front).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from formationlab._typing import FloatArray
from formationlab.core.paths import Path
from formationlab.core.shapes import Obstacle, footprint_corners, obstacle_distance, site_clearance

__all__ = [
    "PathTrigger",
    "TriggerSettings",
    "lateral_span",
    "path_ahead",
    "strip_blocked",
]

#: Most path samples the look-ahead of a leader-follower formation takes (a leader that stands still
#: never covers the distance).
MAX_SAMPLES = 400


@dataclass(frozen=True)
class TriggerSettings:
    """``[formation.trigger]`` as the controllers use it.

    Attributes
    ----------
    lookahead : float
        How far along the path ahead the strip reaches [m].
    margin : float
        Clearance added on each side of the first formation's lateral span [m].
    obstacles : tuple of Obstacle
        The known obstacles.
    site : float or None
        Half side of the square site ``|x|, |y| <= site`` [m]; None: no edge.
    """

    lookahead: float
    margin: float = 0.0
    obstacles: tuple[Obstacle, ...] = ()
    site: float | None = None


def lateral_span(lateral: ArrayLike, widths: ArrayLike) -> tuple[float, float]:
    """Lowest and highest lateral extent ``(lo, hi)`` [m] of robots at offsets ``lateral`` with ``widths``."""
    y = np.asarray(lateral, dtype=float)
    w = 0.5 * np.asarray(widths, dtype=float)
    return float((y - w).min()), float((y + w).max())


def strip_blocked(
    poses: ArrayLike, back: float, span: tuple[float, float], settings: TriggerSettings
) -> bool:
    """Whether the strip along the path samples ``poses`` (K, 3) meets an obstacle or leaves the site.

    Between consecutive samples the strip is a rectangle along their chord; before the first sample it
    reaches ``back`` metres behind it along its heading. Across, it covers ``span`` widened by
    ``margin`` on each side (lateral coordinates to the left of the path).
    """
    p = np.asarray(poses, dtype=float).reshape(-1, 3)
    lo, hi = span[0] - settings.margin, span[1] + settings.margin
    a, b = p[:-1, :2], p[1:, :2]
    chord = b - a
    length = np.hypot(chord[:, 0], chord[:, 1])
    heading = np.where(length > 0, np.arctan2(chord[:, 1], chord[:, 0]), p[:-1, 2])
    starts = np.vstack([p[:1, :2] - back * np.array([[np.cos(p[0, 2]), np.sin(p[0, 2])]]), a])
    heading = np.concatenate([p[:1, 2], heading])
    length = np.concatenate([[back], length])
    keep = length > 0
    starts, heading, length = starts[keep], heading[keep], length[keep]
    if not length.size:
        return False
    c, s = np.cos(heading), np.sin(heading)
    mid = 0.5 * (lo + hi)
    centre = starts + 0.5 * length[:, None] * np.column_stack([c, s]) + mid * np.column_stack([-s, c])
    corners = footprint_corners(
        np.column_stack([centre, heading]), np.column_stack([length, 0 * length + hi - lo])
    )
    for ob in settings.obstacles:
        if bool((obstacle_distance(corners, ob) <= 0.0).any()):
            return True
    return settings.site is not None and bool((site_clearance(corners, settings.site) < 0.0).any())


def path_ahead(path: Path, t: float, pose: ArrayLike, distance: float, step: float) -> FloatArray:
    """Poses (K, 3) of the leader along its path from ``pose`` at time ``t`` until it covers ``distance``.

    Each sample is ``step`` seconds after the one before, driven with the path's mean command over that
    interval (the leader's own commands, :meth:`~formationlab.core.paths.Path.mean_command`); at most
    :data:`MAX_SAMPLES`.
    """
    out = [np.asarray(pose, dtype=float)]
    travelled, tk = 0.0, float(t)
    while travelled < distance and len(out) < MAX_SAMPLES:
        v, w = np.asarray(path.mean_command(np.array([tk]), np.array([tk + step]))[0], dtype=float)
        x, y, th = out[-1]
        if abs(w) > 1e-12:
            nxt = (
                x + v / w * (np.sin(th + w * step) - np.sin(th)),
                y - v / w * (np.cos(th + w * step) - np.cos(th)),
            )
        else:
            nxt = (x + v * step * np.cos(th), y + v * step * np.sin(th))
        out.append(np.array([nxt[0], nxt[1], th + w * step]))
        travelled += abs(v) * step
        tk += step
    return np.asarray(out)


class PathTrigger:
    """The switch of docs/theory.md §13: which formation is held, and when it changes.

    Parameters
    ----------
    settings : TriggerSettings
    span : tuple of float
        The first formation's lateral span ``(lo, hi)`` [m] in the frame of the path.
    """

    def __init__(self, settings: TriggerSettings, span: tuple[float, float]) -> None:
        self.settings = settings
        self.span = span
        self.narrow = False

    def reset(self) -> None:
        """Start a run with the first formation."""
        self.narrow = False

    def update(self, ahead: ArrayLike, rear: float) -> bool:
        """Whether the held formation changes now; ``ahead`` from the front, ``rear`` [m] behind it.

        ``rear`` is how far the rearmost robot's back lies behind the first sample of ``ahead``; while
        the narrow formation is held the strip reaches ``margin`` behind it.
        """
        back = max(rear, 0.0) + self.settings.margin if self.narrow else 0.0
        blocked = strip_blocked(ahead, back, self.span, self.settings)
        if blocked == self.narrow:
            return False
        self.narrow = blocked
        return True
