"""The plant: how the robots' poses advance over one control period."""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal

from formationlab._typing import FloatArray
from formationlab.core.geometry import wrap_angle
from formationlab.core.models import unicycle_rates, unicycle_step

__all__ = ["INTEGRATORS", "Integrator", "advance"]

Integrator = Literal["zoh", "rk4"]
INTEGRATORS: tuple[str, ...] = ("zoh", "rk4")
#: The closed-loop law ``(t, poses) -> commands`` that the Runge-Kutta stages re-evaluate.
Law = Callable[[float, FloatArray], FloatArray]


def advance(
    poses: FloatArray, commands: FloatArray, dt: float, t: float, integrator: str, law: Law | None
) -> FloatArray:
    """Poses after ``dt``.

    ``"zoh"``: the commands are held over the step and integrated exactly (a digital controller).
    ``"rk4"``: the continuous-time closed loop, for checking the continuous-time theory (2.10): the law
    is re-evaluated at every classical Runge-Kutta stage (``law`` is required); headings are integrated
    unwrapped and wrapped at the end.
    """
    if integrator == "zoh":
        return unicycle_step(poses, commands, dt)
    if law is None:
        raise ValueError("integrator 'rk4' needs the closed-loop law")
    k1 = unicycle_rates(poses, commands)
    k2 = unicycle_rates(p2 := poses + dt / 2 * k1, law(t + dt / 2, p2))
    k3 = unicycle_rates(p3 := poses + dt / 2 * k2, law(t + dt / 2, p3))
    k4 = unicycle_rates(p4 := poses + dt * k3, law(t + dt, p4))
    out = poses + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    out[:, 2] = wrap_angle(out[:, 2])
    return out
