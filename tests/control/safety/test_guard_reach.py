"""Every candidate of the guard is checked against every robot it can reach (docs/theory.md §12.3).

The guard's neighbour list once came from the commands' reach ``rho + |v| dt`` alone, while its back-off
moves ``v_rev dt``: a robot backing off from a wall could hit one that was never checked. The
checks here are independent of the guard's code: their own arc, their own separating-axis test, their own
sampling.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from formationlab.control.safety.guard import Guard, GuardSettings
from formationlab.control.safety.protocol import SafetyContext
from formationlab.core.shapes import Polygon
from formationlab.experiments.runner import run_scenario
from formationlab.results.summary import pair_pass
from formationlab.scenarios import load_scenario

DATA = Path(__file__).with_name("data")
HOLE_FILES = {dt: DATA / f"guard-hole-dt{dt}.toml" for dt in (1, 2)}

# --- an exact swept-footprint test of its own -----------------------------------------------------------


def arc(pose: np.ndarray, cmd: np.ndarray, tau: float) -> np.ndarray:
    """Pose ``(x, y, theta)`` after ``tau`` seconds of the held command ``(v, omega)``: the unicycle's arc."""
    x, y, th = pose
    v, w = cmd
    if abs(w * tau) > 1e-6:
        r = v / w
        th1 = th + w * tau
        return np.array([x + r * (np.sin(th1) - np.sin(th)), y - r * (np.cos(th1) - np.cos(th)), th1])
    mid = th + 0.5 * w * tau  # the chord along the mid heading: exact to O(v tau (w tau)^2)
    return np.array([x + v * tau * np.cos(mid), y + v * tau * np.sin(mid), th + w * tau])


