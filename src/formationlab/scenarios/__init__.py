"""Scenarios: the TOML schema, the loader with field-level validation, and the built-in scenarios.

A scenario is a TOML file; the built-in ones ship in ``builtin/`` and are loaded by name
(``load_scenario("fig5.1a")``). Here: ``parse_scenario``, the two schemas
(``_leader_follower_scenario``, ``_swarm_scenario``) as calls of one short function per table;
``_reader.py`` (``TableReader``: typed fields, one-line messages naming file, field and value);
``_world.py`` (sizes, rows of points, polygons, the start check); ``schema.py`` (the tables declared as
data, their reader ``read_table`` and docs tables). ``docs/scenarios.md`` documents every field.

To add a field to a declared table (``[swarm]``: ``control/swarm/settings.py``; the others in
``schema.TABLES``: ``schema.py``), add a ``Setting`` (name, type, default, range, doc), and a named
``Rule`` when it depends on another field; use the value, write the docs table with
``schema.write_docs()``, test it in ``tests/scenarios/test_schema.py``. A top-level field (not declared:
read between the tables, ``t_final``'s default is the leader path's) is read in its section function
here; ``tests/test_docs.py`` checks that docs/scenarios.md lists it.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import math
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path as FsPath
from typing import Any, Literal

import numpy as np

from formationlab._typing import FloatArray
from formationlab.control.leader_follower import TreeTrigger, turn_margins
from formationlab.control.safety import methods as _safety_methods
from formationlab.control.safety.freeze import SafetyParams
from formationlab.control.safety.guard import start_conflicts
from formationlab.control.safety.motion import MotionModel
from formationlab.control.swarm.controller import (
    MovingFormation,
    SwarmParams,
    pattern_slots,
    slot_speeds,
)
from formationlab.control.swarm.passage import PatternTrigger
from formationlab.control.swarm.settings import SWARM
from formationlab.control.trigger import TriggerSettings
from formationlab.control.tuning import TuningSpec
from formationlab.core.budget import check_run_size
from formationlab.core.formations import Formation, build_scheme
from formationlab.core.models import Bounds
from formationlab.core.paths import Path, builtin_path
from formationlab.core.settings import PRESETS
from formationlab.core.shapes import Obstacle
from formationlab.optim.pso import PSOOptions
from formationlab.results.claims import ClaimSpec, kinds_for
from formationlab.scenarios import schema as _schema
from formationlab.scenarios._reader import (
    ScenarioError,
    TableReader,
    did_you_mean,
    read_text_file,
)
from formationlab.scenarios._world import check_start, coincident
from formationlab.scenarios.schema import MAX_FOLLOWERS, InitialMode

__all__ = [
    "BASELINE_FIELDS",
    "CHAPTER_COUNT",
    "CHAPTER_EXTENT",
    "MAX_FOLLOWERS",
    "RK4_LIMIT",
    "SAFETY_METHODS",
    "SITE_MARGIN",
    "AnyScenario",
    "InitialMode",
    "InitialSpec",
    "SafetySpec",
    "Scenario",
    "ScenarioError",
    "SwarmScenario",
    "builtin_names",
    "builtin_text",
    "load_scenario",
    "parse_scenario",
    "size_scale",
]


@dataclass(frozen=True)
class InitialSpec:
    """How the followers' initial poses are chosen (see :func:`formationlab.sim.build.initial_poses`)."""

    mode: InitialMode = "slots"
    position_jitter: float = 0.0
    heading_jitter: float = 0.0
    distance: tuple[float, float] = (8.0, 20.0)
    heading: tuple[float, float] = (-math.pi, math.pi)
    poses: FloatArray | None = None


#: Safety filters a scenario may choose in ``[safety] method``: the table of control/safety/methods.py.
SAFETY_METHODS: tuple[str, ...] = tuple(m.name for m in _safety_methods.METHODS)
#: Optional ``[safety]`` fields of the baselines (``orca``, ``cbf``) and the methods each applies to.
BASELINE_FIELDS: dict[str, tuple[str, ...]] = {k: v[1] for k, v in _safety_methods.method_fields().items()}


@dataclass(frozen=True)
class SafetySpec:
    """``[safety]``: which SafetyFilter the controller's commands pass (docs/theory.md §8.6).

    ``method``: ``"none"`` (the leader-follower default, as in the chapter) or ``"freeze"`` (the
    chapter's freeze and dead-lock release (4.11)-(4.16), the swarm default). For a leader-follower
    scenario, ``freeze`` uses ``params`` (the blocking radius ``s_safe * vehicle_length``, the cone) and
    reverses at ``v_rev``. The baselines ``"orca"`` (reciprocal velocity obstacles) and ``"cbf"``
    (barrier certificates) need the ``[safety]`` extra; ``options`` holds their optional fields
    (:data:`BASELINE_FIELDS`), absent ones take the filters' defaults.
    """

    method: str
    params: SafetyParams = field(default_factory=SafetyParams)
    v_rev: float = 0.2
    options: Mapping[str, float] = field(default_factory=dict)
    pose_margin: float = 0.0


