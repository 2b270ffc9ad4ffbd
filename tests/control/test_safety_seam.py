"""The SafetyFilter seam: the chapter's freeze as one filter, pass-through, and one's own filter."""

import numpy as np

import formationlab as fl
from formationlab.control.safety.freeze import FreezeFilter, FreezeRules, SafetyParams
from formationlab.control.safety.protocol import PassThrough, SafetyContext, SafetyOutcome
from formationlab.control.swarm.controller import freeze_filter


def _ctx(n, f=None):
    return SafetyContext(np.tile([3.0, 2.0], (n, 1)), None if f is None else np.asarray(f, dtype=float))


def test_pass_through_changes_nothing():
    nominal = np.array([[1.0, 0.1], [2.0, -0.2]])
    out = PassThrough().filter(0.0, np.zeros((2, 3)), nominal, _ctx(2))
    np.testing.assert_array_equal(out.commands, nominal)
    assert not out.frozen.any()
    assert not out.released.any()


def test_freeze_stops_the_robot_with_a_blocker_ahead():
    # robot 0 at the origin facing +x, robot 1 5 m ahead facing away: only robot 0 is blocked (4.11)-(4.14)
    poses = np.array([[0.0, 0.0, 0.0], [5.0, 0.0, 0.0]])
    filt = FreezeFilter(SafetyParams(vehicle_length=3.0), FreezeRules(v_rev=0.5))
    filt.reset(2)
    out = filt.filter(0.0, poses, np.array([[2.0, 0.3], [2.0, 0.0]]), _ctx(2, [0.0, 0.0]))
    np.testing.assert_array_equal(out.frozen, [True, False])
    np.testing.assert_array_equal(out.commands, [[0.0, 0.0], [2.0, 0.0]])
    assert [e.kind for e in out.events] == ["freeze"]
    assert out.events[0].robots == (0, 1)


def test_freeze_releases_a_head_on_pair_by_reversing():
    poses = np.array([[0.0, 0.0, 0.0], [5.0, 0.0, np.pi]])
    filt = freeze_filter(fl.SwarmParams())
    filt.reset(2)
    out = filt.filter(0.0, poses, np.array([[2.0, 0.0], [2.0, 0.0]]), _ctx(2, [0.0, 0.0]))
    assert out.released.sum() == 1
    r = int(np.flatnonzero(out.released)[0])
    assert out.commands[r, 0] == -fl.SwarmParams().v_rev  # the backward move of (4.16) is in the commands
    assert {"deadlock", "release"} <= {e.kind for e in out.events}


class StopAll:
    """A filter of one's own: everyone stands still."""

    def reset(self, n_robots):
        self.n = n_robots

    def filter(self, t, poses, nominal, context):
        cmd = np.zeros_like(np.asarray(nominal, dtype=float))
        held = np.ones(cmd.shape[0], dtype=bool)
        return SafetyOutcome(commands=cmd, frozen=held, released=~held)


def test_a_filter_of_ones_own_goes_through_the_seam():
    sc = fl.load_scenario("fig5.8a")
    from formationlab.sim.build import start_poses, streams

    _, s = streams(1, 0)
    poses = start_poses(sc, s.initial)
    ctrl = fl.SwarmController(sc.params, sc.formation, sc.assignment, s.controller, safety=StopAll())
    ctrl.reset(poses)
    cmd, rec = ctrl.step(0.0, poses)
    np.testing.assert_array_equal(cmd, 0.0)
    assert rec.frozen.all()
    assert np.abs(rec.nominal[:, 0]).max() > 0  # the PSO proposed motion; the filter disposed


def test_leader_follower_can_choose_the_freeze_filter():
    # a column 1 m apart with a 2.5 m blocking radius: every follower has its predecessor in its cone
    over = {"safety.method": "freeze", "safety.vehicle_length": 1.0}
    frozen, _ = fl.run_scenario(fl.load_scenario("fig5.1a", overrides=over), rng=2, t_final=5.0)
    free, _ = fl.run_scenario(fl.load_scenario("fig5.1a"), rng=2, t_final=5.0)
    assert frozen["frozen"].any()
    assert not free["frozen"].any()
    assert any(e["type"] == "freeze" for e in frozen.events)
    assert free.events == []
    held = frozen["frozen"]
    assert np.all(frozen.commands[..., 0][held] <= 0.0)  # held followers do not drive forward


def test_leader_follower_freeze_replays_through_controller_for():
    sc = fl.load_scenario("fig5.1a", overrides={"safety.method": "freeze", "safety.vehicle_length": 1.0})
    result = fl.Simulation(sc, 2, t_final=3.0).run()
    ctrl = fl.controller_for(sc, 2)
    ctrl.reset(result.poses[0])
    for k in range(result.commands.shape[0]):
        cmd, _ = ctrl.step(float(result.t[k]), result.poses[k])
        np.testing.assert_allclose(cmd, result.commands[k], rtol=0, atol=1e-12)


def test_bad_safety_method_is_rejected():
    import pytest

    allowed = r"safety\.method = \"magic\": allowed: \"none\", \"freeze\", \"orca\", \"cbf\""
    with pytest.raises(fl.ScenarioError, match=allowed):
        fl.load_scenario("fig5.8a", overrides={"safety.method": "magic"})
