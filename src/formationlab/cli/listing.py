"""``formationlab list``: the built-in scenarios, read from their text alone (quick, and on the base install).

No scenario is built: the name, figure and description and the fields that need an optional extra are
read from each built-in's TOML text, so that ``list`` imports neither rich nor numpy, and lists the
built-ins that need an extra (``swarm-10k`` needs ``[fast]``) where that extra is missing.
"""

from __future__ import annotations

import os
import re
import sys
from collections.abc import Sequence
from pathlib import Path as FsPath

from formationlab.control.safety.methods import METHODS

__all__ = ["EXTRA_FIELDS", "builtin_rows", "list_lines", "long_lines", "needs_of"]

#: What a built-in may ask for that the base install lacks: (table, field, value) -> (extra, modules).
#: The same conditions that make loading the scenario refuse it without the extra (scenarios' reader);
#: the safety methods' from their table (control/safety/methods.py, which imports no numpy).
EXTRA_FIELDS: dict[tuple[str, str, str], tuple[str, tuple[str, ...]]] = {
    ("swarm", "backend", "numba"): ("fast", ("numba",)),
    **{("safety", "method", m.name): (m.extra, m.packages) for m in METHODS if m.extra is not None},
}
_HEADER = re.compile(r"\s*\[\[?\s*([A-Za-z0-9_.-]+)\s*\]\]?\s*(#.*)?")


def _listed_part(text: str) -> str:
    """The part of a scenario file that ``list`` reads: its top-level keys and the tables of EXTRA_FIELDS.

    Parsing only these is several times quicker than the whole file (most of it is claims and comments).
    """
    wanted = {table for table, _, _ in EXTRA_FIELDS}
    keep, table = [], ""
    for line in text.splitlines():
        header = _HEADER.fullmatch(line)
        if header is not None:
            table = header.group(1)
        if not table or table in wanted:
            keep.append(line)
    return "\n".join(keep)


def _read(text: str) -> tuple[dict[str, object], dict[str, tuple[str, ...]]]:
    """The listed part of a scenario's text, parsed, and the extras it needs (with their modules)."""
    import tomllib

    data = tomllib.loads(_listed_part(text))
    needs: dict[str, tuple[str, ...]] = {}
    for (table, key, value), (extra, modules) in EXTRA_FIELDS.items():
        section = data.get(table)
        if isinstance(section, dict) and section.get(key) == value:
            needs[extra] = needs.get(extra, ()) + modules
    return data, needs


def needs_of(text: str) -> dict[str, tuple[str, ...]]:
    """The optional extras a scenario's TOML text needs, each with the modules it must import."""
    return _read(text)[1]


def builtin_rows() -> list[tuple[str, str, str, dict[str, tuple[str, ...]]]]:
    """Name, figure, description and needed extras (with their modules) of every built-in scenario.

    Read from each built-in's TOML text alone, without building the scenario (no numpy), so that
    ``formationlab list`` is quick and works without the extras some built-ins need.
    """
    folder = FsPath(__file__).resolve().parent.parent / "scenarios" / "builtin"
    rows = []
    for path in sorted(folder.glob("*.toml"), key=lambda p: p.stem):  # as builtin_names sorts
        data, needs = _read(path.read_text(encoding="utf-8"))
        rows.append((path.stem, str(data.get("figure", "")), str(data.get("description", "")), needs))
    return rows


def _columns() -> int:
    """The terminal's width ($COLUMNS first), 80 where the output is not a terminal."""
    try:
        return max(40, int(os.environ["COLUMNS"]))
    except (KeyError, ValueError):
        pass
    try:
        return max(40, os.get_terminal_size(sys.stdout.fileno()).columns)
    except (OSError, ValueError, AttributeError):
        return 80


def _cut(text: str, width: int) -> str:
    return text if len(text) <= width else text[: width - 1] + "\u2026"


def list_lines(width: int) -> list[str]:
    """The lines of ``formationlab list``: one a built-in scenario, none longer than ``width``.

    The figure and the description are cut with an ellipsis where they do not fit (``formationlab export
    NAME`` prints the whole file); below the table, one line for each extra that some built-in needs,
    saying whether it is installed.
    """
    from importlib.util import find_spec

    rows = builtin_rows()
    headers = ("name", "figure", "extra", "description")
    widths = [
        max(len(r[0]) for r in rows),
        min(16, max(len(r[1]) for r in rows)),
        max(len("extra"), *(len(",".join(r[3])) for r in rows)),
    ]
    widths.append(max(12, width - sum(widths) - 2 * len(widths)))  # two spaces between columns

    def line(cells: Sequence[str]) -> str:
        return "  ".join(_cut(c, w).ljust(w) for c, w in zip(cells, widths, strict=True)).rstrip()

    lines = ["built-in scenarios", line(headers), line(["-" * w for w in widths])]
    installed: dict[str, bool] = {}
    for name, figure, description, needs in rows:
        for extra, modules in needs.items():
            present = all(find_spec(m) is not None for m in modules)
            installed[extra] = installed.get(extra, True) and present
        lines.append(line((name, figure, ",".join(needs), description)))
    lines.extend(_extra_lines(installed, width))
    if any(len(r[2]) > widths[3] or len(r[1]) > widths[1] for r in rows):
        lines.append(_cut("formationlab list --long: every figure and description in full", width))
    return lines


def _extra_lines(installed: dict[str, bool], width: int) -> list[str]:
    """One line for each extra that some built-in needs: what the extra column means, whether it is here."""
    out = []
    for extra, present in installed.items():
        where = "installed" if present else f"not installed: pip install 'formationlab[{extra}]'"
        out.append(_cut(f"extra {extra}: {where}", width))
    return out


def long_lines(width: int) -> list[str]:
    """The lines of ``formationlab list --long``: every built-in with its whole description.

    Each built-in's name, figure and extras, then its description wrapped to ``width`` (a word longer than
    that stays whole), a blank line between them; the extras' lines last, as in :func:`list_lines`.
    """
    import textwrap
    from importlib.util import find_spec

    lines: list[str] = []
    installed: dict[str, bool] = {}
    for name, figure, description, needs in builtin_rows():
        for extra, modules in needs.items():
            installed[extra] = installed.get(extra, True) and all(find_spec(m) is not None for m in modules)
        extras = f"  (needs {', '.join(needs)})" if needs else ""
        lines.append(f"{name}: {figure}{extras}")
        lines.extend(
            textwrap.wrap(
                description,
                width,
                initial_indent="  ",
                subsequent_indent="  ",
                break_long_words=False,
                break_on_hyphens=False,
            )
        )
        lines.append("")
    return lines + _extra_lines(installed, width)


def _cmd_list(long: bool = False) -> int:
    print("\n".join((long_lines if long else list_lines)(_columns())))
    return 0
