"""Scenario loading and field-level validation (formationlab.scenarios)."""

from __future__ import annotations

import dataclasses
import tomllib
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from formationlab.scenarios import (
    Scenario,
    ScenarioError,
    builtin_names,
    builtin_text,
    load_scenario,
    parse_scenario,
)

# A small custom tree: robot 1 and 3 follow the leader, robot 2 follows robot 1. Every value that a bad
# case edits occurs once in the text, so each edit introduces exactly one fault.
CUSTOM_TREE = """\
name = "tree"
seed = 3
dt = 0.05
t_final = 4.0

[formation]
scheme = "custom"
spacing = 1.0

[[formation.robots]]
parent = 0
H = 1.0
K = 0.0
L = 2.0
R = -1.0

[[formation.robots]]
parent = 1
H = 1.0
K = 0.5
L = 2.5
R = 1.0

[[formation.robots]]
parent = 0
H = 0.5
K = 0.0
L = 1.5
R = 0.25

[leader]
pose = [0.0, 0.0, 0.0]
segments = [[4.0, 1.0, 0.0]]
"""

# Slots (H - L, K - R) of CUSTOM_TREE accumulated along the tree by hand, for spacing = 1.
CUSTOM_TREE_SLOTS = [[0.0, 0.0], [-1.0, 1.0], [-2.5, 0.5], [-1.0, -0.25]]

SL_LINE_2 = builtin_text("sl-line-2")
WEDGE = builtin_text("wedge")
SEGMENTS_LINE = "segments = [[20.0, 1.0, 0.0], [15.707963267948966, 1.0, 0.1], [44.29203673205103, 1.0, 0.0]]"
FORMATION_BLOCK = '[formation]\nscheme = "sl-line-2"\nside = "left"\nn_followers = 4\nspacing = 1.0\n'
INITIAL_SLOTS = 'mode = "slots"\nposition_jitter = 0.5\nheading_jitter = 0.3'


def _edit(base: str, old: str, new: str) -> str:
    """Replace the single occurrence of ``old`` in ``base`` (so that a case has exactly one fault)."""
    assert base.count(old) == 1, f"{old!r} must occur exactly once in the base text"
    return base.replace(old, new)


def _same_scenario(a: Scenario, b: Scenario) -> None:
    for name in (
        "name",
        "dt",
        "t_final",
        "lam",
        "bounds",
        "leader_pose",
        "seed",
        "integrator",
        "law",
        "tolerance",
        "claims",
        "figure",
        "description",
    ):
        assert getattr(a, name) == getattr(b, name), name
    np.testing.assert_array_equal(a.formation.parent, b.formation.parent)
    np.testing.assert_array_equal(a.formation.offsets, b.formation.offsets)  # NaN rows compare equal
    assert a.formation.name == b.formation.name
    np.testing.assert_array_equal(a.path.segments, b.path.segments)
    assert a.initial.mode == b.initial.mode
    assert a.initial.position_jitter == b.initial.position_jitter
    assert a.initial.heading_jitter == b.initial.heading_jitter


# --- built-in scenarios ------------------------------------------------------------------------------


def test_builtin_names_sorted_and_known() -> None:
    names = builtin_names()
    assert names == sorted(names)
    assert len(names) == len(set(names))
    for expected in ("fig5.1a", "fig5.1b", "sl-line-2", "wedge", "diamond"):
        assert expected in names


# The section-4 (swarm) scenarios have their own schema and tests (tests/control/swarm/test_swarm.py).
LF_NAMES = [n for n in builtin_names() if 'controller = "swarm"' not in builtin_text(n)]


@pytest.mark.parametrize("name", LF_NAMES)
def test_builtin_loads(name: str) -> None:
    s = load_scenario(name)
    assert s.name == name
    assert s.source == f"builtin:{name}"
    assert s.dt > 0
    assert s.t_final >= s.dt
    assert s.formation.n_robots >= 2
    assert s.formation.parent[0] == -1
    assert np.all(np.isnan(s.formation.offsets[0]))
    assert np.all(np.isfinite(s.formation.offsets[1:]))
    assert np.all(s.formation.offsets[1:, 2] != 0.0)
    assert s.path.segments.ndim == 2
    assert s.path.segments.shape[1] == 3
    assert np.all(s.path.segments[:, 0] > 0)
    assert s.claims, "every built-in scenario states at least one claim"
    assert len({c.id for c in s.claims}) == len(s.claims)


