"""One test per erratum of docs/theory.md §10 that concerns Section 2: printed form fails, corrected holds.

E2 and E6/E7 are shown in simulation in ``tests/sim/test_simulation.py``
(``test_errors_decay_exactly_exponentially_only_with_corrected_law``,
``test_printed_zero_dynamics_predicts_wrong_equilibrium``); docs/errata.md lists them all.
"""

import numpy as np
import pytest

from formationlab.control.leader_follower import drive_command, steady_turn, tracking_error
from formationlab.core.formations import build_scheme, formation_from_rows
from formationlab.core.geometry import min_separation, offset_point, wrap_angle
from formationlab.core.paths import Path
from formationlab.sim.simulation import simulate_formation

RNG_STATES = np.random.default_rng(20261212)
LEADER = RNG_STATES.normal(size=(50, 3)) * [3, 3, 2]
FOLLOWER = RNG_STATES.normal(size=(50, 3)) * [3, 3, 2]
OFFSETS = np.column_stack(
    [
        RNG_STATES.normal(size=50),
        RNG_STATES.normal(size=50),
        RNG_STATES.uniform(0.5, 3, 50),
        RNG_STATES.normal(size=50),
    ]
)
U_I = RNG_STATES.normal(size=(50, 2))
LAM = RNG_STATES.uniform(0.1, 2, (50, 2))


def _printed_blocks():
    """The two bracketed blocks of the printed (2.12): the "(R/L)(...)" block and v_bar with "sin" fixed."""
    H, K, L, R = OFFSETS.T
    ex, ey, eth = tracking_error(LEADER, FOLLOWER, OFFSETS).T
    tj = FOLLOWER[:, 2]
    vi, wi = U_I.T
    lx, ly = LAM.T
    block = lx * ex * np.sin(tj) - ly * ey * np.cos(tj) - (vi - wi * K) * np.sin(eth) + wi * H * np.cos(eth)
    vbar = -lx * ex * np.cos(tj) - ly * ey * np.sin(tj) + (vi - wi * K) * np.cos(eth) + wi * H * np.sin(eth)
    return block, vbar, R, L


def test_E1_second_block_is_the_turn_rate():
    """E1: the block printed as "v_j = (1/L)(...)" is omega_j, not v_j."""
    block, _, _, L = _printed_blocks()
    u = drive_command(LEADER, U_I, FOLLOWER, OFFSETS, LAM)
    np.testing.assert_allclose(block / L, u[:, 1], rtol=1e-12, atol=1e-12)
    assert np.abs(block / L - u[:, 0]).max() > 0.1


def test_E3_parenthesis_closes_before_v_bar():
    """E3: v_j = (R/L)(block) + v_bar; closing the parenthesis after v_bar instead gives another command."""
    block, vbar, R, L = _printed_blocks()
    u = drive_command(LEADER, U_I, FOLLOWER, OFFSETS, LAM)
    np.testing.assert_allclose(R / L * block + vbar, u[:, 0], rtol=1e-12, atol=1e-12)
    assert np.abs(R / L * (block + vbar) - u[:, 0]).max() > 0.1


def test_E2_printed_cos_differs_from_matrix_law():
    """E2: v_bar with "- lambda_y e_y cos theta_j" is not the v_bar of -A^-1 (B u_i + Lambda e)."""
    corrected = drive_command(LEADER, U_I, FOLLOWER, OFFSETS, LAM)
    printed = drive_command(LEADER, U_I, FOLLOWER, OFFSETS, LAM, law="printed")
    np.testing.assert_allclose(printed[:, 1], corrected[:, 1])  # omega is printed right
    assert np.abs(printed[:, 0] - corrected[:, 0]).max() > 0.1


def _start_on_slots(form):
    start = np.zeros((form.n_robots, 3))
    start[:, :2] = form.world_slots([0.0, 0.0, 0.0])
    start[1:, :2] += np.array([[0.4, -0.3], [-0.2, 0.5], [0.3, 0.3]])[: form.n_robots - 1]
    return start


