"""Typed reading of a parsed TOML table that names the file, the field path and the value on error."""

from __future__ import annotations

import difflib
import json
import math
import os
import stat
from collections.abc import Sequence
from pathlib import Path as FsPath
from typing import Any

__all__ = ["MAX_FILE_BYTES", "ScenarioError", "TableReader", "read_text_file"]

#: Largest scenario or sweep file read [bytes]; the built-in scenarios are under 10 kB.
MAX_FILE_BYTES = 1 << 20
#: Largest magnitude of any number in a scenario unless a field states its own range.
MAX_NUMBER = 1e9
#: Largest integer (seeds, counts) in a scenario.
MAX_INTEGER = 2**64 - 1


def finite_number(x: Any) -> bool:
    """Whether ``x`` is an int or float (not a bool) that is finite as a float (huge integers are not)."""
    if isinstance(x, bool) or not isinstance(x, int | float):
        return False
    try:
        return math.isfinite(float(x))
    except OverflowError:
        return False


#: Marker for an absent field: shown as "(missing)" in messages.
MISSING: Any = object()
_MISSING = MISSING


class ScenarioError(ValueError):
    """A scenario file or value is invalid; the message names the file, field, value and what is allowed."""


def read_text_file(path: FsPath, limit: int = MAX_FILE_BYTES) -> str:
    """The UTF-8 text of a regular file of at most ``limit`` bytes, else a ScenarioError naming it.

    Opened without blocking and checked with ``fstat`` before reading: a FIFO, a device (``/dev/zero``), a
    folder or a socket is refused without waiting for or reading from it.
    """
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0))
    except FileNotFoundError:
        raise ScenarioError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise ScenarioError(f"{path}: cannot read: is a folder, expected a .toml file") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read: {exc.strerror or exc}") from None
    try:
        info = os.fstat(fd)
        if stat.S_ISDIR(info.st_mode):
            raise ScenarioError(f"{path}: cannot read: is a folder, expected a .toml file")
        if not stat.S_ISREG(info.st_mode):
            raise ScenarioError(f"{path}: cannot read: not a regular file (a FIFO, device or socket)")
        if info.st_size > limit:
            raise ScenarioError(f"{path}: cannot read: {info.st_size} bytes, more than the {limit} allowed")
        chunks, size = [], 0
        while size <= limit:
            chunk = os.read(fd, limit + 1 - size)
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
        if size > limit:
            raise ScenarioError(f"{path}: cannot read: more than the {limit} bytes allowed")
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read: {exc.strerror or exc}") from None
    finally:
        os.close(fd)
    try:
        return b"".join(chunks).decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(
            f"{path}: cannot read: not UTF-8 text ({exc.reason} at byte {exc.start})"
        ) from None


