"""The scenario tables declared as data, the generic reader of a declared table, and their docs tables.

Each declared table is a :class:`~formationlab.core.settings.Table` in :data:`TABLES`: ``[swarm]``
lives beside the controller it configures (:data:`formationlab.control.swarm.settings.SWARM`, the
source of ``SwarmParams``'s defaults); the others live here: the leader-follower ``[formation]``,
``[[formation.robots]]``, ``[leader]``, ``[gains]``, ``[bounds]``, ``[initial]``, ``[tuning]`` and
``[vehicles]``, the swarm's ``[vehicles]``, ``[formation]`` and ``[initial]``, ``[[obstacles]]`` (one
table per shape, :data:`OBSTACLES`), and two made when a file is read from the tables they depend on:
``[safety]`` (:func:`safety_table`, from control/safety/methods.py's methods and their fields) and
``[[claims]]`` (:func:`claim_table`, from the controller's claim kinds).
:func:`read_table` reads a file's table from its declaration through
:class:`~formationlab.scenarios._reader.TableReader`, so every message keeps the form
``FILE: TABLE.FIELD = VALUE: ALLOWED``. :func:`markdown_table` renders the field table of
docs/scenarios.md, and :func:`write_docs` writes every declared table into the page between its
``<!-- schema: NAME -->`` and ``<!-- /schema -->`` lines (tests/scenarios/test_schema.py fails until it
has: ``python -c "from formationlab.scenarios.schema import write_docs; write_docs()"``).
"""

from __future__ import annotations

import itertools
import math
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal

import numpy as np

from formationlab._typing import FloatArray
from formationlab.control.safety.methods import METHODS, SafetyField, method_fields, safety_method
from formationlab.control.swarm.controller import PATTERNS, SpeedProfile
from formationlab.control.swarm.settings import SWARM
from formationlab.control.tuning import TuningMode
from formationlab.core.formations import SCHEMES, SIDED_SCHEMES
from formationlab.core.paths import BUILTIN_PATHS
from formationlab.core.settings import (
    MAX_COORDINATE,
    MAX_SPACING,
    MAX_SPEED,
    MAX_TURN_RATE,
    REQUIRED,
    Rule,
    Setting,
    Table,
    one_of,
)
from formationlab.core.shapes import Circle, Obstacle, Polygon, rectangle
from formationlab.optim.pso import CLERC_KENNEDY
from formationlab.results.claims import ClaimKind, kinds_for
from formationlab.scenarios._reader import MAX_NUMBER, MISSING, TableReader, did_you_mean, finite_number
from formationlab.scenarios._world import coincident, read_points, read_sizes, simple_polygon, tab_number

__all__ = [
    "BOUNDS",
    "FORMATION",
    "GAINS",
    "LEADER",
    "MAX_FOLLOWERS",
    "OBSTACLES",
    "OBSTACLE_SHAPES",
    "ROBOT",
    "SWARM_FORMATION",
    "SWARM_INITIAL",
    "SWARM_TRIGGER",
    "TABLES",
    "TRIGGER",
    "TUNING",
    "VEHICLES",
    "claim_table",
    "markdown_table",
    "read_obstacles",
    "read_table",
    "render_docs",
    "safety_table",
    "scaled_region",
    "write_docs",
]

_RATE = "error attenuation rate [1/s]"
#: ``[gains]`` of a leader-follower scenario: the rates of (2.10)-(2.11).
GAINS = Table(
    "gains",
    (
        Setting("lambda_x", float, 0.5, _RATE, gt=0.0),
        Setting("lambda_y", float, 0.5, _RATE, gt=0.0),
    ),
)

#: ``[bounds]`` of a leader-follower scenario: the actuator limits every robot's commands are clipped to.
BOUNDS = Table(
    "bounds",
    (
        Setting(
            "v_max",
            float,
            math.inf,
            f"speed limit [m/s], > 0, <= {MAX_SPEED:g} or inf",
            gt=0.0,
            allow_inf=True,
        ),
        Rule(
            "v_max-bounded",
            "v_max",
            lambda v: math.isfinite(v["v_max"]) and v["v_max"] > MAX_SPEED,
            f"must be <= {MAX_SPEED:g} m/s, or inf (no limit)",
        ),
        Setting("omega_max", float, math.inf, "turn-rate limit [rad/s], > 0", gt=0.0, allow_inf=True),
        Rule(
            "omega_max-bounded",
            "omega_max",
            lambda v: math.isfinite(v["omega_max"]) and v["omega_max"] > MAX_TURN_RATE,
            f"must be <= {MAX_TURN_RATE:g} rad/s, or inf (no limit)",
        ),
        Setting(
            "v_min",
            float,
            lambda v: -v["v_max"],
            "lowest speed [m/s]",
            allow_inf=True,
            shown="`-v_max`",
            note="`0` forbids reversing",
        ),
        Rule(
            "v_min-below-v_max",
            "v_min",
            lambda v: not v["v_min"] < v["v_max"],
            "must be < v_max = {v_max:g}",
            doc="`v_min` $<$ `v_max`",
        ),
    ),
)

#: Largest number of followers a scenario may have.
MAX_FOLLOWERS = 100_000
_CUSTOM = 'any other tree: scheme = "custom" with [[formation.robots]] tables (docs/schemes.md)'


def _scheme(tab: TableReader, _: Setting, values: Mapping[str, Any]) -> str:
    """``[formation] scheme``: a named scheme or ``"custom"``; a near miss is named, with the custom way."""
    scheme = tab.string("scheme")
    if scheme not in (*SCHEMES, "custom"):
        allowed = ", ".join(f'"{c}"' for c in (*SCHEMES, "custom"))
        tab.fail("scheme", scheme, f"{did_you_mean(scheme, list(SCHEMES))}allowed: {allowed}; {_CUSTOM}")
    return scheme


