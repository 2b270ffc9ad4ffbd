"""Control steps per second of the section-4 controller, against a per-robot loop over pyswarms.

All solve the same problem in this process: for every robot, a swarm of P = 20 particles over (v, gamma),
10 PSO iterations on the fitness (4.4)-(4.6), then the collision check (4.11)-(4.14).
``SwarmController.step`` does all robots in one batched numpy PSO call (the default backend), or, with
``backend="numba"`` (the ``fast`` extra), the whole step in one compiled call (``numba``; ``numba fast``
with ``swarm.math = "fast"``), or stage by stage with only the PSO compiled (``numba staged``,
``compiled_step=False``). The reference calls pyswarms' GlobalBestPSO once per robot (pyswarms is a
benchmark-only dependency: ``pip install -e '.[bench]'``). Prints steps per second, the time per
robot-step as the swarm grows to 1000 robots, and the ratios to the reference.

    python benchmarks/bench_swarm.py [--budget 6.0] [--rounds 5] [--sizes 7 100 1000]
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import time
from collections.abc import Callable

import numpy as np

from formationlab.control.safety.freeze import blocking_pairs
from formationlab.control.swarm import kernel as _swarm_kernel
from formationlab.control.swarm.controller import MovingFormation, SwarmController, SwarmParams, pattern_slots
from formationlab.control.swarm.fitness import cost_function, step_terms


def _problem(m: int, seed: int = 0) -> tuple[SwarmController, np.ndarray]:
    rng = np.random.default_rng(seed)
    if m <= 10:
        slots = pattern_slots("line", m, 10.0)  # the chapter's 7-vehicle line
    else:  # a square grid, 10 m apart, so that the density (and the neighbours per robot) stays the same
        k = int(np.ceil(np.sqrt(m)))
        slots = np.stack(np.meshgrid(np.arange(k) * 10.0, np.arange(k) * 10.0), axis=-1).reshape(-1, 2)[:m]
    form = MovingFormation(slots=slots, speeds=np.full(m, 0.5))
    lo, hi = slots.min(axis=0), slots.max(axis=0)
    if m <= 10:
        xy = np.column_stack([rng.uniform(lo[0] - 60, hi[0] - 20, m), rng.uniform(lo[1] - 30, hi[1] + 30, m)])
    else:  # a jittered lattice 10 m apart behind the slots: no two vehicles (3 m x 2 m) overlap at the start
        lattice = np.stack(np.meshgrid(np.arange(k) * 10.0, np.arange(k) * 10.0), axis=-1).reshape(-1, 2)[:m]
        xy = lattice + rng.uniform(-2.5, 2.5, (m, 2)) + [lo[0] - 20.0 - 10.0 * k, 0.0]
    poses = np.column_stack([xy, rng.uniform(-3, 3, m)])
    ctrl = SwarmController(SwarmParams(particles=20, iterations=10), form, "given", np.random.default_rng(1))
    ctrl.reset(poses)
    return ctrl, poses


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
        terms = step_terms(poses[r : r + 1], nxt[r : r + 1], d_now[r : r + 1], prm.k_back, prm.k_lat)
        bicycle = prm.steering == "bicycle"
        fit = cost_function(
            terms, prm.particles, prm.dt, prm.safety.vehicle_length, prm.angle_weight, bicycle
        )

        def cost(u: np.ndarray, fit: Callable[[np.ndarray], np.ndarray] = fit) -> np.ndarray:
            return fit(u[None])[0]

        opt = ps.single.GlobalBestPSO(n_particles=prm.particles, dimensions=2, options=opts, bounds=bounds)
        opt.optimize(cost, iters=prm.iterations + 1, verbose=False)
    blocking_pairs(poses, d_now, prm.safety)


def _paired(fns: list[Callable[[], object]], budget: float, rounds: int) -> tuple[list[float], list[float]]:
    """Rates of ``fns`` timed in alternating rounds, and the median over rounds of each rate / the last's.

    A shared machine changes speed over seconds; timing all of them side by side in every round and taking
    the median ratio keeps such drifts out of the ratios.
    """
    share = budget / (len(fns) * rounds)
    table = [[_rate(fn, share, 1) for fn in fns] for _ in range(rounds)]
    rates = [float(np.median(col)) for col in zip(*table, strict=True)]
    ratios = [float(np.median([row[k] / row[-1] for row in table])) for k in range(len(fns))]
    return rates, ratios


#: The timed variants: (column, backend, swarm.math, compiled_step).
VARIANTS = (
    ("numpy", "numpy", "exact", True),
    ("numba staged", "numba", "exact", False),
    ("numba", "numba", "exact", True),
    ("numba fast", "numba", "fast", True),
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--budget", type=float, default=6.0, help="seconds of timing per swarm size")
    parser.add_argument("--rounds", type=int, default=5, help="alternating rounds of the paired timing")
    parser.add_argument("--sizes", type=int, nargs="+", default=[7, 100, 1000], help="robot counts")
    args = parser.parse_args()
    logging.getLogger("pyswarms").setLevel(logging.ERROR)
    try:
        import pyswarms  # noqa: F401
    except ImportError:
        pyswarms_ok = False
        print("pyswarms is not installed (pip install pyswarms): the reference loop is not timed")
    else:
        pyswarms_ok = True
    numba_ok = _swarm_kernel.available()
    if not numba_ok:
        print("numba is not installed (pip install 'formationlab[fast]'): the numba backend is not timed")
    variants = [v for v in VARIANTS if numba_ok or v[1] == "numpy"]
    names = [v[0] for v in variants]
    print("steps/s (us per robot-step) and, in brackets, the ratio to the per-robot pyswarms loop")
    print(f"{'robots':>6}  " + "  ".join(f"{n:>22}" for n in names) + f"  {'pyswarms loop':>14}")
    for m in args.sizes:
        base, poses = _problem(m)
        ctrls = []
        for _, backend, fitness_math, compiled in variants:
            prm = dataclasses.replace(base.p, backend=backend, math=fitness_math)
            ctrl = SwarmController(
                prm, base.formation, "given", np.random.default_rng(1), compiled_step=compiled
            )
            ctrl.reset(poses)
            ctrls.append(ctrl)
        fns: list[Callable[[], object]] = [lambda c=c, poses=poses: c.step(0.0, poses) for c in ctrls]
        timed_ref = pyswarms_ok and m <= 100
        if timed_ref:
            fns.append(lambda base=base, poses=poses: _pyswarms_step(base, poses))
        rates, ratios = _paired(fns, args.budget, args.rounds)
        cells = []
        for k in range(len(ctrls)):
            ratio = f" [{ratios[k]:.0f}x]" if timed_ref else ""
            cells.append(f"{rates[k]:.0f} ({1e6 / (rates[k] * m):.1f}){ratio}")
        ref = f"{rates[-1]:.2f}" if timed_ref else "-"
        print(f"{m:>6}  " + "  ".join(f"{c:>22}" for c in cells) + f"  {ref:>14}")
    print(
        "rates are medians over the rounds, each ratio the median of the rounds' ratios to the pyswarms loop;"
    )
    print("a time per robot-step that does not grow with the number of robots means linear scaling or better")


if __name__ == "__main__":
    main()
