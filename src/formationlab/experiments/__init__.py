"""Experiments on scenarios: one run end to end, comparisons, sweeps, and the folders they write.

``runner.py`` runs a scenario, then its claims, then its summary (``run_scenario``, ``judge``);
``compare.py`` one scenario under several settings and seeds side by side; ``overrides.py`` the
``FIELD=VALUE`` grammar of overrides; ``provenance.py`` a run's identity (its key, the folder name, the
software); ``rundir.py`` run folders replaced whole. A sweep is four modules and a front: ``sweepfile.py``
reads a sweep file, ``sweepspec.py`` resolves and validates its runs (``sweep_spec``), ``executors.py``
runs the tasks (``EXECUTORS``: local processes, Dask), ``sweepdir.py`` writes the rows and the table and
reads them back; ``sweep.py`` holds ``run_sweep`` and re-exports their public names.

A new executor is one generator in ``executors.py`` and its name in ``EXECUTORS``; a column of the sweep
table comes from ``sweepdir.row_of``; a field of the sweep file is read in ``sweepfile.py``
(docs/sweeps.md documents them). tests/experiments/test_sweep.py tests the four sweep modules (an
executor must give the same results bit for bit as the others), test_run_scenario.py, test_compare.py,
test_overrides.py and test_rundir.py the rest.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from formationlab import _lazy

if TYPE_CHECKING:
    from formationlab.experiments.compare import write_compare
    from formationlab.experiments.overrides import parse_overrides
    from formationlab.experiments.runner import judge, run_scenario
    from formationlab.experiments.sweep import SweepSpec, load_sweep, run_sweep, sweep_spec

_LAZY: dict[str, tuple[str, ...]] = {
    "formationlab.experiments.compare": ("write_compare",),
    "formationlab.experiments.overrides": ("parse_overrides",),
    "formationlab.experiments.runner": ("judge", "run_scenario"),
    "formationlab.experiments.sweep": ("SweepSpec", "load_sweep", "run_sweep", "sweep_spec"),
}

__all__ = [
    "SweepSpec",
    "judge",
    "load_sweep",
    "parse_overrides",
    "run_scenario",
    "run_sweep",
    "sweep_spec",
    "write_compare",
]

__getattr__, __dir__ = _lazy.attach(__name__, _LAZY)
