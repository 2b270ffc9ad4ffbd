"""One colour per robot, the same in the PNG plots, the GIF/MP4 animations and the HTML viewer.

:func:`run_colors` is what every picture of a run uses: a leader-follower run's leader is black and its
followers take the palette; a swarm run's vehicles all take the palette. :func:`robot_colors` is the
palette itself: tab10 up to 10 robots, tab20 up to 20, then a golden-ratio spread of hues, so that no two
robots share a colour however many there are.
"""

from __future__ import annotations

from matplotlib import colormaps
from matplotlib.colors import hsv_to_rgb, to_hex

from formationlab.results.trajectory import Trajectory

__all__ = ["Color", "colors_hex", "robot_colors", "run_colors", "run_has_leader"]

Color = tuple[float, float, float]


def robot_colors(n: int, *, leader: bool = False) -> list[Color]:
    """``n`` colours that never repeat: tab10 up to 10, tab20 up to 20, then a golden-ratio hue spread.

    Beyond tab20 the hues step by the golden ratio (neighbours differ most) at three saturation and
    value levels in turn. With ``leader``, robot 0 is black and the followers take the palette.
    """
    m = n - 1 if leader else n
    if m <= 10:
        base = [tuple(c[:3]) for c in colormaps["tab10"].colors[:m]]  # type: ignore[attr-defined]
    else:
        base = [tuple(c[:3]) for c in colormaps["tab20"].colors[: min(m, 20)]]  # type: ignore[attr-defined]
        levels = ((0.95, 0.85), (0.55, 0.65), (1.0, 0.5))
        for i in range(m - 20):
            sat, val = levels[i % 3]
            base.append(tuple(hsv_to_rgb(((0.13 + i * 0.6180339887) % 1.0, sat, val))))
    out: list[Color] = [(0.0, 0.0, 0.0)] if leader and n > 0 else []
    return out + [(float(c[0]), float(c[1]), float(c[2])) for c in base]


def run_has_leader(result: Trajectory) -> bool:
    """Whether robot 0 of the run is a leader (a leader-follower run), drawn black."""
    return result.controller == "leader-follower"


def run_colors(result: Trajectory) -> list[Color]:
    """The colour of each robot of ``result``, as every picture of the run draws it."""
    return robot_colors(result.n_robots, leader=run_has_leader(result))


def colors_hex(result: Trajectory) -> list[str]:
    """:func:`run_colors` as ``#rrggbb`` strings (for the HTML viewer)."""
    return [to_hex(c) for c in run_colors(result)]
