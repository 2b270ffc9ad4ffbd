"""Simulation results: the :class:`Result` container, summary metrics, atomic save and load."""

from __future__ import annotations

import json
import math
import os
import tempfile
import zipfile
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path as FsPath
from typing import Any

import numpy as np
from numpy.typing import NDArray

from formationlab.core.geometry import min_separation

__all__ = ["Result", "atomic_write", "load_result", "save_result", "summarize"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


RESULT_FILE = "result.npz"
PLOT_FILES = ("trajectories.png", "errors.png", "lambda.png", "distance.png")
SUMMARY_FILE = "summary.json"


@dataclass(frozen=True)
class Result:
    """Everything one simulation recorded. ``T`` samples, ``N`` robots (robot 0 is the leader).

    Attributes
    ----------
    scenario : str
    seed : int or None
    dt : float
    tolerance : float
        Position-error tolerance used for the settling metrics [m].
    t : ndarray, shape (T,)
    poses : ndarray, shape (T, N, 3)
    commands : ndarray, shape (T - 1, N, 2)
        Commands applied over ``[t_k, t_k+1)`` (for ``integrator = "rk4"``: sampled at ``t_k``).
    errors : ndarray, shape (T, N, 3)
        ``e_x, e_y, e_theta`` (2.6) against each robot's parent; NaN for the leader.
    margin : ndarray, shape (T, N)
        Zero-dynamics margin ``J - |omega_i L|`` of (2.18); NaN for the leader.
    saturated : ndarray of bool, shape (T - 1, N, 2)
        Where the actuator limits changed ``v`` or ``omega``.
    parent : ndarray of int, shape (N,)
    offsets : ndarray, shape (N, 4)
        ``H, K, L, R``; NaN for the leader.
    slots : ndarray, shape (N, 2)
        Predicted slots in the physical leader's frame (spec 4.1).
    segments : ndarray, shape (S, 3)
        The leader path ``(duration, v, omega)``.
    lam : ndarray, shape (T - 1, N, 2)
        ``lambda_x, lambda_y`` used by each follower over each step (saved as ``lambda``); NaN for the
        leader.
    tune_fallback : ndarray of bool, shape (T - 1, N)
        Steps where the tuner found no feasible lambda and fell back (spec 7.2 step 8).
    tune_fitness : ndarray, shape (T - 1, N)
        The online tuner's fitness of its choice (NaN without an online tuner and for the leader).
    extra : dict
        Run information that is not an array (``tuning`` mode, offline tuning result).
    """

    scenario: str
    seed: int | None
    dt: float
    tolerance: float
    t: FloatArray
    poses: FloatArray
    commands: FloatArray
    errors: FloatArray
    margin: FloatArray
    saturated: BoolArray
    parent: IntArray
    offsets: FloatArray
    slots: FloatArray
    segments: FloatArray
    lam: FloatArray
    tune_fallback: BoolArray
    tune_fitness: FloatArray
    extra: dict[str, Any] = field(default_factory=dict, compare=False)

    @property
    def n_robots(self) -> int:
        """Number of robots, leader included."""
        return int(self.poses.shape[1])

    @property
    def position_error(self) -> FloatArray:
        """Norm of ``(e_x, e_y)``, shape (T, N); NaN for the leader."""
        return np.hypot(self.errors[..., 0], self.errors[..., 1])

    def world_slots(self) -> FloatArray:
        """Slot positions in the world frame from the leader's actual pose, shape (T, N, 2)."""
        lead = self.poses[:, 0]
        c, s = np.cos(lead[:, 2])[:, None], np.sin(lead[:, 2])[:, None]
        x = lead[:, 0, None] + self.slots[:, 0] * c - self.slots[:, 1] * s
        y = lead[:, 1, None] + self.slots[:, 0] * s + self.slots[:, 1] * c
        return np.stack([x, y], axis=-1)

    def slot_error(self) -> FloatArray:
        """Distance of each robot from its slot in the physical leader's frame, shape (T, N)."""
        d = self.poses[..., :2] - self.world_slots()
        return np.hypot(d[..., 0], d[..., 1])


_ARRAYS = (
    "t",
    "poses",
    "commands",
    "errors",
    "margin",
    "saturated",
    "parent",
    "offsets",
    "slots",
    "segments",
    "lam",
    "tune_fallback",
    "tune_fitness",
)
#: Names in result.npz where they differ from the attribute.
_FILE_NAMES = {"lam": "lambda"}


def _file_name(attr: str) -> str:
    return _FILE_NAMES.get(attr, attr)


def _settle_index(err: FloatArray, tol: float) -> int | None:
    """First index after which every follower's error stays below ``tol``; None if never."""
    bad = np.any(~(err < tol), axis=1)  # NaN counts as bad
    if bad[-1]:
        return None
    idx = np.flatnonzero(bad)
    return 0 if idx.size == 0 else int(idx[-1]) + 1


def _nanmean_rows(lam: FloatArray) -> FloatArray:
    """Mean lambda of each robot over the run, shape (N, 2); NaN rows for the leader."""
    out = np.full(lam.shape[1:], np.nan)
    has = ~np.isnan(lam).all(axis=(0, 2))
    out[has] = lam[:, has].mean(axis=0)
    return out


def _finite(x: float) -> float | None:
    return None if not math.isfinite(x) else float(x)


def summarize(result: Result, claims: list[dict[str, Any]] | None = None) -> dict[str, Any]:
    """Summary metrics of a run (the content of ``summary.json``).

    ``settle_time`` is the first time after which every follower's position error ``|(e_x, e_y)|`` stays
    below ``result.tolerance`` (None if never); the ``*_after_settle`` metrics are taken from then on.
    ``zero_dynamics_violations`` counts follower-steps (samples ``t_0 .. t_{T-2}``, each the start of a
    step) with ``margin <= 0``; ``saturated_fraction`` is the fraction of follower-steps where a limit
    changed a command.
    """
    err = result.position_error[:, 1:]
    k = _settle_index(err, result.tolerance) if err.shape[1] else None
    after = err[k:] if k is not None else np.empty((0, err.shape[1]))
    follower_sat = result.saturated[:, 1:].any(axis=-1)
    return {
        "scenario": result.scenario,
        "seed": result.seed,
        "n_robots": result.n_robots,
        "dt": result.dt,
        "t_final": float(result.t[-1]),
        "tolerance": result.tolerance,
        "settle_time": None if k is None else float(result.t[k]),
        "max_error_after_settle": None if k is None else float(after.max()),
        "rms_error_after_settle": None if k is None else float(np.sqrt(np.mean(after**2))),
        "final_max_error": _finite(float(np.nanmax(err[-1]))) if err.size else None,
        "min_separation": _finite(min_separation(result.poses)),
        # follower-steps: the margin at t_k belongs to the command applied over [t_k, t_k+1)
        "zero_dynamics_violations": int(np.sum(~(result.margin[:-1, 1:] > 0))),
        "saturated_fraction": float(follower_sat.mean()) if follower_sat.size else 0.0,
        "iae": float(np.abs(result.errors[:-1, 1:]).sum() * result.dt),
        "tuning": result.extra.get("tuning", "fixed"),
        "tuning_fallbacks": int(result.tune_fallback[:, 1:].sum()),
        "offline_tuning": result.extra.get("offline"),
        "lambda_mean": [None if np.isnan(row).all() else row.tolist() for row in _nanmean_rows(result.lam)],
        "parent": result.parent.tolist(),
        "offsets": [None if np.isnan(row).all() else row.tolist() for row in result.offsets],
        "slots": result.slots.tolist(),
        "claims": claims or [],
    }


def atomic_write(path: FsPath, write: Callable[[FsPath], None]) -> None:
    """Write a file atomically: ``write(tmp)`` into a temporary file beside ``path``, then rename.

    The temporary name keeps the final suffix, so writers that choose a format by suffix still work.
    """
    path = FsPath(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.stem}-", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    tmp = FsPath(tmp_name)
    os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; results should follow the umask like open() does
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def save_result(result: Result, summary: Mapping[str, Any], out_dir: FsPath) -> list[FsPath]:
    """Write ``result.npz`` and ``summary.json`` into ``out_dir`` atomically; return the paths."""
    out = FsPath(out_dir)
    arrays = {_file_name(name): getattr(result, name) for name in _ARRAYS}
    meta = {
        "scenario": result.scenario,
        "seed": result.seed,
        "dt": result.dt,
        "tolerance": result.tolerance,
        "extra": result.extra,
    }

    write_npz(out / RESULT_FILE, meta, arrays)
    write_json(out / SUMMARY_FILE, summary)
    return [out / RESULT_FILE, out / SUMMARY_FILE]


def write_npz(path: FsPath, meta: Mapping[str, Any], arrays: Mapping[str, Any]) -> None:
    """Write ``arrays``, and ``meta`` as a JSON string, to a compressed ``.npz`` atomically."""

    def write(tmp: FsPath) -> None:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, meta=np.array(json.dumps(meta)), **arrays)

    atomic_write(path, write)


