"""The hard guard: no command it lets through makes footprints meet, over the whole swept step."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from formationlab.control.safety.guard import Guard, GuardSettings, start_conflicts
from formationlab.control.safety.protocol import SafetyContext
from formationlab.core.models import unicycle_step
from formationlab.core.shapes import (
    Circle,
    Polygon,
    footprint_corners,
    obstacle_distance,
    polygon_distance,
    rectangle,
    site_clearance,
)

DT = 0.25


def clearance_along(p, cmd, dims, obstacles=(), site=None, fine=64):
    """The smallest distance between footprints (and to obstacles and the border) over the step,
    sampled far more finely than the guard samples it."""
    n = p.shape[0]
    i, j = np.triu_indices(n, k=1)
    solid = (dims[i] > 0).all(axis=1) & (dims[j] > 0).all(axis=1)
    i, j = i[solid], j[solid]
    worst = np.inf
    for f in np.linspace(0.0, 1.0, fine + 1)[1:]:
        c = footprint_corners(unicycle_step(p, cmd, DT * f), dims)
        if i.size:
            worst = min(worst, float(polygon_distance(c[i], c[j]).min()))
        for ob in obstacles:
            worst = min(worst, float(obstacle_distance(c, ob).min()))
        if site is not None:
            worst = min(worst, float(site_clearance(c, site).min()))
    return worst


@st.composite
def crowds(draw):
    """A clear start of 2-12 vehicles of mixed sizes in a small site with obstacles, and any commands."""
    n = draw(st.integers(2, 12))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    site = draw(st.sampled_from([None, 9.0, 14.0]))
    obstacles = []
    if draw(st.booleans()):
        obstacles.append(
            rectangle(*rng.uniform(-4, 4, 2), rng.uniform(0.5, 4), rng.uniform(0.3, 2), rng.uniform(-3, 3))
        )
    if draw(st.booleans()):
        obstacles.append(Circle(*rng.uniform(-5, 5, 2), rng.uniform(0.3, 2)))
    if draw(st.booleans()):
        c = rng.uniform(-5, 5, 2)
        obstacles.append(Polygon(c + np.array([[0, 0], [2, 0], [2, 2], [1, 0.5], [0, 2.0]])))  # not convex
    dims = np.column_stack([rng.uniform(0.4, 3.0, n), rng.uniform(0.2, 2.0, n)])
    poses = []
    for _ in range(400):  # rejection: a clear start (the guard's induction needs it)
        q = np.r_[rng.uniform(-8, 8, 2), rng.uniform(-np.pi, np.pi)]
        k = len(poses)
        if not start_conflicts(np.array([*poses, q]), dims[: k + 1], obstacles, site):
            poses.append(q)
        if len(poses) == n:
            break
    n = len(poses)
    if n < 2:
        poses = [np.array([-7.0, -7.0, 0.0]), np.array([7.0, 7.0, 0.0])]
        n = 2
        obstacles, site = [], None
    p = np.array(poses)
    dims = dims[:n]
    # adversarial commands: full speed at each other, or spinning in place, or random
    mode = draw(st.sampled_from(["random", "at_centroid", "spin", "reverse"]))
    v = rng.uniform(-2.0, 3.0, n)
    w = rng.uniform(-2.0, 2.0, n)
    if mode == "at_centroid":
        c = p[:, :2].mean(axis=0)
        p[:, 2] = np.arctan2(c[1] - p[:, 1], c[0] - p[:, 0])
        keep = []  # the new headings may overlap: keep a clear subset
        for k in range(n):
            if not start_conflicts(p[[*keep, k]], dims[[*keep, k]], obstacles, site):
                keep.append(k)
        p, dims, v, w = p[keep], dims[keep], np.full(len(keep), 3.0), np.zeros(len(keep))
    elif mode == "spin":
        v = np.zeros(n)
        w = rng.choice([-3.0, 3.0], n)
    elif mode == "reverse":
        v = -np.abs(v)
    return p, np.column_stack([v, w]), dims, tuple(obstacles), site


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(crowds(), st.sampled_from([0.0, 1e-3, 0.05]), st.booleans())
def test_no_command_through_the_guard_makes_footprints_meet(crowd, margin, turn):
    p, cmd, dims, obstacles, site = crowd
    guard = Guard(
        DT, GuardSettings(obstacles=obstacles, site=site, margin=margin, turn_in_place=turn, reverse=0.5)
    )
    out = guard.filter(0.0, p, cmd, SafetyContext(dims))
    assert clearance_along(p, out.commands, dims, obstacles, site) > 0.0
    # the guard only slows, turns, backs off or stops; a robot it left alone keeps its command exactly
    kept = ~out.changed
    assert np.array_equal(out.commands[kept], cmd[kept])


def test_several_steps_stay_clear_and_the_check_can_fail():
    rng = np.random.default_rng(7)
    n = 14
    dims = np.column_stack([rng.uniform(0.5, 3.0, n), rng.uniform(0.3, 2.0, n)])
    obstacles = (rectangle(0.0, 0.0, 6.0, 0.5, 0.4), Circle(4.0, -4.0, 1.0))
    poses = []
    while len(poses) < n:
        q = np.r_[rng.uniform(-9, 9, 2), rng.uniform(-np.pi, np.pi)]
        if not start_conflicts(np.array([*poses, q]), dims[: len(poses) + 1], obstacles, 11.0):
            poses.append(q)
    p = np.array(poses)
    guard = Guard(DT, GuardSettings(obstacles=obstacles, site=11.0))
    unguarded = p.copy()
    worst_unguarded = np.inf
    for _ in range(60):
        c = p[:, :2].mean(axis=0)
        aim = np.arctan2(c[1] - p[:, 1], c[0] - p[:, 0]) - p[:, 2]
        cmd = np.column_stack([np.full(n, 2.0), np.clip(np.sin(aim) * 2, -1, 1)])  # all drive to the middle
        out = guard.filter(0.0, p, cmd, SafetyContext(dims))
        assert clearance_along(p, out.commands, dims, obstacles, 11.0, fine=16) > 0.0
        p = unicycle_step(p, out.commands, DT)
        worst_unguarded = min(worst_unguarded, clearance_along(unguarded, cmd, dims, obstacles, 11.0, fine=4))
        unguarded = unicycle_step(unguarded, cmd, DT)
    assert guard.interventions > 0
    assert worst_unguarded <= 0.0  # the same commands without the guard do collide: the check can fail


def test_only_the_end_pose_is_not_enough():
    # a fast vehicle passing through a thin wall within one step: start and end are clear, the sweep is not
    wall = rectangle(0.0, 0.0, 0.2, 10.0)
    p = np.array([[-1.0, 0.0, 0.0]])
    dims = np.array([[0.5, 0.5]])
    cmd = np.array([[8.0, 0.0]])  # 2 m in one step
    end = footprint_corners(unicycle_step(p, cmd, DT), dims)
    assert obstacle_distance(end, wall).min() > 0  # the end pose alone would pass
    out = Guard(DT, GuardSettings(obstacles=(wall,))).filter(0.0, p, cmd, SafetyContext(dims))
    assert out.commands[0, 0] < 8.0
    assert clearance_along(p, out.commands, dims, (wall,)) > 0


def test_rotation_in_place_is_checked():
    # a long vehicle beside a wall may not swing its ends into it
    wall = rectangle(0.0, 1.2, 10.0, 0.2)
    p = np.array([[0.0, 0.0, 0.0]])
    dims = np.array([[3.0, 0.6]])
    cmd = np.array([[0.0, 4.0 * np.pi]])  # half a turn in the step: the end pose covers the start
    assert clearance_along(p, cmd, dims, (wall,)) <= 0  # unguarded, the turn hits the wall
    end = footprint_corners(unicycle_step(p, cmd, DT), dims)
    assert obstacle_distance(end, wall).min() > 0  # though the end pose alone is clear
    out = Guard(DT, GuardSettings(obstacles=(wall,))).filter(0.0, p, cmd, SafetyContext(dims))
    assert clearance_along(p, out.commands, dims, (wall,)) > 0
    assert out.events[0].kind == "guard"


def test_two_robots_cannot_both_take_the_same_gap():
    # head-on into one gap between two walls: exactly one of them goes
    walls = (rectangle(0.0, 2.0, 1.0, 3.0), rectangle(0.0, -2.0, 1.0, 3.0))
    p = np.array([[-0.7, 0.0, 0.0], [0.7, 0.0, np.pi]])
    dims = np.array([[0.8, 0.6], [0.8, 0.6]])
    cmd = np.array([[2.0, 0.0], [2.0, 0.0]])
    assert clearance_along(p, cmd, dims, walls) <= 0  # both going would collide
    out = Guard(DT, GuardSettings(obstacles=walls)).filter(0.0, p, cmd, SafetyContext(dims))
    assert clearance_along(p, out.commands, dims, walls) > 0
    assert out.changed.tolist() == [False, True]  # priority: the lower index keeps its command


def test_the_guard_is_deterministic_and_leaves_clear_robots_alone():
    p = np.array([[0.0, 0.0, 0.0], [30.0, 0.0, 0.0]])
    dims = np.array([[3.0, 2.0], [3.0, 2.0]])
    cmd = np.array([[2.0, 0.3], [1.0, -0.2]])
    g = Guard(DT)
    a = g.filter(0.0, p, cmd, SafetyContext(dims))
    b = g.filter(0.0, p, cmd, SafetyContext(dims))
    assert np.array_equal(a.commands, cmd)
    assert np.array_equal(a.commands, b.commands)
    assert a.events == ()
    assert g.interventions == 0


def test_start_conflicts_are_named():
    dims = np.array([[3.0, 2.0]] * 3)
    p = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [20.0, 0.0, 0.0]])
    found = start_conflicts(p, dims, (Circle(20.0, 1.5, 1.0),), site=20.5)
    assert found == ["vehicles 0 and 1", "vehicle 2 and obstacle 0", "vehicle 2 and the site border"]
    assert start_conflicts(p[[0, 2]], dims[:2]) == []


@pytest.mark.parametrize("bad", [{"margin": -1.0}, {"resolution": 0.0}, {"site": 0.0}, {"reverse": -0.1}])
def test_bad_settings_are_refused(bad):
    with pytest.raises(ValueError, match="must be"):
        GuardSettings(**bad)
