import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from formationlab.control.leader_follower import (
    LeaderFollowerController,
    drive_command,
    error_matrices,
    header_velocity,
    steady_turn,
    tracking_error,
    zero_dynamics,
    zero_dynamics_printed,
)
from formationlab.core.formations import build_scheme
from formationlab.core.geometry import offset_point, wrap_angle
from formationlab.core.models import Bounds

coord = st.floats(-20, 20)
angle = st.floats(-np.pi, np.pi)
offset = st.floats(-2, 2)
lever = st.floats(0.5, 3).flatmap(lambda m: st.sampled_from([m, -m]))
rate = st.floats(0.1, 2)


@st.composite
def states(draw):
    leader = np.array([draw(coord), draw(coord), draw(angle)])
    follower = np.array([draw(coord), draw(coord), draw(angle)])
    offsets = np.array([draw(offset), draw(offset), draw(lever), draw(offset)])
    u_i = np.array([draw(st.floats(-2, 2)), draw(st.floats(-1, 1))])
    lam = np.array([draw(rate), draw(rate)])
    return leader, follower, offsets, u_i, lam


@given(states())
def test_drive_command_imposes_designed_error_dynamics(s):
    """(2.11): A u_j + B u_i = -Lambda e, so e_dot = -Lambda e (2.10)."""
    leader, follower, off, u_i, lam = s
    u_j = drive_command(leader, u_i, follower, off, lam)
    A, B = error_matrices(leader, follower, off)
    e = tracking_error(leader, follower, off)[:2]
    np.testing.assert_allclose(A @ u_j + B @ u_i, -lam * e, atol=1e-9)
    assert np.linalg.det(A) == pytest.approx(off[2], abs=1e-12)
    np.testing.assert_allclose(-B @ u_i, header_velocity(leader, u_i, off), atol=1e-12)