def write_json(path: FsPath, data: Any) -> None:
    """Write ``data`` as indented strict JSON (no NaN), atomically."""
    text = json.dumps(data, indent=2, allow_nan=False) + "\n"  # fails before anything is written

    def write(tmp: FsPath) -> None:
        tmp.write_text(text, encoding="utf-8")

    atomic_write(path, write)


def load_result(run_dir: FsPath) -> Result:
    """Load a :class:`Result` written by :func:`save_result`.

    Raises
    ------
    FileNotFoundError
        If ``run_dir/result.npz`` does not exist.
    ValueError
        If the file lacks a field.
    """
    path = FsPath(run_dir) / RESULT_FILE
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file (expected a run folder written by 'formationlab run')")
    try:
        with open(path, "rb") as fh, np.load(fh, allow_pickle=False) as data:
            missing = [_file_name(n) for n in (*_ARRAYS, "meta") if _file_name(n) not in data.files]
            if missing:
                raise ValueError(f"{path}: missing field(s) {', '.join(missing)}")
            meta = json.loads(str(data["meta"]))
            arrays = {n: np.array(data[_file_name(n)]) for n in _ARRAYS}
        if not isinstance(meta, dict) or not {"scenario", "dt", "tolerance"} <= meta.keys():
            raise ValueError(f"{path}: 'meta' lacks scenario, dt or tolerance")
        t, poses = arrays["t"], arrays["poses"]
        if (
            t.ndim != 1
            or poses.shape[:1] != t.shape
            or poses.ndim != 3
            or arrays["commands"].shape[0] != t.size - 1
        ):
            raise ValueError(f"{path}: inconsistent array shapes")
    except (OSError, zipfile.BadZipFile, json.JSONDecodeError, KeyError, TypeError) as exc:
        raise ValueError(
            f"{path}: not a result written by 'formationlab run' ({type(exc).__name__}: {exc})"
        ) from None
    except ValueError as exc:
        if str(exc).startswith(str(path)):
            raise
        raise ValueError(f"{path}: not a result written by 'formationlab run' ({exc})") from None
    return Result(
        scenario=str(meta["scenario"]),
        seed=None if meta.get("seed") is None else int(meta["seed"]),
        dt=float(meta["dt"]),
        tolerance=float(meta["tolerance"]),
        t=arrays["t"].astype(float),
        poses=arrays["poses"].astype(float),
        commands=arrays["commands"].astype(float),
        errors=arrays["errors"].astype(float),
        margin=arrays["margin"].astype(float),
        saturated=arrays["saturated"].astype(bool),
        parent=arrays["parent"].astype(np.int64),
        offsets=arrays["offsets"].astype(float),
        slots=arrays["slots"].astype(float),
        segments=arrays["segments"].astype(float),
        lam=arrays["lam"].astype(float),
        tune_fallback=arrays["tune_fallback"].astype(bool),
        tune_fitness=arrays["tune_fitness"].astype(float),
        extra=dict(meta.get("extra") or {}),
    )
