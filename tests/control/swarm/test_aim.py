"""``swarm.aim = "intercept"``: the angle term points where a straight drive meets the moving slot.

With the bottleneck assignment and releases of at least 4 steps it brings the establishment time within the
lower bound's targets of issue 9 (median ratio <= 1.15, worst <= 1.4); the chapter's pseudo target behind
the slot does not, on the same seeds (docs/swarm-control.md, "Aiming at the intercept").
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import formationlab as fl
from formationlab.cli import main
from formationlab.control.swarm import kernel as _swarm_kernel
from formationlab.control.swarm.fitness import intercept_ahead

coord = st.floats(-200.0, 200.0, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(px=coord, py=coord, tx=coord, ty=coord, speed=st.floats(0.01, 1.99), v_max=st.just(2.0))
def test_the_intercept_point_is_as_far_from_the_robot_as_it_drives_meanwhile(px, py, tx, ty, speed, v_max):
    ahead = intercept_ahead(np.array([[px, py, 0.0]]), np.array([[tx, ty]]), np.array([speed]), v_max)[0]
    assert ahead >= 0.0
    tau = ahead / speed  # the slot's time to the meeting point ...
    gap = np.hypot(tx + ahead - px, ty - py)
    assert gap == pytest.approx(v_max * tau, rel=1e-9, abs=1e-9)  # ... is the robot's at v_max
    # no earlier meeting: a point half as far ahead is out of reach in its time
    if tau > 1e-6:
        assert np.hypot(tx + 0.5 * ahead - px, ty - py) > v_max * 0.5 * tau - 1e-9


def test_a_slot_that_cannot_be_met_is_aimed_at_directly():
    poses = np.zeros((3, 3))
    target = np.array([[10.0, 5.0], [10.0, 5.0], [10.0, 5.0]])
    ahead = intercept_ahead(poses, target, np.array([2.0, 3.0, 0.0]), 2.0)
    np.testing.assert_array_equal(ahead, [0.0, 0.0, 0.0])


FAST = {"swarm.backend": "numba", "swarm.math": "fast"} if _swarm_kernel.available() else {}
IMPROVED = {"swarm.aim": "intercept", "swarm.assignment": "bottleneck", "swarm.min_release_steps": 4}


def _ratios(overrides: dict[str, object], seeds: range) -> tuple[list[float], list[str]]:
    ratios, failed = [], []
    for name in ("fig5.8b", "fig5.8c", "fig5.9b", "fig5.9d"):
        scenario = fl.load_scenario(name, overrides={**FAST, **overrides})
        for seed in seeds:
            _, summary = fl.run_scenario(scenario, rng=seed)
            ratio = summary["establishment_ratio"]
            ratios.append(np.inf if ratio is None else ratio)
            failed += [f"{name}/{seed}/{c['id']}" for c in summary["claims"] if not c["passed"]]
            assert summary["overlaps"] == 0
    return ratios, failed


@pytest.mark.slow
def test_intercept_bottleneck_and_longer_releases_meet_the_lower_bound_targets_where_the_chapter_does_not():
    seeds = range(7000, 7004)  # seeds that docs/swarm-control.md does not use
    improved, failed = _ratios(IMPROVED, seeds)
    assert failed == []  # every claim of the scenarios still holds
    assert min(improved) >= 1.0  # the lower bound holds for the faster controller too
    assert np.median(improved) <= 1.15, improved
    assert max(improved) <= 1.4, improved
    chapter, _ = _ratios({}, seeds)
    assert np.median(chapter) > 1.15 or max(chapter) > 1.4, chapter
    # and each change alone falls short of the two together
    alone, _ = _ratios({"swarm.aim": "intercept"}, seeds)
    assert np.median(alone) > np.median(improved)


def test_an_unknown_aim_is_refused_with_exit_2(capsys):
    assert main(["run", "fig5.8a", "--set", "swarm.aim=sideways", "--t-final", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert "aim" in err
    assert "sideways" in err
    assert "intercept" in err
    assert "\n" not in err