def _side(tab: TableReader, s: Setting, values: Mapping[str, Any]) -> str:
    """``[formation] side``: only a line scheme has one."""
    side = tab.string("side", s.default, choices=s.allowed)
    if tab.has("side") and values["scheme"] not in SIDED_SCHEMES:
        tab.fail("side", side, f"only line schemes have a side: {', '.join(SIDED_SCHEMES)}; {_CUSTOM}")
    return side


def _robot_tables(tab: TableReader, _: Setting, values: Mapping[str, Any]) -> list[TableReader]:
    """``[[formation.robots]]``: the tables, read one by one with :data:`ROBOT` by the caller."""
    return tab.tables("robots")


def _n_followers(tab: TableReader, _: Setting, values: Mapping[str, Any]) -> int:
    """``n_followers``: a named scheme's size (4 by default); with ``"custom"`` the robots tables'."""
    robots = values["robots"]
    if values["scheme"] != "custom":
        n = tab.integer("n_followers", 4, ge=1, le=MAX_FOLLOWERS, what="number of followers")
        if robots:
            tab.fail("robots", tab.data["robots"], 'only with scheme = "custom"')
        return n
    n = tab.integer("n_followers", len(robots) or 1, ge=1, what="number of followers")
    if not robots:
        tab.fail("robots", tab.data.get("robots", []), 'scheme = "custom" needs [[formation.robots]] tables')
    return n


#: ``[formation]`` of a leader-follower scenario: a named scheme, or a custom tree of robots tables.
FORMATION = Table(
    "formation",
    (
        Setting(
            "scheme",
            str,
            REQUIRED,
            "the formation tree",
            read=_scheme,
            shape="string",
            note='a name of `SCHEMES` (see [schemes.md](schemes.md)) or `"custom"`',
        ),
        Setting(
            "side",
            Literal["left", "right"],
            "left",
            "which side a line grows to",
            read=_side,
            shape="string",
            note='`"left"` or `"right"`; only for the line schemes (`SIDED_SCHEMES`), rejected for the '
            "others",
        ),
        Setting(
            "spacing",
            float,
            1.0,
            "spacing d [m]",
            gt=0.0,
            le=MAX_SPACING,
            note="multiplies H, K, L, R (custom rows too)",
        ),
        Setting(
            "robots",
            list,
            [],
            "the robots of a custom tree",
            read=_robot_tables,
            shape="array of tables",
            shown="none",
            note='`[[formation.robots]]`, only with `scheme = "custom"`, and then at least one; table $k$ '
            "(from 1) is robot $k$, with the fields below",
        ),
        Setting(
            "n_followers",
            int,
            4,
            "number of followers",
            read=_n_followers,
            shape="integer",
            note=f"$1 \\dots {MAX_FOLLOWERS}$; `wedge`, `wedge-tree`, `diamond` and `diamond-tree` need "
            'exactly 4; with `"custom"` it is optional and must equal the number of `robots` tables',
        ),
    ),
)

_SPACED = "times `spacing`"
#: One ``[[formation.robots]]`` table of a custom tree: robot ``robot`` (from 1), its parent and offsets.
#: The reader passes ``robot`` and ``earlier`` (``robot - 1``, the last robot it may follow).
ROBOT = Table(
    "formation.robots",
    (
        Setting("parent", int, REQUIRED, "index of an earlier robot", ge=0, note="robot 0 is the leader"),
        Rule(
            "parent-earlier",
            "parent",
            lambda v: v["parent"] >= v["robot"],
            "must be an earlier robot (0..{earlier}); robot 0 is the leader",
            uses=("robot",),
            doc="`parent` $<$ the robot's own index $k$ (its table's place, from 1)",
        ),
        Setting("H", float, REQUIRED, "offset H [m]", note=_SPACED),
        Setting("K", float, REQUIRED, "offset K [m]", note=_SPACED),
        Setting("L", float, REQUIRED, "offset L [m]", note=_SPACED),
        Rule(
            "L-nonzero",
            "L",
            lambda v: v["L"] == 0,
            "L = 0 makes eq. (2.11) singular (det A = L); for a line use H = L != 0 (docs/theory.md §4.2)",
        ),
        Rule(
            "L-positive",
            "L",
            lambda v: v["L"] < 0,
            "must be > 0: with L < 0 the stable branch drives reversed (docs/theory.md §5.2)",
        ),
        Setting("R", float, REQUIRED, "offset R [m]", note=_SPACED),
    ),
)


def _sizes(tab: TableReader, s: Setting, values: Mapping[str, Any]) -> FloatArray:
    """A vehicle size: one number for all ``count`` vehicles or a list of ``count`` numbers."""
    return read_sizes(tab, s.name, values["count"], s.default, ge=s.ge or 0.0, what=s.doc)


_MOTION = "[theory §12.4](theory.md#124-the-motion-the-robot-makes)"
_SIZES = "one number or a list of `count` numbers, each $> 0$, $\\le 10^6$"
_VEHICLES = "[`[vehicles]` and `[[obstacles]]`](#vehicles-and-obstacles-both-controllers)"
#: ``[vehicles]`` of a swarm scenario: how many vehicles, and their footprints.
SWARM_VEHICLES = Table(
    "swarm.vehicles",
    (
        Setting("count", int, 7, "number of vehicles", ge=1, le=100_000),
        Setting(
            "length",
            float,
            3.0,
            "vehicle length L_v [m]",
            ge=0.0,
            read=_sizes,
            shape="number or list",
            note=f"{_SIZES}; $L_v$ of (4.5), (4.14) (per pair: $s_{{safe}}(L_i + L_j)/2$) and the bicycle's "
            f"wheelbase (one length only); see {_VEHICLES}",
        ),
        Setting(
            "width",
            float,
            2.0,
            "vehicle width [m]",
            ge=0.0,
            read=_sizes,
            shape="number or list",
            note=f"{_SIZES}; used by the guard, the overlap test and the plots",
        ),
        Setting(
            "accel",
            float,
            0.0,
            "acceleration limit [m/s²]",
            ge=0.0,
            le=1e4,
            note="braking too; the plant ramps the speed at it and the guard checks that motion "
            f"({_MOTION}); 0: none, the command acts at once",
        ),
        Setting(
            "rot_accel",
            float,
            0.0,
            "turn-rate acceleration limit [rad/s²]",
            ge=0.0,
            le=1e4,
            note=f"as `accel`, for the turn rate ({_MOTION}); 0: none",
        ),
    ),
)

