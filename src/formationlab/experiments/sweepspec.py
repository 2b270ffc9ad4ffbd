"""A sweep's spec: its runs resolved and validated before the first one starts (docs/sweeps.md).

:func:`sweep_spec` loads the base scenario and every case with its overrides, so a bad value fails before
anything runs, makes the seeds (a list, or drawn from a ``SeedSequence``) and gives each run a
:class:`~formationlab.experiments.executors.RunTask`, its run key and its folder. Reading a sweep file is
:mod:`.sweepfile`, running the tasks :mod:`.executors`, the sweep folder :mod:`.sweepdir`.
"""

from __future__ import annotations

import dataclasses
import hashlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from formationlab.experiments.executors import RunTask
from formationlab.experiments.provenance import MAX_SEED, canonical, default_folder, run_key
from formationlab.scenarios import ScenarioError, builtin_names
from formationlab.scenarios._reader import read_text_file

__all__ = ["DEFAULT_MAX_RUNS", "MAX_RUNS", "SweepSpec", "sweep_spec"]

#: Most runs one sweep may hold unless its file raises the limit (``max_runs = N``).
DEFAULT_MAX_RUNS = 10_000
#: Most runs one sweep may hold at all (and most seeds of one case); ``max_runs`` may not exceed it.
MAX_RUNS = 100_000
#: The sweep folder's subfolder of run folders.
RUNS = "runs"


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep: the base scenario, the overrides, the varied cases and the seeds."""

    scenario: str
    base: Mapping[str, Any]
    cases: Sequence[Mapping[str, Any]]
    seeds: Sequence[int]
    plots: bool = False
    source: str = "<sweep>"
    text: str | None = None
    scenario_source: str = ""
    scenario_name: str = ""
    seeds_doc: Any = None
    tasks: Sequence[RunTask] = field(default_factory=tuple)
    keys: Sequence[str] = field(default_factory=tuple)
    folders: Sequence[str] = field(default_factory=tuple)
    sha256: str = ""
    sweep_text: str | None = None

    @property
    def varied(self) -> list[str]:
        """The fields that differ between cases, in their order of appearance."""
        return list(dict.fromkeys(k for case in self.cases for k in case))

    def record(self) -> dict[str, Any]:
        """What ``sweep.json`` holds: the resolved spec, and its fingerprint over what decides results."""
        spec = {
            "scenario": self.scenario_source or self.scenario,
            "scenario_sha256": self.sha256,
            "set": dict(self.base),
            "cases": [dict(c) for c in self.cases],
            "seeds": list(self.seeds),
            "plots": self.plots,
        }
        fingerprint = hashlib.sha256(canonical(spec).encode()).hexdigest()[:16]
        runs = [
            {
                "index": t.index,
                "run_key": k,
                "folder": f,
                "overrides": dict(c),
                "seed": t.seed,
            }
            for t, k, f, c in zip(self.tasks, self.keys, self.folders, self._case_of_task(), strict=True)
        ]
        return {
            "format": 1,
            "fingerprint": fingerprint,
            "source": self.source,
            "spec": spec,
            "seeds": self.seeds_doc,
            "varied": self.varied,
            "runs": runs,
        }

    def _case_of_task(self) -> list[Mapping[str, Any]]:
        return [self.cases[t.case] for t in self.tasks]


def _derived_seeds(raw: Mapping[str, Any], source: str, case: Mapping[str, Any]) -> list[int]:
    """``[seeds] count, key, per_case``: seed i is drawn from SeedSequence(key, spawn_key=(i, ...))."""
    count, key, per_case = raw.get("count"), raw.get("key", 0), raw.get("per_case", False)
    unknown = sorted(set(raw) - {"count", "key", "per_case"})
    if unknown:
        raise ScenarioError(f"{source}: seeds.{unknown[0]}: unknown field; allowed: count, key, per_case")
    if isinstance(count, bool) or not isinstance(count, int) or not 1 <= count <= MAX_RUNS:
        raise ScenarioError(f"{source}: seeds.count = {count}: expected an integer in 1..{MAX_RUNS}")
    if isinstance(key, bool) or not isinstance(key, int) or not 0 <= key <= MAX_SEED:
        raise ScenarioError(f"{source}: seeds.key = {key}: expected an integer in 0..{MAX_SEED}")
    if not isinstance(per_case, bool):
        raise ScenarioError(f"{source}: seeds.per_case = {per_case}: expected true or false")
    tag = (int(hashlib.sha256(canonical(dict(case)).encode()).hexdigest()[:8], 16),) if per_case else ()
    return [
        int(np.random.SeedSequence(key, spawn_key=(i, *tag)).generate_state(1, np.uint64)[0])
        for i in range(count)
    ]


def sweep_spec(
    scenario: str | FsPath,
    cases: Sequence[Mapping[str, Any]],
    seeds: Sequence[int] | Mapping[str, Any],
    *,
    base: Mapping[str, Any] | None = None,
    plots: bool = False,
    source: str = "<sweep>",
    max_runs: int = DEFAULT_MAX_RUNS,
) -> SweepSpec:
    """Resolve and validate a sweep: every case is loaded (so a bad value fails before the first run).

    ``seeds`` is a list, or ``{"count": N, "key": K, "per_case": false}`` for seeds drawn from
    ``SeedSequence(K)`` keyed by the replicate's index (and the case, with ``per_case``): the same
    replicate gets the same seed in every case unless ``per_case`` is true. More than ``max_runs`` runs
    (at most :data:`MAX_RUNS`) are refused.
    """
    base = dict(base or {})
    ref = str(scenario)
    text, scen_source, name = None, "", ""
    if ref not in builtin_names():
        path = FsPath(ref)
        text, scen_source, name = read_text_file(path), str(path), path.stem
    template = RunTask(0, ref, base, 0, text, scen_source, name)  # every task is this one with its own fields
    first = template.load()
    cases = _checked_cases(cases or [{}], base, source)
    seeds_doc, shared = _seed_plan(seeds, source, len(cases), min(max_runs, MAX_RUNS))
    tasks, keys, folders = _runs(template, cases, shared, seeds_doc, source)
    return SweepSpec(
        scenario=ref,
        base=base,
        cases=[dict(c) for c in cases],
        seeds=shared if shared is not None else [],
        plots=plots,
        source=source,
        text=text,
        scenario_source=scen_source,
        scenario_name=first.name,
        seeds_doc=seeds_doc,
        tasks=tuple(tasks),
        keys=tuple(keys),
        folders=tuple(folders),
        sha256=first.source_sha256,
    )


def _checked_cases(
    cases: Sequence[Mapping[str, Any]], base: Mapping[str, Any], source: str
) -> Sequence[Mapping[str, Any]]:
    """``cases``, unless one sets a field ``[set]`` sets too or two are the same (ScenarioError)."""
    for i, case in enumerate(cases):
        clash = sorted(set(case) & set(base))
        if clash:
            raise ScenarioError(f"{source}: cases[{i}]: {clash[0]} is also in [set]; give it in one place")
    if len({canonical(dict(c)) for c in cases}) != len(cases):
        raise ScenarioError(f"{source}: the same case is given twice; every case must differ")
    return cases


def _seed_plan(
    seeds: Sequence[int] | Mapping[str, Any], source: str, n_cases: int, limit: int
) -> tuple[dict[str, Any] | None, list[int] | None]:
    """The seed table (None for a list) and the seeds every case shares (None: drawn per case).

    Raises ScenarioError when the table is malformed or the sweep holds more than ``limit`` runs.
    """
    if isinstance(seeds, Mapping):
        seeds_doc: dict[str, Any] | None = dict(seeds)
        first_seeds = _derived_seeds(seeds, source, {})  # validates the table
        shared = None if seeds.get("per_case", False) else first_seeds
        n_seeds = len(first_seeds)
    else:
        seeds_doc, shared = None, list(seeds)
        n_seeds = len(shared)
    total = n_cases * n_seeds
    if total > limit:
        raise ScenarioError(
            f"{source}: {total} runs ({_count(n_cases, 'case')} x {_count(n_seeds, 'seed')}); "
            f"{_allowed(limit)}"
        )
    return seeds_doc, shared


def _runs(
    template: RunTask,
    cases: Sequence[Mapping[str, Any]],
    shared: list[int] | None,
    seeds_doc: dict[str, Any] | None,
    source: str,
) -> tuple[list[RunTask], list[str], list[str]]:
    """The tasks, run keys and folders of every case and seed; ScenarioError when two runs are the same."""
    tasks: list[RunTask] = []
    keys: list[str] = []
    folders: list[str] = []
    seen: set[str] = set()
    for index, case in enumerate(cases):
        overrides = {**template.overrides, **case}
        sc = dataclasses.replace(template, overrides=overrides).load()
        case_seeds = shared if shared is not None else _derived_seeds(seeds_doc or {}, source, case)
        for seed in case_seeds:
            key = run_key(sc, seed)
            if key in seen:
                raise ScenarioError(f"{source}: two runs are the same ({dict(case)}, seed {seed})")
            seen.add(key)
            tasks.append(
                dataclasses.replace(template, index=len(tasks), overrides=overrides, seed=seed, case=index)
            )
            keys.append(key)
            folders.append(f"{RUNS}/{default_folder(sc, seed).name}")
    return tasks, keys, folders


def _count(n: int, what: str) -> str:
    return f"{n} {what}{'s' * (n != 1)}"


def _allowed(limit: int) -> str:
    if limit < MAX_RUNS:
        return f"at most {limit} allowed (max_runs = N in the sweep file allows up to {MAX_RUNS})"
    return f"at most {MAX_RUNS} allowed in one sweep"
