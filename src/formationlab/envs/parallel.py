"""A PettingZoo ParallelEnv: every robot the scenario's controller drives is an agent."""

from __future__ import annotations

import functools
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv  # type: ignore[import-untyped]

from formationlab.envs.core import OBS_LIMIT, FormationCore, RewardWeights


class FormationParallelEnv(ParallelEnv):  # type: ignore[misc]
    """All robots at once: agents ``robot_0 .. robot_{N-1}`` (a leader-follower leader stays scripted).

    An agent missing from the actions of a step keeps its scripted command. Parameters as
    :class:`formationlab.envs.FormationEnv` (without ``robot``).
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": [], "name": "formationlab_v0"}

    def __init__(
        self,
        scenario: Any = "fig5.8a",
        *,
        neighbours: int = 3,
        t_final: float | None = None,
        weights: RewardWeights | None = None,
    ) -> None:
        self.core = FormationCore(scenario, neighbours=neighbours, t_final=t_final, weights=weights)
        self.possible_agents = [f"robot_{i}" for i in self.core.drivable]
        self.agents: list[str] = []
        self._index = dict(zip(self.possible_agents, self.core.drivable, strict=True))
        self.render_mode = None

    @functools.cache  # noqa: B019 - one space object per agent, as PettingZoo expects
    def observation_space(self, agent: str) -> spaces.Box:
        """Relative pose to the slot and to the nearest neighbours (float32)."""
        return spaces.Box(-OBS_LIMIT, OBS_LIMIT, (self.core.obs_size,), dtype=np.float32)

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> spaces.Box:
        """``(v, omega)`` within the scenario's bounds."""
        return spaces.Box(
            self.core.low.astype(np.float32), self.core.high.astype(np.float32), dtype=np.float32
        )

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        """Start from the poses of ``formationlab run SCENARIO --seed SEED``."""
        self.core.reset(seed)
        self.agents = list(self.possible_agents)
        return {a: self.core.observe(self._index[a]) for a in self.agents}, {
            a: {"t": 0.0} for a in self.agents
        }

    def scripted_actions(self) -> dict[str, np.ndarray[Any, Any]]:
        """What the scenario's controller would command every agent now (a baseline policy)."""
        c = np.clip(self.core.commands, self.core.low, self.core.high).astype(np.float32)
        return {a: c[self._index[a]] for a in self.agents}

    def step(self, actions: dict[str, Any]) -> tuple[dict[str, Any], ...]:
        """One step of every robot; returns observations, rewards, terminations, truncations, infos."""
        self.core.advance({self._index[a]: np.asarray(v, dtype=float) for a, v in actions.items()})
        t = self.core.k * self.core.dt
        obs, rewards, infos = {}, {}, {}
        for a in self.agents:
            i = self._index[a]
            terms = self.core.reward_terms(i)
            obs[a], rewards[a], infos[a] = (
                self.core.observe(i),
                self.core.reward(terms),
                {"t": t, "reward_terms": terms},
            )
        done = self.core.truncated
        terminations = dict.fromkeys(self.agents, False)
        truncations = dict.fromkeys(self.agents, done)
        if done:
            self.agents = []
        return obs, rewards, terminations, truncations, infos
