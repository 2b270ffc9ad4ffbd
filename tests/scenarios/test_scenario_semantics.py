"""What a scenario file means: its name, what ``scale`` multiplies, what an override keeps, a tree's slots."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from formationlab.cli import main
from formationlab.scenarios import ScenarioError, builtin_names, builtin_text, load_scenario, parse_scenario

ERROR = "formationlab: error:"


def _main(capsys: pytest.CaptureFixture[str], *argv: str | Path) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


# --- own names ------------------------------------------------------------------------------------------


def test_an_exported_and_edited_scenario_runs_under_its_own_name(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from formationlab import load_result
    from formationlab.viz.plots import plot_trajectories

    monkeypatch.chdir(tmp_path)
    builtin_run = ("run", "fig5.1a", "--t-final", "1", "--no-plots", "--out", Path("runs", "fig5.1a-s1"))
    assert _main(capsys, *builtin_run)[0] == 0
    code, exported, _ = _main(capsys, "export", "fig5.1a")
    assert code == 0
    assert "\nname = " not in exported  # only a commented one
    assert not exported.startswith("name = ")
    assert exported.count("tolerance = 0.05") == 1
    edited = exported.replace("tolerance = 0.05", "tolerance = 0.1\nt_final = 1.0")
    Path("mine.toml").write_text(edited, encoding="utf-8")
    code, _, err = _main(capsys, "run", "mine.toml", "--no-plots")
    assert code == 0, err  # not refused because runs/fig5.1a-s1 holds the built-in's run
    folder = tmp_path / "runs" / "mine-s1"
    summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    assert summary["scenario"] == "mine"
    assert summary["tolerance"] == 0.1
    ax = plot_trajectories(load_result(folder))
    assert ax.get_title().startswith("mine: ")


def test_builtins_keep_their_names_and_a_name_line_still_names_a_file(tmp_path: Path) -> None:
    for name in builtin_names():
        assert load_scenario(name).name == name
        assert f'# name = "{name}"' in builtin_text(name)
    path = tmp_path / "mine.toml"
    path.write_text(builtin_text("sl-line-2").replace('# name = "sl-line-2"', 'name = "chosen"'), "utf-8")
    assert load_scenario(path).name == "chosen"
    path.write_text(builtin_text("sl-line-2"), "utf-8")
    assert load_scenario(path).name == "mine"


# --- scale and overrides --------------------------------------------------------------------------------


def test_builtins_are_not_scaled() -> None:
    for name in builtin_names():
        s = load_scenario(name)
        if hasattr(s, "scaled"):
            assert (s.scaled, s.scale) == ("", 1.0), name


def test_a_larger_group_scales_the_files_sizes_and_says_so() -> None:
    s = load_scenario("fig5.8a", overrides={"vehicles.count": 50})
    k = 50 / 7 * 1.0
    assert s.scale == pytest.approx(max(k**0.5, 490 / 60))
    assert s.t_final == pytest.approx(120 * s.scale)
    assert s.region == pytest.approx(tuple(s.scale * v for v in (-68.0, -45.0, -30.0, 30.0)))
    assert "\n" not in s.scaled
    assert s.scaled.startswith(
        'fig5.8a: scaled by 8.17 for 50 vehicles (scale = "auto"): t_final 120 -> 980 s'
    )
    assert "start region x [-68, -45] -> [-555.3, -367.5] m" in s.scaled
    assert "site 85 -> 694.2 m" in s.scaled
    assert "set scale = 1" in s.scaled


@pytest.mark.parametrize(
    ("given", "field"),
    [
        ({"initial.x": [-300.0, -100.0]}, "x"),
        ({"initial.y": [-50.0, 50.0]}, "y"),
        ({"t_final": 500.0}, "t_final"),
        ({"swarm.site": 900.0}, "site"),
        ({"initial": {"x": [-300.0, -100.0], "y": [-50.0, 50.0]}}, "region"),
    ],
)
def test_a_value_given_by_an_override_is_never_scaled(given: dict[str, object], field: str) -> None:
    s = load_scenario("fig5.8a", overrides={"vehicles.count": 50, **given})
    scaled = load_scenario("fig5.8a", overrides={"vehicles.count": 50})
    x, y = list(s.region[:2]), list(s.region[2:])
    kept = {
        "x": x == given.get("initial.x"),
        "y": y == given.get("initial.y"),
        "t_final": s.t_final == given.get("t_final"),
        "site": s.site == given.get("swarm.site"),
        "region": (x, y) == ([-300.0, -100.0], [-50.0, 50.0]),
    }
    assert kept[field]
    assert s.scale == scaled.scale  # the others are still scaled
    if field != "t_final":
        assert s.t_final == scaled.t_final
        assert "t_final 120 -> 980 s" in s.scaled
    else:
        assert "t_final" not in s.scaled
    if field != "site":
        assert s.site == scaled.site
    else:
        assert "site" not in s.scaled
    if field == "region":
        assert "start region" not in s.scaled


def test_scale_one_keeps_every_size() -> None:
    s = load_scenario("fig5.8a", overrides={"vehicles.count": 20, "scale": 1, "swarm.site": 120.0})
    assert (s.scale, s.scaled, s.t_final, s.region) == (1.0, "", 120.0, (-68.0, -45.0, -30.0, 30.0))


def test_run_prints_one_line_when_scaled(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = _main(
        capsys,
        "run",
        "fig5.8a",
        "--set",
        "vehicles.count=8",
        "--t-final",
        "1",
        "--no-plots",
        "--out",
        tmp_path,
    )
    assert code == 0, err
    lines = [line for line in err.splitlines() if "scaled by" in line]
    assert len(lines) == 1
    assert lines[0].startswith("fig5.8a: scaled by 1.17 for 8 vehicles")  # the line is 70 m wide
    assert lines[0].endswith("; this run lasts --t-final 1 s")
    code, _, err = _main(
        capsys, "run", "fig5.8a", "--t-final", "1", "--no-plots", "--out", tmp_path, "--force"
    )
    assert code == 0
    assert "scaled" not in err


def test_a_given_region_too_small_for_the_group_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    sets = ["--set", "vehicles.count=20", "--set", "initial.x=[-68,-60]", "--set", "initial.y=[-10,10]"]
    code, _, err = _main(capsys, "run", "fig5.8a", *sets, "--no-plots", "--out", tmp_path / "r")
    assert code == 2
    assert err.startswith(ERROR), err
    assert err.count("\n") == 1, err
    assert "initial: cannot place 20 vehicles 8 m apart in x -68..-60, y -10..10" in err


# --- slots of a custom tree -----------------------------------------------------------------------------

TREE = """
[formation]
scheme = "custom"
{robots}
[leader]
path = "5.2"
"""


def _robots(*rows: tuple[int, float, float, float, float]) -> str:
    return "".join(
        f"[[formation.robots]]\nparent = {p}\nH = {h}\nK = {k}\nL = {l_}\nR = {r}\n"
        for p, h, k, l_, r in rows
    )


def test_two_followers_on_the_same_slot_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "same.toml"
    path.write_text(TREE.format(robots=_robots((0, 1, 0, 2, 0), (0, 1, 1, 1, 0), (0, 1, 0, 2, 0))), "utf-8")
    code, _, err = _main(capsys, "run", path, "--no-plots", "--out", tmp_path / "r")
    assert code == 2
    assert err.count("\n") == 1, err
    assert f"{path}: formation.robots[2] = " in err
    assert "followers 1 and 3 get the same slot (-1, 0) m" in err
    # through a chain: follower 2 behind follower 1 lands on the slot given to follower 3
    chain = _robots((0, 1, 0, 2, 0), (1, 1, 0, 2, 0), (0, 1, 0, 3, 0))
    with pytest.raises(ScenarioError, match=r"followers 2 and 3 get the same slot \(-2, 0\) m"):
        parse_scenario(TREE.format(robots=chain))


def test_a_follower_on_the_leaders_slot_is_refused() -> None:
    with pytest.raises(ScenarioError, match=r"the leader \(robot 0\) and follower 1 get the same slot"):
        parse_scenario(TREE.format(robots=_robots((0, 1, 2, 1, 2))))


def test_distinct_slots_and_the_printed_column_are_accepted() -> None:
    tree = parse_scenario(TREE.format(robots=_robots((0, 1, 0, 2, 0), (0, 1, 0, 3, 0))))
    assert tree.formation.n_robots == 3
    printed = load_scenario("fig5.1a", overrides={"formation.scheme": "sl-column-1-printed"})
    assert printed.formation.name == "sl-column-1-printed"  # erratum E4, kept to show it
