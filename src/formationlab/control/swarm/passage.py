"""The swarm formation's world-triggered change (docs/theory.md §13): a narrow pattern through a passage.

The moving formation (:class:`~formationlab.control.swarm.controller.MovingFormation`) already knows
pattern changes at given times. The trigger decides those times while the run goes: when the strip the
first pattern sweeps along +x meets an obstacle or the site's edge within ``lookahead`` metres of its
front, the pattern changes now to the narrow one; when the strip from the rearmost vehicle to the
look-ahead is clear again, the first pattern comes back, with its shape at the change. Each new pattern
is placed with its front slot where the front of the one before was, on the same centre line, so that
the slots ahead of the group never jump back. The controller assigns the slots again at each change
(docs/theory.md §8.2), as it does at a scheduled one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from formationlab._typing import FloatArray
from formationlab.control.protocol import Event
from formationlab.control.trigger import PathTrigger, TriggerSettings, lateral_span

__all__ = ["Passage", "PatternTrigger"]


@dataclass(frozen=True)
class PatternTrigger:
    """When (``settings``) and to which pattern (``narrow``: slot offsets (m, 2), named ``name``).

    ``first_name`` names the first pattern in the events of the changes back.
    """

    settings: TriggerSettings
    narrow: FloatArray
    name: str
    first_name: str = "first"


class Passage:
    """The trigger's state over one run: which pattern is held, and the first one's shape."""

    def __init__(self, trigger: PatternTrigger) -> None:
        self.trigger = trigger
        self.switch = PathTrigger(trigger.settings, (0.0, 0.0))
        self.shape = np.zeros((0, 2))

    def reset(self) -> None:
        """Start a run with the first pattern."""
        self.switch.reset()

    def update(
        self, t: float, slots: FloatArray, poses: FloatArray, footprints: FloatArray
    ) -> tuple[FloatArray | None, Event | None]:
        """The new pattern's offsets from the old one's centre and the change's event (None: no change).

        ``slots`` are the formation's slots at ``t`` (m, 2), ``poses`` the vehicles' (m, 3).
        """
        centre = slots.mean(axis=0)
        if not self.switch.narrow:  # the first pattern's shape now, around its centre
            self.shape = slots - centre
            self.switch.span = lateral_span(self.shape[:, 1], np.full(len(slots), footprints[:, 1].max()))
        narrow = np.asarray(self.trigger.narrow, dtype=float)
        narrow = narrow - narrow.mean(axis=0)
        held = narrow if self.switch.narrow else self.shape
        x0 = float(centre[0] + held[:, 0].max() + 0.5 * footprints[:, 0].max())  # the front of the slots
        ahead = np.array([[x0, centre[1], 0.0], [x0 + self.trigger.settings.lookahead, centre[1], 0.0]])
        rear = x0 - float((poses[:, 0] - 0.5 * footprints[:, 0]).min())
        if not self.switch.update(ahead, rear):
            return None, None
        new = narrow if self.switch.narrow else self.shape
        shift = np.array([float(held[:, 0].max() - new[:, 0].max()), 0.0])
        name = self.trigger.name if self.switch.narrow else self.trigger.first_name
        why = "narrow" if self.switch.narrow else "clear"
        return new + shift, Event(t, "formation_change", (), {"to": name, "path": why})  # the front stays
