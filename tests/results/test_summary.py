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
