import itertools

import numpy as np
import pytest

from formationlab.control.leader_follower import steady_turn, zero_dynamics_printed
from formationlab.core.formations import build_scheme, formation_from_rows
from formationlab.core.geometry import offset_point, wrap_angle
from formationlab.core.models import Bounds
from formationlab.core.paths import Path, builtin_path
from formationlab.sim.loop import Progress
from formationlab.sim.simulation import simulate_formation

# A leader path that turns both ways at different rates, so the check covers time-varying omega_i.
WIGGLE = Path(np.array([[2.0, 1.0, 0.0], [3.0, 0.8, 0.6], [2.0, 1.2, -0.9], [3.0, 1.0, 0.2]]))


def _on_manifold(leader_pose, off, e_theta):
    """Follower pose with e_x = e_y = 0 and the given heading error."""
    H, K, L, R = off
    th = leader_pose[2] + e_theta
    p = offset_point(leader_pose, H, K) - offset_point([0.0, 0.0, th], L, R)
    return np.array([p[0], p[1], th])


@pytest.mark.parametrize("law", ["corrected", "printed"])
def test_errors_decay_exactly_exponentially_only_with_corrected_law(law):
    """(2.10): e_x(t) = e_x(0) exp(-lam_x t), e_y likewise, to 1e-6 of |e(0)| (RK4, dt = 5e-3, no limits).

    The printed law (E2, "cos" for "sin" in v_bar) misses the designed decay by more than 1 %.
    """
    form = formation_from_rows(parent=[0, 0], offsets=[[1.0, 0.5, 1.5, -0.3], [-0.5, -1.0, 2.0, 0.7]])
    start = np.array([[0.0, 0.0, 0.2], [-2.0, 1.5, -1.0], [1.0, -2.5, 2.5]])
    lam = np.array([[np.nan, np.nan], [0.7, 1.3], [1.1, 0.4]])
    res = simulate_formation(form, WIGGLE, start, dt=5e-3, lam=lam, integrator="rk4", law=law)
    e0 = res["errors"][0, 1:, :2]
    designed = e0[None] * np.exp(-lam[None, 1:] * res.t[:, None, None])
    deviation = np.abs(res["errors"][:, 1:, :2] - designed).max(axis=0) / np.linalg.norm(e0, axis=-1)[:, None]
    assert not res["saturated"].any()
    if law == "corrected":
        assert deviation.max() < 1e-6
    else:
        assert deviation.max() > 1e-2


def test_zoh_converges_to_designed_decay_as_dt_shrinks():
    """With commands held over dt the decay is exponential up to O(dt): halving dt halves the gap."""
    form = formation_from_rows(parent=[0], offsets=[[1.0, 0.0, 1.0, 0.5]])
    start = np.array([[0.0, 0.0, 0.0], [-1.0, 2.0, 0.5]])
    gaps = []
    for dt in (0.02, 0.01):
        res = simulate_formation(form, WIGGLE, start, dt=dt, lam=(0.8, 0.8))
        designed = res["errors"][0, 1, :2] * np.exp(-0.8 * res.t[:, None])
        gaps.append(np.abs(res["errors"][:, 1, :2] - designed).max())
    assert gaps[1] < 0.6 * gaps[0]
    assert gaps[1] < 1e-2 * np.linalg.norm(res["errors"][0, 1, :2])  # under 1 % of |e(0)| at dt = 0.01


# (v_i, omega_i, H, K, L, R, e_theta(0)): left and right turns, K != 0, H != L, negative R.
ZERO_DYNAMICS_CASES = [
    (1.0, 0.2, 0.0, 0.0, 2.0, 0.0, 1.5),
    (1.0, -0.3, 1.0, 0.5, 1.5, 0.3, -2.0),
    (0.8, 0.1, 0.5, -1.0, 2.5, -0.5, 2.5),
    (1.0, -0.1, 1.0, 2.0, 1.0, 1.0, -0.7),
    (1.2, 0.25, -0.5, 1.0, 2.0, 0.0, 0.9),
    (1.0, 0.1, 1.0, 12.0, 1.0, 0.0, 1.0),  # docs/theory.md §4.2: beyond the turn centre, e_theta* = 2.214
]


@pytest.mark.parametrize("case", ZERO_DYNAMICS_CASES)
def test_zero_dynamics_converge_to_predicted_equilibrium(case):
    """Spec 5.2: started on e = 0 with any e_theta, e_theta -> e_theta* = beta + arccos(omega_i L / J0)."""
    v, w, H, K, L, R, e0 = case
    off = np.array([H, K, L, R])
    e_star, v_star = steady_turn(v, w, off)
    J0 = np.hypot(v - K * w, H * w)
    assert abs(w * L) < J0  # (2.18) holds strictly, so the forward equilibrium is asymptotically stable
    leader = np.array([0.0, 0.0, 0.4])
    start = np.stack([leader, _on_manifold(leader, off, e0)])
    form = formation_from_rows(parent=[0], offsets=[off])
    res = simulate_formation(
        form, Path(np.array([[120.0, v, w]])), start, dt=0.05, lam=(0.5, 0.5), integrator="rk4"
    )
    assert np.abs(res["errors"][:, 1, :2]).max() < 1e-6  # stays on the manifold
    assert abs(wrap_angle(res["errors"][-1, 1, 2] - e_star)) < 1e-4
    # Steady turn (docs/theory.md §4.5): the follower's speed is v_j*, its turn rate the leader's.
    assert res.commands[-1, 1, 0] == pytest.approx(float(v_star), abs=1e-4)
    assert res.commands[-1, 1, 1] == pytest.approx(w, abs=1e-4)
    assert res["margin"][-1, 1] > 0


