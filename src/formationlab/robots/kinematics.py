"""An emulated robot: unicycle motion on exact arcs, with acceleration limits and a command watchdog.

Both emulators (``formationlab robots --link arcos|ros2``) move their robots with :class:`EmulatedRobot`.
It integrates lazily: :meth:`EmulatedRobot.advance` brings the robot from its last time to ``now``, so a
server needs no physics thread, only a call before it reads or changes the state.

Motion model (docs/robots.md, "The emulator"): the commanded ``(v, omega)`` is clipped to the robot's
limits; the actual speeds move towards it at no more than the acceleration limits; within each sub-step of
at most :data:`SUBSTEP` seconds the robot moves on the exact circular arc of the sub-step's mean speeds
(a straight line when ``omega`` is 0). When no command has arrived for ``watchdog`` seconds the target
becomes ``(0, 0)`` and the robot brakes to a stop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

__all__ = ["SUBSTEP", "EmulatedRobot", "arc"]

#: Longest integration sub-step [s].
SUBSTEP = 0.005


def arc(x: float, y: float, th: float, v: float, w: float, dt: float) -> tuple[float, float, float]:
    """The pose after moving at constant ``(v, w)`` for ``dt`` seconds from ``(x, y, th)`` (exact)."""
    if abs(w * dt) < 1e-9:
        return (x + v * dt * math.cos(th), y + v * dt * math.sin(th), th + w * dt)
    th1 = th + w * dt
    r = v / w
    return (x + r * (math.sin(th1) - math.sin(th)), y - r * (math.cos(th1) - math.cos(th)), th1)


def _toward(value: float, target: float, step: float) -> float:
    if target > value:
        return min(target, value + step)
    return max(target, value - step)


@dataclass
class EmulatedRobot:
    """One emulated robot.

    Parameters
    ----------
    x, y, theta : float
        Start pose [m, m, rad] in the emulator's world frame.
    v_max, omega_max : float
        Speed limits [m/s, rad/s]; commands beyond them are clipped.
    accel, rot_accel : float
        Acceleration limits [m/s², rad/s²] (the same for braking).
    watchdog : float
        Seconds without a command after which the robot brakes to a stop (0 or less: never).
    now : float
        The clock's time at the start pose (``time.monotonic()`` in the emulators).
    """

    x: float
    y: float
    theta: float
    v_max: float
    omega_max: float
    accel: float
    rot_accel: float
    watchdog: float = 0.5
    now: float = 0.0
    v: float = 0.0
    omega: float = 0.0
    v_cmd: float = 0.0
    omega_cmd: float = 0.0
    enabled: bool = True
    last_command: float = field(default=-math.inf)
    watchdog_stops: int = 0

    def command(self, v: float, omega: float, now: float) -> None:
        """A new command at time ``now``: clipped to the limits, it is the target from ``now`` on."""
        self.advance(now)
        if not (math.isfinite(v) and math.isfinite(omega)):
            v, omega = 0.0, 0.0
        self.v_cmd = max(-self.v_max, min(self.v_max, v))
        self.omega_cmd = max(-self.omega_max, min(self.omega_max, omega))
        self.last_command = now

    def stop(self, now: float) -> None:
        """Target ``(0, 0)`` from ``now`` on (the robot still brakes at its limits)."""
        self.advance(now)
        self.v_cmd = self.omega_cmd = 0.0

    def _target(self, t: float) -> tuple[float, float]:
        if not self.enabled:
            return (0.0, 0.0)
        if self.watchdog > 0 and t - self.last_command > self.watchdog:
            return (0.0, 0.0)
        return (self.v_cmd, self.omega_cmd)

    def advance(self, now: float) -> None:
        """Move the robot from its last time to ``now`` (nothing when ``now`` is not later)."""
        if now <= self.now:
            return
        # the watchdog fires at a known instant: integrate up to it with the old target, then brake
        fire = self.last_command + self.watchdog if self.watchdog > 0 else math.inf
        if self.now < fire < now:
            self._integrate(fire)
            if self.v_cmd != 0.0 or self.omega_cmd != 0.0:
                self.watchdog_stops += 1
            self.v_cmd = self.omega_cmd = 0.0
        self._integrate(now)

    def _integrate(self, until: float) -> None:
        span = until - self.now
        if span <= 0:
            return
        n = max(1, math.ceil(span / SUBSTEP))
        h = span / n
        tv, tw = self._target(self.now)
        for _ in range(n):
            v1 = _toward(self.v, tv, self.accel * h)
            w1 = _toward(self.omega, tw, self.rot_accel * h)
            self.x, self.y, self.theta = arc(
                self.x, self.y, self.theta, 0.5 * (self.v + v1), 0.5 * (self.omega + w1), h
            )
            self.v, self.omega = v1, w1
        self.theta = math.atan2(math.sin(self.theta), math.cos(self.theta))
        self.now = until

    @property
    def moving(self) -> bool:
        """True while the robot moves or has a non-zero target."""
        return self.v != 0.0 or self.omega != 0.0 or self._target(self.now) != (0.0, 0.0)