@dataclass(frozen=True)
class Scenario:
    """A validated scenario."""

    name: str
    formation: Formation
    path: Path
    dt: float
    t_final: float
    lam: tuple[float, float] = (0.5, 0.5)
    bounds: Bounds = field(default_factory=Bounds)
    leader_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
    initial: InitialSpec = field(default_factory=InitialSpec)
    seed: int = 0
    integrator: Literal["zoh", "rk4"] = "zoh"
    law: Literal["corrected", "printed"] = "corrected"
    tolerance: float = 0.05
    claims: tuple[ClaimSpec, ...] = ()
    tuning: TuningSpec = field(default_factory=TuningSpec)
    overrides: Mapping[str, Any] = field(default_factory=dict)
    figure: str = ""
    description: str = ""
    source: str = "<python>"
    safety: SafetySpec = field(default_factory=lambda: SafetySpec("none"))
    source_sha256: str = ""
    footprints: FloatArray | None = None
    obstacles: tuple[Obstacle, ...] = ()
    trigger: TreeTrigger | None = None

    @property
    def vehicle_footprints(self) -> FloatArray:
        """Length and width of each robot (N, 2), leader first; zeros (points) without ``[vehicles]``."""
        if self.footprints is not None:
            return np.asarray(self.footprints, dtype=float)
        return np.zeros((self.formation.n_robots, 2))


@dataclass(frozen=True)
class SwarmScenario:
    """A validated section-4 (swarm controller) scenario: ``controller = "swarm"`` in the file.

    ``scale`` is the factor of the file's ``scale`` field (:func:`size_scale` for ``"auto"``) and
    ``scaled`` one line saying which of ``t_final``, the start region and the site it multiplied, ``""``
    when none (a factor of 1, or every one of them given by an override, which is never scaled).
    """

    name: str
    params: SwarmParams
    formation: MovingFormation
    t_final: float
    n_vehicles: int
    vehicle_width: float = 2.0
    radius: float = 3.0
    site: float = 70.0
    assignment: str = "hungarian"
    region: tuple[float, float, float, float] = (-68.0, -45.0, -30.0, 30.0)
    min_start_separation: float = 8.0
    slot_clearance: float = 0.0
    poses: FloatArray | None = None
    seed: int = 0
    claims: tuple[ClaimSpec, ...] = ()
    overrides: Mapping[str, Any] = field(default_factory=dict)
    figure: str = ""
    description: str = ""
    source: str = "<python>"
    safety: SafetySpec = field(default_factory=lambda: SafetySpec("freeze"))
    source_sha256: str = ""
    footprints: FloatArray | None = None
    obstacles: tuple[Obstacle, ...] = ()
    scale: float = 1.0
    scaled: str = ""
    motion: MotionModel | None = None
    trigger: PatternTrigger | None = None

    @property
    def dt(self) -> float:
        """Control step [s]."""
        return self.params.dt

    @property
    def vehicle_footprints(self) -> FloatArray:
        """Length and width of each vehicle (m, 2): ``[vehicles]``, else the scalar length and width."""
        if self.footprints is not None:
            return np.asarray(self.footprints, dtype=float)
        return np.tile([self.params.safety.vehicle_length, self.vehicle_width], (self.n_vehicles, 1))


AnyScenario = Scenario | SwarmScenario

_BUILTIN = "builtin"
_NAME = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9._-]{0,63}")
#: Real stability limit of classical RK4 on e' = -lambda e: |1 - z + z^2/2 - z^3/6 + z^4/24| <= 1 up to it.
RK4_LIMIT = 2.785


def builtin_names() -> list[str]:
    """Names of the built-in scenarios, sorted."""
    folder = resources.files(__package__).joinpath(_BUILTIN)
    return sorted(p.name[: -len(".toml")] for p in folder.iterdir() if p.name.endswith(".toml"))


def _builtin_hint(name: str) -> str:
    """The built-in names close to ``name`` (all of them when none is close)."""
    names = builtin_names()
    near = did_you_mean(name, names)
    if near:
        return f"{near}('formationlab list' shows all {len(names)} built-in scenarios)"
    return f"built-in: {', '.join(names)}"


def builtin_text(name: str) -> str:
    """TOML text of a built-in scenario."""
    if name not in builtin_names():
        raise ScenarioError(f"unknown scenario {name!r}; {_builtin_hint(name)}")
    return resources.files(__package__).joinpath(_BUILTIN, f"{name}.toml").read_text(encoding="utf-8")


