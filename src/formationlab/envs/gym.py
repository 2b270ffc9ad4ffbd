"""A Gymnasium environment: the agent drives one robot, the scenario's controller the others."""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from formationlab.envs.core import OBS_LIMIT, FormationCore, RewardWeights


class FormationEnv(gymnasium.Env[np.ndarray[Any, Any], np.ndarray[Any, Any]]):
    """One robot among scripted others.

    Parameters
    ----------
    scenario : str or scenario
        Built-in name (default ``"fig5.8a"``), TOML path or loaded scenario.
    robot : int, optional
        The robot the agent drives (default: the first the controller drives: 1 for a leader-follower
        run, 0 for a swarm run).
    neighbours, t_final, weights
        As :class:`formationlab.envs.FormationCore`.
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012 - as gymnasium.Env declares it

    def __init__(
        self,
        scenario: Any = "fig5.8a",
        *,
        robot: int | None = None,
        neighbours: int = 3,
        t_final: float | None = None,
        weights: RewardWeights | None = None,
    ) -> None:
        self.core = FormationCore(scenario, neighbours=neighbours, t_final=t_final, weights=weights)
        self.robot = self.core.drivable[0] if robot is None else int(robot)
        if self.robot not in self.core.drivable:
            raise ValueError(
                f"robot = {robot}: allowed {list(self.core.drivable)} (robots the controller drives)"
            )
        self.observation_space = spaces.Box(-OBS_LIMIT, OBS_LIMIT, (self.core.obs_size,), dtype=np.float32)
        self.action_space = spaces.Box(
            self.core.low.astype(np.float32), self.core.high.astype(np.float32), dtype=np.float32
        )

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray[Any, Any], dict[str, Any]]:
        """Start from the poses of ``formationlab run SCENARIO --seed SEED`` (the scenario's seed if None)."""
        super().reset(seed=seed)
        self.core.reset(seed)
        return self.core.observe(self.robot), {"t": 0.0}

    def scripted_action(self) -> np.ndarray[Any, Any]:
        """What the scenario's controller would command the agent's robot now (a baseline policy)."""
        a: np.ndarray[Any, Any] = np.clip(self.core.commands[self.robot], self.core.low, self.core.high)
        return a.astype(np.float32)

    def step(
        self, action: np.ndarray[Any, Any]
    ) -> tuple[np.ndarray[Any, Any], float, bool, bool, dict[str, Any]]:
        """Apply ``(v, omega)`` to the agent's robot for one step; the others follow the controller."""
        self.core.advance({self.robot: np.asarray(action, dtype=float)})
        terms = self.core.reward_terms(self.robot)
        info = {"t": self.core.k * self.core.dt, "reward_terms": terms}
        return self.core.observe(self.robot), self.core.reward(terms), False, self.core.truncated, info