@given(states())
def test_closed_forms_equal_matrix_law(s):
    """(2.12-omega) and (2.13) with the corrected sin (E2) equal -A^-1 (B u_i + Lambda e)."""
    leader, follower, off, u_i, lam = s
    H, K, L, R = off
    ex, ey, eth = tracking_error(leader, follower, off)
    tj = follower[2]
    vi, wi = u_i
    omega = (
        lam[0] * ex * np.sin(tj)
        - lam[1] * ey * np.cos(tj)
        - (vi - wi * K) * np.sin(eth)
        + wi * H * np.cos(eth)
    ) / L
    vbar = (
        -lam[0] * ex * np.cos(tj)
        - lam[1] * ey * np.sin(tj)
        + (vi - wi * K) * np.cos(eth)
        + wi * H * np.sin(eth)
    )
    A, B = error_matrices(leader, follower, off)
    direct = -np.linalg.solve(A, B @ u_i + lam * np.array([ex, ey]))
    np.testing.assert_allclose(direct, [R * omega + vbar, omega], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(drive_command(leader, u_i, follower, off, lam), direct, rtol=1e-9, atol=1e-9)


@given(states())
def test_zero_dynamics_J_is_desired_virtual_speed(s):
    """Corrected (2.15): L omega_j = J cos(theta_j - phi) and J = |p_h_dot - Lambda e| (theory §5.1)."""
    leader, follower, off, u_i, lam = s
    J, phi, margin = zero_dynamics(leader, u_i, follower, off, lam)
    e = tracking_error(leader, follower, off)[:2]
    q = header_velocity(leader, u_i, off) - lam * e
    assert float(J) == pytest.approx(float(np.hypot(*q)), rel=1e-9, abs=1e-9)
    omega = drive_command(leader, u_i, follower, off, lam)[1]
    assert off[2] * omega == pytest.approx(float(J * np.cos(follower[2] - phi)), abs=1e-9)
    assert float(margin) == pytest.approx(float(J) - abs(u_i[1] * off[2]), abs=1e-12)


def test_zero_length_lever_is_rejected_with_the_fix():
    with pytest.raises(ValueError, match=r"H = L != 0"):
        drive_command([0, 0, 0], [1, 0], [1, 1, 0], [1.0, 0.0, 0.0, 0.0], [0.5, 0.5])


def test_batched_equals_single():
    rng = np.random.default_rng(4)
    leader = rng.normal(size=(6, 3))
    follower = rng.normal(size=(6, 3))
    off = np.column_stack(
        [rng.normal(size=6), rng.normal(size=6), rng.uniform(0.5, 2, 6), rng.normal(size=6)]
    )
    u_i = rng.normal(size=(6, 2))
    lam = rng.uniform(0.1, 2, (6, 2))
    batch = drive_command(leader, u_i, follower, off, lam)
    for k in range(6):
        np.testing.assert_allclose(
            batch[k], drive_command(leader[k], u_i[k], follower[k], off[k], lam[k]), rtol=1e-14
        )


def test_printed_zero_dynamics_differs_from_corrected():
    """E6/E7: the printed Q sign and one-argument arctan put phi elsewhere when theta_i != 0."""
    leader = np.array([0.0, 0.0, 2.0])
    off = np.array([1.0, 0.5, 2.0, 0.0])
    fol = np.concatenate([offset_point(leader, 1.0, 0.5) - offset_point([0, 0, 2.5], 2.0, 0.0), [2.5]])
    _, phi, _ = zero_dynamics(leader, [1.0, 0.2], fol, off, [0.5, 0.5])
    _, phi_printed = zero_dynamics_printed(leader, [1.0, 0.2], fol, off, [0.5, 0.5])
    assert abs(wrap_angle(phi - phi_printed)) > 0.5


@pytest.mark.parametrize(
    ("v", "w", "off", "expected"),
    [
        # H = L: e_theta* = 0 and v_j* = v_i + (R - K) omega_i (docs/theory.md §4.5).
        (1.0, 0.3, (1.0, 0.0, 1.0, 1.0), (0.0, 1.3)),
        (1.0, 0.3, (1.0, 0.0, 1.0, -1.0), (0.0, 0.7)),
        # docs/theory.md §4.2: H = L = 1, K = 12, v = 1, omega = 0.1 gives e_theta* = 2.214.
        (1.0, 0.1, (1.0, 12.0, 1.0, 0.0), (2.214, None)),
    ],
)
def test_steady_turn_examples_from_spec(v, w, off, expected):
    e_star, v_star = steady_turn(v, w, np.array(off))
    assert float(e_star) == pytest.approx(expected[0], abs=1e-3)
    if expected[1] is not None:
        assert float(v_star) == pytest.approx(expected[1], abs=1e-12)


def test_steady_turn_existence_limit():
    """K = 0, L > H: an equilibrium exists iff |omega| <= v / sqrt(L^2 - H^2) (theory §4.5); 0.577 at L=2."""
    off = np.array([1.0, 0.0, 2.0, 0.0])
    assert np.isfinite(steady_turn(1.0, 0.57, off)[0])
    assert np.isnan(steady_turn(1.0, 0.58, off)[0])


def test_controller_uses_parents_applied_command_level_by_level():
    """Chains (docs/theory.md §4.3): follower j's u_i is the saturated command of j - 1."""
    form = build_scheme("ml-column", 3)
    bounds = Bounds(v_min=-1.0, v_max=1.2, omega_max=0.4)
    ctrl = LeaderFollowerController(form, (0.8, 0.6), bounds)
    rng = np.random.default_rng(2)
    poses = np.column_stack([rng.normal(size=4) * 3, rng.normal(size=4) * 3, rng.uniform(-3, 3, 4)])
    cmd, info = ctrl.drive(0.0, poses, [1.0, 0.3])
    assert np.all(cmd[:, 0] <= 1.2)
    assert np.all(np.abs(cmd[:, 1]) <= 0.4)
    for j in range(1, 4):
        raw = drive_command(poses[j - 1], cmd[j - 1], poses[j], form.offsets[j], [0.8, 0.6])
        np.testing.assert_allclose(cmd[j], np.clip(raw, [-1.0, -0.4], [1.2, 0.4]))
        np.testing.assert_array_equal(info["saturated"][j], np.clip(raw, [-1.0, -0.4], [1.2, 0.4]) != raw)
    assert np.all(np.isnan(info["errors"][0]))
    assert np.isnan(info["margin"][0])
    assert len(form.levels) == 3


def test_controller_rejects_bad_gains():
    with pytest.raises(ValueError, match="lambda"):
        LeaderFollowerController(build_scheme("ml-column", 2), (0.0, 0.5), Bounds())
