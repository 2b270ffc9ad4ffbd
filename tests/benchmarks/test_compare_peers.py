"""benchmarks/compare_peers.py: its one judge against an independent geometry check, and a tiny run.

The judge counts contact with formationlab's own checks on the motion a tool applies between samples
(``motion_track``). Here every count is compared with a brute-force check written only for this test:
points on one rectangle's edges tested for lying inside the other, along densely sampled poses of the same
motion. The peers' runs are checked to be the motion the judge assumes for them (navground's arc, IR-SIM's
Euler step); they need the ``peers`` extra and are skipped without it.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

import formationlab as fl
from formationlab.core.geometry import wrap_angle
from formationlab.core.models import unicycle_step
from formationlab.sim.simulation import Simulation

ROOT = Path(__file__).resolve().parents[2]
FOOT = np.array([[3.0, 2.0], [3.0, 2.0]])


def _load():
    spec = importlib.util.spec_from_file_location("compare_peers", ROOT / "benchmarks" / "compare_peers.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["compare_peers"] = module
    spec.loader.exec_module(module)
    return module


cp = _load()


def _edge_points(pose: np.ndarray, length: float = 3.0, width: float = 2.0, n: int = 60) -> np.ndarray:
    s = np.linspace(-0.5, 0.5, n)
    local = np.concatenate(
        [
            np.stack([s * length, np.full(n, -width / 2)], 1),
            np.stack([s * length, np.full(n, width / 2)], 1),
            np.stack([np.full(n, -length / 2), s * width], 1),
            np.stack([np.full(n, length / 2), s * width], 1),
        ]
    )
    c, si = np.cos(pose[2]), np.sin(pose[2])
    return pose[:2] + local @ np.array([[c, si], [-si, c]])


def _inside(points: np.ndarray, pose: np.ndarray, length: float = 3.0, width: float = 2.0) -> bool:
    d = points - pose[:2]
    c, s = np.cos(pose[2]), np.sin(pose[2])
    x, y = d @ np.array([c, s]), d @ np.array([-s, c])
    return bool(((np.abs(x) <= length / 2) & (np.abs(y) <= width / 2)).any())


def brute_touch(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two 3 m x 2 m rectangles at poses ``a`` and ``b`` meet (edge points inside the other)."""
    return _inside(_edge_points(a), b) or _inside(_edge_points(b), a)


def brute_motion(start: np.ndarray, cmd: np.ndarray, h: float, other: np.ndarray, n: int = 200) -> bool:
    """Whether vehicle 0 moving under ``cmd`` for ``h`` from ``start`` ever meets the standing ``other``."""
    return any(brute_touch(unicycle_step(start, cmd, s), other) for s in np.linspace(0.0, h, n))


def _run(poses: np.ndarray, model: str) -> object:
    slots = poses[..., :2].copy()
    return cp.Run("test", poses, slots, model, 0.0)


def test_overlap_at_a_sample_is_counted_and_a_clear_one_is_not():
    t = np.array([0.0, 0.25])
    for dy, expect in ((1.5, True), (2.5, False)):
        poses = np.array([[[0.0, 0.0, 0.0], [2.0, dy, 0.0]]] * 2)
        assert brute_touch(poses[0, 0], poses[0, 1]) is expect
        got = cp.judge(t, _run(poses, "arc"), FOOT)
        assert (got["overlap_samples"] == 2) is expect
        assert got["inside_steps"] == 0


def test_contact_inside_a_step_along_an_arc_is_counted():
    # vehicle 0 drives 8 m in one 2 s step past vehicle 1, clear of it at both samples
    t = np.array([0.0, 2.0])
    for dy, expect in ((1.5, True), (2.3, False)):
        start, other = np.array([-4.0, 0.0, 0.0]), np.array([0.0, dy, 0.0])
        end = unicycle_step(start, np.array([4.0, 0.05]), 2.0)
        poses = np.stack([np.stack([start, other]), np.stack([end, other])])
        assert not brute_touch(start, other)
        assert not brute_touch(end, other)
        assert brute_motion(start, np.array([4.0, 0.05]), 2.0, other) is expect
        got = cp.judge(t, _run(poses, "arc"), FOOT)
        assert got["overlap_samples"] == 0
        assert (got["inside_steps"] == 1) is expect


def test_euler_step_turns_in_place_after_the_move_and_the_turn_is_checked():
    # vehicle 0 turns a quarter in one step next to vehicle 1: its corner sweeps up to 1.80 m from its centre
    t = np.array([0.0, 0.25])
    for dy, expect in ((2.6, True), (2.9, False)):
        start, other = np.array([0.0, 0.0, 0.0]), np.array([0.0, dy, 0.0])
        end = np.array([0.0, 0.0, np.pi / 2])
        poses = np.stack([np.stack([start, other]), np.stack([end, other])])
        assert not brute_touch(start, other)
        assert not brute_touch(end, other)
        assert brute_motion(start, np.array([0.0, 2 * np.pi]), 0.25, other) is expect
        got = cp.judge(t, _run(poses, "euler"), FOOT)
        assert (got["inside_steps"] == 1) is expect


