"""Scale: the swarm step per robot at N = 1000 and 10,000, against ORCA at the same N, and whole runs.

For each built-in (``swarm-1k``, ``swarm-10k``) a short run is split into its parts, timed in this
process: building the run (start poses), the simulation loop (``Simulation.run``: the first assignment,
the steps, the result), and judging it (summary metrics and claims, ``judge``). Printed: the time per
step and per robot-step (the median step), the median ORCA step (pyrvo, RVO2) over the same start positions
and first slots as the anchor, one ORCA step timed just before each of ours (a machine whose speed drifts
then slows both alike), the ratio of the two, the same ratio against ORCA steps run one after another
at the end (ORCA's data then stay in the caches between its steps: a faster anchor), the whole run over
its loop, and the process's peak resident memory.

    python benchmarks/bench_scale.py [--steps 20] [--sizes 1000 10000] [--orca-steps 20]

Each size runs in a fresh process (``--one N``) so that the peak memory is that run's.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time

import numpy as np

import formationlab as fl
from formationlab.control.swarm.controller import SwarmController
from formationlab.experiments.runner import judge
from formationlab.sim.simulation import Simulation

NAMES = {1000: "swarm-1k", 10_000: "swarm-10k"}


class _Orca:
    """ORCA (pyrvo, RVO2) over the same start positions, driving each agent to its first slot at 2 m/s."""

    def __init__(self, xy: np.ndarray, goal: np.ndarray, dt: float) -> None:
        import pyrvo

        self.sim = pyrvo.RVOSimulator()
        self.sim.set_time_step(dt)
        radius = 0.5 * float(np.hypot(3.0, 2.0))
        for x, y in xy:
            self.sim.add_agent((float(x), float(y)), 15.0, 10, 5.0, 5.0, radius, 2.0, (0.0, 0.0))
        self.goal = goal
        self.n = xy.shape[0]

    def step(self) -> float:
        """Seconds of one ORCA step: preferred velocities towards the goals, ``do_step``, positions."""
        start = time.perf_counter()
        sim = self.sim
        pos = np.array([sim.get_agent_position(i).to_tuple() for i in range(self.n)])
        d = self.goal - pos
        norm = np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-9)
        pref = d * (np.minimum(2.0, norm) / norm)[:, None]
        for i in range(self.n):
            sim.set_agent_pref_velocity(i, (float(pref[i, 0]), float(pref[i, 1])))
        sim.do_step()
        return time.perf_counter() - start


def one(n: int, steps: int, orca_steps: int, fitness_math: str = "exact") -> dict[str, float]:
    """The figures of one size, in this process (``fitness_math``: ``swarm.math``)."""
    # compile the numba kernel first (a short run of the small built-in), so that no size pays for it
    over = {"swarm.math": fitness_math}
    small = fl.load_scenario(
        "swarm-1k", overrides={"vehicles.count": 50, "swarm.assignment": "given", **over}
    )
    Simulation(small, 0, t_final=2 * small.dt).run()
    big = fl.load_scenario("swarm-1k", overrides={"vehicles.count": 200, "swarm.assignment": "given", **over})
    Simulation(big, 0, t_final=2 * big.dt).run()  # and the multi-threaded step
    scenario = fl.load_scenario(NAMES[n], overrides=over)
    t_final = steps * scenario.dt
    t0 = time.perf_counter()
    sim = Simulation(scenario, scenario.seed, t_final=t_final)
    t1 = time.perf_counter()
    sim.reset()  # the first assignment (the files' rule: bottleneck)
    t_steps = time.perf_counter()
    ctrl = sim.controller
    assert isinstance(ctrl, SwarmController)
    goal = ctrl.formation.at(0.0)[ctrl.slot_of]
    t_orca = time.perf_counter()
    anchor = _Orca(sim.poses[:, :2], goal, scenario.dt)  # built outside the timed loop
    t_orca = time.perf_counter() - t_orca
    times: list[float] = []
    orca_times: list[float] = []
    while not sim.done:
        if len(orca_times) < orca_steps:  # one ORCA step before each of ours: the same machine state
            orca_times.append(anchor.step())
        t_one = time.perf_counter()
        sim.step()
        times.append(time.perf_counter() - t_one)
    result = sim.result()
    t2 = time.perf_counter()
    summary = judge(scenario, result, t_final=t_final)
    t3 = time.perf_counter()
    aside = t_orca + sum(orca_times)  # the anchor's time, not the run's
    loop = t2 - t1 - aside
    # and ORCA steps in a row, after the run: its data stay in the caches between its steps, which the
    # interleaved steps do not allow it (both figures are printed)
    alone = float(np.median([anchor.step() for _ in range(orca_steps)]))
    step = float(np.median(times))  # the median step, as for ORCA: robust to a machine that drifts
    orca = float(np.median(orca_times))
    return {
        "n": n,
        "steps": steps,
        "build_s": t1 - t0,
        "loop_s": loop,
        "reset_s": t_steps - t1,
        "judge_s": t3 - t2,
        "step_ms": 1e3 * step,
        "us_per_robot_step": 1e6 * step / n,
        "orca_step_ms": 1e3 * orca,
        "step_over_orca": step / orca,
        "orca_alone_ms": 1e3 * alone,
        "step_over_orca_alone": step / alone,
        "whole_over_loop": (t3 - t0 - aside) / loop,
        "run_and_judge_over_loop": (t3 - t1 - aside) / loop,
        "overlaps": float(summary["overlaps"]),
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20, help="simulated steps per size")
    ap.add_argument(
        "--orca-steps", type=int, default=20, help="ORCA steps, one before each of the first steps (median)"
    )
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 10_000], choices=sorted(NAMES))
    ap.add_argument("--math", choices=("exact", "fast"), default="exact", help="swarm.math of the runs")
    ap.add_argument("--one", type=int, default=0, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one:
        print(json.dumps(one(args.one, args.steps, args.orca_steps, args.math)))
        return
    rows = []
    for n in args.sizes:
        cmd = [sys.executable, __file__, "--one", str(n), "--steps", str(args.steps), "--math", args.math]
        out = subprocess.run([*cmd, "--orca-steps", str(args.orca_steps)], capture_output=True, text=True)
        if out.returncode:
            sys.exit(out.stderr)
        rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
    keys = list(rows[0])
    print(" | ".join(f"{k:>12}" for k in keys))
    for r in rows:
        print(" | ".join(f"{r[k]:>12.4g}" for k in keys))
    if len(rows) == 2:
        a, b = rows
        growth = b["us_per_robot_step"] / a["us_per_robot_step"]
        print(f"per robot-step, {b['n']} over {a['n']}: {growth:.2f}")


if __name__ == "__main__":
    main()
