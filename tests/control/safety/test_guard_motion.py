"""The guard under a motion model: delayed, ramped, rounded commands never lead to contact (theory §12.4).

The robots are followed with the independent model of motion_helpers.py (its own integration, every 2
ms, and its own rectangle test); the guard sees only the poses it would measure.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from motion_helpers import STEP, box, first_contact, ramp_path, rounded, sat_gap

from formationlab.control.safety.guard import Guard, GuardSettings
from formationlab.control.safety.motion import Actuators, MotionModel
from formationlab.control.safety.protocol import SafetyContext


def drive_steps(case, model: MotionModel | None, checked: MotionModel):
    """Run the guard (``model``; None: instant) over the case's steps on robots that move as ``checked``.

    Returns the first step whose chosen motion, carried out with its stop one step later until rest,
    touches another robot (None: none did), and the guard.
    """
    poses, dims, nominal, dt, v_rev = case
    n, steps = poses.shape[0], nominal.shape[0]
    guard = Guard(dt, GuardSettings(reverse=v_rev), model)
    guard.reset(n)
    accel = (float(np.asarray(checked.accel)), float(np.asarray(checked.rot_accel)))
    lat, (qv, qw) = checked.latency, checked.quantize
    targets: list[list[tuple[float, float, float]]] = [[] for _ in range(n)]
    now, state = poses.copy(), [(0.0, 0.0, 0.0)] * n  # the true poses and (t, v, omega) of each robot
    per_step = round(dt / STEP)
    for k in range(steps):
        t = k * dt
        out = guard.filter(t, now, nominal[k], SafetyContext(dims))
        for i in range(n):
            v, w = out.commands[i]
            targets[i].append((t + lat, rounded(v, qv), rounded(w, qw)))
        # every robot's motion as it will be: these commands, then a stop one step later, until rest
        top = np.abs(np.concatenate([nominal[: k + 1].reshape(-1, 2), [[v_rev, 0.0]]])).max(axis=0)
        end = t + dt + lat + max(top[0] / accel[0], top[1] / accel[1]) + 0.05
        runs = [
            ramp_path(now[i], [*targets[i], (t + dt + lat, 0.0, 0.0)], accel, end, state[i]) for i in range(n)
        ]
        if first_contact([r[0] for r in runs], [r[1] for r in runs], dims) is not None:
            return k, guard
        now = np.array([r[0][per_step] for r in runs])  # the stop comes after t + dt: not yet
        state = [(t + dt, *r[1][per_step]) for r in runs]
    return None, guard


@st.composite
def crowds(draw):
    """Two or three robots close together, nose to tail or side by side, at rest, then a few steps of
    commands at full speed toward each other or anywhere, with acceleration limits, latency and rounding."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    n = draw(st.integers(2, 3))
    dt = draw(st.sampled_from([0.1, 0.25]))
    dims = rng.uniform(0.3, 1.5, (n, 2))
    rho = 0.5 * np.hypot(dims[:, 0], dims[:, 1])
    poses = np.zeros((n, 3))
    poses[:, 2] = rng.uniform(-np.pi, np.pi, n)
    for k in range(1, n):
        for _ in range(100):
            j = int(rng.integers(k))
            phi = rng.uniform(-np.pi, np.pi)
            q = np.r_[
                poses[j, :2]
                + (rho[j] + rho[k] + rng.uniform(-0.3, 0.6)) * np.array([np.cos(phi), np.sin(phi)]),
                poses[k, 2],
            ]
            if all(sat_gap(box(q, *dims[k]), box(poses[m], *dims[m])) > 0.02 for m in range(k)):
                poses[k] = q
                break
        else:
            poses, dims, n = poses[:k], dims[:k], k
            break
    steps = draw(st.integers(3, 8))
    v_max = draw(st.sampled_from([0.5, 1.0, 2.0]))
    toward = poses[::-1, :2].mean(axis=0) - poses[:, :2]
    aim = np.arctan2(toward[:, 1], toward[:, 0]) - poses[:, 2]
    rows = []
    for _ in range(steps):  # full speed or any, turning toward the others or any way
        v = np.full(n, v_max) if draw(st.booleans()) else rng.uniform(-v_max, v_max, n)
        w = np.clip(2 * np.sin(aim), -1.5, 1.5) if draw(st.booleans()) else rng.uniform(-2, 2, n)
        rows.append(np.column_stack([v, w]))
    nominal = np.stack(rows)
    accel = draw(st.sampled_from([0.5, 1.0, 3.0]))
    model = MotionModel(
        accel=accel,
        rot_accel=3.0 * accel,
        latency=draw(st.sampled_from([0.0, 0.05, 0.1, 0.2])),
        quantize=draw(st.sampled_from([(0.0, 0.0), (0.001, math.radians(1.0)), (0.05, math.radians(10.0))])),
    )
    v_rev = v_max * draw(st.sampled_from([0.0, 0.25, 1.0]))
    return (poses, dims, nominal, dt, v_rev), model


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(crowds())
def test_no_motion_the_guard_chooses_leads_to_contact(crowd):
    case, model = crowd
    step, _ = drive_steps(case, model, model)
    assert step is None


def test_the_instant_guard_lets_ramping_robots_touch_and_the_modelled_one_does_not():
    """Nose to tail 0.3 m apart, the one behind at full speed: an instant stop is in time, a ramp is not."""
    dims = np.array([[1.0, 0.5], [1.0, 0.5]])
    poses = np.array([[0.0, 0.0, 0.0], [1.3, 0.0, 0.0]])
    nominal = np.array([[[1.0, 0.0], [0.0, 0.0]]] * 6)
    case = (poses, dims, nominal, 0.1, 0.0)
    model = MotionModel(accel=1.0, rot_accel=3.0, latency=0.1)
    step, _ = drive_steps(case, None, model)
    assert step is not None  # the guard of an instant command lets it go on too long
    step, guard = drive_steps(case, model, model)
    assert step is None
    assert guard.interventions > 0


def test_the_motion_is_the_independent_one():
    """The library's motion (a 20 ms grid of exact arcs) and the test's (2 ms chords) agree within 0.1 mm."""
    model = MotionModel(accel=1.0, rot_accel=2.0, latency=0.15, quantize=(0.01, math.radians(1.0)))
    act = Actuators(model, 0.1, 1)
    pose = np.array([[0.5, -0.2, 0.3]])
    cmds = [(0.8, 0.5), (0.8, -0.7), (0.2, 0.0)]
    targets = []
    for k, c in enumerate(cmds):
        u = act.shape(np.array([c]))
        targets.append((k * 0.1 + 0.15, *u[0]))
        out, speeds, _ = act.profile(np.array([0]), pose, u, k * 0.1, until=k * 0.1 + 0.1)
        act.commit(k * 0.1, u)
        pose = out[-1]
    assert act.shape(np.array([[0.8, 0.5]]))[0].tolist() == pytest.approx([0.8, math.radians(29.0)])
    theirs, their_speeds = ramp_path(np.array([0.5, -0.2, 0.3]), targets, (1.0, 2.0), 0.3)
    assert np.abs(pose[0, :2] - theirs[-1, :2]).max() < 1e-4
    assert abs(math.remainder(pose[0, 2] - theirs[-1, 2], math.tau)) < 1e-4
    assert speeds[-1, 0].tolist() == pytest.approx(their_speeds[-1].tolist(), abs=1e-9)