#: ``[plant]`` of a swarm scenario: when a command takes effect and how it is rounded (docs/theory.md §12.4).
PLANT = Table(
    "swarm.plant",
    (
        Setting(
            "latency",
            float,
            0.0,
            "command latency [s]",
            ge=0.0,
            le=10.0,
            note="a command becomes the robots' target this long after it is issued (the previous one "
            f"acts until then); the guard checks that motion ({_MOTION}); 0: at once",
        ),
        Setting(
            "quantize",
            list,
            [0.0, 0.0],
            "command steps [m/s, deg/s]",
            length=2,
            note="each command is rounded to these steps (speed, turn rate) before it acts, as the guard "
            "checks it; `[0.001, 1.0]` is ARCOS's `VEL` in mm/s and `RVEL` in whole deg/s; 0: none",
        ),
        Rule(
            "quantize-steps",
            "quantize",
            lambda v: not (0 <= v["quantize"][0] <= 100 and 0 <= v["quantize"][1] <= 360),
            "need a speed step in [0, 100] m/s and a turn-rate step in [0, 360] deg/s",
        ),
    ),
)

InitialMode = Literal["slots", "random", "poses"]


def _follower_poses(tab: TableReader, _: Setting, values: Mapping[str, Any]) -> FloatArray | None:
    """``[initial] poses``: ``n - 1`` follower poses ``[x, y, theta]`` with ``mode = "poses"``, else none."""
    raw = tab.raw("poses", None)
    n = values["n"]
    if values["mode"] != "poses":
        if raw is not None:
            tab.fail("poses", raw, 'only with mode = "poses"')
        return None
    ok = isinstance(raw, list) and len(raw) == n - 1
    ok = ok and all(isinstance(p, list) and len(p) == 3 and all(finite_number(x) for x in p) for p in raw)
    if not ok:
        tab.fail("poses", MISSING if raw is None else raw, f"expected {n - 1} follower poses [x, y, theta]")
    poses = np.asarray(raw, dtype=float)
    if np.abs(poses).max() > MAX_COORDINATE:
        tab.fail("poses", raw, f"coordinates and headings must be within +-{MAX_COORDINATE:g}")
    pair = coincident(poses[:, :2])
    if pair is not None:
        tab.fail("poses", raw, f"followers {pair[0] + 1} and {pair[1] + 1} start at the same position")
    return poses


_SLOTS, _RANDOM = "mode `slots`", "mode `random`"
#: ``[initial]`` of a leader-follower scenario: how the followers start (``n`` robots, the leader first).
INITIAL = Table(
    "initial",
    (
        Setting("mode", InitialMode, "slots", "how the followers start"),
        Setting("position_jitter", float, 0.0, "uniform half-width [m]", ge=0.0, note=_SLOTS),
        Setting("heading_jitter", float, 0.0, "uniform half-width [rad]", ge=0.0, note=_SLOTS),
        Setting("distance", list, [8.0, 20.0], "[d_min, d_max] from the leader [m]", length=2, note=_RANDOM),
        Rule(
            "distance-ordered",
            "distance",
            lambda v: not 0 <= v["distance"][0] <= v["distance"][1],
            "need 0 <= d_min <= d_max",
        ),
        Setting(
            "heading",
            list,
            [-math.pi, math.pi],
            "[lo, hi] [rad]",
            length=2,
            shown="`[-pi, pi]`",
            note=_RANDOM,
        ),
        Rule("heading-ordered", "heading", lambda v: not v["heading"][0] <= v["heading"][1], "need lo <= hi"),
        Setting(
            "poses",
            object,
            None,
            "follower poses",
            read=_follower_poses,
            shape="list of N-1 `[x, y, theta]`",
            shown="none",
            note='N-1 rows of finite numbers, required with `mode = "poses"` and rejected otherwise; no two '
            "followers at one position",
        ),
    ),
)


def scaled_region(values: Mapping[str, Any], key: str) -> list[float]:
    """The swarm's start region along ``key`` (``"x"``, ``"y"``) as run: the file's times ``scale``.

    ``values`` holds the read ``[initial]`` and the reader's context: ``scale`` (the factor) and
    ``KEY_given`` (an override gave it: never scaled).
    """
    if values[f"{key}_given"]:
        return list(values[key])
    return [values["scale"] * v for v in values[key]]


def _start_poses(tab: TableReader, _: Setting, values: Mapping[str, Any]) -> FloatArray | None:
    """``[initial] poses``: ``count`` rows ``[x, y, theta]`` with ``mode = "poses"``, else none."""
    raw = tab.raw("poses", None)
    if values["mode"] == "poses":
        return read_points(tab, "poses", raw, values["count"], width=3)
    if raw is not None:
        tab.fail("poses", raw, 'only with mode = "poses"')
    return None


