"""The section-4 swarm controller (theory §8, §9.3): blocking, release, assignment, overlap, runs, CLI."""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from formationlab.cli import main
from formationlab.control.protocol import Event, StepRecord
from formationlab.control.safety.freeze import SafetyParams, blocking_pairs, deadlocked
from formationlab.control.swarm.controller import SwarmController, SwarmParams
from formationlab.core.assignment import assign
from formationlab.core.geometry import rectangles_overlap, wrap_angle
from formationlab.core.models import unicycle_step
from formationlab.results.summary import SUMMARY_KEYS
from formationlab.results.trajectory import Trajectory
from formationlab.scenarios import load_scenario
from formationlab.sim.build import swarm_initial_poses
from formationlab.sim.simulation import Simulation

SAFETY = SafetyParams()  # L_v = 3 m: radius 7.5 m + 0.05 f, cone pi/3, relative bearing
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
FIGURES = [f"fig5.{fig}{region}" for fig in (8, 9) for region in "abcd"]
SEEDS = (2, 3)
NPZ_KEYS = {"t", "poses", "commands", "slots", "frozen", "released", "assignment"}
ERROR_PREFIX = "formationlab: error:"


def _pose(x: float, y: float, theta: float) -> list[float]:
    return [x, y, theta]


def _block(poses: list[list[float]], f: list[float] | None = None, **kw: Any) -> np.ndarray:
    f = [0.0] * len(poses) if f is None else f
    return blocking_pairs(np.array(poses), np.array(f), SafetyParams(**kw))


def _check_commands(result: Trajectory, params: SwarmParams) -> None:
    """|omega| <= gamma_max; 0 <= v <= v_max outside releases, v = -v_rev during them."""
    v, omega = result.commands[..., 0], result.commands[..., 1]
    rel = result["released"]
    assert np.abs(omega).max() <= params.gamma_max + 1e-12
    assert np.all(v[~rel] >= 0.0)
    assert np.all(v[~rel] <= params.v_max + 1e-12)
    np.testing.assert_array_equal(v[rel], -params.v_rev)
    assert not np.any((v < 0) & ~rel)
    # A frozen robot does not move: v = 0 (it may turn in place, docs/theory.md §8.6).
    assert np.all(v[result["frozen"]] == 0.0)


# --- blocking check (4.11)-(4.14) -------------------------------------------------------------------


def test_robot_ahead_blocks_robot_behind_does_not():
    B = _block([_pose(0, 0, 0), _pose(5, 0, 0)])
    assert B[0, 1]  # 1 is 5 m ahead of 0, inside the cone
    assert not B[1, 0]  # 0 is behind 1
    assert not B.diagonal().any()


def test_block_only_inside_the_radius():
    # f = 0: radius 2.5 L_v = 7.5 m exactly.
    assert _block([_pose(0, 0, 0), _pose(7.49, 0, 0)])[0, 1]
    assert not _block([_pose(0, 0, 0), _pose(7.51, 0, 0)])[0, 1]


@pytest.mark.parametrize(
    ("angle_deg", "blocked"), [(0, True), (50, True), (-50, True), (70, False), (-70, False)]
)
def test_block_only_inside_the_cone(angle_deg, blocked):
    a = math.radians(angle_deg)
    B = _block([_pose(0, 0, 0), _pose(5 * math.cos(a), 5 * math.sin(a), 0)])
    assert bool(B[0, 1]) is blocked


def test_radius_grows_with_the_slot_distance():
    poses = [_pose(0, 0, 0), _pose(8.4, 0, 0)]
    assert not _block(poses, f=[0.0, 0.0])[0, 1]  # 8.4 > 7.5
    assert _block(poses, f=[20.0, 0.0])[0, 1]  # 8.4 < 7.5 + 0.05 * 20 = 8.5
    assert not _block(poses, f=[16.0, 0.0])[0, 1]  # 8.4 > 7.5 + 0.8


def test_relative_and_absolute_bearing_differ_for_a_robot_heading_up():
    up = [_pose(0, 0, math.pi / 2), _pose(0, 5, 0)]  # the other robot straight ahead of it
    assert _block(up, bearing="relative")[0, 1]
    assert not _block(up, bearing="absolute")[0, 1]  # absolute bearing pi/2: outside the cone
    side = [_pose(0, 0, math.pi / 2), _pose(5, 0, 0)]  # the other robot on its right side
    assert not _block(side, bearing="relative")[0, 1]
    assert _block(side, bearing="absolute")[0, 1]  # absolute bearing 0: "ahead" as printed


def test_three_in_a_row():
    B = _block([_pose(0, 0, 0), _pose(4, 0, 0), _pose(8, 0, 0)])
    expected = np.zeros((3, 3), dtype=bool)
    expected[0, 1] = expected[1, 2] = True  # 0 -> 2 is 8 m: beyond 7.5 m
    np.testing.assert_array_equal(B, expected)


