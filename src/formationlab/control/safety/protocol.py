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

from formationlab._typing import BoolArray, FloatArray, IntArray
from formationlab.control.protocol import Event

__all__ = ["Blocking", "PassThrough", "SafetyContext", "SafetyFilter", "SafetyOutcome", "build"]


@dataclass(frozen=True)
class Blocking:
    """Who blocks whom, as a neighbour list: robot ``i`` is blocked by ``indices[indptr[i]:indptr[i + 1]]``.

    The compressed-row form of the blocking relation (memory O(N + pairs), never N x N); each row's
    blockers are sorted. ``block[i, j]`` reads one entry, :meth:`toarray` gives the dense matrix for
    small groups and tests.
    """

    n: int
    indptr: IntArray
    indices: IntArray

    @classmethod
    def from_pairs(cls, n: int, i: IntArray, j: IntArray) -> Blocking:
        """From the pairs ``(i, j)``, ``j`` blocks ``i``, sorted by ``i`` and then ``j``."""
        indptr = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(np.bincount(i, minlength=n), out=indptr[1:])
        return cls(n, indptr, np.asarray(j, dtype=np.int64))

    @classmethod
    def from_dense(cls, block: ArrayLike) -> Blocking:
        """From a boolean matrix ``B[i, j]`` (j blocks i)."""
        b = np.asarray(block, dtype=bool)
        i, j = np.nonzero(b)
        return cls.from_pairs(b.shape[0], i.astype(np.int64), j.astype(np.int64))

    @property
    def nnz(self) -> int:
        """Number of (blocked, blocker) pairs."""
        return int(self.indices.size)

    def row(self, i: int) -> IntArray:
        """The blockers of robot ``i``, sorted."""
        return self.indices[self.indptr[i] : self.indptr[i + 1]]

    def rows(self) -> IntArray:
        """The blocked robot of each pair (parallel to :attr:`indices`)."""
        return np.repeat(np.arange(self.n, dtype=np.int64), np.diff(self.indptr))

    def blocked(self) -> BoolArray:
        """Whether each robot has a blocker, shape (n,)."""
        out: BoolArray = np.diff(self.indptr) > 0
        return out

    def __getitem__(self, key: tuple[int, int]) -> bool:
        i, j = key
        r = self.row(int(i))
        k = int(np.searchsorted(r, j))
        return bool(k < r.size and r[k] == j)

    def toarray(self) -> BoolArray:
        """The dense matrix ``B[i, j]`` (for small groups and tests)."""
        out = np.zeros((self.n, self.n), dtype=bool)
        out[self.rows(), self.indices] = True
        return out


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
    block: Blocking | None = field(default=None, compare=False)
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


def build(settings: object) -> PassThrough:
    """``[safety] method = "none"`` (:mod:`~formationlab.control.safety.methods`): :class:`PassThrough`."""
    return PassThrough()
