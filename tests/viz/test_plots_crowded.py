"""Plots that hold at 50 robots: colours that never repeat, legends outside, fitted axes, plot options."""

import dataclasses
import itertools

import numpy as np
import pytest
from matplotlib.colors import to_rgb
from matplotlib.figure import Figure

from formationlab.cli import main
from formationlab.experiments.rundir import titled
from formationlab.experiments.runner import run_scenario
from formationlab.results.io import load_result
from formationlab.scenarios import load_scenario
from formationlab.viz.plots import parse_zoom, plot_events, plot_swarm_trajectories, robot_colors


@pytest.mark.parametrize("n", [1, 5, 10, 11, 20, 21, 50, 120])
@pytest.mark.parametrize("leader", [False, True])
def test_colours_never_repeat(n, leader):
    colors = np.array(robot_colors(n, leader=leader))
    assert colors.shape == (n, 3)
    gaps = np.linalg.norm(colors[:, None] - colors[None], axis=-1) + np.eye(n) * 9
    assert gaps.min() > 0.03, n  # no two robots share (or nearly share) a colour
    if leader:
        assert tuple(colors[0]) == (0.0, 0.0, 0.0)  # the leader is black, unlike every follower
        assert np.all(colors[1:].sum(axis=1) > 0.25)


def test_the_old_cycle_would_fail_the_colour_check():
    old = np.array([to_rgb(f"C{i % 10}") for i in range(11)])
    assert np.linalg.norm(old[0] - old[10]) == 0.0  # follower 1 matched follower 11: what the test catches


@pytest.fixture(scope="module")
def crowd(tmp_path_factory):
    """fig5.8c with 30 vehicles for 12 s (freezes at the start), as a run folder."""
    from formationlab.experiments.rundir import write_run

    scenario = load_scenario("fig5.8c", overrides={"vehicles.count": 30})
    result, summary = run_scenario(scenario, rng=1, t_final=12.0)
    out = tmp_path_factory.mktemp("crowd") / "run"
    write_run(result, summary, out, plots=False)
    return out


def test_crowded_plan_view_fits_the_motion_and_keeps_the_legend_outside(crowd):
    result = titled(load_result(crowd))
    fig = Figure(figsize=(9, 7), layout="constrained")
    ax = plot_swarm_trajectories(result, fig.subplots())
    fig.canvas.draw()
    site = float(result.meta["site"])
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    motion = np.concatenate([result.poses[..., :2], result["slots"][..., :2]], axis=1).reshape(-1, 2)
    assert x0 <= motion[:, 0].min()
    assert x1 >= motion[:, 0].max()
    assert y0 <= motion[:, 1].min()
    assert y1 >= motion[:, 1].max()
    assert (x1 - x0) * (y1 - y0) < 0.5 * (2 * site) ** 2  # not the whole site
    legend = ax.get_legend().get_window_extent()
    assert legend.x0 >= ax.get_window_extent().x1  # beside the data, not on it
    assert len(ax.get_legend().get_texts()) == 30
    assert len(ax.texts) == 30  # every vehicle numbered at the end of its path


def test_event_raster_has_a_row_per_vehicle(crowd):
    result = titled(load_result(crowd))
    ax = plot_events(result, Figure().subplots())
    frozen = np.asarray(result["frozen"]).any(axis=0)
    assert frozen.sum() >= 2  # the start is crowded: several vehicles freeze
    rows = {round(c.get_paths()[0].vertices[:, 1].min() + 0.4) for c in ax.collections}
    assert set(np.flatnonzero(frozen)) <= rows


@pytest.mark.parametrize("count", [7, 30])
def test_event_raster_labels_every_vehicle_without_overlap(crowd, count):
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from formationlab.viz.plots import distance_figure

    result = titled(load_result(crowd))
    if count < result.n_robots:  # the first vehicles only
        keep = slice(0, count)
        result = dataclasses.replace(
            result,
            poses=result.poses[:, keep],
            commands=result.commands[:, keep],
            footprints=result.footprints[keep],
            channels={k: result[k][:, keep] for k in ("frozen", "released", "slots")},
        )
    fig = distance_figure(result)
    FigureCanvasAgg(fig).draw()
    raster = fig.axes[1]
    labels = [t for t in raster.get_yticklabels() if t.get_visible() and t.get_text()]
    assert [t.get_text() for t in labels] == [str(i) for i in range(count)]  # every vehicle, in order
    boxes = sorted((t.get_window_extent() for t in labels), key=lambda b: b.y0)
    assert all(a.y1 <= b.y0 + 0.5 for a, b in itertools.pairwise(boxes))  # none overlap
    assert min(t.get_fontsize() for t in labels) >= 4.0


@pytest.mark.slow  # four redraws of a 50-robot run, about 12 s
def test_plot_options_window_zoom_dpi_format(crowd, capsys):
    assert main(["plot", str(crowd), "--format", "svg", "--window", "2:8", "--zoom", "2"]) == 0
    assert (crowd / "trajectories.svg").read_text(encoding="utf-8").lstrip().startswith("<?xml")
    assert main(["plot", str(crowd), "--format", "pdf"]) == 0
    assert (crowd / "distance.pdf").read_bytes()[:4] == b"%PDF"
    sizes = {}
    for dpi in (50, 100):
        assert main(["plot", str(crowd), "--dpi", str(dpi)]) == 0
        png = (crowd / "trajectories.png").read_bytes()
        sizes[dpi] = int.from_bytes(png[16:20], "big")  # IHDR width
    assert sizes[100] == pytest.approx(2 * sizes[50], abs=2)
    capsys.readouterr()
    for argv, fragment in (
        (["--window", "50:60"], "--window"),
        (["--zoom", "0"], "--zoom"),
        (["--dpi", "2"], "--dpi"),
        (["--format", "gif"], "--format"),
    ):
        assert main(["plot", str(crowd), *argv]) == 2
        err = capsys.readouterr().err
        assert len(err.splitlines()) == 1
        assert fragment in err


def test_window_restricts_the_plan_view(crowd):
    result = titled(load_result(crowd))
    ax = plot_swarm_trajectories(result, Figure().subplots(), window=(6.0, None))
    n = int(np.sum(result.t >= 6.0 - 1e-9))
    assert len(ax.lines[0].get_xdata()) == n


@pytest.mark.parametrize(
    ("text", "expected"), [("2", 2.0), ("0.5", 0.5), ("-20:20,-5:5", (-20.0, 20.0, -5.0, 5.0))]
)
def test_parse_zoom(text, expected):
    assert parse_zoom(text) == expected


@pytest.mark.parametrize("text", ["0", "-1", "inf", "a", "1:2", "2:1,0:1", "0:1,0:1,0:1"])
def test_parse_zoom_rejects(text):
    with pytest.raises(ValueError, match=r"^zoom = "):
        parse_zoom(text)