# --- dead-lock groups (4.16) ------------------------------------------------------------------------


def test_deadlocked_finds_mutual_pairs_and_cycles():
    cycle = np.zeros((4, 4), dtype=bool)
    cycle[0, 1] = cycle[1, 2] = cycle[2, 0] = True
    assert deadlocked(cycle, cycles=True) == [[0, 1, 2]]
    assert deadlocked(cycle, cycles=False) == []
    pair = np.zeros((4, 4), dtype=bool)
    pair[1, 3] = pair[3, 1] = pair[0, 1] = True
    assert deadlocked(pair, cycles=False) == [[1, 3]]
    assert deadlocked(pair, cycles=True) == [[1, 3]]
    chain = np.zeros((3, 3), dtype=bool)
    chain[0, 1] = chain[1, 2] = True  # no cycle
    assert deadlocked(chain, cycles=True) == []


# The controller stepped by hand: the `swarm_controller` fixture (tests/conftest.py) gives a controller
# on still slots (slot r for robot r) whose freeze filter's last outcome, with the blocking matrix, is
# kept; the filter's release list is `recorder.inner.release`.


def _controller(
    make: Callable[..., Any], poses: np.ndarray, slots: list[list[float]], *, seed: int = 0, **kw: Any
) -> tuple[SwarmController, Any, SwarmParams]:
    prm = SwarmParams(**kw)
    ctrl, recorder = make(prm, slots, seed=seed)
    ctrl.reset(poses)
    return ctrl, recorder, prm


def _releases(record: StepRecord) -> list[tuple[int, int]]:
    """``(robot, blocker)`` of the releases that start at this step."""
    return [(e.robots[0], e.data["blocker"]) for e in record.events if e.kind == "release"]


def _kinds(record: StepRecord, kind: str) -> list[Event]:
    return [e for e in record.events if e.kind == kind]


def test_mutual_pair_release_one_reverses_until_its_entry_leaves_the_list(swarm_controller):
    # Head-on, each slot beyond the other robot.
    poses = np.array([_pose(-3, 0, 0), _pose(3, 0.5, math.pi)])
    ctrl, recorder, prm = _controller(swarm_controller, poses, [[25, 0], [-25, 0]], rotate_when_frozen=False)
    cmd, rec = ctrl.step(0.0, poses)
    block = recorder.last.block
    assert block[0, 1]
    assert block[1, 0]
    assert deadlocked(block, cycles=prm.cycles) == [[0, 1]]
    assert [e.robots for e in _kinds(rec, "deadlock")] == [(0, 1)]
    assert _releases(rec) == [(0, 1)]
    assert rec.released.tolist() == [True, False]
    assert rec.frozen.tolist() == [False, True]
    assert cmd[0, 0] == -prm.v_rev  # the first-listed robot reverses
    assert cmd[0, 1] == -prm.gamma_max  # the blocker is to its left: nose turns right, away
    assert cmd[1].tolist() == [0.0, 0.0]  # the other one stays frozen
    ended = None
    for k in range(1, 200):
        before = poses.copy()
        poses = unicycle_step(poses, cmd, prm.dt)
        if rec.frozen[1]:
            np.testing.assert_array_equal(poses[1], before[1])
        cmd, rec = ctrl.step(k * prm.dt, poses)
        if not recorder.last.block[0, 1]:
            ended = k
            break
        assert rec.released[0]  # the release goes on while (0, 1) is listed
        assert cmd[0, 0] == -prm.v_rev
        assert recorder.inner.release == {0: 1}
    assert ended is not None
    assert ended > 1
    assert not rec.released[0]
    assert 0 not in recorder.inner.release
    assert [e.robots for e in _kinds(rec, "release_end")] == [(0,)]
    assert cmd[0, 0] >= 0.0


def test_min_release_steps_keeps_the_release_going(swarm_controller):
    poses = np.array([_pose(-3, 0, 0), _pose(3, 0.5, math.pi)])
    ctrl, recorder, prm = _controller(
        swarm_controller, poses, [[25, 0], [-25, 0]], rotate_when_frozen=False, min_release_steps=40
    )
    released = []
    for k in range(40):
        cmd, rec = ctrl.step(k * prm.dt, poses)
        released.append(bool(rec.released[0]))
        poses = unicycle_step(poses, cmd, prm.dt)
    assert all(released)  # the plain release ends after about 20 steps (test above)
    assert not recorder.last.block[0, 1]


