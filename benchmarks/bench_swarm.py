"""Control steps per second of the batched section-4 controller, against a per-robot loop over pyswarms.

Both solve the same problem in this process: for every robot, a swarm of P = 20 particles over (v, gamma),
10 PSO iterations on the fitness (4.4)-(4.6), then the collision check (4.11)-(4.14). The batched
``SwarmController.step`` does all robots in one PSO call; the reference calls pyswarms' GlobalBestPSO
once per robot (pyswarms is a benchmark-only dependency: ``pip install pyswarms``). Prints steps per
second, the ratio, and the time per robot-step as the swarm grows to 1000 robots.

    python benchmarks/bench_swarm.py [--budget 4.0] [--rounds 5]
"""

from __future__ import annotations

import argparse
import logging
import time
from collections.abc import Callable

import numpy as np

from formationlab.safety import blocking_pairs
from formationlab.swarm_control import (
    MovingFormation,
    SwarmController,
    SwarmMemory,
    SwarmParams,
    pattern_slots,
)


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
        # the same fitness, with the robot's per-step terms prepared once as in the batched step
        fit = ctrl.cost_function(poses[r : r + 1], nxt[r : r + 1], d_now[r : r + 1], prm.particles)

        def cost(u: np.ndarray, fit: Callable[[np.ndarray], np.ndarray] = fit) -> np.ndarray:
            return fit(u[None])[0]

        opt = ps.single.GlobalBestPSO(n_particles=prm.particles, dimensions=2, options=opts, bounds=bounds)
        opt.optimize(cost, iters=prm.iterations + 1, verbose=False)
    blocking_pairs(poses, d_now, prm.safety)


def _paired(
    fast: Callable[[], object], slow: Callable[[], object], budget: float, rounds: int
) -> tuple[float, float, float]:
    """Rates of ``fast`` and ``slow`` measured in alternating rounds, and the median of the round ratios.

    A shared machine changes speed over seconds; timing the two side by side in each round and taking the
    median ratio keeps such drifts out of the ratio.
    """
    share = budget / (2 * rounds)
    pairs = [(_rate(fast, share), _rate(slow, share, 1)) for _ in range(rounds)]
    fast_rates, slow_rates = zip(*pairs, strict=True)
    ratio = float(np.median([f / s for f, s in pairs]))
    return float(np.median(fast_rates)), float(np.median(slow_rates)), ratio


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--budget", type=float, default=4.0, help="seconds of timing per swarm size")
    parser.add_argument("--rounds", type=int, default=5, help="alternating rounds of the paired timing")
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
    for m in (7, 100, 1000):
        ctrl, poses = _problem(m)
        mem = ctrl.initial_memory(m)

        def fast(ctrl: SwarmController = ctrl, poses: np.ndarray = poses, mem: SwarmMemory = mem) -> object:
            return ctrl.step(0.0, poses, mem, gen)

        slow_txt, ratio_txt = "-", "-"
        if pyswarms_ok and m <= 100:
            rate, slow, ratio = _paired(
                fast, lambda ctrl=ctrl, poses=poses: _pyswarms_step(ctrl, poses), args.budget, args.rounds
            )
            slow_txt, ratio_txt = f"{slow:.2f}", f"{ratio:.1f}"
        else:
            rate = _rate(fast, args.budget)
        print(f"{m:>7}{rate:>17.1f}{1e6 / (rate * m):>19.1f}{slow_txt:>23}{ratio_txt:>8}")
    print("rates are medians over the rounds, the ratio the median of the rounds' ratios; a time per")
    print("robot-step that does not grow with the number of robots means linear scaling or better")


if __name__ == "__main__":
    main()
