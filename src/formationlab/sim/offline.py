"""Offline lambda tuning (reading B of section 3.5, docs/theory.md §7.3): an experiment that uses the loop.

One constant ``(lambda_x, lambda_y)`` for all followers is chosen before the run by PSO over the whole
leader path. The fitness is the integrated ``|e_x| + |e_y| + |e_theta|`` of all followers; a pair is
feasible when (2.18) holds at every step, the command bounds being enforced by saturation (else the
least-violating pair is used, and reported). The particles are simulated side by side, through the one
time loop, as copies of the formation sharing one leader. The run then gets the chosen pair as fixed
gains.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from formationlab._typing import BoolArray, FloatArray, RngLike
from formationlab.control.leader_follower import LeaderFollowerController
from formationlab.control.tuning import TuningSpec, minimize_joint
from formationlab.core.budget import check_run_size
from formationlab.core.formations import Formation
from formationlab.core.models import Bounds
from formationlab.core.paths import Path
from formationlab.sim.loop import Loop

__all__ = ["tune_offline"]


def _replicate(formation: Formation, copies: int) -> Formation:
    """One leader and ``copies`` copies of the followers, each copy with its own tree below the leader."""
    n_f = formation.n_robots - 1
    parent = [-1]
    offsets = [formation.offsets[0]]
    for c in range(copies):
        base = 1 + c * n_f
        for j in range(1, formation.n_robots):
            p = int(formation.parent[j])
            parent.append(0 if p == 0 else base + p - 1)
            offsets.append(formation.offsets[j])
    return Formation(
        parent=np.asarray(parent, dtype=np.int64), offsets=np.asarray(offsets), name="replicated"
    )


def tune_offline(
    formation: Formation,
    path: Path,
    initial: ArrayLike,
    *,
    dt: float,
    t_final: float | None,
    bounds: Bounds,
    spec: TuningSpec,
    rng: RngLike,
    integrator: Any = "zoh",
    law: Any = "corrected",
) -> tuple[FloatArray, dict[str, Any]]:
    """Reading B: one constant (lambda_x, lambda_y) for the whole run, chosen by PSO over the run.

    Each PSO iteration simulates all particles at once, as copies of the formation that share one leader
    (the followers do not interact). Fitness: ``sum_j integral (|e_x| + |e_y| + |e_theta|) dt``; feasible
    when no follower-step violates (2.18) (commands are saturated to the bounds); when no pair is feasible,
    the one with the fewest violating follower-steps is used (reported as ``feasible = False``).

    Returns
    -------
    lam : ndarray, shape (2,)
    info : dict
        ``fitness``, ``feasible``, ``evaluations``.
    """
    p0 = np.asarray(initial, dtype=float)
    n_f = formation.n_robots - 1
    n_p = spec.options.n_particles
    big = _replicate(formation, n_p)
    horizon = path.duration if t_final is None else float(t_final)
    n_steps = check_run_size(big.n_robots, horizon, dt)
    start = np.vstack([p0[:1], np.tile(p0[1:], (n_p, 1))])

    def run(z: FloatArray) -> tuple[FloatArray, BoolArray, FloatArray]:
        lam = np.vstack([[np.nan, np.nan], np.repeat(z, n_f, axis=0)])
        ctrl = LeaderFollowerController(big, np.nan_to_num(lam, nan=1.0), bounds, law, path=path, dt=dt)
        res = Loop(ctrl, start, n_steps, integrator=integrator).run()
        err = np.abs(res["errors"][:, 1:]).sum(axis=-1)  # (T, P * n_f)
        iae = (err[:-1].sum(axis=0) * dt).reshape(n_p, n_f).sum(axis=1)
        zd = (~(res["margin"][:-1, 1:] > 0)).sum(axis=0).reshape(n_p, n_f).sum(axis=1)
        # Feasible: (2.18) holds at every step. The command bounds are enforced by saturation in the
        # simulation; counting saturated steps as infeasible would rule out every pair from starts
        # 8-20 m away and push lambda to the bottom of the box (measured on fig5.3: settling at 48 s
        # instead of 11 s). When none is feasible, the fallback takes the fewest violating steps and,
        # among equals (in fig5.5 the geometry violates (2.18) whatever lambda), the lowest IAE.
        return iae, zd == 0, zd + 1e-9 * iae

    lo = np.full(2, spec.box[0])
    hi = np.full(2, spec.box[1])
    res = minimize_joint(run, lo, hi, spec.options, rng)
    return np.asarray(res.x, dtype=float), {
        "fitness": float(res.fun),
        "feasible": bool(res.success),
        "evaluations": res.nfev,
    }
