"""A Gymnasium loop on formationlab's environment: a random policy, then a linear policy by random search.

``import formationlab.envs`` registers ``formationlab/Formation-v0``, so ``gymnasium.make`` builds it
(docs/envs.md). The agent drives follower 1 of ``fig5.1a``; the scenario's controller drives the others.
Its observation starts with the follower's tracking errors ``(e_x, e_y, e_theta)``; the action is
``(v, omega)``; the reward is minus the distance to the slot (plus penalties, ``info["reward_terms"]``).

The policy ``action = b + W @ obs[:3]`` starts at zero and is improved by hill climbing: perturb the
parameters, keep the perturbation if an episode's return improves. A few seconds of training take it
from worse than random to the return of the scripted controller (the chapter's law) or better, on this
one start and episode length: it is tuned to them, and has seen no other.

Run from the repository root: ``python examples/gym_training_loop.py`` (about ten seconds).
"""

import gymnasium
import numpy as np

import formationlab.envs  # noqa: F401  (registers formationlab/Formation-v0)

SEED = 1
ITERATIONS = 25


def episode(env: gymnasium.Env, policy) -> float:
    """Return of one episode from the start poses of seed ``SEED``."""
    obs, _ = env.reset(seed=SEED)
    total, done = 0.0, False
    while not done:
        obs, reward, terminated, truncated, _ = env.step(policy(obs))
        total += float(reward)
        done = terminated or truncated
    return total


def linear(params: np.ndarray, low: np.ndarray, high: np.ndarray):
    """``obs -> clip(b + W @ obs[:3])`` with ``params = [b (2), W (2 x 3)]``."""
    b, w = params[:2], params[2:].reshape(2, 3)
    return lambda obs: np.clip(b + w @ obs[:3], low, high).astype(np.float32)


if __name__ == "__main__":
    env = gymnasium.make("formationlab/Formation-v0", scenario="fig5.1a", t_final=6.0)
    low, high = env.action_space.low, env.action_space.high
    rng = np.random.default_rng(0)

    random_return = episode(env, lambda obs: rng.uniform(low, high).astype(np.float32))
    scripted_return = episode(env, lambda obs: env.unwrapped.scripted_action())
    best = np.zeros(8)
    start_return = best_return = episode(env, linear(best, low, high))
    for k in range(ITERATIONS):
        trial = best + rng.normal(0.0, 0.3, best.shape)
        ret = episode(env, linear(trial, low, high))
        if ret > best_return:
            best, best_return = trial, ret
        if k % 5 == 4:
            print(f"iteration {k + 1:2d}: best return {best_return:8.1f}")
    print(f"random policy            return {random_return:8.1f}")
    print(f"linear policy, untrained return {start_return:8.1f}")
    print(f"linear policy, trained   return {best_return:8.1f}  (b, W = {np.round(best, 2).tolist()})")
    print(f"scripted (the chapter's) return {scripted_return:8.1f}")
    assert best_return > start_return
    assert best_return > random_return
    print("gym training loop: OK")
