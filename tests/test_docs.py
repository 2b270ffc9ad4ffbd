"""The Python examples in README.md and docs/*.md run against the installed package."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
BLOCK = re.compile(r"```python\n(.*?)```", re.DOTALL)


def _blocks():
    for page in PAGES:
        for k, match in enumerate(BLOCK.finditer(page.read_text(encoding="utf-8"))):
            yield pytest.param(match.group(1), id=f"{page.name}-{k}")


@pytest.mark.parametrize("code", list(_blocks()))
def test_python_example_runs(code, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    exec(compile(code, "<doc>", "exec"), {"__name__": "__doc_example__"})


def test_pages_link_to_existing_files():
    for page in PAGES:
        for target in re.findall(r"\]\(([^)#]+)\)", page.read_text(encoding="utf-8")):
            if "://" in target:
                continue
            assert (page.parent / target).exists(), f"{page.name} links to missing {target}"


# --- the docs describe the software, not its history ------------------------------------------------------

#: "issue 11", "issues 4 and 9", "PR #12", "pull request 3".
ISSUE_REF = re.compile(r"\b(?:issues?|pull requests?|PRs?)\s*#?\d+", re.IGNORECASE)
#: 7-40 hex digits standing alone (not part of a longer number, word or hex string such as a sha256).
HEX_RUN = re.compile(r"(?<![0-9A-Za-z_])[0-9a-fA-F]{7,40}(?![0-9A-Za-z_])")
HISTORY_FILES = [
    *PAGES,
    *sorted((ROOT / "src" / "formationlab" / "scenarios" / "builtin").glob("*.toml")),
]


def history_refs(text: str) -> list[str]:
    """Issue numbers and commit-hash-like tokens (hex with at least one letter a-f and one digit)."""
    found = [m.group() for m in ISSUE_REF.finditer(text)]
    for m in HEX_RUN.finditer(text):
        token = m.group()
        if re.search(r"[a-fA-F]", token) and re.search(r"\d", token):
            found.append(token)
    return found


@pytest.mark.parametrize(
    ("text", "found"),
    [
        ("measured at commit `4a8b6bc` (the guard)", ["4a8b6bc"]),
        ("the rows of da4af49, and 0dfde43.", ["da4af49", "0dfde43"]),
        ('figure = "beyond the chapter (issue 11)"', ["issue 11"]),
        ("The target of Issue #9 and PR 12", ["Issue #9", "PR 12"]),
        (
            "a full hash 1abe73c0d2e4f6a8b0c2d4e6f8a0b2c4d6e8f0a1",
            ["1abe73c0d2e4f6a8b0c2d4e6f8a0b2c4d6e8f0a1"],
        ),
        ("pi/4 = 0.785398163397448, 707963267948966 and 1e400", []),
        ("sha256 " + "ab12" * 16, []),  # 64 hex digits: quoted data, not a commit
        ("runs/fig5.8a-s1-3fa2c1/, deadbeefcafe, 12345678, 1e400, e2e4", []),
        ("the issue of dead-locks; see theory §9.1", []),
    ],
)
def test_history_refs_finds_issue_numbers_and_hashes(text: str, found: list[str]) -> None:
    assert history_refs(text) == found


@pytest.mark.parametrize("path", HISTORY_FILES, ids=lambda p: p.name)
def test_no_issue_numbers_or_commit_hashes(path: Path) -> None:
    refs = history_refs(path.read_text(encoding="utf-8"))
    assert not refs, f"{path.relative_to(ROOT)} refers to history: {refs}"


# --- docs/scenarios.md documents every field the reader accepts -------------------------------------------

OBSTACLES = [
    {"shape": "circle", "center": [500.0, 500.0], "radius": 1.0},
    {"shape": "rectangle", "center": [500.0, -500.0], "length": 1.0, "width": 1.0, "heading": 0.0},
    {"shape": "polygon", "vertices": [[-500.0, 500.0], [-499.0, 500.0], [-499.0, 501.0]]},
]


def _schema_cases():
    """Texts and overrides that together reach every branch of the reader (kinds, shapes, methods)."""
    from formationlab.results.claims import kinds_for
    from formationlab.scenarios import builtin_names, builtin_text

    for name in builtin_names():
        yield builtin_text(name), {}
    for base, controller in (("fig5.1a", "leader-follower"), ("fig5.8a", "swarm")):
        text = builtin_text(base)
        for kind, spec in kinds_for(controller).items():
            refs = {k: base for k, v in spec.params.items() if isinstance(v, str)}
            yield text, {"claims": [{"id": "c", "kind": kind, "threshold": 1.0, **refs}]}
        yield text, {"obstacles": OBSTACLES}
        yield text, {"safety": {"method": "orca", "projection": 0.1, "margin": 0.1, "time_horizon": 2.0}}
        yield text, {"safety": {"method": "cbf", "projection": 0.1, "margin": 0.1, "gamma": 1.0}}


def accepted_fields(monkeypatch: pytest.MonkeyPatch) -> dict[tuple[str, str], set[str]]:
    """``{(controller, table): keys}`` the reader accepts: the keys each table had read when it checked
    for unknown ones (``TableReader.finish``); ``table`` is dotted without indices, ``""`` the top level."""
    from formationlab.scenarios import SwarmScenario, _reader, parse_scenario

    finish = _reader.TableReader.finish
    seen: list[tuple[str, set[str]]] = []

    def recording(self: _reader.TableReader) -> None:
        seen.append((re.sub(r"\[\d+\]", "", self.path), set(self.used)))
        finish(self)

    monkeypatch.setattr(_reader.TableReader, "finish", recording)
    found: dict[tuple[str, str], set[str]] = {}
    for text, overrides in _schema_cases():
        seen.clear()
        scenario = parse_scenario(text, overrides=overrides)
        controller = "swarm" if isinstance(scenario, SwarmScenario) else "leader-follower"
        for table, keys in seen:
            found.setdefault((controller, table), set()).update(keys)
    return found


def _sections(page: str) -> list[tuple[str, str]]:
    """(heading, text) of every ``##``/``###`` section of a page."""
    parts = re.split(r"^(#{2,3} .*)$", page, flags=re.MULTILINE)
    return [(parts[i], parts[i + 1]) for i in range(1, len(parts) - 1, 2)]