def load_scenario(name_or_path: str | FsPath, overrides: Mapping[str, Any] | None = None) -> Any:
    """Load a built-in scenario by name, or a scenario file by path, with optional field overrides.

    Raises
    ------
    ScenarioError
        Unknown name, missing or unreadable file, invalid TOML, or an invalid field; the message names the
        file, the field path, the value and what is allowed.
    """
    text_name = str(name_or_path)
    if text_name in builtin_names():
        return parse_scenario(
            builtin_text(text_name),
            source=f"builtin:{text_name}",
            default_name=text_name,
            overrides=overrides,
        )
    path = FsPath(name_or_path)
    if path.suffix.lower() != ".toml" and not path.exists():
        raise ScenarioError(
            f"{text_name}: not a built-in scenario and not a .toml file; {_builtin_hint(text_name)}"
        )
    text = read_text_file(path)
    return parse_scenario(text, source=str(path), default_name=path.stem, overrides=overrides)


def parse_scenario(
    text: str,
    *,
    source: str = "<string>",
    default_name: str = "custom",
    overrides: Mapping[str, Any] | None = None,
) -> Any:
    """Parse and validate scenario TOML text (see :func:`load_scenario`).

    Returns a :class:`Scenario` (leader-follower, section 2-3) or, for ``controller = "swarm"``, a
    :class:`SwarmScenario` (section 4).

    ``overrides`` maps dotted field paths to values (``{"tuning.mode": "literal"}``); they replace the
    file's values before validation, so they are checked like the file's own. The scenario records
    the SHA-256 of ``text`` (before the overrides) in ``source_sha256``.
    """
    scenario = _parse(text, source, default_name, overrides)
    digest = hashlib.sha256(text.encode("utf-8", "surrogatepass")).hexdigest()
    return dataclasses.replace(scenario, source_sha256=digest)


def _parse(text: str, source: str, default_name: str, overrides: Mapping[str, Any] | None) -> AnyScenario:
    try:
        data = tomllib.loads(text.removeprefix("\ufeff"))  # a byte-order mark is not TOML, but harmless
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{source}: invalid TOML: {exc}") from None
    except RecursionError:
        raise ScenarioError(f"{source}: invalid TOML: nested too deeply") from None
    for dotted, value in (overrides or {}).items():
        _set_dotted(data, dotted, value, source)
    top = TableReader(data, "", source)
    name = top.string("name", default_name)
    if not _NAME.fullmatch(name):
        top.fail(
            "name",
            name,
            "1-64 letters, digits, '.', '_' or '-', not starting with '.' (it names the run folder)",
        )
    controller = top.string("controller", "leader-follower", choices=("leader-follower", "swarm"))
    if controller == "swarm":
        return _swarm_scenario(top, name, source, dict(overrides or {}))
    return _leader_follower_scenario(top, name, source, dict(overrides or {}))


def _about(top: TableReader) -> tuple[str, str, int, str]:
    """``figure``, ``description``, ``seed`` and ``preset``: the top-level fields both schemas share.

    ``preset`` (:data:`~formationlab.core.settings.PRESETS`) says which defaults the declared tables get:
    ``"extended"``, the best measured settings, or ``"chapter"``, the chapter's (the figure built-ins).
    A field the file gives always wins over its preset's default.
    """
    figure = top.string("figure", "")
    description = top.string("description", "")
    seed = top.integer("seed", 0, ge=0, what="a seed, integer >= 0")
    return figure, description, seed, top.string("preset", "extended", choices=PRESETS)


def _leader_follower_scenario(
    top: TableReader, name: str, source: str, overrides: dict[str, Any]
) -> Scenario:
    """The section 2-3 schema: [formation] tree, [leader] path, [gains], [bounds], [initial], [tuning]."""
    figure, description, seed, _ = _about(top)  # the leader-follower law is the chapter's in both presets
    dt = top.number("dt", 0.02, gt=0.0, what="time step [s]")
    integrator = top.string("integrator", "zoh", choices=("zoh", "rk4"))
    law = top.string("law", "corrected", choices=("corrected", "printed"))
    tolerance = top.number("tolerance", 0.05, gt=0.0, what="position-error tolerance [m]")

    formation = _formation(top.table("formation", required=True))
    path, leader_pose = _leader(top.table("leader", required=True))
    t_final = top.number("t_final", path.duration, gt=0.0, what="duration [s]")
    if t_final < dt:
        top.fail("t_final", t_final, f"must be >= dt = {dt:g}")
    try:
        check_run_size(formation.n_robots, t_final, dt)
    except ValueError as exc:
        top.fail("dt", dt, str(exc))
    lam = _gains(top.table("gains"))
    bounds = _bounds(top.table("bounds"))
    initial = _initial(top.table("initial"), formation.n_robots)
    claims = tuple(_claim(c, None, "leader-follower", formation.n_robots - 1) for c in top.tables("claims"))
    tuning = _tuning(top.table("tuning"))
    _check_sampling(top, dt, integrator, lam, tuning)
    safety = _safety(top.table("safety"), "none", leader_follower=True)
    footprints = _robot_sizes(top, formation.n_robots)
    obstacles = _schema.read_obstacles(top.tables("obstacles"))
    trigger = _tree_trigger(top.table("formation"), formation, path, obstacles)
    top.finish()
    return Scenario(
        name=name,
        formation=formation,
        path=path,
        dt=dt,
        t_final=t_final,
        lam=lam,
        bounds=bounds,
        leader_pose=leader_pose,
        initial=initial,
        seed=seed,
        integrator="rk4" if integrator == "rk4" else "zoh",
        law="printed" if law == "printed" else "corrected",
        tolerance=tolerance,
        claims=claims,
        tuning=tuning,
        overrides=overrides,
        figure=figure,
        description=description,
        source=source,
        safety=safety,
        footprints=footprints,
        obstacles=obstacles,
        trigger=trigger,
    )