_REGION = "the start region, scaled by `scale` unless given by an override (then as given)"
#: ``[initial]`` of a swarm scenario: a random start region or given poses (``count`` vehicles). The
#: reader passes ``count``, ``scale`` and ``x_given``, ``y_given``: the region's order is checked as run.
SWARM_INITIAL = Table(
    "swarm.initial",
    (
        Setting(
            "mode",
            Literal["region", "poses"],
            "region",
            "how the vehicles start",
            note='`"region"`: at random',
        ),
        Setting("x", list, [-68.0, -45.0], "[x_min, x_max] [m]", length=2, note=_REGION),
        Setting("y", list, [-30.0, 30.0], "[y_min, y_max] [m]", length=2, note=_REGION),
        Rule(
            "x-ordered",
            "x",
            lambda v: not scaled_region(v, "x")[0] <= scaled_region(v, "x")[1],
            "need x_min <= x_max",
            uses=("scale", "x_given"),
            shown=lambda v: scaled_region(v, "x"),
            doc="`x`: need x_min <= x_max, as scaled",
        ),
        Rule(
            "y-ordered",
            "y",
            lambda v: not scaled_region(v, "y")[0] <= scaled_region(v, "y")[1],
            "need y_min <= y_max",
            uses=("scale", "y_given"),
            shown=lambda v: scaled_region(v, "y"),
            doc="`y`: need y_min <= y_max, as scaled",
        ),
        Setting("min_separation", float, 8.0, "smallest distance between start positions [m]", ge=0.0),
        Setting("slot_clearance", float, 0.0, "smallest distance from any slot [m]", ge=0.0, note="at t = 0"),
        Setting(
            "poses",
            list,
            None,
            "the start poses",
            read=_start_poses,
            shape="list of `[x, y, theta]`",
            shown="none",
            note='only with `"poses"`, and then required: `count` rows `[x, y, theta]`, each within '
            "$\\pm 10^6$; headings wrapped",
        ),
    ),
)

_STABLE = "stable PSO needs {}, docs/theory.md §6.3"
#: ``[tuning]`` of a leader-follower scenario: how the rates are chosen (docs/pso-and-tuning.md).
TUNING = Table(
    "tuning",
    (
        Setting(
            "mode",
            TuningMode,
            "fixed",
            "how the rates are chosen",
            note='`"fixed"` (the `[gains]`), `"literal"` (reading A, the chapter\'s steps), `"one-step"` '
            '(reading C), `"offline"` (reading B)',
        ),
        Setting(
            "box",
            list,
            [0.1, 2.0],
            "[lambda_min, lambda_max]",
            length=2,
            note="the search box of both rates",
        ),
        Rule(
            "box-ordered",
            "box",
            lambda v: not 0 < v["box"][0] <= v["box"][1],
            "need 0 < lambda_min <= lambda_max",
        ),
        Setting("particles", int, 10, "particles per swarm", ge=1, le=10_000),
        Setting(
            "iterations",
            int,
            10,
            "PSO iterations per step",
            ge=1,
            le=10_000,
            note="per control step (per run for `offline`)",
        ),
        Setting("w", float, CLERC_KENNEDY[0], "inertia weight"),
        Rule(
            "w-bounded",
            "w",
            lambda v: abs(v["w"]) > 10,
            f"must be within +-10 ({_STABLE.format('-1 < w < 1')})",
        ),
        Setting("c1_max", float, CLERC_KENNEDY[1], "acceleration toward the group best", ge=0.0),
        Setting("c2_max", float, CLERC_KENNEDY[2], "acceleration toward the personal best", ge=0.0),
        Rule(
            "c1-bounded",
            "c1_max",
            lambda v: v["c1_max"] > 10,
            f"must be <= 10 ({_STABLE.format('c < 2 (1 + w)')})",
        ),
        Rule(
            "c2-bounded",
            "c2_max",
            lambda v: v["c2_max"] > 10,
            f"must be <= 10 ({_STABLE.format('c < 2 (1 + w)')})",
        ),
        Setting("max_reinit", int, 10, "re-draws of infeasible initial particles", ge=0, le=1000),
    ),
)

#: ``[vehicles]`` of a leader-follower scenario: each robot's footprint, leader first (``count``: N robots).
#: Without the table the robots are points; its defaults apply when it is there.
VEHICLES = Table(
    "vehicles",
    (
        Setting(
            "length",
            float,
            0.3,
            "robot length [m], leader first",
            ge=0.0,
            read=_sizes,
            shape="number or list",
            note=_SIZES.replace("`count`", "N"),
        ),
        Setting(
            "width",
            float,
            0.2,
            "robot width [m], leader first",
            ge=0.0,
            read=_sizes,
            shape="number or list",
            note=_SIZES.replace("`count`", "N"),
        ),
    ),
)


def _path_name(tab: TableReader, _: Setting, values: Mapping[str, Any]) -> str | None:
    """``[leader] path``: a built-in path's name, or ``None`` when ``segments`` are given (exactly one)."""
    tab.raw("segments", None)
    has_path, has_seg = tab.has("path"), tab.has("segments")
    if has_path == has_seg:
        tab.used.add("path")
        tab.fail(
            "path", tab.data.get("path", MISSING), "give exactly one of path (a built-in name) or segments"
        )
    return tab.string("path", choices=tuple(BUILTIN_PATHS)) if has_path else None


def _segments(tab: TableReader, _: Setting, values: Mapping[str, Any]) -> FloatArray | None:
    """``[leader] segments``: rows ``[duration, v, omega]`` of a custom path (``None`` with ``path``)."""
    if values["path"] is not None:
        return None
    segs = tab.raw("segments", None)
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
    return np.asarray(rows)


