"""How a robot carries out a command: latency, acceleration limits, quantisation (docs/theory.md §12.4).

A command ``u_k`` issued at ``t_k`` becomes the robot's target at ``t_k + latency``, rounded to the
robot's command steps (ARCOS takes ``VEL`` in whole mm/s and ``RVEL`` in whole deg/s) and clipped to its
limits. The actual speeds move toward the target at no more than the acceleration limits (the same for
braking), so ``v(t)`` and ``omega(t)`` are piecewise linear. The pose follows them on short arcs: each
sub-step of at most :data:`SUBSTEP` seconds is the exact arc of its mean speeds, the rule of the emulated
robots (:mod:`formationlab.robots.kinematics`).

:class:`Actuators` keeps what one group of robots has been told, and gives the same motion to the plant
(:mod:`formationlab.sim.plant`, which carries a step out) and to the guard (which checks a candidate
before it is sent, over the step and on until the robot has braked to rest).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from formationlab._typing import FloatArray, IntArray
from formationlab.core.geometry import wrap_angle
from formationlab.core.models import arc_chord

__all__ = ["SUBSTEP", "Actuators", "MotionModel"]

#: Longest sub-step [s] of the motion's integration, and the spacing of the guard's samples of it.
SUBSTEP = 0.02
#: Seconds of past states kept, so that a pose measured that long ago is carried forward exactly.
KEPT = 2.0


@dataclass(frozen=True)
class MotionModel:
    """What the guard and the plant assume about the robots (every field's default: ideal).

    Attributes
    ----------
    accel, rot_accel : array_like
        Acceleration limits per robot (or one for all) [m/s², rad/s²], braking too; ``inf``: none.
    latency : float
        Seconds from a command's issue until it is the robot's target.
    quantize : tuple of float
        Steps ``(v, omega)`` [m/s, rad/s] the robot rounds its command to; 0: none.
    hold : float
        Seconds a command may stay the target beyond its step: how late the next command may be issued.
    limits : array_like, shape (N, 3), optional
        Per robot ``(v_lo, v_hi, omega_max)``: every command is clipped to them before it is checked.
    pose_margin : array_like
        How far a measured position may lie from the truth [m], per robot or one for all.
    heading_margin : array_like
        How far a measured heading may lie from the truth [rad], per robot or one for all.
    """

    accel: ArrayLike = math.inf
    rot_accel: ArrayLike = math.inf
    latency: float = 0.0
    quantize: tuple[float, float] = (0.0, 0.0)
    hold: float = 0.0
    limits: ArrayLike | None = None
    pose_margin: ArrayLike = 0.0
    heading_margin: ArrayLike = 0.0

    def __post_init__(self) -> None:
        a, ra = np.asarray(self.accel, dtype=float), np.asarray(self.rot_accel, dtype=float)
        if not ((a > 0).all() and (ra > 0).all()):
            raise ValueError(f"accel {self.accel} and rot_accel {self.rot_accel} must be > 0 (inf: none)")
        for name in ("latency", "hold"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} {value} must be a finite number of seconds >= 0")
        q = np.asarray(self.quantize, dtype=float)
        if q.shape != (2,) or not (np.isfinite(q).all() and (q >= 0).all()):
            raise ValueError(f"quantize {self.quantize} must be two finite steps >= 0")
        for name in ("pose_margin", "heading_margin"):
            m = np.asarray(getattr(self, name), dtype=float)
            if not (np.isfinite(m).all() and (m >= 0).all()):
                raise ValueError(f"{name} {getattr(self, name)} must be finite and >= 0")

    @property
    def ideal(self) -> bool:
        """Whether the robots do at once and exactly what they are told, from exact poses."""
        instant = bool(np.isinf(self.accel).all() and np.isinf(self.rot_accel).all())
        margins = np.concatenate([np.ravel(self.pose_margin), np.ravel(self.heading_margin)])
        exact = not (margins > 0).any()
        at_once = self.latency == 0 and self.hold == 0
        return instant and exact and at_once and self.quantize == (0.0, 0.0) and self.limits is None


def _toward(value: FloatArray, target: FloatArray, rate: FloatArray, span: FloatArray) -> FloatArray:
    """``value`` moved toward ``target`` by at most ``rate * span`` (no change over a span of 0)."""
    step = np.where(span > 0, rate, 0.0) * np.maximum(span, 0.0)  # an infinite rate over no time: 0
    up, down = np.minimum(target, value + step), np.maximum(target, value - step)
    out: FloatArray = np.where(target > value, up, down)
    return out


class Actuators:
    """The commanded and actual speeds of ``n`` robots under a :class:`MotionModel`, step by step.

    The state is the robots' speeds at the *origin* (the start of the last committed step) and the commands
    issued since they became targets; :meth:`profile` integrates a candidate's motion from any later time.
    """

    def __init__(self, model: MotionModel, dt: float, n: int) -> None:
        self.model, self.dt, self.n = model, float(dt), int(n)
        self.accel = np.broadcast_to(np.asarray(model.accel, dtype=float), (n,)).copy()
        self.rot_accel = np.broadcast_to(np.asarray(model.rot_accel, dtype=float), (n,)).copy()
        self.pose_margin = np.broadcast_to(np.asarray(model.pose_margin, dtype=float), (n,)).copy()
        self.heading_margin = np.broadcast_to(np.asarray(model.heading_margin, dtype=float), (n,)).copy()
        lim = model.limits
        self.limits = None if lim is None else np.broadcast_to(np.asarray(lim, dtype=float), (n, 3)).copy()
        self.origin = 0.0
        self.speeds = np.zeros((n, 2))  # actual (v, omega) at the origin
        self.speeds_before = self.speeds  # at the origin before
        self.issued: list[tuple[float, FloatArray]] = []  # (time it becomes the target, command)
        self.active = np.zeros((n, 2))  # the target at the origin
        #: the states after the last commits, ``(origin, speeds, active, pending)``, for poses measured
        #: before the origin (:meth:`catch_up`); and every command since the oldest, ``(issued, acts, u)``
        self.past: list[tuple[float, FloatArray, FloatArray, list[tuple[float, FloatArray]]]] = []
        self.log: list[tuple[float, float, FloatArray]] = []

    # -- commands --------------------------------------------------------------------------------------

    def clip(self, cmd: ArrayLike, idx: IntArray | None = None) -> FloatArray:
        """Commands (m, 2) of robots ``idx`` (default: all) clipped to their limits."""
        u = np.array(cmd, dtype=float)
        if self.limits is not None:
            lim = self.limits if idx is None else self.limits[idx]
            u[:, 0] = np.clip(u[:, 0], lim[:, 0], lim[:, 1])
            u[:, 1] = np.clip(u[:, 1], -lim[:, 2], lim[:, 2])
        return u

    def shape(self, cmd: ArrayLike, idx: IntArray | None = None) -> FloatArray:
        """Commands (m, 2) as robots ``idx`` take them: clipped to their limits, then rounded to the steps.

        A rounding beyond a limit goes back one step, so the result stays within the limits.
        """
        u = self.clip(cmd, idx)
        for c, q in enumerate(self.model.quantize):
            if q > 0:
                u[:, c] = q * np.round(u[:, c] / q)
                if self.limits is not None:
                    lim = self.limits if idx is None else self.limits[idx]
                    hi, lo = (lim[:, 1], lim[:, 0]) if c == 0 else (lim[:, 2], -lim[:, 2])
                    u[:, c] = np.where(u[:, c] > hi, u[:, c] - q, u[:, c])
                    u[:, c] = np.where(u[:, c] < lo, u[:, c] + q, u[:, c])
        return u

    # -- the motion ------------------------------------------------------------------------------------

    def _segments(self, now: float, cmd: FloatArray, idx: IntArray) -> tuple[FloatArray, FloatArray]:
        """Start times (relative to the origin) and targets (m, S, 2) of the robots' targets from the origin.

        The active target, the pending commands, ``cmd`` from ``now + latency``, and from one step (and the
        hold) later a stop: the motion checked ends at rest.
        """
        lat = self.model.latency
        starts = [0.0] + [t - self.origin for t, _ in self.issued] + [now + lat - self.origin]
        starts.append(now + self.dt + self.model.hold + lat - self.origin)
        targets = [self.active[idx]] + [u[idx] for _, u in self.issued] + [cmd, np.zeros_like(cmd)]
        return np.array(starts), np.stack(targets, axis=1)

    def speeds_at(
        self,
        idx: IntArray,
        starts: FloatArray,
        targets: FloatArray,
        tau: FloatArray,
        initial: FloatArray | None = None,
    ) -> FloatArray:
        """Actual speeds (m, T, 2) of robots ``idx`` at times ``tau`` (T,) after the origin.

        ``initial`` (m, 2): their speeds at the origin (default: the present origin's).
        """
        v0 = self.speeds[idx] if initial is None else initial
        v = np.repeat(v0[:, None, :], tau.size, axis=1)
        rate = np.stack([self.accel[idx], self.rot_accel[idx]], axis=1)[:, None, :]
        ends = np.append(starts[1:], np.inf)
        for s, e, g in zip(starts, ends, np.moveaxis(targets, 1, 0), strict=True):
            span = (np.minimum(tau, e) - s)[None, :, None]
            v = _toward(v, g[:, None, :], rate, span)
        return v

    def rest_time(self, idx: IntArray, starts: FloatArray, targets: FloatArray) -> float:
        """Seconds after the origin by which robots ``idx`` are at rest (the stop's start plus braking)."""
        stop = float(starts[-1])
        v = self.speeds_at(idx, starts, targets, np.array([stop]))[:, 0]
        brake = np.concatenate([np.abs(v[:, 0]) / self.accel[idx], np.abs(v[:, 1]) / self.rot_accel[idx]])
        brake = np.where(np.isfinite(brake), brake, 0.0)
        return stop + float(brake.max(initial=0.0))

    def profile(
        self,
        idx: IntArray,
        poses: FloatArray,
        cmd: FloatArray,
        now: float,
        until: float | None = None,
        start: float | None = None,
    ) -> tuple[FloatArray, FloatArray, float]:
        """Poses (K + 1, m, 3) of robots ``idx`` from ``start``, their speeds (K + 1, m, 2), the spacing [s].

        ``cmd`` are their commands issued at ``now``, ``poses`` theirs at ``start`` (default ``now``). The
        samples are :data:`SUBSTEP` or closer apart (from ``now``: the step's end ``now + dt`` among them);
        without ``until`` they go on until every robot is at rest.
        """
        starts, targets = self._segments(now, cmd, idx)
        begin = (now if start is None else start) - self.origin
        end = self.rest_time(idx, starts, targets) if until is None else until - self.origin
        n_step = max(1, math.ceil(self.dt / SUBSTEP - 1e-9))
        h = self.dt / n_step
        k = max(1, math.ceil((end - begin) / h - 1e-9))
        tau = begin + h * np.arange(k + 1)
        speeds = self.speeds_at(idx, starts, targets, tau)
        mean = 0.5 * (speeds[:, 1:] + speeds[:, :-1])  # (m, K, 2)
        dtheta = mean[..., 1] * h
        heading = poses[:, 2:3] + np.concatenate([np.zeros((idx.size, 1)), np.cumsum(dtheta, axis=1)], axis=1)
        chord = arc_chord(mean[..., 0], dtheta, h)
        mid = heading[:, :-1] + 0.5 * dtheta
        zero = np.zeros((idx.size, 1))
        x = poses[:, 0:1] + np.concatenate([zero, np.cumsum(chord * np.cos(mid), axis=1)], axis=1)
        y = poses[:, 1:2] + np.concatenate([zero, np.cumsum(chord * np.sin(mid), axis=1)], axis=1)
        out = np.stack([x, y, wrap_angle(heading)], axis=-1)
        return np.moveaxis(out, 1, 0), np.moveaxis(speeds, 1, 0), h

    def catch_up(self, poses: FloatArray, times: FloatArray, to: float, now: float) -> FloatArray:
        """Poses (N, 3) measured at ``times`` (N,), carried to ``to`` by the commands issued before ``now``.

        A pose measured before the origin is carried from the last state kept before it (the last
        :data:`KEPT` seconds are kept; an older pose is carried from the oldest); one measured after ``to``
        is taken as it is.
        """
        out = np.array(poses, dtype=float)
        for i in np.flatnonzero(np.asarray(times) < to).tolist():
            o, v0, active, pending = self._state_before(float(times[i]))
            later = [(e, u) for t, e, u in self.log if t > o]
            starts = np.array([0.0] + [e - o for e, _ in pending + later])
            targets = np.stack([active[i]] + [u[i] for _, u in pending + later])[None]
            s = max(float(times[i]), o)
            m = max(1, math.ceil((to - s) / SUBSTEP))
            h = (to - s) / m
            tau = s - o + h * np.arange(m + 1)
            sp = self.speeds_at(np.array([i]), starts, targets, tau, v0[i : i + 1])[0]
            for v, w in 0.5 * (sp[1:] + sp[:-1]):
                chord = float(arc_chord(v, w * h, h))
                mid = out[i, 2] + 0.5 * w * h
                out[i, 0] += chord * math.cos(mid)
                out[i, 1] += chord * math.sin(mid)
                out[i, 2] = math.remainder(out[i, 2] + w * h, math.tau)
        return out

    def _state_before(self, t: float) -> tuple[float, FloatArray, FloatArray, list[tuple[float, FloatArray]]]:
        """The latest kept state whose origin is at or before ``t`` (the oldest kept when none is)."""
        now = (self.origin, self.speeds, self.active, self.issued)
        if t >= self.origin or not self.past:
            return now
        return next((st for st in reversed(self.past) if st[0] <= t), self.past[0])

    def commit(self, now: float, cmd: ArrayLike) -> None:
        """``cmd`` (N, 2) is issued at ``now``: the origin moves to ``now``, the command joins the queue."""
        u = np.array(cmd, dtype=float)
        idx = np.arange(self.n)
        starts, targets = self._segments(now, u, idx)
        tau = np.array([now - self.origin])
        self.speeds_before = self.speeds
        self.speeds = self.speeds_at(idx, starts[:-1], targets[:, :-1], tau)[:, 0]
        self.past.append((self.origin, self.speeds_before, self.active, list(self.issued)))
        self.issued.append((now + self.model.latency, u))
        self.log.append((now, now + self.model.latency, u))
        self.origin = now
        while self.issued and self.issued[0][0] <= now:
            self.active = self.issued.pop(0)[1]
        self.past = [st for st in self.past if st[0] >= now - KEPT]
        oldest = self.past[0][0] if self.past else now
        self.log = [e for e in self.log if e[0] > oldest - 1e-12]

    def margin(self, idx: IntArray, rho: FloatArray, path: FloatArray) -> FloatArray:
        """How far the true footprints may lie from the predicted ones: position, plus heading times reach."""
        out: FloatArray = self.pose_margin[idx] + self.heading_margin[idx] * (rho + path)
        return out
