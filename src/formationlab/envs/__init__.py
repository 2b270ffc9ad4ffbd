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

Importing this package registers :class:`FormationEnv` with Gymnasium (when it is installed) as
:data:`ENV_ID`, so ``gymnasium.make("formationlab/Formation-v0", scenario="fig5.1a")`` works after
``import formationlab.envs``; ``gymnasium.make("formationlab.envs:formationlab/Formation-v0")`` imports
it first. (Gymnasium 1.x loads no plugin entry points, so there is no registration without an import.)
"""

from formationlab.envs.core import FormationCore, RewardWeights

__all__ = ["ENV_ID", "FormationCore", "FormationEnv", "FormationParallelEnv", "RewardWeights", "register"]

#: The Gymnasium id of :class:`FormationEnv`; its keyword arguments are ``gymnasium.make``'s.
ENV_ID = "formationlab/Formation-v0"


def register() -> bool:
    """Register :data:`ENV_ID` with Gymnasium once; False when gymnasium is not installed."""
    try:
        import gymnasium
    except ImportError:
        return False
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point="formationlab.envs.gym:FormationEnv")
    return True


def __getattr__(name: str) -> object:
    """The environments import gymnasium or pettingzoo only when asked for."""
    if name == "FormationEnv":
        from formationlab.envs.gym import FormationEnv

        return FormationEnv
    if name == "FormationParallelEnv":
        from formationlab.envs.parallel import FormationParallelEnv

        return FormationParallelEnv
    raise AttributeError(name)


register()