def _block_reference(poses: np.ndarray, f: np.ndarray, prm: SafetyParams) -> np.ndarray:
    """(4.11)-(4.14) pair by pair with the math module, as the chapter states it."""
    m = len(poses)
    out = np.zeros((m, m), dtype=bool)
    for i, j in itertools.permutations(range(m), 2):
        dx, dy = poses[j, 0] - poses[i, 0], poses[j, 1] - poses[i, 1]
        bearing = math.atan2(dy, dx) - (poses[i, 2] if prm.bearing == "relative" else 0.0)
        bearing = math.atan2(math.sin(bearing), math.cos(bearing))
        near = math.hypot(dx, dy) < prm.s_safe * prm.vehicle_length + prm.k_f * f[i]
        out[i, j] = near and abs(bearing) < prm.cone
    return out


@pytest.mark.parametrize("m", [1, 2, 9, 64, 65, 300])  # both sides of the switch to the k-d tree at 64
@pytest.mark.parametrize("bearing", ["relative", "absolute"])
def test_blocking_pairs_match_a_pair_by_pair_reference(m: int, bearing: str) -> None:
    rng = np.random.default_rng(m)
    side = 4.0 * math.sqrt(m) + 5.0  # about one neighbour within the radius per robot
    poses = np.column_stack([rng.uniform(0, side, (m, 2)), rng.uniform(-math.pi, math.pi, m)])
    f = rng.uniform(0, 60, m)
    prm = SafetyParams(bearing=bearing)  # type: ignore[arg-type]
    got = blocking_pairs(poses, f, prm)
    np.testing.assert_array_equal(got, _block_reference(poses, f, prm))
    assert m < 9 or got.any()  # the layout is dense enough to block someone


def _triangle() -> np.ndarray:
    """Three robots on a triangle of side 6 m, each facing the next one, turned 15 deg from the third."""
    corners = 6 / math.sqrt(3) * np.array([[math.cos(a), math.sin(a)] for a in np.radians([90, 210, 330])])
    poses = []
    for i in range(3):
        d = corners[(i + 1) % 3] - corners[i]
        poses.append([*corners[i], math.atan2(d[1], d[0]) - math.radians(15)])
    return np.array(poses)


def test_three_cycle_is_blocked_as_a_cycle(swarm_controller):
    poses = _triangle()
    slots = [[0, -40], [40, 0], [-40, 40]]
    B = blocking_pairs(poses, np.full(3, 40.0), SAFETY)
    expected = np.zeros((3, 3), dtype=bool)
    expected[0, 1] = expected[1, 2] = expected[2, 0] = True
    np.testing.assert_array_equal(B, expected)  # a pure 3-cycle, no mutual pair
    # The chapter's rule finds no dead-lock: all three stay frozen.
    ctrl, recorder, prm = _controller(swarm_controller, poses, slots)
    cmd, rec = ctrl.step(0.0, poses)
    np.testing.assert_array_equal(recorder.last.block.toarray(), expected)
    assert deadlocked(recorder.last.block, cycles=prm.cycles) == []
    assert _kinds(rec, "deadlock") == []
    assert _releases(rec) == []
    assert not rec.released.any()
    assert rec.frozen.all()
    np.testing.assert_array_equal(cmd[:, 0], 0.0)


def test_three_cycle_is_released_with_the_cycle_extension(swarm_controller):
    poses = _triangle()
    ctrl, recorder, prm = _controller(swarm_controller, poses, [[0, -40], [40, 0], [-40, 40]], cycles=True)
    cmd, rec = ctrl.step(0.0, poses)
    assert deadlocked(recorder.last.block, cycles=prm.cycles) == [[0, 1, 2]]
    assert [e.robots for e in _kinds(rec, "deadlock")] == [(0, 1)]  # the first-listed robot, its blocker
    assert _releases(rec) == [(0, 1)]
    assert rec.released.tolist() == [True, False, False]
    assert cmd[0, 0] == -prm.v_rev
    np.testing.assert_array_equal(cmd[1:, 0], 0.0)
    assert recorder.inner.release == {0: 1}


@pytest.mark.parametrize("k", [1, 4, 7])
def test_starvation_release_fires_after_k_frozen_steps(swarm_controller, k):
    # Robot 1 sits on its (still) slot right in front of robot 0; robot 0's slot is beyond it. One-sided.
    poses = np.array([_pose(0, 0, 0), _pose(5, 0, 0)])
    ctrl, recorder, prm = _controller(swarm_controller, poses, [[30, 0], [5, 0]], seed=1, starvation_steps=k)
    for step in range(k + 1):
        cmd, rec = ctrl.step(step * prm.dt, poses)
        assert recorder.last.block[0, 1]
        assert not recorder.last.block[1, 0]
        if step < k:
            assert _releases(rec) == [], step
            assert rec.frozen[0]
            assert not rec.released[0]
            assert cmd[0, 0] == 0.0
        else:
            assert _releases(rec) == [(0, 1)]
            assert [e.robots for e in _kinds(rec, "starvation")] == [(0, 1)]
            assert rec.released[0]
            assert cmd[0, 0] == -prm.v_rev
        assert not rec.frozen[1]
        assert not rec.released[1]
        poses = unicycle_step(poses, cmd, prm.dt)