@pytest.mark.parametrize("name", LF_NAMES)
def test_builtin_text_round_trips(name: str) -> None:
    text = builtin_text(name)
    assert isinstance(tomllib.loads(text), dict)
    parsed = parse_scenario(text, source="x.toml", default_name="copy")
    assert parsed.name == "copy"  # a copy of a built-in is named after its own file
    _same_scenario(dataclasses.replace(parsed, name=name), load_scenario(name))
    assert parsed.source == "x.toml"


def test_builtin_text_unknown_name() -> None:
    with pytest.raises(ScenarioError, match="no-such-scenario") as info:
        builtin_text("no-such-scenario")
    assert "sl-line-2" in str(info.value)  # lists the built-in names


def test_load_unknown_name_that_is_not_a_toml_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ScenarioError, match="no-such-scenario") as info:
        load_scenario("no-such-scenario")
    assert "built-in" in str(info.value)


# --- bad scenario files ------------------------------------------------------------------------------

# Each case: base text, edit, field path (None: no field), shown value (None: not checked), and further
# fragments of the message.


def _r(old: str, new: str) -> Callable[[str], str]:
    return lambda base: _edit(base, old, new)


BAD_CASES: list[object] = [
    pytest.param(
        SL_LINE_2,
        _r('# name = "sl-line-2"', 'name = "../../escape"'),
        "name",
        '"../../escape"',
        ("run folder",),
        id="name-with-path",
    ),
    pytest.param(
        SL_LINE_2,
        _r("dt = 0.02", "dt = 1" + "0" * 400),
        "dt",
        None,
        ("finite",),
        id="integer-overflowing-float",
    ),
    pytest.param(
        SL_LINE_2, _r("dt = 0.02", "dt = 1e-9"), "dt", "1e-09", ("robot-samples",), id="run-too-large"
    ),
    pytest.param(
        SL_LINE_2,
        _r("lambda_x = 0.5", "lambda_x = 150.0"),
        "dt",
        "0.02",
        ("diverges",),
        id="lambda-dt-unstable",
    ),
    pytest.param(
        SL_LINE_2,
        _r("n_followers = 4", "n_followers = 100000000"),
        "formation.n_followers",
        "100000000",
        ("<= 100000",),
        id="too-many-followers",
    ),
    pytest.param(
        SL_LINE_2,
        _r("pose = [0.0, 0.0, 0.0]", "pose = [1e308, 0.0, 0.0]"),
        "leader.pose",
        None,
        ("within",),
        id="pose-out-of-range",
    ),
    pytest.param(
        SL_LINE_2, _r("dt = 0.02", "dt = = 0.02"), None, None, ("invalid TOML", "line 7"), id="toml-syntax"
    ),
    pytest.param(
        SL_LINE_2,
        _r("seed = 1\n", 'seed = 1\ncolour = "red"\n'),
        "colour",
        '"red"',
        ("unknown field",),
        id="unknown-top-level-key",
    ),
    pytest.param(
        SL_LINE_2,
        _r("lambda_y = 0.5", "lambda_y = 0.5\nlambda_z = 0.7"),
        "gains.lambda_z",
        "0.7",
        ("unknown field", "lambda_x"),
        id="unknown-key-in-table",
    ),
    pytest.param(
        SL_LINE_2,
        _r("[leader]\n", "[leader]\nspeed = 1.0\n"),
        "leader.speed",
        "1.0",
        ("unknown field",),
        id="unknown-key-in-leader",
    ),
    pytest.param(
        SL_LINE_2, _r("dt = 0.02", 'dt = "fast"'), "dt", '"fast"', ("expected",), id="string-for-number"
    ),
    pytest.param(SL_LINE_2, _r("dt = 0.02", "dt = true"), "dt", "true", ("expected",), id="bool-for-number"),
    pytest.param(SL_LINE_2, _r("dt = 0.02", "dt = nan"), "dt", "nan", ("finite",), id="dt-nan"),
    pytest.param(SL_LINE_2, _r("dt = 0.02", "dt = 0.0"), "dt", "0.0", ("> 0",), id="dt-zero"),
    pytest.param(SL_LINE_2, _r("dt = 0.02", "dt = -0.02"), "dt", "-0.02", ("> 0",), id="dt-negative"),
    pytest.param(SL_LINE_2, _r("seed = 1", "seed = -1"), "seed", "-1", (">= 0",), id="seed-negative"),
    pytest.param(
        SL_LINE_2,
        _r("lambda_x = 0.5", "lambda_x = 0.0"),
        "gains.lambda_x",
        "0.0",
        ("> 0",),
        id="lambda-x-zero",
    ),
    pytest.param(
        SL_LINE_2,
        _r("lambda_x = 0.5", "lambda_x = -0.5"),
        "gains.lambda_x",
        "-0.5",
        ("> 0",),
        id="lambda-x-negative",
    ),
    pytest.param(
        CUSTOM_TREE,
        _r("L = 2.5", "L = 0.0"),
        "formation.robots[1].L",
        "0.0",
        ("H = L",),
        id="custom-L-zero",
    ),
    pytest.param(
        CUSTOM_TREE,
        _r("L = 2.0", "L = -1.0"),
        "formation.robots[0].L",
        "-1.0",
        ("> 0",),
        id="custom-L-negative",
    ),
    pytest.param(
        CUSTOM_TREE,
        _r("parent = 1", "parent = 2"),
        "formation.robots[1].parent",
        "2",
        ("earlier robot",),
        id="parent-not-earlier",
    ),
    pytest.param(
        CUSTOM_TREE,
        _r("parent = 1", "parent = -1"),
        "formation.robots[1].parent",
        "-1",
        (">= 0",),
        id="parent-negative",
    ),
    pytest.param(
        CUSTOM_TREE,
        _r("K = 0.5", 'K = "half"'),
        "formation.robots[1].K",
        '"half"',
        ("expected",),
        id="custom-offset-string",
    ),
    pytest.param(
        CUSTOM_TREE,
        _r("R = 0.25\n", "R = 0.25\nQ = 1.0\n"),
        "formation.robots[2].Q",
        "1.0",
        ("unknown field",),
        id="custom-unknown-key",
    ),
    pytest.param(
        CUSTOM_TREE,
        _r('scheme = "custom"', 'scheme = "custom"\nn_followers = 2'),
        "formation.n_followers",
        "2",
        ("3",),
        id="custom-n-followers-mismatch",
    ),
    pytest.param(
        SL_LINE_2,
        _r(
            "spacing = 1.0\n",
            "spacing = 1.0\n\n[[formation.robots]]\nparent = 0\nH = 1\nK = 0\nL = 1\nR = 0\n",
        ),
        "formation.robots",
        None,
        ('scheme = "custom"',),
        id="robots-without-custom-scheme",
    ),
    pytest.param(
        SL_LINE_2, _r("v_max = 2.5", "v_max = -2.5"), "bounds.v_max", "-2.5", ("> 0",), id="v-max-negative"
    ),
    pytest.param(
        SL_LINE_2,
        _r("omega_max = 1.5", "omega_max = -1.5"),
        "bounds.omega_max",
        "-1.5",
        ("> 0",),
        id="omega-max-negative",
    ),
    pytest.param(
        SL_LINE_2,
        _r("v_min = -1.0", "v_min = 3.0"),
        "bounds.v_min",
        "3.0",
        ("v_max",),
        id="v-min-above-v-max",
    ),
    pytest.param(
        SL_LINE_2,
        _r("v_min = -1.0", "v_min = 2.5"),
        "bounds.v_min",
        "2.5",
        ("v_max",),
        id="v-min-equals-v-max",
    ),
    pytest.param(
        SL_LINE_2,
        _r('scheme = "sl-line-2"', 'scheme = "triangle"'),
        "formation.scheme",
        '"triangle"',
        ('"wedge"',),
        id="unknown-scheme",
    ),
    pytest.param(
        WEDGE,
        _r('scheme = "wedge"', 'scheme = "wedge"\nside = "right"'),
        "formation.side",
        '"right"',
        ("only line schemes", 'scheme = "custom"'),
        id="side-on-a-scheme-without-sides",
    ),
    pytest.param(
        SL_LINE_2,
        _r('side = "left"', 'side = "up"'),
        "formation.side",
        '"up"',
        ('"right"',),
        id="unknown-side",
    ),
    pytest.param(
        SL_LINE_2,
        _r("dt = 0.02", 'dt = 0.02\nintegrator = "euler"'),
        "integrator",
        '"euler"',
        ('"rk4"',),
        id="unknown-integrator",
    ),
    pytest.param(
        SL_LINE_2,
        _r(SEGMENTS_LINE, 'path = "5.9"'),
        "leader.path",
        '"5.9"',
        ('"5.1a"',),
        id="unknown-builtin-path",
    ),
    pytest.param(
        SL_LINE_2,
        _r(SEGMENTS_LINE, f'path = "5.1a"\n{SEGMENTS_LINE}'),
        "leader.path",
        '"5.1a"',
        ("exactly one",),
        id="both-path-and-segments",
    ),
    pytest.param(
        SL_LINE_2,
        _r(SEGMENTS_LINE, ""),
        "leader.path",
        None,
        ("exactly one",),
        id="neither-path-nor-segments",
    ),
    pytest.param(
        SL_LINE_2,
        _r("[20.0, 1.0, 0.0]", "[0.0, 1.0, 0.0]"),
        "leader.segments[0]",
        "[0.0, 1.0, 0.0]",
        ("duration",),
        id="segment-zero-duration",
    ),
    pytest.param(
        SL_LINE_2,
        _r("[15.707963267948966, 1.0, 0.1]", "[-1.0, 1.0, 0.1]"),
        "leader.segments[1]",
        "[-1.0, 1.0, 0.1]",
        ("duration",),
        id="segment-negative-duration",
    ),
    pytest.param(
        SL_LINE_2,
        _r("[44.29203673205103, 1.0, 0.0]", "[44.0, 1.0]"),
        "leader.segments[2]",
        "[44.0, 1.0]",
        ("[duration",),
        id="segment-wrong-length",
    ),
    pytest.param(
        SL_LINE_2,
        _r("pose = [0.0, 0.0, 0.0]", "pose = [0.0, 0.0]"),
        "leader.pose",
        "[0.0, 0.0]",
        ("3 numbers",),
        id="leader-pose-wrong-length",
    ),
    pytest.param(
        SL_LINE_2,
        _r(INITIAL_SLOTS, 'mode = "poses"\nposes = [[0.0, 1.0, 0.0], [0.0, 2.0, 0.0], [0.0, 3.0, 0.0]]'),
        "initial.poses",
        "[[0.0, 1.0, 0.0], [0.0, 2.0, 0.0], [0.0, 3.0, 0.0]]",
        ("expected 4",),
        id="poses-wrong-count",
    ),
    pytest.param(
        SL_LINE_2,
        _r(INITIAL_SLOTS, f"{INITIAL_SLOTS}\nposes = [[0.0, 1.0, 0.0]]"),
        "initial.poses",
        "[[0.0, 1.0, 0.0]]",
        ('mode = "poses"',),
        id="poses-without-poses-mode",
    ),
    pytest.param(
        SL_LINE_2,
        _r('mode = "slots"', 'mode = "grid"'),
        "initial.mode",
        '"grid"',
        ('"random"',),
        id="unknown-mode",
    ),
    pytest.param(
        SL_LINE_2,
        _r("position_jitter = 0.5", "position_jitter = -0.5"),
        "initial.position_jitter",
        "-0.5",
        (">= 0",),
        id="negative-jitter",
    ),
    pytest.param(
        SL_LINE_2, _r("t_final = 80.0", "t_final = 0.01"), "t_final", "0.01", ("dt",), id="t-final-below-dt"
    ),
    pytest.param(
        SL_LINE_2, _r("t_final = 80.0", "t_final = inf"), "t_final", "inf", ("finite",), id="t-final-inf"
    ),
    pytest.param(
        WEDGE,
        _r('scheme = "wedge"', 'scheme = "vee"'),
        "formation.scheme",
        '"vee"',
        ('scheme = "custom"', "[[formation.robots]]"),
        id="unknown-scheme-points-to-custom",
    ),
    pytest.param(
        SL_LINE_2,
        _r("n_followers = 4", "n_followers = 0"),
        "formation.n_followers",
        "0",
        (">= 1",),
        id="zero-followers",
    ),
    pytest.param(
        SL_LINE_2,
        _r('kind = "final_slot_error"', 'kind = "nope"'),
        "claims[0].kind",
        '"nope"',
        ('"final_slot_error"',),
        id="claim-unknown-kind",
    ),
    pytest.param(
        SL_LINE_2,
        _r('kind = "final_slot_error"\nwindow = 5.0', 'kind = "path_length_ratio"'),
        "claims[0].reference",
        "(missing)",
        ("required",),
        id="claim-missing-reference",
    ),
    pytest.param(
        SL_LINE_2,
        _r("threshold = 0.05", 'threshold = "small"'),
        "claims[0].threshold",
        '"small"',
        ("expected",),
        id="claim-threshold-string",
    ),
    pytest.param(
        SL_LINE_2,
        _r('kind = "final_slot_error"\nwindow = 5.0', 'kind = "final_slot_error"\nwindow = -5.0'),
        "claims[0].window",
        "-5.0",
        (">= 0",),
        id="claim-negative-window",
    ),
    pytest.param(
        SL_LINE_2,
        _r(FORMATION_BLOCK, ""),
        "formation",
        "(missing)",
        ("required",),
        id="missing-formation-table",
    ),
    pytest.param(
        SL_LINE_2,
        _r(FORMATION_BLOCK, 'formation = "sl-line-2"\n'),
        "formation",
        '"sl-line-2"',
        ("table",),
        id="formation-not-a-table",
    ),
    pytest.param(
        SL_LINE_2,
        _r(SEGMENTS_LINE, 'path = ""'),
        "leader.path",
        '""',
        ('"5.1a"',),
        id="empty-path-name",
    ),
]


