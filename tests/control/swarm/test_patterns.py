"""Every pattern forms (docs/swarm-control.md, "Patterns beyond the line and the wedge").

Slot speeds that keep the slots apart, slot swaps of robots frozen behind a blocker on their way, the
close-range block, and the scaling of the region, site and duration with the group.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from formationlab.control.safety.freeze import SafetyParams, blocking_pairs
from formationlab.control.swarm import kernel as _swarm_kernel
from formationlab.control.swarm.controller import MovingFormation, SwarmParams, pattern_slots, slot_speeds
from formationlab.experiments.runner import run_scenario
from formationlab.scenarios import SITE_MARGIN, ScenarioError, load_scenario, size_scale

REGIONS = {
    "left": ([-68.0, -45.0], [-30.0, 30.0]),
    "top-left": ([-68.0, -35.0], [35.0, 68.0]),
    "bottom-left": ([-68.0, -35.0], [-68.0, -35.0]),
    "everywhere": ([-68.0, 68.0], [-68.0, 68.0]),
}


def _min_slot_gap(formation: MovingFormation, t: float) -> float:
    s = formation.at(t)
    d = np.hypot(*(s[:, None, :] - s[None, :, :]).transpose(2, 0, 1))
    return float(d[np.triu_indices(len(s), 1)].min())


# --- slot speeds ------------------------------------------------------------------------------------


@pytest.mark.parametrize("pattern", ["line", "wedge"])
@pytest.mark.parametrize("m", [2, 7, 12, 20, 50])
def test_lateral_profile_is_the_chapters_for_line_and_wedge(pattern: str, m: int) -> None:
    slots = pattern_slots(pattern, m)
    np.testing.assert_array_equal(slot_speeds(slots, 0.40, 0.55), np.linspace(0.40, 0.55, m))


@pytest.mark.parametrize("pattern", ["column", "diamond"])
def test_index_profile_drives_slots_into_each_other_and_the_lateral_one_does_not(pattern: str) -> None:
    slots = pattern_slots(pattern, 7)
    gap0 = _min_slot_gap(MovingFormation(slots, slot_speeds(slots, 0.4, 0.55, "lateral")), 0.0)
    assert gap0 == pytest.approx(10.0)
    chapter = MovingFormation(slots, slot_speeds(slots, 0.4, 0.55, "index"))
    lateral = MovingFormation(slots, slot_speeds(slots, 0.4, 0.55, "lateral"))
    # the chapter's profile: a slower slot 10 m ahead of a faster one on the same row
    assert _min_slot_gap(chapter, 120.0) < 7.5  # inside the freeze radius s_safe L_v
    for t in (0.0, 120.0, 1000.0):
        assert _min_slot_gap(lateral, t) >= gap0 - 1e-9


def test_lateral_profile_rows_share_a_speed() -> None:
    slots = pattern_slots("diamond", 13)
    v = slot_speeds(slots, 0.4, 0.55)
    for y in np.unique(slots[:, 1]):
        assert np.ptp(v[slots[:, 1] == y]) == 0.0
    assert v[np.argmax(slots[:, 1])] == 0.4
    assert v[np.argmin(slots[:, 1])] == pytest.approx(0.55)
    np.testing.assert_allclose(slot_speeds(pattern_slots("column", 5), 0.4, 0.55), np.full(5, 0.475))
    np.testing.assert_allclose(slot_speeds(slots, 0.4, 0.55, "uniform"), np.full(13, 0.475))
    with pytest.raises(ValueError, match="speed profile 'fast'"):
        slot_speeds(slots, 0.4, 0.55, "fast")


def test_scenario_speed_profile_field() -> None:
    col = load_scenario("fig5.8a", overrides={"formation.pattern": "column"})
    np.testing.assert_allclose(col.formation.speeds, np.full(7, 0.475))
    printed = load_scenario(
        "fig5.8a", overrides={"formation.pattern": "column", "formation.speed_profile": "index"}
    )
    np.testing.assert_array_equal(printed.formation.speeds, np.linspace(0.4, 0.55, 7))
    with pytest.raises(ScenarioError, match=r"formation\.speed_profile"):
        load_scenario("fig5.8a", overrides={"formation.speed_profile": "fast"})


# --- the close-range block ------------------------------------------------------------------------------


def test_close_range_blocks_a_side_by_side_pair_that_the_cone_misses() -> None:
    # Measured in a column run: two robots 2.6 m apart, each at 68-78 degrees off the other's heading.
    poses = np.array([[-51.01, -6.95, 0.56], [-48.89, -8.49, 1.15]])
    chapter = blocking_pairs(poses, np.zeros(2), SafetyParams())
    assert not chapter.any()
    close = blocking_pairs(poses, np.zeros(2), SafetyParams(close_range=5.0))
    assert close[0, 1]
    assert close[1, 0]  # a mutual pair: a dead-lock, released by reversing
    behind = np.array([[0.0, 0.0, 0.0], [-3.0, 0.0, 0.0]])  # robot 1 directly behind robot 0
    assert blocking_pairs(behind, np.zeros(2), SafetyParams(close_range=5.0)).tolist() == [
        [False, False],
        [True, False],
    ]


@pytest.mark.parametrize("m", [9, 65, 200])  # the dense check and the k-d tree
def test_close_range_dense_and_tree_agree_with_a_pairwise_reference(m: int) -> None:
    rng = np.random.default_rng(m)
    poses = np.column_stack([rng.uniform(-15, 15, (m, 2)) * math.sqrt(m / 9), rng.uniform(-np.pi, np.pi, m)])
    prm = SafetyParams(close_range=6.0, s_safe=0.5)  # the close range reaches beyond the cone's radius
    got = blocking_pairs(poses, np.zeros(m), prm)
    ref = np.zeros((m, m), dtype=bool)
    for i in range(m):
        for j in range(m):
            if i == j:
                continue
            dx, dy = poses[j, :2] - poses[i, :2]
            d = math.hypot(dx, dy)
            b = abs(math.remainder(math.atan2(dy, dx) - poses[i, 2], 2 * math.pi))
            ref[i, j] = (d < 1.5 and b < math.pi / 3) or (d < 6.0 and b < math.pi / 2)
    assert (got == ref).all()


# --- slot swaps -------------------------------------------------------------------------------------------


def test_a_robot_stuck_behind_one_on_its_slot_swaps_slots(swarm_controller: Callable[..., Any]) -> None:
    # Robot 0 sits on slot 1 at (-10, 0); robot 1, 8 m behind it, must get to slot 0 at (0, 0).
    poses = np.array([[-10.0, 0.0, 0.0], [-18.0, 0.0, 0.0]])
    slots = [[0.0, 0.0], [-10.0, 0.0]]
    for steps, swapped in ((0, False), (3, True)):
        prm = SwarmParams(swap_steps=steps)
        ctrl, _ = swarm_controller(prm, slots, assignment="given")
        ctrl.reset(poses)
        ctrl.slot_of = np.array([1, 0])
        events = []
        for k in range(6):
            _, rec = ctrl.step(k * prm.dt, poses)  # the robots are kept where they are
            if not events:
                assert rec.frozen[1]  # robot 1 is held behind robot 0
            events += [e for e in rec.events if e.kind == "swap"]
        assert bool(events) == swapped
        if swapped:
            assert [(e.t, e.robots) for e in events] == [(2 * prm.dt, (1, 0))]  # after 3 frozen steps
            assert ctrl.slot_of.tolist() == [0, 1]  # and it does not swap back
        else:
            assert ctrl.slot_of.tolist() == [1, 0]


def test_no_swap_when_the_blocker_is_not_on_the_way(swarm_controller: Callable[..., Any]) -> None:
    # Robot 1 is frozen by robot 0, but its slot lies behind it: robot 0 is farther from it.
    poses = np.array([[-10.0, 0.0, 0.0], [-18.0, 0.0, 0.0]])
    prm = SwarmParams(swap_steps=1)
    ctrl, _ = swarm_controller(prm, [[0.0, 0.0], [-40.0, 0.0]], assignment="given")
    ctrl.reset(poses)
    for k in range(4):
        _, rec = ctrl.step(k * prm.dt, poses)
        assert not [e for e in rec.events if e.kind == "swap"]
    assert ctrl.slot_of.tolist() == [0, 1]


def test_swap_settings_are_checked() -> None:
    with pytest.raises(ValueError, match="swap_steps"):
        SwarmParams(swap_steps=-1)
    with pytest.raises(ScenarioError, match=r"swarm\.swap_steps"):
        load_scenario("fig5.8a", overrides={"swarm.swap_steps": -2})


# --- size scaling -------------------------------------------------------------------------------------------


def test_size_scale() -> None:
    assert size_scale(7, pattern_slots("line", 7)) == 1.0
    assert size_scale(7, pattern_slots("diamond", 7)) == 1.0
    assert size_scale(12, pattern_slots("line", 12)) == pytest.approx(110 / 60)
    assert size_scale(50, pattern_slots("diamond", 50)) == pytest.approx(250 / 60)
    grid = np.array([[-10.0 * (f // 8), 10.0 * (f % 8)] for f in range(50)])
    assert size_scale(50, grid) == pytest.approx(math.sqrt(50 / 7))


def test_a_larger_group_gets_a_larger_region_site_and_time() -> None:
    sc = load_scenario("fig5.8a", overrides={"vehicles.count": 20})
    k = 190 / 60
    assert sc.site == pytest.approx(85 * k)  # the built-in border at 85 m, scaled
    assert sc.t_final == pytest.approx(120 * k)
    np.testing.assert_allclose(sc.region, np.array([-68.0, -45.0, -30.0, 30.0]) * k)
    with pytest.raises(ScenarioError, match=r"swarm.site = 85.0: the slots .* reach 96.8 m"):
        load_scenario("fig5.8a", overrides={"vehicles.count": 20, "scale": 1})  # a 190 m line in 170 m
    fixed = load_scenario("fig5.8a", overrides={"vehicles.count": 20, "scale": 1, "swarm.site": 100.0})
    assert (fixed.site, fixed.t_final, fixed.region) == (100.0, 120.0, (-68.0, -45.0, -30.0, 30.0))
    with pytest.raises(ScenarioError, match="scale"):
        load_scenario("fig5.8a", overrides={"scale": "big"})
    with pytest.raises(ScenarioError, match="scale"):
        load_scenario("fig5.8a", overrides={"scale": 1e6, "vehicles.count": 50})


def test_the_auto_scaled_site_contains_a_deep_formation() -> None:
    """A 20-vehicle diamond is 100 m deep along x: 85 m x k alone would not hold its slots by t_final."""
    k = math.sqrt(20 / 7)
    sc = load_scenario("fig5.8a", overrides={"vehicles.count": 20, "formation.pattern": "diamond"})
    assert sc.t_final == pytest.approx(120 * k)
    rho = 0.5 * math.hypot(3.0, 2.0)
    reach = max(float(np.abs(sc.formation.at(t)).max()) for t in np.linspace(0, sc.t_final, 241)) + rho
    assert sc.site == pytest.approx(reach + SITE_MARGIN)
    assert sc.site > 85 * k + 5
    # the same factor given by hand keeps the file's site, scaled, and that cannot hold the slots
    with pytest.raises(ScenarioError, match=r"swarm\.site = .*: the slots"):
        load_scenario("fig5.8a", overrides={"vehicles.count": 20, "formation.pattern": "diamond", "scale": k})


# --- whole runs ---------------------------------------------------------------------------------------------


def _grid(m: int) -> list[list[float]]:
    cols = math.ceil(math.sqrt(m))
    return [[-10.0 * (f // cols), 10.0 * ((cols - 1) / 2 - f % cols)] for f in range(m)]


def _case(pattern: str, m: int, region: str) -> dict[str, Any]:
    """``fig5.8a`` with ``m`` vehicles from a region given for 7, scaled here (an override is not)."""
    xr, yr = REGIONS[region]
    k = size_scale(m, np.asarray(_grid(m)) if pattern == "grid" else pattern_slots(pattern, m, 10.0))
    ov: dict[str, Any] = {
        "vehicles.count": m,
        "initial.x": [k * v for v in xr],
        "initial.y": [k * v for v in yr],
    }
    if pattern == "grid":
        ov.update({"formation.pattern": "custom", "formation.points": _grid(m)})
    else:
        ov["formation.pattern"] = pattern
    return ov


RUNS = [
    *[("column", 7, r, s) for r in REGIONS for s in (11, 12)],
    *[("diamond", 7, r, s) for r in REGIONS for s in (11, 12)],
    *[("grid", 12, r, 13) for r in REGIONS],
    *[("line", 20, r, 14) for r in REGIONS],
]


@pytest.mark.slow
@pytest.mark.parametrize(("pattern", "m", "region", "seed"), RUNS)
def test_pattern_establishes(pattern: str, m: int, region: str, seed: int) -> None:
    result, summary = run_scenario(load_scenario("fig5.8a", overrides=_case(pattern, m, region)), rng=seed)
    assert summary["n_robots"] == m
    assert summary["establishment_time"] is not None
    # not compared with lower_bound_time: that bound assumes the first assignment, which a swap changes
    assert summary["mean_error_last_30s"] < 0.2
    assert sorted(result["assignment"].tolist()) == list(range(m))  # swaps keep one robot per slot
    assert summary["overlaps"] == 0  # the hard guard, always on


#: Column and diamond of 12 and 20 vehicles from the four regions, one seed each (not the seeds of the
#: table in docs/swarm-control.md, section 9), each run cut to a t_final [s] some 25 % above the latest
#: establishment measured for that pattern and size there (the scaled durations are 220, 157, 380 and
#: 202.75 s), so that a run that forms late fails here too.
FAST_RUNS = {
    ("column", 12): (21, 160.0),
    ("diamond", 12): (22, 140.0),
    ("column", 20): (23, 260.0),
    ("diamond", 20): (24, 180.0),
}
_NUMBA = {"swarm.backend": "numba"} if _swarm_kernel.available() else {}  # same runs, faster


@pytest.mark.parametrize("region", list(REGIONS))
@pytest.mark.parametrize(("pattern", "m"), list(FAST_RUNS))
def test_column_and_diamond_of_12_and_20_establish(pattern: str, m: int, region: str) -> None:
    seed, t_final = FAST_RUNS[(pattern, m)]
    sc = load_scenario("fig5.8a", overrides={**_case(pattern, m, region), **_NUMBA})
    assert t_final < sc.t_final  # the scaled duration would leave more time
    result, summary = run_scenario(sc, rng=seed, t_final=t_final)
    assert summary["n_robots"] == m
    assert summary["establishment_time"] is not None
    assert summary["overlaps"] == 0
    assert sorted(result["assignment"].tolist()) == list(range(m))  # swaps keep one robot per slot


def test_column_of_12_without_the_additions_does_not_establish() -> None:
    """The setting that makes the test above fail: the chapter's slot speeds, no swaps, no close range."""
    seed, t_final = FAST_RUNS[("column", 12)]
    chapter = {"formation.speed_profile": "index", "swarm.swap_steps": 0, "swarm.close_range": 0.0}
    sc = load_scenario("fig5.8a", overrides={**_case("column", 12, "left"), **_NUMBA, **chapter})
    _, summary = run_scenario(sc, rng=seed, t_final=t_final)
    assert summary["establishment_time"] is None


