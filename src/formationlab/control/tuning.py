"""PSO tuning of the error attenuation rates (lambda_x, lambda_y), section 3.5 (docs/theory.md §7).

Four modes (docs/theory.md §7.3 item 1, the readings A, B, C):

* ``fixed``: no tuning, the scenario's gains.
* ``literal`` (reading A, the chapter's steps 1-7): at every control step and for every follower, PSO
  minimises ``J(z) - |omega_i L|`` (eq. (3.11) with the corrected (2.15)) over the box, subject to (2.18)
  strictly and the command bounds (3.12). Minimising it pushes toward the stability boundary and, when the
  follower is behind, toward ``lambda_min``: the settling time is about ``ln(e0 / tol) / lambda_min``.
* ``one-step`` (reading C, the default tuner): same constraints, fitness the one-step-ahead tracking error
  ``|e_x| exp(-lambda_x dt) + |e_y| exp(-lambda_y dt) + |e_theta + (omega_j(z) - omega_i) dt|`` of (3.12).
* ``offline`` (reading B): one constant pair for all followers, chosen before the run by PSO over the whole
  leader path (:func:`formationlab.sim.offline.tune_offline`, an experiment that uses the time loop).

The online tuners handle all followers of one tree level in one batched PSO call (followers are the batch
axis), so a control step costs one PSO call per level. When no candidate of a follower is feasible they
fall back to the least-violating one seen (docs/theory.md §7.2 step 8), ranking (2.18) before the
command bounds.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from formationlab._typing import BoolArray, FloatArray, RngLike
from formationlab.control.leader_follower import LevelState, TuneChoice, _drive_kernel
from formationlab.core.models import Bounds
from formationlab.optim.pso import PSOOptions, PSOResult, minimize

__all__ = ["TUNING_MODES", "LevelState", "OnlineTuner", "TuneChoice", "TuningSpec", "minimize_joint"]

TuningMode = Literal["fixed", "literal", "one-step", "offline"]
TUNING_MODES: tuple[str, ...] = ("fixed", "literal", "one-step", "offline")


@dataclass(frozen=True)
class TuningSpec:
    """How lambda is chosen.

    Attributes
    ----------
    mode : {"fixed", "literal", "one-step", "offline"}
    box : (float, float)
        Search interval ``[lambda_min, lambda_max]`` for both rates (docs/theory.md §7.1 proposes [0.1, 2]).
    options : PSOOptions
        Swarm size, iterations and coefficients (docs/theory.md §7.3 item 4: P = 10, k_max = 10).
    """

    mode: TuningMode = "fixed"
    box: tuple[float, float] = (0.1, 2.0)
    options: PSOOptions = field(default_factory=lambda: PSOOptions(n_particles=10, max_iter=10))

    def __post_init__(self) -> None:
        if self.mode not in TUNING_MODES:
            raise ValueError(f"tuning mode {self.mode!r}: allowed {', '.join(TUNING_MODES)}")
        lo, hi = self.box
        if not 0 < lo <= hi:
            raise ValueError(f"tuning box {self.box}: need 0 < lambda_min <= lambda_max")


class OnlineTuner:
    """The per-step tuners, readings A (``literal``) and C (``one-step``).

    Parameters
    ----------
    mode : {"literal", "one-step"}
    box : (float, float)
    options : PSOOptions
    bounds : Bounds
        Command bounds of (3.12): a candidate whose unsaturated command leaves them is infeasible.
    dt : float
        Control step, for the one-step-ahead error.
    printed : bool
        Use the printed law (E2) for the candidate commands.
    """

    def __init__(
        self,
        mode: str,
        box: tuple[float, float],
        options: PSOOptions,
        bounds: Bounds,
        dt: float,
        printed: bool = False,
    ) -> None:
        if mode not in ("literal", "one-step"):
            raise ValueError(f"online tuner mode {mode!r}: allowed 'literal' or 'one-step'")
        self.mode = mode
        self.box = box
        self.options = options
        self.bounds = bounds
        self.dt = dt
        self.printed = printed

    def evaluate(self, s: LevelState, z: FloatArray) -> tuple[FloatArray, BoolArray]:
        """Fitness and feasibility of candidates ``z`` (B, P, 2) for the B followers of ``s``."""
        fit, ok, _ = self._evaluate(self._base(s), z)
        return fit, ok

    def _base(self, s: LevelState) -> dict[str, FloatArray]:
        """The parts of (2.11) that do not depend on lambda, shaped (B, 1) to broadcast over particles.

        ``q = p_h_dot - Lambda e`` is affine in lambda, so a candidate costs a dozen array operations.
        """
        zero = np.zeros_like(s.xi)
        _, _, ex, ey, hx, hy = _drive_kernel(
            s.xi, s.yi, s.ci, s.si, s.vi, s.wi, s.xj, s.yj, s.cj, s.sj, s.off, zero, zero, False
        )
        _, _, L, R = s.off
        base = {
            "ex": ex,
            "ey": ey,
            "hx": hx,
            "hy": hy,
            "cj": s.cj,
            "sj": s.sj,
            "L": L,
            "R": R,
            "wi": s.wi,
            "turn": np.abs(s.wi * L),
            "e_theta": s.e_theta,
        }
        return {k: np.asarray(v, dtype=float)[:, None] for k, v in base.items()}

    def _evaluate(self, g: dict[str, FloatArray], z: FloatArray) -> tuple[FloatArray, BoolArray, FloatArray]:
        """Fitness, feasibility and how far from feasible (for the fallback) of candidates ``z``."""
        lx, ly = z[..., 0], z[..., 1]
        qx = g["hx"] - lx * g["ex"]
        qy = g["hy"] - ly * g["ey"]
        cj, sj = g["cj"], g["sj"]
        wj = (qy * cj - qx * sj) / g["L"]
        if self.printed:  # E2, see drive_command
            v_bar = g["hx"] * cj + g["hy"] * sj - lx * g["ex"] * cj - ly * g["ey"] * cj
        else:
            v_bar = qx * cj + qy * sj
        vj = v_bar + g["R"] * wj
        margin = np.hypot(qx, qy) - g["turn"]  # J - |omega_i L|, docs/theory.md §5.1
        b = self.bounds
        ok = (margin > 0) & (g["L"] > 0) & (vj >= b.v_min) & (vj <= b.v_max) & (np.abs(wj) <= b.omega_max)
        # The fallback ranks (2.18) first: any candidate with a positive margin beats every one without,
        # however far its command exceeds the bounds (those are saturated; a lost margin is not repaired).
        # Within each group the bound excess, plus the margin's shortfall, ranks the candidates. Both keys
        # go into one number: the excess e as e / (1 + e) in [0, 1), and 1 is added without a margin.
        excess = (
            np.where(margin > 0, 0.0, -margin)
            + np.maximum(vj - b.v_max, 0.0)
            + np.maximum(b.v_min - vj, 0.0)
            + np.maximum(np.abs(wj) - b.omega_max, 0.0)
        )
        violation = np.where(margin > 0, 0.0, 1.0) + excess / (1.0 + excess)
        if self.mode == "literal":
            return margin, ok, violation
        fit = (
            np.abs(g["ex"]) * np.exp(-lx * self.dt)
            + np.abs(g["ey"]) * np.exp(-ly * self.dt)
            + np.abs(g["e_theta"] + (wj - g["wi"]) * self.dt)
        )
        return fit, ok, violation

    def choose(self, s: LevelState, rng: RngLike) -> TuneChoice:
        """One batched PSO call for the followers of a level (followers are the batch axis)."""
        n = s.xi.shape[0]
        lo = np.full((n, 2), self.box[0])
        hi = np.full((n, 2), self.box[1])
        base = self._base(s)
        res = minimize_joint(lambda z: self._evaluate(base, z), lo, hi, self.options, rng)
        return TuneChoice(
            lam=np.asarray(res.x, dtype=float),
            fitness=np.asarray(res.fun, dtype=float),
            fallback=np.asarray(res.fallback, dtype=bool),
        )


def minimize_joint(
    evaluate: Callable[[FloatArray], tuple[FloatArray, BoolArray, FloatArray]],
    lo: FloatArray,
    hi: FloatArray,
    options: PSOOptions,
    rng: RngLike,
) -> PSOResult:
    """``minimize`` with cost, feasibility and violation from one evaluation of each set of particles.

    ``minimize`` asks for the three in turn for the same particles; the last evaluation is kept.
    """
    memo: dict[bytes, tuple[FloatArray, BoolArray, FloatArray]] = {}

    def ev(z: FloatArray) -> tuple[FloatArray, BoolArray, FloatArray]:
        key = z.tobytes()
        if key not in memo:
            memo.clear()
            memo[key] = evaluate(z)
        return memo[key]

    return minimize(
        lambda z: ev(z)[0],
        lo,
        hi,
        options=options,
        rng=rng,
        feasible=lambda z: ev(z)[1],
        violation=lambda z: ev(z)[2],
    )
