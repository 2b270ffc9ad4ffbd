"""The hard safety guard: the last stage of every safety filter (docs/theory.md §12).

No command the guard lets through can make two footprints overlap, or a footprint meet an obstacle or
leave the site, at any time of the next step: the whole swept motion is checked, rotation in place
included. Its fallback is to stop, which this model can always do.

How a motion is checked. A command ``(v, omega)`` held over ``[0, dt]`` moves a robot along an arc
(the plant's exact zero-order hold, :func:`~formationlab.core.models.unicycle_step`). Every point of a
footprint whose corners are at most ``rho`` from the centre moves at most at speed
``s = |v| + |omega| rho``. The guard samples the motion at ``K + 1`` times ``k dt / K`` with the plant's
own formula, so the last sample is the pose the plant will produce, bit for bit. The distance between
two moving footprints changes at most at rate ``s_i + s_j``, so between two samples ``h = dt / K`` apart
with distances ``d_k`` and ``d_{k+1}`` it stays above ``(d_k + d_{k+1} - (s_i + s_j) h) / 2``. A pair
passes when that is positive in every interval and every sample is at least ``margin`` away (or no
closer than it started).

Why the sequence of decisions is safe. Robots are decided one at a time in priority order. Robot ``i``
takes the first of its candidates (the command, the command slowed to 1/2 and 1/4 along the same arc,
turning in place, backing off, stopping) whose motion passes against every robot already decided
(with its decided motion) and every robot not yet decided (standing still), and against the obstacles
and the site.
Stopping needs no check: a robot decided before ``i`` passed against ``i`` standing still, and one
decided after passes against ``i``'s decided motion. Robots whose commands' swept discs may meet form
groups; a group is decided this way as soon as one of its robots fails under the commands as given, and
the other groups keep their commands (they passed against each other as given) and count as decided.
A candidate is checked against every robot its swept motion can reach, not only the command's
neighbours: backing off at ``reverse`` may reach farther than the command (``rho + reverse dt`` against
``rho + |v| dt``), so the pairs within ``rho + max(|v|, reverse) dt`` of each other are searched once,
and each candidate is checked against those whose disc, as they now move, may meet its own. So every
pair ends up checked with the motions that are carried out, and two robots cannot both take the same gap
(docs/theory.md §12.3 gives the reach of each candidate).
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from formationlab._typing import BoolArray, FloatArray, IntArray
from formationlab.control.protocol import Event
from formationlab.control.safety.motion import Actuators, MotionModel
from formationlab.control.safety.protocol import SafetyContext, SafetyOutcome
from formationlab.core.models import unicycle_step
from formationlab.core.neighbours import candidate_pairs
from formationlab.core.shapes import (
    Circle,
    Obstacle,
    footprint_corners,
    obstacle_distance,
    polygon_distance,
    site_clearance,
)

__all__ = ["Guard", "GuardSettings", "start_conflicts"]

#: What the guard did to a robot's command, as written in its ``guard`` events.
ACTIONS: tuple[str, ...] = ("slow", "slower", "turn", "back", "stop")


@dataclass(frozen=True)
class GuardSettings:
    """The guard's world and tolerances.

    Attributes
    ----------
    obstacles : tuple of Circle or Polygon
    site : float or None
        Half-width of the square site ``|x|, |y| <= site`` [m]; None: unbounded.
    margin : float
        Clearance kept at the sampled instants [m] (the guarantee itself is "no contact").
    resolution : float
        Largest distance [m] a footprint point moves between two samples of a checked motion.
    turn_in_place : bool
        Whether turning in place is a candidate (not for car-like steering).
    reverse : float
        Speed [m/s] of the back-off candidate, tried before stopping (0: none): backwards along the
        commanded turn (turn-rate steering) or along the same curve (car-like).
    """

    obstacles: tuple[Obstacle, ...] = ()
    site: float | None = None
    margin: float = 1e-3
    resolution: float = 0.05
    turn_in_place: bool = True
    reverse: float = 0.0

    def __post_init__(self) -> None:
        if not (self.margin >= 0 and self.resolution > 0 and self.reverse >= 0):
            raise ValueError(f"guard margin {self.margin} must be >= 0 and resolution {self.resolution} > 0")
        if self.site is not None and not self.site > 0:
            raise ValueError(f"site {self.site} must be > 0")


def _radius(obstacle: Obstacle) -> tuple[FloatArray, float]:
    """Bounding circle ``(centre, radius)`` of an obstacle."""
    if isinstance(obstacle, Circle):
        return np.array([obstacle.x, obstacle.y]), float(obstacle.radius)
    v = np.asarray(obstacle.vertices, dtype=float)
    c = v.mean(axis=0)
    return c, float(np.hypot(*(v - c).T).max())


def _padded(d: FloatArray, pad: FloatArray) -> FloatArray:
    """Distances ``d`` (k + 1, P) less the pose margins ``pad`` (P,) (docs/theory.md §12.4).

    A pair found closer than its margins (the motion was not as modelled: a cycle later than allowed)
    keeps half its present gap as its margin, so that it may still move apart.
    """
    out: FloatArray = d - np.minimum(pad, 0.5 * np.maximum(d[0], 0.0))
    return out


def start_conflicts(
    poses: ArrayLike, footprints: ArrayLike, obstacles: Sequence[Obstacle] = (), site: float | None = None
) -> list[str]:
    """What overlaps at the start; empty when the start is clear (the guard's induction starts there).

    Each entry reads ``"vehicles i and j"``, ``"vehicle i and obstacle k"`` or ``"vehicle i and the site
    border"``.
    """
    p = np.asarray(poses, dtype=float)
    foot = np.asarray(footprints, dtype=float)
    corners = footprint_corners(p, foot)
    rho = 0.5 * np.hypot(foot[:, 0], foot[:, 1])
    solid: BoolArray = np.asarray((foot > 0).all(axis=1))
    out: list[str] = []
    n = p.shape[0]
    if n > 1:
        i, j = candidate_pairs(p[:, :2], 2.0 * float(rho.max()))
        near = solid[i] & solid[j] & (np.hypot(*(p[i, :2] - p[j, :2]).T) <= rho[i] + rho[j])
        i, j = i[near], j[near]
        if i.size:
            hit = polygon_distance(corners[i], corners[j]) <= 0.0
            out += [f"vehicles {a} and {b}" for a, b in zip(i[hit], j[hit], strict=True)]
    for k, ob in enumerate(obstacles):
        hit = obstacle_distance(corners, ob) <= 0.0
        out += [f"vehicle {a} and obstacle {k}" for a in np.flatnonzero(hit)]
    if site is not None:
        outside = np.flatnonzero(site_clearance(corners, site) <= 0)
        out += [f"vehicle {a} and the site border" for a in outside]
    return out


class Guard:
    """The hard guard for a plant with control period ``dt``; see the module docstring for the proof.

    ``filter`` returns the commands it lets through; ``frozen`` marks the robots it stopped, and one
    ``guard`` event per step lists the robots whose command it changed, with what it did (``slow``: half
    speed, ``slower``: a quarter, ``turn``: in place, ``back``: backing off, ``stop``). ``interventions``
    counts changed commands since :meth:`reset`.
    """

    def __init__(
        self, dt: float, settings: GuardSettings | None = None, motion: MotionModel | None = None
    ) -> None:
        if not dt > 0:
            raise ValueError(f"dt = {dt} must be > 0")
        self.dt = float(dt)
        self.settings = GuardSettings() if settings is None else settings
        self._bounds = [_radius(ob) for ob in self.settings.obstacles]
        self.interventions = 0
        #: commands the modelled guard clipped to the robots' limits before checking them
        self.clipped = 0
        #: how the robots carry out a command (None or ideal: at once, exactly, from exact poses)
        self.motion = motion
        self.actuators: Actuators | None = None
        #: the time [s] the commands of the next :meth:`filter` are issued on the motion model's clock
        #: (drive: the cycle's deadline on the loop's clock; None: the step's ``t``)
        self.now: float | None = None
        #: per robot, when [s] on that clock the poses of the next :meth:`filter` were measured (drive
        #: sets them; None: at ``now``)
        self.pose_times: FloatArray | None = None
        #: the last modelled :meth:`filter`'s inputs and state before it, for :meth:`refilter`
        self._last: tuple[float, FloatArray, FloatArray, SafetyContext, Actuators, int] | None = None

    @property
    def modelled(self) -> bool:
        """Whether the guard checks the delayed, ramped, quantised motion (docs/theory.md §12.4)."""
        return self.motion is not None and not self.motion.ideal

    @property
    def obstacle_bounds(self) -> list[tuple[FloatArray, float]]:
        """Bounding circle ``(centre, radius)`` of each obstacle, as the guard's first test uses them."""
        return list(self._bounds)

    def reset(self, n_robots: int) -> None:
        """A new run: the count starts again (and the robots stand still)."""
        self.interventions = self.clipped = 0
        self.pose_times = self.now = None
        self.actuators = Actuators(self.motion, self.dt, n_robots) if self.modelled else None  # type: ignore[arg-type]

    # -- checks ------------------------------------------------------------------------------------

    def _n_samples(self, speed: FloatArray) -> int:
        reach = float(speed.max(initial=0.0)) * self.dt
        return int(min(64, max(1, np.ceil(reach / self.settings.resolution))))

    def _sweep(self, poses: FloatArray, cmd: FloatArray, dims: FloatArray, k: int) -> FloatArray:
        """Footprint corners ``(k + 1, n, 4, 2)`` at ``k + 1`` instants of the step (first: now)."""
        frac = np.arange(1, k + 1) / k  # the last fraction is exactly 1.0: the plant's own end pose
        steps = [poses] + [unicycle_step(poses, cmd, self.dt * f) for f in frac]
        return footprint_corners(np.stack(steps), dims)

    def _interval_ok(self, d: FloatArray, slack: FloatArray) -> BoolArray:
        """Pairs (columns of ``d`` (k + 1, P)) whose distance stays positive and above the margin."""
        floor = np.minimum(self.settings.margin, d[0])
        sampled = (d[1:] >= floor).all(axis=0) & (d[1:] > 0).all(axis=0)
        between = (d[:-1] + d[1:] > slack).all(axis=0)
        out: BoolArray = sampled & between
        return out

    def _world_ok(
        self,
        sweep: FloatArray,
        centre: FloatArray,
        reach: FloatArray,
        slack: FloatArray,
        pad: FloatArray | None = None,
    ) -> BoolArray:
        """Robots (columns of ``sweep`` (k + 1, n, 4, 2)) clear of every obstacle and of the site border.

        ``pad`` (n,): a distance each robot's footprint may lie beyond its sampled one (pose uncertainty).
        """
        ok = np.ones(sweep.shape[1], dtype=bool)
        for ob, (c, r) in zip(self.settings.obstacles, self._bounds, strict=True):
            near = np.hypot(*(centre - c).T) <= reach + r + self.settings.margin
            if near.any():
                d = obstacle_distance(sweep[:, near], ob)
                ok[near] &= self._interval_ok(d if pad is None else _padded(d, pad[near]), slack[..., near])
        if self.settings.site is not None:
            d = site_clearance(sweep, self.settings.site)
            ok &= self._interval_ok(d if pad is None else _padded(d, pad), slack)
        return ok

    # -- the filter --------------------------------------------------------------------------------

    def filter(self, t: float, poses: ArrayLike, nominal: ArrayLike, context: SafetyContext) -> SafetyOutcome:
        """Commands for ``[t, t + dt)`` that cannot lead to contact; see the class docstring."""
        if self.actuators is not None:
            return self._filter_modelled(t, np.asarray(poses, dtype=float), nominal, context)
        p = np.asarray(poses, dtype=float)
        cmd = np.array(nominal, dtype=float)
        n = p.shape[0]
        dims = np.asarray(context.footprints, dtype=float)
        rho = 0.5 * np.hypot(dims[:, 0], dims[:, 1])
        solid: BoolArray = np.asarray((dims > 0).all(axis=1))
        speed = np.abs(cmd[:, 0]) + np.abs(cmd[:, 1]) * rho
        reach = rho + np.abs(cmd[:, 0]) * self.dt  # the swept set lies in this disc around the centre
        pi, pj = self._pairs(p, reach, solid)
        none = np.zeros(n, dtype=bool)
        if pi.size == 0 and self._far_from_world(p, reach):  # nothing within reach: nothing to check
            return SafetyOutcome(commands=cmd, frozen=none, released=none.copy(), changed=none.copy())
        # one coarse check first (start and end only, valid by the same bound); the fine one if it fails
        ok = self._check(p, cmd, dims, speed, reach, pi, pj, 1)
        if not ok.all():
            ok = self._check(p, cmd, dims, speed, reach, pi, pj, self._n_samples(speed))
        if ok.all():
            return SafetyOutcome(commands=cmd, frozen=none, released=none.copy(), changed=none.copy())
        return self._resolve(t, p, cmd, dims, rho, reach, solid, ok, pi, pj)

    def _far_from_world(self, p: FloatArray, reach: FloatArray) -> bool:
        """Whether every robot's swept disc stays clear of the obstacles' bounding circles and the border."""
        gap = reach + self.settings.margin
        for c, r in self._bounds:
            if (np.hypot(*(p[:, :2] - c).T) <= gap + r).any():
                return False
        site = self.settings.site
        return site is None or bool((site - np.abs(p[:, :2]).max(axis=1) > gap).all())

    def _check(
        self,
        p: FloatArray,
        cmd: FloatArray,
        dims: FloatArray,
        speed: FloatArray,
        reach: FloatArray,
        pi: IntArray,
        pj: IntArray,
        k: int,
    ) -> BoolArray:
        """Robots whose commanded motion passes against the world and the others' commanded motions.

        The step is sampled at ``k + 1`` instants.
        """
        h = self.dt / k
        sweep = self._sweep(p, cmd, dims, k)
        ok = self._world_ok(sweep, p[:, :2], reach, speed * h)
        if pi.size:
            d = polygon_distance(sweep[:, pi], sweep[:, pj])
            bad = ~self._interval_ok(d, (speed[pi] + speed[pj]) * h)
            ok[pi[bad]] = False
            ok[pj[bad]] = False
        return ok

    def _pairs(self, p: FloatArray, reach: FloatArray, solid: BoolArray) -> tuple[IntArray, IntArray]:
        """Pairs ``i < j`` of solid robots whose swept discs may meet (a neighbour list, O(N) memory)."""
        gap = reach + self.settings.margin
        if p.shape[0] < 2:
            empty = np.zeros(0, dtype=np.int64)
            return empty, empty.copy()
        i, j = candidate_pairs(p[:, :2], 2.0 * float(gap.max()))
        near = np.hypot(*(p[i, :2] - p[j, :2]).T) <= gap[i] + gap[j]
        keep = near & solid[i] & solid[j]
        return i[keep], j[keep]

    def _resolve(
        self,
        t: float,
        p: FloatArray,
        cmd: FloatArray,
        dims: FloatArray,
        rho: FloatArray,
        reach: FloatArray,
        solid: BoolArray,
        ok: BoolArray,
        pi: IntArray,
        pj: IntArray,
    ) -> SafetyOutcome:
        """Decide the robots in conflict one at a time (priority: index order), as the proof requires."""
        n = p.shape[0]
        neighbours: list[list[int]] = [[] for _ in range(n)]
        for a, b in zip(pi.tolist(), pj.tolist(), strict=True):
            neighbours[a].append(b)
            neighbours[b].append(a)
        # A robot keeps its command untouched only when no robot it may meet can change its motion: every
        # connected group of the near-pair graph with a failing robot in it is decided one robot at a time.
        involved = ~ok
        if pi.size:
            graph = csr_matrix((np.ones(pi.size), (pi, pj)), shape=(n, n))
            _, label = connected_components(graph, directed=False)
            involved = np.isin(label, label[~ok])
        decided = ~involved
        final = cmd.copy()
        action: dict[int, str] = {}
        # A candidate may reach farther than the command (backing off at v_rev > |v|), and a robot decided
        # earlier may have taken such a candidate: robots within the widest reach of any candidate are
        # checked too when their discs, with the motions as they stand, may meet (docs/theory.md §12.3).
        wide = self._wide_neighbours(p, cmd, rho, solid, neighbours)
        for i in np.flatnonzero(involved).tolist():
            v, w = cmd[i]
            options = [("", v, w), ("slow", 0.5 * v, 0.5 * w), ("slower", 0.25 * v, 0.25 * w)]
            if self.settings.turn_in_place and w != 0.0 and v != 0.0:
                options.append(("turn", 0.0, w))
            rev = self.settings.reverse
            if rev > 0 and (v > 0 or (v == 0 and self.settings.turn_in_place)):
                options.append(("back", -rev, w if self.settings.turn_in_place else -rev * w / v))
            chosen = ("stop", 0.0, 0.0)
            for name, cv, cw in options:
                if (cv, cw) == (0.0, 0.0):
                    chosen = (name, cv, cw)
                    break
                c = np.array([cv, cw])
                if not self._one_ok(i, p, c, final, decided, dims, rho, neighbours[i]):
                    continue
                extra = self._beyond(i, p, abs(cv), final, decided, rho, wide[i])
                if not extra or self._one_ok(i, p, c, final, decided, dims, rho, extra):
                    chosen = (name, cv, cw)
                    break
            name, cv, cw = chosen
            final[i] = (cv, cw)
            decided[i] = True
            if name:
                action[i] = name
        return self._outcome(t, n, final, action)

    def _wide_neighbours(
        self,
        p: FloatArray,
        cmd: FloatArray,
        rho: FloatArray,
        solid: BoolArray,
        neighbours: list[list[int]],
    ) -> list[list[int]]:
        """Per robot, the solid robots whose discs may meet its own under some candidate of the two.

        Only the pairs missing from ``neighbours`` (the pairs of the commands' discs) are listed.

        The reach of robot ``i`` over any of its candidates is ``rho_i + max(|v_i|, v_rev) dt``: the
        slowed commands and turning in place reach less than the command, stopping nothing, backing off
        ``v_rev dt`` along an arc (whose chord is no longer than its length).
        """
        n = p.shape[0]
        out: list[list[int]] = [[] for _ in range(n)]
        if n < 2:
            return out
        far = rho + np.maximum(np.abs(cmd[:, 0]), self.settings.reverse) * self.dt + self.settings.margin
        i, j = candidate_pairs(p[:, :2], 2.0 * float(far.max()))
        keep = solid[i] & solid[j] & (np.hypot(*(p[i, :2] - p[j, :2]).T) <= far[i] + far[j])
        for a, b in zip(i[keep].tolist(), j[keep].tolist(), strict=True):
            if b not in neighbours[a]:
                out[a].append(b)
                out[b].append(a)
        return out

    def _beyond(
        self,
        i: int,
        p: FloatArray,
        speed: float,
        final: FloatArray,
        decided: BoolArray,
        rho: FloatArray,
        wide: list[int],
    ) -> list[int]:
        """Robots of ``wide`` whose disc may meet robot ``i``'s moving at ``speed``, as the others now move.

        A robot decided before ``i`` moves as decided (its disc ``rho_j + |v_j| dt``), one not yet decided
        stands still (``rho_j``); robot ``i``'s disc is ``rho_i + speed dt``.
        """
        if not wide:
            return []
        j = np.array(wide, dtype=np.int64)
        gap = self.settings.margin
        theirs = rho[j] + np.where(decided[j], np.abs(final[j, 0]), 0.0) * self.dt + gap
        mine = rho[i] + speed * self.dt + gap
        near = np.hypot(*(p[j, :2] - p[i, :2]).T) <= mine + theirs
        return [int(k) for k in j[near]]

    def _one_ok(
        self,
        i: int,
        p: FloatArray,
        c: FloatArray,
        final: FloatArray,
        decided: BoolArray,
        dims: FloatArray,
        rho: FloatArray,
        neighbours: list[int],
    ) -> bool:
        """Robot ``i`` under command ``c`` against the world and its neighbours' decided or still motions."""
        idx = np.array([i, *neighbours], dtype=np.int64)
        motion = np.zeros((idx.size, 2))
        motion[0] = c
        others = idx[1:]
        motion[1:] = np.where(decided[others, None], final[others], 0.0)
        speed = np.abs(motion[:, 0]) + np.abs(motion[:, 1]) * rho[idx]
        k = self._n_samples(speed)
        h = self.dt / k
        sweep = self._sweep(p[idx], motion, dims[idx], k)
        reach = rho[i] + abs(float(c[0])) * self.dt
        if not self._world_ok(sweep[:, :1], p[i : i + 1, :2], np.array([reach]), speed[:1] * h).all():
            return False
        if others.size == 0:
            return True
        d = polygon_distance(np.repeat(sweep[:, :1], others.size, axis=1), sweep[:, 1:])
        return bool(self._interval_ok(d, (speed[0] + speed[1:]) * h).all())

    # -- the motion the robots make (docs/theory.md §12.4) -----------------------------------------------

    def _filter_modelled(
        self, t: float, p: FloatArray, nominal: ArrayLike, context: SafetyContext
    ) -> SafetyOutcome:
        """:meth:`filter` under the guard's :class:`MotionModel`: each candidate's delayed, ramped motion.

        The commands are clipped to the robots' limits and rounded to their steps first; each candidate's
        motion is checked from the newest pose until the robot is at rest, with a stop one step later (the
        stop the next step can always choose). The poses are first carried to the newest one's time.
        """
        act = self.actuators
        if act is None:
            raise RuntimeError("reset() the guard first")
        self._last = (t, p, np.array(nominal, dtype=float), context, copy.deepcopy(act), self.interventions)
        dims = np.asarray(context.footprints, dtype=float)
        rho = 0.5 * np.hypot(dims[:, 0], dims[:, 1])
        solid: BoolArray = np.asarray((dims > 0).all(axis=1))
        now = t if self.now is None else self.now
        start = now
        if self.pose_times is not None:  # all carried to the newest pose, before the command can act
            start = min(max(float(np.max(self.pose_times)), act.origin), now + act.model.latency)
            p = act.catch_up(p, self.pose_times, start, now)
        raw = np.array(nominal, dtype=float)
        self.clipped += int((act.clip(raw) != raw).any(axis=1).sum())
        given = act.shape(raw)
        n = p.shape[0]
        widest, horizon = self._widest(given, rho)
        pi, pj = self._pairs(p, widest - self.settings.margin, solid)
        check = _Checks(self, act, p, dims, rho, (now, start, start + horizon))
        motion = check.motion(np.arange(n), given)
        ok = check.world(motion, np.arange(n))
        apart = check.pairs(motion, motion, pi, pj)
        ok[pi[~apart]] = False
        ok[pj[~apart]] = False
        final, action = given, dict[int, str]()
        if not ok.all():
            final, action = self._decide_modelled(check, motion, given, ok, (pi, pj))
        act.commit(now, final)
        return self._outcome(t, n, final, action)

    def refilter(self, now: float, stopped: float | None = None) -> SafetyOutcome:
        """The last :meth:`filter` again (modelled guard), its commands issued at ``now`` instead.

        For a cycle that could not send when the guard assumed (drive): the decision is made anew for the
        time the commands will really act, as if the last one had not been made. ``stopped``: every robot
        was sent a stop at that time (issued as this guard times its commands, between the last
        commit and ``now``), so the robots brake from then on.
        """
        if self._last is None:
            raise RuntimeError("refilter() follows a filter() of a modelled guard")
        t, p, nominal, context, act, count = self._last
        if stopped is not None:
            act = copy.deepcopy(act)
            act.commit(max(float(stopped), act.origin), np.zeros((act.n, 2)))
        self.actuators, self.interventions, self.now = act, count, max(now, act.origin)
        return self._filter_modelled(t, p, nominal, context)

    def _widest(self, given: FloatArray, rho: FloatArray) -> tuple[FloatArray, float]:
        """Per robot, a disc [m] holding its footprint under any candidate; when [s] all are at rest.

        The disc is around the robot's centre, margins in; the time counts from now. A robot's speed
        never exceeds ``V``: its speed now, its pending targets, the command, the back-off; it moves at
        most for a step (and the hold) and the latency, and then brakes from at most ``V``.
        """
        act = self.actuators
        if act is None:
            raise RuntimeError("the guard has no motion model: reset() it first")
        speeds = [np.abs(act.speeds[:, 0]), np.abs(act.active[:, 0]), np.abs(given[:, 0])]
        speeds += [np.abs(u[:, 0]) for _, u in act.issued]
        top = np.maximum(np.max(speeds, axis=0), self.settings.reverse)
        turn = np.abs(np.concatenate([act.speeds[:, 1:], act.active[:, 1:], given[:, 1:]], axis=1)).max(
            axis=1
        )
        turn = np.maximum(turn, np.max([np.abs(u[:, 1]) for _, u in act.issued], axis=0, initial=0.0))
        brake = np.maximum(top / act.accel, turn / act.rot_accel)
        brake = np.where(np.isfinite(brake), brake, 0.0)
        time = self.dt + act.model.hold + act.model.latency + brake
        path = top * time
        idx = np.arange(rho.size)
        horizon = float(time.max(initial=self.dt)) + self.dt
        return rho + path + act.margin(idx, rho, path) + self.settings.margin, horizon

    def _candidates(self, i: int, given: FloatArray) -> list[tuple[str, FloatArray]]:
        """Robot ``i``'s candidates in order, each as the robot takes it (clipped and rounded)."""
        act = self.actuators
        if act is None:
            raise RuntimeError("the guard has no motion model: reset() it first")
        v, w = given[i]
        raw = [("", v, w), ("slow", 0.5 * v, 0.5 * w), ("slower", 0.25 * v, 0.25 * w)]
        if self.settings.turn_in_place and w != 0.0 and v != 0.0:
            raw.append(("turn", 0.0, w))
        rev = self.settings.reverse
        if rev > 0 and (v > 0 or (v == 0 and self.settings.turn_in_place)):
            raw.append(("back", -rev, w if self.settings.turn_in_place else -rev * w / v))
            if w != 0.0:  # straight back: a robot stopped nose to nose cannot swing its nose away
                raw.append(("back", -rev, 0.0))
        row = np.array([i])
        return [(name, act.shape(np.array([[cv, cw]]), row)[0]) for name, cv, cw in raw]

    def _decide_modelled(
        self,
        check: _Checks,
        motion: _Motion,
        given: FloatArray,
        ok: BoolArray,
        pairs: tuple[IntArray, IntArray],
    ) -> tuple[FloatArray, dict[int, str]]:
        """Decide the robots of every group with a failing robot one at a time (index order), as in §12.4.

        A robot not yet decided counts as stopping (its commands so far, then braking); stopping needs no
        check, since every decision so far kept every robot's stop clear of the others'.
        """
        n = given.shape[0]
        pi, pj = pairs
        neighbours: list[list[int]] = [[] for _ in range(n)]
        for a, b in zip(pi.tolist(), pj.tolist(), strict=True):
            neighbours[a].append(b)
            neighbours[b].append(a)
        involved = ~ok
        if pi.size:
            graph = csr_matrix((np.ones(pi.size), (pi, pj)), shape=(n, n))
            _, label = connected_components(graph, directed=False)
            involved = np.isin(label, label[~ok])
        todo = np.flatnonzero(involved)
        current = motion.copy()  # the decided robots' motions, the others' stops
        current.put(todo, check.motion(todo, np.zeros((todo.size, 2))))
        final = given.copy()
        action: dict[int, str] = {}
        for i in todo.tolist():
            nb = np.array(neighbours[i], dtype=np.int64)
            chosen = ("stop", np.zeros(2))
            for name, c in self._candidates(i, given):
                if not c.any():
                    chosen = (name, c)
                    break
                mine = check.motion(np.array([i]), c[None, :])
                here = np.zeros(nb.size, dtype=np.int64)
                if (
                    check.world(mine, np.zeros(1, dtype=np.int64))[0]
                    and check.pairs(mine, current, here, nb).all()
                ):
                    chosen = (name, c)
                    current.put(np.array([i]), mine)
                    break
            final[i] = chosen[1]
            if chosen[0]:
                action[i] = chosen[0]
        return final, action

    def _outcome(self, t: float, n: int, final: FloatArray, action: dict[int, str]) -> SafetyOutcome:
        """The commands, who was stopped and changed, and the ``guard`` event of the step; counts them."""
        robots = tuple(sorted(action))
        self.interventions += len(robots)
        stopped = np.zeros(n, dtype=bool)
        stopped[[r for r in robots if action[r] == "stop"]] = True
        changed = np.zeros(n, dtype=bool)
        changed[list(robots)] = True
        events: tuple[Event, ...] = ()
        if robots:
            events = (Event(t, "guard", robots, {"action": [action[r] for r in robots]}),)
        return SafetyOutcome(
            commands=final, frozen=stopped, released=np.zeros(n, dtype=bool), events=events, changed=changed
        )


@dataclass
class _Motion:
    """Sampled motions of some robots on one grid.

    Corners (K + 1, m, 4, 2), per-interval speed bounds of a footprint point (K, m), pose margins (m,).
    """

    corners: FloatArray
    speed: FloatArray
    pad: FloatArray
    centres: FloatArray  # (K + 1, m, 2)
    rho: FloatArray  # (m,)

    def copy(self) -> _Motion:
        """An independent copy."""
        return _Motion(*(a.copy() for a in (self.corners, self.speed, self.pad, self.centres, self.rho)))

    def put(self, rows: IntArray, other: _Motion) -> None:
        """Replace the motions of ``rows`` by ``other``'s (in order)."""
        self.corners[:, rows] = other.corners
        self.speed[:, rows] = other.speed
        self.pad[rows] = other.pad
        self.centres[:, rows] = other.centres
        self.rho[rows] = other.rho


class _Checks:
    """The checks of one modelled step: motions sampled on one grid from ``start`` to ``until``."""

    def __init__(
        self,
        guard: Guard,
        act: Actuators,
        p: FloatArray,
        dims: FloatArray,
        rho: FloatArray,
        times: tuple[float, float, float],
    ) -> None:
        self.guard, self.act, self.p, self.dims, self.rho = guard, act, p, dims, rho
        self.now, self.start, self.until = times
        self.h = 0.0

    def motion(self, idx: IntArray, cmd: FloatArray) -> _Motion:
        """Robots ``idx`` under commands ``cmd`` (m, 2) issued now."""
        act, rho = self.act, self.rho[idx]
        poses, speeds, h = act.profile(idx, self.p[idx], cmd, self.now, until=self.until, start=self.start)
        self.h = h
        top = np.abs(speeds).max(axis=0)
        pad = act.margin(idx, rho, top[:, 0] * h * (poses.shape[0] - 1))
        # each interval's speed bound: its ends' speeds, plus what a change of target inside it can add
        ends = np.maximum(np.abs(speeds[1:]), np.abs(speeds[:-1]))
        ends = np.minimum(ends + h * np.stack([act.accel[idx], act.rot_accel[idx]], axis=1), top)
        corners = footprint_corners(poses, self.dims[idx])
        return _Motion(corners, ends[..., 0] + ends[..., 1] * rho, pad, poses[..., :2].copy(), rho.copy())

    def world(self, m: _Motion, rows: IntArray) -> BoolArray:
        """Whether the motions ``rows`` of ``m`` keep clear of the obstacles and the site border."""
        reach = np.full(rows.size, np.inf)  # no cheap disc here: every obstacle is checked
        centre = m.corners[0, rows].mean(axis=1)
        return self.guard._world_ok(m.corners[:, rows], centre, reach, m.speed[:, rows] * self.h, m.pad[rows])

    def pairs(self, a: _Motion, b: _Motion, ra: IntArray, rb: IntArray) -> BoolArray:
        """Whether each pair (row ``ra[k]`` of ``a``, row ``rb[k]`` of ``b``) keeps apart."""
        if ra.size == 0:
            return np.ones(0, dtype=bool)
        slack = (a.speed[:, ra] + b.speed[:, rb]) * self.h
        pad = a.pad[ra] + b.pad[rb]
        # the discs around the footprints first (their distance is never more than the footprints'), with
        # the whole margins: a pair they clear, the footprints clear
        gap = np.hypot(*np.moveaxis(a.centres[:, ra] - b.centres[:, rb], -1, 0)) - (a.rho[ra] + b.rho[rb])
        out = self.guard._interval_ok(gap - pad, slack)
        near = np.flatnonzero(~out)
        if near.size:
            d = polygon_distance(a.corners[:, ra[near]], b.corners[:, rb[near]])
            out[near] = self.guard._interval_ok(_padded(d, pad[near]), slack[:, near])
        return out