@pytest.mark.parametrize(("base", "edit", "field", "value", "fragments"), BAD_CASES)
def test_bad_scenario_file(
    tmp_path: Path,
    base: str,
    edit: Callable[[str], str],
    field: str | None,
    value: str | None,
    fragments: tuple[str, ...],
) -> None:
    parse_scenario(base)  # the base itself is valid: the edit is the only fault
    path = tmp_path / "bad.toml"
    path.write_text(edit(base), encoding="utf-8")
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: "), msg
    assert "\n" not in msg
    if field is not None and value is not None:
        assert f": {field} = {value}: " in msg, msg
    elif field is not None:
        assert f": {field} = " in msg, msg
    for fragment in fragments:
        assert fragment in msg, msg


def test_bad_cases_cover_at_least_twelve_kinds() -> None:
    assert len(BAD_CASES) >= 12


def test_poses_mode_with_right_count_loads() -> None:
    # Control for "poses-wrong-count": with four poses the same edit is valid.
    text = _edit(
        SL_LINE_2,
        INITIAL_SLOTS,
        'mode = "poses"\nposes = [[0.0, 1.0, 0.0], [0.0, 2.0, 0.0], [0.0, 3.0, 0.0], [0.0, 4.0, 0.5]]',
    )
    s = parse_scenario(text)
    assert s.initial.mode == "poses"
    assert s.initial.poses is not None
    np.testing.assert_array_equal(s.initial.poses[:, 1], [1.0, 2.0, 3.0, 4.0])
    assert s.initial.poses[3, 2] == 0.5


