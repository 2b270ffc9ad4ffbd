"""Scenarios: the TOML schema, the loader with field-level validation, and the built-in scenarios.

A scenario is a TOML file; the built-in ones ship in ``formationlab/scenarios/builtin`` and are loaded by
name (``load_scenario("fig5.1a")``). ``docs/scenarios.md`` documents every field.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import itertools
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
from formationlab.control.safety import methods as _safety_methods
from formationlab.control.safety.freeze import BEARINGS, SafetyParams
from formationlab.control.safety.guard import start_conflicts
from formationlab.control.swarm import kernel as _swarm_kernel
from formationlab.control.swarm.controller import (
    AIMS,
    BACKENDS,
    MATH,
    OBJECTIVES,
    PATTERNS,
    SPEED_PROFILES,
    STEERING,
    MovingFormation,
    SwarmParams,
    pattern_slots,
    slot_speeds,
)
from formationlab.control.tuning import TUNING_MODES, TuningSpec
from formationlab.core.assignment import ASSIGNMENTS
from formationlab.core.budget import check_run_size
from formationlab.core.formations import SCHEMES, SIDED_SCHEMES, Formation, build_scheme
from formationlab.core.models import Bounds
from formationlab.core.paths import BUILTIN_PATHS, Path, builtin_path
from formationlab.core.shapes import Obstacle
from formationlab.optim.pso import CLERC_KENNEDY, PSOOptions
from formationlab.results.claims import ClaimSpec, kinds_for
from formationlab.scenarios._reader import (
    MAX_NUMBER,
    ScenarioError,
    TableReader,
    did_you_mean,
    finite_number,
    read_text_file,
)
from formationlab.scenarios._reader import MISSING as _Missing
from formationlab.scenarios._world import check_start, read_obstacles, read_sizes

__all__ = [
    "SAFETY_METHODS",
    "AnyScenario",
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

InitialMode = Literal["slots", "random", "poses"]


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
#: Largest number of followers a scenario may have.
MAX_FOLLOWERS = 100_000
#: Largest coordinate [m] (and heading [rad]) accepted in a scenario file.
MAX_COORDINATE = 1e6
#: Largest speed [m/s] and turn rate [rad/s] a scenario may give (mobile robots, with a wide margin).
MAX_SPEED = 100.0
MAX_TURN_RATE = 100.0
#: Real stability limit of classical RK4 on e' = -lambda e: |1 - z + z^2/2 - z^3/6 + z^4/24| <= 1 up to it.
RK4_LIMIT = 2.785
#: Largest formation spacing [m].
MAX_SPACING = 1e4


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
    figure = top.string("figure", "")
    description = top.string("description", "")
    seed = top.integer("seed", 0, ge=0, what="a seed, integer >= 0")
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
    safety = _safety(top.table("safety"), "none", leader_follower=True)
    footprints = None
    top.used.add("vehicles")  # optional: listed among the allowed fields even when absent
    if top.has("vehicles"):
        veh = top.table("vehicles")
        n = formation.n_robots
        lengths = read_sizes(veh, "length", n, 0.3, ge=0.0, what="robot length [m], leader first")
        widths = read_sizes(veh, "width", n, 0.2, ge=0.0, what="robot width [m], leader first")
        veh.finish()
        footprints = np.column_stack([lengths, widths])
    obstacles = read_obstacles(top.tables("obstacles"))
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
        overrides=dict(overrides or {}),
        figure=figure,
        description=description,
        source=source,
        safety=safety,
        footprints=footprints,
        obstacles=obstacles,
    )


def _baseline_options(tab: TableReader, method: str) -> dict[str, float]:
    """The optional fields of the method's table entry (control/safety/methods.py); others name theirs."""
    out: dict[str, float] = {}
    for key, (spec, methods) in _safety_methods.method_fields().items():
        if not tab.has(key):
            continue
        if method not in methods:
            tab.fail(key, tab.raw(key), f"applies only to method = {' or '.join(map(repr, methods))}")
        if spec.inclusive:
            out[key] = tab.number(key, ge=spec.low, what=spec.what)
        else:
            out[key] = tab.number(key, gt=spec.low, what=spec.what)
    entry = _safety_methods.safety_method(method)
    if not entry.available():
        need = " and ".join(entry.packages)
        tab.fail("method", method, f"needs {need}: pip install 'formationlab[{entry.extra}]'")
    return out