_ONE_PATH = "give exactly one of `path` and `segments`"
#: ``[leader]`` of a leader-follower scenario: the leader's start pose and its path.
LEADER = Table(
    "leader",
    (
        Setting("pose", list, [0.0, 0.0, 0.0], "x [m], y [m], theta [rad]", length=3, note="the start pose"),
        Rule(
            "pose-bounded",
            "pose",
            lambda v: max(abs(x) for x in v["pose"]) > MAX_COORDINATE,
            f"coordinates and heading must be within +-{MAX_COORDINATE:g}",
        ),
        Setting(
            "path",
            str,
            None,
            "a built-in leader path",
            read=_path_name,
            shape="string",
            shown="none",
            note="a name of `BUILTIN_PATHS`: "
            + ", ".join(f'`"{p}"`' for p in BUILTIN_PATHS)
            + f"; {_ONE_PATH}",
        ),
        Setting(
            "segments",
            list,
            None,
            "the leader's own path",
            read=_segments,
            shape="list of `[duration, v, omega]`",
            shown="none",
            note=f"durations $> 0$ [s], $\\le 10^9$; $|v| \\le {MAX_SPEED:g}$ [m/s], $|\\omega| \\le "
            f"{MAX_TURN_RATE:g}$ [rad/s]; {_ONE_PATH}",
        ),
    ),
)


def _custom_points(tab: TableReader, _: Setting, values: Mapping[str, Any]) -> FloatArray | None:
    """``[formation] points``: ``count`` distinct slots with ``pattern = "custom"``, else none."""
    points = tab.raw("points", None)
    if values["pattern"] != "custom":
        if points is not None:
            tab.fail("points", points, 'only with pattern = "custom"')
        return None
    slots = read_points(tab, "points", points, values["count"])
    pair = coincident(slots)
    if pair is not None:
        tab.fail(
            "points", points, f"slots {pair[0]} and {pair[1]} are the same point; every slot must differ"
        )
    return slots


def _change_times(tab: TableReader, _: Setting, values: Mapping[str, Any]) -> list[float]:
    """``change_time``: one time or a list of increasing ones, given with ``change_to`` (none: ``[]``)."""
    raw_t, raw_p = tab.raw("change_time", None), tab.raw("change_to", None)
    if raw_t is None and raw_p is None:
        return []
    if isinstance(raw_t, list) or isinstance(raw_p, list):
        if not (isinstance(raw_t, list) and isinstance(raw_p, list) and len(raw_t) == len(raw_p) > 0):
            tab.fail("change_to", raw_p, "give change_time and change_to as lists of the same length")
        times = tab.numbers("change_time", len(raw_t), what="pattern change times [s]")
    else:
        if raw_t is None or raw_p in (None, ""):
            tab.fail("change_to", raw_p, "give change_time and change_to together")
        t = tab.number("change_time", gt=0.0, allow_inf=True, what="pattern change time [s]")
        if not math.isfinite(t):
            return []
        times = [t]
    if any(not (t > 0 and math.isfinite(t)) for t in times) or any(
        b <= a for a, b in itertools.pairwise(times)
    ):
        tab.fail("change_time", raw_t, "times must be finite, > 0 and increasing")
    return times


def _change_patterns(tab: TableReader, _: Setting, values: Mapping[str, Any]) -> list[str]:
    """``change_to``: the pattern of each ``change_time`` (read with it)."""
    raw_p = tab.raw("change_to", None)
    if not values["change_time"]:
        return []
    patterns = list(raw_p) if isinstance(raw_p, list) else [raw_p]
    for p in patterns:
        if p not in PATTERNS:
            tab.fail("change_to", raw_p, "allowed: " + ", ".join(f'"{c}"' for c in PATTERNS))
    return [str(p) for p in patterns]


_SPEED = f"$\\ge 0$, $\\le {MAX_SPEED:g}$"
#: ``[formation]`` of a swarm scenario: the moving slots (``count`` of them) and their pattern changes.
SWARM_FORMATION = Table(
    "swarm.formation",
    (
        Setting("pattern", one_of((*PATTERNS, "custom")), "line", "the slots' pattern at t = 0"),
        Setting("spacing", float, 10.0, "slot spacing [m]", gt=0.0, le=MAX_SPACING),
        Setting(
            "points",
            list,
            None,
            "custom slots",
            read=_custom_points,
            shape="list of `[x, y]`",
            shown="none",
            note='only with `"custom"`, and then required: `count` distinct rows `[x, y]` [m], each within '
            "$\\pm 10^6$",
        ),
        Setting("speed_first", float, 0.40, "speed of slot 1 along +x [m/s]", ge=0.0, le=MAX_SPEED),
        Setting("speed_last", float, 0.55, "speed of the last slot along +x [m/s]", ge=0.0, le=MAX_SPEED),
        Setting(
            "speed_profile",
            SpeedProfile,
            "lateral",
            "how the slots' speeds go from first to last",
            note='`"index"` is the chapter\'s; see [swarm-control.md §9]'
            "(swarm-control.md#9-patterns-beyond-the-line-and-the-wedge-and-larger-groups)",
        ),
        Setting(
            "change_time",
            float,
            math.inf,
            "pattern change time(s) [s]",
            read=_change_times,
            shape="number or list",
            note="$> 0$ (`inf`: none), or a list of finite, increasing times; give it together with "
            "`change_to`",
        ),
        Setting(
            "change_to",
            str,
            "",
            "the pattern(s) after each change",
            read=_change_patterns,
            shape="string or list",
            note='a pattern name (not `"custom"`), or a list of them as long as `change_time`',
        ),
    ),
)


def _trigger_table(name: str, choices: tuple[str, ...], what: str, note: str) -> Table:
    """``[formation.trigger]`` of one controller: the narrow formation, the look-ahead and the margin."""
    return Table(
        name,
        (
            Setting("to", one_of(choices), REQUIRED, what, note=note),
            Setting(
                "lookahead",
                float,
                REQUIRED,
                "distance along the path ahead that is tested [m]",
                gt=0.0,
                le=MAX_SPACING,
                note="from the front of the formation (docs/theory.md §13)",
            ),
            Setting(
                "margin",
                float,
                0.0,
                "clearance added on each side of the formation's lateral span [m]",
                ge=0.0,
                le=MAX_SPACING,
            ),
            Setting(
                "enabled",
                bool,
                True,
                "whether the world may change the formation",
                note="`false` keeps the first formation throughout (the same scenario without the change)",
            ),
        ),
    )


