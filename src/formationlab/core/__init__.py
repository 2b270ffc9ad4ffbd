"""The robots' world without a controller: geometry, the robot model, paths, formations, assignment.

``geometry.py`` wraps angles and measures separations; ``models.py`` is the unicycle (2.1)-(2.3) with its
one exact-arc step (``unicycle_step``) and the command ``Bounds``; ``paths.py`` the leaders' paths
(``BUILTIN_PATHS``); ``formations.py`` the (H, K, L, R) trees of section 2.3 and their schemes
(``SCHEMES``); ``assignment.py`` robots to slots (section 4); ``shapes.py`` footprints, obstacles and
their distances; ``neighbours.py`` the pairs within a distance (a k-d tree); ``budget.py`` how long a
run may be; ``settings.py`` the types a scenario table is declared with (``Setting``, ``Rule``,
``Table``: see :mod:`formationlab.scenarios`). Nothing here imports another package.

To add a formation scheme: its builder ``(n_followers, spacing, side) -> Formation`` and its name in
``SCHEMES`` in ``formations.py`` (and in ``SIDED_SCHEMES`` if ``side`` mirrors it); document it in
docs/schemes.md and test it in tests/core/test_schemes.py. A leader path is one entry of
``BUILTIN_PATHS`` in ``paths.py``; an assignment rule a name in ``ASSIGNMENTS`` in ``assignment.py``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from formationlab import _lazy

if TYPE_CHECKING:
    from formationlab.core.assignment import ASSIGNMENTS, Assignment, assign
    from formationlab.core.formations import (
        SCHEMES,
        SIDED_SCHEMES,
        Formation,
        build_scheme,
        formation_from_rows,
    )
    from formationlab.core.geometry import min_separation, offset_point, wrap_angle
    from formationlab.core.models import Bounds, saturate, unicycle_rates, unicycle_step
    from formationlab.core.paths import BUILTIN_PATHS, Path, builtin_path
    from formationlab.core.settings import REQUIRED, Rule, Setting, Table
    from formationlab.core.shapes import Circle, Obstacle, Polygon, rectangle

_LAZY: dict[str, tuple[str, ...]] = {
    "formationlab.core.assignment": ("ASSIGNMENTS", "Assignment", "assign"),
    "formationlab.core.formations": (
        "SCHEMES",
        "SIDED_SCHEMES",
        "Formation",
        "build_scheme",
        "formation_from_rows",
    ),
    "formationlab.core.geometry": ("min_separation", "offset_point", "wrap_angle"),
    "formationlab.core.models": ("Bounds", "saturate", "unicycle_rates", "unicycle_step"),
    "formationlab.core.paths": ("BUILTIN_PATHS", "Path", "builtin_path"),
    "formationlab.core.settings": ("REQUIRED", "Rule", "Setting", "Table"),
    "formationlab.core.shapes": ("Circle", "Obstacle", "Polygon", "rectangle"),
}

__all__ = [
    "ASSIGNMENTS",
    "BUILTIN_PATHS",
    "REQUIRED",
    "SCHEMES",
    "SIDED_SCHEMES",
    "Assignment",
    "Bounds",
    "Circle",
    "Formation",
    "Obstacle",
    "Path",
    "Polygon",
    "Rule",
    "Setting",
    "Table",
    "assign",
    "build_scheme",
    "builtin_path",
    "formation_from_rows",
    "min_separation",
    "offset_point",
    "rectangle",
    "saturate",
    "unicycle_rates",
    "unicycle_step",
    "wrap_angle",
]

__getattr__, __dir__ = _lazy.attach(__name__, _LAZY)