def _safety(tab: TableReader, default: str, *, leader_follower: bool) -> SafetySpec:
    method = tab.string("method", default, choices=SAFETY_METHODS)
    options = _baseline_options(tab, method)
    if not leader_follower:
        tab.finish()
        return SafetySpec(method, options=options)
    length = tab.number("vehicle_length", 0.3, gt=0.0, what="vehicle length L_v [m] of the freeze radius")
    s_safe = tab.number("s_safe", 2.5, ge=0.0, what="blocking radius in vehicle lengths (4.14)")
    cone = tab.number(
        "cone", math.pi / 3, gt=0.0, le=math.pi, what="half-angle of the blocking cone [rad] (4.14)"
    )
    v_rev = tab.number("v_rev", 0.2, ge=0.0, le=MAX_SPEED, what="reverse speed of a release [m/s]")
    tab.finish()
    params = SafetyParams(vehicle_length=length, s_safe=s_safe, k_f=0.0, cone=cone)
    return SafetySpec(method, params, v_rev, options)


def _swarm_scenario(top: TableReader, name: str, source: str, overrides: dict[str, Any]) -> SwarmScenario:
    """The section-4 schema: [vehicles], [formation] (moving slots), [initial] region, [swarm], [[claims]]."""
    figure = top.string("figure", "")
    description = top.string("description", "")
    seed = top.integer("seed", 0, ge=0, what="a seed, integer >= 0")
    dt = top.number("dt", 0.25, gt=0.0, what="control step [s]")
    t_final = top.number("t_final", 120.0, gt=0.0, what="duration [s]")
    if t_final < dt:
        top.fail("t_final", t_final, f"must be >= dt = {dt:g}")

    veh = top.table("vehicles")
    m = veh.integer("count", 7, ge=1, le=100_000, what="number of vehicles")
    lengths = read_sizes(veh, "length", m, 3.0, ge=0.0, what="vehicle length L_v [m]")
    widths = read_sizes(veh, "width", m, 2.0, ge=0.0, what="vehicle width [m]")
    length, width = float(lengths.max()), float(widths.max())
    veh.finish()
    try:
        check_run_size(m, t_final, dt)
    except ValueError as exc:
        top.fail("dt", dt, str(exc))

    form = top.table("formation", required=True)
    pattern = form.string("pattern", "line", choices=(*PATTERNS, "custom"))
    spacing = form.number("spacing", 10.0, gt=0.0, le=MAX_SPACING, what="slot spacing [m]")
    points = form.raw("points", None)
    if pattern == "custom":
        slots0 = _points(form, "points", points, m)
        pair = _coincident(slots0)
        if pair is not None:
            form.fail(
                "points", points, f"slots {pair[0]} and {pair[1]} are the same point; every slot must differ"
            )
    else:
        if points is not None:
            form.fail("points", points, 'only with pattern = "custom"')
        slots0 = pattern_slots(pattern, m, spacing)
    v_first = form.number("speed_first", 0.40, ge=0.0, le=MAX_SPEED, what="speed of slot 1 along +x [m/s]")
    v_last = form.number(
        "speed_last", 0.55, ge=0.0, le=MAX_SPEED, what="speed of the last slot along +x [m/s]"
    )
    profile = form.string("speed_profile", "lateral", choices=SPEED_PROFILES)
    times, patterns = _changes(form)
    change_time = times[0] if times else math.inf
    form.finish()
    new_slots = pattern_slots(patterns[0], m, spacing) if patterns else None
    later = tuple((tk, pattern_slots(pk, m, spacing)) for tk, pk in zip(times[1:], patterns[1:], strict=True))
    k = _size_scale(top, m, slots0 if new_slots is None else np.vstack([slots0, new_slots]))
    t_file = t_final
    if k != 1.0 and not _given(overrides, "t_final"):
        t_final *= k
        try:
            check_run_size(m, t_final, dt)
        except ValueError as exc:
            top.fail("scale", k, str(exc))
    formation = MovingFormation(
        slots=slots0,
        speeds=slot_speeds(slots0, v_first, v_last, profile),
        change_time=change_time,
        new_slots=new_slots,
        later=later,
    )

    init = top.table("initial")
    mode = init.string("mode", "region", choices=("region", "poses"))
    x_file = init.numbers("x", 2, [-68.0, -45.0], what="[x_min, x_max] [m]")
    y_file = init.numbers("y", 2, [-30.0, 30.0], what="[y_min, y_max] [m]")
    xr = x_file if _given(overrides, "initial.x") else [k * v for v in x_file]
    yr = y_file if _given(overrides, "initial.y") else [k * v for v in y_file]
    if not xr[0] <= xr[1]:
        init.fail("x", xr, "need x_min <= x_max")
    if not yr[0] <= yr[1]:
        init.fail("y", yr, "need y_min <= y_max")
    sep = init.number("min_separation", 8.0, ge=0.0, what="smallest distance between start positions [m]")
    clear = init.number("slot_clearance", 0.0, ge=0.0, what="smallest distance from any slot [m]")
    raw = init.raw("poses", None)
    poses = None
    if mode == "poses":
        poses = _points(init, "poses", raw, m, width=3)
    elif raw is not None:
        init.fail("poses", raw, 'only with mode = "poses"')
    init.finish()
    obstacles = read_obstacles(top.tables("obstacles"))

    sw = top.table("swarm")
    cone = sw.number(
        "cone", math.pi / 3, gt=0.0, le=math.pi, what="half-angle of the blocking cone [rad] (4.14)"
    )
    safety = SafetyParams(
        vehicle_length=length,
        s_safe=sw.number("s_safe", 2.5, ge=0.0, le=1e3, what="safety radius in vehicle lengths (4.14)"),
        k_f=sw.number("k_f", 0.05, ge=0.0, le=1e3, what="growth of the radius with the slot distance (4.14)"),
        cone=cone,
        bearing="absolute"
        if sw.string("bearing", "relative", choices=BEARINGS) == "absolute"
        else "relative",
        close_range=sw.number(
            "close_range", 5.0, ge=0.0, le=MAX_SPACING, what="close-range half-plane block [m]"
        ),
    )
    steering = sw.string("steering", "turn-rate", choices=STEERING)
    backend = sw.string("backend", "numpy", choices=BACKENDS)
    if backend == "numba" and not _swarm_kernel.available():
        sw.fail("backend", backend, "needs numba, which is not installed: pip install 'formationlab[fast]'")
    fitness_math = sw.string("math", "exact", choices=MATH)  # "fast": cheaper arithmetic, both backends
    objective = sw.string("objective", "min", choices=OBJECTIVES)  # "printed": maximised, erratum E11
    aim = sw.string("aim", "behind", choices=AIMS)  # "intercept": where a straight drive meets the slot
    if objective == "printed" and backend == "numba":
        sw.fail("objective", objective, "runs on backend 'numpy' only")
    gamma_what = "steering bound (4.10): a turn rate [rad/s], or a steering angle < pi/2 for bicycle"
    values: dict[str, Any] = {
        "v_max": sw.number("v_max", 2.0, gt=0.0, le=MAX_SPEED, what="speed bound (4.9) [m/s]"),
        "gamma_max": sw.number("gamma_max", 0.4, gt=0.0, le=MAX_TURN_RATE, what=gamma_what),
        "k_back": sw.number("k_back", 0.85, what="pseudo-target offset behind the slot (4.4)"),
        "k_lat": sw.number("k_lat", 0.05, what="pseudo-target lateral offset (4.4)"),
        "angle_weight": sw.number("angle_weight", 1.0, ge=0.0, what="weight of |theta| in (4.6) [m/rad]"),
        "v_rev": sw.number("v_rev", 0.5, ge=0.0, le=MAX_SPEED, what="reverse speed of the release [m/s]"),
        "particles": sw.integer("particles", 20, ge=1, le=10_000, what="particles per robot"),
        "iterations": sw.integer("iterations", 10, ge=1, le=10_000, what="PSO iterations per step"),
        "rotate_when_frozen": bool(sw.raw("rotate_when_frozen", True)),
        "cycles": bool(sw.raw("cycles", False)),
        "starvation_steps": sw.integer(
            "starvation_steps", 0, ge=0, le=10_000_000, what="frozen steps before a release"
        ),
        "min_release_steps": sw.integer(
            "min_release_steps", 0, ge=0, le=10_000_000, what="shortest release [steps]"
        ),
        "swap_steps": sw.integer("swap_steps", 2, ge=0, le=100_000, what="frozen steps before a slot swap"),
        "swap_tolerance": sw.number("swap_tolerance", 10.0, ge=0.0, what="allowed growth of a swap [m]"),
    }
    if steering == "bicycle" and not values["gamma_max"] < math.pi / 2:
        sw.fail("gamma_max", values["gamma_max"], "a steering angle must be < pi/2 for bicycle steering")
    try:
        params = SwarmParams(
            dt=dt,
            steering="bicycle" if steering == "bicycle" else "turn-rate",
            safety=safety,
            backend="numba" if backend == "numba" else "numpy",
            objective="printed" if objective == "printed" else "min",
            math="fast" if fitness_math == "fast" else "exact",
            aim="intercept" if aim == "intercept" else "behind",
            **values,
        )
    except ValueError as exc:  # a combination the fields above cannot see alone
        sw.fail("steering", steering, str(exc))
    if steering == "bicycle" and not (lengths == length).all():
        veh.fail("length", veh.data.get("length"), "bicycle steering needs one length (the wheelbase L_v)")
    assignment = sw.string("assignment", "hungarian", choices=ASSIGNMENTS)
    radius = sw.number("radius", 3.0, gt=0.0, what="reach radius for the establishment time [m]")
    site_file = sw.number("site", 70.0, gt=0.0, what="site half-width [m]")
    site = site_file if _given(overrides, "swarm.site") else k * site_file
    for key in ("rotate_when_frozen", "cycles"):
        if not isinstance(sw.data.get(key, True), bool):
            sw.fail(key, sw.data[key], "expected true or false")
    rho = 0.5 * float(np.hypot(lengths, widths).max())
    instants = np.append(np.linspace(0.0, t_final, 241), formation.change_times)
    reach = max(float(np.abs(formation.at(float(tt))).max()) for tt in instants if tt <= t_final) + rho
    auto = top.raw("scale", "auto") == "auto"
    if k > 1.0 and auto and not _given(overrides, "swarm.site") and reach + SITE_MARGIN > site:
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
    sw.finish()
    for key, rng_ in (("x", xr), ("y", yr)):
        if max(abs(v) for v in rng_) > site:
            init.fail(key, rng_, f"the start region must lie inside the site, within +-{site:g} m")
    claims = tuple(_claim(c, kinds_for("swarm"), "swarm", m) for c in top.tables("claims"))
    safety_spec = _safety(top.table("safety"), "freeze", leader_follower=False)
    top.finish()
    footprints = np.column_stack([lengths, widths])
    if poses is not None:
        check_start(source, start_conflicts(poses, footprints, obstacles, site))
    moved = [(c, a, b) for c, a, b in (("x", x_file, xr), ("y", y_file, yr)) if a != b]
    changes = [f"t_final {_shown(t_file)} -> {_shown(t_final)} s"] if t_final != t_file else []
    if moved:
        changes.append("start region " + ", ".join(f"{c} {_shown(a)} -> {_shown(b)} m" for c, a, b in moved))
    if site != site_file:
        changes.append(f"site {_shown(site_file)} -> {_shown(site)} m")
    scaled = ""
    if changes:
        how = 'scale = "auto"' if auto else f"scale = {k:g}"
        scaled = (
            f"{name}: scaled by {k:.3g} for {m} vehicles ({how}): {', '.join(changes)}; "
            "set scale = 1 to keep the file's sizes (a value given by --set is never scaled)"
        )
    return SwarmScenario(
        name=name,
        params=params,
        formation=formation,
        t_final=t_final,
        n_vehicles=m,
        vehicle_width=width,
        radius=radius,
        site=site,
        assignment=assignment,
        region=(xr[0], xr[1], yr[0], yr[1]),
        min_start_separation=sep,
        slot_clearance=clear,
        poses=poses,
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


def _changes(form: TableReader) -> tuple[list[float], list[str]]:
    """``change_time`` and ``change_to``: one change, or lists of increasing times and their patterns."""
    raw_t, raw_p = form.raw("change_time", None), form.raw("change_to", None)
    if raw_t is None and raw_p is None:
        return [], []
    if isinstance(raw_t, list) or isinstance(raw_p, list):
        if not (isinstance(raw_t, list) and isinstance(raw_p, list) and len(raw_t) == len(raw_p) > 0):
            form.fail("change_to", raw_p, "give change_time and change_to as lists of the same length")
        times = form.numbers("change_time", len(raw_t), what="pattern change times [s]")
        patterns = list(raw_p)
    else:
        if raw_t is None or raw_p in (None, ""):
            form.fail("change_to", raw_p, "give change_time and change_to together")
        t = form.number("change_time", gt=0.0, allow_inf=True, what="pattern change time [s]")
        if not math.isfinite(t):
            return [], []
        times, patterns = [t], [raw_p]
    if any(not (t > 0 and math.isfinite(t)) for t in times) or any(
        b <= a for a, b in itertools.pairwise(times)
    ):
        form.fail("change_time", raw_t, "times must be finite, > 0 and increasing")
    for p in patterns:
        if p not in PATTERNS:
            form.fail("change_to", raw_p, "allowed: " + ", ".join(f'"{c}"' for c in PATTERNS))
    return times, [str(p) for p in patterns]


def _points(tab: TableReader, key: str, raw: Any, m: int, width: int = 2) -> FloatArray:
    ok = isinstance(raw, list) and len(raw) == m
    ok = ok and all(isinstance(p, list) and len(p) == width and all(finite_number(x) for x in p) for p in raw)
    if not ok:
        tab.fail(key, _Missing if raw is None else raw, f"expected {m} rows of {width} finite numbers")
    arr = np.asarray(raw, dtype=float)
    if np.abs(arr).max() > MAX_COORDINATE:
        tab.fail(key, raw, f"values must be within +-{MAX_COORDINATE:g}")
    return arr


def _coincident(points: FloatArray) -> tuple[int, int] | None:
    """The first pair of rows closer than 1 mm, or None."""
    pts = np.asarray(points, dtype=float)
    for i in range(pts.shape[0] - 1):
        near = np.flatnonzero(np.hypot(*(pts[i + 1 :] - pts[i]).T) < 1e-3)
        if near.size:
            return i, i + 1 + int(near[0])
    return None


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
    mode = tab.string("mode", "fixed", choices=TUNING_MODES)
    box = tab.numbers("box", 2, [0.1, 2.0], what="[lambda_min, lambda_max]")
    if not 0 < box[0] <= box[1]:
        tab.fail("box", box, "need 0 < lambda_min <= lambda_max")
    n_p = tab.integer("particles", 10, ge=1, le=10_000, what="particles per swarm")
    n_it = tab.integer("iterations", 10, ge=1, le=10_000, what="PSO iterations per step")
    w = tab.number("w", CLERC_KENNEDY[0], what="inertia weight")
    if abs(w) > 10:
        tab.fail("w", w, "must be within +-10 (stable PSO needs -1 < w < 1, docs/theory.md §6.3)")
    c1 = tab.number("c1_max", CLERC_KENNEDY[1], ge=0.0, what="acceleration toward the group best")
    c2 = tab.number("c2_max", CLERC_KENNEDY[2], ge=0.0, what="acceleration toward the personal best")
    for key, value in (("c1_max", c1), ("c2_max", c2)):
        if value > 10:
            tab.fail(key, value, "must be <= 10 (stable PSO needs c < 2 (1 + w), docs/theory.md §6.3)")
    reinit = tab.integer("max_reinit", 10, ge=0, le=1000, what="re-draws of infeasible initial particles")
    tab.finish()
    options = PSOOptions(n_particles=n_p, max_iter=n_it, w=w, c1_max=c1, c2_max=c2, max_reinit=reinit)
    return TuningSpec(mode="fixed" if mode == "fixed" else mode, box=(box[0], box[1]), options=options)  # type: ignore[arg-type]


def _formation(tab: TableReader) -> Formation:
    scheme = tab.string("scheme")
    custom = 'any other tree: scheme = "custom" with [[formation.robots]] tables (docs/schemes.md)'
    if scheme not in (*SCHEMES, "custom"):
        allowed = ", ".join(f'"{c}"' for c in (*SCHEMES, "custom"))
        tab.fail("scheme", scheme, f"{did_you_mean(scheme, list(SCHEMES))}allowed: {allowed}; {custom}")
    side = tab.string("side", "left", choices=("left", "right"))
    if tab.has("side") and scheme not in SIDED_SCHEMES:
        tab.fail("side", side, f"only line schemes have a side: {', '.join(SIDED_SCHEMES)}; {custom}")
    spacing = tab.number("spacing", 1.0, gt=0.0, le=MAX_SPACING, what="spacing d [m]")
    robots = tab.tables("robots")
    if scheme != "custom":
        n = tab.integer("n_followers", 4, ge=1, le=MAX_FOLLOWERS, what="number of followers")
        if robots:
            tab.fail("robots", tab.data["robots"], 'only with scheme = "custom"')
        try:
            form = build_scheme(scheme, n, spacing, side)
        except ValueError as exc:
            tab.fail("n_followers", n, str(exc))
        tab.finish()
        return form
    n_given = tab.integer("n_followers", len(robots) or 1, ge=1, what="number of followers")
    if not robots:
        tab.fail("robots", tab.data.get("robots", []), 'scheme = "custom" needs [[formation.robots]] tables')
    parent = [-1]
    offsets = [[math.nan] * 4]
    for j, r in enumerate(robots, start=1):
        p = r.integer("parent", ge=0, what="index of an earlier robot")
        if p >= j:
            r.fail("parent", p, f"must be an earlier robot (0..{j - 1}); robot 0 is the leader")
        H = r.number("H", what="offset H [m]")
        K = r.number("K", what="offset K [m]")
        L = r.number("L", what="offset L [m]")
        if L == 0:
            r.fail(
                "L",
                L,
                "L = 0 makes eq. (2.11) singular (det A = L); for a line use H = L != 0 (docs/theory.md §4.2)",  # noqa: E501
            )
        if L < 0:
            r.fail("L", L, "must be > 0: with L < 0 the stable branch drives reversed (docs/theory.md §5.2)")
        R = r.number("R", what="offset R [m]")
        r.finish()
        parent.append(p)
        offsets.append([x * spacing for x in (H, K, L, R)])
    if n_given != len(robots):
        tab.fail("n_followers", n_given, f"must equal the number of robots tables ({len(robots)})")
    tab.finish()
    form = Formation(parent=np.asarray(parent, dtype=np.int64), offsets=np.asarray(offsets), name="custom")
    slots = form.slots()
    pair = _coincident(slots)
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
    pose = tab.numbers("pose", 3, [0.0, 0.0, 0.0], what="x [m], y [m], theta [rad]")
    if max(abs(x) for x in pose) > MAX_COORDINATE:
        tab.fail("pose", pose, f"coordinates and heading must be within +-{MAX_COORDINATE:g}")
    has_path, has_seg = tab.has("path"), tab.has("segments")
    segs = tab.raw("segments", None)
    if has_path == has_seg:
        tab.used.add("path")
        tab.fail(
            "path", tab.data.get("path", _Missing), "give exactly one of path (a built-in name) or segments"
        )
    if has_path:
        path = builtin_path(tab.string("path", choices=tuple(BUILTIN_PATHS)))
    else:
        if not isinstance(segs, list) or not segs:
            tab.fail("segments", segs, "expected a list of [duration, v, omega] rows")
        rows = []
        for i, s in enumerate(segs):
            ok = isinstance(s, list) and len(s) == 3
            ok = ok and all(finite_number(x) for x in s)
            if not ok:
                tab.fail_at(f"{tab.field('segments')}[{i}]", s, "expected [duration s, v m/s, omega rad/s]")
            if s[0] <= 0:
                tab.fail_at(f"{tab.field('segments')}[{i}]", s, "duration must be > 0")
            if abs(s[1]) > MAX_SPEED or abs(s[2]) > MAX_TURN_RATE or s[0] > MAX_NUMBER:
                tab.fail_at(
                    f"{tab.field('segments')}[{i}]",
                    s,
                    f"need |v| <= {MAX_SPEED:g} m/s, |omega| <= {MAX_TURN_RATE:g} rad/s and "
                    f"duration <= {MAX_NUMBER:g} s",
                )
            rows.append([float(x) for x in s])
        path = Path(segments=np.asarray(rows), name="custom")
    tab.finish()
    return path, (pose[0], pose[1], pose[2])


def _gains(tab: TableReader) -> tuple[float, float]:
    lx = tab.number("lambda_x", 0.5, gt=0.0, what="error attenuation rate [1/s]")
    ly = tab.number("lambda_y", 0.5, gt=0.0, what="error attenuation rate [1/s]")
    tab.finish()
    return lx, ly


def _bounds(tab: TableReader) -> Bounds:
    v_max = tab.number(
        "v_max", math.inf, gt=0.0, allow_inf=True, what=f"speed limit [m/s], > 0, <= {MAX_SPEED:g} or inf"
    )
    if math.isfinite(v_max) and v_max > MAX_SPEED:
        tab.fail("v_max", v_max, f"must be <= {MAX_SPEED:g} m/s, or inf (no limit)")
    omega_max = tab.number("omega_max", math.inf, gt=0.0, allow_inf=True, what="turn-rate limit [rad/s], > 0")
    if math.isfinite(omega_max) and omega_max > MAX_TURN_RATE:
        tab.fail("omega_max", omega_max, f"must be <= {MAX_TURN_RATE:g} rad/s, or inf (no limit)")
    v_min = tab.number("v_min", -v_max, allow_inf=True, what="lowest speed [m/s]")
    if not v_min < v_max:
        tab.fail("v_min", v_min, f"must be < v_max = {v_max:g}")
    tab.finish()
    return Bounds(v_min=v_min, v_max=v_max, omega_max=omega_max)


def _initial(tab: TableReader, n: int) -> InitialSpec:
    mode = tab.string("mode", "slots", choices=("slots", "random", "poses"))
    pj = tab.number("position_jitter", 0.0, ge=0.0, what="uniform half-width [m]")
    hj = tab.number("heading_jitter", 0.0, ge=0.0, what="uniform half-width [rad]")
    dist = tab.numbers("distance", 2, [8.0, 20.0], what="[d_min, d_max] from the leader [m]")
    if not 0 <= dist[0] <= dist[1]:
        tab.fail("distance", dist, "need 0 <= d_min <= d_max")
    head = tab.numbers("heading", 2, [-math.pi, math.pi], what="[lo, hi] [rad]")
    if not head[0] <= head[1]:
        tab.fail("heading", head, "need lo <= hi")
    poses_raw = tab.raw("poses", None)
    poses = None
    if mode == "poses":
        ok = isinstance(poses_raw, list) and len(poses_raw) == n - 1
        ok = ok and all(
            isinstance(p, list) and len(p) == 3 and all(finite_number(x) for x in p) for p in poses_raw
        )
        if not ok:
            shown = _Missing if poses_raw is None else poses_raw
            tab.fail("poses", shown, f"expected {n - 1} follower poses [x, y, theta]")
        poses = np.asarray(poses_raw, dtype=float)
        if np.abs(poses).max() > MAX_COORDINATE:
            tab.fail("poses", poses_raw, f"coordinates and headings must be within +-{MAX_COORDINATE:g}")
        pair = _coincident(poses[:, :2])
        if pair is not None:
            tab.fail(
                "poses", poses_raw, f"followers {pair[0] + 1} and {pair[1] + 1} start at the same position"
            )
    elif poses_raw is not None:
        tab.fail("poses", poses_raw, 'only with mode = "poses"')
    tab.finish()
    return InitialSpec(
        mode="poses" if mode == "poses" else ("random" if mode == "random" else "slots"),
        position_jitter=pj,
        heading_jitter=hj,
        distance=(dist[0], dist[1]),
        heading=(head[0], head[1]),
        poses=poses,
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
    cid = tab.string("id")
    text = tab.string("text", "")
    kind_name = tab.string("kind", choices=tuple(kinds))
    threshold = tab.number("threshold", what="threshold of the check")
    kind = kinds[kind_name]
    compare = tab.string("compare", kind.compare, choices=("<", ">"))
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
    return ClaimSpec(id=cid, text=text, kind=kind_name, threshold=threshold, params=params, compare=compare)