def _tree_trigger(
    form: TableReader, formation: Formation, path: Path, obstacles: tuple[Obstacle, ...]
) -> TreeTrigger | None:
    """``[formation.trigger]`` of a leader-follower scenario; None without it or with ``enabled = false``.

    The narrow tree must keep the zero-dynamics condition (2.18) in every moving segment of the leader's
    path (docs/theory.md §13): each follower, tracking its parent's steady turn, has ``J0 > |omega L|``.
    """
    if not form.has("trigger"):
        return None
    tab = form.table("trigger")
    v = _schema.read_table(tab, _schema.TRIGGER)
    tab.finish()
    if not v["enabled"]:
        return None
    spacing, side = float(form.raw("spacing", 1.0)), str(form.raw("side", "left"))
    try:
        narrow = build_scheme(v["to"], formation.n_robots - 1, spacing, side)
    except ValueError as exc:
        tab.fail("to", v["to"], str(exc))
    seg = path.segments
    moving = (seg[:, 1] != 0) | (seg[:, 2] != 0)
    bad = ~(turn_margins(narrow, seg)[:, 1:] > 0) & moving[:, None]
    if bad.any():
        k, j = (int(i) for i in np.argwhere(bad)[0])
        tab.fail(
            "to",
            v["to"],
            f"follower {j + 1} has no zero-dynamics equilibrium in the leader's segment {k + 1} "
            f"(v = {seg[k, 1]:g} m/s, omega = {seg[k, 2]:g} rad/s): |omega L| >= J0 breaks (2.18); "
            "choose a tree with a smaller L or H = L (docs/theory.md §13)",
        )
    return TreeTrigger(TriggerSettings(v["lookahead"], v["margin"], obstacles), narrow)


def _pattern_trigger(
    form: TableReader, formation: MovingFormation, obstacles: tuple[Obstacle, ...], site: float
) -> PatternTrigger | None:
    """``[formation.trigger]`` of a swarm scenario; None without it or with ``enabled = false``."""
    if not form.has("trigger"):
        return None
    tab = form.table("trigger")
    v = _schema.read_table(tab, _schema.SWARM_TRIGGER)
    tab.finish()
    if formation.change_times:
        form.fail("trigger", form.raw("trigger"), "give change_time and change_to or a trigger, not both")
    if not v["enabled"]:
        return None
    m = formation.slots.shape[0]
    narrow = pattern_slots(v["to"], m, float(form.raw("spacing", 10.0)))
    settings = TriggerSettings(v["lookahead"], v["margin"], obstacles, site)
    return PatternTrigger(settings, narrow, v["to"], str(form.raw("pattern", "line")))


def _check_sampling(
    top: TableReader, dt: float, integrator: str, lam: tuple[float, float], tuning: TuningSpec
) -> None:
    """The leader-follower ``dt`` against the gains: the sampled loop (zoh) and rk4 must be stable."""
    if integrator == "zoh" and max(lam) * dt >= 2.0:
        top.fail(
            "dt",
            dt,
            f"lambda * dt = {max(lam) * dt:g} >= 2: the sampled loop e(k+1) ~ (1 - lambda dt) e(k) diverges; "
            "use a smaller dt or smaller gains",
        )
    lam_top = max(*lam, tuning.box[1] if tuning.mode != "fixed" else 0.0)
    if integrator == "rk4" and lam_top * dt > RK4_LIMIT:
        top.fail(
            "dt",
            dt,
            f"lambda * dt = {lam_top * dt:g} > {RK4_LIMIT}: rk4 is unstable on e' = -lambda e beyond it "
            "(the largest lambda of the gains or of the tuning box); use a smaller dt or smaller gains",
        )


def _robot_sizes(top: TableReader, n: int) -> FloatArray | None:
    """The leader-follower ``[vehicles]`` table: robot lengths and widths (n, 2), ``None`` without it."""
    top.used.add("vehicles")  # optional: listed among the allowed fields even when absent
    if not top.has("vehicles"):
        return None
    veh = top.table("vehicles")
    v = _schema.read_table(veh, _schema.VEHICLES, {"count": n})
    veh.finish()
    return np.column_stack([v["length"], v["width"]])


