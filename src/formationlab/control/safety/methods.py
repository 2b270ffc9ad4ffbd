"""The table of ``[safety] method`` choices: one entry per method, the only place that lists them.

An entry names the method, the filter module that builds it, the optional ``[safety]`` fields that apply
to it only, and the extra its packages come with. The scenario reader takes the choices and the fields
from here (``SAFETY_METHODS``, ``BASELINE_FIELDS``), ``formationlab list`` the extras, and
:func:`formationlab.sim.build.safety_for` asks :meth:`SafetyMethod.build` for the filter of a run. Each
filter module has a ``build(settings)`` that makes its filter from :class:`SafetySettings` with its own
defaults, and an ``available()`` when the method needs an extra.

This module imports only the standard library (``formationlab list`` reads it without numpy).
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

if TYPE_CHECKING:  # the filter modules import this one: nothing of theirs is imported here but the seam
    from formationlab.control.safety.protocol import SafetyFilter

__all__ = [
    "METHODS",
    "SafetyField",
    "SafetyMethod",
    "SafetySettings",
    "SafetySettingsError",
    "method_fields",
    "safety_method",
]


class SafetySettingsError(ValueError):
    """A ``[safety] method`` that the run's other settings rule out (a one-line message naming the field).

    :func:`formationlab.sim.build.safety_for` reports it as a scenario error, message unchanged.
    """


@dataclass(frozen=True)
class SafetyField:
    """An optional ``[safety]`` field of one or more methods: a number with a lower bound.

    Attributes
    ----------
    name : str
        The key in ``[safety]``.
    what : str
        What it is, with its unit (the scenario reader's error messages quote it).
    low : float
        Its lower bound.
    inclusive : bool
        Whether ``low`` itself is allowed (``>=``) or not (``>``).
    default : str
        What the filter module uses when the field is absent (for the documentation).
    """

    name: str
    what: str
    low: float = 0.0
    inclusive: bool = False
    default: str = ""


@dataclass(frozen=True)
class SafetySettings:
    """What a filter module's ``build`` reads: the run's step and bounds and the scenario's ``[safety]``.

    Attributes
    ----------
    method : str
        The ``[safety] method`` being built (error messages name it).
    controller : {"leader-follower", "swarm"}
    dt : float
        Control step [s].
    v_max, omega_max : float
        The command bounds [m/s, rad/s]; ``inf`` where the scenario leaves them unbounded.
    v_rev : float
        The largest reverse speed [m/s] a filter may command (a leader-follower scenario's ``v_rev``
        within its ``[bounds]``).
    vehicle_length : float
        ``L_v`` [m].
    turn_rate : bool
        Whether the vehicles steer by turn rate (False: car-like steering of a swarm).
    options : mapping of str to float
        The optional fields of the method (:attr:`SafetyMethod.fields`) that the scenario gives.
    freeze : SafetyParams or None
        A leader-follower scenario's freeze radius and cone (``SafetyParams`` of ``freeze.py``); None for
        a swarm (its ``[swarm]`` holds them).
    release_speed : float
        A leader-follower freeze's reverse speed of a release [m/s] (the scenario's ``v_rev`` as given).
    """

    method: str
    controller: Literal["leader-follower", "swarm"]
    dt: float
    v_max: float
    omega_max: float
    v_rev: float
    vehicle_length: float
    turn_rate: bool = True
    options: Mapping[str, float] = field(default_factory=dict)
    freeze: Any = None  # SafetyParams, typed loosely so that this table imports no filter module
    release_speed: float = 0.0


@dataclass(frozen=True)
class SafetyMethod:
    """One ``[safety] method``: its name, the module that builds it, its own fields and its extra.

    Attributes
    ----------
    name : str
        The value of ``[safety] method``.
    module : str
        The filter module; its ``build(settings: SafetySettings)`` returns the filter (None: the swarm
        controller builds its own, the chapter's freeze).
    summary : str
        One line on what it does.
    fields : tuple of SafetyField
        The optional ``[safety]`` fields that apply to this method only.
    extra : str or None
        The optional extra (``pip install 'formationlab[EXTRA]'``) its packages come with.
    packages : tuple of str
        The modules of that extra it imports (the module's ``available()`` checks them).
    """

    name: str
    module: str
    summary: str
    fields: tuple[SafetyField, ...] = ()
    extra: str | None = None
    packages: tuple[str, ...] = ()

    def available(self) -> bool:
        """Whether the method's optional packages can be imported (always, without an extra)."""
        if self.extra is None:
            return True
        return bool(importlib.import_module(self.module).available())

    def build(self, settings: SafetySettings) -> SafetyFilter | None:
        """The method's filter for these settings; :class:`SafetySettingsError` when they rule it out."""
        built: Any = importlib.import_module(self.module).build(settings)
        return built  # type: ignore[no-any-return]


_PROJECTION = SafetyField(
    "projection", "distance [m] of the controlled point ahead of the pose", default="vehicle_length / 3"
)
_MARGIN = SafetyField(
    "margin", "extra clearance [m] between two robots' circles", inclusive=True, default="vehicle_length / 10"
)

#: Every ``[safety] method``, in the order the scenario reader lists them.
METHODS: tuple[SafetyMethod, ...] = (
    SafetyMethod(
        "none", "formationlab.control.safety.protocol", "the commands pass unchanged (the chapter's law)"
    ),
    SafetyMethod(
        "freeze",
        "formationlab.control.safety.freeze",
        "the chapter's freeze and dead-lock release (4.11)-(4.16)",
    ),
    SafetyMethod(
        "orca",
        "formationlab.control.safety.orca",
        "reciprocal velocity obstacles on points ahead (RVO2), a baseline",
        (_PROJECTION, _MARGIN, SafetyField("time_horizon", "ORCA's look-ahead time [s]", default="4")),
        extra="safety",
        packages=("pyrvo",),
    ),
    SafetyMethod(
        "cbf",
        "formationlab.control.safety.cbf",
        "pairwise barrier certificates, one quadratic programme per step, a baseline",
        (
            _PROJECTION,
            _MARGIN,
            SafetyField("gamma", "barrier gain [1/s], with gamma * dt <= 1", default="min(1, 1 / dt)"),
        ),
        extra="safety",
        packages=("qpsolvers", "clarabel"),
    ),
)


def safety_method(name: str) -> SafetyMethod:
    """The entry of ``[safety] method = name``; KeyError for a name that is not in :data:`METHODS`."""
    for entry in METHODS:
        if entry.name == name:
            return entry
    raise KeyError(f"safety method {name!r}: allowed {', '.join(m.name for m in METHODS)}")


def method_fields() -> dict[str, tuple[SafetyField, tuple[str, ...]]]:
    """Every method's own field, in table order: ``name -> (field, the methods it applies to)``."""
    out: dict[str, tuple[SafetyField, tuple[str, ...]]] = {}
    for entry in METHODS:
        for f in entry.fields:
            first, names = out.get(f.name, (f, ()))
            out[f.name] = (first, (*names, entry.name))
    return out
