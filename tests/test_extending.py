"""The four recipes of docs/extending.md, each done at run time without editing formationlab's files.

A table (``METHODS``, ``LINKS``, ``SWARM``) is read by the modules that import it, when they are imported,
as an edit of its file would be. So the recipe runs in a fresh interpreter that puts the new entry into the
table first and imports the rest of formationlab after it, with the new module in a temporary folder on
``sys.path``. The claim kinds are read from ``CLAIM_KINDS`` whenever a scenario is read or judged, so
that recipe runs here. Each test also shows that without the entry the same input is refused.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import formationlab as fl
from formationlab.results import claims
from formationlab.results.claims import ClaimKind


def _fresh(code: str, folder: Path) -> dict[str, object]:
    """Run ``code`` in a new interpreter with ``folder`` on its path; the JSON it prints last."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(folder), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
        cwd=folder,
        env=env,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return dict(json.loads(proc.stdout.strip().splitlines()[-1]))


# --- a safety method: one module and one entry of METHODS ------------------------------------------------

STOP_NEAR = '''\
"""``[safety] method = "stop-near"``: a robot stops while another is within ``gap`` metres ahead of it."""

import numpy as np

from formationlab.control.safety import SafetyOutcome, SafetySettings


class StopNear:
    def __init__(self, gap: float) -> None:
        self.gap = gap

    def reset(self, n_robots: int) -> None:
        pass  # nothing remembered between steps

    def filter(self, t, poses, nominal, context):
        p = np.asarray(poses, dtype=float)
        cmd = np.array(nominal, dtype=float)
        d = p[None, :, :2] - p[:, None, :2]  # d[i, j]: from robot i to robot j
        heading = np.column_stack([np.cos(p[:, 2]), np.sin(p[:, 2])])
        ahead = np.einsum("ijk,ik->ij", d, heading) > 0.0
        near = np.hypot(d[..., 0], d[..., 1]) < self.gap
        np.fill_diagonal(near, False)
        stop = (near & ahead).any(axis=1)
        cmd[stop, 0] = 0.0
        return SafetyOutcome(commands=cmd, frozen=stop, released=np.zeros_like(stop))


def build(settings: SafetySettings) -> StopNear:
    return StopNear(settings.options.get("gap", 2.0 * settings.vehicle_length))
'''

REGISTER_STOP_NEAR = """
from formationlab.control.safety import methods

methods.METHODS = (
    *methods.METHODS,
    methods.SafetyMethod(
        "stop-near",
        "stop_near",
        "a robot stops while another is within gap metres ahead",
        (methods.SafetyField("gap", "distance [m] ahead within which a robot stops", default="2 L_v"),),
    ),
)
"""


def test_a_safety_method_is_one_module_and_one_entry(tmp_path: Path) -> None:
    (tmp_path / "stop_near.py").write_text(STOP_NEAR, encoding="utf-8")
    got = _fresh(
        REGISTER_STOP_NEAR
        + """
import json
import formationlab as fl
from formationlab.control.safety import SafetySettings, check_safety_filter
from formationlab.sim.build import safety_for
import stop_near

check_safety_filter(stop_near.build(SafetySettings("stop-near", "swarm", 0.25, 2.0, 0.4, 0.5, 1.0)))
scenario = fl.load_scenario("deadlock-headon", overrides={"safety.method": "stop-near", "safety.gap": 12.0})
run = fl.Simulation(scenario, seed=0, t_final=20.0).run()
default = fl.load_scenario("deadlock-headon", overrides={"safety.method": "stop-near"})
print(json.dumps({
    "gap": safety_for(scenario).gap,
    "default_gap": safety_for(default).gap,
    "length": default.params.safety.vehicle_length,
    "frozen": int(run["frozen"].sum()),
    "samples": int(run["frozen"].size),
}))
""",
        tmp_path,
    )
    assert got["gap"] == 12.0  # the [safety] field of the entry reached the module's build
    assert got["default_gap"] == 2.0 * float(str(got["length"]))  # absent: the module's own default
    assert 0 < int(str(got["frozen"])) < int(str(got["samples"]))  # it stopped robots, not all the time
    with pytest.raises(fl.ScenarioError, match=re.escape('safety.method = "stop-near": allowed: "none"')):
        fl.load_scenario("deadlock-headon", overrides={"safety.method": "stop-near"})  # not in this table


# --- a robot link: one module and one entry of LINKS -----------------------------------------------------

COUNTING = '''\
"""``--link counting``: robots in this process (a LocalLink inside) that count what the loop sends."""

from formationlab.robots.local import DEFAULT_LIMITS, LocalLink


class CountingLink:
    kind = "counting"
    made: list["CountingLink"] = []

    @classmethod
    def from_options(cls, options):
        return cls(LocalLink(options.starts, options.limits or DEFAULT_LIMITS))

    def __init__(self, inner: LocalLink) -> None:
        self.inner, self.names, self.sent = inner, inner.names, 0
        CountingLink.made.append(self)

    def open(self, timeout: float) -> None:
        self.inner.open(timeout)

    def latest(self):
        return self.inner.latest()

    def limits(self):
        return self.inner.limits()

    def send(self, commands) -> None:
        self.sent += 1
        self.inner.send(commands)

    def stop(self) -> None:
        self.inner.stop()

    def close(self) -> None:
        self.inner.close()

    def stats(self) -> dict[str, int]:
        return {"sent": self.sent}
'''


