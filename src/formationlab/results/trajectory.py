"""The one result container: a recorded run with common channels and per-controller channels."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from formationlab._typing import FloatArray

__all__ = ["CHANNELS", "Trajectory", "TrajectoryError", "check_arrays"]


class TrajectoryError(ValueError):
    """An array of a run has the wrong shape, type or value; the message starts with its name."""


#: What each channel may hold, by controller: its shape (``"T"`` samples, ``"S"`` steps = T - 1, ``"N"``
#: robots, ``"*"`` any length), its kind (``"bool"``, ``"int"`` or ``"float"``) and whether NaN may
#: appear (floats; infinities never). A channel not listed (a later addition) need only be numeric.
CHANNELS: dict[str, dict[str, tuple[tuple[str | int, ...], str, bool]]] = {
    "common": {
        "saturated": (("S", "N", 2), "bool", False),
        "frozen": (("S", "N"), "bool", False),
        "released": (("S", "N"), "bool", False),
        "guarded": (("S", "N"), "bool", False),
        # a live run's timing (formationlab drive)
        "cycle_lateness": (("S",), "float", True),
        "cycle_period": (("S",), "float", True),
        "cycle_compute": (("S",), "float", True),
        "cycle_skipped": (("S",), "bool", False),
        "pose_age": (("S", "N"), "float", True),
    },
    "leader-follower": {
        "errors": (("T", "N", 3), "float", True),
        "margin": (("T", "N"), "float", True),
        "lam": (("S", "N", 2), "float", True),
        "tune_fallback": (("S", "N"), "bool", False),
        "tune_fitness": (("S", "N"), "float", True),
        "parent": (("N",), "int", False),
        "offsets": (("N", 4), "float", True),
        "slots": (("N", 2), "float", False),
        # the slots of the tree held at each sample, when the world triggers a tree change
        "tree_slots": (("T", "N", 2), "float", False),
        "segments": (("*", 3), "float", False),
    },
    "swarm": {
        "slots": (("T", "N", 2), "float", True),
        "assignment": (("N",), "int", False),
        "slot_speeds": (("N",), "float", False),
    },
}
_KINDS = {"bool": "b", "int": "iu", "float": "fiu"}
_KIND_TEXT = {"bool": "booleans", "int": "integers", "float": "numbers"}


_DIM_TEXT = {"T": "samples (len(t))", "S": "steps (T - 1)", "N": "robots"}


def _shape_text(shape: tuple[int | str, ...]) -> str:
    return f"({', '.join(map(str, shape))}{',' if len(shape) == 1 else ''})"


def _check(
    name: str,
    a: np.ndarray[Any, Any],
    want: tuple[str | int, ...],
    kind: str,
    nan_ok: bool,
    dims: Mapping[str, int],
) -> None:
    """TrajectoryError unless ``a`` has the shape ``want`` (symbols from ``dims``), the kind and values."""
    sizes = [dims.get(d, -1) if isinstance(d, str) else d for d in want]
    if a.ndim != len(want) or any(s >= 0 and s != n for s, n in zip(sizes, a.shape, strict=False)):
        concrete = tuple("*" if s < 0 else s for s in sizes)
        legend = ", ".join(
            f"{d} = {dims[d]} {_DIM_TEXT[d]}" for d in want if isinstance(d, str) and d in dims
        )
        symbolic = "" if concrete == want else f" = {_shape_text(want)}"
        raise TrajectoryError(
            f"{name}: shape {_shape_text(a.shape)}: expected {_shape_text(concrete)}{symbolic}"
            + (f" with {legend}" if legend else "")
        )
    if a.dtype.kind not in _KINDS[kind]:
        raise TrajectoryError(f"{name}: dtype {a.dtype}: expected {_KIND_TEXT[kind]}")
    if a.dtype.kind == "f":
        bad = np.isinf(a) if nan_ok else ~np.isfinite(a)
        if bad.any():
            at = tuple(int(i) for i in np.argwhere(bad)[0])
            allowed = "finite numbers or NaN" if nan_ok else "finite numbers (no NaN or infinity)"
            raise TrajectoryError(f"{name}{list(at)} = {float(a[at])!r}: expected {allowed}")


def check_arrays(
    controller: str,
    t: np.ndarray[Any, Any],
    poses: np.ndarray[Any, Any],
    commands: np.ndarray[Any, Any],
    footprints: np.ndarray[Any, Any] | None,
    channels: Mapping[str, np.ndarray[Any, Any]],
) -> None:
    """TrajectoryError (the array, its shape or value, what is allowed) unless the arrays fit together.

    They must be what :class:`Trajectory` describes for a ``controller`` run and :data:`CHANNELS` lists:
    ``t`` must be finite and strictly increasing, poses, commands and footprints finite (footprints >= 0),
    ``parent`` a tree of earlier robots (robot 0 the leader, ``-1``), ``assignment`` >= 0.
    """
    if t.ndim != 1 or t.shape[0] < 1:
        raise TrajectoryError(f"t: shape {_shape_text(t.shape)}: expected (T,), one time per sample, T >= 1")
    n_t = int(t.shape[0])
    _check("t", t, ("T",), "float", False, {"T": n_t})
    steps = np.diff(t)
    if (steps <= 0).any():
        k = int(np.argmax(steps <= 0))
        raise TrajectoryError(
            f"t[{k + 1}] = {float(t[k + 1])!r} after t[{k}] = {float(t[k])!r}: expected increasing times"
        )
    n = int(poses.shape[1]) if poses.ndim == 3 and poses.shape[1] > 0 else -1
    _check("poses", poses, ("T", "N", 3), "float", False, {"T": n_t})
    if n < 1:
        raise TrajectoryError(f"poses: shape {_shape_text(poses.shape)}: expected at least one robot")
    dims = {"T": n_t, "S": n_t - 1, "N": n}
    _check("commands", commands, ("S", "N", 2), "float", False, dims)
    if footprints is not None:
        _check("footprints", footprints, ("N", 2), "float", False, dims)
        if (footprints < 0).any():
            at = tuple(int(i) for i in np.argwhere(footprints < 0)[0])
            raise TrajectoryError(f"footprints{list(at)} = {float(footprints[at])!r}: expected lengths >= 0")
    rules = {**CHANNELS["common"], **CHANNELS.get(controller, {})}
    for name, a in channels.items():
        if name in rules:
            _check(name, a, *rules[name], dims)
        elif a.dtype.kind not in "biuf":
            raise TrajectoryError(f"{name}: dtype {a.dtype}: expected numbers or booleans")
    if controller == "leader-follower" and "parent" in channels:
        parent = channels["parent"]
        for j, p in enumerate(parent.tolist()):
            if (j == 0 and p != -1) or (j > 0 and not 0 <= p < j):
                allowed = "-1 (robot 0 is the leader)" if j == 0 else f"an earlier robot, 0..{j - 1}"
                raise TrajectoryError(f"parent[{j}] = {p}: expected {allowed}")
    if "assignment" in channels and (channels["assignment"] < 0).any():
        j = int(np.argmax(channels["assignment"] < 0))
        raise TrajectoryError(
            f"assignment[{j}] = {int(channels['assignment'][j])}: expected a slot index >= 0"
        )


@dataclass(frozen=True)
class Trajectory:
    """Everything one run recorded; ``T`` samples, ``N`` robots.

    Common to every run: ``t`` (T,), ``poses`` (T, N, 3), ``commands`` (T - 1, N, 2) (the ``(v, omega)``
    applied over ``[t_k, t_k+1)``; for ``integrator = "rk4"`` sampled at ``t_k``), ``footprints`` (N, 2)
    (vehicle length and width), and ``events``. The controller's own channels are in ``channels``, by
    name (``result["errors"]``):

    * leader-follower: ``errors`` (T, N, 3) ``e_x, e_y, e_theta`` (2.6), ``margin`` (T, N) of (2.18),
      ``saturated`` (T - 1, N, 2), ``lam`` (T - 1, N, 2), ``tune_fallback`` and ``tune_fitness``
      (T - 1, N), and the static ``parent`` (N,), ``offsets`` (N, 4), ``slots`` (N, 2) (in the leader's
      frame) and ``segments`` (S, 3) (the leader path);
    * swarm: ``slots`` (T, N, 2) (each vehicle's virtual vehicle), ``frozen``, ``released`` (T - 1, N),
      ``saturated``, and the static ``assignment`` (N,) and ``slot_speeds`` (N,).

    ``meta`` holds what is not an array: ``controller`` (``"leader-follower"`` or ``"swarm"``) and the
    settings the summary needs (``tolerance``; ``radius``, ``v_max``, ``site``, ``omega_max``), plus
    run information such as the tuning mode.
    """

    scenario: str
    seed: int | None
    dt: float
    t: FloatArray
    poses: FloatArray
    commands: FloatArray
    footprints: FloatArray
    channels: Mapping[str, np.ndarray[Any, Any]] = field(default_factory=dict)
    events: list[dict[str, Any]] = field(default_factory=list)
    meta: dict[str, Any] = field(default_factory=dict, compare=False)
    #: Metrics derived from the arrays, computed once and shared (the summary's and the claims').
    memo: dict[str, Any] = field(default_factory=dict, init=False, repr=False, compare=False)

    def __getitem__(self, name: str) -> np.ndarray[Any, Any]:
        """A channel by name; KeyError names the channels this run has."""
        try:
            return self.channels[name]
        except KeyError:
            raise KeyError(
                f"no channel {name!r} in this run; it has {', '.join(sorted(self.channels))}"
            ) from None

    def __contains__(self, name: object) -> bool:
        return name in self.channels

    @property
    def controller(self) -> str:
        """``"leader-follower"`` or ``"swarm"``."""
        return str(self.meta.get("controller", "leader-follower"))

    @property
    def n_robots(self) -> int:
        """Number of robots (the leader included)."""
        return int(self.poses.shape[1])

    @property
    def position_error(self) -> FloatArray:
        """Norm of ``(e_x, e_y)``, shape (T, N); NaN for the leader (leader-follower runs)."""
        e = self["errors"]
        out: FloatArray = np.hypot(e[..., 0], e[..., 1])
        return out

    def world_slots(self) -> FloatArray:
        """Every robot's slot in the world frame, shape (T, N, 2).

        Swarm runs record them; for leader-follower runs they follow from the leader's actual pose and the
        slots in its frame (docs/theory.md §4.1): those of the tree held at each sample when the world
        changed the tree (``tree_slots``, docs/theory.md §13), else the formation's.
        """
        slots = self["slots"]
        if slots.ndim == 3:
            return np.asarray(slots, dtype=float)
        if "tree_slots" in self:
            slots = self["tree_slots"]
        lead = self.poses[:, 0]
        c, s = np.cos(lead[:, 2])[:, None], np.sin(lead[:, 2])[:, None]
        x = lead[:, 0, None] + slots[..., 0] * c - slots[..., 1] * s
        y = lead[:, 1, None] + slots[..., 0] * s + slots[..., 1] * c
        return np.stack([x, y], axis=-1)

    def slot_error(self) -> FloatArray:
        """Distance of each robot from its slot, shape (T, N); computed once, read-only."""
        got = self.memo.get("slot_error")
        if got is None:
            d = self.poses[..., :2] - self.world_slots()
            got = self.memo["slot_error"] = np.hypot(d[..., 0], d[..., 1])
            got.flags.writeable = False
        out: FloatArray = got
        return out

    @property
    def slot_distance(self) -> FloatArray:
        """The same as :meth:`slot_error` (the swarm's name for it)."""
        return self.slot_error()
