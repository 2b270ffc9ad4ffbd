"""The ORCA baseline, ``[safety] method = "orca"``: separation, determinism, events, scenario runs."""

import sys

import numpy as np
import pytest

pytest.importorskip("pyrvo", reason="the ORCA baseline needs the [safety] extra (pyrvo)")

import formationlab as fl
from formationlab.control.safety._unicycle import PointAhead
from formationlab.control.safety.orca import OrcaFilter, OrcaParams
from formationlab.control.safety.protocol import PassThrough, SafetyContext
from formationlab.scenarios import ScenarioError

CIRCUMSCRIBED_SUM = float(np.hypot(3.0, 2.0))
CASES = ["head-on", "head-on-offset", "crossing", "shallow"]


def orca(**kw):
    return OrcaFilter(OrcaParams(0.25, PointAhead(2.0, 0.4, 0.5, 1.0), **kw))


@pytest.mark.parametrize("case", CASES)
def test_pairs_keep_the_circumscribed_separation(drive_case, case):
    closest, _, events = drive_case(orca(), case)
    assert closest > CIRCUMSCRIBED_SUM
    assert any(e.kind == "orca_adjust" for e in events)  # ORCA had to act


@pytest.mark.parametrize("case", CASES)
def test_without_the_filter_the_pairs_collide(drive_case, case):
    # the same nominal law through PassThrough: the separation property fails, so the test above can fail
    closest, _, _ = drive_case(PassThrough(), case)
    assert closest < CIRCUMSCRIBED_SUM


def test_the_radii_come_from_the_footprints(drive_case):
    # told that the vehicles are 1 cm squares, ORCA lets the 3 m x 2 m vehicles come too close
    closest, _, _ = drive_case(orca(margin=0.0, time_horizon=1.0), "crossing", foot=(0.01, 0.01))
    assert closest < CIRCUMSCRIBED_SUM


def test_same_inputs_give_the_same_commands(drive_case):
    _, a, ev_a = drive_case(orca(), "crossing", steps=120)
    _, b, ev_b = drive_case(orca(), "crossing", steps=120)
    np.testing.assert_array_equal(a, b)
    assert ev_a == ev_b


def test_a_robot_far_from_others_keeps_its_nominal_command():
    filt = orca()
    filt.reset(2)
    poses = np.array([[0.0, 0.0, 0.0], [200.0, 0.0, np.pi]])
    nominal = np.array([[1.7, 0.3], [0.4, -0.2]])
    out = filt.filter(0.0, poses, nominal, SafetyContext(np.tile([3.0, 2.0], (2, 1))))
    np.testing.assert_array_equal(out.commands, nominal)
    assert out.events == ()


def test_commands_stay_in_the_box(drive_case):
    _, cmd, _ = drive_case(orca(), "head-on-offset")
    assert cmd[..., 0].min() >= -0.5
    assert cmd[..., 0].max() <= 2.0
    assert np.abs(cmd[..., 1]).max() <= 0.4


def test_fig58a_runs_with_orca():
    sc = fl.load_scenario("fig5.8a", overrides={"safety.method": "orca"})
    result, summary = fl.run_scenario(sc, rng=11)
    assert summary["overlaps"] == 0
    assert summary["establishment_time"] is not None
    assert any(e["type"] == "orca_adjust" for e in result.events)
    assert summary["freezes"] == 0  # the chapter's freeze is not in the loop


def test_baseline_fields_are_validated():
    with pytest.raises(ScenarioError, match=r"safety.gamma = 2.0: applies only to method = 'cbf'"):
        fl.load_scenario("fig5.8a", overrides={"safety.method": "orca", "safety.gamma": 2.0})
    with pytest.raises(ScenarioError, match=r"safety.time_horizon = -1.0: must be > 0"):
        fl.load_scenario("fig5.8a", overrides={"safety.method": "orca", "safety.time_horizon": -1.0})
    with pytest.raises(ScenarioError, match=r"safety.margin"):
        fl.load_scenario("fig5.8a", overrides={"safety.margin": 0.5})  # freeze has no margin


def test_a_missing_pyrvo_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "pyrvo", None)  # import pyrvo now raises ImportError
    with pytest.raises(ValueError, match=r"pip install 'formationlab\[safety\]'") as err:
        orca()
    assert "\n" not in str(err.value)
    with pytest.raises(ScenarioError, match=r"safety.method = \"orca\": needs pyrvo: pip install") as err2:
        fl.load_scenario("fig5.8a", overrides={"safety.method": "orca"})
    assert "\n" not in str(err2.value)


def test_a_leader_follower_run_can_choose_orca():
    result, summary = fl.run_scenario(
        fl.load_scenario("fig5.1a", overrides={"safety.method": "orca"}), rng=2, t_final=10.0
    )
    assert any(e["type"] == "orca_adjust" for e in result.events)
    assert summary["min_separation"] > 0.3  # the 0.3 m vehicles' circles, 0.15 m each, stay apart
