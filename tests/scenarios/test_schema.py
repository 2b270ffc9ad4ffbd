"""The declared tables: one declaration gives the reader, SwarmParams's defaults and rules, and the docs."""

from __future__ import annotations

import dataclasses
import inspect
import math
import re
import typing
from pathlib import Path
from typing import Literal

import pytest

import formationlab.scenarios as scenarios
from formationlab.control.swarm import kernel as _swarm_kernel
from formationlab.control.swarm.controller import AIMS, BACKENDS, MATH, OBJECTIVES, STEERING, SwarmParams
from formationlab.control.swarm.settings import SWARM
from formationlab.core.assignment import ASSIGNMENTS
from formationlab.core.settings import Rule, Setting, Table, choices_of, literal_values
from formationlab.scenarios import ScenarioError, SwarmScenario, builtin_text, parse_scenario
from formationlab.scenarios import schema as _schema
from formationlab.scenarios._reader import TableReader
from formationlab.scenarios.schema import TABLES, markdown_table, read_table, render_docs

ROOT = Path(__file__).resolve().parents[2]
PAGE = ROOT / "docs" / "scenarios.md"
#: A swarm file with no [swarm] table: every [swarm] field takes its declared default.
BARE_SWARM = 'controller = "swarm"\n[formation]\npattern = "line"\n'
PARAM_FIELDS = {f.name for f in dataclasses.fields(SwarmParams)}


# --- docs/scenarios.md is rendered from the declarations ---------------------------------------------------


def test_docs_tables_are_the_declarations() -> None:
    page = PAGE.read_text(encoding="utf-8")
    for name in TABLES:
        assert f"<!-- schema: {name} -->" in page, f"docs/scenarios.md has no block for [{name}]"
    assert render_docs(page) == page, (
        "docs/scenarios.md differs from the declared tables; write them with "
        'python -c "from formationlab.scenarios.schema import write_docs; write_docs()"'
    )


def test_a_changed_declaration_changes_the_docs(monkeypatch: pytest.MonkeyPatch) -> None:
    page = PAGE.read_text(encoding="utf-8")
    gains = TABLES["gains"]
    changed = Table("gains", (dataclasses.replace(gains["lambda_x"], default=0.75), gains["lambda_y"]))
    monkeypatch.setitem(TABLES, "gains", changed)
    rendered = render_docs(page)
    assert rendered != page
    assert "| `lambda_x` | number | `0.75` |" in rendered


def test_every_swarm_field_has_a_row_and_every_rule_a_line() -> None:
    table = markdown_table("swarm")
    for s in SWARM.settings:
        assert f"| `{s.name}` |" in table
    for r in SWARM.rules:
        assert f"* `{r.name}`:" in table
    assert r"$\pi/3$" in table  # a default shown as a formula
    assert r"\|theta\|" in table  # a '|' in a doc does not split the row


# --- SwarmParams takes its defaults and rules from the declaration ------------------------------------------


def test_swarm_params_defaults_are_the_declared_ones() -> None:
    params = SwarmParams()
    shared = [s for s in SWARM.settings if s.name in PARAM_FIELDS]
    # the step is the top level's; the PSO constants are optim's; the safety parameters are a table's fields
    assert PARAM_FIELDS - {s.name for s in shared} == {"dt", "w", "c1_max", "c2_max", "safety"}
    for s in shared:
        assert getattr(params, s.name) == s.default_for_class, s.name


def test_swarm_params_types_are_the_declared_kinds() -> None:
    hints = typing.get_type_hints(SwarmParams)
    for s in SWARM.settings:
        if s.name in PARAM_FIELDS:
            assert hints[s.name] == s.kind, s.name


@pytest.mark.parametrize("name", ["steering", "backend", "math", "aim", "objective"])
def test_swarm_params_checks_the_declared_choices(name: str) -> None:
    allowed = SWARM[name].allowed
    assert allowed is not None
    with pytest.raises(ValueError, match=f"^{name} 'bogus': allowed {re.escape(', '.join(allowed))}$"):
        SwarmParams(**{name: "bogus"})


