"""Readers of the physical world of a scenario: sizes, rows of points, polygons, the start check.

The ``[vehicles]`` and ``[[obstacles]]`` tables that use them are declared in ``schema.py``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from formationlab._typing import FloatArray
from formationlab.core.shapes import polygon_distance
from formationlab.scenarios._reader import MISSING, ScenarioError, TableReader, finite_number

__all__ = ["check_start", "coincident", "read_points", "read_sizes", "simple_polygon", "tab_number"]

_MAX = 1e6


def coincident(points: FloatArray) -> tuple[int, int] | None:
    """The first pair of rows closer than 1 mm (start positions, slots), or None."""
    pts = np.asarray(points, dtype=float)
    for i in range(pts.shape[0] - 1):
        near = np.flatnonzero(np.hypot(*(pts[i + 1 :] - pts[i]).T) < 1e-3)
        if near.size:
            return i, i + 1 + int(near[0])
    return None


def read_sizes(tab: TableReader, key: str, m: int, default: float, *, ge: float, what: str) -> FloatArray:
    """One number for every vehicle, or a list with one entry per vehicle (``m``), each ``> ge``."""
    raw = tab.raw(key, default)
    if isinstance(raw, list):
        if len(raw) != m:
            tab.fail(key, raw, f"expected one number or a list of {m} numbers, one per vehicle ({what})")
        values = [tab_number(tab, key, raw, x, ge, what) for x in raw]
        return np.asarray(values, dtype=float)
    return np.full(m, tab_number(tab, key, raw, raw, ge, what))


def tab_number(tab: TableReader, key: str, shown: Any, x: Any, ge: float, what: str) -> float:
    """``x`` as a float in ``(ge, 1e6]``, or a ScenarioError naming ``key`` with the value ``shown``."""
    if isinstance(x, bool) or not isinstance(x, int | float):
        tab.fail(key, shown, f"expected a number or a list of numbers ({what})")
    try:
        v = float(x)
    except OverflowError:
        v = math.inf
    if not (math.isfinite(v) and ge < v <= _MAX):
        tab.fail(key, shown, f"each must be > {ge:g} and <= {_MAX:g} ({what})")
    return v


def read_points(tab: TableReader, key: str, raw: Any, m: int, width: int = 2) -> FloatArray:
    """``m`` rows of ``width`` finite numbers (slots, start poses), each within +-1e6, from ``raw``."""
    ok = isinstance(raw, list) and len(raw) == m
    ok = ok and all(isinstance(p, list) and len(p) == width and all(finite_number(x) for x in p) for p in raw)
    if not ok:
        tab.fail(key, MISSING if raw is None else raw, f"expected {m} rows of {width} finite numbers")
    arr = np.asarray(raw, dtype=float)
    if np.abs(arr).max() > _MAX:
        tab.fail(key, raw, f"values must be within +-{_MAX:g}")
    return arr


def simple_polygon(vertices: FloatArray) -> bool:
    """Whether a polygon's edges meet only where neighbours share a vertex, and it has an area."""
    k = vertices.shape[0]
    x, y = vertices[:, 0], vertices[:, 1]
    area = 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))
    if abs(area) <= 1e-12:
        return False
    for a in range(k):
        for b in range(a + 2, k):
            if a == 0 and b == k - 1:
                continue  # neighbours through the closing edge
            ea = vertices[[a, (a + 1) % k]]
            eb = vertices[[b, (b + 1) % k]]
            if float(polygon_distance(ea, eb)) <= 0.0:
                return False
    return True


def check_start(source: str, conflicts: list[str]) -> None:
    """Refuse a start where footprints overlap (the guard's proof starts from a clear configuration)."""
    if conflicts:
        more = f" (and {len(conflicts) - 3} more)" if len(conflicts) > 3 else ""
        raise ScenarioError(
            f"{source}: initial: the start overlaps: {'; '.join(conflicts[:3])}{more}; "
            "vehicles must start apart, clear of the obstacles and inside the site"
        )