def box(pose: np.ndarray, length: float, width: float) -> np.ndarray:
    """Corners (4, 2) of a rectangle ``length`` along the heading, ``width`` across, centred on the pose."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    local = 0.5 * np.array([[length, width], [-length, width], [-length, -width], [length, -width]])
    return pose[:2] + local @ np.array([[c, s], [-s, c]])


def sat_gap(a: np.ndarray, b: np.ndarray) -> float:
    """The largest gap between two convex polygons along their edge normals (separating axes).

    Positive exactly when they are apart (the separating-axis theorem), and never more than their distance.
    """
    best = -np.inf
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        for e in edges:
            n = np.array([-e[1], e[0]]) / np.hypot(*e)
            pa, pb = a @ n, b @ n
            best = max(best, pb.min() - pa.max(), pa.min() - pb.max())
    return float(best)


def touches(
    poses: np.ndarray,
    cmds: np.ndarray,
    dims: np.ndarray,
    dt: float,
    walls: tuple[np.ndarray, ...] = (),
    site: float | None = None,
    samples: int = 32,
    depth: int = 40,
) -> bool:
    """Whether any two footprints, a footprint and a wall, or a footprint and the site border meet in [0, dt].

    The step is sampled, and each interval whose ends do not prove clearance is halved: every point of a
    footprint moves at most at ``S = |v| + |omega| rho``, so a gap ``g`` (a lower bound of the distance) at
    both ends of an interval of length ``h`` keeps them apart when ``g_0 + g_1 > S h`` (for a pair, the sum
    of their ``S``). A sample with no gap, or an interval still unproven after ``depth`` halvings, is contact.
    """
    rho = 0.5 * np.hypot(dims[:, 0], dims[:, 1])
    speed = np.abs(cmds[:, 0]) + np.abs(cmds[:, 1]) * rho
    n = poses.shape[0]
    # each item: (gap function of time, speed bound)
    checks = []
    for i in range(n):
        for j in range(i + 1, n):
            checks.append(
                (lambda t, i=i, j=j: sat_gap(box(arc(poses[i], cmds[i], t), *dims[i]),
                                             box(arc(poses[j], cmds[j], t), *dims[j])),
                 speed[i] + speed[j])
            )  # fmt: skip
        for wall in walls:
            checks.append(
                (lambda t, i=i, w=wall: sat_gap(box(arc(poses[i], cmds[i], t), *dims[i]), w), speed[i])
            )
        if site is not None:
            checks.append(
                (
                    lambda t, i=i: site - float(np.abs(box(arc(poses[i], cmds[i], t), *dims[i])).max()),
                    speed[i],
                )
            )
    for gap, s in checks:
        times = list(np.linspace(0.0, dt, samples + 1))
        values = [gap(t) for t in times]
        if min(values) <= 0:
            return True
        todo = list(zip(times[:-1], times[1:], values[:-1], values[1:], strict=True))
        for _ in range(depth):
            todo = [(a, b, ga, gb) for a, b, ga, gb in todo if ga + gb <= s * (b - a)]
            if not todo:
                break
            nxt = []
            for a, b, ga, gb in todo:
                m = 0.5 * (a + b)
                gm = gap(m)
                if gm <= 0:
                    return True
                nxt += [(a, m, ga, gm), (m, b, gm, gb)]
            todo = nxt
        if todo:
            return True
    return False


def test_the_swept_test_finds_contact_between_samples_and_none_where_there_is_none():
    dims = np.array([[1.0, 0.4], [1.0, 0.4]])
    poses = np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0]])
    through = np.array([[6.0, 0.0], [0.0, 0.0]])  # 6 m in 1 s: through the other, end pose past it
    for t in (0.0, 1.0):  # both ends alone are clear
        assert sat_gap(box(arc(poses[0], through[0], t), *dims[0]), box(poses[1], *dims[1])) > 0
    assert touches(poses, through, dims, 1.0, samples=1)
    spin = np.array([[0.0, 0.0], [0.0, 3.0]])
    assert touches(np.array([[0.0, 0.0, 0.0], [0.0, 0.45, 0.0]]), spin, dims, 1.0)  # a turn sweeps it
    assert not touches(np.array([[0.0, 0.0, 0.0], [0.0, 1.2, 0.0]]), spin, dims, 1.0)
    wall = box(np.array([0.5 + 0.3 + 0.1, 0.0, 0.0]), 0.2, 4.0)  # 0.3 m ahead
    assert touches(poses[:1], np.array([[0.5, 0.0]]), dims[:1], 1.0, walls=(wall,))
    assert not touches(poses[:1], np.array([[0.2, 0.0]]), dims[:1], 1.0, walls=(wall,))
    assert touches(poses[:1], np.array([[0.5, 0.0]]), dims[:1], 1.0, site=0.8)
    assert not touches(poses[:1], np.array([[-0.2, 0.0]]), dims[:1], 1.0, site=0.8)


# --- near-contact configurations -------------------------------------------------------------------------


def _clear(poses: np.ndarray, dims: np.ndarray, walls: list[np.ndarray], gap: float) -> bool:
    boxes = [box(p, *d) for p, d in zip(poses, dims, strict=True)]
    for k, a in enumerate(boxes):
        if any(sat_gap(a, b) <= gap for b in boxes[:k]) or any(sat_gap(a, w) <= gap for w in walls):
            return False
    return True


@st.composite
def near_contact(draw):
    """Two to four robots of 0.2-6 m side by side and nose to tail, a wall and the site edge beside them."""
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    n = draw(st.integers(2, 4))
    dt = draw(st.floats(0.05, 2.0))
    v_max = draw(st.floats(0.05, 2.0))
    v_rev = v_max * draw(st.sampled_from([0.25, 0.5, 1.0, 2.0, 5.0, 10.0]))
    dims = rng.uniform(0.2, 6.0, (n, 2))
    rho = 0.5 * np.hypot(dims[:, 0], dims[:, 1])
    poses = np.zeros((n, 3))
    poses[0, 2] = rng.uniform(-np.pi, np.pi)
    walls: list[np.ndarray] = []
    k = 1
    for _ in range(200):
        if k == n:
            break
        j = int(rng.integers(k))
        behind = rng.random() < 0.5  # where a back-off goes
        phi = poses[j, 2] + (np.pi + rng.normal(0.0, 0.3) if behind else rng.uniform(-np.pi, np.pi))
        dist = rho[j] + rho[k] + rng.uniform(-0.6 * (rho[j] + rho[k]), v_rev * dt + 0.5)
        q = np.r_[poses[j, :2] + dist * np.array([np.cos(phi), np.sin(phi)]), rng.uniform(-np.pi, np.pi)]
        if rng.random() < 0.5:
            q[2] = poses[j, 2] + rng.normal(0.0, 0.3)  # in file, as behind a leader
        trial = np.vstack([poses[:k], q])
        if _clear(trial, dims[: k + 1], walls, 0.01):
            poses[k] = q
            k += 1
    poses, dims = poses[:k], dims[:k]
    for i in range(k):  # a wall just ahead of some robots
        if rng.random() < 0.5:
            ahead = 0.5 * dims[i, 0] + rng.uniform(0.005, 0.3) + 0.15
            c = poses[i, :2] + ahead * np.array([np.cos(poses[i, 2]), np.sin(poses[i, 2])])
            wall = box(np.r_[c, poses[i, 2] + rng.normal(0.0, 0.2)], 0.3, rng.uniform(2.0, 12.0))
            if _clear(poses, dims, [*walls, wall], 0.01):
                walls.append(wall)
    site = None
    if rng.random() < 0.6:  # the site's edge just beyond the outermost corner
        outer = max(float(np.abs(box(p, *d)).max()) for p, d in zip(poses, dims, strict=True))
        site = outer + rng.uniform(0.01, 0.5)
    # commands: at the wall, spinning in place, the freeze's release (backwards at v_rev), or any
    mode = draw(st.sampled_from(["ahead", "spin", "release", "random"]))
    w_max = draw(st.floats(0.1, 2.0))
    v = rng.uniform(0.0, v_max, k)
    w = rng.uniform(-w_max, w_max, k)
    if mode == "ahead":
        v = np.full(k, v_max)
    elif mode == "spin":
        v = np.zeros(k)
        w = rng.choice([-w_max, w_max], k)
    elif mode == "release":
        v = np.where(rng.random(k) < 0.5, -v_rev, v)
    turn = draw(st.booleans())
    return poses, np.column_stack([v, w]), dims, dt, v_rev, tuple(walls), site, turn


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(near_contact())
def test_no_command_the_guard_chooses_makes_contact_at_any_time_of_the_step(case):
    poses, cmds, dims, dt, v_rev, walls, site, turn = case
    obstacles = tuple(Polygon(w) for w in walls)
    guard = Guard(dt, GuardSettings(obstacles=obstacles, site=site, turn_in_place=turn, reverse=v_rev))
    out = guard.filter(0.0, poses, cmds, SafetyContext(dims))
    assert not touches(poses, out.commands, dims, dt, walls, site)


def test_backing_off_checks_the_robot_behind():
    # robot 0 nose to a wall wants to turn: turning would swing it into the wall, the back-off (1 m in the
    # step) would reach robot 1, 0.9 m behind, which the command's reach (rho + 0) never lists
    dims = np.array([[2.0, 0.4], [1.0, 0.6]])
    poses = np.array([[0.0, 0.0, 0.0], [-2.4, 0.0, 0.0]])
    wall = box(np.array([1.21, 0.0, 0.0]), 0.4, 6.0)
    cmds = np.array([[0.0, 0.15], [0.0, 0.0]])
    guard = Guard(2.0, GuardSettings(obstacles=(Polygon(wall),), reverse=0.5))
    backed = np.array([[-0.5, 0.15], [0.0, 0.0]])
    assert touches(poses, backed, dims, 2.0, (wall,))  # what the guard once chose
    out = guard.filter(0.0, poses, cmds, SafetyContext(dims))
    assert not touches(poses, out.commands, dims, 2.0, (wall,))
    assert out.commands[0].tolist() == [0.0, 0.0]  # nothing else is clear: it stops
    # with room behind, the back-off is still taken
    far = poses.copy()
    far[1, 0] = -4.0
    out = guard.filter(0.0, far, cmds, SafetyContext(dims))
    assert out.commands[0].tolist() == [-0.5, 0.15]
    assert not touches(far, out.commands, dims, 2.0, (wall,))


def test_a_back_off_is_checked_against_a_robot_that_keeps_its_command():
    # robot 1 drives toward robot 0 and passes the first check (their commands' discs do not meet); robot 0
    # must not back off into where robot 1 goes
    dims = np.array([[2.0, 0.4], [1.0, 0.6]])
    poses = np.array([[0.0, 0.0, 0.0], [-3.4, 0.0, 0.0]])
    wall = box(np.array([1.21, 0.0, 0.0]), 0.4, 6.0)
    guard = Guard(2.0, GuardSettings(obstacles=(Polygon(wall),), reverse=0.5))
    cmds = np.array([[0.0, 0.15], [0.5, 0.0]])
    assert touches(poses, np.array([[-0.5, 0.15], [0.5, 0.0]]), dims, 2.0, (wall,))
    out = guard.filter(0.0, poses, cmds, SafetyContext(dims))
    assert out.commands[1].tolist() == [0.5, 0.0]  # robot 1 keeps its command
    assert out.changed.tolist() == [True, False]
    assert not touches(poses, out.commands, dims, 2.0, (wall,))


# --- the two scenario files of the back-off hole ---------------------------------------------------------


def _old_guard(monkeypatch: pytest.MonkeyPatch) -> None:
    """The guard as it was: candidates checked only against the robots within the commands' reach."""
    monkeypatch.setattr(Guard, "_wide_neighbours", lambda self, p, cmd, rho, solid, nb: [[] for _ in nb])


