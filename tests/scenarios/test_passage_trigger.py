"""The formation change a narrow passage triggers (docs/theory.md §13): passage-lf3 and passage-swarm7.

Neither built-in schedules a change. Their claims pass on a few seeds here and on 20 in the slow test; the
change does not happen without the wall; with the trigger off the claims fail; the leader-follower tree
that would break the zero-dynamics condition (2.18) is refused when the file is read.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from formationlab.cli import main
from formationlab.control.leader_follower import turn_margins
from formationlab.control.trigger import TriggerSettings, path_ahead, strip_blocked
from formationlab.core.formations import build_scheme
from formationlab.core.paths import Path as LeaderPath
from formationlab.core.shapes import Circle, rectangle
from formationlab.experiments.runner import run_scenario
from formationlab.results.trajectory import Trajectory
from formationlab.scenarios import ScenarioError, builtin_text, load_scenario

Run = Callable[..., tuple[Trajectory, dict[str, Any]]]
BUILTINS = ("passage-lf3", "passage-swarm7")
#: The near and far faces of each built-in's wall [m].
WALL = {"passage-lf3": (6.0, 6.2), "passage-swarm7": (80.0, 82.0)}
OFF = (("formation.trigger.enabled", False),)


def _claims(summary: dict[str, Any]) -> dict[str, dict[str, Any]]:
    return {c["id"]: c for c in summary["claims"]}


def _changes(result: Trajectory) -> list[tuple[float, str]]:
    return [(e["t"], e["path"]) for e in result.events if e["type"] == "formation_change"]


def _entry(result: Trajectory, x: float) -> float:
    """First sample at which a robot's front reaches ``x`` (footprints are axis-aligned enough here)."""
    front = result.poses[..., 0] + 0.5 * result.footprints[:, 0]
    return float(result.t[np.argmax((front >= x).any(axis=1))])


# --- the rule's geometry ----------------------------------------------------------------------------


def test_the_strip_meets_an_obstacle_only_within_the_lookahead_and_the_span() -> None:
    post = (Circle(5.0, 1.5, 0.4),)  # its edge 1.1 m left of the path, 5 m ahead
    ahead = np.array([[0.0, 0.0, 0.0], [6.0, 0.0, 0.0]])
    short = np.array([[0.0, 0.0, 0.0], [4.0, 0.0, 0.0]])
    span = (-1.0, 1.0)
    assert strip_blocked(ahead, 0.0, span, TriggerSettings(6.0, 0.2, post))
    assert not strip_blocked(ahead, 0.0, span, TriggerSettings(6.0, 0.0, post))  # 0.1 m clear
    assert not strip_blocked(short, 0.0, span, TriggerSettings(4.0, 0.2, post))  # out of reach
    # behind the first sample only as far as ``back``
    behind = np.array([[7.0, 0.0, 0.0], [8.0, 0.0, 0.0]])
    assert not strip_blocked(behind, 1.0, span, TriggerSettings(1.0, 0.2, post))
    assert strip_blocked(behind, 2.5, span, TriggerSettings(1.0, 0.2, post))
    # the site's edge counts as a wall
    assert strip_blocked(ahead, 0.0, span, TriggerSettings(6.0, 0.0, (), site=5.5))
    assert not strip_blocked(ahead, 0.0, span, TriggerSettings(6.0, 0.0, (), site=6.5))


def test_the_path_ahead_follows_the_leaders_arc() -> None:
    path = LeaderPath(np.array([[100.0, 0.5, 0.1]]))  # a left turn of radius 5 m
    poses = path_ahead(path, 0.0, np.array([0.0, 0.0, 0.0]), np.pi * 5.0, 0.5)
    centre = np.array([0.0, 5.0])
    np.testing.assert_allclose(np.hypot(*(poses[:, :2] - centre).T), 5.0, atol=1e-9)
    assert poses[-1, 1] == pytest.approx(10.0, abs=0.05)  # half a circle: the far side
    wall = (rectangle(0.0, 10.0, 1.0, 0.2),)
    assert strip_blocked(poses, 0.0, (-0.3, 0.3), TriggerSettings(np.pi * 5.0, 0.0, wall))
    assert not strip_blocked(poses[:10], 0.0, (-0.3, 0.3), TriggerSettings(np.pi * 5.0, 0.0, wall))


