"""The ``[swarm]`` table of a swarm scenario, declared once: fields, defaults, ranges, docs and rules.

:class:`~formationlab.control.swarm.controller.SwarmParams` takes its defaults from :data:`SWARM`, the
scenario reader reads a file's ``[swarm]`` table from it (``formationlab.scenarios.schema``), and
docs/scenarios.md's ``[swarm]`` table is rendered from it (``markdown_table("swarm")``, kept equal by
tests/scenarios/test_schema.py). A new ``[swarm]`` field is one :class:`Setting` here plus its use.
"""

from __future__ import annotations

import math
from typing import Literal

from formationlab.control.safety.freeze import Bearing
from formationlab.control.swarm import kernel as _swarm_kernel
from formationlab.core.assignment import AssignmentRule
from formationlab.core.settings import MAX_SPACING, MAX_SPEED, MAX_TURN_RATE, Rule, Setting, Table

__all__ = ["SWARM", "Aim", "Backend", "Math", "Objective", "Steering"]

Steering = Literal["turn-rate", "bicycle"]
Backend = Literal["numpy", "numba"]
Objective = Literal["min", "printed"]
Math = Literal["exact", "fast"]
Aim = Literal["behind", "intercept"]

_SW = "swarm-control.md"
_S9 = f"[swarm-control.md §9]({_SW}#9-patterns-beyond-the-line-and-the-wedge-and-larger-groups)"
_S7 = f"[swarm-control.md §7]({_SW}#7-speed-and-the-numba-backend)"
_S4 = f"[swarm-control.md §4]({_SW}#aiming-at-the-intercept-within-8--of-the-bound)"
_ST = f"[swarm-control.md §10]({_SW}#10-static-and-slow-slots-the-terminal-phase)"

