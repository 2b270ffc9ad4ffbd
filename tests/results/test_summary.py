"""The summary of a run (formationlab.results.summary) on hand-made histories."""

import json

import numpy as np
import pytest

from formationlab.results.summary import SUMMARY_KEYS, summarize


def test_settle_metrics_on_hand_made_history(toy_trajectory):
    s = summarize(toy_trajectory([1.0, 0.5, 0.05, 0.2, 0.08, 0.03, 0.01]))
    assert s["settle_time"] == 4.0  # 0.2 at t = 3 is the last excursion above 0.1
    assert s["max_error_after_settle"] == pytest.approx(0.08)
    assert s["rms_error_after_settle"] == pytest.approx(np.sqrt(np.mean([0.08**2, 0.03**2, 0.01**2])))
    assert s["min_separation"] == pytest.approx(3.0)
    assert s["zero_dynamics_violations"] == 4  # margins -1, -2/3, -1/3, 0 (<= 0 counts)
    assert s["saturated_fraction"] == 0.0
    assert s["controller"] == "leader-follower"
    assert set(s) == set(SUMMARY_KEYS["leader-follower"])


def test_never_settling_gives_null(toy_trajectory):
    s = summarize(toy_trajectory([1.0, 0.5, 0.3]))
    assert s["settle_time"] is None
    assert s["max_error_after_settle"] is None
    json.dumps(s, allow_nan=False)


# --- overlaps counts contact inside steps too (the swept motion) ---------------------------------------

DIMS = np.array([[1.0, 0.4], [1.0, 0.4]])


def _held(start, cmd, dt=1.0):
    """Two samples of a step in which the command is held: the plant's own end pose."""
    from formationlab.core.models import unicycle_step

    start, cmd = np.asarray(start, dtype=float), np.asarray(cmd, dtype=float)
    return np.array([0.0, dt]), np.stack([start, unicycle_step(start, cmd, dt)]), cmd[None]


def test_a_step_through_another_footprint_counts_though_both_samples_are_clear():
    from formationlab.results.summary import inside_steps, pair_pass

    t, poses, cmds = _held([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0]], [[6.0, 0.0], [0.0, 0.0]])
    assert pair_pass(poses, DIMS)[0] == 0  # the samples are clear: 6 m in the step, past the other
    assert inside_steps(t, poses, cmds, DIMS) == 1
    t, poses, cmds = _held([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0]], [[1.5, 0.0], [0.0, 0.0]])
    assert inside_steps(t, poses, cmds, DIMS) == 0  # stops 0.5 m short of it


def test_a_turn_in_place_that_sweeps_another_counts():
    from formationlab.results.summary import inside_steps

    dims = np.array([[3.0, 0.4], [1.0, 0.4]])
    t, poses, cmds = _held([[0.0, 0.0, 0.0], [0.0, 1.0, 0.0]], [[0.0, np.pi], [0.0, 0.0]])  # half a turn
    assert inside_steps(t, poses, cmds, dims) == 1
    t, poses, cmds = _held([[0.0, 0.0, 0.0], [0.0, 1.75, 0.0]], [[0.0, np.pi], [0.0, 0.0]])
    assert inside_steps(t, poses, cmds, dims) == 0  # its near side (1.55 m) clears the corners (1.51 m)


def test_a_pass_a_millimetre_apart_is_not_contact():
    from formationlab.results.summary import inside_steps

    # side by side, 1 mm between the long sides, one passing the other: the halving must settle it
    t, poses, cmds = _held([[-2.0, 0.0, 0.0], [0.0, 0.401, 0.0]], [[4.0, 0.0], [0.0, 0.0]])
    assert inside_steps(t, poses, cmds, DIMS) == 0
    t, poses, cmds = _held([[-2.0, 0.0, 0.0], [0.0, 0.399, 0.0]], [[4.0, 0.0], [0.0, 0.0]])
    assert inside_steps(t, poses, cmds, DIMS) == 1


def test_a_step_that_is_not_the_held_command_is_checked_at_its_samples_only():
    from formationlab.results.summary import inside_steps

    # a live drive: the measured end pose is not where the recorded command leads
    t, poses, cmds = _held([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0]], [[6.0, 0.0], [0.0, 0.0]])
    assert inside_steps(t, poses, np.zeros_like(cmds), DIMS) == 0
    moved = poses.copy()
    moved[1, 0, 0] += 1e-3
    assert inside_steps(t, moved, cmds, DIMS) == 0
