"""formationlab.envs against the Gymnasium and PettingZoo checkers, and rewards that name their terms."""

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium", reason="the [gym] extra (gymnasium) is not installed")
pytest.importorskip("pettingzoo", reason="the [gym] extra (pettingzoo) is not installed")

from gymnasium.utils.env_checker import check_env  # noqa: E402
from pettingzoo.test import parallel_api_test  # noqa: E402

from formationlab.envs import FormationEnv, FormationParallelEnv  # noqa: E402

TERMS = {"formation_error", "overlaps", "guard_interventions"}


@pytest.mark.filterwarnings("ignore::UserWarning")
@pytest.mark.parametrize("scenario", ["fig5.8a", "fig5.1a"])
def test_gym_env_passes_the_checker(scenario):
    check_env(FormationEnv(scenario, t_final=2.0), skip_render_check=True)


@pytest.mark.parametrize("scenario", ["fig5.8a", "fig5.1a"])
def test_parallel_env_passes_the_api_test(scenario):
    parallel_api_test(FormationParallelEnv(scenario, t_final=1.0), num_cycles=100)


def test_scripted_policy_reproduces_the_run_and_beats_random():
    """Driven by its own controller the robot closes on its slot; a random policy does not."""
    import formationlab as fl

    env = FormationEnv("fig5.1a", t_final=20.0)
    run = fl.Simulation(fl.load_scenario("fig5.1a"), 3, t_final=20.0).run()
    rng = np.random.default_rng(0)
    totals = {}
    for policy in ("scripted", "random"):
        _obs, _ = env.reset(seed=3)
        total, done, k = 0.0, False, 0
        while not done:
            a = env.scripted_action() if policy == "scripted" else env.action_space.sample()
            if policy == "random":
                a = rng.uniform(env.action_space.low, env.action_space.high).astype(np.float32)
            _, r, term, trunc, info = env.step(a)
            total, done, k = total + r, term or trunc, k + 1
            assert set(info["reward_terms"]) == TERMS
            assert r == pytest.approx(
                -sum(
                    w * info["reward_terms"][t]
                    for t, w in (("formation_error", 1), ("overlaps", 10), ("guard_interventions", 1))
                )
            )
        totals[policy] = total
        if policy == "scripted":  # the same robot path as `formationlab run fig5.1a --seed 3`
            np.testing.assert_allclose(env.core.poses[1], run.poses[k, 1], atol=1e-6)
    assert totals["scripted"] > totals["random"]


def test_overlaps_and_guard_are_counted():
    env = FormationEnv("fig5.8a", t_final=2.0)
    env.reset(seed=1)
    env.core.poses[1, :2] = env.core.poses[0, :2]  # two vehicles on one spot
    env.core._scripted()
    assert env.core.reward_terms(0)["overlaps"] >= 1


def test_robot_must_be_driven_by_the_controller():
    with pytest.raises(ValueError, match="robot = 0"):
        FormationEnv("fig5.1a", robot=0)  # the leader-follower leader follows its path


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_registered_env_is_made_by_id_and_passes_the_checker():
    import formationlab.envs

    env = gymnasium.make(formationlab.envs.ENV_ID, scenario="fig5.1a", t_final=2.0)
    assert env.spec is not None
    assert env.spec.id == "formationlab/Formation-v0"
    assert isinstance(env.unwrapped, FormationEnv)
    assert env.unwrapped.robot == 1
    assert env.unwrapped.core.scenario.name == "fig5.1a"
    check_env(env, skip_render_check=True)  # through gymnasium's wrappers
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=3)
    direct = FormationEnv("fig5.1a", t_final=2.0)
    np.testing.assert_array_equal(obs, direct.reset(seed=3)[0])  # the same env as the class gives
    assert formationlab.envs.register()  # a second registration is harmless


def test_gymnasium_make_imports_the_package_itself():
    """Without importing formationlab first, ``module:id`` registers and makes the env (a fresh process)."""
    import subprocess
    import sys

    code = (
        "import sys, gymnasium\n"
        "assert 'formationlab' not in sys.modules\n"
        "env_id = 'formationlab.envs:formationlab/Formation-v0'\n"
        "env = gymnasium.make(env_id, scenario='fig5.8a', t_final=1.0)\n"
        "obs, _ = env.reset(seed=1)\n"
        "print(type(env.unwrapped).__name__, obs.shape)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "FormationEnv (12,)"