def test_a_file_without_swarm_table_gets_the_file_defaults() -> None:
    sc = parse_scenario(BARE_SWARM)
    assert isinstance(sc, SwarmScenario)
    for s in SWARM.settings:
        if s.name in PARAM_FIELDS:
            assert getattr(sc.params, s.name) == s.default, s.name
        elif hasattr(sc.params.safety, s.name):
            assert getattr(sc.params.safety, s.name) == s.default, s.name
    assert (sc.assignment, sc.radius) == (SWARM["assignment"].default, SWARM["radius"].default)
    # the two the controller keeps at the chapter's value (slot swaps off) for code that builds it
    assert (sc.params.swap_steps, sc.params.swap_tolerance) == (2, 10.0)
    assert (SwarmParams().swap_steps, SwarmParams().swap_tolerance) == (0, 3.0)


def test_literal_choices_come_from_the_types() -> None:
    assert (SWARM["steering"].allowed, SWARM["backend"].allowed) == (STEERING, BACKENDS)
    assert (SWARM["math"].allowed, SWARM["aim"].allowed, SWARM["objective"].allowed) == (
        MATH,
        AIMS,
        OBJECTIVES,
    )
    assert SWARM["assignment"].allowed == ASSIGNMENTS
    assert literal_values(Literal["b", "a"]) == ("b", "a")  # the written order, which messages keep
    assert choices_of(float) is None
    with pytest.raises(TypeError, match="not a Literal"):
        literal_values(str)
    with pytest.raises(ScenarioError, match=r'swarm.aim = "ahead": allowed: "behind", "intercept"'):
        parse_scenario(BARE_SWARM, overrides={"swarm.aim": "ahead"})


#: (overrides of a bicycle-free bare file, the SwarmParams keywords that break the same rule).
RULE_CASES = {
    "printed-on-numpy": ({"swarm.objective": "printed", "swarm.backend": "numba"}, {"objective": "printed"}),
    "bicycle-steering-angle": ({"swarm.steering": "bicycle", "swarm.gamma_max": 1.6}, {"gamma_max": 1.6}),
    "bicycle-one-length": (
        {"swarm.steering": "bicycle", "vehicles.length": [3.0, 3.0, 3.0, 3.0, 3.0, 3.0, 4.0]},
        None,
    ),
    "numba-installed": ({"swarm.backend": "numba"}, {}),
}


