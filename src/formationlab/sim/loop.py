"""The one time loop of formationlab: plant, controller and recorder, one fixed step at a time."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from formationlab._typing import FloatArray
from formationlab.control.protocol import Controller
from formationlab.control.safety.motion import Actuators, MotionModel
from formationlab.results.trajectory import Trajectory
from formationlab.sim.plant import INTEGRATORS, advance
from formationlab.sim.recorder import Recorder

__all__ = ["Loop", "Progress", "ProgressCallback"]


@dataclass(frozen=True)
class Progress:
    """What a progress callback receives: step ``k`` of ``n_steps`` at simulated time ``t``."""

    k: int
    n_steps: int
    t: float


ProgressCallback = Callable[[Progress], None]


class Loop:
    """Step a controller against the simulated robots: ``reset()``, ``step()`` until ``done``, ``result()``.

    At step ``k`` (time ``t_k = k dt``) the controller gets the poses, its commands are recorded and held
    over ``[t_k, t_k+1)`` by the plant (:func:`formationlab.sim.plant.advance`). After the last step the
    controller is asked once more, at ``t_N``, for the state channels of the last sample.

    Parameters
    ----------
    controller : Controller
    start : array_like, shape (N, 3)
    n_steps : int
    integrator : {"zoh", "rk4"}
        ``rk4`` needs a controller with ``closed_loop(t, poses, record)`` (the leader-follower one).
    footprints : array_like, shape (N, 2)
        Vehicle length and width, recorded with the run.
    meta : mapping
        Run information stored with the trajectory (scenario name, seed, controller settings).
    static : mapping of arrays
        Channels that do not change over the run (the formation's tree and offsets, the leader path).
    callback : callable, optional
        Called with a :class:`Progress` about 200 times over the run.
    motion : MotionModel, optional
        How the robots carry out their commands (latency, acceleration limits, quantisation;
        docs/theory.md §12.4); None or ideal: at once and exactly, the plant of ``integrator``.
    """

    def __init__(
        self,
        controller: Controller,
        start: ArrayLike,
        n_steps: int,
        *,
        integrator: str = "zoh",
        footprints: ArrayLike | None = None,
        meta: Mapping[str, Any] | None = None,
        static: Mapping[str, Any] | None = None,
        callback: ProgressCallback | None = None,
        motion: MotionModel | None = None,
    ) -> None:
        if integrator not in INTEGRATORS:
            raise ValueError(f"integrator = {integrator!r}: allowed {', '.join(INTEGRATORS)}")
        self.controller = controller
        self.start = np.array(start, dtype=float)
        n = self.start.shape[0]
        self.n_steps = int(n_steps)
        self.dt = float(controller.dt)
        self.integrator = integrator
        self.footprints = np.ones((n, 2)) if footprints is None else np.asarray(footprints, dtype=float)
        self.meta = dict(meta or {})
        self.static = dict(static or {})
        self.callback = callback
        self._every = max(1, self.n_steps // 200)
        self.k = -1
        self.recorder = Recorder(self.n_steps, n, self.dt)
        self.motion = None if motion is None or motion.ideal else motion
        self.actuators: Actuators | None = None

    def reset(self) -> FloatArray:
        """Put the robots at the start poses and reset the controller; returns the poses (N, 3)."""
        self.recorder = Recorder(self.n_steps, self.start.shape[0], self.dt)
        self.recorder.poses[0] = self.start
        self.controller.reset(self.start)
        if self.motion is not None:
            self.actuators = Actuators(self.motion, self.dt, self.start.shape[0])
        self.k = 0
        start: FloatArray = self.recorder.poses[0].copy()
        return start

    @property
    def done(self) -> bool:
        """True once all ``n_steps`` steps are taken (and the last sample recorded)."""
        return self.k > self.n_steps

    @property
    def poses(self) -> FloatArray:
        """The robots' current poses (N, 3)."""
        now: FloatArray = self.recorder.poses[min(self.k, self.n_steps)]
        return now

    def step(self) -> FloatArray:
        """One control period; returns the new poses (N, 3), a copy."""
        self._advance()
        return self.poses.copy()

    def _advance(self) -> None:
        """One control period, written into the recorder's arrays (no copy)."""
        if self.k < 0:
            raise RuntimeError("reset() the simulation first")
        if self.done:
            raise RuntimeError("the run is over: all steps are taken")
        rec = self.recorder
        k = self.k
        t = float(rec.t[k])
        cmd, record = self.controller.step(t, rec.poses[k])
        if k == self.n_steps:  # the last sample: its state only
            rec.final(record)
            self.k += 1
            return
        rec.step(k, cmd, record)
        if self.actuators is not None:
            rec.poses[k + 1] = self._carry_out(rec.poses[k], cmd, t)
        else:
            rec.poses[k + 1] = self._plant(rec.poses[k], cmd, t, record)
        self.k += 1
        if self.callback is not None and (k % self._every == 0 or k == self.n_steps - 1):
            self.callback(Progress(k + 1, self.n_steps, float(rec.t[k + 1])))
        if self.k == self.n_steps:
            self._advance()  # record the last sample's state

    def _carry_out(self, poses: FloatArray, cmd: FloatArray, t: float) -> FloatArray:
        """The poses after the step under the motion model: the commands delayed, ramped and rounded."""
        act = self.actuators
        if act is None:
            raise RuntimeError("the plant has no motion model: reset() the loop first")
        u = act.shape(cmd)
        idx = np.arange(poses.shape[0])
        out, _, _ = act.profile(idx, poses, u, t, until=t + self.dt)
        act.commit(t, u)
        end: FloatArray = out[-1]
        return end

    def _plant(self, poses: FloatArray, cmd: FloatArray, t: float, record: Any) -> FloatArray:
        """The poses after the step, the commands held (``zoh``) or the closed loop (``rk4``)."""
        law = None
        integrator = self.integrator
        if record.guarded is not None and record.guarded.any():
            integrator = "zoh"  # the guard changed a command: hold the commands it checked over the step
        if integrator == "rk4":
            closed_loop = getattr(self.controller, "closed_loop")  # noqa: B009

            def law(tt: float, p: FloatArray) -> FloatArray:
                return np.asarray(closed_loop(tt, p, record), dtype=float)

        return advance(poses, cmd, self.dt, t, integrator, law)

    def run(self) -> Trajectory:
        """Reset, step until done, and return the result."""
        self.reset()
        while not self.done:
            self._advance()
        return self.result()

    def result(self) -> Trajectory:
        """The recorded run (complete once ``done``)."""
        rec = self.recorder
        return Trajectory(
            scenario=str(self.meta.get("scenario", "custom")),
            seed=self.meta.get("seed"),
            dt=self.dt,
            t=rec.t,
            poses=rec.poses,
            commands=rec.commands,
            footprints=self.footprints,
            channels={**rec.channels, **self.static},
            events=[e.as_dict() for e in rec.events],
            meta={k: v for k, v in self.meta.items() if k not in ("scenario", "seed")},
        )
