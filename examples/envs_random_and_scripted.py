"""A random and a scripted policy in formationlab's Gymnasium and PettingZoo environments (no training).

Run: ``pip install -e '.[gym]' && python examples/envs_random_and_scripted.py``
"""

import numpy as np

from formationlab.envs import FormationEnv, FormationParallelEnv


def episode(env: FormationEnv, policy: str, seed: int = 1) -> float:
    """Total reward of one episode; ``policy`` is "random" or "scripted" (the scenario's own controller)."""
    rng = np.random.default_rng(seed)
    _, info = env.reset(seed=seed)
    total, done = 0.0, False
    while not done:
        if policy == "scripted":
            action = env.scripted_action()
        else:
            action = rng.uniform(env.action_space.low, env.action_space.high).astype(np.float32)
        _, reward, terminated, truncated, info = env.step(action)
        total, done = total + reward, terminated or truncated
    print(f"{policy:8s} total reward {total:9.1f}; last terms {info['reward_terms']}")
    return total


if __name__ == "__main__":
    env = FormationEnv("fig5.1a", robot=2, t_final=20.0)  # follower 2 is the agent, the others scripted
    for policy in ("random", "scripted"):
        episode(env, policy)
    penv = FormationParallelEnv("fig5.8a", t_final=10.0)  # every vehicle an agent
    obs, infos = penv.reset(seed=1)
    while penv.agents:
        obs, rewards, terms, truncs, infos = penv.step(penv.scripted_actions())
    print(
        f"parallel, scripted: {len(rewards)} agents, mean last reward {np.mean(list(rewards.values())):.2f}"
    )
