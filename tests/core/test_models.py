import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from formationlab.core.geometry import min_separation, offset_point, wrap_angle
from formationlab.core.models import (
    Bounds,
    arc_chord,
    arc_chord_scalar,
    saturate,
    unicycle_rates,
    unicycle_step,
)

finite = st.floats(-50, 50, allow_nan=False)
angle = st.floats(-np.pi, np.pi)


def test_wrap_angle_range_and_endpoints():
    a = np.linspace(-20, 20, 4001)
    w = wrap_angle(a)
    assert np.all(w > -np.pi)
    assert np.all(w <= np.pi)
    np.testing.assert_allclose(np.cos(w), np.cos(a), atol=1e-12)
    assert wrap_angle(np.pi) == pytest.approx(np.pi)
    assert wrap_angle(-np.pi) == pytest.approx(np.pi)


def test_offset_point_is_header_and_virtual_point():
    # (2.4) with theta = pi/2: H forward is +y, K to the left is -x.
    p = offset_point([1.0, 2.0, np.pi / 2], 3.0, 0.5)
    np.testing.assert_allclose(p, [1.0 - 0.5, 2.0 + 3.0], atol=1e-12)


@given(x=finite, y=finite, th=angle, v=st.floats(-3, 3), w=st.floats(-3, 3), dt=st.floats(1e-3, 2.0))
def test_step_is_exact_for_constant_command(x, y, th, v, w, dt):
    """Many small exact steps land where one exact step does (the arc is the exact solution)."""
    pose = np.array([x, y, th])
    one = unicycle_step(pose, [v, w], dt)
    many = pose
    for _ in range(16):
        many = unicycle_step(many, [v, w], dt / 16)
    np.testing.assert_allclose(one[:2], many[:2], atol=1e-9)
    assert abs(wrap_angle(one[2] - many[2])) < 1e-9


def test_step_matches_closed_form_arc():
    pose = np.array([0.5, -1.0, 0.3])
    v, w, dt = 1.3, 0.7, 0.9
    th1 = pose[2] + w * dt
    expected = [
        pose[0] + v / w * (np.sin(th1) - np.sin(pose[2])),
        pose[1] - v / w * (np.cos(th1) - np.cos(pose[2])),
    ]
    np.testing.assert_allclose(unicycle_step(pose, [v, w], dt)[:2], expected, rtol=1e-13)


@given(th=angle, v=st.floats(-3, 3), dt=st.floats(1e-3, 2.0), sign=st.sampled_from([-1.0, 1.0]))
def test_step_stable_for_tiny_turn_rate(th, v, dt, sign):
    """omega = 1e-12 gives the straight line to rounding, no cancellation blow-up."""
    pose = np.array([0.0, 0.0, th])
    curved = unicycle_step(pose, [v, sign * 1e-12], dt)
    straight = unicycle_step(pose, [v, 0.0], dt)
    assert np.all(np.isfinite(curved))
    np.testing.assert_allclose(curved[:2], straight[:2], atol=1e-11)
    np.testing.assert_allclose(straight[:2], [v * dt * np.cos(th), v * dt * np.sin(th)], atol=1e-12)


@given(th=angle, v=st.floats(0.1, 3), w=st.floats(-3, 3), s=st.floats(0.01, 1.0))
def test_step_respects_rolling_and_non_slip(th, v, w, s):
    """Along the exact arc, velocity satisfies (2.2) and (2.3): x' cos + y' sin = v, x' sin - y' cos = 0."""
    pose = np.array([1.0, 2.0, th])
    h = 1e-6
    a = unicycle_step(pose, [v, w], s - h)
    b = unicycle_step(pose, [v, w], s + h)
    xd, yd = (b[:2] - a[:2]) / (2 * h)
    heading = th + w * s
    assert xd * np.cos(heading) + yd * np.sin(heading) == pytest.approx(v, abs=1e-5)
    assert xd * np.sin(heading) - yd * np.cos(heading) == pytest.approx(0.0, abs=1e-5)


@given(v=st.floats(-3, 3), dth=st.floats(-3, 3) | st.sampled_from([0.0, -0.0, 1e-300, -1e-300]))
def test_arc_chord_is_the_one_formula(v, dth):
    """The chord ``v dt sin(h) / h`` (h = dtheta / 2): batched and scalar forms agree bit for bit, tend to
    ``v dt`` as dtheta -> 0 (signed zero and tiny values included), and the plant steps along it."""
    dt = 0.25
    chord = float(arc_chord(v, dth, dt))
    assert chord == arc_chord_scalar(v, dth, dt)
    assert np.isfinite(chord)
    h = 0.5 * dth
    expected = v * dt if abs(h) < 1e-8 else v * dt * np.sin(h) / h
    assert chord == pytest.approx(expected, rel=1e-12, abs=1e-300)
    step = unicycle_step(np.zeros(3), [v, dth / dt], dt)
    np.testing.assert_allclose(step[:2], [chord * np.cos(h), chord * np.sin(h)], rtol=1e-12, atol=1e-15)


def test_step_and_rates_are_batched():
    rng = np.random.default_rng(0)
    poses = rng.normal(size=(4, 5, 3))
    cmds = rng.normal(size=(4, 5, 2))
    out = unicycle_step(poses, cmds, 0.1)
    assert out.shape == (4, 5, 3)
    np.testing.assert_array_equal(out[2, 3], unicycle_step(poses[2, 3], cmds[2, 3], 0.1))
    assert unicycle_rates(poses, cmds).shape == (4, 5, 3)


def test_saturation_clips_and_flags():
    b = Bounds(v_min=0.0, v_max=2.0, omega_max=1.0)
    out, flag = saturate([[3.0, -2.0], [1.0, 0.5], [-1.0, 1.0]], b)
    np.testing.assert_array_equal(out, [[2.0, -1.0], [1.0, 0.5], [0.0, 1.0]])
    np.testing.assert_array_equal(flag, [[True, True], [False, False], [True, False]])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [({"v_max": -1.0}, "v_max"), ({"omega_max": 0.0}, "omega_max"), ({"v_min": 3.0, "v_max": 2.0}, "v_min")],
)
def test_bounds_reject_impossible_values(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Bounds(**kwargs)


def test_min_separation_large_swarm_matches_dense():
    rng = np.random.default_rng(1)
    pos = rng.uniform(-50, 50, size=(5, 300, 2))
    assert min_separation(pos, max_pairs=10**9) == pytest.approx(min_separation(pos, max_pairs=100))


def test_min_separation():
    pos = np.zeros((3, 3, 2))
    pos[:, 1, 0] = [5.0, 2.0, 4.0]
    pos[:, 2, 1] = 10.0
    assert min_separation(pos) == pytest.approx(2.0)
    assert min_separation(pos, max_pairs=9) == pytest.approx(2.0)  # one sample at a time
    assert min_separation(pos, max_pairs=4) == pytest.approx(2.0)  # k-d tree path
    assert min_separation(pos[:, :1]) == np.inf