def _safety(tab: TableReader, default: str, *, leader_follower: bool) -> SafetySpec:
    """``[safety]``: its declaration is made from the methods' table as it is now (:data:`SAFETY_METHODS`)."""
    table = _schema.safety_table(SAFETY_METHODS, default, leader_follower=leader_follower)
    v = _schema.read_table(tab, table)
    tab.finish()
    options = {k: v[k] for k in _safety_methods.method_fields() if v[k] is not None}
    if not leader_follower:
        return SafetySpec(v["method"], options=options, pose_margin=v["pose_margin"])
    params = SafetyParams(vehicle_length=v["vehicle_length"], s_safe=v["s_safe"], k_f=0.0, cone=v["cone"])
    return SafetySpec(v["method"], params, v["v_rev"], options)


def _swarm_times(top: TableReader) -> tuple[float, float]:
    """A swarm file's ``dt`` and ``t_final`` [s] (at least one step)."""
    dt = top.number("dt", SwarmParams.dt, gt=0.0, what="control step [s]")
    t_file = top.number("t_final", 120.0, gt=0.0, what="duration [s]")
    if t_file < dt:
        top.fail("t_final", t_file, f"must be >= dt = {dt:g}")
    return dt, t_file


def _swarm_scenario(top: TableReader, name: str, source: str, overrides: dict[str, Any]) -> SwarmScenario:
    """The section-4 schema: [vehicles], [formation] (moving slots), [initial] region, [swarm], [[claims]]."""
    figure, description, seed, preset = _about(top)
    dt, t_file = _swarm_times(top)
    veh, lengths, widths, accel = _swarm_vehicles(top, t_file, dt)
    m = len(lengths)
    form = top.table("formation", required=True)
    formation = _moving_formation(form, m)
    slots = (
        formation.slots if formation.new_slots is None else np.vstack([formation.slots, formation.new_slots])
    )
    k = _size_scale(top, m, slots)
    t_final = t_file if k == 1.0 or _given(overrides, "t_final") else _scaled_t_final(top, t_file, k, m, dt)
    start = _swarm_start(top.table("initial"), m, k, overrides)
    obstacles = _schema.read_obstacles(top.tables("obstacles"))
    sw = top.table("swarm")
    values = _schema.read_table(
        sw, SWARM.for_preset(preset), {"vehicles.length": veh.data.get("length"), "lengths": lengths}
    )
    params = _swarm_params(sw, values, dt, lengths)
    auto = top.raw("scale", "auto") == "auto"
    site = _site(sw, values["site"], formation, t_final, np.hypot(lengths, widths), (k, auto), overrides)
    sw.finish()
    start.check_inside(site)
    claims = tuple(_claim(c, kinds_for("swarm"), "swarm", m) for c in top.tables("claims"))
    safety_spec, motion = _safety_and_plant(top, accel)
    trigger = _pattern_trigger(form, formation, obstacles, site)
    top.finish()
    footprints = _given_start_clear(source, start, np.column_stack([lengths, widths]), obstacles, site)
    scaled = _scaled_line(name, k, m, auto, (t_file, t_final), start, (values["site"], site))
    return SwarmScenario(
        name=name,
        params=params,
        formation=formation,
        t_final=t_final,
        n_vehicles=m,
        vehicle_width=float(widths.max()),
        radius=values["radius"],
        site=site,
        assignment=values["assignment"],
        region=(start.x[0], start.x[1], start.y[0], start.y[1]),
        min_start_separation=start.separation,
        slot_clearance=start.clearance,
        poses=start.poses,
        seed=seed,
        claims=claims,
        overrides=overrides,
        figure=figure,
        description=description,
        source=source,
        safety=safety_spec,
        footprints=footprints,
        obstacles=obstacles,
        scale=k,
        scaled=scaled,
        motion=motion,
        trigger=trigger,
    )


def _given_start_clear(
    source: str, start: _Start, footprints: FloatArray, obstacles: tuple[Obstacle, ...], site: float
) -> FloatArray:
    """The footprints, once given start poses are checked clear of each other and the world."""
    if start.poses is not None:
        check_start(source, start_conflicts(start.poses, footprints, obstacles, site))
    return footprints


def _safety_and_plant(top: TableReader, accel: tuple[float, float]) -> tuple[SafetySpec, MotionModel | None]:
    """A swarm's ``[safety]`` and its motion model (:func:`_plant`), which reads the pose margin from it."""
    spec = _safety(top.table("safety"), "freeze", leader_follower=False)
    return spec, _plant(top.table("plant"), accel, spec.pose_margin)


