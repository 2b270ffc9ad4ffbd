"""The plots of a run (formationlab.viz.plots)."""

import dataclasses

import numpy as np
import pytest

from formationlab.results.io import PLOT_FILES


def test_plots_are_written(tmp_path, toy_trajectory):
    from formationlab.viz.plots import plot_errors, plot_trajectories, save_plots

    r = toy_trajectory(np.linspace(1.0, 0.0, 20))
    paths = save_plots(r, tmp_path)
    assert [p.name for p in paths] == ["trajectories.png", "errors.png"]  # fixed gains: no lambda.png
    assert {p.name for p in paths} <= set(PLOT_FILES)
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    ax = plot_trajectories(r)
    assert len(ax.patches) == 2 * 9  # a triangle per robot at 9 instants (start + 8 marks)
    assert ax.patches[0].get_facecolor()[3] == 0.0  # the start pose is hollow
    assert ax.patches[1].get_facecolor()[3] == 1.0
    axes = plot_errors(r)
    assert len(axes) == 3
    assert len(axes[0].lines) == 1  # one follower


# --- pictures that read: layout, legends, labels, names -------------------------------------------


def _column(length: float = 40.0, n: int = 5, T: int = 201, name: str = "passage"):
    """A leader-follower column of ``n`` robots (0.4 m x 0.3 m) driving ``length`` m through a 1 m gap."""
    from formationlab.results.trajectory import Trajectory

    x = np.linspace(0.0, length, T)[:, None] - np.arange(n)[None, :] * 1.0
    poses = np.stack([x, 0.05 * np.sin(x / 3.0), np.zeros_like(x)], axis=-1)
    wall = [
        {"shape": "polygon", "vertices": [[16.0, 10.5], [15.0, 10.5], [15.0, 0.5], [16.0, 0.5]]},
        {"shape": "polygon", "vertices": [[16.0, -0.5], [15.0, -0.5], [15.0, -10.5], [16.0, -10.5]]},
    ]
    return Trajectory(
        scenario=name,
        seed=1,
        dt=0.2,
        t=np.arange(T) * 0.2,
        poses=poses,
        commands=np.zeros((T - 1, n, 2)),
        footprints=np.tile([0.4, 0.3], (n, 1)),
        channels={
            "errors": np.zeros((T, n, 3)),
            "segments": np.array([[10.0, 1.0, 0.0], [5.0, 1.0, 0.3], [25.0, 1.0, 0.0]]),
        },
        meta={"controller": "leader-follower", "obstacles": wall, "tuning": "fixed"},
    )


def _draw(fig):
    """Render the figure as a PNG would be (Agg), so that every position and extent is final."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig).draw()
    return fig


def _axes_share(fig) -> float:
    """The share of the canvas that the figure's axes cover, as drawn."""
    _draw(fig)
    w, h = fig.canvas.get_width_height()
    return sum(ax.get_window_extent().width * ax.get_window_extent().height for ax in fig.axes) / (w * h)


def _data_share(ax, pts: np.ndarray) -> tuple[float, float]:
    """How much of the axes' width and height the points span."""
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    inside = pts[(pts[:, 0] >= x0) & (pts[:, 0] <= x1) & (pts[:, 1] >= y0) & (pts[:, 1] <= y1)]
    return float(np.ptp(inside[:, 0]) / (x1 - x0)), float(np.ptp(inside[:, 1]) / (y1 - y0))


def test_a_40_by_2_m_scene_fills_its_canvas_and_gets_a_readable_zoom():
    from formationlab.viz.plots import trajectory_figure

    r = _column()
    fig = trajectory_figure(r)
    assert _axes_share(fig) >= 0.45  # 4:3 with equal axes: about 7 % before
    w = fig.get_size_inches()[0]
    overview, zoom = fig.axes[:2]
    assert overview.get_window_extent().width >= 0.6 * w * fig.dpi
    # the zoomed panel shows the gap: the wall's two parts and a robot's footprint large enough to see
    (zx0, zx1), (zy0, zy1) = zoom.get_xlim(), zoom.get_ylim()
    assert zx0 < 15.0
    assert zx1 > 16.0
    assert zy1 - zy0 <= 6.0  # metres: the 1 m gap is a sixth of the panel's height or more
    px_per_m = zoom.get_window_extent().width / (zx1 - zx0)
    assert 0.4 * px_per_m >= 20  # a robot is at least 20 px long there
    assert len(zoom.patches) >= r.n_robots  # the robots drawn at the instant they pass the gap
    assert len(overview.get_legend_handles_labels()[0]) == r.n_robots  # the legend is beside the zoom
    assert zoom.get_legend() is not None