def test_euler_track_moves_first_at_the_start_heading_then_turns():
    t = np.array([0.0, 0.25, 0.5])
    p1 = np.array([0.5 * np.cos(0.3), 0.5 * np.sin(0.3), 0.4])  # IR-SIM's update: move at 0.3, then turn
    p2 = p1 + np.array([0.4 * np.cos(0.4), 0.4 * np.sin(0.4), 0.05])
    p = np.array([[0.0, 0.0, 0.3], p1, p2])[:, None]
    times, track, cmds = cp.motion_track(t, p, "euler")
    assert np.allclose(times[0::2], t)
    assert np.allclose(track[0::2], p)
    for j in range(cmds.shape[0]):
        end = unicycle_step(track[j], cmds[j], times[j + 1] - times[j])
        assert np.abs(end[..., :2] - track[j + 1, ..., :2]).max() < 1e-12
        assert np.abs(wrap_angle(end[..., 2] - track[j + 1, ..., 2])).max() < 1e-12
    assert track[1, 0, 2] == pytest.approx(0.3)  # the move keeps the start heading


def test_time_to_form_and_final_distances():
    t = np.arange(5) * 0.25
    poses = np.zeros((5, 2, 3))
    poses[:, 1, 0] = 100.0
    poses[:, 0, 0] = [4.0, 2.0, 0.4, 0.2, 0.6]
    poses[:, 1, 0] += [0.1, 0.1, 0.1, 0.1, 0.1]
    run = cp.Run("test", poses, np.array([[[0.0, 0.0], [100.0, 0.0]]] * 5), "arc", 0.0)
    got = cp.judge(t, run, FOOT)
    assert got["time_0.5"] == 0.5
    assert got["time_3.0"] == 0.25
    assert got["final_max"] == pytest.approx(0.6)
    assert got["final_mean"] == pytest.approx(0.35)
    assert got["within_0.5_at_end"] == 1


def test_formationlab_track_is_its_own_recorded_motion():
    task, own = cp.run_formationlab("static", 7, cp.SEED0, quick=True)
    assert own.poses.shape == (task.t.size, 7, 3)
    result = Simulation(
        fl.load_scenario(cp.FILES[7], overrides=cp.overrides("static", 7, True)), cp.SEED0
    ).run()
    u = cp.arc_commands(np.asarray(result.poses), np.diff(result.t))
    assert np.abs(u - result.commands).max() < 1e-9
    assert np.array_equal(own.poses, result.poses)


def _step_residual(task, run) -> float:
    times, track, cmds = cp.motion_track(task.t, run.poses, run.model)
    worst = 0.0
    for j in range(0, cmds.shape[0], 2):  # the moving sub-steps (the others: the hold or the turn)
        end = unicycle_step(track[j], cmds[j], times[j + 1] - times[j])
        worst = max(worst, float(np.abs(end[..., :2] - track[j + 1, ..., :2]).max()))
    return worst


@pytest.mark.parametrize(("tool", "module"), [("navground", "navground.sim"), ("IR-SIM", "irsim")])
def test_peer_runs_and_its_motion_is_the_judged_one(tool, module):
    pytest.importorskip(module, reason=f"{tool} is in the peers extra (pip install -e '.[peers]')")
    task, _ = cp.run_formationlab("moving", 7, cp.SEED0, quick=True)
    run = (cp.run_navground if tool == "navground" else cp.run_irsim)(task)
    assert run.poses.shape == (task.t.size, 7, 3)
    assert np.allclose(run.poses[0], task.start, atol=1e-4)  # navground keeps float32
    # the peer moves (towards its slots), so a frozen run cannot pass
    start_gap = np.hypot(*(task.start[:, :2] - task.targets[0]).T)
    end_gap = np.hypot(*(run.poses[-1, :, :2] - task.targets[-1]).T)
    assert end_gap.mean() < start_gap.mean() - 5.0
    # the recorded samples are the judged motion: navground's arcs to float32, IR-SIM's Euler steps exactly
    raw = cp.motion_track(task.t, run.poses, run.model)[1]
    assert np.abs(raw[1::2][..., :2] - run.poses[1:, :, :2]).max() < (1e-4 if run.model == "arc" else 1e-12)
    assert _step_residual(task, run) < 1e-9


def test_quick_run_gives_a_row_per_tool_and_a_skip_reason_for_a_missing_peer(monkeypatch, capsys):
    real = importlib.import_module

    def no_irsim(name, *args):
        if name == "irsim":
            raise ImportError("No module named 'irsim'")
        return real(name, *args)

    monkeypatch.setattr(cp.importlib, "import_module", no_irsim)
    rows = cp.main(["--sizes", "7", "--tasks", "static", "--seeds", "1", "--quick"])
    tools = {r["tool"]: r for r in rows}
    assert set(tools) == {"formationlab", "navground", "IR-SIM"}
    assert "peers" in tools["IR-SIM"]["skipped"]
    assert tools["formationlab"]["overlap_samples"] == 0
    assert tools["formationlab"]["us_per_robot_step"] > 0
    if importlib.util.find_spec("navground") is None:
        assert "skipped" in tools["navground"]
    else:
        assert tools["navground"]["final_max"] > 0
    assert "| static | 7 | IR-SIM | skipped: not installed" in capsys.readouterr().out