def _plant(tab: TableReader, accel: tuple[float, float], pose_margin: float) -> MotionModel | None:
    """The motion model of ``[vehicles] accel, rot_accel``, ``[plant]`` and ``[safety] pose_margin``.

    None when every one of them is off (the robots act at once and exactly, as in the chapter).
    """
    v = _schema.read_table(tab, _schema.PLANT)
    tab.finish()
    a, ra = (x if x > 0 else math.inf for x in accel)
    q = (float(v["quantize"][0]), math.radians(v["quantize"][1]))
    model = MotionModel(accel=a, rot_accel=ra, latency=v["latency"], quantize=q, pose_margin=pose_margin)
    return None if model.ideal else model


def _scaled_t_final(top: TableReader, t_final: float, k: float, m: int, dt: float) -> float:
    """``k * t_final``, within the run-size limit (else the message names ``scale``)."""
    t_final *= k
    try:
        check_run_size(m, t_final, dt)
    except ValueError as exc:
        top.fail("scale", k, str(exc))
    return t_final


def _swarm_vehicles(
    top: TableReader, t_final: float, dt: float
) -> tuple[TableReader, FloatArray, FloatArray, tuple[float, float]]:
    """The swarm's ``[vehicles]``: the table, every vehicle's length and width (count,), the accelerations."""
    veh = top.table("vehicles")
    v = _schema.read_table(veh, _schema.SWARM_VEHICLES)
    veh.finish()
    m, lengths, widths = v["count"], v["length"], v["width"]
    try:
        check_run_size(m, t_final, dt)
    except ValueError as exc:
        top.fail("dt", dt, str(exc))
    return veh, lengths, widths, (v["accel"], v["rot_accel"])


def _moving_formation(form: TableReader, m: int) -> MovingFormation:
    """The swarm's ``[formation]``: a pattern (or custom points), the slots' speeds and pattern changes."""
    v = _schema.read_table(form, _schema.SWARM_FORMATION, {"count": m})
    form.used.add("trigger")  # read with the obstacles and the site: _pattern_trigger
    form.finish()
    spacing, times, patterns = v["spacing"], v["change_time"], v["change_to"]
    slots0 = v["points"] if v["pattern"] == "custom" else pattern_slots(v["pattern"], m, spacing)
    return MovingFormation(
        slots=slots0,
        speeds=slot_speeds(slots0, v["speed_first"], v["speed_last"], v["speed_profile"]),
        change_time=times[0] if times else math.inf,
        new_slots=pattern_slots(patterns[0], m, spacing) if patterns else None,
        later=tuple(
            (tk, pattern_slots(pk, m, spacing)) for tk, pk in zip(times[1:], patterns[1:], strict=True)
        ),
    )


@dataclass(frozen=True)
class _Start:
    """The swarm's ``[initial]`` as read: the region as in the file and as scaled, and the start poses."""

    table: TableReader
    x_file: list[float]
    y_file: list[float]
    x: list[float]
    y: list[float]
    separation: float
    clearance: float
    poses: FloatArray | None

    def check_inside(self, site: float) -> None:
        """The start region must lie inside the site (half-width ``site``)."""
        for key, rng_ in (("x", self.x), ("y", self.y)):
            if max(abs(v) for v in rng_) > site:
                self.table.fail(key, rng_, f"the start region must lie inside the site, within +-{site:g} m")


def _swarm_start(init: TableReader, m: int, k: float, overrides: Mapping[str, Any]) -> _Start:
    """The swarm's ``[initial]``: a random region (scaled by ``k`` unless overridden) or given poses."""
    given = {f"{c}_given": _given(overrides, f"initial.{c}") for c in ("x", "y")}
    v = _schema.read_table(init, _schema.SWARM_INITIAL, {"count": m, "scale": k, **given})
    init.finish()
    xr, yr = _schema.scaled_region(v, "x"), _schema.scaled_region(v, "y")
    return _Start(init, v["x"], v["y"], xr, yr, v["min_separation"], v["slot_clearance"], v["poses"])


#: The ``[swarm]`` fields that are :class:`SwarmParams`'s and :class:`SafetyParams`'s (the rest, the
#: assignment, the reach radius and the site, are the scenario's).
_PARAMS_FIELDS = frozenset(f.name for f in dataclasses.fields(SwarmParams))
_SAFETY_FIELDS = frozenset(f.name for f in dataclasses.fields(SafetyParams))


def _swarm_params(sw: TableReader, values: Mapping[str, Any], dt: float, lengths: FloatArray) -> SwarmParams:
    """The controller's parameters from the read ``[swarm]`` values, the step and the vehicles' lengths."""
    safety = SafetyParams(
        vehicle_length=float(lengths.max()), **{k: v for k, v in values.items() if k in _SAFETY_FIELDS}
    )
    try:
        params = SwarmParams(dt=dt, safety=safety, **{k: v for k, v in values.items() if k in _PARAMS_FIELDS})
    except ValueError as exc:  # a combination the fields above cannot see alone
        sw.fail("steering", values["steering"], str(exc))
    return params


