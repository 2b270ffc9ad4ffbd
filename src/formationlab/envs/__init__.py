"""Learning environments on formationlab's scenarios (the ``[gym]`` extra: gymnasium, pettingzoo).

* :class:`FormationEnv`: a Gymnasium environment in which one robot is driven by the agent and the others
  by the scenario's own controller (``fl.controller_for``).
* :class:`FormationParallelEnv`: a PettingZoo ParallelEnv in which every robot that the scenario's
  controller would drive (a leader-follower run's followers, a swarm run's vehicles) is an agent.

Both step the scenario's controller by hand, as the README's "Architecture" shows, starting from the
poses that ``fl.Simulation`` would start from. Observation of robot ``i`` (float32): its pose relative to
its slot in its own frame ``(dx, dy, dtheta)``, then ``(dx, dy, dtheta)`` of its nearest neighbours
(zeros where there are fewer). Action: ``(v, omega)`` within the scenario's bounds. Reward:
``-(formation_error + overlap_weight * overlaps + guard_weight * guard)``, each term named in
``info["reward_terms"]``.
"""

from formationlab.envs.core import FormationCore, RewardWeights

__all__ = ["FormationCore", "FormationEnv", "FormationParallelEnv", "RewardWeights"]


def __getattr__(name: str) -> object:
    """The environments import gymnasium or pettingzoo only when asked for."""
    if name == "FormationEnv":
        from formationlab.envs.gym import FormationEnv

        return FormationEnv
    if name == "FormationParallelEnv":
        from formationlab.envs.parallel import FormationParallelEnv

        return FormationParallelEnv
    raise AttributeError(name)