#: The ``[swarm]`` table, in the order the reader reads and checks it. ``bicycle-one-length`` reads the
#: ``[vehicles]`` table as the reader passes it: ``vehicles.length`` as written, ``lengths`` one per vehicle.
SWARM = Table(
    "swarm",
    (
        Setting(
            "cone",
            float,
            math.pi / 3,
            "half-angle of the blocking cone [rad] (4.14)",
            gt=0.0,
            le=math.pi,
            shown=r"$\pi/3$",
        ),
        Setting("s_safe", float, 2.5, "safety radius in vehicle lengths (4.14)", ge=0.0, le=1e3),
        Setting("k_f", float, 0.05, "growth of the radius with the slot distance (4.14)", ge=0.0, le=1e3),
        Setting("bearing", Bearing, "relative", "bearing of the blocking cone (4.12), erratum E12"),
        Setting(
            "close_range",
            float,
            5.0,
            "close-range half-plane block [m]",
            ge=0.0,
            le=MAX_SPACING,
            note=f"extension (0: off): closer than this, any robot in the front half-plane blocks ({_S9})",
        ),
        Setting(
            "steering",
            Steering,
            "turn-rate",
            "steering model",
            note=f"[{_SW} §1]({_SW}#1-the-controller-theory-88)",
        ),
        Setting(
            "backend",
            Backend,
            "numpy",
            "how the PSO is computed",
            note=f"`numba` needs the `fast` extra ({_S7}); same results",
        ),
        Rule(
            "numba-installed",
            "backend",
            lambda v: v["backend"] == "numba" and not _swarm_kernel.available(),
            "needs numba, which is not installed: pip install 'formationlab[fast]'",
            doc="`backend = \"numba\"` needs numba installed (`pip install 'formationlab[fast]'`)",
        ),
        Setting("math", Math, "exact", "arithmetic of the fitness", note=f"{_S7}; both backends follow it"),
        Setting(
            "objective",
            Objective,
            "min",
            "what the PSO does with the fitness",
            note='`"min"`: the PSO minimises the fitness, a cost (erratum E11); `"printed"`: it maximises it '
            "as (4.7)-(4.8) are printed (numpy backend only; the claims fail)",
        ),
        Setting(
            "aim",
            Aim,
            "intercept",
            "where the angle term points",
            chapter="behind",
            class_default="behind",
            note="the chapter's pseudo target behind the slot (4.4), or (extension) where a straight drive "
            rf"at $v_{{max}}$ meets the moving slot (`SwarmParams` keeps the chapter's); {_S4}",
        ),
        Rule(
            "printed-on-numpy",
            "objective",
            lambda v: v["objective"] == "printed" and v["backend"] == "numba",
            "runs on backend 'numpy' only",
            uses=("backend",),
            doc='`objective = "printed"` runs on `backend = "numpy"` only',
        ),
        Setting("v_max", float, 2.0, "speed bound (4.9) [m/s]", gt=0.0, le=MAX_SPEED),
        Setting(
            "gamma_max",
            float,
            0.4,
            "steering bound (4.10): a turn rate [rad/s], or a steering angle < pi/2 for bicycle",
            gt=0.0,
            le=MAX_TURN_RATE,
        ),
        Setting("k_back", float, 0.85, "pseudo-target offset behind the slot (4.4)"),
        Setting("k_lat", float, 0.05, "pseudo-target lateral offset (4.4)"),
        Setting("angle_weight", float, 1.0, "weight of |theta| in (4.6) [m/rad]", ge=0.0),
        Setting("v_rev", float, 0.5, "reverse speed of the release [m/s]", ge=0.0, le=MAX_SPEED),
        Setting("particles", int, 20, "particles per robot", ge=1, le=10_000, note="$P$"),
        Setting("iterations", int, 10, "PSO iterations per step", ge=1, le=10_000, note="$G$"),
        Setting(
            "starvation_steps", int, 0, "frozen steps before a release", ge=0, le=10_000_000, note="0: off"
        ),
        Setting(
            "min_release_steps",
            int,
            4,
            "shortest release [steps]",
            ge=0,
            le=10_000_000,
            note="extension: two vehicles do not hand one blocked place back and forth (`SwarmParams` keeps "
            f"the chapter's); {_S4}",
            chapter=0,
            class_default=0,
        ),
        Setting(
            "swap_steps",
            int,
            2,
            "frozen steps before a slot swap",
            ge=0,
            le=100_000,
            note=f"extension (0: off; `SwarmParams` keeps 0, the chapter's); {_S9}",
            class_default=0,
        ),
        Setting(
            "swap_tolerance",
            float,
            10.0,
            "allowed growth of a swap [m]",
            ge=0.0,
            note=f"extension: of the two distances (`SwarmParams` keeps 3.0); {_S9}",
            class_default=3.0,
        ),
        Rule(
            "bicycle-steering-angle",
            "gamma_max",
            lambda v: v["steering"] == "bicycle" and not v["gamma_max"] < math.pi / 2,
            "a steering angle must be < pi/2 for bicycle steering",
            uses=("steering",),
            doc=r'`steering = "bicycle"` needs `gamma_max` $< \pi/2$ (a steering angle)',
        ),
        Rule(
            "bicycle-one-length",
            "vehicles.length",
            lambda v: v["steering"] == "bicycle" and not (v["lengths"] == v["lengths"].max()).all(),
            "bicycle steering needs one length (the wheelbase L_v)",
            uses=("steering", "lengths"),
            doc='`steering = "bicycle"` needs one `[vehicles] length` for all (the wheelbase $L_v$)',
        ),
        Setting(
            "assignment",
            AssignmentRule,
            "bottleneck",
            "slot assignment rule",
            note=f"[{_SW} §2]({_SW}#2-assignment-collision-check-dead-locks); `bottleneck`: {_S4}",
            chapter="hungarian",
        ),
        Setting("radius", float, 3.0, "reach radius for the establishment time [m]", gt=0.0),
        Setting(
            "site",
            float,
            70.0,
            "site half-width [m]",
            gt=0.0,
            note="85 in the figure built-ins; scaled by `scale` unless given by an override; enforced: the "
            "guard keeps every footprint inside the square; `site_departures` counts centres outside it",
        ),
        Setting("rotate_when_frozen", bool, True, "turn-rate: a frozen robot turns in place"),
        Setting(
            "terminal_radius",
            float,
            5.0,
            "slot distance at which the terminal phase takes over [m]",
            ge=0.0,
            le=MAX_SPACING,
            note=f"extension (0: off): turn-rate steering, static or slow slots only; {_ST}",
        ),
        Setting(
            "terminal_speed",
            float,
            0.1,
            "slots at or below this speed are static or slow [m/s]",
            ge=0.0,
            le=MAX_SPEED,
            note=f"extension: the terminal phase acts on these slots only; {_ST}",
        ),
        Setting(
            "arrive_tolerance",
            float,
            0.05,
            "distance to the slot at which the terminal phase stops driving [m]",
            gt=0.0,
            le=MAX_SPACING,
            note=f"extension; {_ST}",
        ),
        Setting(
            "arrive_heading",
            float,
            3.0,
            "heading error of a vehicle settled on its slot [deg]",
            gt=0.0,
            le=180.0,
            note=f"extension: from the formation's heading, 0 (it moves along +x); {_ST}",
        ),
        Setting(
            "static_s_safe",
            float,
            2.0,
            "safety radius in vehicle lengths (4.14) of a robot whose slot is static or slow",
            ge=0.0,
            le=1e3,
            note=f"extension: in place of `s_safe` there (the chapter's freeze filter only); {_ST}",
        ),
        Setting("cycles", bool, False, "extension: release cycles of any length, not only pairs"),
    ),
)