def _site(
    sw: TableReader,
    site_file: float,
    formation: MovingFormation,
    t_final: float,
    diagonals: FloatArray,
    scale: tuple[float, bool],
    overrides: Mapping[str, Any],
) -> float:
    """The site half-width: the file's, scaled; with ``scale = "auto"`` widened to contain the slots.

    ``scale`` is the factor and whether it is ``"auto"``; ``diagonals`` are the vehicles' footprint
    diagonals, half of the largest one is a vehicle's reach beyond its slot.
    """
    k, auto = scale
    given = _given(overrides, "swarm.site")
    site = site_file if given else k * site_file
    instants = np.append(np.linspace(0.0, t_final, 241), formation.change_times)
    reach = max(float(np.abs(formation.at(float(tt))).max()) for tt in instants if tt <= t_final)
    reach += 0.5 * float(diagonals.max())
    if k > 1.0 and auto and not given and reach + SITE_MARGIN > site:
        # A scaled group whose formation is deep along x (a large diamond): k * site alone would not
        # contain its slots by the scaled t_final; keep SITE_MARGIN of room beyond them (section 9).
        site = reach + SITE_MARGIN
    if reach >= site:
        sw.fail(
            "site",
            site,
            f"the slots (with a vehicle on them) reach {reach:.4g} m from the centre by t_final = "
            f"{t_final:g} s; the site, which the guard enforces, must contain them",
        )
    return site


def _scaled_line(
    name: str, k: float, m: int, auto: bool, t: tuple[float, float], start: _Start, site: tuple[float, float]
) -> str:
    """The line saying what ``scale`` multiplied (``t``, ``site``: as in the file, as run), or ``""``."""
    moved = [(c, a, b) for c, a, b in (("x", start.x_file, start.x), ("y", start.y_file, start.y)) if a != b]
    changes = [f"t_final {_shown(t[0])} -> {_shown(t[1])} s"] if t[1] != t[0] else []
    if moved:
        changes.append("start region " + ", ".join(f"{c} {_shown(a)} -> {_shown(b)} m" for c, a, b in moved))
    if site[1] != site[0]:
        changes.append(f"site {_shown(site[0])} -> {_shown(site[1])} m")
    if not changes:
        return ""
    how = 'scale = "auto"' if auto else f"scale = {k:g}"
    return (
        f"{name}: scaled by {k:.3g} for {m} vehicles ({how}): {', '.join(changes)}; "
        "set scale = 1 to keep the file's sizes (a value given by --set is never scaled)"
    )


def _given(overrides: Mapping[str, Any], dotted: str) -> bool:
    """Whether an override sets the field ``dotted`` (or a table above it): its value is never scaled."""
    return any(dotted == key or dotted.startswith(key + ".") for key in overrides)


def _shown(value: float | list[float]) -> str:
    """A size for the ``scaled`` line: ``120`` or ``[-68, -45]``, four significant digits."""
    if isinstance(value, list):
        return "[" + ", ".join(f"{v:.4g}" for v in value) + "]"
    return f"{value:.4g}"


#: The chapter's group: 7 vehicles whose line spans 60 m (docs/swarm-control.md, larger groups).
CHAPTER_COUNT = 7
CHAPTER_EXTENT = 60.0
#: With ``scale = "auto"`` and a factor above 1, the site reaches at least this far beyond the slots'
#: farthest point by ``t_final`` [m]: three turning radii (v_max / gamma_max = 5 m) of room to swing out.
SITE_MARGIN = 15.0


def size_scale(m: int, slots: FloatArray) -> float:
    """The ``scale = "auto"`` factor: ``max(1, sqrt(m / 7), extent / 60 m)``.

    ``extent`` is the larger side of the slots' bounding box. The start region, the site and
    ``t_final`` of a swarm scenario are given for the chapter's 7 vehicles; multiplied by this factor,
    a larger group keeps the chapter's density of start positions and the proportion between the
    formation, the region and the site, and gets time in proportion to the longer distances.
    """
    s = np.asarray(slots, dtype=float)
    extent = float(np.ptp(s, axis=0).max()) if s.size else 0.0
    return max(1.0, math.sqrt(m / CHAPTER_COUNT), extent / CHAPTER_EXTENT)


def _size_scale(top: TableReader, m: int, slots: FloatArray) -> float:
    raw = top.raw("scale", "auto")
    if raw == "auto":
        return size_scale(m, slots)
    return top.number("scale", gt=0.0, what='"auto" or a factor > 0 for the region, site and t_final')


def _set_dotted(data: dict[str, Any], dotted: str, value: Any, source: str) -> None:
    """Set ``a.b.c = value`` in parsed TOML, creating tables on the way."""
    keys = dotted.split(".")
    node = data
    for k in keys[:-1]:
        nxt = node.setdefault(k, {})
        if not isinstance(nxt, dict):
            raise ScenarioError(f"{source}: {dotted}: {k} is not a table, cannot set a field below it")
        node = nxt
    node[keys[-1]] = value