#: ``[formation.trigger]`` of a leader-follower scenario: the tree held through a narrow passage.
TRIGGER = _trigger_table(
    "formation.trigger",
    tuple(SCHEMES),
    "the tree held through a narrow passage",
    "a name of `SCHEMES`, built with the formation's `n_followers`, `spacing` and `side`; every follower "
    "needs a zero-dynamics equilibrium in every turn of the leader's path (2.18)",
)
#: ``[formation.trigger]`` of a swarm scenario: the pattern held through a narrow passage.
SWARM_TRIGGER = _trigger_table(
    "swarm.formation.trigger",
    PATTERNS,
    "the pattern held through a narrow passage",
    'a pattern name (not `"custom"`), with the formation\'s `spacing`; not with `change_time`',
)


def _method_field(spec: SafetyField, names: tuple[str, ...]) -> Setting:
    """The ``[safety]`` field of a method's table entry: absent (``None``) or a number, with that method."""

    def read(tab: TableReader, s: Setting, values: Mapping[str, Any]) -> float | None:
        if not tab.has(s.name):
            return None  # absent: the filter module's default (not listed among the allowed fields)
        if values["method"] not in names:
            tab.fail(s.name, tab.raw(s.name), f"applies only to method = {' or '.join(map(repr, names))}")
        if spec.inclusive:
            return tab.number(s.name, ge=spec.low, what=spec.what)
        return tab.number(s.name, gt=spec.low, what=spec.what)

    bound = f"$\\ge {spec.low:g}$" if spec.inclusive else f"$> {spec.low:g}$"
    only = " or ".join(f'`"{m}"`' for m in names)
    note = f"{bound}; only with `method` = {only}" + (f"; default {spec.default}" if spec.default else "")
    return Setting(
        spec.name, float, None, spec.what, read=read, shape="number", shown="the filter's", note=note
    )


def _needs(values: Mapping[str, Any]) -> str:
    entry = safety_method(values["method"])
    return f"needs {' and '.join(entry.packages)}: pip install 'formationlab[{entry.extra}]'"


#: The leader-follower ``[safety]`` fields of ``method = "freeze"`` (a swarm takes them from ``[swarm]``).
_FREEZE_FIELDS = (
    Setting("vehicle_length", float, 0.3, "vehicle length L_v [m] of the freeze radius", gt=0.0),
    Setting(
        "s_safe",
        float,
        2.5,
        "blocking radius in vehicle lengths (4.14)",
        ge=0.0,
        note="robot $i$ is blocked by $j$ when $\\lvert p_j - p_i\\rvert < s_{safe} L_v$ (0.75 m by default; "
        "there is no slot term, $k_f = 0$) and $j$ is within the cone",
    ),
    Setting(
        "cone",
        float,
        math.pi / 3,
        "half-angle of the blocking cone [rad] (4.14)",
        gt=0.0,
        le=math.pi,
        shown=r"$\pi/3$",
        note="around the robot's heading; values above $\\pi$ act as $\\pi$",
    ),
    Setting("v_rev", float, 0.2, "reverse speed of a release [m/s]", ge=0.0, le=MAX_SPEED),
)


_SWARM_METHOD = (
    '`"freeze"`: the collision check, freeze and dead-lock release of [swarm-control.md §2]'
    "(swarm-control.md#2-assignment-collision-check-dead-locks), with the `[swarm]` fields `bearing`, "
    "`s_safe`, `k_f`, `cone`, `v_rev`, `cycles`, `starvation_steps`, `min_release_steps`, "
    '`rotate_when_frozen`; `"none"`: no safety filter, every robot applies its PSO answer (no `freeze`, '
    '`deadlock` or `release` events); `"orca"`, `"cbf"`: the baselines of [`[safety]`](#safety) above '
    "(`[safety]` extra; reverse speed `v_rev`), compared by `benchmarks/compare_safety.py`"
)


def safety_table(choices: tuple[str, ...], default: str, *, leader_follower: bool) -> Table:
    """The ``[safety]`` declaration for the methods ``choices`` (control/safety/methods.py's table).

    Its ``method`` and the methods' own fields come from the table as it is when the file is read, so a
    method added there is read like the others; a leader-follower table adds the freeze parameters.
    """
    note = "see the text below" if leader_follower else _SWARM_METHOD
    own = tuple(_method_field(spec, names) for spec, names in method_fields().values())
    available = Rule(
        "method-available",
        "method",
        lambda v: not safety_method(v["method"]).available(),
        _needs,
        doc="`method`: a method of an extra needs it installed (`pip install 'formationlab[safety]'`)",
    )
    freeze = _FREEZE_FIELDS if leader_follower else (_POSE_MARGIN,)
    return Table(
        "safety" if leader_follower else "swarm.safety",
        (
            Setting("method", one_of(choices), default, "the safety filter", note=note),
            *own,
            available,
            *freeze,
        ),
    )


_POSE_MARGIN = Setting(
    "pose_margin",
    float,
    0.0,
    "pose uncertainty [m]",
    ge=0.0,
    le=1e3,
    note="the guard keeps every footprint this much farther from the others, the obstacles and the site "
    "border, as a pose may be this far off ([theory §12.4](theory.md#124-the-motion-the-robot-makes))",
)


