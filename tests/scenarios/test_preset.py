"""``preset``: which defaults a scenario's declared tables get, and that a given field always wins."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest

from formationlab.cli import main
from formationlab.control.swarm.controller import SwarmParams
from formationlab.control.swarm.settings import SWARM
from formationlab.core.settings import PRESETS, REQUIRED
from formationlab.scenarios import ScenarioError, builtin_names, builtin_text, load_scenario, parse_scenario

ROOT = Path(__file__).resolve().parents[2]
BARE = 'controller = "swarm"\n{preset}[formation]\npattern = "line"\n{swarm}'
#: The [swarm] fields whose chapter value differs from the default, by name: (extended, chapter).
DIFFER = {s.name: (s.default, s.chapter) for s in SWARM.settings if s.chapter is not REQUIRED}


def _values(
    preset: str = "", swarm: str = "", overrides: dict[str, object] | None = None
) -> dict[str, object]:
    text = BARE.format(preset=f'preset = "{preset}"\n' if preset else "", swarm=swarm)
    sc = parse_scenario(text, source="mine.toml", overrides=overrides)
    return {
        "aim": sc.params.aim,
        "assignment": sc.assignment,
        "min_release_steps": sc.params.min_release_steps,
    }


def test_the_presets_differ_in_the_three_measured_settings() -> None:
    assert DIFFER == {
        "aim": ("intercept", "behind"),
        "min_release_steps": (4, 0),
        "assignment": ("bottleneck", "hungarian"),
    }


@pytest.mark.parametrize("preset", ["", "extended"])
def test_a_file_without_preset_gets_the_best_measured_settings(preset: str) -> None:
    assert _values(preset) == {k: v[0] for k, v in DIFFER.items()}


def test_preset_chapter_gives_the_chapters_settings() -> None:
    assert _values("chapter") == {k: v[1] for k, v in DIFFER.items()}


@pytest.mark.parametrize("preset", PRESETS)
def test_a_field_in_the_file_wins_over_the_preset(preset: str) -> None:
    given = '[swarm]\naim = "behind"\nassignment = "bottleneck"\nmin_release_steps = 7\n'
    assert _values(preset, given) == {"aim": "behind", "assignment": "bottleneck", "min_release_steps": 7}


@pytest.mark.parametrize("preset", PRESETS)
def test_an_override_wins_over_the_preset(preset: str) -> None:
    ov = {"swarm.aim": "intercept", "swarm.assignment": "nearest", "swarm.min_release_steps": 2}
    assert _values(preset, overrides=ov) == {
        "aim": "intercept",
        "assignment": "nearest",
        "min_release_steps": 2,
    }


def test_swarm_params_in_python_keep_the_chapters() -> None:
    p = SwarmParams()
    assert (p.aim, p.min_release_steps) == (DIFFER["aim"][1], DIFFER["min_release_steps"][1])


def test_a_bad_preset_is_one_line_naming_file_field_value_and_choices() -> None:
    with pytest.raises(ScenarioError) as info:
        _values("fast")
    assert str(info.value) == 'mine.toml: preset = "fast": allowed: "extended", "chapter"'


def test_the_leader_follower_schema_reads_it_too() -> None:
    text = builtin_text("sl-line-2").replace('preset = "extended"', 'preset = "chapter"')
    assert 'preset = "chapter"' in text
    a, b = (
        load_scenario("sl-line-2"),
        parse_scenario(text, default_name="sl-line-2", source="builtin:sl-line-2"),
    )
    assert (a.formation.name, a.lam, a.bounds) == (b.formation.name, b.lam, b.bounds)
    with pytest.raises(ScenarioError, match='preset = "x"'):
        parse_scenario(text.replace('preset = "chapter"', 'preset = "x"'))


@pytest.mark.parametrize("name", builtin_names())
def test_every_built_in_says_its_preset_and_figures_say_chapter(name: str) -> None:
    data = tomllib.loads(builtin_text(name))
    figure = name.startswith("fig5.")
    assert data["preset"] == ("chapter" if figure or name == "deadlock-headon" else "extended"), name


def test_export_writes_the_field(capsys: pytest.CaptureFixture[str]) -> None:
    for name, preset in (("fig5.8a", "chapter"), ("formation-change", "extended")):
        assert main(["export", name]) == 0
        assert re.search(rf'^preset = "{preset}"$', capsys.readouterr().out, re.M), name


def test_docs_list_each_setting_the_presets_differ_in() -> None:
    page = (ROOT / "docs" / "scenarios.md").read_text(encoding="utf-8")
    para = page[page.index("**Which defaults: `preset`.**") :].split("\n\n")[0]
    for name, (extended, chapter) in DIFFER.items():
        for value in (extended, chapter):
            shown = f'"{value}"' if isinstance(value, str) else str(value)
            assert f"`{name} = {shown}`" in para, (name, value)
