"""Judging against simulating: a whole run's loop, then its summary and claims, timed in one process.

The loop (``Simulation.run``) is the reference. Judging (``judge``: the summary metrics and the claims)
is split into its passes over the samples: the lower bound on the establishment time
(``swarm_lower_bound``, docs/theory.md §8.10), the pair pass (overlaps at the samples and the minimum
separation) and the steps between the samples (``inside_steps``); each is timed once more on its own, on
the same recording, after ``judge``. Printed as JSON: wall and process (CPU) seconds of each part and
judging over the loop (target: at most 0.2 for ``swarm-10k``).

    python benchmarks/bench_judging.py [--scenario swarm-1k] [--t-final SECONDS]
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from typing import Any

import formationlab as fl
from formationlab.experiments.runner import judge
from formationlab.results.bounds import swarm_lower_bound
from formationlab.results.summary import inside_steps, pair_pass


def _timed(fn: Callable[[], Any]) -> tuple[Any, float, float]:
    """``(value, wall seconds, process seconds)`` of one call."""
    wall, cpu = time.perf_counter(), time.process_time()
    value = fn()
    return value, time.perf_counter() - wall, time.process_time() - cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="swarm-1k")
    parser.add_argument("--t-final", type=float, default=None, help="a shorter run [s] (default: the file's)")
    args = parser.parse_args()
    overrides = {} if args.t_final is None else {"t_final": args.t_final}
    scenario = fl.load_scenario(args.scenario, overrides=overrides)
    result, loop_wall, loop_cpu = _timed(fl.Simulation(scenario).run)
    summary, judge_wall, judge_cpu = _timed(lambda: judge(scenario, result))
    parts = {
        "lower_bound": lambda: swarm_lower_bound(result),
        "pair_pass": lambda: pair_pass(result.poses, result.footprints),
        "inside_steps": lambda: inside_steps(result.t, result.poses, result.commands, result.footprints),
    }
    out: dict[str, Any] = {
        "scenario": args.scenario,
        "n_robots": result.n_robots,
        "samples": int(result.t.size),
        "loop_s": [round(loop_wall, 2), round(loop_cpu, 2)],
        "judge_s": [round(judge_wall, 2), round(judge_cpu, 2)],
        "judge_over_loop": round(judge_wall / loop_wall, 3),
        "lower_bound_time": summary.get("lower_bound_time"),
        "overlaps": summary.get("overlaps"),
    }
    for name, fn in parts.items():
        _, wall, cpu = _timed(fn)
        out[f"{name}_s"] = [round(wall, 2), round(cpu, 2)]
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