def test_turn_margins_are_the_steady_condition_of_2_18() -> None:
    column = build_scheme("sl-column-1", 2, 0.8)  # H = K = R = 0, L_j = 0.8 j: margin v - |omega| L_j
    m = turn_margins(column, np.array([[10.0, 0.25, 0.0], [10.0, 0.25, 0.2]]))
    np.testing.assert_allclose(m[:, 1:], [[0.25, 0.25], [0.25 - 0.16, 0.25 - 0.32]])
    assert np.isnan(m[:, 0]).all()


# --- the built-ins ----------------------------------------------------------------------------------


@pytest.mark.parametrize("name", BUILTINS)
def test_the_builtins_schedule_no_change_and_ask_for_the_trigger(name: str) -> None:
    scenario = load_scenario(name)
    assert "change_time" not in builtin_text(name)
    assert scenario.trigger is not None
    if name == "passage-swarm7":
        assert scenario.formation.change_times == ()
        assert scenario.trigger.name == "column"
        assert scenario.n_vehicles == 7
    else:
        assert scenario.trigger.narrow.name == "sl-column-1"
        assert scenario.formation.n_robots == 3
        # the change keeps each follower's parent, the leader
        assert scenario.formation.parent.tolist() == scenario.trigger.narrow.parent.tolist() == [-1, 0, 0]


def _check_passage(name: str, result: Trajectory, summary: dict[str, Any]) -> None:
    """Every claim passes, the change comes before the wall and the return after the last robot."""
    failed = {k: c["value"] for k, c in _claims(summary).items() if not c["passed"]}
    assert not failed, failed
    near, far = WALL[name]
    (t_narrow, why_1), (t_back, why_2) = _changes(result)
    assert (why_1, why_2) == ("narrow", "clear")
    assert t_narrow < _entry(result, near)
    rear = result.poses[..., 0] - 0.5 * result.footprints[:, 0]
    k = round(t_back / result.dt)
    assert (rear[k] > far).all()  # every robot is through when the first formation comes back
    assert _claims(summary)["P-3"]["value"] > 0.0  # no contact with the wall


@pytest.mark.parametrize(("name", "seed"), [(n, s) for n in BUILTINS for s in (1, 7)])
def test_the_builtins_pass_their_claims(scenario_run: Run, name: str, seed: int) -> None:
    result, summary = scenario_run(name, seed)
    _check_passage(name, result, summary)


@pytest.mark.slow
@pytest.mark.parametrize("name", BUILTINS)
def test_the_builtins_pass_their_claims_over_20_seeds(scenario_run: Run, name: str) -> None:
    for seed in range(20):
        result, summary = scenario_run(name, seed)
        _check_passage(name, result, summary)


def test_the_lf_tree_is_the_column_between_the_changes_and_the_wedge_outside(scenario_run: Run) -> None:
    result, summary = scenario_run("passage-lf3", 1)
    (t1, _), (t2, _) = _changes(result)
    wedge = load_scenario("passage-lf3").formation.slots()
    column = build_scheme("sl-column-1", 2, 0.8).slots()
    held = result["tree_slots"]
    during = (result.t >= t1) & (result.t < t2)
    np.testing.assert_array_equal(held[during], np.broadcast_to(column, held[during].shape))
    np.testing.assert_array_equal(held[~during], np.broadcast_to(wedge, held[~during].shape))
    assert summary["zero_dynamics_violations"] == 0
    # in the doorway the AmigoBots drive in the Pioneer's track, within 10 cm of the centre line
    inside = (result.poses[:, :, 0] > 5.9) & (result.poses[:, :, 0] < 6.3)
    assert inside[:, 1:].any(axis=0).all()
    assert np.abs(result.poses[:, :, 1][inside]).max() < 0.1


@pytest.mark.parametrize("name", BUILTINS)
def test_without_the_wall_the_formation_never_changes(name: str) -> None:
    result, summary = run_scenario(load_scenario(name, overrides={"obstacles": []}), rng=1)
    assert _changes(result) == []
    claims = _claims(summary)
    assert not claims["P-1"]["passed"]
    assert not claims["P-5"]["passed"]
    assert claims["P-2"]["passed"]
    assert claims["P-4"]["passed"]
    if name == "passage-lf3":  # the wedge's slots throughout
        np.testing.assert_array_equal(result["tree_slots"][-1], load_scenario(name).formation.slots())
    else:  # the line's 48 m throughout
        np.testing.assert_allclose(np.ptp(result["slots"][..., 1], axis=1), 48.0)


