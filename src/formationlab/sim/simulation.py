"""``Simulation(scenario, seed)``: a scenario run through the one time loop."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from formationlab.control.leader_follower import Law, LeaderFollowerController
from formationlab.control.protocol import Controller
from formationlab.control.swarm.controller import SwarmController
from formationlab.core.budget import check_run_size
from formationlab.core.formations import Formation
from formationlab.core.models import Bounds
from formationlab.core.paths import Path
from formationlab.results.trajectory import Trajectory
from formationlab.scenarios import AnyScenario, SwarmScenario
from formationlab.sim.build import build, motion_for
from formationlab.sim.loop import Loop, ProgressCallback

__all__ = ["Simulation", "simulate_formation"]


class Simulation(Loop):
    """A scenario's run, step by step: ``reset()``, ``step()`` while not ``done``, then ``result()``.

    ``fl.run_scenario`` is this loop run to the end, plus the claims. Stepping by hand gives the same
    result, and lets one look at (or plot) the state between steps::

        sim = fl.Simulation(fl.load_scenario("fig5.8a"), seed=3)
        sim.reset()
        while not sim.done:
            poses = sim.step()
        result = sim.result()

    Parameters
    ----------
    scenario : Scenario or SwarmScenario
    seed : int, Generator or None
        The run's seed (None: the scenario's); see :mod:`formationlab.sim.build` for its streams.
    t_final : float, optional
        Override of the scenario's duration.
    callback : callable, optional
        Progress callback (about 200 calls).
    controller : Controller, optional
        A controller of one's own (the :class:`~formationlab.control.protocol.Controller` protocol) run
        instead of the scenario's, from the same start poses, with the same plant, footprints and run
        information. Its ``dt`` must be the scenario's and its ``kind`` names what the run is
        (``"leader-follower"`` or ``"swarm"``).
    """

    def __init__(
        self,
        scenario: AnyScenario,
        seed: int | np.random.Generator | None = None,
        *,
        t_final: float | None = None,
        callback: ProgressCallback | None = None,
        controller: Controller | None = None,
    ) -> None:
        horizon = scenario.t_final if t_final is None else float(t_final)
        if not horizon > 0:
            raise ValueError(f"t_final = {horizon} must be > 0")
        used_seed, start, ctrl, info = build(scenario, seed, horizon)
        if controller is not None:
            ctrl = _own(controller, scenario.dt)
        self.scenario = scenario
        meta: dict[str, Any] = {"scenario": scenario.name, "seed": used_seed, "controller": ctrl.kind}
        static: dict[str, Any] = {}
        n = start.shape[0]
        if scenario.obstacles:
            meta["obstacles"] = [ob.as_dict() for ob in scenario.obstacles]
        if isinstance(scenario, SwarmScenario):
            footprints = scenario.vehicle_footprints
            meta.update(
                radius=scenario.radius,
                v_max=scenario.params.v_max,
                site=scenario.site,
                assignment_rule=scenario.assignment,
                omega_max=scenario.params.omega_max,
                v_rev=scenario.params.v_rev,
            )
            integrator = "zoh"
        else:
            footprints = scenario.vehicle_footprints  # zeros (points) unless [vehicles] gives sizes
            form = scenario.formation
            meta.update(tolerance=scenario.tolerance, **info)
            static = _formation_channels(form, scenario.path)
            integrator = scenario.integrator
        super().__init__(
            ctrl,
            start,
            check_run_size(n, horizon, scenario.dt),
            integrator=integrator,
            footprints=footprints,
            meta=meta,
            static=static,
            callback=callback,
            motion=motion_for(scenario),
        )

    def result(self) -> Trajectory:
        """The recorded run; a swarm run also gets its final assignment and the slot speeds."""
        res = super().result()
        ctrl = self.controller
        if isinstance(ctrl, SwarmController) and ctrl.first_assignment is not None:
            channels = dict(res.channels)
            channels["assignment"] = ctrl.slot_of
            channels["slot_speeds"] = ctrl.slot_speeds
            slots = channels.get("slots")
            if slots is not None and self.done:  # the last sample's slots, as the formation has them
                slots[-1] = ctrl.formation.at(float(res.t[-1]))[ctrl.slot_of]
            return dataclasses.replace(res, channels=channels)
        return res


def _own(controller: Controller, dt: float) -> Controller:
    """A user's controller, checked against the protocol and the scenario's control period."""
    if not isinstance(controller, Controller):
        raise TypeError(
            f"controller = {type(controller).__name__}: expected the Controller protocol"
            " (dt, kind, reset(poses), step(t, poses) -> (commands, StepRecord))"
        )
    if controller.kind not in ("leader-follower", "swarm"):
        raise ValueError(f"controller.kind = {controller.kind!r}: allowed 'leader-follower', 'swarm'")
    if controller.dt != dt:
        raise ValueError(f"controller.dt = {controller.dt!r}: must be the scenario's dt = {dt!r}")
    return controller


def simulate_formation(
    formation: Formation,
    path: Path,
    initial: ArrayLike,
    *,
    dt: float,
    t_final: float | None = None,
    lam: ArrayLike = (0.5, 0.5),
    bounds: Bounds | None = None,
    integrator: str = "zoh",
    law: Law = "corrected",
    tolerance: float = 0.05,
    name: str = "custom",
    callback: ProgressCallback | None = None,
) -> Trajectory:
    """Simulate a leader-follower formation with fixed gains along a leader path (no scenario file).

    ``initial`` (N, 3) are the start poses, leader first; ``t_final`` defaults to the path's duration.
    The run goes through the same loop as every scenario (:class:`~formationlab.sim.loop.Loop`).
    """
    lim = bounds or Bounds()
    horizon = path.duration if t_final is None else float(t_final)
    if not horizon > 0:
        raise ValueError(f"t_final = {horizon} must be > 0")
    ctrl = LeaderFollowerController(formation, lam, lim, law, path=path, dt=dt)
    return Loop(
        ctrl,
        initial,
        check_run_size(formation.n_robots, horizon, dt),
        integrator=integrator,
        footprints=np.zeros((formation.n_robots, 2)),
        meta={
            "scenario": name,
            "seed": None,
            "controller": ctrl.kind,
            "tolerance": tolerance,
            "tuning": "fixed",
        },
        static=_formation_channels(formation, path),
        callback=callback,
    ).run()


def _formation_channels(formation: Formation, path: Path) -> dict[str, Any]:
    """The static channels of a leader-follower run: tree, offsets, slots and the leader path."""
    return {
        "parent": np.asarray(formation.parent, dtype=np.int64),
        "offsets": np.asarray(formation.offsets, dtype=float),
        "slots": formation.slots(),
        "segments": np.asarray(path.segments, dtype=float),
    }