def test_E4_printed_column_case_1_stacks_followers_on_one_spot():
    """E4: L_j = L puts every follower on the slot (-L, 0); L_j = jL gives the column."""
    path = Path(np.array([[40.0, 1.0, 0.0]]))
    printed = build_scheme("sl-column-1-printed", 3)
    corrected = build_scheme("sl-column-1", 3)
    rp = simulate_formation(printed, path, _start_on_slots(corrected), dt=0.05)
    rc = simulate_formation(corrected, path, _start_on_slots(corrected), dt=0.05)
    assert min_separation(rp.poses[-1:, 1:]) < 1e-3
    assert min_separation(rc.poses[-1:, 1:]) == pytest.approx(1.0, abs=1e-3)


def test_E5_printed_multi_leader_line_is_singular():
    """E5: L_j = 0 in the multi-leader line makes det A = 0; L_j = H works."""
    with pytest.raises(ValueError, match=r"H = L != 0"):
        formation_from_rows(parent=[0, 1], offsets=[[1, 1, 0, 0], [1, 1, 0, 0]])
    with pytest.raises(ValueError, match=r"H = L != 0"):
        drive_command([0, 0, 0], [1, 0], [0, 1, 0], [1.0, 1.0, 0.0, 0.0], [0.5, 0.5])
    form = build_scheme("ml-line", 3)
    np.testing.assert_allclose(form.slots()[1:], [[0, 1], [0, 2], [0, 3]])


def test_E14_equality_in_2_18_is_not_stable():
    """E14: at J0 = |omega_i L| the two equilibria merge; a small push to one side slips a full turn."""
    off = np.array([1.0, 0.0, 2.0, 0.0])
    w = 1.0 / np.sqrt(3.0)  # exactly the existence limit v / sqrt(L^2 - H^2) for v = 1
    e_star, _ = steady_turn(1.0, w * (1 - 1e-12), off)
    leader = np.array([0.0, 0.0, 0.0])
    form = formation_from_rows(parent=[0], offsets=[off])
    slips = []
    for push in (-0.2, 0.2):
        th = float(e_star) + push
        p = offset_point(leader, 1.0, 0.0) - offset_point([0, 0, th], 2.0, 0.0)
        start = np.array([leader, [p[0], p[1], th]])
        res = simulate_formation(form, Path(np.array([[150.0, 1.0, w]])), start, dt=0.05, integrator="rk4")
        slips.append(np.ptp(np.unwrap(res["errors"][:, 1, 2])))
    assert max(slips) > np.pi  # one side is not attracted: no asymptotic stability with "="
    assert min(slips) < 0.25  # the other creeps back (a semi-stable saddle-node)


def test_E16_sign_of_R_sets_the_side():
    """E16: with (2.5), R_j = -jR and R = +1 puts followers on the LEFT; the 5.2 right line needs R = +1."""
    case1 = build_scheme("sl-line-1", 3)  # R_j = -j: left side
    assert np.all(case1.offsets[1:, 3] < 0)
    assert np.all(case1.slots()[1:, 1] > 0)
    right = build_scheme("line-52", 3, side="right")  # chain with R = +1: right side
    assert np.all(right.offsets[1:, 3] == 1.0)
    assert np.all(right.slots()[1:, 1] < 0)


def test_E17_line_needs_H_equal_L_not_L_zero():
    """E17: "L = 0 corresponds to a line" is singular; H = L != 0 puts the follower abreast at (0, K - R)."""
    with pytest.raises(ValueError, match="singular"):
        formation_from_rows(parent=[0], offsets=[[2.0, 1.0, 0.0, 0.0]])
    form = formation_from_rows(parent=[0], offsets=[[2.0, 1.0, 2.0, 0.0]])
    np.testing.assert_allclose(form.slots()[1], [0.0, 1.0])
    path = Path(np.array([[30.0, 1.0, 0.0], [10.0, 1.0, 0.3]]))
    start = np.array([[0.0, 0.0, 0.0], [0.5, 1.5, 0.3]])
    res = simulate_formation(form, path, start, dt=0.02)
    lead = res.poses[-1, 0]
    rel = res.poses[-1, 1, :2] - lead[:2]
    lon = rel[0] * np.cos(lead[2]) + rel[1] * np.sin(lead[2])
    assert abs(lon) < 1e-3  # abreast even in the turn: e_theta* = 0 for H = L (docs/theory.md §4.2)
    assert abs(wrap_angle(res["errors"][-1, 1, 2])) < 1e-3
