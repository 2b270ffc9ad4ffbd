"""The SafetyFilter seam: nominal commands in, safe commands and events out.

A controller's law proposes nominal commands; a safety filter disposes. Every filter maps

    (t, poses (N, 3), nominal commands (N, 2), SafetyContext) -> SafetyOutcome

and keeps whatever state it needs between steps (the chapter's release list, for one). The chapter's
collision freeze and dead-lock release (4.11)-(4.16) is
:class:`~formationlab.control.safety.freeze.FreezeFilter` (``[safety] method = "freeze"``);
:class:`PassThrough` (``"none"``) passes the commands through. Another strategy (velocity obstacles,
barrier functions, a hard guard) is one more class with these two methods.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

from formationlab._typing import BoolArray, FloatArray
from formationlab.control.protocol import Event

__all__ = ["PassThrough", "SafetyContext", "SafetyFilter", "SafetyOutcome"]


@dataclass(frozen=True)
class SafetyContext:
    """What a filter may use besides the poses and the commands.

    Attributes
    ----------
    footprints : ndarray, shape (N, 2)
        Each vehicle's length and width [m].
    slot_distance : ndarray, shape (N,), optional
        Each robot's distance to its slot (``f_i`` of (4.13)), for filters whose radius grows with it.
    """

    footprints: FloatArray
    slot_distance: FloatArray | None = None


@dataclass(frozen=True)
class SafetyOutcome:
    """A filter's answer: the safe commands ``(N, 2)``, who is held or reversing, and the events.

    ``changed`` (the guard's): the robots whose command this filter altered.
    """

    commands: FloatArray
    frozen: BoolArray
    released: BoolArray
    events: tuple[Event, ...] = ()
    block: BoolArray | None = field(default=None, compare=False)
    changed: BoolArray | None = None


@runtime_checkable
class SafetyFilter(Protocol):
    """Maps nominal commands to safe ones; ``reset(n)`` before the first step of a run."""

    def reset(self, n_robots: int) -> None:
        """Forget everything: a new run of ``n_robots`` robots starts."""
        ...

    def filter(self, t: float, poses: ArrayLike, nominal: ArrayLike, context: SafetyContext) -> SafetyOutcome:
        """Safe commands for the step ``[t, t + dt)``."""
        ...


class PassThrough:
    """``[safety] method = "none"``: the nominal commands unchanged (the chapter's leader-follower law)."""

    def reset(self, n_robots: int) -> None:
        """Nothing to forget."""

    def filter(self, t: float, poses: ArrayLike, nominal: ArrayLike, context: SafetyContext) -> SafetyOutcome:
        """The nominal commands, nobody held."""
        cmd = np.array(nominal, dtype=float)
        none = np.zeros(cmd.shape[0], dtype=bool)
        return SafetyOutcome(commands=cmd, frozen=none, released=none.copy())
