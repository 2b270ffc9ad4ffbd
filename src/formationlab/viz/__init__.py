"""Pictures of a run: the chapter's figures, animations, and a single-file HTML viewer.

``plots.py`` draws the figures as the chapter does (plan view with robot triangles, tracking errors,
lambda, slot distances and the event raster) and ``save_plots`` writes a run's set; ``animate.py`` GIF
and MP4 animations (MP4: the ``[viz]`` extra); ``viewer.py`` one self-contained HTML file that plays a
run offline; ``frames.py`` which samples become frames and what each shows besides the poses (freezes,
releases, guard interventions); ``palette.py`` one colour per robot, the same in all of them. Every
drawing reads a ``Trajectory`` only (never a controller), and no module chooses a matplotlib backend.

A new plot is a function in ``plots.py`` and, for the run folder's set, a case of ``save_plots``; a new
event mark is read in ``frames.py`` (``event_marks``) and then appears in the animations and the
viewer alike. tests/viz/ checks them (test_plots.py, test_animate.py, test_viewer.py), and
docs/seeing-results.md describes them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from formationlab import _lazy

if TYPE_CHECKING:
    from formationlab.viz.animate import animate_run, write_animation
    from formationlab.viz.palette import robot_colors
    from formationlab.viz.plots import plot_errors, plot_trajectories, save_plots
    from formationlab.viz.viewer import viewer_html, write_viewer

_LAZY: dict[str, tuple[str, ...]] = {
    "formationlab.viz.animate": ("animate_run", "write_animation"),
    "formationlab.viz.palette": ("robot_colors",),
    "formationlab.viz.plots": ("plot_errors", "plot_trajectories", "save_plots"),
    "formationlab.viz.viewer": ("viewer_html", "write_viewer"),
}

__all__ = [
    "animate_run",
    "plot_errors",
    "plot_trajectories",
    "robot_colors",
    "save_plots",
    "viewer_html",
    "write_animation",
    "write_viewer",
]

__getattr__, __dir__ = _lazy.attach(__name__, _LAZY)
