"""``check_safety_filter``: whether an object keeps the SafetyFilter contract, like Gymnasium's ``check_env``.

The contract (:mod:`formationlab.control.safety.protocol`): ``reset(n_robots)`` starts a run and forgets
the last one; ``filter(t, poses, nominal, context)`` returns a :class:`SafetyOutcome` with one command
row ``(v, omega)`` and one ``frozen`` / ``released`` flag per robot, depends on nothing but its inputs
and its own state since ``reset``, leaves its arguments alone, and passes the commands unchanged where
no robot is near another. :func:`check_safety_filter` drives a filter through three small scenes that
test each of these and raises :class:`SafetyCheckError`, one line naming the filter and the broken rule,
at the first failure. The library's own methods pass it (tests/control/safety/test_check.py).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NoReturn

import numpy as np

from formationlab._typing import FloatArray
from formationlab.control.protocol import Event
from formationlab.control.safety.protocol import Blocking, SafetyContext, SafetyFilter, SafetyOutcome
from formationlab.core.models import unicycle_step

__all__ = ["SafetyCheckError", "check_safety_filter"]


class SafetyCheckError(AssertionError):
    """A safety filter broke its contract: a one-line message naming the filter, the scene and the rule."""


def check_safety_filter(
    f: Any,
    *,
    n_robots: int = 4,
    steps: int = 20,
    dt: float = 0.1,
    footprint: tuple[float, float] = (0.5, 0.3),
    spacing: float = 1000.0,
    seed: int = 0,
) -> None:
    """Check that ``f`` keeps the SafetyFilter contract; :class:`SafetyCheckError` at the first breach.

    Three scenes, each after ``f.reset(n)``:

    * **crowd**: ``n_robots`` robots on a circle (radius twice the footprint's larger side) drive
      towards its centre, where they would meet at the last of ``steps`` steps of ``dt`` unfiltered
      (the poses follow the filter's commands). Every outcome has the shapes and types of
      the contract, finite commands, and ``f`` leaves ``poses`` and ``nominal`` as they were. After
      ``reset`` the same inputs again must give the same outcomes, bit for bit (no hidden randomness, and
      ``reset`` forgets the run).
    * **lone robot**: one robot, turning, for ``steps`` steps: its command comes back unchanged, nobody
      frozen or released.
    * **far apart**: ``n_robots`` robots in a row centred on the origin, ``spacing`` metres from each
      other, with other commands each: unchanged too. A filter with a world of its own (a guard's
      obstacles and site border) must have none of it near that row: choose ``spacing`` to fit.

    Parameters
    ----------
    f : SafetyFilter
        The filter (anything with ``reset(n_robots)`` and ``filter(t, poses, nominal, context)``).
    n_robots : int
        Robots of the crowd and far-apart scenes (>= 2).
    steps : int
        Steps of each scene (>= 2).
    dt : float
        Control step [s]; step ``k`` is at ``t = k dt``.
    footprint : (float, float)
        Every robot's length and width [m] (the context's footprints).
    spacing : float
        Distance [m] between neighbours in the far-apart scene.
    seed : int
        Seed of the scenes' nominal commands.

    Raises
    ------
    SafetyCheckError
        ``"NAME, SCENE, step K: ..."``: what the filter returned, and what the contract asks for.
    ValueError
        When the scene parameters themselves are out of range.
    """
    if not (n_robots >= 2 and steps >= 2 and dt > 0 and spacing > 0 and min(footprint) >= 0):
        raise ValueError("check_safety_filter needs n_robots >= 2, steps >= 2, dt > 0, spacing > 0")
    name = type(f).__name__
    if not isinstance(f, SafetyFilter):
        raise SafetyCheckError(
            f"{name}: not a SafetyFilter: it needs reset(n_robots) and filter(t, poses, nominal, context)"
        )
    rng = np.random.default_rng(seed)
    crowd = _crowd(f, name, n_robots, steps, dt, footprint, rng)
    _replay(f, name, crowd, footprint)
    lone = np.zeros((1, 3))
    _unchanged(f, name, "lone robot", lone, np.array([[0.3, 0.2]]), steps, dt, footprint)
    far = np.zeros((n_robots, 3))
    far[:, 0] = spacing * (np.arange(n_robots) - 0.5 * (n_robots - 1))  # centred on the origin
    far[:, 2] = rng.uniform(-np.pi, np.pi, n_robots)
    nominal = np.column_stack([rng.uniform(0.1, 0.5, n_robots), rng.uniform(-0.3, 0.3, n_robots)])
    _unchanged(f, name, "far apart", far, nominal, steps, dt, footprint)


Step = tuple[float, FloatArray, FloatArray, SafetyOutcome]


def _context(n: int, footprint: tuple[float, float]) -> SafetyContext:
    return SafetyContext(np.tile(np.asarray(footprint, dtype=float), (n, 1)), np.ones(n))


def _call(
    f: Any, where: str, t: float, poses: FloatArray, nominal: FloatArray, context: SafetyContext
) -> SafetyOutcome:
    """One ``filter`` call, its outcome checked against the contract."""
    p, nom = poses.copy(), nominal.copy()
    out = f.filter(t, p, nom, context)
    fail = _failer(where)
    if not (np.array_equal(p, poses) and np.array_equal(nom, nominal)):
        fail("filter changed its poses or nominal argument in place; copy before writing")
    if not isinstance(out, SafetyOutcome):
        fail(f"filter returned {type(out).__name__}, expected a SafetyOutcome")
    n = poses.shape[0]
    cmd = np.asarray(out.commands)
    if cmd.shape != (n, 2):
        fail(f"commands have shape {cmd.shape}, expected ({n}, 2): one row (v, omega) per robot")
    if not (np.issubdtype(cmd.dtype, np.floating) and np.isfinite(cmd).all()):
        bad = int(np.size(cmd) - np.isfinite(cmd).sum()) if np.issubdtype(cmd.dtype, np.number) else "?"
        fail(f"commands must be finite floats, got dtype {cmd.dtype} with {bad} non-finite")
    for label, flags in (("frozen", out.frozen), ("released", out.released), ("changed", out.changed)):
        if label == "changed" and flags is None:
            continue
        arr = np.asarray(flags)
        if arr.shape != (n,) or arr.dtype != np.bool_:
            fail(f"{label} has shape {arr.shape} and dtype {arr.dtype}, expected ({n},) bool")
    if not isinstance(out.events, tuple) or not all(isinstance(e, Event) for e in out.events):
        fail("events must be a tuple of formationlab Event")
    if out.block is not None and not (isinstance(out.block, Blocking) and out.block.n == n):
        fail(f"block must be None or a Blocking of {n} robots")
    return out


def _failer(where: str) -> Callable[[str], NoReturn]:
    def fail(what: str) -> NoReturn:
        raise SafetyCheckError(f"{where}: {what}")

    return fail


def _crowd(
    f: Any, name: str, n: int, steps: int, dt: float, footprint: tuple[float, float], rng: np.random.Generator
) -> list[Step]:
    """The crowd scene: robots on a circle heading for its centre; the steps as they went."""
    radius = 2.0 * max(footprint[0], footprint[1], 0.1)
    speed = radius / (steps * dt)  # unfiltered, the robots meet at the centre at the last step
    ang = 2.0 * np.pi * np.arange(n) / n
    poses = np.column_stack([radius * np.cos(ang), radius * np.sin(ang), ang + np.pi])
    context = _context(n, footprint)
    f.reset(n)
    out: list[Step] = []
    for k in range(steps):
        nominal = np.column_stack([np.full(n, speed), rng.uniform(-0.1, 0.1, n)])
        t = k * dt
        got = _call(f, f"{name}, crowd, step {k}", t, poses, nominal, context)
        out.append((t, poses, nominal, got))
        poses = unicycle_step(poses, np.asarray(got.commands, dtype=float), dt)
    return out


def _replay(f: Any, name: str, steps: list[Step], footprint: tuple[float, float]) -> None:
    """The crowd's inputs again after ``reset``: the same outcomes, bit for bit."""
    n = steps[0][1].shape[0]
    context = _context(n, footprint)
    f.reset(n)
    for k, (t, poses, nominal, first) in enumerate(steps):
        where = f"{name}, crowd after reset, step {k}"
        again = _call(f, where, t, poses, nominal, context)
        part = _differs(first, again)
        if part:
            raise SafetyCheckError(
                f"{where}: the same inputs gave other {part}: a filter must be deterministic, and "
                "reset(n_robots) must forget the run before"
            )


def _differs(a: SafetyOutcome, b: SafetyOutcome) -> str:
    """The first part in which two outcomes differ ("" when none does)."""
    for label in ("commands", "frozen", "released", "changed"):
        x, y = getattr(a, label), getattr(b, label)
        if (x is None) != (y is None) or (x is not None and not np.array_equal(x, y)):
            return label
    return "" if repr(a.events) == repr(b.events) else "events"


def _unchanged(
    f: Any,
    name: str,
    scene: str,
    poses: FloatArray,
    nominal: FloatArray,
    steps: int,
    dt: float,
    footprint: tuple[float, float],
) -> None:
    """A scene with nothing near: every command comes back as it went in, nobody frozen or released."""
    n = poses.shape[0]
    context = _context(n, footprint)
    f.reset(n)
    for k in range(steps):
        where = f"{name}, {scene}, step {k}"
        out = _call(f, where, k * dt, poses, nominal, context)
        cmd = np.asarray(out.commands)
        if not np.array_equal(cmd, nominal):
            r = int(np.flatnonzero((cmd != nominal).any(axis=1))[0])
            raise SafetyCheckError(
                f"{where}: robot {r}'s command {tuple(nominal[r].tolist())} came back as "
                f"{tuple(cmd[r].tolist())}; with no robot near, a filter passes commands unchanged"
            )
        flagged = [label for label in ("frozen", "released", "changed") if np.any(getattr(out, label))]
        if flagged:
            raise SafetyCheckError(f"{where}: a robot is marked {flagged[0]} with no robot near")
        poses = unicycle_step(poses, nominal, dt)