def test_one_sided_block_without_starvation_is_never_released(swarm_controller):
    poses = np.array([_pose(0, 0, 0), _pose(5, 0, 0)])
    ctrl, _, prm = _controller(swarm_controller, poses, [[30, 0], [5, 0]], seed=1, cycles=True)
    for step in range(20):
        cmd, rec = ctrl.step(step * prm.dt, poses)
        assert rec.frozen[0]
        assert not rec.released[0]
        poses = unicycle_step(poses, cmd, prm.dt)


# --- assignment (4.2)-(4.3), theory §8.2 ---------------------------------------------------------------

SLOTS_82 = [[0.0, 0.0], [10.0, 0.0]]
ROBOTS_82 = [[-1.0, 1.0], [-3.0, 0.0]]


def test_nearest_reproduces_the_counterexample_of_spec_8_2():
    a = assign(ROBOTS_82, SLOTS_82, "nearest")
    assert a.slot.tolist() == [0, 0]
    assert a.duplicates == [(0, [0, 1])]
    assert a.total == pytest.approx(math.sqrt(2) + 3)


def test_hungarian_on_the_counterexample():
    a = assign(ROBOTS_82, SLOTS_82, "hungarian")
    assert a.slot.tolist() == [1, 0]  # R1 -> F2, R2 -> F1
    assert a.duplicates == []
    assert a.total == pytest.approx(14.045, abs=5e-4)
    assert a.total < math.sqrt(2) + 13  # the other bijection, 14.414


def test_unknown_rule_and_size_mismatch_raise():
    with pytest.raises(ValueError, match="best"):
        assign(ROBOTS_82, SLOTS_82, "best")
    with pytest.raises(ValueError, match="one slot per robot"):
        assign(ROBOTS_82, SLOTS_82[:1], "hungarian")


