"""Reading a sweep file (TOML), and seeds given as text.

A sweep file holds ``scenario``, ``seeds``, ``plots``, ``max_runs``, ``[set]``, ``[grid]`` and ``[[cases]]``
(docs/sweeps.md).
:func:`load_sweep` checks every field and the number of runs the file asks for (counted, never expanded)
before it hands the cases to :func:`~formationlab.experiments.sweepspec.sweep_spec`; :func:`parse_seeds`
reads the text form of seeds (``"0-9"``, ``"1,4,7"``). A new top-level field of the file is read here.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Mapping
from pathlib import Path as FsPath
from typing import Any

from formationlab.experiments.provenance import MAX_SEED
from formationlab.experiments.sweepspec import (
    DEFAULT_MAX_RUNS,
    MAX_RUNS,
    SweepSpec,
    _allowed,
    _count,
    sweep_spec,
)
from formationlab.scenarios import ScenarioError, builtin_names
from formationlab.scenarios._reader import read_text_file

__all__ = ["load_sweep", "parse_seeds"]


def parse_seeds(text: str, limit: int = MAX_RUNS) -> list[int]:
    """``"0-9"``, ``"1,4,7"`` or ``"0-3,10"`` to a list of seeds >= 0.

    Raises
    ------
    ValueError
        For anything else, an empty range, or more than ``limit`` seeds.
    """
    seeds: list[int] = []
    for part in text.split(","):
        part = part.strip()
        lo, sep, hi = part.partition("-")
        if not (lo.isascii() and lo.isdigit()) or (sep and not (hi.isascii() and hi.isdigit())):
            raise ValueError(f"{text!r}: expected seeds like 0-9 or 1,4,7 (integers >= 0)")
        if len(lo) > 20 or len(hi) > 20:
            raise ValueError(f"{text!r}: seeds must be <= {MAX_SEED}")
        a, b = int(lo), int(hi) if sep else int(lo)
        if max(a, b) > MAX_SEED:
            raise ValueError(f"{text!r}: seeds must be <= {MAX_SEED}")
        if b < a:
            raise ValueError(f"{text!r}: empty range {part}")
        if len(seeds) + (b - a + 1) > limit:
            raise ValueError(f"{text!r}: more than {limit} seeds")
        seeds.extend(range(a, b + 1))
    return seeds


def load_sweep(path: FsPath) -> SweepSpec:
    """Read a sweep file: ``scenario``, ``seeds``, ``plots``, ``[set]``, ``[grid]``, ``[[cases]]``.

    A ``scenario`` that is not a built-in name is a file path relative to the sweep file.
    """
    import tomllib

    text = read_text_file(path)
    src = str(path)
    try:
        data = tomllib.loads(text.removeprefix("\ufeff"))
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{src}: invalid TOML: {exc}") from None
    except RecursionError:
        raise ScenarioError(f"{src}: invalid TOML: nested too deeply") from None
    allowed = ("scenario", "seeds", "plots", "set", "grid", "cases", "max_runs")
    unknown = [k for k in data if k not in allowed]
    if unknown:
        raise ScenarioError(f"{src}: {unknown[0]}: unknown field; allowed: {', '.join(allowed)}")
    scenario = data.get("scenario")
    if not isinstance(scenario, str) or not scenario:
        raise ScenarioError(f"{src}: scenario = {scenario!r}: expected a built-in name or a .toml path")
    if scenario not in builtin_names():
        if not scenario.lower().endswith(".toml"):
            raise ScenarioError(
                f"{src}: scenario = {scenario!r}: not a built-in scenario and not a .toml file; "
                f"built-in: {', '.join(builtin_names())}"
            )
        scenario = str(path.parent / scenario)
    plots = data.get("plots", False)
    if not isinstance(plots, bool):
        raise ScenarioError(f"{src}: plots = {plots!r}: expected true or false")
    base = data.get("set", {})
    if not isinstance(base, dict):
        raise ScenarioError(f"{src}: set: expected a table of FIELD = VALUE")
    grid_raw = data.get("grid", {})
    if not isinstance(grid_raw, dict):
        raise ScenarioError(f"{src}: grid: expected a table of FIELD = [V1, V2, ...]")
    grid = _flatten(grid_raw, "", True) if grid_raw else {}
    for key, values in grid.items():
        if not isinstance(values, list) or not values:
            raise ScenarioError(f"{src}: grid.{key} = {values!r}: expected a non-empty list of values")
    cases_raw = data.get("cases", [])
    if not isinstance(cases_raw, list) or not all(isinstance(c, dict) for c in cases_raw):
        raise ScenarioError(f"{src}: cases: expected an array of tables ([[cases]])")
    max_runs = data.get("max_runs", DEFAULT_MAX_RUNS)
    if isinstance(max_runs, bool) or not isinstance(max_runs, int) or not 1 <= max_runs <= MAX_RUNS:
        raise ScenarioError(f"{src}: max_runs = {max_runs!r}: expected an integer in 1..{MAX_RUNS}")
    _check_count(src, grid, len(cases_raw), data.get("seeds"), max_runs)  # before anything is expanded
    listed = [_flatten(c, "", False) for c in cases_raw] or [{}]
    points = [dict(zip(grid, combo, strict=True)) for combo in itertools.product(*grid.values())]
    for c in listed:
        both = sorted(set(c) & set(grid))
        if both:
            raise ScenarioError(f"{src}: {both[0]}: in [grid] and in [[cases]]; give it in one place")
    cases = [{**c, **p} for c in listed for p in points]
    if "seeds" not in data:
        raise ScenarioError(f'{src}: seeds = (missing): give seeds, e.g. seeds = "0-9" or {{count = 10}}')
    seeds = _seeds(data["seeds"], src)
    spec = sweep_spec(
        scenario, cases, seeds, base=_flatten(base, "", False), plots=plots, source=src, max_runs=max_runs
    )
    return dataclasses.replace(spec, sweep_text=text)


def _flatten(value: Any, prefix: str, leaf_lists: bool) -> dict[str, Any]:
    """``{"tuning": {"mode": x}}`` to ``{"tuning.mode": x}``; a list ends the descent."""
    if isinstance(value, dict) and not value and not prefix:
        return {}
    if isinstance(value, dict) and value:
        out: dict[str, Any] = {}
        for k, v in value.items():
            out.update(_flatten(v, f"{prefix}.{k}" if prefix else str(k), leaf_lists))
        return out
    return {prefix: value}


def _seeds(raw: Any, source: str) -> list[int] | dict[str, Any]:
    if isinstance(raw, str):
        try:
            return parse_seeds(raw)
        except ValueError as exc:
            raise ScenarioError(f"{source}: seeds = {exc}") from None
    if isinstance(raw, list) and raw:
        ok = all(isinstance(s, int) and not isinstance(s, bool) and 0 <= s <= MAX_SEED for s in raw)
        if ok and len(set(raw)) == len(raw) and len(raw) <= MAX_RUNS:
            return [int(s) for s in raw]
    if isinstance(raw, dict):
        return raw
    raise ScenarioError(
        f'{source}: seeds = {raw!r}: expected "0-9", a list of distinct integers in 0..{MAX_SEED}, '
        "or a table {count = N, key = K}"
    )


def _seed_count(raw: Any) -> int | None:
    """How many seeds ``seeds`` gives, without making them; None when it is malformed (reported later)."""
    if isinstance(raw, list):
        return len(raw)
    if isinstance(raw, dict):
        count = raw.get("count")
        return count if isinstance(count, int) and not isinstance(count, bool) and count >= 1 else None
    if not isinstance(raw, str):
        return None
    total = 0
    for part in raw.split(","):
        lo, sep, hi = part.strip().partition("-")
        if not (lo.isascii() and lo.isdigit()) or (sep and not (hi.isascii() and hi.isdigit())):
            return None
        if len(lo) > 30 or len(hi) > 30:
            return None
        total += max(0, int(hi) - int(lo) + 1) if sep else 1
    return total


def _check_count(src: str, grid: Mapping[str, Any], n_cases: int, seeds: Any, max_runs: int) -> None:
    """ScenarioError when the sweep asks for more than ``max_runs`` runs: counted, never expanded."""
    n_seeds = _seed_count(seeds)
    if n_seeds is None:
        return
    sizes = [len(v) for v in grid.values()]
    total = math.prod(sizes) * max(1, n_cases) * n_seeds
    if total <= max_runs:
        return
    parts = []
    if sizes:
        parts.append(f"grid {' x '.join(map(str, sizes))} ({_count(len(sizes), 'field')})")
    if n_cases:
        parts.append(_count(n_cases, "case"))
    parts.append(_count(n_seeds, "seed"))
    raise ScenarioError(f"{src}: {total} runs ({' x '.join(parts)}); {_allowed(max_runs)}")
