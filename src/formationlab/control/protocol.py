"""The Controller protocol: what every controller of formationlab implements.

A controller owns its state (slot assignment, warm starts, tuner memory, its random stream). It is reset
with the robots' poses and then stepped with the time and the current poses; it returns the commands to
apply over the next control period and a :class:`StepRecord` of what it did. Fed the same poses in the
same order, a controller returns the same commands, so a simulation, a test, a live robot loop or a
Gymnasium environment can drive it alike::

    ctrl = formationlab.controller_for(scenario, seed=3)
    ctrl.reset(poses)                  # (N, 3)
    for k in range(n_steps):
        cmd, rec = ctrl.step(k * ctrl.dt, poses)   # cmd (N, 2): (v, omega) after safety and bounds
        poses = my_robots.apply(cmd)

Robot ``i``'s command is row ``i``; a command is ``(v, omega)`` [m/s, rad/s].
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

from formationlab._typing import BoolArray, FloatArray

__all__ = ["STATE_CHANNELS", "Controller", "Event", "StepRecord"]

#: Channels of a :class:`StepRecord` that describe the state at ``t`` (recorded at every sample, the
#: last one included); the others describe the step ``[t, t + dt)``.
STATE_CHANNELS: tuple[str, ...] = ("errors", "margin", "slots", "tree_slots")


@dataclass(frozen=True)
class Event:
    """Something that happened at time ``t`` to some robots (a freeze, a release, a reassignment).

    ``kind`` is the event's type (``freeze``, ``unfreeze``, ``deadlock``, ``starvation``, ``release``,
    ``release_end``, ``reassign``, ``duplicate_slot``); ``data`` holds extra fields (``blocker``, ``slot``).
    """

    t: float
    kind: str
    robots: tuple[int, ...]
    data: Mapping[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        """The JSON form written to ``events.json``: ``{"t", "type", "robots", **data}``."""
        return {"t": self.t, "type": self.kind, "robots": list(self.robots), **self.data}


@dataclass(frozen=True)
class StepRecord:
    """What a controller did in one step. Arrays have one row per robot; ``None``: not produced.

    Attributes
    ----------
    t : float
    nominal : ndarray, shape (N, 2)
        The commands the control law proposed, before the safety filter and the bounds.
    saturated : ndarray of bool, shape (N, 2)
        Where an actuator bound changed ``v`` or ``omega``.
    frozen, released : ndarray of bool, shape (N,)
        Held by the safety filter (the chapter's freeze (4.15)), or reversing in a dead-lock release (4.16).
    events : tuple of Event
    errors : ndarray, shape (N, 3), optional
        Leader-follower: ``e_x, e_y, e_theta`` (2.6) against each robot's parent (NaN for the leader).
    margin : ndarray, shape (N,), optional
        Leader-follower: zero-dynamics margin ``J - |omega_i L|`` of (2.18).
    lam : ndarray, shape (N, 2), optional
        Leader-follower: the attenuation rates used over the step.
    tune_fallback : ndarray of bool, shape (N,), optional
    tune_fitness : ndarray, shape (N,), optional
    slots : ndarray, shape (N, 2), optional
        Swarm: each robot's assigned virtual robot at ``t``.
    leader_command : ndarray, shape (2,), optional
        Leader-follower: the path's command to the leader over the step (before the bounds).
    guarded : ndarray of bool, shape (N,), optional
        Robots whose command the hard guard changed (slowed, turned in place or stopped) over the step.
    tree_slots : ndarray, shape (N, 2), optional
        Leader-follower with a world-triggered change: the slots of the tree held at ``t``, in the
        leader's frame (docs/theory.md §13).
    """

    t: float
    nominal: FloatArray
    saturated: BoolArray
    frozen: BoolArray
    released: BoolArray
    events: tuple[Event, ...] = ()
    errors: FloatArray | None = None
    margin: FloatArray | None = None
    lam: FloatArray | None = None
    tune_fallback: BoolArray | None = None
    tune_fitness: FloatArray | None = None
    slots: FloatArray | None = None
    leader_command: FloatArray | None = None
    guarded: BoolArray | None = None
    tree_slots: FloatArray | None = None

    def channels(self) -> dict[str, np.ndarray[Any, Any]]:
        """The recorded channels of this step by name (``None`` fields left out)."""
        names = (
            "saturated",
            "frozen",
            "released",
            "errors",
            "margin",
            "lam",
            "tune_fallback",
            "tune_fitness",
            "slots",
            "guarded",
            "tree_slots",
        )
        return {n: v for n in names if (v := getattr(self, n)) is not None}


@runtime_checkable
class Controller(Protocol):
    """A controller for ``N`` robots: ``reset(poses)``, then ``step(t, poses) -> (commands, record)``.

    Attributes
    ----------
    dt : float
        The control period [s]: each command is held over ``[t, t + dt)``.
    kind : str
        ``"leader-follower"`` or ``"swarm"`` (the result's channels depend on it).
    """

    dt: float
    kind: str

    def reset(self, poses: ArrayLike) -> None:
        """Start from poses ``(N, 3)``: clear the state and (for the swarm) assign the slots."""
        ...

    def step(self, t: float, poses: ArrayLike) -> tuple[FloatArray, StepRecord]:
        """Commands ``(N, 2)`` to apply over ``[t, t + dt)`` (after safety and bounds), and the record."""
        ...