@pytest.mark.parametrize(
    ("name", "fails"),
    [("passage-lf3", {"P-1", "P-2", "P-3", "P-5", "P-7"}), ("passage-swarm7", {"P-1", "P-2", "P-5", "P-6"})],
)
def test_with_the_trigger_off_the_group_cannot_pass(scenario_run: Run, name: str, fails: set[str]) -> None:
    result, summary = scenario_run(name, 1, OFF)
    assert _changes(result) == []
    assert {k for k, c in _claims(summary).items() if not c["passed"]} == fails
    # the guard still keeps them apart and off the wall
    assert _claims(summary)["P-4"]["value"] == 0
    assert summary["obstacle_overlaps"] == 0
    corners_x = result.poses[-1, :, 0] - 0.5 * result.footprints[:, 0]
    assert (corners_x < WALL[name][1]).any()  # someone is still before the far face


def test_a_tree_that_breaks_2_18_in_the_leaders_turn_is_refused() -> None:
    turn = {"leader.segments": [[60.0, 0.25, 0.5]]}
    with pytest.raises(ScenarioError) as err:
        load_scenario("passage-lf3", overrides=turn)
    assert str(err.value) == (
        'builtin:passage-lf3: formation.trigger.to = "sl-column-1": follower 1 has no zero-dynamics '
        "equilibrium in the leader's segment 1 (v = 0.25 m/s, omega = 0.5 rad/s): |omega L| >= J0 breaks "
        "(2.18); choose a tree with a smaller L or H = L (docs/theory.md §13)"
    )


def test_a_leader_turn_beyond_2_18_fails_the_zero_dynamics_claim() -> None:
    """Without the trigger the same turn is read, and the wedge's followers break (2.18) at every step."""
    turn = {"leader.segments": [[60.0, 0.25, 0.5]], "formation.trigger.enabled": False}
    result, summary = run_scenario(load_scenario("passage-lf3", overrides=turn), rng=1)
    claim = _claims(summary)["P-6"]
    assert claim["kind"] == "zero_dynamics_violations"
    assert not claim["passed"]
    assert claim["value"] == summary["zero_dynamics_violations"] == 2 * (result.t.size - 1)
    _, good = run_scenario(load_scenario("passage-lf3"), rng=1)
    assert _claims(good)["P-6"]["passed"]


@pytest.mark.parametrize(
    ("name", "field", "value", "message"),
    [
        ("passage-lf3", "formation.trigger.to", "vee", 'formation.trigger.to = "vee": allowed: "sl-line-1"'),
        ("passage-lf3", "formation.trigger.lookahead", 0.0, "formation.trigger.lookahead = 0"),
        (
            "passage-swarm7",
            "formation.trigger.to",
            "custom",
            'formation.trigger.to = "custom": allowed: "line"',
        ),
        ("passage-swarm7", "formation.trigger.margin", -1.0, "formation.trigger.margin = -1"),
        ("passage-swarm7", "formation.trigger.speed", 1.0, "formation.trigger.speed = 1.0: unknown field"),
    ],
)
def test_bad_trigger_fields_are_exit_2_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str, field: str, value: Any, message: str
) -> None:
    shown = f'"{value}"' if isinstance(value, str) else value
    code = main(["run", name, "--set", f"{field}={shown}", "--no-plots", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1, err
    assert message in err, err
    assert not (tmp_path / "o").exists()


def test_a_trigger_with_a_scheduled_change_is_refused() -> None:
    both = {"formation.change_time": 50.0, "formation.change_to": "column"}
    with pytest.raises(ScenarioError, match=r"formation.trigger = .*not both"):
        load_scenario("passage-swarm7", overrides=both)


def test_each_new_swarm_pattern_starts_where_the_old_front_was(scenario_run: Run) -> None:
    """The column's head takes the line's front, and the line comes back at the column's head."""
    result, _ = scenario_run("passage-swarm7", 1)
    slots = result["slots"]
    step = 0.8 * result.dt  # every slot moves 0.8 m/s along +x
    for t, why in _changes(result):
        k = round(t / result.dt)
        assert slots[k, :, 0].max() == pytest.approx(slots[k - 1, :, 0].max() + step, abs=1e-9)
        spread = np.ptp(slots[k, :, 1])
        assert spread == pytest.approx(0.0 if why == "narrow" else 48.0, abs=1e-9)
