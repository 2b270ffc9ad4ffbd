"""Pairs of unicycles driven straight at their goals, for the baseline safety filters' tests."""

import numpy as np
import pytest

from formationlab.control.safety.protocol import SafetyContext
from formationlab.core.geometry import wrap_angle
from formationlab.core.models import unicycle_step

FOOT = (3.0, 2.0)  # the chapter's 3 m x 2 m vehicles
#: Sum of two circumscribed radii: footprints cannot touch while the centres are farther apart.
CIRCUMSCRIBED_SUM = float(np.hypot(*FOOT))

#: (start poses, goals): head-on, head-on slightly offset, a right-angle crossing, a shallow crossing.
CASES = {
    "head-on": ([[0.0, 0.0, 0.0], [30.0, 0.0, np.pi]], [[30.0, 0.0], [0.0, 0.0]]),
    "head-on-offset": ([[0.0, 0.0, 0.0], [30.0, 0.5, np.pi]], [[30.0, 0.0], [0.0, 0.5]]),
    "crossing": ([[0.0, 0.0, 0.0], [15.0, -15.0, np.pi / 2]], [[30.0, 0.0], [15.0, 15.0]]),
    "shallow": ([[0.0, 0.0, 0.0], [0.0, 8.0, -0.5]], [[30.0, 0.0], [28.0, -8.0]]),
}


def go_to(poses, goals, v_max=2.0, omega_max=0.4):
    """A nominal law that ignores the other robots: turn toward the goal, drive when facing it."""
    d = goals - poses[:, :2]
    bearing = wrap_angle(np.arctan2(d[:, 1], d[:, 0]) - poses[:, 2])
    far = np.hypot(d[:, 0], d[:, 1]) > 0.5
    v = np.where(far, v_max * np.clip(np.cos(bearing), 0.0, None), 0.0)
    return np.stack([v, np.clip(bearing, -omega_max, omega_max)], axis=1)


def drive(filt, case, steps=200, dt=0.25, foot=FOOT):
    """Run ``filt`` on a case; returns the smallest centre distance, the commands and the events.

    ``foot`` is the footprint the filter is told (the distance is that of the 3 m x 2 m vehicles).
    """
    start, goals = CASES[case]
    p = np.array(start, dtype=float)
    goals = np.array(goals, dtype=float)
    ctx = SafetyContext(np.tile(foot, (p.shape[0], 1)))
    filt.reset(p.shape[0])
    closest, commands, events = np.inf, [], []
    for k in range(steps):
        out = filt.filter(k * dt, p, go_to(p, goals), ctx)
        commands.append(out.commands)
        events += list(out.events)
        p = unicycle_step(p, out.commands, dt)
        closest = min(closest, float(np.hypot(*(p[0, :2] - p[1, :2]))))
    return closest, np.array(commands), events


@pytest.fixture
def drive_case():
    return drive
