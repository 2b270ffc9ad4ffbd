"""The override grammar of the command line: ``--set FIELD=VALUE``, ``--vary FIELD=V1,V2``, ``--tuning``."""

from __future__ import annotations

import math
import tomllib
from collections.abc import Callable, Sequence
from typing import Any

from formationlab.control.tuning import TUNING_MODES
from formationlab.experiments.provenance import MAX_SEED
from formationlab.scenarios import ScenarioError

__all__ = [
    "duration_value",
    "number_value",
    "parse_overrides",
    "parse_variants",
    "seed_value",
    "toml_value",
    "tuning_variants",
]


def toml_value(text: str) -> Any:
    """A command-line value read as TOML (numbers, booleans, arrays), else as a plain string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def split_top_level(text: str) -> list[str]:
    """Split on commas that are not inside brackets or quotes."""
    parts, depth, quote, cur = [], 0, "", ""
    for ch in text:
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch == "[":
            depth += 1
        elif ch == "]":
            depth -= 1
        elif ch == "," and depth == 0:
            parts.append(cur)
            cur = ""
            continue
        cur += ch
    parts.append(cur)
    return parts


def parse_overrides(items: Sequence[str]) -> dict[str, Any]:
    """``["tuning=literal", "dt=0.02"]`` to field overrides; ``tuning=MODE`` means ``tuning.mode=MODE``."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key or any(not part for part in key.split(".")):
            raise ScenarioError(f"--set {item!r}: expected FIELD=VALUE, e.g. tuning.mode=literal")
        out["tuning.mode" if key == "tuning" else key] = toml_value(value.strip())
    return out


def parse_variants(vary: str) -> list[dict[str, Any]]:
    """``"FIELD=V1,V2"`` to one override dict per value; values are TOML, or bare words split on commas."""
    key, sep, values = vary.partition("=")
    if not sep or not key.strip():
        raise ScenarioError(f"--vary = {vary!r}: expected FIELD=V1,V2,...")
    parsed = toml_value(f"[{values}]")
    if not isinstance(parsed, list):  # bare words: split on commas outside brackets and quotes
        parsed = [toml_value(item.strip()) for item in split_top_level(values)]
    if not parsed or any(isinstance(v, str) and not v for v in parsed):
        raise ScenarioError(f"--vary = {vary!r}: expected FIELD=V1,V2,... with non-empty values")
    return [{key.strip(): v} for v in parsed]


def tuning_variants(modes_text: str) -> list[dict[str, Any]]:
    """``"fixed,literal"`` to one override dict per tuning mode."""
    modes = [m.strip() for m in modes_text.split(",")]
    bad = [m for m in modes if m not in TUNING_MODES]
    if bad or not modes:
        raise ScenarioError(f"--tuning = {modes_text!r}: allowed modes {', '.join(TUNING_MODES)}")
    return [{"tuning.mode": m} for m in modes]


def seed_value(text: str) -> int:
    """``--seed``: an integer >= 0."""
    if len(text.strip()) > 30:
        raise ScenarioError(
            f"--seed = {text[:20]}... ({len(text)} characters): expected an integer in 0..{MAX_SEED}"
        )
    try:
        value = int(text)
    except ValueError:
        raise ScenarioError(f"--seed = {text!r}: expected an integer >= 0") from None
    if not 0 <= value <= MAX_SEED:
        shown = text if len(text) <= 24 else f"{text[:20]}... ({len(text)} digits)"
        raise ScenarioError(f"--seed = {shown}: expected an integer in 0..{MAX_SEED}")
    return value


def duration_value(text: str) -> float:
    """``--t-final``: a finite number of seconds > 0."""
    try:
        value = float(text)
    except ValueError:
        raise ScenarioError(f"--t-final = {text!r}: expected a number > 0 (seconds)") from None
    if not (value > 0 and math.isfinite(value)):
        raise ScenarioError(f"--t-final = {text}: expected a finite number > 0 (seconds)")
    return value


def number_value(flag: str) -> Callable[[str], float]:
    """A parser for ``flag``: a finite number within +-1e6."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise ScenarioError(f"{flag} = {text!r}: expected a number") from None
        if not (math.isfinite(value) and abs(value) <= 1e6):
            raise ScenarioError(f"{flag} = {text}: expected a finite number within +-1e6")
        return value

    return parse
