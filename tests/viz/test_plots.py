"""The plots of a run (formationlab.viz.plots)."""

import numpy as np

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