def claim_table(kinds: Mapping[str, ClaimKind]) -> Table:
    """A ``[[claims]]`` table's declaration for the claim kinds ``kinds`` (those of the controller).

    Made when a file is read, from :data:`~formationlab.results.claims.CLAIM_KINDS` as it is then, so a
    kind added there is a choice at once. The kind's own parameters (:attr:`ClaimKind.params`) follow
    these fields; the scenario reader reads them after the table (``_claim``).
    """

    def kind(tab: TableReader, s: Setting, values: Mapping[str, Any]) -> str:
        return tab.string(s.name, choices=tuple(kinds))

    return Table(
        "claims",
        (
            Setting("id", str, REQUIRED, "the claim's name", note="shown in reports"),
            Setting("text", str, "", "the claim in words"),
            Setting(
                "kind",
                str,
                REQUIRED,
                "what is checked",
                read=kind,
                shape="string",
                note="a key of `CLAIM_KINDS` (below)",
            ),
            Setting("threshold", float, REQUIRED, "threshold of the check"),
            Setting(
                "compare",
                Literal["<", ">"],
                lambda v: kinds[v["kind"]].compare,
                "the direction of the check",
                shown="the kind's",
                note="overrides the kind's",
            ),
        ),
    )


def _size(tab: TableReader, s: Setting, _: Mapping[str, Any]) -> float:
    """A required size of an obstacle, ``> 0`` and ``<= 1e6``."""
    raw = tab.raw(s.name)
    return tab_number(tab, s.name, raw, raw, s.ge or 0.0, s.doc)


def _vertices(tab: TableReader, _: Setting, values: Mapping[str, Any]) -> FloatArray:
    """A polygon's corners: at least 3 ``[x, y]``, finite, within +-1e6, edges not crossing."""
    raw = tab.raw("vertices")
    ok = isinstance(raw, list) and len(raw) >= 3
    ok = ok and all(
        isinstance(p, list)
        and len(p) == 2
        and all(isinstance(c, int | float) and not isinstance(c, bool) for c in p)
        for p in raw
    )
    if not ok:
        tab.fail("vertices", raw, "expected a list of at least 3 [x, y] points")
    try:
        verts = np.asarray(raw, dtype=float)
    except OverflowError:
        verts = np.full((1, 2), np.inf)
    if not (np.isfinite(verts).all() and np.abs(verts).max() <= MAX_COORDINATE):
        tab.fail("vertices", raw, f"coordinates must be finite and within +-{MAX_COORDINATE:g} m")
    if not simple_polygon(verts):
        tab.fail("vertices", raw, "the polygon must have an area and edges that do not cross")
    return verts


_CENTER = (
    Setting("center", list, REQUIRED, "[x, y] [m]", length=2, note="the centre"),
    Rule(
        "center-bounded",
        "center",
        lambda v: max(abs(v["center"][0]), abs(v["center"][1])) > MAX_COORDINATE,
        f"coordinates must be within +-{MAX_COORDINATE:g} m",
    ),
)
_OBSTACLE_SIZE = r"$> 0$, $\le 10^6$"
#: ``[[obstacles]]``: after its ``shape`` (a key here), each obstacle's fields, by shape.
OBSTACLES: dict[str, Table] = {
    "rectangle": Table(
        "obstacles.rectangle",
        (
            *_CENTER,
            Setting("length", float, REQUIRED, "length [m]", read=_size, shape="number", note=_OBSTACLE_SIZE),
            Setting("width", float, REQUIRED, "width [m]", read=_size, shape="number", note=_OBSTACLE_SIZE),
            Setting("heading", float, 0.0, "heading of the length [rad]"),
        ),
    ),
    "circle": Table(
        "obstacles.circle",
        (
            *_CENTER,
            Setting("radius", float, REQUIRED, "radius [m]", read=_size, shape="number", note=_OBSTACLE_SIZE),
        ),
    ),
    "polygon": Table(
        "obstacles.polygon",
        (
            Setting(
                "vertices",
                list,
                REQUIRED,
                "the corners, in order (either sense)",
                read=_vertices,
                shape="list of `[x, y]`",
                note="at least 3 points, finite and within $\\pm 10^6$ [m], with an area and no "
                "crossing edges; convex or not",
            ),
        ),
    ),
}
#: Shapes an ``[[obstacles]]`` table may have.
OBSTACLE_SHAPES: tuple[str, ...] = tuple(OBSTACLES)


def read_obstacles(tables: list[TableReader]) -> tuple[Obstacle, ...]:
    """The ``[[obstacles]]`` tables: ``shape``, then that shape's declared fields (:data:`OBSTACLES`)."""
    out: list[Obstacle] = []
    for tab in tables:
        shape = tab.string("shape", choices=OBSTACLE_SHAPES)
        v = read_table(tab, OBSTACLES[shape])
        if shape == "circle":
            out.append(Circle(v["center"][0], v["center"][1], v["radius"]))
        elif shape == "rectangle":
            out.append(rectangle(v["center"][0], v["center"][1], v["length"], v["width"], v["heading"]))
        else:
            out.append(Polygon(v["vertices"]))
        tab.finish()
    return tuple(out)


#: Every declared table by the name its docs block carries.
TABLES: dict[str, Table] = {
    t.name: t
    for t in (
        SWARM,
        SWARM_VEHICLES,
        PLANT,
        SWARM_FORMATION,
        SWARM_TRIGGER,
        SWARM_INITIAL,
        safety_table(tuple(m.name for m in METHODS), "freeze", leader_follower=False),
        FORMATION,
        ROBOT,
        TRIGGER,
        LEADER,
        GAINS,
        BOUNDS,
        INITIAL,
        TUNING,
        safety_table(tuple(m.name for m in METHODS), "none", leader_follower=True),
        VEHICLES,
        claim_table(kinds_for("leader-follower")),
        *OBSTACLES.values(),
    )
}