@pytest.mark.parametrize("case", ZERO_DYNAMICS_CASES[:5])
def test_printed_zero_dynamics_predicts_wrong_equilibrium(case):
    """E6/E7: the printed J, phi (wrong sign, one-argument arctan) miss the true e_theta* by > 0.1 rad."""
    v, w, H, K, L, R, _ = case
    off = np.array([H, K, L, R])
    leader = np.array([0.0, 0.0, 2.0])
    e_star, _ = steady_turn(v, w, off)
    on = _on_manifold(leader, off, float(e_star))
    J, phi = zero_dynamics_printed(leader, [v, w], on, off, [0.5, 0.5])
    printed = wrap_angle(phi + np.arccos(np.clip(w * L / J, -1, 1)) - leader[2])
    assert abs(wrap_angle(printed - e_star)) > 0.1


def test_violated_existence_condition_makes_follower_circle():
    """|omega_i L| > J0: no equilibrium, e_theta drifts through every angle (theory §5.2) and margin < 0."""
    off = np.array([1.0, 0.0, 3.0, 0.0])  # limit |omega| <= 1/sqrt(8) = 0.354
    leader = np.array([0.0, 0.0, 0.0])
    start = np.stack([leader, _on_manifold(leader, off, 0.0)])
    form = formation_from_rows(parent=[0], offsets=[off])
    res = simulate_formation(form, Path(np.array([[60.0, 1.0, 0.5]])), start, dt=0.02, lam=(0.5, 0.5))
    unwrapped = np.unwrap(res["errors"][:, 1, 2])
    assert np.ptp(unwrapped) > 2 * np.pi
    assert np.all(res["margin"][1:, 1] <= 0)


def test_line_with_h_equal_l_turns_rigidly():
    """Spec 4.2: with H = L the line keeps e_theta = 0 in turns and v_j* = v_i + (R_j - K_j) omega_i."""
    form = build_scheme("line-52", 3, side="right")  # chain, H = L = 1, R = +1
    start = np.zeros((4, 3))
    start[:, :2] = form.world_slots([0.0, 0.0, 0.0])
    res = simulate_formation(form, Path(np.array([[30.0, 1.0, 0.2]])), start, dt=0.02, lam=(0.5, 0.5))
    np.testing.assert_allclose(res["errors"][-1, 1:, 2], 0.0, atol=1e-9)
    # chain: each link adds R omega_i = 0.2 m/s on the outer side
    np.testing.assert_allclose(res.commands[-1, 1:, 0], [1.2, 1.4, 1.6], atol=1e-9)


def test_saturation_is_applied_and_flagged():
    """line-left on the theory §9.2 path: the inner follower needs v < 0 at the sharp corner (theory §4.5)."""
    form = build_scheme("line-52", 4, side="left")
    start = np.zeros((5, 3))
    start[:, :2] = form.world_slots([0.0, 0.0, 0.0])
    res = simulate_formation(form, builtin_path("5.2"), start, dt=0.05, bounds=Bounds(0.0, 2.5, 1.5))
    assert res.commands[..., 0].min() >= 0.0
    assert res["saturated"][:, 4, 0].any()  # follower 4 hits v = 0
    assert not res["saturated"][:, 1, 0].any()
    corner = (res.t >= 45) & (res.t <= 70)
    assert res.position_error[corner, 4].max() > 0.3  # its error rises in the corner ...
    assert res.position_error[-1, 4] < 0.01  # ... and recovers


def test_progress_callback_reaches_the_end():
    seen: list[Progress] = []
    form = build_scheme("ml-column", 2)
    start = np.zeros((3, 3))
    start[:, :2] = form.world_slots([0, 0, 0])
    simulate_formation(form, WIGGLE, start, dt=0.01, callback=seen.append)
    assert 100 <= len(seen) <= 210
    assert seen[-1].k == seen[-1].n_steps == 1000
    assert seen[-1].t == pytest.approx(10.0)
    assert all(a.k < b.k for a, b in itertools.pairwise(seen))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [({"dt": 0.0}, "dt"), ({"t_final": -1.0}, "t_final"), ({"integrator": "euler"}, "integrator")],
)
def test_simulate_rejects_bad_arguments(kwargs, match):
    form = build_scheme("ml-column", 1)
    args = {"dt": 0.1, **kwargs}
    with pytest.raises(ValueError, match=match):
        simulate_formation(form, WIGGLE, np.zeros((2, 3)), **args)
