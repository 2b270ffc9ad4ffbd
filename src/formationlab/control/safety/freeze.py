"""Collision avoidance and dead-lock release of section 4.3 (eqs. (4.11)-(4.16); docs/theory.md §8.6, §8.7).

Robot ``i`` is blocked by robot ``j`` when ``|p_j - p_i| < s_safe L_v + k_f f_i`` (4.11), (4.14), with
``f_i`` its distance to its slot (4.13), and ``j`` lies inside the cone ``|bearing| < pi/3`` ahead of it
(4.12). The bearing is taken relative to robot ``i``'s heading (the corrected reading, erratum E12) or, as
printed, absolute. A blocked robot is frozen (4.15). A dead-lock is a mutual pair (4.16); as extensions
beyond the chapter, cycles of any length in the wait-for graph and starvation (frozen too long) are
released as well.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from formationlab._typing import FloatArray
from formationlab.control.protocol import Event
from formationlab.control.safety.protocol import Blocking, SafetyContext, SafetyOutcome
from formationlab.core.geometry import wrap_angle
from formationlab.core.neighbours import candidate_pairs

if TYPE_CHECKING:
    from formationlab.control.safety.methods import SafetySettings

__all__ = [
    "BEARINGS",
    "FreezeFilter",
    "FreezeRules",
    "SafetyParams",
    "blocking_graph",
    "blocking_pairs",
    "build",
    "deadlocked",
]

Bearing = Literal["relative", "absolute"]
BEARINGS: tuple[str, ...] = ("relative", "absolute")


@dataclass(frozen=True)
class SafetyParams:
    """Constants of (4.14) and of the release.

    Attributes
    ----------
    vehicle_length : float
        ``L_v`` [m] (3 m in section 5.3).
    s_safe : float
        Safety radius in vehicle lengths, 2.5 in (4.14).
    k_f : float
        Growth of the radius with the distance to the slot, 0.05 in (4.14).
    cone : float
        Half-angle of the blocking cone [rad], pi/3 in (4.14).
    bearing : {"relative", "absolute"}
        Bearing of (4.12) relative to the robot's heading (default, E12) or absolute (as printed).
    close_range : float
        Extension [m]: closer than this, a robot is also blocked by any robot in its front half-plane
        (``|bearing| < close_cone``), so that two robots that close in side by side, each outside the
        other's cone, freeze and are released as a dead-lock (0: off, the chapter's rule).
    close_cone : float
        Half-angle [rad] of the close-range rule, pi/2 (the front half-plane).
    """

    vehicle_length: float = 3.0
    s_safe: float = 2.5
    k_f: float = 0.05
    cone: float = np.pi / 3
    bearing: Bearing = "relative"
    close_range: float = 0.0
    close_cone: float = np.pi / 2

    def __post_init__(self) -> None:
        if self.bearing not in BEARINGS:
            raise ValueError(f"bearing {self.bearing!r}: allowed {', '.join(BEARINGS)}")
        if not (self.vehicle_length > 0 and self.s_safe >= 0 and self.k_f >= 0 and 0 < self.cone <= np.pi):
            raise ValueError("vehicle_length > 0, s_safe >= 0, k_f >= 0 and 0 < cone <= pi are required")
        if not (self.close_range >= 0 and 0 < self.close_cone <= np.pi):
            raise ValueError("close_range >= 0 and 0 < close_cone <= pi are required")


def blocking_graph(
    poses: ArrayLike, slot_distance: ArrayLike, params: SafetyParams, lengths: ArrayLike | None = None
) -> Blocking:
    """The blocking relation of (4.11)-(4.14) as a neighbour list: which robots block each robot.

    Robot ``j`` blocks robot ``i`` when ``|p_j - p_i|`` is below ``i``'s radius and ``j`` lies in ``i``'s
    cone. Only pairs within the largest radius are examined (:func:`~formationlab.core.neighbours.
    candidate_pairs`, a k-d tree): memory O(N + pairs), never N x N. Each pair's test is the dense one,
    value for value.

    Parameters
    ----------
    poses : array_like, shape (m, 3)
    slot_distance : array_like, shape (m,)
        ``f_i`` of (4.13), each robot's distance to its slot.
    params : SafetyParams
    lengths : array_like, shape (m,), optional
        Per-vehicle lengths: the radius of a pair is ``s_safe (L_i + L_j) / 2 + k_f f_i`` (vehicles of
        different sizes; with equal lengths it is (4.14) exactly). Default: ``params.vehicle_length``.

    Returns
    -------
    Blocking
        Row ``i``: the robots that block robot ``i``, sorted; a robot never blocks itself.
    """
    p = np.asarray(poses, dtype=float)
    f = np.asarray(slot_distance, dtype=float)
    m = p.shape[0]
    radius = params.s_safe * params.vehicle_length + params.k_f * f  # (m,)
    half = None
    if lengths is not None and m:
        ln = np.asarray(lengths, dtype=float)
        if not (ln == params.vehicle_length).all():
            half = 0.5 * params.s_safe * ln  # each vehicle's share of the pair's radius
            radius = half + half.max() + params.k_f * f  # the largest radius of each robot
    if m < 2:
        empty = np.zeros(0, dtype=np.int64)
        return Blocking.from_pairs(m, empty, empty)
    reach = float(np.maximum(radius, params.close_range).max())
    a, b = candidate_pairs(p[:, :2], reach)
    # each unordered pair in both directions, robot j seen from robot i; sorted by (i, j) afterwards
    i = np.concatenate([a, b])
    j = np.concatenate([b, a])
    dx = p[j, 0] - p[i, 0]
    dy = p[j, 1] - p[i, 1]
    dist = np.hypot(dx, dy)
    bearing = np.arctan2(dy, dx)
    if params.bearing == "relative":
        bearing = wrap_angle(bearing - p[i, 2])
    limit = radius[i] if half is None else half[i] + half[j] + params.k_f * f[i]
    hit = (dist < limit) & (np.abs(bearing) < params.cone)
    if params.close_range > 0:
        hit |= (dist < params.close_range) & (np.abs(bearing) < params.close_cone)
    i, j = i[hit], j[hit]
    order = np.lexsort((j, i))
    return Blocking.from_pairs(m, i[order], j[order])


def blocking_pairs(
    poses: ArrayLike, slot_distance: ArrayLike, params: SafetyParams, lengths: ArrayLike | None = None
) -> NDArray[np.bool_]:
    """Blocking matrix of (4.11)-(4.14): ``B[i, j]`` is True when robot ``j`` blocks robot ``i``.

    The dense form of :func:`blocking_graph` (same arguments), for small groups and for inspection;
    the freeze filter itself works on the neighbour list.

    Returns
    -------
    ndarray of bool, shape (m, m)
        Zero diagonal.
    """
    return blocking_graph(poses, slot_distance, params, lengths).toarray()


def deadlocked(block: Blocking | ArrayLike, cycles: bool = True) -> list[list[int]]:
    """Groups of robots that wait for each other.

    Mutual pairs ``(i, j)``, ``(j, i)`` are the chapter's dead-locks (4.16). With ``cycles`` (an extension),
    every strongly connected group of the wait-for graph with two or more robots counts, so longer cycles
    such as 3 -> 5 -> 4 -> 3 are found too.

    Parameters
    ----------
    block : Blocking or array_like of bool, shape (m, m)
        The wait-for graph (:func:`blocking_graph`, or a dense matrix ``B[i, j]``: ``j`` blocks ``i``).
    cycles : bool

    Returns
    -------
    list of list of int
        Each group sorted, groups sorted by their first robot.
    """
    g = block if isinstance(block, Blocking) else Blocking.from_dense(block)
    n = g.n
    i, j = g.rows(), g.indices
    if not cycles:
        up = i < j  # in the order of the pairs: by i, then j, as the dense upper triangle lists them
        mutual = np.isin(j[up] * n + i[up], i * n + j)
        return [[int(a), int(b)] for a, b in zip(i[up][mutual], j[up][mutual], strict=True)]
    if g.nnz < 2:
        return []
    graph = csr_matrix((np.ones(g.nnz, dtype=bool), g.indices, g.indptr), shape=(n, n))
    _, labels = connected_components(graph, directed=True, connection="strong")
    size = np.bincount(labels)
    big = np.flatnonzero(size[labels] > 1)  # robots of groups of two or more, in index order
    order = big[np.argsort(labels[big], kind="stable")]
    groups = np.split(order, np.cumsum(size[np.unique(labels[big])])[:-1]) if big.size else []
    return sorted((grp.tolist() for grp in groups), key=lambda grp: grp[0])


@dataclass(frozen=True)
class FreezeRules:
    """How the freeze filter releases and holds robots (the extensions are off in the chapter's reading).

    Attributes
    ----------
    v_rev : float
        Reverse speed of the release manoeuvre [m/s].
    release_turn : callable
        ``sign(bearing of the blocker) -> omega`` of a reversing robot: it turns its nose away.
    hold_turn : callable or None
        ``nominal omega -> omega`` of a frozen robot (turn in place); None: a frozen robot does not turn.
    cycles : bool
        Release cycles of any length in the wait-for graph, not only mutual pairs.
    starvation_steps : int
        Release a robot frozen for more than this many steps (0: off).
    min_release_steps : int
        A release lasts at least this many steps.
    """

    v_rev: float = 0.5
    release_turn: Callable[[FloatArray], FloatArray] = field(default=lambda s: -0.4 * s)
    hold_turn: Callable[[FloatArray], FloatArray] | None = None
    cycles: bool = False
    starvation_steps: int = 0
    min_release_steps: int = 0


class FreezeFilter:
    """The chapter's collision avoidance, ``[safety] method = "freeze"``: (4.11)-(4.16).

    A robot blocked by another inside its cone (:func:`blocking_pairs`) is frozen: its speed is set to 0
    (4.15). Robots that block each other are dead-locked (4.16); the first-listed robot of each group
    reverses at ``v_rev``, turning away from its blocker, until that blocker has left its list. With
    ``per_vehicle`` the radius of each pair comes from the two vehicles' lengths. The filter
    remembers the running releases and how long each robot has been frozen, and reports every change as
    an :class:`~formationlab.control.protocol.Event`.
    """

    def __init__(self, params: SafetyParams, rules: FreezeRules, per_vehicle: bool = False) -> None:
        self.params = params
        self.rules = rules
        self.per_vehicle = per_vehicle  # radius from each pair's lengths in the context's footprints
        self.reset(0)

    def reset(self, n_robots: int) -> None:
        """A new run: no releases, nobody frozen."""
        self.release: dict[int, int] = {}
        self.release_age: dict[int, int] = {}
        self.frozen_steps = np.zeros(n_robots, dtype=np.int64)
        self.was_frozen = np.zeros(n_robots, dtype=bool)
        self.was_released = np.zeros(n_robots, dtype=bool)

    def filter(self, t: float, poses: ArrayLike, nominal: ArrayLike, context: SafetyContext) -> SafetyOutcome:
        """Freeze blocked robots and release dead-locks; see the class docstring."""
        p = np.asarray(poses, dtype=float)
        m = p.shape[0]
        rules = self.rules
        f = np.zeros(m) if context.slot_distance is None else context.slot_distance
        lengths = context.footprints[:, 0] if self.per_vehicle else None
        block = blocking_graph(p, f, self.params, lengths)
        frozen = block.blocked()
        release, age = self.release, self.release_age
        for r in list(release):  # a release ends when its entry has left the list
            age[r] = age.get(r, 0) + 1
            if not block[r, release[r]] and age[r] >= rules.min_release_steps:
                del release[r]
                del age[r]
        new: list[tuple[int, int, str]] = []
        if block.nnz > 1:
            for g in deadlocked(block, cycles=rules.cycles):
                if any(r in release for r in g):
                    continue
                r = g[0]  # the first-listed robot is controlled reactively (4.16)
                j = int(next(k for k in g if block[r, k]))
                release[r] = j
                age[r] = 0
                new.append((r, j, "deadlock"))
        frozen_steps = np.where(frozen, self.frozen_steps + 1, 0)
        if rules.starvation_steps > 0:
            for starved in np.flatnonzero((frozen_steps > rules.starvation_steps) & frozen):
                r = int(starved)
                if r not in release:
                    j = int(block.row(r)[0])
                    release[r] = j
                    age[r] = 0
                    new.append((r, j, "starvation"))
                    frozen_steps[r] = 0
        self.frozen_steps = frozen_steps

        cmd = np.array(nominal, dtype=float)
        released = np.zeros(m, dtype=bool)
        for r, j in release.items():
            released[r] = True
            b = wrap_angle(np.arctan2(p[j, 1] - p[r, 1], p[j, 0] - p[r, 0]) - p[r, 2])
            cmd[r, 0] = -rules.v_rev
            cmd[r, 1] = rules.release_turn(np.sign(b))
        hold = frozen & ~released
        if hold.any():
            cmd[hold, 0] = 0.0
            cmd[hold, 1] = 0.0 if rules.hold_turn is None else rules.hold_turn(cmd[hold, 1])

        events: list[Event] = []
        for i in np.flatnonzero(hold & ~self.was_frozen):
            events.append(Event(t, "freeze", (int(i), *block.row(int(i)).tolist())))
        for i in np.flatnonzero(~hold & self.was_frozen & ~released):
            events.append(Event(t, "unfreeze", (int(i),)))
        for r, j, why in new:
            events.append(Event(t, why, (r, j)))  # "deadlock" or "starvation"
            events.append(Event(t, "release", (r,), {"blocker": j}))
        for i in np.flatnonzero(self.was_released & ~released):
            events.append(Event(t, "release_end", (int(i),)))
        self.was_frozen, self.was_released = hold, released
        return SafetyOutcome(commands=cmd, frozen=hold, released=released, events=tuple(events), block=block)


def build(settings: SafetySettings) -> FreezeFilter | None:
    """``[safety] method = "freeze"`` (:mod:`~formationlab.control.safety.methods`).

    A leader-follower scenario's freeze blocks with ``settings.freeze`` (its radius and cone); a release
    reverses at ``release_speed`` and turns the nose away at ``omega_max`` (1 rad/s when unbounded), and a
    frozen robot does not turn. A swarm's is None: the controller builds its own freeze from ``[swarm]``
    (:func:`~formationlab.control.swarm.controller.freeze_filter`), which it may compile into its step.
    """
    if settings.controller == "swarm" or settings.freeze is None:
        return None
    omega = settings.omega_max if np.isfinite(settings.omega_max) else 1.0
    rules = FreezeRules(v_rev=settings.release_speed, release_turn=lambda sign: -omega * sign, hold_turn=None)
    return FreezeFilter(settings.freeze, rules)
