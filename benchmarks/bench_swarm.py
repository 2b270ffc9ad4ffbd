"""Control steps per second of the batched section-4 controller, against a per-robot loop over pyswarms.

Both solve the same problem in this process: for every robot, a swarm of P = 20 particles over (v, gamma),
10 PSO iterations on the fitness (4.4)-(4.6), then the collision check (4.11)-(4.14). The batched
``SwarmController.step`` does all robots in one PSO call; the reference calls pyswarms' GlobalBestPSO
once per robot (pyswarms is a benchmark-only dependency: ``pip install pyswarms``). Prints steps per
second, the ratio, and the time per robot-step as the swarm grows to 1000 robots.

    python benchmarks/bench_swarm.py [--budget 2.0]
"""

from __future__ import annotations

import argparse
import logging
import time
from collections.abc import Callable

import numpy as np

from formationlab.safety import blocking_pairs
from formationlab.swarm_control import MovingFormation, SwarmController, SwarmParams, pattern_slots


def _problem(m: int, seed: int = 0) -> tuple[SwarmController, np.ndarray]:
    rng = np.random.default_rng(seed)
    if m <= 10:
        slots = pattern_slots("line", m, 10.0)  # the chapter's 7-vehicle line
    else:  # a square grid, 10 m apart, so that the density (and the neighbours per robot) stays the same
        k = int(np.ceil(np.sqrt(m)))
        slots = np.stack(np.meshgrid(np.arange(k) * 10.0, np.arange(k) * 10.0), axis=-1).reshape(-1, 2)[:m]
    form = MovingFormation(slots=slots, speeds=np.full(m, 0.5))
    lo, hi = slots.min(axis=0), slots.max(axis=0)
    poses = np.column_stack(
        [
            rng.uniform(lo[0] - 60, hi[0] - 20, m),
            rng.uniform(lo[1] - 30, hi[1] + 30, m),
            rng.uniform(-3, 3, m),
        ]
    )
    return SwarmController(SwarmParams(particles=20, iterations=10), form, np.arange(m)), poses


def _rate(fn: Callable[[], object], budget: float, min_calls: int = 2) -> float:
    fn()
    n, start = 0, time.perf_counter()
    while n < min_calls or time.perf_counter() - start < budget:
        fn()
        n += 1
    return n / (time.perf_counter() - start)


def _pyswarms_step(ctrl: SwarmController, poses: np.ndarray) -> None:
    import pyswarms as ps

    prm = ctrl.p
    here = ctrl.formation.at(0.0)
    nxt = ctrl.formation.at(prm.dt)
    d_now = np.hypot(*(here - poses[:, :2]).T)
    bounds = (np.array([0.0, -prm.gamma_max]), np.array([prm.v_max, prm.gamma_max]))
    opts = {"c1": prm.c1_max, "c2": prm.c2_max, "w": prm.w}
    for r in range(poses.shape[0]):

        def cost(u: np.ndarray, r: int = r) -> np.ndarray:
            return ctrl.fitness(poses[r : r + 1], u[None], nxt[r : r + 1], d_now[r : r + 1])[0]

        opt = ps.single.GlobalBestPSO(n_particles=prm.particles, dimensions=2, options=opts, bounds=bounds)
        opt.optimize(cost, iters=prm.iterations + 1, verbose=False)
    blocking_pairs(poses, d_now, prm.safety)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--budget", type=float, default=2.0, help="seconds of timing per measurement")
    args = parser.parse_args()
    logging.getLogger("pyswarms").setLevel(logging.ERROR)
    try:
        import pyswarms  # noqa: F401
    except ImportError:
        pyswarms_ok = False
        print("pyswarms is not installed (pip install pyswarms): only the batched controller is timed")
    else:
        pyswarms_ok = True
    gen = np.random.default_rng(1)
    head = f"{'robots':>7}{'batched steps/s':>17}{'us per robot-step':>19}"
    print(head + f"{'pyswarms loop steps/s':>23}{'ratio':>8}")
    base = None
    for m in (7, 100, 1000):
        ctrl, poses = _problem(m)
        mem = ctrl.initial_memory(m)
        fast = _rate(lambda ctrl=ctrl, poses=poses, mem=mem: ctrl.step(0.0, poses, mem, gen), args.budget)
        per = 1e6 / (fast * m)
        base = base or per
        slow_txt, ratio_txt = "-", "-"
        if pyswarms_ok and m <= 100:
            slow = _rate(lambda ctrl=ctrl, poses=poses: _pyswarms_step(ctrl, poses), args.budget, min_calls=1)
            slow_txt, ratio_txt = f"{slow:.2f}", f"{fast / slow:.0f}"
        print(f"{m:>7}{fast:>17.1f}{per:>19.1f}{slow_txt:>23}{ratio_txt:>8}")
    print("time per robot-step relative to 7 robots is the growth factor; <= 1 means linear or better")


if __name__ == "__main__":
    main()
