"""Control steps per second of the batched leader-follower step against a per-robot Python loop.

Both run in this process on the same poses: the batched ``LeaderFollowerController.step`` (one vectorised
call per tree level) and a reference that calls ``drive_command`` and ``saturate`` once per follower, the way
a straightforward implementation would. Prints the steps per second of each and their ratio, for a
single-leader tree (one level) of N followers and for a chain (N levels).

    python benchmarks/bench_controller.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np

from formationlab import Bounds, LeaderFollowerController, formation_from_rows
from formationlab.control import drive_command
from formationlab.core import saturate


def _formation(n: int, chain: bool):
    parent = list(range(n)) if chain else [0] * n
    rows = [[1.0, 0.0, 1.0, 1.0] if chain else [1.0, 0.0, 1.0, float(j + 1)] for j in range(n)]
    return formation_from_rows(parent=parent, offsets=rows)


def _loop_step(form, lam, bounds, poses, lead):
    cmd = np.empty((form.n_robots, 2))
    cmd[0], _ = saturate(lead, bounds)
    for j in range(1, form.n_robots):
        p = form.parent[j]
        cmd[j], _ = saturate(drive_command(poses[p], cmd[p], poses[j], form.offsets[j], lam), bounds)
    return cmd


def _rate(fn: Callable[[], object], budget: float = 0.5) -> float:
    fn()
    n, start = 0, time.perf_counter()
    while time.perf_counter() - start < budget:
        fn()
        n += 1
    return n / (time.perf_counter() - start)


def _measure(form, ctrl, lam, bounds, poses, lead, repeat: int) -> tuple[float, float]:
    """Best-of-``repeat`` steps per second of the batched step and of the per-robot loop."""
    fast = max(_rate(lambda: ctrl.drive(0.0, poses, lead, info=False)) for _ in range(repeat))
    slow = max(_rate(lambda: _loop_step(form, lam, bounds, poses, lead)) for _ in range(repeat))
    return fast, slow


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="best of this many timings")
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    bounds = Bounds(-1.0, 2.5, 1.5)
    lam = np.array([0.5, 0.5])
    print(f"{'tree':<8}{'N':>6}{'batched steps/s':>18}{'loop steps/s':>15}{'ratio':>8}")
    for chain in (False, True):
        for n in (4, 100, 1000):
            if chain and n == 1000:
                continue  # 1000 levels: both are a Python loop over levels
            form = _formation(n, chain)
            ctrl = LeaderFollowerController(form, lam, bounds)
            poses = np.column_stack(
                [rng.normal(size=n + 1) * 5, rng.normal(size=n + 1) * 5, rng.uniform(-3, 3, n + 1)]
            )
            lead = np.array([1.0, 0.1])
            np.testing.assert_allclose(
                ctrl.drive(0.0, poses, lead, info=False)[0], _loop_step(form, lam, bounds, poses, lead)
            )
            fast, slow = _measure(form, ctrl, lam, bounds, poses, lead, args.repeat)
            print(f"{'chain' if chain else 'single':<8}{n:>6}{fast:>18.0f}{slow:>15.0f}{fast / slow:>8.1f}")


if __name__ == "__main__":
    main()