def show(value: Any) -> str:
    """Render a TOML value the way a user wrote it."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)  # quoted, with newlines and quotes escaped: the message stays one line
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {show(v)}" for k, v in value.items()) + "}"
    if isinstance(value, list):
        return "[" + ", ".join(show(v) for v in value) + "]"
    return str(value)


def did_you_mean(name: str, choices: Sequence[str]) -> str:
    """``"did you mean A, B? "`` for the choices that start with ``name`` or are close to it, else ``""``.

    >>> did_you_mean("fig5.1", ["fig5.1a", "fig5.1b", "fig5.2a"])
    'did you mean fig5.1a, fig5.1b? '
    """
    near = [c for c in choices if name and c.startswith(name)]
    near = [c for c in near if len(c) == min(map(len, near))]  # fig5.1 -> fig5.1a, not fig5.10a
    near = near or difflib.get_close_matches(name, list(choices), n=3, cutoff=0.75)
    return f"did you mean {', '.join(near[:6])}? " if near else ""


class TableReader:
    """Reads fields of one TOML table; every error names ``source``, the dotted field path and the value."""

    def __init__(self, data: Any, path: str, source: str) -> None:
        self.source = source
        self.path = path
        if not isinstance(data, dict):
            self.fail_at(path, data, "expected a table")
        self.data: dict[str, Any] = data
        self.used: set[str] = set()

    def field(self, key: str) -> str:
        """Dotted path of a key of this table."""
        return f"{self.path}.{key}" if self.path else key

    def fail_at(self, field: str, value: Any, allowed: str) -> None:
        """Raise a :class:`ScenarioError` for ``field``."""
        shown = "(missing)" if value is _MISSING else show(value)
        raise ScenarioError(f"{self.source}: {field} = {shown}: {allowed}")

    def fail(self, key: str, value: Any, allowed: str) -> None:
        """Raise a :class:`ScenarioError` for a key of this table."""
        self.fail_at(self.field(key), value, allowed)

    def has(self, key: str) -> bool:
        """Whether the key is present."""
        return key in self.data

    def raw(self, key: str, default: Any = _MISSING) -> Any:
        """The value as parsed, marking the key as used; a missing key without default is an error."""
        self.used.add(key)
        if key in self.data:
            return self.data[key]
        if default is _MISSING:
            self.fail(key, _MISSING, "this field is required")
        return default

    def number(
        self,
        key: str,
        default: Any = _MISSING,
        *,
        gt: float | None = None,
        ge: float | None = None,
        le: float | None = None,
        allow_inf: bool = False,
        what: str = "a number",
    ) -> float:
        """A float (integers accepted) with optional bounds; finite values within +-:data:`MAX_NUMBER`."""
        v = self.raw(key, default)
        if isinstance(v, bool) or not isinstance(v, int | float):
            self.fail(key, v, f"expected {what}")
        try:
            x = float(v)
        except OverflowError:
            self.fail(key, v, f"expected a finite number ({what})")
        if math.isnan(x) or (math.isinf(x) and not allow_inf):
            self.fail(key, v, f"expected a finite number ({what})")
        if gt is not None and not x > gt:
            self.fail(key, v, f"must be > {gt:g} ({what})")
        if ge is not None and not x >= ge:
            self.fail(key, v, f"must be >= {ge:g} ({what})")
        if le is not None and not x <= le:
            self.fail(key, v, f"must be <= {le:g} ({what})")
        if math.isfinite(x) and abs(x) > MAX_NUMBER:
            self.fail(key, v, f"must be within +-{MAX_NUMBER:g} ({what})")
        return x

    def integer(
        self,
        key: str,
        default: Any = _MISSING,
        *,
        ge: int | None = None,
        le: int | None = None,
        what: str = "an integer",
    ) -> int:
        """An integer with optional bounds."""
        v = self.raw(key, default)
        if isinstance(v, bool) or not isinstance(v, int):
            self.fail(key, v, f"expected {what}")
        if ge is not None and v < ge:
            self.fail(key, v, f"must be >= {ge} ({what})")
        if le is not None and v > le:
            self.fail(key, v, f"must be <= {le} ({what})")
        if abs(v) > MAX_INTEGER:
            self.fail(key, v, f"must be within +-{MAX_INTEGER} ({what})")
        return int(v)

    def string(self, key: str, default: Any = _MISSING, *, choices: Sequence[str] | None = None) -> str:
        """A string, optionally one of ``choices``."""
        v = self.raw(key, default)
        if not isinstance(v, str):
            self.fail(key, v, "expected a string")
        if choices is not None and v not in choices:
            self.fail(key, v, did_you_mean(v, choices) + "allowed: " + ", ".join(f'"{c}"' for c in choices))
        return str(v)

    def numbers(
        self, key: str, length: int | None = None, default: Any = _MISSING, *, what: str = ""
    ) -> list[float]:
        """A list of finite numbers, optionally of a given length."""
        v = self.raw(key, default)
        desc = f"a list of {length} numbers" if length is not None else "a list of numbers"
        if what:
            desc += f" ({what})"
        if not isinstance(v, list) or (length is not None and len(v) != length):
            self.fail(key, v, f"expected {desc}")
        for x in v:
            if not finite_number(x):
                self.fail(key, v, f"expected {desc}")
            if abs(float(x)) > MAX_NUMBER:
                self.fail(key, v, f"expected {desc}, each within +-{MAX_NUMBER:g}")
        return [float(x) for x in v]

    def table(self, key: str, *, required: bool = False) -> TableReader:
        """A sub-table (empty when absent and not required)."""
        v = self.raw(key, _MISSING if required else {})
        return TableReader(v, self.field(key), self.source)

    def tables(self, key: str) -> list[TableReader]:
        """An array of tables (``[[key]]``); empty when absent."""
        v = self.raw(key, [])
        if not isinstance(v, list) or not all(isinstance(x, dict) for x in v):
            self.fail(key, v, "expected an array of tables ([[...]])")
        return [TableReader(x, f"{self.field(key)}[{i}]", self.source) for i, x in enumerate(v)]

    def finish(self) -> None:
        """Reject keys that were never read."""
        unknown = [k for k in self.data if k not in self.used]
        if unknown:
            k = unknown[0]
            allowed = ", ".join(sorted(self.used)) or "(none)"
            self.fail(k, self.data[k], f"unknown field; allowed here: {allowed}")
