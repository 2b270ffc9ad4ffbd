"""Reading and writing run folders: ``result.npz``, ``summary.json`` and ``events.json``, each atomically.

``result.npz`` holds the common arrays (``t``, ``poses``, ``commands``, ``footprints``), every channel of
the run under its name (``lam`` is saved as ``lambda``), and a JSON string ``meta`` with the scenario, the
seed, the step, the controller and its settings.

Reading validates everything a reader relies on (:func:`load_result`, :func:`read_summary`): a file that
is empty, truncated, edited or written by something else is a :class:`RunFileError` (a ValueError) with
one line naming the file, the field, its value or shape and what is allowed, never a traceback further on.

Every file is written to a temporary file beside it (``.NAME.tmp-PID-XXXXXXXX.SUFFIX``) and renamed into
place; the next write into the same folder removes the temporary files of writers that were killed.
"""

from __future__ import annotations

import json
import math
import os
import re
import tempfile
import time
import zipfile
import zlib
from collections.abc import Callable, Mapping
from pathlib import Path as FsPath
from typing import Any, NoReturn

import numpy as np

from formationlab.results.trajectory import Trajectory, TrajectoryError, check_arrays

__all__ = [
    "EVENTS_FILE",
    "PLOT_FILES",
    "RESULT_FILE",
    "SUMMARY_FILE",
    "RunFileError",
    "atomic_write",
    "load_result",
    "pid_alive",
    "read_summary",
    "remove_stale_temp_files",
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


#: A temporary file of :func:`atomic_write`: ``.NAME.tmp-PID-RANDOM`` and the final suffix.
_TEMP = re.compile(r"^\..+\.tmp-(\d+)-[A-Za-z0-9_]+")
#: A temporary file untouched for this long is stale even if a process of its pid runs (a reused pid).
STALE_AFTER_S = 24 * 3600.0


class RunFileError(ValueError):
    """A file of a run folder is not what ``formationlab run`` writes (one line: file, field, value)."""


def pid_alive(pid: int) -> bool:
    """Whether a process with this id runs (this process is)."""
    if pid == os.getpid():
        return True
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OverflowError:  # larger than any pid
        return False
    except PermissionError:  # another user's process
        return True
    return True


def remove_stale_temp_files(folder: FsPath) -> list[FsPath]:
    """Remove the temporary files that killed writers left in ``folder``; return them.

    A temporary file (``.NAME.tmp-PID-XXXXXXXX.SUFFIX``, see :func:`atomic_write`) is stale when no
    process ``PID`` runs, or when it has not been modified for :data:`STALE_AFTER_S` seconds. Files of a
    writer still at work, and every other file, are left alone.
    """
    removed: list[FsPath] = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    now = time.time()
    for entry in entries:
        match = _TEMP.match(entry.name)
        if match is None:
            continue
        try:
            if not entry.is_file(follow_symlinks=False):
                continue
            old = now - entry.stat(follow_symlinks=False).st_mtime > STALE_AFTER_S
            if old or not pid_alive(int(match.group(1))):
                os.unlink(entry.path)
                removed.append(FsPath(entry.path))
        except OSError:  # removed meanwhile by another writer, or not ours to remove
            continue
    return removed


def atomic_write(path: FsPath, write: Callable[[FsPath], None]) -> None:
    """Write a file atomically: ``write(tmp)`` into a temporary file beside ``path``, then rename.

    The temporary file is ``.NAME.tmp-PID-XXXXXXXX.SUFFIX`` (the final suffix kept, so writers that choose
    a format by suffix still work). Stale temporary files of killed writers in the same folder are
    removed first (:func:`remove_stale_temp_files`).
    """
    path = FsPath(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_temp_files(path.parent)
    fd, tmp_name = tempfile.mkstemp(
        prefix=f".{path.name}.tmp-{os.getpid()}-", suffix=path.suffix, dir=path.parent
    )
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


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _field(data: Mapping[str, Any], key: str) -> str:
    """The value of ``data[key]`` for a message, ``(missing)`` when absent."""
    return _short(data[key]) if key in data else "(missing)"


def _fail(path: FsPath, text: str) -> NoReturn:
    raise RunFileError(f"{path}: {text}")


def _number(value: Any, *, low: float | None = None, inf_ok: bool = False) -> bool:
    """Whether ``value`` is a JSON number (not a bool), not NaN, finite unless ``inf_ok``, >= ``low``."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return False
    try:
        x = float(value)
    except OverflowError:
        return False
    if math.isnan(x) or (math.isinf(x) and not inf_ok):
        return False
    return low is None or x >= low


def _point(value: Any) -> bool:
    return isinstance(value, list) and len(value) == 2 and all(_number(c) for c in value)


def _strict_json(path: FsPath, text: str) -> Any:
    """``json.loads`` refusing NaN and Infinity, as the writers do; RunFileError naming ``path``."""

    def constant(name: str) -> NoReturn:
        _fail(path, f"{name} in the JSON: expected strict JSON (finite numbers, no NaN or Infinity)")

    try:
        return json.loads(text, parse_constant=constant)
    except json.JSONDecodeError as exc:
        _fail(path, f"not valid JSON ({exc})")
    except RecursionError:
        _fail(path, "not valid JSON (nested too deeply)")


def _check_obstacles(path: FsPath, obstacles: Any) -> None:
    if not isinstance(obstacles, list):
        _fail(path, f"meta.obstacles = {_short(obstacles)}: expected a list of obstacles")
    for i, ob in enumerate(obstacles):
        where = f"meta.obstacles[{i}]"
        if not isinstance(ob, dict):
            _fail(path, f"{where} = {_short(ob)}: expected a table with a shape")
        shape = ob.get("shape")
        if shape == "circle":
            if not _point(ob.get("center")):
                _fail(
                    path, f"{where}.center = {_short(ob.get('center'))}: expected [x, y], two finite numbers"
                )
            if not _number(ob.get("radius")) or not ob["radius"] > 0:
                _fail(path, f"{where}.radius = {_short(ob.get('radius'))}: expected a finite number > 0")
        elif shape == "polygon":
            vertices = ob.get("vertices")
            if not isinstance(vertices, list) or len(vertices) < 3 or not all(_point(v) for v in vertices):
                _fail(
                    path,
                    f"{where}.vertices = {_short(vertices)}: expected 3 or more [x, y] pairs, finite numbers",
                )
        else:
            _fail(path, f"{where}.shape = {_short(shape)}: allowed 'circle', 'polygon'")


def _check_meta(path: FsPath, meta: Any) -> str:
    """Validate the ``meta`` of a result file (its JSON); return the controller."""
    if not isinstance(meta, dict):
        _fail(path, f"meta = {_short(meta)}: expected a JSON object with scenario, dt and controller")
    if not isinstance(meta.get("scenario"), str):
        _fail(path, f"meta.scenario = {_field(meta, 'scenario')}: expected a name (text)")
    if not _number(meta.get("dt")) or not meta["dt"] > 0:
        _fail(path, f"meta.dt = {_field(meta, 'dt')}: expected a finite number > 0")
    seed = meta.get("seed")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
        _fail(path, f"meta.seed = {_short(seed)}: expected an integer >= 0 or null")
    kind = meta.setdefault("controller", "leader-follower")
    if not isinstance(kind, str) or kind not in _REQUIRED:
        _fail(path, f"meta.controller = {_short(kind)}: allowed {', '.join(map(repr, _REQUIRED))}")
    # what the summary, the plots and the exports read: present where the controller needs it
    needed = {"leader-follower": ("tolerance",), "swarm": ("radius", "site", "v_max")}[kind]
    for key in ("tolerance", "radius", "site", "v_max", "v_rev", "omega_max"):
        if key not in meta and key not in needed:
            continue
        value: Any = meta.get(key)
        inf_ok = key == "omega_max"
        positive = key in ("radius", "site")
        if not _number(value, low=0.0, inf_ok=inf_ok) or (positive and not float(value) > 0):
            bound = "> 0" if positive else ">= 0"
            finite = "" if inf_ok else "finite "
            _fail(path, f"meta.{key} = {_field(meta, key)}: expected a {finite}number {bound}")
    for key in ("tuning", "assignment_rule", "source"):
        if key in meta and not isinstance(meta[key], str):
            _fail(path, f"meta.{key} = {_short(meta[key])}: expected text")
    if "obstacles" in meta and meta["obstacles"] is not None:
        _check_obstacles(path, meta["obstacles"])
    prov = meta.get("provenance")
    if prov is not None:
        if not isinstance(prov, dict):
            _fail(path, f"meta.provenance = {_short(prov)}: expected a JSON object")
        if prov.get("overrides") is not None and not isinstance(prov["overrides"], dict):
            _fail(path, f"meta.provenance.overrides = {_short(prov['overrides'])}: expected an object")
        tfo = prov.get("t_final_override")
        if tfo is not None and not _number(tfo):
            _fail(path, f"meta.provenance.t_final_override = {_short(tfo)}: expected a number or null")
    live = meta.get("live")
    if live is not None:
        if not isinstance(live, dict):
            _fail(path, f"meta.live = {_short(live)}: expected a JSON object")
        if "wall_start" in live and not _number(live["wall_start"]):
            _fail(path, f"meta.live.wall_start = {_short(live['wall_start'])}: expected a finite number")
    return str(kind)


def _read_npz(path: FsPath) -> tuple[dict[str, Any], dict[str, np.ndarray[Any, Any]]]:
    """The meta (its JSON, unchecked) and the arrays of a result file; RunFileError for unreadable ones."""
    with open(path, "rb") as fh:
        head = fh.read(4)
    if not head:
        _fail(path, "empty file (0 bytes): expected a NumPy .npz archive written by 'formationlab run'")
    if head != b"PK\x03\x04":
        _fail(path, f"starts with {head!r}: expected a NumPy .npz archive (a zip file)")
    try:
        with open(path, "rb") as fh, np.load(fh, allow_pickle=False) as data:
            if not isinstance(data, np.lib.npyio.NpzFile):
                _fail(path, "expected a NumPy .npz archive of named arrays")
            names = list(data.files)
            arrays = {n: np.array(data[n]) for n in names}
    # a truncated or edited archive: a broken zip, a bad CRC, a short member, a member that is not an array
    except (zipfile.BadZipFile, zlib.error, EOFError, ValueError, OSError) as exc:
        if isinstance(exc, RunFileError):
            raise
        _fail(path, f"unreadable archive ({type(exc).__name__}: {exc}): it was truncated or edited")
    if "meta" not in arrays:
        _fail(path, "meta: missing: expected the run's settings as a JSON string")
    raw = arrays.pop("meta")
    if raw.ndim != 0 or raw.dtype.kind != "U":
        _fail(path, f"meta: shape {raw.shape}, dtype {raw.dtype}: expected one JSON string")
    meta = _strict_json_meta(path, str(raw))
    return meta, arrays


def _strict_json_meta(path: FsPath, text: str) -> dict[str, Any]:
    try:
        meta = json.loads(text)
    except json.JSONDecodeError as exc:
        _fail(path, f"meta: not valid JSON ({exc})")
    except RecursionError:
        _fail(path, "meta: not valid JSON (nested too deeply)")
    if not isinstance(meta, dict):
        _fail(path, f"meta = {_short(meta)}: expected a JSON object with scenario, dt and controller")
    return meta


def _check_events(path: FsPath, events: Any, n_robots: int) -> list[dict[str, Any]]:
    if not isinstance(events, list):
        _fail(path, f"{_short(events)}: expected a JSON list of events")
    for i, e in enumerate(events):
        if not isinstance(e, dict):
            _fail(path, f"events[{i}] = {_short(e)}: expected an event {{t, type, robots}}")
        if not _number(e.get("t")):
            _fail(path, f"events[{i}].t = {_field(e, 't')}: expected a finite number [s]")
        if not isinstance(e.get("type"), str):
            _fail(path, f"events[{i}].type = {_field(e, 'type')}: expected text")
        robots = e.get("robots", [])
        if not isinstance(robots, list) or not all(
            isinstance(r, int) and not isinstance(r, bool) and 0 <= r < n_robots for r in robots
        ):
            _fail(
                path,
                f"events[{i}].robots = {_short(robots)}: expected a list of robot indices 0..{n_robots - 1}",
            )
    return events


def load_result(run_dir: FsPath | str) -> Trajectory:
    """Load the run of a folder written by ``formationlab run`` (any controller), validated.

    Every array is checked against what :class:`Trajectory` describes (shapes, types, finite values,
    increasing times), the meta against what the readers use, and ``events.json`` (when present).

    Raises
    ------
    FileNotFoundError
        If ``run_dir/result.npz`` does not exist.
    RunFileError
        A ValueError with one line naming the file, the field, its value or shape and what is allowed,
        if a file is not a result (empty, truncated, edited) or lacks a field its controller needs.
    """
    path = FsPath(run_dir) / RESULT_FILE
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file (expected a run folder written by 'formationlab run')")
    meta, arrays = _read_npz(path)
    kind = _check_meta(path, meta)
    needed = [*(n for n in _COMMON if n != "footprints"), *_REQUIRED[kind]]
    missing = [_FILE_NAMES.get(n, n) for n in needed if _FILE_NAMES.get(n, n) not in arrays]
    if missing:
        held = ", ".join(_FILE_NAMES.get(n, n) for n in needed)
        _fail(path, f"{', '.join(missing)}: missing; a {kind} result holds {held}")
    arrays = {_CHANNEL_NAMES.get(n, n): a for n, a in arrays.items()}
    t, poses, commands = arrays.pop("t"), arrays.pop("poses"), arrays.pop("commands")
    footprints = arrays.pop("footprints", None)
    try:
        check_arrays(kind, t, poses, commands, footprints, arrays)
    except TrajectoryError as exc:
        name = str(exc).partition(":")[0].partition("[")[0]
        stored = _FILE_NAMES.get(name, name)
        text = str(exc) if stored == name else str(exc).replace(name, stored, 1)
        _fail(path, text)
    if footprints is None:  # a run written before footprints were recorded
        vehicle = meta.get("vehicle", [0.0, 0.0])
        if not _point(vehicle) or min(vehicle) < 0:
            _fail(path, f"meta.vehicle = {_short(vehicle)}: expected [length, width], numbers >= 0")
        footprints = np.tile(np.asarray(vehicle, dtype=float), (poses.shape[1], 1))
    events_path = FsPath(run_dir) / EVENTS_FILE
    events: list[dict[str, Any]] = []
    if events_path.is_file():
        try:
            text = events_path.read_text(encoding="utf-8")
        except UnicodeDecodeError as exc:
            _fail(events_path, f"not UTF-8 text ({exc})")
        events = _check_events(events_path, _strict_json(events_path, text), int(poses.shape[1]))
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


_CLAIM_FIELDS = "id, text, value, threshold, compare, passed"


def _not_summary(path: FsPath, text: str) -> NoReturn:
    _fail(path, f"not a summary written by 'formationlab run': {text}")


def _check_summary(path: FsPath, data: Any) -> dict[str, Any]:
    """Validate what ``formationlab show`` reads of a summary; the summary."""
    if not isinstance(data, dict):
        _not_summary(path, f"{_short(data)}: expected a JSON object (a run's summary)")
    if "controller" in data and not isinstance(data["controller"], str):
        _not_summary(path, f"controller = {_short(data['controller'])}: expected text")
    claims = data.get("claims")
    if claims is not None and not isinstance(claims, list):
        _not_summary(path, f"claims = {_short(claims)}: expected a list of claims ({_CLAIM_FIELDS})")
    for i, c in enumerate(claims or []):
        where = f"claims[{i}]"
        if not isinstance(c, dict):
            _not_summary(path, f"{where} = {_short(c)}: expected a claim ({_CLAIM_FIELDS})")
        if not isinstance(c.get("id"), str | int) or isinstance(c.get("id"), bool):
            _not_summary(path, f"{where}.id = {_field(c, 'id')}: expected text")
        if not isinstance(c.get("text", ""), str):
            _not_summary(path, f"{where}.text = {_short(c['text'])}: expected text")
        if c.get("value") is not None and not _number(c["value"]):
            _not_summary(path, f"{where}.value = {_short(c['value'])}: expected a finite number or null")
        if not _number(c.get("threshold")):
            _not_summary(path, f"{where}.threshold = {_field(c, 'threshold')}: expected a number")
        if c.get("compare", "<") not in ("<", ">"):
            _not_summary(path, f"{where}.compare = {_short(c['compare'])}: allowed '<', '>'")
        if not isinstance(c.get("passed"), bool):
            _not_summary(path, f"{where}.passed = {_field(c, 'passed')}: expected true or false")
        c.setdefault("text", "")
    parents, slots, offsets = data.get("parent"), data.get("slots"), data.get("offsets")
    if isinstance(parents, list) and isinstance(slots, list):  # the formation table
        if not all(isinstance(p, int) and not isinstance(p, bool) for p in parents):
            _not_summary(path, f"parent = {_short(parents)}: expected a list of integers (-1 for the leader)")
        if not all(_point(s) for s in slots):
            _not_summary(path, f"slots = {_short(slots)}: expected a list of [x, y] pairs of finite numbers")
        if offsets is not None and not (
            isinstance(offsets, list)
            and all(o is None or (isinstance(o, list) and all(_number(x) for x in o)) for o in offsets)
        ):
            _not_summary(
                path, f"offsets = {_short(offsets)}: expected a list of [H, K, L, R] (null for the leader)"
            )
    live = data.get("live")
    if isinstance(live, dict):
        for key in ("period_ms", "lateness_ms", "pose_age_ms"):
            q = live.get(key)
            if isinstance(q, dict) and not all(_number(q.get(p, 0)) for p in ("p50", "p99", "max")):
                _not_summary(
                    path, f"live.{key} = {_short(q)}: expected {{p50, p99, max}}, finite numbers [ms]"
                )
        link = live.get("link")
        if link is not None and not isinstance(link, dict):
            _not_summary(path, f"live.link = {_short(link)}: expected a JSON object")
    return data


def read_summary(run_dir: FsPath | str) -> dict[str, Any]:
    """The ``summary.json`` of a run folder, validated; RunFileError (naming the file) when it is not one."""
    path = FsPath(run_dir) / SUMMARY_FILE
    if not path.is_file():
        raise RunFileError(f"{path}: no such file (expected a run folder written by 'formationlab run')")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        _fail(path, f"not UTF-8 text ({exc})")
    return _check_summary(path, _strict_json(path, text))
