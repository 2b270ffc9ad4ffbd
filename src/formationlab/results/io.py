"""Reading and writing run folders: ``result.npz``, ``summary.json`` and ``events.json``, each atomically.

``result.npz`` holds the common arrays (``t``, ``poses``, ``commands``, ``footprints``), every channel of
the run under its name (``lam`` is saved as ``lambda``), and a JSON string ``meta`` with the scenario, the
seed, the step, the controller and its settings.
"""

from __future__ import annotations

import json
import os
import tempfile
import zipfile
from collections.abc import Callable, Mapping
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from formationlab.results.trajectory import Trajectory

__all__ = [
    "EVENTS_FILE",
    "PLOT_FILES",
    "RESULT_FILE",
    "SUMMARY_FILE",
    "atomic_write",
    "load_result",
    "read_summary",
    "save_result",
    "write_json",
    "write_npz",
]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


RESULT_FILE = "result.npz"
SUMMARY_FILE = "summary.json"
EVENTS_FILE = "events.json"
PLOT_FILES = ("trajectories.png", "errors.png", "lambda.png", "distance.png")
#: Names in result.npz where they differ from the channel's.
_FILE_NAMES = {"lam": "lambda"}
_CHANNEL_NAMES = {v: k for k, v in _FILE_NAMES.items()}
_COMMON = ("t", "poses", "commands", "footprints")
#: What each controller's result.npz must hold besides the common arrays.
_REQUIRED: dict[str, tuple[str, ...]] = {
    "leader-follower": ("errors", "margin", "saturated", "parent", "offsets", "slots", "segments", "lam"),
    "swarm": ("slots", "frozen", "released", "assignment", "slot_speeds"),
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


def save_result(result: Trajectory, summary: Mapping[str, Any], out_dir: FsPath) -> list[FsPath]:
    """Write ``result.npz``, ``summary.json`` and ``events.json`` into ``out_dir``; return the paths."""
    out = FsPath(out_dir)
    arrays: dict[str, Any] = {name: getattr(result, name) for name in _COMMON}
    arrays.update({_FILE_NAMES.get(k, k): v for k, v in result.channels.items()})
    meta = {"scenario": result.scenario, "seed": result.seed, "dt": result.dt, **result.meta}
    write_npz(out / RESULT_FILE, meta, arrays)
    write_json(out / SUMMARY_FILE, summary)
    write_json(out / EVENTS_FILE, result.events)
    return [out / RESULT_FILE, out / SUMMARY_FILE, out / EVENTS_FILE]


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


def load_result(run_dir: FsPath | str) -> Trajectory:
    """Load the run of a folder written by ``formationlab run`` (any controller).

    Raises
    ------
    FileNotFoundError
        If ``run_dir/result.npz`` does not exist.
    ValueError
        If the file is not a result, or lacks a field its controller needs.
    """
    path = FsPath(run_dir) / RESULT_FILE
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file (expected a run folder written by 'formationlab run')")
    what = "not a result written by 'formationlab run'"
    try:
        with open(path, "rb") as fh, np.load(fh, allow_pickle=False) as data:
            if "meta" not in data.files:
                raise ValueError(f"{path}: missing field(s) meta")
            meta = json.loads(str(data["meta"]))
            if not isinstance(meta, dict) or not {"scenario", "dt"} <= meta.keys():
                raise ValueError(f"{path}: 'meta' lacks scenario or dt")
            kind = str(meta.setdefault("controller", "leader-follower"))
            if kind not in _REQUIRED:
                raise ValueError(f"{path}: meta: controller = {kind!r}: allowed {', '.join(_REQUIRED)}")
            needed = [*(n for n in _COMMON if n != "footprints"), *_REQUIRED[kind]]
            missing = [_FILE_NAMES.get(n, n) for n in needed if _FILE_NAMES.get(n, n) not in data.files]
            if missing:
                raise ValueError(f"{path}: missing field(s) {', '.join(missing)}")
            arrays = {_CHANNEL_NAMES.get(n, n): np.array(data[n]) for n in data.files if n != "meta"}
        t, poses = arrays.pop("t"), arrays.pop("poses")
        commands = arrays.pop("commands")
        if t.ndim != 1 or poses.ndim != 3 or poses.shape[:1] != t.shape or commands.shape[0] != t.size - 1:
            raise ValueError(f"{path}: inconsistent array shapes")
        footprints = arrays.pop("footprints", None)
        if footprints is None:  # a run written before footprints were recorded
            vehicle = meta.get("vehicle", [0.0, 0.0])
            footprints = np.tile(np.asarray(vehicle, dtype=float), (poses.shape[1], 1))
    except (OSError, zipfile.BadZipFile, json.JSONDecodeError, KeyError, TypeError) as exc:
        raise ValueError(f"{path}: {what} ({type(exc).__name__}: {exc})") from None
    except ValueError as exc:
        if str(exc).startswith(str(path)):
            raise
        raise ValueError(f"{path}: {what} ({exc})") from None
    events_path = FsPath(run_dir) / EVENTS_FILE
    events: list[dict[str, Any]] = []
    if events_path.is_file():
        try:
            loaded = json.loads(events_path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ValueError(f"{events_path}: {what} ({type(exc).__name__}: {exc})") from None
        if not isinstance(loaded, list):
            raise ValueError(f"{events_path}: {what} (expected a JSON list of events)")
        events = loaded
    seed = meta.pop("seed", None)
    return Trajectory(
        scenario=str(meta.pop("scenario")),
        seed=None if seed is None else int(seed),
        dt=float(meta.pop("dt")),
        t=t.astype(float),
        poses=poses.astype(float),
        commands=commands.astype(float),
        footprints=np.asarray(footprints, dtype=float),
        channels=arrays,
        events=events,
        meta=meta,
    )


def read_summary(run_dir: FsPath | str) -> dict[str, Any]:
    """The ``summary.json`` of a run folder; ValueError (naming the file) when it is missing or not one."""
    path = FsPath(run_dir) / SUMMARY_FILE
    if not path.is_file():
        raise ValueError(f"{path}: no such file (expected a run folder written by 'formationlab run')")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not valid JSON: {exc}") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a JSON object")
    return data
