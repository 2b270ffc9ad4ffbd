"""Run folders shared by the animation, viewer and export tests (each made once per session)."""

from pathlib import Path

import pytest

from formationlab.experiments.rundir import write_run
from formationlab.experiments.runner import run_scenario
from formationlab.scenarios import load_scenario


def _run(root: Path, name: str, t_final: float) -> Path:
    scenario = load_scenario(name)
    result, summary = run_scenario(scenario, rng=scenario.seed, t_final=t_final)
    out = root / name
    write_run(result, summary, out, plots=False)
    return out


@pytest.fixture(scope="session")
def swarm_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """fig5.8c for 30 s: 7 vehicles 3 m x 2 m, 121 samples, freezes at the start."""
    return _run(tmp_path_factory.mktemp("viz"), "fig5.8c", 30.0)


@pytest.fixture(scope="session")
def deadlock_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """deadlock-headon for 14 s: a dead-lock at 8 s and its release by a backward move."""
    return _run(tmp_path_factory.mktemp("viz"), "deadlock-headon", 14.0)


@pytest.fixture(scope="session")
def lf_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """sl-line-2 for 4 s: a leader-follower line of point robots (footprints 0)."""
    return _run(tmp_path_factory.mktemp("viz"), "sl-line-2", 4.0)
