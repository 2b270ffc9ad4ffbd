"""A safety filter of one's own in the chapter's swarm controller.

A safety filter is anything with ``reset(n_robots)`` and ``filter(t, poses, nominal, context) ->
SafetyOutcome`` (``formationlab.SafetyFilter``, src/formationlab/control/safety/protocol.py). A scenario's
``[safety] method`` picks one of the library's (the table of control/safety/methods.py); one's own goes in
through the controller's ``safety=`` argument, and the controller then runs in ``fl.Loop``, the loop
``fl.Simulation`` uses. After any filter the controller's hard guard still checks every command, and
``fl.check_safety_filter`` checks a filter against the contract before it drives anything.

The script first builds the controller exactly as ``formationlab run fig5.8a --set safety.method=none``
does (and checks that it gives that run bit for bit), then swaps in ``BrakeBehind``: a vehicle slows down
when another is close in front of it.

Run from the repository root: ``python examples/own_safety_filter.py`` (about ten seconds).
"""

import numpy as np

import formationlab as fl
from formationlab.core import min_separation, wrap_angle
from formationlab.sim.build import streams

T_FINAL = 60.0
SEED = 1


class BrakeBehind:
    """Scale a vehicle's forward speed down to 0 as the nearest vehicle within 60 degrees ahead of it
    comes from ``slow`` to ``stop`` metres (centre to centre)."""

    def __init__(self, slow: float = 9.0, stop: float = 6.0) -> None:
        self.slow, self.stop = slow, stop
        self.braked = 0  # vehicle-steps this filter slowed

    def reset(self, n_robots):
        self.braked = 0

    def filter(self, t, poses, nominal, context):
        p = np.asarray(poses, dtype=float)
        cmd = np.array(nominal, dtype=float)
        d = p[None, :, :2] - p[:, None, :2]  # d[i, j]: from i to j
        dist = np.hypot(d[..., 0], d[..., 1])
        bearing = wrap_angle(np.arctan2(d[..., 1], d[..., 0]) - p[:, None, 2])
        ahead = (np.abs(bearing) < np.pi / 3) & (dist > 0)
        nearest = np.where(ahead, dist, np.inf).min(axis=1)
        scale = np.clip((nearest - self.stop) / (self.slow - self.stop), 0.0, 1.0)
        forward = cmd[:, 0] > 0
        cmd[forward, 0] *= scale[forward]
        changed = forward & (scale < 1.0)
        self.braked += int(changed.sum())
        none = np.zeros(len(p), dtype=bool)
        return fl.SafetyOutcome(commands=cmd, frozen=none, released=none, changed=changed)


def controller(scenario: fl.SwarmScenario, safety) -> fl.SwarmController:
    """The swarm controller of ``formationlab run`` for this seed (sim/build.py), with ``safety``."""
    _, s = streams(SEED, scenario.seed)  # the run's random streams; the PSO draws from s.controller
    return fl.SwarmController(
        scenario.params,
        scenario.formation,
        scenario.assignment,
        s.controller,
        safety=safety,
        footprints=scenario.vehicle_footprints,
        guard=fl.guard_for(scenario),
    )


def report(name: str, run: fl.Trajectory) -> int:
    guard = sum(len(e["robots"]) for e in run.events if e["type"] == "guard")
    print(
        f"{name:22s} min separation {min_separation(run.poses):5.2f} m, guard interventions {guard:3d}, "
        f"final mean slot error {run.slot_error()[-1].mean():.3f} m"
    )
    return guard


if __name__ == "__main__":
    scenario = fl.load_scenario("fig5.8a", overrides={"safety.method": "none"})
    sim = fl.Simulation(scenario, SEED, t_final=T_FINAL)
    reference = sim.run()  # formationlab run fig5.8a --set safety.method=none --t-final 60

    def loop(safety) -> fl.Trajectory:
        return fl.Loop(controller(scenario, safety), sim.start, sim.n_steps, footprints=sim.footprints).run()

    again = loop(fl.PassThrough())  # "none" built by hand: the same run, bit for bit
    assert np.array_equal(again.poses, reference.poses), "the hand-built controller differs from the run's"
    print("hand-built controller reproduces `--set safety.method=none`: yes")
    report("no filter", again)
    mine = BrakeBehind()
    assert isinstance(mine, fl.SafetyFilter)
    fl.check_safety_filter(mine)  # shapes, reset, determinism, commands unchanged with nobody near
    print("BrakeBehind keeps the SafetyFilter contract (fl.check_safety_filter): yes")
    braked = loop(mine)
    report("own filter BrakeBehind", braked)
    print(f"BrakeBehind slowed {mine.braked} vehicle-steps")
    assert mine.braked > 0
    assert not np.array_equal(braked.poses, reference.poses)
    print("own safety filter: OK")