def _brute(robots: np.ndarray, slots: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance matrix (m, m) and the costs (m!, m) of every bijection."""
    d = np.hypot(*(robots[:, None, :] - slots[None, :, :]).transpose(2, 0, 1))
    perms = np.array(list(itertools.permutations(range(len(robots)))))
    return d, d[np.arange(len(robots)), perms]


coords = st.floats(-50, 50, allow_nan=False, allow_infinity=False)
grid = st.integers(-3, 3).map(float)  # many ties


@st.composite
def _problem(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray]:
    m = draw(st.integers(1, 6))
    c = draw(st.sampled_from([coords, grid]))
    pts = draw(st.lists(st.tuples(c, c), min_size=2 * m, max_size=2 * m))
    arr = np.array(pts, dtype=float)
    return arr[:m], arr[m:]


@settings(max_examples=150)
@given(_problem())
def test_hungarian_and_bottleneck_against_brute_force(problem):
    robots, slots = problem
    m = len(robots)
    d, costs = _brute(robots, slots)
    best_sum, best_max = costs.sum(1).min(), costs.max(1).min()
    h = assign(robots, slots, "hungarian")
    assert sorted(h.slot.tolist()) == list(range(m))
    assert h.duplicates == []
    assert h.total == pytest.approx(best_sum, rel=1e-9, abs=1e-9)
    b = assign(robots, slots, "bottleneck")
    assert sorted(b.slot.tolist()) == list(range(m))
    assert b.duplicates == []
    assert b.bottleneck == pytest.approx(best_max, rel=1e-9, abs=1e-9)
    # Among the bottleneck-optimal assignments, the least total distance (the module's promise).
    tied = costs[costs.max(1) <= best_max * (1 + 1e-12) + 1e-12]
    assert b.total == pytest.approx(tied.sum(1).min(), rel=1e-9, abs=1e-9)
    n = assign(robots, slots, "nearest")
    np.testing.assert_allclose(n.distance, d.min(axis=1))
    assert n.distance.sum() <= best_sum + 1e-9  # each robot's own nearest slot: never more


# --- rectangle overlap against sampling -------------------------------------------------------------

L_V, W_V = 3.0, 2.0
MARGIN = 0.05  # sampling grid spacing <= MARGIN, so a point within MARGIN of any overlap is sampled


def _depth(points: np.ndarray, pose: np.ndarray, length: float, width: float) -> np.ndarray:
    """How far inside the rectangle each point is (negative outside)."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    d = points - pose[:2]
    u = d @ np.array([c, s])
    v = d @ np.array([-s, c])
    return np.minimum(0.5 * length - np.abs(u), 0.5 * width - np.abs(v))


def _samples(pose: np.ndarray, length: float, width: float) -> np.ndarray:
    """A grid over the rectangle grown by MARGIN, spacing <= MARGIN."""
    hu, hv = 0.5 * length + MARGIN, 0.5 * width + MARGIN
    u = np.linspace(-hu, hu, math.ceil(2 * hu / MARGIN) + 1)
    v = np.linspace(-hv, hv, math.ceil(2 * hv / MARGIN) + 1)
    uu, vv = (g.ravel() for g in np.meshgrid(u, v))
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return np.column_stack([pose[0] + uu * c - vv * s, pose[1] + uu * s + vv * c])


poses_st = st.tuples(st.floats(-4, 4), st.floats(-4, 4), st.floats(-math.pi, math.pi)).map(np.array)


@settings(max_examples=300)
@given(poses_st, poses_st, st.sampled_from([(L_V, W_V), (1.0, 1.0), (4.0, 0.5)]))
def test_rectangles_overlap_against_sampling(a, b, size):
    length, width = size
    got = bool(rectangles_overlap(a, b, length, width))
    assert got == bool(rectangles_overlap(b, a, length, width))  # symmetric
    pts = _samples(a, length, width)
    da, db = _depth(pts, a, length, width), _depth(pts, b, length, width)
    if np.any((da > 1e-3) & (db > 1e-3)):
        assert got  # a sampled point lies strictly inside both
    if got:
        # An interior point of both has a MARGIN-disc inside both grown rectangles; the grid hits it.
        assert np.any((da > -MARGIN) & (db > -MARGIN))
    if np.hypot(*(a[:2] - b[:2])) > math.hypot(length, width):
        assert not got  # farther apart than the sum of the half-diagonals


def test_rectangles_overlap_hand_cases():
    o = np.array([0.0, 0.0, 0.0])
    assert rectangles_overlap(o, [2.99, 0.0, 0.0], L_V, W_V)
    assert not rectangles_overlap(o, [3.0, 0.0, 0.0], L_V, W_V)  # touching edges do not count
    assert not rectangles_overlap(o, [0.0, 2.0, 0.0], L_V, W_V)
    assert rectangles_overlap(o, [0.0, 1.99, 0.0], L_V, W_V)
    assert rectangles_overlap(o, [2.49, 0.0, math.pi / 2], L_V, W_V)  # crosswise, 1.5 + 1.0 = 2.5
    # Only the second rectangle's axes separate these two (a's own axes both show overlap).
    b = np.array([2.9, 1.9, math.pi / 4])
    assert not rectangles_overlap(o, b, L_V, W_V)
    pts = _samples(o, L_V, W_V)
    assert not np.any((_depth(pts, o, L_V, W_V) > 0) & (_depth(pts, b, L_V, W_V) > 0))
    # Broadcasting over a batch.
    got = rectangles_overlap(np.zeros((4, 3)), [[1, 0, 0], [5, 0, 0], [0, 1.5, 1], [0, -9, 0]], L_V, W_V)
    assert got.tolist() == [True, False, True, False]


# --- commands within the bounds ---------------------------------------------------------------------


def test_commands_stay_in_bounds_on_a_short_run():
    sc = load_scenario("fig5.8a", overrides={"t_final": 30.0})
    released = []
    for seed in (1, 2, 3):
        result = Simulation(sc, seed).run()
        released.append(result["released"].any())
        _check_commands(result, sc.params)
        # C5.3-2: heading change per step at most gamma_max dt outside releases.
        dth = np.abs(wrap_angle(np.diff(result.poses[..., 2], axis=0)))
        assert dth[~result["released"]].max() <= sc.params.gamma_max * sc.dt + 1e-9, seed
    assert any(released)  # some seed has a release within 30 s: the reverse branch is checked


def test_headon_deadlock_is_released_by_reversing(scenario_run):
    sc = load_scenario("deadlock-headon")
    result, summary = scenario_run("deadlock-headon", None)
    assert summary["deadlocks"] >= 1
    assert summary["releases"] >= 1
    assert summary["establishment_time"] is not None
    assert summary["overlaps"] == 0
    assert all(c["passed"] for c in summary["claims"]), summary["claims"]
    assert result["released"].any()
    _check_commands(result, sc.params)
    types = [e["type"] for e in result.events]
    assert "deadlock" in types
    assert "release" in types
    assert "release_end" in types
    release = next(e for e in result.events if e["type"] == "release")
    k = round(release["t"] / result.dt)
    assert result.commands[k, release["robots"][0], 0] < 0  # reverses from the step it is released


def test_headon_needs_no_extension():
    """The chapter's own release (4.16) frees the head-on pair: the file sets no extension."""
    sc = load_scenario("deadlock-headon")
    assert sc.params.min_release_steps == 0
    assert sc.params.starvation_steps == 0
    assert not sc.params.cycles
    assert sc.assignment == "given"


def test_headon_claims_pass_for_other_seeds(scenario_run):
    for seed in (2, 3, 5, 6):
        summary = scenario_run("deadlock-headon", seed)[1]
        assert summary["deadlocks"] >= 1, seed
        assert all(c["passed"] for c in summary["claims"]), seed


# --- the section 5.3 scenarios (theory §9.3) -----------------------------------------------------------


#: Known counterexamples of the chapter's collision rule on these seeds: two vehicles converge at about
#: 40 degrees, side by side, each outside the other's +-60 degree cone, so neither freezes and their
#: rectangles overlap for about 2 s (about 4 in 120 runs of fig5.9b/c). The safe-swarm issue adds the
#: guard that removes them; strict, so that the fix shows up here.
KNOWN_OVERLAPS: set[tuple[str, int]] = set()  # fig5.9c seed 3 no longer: the close-range block stops it


def _figure_cases():
    for name in FIGURES:
        for seed in SEEDS:
            marks = ()
            if (name, seed) in KNOWN_OVERLAPS:
                marks = pytest.mark.xfail(strict=True, reason="side-by-side convergence outside the cone")
            yield pytest.param(name, seed, marks=marks, id=f"{name}-{seed}")


@pytest.mark.slow
@pytest.mark.parametrize(("name", "seed"), list(_figure_cases()))
def test_fig58_fig59_reach_without_overlaps(scenario_run, name, seed):
    sc = load_scenario(name)
    result, summary = scenario_run(name, seed)
    failed = [c for c in summary["claims"] if not c["passed"]]
    assert not failed, failed
    assert {c["id"] for c in summary["claims"]} >= {"C5.3-1", "C5.3-2", "C5.3-3", "C5.3-4"}
    assert summary["establishment_time"] is not None
    assert summary["lower_bound_time"] > 0
    if not any(e["type"] == "swap" for e in result.events):  # the bound assumes the first assignment
        assert summary["establishment_time"] >= summary["lower_bound_time"]
    assert summary["overlaps"] == 0
    assert summary["mean_error_last_30s"] < 0.2
    assert summary["duplicate_slots"] == 0
    assert summary["min_separation"] > 2.0
    assert sorted(result["assignment"].tolist()) == list(range(7))
    _check_commands(result, sc.params)


@pytest.mark.slow
@pytest.mark.parametrize("seed", SEEDS)
def test_nearest_assignment_fails_to_reach(scenario_run, seed):
    result, summary = scenario_run("fig5.8a", seed, (("swarm.assignment", "nearest"),))
    assert summary["duplicate_slots"] >= 1
    assert any(e["type"] == "duplicate_slot" for e in result.events)
    assert len(set(result["assignment"].tolist())) < 7
    assert summary["establishment_time"] is None
    reach = next(c for c in summary["claims"] if c["id"] == "C5.3-1")
    assert not reach["passed"]


BEARING_RUNS = [
    ("fig5.8b", 2),
    ("fig5.8c", 2),
    ("fig5.8d", 2),
    ("fig5.9b", 2),
    ("fig5.9c", 2),
    ("fig5.9d", 2),
]


@pytest.mark.slow
def test_absolute_bearing_lets_vehicles_overlap(unguarded_run):
    # the chapter's rules alone: the hard guard would keep both readings free of overlaps
    rel = [unguarded_run(n, s)[1] for n, s in BEARING_RUNS]
    ab = [unguarded_run(n, s, (("swarm.bearing", "absolute"),))[1] for n, s in BEARING_RUNS]
    assert all(r["overlaps"] == 0 for r in rel)
    # Measured: overlaps in 2 of these 6 runs (fig5.8d, 5.9c; docs/theory.md §8.9: 10/24).
    assert sum(a["overlaps"] > 0 for a in ab) >= 1
    closest_abs = min(a["min_separation"] for a in ab)
    closest_rel = min(r["min_separation"] for r in rel)
    assert closest_abs < closest_rel
    assert closest_abs < W_V  # measured 0.10 m; relative 6.39 m
    for a in ab:
        if a["establishment_time"] is not None:
            assert a["establishment_time"] >= a["lower_bound_time"]


# --- determinism and start poses --------------------------------------------------------------------


def test_same_seed_same_run_different_seed_different_start():
    sc = load_scenario("fig5.8d", overrides={"t_final": 10.0})
    a = Simulation(sc, 5).run()
    b = Simulation(sc, 5).run()
    np.testing.assert_array_equal(a.poses, b.poses)
    np.testing.assert_array_equal(a.commands, b.commands)
    for key in ("slots", "frozen", "released", "assignment"):
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    assert a.events == b.events
    c = Simulation(sc, 6).run()
    assert not np.allclose(a.poses[0], c.poses[0])
    d = Simulation(sc).run()  # the file's seed
    np.testing.assert_array_equal(d.poses, Simulation(sc, sc.seed).run().poses)


@pytest.mark.parametrize("name", ["fig5.8a", "fig5.8b", "fig5.8c", "fig5.8d", "fig5.9d"])
def test_initial_poses_respect_region_separation_and_clearance(name):
    sc = load_scenario(name)
    x0, x1, y0, y1 = sc.region
    slots = sc.formation.at(0.0)
    # the sampler with any stream, and the start of the run with each seed (its own stream)
    starts = [swarm_initial_poses(sc, np.random.default_rng(seed)) for seed in range(6)]
    starts += [Simulation(sc, seed).start for seed in range(6)]
    for p in starts:
        assert p.shape == (7, 3)
        assert np.all((p[:, 0] >= x0) & (p[:, 0] <= x1) & (p[:, 1] >= y0) & (p[:, 1] <= y1))
        assert np.all((p[:, 2] > -math.pi) & (p[:, 2] <= math.pi))
        gaps = np.hypot(*(p[:, None, :2] - p[None, :, :2]).transpose(2, 0, 1))
        assert gaps[np.triu_indices(7, 1)].min() >= sc.min_start_separation == 8.0
        to_slots = np.hypot(*(p[:, None, :2] - slots[None]).transpose(2, 0, 1))
        assert to_slots.min() >= sc.slot_clearance
    if name.endswith("d"):
        assert sc.slot_clearance == 10.0


@pytest.mark.parametrize(
    "overrides",
    [
        {"initial.x": [-50.0, -49.0], "initial.y": [0.0, 1.0]},
        {"initial.x": [-1.0, 1.0], "initial.y": [-1.0, 1.0], "initial.slot_clearance": 10.0},
    ],
)
def test_impossible_start_region_raises(overrides):
    sc = load_scenario("fig5.8a", overrides=overrides)
    with pytest.raises(ValueError, match=r"fig5\.8a.*initial"):
        swarm_initial_poses(sc, np.random.default_rng(0))


# --- CLI --------------------------------------------------------------------------------------------


def _main(capsys: pytest.CaptureFixture[str], *argv: str | Path) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


@pytest.fixture(scope="module")
def swarm_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("swarm") / "fig5.8a"
    assert main(["run", "fig5.8a", "--set", "t_final=20", "--out", str(out)]) == 0
    return out


def test_cli_run_writes_the_swarm_files(swarm_dir: Path):
    names = {p.name for p in swarm_dir.iterdir()}
    assert names == {"result.npz", "summary.json", "events.json", "trajectories.png", "distance.png"}
    for png in ("trajectories.png", "distance.png"):
        assert (swarm_dir / png).read_bytes().startswith(PNG_MAGIC)
    with np.load(swarm_dir / "result.npz", allow_pickle=False) as data:
        arrays = {k: np.array(data[k]) for k in data.files}
    assert set(arrays) >= NPZ_KEYS
    T, N = round(20 / 0.25) + 1, 7
    assert arrays["t"].shape == (T,)
    assert arrays["t"][-1] == pytest.approx(20.0)
    assert arrays["poses"].shape == (T, N, 3)
    assert arrays["commands"].shape == (T - 1, N, 2)
    assert arrays["slots"].shape == (T, N, 2)
    assert arrays["frozen"].shape == (T - 1, N)
    assert arrays["frozen"].dtype == bool
    assert arrays["released"].shape == (T - 1, N)
    assert arrays["released"].dtype == bool
    assert arrays["assignment"].shape == (N,)
    assert sorted(arrays["assignment"].tolist()) == list(range(N))
    # The slots move along +x at 0.40 ... 0.55 m/s.
    dx = np.diff(arrays["slots"][..., 0], axis=0) / 0.25
    assert dx.min() == pytest.approx(0.40)
    assert dx.max() == pytest.approx(0.55)
    np.testing.assert_allclose(np.diff(arrays["slots"][..., 1], axis=0), 0.0)


def test_cli_run_summary_and_events(swarm_dir: Path):
    summary = json.loads((swarm_dir / "summary.json").read_text(encoding="utf-8"))
    assert set(summary) >= set(SUMMARY_KEYS["swarm"])
    assert summary["controller"] == "swarm"
    assert summary["t_final"] == pytest.approx(20.0)
    assert summary["establishment_time"] is None  # 20 s is shorter than the lower bound
    assert summary["lower_bound_time"] is None  # no sample of the 20 s run can be established
    assert summary["lower_bound_straight"] > 20.0
    assert summary["establishment_ratio"] is None
    assert summary["overlaps"] == 0
    assert summary["duplicate_slots"] == 0
    assert summary["path_length_total"] > 0
    assert {c["id"] for c in summary["claims"]} == {"C5.3-1", "C5.3-2", "C5.3-3", "C5.3-4"}
    events = json.loads((swarm_dir / "events.json").read_text(encoding="utf-8"))
    assert isinstance(events, list)
    assert events  # fig5.8a freezes vehicles within 20 s
    for e in events:
        assert {"t", "type", "robots"} <= set(e)
        assert 0.0 <= e["t"] <= 20.0
        assert e["type"] in {"freeze", "unfreeze", "deadlock", "release", "release_end", "duplicate_slot"}
        assert all(isinstance(r, int) and 0 <= r < 7 for r in e["robots"])
    assert summary["freezes"] == sum(e["type"] == "freeze" for e in events)
    assert summary["releases"] == sum(e["type"] == "release" for e in events)


def test_cli_show_and_plot(swarm_dir: Path, capsys: pytest.CaptureFixture[str]):
    code, out, err = _main(capsys, "show", swarm_dir)
    assert code == 0
    assert err == ""
    assert "establishment_time" in out
    assert "lower_bound_time" in out
    assert "C5.3-1" in out
    for png in ("trajectories.png", "distance.png"):
        (swarm_dir / png).unlink()
    code, out, err = _main(capsys, "plot", swarm_dir)
    assert code == 0
    assert err == ""
    for png in ("trajectories.png", "distance.png"):
        assert (swarm_dir / png).read_bytes().startswith(PNG_MAGIC)


@pytest.mark.parametrize(
    ("sets", "field"),
    [
        (["swarm.assignment=best"], "swarm.assignment"),
        (["vehicles.count=0"], "vehicles.count"),
        (["swarm.bearing=up"], "swarm.bearing"),
        (["formation.pattern=star"], "formation.pattern"),
        (["swarm.steering=bicycle", "swarm.gamma_max=2.0"], "gamma_max"),
        (["initial.x=[-50,-49]", "initial.y=[0,1]"], "initial"),
    ],
)
def test_cli_bad_swarm_fields_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str], sets, field):
    argv: list[str | Path] = ["run", "fig5.8a", "--out", tmp_path / "out", "--no-plots"]
    for s in sets:
        argv += ["--set", s]
    code, out, err = _main(capsys, *argv)
    assert code == 2
    assert out == ""
    assert err.startswith(ERROR_PREFIX)
    assert err.count("\n") == 1  # one line, no traceback
    assert field in err
    assert not (tmp_path / "out").exists()


