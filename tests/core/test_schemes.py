import numpy as np
import pytest

from formationlab.core.formations import SCHEMES, Formation, build_scheme, formation_from_rows
from formationlab.scenarios import load_scenario
from formationlab.sim.simulation import Simulation

# Spec 4.4, column "slot of follower j (lon, lat-left)", written out for four followers (spacing 1).
J = np.arange(1, 5)
ABREAST_LEFT = np.column_stack([0 * J, J])
ABREAST_RIGHT = np.column_stack([0 * J, -J])
COLUMN = np.column_stack([-J, 0 * J])
WEDGE = np.array([[-1, 1], [-1, -1], [-2, 2], [-2, -2]])
DIAMOND = np.array([[-1, 1], [-1, -1], [-2, 0], [-1, 0]])

SPEC_SLOTS = {
    "sl-line-1": ABREAST_LEFT,
    "sl-line-2": ABREAST_LEFT,
    "sl-column-1": COLUMN,
    "sl-column-2": COLUMN,
    "ml-line": ABREAST_LEFT,
    "ml-column": COLUMN,
    "line-right": ABREAST_RIGHT,
    "line-left": ABREAST_LEFT,
    "wedge": WEDGE,
    "diamond": DIAMOND,
}


def _in_leader_frame(poses):
    """Follower positions relative to the leader, in (longitudinal, lateral-left) coordinates."""
    lead = poses[0]
    d = poses[1:, :2] - lead[:2]
    c, s = np.cos(lead[2]), np.sin(lead[2])
    return np.column_stack([d[:, 0] * c + d[:, 1] * s, -d[:, 0] * s + d[:, 1] * c])


@pytest.mark.parametrize("name", list(SPEC_SLOTS))
def test_slot_formula_matches_spec_table(name):
    form = load_scenario(name).formation
    np.testing.assert_allclose(form.slots()[1:], SPEC_SLOTS[name], atol=1e-12)


@pytest.mark.parametrize(("tree", "flat"), [("wedge-tree", WEDGE), ("diamond-tree", DIAMOND)])
def test_tree_variants_have_the_same_slots(tree, flat):
    form = build_scheme(tree, 4)
    np.testing.assert_allclose(form.slots()[1:], flat, atol=1e-12)
    assert len(form.levels) == 2
    assert np.all(form.offsets[1:, 2] == 2.0)


@pytest.mark.parametrize("name", list(SPEC_SLOTS))
def test_every_scheme_converges_to_its_slots(name):
    """Spec 4.4's check: 20 s straight, 90 deg left at 0.1 rad/s, straight to 80 s, from jittered starts."""
    res = Simulation(load_scenario(name), 11).run()
    measured = _in_leader_frame(res.poses[-1])
    # The single-leader columns keep a slow zero-dynamics transient (rate v_i / L_j, theory §4.4 reports
    # 2.2e-3 and 1.2e-2 m); all other schemes converge to well under a millimetre.
    tol = 2e-2 if name.startswith("sl-column") else 1e-3
    np.testing.assert_allclose(measured, SPEC_SLOTS[name], atol=tol)
    assert np.nanmax(res.position_error[-1]) < 1e-3


def test_scheme_spacing_scales_slots():
    form = build_scheme("wedge", 4, spacing=2.5)
    np.testing.assert_allclose(form.slots()[1:], 2.5 * WEDGE)


def test_custom_tree_slots_accumulate():
    form = formation_from_rows(parent=[0, 1, 1], offsets=[[1, 0, 2, 1], [0, 0, 1, 0], [1, 2, 1, 0]])
    np.testing.assert_allclose(form.slots(), [[0, 0], [-1, -1], [-2, -1], [-1, 1]])
    assert [lvl.tolist() for lvl in form.levels] == [[1], [2, 3]]


