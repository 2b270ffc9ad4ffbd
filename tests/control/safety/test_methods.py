"""The table of [safety] methods is the one list: the reader, ``list`` and sim/build.py read it, each entry
builds its filter, and a method added to it works from a scenario file with nothing else changed."""

import importlib
import subprocess
import sys
import textwrap

import pytest

import formationlab as fl
from formationlab import scenarios
from formationlab.cli.listing import EXTRA_FIELDS
from formationlab.control.safety import METHODS, SafetyMethod, check_safety_filter, methods, safety_method
from formationlab.control.safety.cbf import CbfFilter
from formationlab.control.safety.freeze import FreezeFilter
from formationlab.control.safety.methods import SafetyField
from formationlab.control.safety.orca import OrcaFilter
from formationlab.control.safety.protocol import PassThrough
from formationlab.scenarios import BASELINE_FIELDS, SAFETY_METHODS, ScenarioError
from formationlab.sim.build import safety_for

BUILT = {"none": PassThrough, "freeze": FreezeFilter, "orca": OrcaFilter, "cbf": CbfFilter}


def test_the_reader_and_list_take_their_choices_from_the_table():
    assert SAFETY_METHODS == ("none", "freeze", "orca", "cbf") == tuple(m.name for m in METHODS)
    assert BASELINE_FIELDS == {
        "projection": ("orca", "cbf"),
        "margin": ("orca", "cbf"),
        "time_horizon": ("orca",),
        "gamma": ("cbf",),
    }
    with_extra = {("safety", "method", m.name): (m.extra, m.packages) for m in METHODS if m.extra}
    assert with_extra == {k: v for k, v in EXTRA_FIELDS.items() if k[0] == "safety"}
    assert with_extra[("safety", "method", "cbf")] == ("safety", ("qpsolvers", "clarabel"))


@pytest.mark.parametrize("entry", METHODS, ids=[m.name for m in METHODS])
def test_every_entry_names_a_module_that_builds_it(entry):
    module = importlib.import_module(entry.module)
    assert callable(module.build), entry.module
    assert (entry.extra is None) == (not entry.packages)
    if entry.extra is not None:
        assert callable(module.available)  # the reader asks it before accepting the method
    assert all(f.what and f.default for f in entry.fields)
    assert safety_method(entry.name) is entry


def test_an_unknown_name_is_a_key_error_naming_the_choices():
    with pytest.raises(KeyError, match="'brake': allowed none, freeze, orca, cbf"):
        safety_method("brake")


def test_the_table_is_read_without_numpy():
    code = "import sys, formationlab.control.safety.methods as m; m.METHODS; print('numpy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


@pytest.mark.parametrize("method", SAFETY_METHODS)
def test_safety_for_builds_each_method_for_both_controllers(method):
    lf = fl.load_scenario("diamond", overrides={"safety.method": method})
    swarm = fl.load_scenario("fig5.8a", overrides={"safety.method": method})
    assert type(safety_for(lf)) is BUILT[method]
    if method == "freeze":
        assert safety_for(swarm) is None  # the swarm controller's own freeze, which it may compile
    else:
        assert type(safety_for(swarm)) is BUILT[method]
    for scenario in (lf, swarm):
        assert type(fl.controller_for(scenario).safety) is BUILT[method]


def test_the_baselines_take_their_defaults_and_fields():
    lf = fl.load_scenario("diamond", overrides={"safety.method": "orca"})
    f = safety_for(lf)
    length = lf.safety.params.vehicle_length
    assert (f.params.box.projection, f.params.margin, f.params.time_horizon) == (
        length / 3,
        0.1 * length,
        4.0,
    )
    cbf = fl.load_scenario("fig5.8a", overrides={"safety.method": "cbf", "safety.gamma": 0.5})
    g = safety_for(cbf)
    assert (g.params.gamma, g.params.dt, g.params.box.v_max) == (0.5, cbf.dt, cbf.params.v_max)


def test_what_rules_a_baseline_out_is_a_scenario_error():
    car = fl.load_scenario("fig5.8c-bicycle", overrides={"safety.method": "orca"})
    with pytest.raises(
        ScenarioError, match=r"""^safety.method = 'orca' supports steering = "turn-rate" only$"""
    ):
        safety_for(car)
    free = fl.load_scenario("diamond", overrides={"safety.method": "cbf", "bounds.omega_max": float("inf")})
    with pytest.raises(
        ScenarioError, match=r"^safety.method = 'cbf' needs finite bounds v_max and omega_max$"
    ):
        safety_for(free)


BRAKE = '''
"""A method of one's own: slow every robot that has another within ``reach`` metres."""
import numpy as np

import formationlab as fl


class Brake:
    def __init__(self, reach):
        self.reach = reach

    def reset(self, n_robots):
        pass

    def filter(self, t, poses, nominal, context):
        p, cmd = np.asarray(poses, dtype=float), np.array(nominal, dtype=float)
        d = np.hypot(*(p[:, None, :2] - p[None, :, :2]).T)
        np.fill_diagonal(d, np.inf)
        near = d.min(axis=1) < self.reach
        cmd[near, 0] *= 0.5
        none = np.zeros(len(p), dtype=bool)
        return fl.SafetyOutcome(commands=cmd, frozen=none, released=none.copy(), changed=near)


def build(settings):
    return Brake(settings.options.get("reach", 2.0 * settings.vehicle_length))
'''


def test_a_method_added_to_the_table_runs_from_a_scenario_file(tmp_path, monkeypatch):
    (tmp_path / "my_brake.py").write_text(textwrap.dedent(BRAKE))
    monkeypatch.syspath_prepend(str(tmp_path))
    entry = SafetyMethod(
        "brake", "my_brake", "halve the speed near another robot", (SafetyField("reach", "reach [m]"),)
    )
    monkeypatch.setattr(methods, "METHODS", (*METHODS, entry))
    monkeypatch.setattr(scenarios, "SAFETY_METHODS", (*SAFETY_METHODS, "brake"))  # read at import
    scenario = fl.load_scenario("diamond", overrides={"safety.method": "brake", "safety.reach": 0.8})
    f = safety_for(scenario)
    assert type(f).__name__ == "Brake"
    assert f.reach == 0.8
    check_safety_filter(f)
    with pytest.raises(ScenarioError, match=r"safety.reach = 0.8: applies only to method = 'brake'"):
        fl.load_scenario("diamond", overrides={"safety.method": "none", "safety.reach": 0.8})
    run = fl.Simulation(scenario, 0, t_final=20.0).run()
    plain = fl.Simulation(fl.load_scenario("diamond"), 0, t_final=20.0).run()
    assert run.poses.shape == plain.poses.shape
    assert not (run.commands == plain.commands).all()  # the new filter did slow someone


def test_only_the_table_and_its_modules_name_a_method_and_sim_build_asks_it_once():
    import ast
    import inspect
    from pathlib import Path

    from formationlab.sim import build

    src = Path(build.__file__).resolve().parents[1]
    own = {src / "control" / "safety" / f for f in ("methods.py", "orca.py", "cbf.py")}
    named = [
        f"{path.relative_to(src)}:{node.lineno}"
        for path in sorted(src.rglob("*.py"))
        if path not in own
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8")))
        if isinstance(node, ast.Constant) and node.value in ("orca", "cbf")
    ]
    assert named == []
    lines, _ = inspect.getsourcelines(build.safety_for)
    assert len(lines) <= 15
    assert "safety_method(" in "".join(lines)