def test_cli_compare_assignments(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    out_dir = tmp_path / "cmp"
    code, _out, _err = _main(
        capsys,
        "compare",
        "fig5.8a",
        "--vary",
        'swarm.assignment="nearest","hungarian"',
        "--seeds",
        "2",
        "--set",
        "t_final=10",
        "--out",
        out_dir,
    )
    assert code == 0
    data = json.loads((out_dir / "compare.json").read_text(encoding="utf-8"))
    rows = {r["variant"]: r for r in data["runs"]}
    assert rows["swarm.assignment=nearest"]["duplicate_slots"] >= 1
    assert rows["swarm.assignment=hungarian"]["duplicate_slots"] == 0
    assert (out_dir / "compare.csv").is_file()


def test_cli_compare_accepts_bare_words(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    code, _, _ = _main(
        capsys,
        "compare",
        "fig5.8a",
        "--vary",
        "swarm.assignment=nearest,hungarian",
        "--seeds",
        "2",
        "--set",
        "t_final=1",
        "--out",
        tmp_path / "cmp",
    )
    assert code == 0


# --- formation change and car-like steering ----------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2])
def test_formation_change_reassigns_and_reestablishes(scenario_run, seed):
    result, summary = scenario_run("formation-change", seed)
    reassign = [e for e in result.events if e["type"] == "reassign"]
    assert [e["t"] for e in reassign] == [70.0]
    assert sorted(reassign[0]["robots"]) == list(range(7))  # still one vehicle per slot
    assert all(c["passed"] for c in summary["claims"])
    late = result.t >= 120.0
    assert result.slot_distance[late].max() < 1.0  # the wedge is held at the end


def test_bicycle_turn_rate_is_car_like():
    prm = SwarmParams(steering="bicycle", gamma_max=0.5)
    np.testing.assert_allclose(prm.turn_rate(np.array([2.0]), np.array([0.3])), 2.0 * np.tan(0.3) / 3.0)
    with pytest.raises(ValueError, match="steering angle"):
        SwarmParams(steering="bicycle", gamma_max=2.0)


@pytest.mark.slow
def test_bicycle_needs_the_extensions(scenario_run):
    """theory §8.5: with the literal fitness a car-like vehicle stalls; with the extensions it reaches.

    Over the built-in 180 s (the chapter's 120 s is too short for about a quarter of the starts).
    """
    longer = ()
    _, extended = scenario_run("fig5.8c-bicycle", 3, longer)
    assert all(c["passed"] for c in extended["claims"])
    literal = {
        "swarm.angle_weight": 1.0,
        "swarm.cycles": False,
        "swarm.starvation_steps": 0,
        "swarm.min_release_steps": 0,
    }
    _, plain = scenario_run("fig5.8c-bicycle", 3, (*literal.items(), *longer))
    assert plain["establishment_time"] is None
