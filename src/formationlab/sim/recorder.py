"""The Recorder: streams each step's poses, commands and controller channels into preallocated arrays."""

from __future__ import annotations

from typing import Any

import numpy as np

from formationlab._typing import FloatArray
from formationlab.control.protocol import STATE_CHANNELS, Event, StepRecord

__all__ = ["Recorder"]


class Recorder:
    """Arrays for ``n_steps`` steps of ``n`` robots, filled one step at a time.

    State channels (:data:`~formationlab.control.protocol.STATE_CHANNELS`) get ``n_steps + 1`` rows (the
    last sample included), step channels ``n_steps``. The arrays are allocated on the first record.
    """

    def __init__(self, n_steps: int, n_robots: int, dt: float) -> None:
        self.n_steps = n_steps
        self.t: FloatArray = np.arange(n_steps + 1, dtype=np.float64) * float(dt)
        self.poses = np.empty((n_steps + 1, n_robots, 3))
        self.commands = np.empty((n_steps, n_robots, 2))
        self.channels: dict[str, np.ndarray[Any, Any]] = {}
        self.events: list[Event] = []

    def _put(self, k: int, record: StepRecord, state_only: bool) -> None:
        for name, value in record.channels().items():
            state = name in STATE_CHANNELS
            if state_only and not state:
                continue
            arr = self.channels.get(name)
            if arr is None:
                rows = self.n_steps + 1 if state else self.n_steps
                arr = self.channels[name] = np.empty((rows, *value.shape), dtype=value.dtype)
            arr[k] = value

    def step(self, k: int, commands: FloatArray, record: StepRecord) -> None:
        """Record step ``k``: its commands, channels and events."""
        self.commands[k] = commands
        self._put(k, record, state_only=False)
        self.events.extend(record.events)

    def final(self, record: StepRecord) -> None:
        """Record the state channels of the last sample (the commands of that call are not applied)."""
        self._put(self.n_steps, record, state_only=True)