@pytest.mark.parametrize("stretch", [30.0, 100.0, 600.0])
def test_a_less_elongated_scene_keeps_one_panel_that_fills_the_canvas(stretch):
    from formationlab.viz.plots import trajectory_figure

    r = _column(length=12.0)  # 16 m long, its sway stretched to 3 m (long), 10 m, then 60 m (tall)
    r = dataclasses.replace(r, poses=r.poses * [1.0, stretch, 1.0])
    fig = trajectory_figure(r)
    assert len(fig.axes) == 1
    assert _axes_share(fig) >= 0.45
    w, h = fig.get_size_inches()
    assert 2.0 <= h <= 7.5
    assert w <= 10.0


def test_the_view_keeps_equal_metres_and_contains_the_motion():
    from formationlab.viz.plots import trajectory_figure

    r = _column()
    fig = _draw(trajectory_figure(r))
    for ax in fig.axes[:2]:
        box = ax.get_window_extent()
        (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
        assert (box.width / (x1 - x0)) == pytest.approx(box.height / (y1 - y0), rel=0.02)  # square metres
    (x0, x1), (y0, y1) = fig.axes[0].get_xlim(), fig.axes[0].get_ylim()
    pts = r.poses[..., :2].reshape(-1, 2)
    assert x0 <= pts[:, 0].min()
    assert x1 >= pts[:, 0].max()
    assert y0 <= pts[:, 1].min()
    assert y1 >= pts[:, 1].max()
    assert _data_share(fig.axes[0], pts)[0] >= 0.85  # the overview spans the run


def test_errors_legend_explains_the_shaded_turns():
    from matplotlib.figure import Figure

    from formationlab.viz.plots import TURN_LABEL, plot_errors

    r = _column()
    axes = plot_errors(r, Figure().subplots(3, 1, sharex=True))
    texts = [t.get_text() for t in axes[0].get_legend().get_texts()]
    assert TURN_LABEL in texts
    assert "turn" in TURN_LABEL
    shaded = [p for p in axes[0].patches if p.get_facecolor()[:3] == pytest.approx((0.9, 0.9, 0.9))]
    assert len(shaded) == 1  # the one turn segment, 10-15 s
    # a path without turns has no band and no entry for one
    straight = dataclasses.replace(r, channels={**r.channels, "segments": np.array([[40.0, 1.0, 0.0]])})
    axes = plot_errors(straight, Figure().subplots(3, 1, sharex=True))
    assert TURN_LABEL not in [t.get_text() for t in axes[0].get_legend().get_texts()]


@pytest.mark.parametrize("name", ["$x$", "seed$_$", "cost $5 & 100%", r"a\b $\frac$"])
def test_run_names_are_drawn_verbatim(tmp_path, name):
    from matplotlib.figure import Figure

    from formationlab.viz.plots import plot_trajectories, save_plots

    r = _column(length=12.0, name=name)
    paths = save_plots(r, tmp_path)  # mathtext would fail on seed$_$ and $\frac$ (a 4-line error)
    assert all(p.stat().st_size > 1000 for p in paths)
    fig = Figure(dpi=100)
    ax = plot_trajectories(r, fig.subplots())
    assert ax.get_title().startswith(name)
    _draw(fig)
    wide = ax.title.get_window_extent().width
    ax.title.set_text(name.replace("$", "") + ax.get_title()[len(name) :])  # the same Text, no dollars
    _draw(fig)
    if "$" in name:  # each dollar sign is drawn as one (mathtext would drop them)
        assert wide > ax.title.get_window_extent().width + 3 * name.count("$")