def _section_for(sections: list[tuple[str, str]], controller: str, table: str) -> str:
    """The text of the sections of docs/scenarios.md that document ``table`` of ``controller``."""
    root = table.split(".")[0]
    token = {"": "top level", "obstacles": "`[[obstacles]]`", "claims": "`[[claims]]`"}.get(
        root, f"`[{root}]`"
    )
    texts = []
    for heading, text in sections:
        h = heading.lower()
        swarm = "swarm" in h
        shared = "both controllers" in h
        if token.lower() in h and (shared or swarm == (controller == "swarm")):
            texts.append(text)
    return "\n".join(texts)


def test_scenarios_md_documents_every_field(monkeypatch: pytest.MonkeyPatch) -> None:
    fields = accepted_fields(monkeypatch)
    # the recording sees the tables of both schemas, down to custom trees and kind parameters
    assert {"scale", "t_final"} <= fields[("swarm", "")]
    assert {"H", "K", "L", "R", "parent"} <= fields[("leader-follower", "formation.robots")]
    assert {"vertices", "radius", "heading"} <= fields[("swarm", "obstacles")]
    assert {"reference", "window", "x"} <= fields[("swarm", "claims")]
    sections = _sections((ROOT / "docs" / "scenarios.md").read_text(encoding="utf-8"))
    missing = []
    for (controller, table), keys in sorted(fields.items()):
        text = _section_for(sections, controller, table)
        tables = {k for k in keys if (controller, f"{table}.{k}".lstrip(".")) in fields}  # their own sections
        missing += [f"{controller} [{table}] {k}" for k in sorted(keys - tables) if f"`{k}`" not in text]
    assert not missing, f"docs/scenarios.md does not document: {missing}"


def test_a_field_missing_from_the_docs_is_found(monkeypatch: pytest.MonkeyPatch) -> None:
    sections = _sections((ROOT / "docs" / "scenarios.md").read_text(encoding="utf-8"))
    assert "`swap_tolerance`" in _section_for(sections, "swarm", "swarm")
    without = [(h, t.replace("`swap_tolerance`", "")) for h, t in sections]
    assert "`swap_tolerance`" not in _section_for(without, "swarm", "swarm")
    assert "`scale`" not in _section_for(sections, "leader-follower", "")  # the swarm's only