def _run(dt: int):
    """The file's run and its summary, claims included."""
    return run_scenario(load_scenario(HOLE_FILES[dt]))


@pytest.mark.parametrize("dt", [1, 2])
def test_the_hole_files_end_without_contact(dt):
    result, summary = _run(dt)
    assert summary["overlaps"] == 0
    assert summary["obstacle_overlaps"] == 0
    assert summary["guard_interventions"] > 0  # the guard did have to act
    assert all(c["passed"] for c in summary["claims"])
    walls = tuple(np.array(ob["vertices"]) for ob in result.meta["obstacles"])
    for k in range(result.commands.shape[0]):
        assert not touches(result.poses[k], result.commands[k], result.footprints, result.dt, walls)


def test_the_old_guard_overlaps_at_the_samples_with_dt_2(monkeypatch):
    _old_guard(monkeypatch)
    result, summary = _run(2)
    assert pair_pass(result.poses, result.footprints)[0] == 3
    assert summary["overlaps"] == 3


def test_with_dt_1_the_old_guard_touches_only_inside_a_step_and_overlaps_counts_it(monkeypatch):
    _old_guard(monkeypatch)
    result, summary = _run(1)
    assert pair_pass(result.poses, result.footprints)[0] == 0  # every sample is clear
    assert summary["overlaps"] == 1  # the step that sweeps through the other vehicle
    assert {c["id"]: c["passed"] for c in summary["claims"]} == {"no-contact": False, "no-wall": True}
