"""A controller of one's own, run in formationlab's simulation loop.

A controller is anything with ``dt``, ``kind``, ``reset(poses)`` and ``step(t, poses) -> (commands,
StepRecord)`` (``formationlab.Controller``, src/formationlab/control/protocol.py); ``fl.Simulation(scenario,
controller=mine)`` runs it instead of the scenario's own, from the same start poses. Here
each vehicle of ``fig5.8a`` pursues its moving slot (assigned once, Hungarian), and the library's hard
guard (``fl.guard_for``, itself a SafetyFilter) keeps the footprints apart. The script compares it with the
chapter's swarm controller from the same start poses.

Run from the repository root: ``python examples/own_controller.py`` (a few seconds).
"""

import numpy as np

import formationlab as fl
from formationlab.core import assign, min_separation, wrap_angle

T_FINAL = 80.0


class PursuitController:
    """Each vehicle heads for a point ``lookahead`` ahead of its slot, at the slot's speed plus ``gain`` times
    how far the slot is ahead of it (turn-rate steering)."""

    kind = "swarm"

    def __init__(self, scenario: fl.SwarmScenario, gain: float = 0.5, lookahead: float = 3.0) -> None:
        self.dt = scenario.dt
        self.formation = scenario.formation  # the moving virtual vehicles: .at(t) -> (m, 2)
        self.v_max, self.omega_max = scenario.params.v_max, scenario.params.omega_max
        self.footprints = scenario.vehicle_footprints
        self.guard = fl.guard_for(scenario)
        self.gain, self.lookahead = gain, lookahead

    def reset(self, poses):
        poses = np.asarray(poses, dtype=float)
        self.slot_of = assign(poses, self.formation.at(0.0), "hungarian").slot
        self.guard.reset(len(poses))

    def step(self, t, poses):
        poses = np.asarray(poses, dtype=float)
        slots = self.formation.at(t)[self.slot_of]
        ahead = self.formation.at(t + self.dt)[self.slot_of]  # where the slot will be after this step
        aim = ahead + np.array([self.lookahead, 0.0])  # ahead of the slot, on the line it moves along
        d = aim - poses[:, :2]
        turn = wrap_angle(np.arctan2(d[:, 1], d[:, 0]) - poses[:, 2])
        c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
        behind = (ahead[:, 0] - poses[:, 0]) * c + (ahead[:, 1] - poses[:, 1]) * s  # slot ahead along heading
        speed = np.linalg.norm(ahead - slots, axis=1) / self.dt
        v = np.clip((speed + self.gain * behind) * np.maximum(np.cos(turn), 0.0), 0.0, self.v_max)
        omega = np.clip(turn / self.dt, -self.omega_max, self.omega_max)
        nominal = np.column_stack([v, omega])
        safe = self.guard.filter(t, poses, nominal, fl.SafetyContext(self.footprints))
        none = np.zeros(len(poses), dtype=bool)
        record = fl.StepRecord(
            t=t,
            nominal=nominal,
            saturated=np.zeros((len(poses), 2), dtype=bool),
            frozen=none,
            released=none,
            events=safe.events,
            slots=slots,  # recorded: the result's slot_error() and plots use them
            guarded=safe.changed,
        )
        return safe.commands, record


def established(run: fl.Trajectory, radius: float) -> float | None:
    """First time every vehicle is within ``radius`` of its slot (None: never)."""
    inside = (run.slot_error() < radius).all(axis=1)
    return float(run.t[np.argmax(inside)]) if inside.any() else None


if __name__ == "__main__":
    scenario = fl.load_scenario("fig5.8a")
    sim = fl.Simulation(scenario, seed=1, t_final=T_FINAL)  # the chapter's controller, and the start poses
    chapter = sim.run()
    mine = PursuitController(scenario)
    assert isinstance(mine, fl.Controller)  # the protocol is structural: no base class needed
    run = fl.Simulation(scenario, seed=1, t_final=T_FINAL, controller=mine).run()  # a Trajectory, as any run
    assert np.array_equal(run.poses[0], chapter.poses[0])  # the same start poses
    for name, res in (("chapter's swarm controller", chapter), ("own pursuit controller", run)):
        err = res.slot_error()[-1]
        t_est = established(res, scenario.radius)
        guard = sum(len(e["robots"]) for e in res.events if e["type"] == "guard")
        print(
            f"{name:27s} established at {t_est} s, final mean slot error {err.mean():.3f} m, "
            f"min separation {min_separation(res.poses):.2f} m, guard interventions {guard}"
        )
    assert run.poses.shape == chapter.poses.shape
    assert run.slot_error()[-1].max() < scenario.radius, "the pursuit law should reach its slots"
    print("own controller: OK")
