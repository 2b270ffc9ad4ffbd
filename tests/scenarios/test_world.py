"""The physical world of a scenario: ``[vehicles]`` sizes, ``[[obstacles]]``, pattern-change lists and the
start-overlap check, for swarm and leader-follower scenarios (formationlab.scenarios._world).

Every bad value gives a ScenarioError whose one line names the file, the field and the value, and through
``formationlab run FILE`` exit code 2 with one line on stderr and no run folder. Valid values parse to the
arrays the run uses, and per-vehicle sizes reach the run: ``footprints`` in ``result.npz``, the freeze
radius of each pair and the overlap count of each pair.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from formationlab.cli import main
from formationlab.control.safety.freeze import SafetyParams, blocking_pairs
from formationlab.control.safety.protocol import SafetyContext
from formationlab.control.swarm.controller import freeze_filter, pattern_slots
from formationlab.core.shapes import Circle, Polygon, obstacle_from_dict
from formationlab.results.summary import overlap_steps
from formationlab.scenarios import Scenario, ScenarioError, SwarmScenario, parse_scenario
from formationlab.sim.simulation import Simulation

SOURCE = "world.toml"
ERROR_PREFIX = "formationlab: error:"

# A 3-vehicle swarm scenario with given start poses, one obstacle and a site. Every line a case edits
# occurs once, so each edit introduces exactly one fault.
SWARM = """\
name = "world"
controller = "swarm"
seed = 2
t_final = 1.0

[vehicles]
count = 3
length = 3.0
width = 2.0

[formation]
pattern = "line"
spacing = 10.0

[initial]
mode = "poses"
poses = [[-40.0, -10.0, 0.0], [-40.0, 0.0, 0.0], [-40.0, 10.0, 0.0]]

[[obstacles]]
shape = "circle"
center = [20.0, 30.0]
radius = 2.0

[swarm]
site = 70.0
"""

# A leader and two followers in a column (sl-column-1, 1 m apart), 0.4 m x 0.3 m robots, one wall block.
LF = """\
name = "lf-world"
dt = 0.05
t_final = 0.5

[formation]
scheme = "sl-column-1"
n_followers = 2
spacing = 1.0

[leader]
pose = [0.0, 0.0, 0.0]
segments = [[1.0, 1.0, 0.0]]

[initial]
mode = "poses"
poses = [[-1.0, 0.0, 0.0], [-2.0, 0.0, 0.0]]

[vehicles]
length = 0.4
width = 0.3