def read_setting(tab: TableReader, s: Setting, values: Mapping[str, Any] | None = None) -> Any:
    """The value of one declared field, checked as its kind and bounds say (the reader's messages).

    A callable default is computed from the ``values`` read before it (``v_min`` defaults to ``-v_max``).
    """
    if s.read is not None:
        return s.read(tab, s, values or {})
    if s.default is REQUIRED:
        default = MISSING  # the reader's "this field is required"
    else:
        default = s.default(values or {}) if callable(s.default) else s.default
    what = {"what": s.doc} if s.doc else {}
    if s.kind is bool:
        value = tab.raw(s.name, default)
        if not isinstance(value, bool):
            tab.fail(s.name, value, "expected true or false")
        return value
    if s.kind is int:
        ge = None if s.ge is None else int(s.ge)
        le = None if s.le is None else int(s.le)
        return tab.integer(s.name, default, ge=ge, le=le, **what)
    if s.kind is float:
        return tab.number(s.name, default, gt=s.gt, ge=s.ge, le=s.le, allow_inf=s.allow_inf, **what)
    if s.kind is list:
        return tab.numbers(s.name, s.length, default, what=s.doc)
    return tab.string(s.name, default, choices=s.allowed)


def read_table(tab: TableReader, table: Table, context: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Every field of ``table`` from ``tab``, by name; fields and rules in the declaration's order.

    The first field out of its range, or the first rule the fields read so far break, raises the
    :class:`~formationlab.scenarios._reader.ScenarioError` that names it. ``context`` holds the values of
    other tables that a rule reads (a dotted key such as ``vehicles.length`` is a field its message can
    name); they are returned too. The caller checks what only it can see and then calls ``tab.finish()``.
    """
    values: dict[str, Any] = dict(context or {})
    for entry in table.entries:
        if isinstance(entry, Rule):
            if entry.broken(values):
                fail = tab.fail_at if "." in entry.field else tab.fail  # a field of another table
                fail(entry.field, entry.value(values), entry.message(values))
        else:
            values[entry.name] = read_setting(tab, entry, values)
    return values


# --- the docs tables --------------------------------------------------------------------------------------

_KIND = {float: "number", int: "integer", bool: "boolean", str: "string"}
_PI = {math.pi: r"\pi", math.pi / 2: r"\pi/2", math.pi / 3: r"\pi/3"}


def _number(x: float) -> str:
    r"""A bound as the docs write it: ``\pi/3``, ``10000``, ``0.5``."""
    if isinstance(x, int):
        return str(x)
    return _PI.get(x, f"{x:g}")


def _kind(s: Setting) -> str:
    if s.shape:
        return s.shape
    if s.kind is list:
        return f"list of {s.length} numbers"
    return "string" if s.allowed is not None else _KIND[s.kind]


def _default(s: Setting) -> str:
    """The docs' default: the value, and the chapter's where ``preset = "chapter"`` gives another."""
    if s.shown:
        return s.shown
    if s.default is REQUIRED:
        return "required"
    if s.chapter is not REQUIRED:
        return f'{_value(s.default)} (`preset = "chapter"`: {_value(s.chapter)})'
    return _value(s.default)


def _value(x: Any) -> str:
    if isinstance(x, bool):
        return f"`{str(x).lower()}`"
    if isinstance(x, str):
        return f'`"{x}"`'
    if isinstance(x, list):
        return "`[" + ", ".join(map(repr, x)) + "]`"
    return f"`{x!r}`"


def _allowed(s: Setting) -> str:
    if s.read is not None:  # its reader checks it; the note says what is allowed
        return s.note
    if s.allowed is not None:
        return ", ".join(f'`"{c}"`' for c in s.allowed)
    if s.kind is bool:
        return "`true`, `false`"
    if s.kind is str:
        return "any"
    bounds = ((">", s.gt), (r"\ge", s.ge), (r"\le", s.le))
    parts = [f"${op} {_number(x)}$" for op, x in bounds if x is not None]
    if s.kind is list:
        parts.insert(0, "finite")
    if s.allow_inf:
        parts.append("`inf` allowed" if s.gt is not None or s.ge is not None else "`inf`, `-inf` allowed")
    return ", ".join(parts) or "finite"


def _cell(text: str) -> str:
    return text.replace("|", r"\|")


def markdown_table(name: str) -> str:
    """The docs/scenarios.md field table of the declared table ``name``, and its rules below it.

    >>> print(markdown_table("gains"))  # doctest: +NORMALIZE_WHITESPACE
    | field | type | default | allowed | meaning |
    |---|---|---|---|---|
    | `lambda_x` | number | `0.5` | $> 0$ | error attenuation rate [1/s] |
    | `lambda_y` | number | `0.5` | $> 0$ | error attenuation rate [1/s] |
    """
    table = TABLES[name]
    lines = ["| field | type | default | allowed | meaning |", "|---|---|---|---|---|"]
    for s in table.settings:
        meaning = f"{s.doc}; {s.note}" if s.note and s.read is None else s.doc
        row = (f"`{s.name}`", _kind(s), _default(s), _allowed(s), meaning)
        lines.append("| " + " | ".join(_cell(c) for c in row) + " |")
    if table.rules:
        lines += ["", "Rules, each checked once the fields before it are read:", ""]
        for r in table.rules:
            written = r.allowed if isinstance(r.allowed, str) else ""  # a callable one has its ``doc``
            doc = r.doc or f"`{r.field}`: " + re.sub(r"\{(\w+)(:[^}]*)?\}", r"`\1`", written)
            lines.append(f"* `{r.name}`: {doc}")
    return "\n".join(lines)


_BLOCK = re.compile(r"(<!-- schema: (\S+) -->\n)(.*?)(<!-- /schema -->)", re.DOTALL)


def render_docs(text: str) -> str:
    """``text`` with every ``<!-- schema: NAME -->`` ... ``<!-- /schema -->`` block rendered anew."""
    return _BLOCK.sub(lambda m: f"{m.group(1)}{markdown_table(m.group(2))}\n{m.group(4)}", text)


def write_docs(page: str | Path = "docs/scenarios.md") -> bool:
    """Render the declared tables into ``page`` (run from the repository root); whether it changed."""
    path = Path(page)
    old = path.read_text(encoding="utf-8")
    new = render_docs(old)
    if new != old:
        path.write_text(new, encoding="utf-8")
    return new != old
