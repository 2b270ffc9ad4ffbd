"""The barrier-certificate baseline, ``[safety] method = "cbf"``: separation, determinism, fallback, runs."""

import sys

import numpy as np
import pytest

pytest.importorskip("qpsolvers", reason="the barrier baseline needs the [safety] extra (qpsolvers)")
pytest.importorskip("clarabel", reason="the barrier baseline needs the [safety] extra (clarabel)")

import formationlab as fl
from formationlab.control.safety._unicycle import PointAhead
from formationlab.control.safety.cbf import CbfFilter, CbfParams
from formationlab.control.safety.protocol import PassThrough, SafetyContext
from formationlab.scenarios import ScenarioError
from formationlab.sim.build import controller_for

CIRCUMSCRIBED_SUM = float(np.hypot(3.0, 2.0))
CASES = ["head-on", "head-on-offset", "crossing", "shallow"]


def cbf(**kw):
    return CbfFilter(CbfParams(0.25, PointAhead(2.0, 0.4, 0.5, 1.0), **kw))


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("gamma", [1.0, 4.0])
def test_pairs_keep_the_circumscribed_separation(drive_case, case, gamma):
    closest, _, events = drive_case(cbf(gamma=gamma), case, steps=160)
    assert closest > CIRCUMSCRIBED_SUM
    kinds = {e.kind for e in events}
    assert "cbf_adjust" in kinds  # the programme had to act
    assert "cbf_fallback" not in kinds  # and was feasible: the barrier held from the start


@pytest.mark.parametrize("case", CASES)
def test_without_the_filter_the_pairs_collide(drive_case, case):
    closest, _, _ = drive_case(PassThrough(), case, steps=160)
    assert closest < CIRCUMSCRIBED_SUM


def test_the_radii_come_from_the_footprints(drive_case):
    closest, _, _ = drive_case(cbf(margin=0.0), "crossing", steps=160, foot=(0.01, 0.01))
    assert closest < CIRCUMSCRIBED_SUM


def test_same_inputs_give_the_same_commands(drive_case):
    _, a, ev_a = drive_case(cbf(), "crossing", steps=100)
    _, b, ev_b = drive_case(cbf(), "crossing", steps=100)
    np.testing.assert_array_equal(a, b)
    assert ev_a == ev_b


def test_commands_stay_in_the_box(drive_case):
    _, cmd, _ = drive_case(cbf(), "head-on-offset", steps=160)
    assert cmd[..., 0].min() >= -0.5 - 1e-9
    assert cmd[..., 0].max() <= 2.0 + 1e-9
    assert np.abs(cmd[..., 1]).max() <= 0.4 + 1e-9


def test_far_robots_keep_their_nominal_commands():
    filt = cbf()
    filt.reset(3)
    poses = np.array([[0.0, 0.0, 0.0], [200.0, 0.0, np.pi], [0.0, 200.0, 0.0]])
    nominal = np.array([[1.7, 0.3], [0.4, -0.2], [2.0, 0.0]])
    out = filt.filter(0.0, poses, nominal, SafetyContext(np.tile([3.0, 2.0], (3, 1))))
    np.testing.assert_array_equal(out.commands, nominal)
    assert out.events == ()


def test_an_infeasible_programme_falls_back_and_says_so():
    # inside D_ij (5.8 m between the points ahead) and closing: the barrier asks for a faster separation
    # than the box allows; the fallback lets nobody get closer and is recorded
    filt = cbf(gamma=4.0)
    filt.reset(2)
    poses = np.array([[0.0, 0.0, 0.0], [5.5, 0.0, np.pi]])
    box = filt.params.box
    out = filt.filter(
        0.0, poses, np.array([[2.0, 0.0], [2.0, 0.0]]), SafetyContext(np.tile([3.0, 2.0], (2, 1)))
    )
    fallbacks = [e for e in out.events if e.kind == "cbf_fallback"]
    assert fallbacks
    assert fallbacks[0].data["stage"] == "relaxed"
    assert fallbacks[0].robots == (0, 1)
    q = box.points(poses)
    qdot = box.to_point(poses, out.commands)
    assert 2.0 * (q[0] - q[1]) @ (qdot[0] - qdot[1]) >= -1e-6  # h does not decrease


def test_fig58a_runs_with_cbf():
    sc = fl.load_scenario("fig5.8a", overrides={"safety.method": "cbf"})
    result, summary = fl.run_scenario(sc, rng=11)
    assert summary["overlaps"] == 0
    assert summary["establishment_time"] is not None
    assert any(e["type"] == "cbf_adjust" for e in result.events)
    assert summary["freezes"] == 0


def test_gamma_is_validated():
    with pytest.raises(ScenarioError, match=r"safety.time_horizon = 3.0: applies only to method = 'orca'"):
        fl.load_scenario("fig5.8a", overrides={"safety.method": "cbf", "safety.time_horizon": 3.0})
    with pytest.raises(ScenarioError, match=r"safety.gamma = 0.0: must be > 0"):
        fl.load_scenario("fig5.8a", overrides={"safety.method": "cbf", "safety.gamma": 0.0})
    sc = fl.load_scenario("fig5.8a", overrides={"safety.method": "cbf", "safety.gamma": 5.0})
    with pytest.raises(ValueError, match=r"safety.gamma = 5.0: need 0 < gamma <= 1 / dt = 4"):
        controller_for(sc, 1)


def test_a_missing_solver_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "qpsolvers", None)
    with pytest.raises(
        ValueError, match=r"needs the optional package qpsolvers: pip install 'formationlab\[safety\]'"
    ):
        cbf()
    with pytest.raises(ScenarioError, match=r"safety.method = \"cbf\": needs qpsolvers and clarabel: pip"):
        fl.load_scenario("fig5.8a", overrides={"safety.method": "cbf"})
