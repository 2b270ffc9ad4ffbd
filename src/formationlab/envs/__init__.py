"""Learning environments on formationlab's scenarios (the ``[gym]`` extra: gymnasium, pettingzoo).

``gym.py`` holds :class:`FormationEnv`, a Gymnasium environment in which one robot is driven by the agent
and the others by the scenario's own controller (``fl.controller_for``); ``parallel.py``
:class:`FormationParallelEnv`, a PettingZoo ParallelEnv whose agents are the robots that controller would
drive (a leader-follower run's followers, a swarm run's vehicles); ``core.py`` what both share
(``FormationCore``: the start poses of ``fl.Simulation``, the stepping, observations and rewards, with
``RewardWeights``). Observation of robot ``i`` (float32): its pose relative to its slot in its own frame
``(dx, dy, dtheta)``, then that of its nearest neighbours; action ``(v, omega)`` within the scenario's
bounds; reward ``-(formation_error + overlap_weight * overlaps + guard_weight * guard)``, each term named
in ``info["reward_terms"]`` (docs/envs.md). A reward term or an observation entry is added in ``core.py``;
tests/envs/test_envs.py runs both environments through their libraries' checkers.

Importing this package registers :class:`FormationEnv` with Gymnasium as :data:`ENV_ID` (Gymnasium 1.x
loads no plugin entry points): ``gymnasium.make("formationlab.envs:formationlab/Formation-v0")`` imports it.
"""

from typing import TYPE_CHECKING

from formationlab.envs.core import FormationCore, RewardWeights

if TYPE_CHECKING:
    from formationlab.envs.gym import FormationEnv
    from formationlab.envs.parallel import FormationParallelEnv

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