def _tuning(tab: TableReader) -> TuningSpec:
    v = _schema.read_table(tab, _schema.TUNING)
    tab.finish()
    options = PSOOptions(
        n_particles=v["particles"],
        max_iter=v["iterations"],
        w=v["w"],
        c1_max=v["c1_max"],
        c2_max=v["c2_max"],
        max_reinit=v["max_reinit"],
    )
    return TuningSpec(mode=v["mode"], box=(v["box"][0], v["box"][1]), options=options)


def _formation(tab: TableReader) -> Formation:
    """``[formation]``: a named scheme, or a custom tree (its robots tables, each a declared one)."""
    v = _schema.read_table(tab, _schema.FORMATION)
    tab.used.add("trigger")  # read with the path and the obstacles: _tree_trigger
    scheme, spacing, robots, n_given = v["scheme"], v["spacing"], v["robots"], v["n_followers"]
    if scheme != "custom":
        try:
            form = build_scheme(scheme, n_given, spacing, v["side"])
        except ValueError as exc:
            tab.fail("n_followers", n_given, str(exc))
        tab.finish()
        return form
    parent = [-1]
    offsets = [[math.nan] * 4]
    for j, r in enumerate(robots, start=1):
        row = _schema.read_table(r, _schema.ROBOT, {"robot": j, "earlier": j - 1})
        r.finish()
        parent.append(row["parent"])
        offsets.append([x * spacing for x in (row["H"], row["K"], row["L"], row["R"])])
    if n_given != len(robots):
        tab.fail("n_followers", n_given, f"must equal the number of robots tables ({len(robots)})")
    tab.finish()
    form = Formation(parent=np.asarray(parent, dtype=np.int64), offsets=np.asarray(offsets), name="custom")
    slots = form.slots()
    pair = coincident(slots)
    if pair is not None:
        i, j = pair
        who = f"the leader (robot 0) and follower {j}" if i == 0 else f"followers {i} and {j}"
        x, y = slots[j]
        robots[j - 1].fail_at(
            robots[j - 1].path,
            robots[j - 1].data,
            f"{who} get the same slot ({x:.4g}, {y:.4g}) m in the leader's frame "
            "(a slot adds (H - L, K - R) to its parent's); every robot needs a slot of its own",
        )
    return form


def _leader(tab: TableReader) -> tuple[Path, tuple[float, float, float]]:
    v = _schema.read_table(tab, _schema.LEADER)
    tab.finish()
    path = builtin_path(v["path"]) if v["path"] is not None else Path(segments=v["segments"], name="custom")
    pose = v["pose"]
    return path, (pose[0], pose[1], pose[2])


def _gains(tab: TableReader) -> tuple[float, float]:
    v = _schema.read_table(tab, _schema.GAINS)
    tab.finish()
    return v["lambda_x"], v["lambda_y"]


def _bounds(tab: TableReader) -> Bounds:
    v = _schema.read_table(tab, _schema.BOUNDS)
    tab.finish()
    return Bounds(v_min=v["v_min"], v_max=v["v_max"], omega_max=v["omega_max"])


def _initial(tab: TableReader, n: int) -> InitialSpec:
    v = _schema.read_table(tab, _schema.INITIAL, {"n": n})
    tab.finish()
    return InitialSpec(
        mode=v["mode"],
        position_jitter=v["position_jitter"],
        heading_jitter=v["heading_jitter"],
        distance=(v["distance"][0], v["distance"][1]),
        heading=(v["heading"][0], v["heading"][1]),
        poses=v["poses"],
    )


@functools.cache
def _builtin_controller(name: str) -> str:
    """The ``controller`` of a built-in scenario (a claim's reference must be of the same kind)."""
    return str(tomllib.loads(builtin_text(name)).get("controller", "leader-follower"))


def _claim(
    tab: TableReader, kinds: Mapping[str, Any] | None = None, controller: str = "leader-follower", n: int = 0
) -> ClaimSpec:
    """A ``[[claims]]`` table, checked against the scenario's controller and ``n`` followers (vehicles)."""
    kinds = kinds_for("leader-follower") if kinds is None else kinds
    v = _schema.read_table(tab, _schema.claim_table(kinds))
    kind = kinds[v["kind"]]
    params: dict[str, Any] = {}
    for key, default in kind.params.items():
        if isinstance(default, str):
            value: Any = tab.string(key, choices=builtin_names())
            if _builtin_controller(value) != controller:
                tab.fail(key, value, f"is a {_builtin_controller(value)} scenario; this one is {controller}")
        elif key == "follower":
            what = f"follower index 1..{n}, 0 = all, -1 = the last"
            value = float(tab.integer(key, int(default), ge=-1, le=n, what=what))
        else:
            value = tab.number(key, default, ge=0.0)
        params[key] = value
    tab.finish()
    return ClaimSpec(
        id=v["id"],
        text=v["text"],
        kind=v["kind"],
        threshold=v["threshold"],
        params=params,
        compare=v["compare"],
    )