@pytest.mark.parametrize(
    ("parent", "match"),
    [([-1, 1], "earlier robot"), ([0, 0], "parent -1"), ([-1, -1], "earlier robot")],
)
def test_formation_rejects_bad_trees(parent, match):
    off = np.array([[np.nan] * 4, [1.0, 0.0, 1.0, 0.0]])
    with pytest.raises(ValueError, match=match):
        Formation(parent=np.array(parent), offsets=off)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"name": "star"}, "unknown scheme"),
        ({"name": "star"}, 'scheme = "custom"'),
        ({"name": "ml-line", "n_followers": 0}, "n_followers"),
        ({"name": "ml-line", "spacing": 0.0}, "spacing"),
        ({"name": "ml-line", "side": "up"}, "side"),
    ],
)
def test_build_scheme_rejects_bad_arguments(kwargs, match):
    args = {"n_followers": 4, **kwargs}
    name = args.pop("name")
    with pytest.raises(ValueError, match=match):
        build_scheme(name, **args)


def test_every_scheme_builds():
    for name in SCHEMES:
        form = build_scheme(name, 4)
        assert form.n_robots == 5
        assert np.all(form.offsets[1:, 2] > 0)


#: The patterns of any size: slot of follower j (lon, lat-left) from its rank k = ceil(j / 2) and side.
def _rank_side(n):
    j = np.arange(1, n + 1)
    return (j + 1) // 2, np.where(j % 2 == 1, 1, -1)


def _pattern_slots(name, n):
    k, s = _rank_side(n)
    if name in ("wedge", "wedge-tree"):
        return np.column_stack([-k, s * k])
    if name == "line":
        return np.column_stack([0 * k, s * k])
    if name == "column":
        return np.column_stack([-np.arange(1, n + 1), 0 * k])
    # diamonds: block b behind the one ahead by 2 (its rear vertex), corners (-1, +-1), (-2, 0), (-1, 0)
    b, i = np.divmod(np.arange(n), 4)
    corner = np.array([[-1, 1], [-1, -1], [-2, 0], [-1, 0]])[i]
    return corner + np.column_stack([-2 * b, 0 * b])


PATTERNS = ("wedge", "wedge-tree", "diamond", "diamond-tree", "line", "column")


@pytest.mark.parametrize("name", PATTERNS)
@pytest.mark.parametrize("n", [1, 2, 3, 5, 12, 49])
def test_patterns_of_any_size_have_their_slots(name, n):
    form = build_scheme(name, n)
    np.testing.assert_allclose(form.slots()[1:], _pattern_slots(name, n), atol=1e-12)
    slots = form.slots()
    gaps = np.linalg.norm(slots[:, None] - slots[None], axis=-1) + np.eye(n + 1) * 9
    assert gaps.min() >= 1.0 - 1e-12  # no two slots closer than the spacing
    assert np.all(form.offsets[1:, 2] <= 3.0)  # a tree of local rows: L stays small for any n


def test_four_follower_wedge_and_diamond_keep_their_tables():
    """The five-robot tables of docs/theory.md §4.4, row by row (the reference runs depend on them)."""
    w = build_scheme("wedge", 4)
    assert w.parent.tolist() == [-1, 0, 0, 0, 0]
    np.testing.assert_array_equal(w.offsets[1:], [[1, 0, 2, -1], [1, 0, 2, 1], [1, 0, 3, -2], [1, 0, 3, 2]])
    dm = build_scheme("diamond", 4)
    assert dm.parent.tolist() == [-1, 0, 0, 0, 0]
    np.testing.assert_array_equal(dm.offsets[1:], [[1, 0, 2, -1], [1, 0, 2, 1], [1, 0, 3, 0], [1, 0, 2, 0]])


@pytest.mark.parametrize("name", ["wedge", "diamond", "line", "column"])
def test_a_twelve_follower_pattern_converges(name):
    scenario = load_scenario("wedge", overrides={"formation.scheme": name, "formation.n_followers": 12})
    res = Simulation(scenario, 3).run()
    np.testing.assert_allclose(_in_leader_frame(res.poses[-1]), _pattern_slots(name, 12), atol=1e-3)