def test_builtin_path_loads() -> None:
    s = parse_scenario(_edit(SL_LINE_2, SEGMENTS_LINE, 'path = "5.1a"'))
    assert s.path.segments.shape == (5, 3)
    assert s.path.duration == pytest.approx(90.0)


def test_t_final_defaults_to_path_duration() -> None:
    s = parse_scenario(_edit(SL_LINE_2, "t_final = 80.0\n", ""))
    assert s.t_final == pytest.approx(80.0)
    assert s.t_final == pytest.approx(s.path.duration)


# --- custom trees ------------------------------------------------------------------------------------


@pytest.mark.parametrize("spacing", [1.0, 2.0, 0.5])
def test_custom_tree_slots(tmp_path: Path, spacing: float) -> None:
    path = tmp_path / "tree.toml"
    path.write_text(_edit(CUSTOM_TREE, "spacing = 1.0", f"spacing = {spacing}"), encoding="utf-8")
    s = load_scenario(path)
    assert s.name == "tree"
    assert s.seed == 3
    assert s.source == str(path)
    form = s.formation
    assert form.n_robots == 4
    np.testing.assert_array_equal(form.parent, [-1, 0, 1, 0])
    assert np.all(np.isnan(form.offsets[0]))
    np.testing.assert_allclose(
        form.offsets[1:],
        spacing * np.array([[1.0, 0.0, 2.0, -1.0], [1.0, 0.5, 2.5, 1.0], [0.5, 0.0, 1.5, 0.25]]),
    )
    np.testing.assert_allclose(form.slots(), spacing * np.array(CUSTOM_TREE_SLOTS))
    # The same, accumulated generically along the tree from (H - L, K - R).
    expected = np.zeros((4, 2))
    for j in range(1, 4):
        h, k, ell, r = form.offsets[j]
        expected[j] = expected[form.parent[j]] + [h - ell, k - r]
    np.testing.assert_allclose(form.slots(), expected)