def test_diamond_of_20_with_the_old_swap_tolerance_does_not_establish() -> None:
    """With swaps limited to 3 m of growth the convoy on the diamond's x-arm stays stuck at its cross."""
    seed, t_final = FAST_RUNS[("diamond", 20)]
    ov = {**_case("diamond", 20, "top-left"), **_NUMBA, "swarm.swap_tolerance": 3.0}
    _, summary = run_scenario(load_scenario("fig5.8a", overrides=ov), rng=seed, t_final=t_final)
    assert summary["establishment_time"] is None


@pytest.mark.slow
def test_column_without_the_additions_never_forms() -> None:
    """The chapter's rules alone: slots at different speeds along the column, no swaps."""
    chapter = {"formation.speed_profile": "index", "swarm.swap_steps": 0, "swarm.close_range": 0.0}
    ov = {**_case("column", 7, "left"), **chapter}
    _, summary = run_scenario(load_scenario("fig5.8a", overrides=ov), rng=11)
    assert summary["establishment_time"] is None
    assert summary["freezes"] > 100


@pytest.mark.parametrize("m", [1, 2, 7, 10, 1000])
def test_grid_pattern_is_a_centred_square_grid(m: int) -> None:
    slots = pattern_slots("grid", m, 10.0)
    k = math.ceil(math.sqrt(m))
    assert slots.shape == (m, 2)
    np.testing.assert_allclose(0.5 * (slots.min(axis=0) + slots.max(axis=0)), 0.0, atol=1e-9)
    assert len({tuple(p) for p in slots.round(9)}) == m  # distinct slots
    assert len(np.unique(slots[:, 0])) == min(k, m)  # k columns
    assert len(np.unique(slots[:, 1])) == math.ceil(m / k)  # rows from the top down
    if m > 1:
        d = np.hypot(*(slots[:, None] - slots[None]).transpose(2, 0, 1))
        np.fill_diagonal(d, np.inf)
        assert d.min() == pytest.approx(10.0)


def test_large_builtins_fit_their_site() -> None:
    import formationlab as fl

    for name, n in (("swarm-1k", 1000), ("swarm-10k", 10_000)):
        s = fl.load_scenario(name)
        assert s.n_vehicles == n
        slots = s.formation.at(s.t_final)
        assert np.abs(slots).max() < s.site - 5.0  # the grid stays inside the site for the whole run
        assert max(abs(v) for v in s.region) < s.site - 5.0


@pytest.mark.slow
def test_swarm_1k_establishes_its_grid_near_the_lower_bound() -> None:
    """The built-in swarm-1k as shipped: formed within 1.2 x its lower bound, no overlap, every claim passing.

    With the chapter's aim, the Hungarian assignment, no minimum release and k_f = 0.05 the same file forms
    at 1.96 x the bound (163.25 s against 83.25 s, docs/swarm-control.md section 9).
    """
    import formationlab as fl

    scenario = fl.load_scenario("swarm-1k")
    _, summary = fl.run_scenario(scenario)
    assert summary["overlaps"] == 0
    assert summary["duplicate_slots"] == 0
    assert summary["establishment_time"] is not None
    assert summary["establishment_ratio"] <= 1.2
    assert all(c["passed"] for c in summary["claims"])