[[obstacles]]
shape = "rectangle"
center = [5.0, 3.0]
length = 1.0
width = 2.0
"""

CIRCLE = 'shape = "circle"\ncenter = [20.0, 30.0]\nradius = 2.0'
POSES = "poses = [[-40.0, -10.0, 0.0], [-40.0, 0.0, 0.0], [-40.0, 10.0, 0.0]]"
LF_POSES = "poses = [[-1.0, 0.0, 0.0], [-2.0, 0.0, 0.0]]"
SPACING = "spacing = 10.0"


def _edit(base: str, old: str, new: str) -> str:
    assert base.count(old) == 1, f"{old!r} must occur exactly once in the base text"
    return base.replace(old, new)


def _load(text: str) -> Scenario | SwarmScenario:
    """Parse, then draw the start poses as a run does (a leader-follower start is checked there)."""
    scenario = parse_scenario(text, source=SOURCE)
    Simulation(scenario, 0)
    return scenario  # type: ignore[no-any-return]


# (base, old line, new line, fragments the message must contain besides the file name)
BAD = [
    # [vehicles] sizes, swarm
    pytest.param(
        SWARM,
        "length = 3.0",
        "length = [3.0, 2.0]",
        ["vehicles.length = [3.0, 2.0]", "3"],
        id="len-list-short",
    ),
    pytest.param(
        SWARM,
        "width = 2.0",
        "width = [2.0, 2.0, 2.0, 2.0]",
        ["vehicles.width = [2.0, 2.0, 2.0, 2.0]"],
        id="width-list-long",
    ),
    pytest.param(SWARM, "length = 3.0", "length = []", ["vehicles.length = []"], id="len-list-empty"),
    pytest.param(
        SWARM, "length = 3.0", "length = -1.0", ["vehicles.length = -1.0", "> 0"], id="len-negative"
    ),
    pytest.param(SWARM, "width = 2.0", "width = 0.0", ["vehicles.width = 0.0", "> 0"], id="width-zero"),
    pytest.param(SWARM, "length = 3.0", "length = true", ["vehicles.length = true", "number"], id="len-bool"),
    pytest.param(SWARM, "length = 3.0", "length = 1e400", ["vehicles.length = inf"], id="len-1e400"),
    pytest.param(
        SWARM, "length = 3.0", "length = 2e6", ["vehicles.length = 2000000.0", "1e+06"], id="len-huge"
    ),
    pytest.param(SWARM, "length = 3.0", 'length = "big"', ['vehicles.length = "big"'], id="len-string"),
    pytest.param(
        SWARM,
        "length = 3.0",
        "length = [3.0, true, 3.0]",
        ["vehicles.length = [3.0, true, 3.0]"],
        id="len-list-bool",
    ),
    pytest.param(
        SWARM,
        "width = 2.0",
        "width = [2.0, 0.0, 2.0]",
        ["vehicles.width = [2.0, 0.0, 2.0]", "> 0"],
        id="width-list-zero",
    ),
    pytest.param(
        SWARM,
        "width = 2.0",
        "width = [2.0, -2.0, 2.0]",
        ["vehicles.width = [2.0, -2.0, 2.0]"],
        id="width-list-neg",
    ),
    pytest.param(
        SWARM,
        "width = 2.0",
        "width = [2.0, 1e400, 2.0]",
        ["vehicles.width = [2.0, inf, 2.0]"],
        id="width-list-1e400",
    ),
    # [vehicles] sizes, leader-follower (one entry per robot, leader first)
    pytest.param(
        LF,
        "length = 0.4",
        "length = [0.4, 0.4]",
        ["vehicles.length = [0.4, 0.4]", "3"],
        id="lf-len-list-short",
    ),
    pytest.param(LF, "width = 0.3", "width = 0.0", ["vehicles.width = 0.0", "> 0"], id="lf-width-zero"),
    pytest.param(LF, "length = 0.4", "length = -0.4", ["vehicles.length = -0.4"], id="lf-len-negative"),
    pytest.param(LF, "length = 0.4", "length = false", ["vehicles.length = false"], id="lf-len-bool"),
    pytest.param(LF, "width = 0.3", "width = 1e400", ["vehicles.width = inf"], id="lf-width-1e400"),
    pytest.param(
        LF,
        "width = 0.3",
        "width = [0.3, 0.3, 0.3, 0.3]",
        ["vehicles.width = [0.3, 0.3, 0.3, 0.3]"],
        id="lf-width-list-long",
    ),
    pytest.param(
        LF,
        "width = 0.3",
        "width = 0.3\ncolour = 1",
        ["vehicles.colour = 1", "unknown field"],
        id="lf-unknown-field",
    ),
    # [[obstacles]]
    pytest.param(
        SWARM,
        'shape = "circle"',
        'shape = "triangle"',
        ['obstacles[0].shape = "triangle"', "polygon"],
        id="ob-shape",
    ),
    pytest.param(SWARM, 'shape = "circle"', "shape = 3", ["obstacles[0].shape = 3"], id="ob-shape-number"),
    pytest.param(
        SWARM,
        CIRCLE,
        "center = [20.0, 30.0]\nradius = 2.0",
        ["obstacles[0].shape = (missing)"],
        id="ob-no-shape",
    ),
    pytest.param(
        SWARM,
        CIRCLE,
        'shape = "polygon"\nvertices = [[0.0, 0.0], [1.0, 0.0]]',
        ["obstacles[0].vertices = [[0.0, 0.0], [1.0, 0.0]]", "at least 3"],
        id="poly-2-points",
    ),
    pytest.param(
        SWARM, CIRCLE, 'shape = "polygon"', ["obstacles[0].vertices = (missing)"], id="poly-no-vertices"
    ),
    pytest.param(
        SWARM,
        CIRCLE,
        'shape = "polygon"\nvertices = [[0.0, 0.0], [4.0, 4.0], [4.0, 0.0], [0.0, 4.0]]',
        ["obstacles[0].vertices = [[0.0, 0.0], [4.0, 4.0], [4.0, 0.0], [0.0, 4.0]]", "cross"],
        id="poly-self-crossing",
    ),
    pytest.param(
        SWARM,
        CIRCLE,
        'shape = "polygon"\nvertices = [[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]]',
        ["obstacles[0].vertices = [[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]]", "area"],
        id="poly-zero-area",
    ),
    pytest.param(
        SWARM,
        CIRCLE,
        'shape = "polygon"\nvertices = [[0.0, 0.0], [1.0, 0.0], [1.0, true]]',
        ["obstacles[0].vertices = [[0.0, 0.0], [1.0, 0.0], [1.0, true]]"],
        id="poly-bool-coordinate",
    ),
    pytest.param(
        SWARM,
        CIRCLE,
        'shape = "polygon"\nvertices = [[0.0, 0.0], [1e400, 0.0], [1.0, 1.0]]',
        ["obstacles[0].vertices = [[0.0, 0.0], [inf, 0.0], [1.0, 1.0]]", "finite"],
        id="poly-1e400",
    ),
    pytest.param(
        SWARM, "center = [20.0, 30.0]\n", "", ["obstacles[0].center = (missing)"], id="circle-no-center"
    ),
    pytest.param(SWARM, "radius = 2.0\n", "", ["obstacles[0].radius = (missing)"], id="circle-no-radius"),
    pytest.param(
        SWARM, "radius = 2.0", "radius = 0.0", ["obstacles[0].radius = 0.0", "> 0"], id="circle-radius-zero"
    ),
    pytest.param(
        SWARM, "radius = 2.0", "radius = -2.0", ["obstacles[0].radius = -2.0"], id="circle-radius-negative"
    ),
    pytest.param(
        SWARM, "radius = 2.0", "radius = true", ["obstacles[0].radius = true"], id="circle-radius-bool"
    ),
    pytest.param(
        SWARM,
        "center = [20.0, 30.0]",
        "center = [20.0]",
        ["obstacles[0].center = [20.0]"],
        id="circle-center-1d",
    ),
    pytest.param(
        SWARM,
        "center = [20.0, 30.0]",
        "center = [2e7, 30.0]",
        ["obstacles[0].center"],
        id="circle-center-far",
    ),
    pytest.param(
        SWARM,
        "radius = 2.0",
        "radius = 2.0\nheading = 1.0",
        ["obstacles[0].heading = 1.0", "unknown field"],
        id="circle-heading",
    ),
    pytest.param(LF, "width = 2.0\n", "", ["obstacles[0].width = (missing)"], id="rect-no-width"),
    pytest.param(LF, "length = 1.0", "length = 0.0", ["obstacles[0].length = 0.0"], id="rect-length-zero"),
    pytest.param(LF, "center = [5.0, 3.0]\n", "", ["obstacles[0].center = (missing)"], id="rect-no-center"),
    pytest.param(
        LF, 'shape = "rectangle"', 'shape = "square"', ['obstacles[0].shape = "square"'], id="lf-ob-shape"
    ),
    # pattern-change lists (swarm)
    pytest.param(
        SWARM,
        SPACING,
        'spacing = 10.0\nchange_time = [10.0, 20.0]\nchange_to = ["column"]',
        ['formation.change_to = ["column"]', "same length"],
        id="change-lengths-differ",
    ),
    pytest.param(
        SWARM,
        SPACING,
        'spacing = 10.0\nchange_time = [10.0, 20.0]\nchange_to = "column"',
        ['formation.change_to = "column"', "same length"],
        id="change-list-and-scalar",
    ),
    pytest.param(
        SWARM,
        SPACING,
        "spacing = 10.0\nchange_time = []\nchange_to = []",
        ["formation.change_to = []"],
        id="change-lists-empty",
    ),
    pytest.param(
        SWARM,
        SPACING,
        'spacing = 10.0\nchange_time = [20.0, 10.0]\nchange_to = ["column", "line"]',
        ["formation.change_time = [20.0, 10.0]", "increasing"],
        id="change-times-decreasing",
    ),
    pytest.param(
        SWARM,
        SPACING,
        'spacing = 10.0\nchange_time = [10.0, 10.0]\nchange_to = ["column", "line"]',
        ["formation.change_time = [10.0, 10.0]", "increasing"],
        id="change-times-repeated",
    ),
    pytest.param(
        SWARM,
        SPACING,
        'spacing = 10.0\nchange_time = [-1.0, 10.0]\nchange_to = ["column", "line"]',
        ["formation.change_time = [-1.0, 10.0]", "> 0"],
        id="change-time-negative",
    ),
    pytest.param(
        SWARM,
        SPACING,
        'spacing = 10.0\nchange_time = [10.0, 20.0]\nchange_to = ["column", "zigzag"]',
        ['formation.change_to = ["column", "zigzag"]', '"diamond"'],
        id="change-unknown-pattern",
    ),
    pytest.param(
        SWARM,
        SPACING,
        'spacing = 10.0\nchange_time = [10.0, 20.0]\nchange_to = ["column", 3]',
        ['formation.change_to = ["column", 3]'],
        id="change-pattern-number",
    ),
    # the start-overlap check: given poses
    pytest.param(
        SWARM,
        POSES,
        "poses = [[-40.0, -10.0, 0.0], [-40.0, -8.5, 0.0], [-40.0, 10.0, 0.0]]",
        ["initial", "vehicles 0 and 1"],
        id="start-vehicles-overlap",
    ),
    pytest.param(
        SWARM,
        POSES,
        "poses = [[-40.0, -10.0, 0.0], [-40.0, 0.0, 0.0], [20.0, 28.5, 0.0]]",
        ["initial", "vehicle 2 and obstacle 0"],
        id="start-in-obstacle",
    ),
    pytest.param(
        SWARM,
        POSES,
        "poses = [[-40.0, -10.0, 0.0], [-69.5, 0.0, 0.0], [-40.0, 10.0, 0.0]]",
        ["initial", "vehicle 1 and the site border"],
        id="start-outside-site",
    ),
    pytest.param(
        LF,
        LF_POSES,
        "poses = [[-1.0, 0.0, 0.0], [-1.2, 0.1, 0.5]]",
        ["initial", "vehicles 1 and 2"],
        id="lf-start-followers-overlap",
    ),
    pytest.param(
        LF,
        LF_POSES,
        "poses = [[-0.2, 0.0, 0.0], [-2.0, 0.0, 0.0]]",
        ["initial", "vehicles 0 and 1"],
        id="lf-start-on-leader",
    ),
    pytest.param(
        LF,
        LF_POSES,
        "poses = [[-1.0, 0.0, 0.0], [5.0, 2.2, 1.0]]",
        ["initial", "vehicle 2 and obstacle 0"],
        id="lf-start-in-obstacle",
    ),
    pytest.param(
        LF,
        "pose = [0.0, 0.0, 0.0]",
        "pose = [4.6, 2.0, 0.0]",
        ["initial", "vehicle 0 and obstacle 0"],
        id="lf-leader-in-obstacle",
    ),
]
# bicycle steering has one wheelbase for every vehicle
BAD.append(
    pytest.param(
        _edit(SWARM, "length = 3.0", "length = [3.0, 2.0, 3.0]"),
        "site = 70.0",
        'site = 70.0\nsteering = "bicycle"',
        ["vehicles.length = [3.0, 2.0, 3.0]", "bicycle"],
        id="bicycle-mixed-lengths",
    )
)


def test_the_bases_are_valid() -> None:
    """The bad cases differ from valid files by one edit."""
    sw, lf = _load(SWARM), _load(LF)
    assert isinstance(sw, SwarmScenario)
    assert isinstance(lf, Scenario)


@pytest.mark.parametrize(("base", "old", "new", "fragments"), BAD)
def test_bad_input_is_a_one_line_scenario_error(base: str, old: str, new: str, fragments: list[str]) -> None:
    with pytest.raises(ScenarioError) as info:
        _load(_edit(base, old, new))
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(f"{SOURCE}: "), message
    for fragment in fragments:
        assert fragment in message, message


@pytest.mark.parametrize(("base", "old", "new", "fragments"), BAD)
def test_bad_input_through_the_cli(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    base: str,
    old: str,
    new: str,
    fragments: list[str],
) -> None:
    """``formationlab run FILE``: exit 2, one line on stderr, no traceback, nothing written (no runs/)."""
    path = tmp_path / "bad.toml"
    path.write_text(_edit(base, old, new), encoding="utf-8")
    monkeypatch.chdir(tmp_path)
    code = main(["run", str(path), "--no-plots"])
    captured = capsys.readouterr()
    assert code == 2
    lines = captured.err.splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith(f"{ERROR_PREFIX} {path}: "), lines[0]
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    assert "Traceback" not in captured.err + captured.out
    assert [p.name for p in tmp_path.iterdir()] == ["bad.toml"]  # no run folder


# --- valid input parses to the arrays of the run -----------------------------------------------------


def test_swarm_sizes_one_number_or_a_list() -> None:
    one = parse_scenario(SWARM, source=SOURCE)
    assert isinstance(one, SwarmScenario)
    np.testing.assert_array_equal(one.vehicle_footprints, [[3.0, 2.0]] * 3)
    text = _edit(SWARM, "length = 3.0", "length = [1.5, 3, 4.5]")
    text = _edit(text, "width = 2.0", "width = [1.0, 2.0, 3.0]")
    mixed = parse_scenario(text, source=SOURCE)
    assert isinstance(mixed, SwarmScenario)
    assert mixed.vehicle_footprints.shape == (3, 2)
    assert mixed.vehicle_footprints.dtype == float
    np.testing.assert_array_equal(mixed.vehicle_footprints, [[1.5, 1.0], [3.0, 2.0], [4.5, 3.0]])
    # the scalar fields are the largest vehicle (the base radius of (4.14) and the reported width)
    assert mixed.params.safety.vehicle_length == 4.5
    assert mixed.vehicle_width == 3.0


def test_leader_follower_sizes_one_number_a_list_or_points() -> None:
    one = parse_scenario(LF, source=SOURCE)
    np.testing.assert_array_equal(one.vehicle_footprints, [[0.4, 0.3]] * 3)
    text = _edit(LF, "length = 0.4", "length = [0.5, 0.4, 0.3]")
    listed = parse_scenario(text, source=SOURCE)
    np.testing.assert_array_equal(listed.vehicle_footprints, [[0.5, 0.3], [0.4, 0.3], [0.3, 0.3]])
    points = parse_scenario(_edit(LF, "[vehicles]\nlength = 0.4\nwidth = 0.3\n", ""), source=SOURCE)
    np.testing.assert_array_equal(points.vehicle_footprints, np.zeros((3, 2)))  # no [vehicles]: points


def test_obstacles_parse_to_shapes() -> None:
    text = _edit(
        SWARM,
        CIRCLE,
        CIRCLE
        + '\n\n[[obstacles]]\nshape = "rectangle"\ncenter = [10.0, -30.0]\nlength = 4.0\nwidth = 2.0\n'
        + f'heading = {math.pi / 2}\n\n[[obstacles]]\nshape = "polygon"\n'
        + "vertices = [[30, 30], [40, 30], [40, 40], [35, 32]]",
    )
    s = parse_scenario(text, source=SOURCE)
    circle, rect, poly = s.obstacles
    assert circle == Circle(20.0, 30.0, 2.0)
    assert isinstance(rect, Polygon)
    assert rect.vertices.shape == (4, 2)
    np.testing.assert_allclose(rect.vertices.mean(axis=0), [10.0, -30.0])
    # heading pi/2: the 4 m length runs along y, the 2 m width along x
    np.testing.assert_allclose(np.ptp(rect.vertices, axis=0), [2.0, 4.0], atol=1e-12)
    assert isinstance(poly, Polygon)
    np.testing.assert_array_equal(poly.vertices, [[30, 30], [40, 30], [40, 40], [35, 32]])  # a concave one
    for ob in s.obstacles:  # what a run stores reads back as the same shape
        back = obstacle_from_dict(json.loads(json.dumps(ob.as_dict())))
        if isinstance(ob, Polygon):
            assert isinstance(back, Polygon)
            np.testing.assert_array_equal(back.vertices, ob.vertices)
        else:
            assert back == ob


def test_leader_follower_obstacles_parse() -> None:
    s = parse_scenario(LF, source=SOURCE)
    (wall,) = s.obstacles
    assert isinstance(wall, Polygon)
    np.testing.assert_allclose(
        np.sort(wall.vertices, axis=0), [[4.5, 2.0], [4.5, 2.0], [5.5, 4.0], [5.5, 4.0]]
    )


def test_change_lists_give_every_pattern_change() -> None:
    text = _edit(
        SWARM, SPACING, 'spacing = 10.0\nchange_time = [10.0, 25.5]\nchange_to = ["column", "wedge"]'
    )
    s = parse_scenario(text, source=SOURCE)
    f = s.formation
    assert f.change_time == 10.0
    assert f.new_slots is not None
    np.testing.assert_array_equal(f.new_slots, pattern_slots("column", 3, 10.0))
    assert len(f.later) == 1
    assert f.later[0][0] == 25.5
    np.testing.assert_array_equal(f.later[0][1], pattern_slots("wedge", 3, 10.0))
    assert f.change_times == (10.0, 25.5)
    one = parse_scenario(
        _edit(SWARM, SPACING, 'spacing = 10.0\nchange_time = 10.0\nchange_to = "column"'), source=SOURCE
    )
    assert one.formation.change_times == (10.0,)
    assert one.formation.later == ()


def test_a_clear_start_next_to_an_obstacle_is_accepted() -> None:
    """The check is exact: 0.1 m from the circle and from the site border is fine."""
    # vehicle 2 (3 m x 2 m, heading 0) with its top edge 0.1 m below the circle (centre y 30, radius 2)
    text = _edit(SWARM, POSES, "poses = [[-40.0, -10.0, 0.0], [-68.4, 0.0, 0.0], [20.0, 26.9, 0.0]]")
    s = _load(text)
    assert isinstance(s, SwarmScenario)


# --- per-vehicle sizes reach the run -----------------------------------------------------------------


def test_footprints_are_recorded_in_result_npz(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    swarm = _edit(SWARM, "length = 3.0", "length = [1.5, 3.0, 4.5]")
    swarm = _edit(swarm, "width = 2.0", "width = [1.0, 2.0, 3.0]")
    lf = _edit(LF, "length = 0.4", "length = [0.5, 0.4, 0.3]")
    lf = _edit(lf, "width = 0.3", "width = [0.35, 0.3, 0.25]")
    cases = [
        ("swarm", swarm, [[1.5, 1.0], [3.0, 2.0], [4.5, 3.0]], "0.5"),
        ("lf", lf, [[0.5, 0.35], [0.4, 0.3], [0.3, 0.25]], "0.1"),
    ]
    for tag, text, expected, t_final in cases:
        path = tmp_path / f"{tag}.toml"
        path.write_text(text, encoding="utf-8")
        out = tmp_path / f"run-{tag}"
        assert main(["run", str(path), "--out", str(out), "--no-plots", "--t-final", t_final]) == 0
        capsys.readouterr()
        with np.load(out / "result.npz", allow_pickle=False) as data:
            np.testing.assert_array_equal(data["footprints"], expected)


def test_freeze_radius_uses_each_pairs_lengths() -> None:
    """(4.14) for vehicles of different sizes: radius ``s_safe (L_i + L_j) / 2``. Robot 0 looks along +x at
    robot 1 (small) and robot 2 (large), both 6 m ahead."""
    poses = np.array([[0.0, 0.0, 0.0], [6.0, 0.5, 0.0], [6.0, -0.5, 0.0]])
    lengths = np.array([1.5, 1.5, 4.5])
    prm = SafetyParams(vehicle_length=4.5, s_safe=2.5, k_f=0.0)
    f = np.zeros(3)
    block = blocking_pairs(poses, f, prm, lengths)
    assert not block[0, 1]  # 2.5 * (1.5 + 1.5) / 2 = 3.75 m < 6 m
    assert block[0, 2]  # 2.5 * (1.5 + 4.5) / 2 = 7.5 m > 6 m
    assert blocking_pairs(poses, f, prm)[0, 1]  # with one length for all (the largest): 11.25 m
    same = blocking_pairs(poses, f, prm, np.full(3, 4.5))
    np.testing.assert_array_equal(same, blocking_pairs(poses, f, prm))  # equal lengths: (4.14) exactly
    # the large-group path (k-d tree, more than 64 robots) gives the same pairs
    far = np.column_stack([np.arange(70) * 100.0 + 1000.0, np.zeros(70), np.zeros(70)])
    big = blocking_pairs(
        np.vstack([poses, far]), np.zeros(73), prm, np.concatenate([lengths, np.full(70, 1.5)])
    )
    np.testing.assert_array_equal(big[:3, :3], block)


def test_the_swarm_freeze_filter_reads_the_lengths_of_the_footprints() -> None:
    text = _edit(SWARM, "length = 3.0", "length = [1.5, 1.5, 4.5]")
    s = parse_scenario(text, source=SOURCE)
    assert isinstance(s, SwarmScenario)
    filt = freeze_filter(s.params)
    filt.reset(3)
    poses = np.array([[0.0, 0.0, 0.0], [6.0, 0.5, 0.0], [-30.0, 30.0, 0.0]])
    nominal = np.array([[1.0, 0.0], [1.0, 0.0], [1.0, 0.0]])
    small = filt.filter(0.0, poses, nominal, SafetyContext(s.vehicle_footprints, np.zeros(3)))
    assert not small.frozen[0]  # the two small vehicles: 3.75 m, robot 1 is 6 m ahead
    filt.reset(3)
    swapped = poses[[0, 2, 1]]  # now the 4.5 m vehicle is 6 m ahead of robot 0
    large = filt.filter(0.0, swapped, nominal, SafetyContext(s.vehicle_footprints, np.zeros(3)))
    assert large.frozen[0]


def test_overlap_steps_use_each_pairs_sizes() -> None:
    """Vehicles 0 and 1 are 3.5 m apart along their length: 3 m + 3 m long do not overlap, 3 m + 4.5 m
    do. A large vehicle far away must not make the small pair count."""
    poses = np.array([[[0.0, 0.0, 0.0], [3.5, 0.0, 0.0], [100.0, 0.0, 0.0]]])
    small = np.array([[3.0, 2.0], [3.0, 2.0], [4.5, 3.0]])
    large = np.array([[3.0, 2.0], [4.5, 3.0], [4.5, 3.0]])
    assert overlap_steps(poses, small) == 0
    assert overlap_steps(poses, large) == 1
    # the larger vehicle first: the same
    assert overlap_steps(poses, large[[1, 0, 2]]) == 1
    # two samples, the pair overlapping only in the second
    two = np.concatenate([poses, poses], axis=0)
    two[0, 1, 0] = 3.9
    assert overlap_steps(two, large) == 1
    # points (zero size) never overlap
    assert overlap_steps(poses, np.zeros((3, 2))) == 0