def test_custom_tree_needs_robots() -> None:
    text = CUSTOM_TREE.split("[[formation.robots]]")[0] + "[leader]\nsegments = [[4.0, 1.0, 0.0]]\n"
    with pytest.raises(ScenarioError, match=r"formation\.robots = \[\]: .*formation\.robots"):
        parse_scenario(text, source="t.toml")


def test_custom_tree_round_trips_through_parse(tmp_path: Path) -> None:
    path = tmp_path / "tree.toml"
    path.write_text(CUSTOM_TREE, encoding="utf-8")
    _same_scenario(load_scenario(path), parse_scenario(CUSTOM_TREE, default_name="tree"))
    assert load_scenario(path).t_final == 4.0


def test_name_defaults_to_file_stem(tmp_path: Path) -> None:
    path = tmp_path / "my-own.toml"
    path.write_text(_edit(CUSTOM_TREE, 'name = "tree"\n', ""), encoding="utf-8")
    assert load_scenario(path).name == "my-own"


# --- files that cannot be read -----------------------------------------------------------------------


def test_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "missing.toml"
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert str(path) in str(info.value)
    assert "no such file" in str(info.value)


def test_missing_file_as_string(tmp_path: Path) -> None:
    path = tmp_path / "sub" / "missing.toml"
    with pytest.raises(ScenarioError, match="no such file") as info:
        load_scenario(str(path))
    assert str(path) in str(info.value)


