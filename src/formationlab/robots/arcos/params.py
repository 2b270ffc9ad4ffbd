"""Per-subtype conversion factors and limits of the ARCOS robots we speak to.

A robot names its subtype in its SYNC2 reply; the subtype fixes how its raw SIP units turn into mm, rad and
mm/s. The factors are the ones ARIA/AriaCoda uses for each subtype (its built-in robot classes and
``params/<subtype>.p`` files); the absolute speed maxima are ARIA's too. The one exception is the
heading unit: the firmware (and AMRISim) counts 4096 units per turn, 2π/4096 = 0.0015340 rad; the ``.p``
files' 0.00153 is that number rounded, and decoding with it makes every heading 0.26 % small (a quarter of
a degree on a quarter turn). The accelerations are only
"typical": ARIA takes the real ones from the robot's configuration packet, and our emulator starts with
these.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from formationlab.robots.link import LinkError, RobotLimits

__all__ = ["ANGLE_UNIT", "DEFAULT_SUBTYPE", "PARAMS", "RobotParams", "params_for"]

#: Radians per raw heading unit of the ARCOS firmware: 4096 units per turn.
ANGLE_UNIT = 2.0 * math.pi / 4096


@dataclass(frozen=True)
class RobotParams:
    """What a link or emulator needs to know about one subtype.

    Attributes
    ----------
    subtype, robot_type : str
        ``"p3dx"`` and ``"Pioneer"``, ``"amigo"`` and ``"AmigoBot"``, ...
    angle_conv : float
        Radians per raw angle unit (:data:`ANGLE_UNIT` for every known subtype).
    dist_conv : float
        Millimetres per raw distance unit.
    vel_conv : float
        mm/s per raw wheel-speed unit.
    diff_conv : float
        Turn rate [rad/s] per mm/s of half the wheel-speed difference: ``omega = (R - L) / 2 * diff_conv``.
    vel2_divisor : float
        mm/s per VEL2 wheel unit.
    max_vel, max_rot_vel : float
        Absolute maxima [mm/s, deg/s].
    accel, rot_accel : float
        Typical accelerations [mm/s², deg/s²].
    """

    subtype: str
    robot_type: str
    angle_conv: float
    dist_conv: float
    vel_conv: float
    diff_conv: float
    vel2_divisor: float
    max_vel: float
    max_rot_vel: float
    accel: float
    rot_accel: float

    def limits(self) -> RobotLimits:
        """The subtype's limits in SI units."""
        return RobotLimits(
            v_max=self.max_vel / 1000.0,
            omega_max=math.radians(self.max_rot_vel),
            accel=self.accel / 1000.0,
            rot_accel=math.radians(self.rot_accel),
        )


#: Known subtypes. ``"default"`` holds ARIA's built-in defaults (for a robot class it has no factors for).
PARAMS: dict[str, RobotParams] = {
    p.subtype: p
    for p in (
        RobotParams("p3dx", "Pioneer", ANGLE_UNIT, 0.485, 1.0, 0.0056, 20, 2200, 500, 300, 100),
        RobotParams("p3dx-sh", "Pioneer", ANGLE_UNIT, 1.0, 1.0, 0.0056, 20, 2200, 500, 300, 100),
        RobotParams("amigo", "AmigoBot", ANGLE_UNIT, 0.5083, 0.6154, 0.011, 20, 1000, 300, 300, 100),
        RobotParams("amigo-sh", "AmigoBot", ANGLE_UNIT, 1.0, 1.0, 0.011, 20, 1000, 300, 300, 100),
        RobotParams("default", "Pioneer", ANGLE_UNIT, 1.0, 1.0, 0.0056, 20, 1000, 300, 300, 100),
    )
}

#: The subtype the emulator uses unless told otherwise.
DEFAULT_SUBTYPE = "p3dx"


def params_for(subtype: str, robot: str = "") -> RobotParams:
    """The parameters of ``subtype`` (case-insensitive); :class:`LinkError` naming ``robot`` if unknown."""
    p = PARAMS.get(subtype.lower())
    if p is None:
        who = f"robot {robot}: " if robot else ""
        raise LinkError(f"{who}unknown ARCOS subtype {subtype!r}; known subtypes: {', '.join(PARAMS)}")
    return p
