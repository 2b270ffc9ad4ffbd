"""The stepping, observations and rewards that both environments share (no gymnasium needed)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from formationlab._typing import FloatArray
from formationlab.core.models import unicycle_step
from formationlab.scenarios import SwarmScenario, load_scenario
from formationlab.sim.simulation import Simulation

#: Largest absolute value of an observation entry [m or rad]; farther neighbours are clipped to it.
OBS_LIMIT = 1.0e4


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the reward's terms: ``-(formation_error + overlaps * w_o + guard * w_g)``."""

    overlaps: float = 10.0
    guard: float = 1.0


def _wrap(a: FloatArray) -> FloatArray:
    return np.asarray((a + np.pi) % (2 * np.pi) - np.pi)


class FormationCore:
    """A scenario stepped by hand: the scripted commands of every robot, some replaced by actions.

    Parameters
    ----------
    scenario : str or scenario
        A built-in name, a TOML path, or a loaded scenario.
    neighbours : int
        Neighbours in each observation (nearest first).
    t_final : float, optional
        Episode length [s] (default: the scenario's).
    weights : RewardWeights
    """

    def __init__(
        self,
        scenario: Any,
        *,
        neighbours: int = 3,
        t_final: float | None = None,
        weights: RewardWeights | None = None,
    ) -> None:
        self.scenario = load_scenario(scenario) if isinstance(scenario, str) else scenario
        self.swarm = isinstance(self.scenario, SwarmScenario)
        self.t_final = float(self.scenario.t_final if t_final is None else t_final)
        self.weights = RewardWeights() if weights is None else weights
        sim = Simulation(self.scenario, None, t_final=self.t_final)
        self.n_robots = int(sim.start.shape[0])
        self.dt = float(sim.dt)
        self.max_steps = max(1, round(self.t_final / self.dt))
        self.neighbours = max(0, min(int(neighbours), self.n_robots - 1))
        #: Robots the scenario's controller drives (the leader-follower leader follows its path).
        self.drivable = tuple(range(self.n_robots)) if self.swarm else tuple(range(1, self.n_robots))
        if self.swarm:
            p = self.scenario.params
            self.low, self.high = np.array([-p.v_rev, -p.omega_max]), np.array([p.v_max, p.omega_max])
        else:
            b = self.scenario.bounds
            self.low = np.array([max(b.v_min, -5.0), -min(b.omega_max, 5.0)])
            self.high = np.array([min(b.v_max, 5.0), min(b.omega_max, 5.0)])
        foot = np.asarray(sim.footprints, dtype=float)
        self.radius = 0.5 * np.max(foot, axis=1) if foot.size else np.zeros(self.n_robots)
        self.obs_size = 3 * (1 + self.neighbours)

    def reset(self, seed: int | None) -> None:
        """Start an episode from the poses ``formationlab run --seed SEED`` starts from."""
        sim = Simulation(self.scenario, seed, t_final=self.t_final)
        self.ctrl = sim.controller
        self.poses = np.array(sim.start, dtype=float)
        self.ctrl.reset(self.poses)
        self.k = 0
        self._scripted()

    def _scripted(self) -> None:
        """The controller's commands and record for the current poses (what a robot would be told)."""
        self.commands, self.record = self.ctrl.step(self.k * self.dt, self.poses)

    def slot_offsets(self) -> FloatArray:
        """Pose of each robot relative to its slot, in its own frame, shape (N, 3)."""
        rec = self.record
        if not self.swarm and rec.errors is not None:
            errors: FloatArray = np.nan_to_num(np.asarray(rec.errors, dtype=float))
            return errors
        out = np.zeros((self.n_robots, 3))
        if rec.slots is not None:
            slots = np.asarray(rec.slots, dtype=float)
            d = slots[:, :2] - self.poses[:, :2]
            c, s = np.cos(self.poses[:, 2]), np.sin(self.poses[:, 2])
            out[:, 0], out[:, 1] = c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]
            if slots.shape[1] > 2:
                out[:, 2] = _wrap(slots[:, 2] - self.poses[:, 2])
        return out

    def observe(self, i: int) -> np.ndarray[Any, np.dtype[np.float32]]:
        """Observation of robot ``i`` (see the package docstring)."""
        rel = self.slot_offsets()[i]
        d = self.poses[:, :2] - self.poses[i, :2]
        dist = np.hypot(d[:, 0], d[:, 1])
        dist[i] = np.inf
        near = np.argsort(dist, kind="stable")[: self.neighbours]
        c, s = np.cos(self.poses[i, 2]), np.sin(self.poses[i, 2])
        nb = np.column_stack(
            [
                c * d[near, 0] + s * d[near, 1],
                -s * d[near, 0] + c * d[near, 1],
                _wrap(self.poses[near, 2] - self.poses[i, 2]),
            ]
        )
        obs = np.concatenate([rel, nb.ravel()])
        out: np.ndarray[Any, np.dtype[np.float32]] = np.clip(
            np.nan_to_num(obs), -OBS_LIMIT, OBS_LIMIT
        ).astype(np.float32)
        return out

    def advance(self, actions: dict[int, FloatArray]) -> None:
        """Apply the actions (clipped to the bounds) in place of the scripted commands; one step."""
        cmd = np.array(self.commands, dtype=float)
        for i, a in actions.items():
            cmd[i] = np.clip(np.asarray(a, dtype=float), self.low, self.high)
        self.poses = unicycle_step(self.poses, cmd, self.dt)
        self.k += 1
        self._scripted()

    def reward_terms(self, i: int) -> dict[str, float]:
        """The named terms of robot ``i``'s reward after the last step."""
        rel = self.slot_offsets()[i]
        dist = np.hypot(*(self.poses[:, :2] - self.poses[i, :2]).T)
        touching = dist < self.radius + self.radius[i]
        touching[i] = False
        guarded = self.record.guarded
        return {
            "formation_error": float(np.hypot(rel[0], rel[1])),
            "overlaps": float(np.count_nonzero(touching & (self.radius + self.radius[i] > 0))),
            "guard_interventions": float(bool(guarded[i])) if guarded is not None else 0.0,
        }

    def reward(self, terms: dict[str, float]) -> float:
        """``-(formation_error + overlaps * w_o + guard * w_g)``."""
        w = self.weights
        return -(
            terms["formation_error"] + w.overlaps * terms["overlaps"] + w.guard * terms["guard_interventions"]
        )

    @property
    def truncated(self) -> bool:
        """The episode has reached ``t_final``."""
        return self.k >= self.max_steps
