"""One colour per robot in the PNG plots, the animations and the HTML viewer (formationlab.viz.palette)."""

from pathlib import Path

import numpy as np
import pytest
from matplotlib.colors import to_hex
from matplotlib.figure import Figure

from formationlab.results.io import load_result
from formationlab.viz.animate import plan_frames, render_frames
from formationlab.viz.palette import robot_colors, run_colors
from formationlab.viz.plots import (
    plot_errors,
    plot_events,
    plot_slot_distance,
    plot_swarm_trajectories,
    plot_trajectories,
)
from formationlab.viz.viewer import viewer_payload


def _pixels(frame: np.ndarray, rgb: tuple[float, float, float], tol: int = 12) -> int:
    target = np.round(np.array(rgb) * 255).astype(int)
    return int((np.abs(frame.astype(int) - target).max(axis=2) <= tol).sum())


@pytest.mark.parametrize("fixture", ["lf_run", "swarm_run"])
def test_robot_k_has_one_colour_in_plots_animation_and_viewer(fixture: str, request: pytest.FixtureRequest):
    r = load_result(request.getfixturevalue(fixture))
    colours = run_colors(r)
    lf = fixture == "lf_run"
    assert (colours[0] == (0.0, 0.0, 0.0)) is lf  # a leader is black, a swarm's vehicle 0 is not
    # PNG: each robot's path (its first line) in its colour
    ax = (plot_trajectories if lf else plot_swarm_trajectories)(r, Figure().subplots())
    paths = [ln for ln in ax.lines if ln.get_label() in ("leader", *(f"follower {k}" for k in range(9)))]
    paths = paths if lf else [ln for ln in ax.lines if str(ln.get_label()).startswith("vehicle")]
    hexes = [to_hex(c) for c in colours]
    assert [to_hex(ln.get_color()) for ln in paths] == hexes
    if lf:
        lines = plot_errors(r, Figure().subplots(3, 1))[0].lines
        assert [to_hex(ln.get_color()) for ln in lines] == hexes[1:]
    else:
        lines = [ln for ln in plot_slot_distance(r, Figure().subplots()).lines if ln.get_linestyle() == "-"]
        assert [to_hex(ln.get_color()) for ln in lines] == hexes
        plot_events(r, Figure().subplots())  # its bars take run_colors too (drawn without error)
    # viewer: the same colours as hex
    plan = plan_frames(r.t, max_frames=2)
    assert viewer_payload(r, plan)["colors"] == hexes
    # GIF/MP4 frame: every robot's body is drawn in its colour
    frame = next(iter(render_frames(r, plan, layers=("footprints",))))
    for k, c in enumerate(colours):
        assert _pixels(frame, c) >= 8, f"robot {k}'s colour {to_hex(c)} is not in the frame"


def test_the_viewer_leader_was_blue_before_and_is_black_now(lf_run: Path):
    r = load_result(lf_run)
    colors = viewer_payload(r, plan_frames(r.t, max_frames=2))["colors"]
    assert colors[0] == "#000000"
    assert colors[1] == to_hex("C0")  # follower 1 takes the palette's first colour, as in errors.png


@pytest.mark.parametrize("n", [3, 12, 40])
def test_swarm_palette_is_the_plain_palette(n: int):
    assert robot_colors(n) == robot_colors(n + 1, leader=True)[1:]  # followers as a swarm's vehicles