@pytest.mark.parametrize("rule", SWARM.rules, ids=lambda r: r.name)
def test_each_rule_is_checked_once_for_files_and_params(rule: Rule, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(_swarm_kernel, "available", lambda: rule.name != "numba-installed")
    overrides, keywords = RULE_CASES[rule.name]
    field = rule.field if "." in rule.field else f"swarm.{rule.field}"
    with pytest.raises(
        ScenarioError, match=f"^<string>: {re.escape(field)} = .*: {re.escape(rule.allowed)}$"
    ) as e:
        parse_scenario(BARE_SWARM, overrides=overrides)
    assert "\n" not in str(e.value)
    if keywords is None:  # a rule between two tables: not one of the controller's
        assert not all(k in PARAM_FIELDS for k in (rule.field, *rule.uses))
        return
    backend = {"backend": "numba"} if rule.name in ("printed-on-numpy", "numba-installed") else {}
    steering = {"steering": "bicycle"} if rule.name.startswith("bicycle") else {}
    with pytest.raises(ValueError, match=re.escape(rule.allowed)):
        SwarmParams(**{**backend, **steering, **keywords})


# --- the generic reader -------------------------------------------------------------------------------------


def _outside(s: Setting) -> list[object]:
    """Values just outside a numeric setting's declared range."""
    out: list[object] = []
    if s.gt is not None:
        out.append(s.gt)
    if s.ge is not None:
        out.append(s.ge - 1 if s.kind is int else s.ge - 1e-9)
    if s.le is not None:
        out.append(s.le + 1 if s.kind is int else s.le * (1 + 1e-9))
    return out


NUMERIC = [(s, v) for s in SWARM.settings if s.kind in (int, float) for v in _outside(s)]


@pytest.mark.parametrize(("setting", "value"), NUMERIC, ids=lambda x: getattr(x, "name", repr(x)))
def test_a_value_outside_the_declared_range_names_field_and_doc(setting: Setting, value: object) -> None:
    with pytest.raises(ScenarioError) as e:
        parse_scenario(BARE_SWARM, overrides={f"swarm.{setting.name}": value})
    assert str(e.value).startswith(f"<string>: swarm.{setting.name} = ")
    assert str(e.value).endswith(f"({setting.doc})")


def test_wrong_kinds_give_the_readers_messages() -> None:
    with pytest.raises(ScenarioError, match=r"swarm.cycles = 1: expected true or false$"):
        parse_scenario(BARE_SWARM, overrides={"swarm.cycles": 1})
    with pytest.raises(ScenarioError, match=r"swarm.particles = 2.5: expected particles per robot$"):
        parse_scenario(BARE_SWARM, overrides={"swarm.particles": 2.5})
    with pytest.raises(ScenarioError, match=r"tuning.box = \[1\]: expected a list of 2 numbers"):
        scenarios.load_scenario("fig5.3", overrides={"tuning.box": [1]})


def test_a_new_field_is_one_declaration() -> None:
    """The recipe: a Setting (and a Rule) in a table; the reader, the messages and the docs follow."""
    table = Table(
        "demo",
        (
            Setting("low", float, 1.0, "lower bound [m]", ge=0.0),
            Setting("high", float, 2.0, "upper bound [m]", le=10.0),
            Rule("ordered", "high", lambda v: not v["low"] < v["high"], "must be > low = {low:g}"),
        ),
    )
    assert read_table(TableReader({"high": 5}, "demo", "f.toml"), table) == {"low": 1.0, "high": 5.0}
    with pytest.raises(ScenarioError, match=r"^f.toml: demo.high = 0.5: must be > low = 1$"):
        read_table(TableReader({"high": 0.5}, "demo", "f.toml"), table)
    with pytest.raises(ScenarioError, match=r"^f.toml: demo.low = -1: must be >= 0 \(lower bound \[m\]\)$"):
        read_table(
            TableReader({"low": -1, "high": -5}, "demo", "f.toml"), table
        )  # the first problem in order
    tab = TableReader({"hgih": 3}, "demo", "f.toml")
    read_table(tab, table)
    with pytest.raises(ScenarioError, match="unknown field; allowed here: high, low"):
        tab.finish()
    with pytest.raises(ValueError, match=r"^high = 0.5: must be > low = 1$"):
        table.check({"low": 1.0, "high": 0.5})


def test_read_order_keeps_the_first_problem() -> None:
    """Fields and rules are read in the declaration's order: the message names the first one broken."""
    both = {"swarm.steering": "bicycle", "swarm.gamma_max": 1.6, "swarm.radius": -1.0, "swarm.cycles": 3}
    with pytest.raises(ScenarioError, match=re.escape("swarm.gamma_max = 1.6")):
        parse_scenario(BARE_SWARM, overrides=both)
    with pytest.raises(ScenarioError, match=re.escape("swarm.radius = -1")):
        parse_scenario(BARE_SWARM, overrides={**both, "swarm.gamma_max": 0.4})
    with pytest.raises(
        ScenarioError, match=re.escape("swarm.site = -1")
    ):  # the booleans come last, after the site
        parse_scenario(BARE_SWARM, overrides={"swarm.cycles": 3, "swarm.site": -1})
    with pytest.raises(ScenarioError, match=re.escape("swarm.cycles = 3")):
        parse_scenario(BARE_SWARM, overrides={"swarm.cycles": 3, "swarm.site": 80})


# --- the section functions stay short -----------------------------------------------------------------------


@pytest.mark.parametrize(("name", "limit"), [("_parse", 40), ("_swarm_scenario", 60)])
def test_the_reader_is_short_section_calls(name: str, limit: int) -> None:
    lines = len(inspect.getsource(getattr(scenarios, name)).splitlines())
    assert lines <= limit, f"{name} has {lines} lines, more than {limit}"


def test_builtins_still_load_with_the_declared_defaults() -> None:
    sc = parse_scenario(builtin_text("fig5.8a"))
    assert isinstance(sc, SwarmScenario)
    assert sc.params.safety.cone == pytest.approx(math.pi / 3)
    assert sc.params.backend in BACKENDS


def test_a_default_computed_from_an_earlier_field() -> None:
    """``[bounds] v_min`` defaults to ``-v_max``: the declaration's default is a function of the values."""
    sc = scenarios.load_scenario("fig5.1a", overrides={"bounds": {"v_max": 2.0}})
    assert (sc.bounds.v_min, sc.bounds.v_max) == (-2.0, 2.0)
    with pytest.raises(ScenarioError, match=r"bounds.v_min = 3.0: must be < v_max = 2$"):
        scenarios.load_scenario("fig5.1a", overrides={"bounds": {"v_max": 2.0, "v_min": 3}})
    assert "| `v_min` | number | `-v_max` |" in markdown_table("bounds")


def test_a_required_field_and_a_rule_with_the_readers_context() -> None:
    robots = [
        {"parent": 0, "H": 1.0, "K": 1.0, "L": 1.0, "R": 0.0},
        {"H": 1.0, "K": 2.0, "L": 1.0, "R": 0.0},
    ]
    custom = {"formation": {"scheme": "custom", "robots": robots}}
    with pytest.raises(
        ScenarioError, match=r"formation.robots\[1\].parent = \(missing\): this field is required$"
    ):
        scenarios.load_scenario("fig5.1a", overrides=custom)
    robots[1]["parent"] = 2  # robot 2 may follow robots 0 and 1 only
    with pytest.raises(
        ScenarioError, match=re.escape("robots[1].parent = 2: must be an earlier robot (0..1)")
    ):
        scenarios.load_scenario("fig5.1a", overrides=custom)
    robots[1]["parent"] = 1
    assert scenarios.load_scenario("fig5.1a", overrides=custom).formation.parent.tolist() == [-1, 0, 1]
    assert "| `parent` | integer | required |" in markdown_table("formation.robots")


def test_a_field_with_its_own_reader() -> None:
    """``[initial] poses`` depends on the mode and the formation's size: the declaration names its reader."""
    poses = [[-1.0, 1.0, 0.0], [-2.0, 2.0, 0.0], [-3.0, 3.0, 0.0], [-4.0, 4.0, 0.0]]
    sc = scenarios.load_scenario("fig5.1a", overrides={"initial": {"mode": "poses", "poses": poses}})
    assert sc.initial.poses is not None
    assert sc.initial.poses.tolist() == poses
    with pytest.raises(
        ScenarioError, match=re.escape('initial.poses = [[0, 0, 0]]: only with mode = "poses"')
    ):
        scenarios.load_scenario("fig5.1a", overrides={"initial.poses": [[0, 0, 0]]})
    with pytest.raises(ScenarioError, match=r"initial.poses = \(missing\): expected 4 follower poses"):
        scenarios.load_scenario("fig5.1a", overrides={"initial.mode": "poses"})
    assert "| `poses` | list of N-1 `[x, y, theta]` | none |" in markdown_table("initial")


# --- the tables declared besides [swarm]: a field added to one is read, checked and documented ----------

#: (the declaration's name in schema.py, a scenario that has the table, the table's dotted path)
DECLARED = [
    ("LEADER", "fig5.1a", "leader"),
    ("VEHICLES", "fig5.1a", "vehicles"),
    ("SWARM_FORMATION", "fig5.8a", "formation"),
]


@pytest.mark.parametrize(("attr", "scenario", "path"), DECLARED, ids=[d[0] for d in DECLARED])
def test_a_field_added_to_a_declared_table_is_read(
    attr: str, scenario: str, path: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    table = getattr(_schema, attr)
    extra = Setting("comfort", float, 1.5, "distance kept [m]", ge=0.0)
    with pytest.raises(ScenarioError, match=rf"{path}.comfort = 2: unknown field"):
        scenarios.load_scenario(scenario, overrides={f"{path}.comfort": 2})  # not declared yet
    monkeypatch.setattr(_schema, attr, dataclasses.replace(table, entries=(*table.entries, extra)))
    scenarios.load_scenario(scenario, overrides={f"{path}.comfort": 2})
    with pytest.raises(
        ScenarioError, match=re.escape(f"{path}.comfort = -1: must be >= 0 (distance kept [m])")
    ):
        scenarios.load_scenario(scenario, overrides={f"{path}.comfort": -1})
    monkeypatch.setitem(TABLES, table.name, getattr(_schema, attr))
    assert "| `comfort` | number | `1.5` |" in markdown_table(table.name)


def test_an_obstacle_shape_is_its_declared_table(monkeypatch: pytest.MonkeyPatch) -> None:
    circle = {"shape": "circle", "center": [0.0, 40.0], "radius": 2.0}
    (obstacle,) = scenarios.load_scenario("fig5.8a", overrides={"obstacles": [circle]}).obstacles
    assert (obstacle.x, obstacle.y, obstacle.radius) == (0.0, 40.0, 2.0)
    with pytest.raises(
        ScenarioError, match=re.escape("obstacles[0].radius = 0: each must be > 0 and <= 1e+06")
    ):
        scenarios.load_scenario("fig5.8a", overrides={"obstacles": [{**circle, "radius": 0}]})
    with pytest.raises(
        ScenarioError, match=r"obstacles\[0\].center = \[2000000.0, 0.0\]: coordinates must be within"
    ):
        scenarios.load_scenario("fig5.8a", overrides={"obstacles": [{**circle, "center": [2e6, 0]}]})
    with pytest.raises(
        ScenarioError, match=r"obstacles\[0\].length = 2: unknown field; allowed here: center"
    ):
        scenarios.load_scenario(
            "fig5.8a", overrides={"obstacles": [{**circle, "length": 2}]}
        )  # a rectangle's
    assert _schema.OBSTACLE_SHAPES == ("rectangle", "circle", "polygon")
    assert "| `radius` | number | required |" in markdown_table("obstacles.circle")


def test_safety_and_claims_are_declared_from_their_tables_as_they_are_now() -> None:
    """[safety]'s fields come from the methods' table, a claim's kinds from CLAIM_KINDS, as a file is read."""
    lf = _schema.safety_table(scenarios.SAFETY_METHODS, "none", leader_follower=True)
    swarm = _schema.safety_table(scenarios.SAFETY_METHODS, "freeze", leader_follower=False)
    own = set(scenarios.BASELINE_FIELDS)
    assert {s.name for s in swarm.settings} == {"method", *own, "pose_margin"}
    assert {s.name for s in lf.settings} == {"method", *own, "vehicle_length", "s_safe", "cone", "v_rev"}
    assert literal_values(lf["method"].kind) == scenarios.SAFETY_METHODS
    assert lf["method"].default == "none"
    assert swarm["method"].default == "freeze"
    with pytest.raises(ScenarioError, match=re.escape("safety.gamma = 2: applies only to method = 'cbf'")):
        scenarios.load_scenario("fig5.1a", overrides={"safety.gamma": 2})
    with pytest.raises(ScenarioError, match=r"safety.vehicle_length = 0.3: unknown field"):
        scenarios.load_scenario(
            "fig5.8a", overrides={"safety.vehicle_length": 0.3}
        )  # a swarm's is [vehicles]'
    claim = {"id": "c", "kind": "reach_error", "threshold": 1.0}
    assert scenarios.load_scenario("fig5.8a", overrides={"claims": [claim]}).claims[0].params == {
        "window": 30.0
    }
    with pytest.raises(
        ScenarioError, match=r'claims\[0\].kind = "reach_error": allowed: "straight_slot_error"'
    ):
        scenarios.load_scenario("fig5.1a", overrides={"claims": [claim]})  # a swarm kind
    assert "| `compare` | string | the kind's |" in markdown_table("claims")


def test_the_swarm_start_region_is_checked_as_scaled() -> None:
    """``[initial] x`` is declared as in the file; its rule reads it as run (times ``scale``) and shows it."""
    text = 'controller = "swarm"\nscale = 2\n[formation]\npattern = "line"\n[initial]\nx = [-45, -68]\n'
    with pytest.raises(ScenarioError, match=re.escape("initial.x = [-90.0, -136.0]: need x_min <= x_max")):
        parse_scenario(text)
    with pytest.raises(ScenarioError, match=re.escape("initial.x = [-45.0, -68.0]: need x_min <= x_max")):
        parse_scenario(text, overrides={"initial.x": [-45, -68]})  # given by an override: never scaled
    sc = parse_scenario(text.replace("[-45, -68]", "[-68, -45]"))
    assert isinstance(sc, SwarmScenario)
    assert sc.region[:2] == (-136.0, -90.0)
    rule = _schema.SWARM_INITIAL.rules[0]
    assert rule.value({"x": [1.0, 2.0], "x_given": False, "scale": 3.0}) == [3.0, 6.0]
    assert "* `x-ordered`: `x`: need x_min <= x_max, as scaled" in markdown_table("swarm.initial")