def test_folder_named_toml(tmp_path: Path) -> None:
    path = tmp_path / "folder.toml"
    path.mkdir()
    with pytest.raises(ScenarioError, match="cannot read") as info:
        load_scenario(path)
    assert str(path) in str(info.value)


def test_file_not_utf8(tmp_path: Path) -> None:
    path = tmp_path / "latin1.toml"
    path.write_bytes(b'name = "caf\xe9"\n')
    with pytest.raises(ScenarioError, match="cannot read") as info:
        load_scenario(path)
    assert str(path) in str(info.value)


def test_error_message_names_value_and_allowed() -> None:
    with pytest.raises(ScenarioError) as info:
        parse_scenario(_edit(SL_LINE_2, "lambda_x = 0.5", "lambda_x = -3"), source="g.toml")
    assert str(info.value) == "g.toml: gains.lambda_x = -3: must be > 0 (error attenuation rate [1/s])"


def test_scenario_error_is_value_error() -> None:
    assert issubclass(ScenarioError, ValueError)


def test_byte_order_mark_is_accepted(tmp_path: Path) -> None:
    path = tmp_path / "bom.toml"
    path.write_text('\ufeffname = "with-mark"\n' + SL_LINE_2, encoding="utf-8")  # the mark, then a key
    assert load_scenario(path).name == "with-mark"


def test_deeply_nested_toml_is_an_error_not_a_crash(tmp_path: Path) -> None:
    path = tmp_path / "deep.toml"
    path.write_text(SL_LINE_2 + "\nx = " + "[" * 3000 + "]" * 3000 + "\n", encoding="utf-8")
    with pytest.raises(ScenarioError, match=r"invalid TOML|unknown field"):
        load_scenario(path)


def test_custom_n_followers_must_be_an_integer(tmp_path: Path) -> None:
    path = tmp_path / "tree.toml"
    path.write_text(
        CUSTOM_TREE.replace('scheme = "custom"', 'scheme = "custom"\nn_followers = true'), encoding="utf-8"
    )
    with pytest.raises(ScenarioError, match=r"formation\.n_followers = true"):
        load_scenario(path)
