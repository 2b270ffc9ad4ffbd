"""How long a run may be: the recorded arrays must fit in memory."""

from __future__ import annotations

__all__ = ["MAX_ROBOT_SAMPLES", "check_run_size"]

#: Largest run accepted, in robot-samples (steps x robots): about 4 GiB of recorded arrays.
MAX_ROBOT_SAMPLES = 50_000_000


def check_run_size(n_robots: int, t_final: float, dt: float) -> int:
    """Number of steps of a run, or ValueError when the recorded arrays would not fit in memory.

    The limit is :data:`MAX_ROBOT_SAMPLES` robot-samples (each one 11 floats recorded).
    """
    steps = t_final / dt
    if not steps * n_robots <= MAX_ROBOT_SAMPLES:
        raise ValueError(
            f"t_final / dt = {steps:.3g} steps for {n_robots} robots is more than the "
            f"{MAX_ROBOT_SAMPLES:.0e} robot-samples a run may record; use a larger dt or a shorter t_final"
        )
    return max(1, round(steps))