def test_a_robot_link_is_one_module_and_one_entry(tmp_path: Path) -> None:
    (tmp_path / "counting_link.py").write_text(COUNTING, encoding="utf-8")
    got = _fresh(
        """
import json
from formationlab.robots import links

links.LINKS = (
    *links.LINKS,
    links.LinkKind(
        "counting",
        "emulated robots that count the commands",
        "counting_link:CountingLink",
        options=("--robot-limits",),
        names_robots=False,
    ),
)

from formationlab.cli import build_parser, main
from formationlab.robots import Link
from counting_link import CountingLink

drive = next(a for a in build_parser()._actions if a.dest == "command").choices["drive"]
choices = next(a for a in drive._actions if a.dest == "link").choices
code = main(["drive", "fig5.10a", "--link", "counting", "--duration", "1", "--out", "live"])
link = CountingLink.made[0]
print(json.dumps({"code": code, "choices": list(choices), "link": isinstance(link, Link), "sent": link.sent}))
""",
        tmp_path,
    )
    assert got["code"] == 0
    assert got["choices"] == ["arcos", "ros2", "local", "counting"]  # the command line reads the table
    assert got["link"] is True  # it implements the Link protocol
    assert int(str(got["sent"])) >= 5  # one second of the loop drove the robots through it
    assert (tmp_path / "live" / "result.npz").is_file()


# --- a scenario field: one Setting in its table's declaration ---------------------------------------------


def test_a_scenario_field_is_one_declaration(tmp_path: Path) -> None:
    got = _fresh(
        """
import dataclasses, json
from formationlab.control.swarm import settings
from formationlab.core.settings import Setting

comfort = Setting("comfort", float, 1.5, "distance kept behind the slot [m]", ge=0.0, le=100.0)
settings.SWARM = dataclasses.replace(settings.SWARM, entries=(*settings.SWARM.entries, comfort))

import formationlab as fl
from formationlab.scenarios.schema import markdown_table

fl.load_scenario("fig5.8a", overrides={"swarm.comfort": 2.0})
try:
    fl.load_scenario("fig5.8a", overrides={"swarm.comfort": -1.0})
    refused = ""
except fl.ScenarioError as exc:
    refused = str(exc)
rows = [line for line in markdown_table("swarm").splitlines() if "`comfort`" in line]
print(json.dumps({"refused": refused, "rows": rows}))
""",
        tmp_path,
    )
    assert "swarm.comfort = -1" in str(got["refused"])  # the file, the field and its value ...
    assert "distance kept behind the slot [m]" in str(got["refused"])  # ... and what it is
    assert len(got["rows"]) == 1  # type: ignore[arg-type]
    assert "`1.5`" in str(got["rows"])  # the docs table's row, with the default
    with pytest.raises(fl.ScenarioError, match="comfort"):
        fl.load_scenario("fig5.8a", overrides={"swarm.comfort": 2.0})  # undeclared: an unknown field


# --- a claim kind: a function and one entry of CLAIM_KINDS ----------------------------------------------


def final_spread(result: fl.Trajectory, params: dict[str, float], reference: object) -> float:
    """Largest distance [m] of a vehicle from its slot, averaged over the last ``window`` seconds."""
    last = result.t >= result.t[-1] - params["window"]
    return float(result.slot_distance[last].mean(axis=0).max())


def test_a_claim_kind_is_a_function_and_one_entry(monkeypatch: pytest.MonkeyPatch) -> None:
    def judged(threshold: float, window: float) -> dict[str, object]:
        claim = {"id": "spread", "kind": "final_spread", "threshold": threshold, "window": window}
        scenario = fl.load_scenario("fig5.8a", overrides={"claims": [claim], "t_final": 20.0})
        _, summary = fl.run_scenario(scenario, rng=1)
        return dict(summary["claims"][0])

    with pytest.raises(fl.ScenarioError, match="final_spread"):
        judged(1e6, 5.0)  # not a kind yet
    kind = ClaimKind(final_spread, "<", {"window": 5.0}, "mean slot distance over the last window", "swarm")
    monkeypatch.setitem(claims.CLAIM_KINDS, "final_spread", kind)
    passed = judged(1e6, 5.0)
    assert passed["passed"] is True
    assert passed["compare"] == "<"
    value = float(str(passed["value"]))
    assert value > 0.0
    failed = judged(value / 2, 5.0)  # the same run, a threshold it cannot meet
    assert failed["passed"] is False
    assert failed["value"] == value
    assert judged(1e6, 1.0)["value"] != value  # the window parameter is read from the file
    with pytest.raises(fl.ScenarioError, match=r"window = -1"):
        judged(1.0, -1.0)  # the kind's parameters are checked like any field
    with pytest.raises(fl.ScenarioError, match="final_spread"):
        fl.load_scenario(
            "fig5.1a", overrides={"claims": [{"id": "s", "kind": "final_spread", "threshold": 1.0}]}
        )
