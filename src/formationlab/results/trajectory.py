"""The one result container: a recorded run with common channels and per-controller channels."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from formationlab._typing import FloatArray

__all__ = ["Trajectory"]


@dataclass(frozen=True)
class Trajectory:
    """Everything one run recorded; ``T`` samples, ``N`` robots.

    Common to every run: ``t`` (T,), ``poses`` (T, N, 3), ``commands`` (T - 1, N, 2) (the ``(v, omega)``
    applied over ``[t_k, t_k+1)``; for ``integrator = "rk4"`` sampled at ``t_k``), ``footprints`` (N, 2)
    (vehicle length and width), and ``events``. The controller's own channels are in ``channels``, by
    name (``result["errors"]``):

    * leader-follower: ``errors`` (T, N, 3) ``e_x, e_y, e_theta`` (2.6), ``margin`` (T, N) of (2.18),
      ``saturated`` (T - 1, N, 2), ``lam`` (T - 1, N, 2), ``tune_fallback`` and ``tune_fitness``
      (T - 1, N), and the static ``parent`` (N,), ``offsets`` (N, 4), ``slots`` (N, 2) (in the leader's
      frame) and ``segments`` (S, 3) (the leader path);
    * swarm: ``slots`` (T, N, 2) (each vehicle's virtual vehicle), ``frozen``, ``released`` (T - 1, N),
      ``saturated``, and the static ``assignment`` (N,) and ``slot_speeds`` (N,).

    ``meta`` holds what is not an array: ``controller`` (``"leader-follower"`` or ``"swarm"``) and the
    settings the summary needs (``tolerance``; ``radius``, ``v_max``, ``site``, ``omega_max``), plus
    run information such as the tuning mode.
    """

    scenario: str
    seed: int | None
    dt: float
    t: FloatArray
    poses: FloatArray
    commands: FloatArray
    footprints: FloatArray
    channels: Mapping[str, np.ndarray[Any, Any]] = field(default_factory=dict)
    events: list[dict[str, Any]] = field(default_factory=list)
    meta: dict[str, Any] = field(default_factory=dict, compare=False)
    #: Metrics derived from the arrays, computed once and shared (the summary's and the claims').
    memo: dict[str, Any] = field(default_factory=dict, init=False, repr=False, compare=False)

    def __getitem__(self, name: str) -> np.ndarray[Any, Any]:
        """A channel by name; KeyError names the channels this run has."""
        try:
            return self.channels[name]
        except KeyError:
            raise KeyError(
                f"no channel {name!r} in this run; it has {', '.join(sorted(self.channels))}"
            ) from None

    def __contains__(self, name: object) -> bool:
        return name in self.channels

    @property
    def controller(self) -> str:
        """``"leader-follower"`` or ``"swarm"``."""
        return str(self.meta.get("controller", "leader-follower"))

    @property
    def n_robots(self) -> int:
        """Number of robots (the leader included)."""
        return int(self.poses.shape[1])

    @property
    def position_error(self) -> FloatArray:
        """Norm of ``(e_x, e_y)``, shape (T, N); NaN for the leader (leader-follower runs)."""
        e = self["errors"]
        out: FloatArray = np.hypot(e[..., 0], e[..., 1])
        return out

    def world_slots(self) -> FloatArray:
        """Every robot's slot in the world frame, shape (T, N, 2).

        Swarm runs record them; for leader-follower runs they follow from the leader's actual pose and the
        slots in its frame (docs/theory.md §4.1).
        """
        slots = self["slots"]
        if slots.ndim == 3:
            return np.asarray(slots, dtype=float)
        lead = self.poses[:, 0]
        c, s = np.cos(lead[:, 2])[:, None], np.sin(lead[:, 2])[:, None]
        x = lead[:, 0, None] + slots[:, 0] * c - slots[:, 1] * s
        y = lead[:, 1, None] + slots[:, 0] * s + slots[:, 1] * c
        return np.stack([x, y], axis=-1)

    def slot_error(self) -> FloatArray:
        """Distance of each robot from its slot, shape (T, N)."""
        d = self.poses[..., :2] - self.world_slots()
        return np.hypot(d[..., 0], d[..., 1])

    @property
    def slot_distance(self) -> FloatArray:
        """The same as :meth:`slot_error` (the swarm's name for it)."""
        return self.slot_error()
