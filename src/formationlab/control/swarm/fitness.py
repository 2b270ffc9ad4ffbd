"""The fitness (4.4)-(4.6) of the section-4 controller, in its two forms.

:func:`cost_function` is the batched numpy form: all robots' candidate commands ``(m, P, 2)`` at once.
:func:`scalar_cost` is the same arithmetic for one candidate, operation by operation, which the numba
kernel (:mod:`formationlab.control.swarm.kernel`) compiles. Both predict the pose one step ahead with
the exact arc of :mod:`formationlab.core.models` and score it against the pseudo target behind the slot
(4.4); the angle (4.5) is wrapped as :func:`formationlab.core.geometry.wrap_angle` wraps. The parity
tests check that the two forms agree.
"""

from __future__ import annotations

import math
import types
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from formationlab._typing import FloatArray
from formationlab.core.models import arc_chord_half, arc_chord_scalar
from formationlab.core.shapes import Circle, Obstacle

__all__ = [
    "World",
    "cost_function",
    "scalar_clearance",
    "scalar_cost",
    "scalar_cost_fast",
    "scalar_world",
    "scalar_world_fast",
    "step_terms",
    "world_clearance",
    "world_near",
    "world_penalty",
]


@dataclass(frozen=True)
class World:
    """The repulsion term added to the fitness near obstacles and the site border (docs/theory.md §12).

    A candidate whose predicted centre is ``c`` from the nearest obstacle edge, circle or site border
    costs ``weight * max(0, reach_i - c) ** 2`` more, with ``reach_i`` the vehicle's circumscribed radius
    plus ``buffer``; the point ``look`` ahead of the predicted pose costs the same, so that a vehicle
    turns away from a wall it faces instead of stopping in front of it. Far from everything the term is
    exactly 0, so the chapter's fitness is unchanged.

    Attributes
    ----------
    site : float
        Half-width of the square site (``inf``: none).
    circles : ndarray, shape (C, 3)
        ``x, y, radius`` of the circle obstacles.
    edges : ndarray, shape (E, 4)
        ``x0, y0, x1, y1`` of every polygon edge.
    reach : ndarray, shape (m,)
    weight : float
    look : float
    """

    site: float
    circles: FloatArray
    edges: FloatArray
    reach: FloatArray
    weight: float
    look: float = 3.0

    @classmethod
    def build(
        cls,
        obstacles: Sequence[Obstacle],
        site: float | None,
        footprints: FloatArray,
        buffer: float = 0.5,
        weight: float = 10.0,
        look: float = 3.0,
    ) -> World | None:
        """The term for these obstacles, site and footprints (m, 2); None when there is nothing to avoid."""
        if not obstacles and site is None:
            return None
        circles = [(o.x, o.y, o.radius) for o in obstacles if isinstance(o, Circle)]
        edges = []
        for o in obstacles:
            if not isinstance(o, Circle):
                v = np.asarray(o.vertices, dtype=float)
                edges += np.hstack([v, np.roll(v, -1, axis=0)]).tolist()
        foot = np.asarray(footprints, dtype=float)
        return cls(
            site=math.inf if site is None else float(site),
            circles=np.asarray(circles, dtype=float).reshape(-1, 3),
            edges=np.asarray(edges, dtype=float).reshape(-1, 4),
            reach=0.5 * np.hypot(foot[:, 0], foot[:, 1]) + buffer,
            weight=float(weight),
            look=float(look),
        )


def world_clearance(world: World, cx: FloatArray, cy: FloatArray) -> FloatArray:
    """Distance of points ``cx, cy`` (any shape) to the nearest obstacle edge, circle or the site border."""
    clear = world.site - np.maximum(np.abs(cx), np.abs(cy))
    for x, y, r in world.circles:
        clear = np.minimum(clear, np.hypot(cx - x, cy - y) - r)
    for x0, y0, x1, y1 in world.edges:
        ex, ey = x1 - x0, y1 - y0
        den = ex * ex + ey * ey
        u = ((cx - x0) * ex + (cy - y0) * ey) / den if den > 0 else 0.0 * cx
        u = np.minimum(np.maximum(u, 0.0), 1.0)
        clear = np.minimum(clear, np.hypot(cx - (x0 + u * ex), cy - (y0 + u * ey)))
    out: FloatArray = clear
    return out


def world_near(world: World, poses: FloatArray, travel: float) -> bool:
    """Whether any candidate of a robot at ``poses`` (m, 3) moving at most ``travel`` can feel the term."""
    clear = world_clearance(world, poses[:, 0], poses[:, 1])
    # the look-ahead point is within travel + look of the centre; the centre within travel
    return bool((clear <= world.reach + travel + world.look).any())


def world_penalty(world: World, cx: FloatArray, cy: FloatArray, reach: FloatArray) -> FloatArray:
    """The repulsion of :class:`World` for predicted centres ``cx, cy`` (any shape, ``reach`` broadcast)."""
    short = np.maximum(reach - world_clearance(world, cx, cy), 0.0)
    out: FloatArray = world.weight * (short * short)
    return out


def intercept_ahead(poses: FloatArray, target: FloatArray, speed: FloatArray, v_max: float) -> FloatArray:
    """How far ahead of its slot (along +x) each robot meets it when it drives straight at ``v_max`` (m,).

    The slot at ``target`` moves along +x at ``speed``; the meeting time ``tau >= 0`` solves
    ``|target - p + (speed tau, 0)| = v_max tau``, and the meeting point lies ``speed tau`` ahead of the
    slot. A slot as fast as the robot or faster cannot be met: 0 (aim at the slot). ``swarm.aim =
    "intercept"``; the compiled step does the same operations in the same order.
    """
    dx = target[:, 0] - poses[:, 0]
    dy = target[:, 1] - poses[:, 1]
    b = dx * speed
    a = v_max * v_max - speed * speed
    c = dx * dx + dy * dy
    q = np.sqrt(b * b + a * c)
    ok = a > 0.0
    # the positive root in the form without cancellation: c / (q - b) when b < 0 (the slot runs towards
    # the robot), (b + q) / a otherwise
    with np.errstate(divide="ignore", invalid="ignore"):
        tau = np.where(b < 0.0, c / (q - b), (b + q) / a)
    out: FloatArray = speed * np.where(ok, tau, 0.0)
    return out


def step_terms(
    poses: FloatArray,
    target: FloatArray,
    d_now: FloatArray,
    k_back: float,
    k_lat: float,
    ahead: FloatArray | None = None,
) -> FloatArray:
    """Per-robot terms of a step's fitness, (7, m): pose, slot at ``t_{k+1}``, offsets of (4.4).

    ``ahead``: aim at the point this far ahead of the slot instead of the chapter's pseudo target behind
    it (``swarm.aim = "intercept"``, :func:`intercept_ahead`); no lateral offset then.
    """
    terms = np.empty((7, len(d_now)))
    terms[0:3] = poses[:, :3].T
    terms[3:5] = target[:, :2].T
    if ahead is None:
        terms[5] = k_back * d_now  # pseudo target behind the slot (4.4)
        terms[6] = k_lat * d_now
    else:
        terms[5] = -ahead
        terms[6] = 0.0
    return terms


def cost_function(
    terms: FloatArray,
    n_particles: int,
    dt: float,
    length: float,
    weight: float,
    bicycle: bool,
    world: World | None = None,
    fast: bool = False,
) -> Callable[[FloatArray], FloatArray]:
    """The fitness of one control step as a function of the candidates ``u`` (m, P, 2) = ``(v, gamma)``.

    ``terms`` from :func:`step_terms`. The per-robot terms are spread to (m, P) once, so that the PSO's
    G + 1 evaluations do no broadcasting (which numpy runs several times slower than same-shape
    operations on arrays this small). ``world``: the repulsion term near obstacles and the site border.
    ``fast``: the cheaper arithmetic of :func:`scalar_cost_fast` (``swarm.math = "fast"``).
    """
    if fast:
        return _cost_function_fast(terms, n_particles, dt, length, weight, bicycle, world)
    px, py, th0, tx, ty, back, lat = terms[:, :, None].repeat(n_particles, axis=2)
    two_pi = 2.0 * np.pi
    reach = None if world is None else world.reach[:, None]

    def cost(u: FloatArray) -> FloatArray:
        v, gamma = u[..., 0], u[..., 1]
        dth = (v * np.tan(gamma) / length if bicycle else gamma) * dt
        half = 0.5 * dth
        chord = arc_chord_half(v, half, dt)  # the exact arc of (2.1) over dt
        mid = th0 + half
        cx = px + chord * np.cos(mid)
        cy = py + chord * np.sin(mid)
        dx = tx - cx
        dy = ty - cy
        d = np.hypot(dx, dy)
        dxv = dx - back
        dyv = dy - lat * np.sign(dy)
        # |wrap(.)| of the angle (4.5), wrap as in geometry.wrap_angle
        theta = np.abs(np.pi - np.mod(np.pi - (th0 + dth - np.arctan2(dyv, dxv + length)), two_pi))
        out: FloatArray = d + weight * theta if weight != 1.0 else d + theta
        if world is not None and reach is not None:
            ahead = th0 + dth
            out = out + world_penalty(world, cx, cy, reach)
            out = out + world_penalty(
                world, cx + world.look * np.cos(ahead), cy + world.look * np.sin(ahead), reach
            )
        return out

    return cost


#: Below this half turn [rad] the fast fitness takes ``sin(h) / h`` and ``cos(h)`` from their Taylor
#: series to the ``h^8`` term (the next terms are below 3e-17 there: exact to rounding); sin, cos beyond.
FAST_HALF_TURN = 0.1
_S3, _S5, _S7, _S9 = 1.0 / 6.0, 1.0 / 20.0, 1.0 / 42.0, 1.0 / 72.0
_C2, _C4, _C6, _C8 = 0.5, 1.0 / 12.0, 1.0 / 30.0, 1.0 / 56.0


#: ``tan(pi / 8)``: above it the fast angle reduces ``atan(z)`` to ``pi / 4 + atan((z - 1) / (z + 1))``.
_TAN_PI_8 = math.tan(math.pi / 8)
#: ``(atan(t) - t) / t^3`` as a polynomial in ``s = t^2`` on ``|t| <= tan(pi / 8)``: our least-squares fit
#: (degree 10, on 600 Chebyshev points of the alternating series); ``t + t s P(s)`` is within 2.2e-16
#: relative of ``math.atan`` there (tests/control/swarm/test_fused.py).
_ATAN_P = (
    -0.3333333333333336,
    0.1999999999999518,
    -0.1428571428463888,
    0.11111111013248018,
    -0.0909090449566099,
    0.07692181198166677,
    -0.06664482363623835,
    0.058578896102347726,
    -0.050840688970192095,
    0.03919133396875659,
    -0.019127189917849566,
)
_A0, _A1, _A2, _A3, _A4, _A5, _A6, _A7, _A8, _A9, _A10 = _ATAN_P


def _angle(y: FloatArray, x: FloatArray) -> FloatArray:
    """``atan2(y, x)`` for ``y >= 0``, in [0, pi], as :func:`_angle_scalar` computes it, batched."""
    ax = np.abs(x)
    swap = y > ax
    num = np.where(swap, ax, y)
    den = np.where(swap, y, ax)
    with np.errstate(invalid="ignore", divide="ignore"):
        z = num / den
        big = z > _TAN_PI_8
        t = np.where(big, (z - 1.0) / (z + 1.0), z)
    base = np.where(big, 0.25 * math.pi, 0.0)
    s = t * t
    # Estrin's scheme: the same polynomial as pairs and powers of s, a dependency chain of 7 operations
    # instead of Horner's 20
    s2 = s * s
    s4 = s2 * s2
    poly = (((_A0 + _A1 * s) + (_A2 + _A3 * s) * s2) + ((_A4 + _A5 * s) + (_A6 + _A7 * s) * s2) * s4) + (
        (_A8 + _A9 * s) + _A10 * s2) * (s4 * s4)  # fmt: skip
    a = base + (t + t * s * poly)
    a = np.where(swap, 0.5 * math.pi - a, a)
    a = np.where(x < 0.0, math.pi - a, a)
    out: FloatArray = np.where(den == 0.0, 0.0, a)
    return out


def _angle_scalar(y: float, x: float) -> float:
    """``atan2(y, x)`` for ``y >= 0`` from a polynomial (about 3e-16 absolute; 0 when both are 0)."""
    # selects, not branches (each side is cheap and the data decide them at random, so a branch would be
    # mispredicted half the time); the same operations on every path that counts
    ax = abs(x)
    swap = y > ax
    num = ax if swap else y
    den = y if swap else ax
    z = num / den if den != 0.0 else 0.0
    big = z > _TAN_PI_8
    t = (z - 1.0) / (z + 1.0) if big else z
    base = 0.25 * math.pi if big else 0.0
    s = t * t
    # Estrin's scheme: the same polynomial as pairs and powers of s, a dependency chain of 7 operations
    # instead of Horner's 20
    s2 = s * s
    s4 = s2 * s2
    poly = (((_A0 + _A1 * s) + (_A2 + _A3 * s) * s2) + ((_A4 + _A5 * s) + (_A6 + _A7 * s) * s2) * s4) + (
        (_A8 + _A9 * s) + _A10 * s2) * (s4 * s4)  # fmt: skip
    a = base + (t + t * s * poly)
    a = 0.5 * math.pi - a if swap else a
    a = math.pi - a if x < 0.0 else a
    return a if den != 0.0 else 0.0


def _sinc_cos(h: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``sin(h) / h`` and ``cos(h)`` as :func:`scalar_cost_fast` takes them, batched."""
    h2 = h * h
    sinc = 1.0 - h2 * _S3 * (1.0 - h2 * _S5 * (1.0 - h2 * _S7 * (1.0 - h2 * _S9)))
    cos = 1.0 - h2 * _C2 * (1.0 - h2 * _C4 * (1.0 - h2 * _C6 * (1.0 - h2 * _C8)))
    wide = np.abs(h) >= FAST_HALF_TURN
    if wide.any():
        hw = h[wide]
        sinc[wide] = np.sin(hw) / hw
        cos[wide] = np.cos(hw)
    return sinc, cos


def _sinc_cos_series(h: float) -> tuple[float, float]:
    """The Taylor series of ``sin(h) / h`` and ``cos(h)`` that :func:`_sinc_cos_scalar` takes near 0."""
    h2 = h * h
    sinc = 1.0 - h2 * _S3 * (1.0 - h2 * _S5 * (1.0 - h2 * _S7 * (1.0 - h2 * _S9)))
    cos = 1.0 - h2 * _C2 * (1.0 - h2 * _C4 * (1.0 - h2 * _C6 * (1.0 - h2 * _C8)))
    return sinc, cos


def _sinc_cos_scalar(h: float) -> tuple[float, float]:
    """``sin(h) / h`` and ``cos(h)`` of the fast fitness for one half turn (Taylor series near 0)."""
    if abs(h) >= FAST_HALF_TURN:
        return math.sin(h) / h, math.cos(h)
    return _sinc_cos_series(h)


def _half_turn(v: float, gamma: float, dt: float, length: float, bicycle: bool) -> float:
    """Half the turn of a candidate over ``dt``, never exactly 0 (the fast fitness divides by it)."""
    h = 0.5 * ((v * math.tan(gamma) / length if bicycle else gamma) * dt)
    return h + math.copysign(1e-300, h)


def _cost_function_fast(
    terms: FloatArray,
    n_particles: int,
    dt: float,
    length: float,
    weight: float,
    bicycle: bool,
    world: World | None,
) -> Callable[[FloatArray], FloatArray]:
    """:func:`cost_function` with the arithmetic of :func:`scalar_cost_fast`, batched."""
    px, py, th0, tx, ty, back, lat = terms[:, :, None].repeat(n_particles, axis=2)
    c0, s0 = np.cos(th0), np.sin(th0)
    reach = None if world is None else world.reach[:, None]

    def cost(u: FloatArray) -> FloatArray:
        v, gamma = u[..., 0], u[..., 1]
        h = 0.5 * ((v * np.tan(gamma) / length if bicycle else gamma) * dt)
        h = h + np.copysign(1e-300, h)
        sinc, ch = _sinc_cos(h)
        sh = h * sinc
        chord = v * dt * sinc
        cm = c0 * ch - s0 * sh
        sm = s0 * ch + c0 * sh
        cx = px + chord * cm
        cy = py + chord * sm
        dx = tx - cx
        dy = ty - cy
        d = np.sqrt(dx * dx + dy * dy)
        ax = dx - back + length
        ay = dy - lat * np.sign(dy)
        c1 = cm * ch - sm * sh
        s1 = sm * ch + cm * sh
        theta = _angle(np.abs(c1 * ay - s1 * ax), c1 * ax + s1 * ay)
        out: FloatArray = d + weight * theta if weight != 1.0 else d + theta
        if world is not None and reach is not None:
            out = out + world_penalty(world, cx, cy, reach)
            out = out + world_penalty(world, cx + world.look * c1, cy + world.look * s1, reach)
        return out

    return cost


def scalar_cost(
    v: float,
    gamma: float,
    px: float,
    py: float,
    th0: float,
    tx: float,
    ty: float,
    back: float,
    lat: float,
    dt: float,
    length: float,
    weight: float,
    bicycle: bool,
) -> float:
    """:func:`cost_function` for one candidate ``(v, gamma)`` of one robot, the same operations in order."""
    dth = (v * math.tan(gamma) / length if bicycle else gamma) * dt
    chord = arc_chord_scalar(v, dth, dt)
    mid = th0 + 0.5 * dth
    dx = tx - (px + chord * math.cos(mid))
    dy = ty - (py + chord * math.sin(mid))
    dist = math.hypot(dx, dy)
    dxv = dx - back
    sign = 1.0 if dy > 0.0 else (-1.0 if dy < 0.0 else 0.0)
    dyv = dy - lat * sign
    a = math.pi - (th0 + dth - math.atan2(dyv, dxv + length))
    # Python's float modulo, which numpy's mod also follows (fmod, then the divisor's sign)
    theta = abs(math.pi - a % (2.0 * math.pi))
    return dist + weight * theta if weight != 1.0 else dist + theta


def _fast_motion(
    v: float,
    gamma: float,
    px: float,
    py: float,
    c0: float,
    s0: float,
    dt: float,
    length: float,
    bicycle: bool,
    series: bool,
) -> tuple[float, float, float, float]:
    """Predicted centre ``(cx, cy)`` and final heading ``(cos, sin)`` of one candidate, the fast way.

    The exact arc of (2.1) over ``dt``: the chord ``v dt sin(h) / h`` along the mid-step heading, which
    is the heading ``(c0, s0)`` turned by the half turn ``h``; the final heading is turned by ``h`` again.
    ``series``: take the Taylor series whatever ``h`` (right only while ``|h| < FAST_HALF_TURN``; the
    compiled step then has no call in its loop over the particles, and recomputes the others).
    """
    h = _half_turn(v, gamma, dt, length, bicycle)
    sinc, ch = _sinc_cos_series(h) if series else _sinc_cos_scalar(h)
    sh = h * sinc
    chord = v * dt * sinc
    cm = c0 * ch - s0 * sh
    sm = s0 * ch + c0 * sh
    return px + chord * cm, py + chord * sm, cm * ch - sm * sh, sm * ch + cm * sh


def scalar_cost_fast(
    v: float,
    gamma: float,
    px: float,
    py: float,
    c0: float,
    s0: float,
    tx: float,
    ty: float,
    back: float,
    lat: float,
    dt: float,
    length: float,
    weight: float,
    bicycle: bool,
    series: bool,
) -> float:
    """:func:`scalar_cost` with cheaper arithmetic (``swarm.math = "fast"``; docs/swarm-control.md).

    ``c0, s0``: cosine and sine of the robot's heading, computed once per step. The mid-step and final
    headings are rotations of them by the half turn ``h``, whose ``sin(h) / h`` and ``cos(h)`` come from
    their Taylor series while ``|h| < FAST_HALF_TURN`` (every turn-rate candidate of the chapter's
    settings); the distance is a ``sqrt`` instead of ``hypot``, and the angle (4.5) is the unsigned angle
    between the final heading and the direction to the offset pseudo target, ``atan2(|cross|, dot)``,
    instead of a wrapped difference of two angles, with the ``atan2`` from a polynomial
    (:func:`_angle_scalar`): one ``sqrt`` and two divisions per candidate, against three ``sin``/``cos``,
    a ``hypot``, an ``atan2`` and a modulo. The two forms agree to rounding
    (tests/control/swarm/test_fused.py states the tolerance), except where the pseudo-target direction
    is exactly the zero vector.
    """
    cx, cy, c1, s1 = _fast_motion(v, gamma, px, py, c0, s0, dt, length, bicycle, series)
    dx = tx - cx
    dy = ty - cy
    dist = math.sqrt(dx * dx + dy * dy)
    ax = dx - back + length
    sign = 1.0 if dy > 0.0 else (-1.0 if dy < 0.0 else 0.0)
    ay = dy - lat * sign
    theta = _angle_scalar(abs(c1 * ay - s1 * ax), c1 * ax + s1 * ay)
    return dist + weight * theta if weight != 1.0 else dist + theta


def scalar_world_fast(
    v: float,
    gamma: float,
    px: float,
    py: float,
    c0: float,
    s0: float,
    dt: float,
    length: float,
    bicycle: bool,
    site: float,
    circles: FloatArray,
    edges: FloatArray,
    reach: float,
    weight: float,
    look: float,
) -> float:
    """:func:`scalar_world` with the rotations of :func:`scalar_cost_fast` (the fast kernel's form)."""
    cx, cy, c1, s1 = _fast_motion(v, gamma, px, py, c0, s0, dt, length, bicycle, False)
    near = scalar_clearance(cx, cy, site, circles, edges, reach, weight)
    return near + scalar_clearance(cx + look * c1, cy + look * s1, site, circles, edges, reach, weight)


def scalar_world(
    v: float,
    gamma: float,
    px: float,
    py: float,
    th0: float,
    dt: float,
    length: float,
    bicycle: bool,
    site: float,
    circles: FloatArray,
    edges: FloatArray,
    reach: float,
    weight: float,
    look: float,
) -> float:
    """The repulsion of :class:`World` for one candidate of one robot (the numba kernel's form)."""
    dth = (v * math.tan(gamma) / length if bicycle else gamma) * dt
    chord = arc_chord_scalar(v, dth, dt)
    mid = th0 + 0.5 * dth
    cx = px + chord * math.cos(mid)
    cy = py + chord * math.sin(mid)
    ahead = th0 + dth
    near = scalar_clearance(cx, cy, site, circles, edges, reach, weight)
    return near + scalar_clearance(
        cx + look * math.cos(ahead), cy + look * math.sin(ahead), site, circles, edges, reach, weight
    )


def scalar_clearance(
    cx: float, cy: float, site: float, circles: FloatArray, edges: FloatArray, reach: float, weight: float
) -> float:
    """:func:`world_penalty` at one point ``(cx, cy)``, operation by operation (the kernel's form)."""
    clear = site - max(abs(cx), abs(cy))
    for k in range(circles.shape[0]):
        clear = min(clear, math.hypot(cx - circles[k, 0], cy - circles[k, 1]) - circles[k, 2])
    for k in range(edges.shape[0]):
        x0, y0 = edges[k, 0], edges[k, 1]
        ex, ey = edges[k, 2] - x0, edges[k, 3] - y0
        den = ex * ex + ey * ey
        u = ((cx - x0) * ex + (cy - y0) * ey) / den if den > 0 else 0.0
        u = min(max(u, 0.0), 1.0)
        clear = min(clear, math.hypot(cx - (x0 + u * ex), cy - (y0 + u * ey)))
    short = max(reach - clear, 0.0)
    return weight * (short * short)


def compile_scalars(inline: Callable[[Callable[..., Any]], Any]) -> dict[str, Callable[..., Any]]:
    """The scalar forms as compiled kernels inline them, and the helpers they call, by name.

    ``cost``, ``cost_fast``, ``world``, ``world_fast`` and each helper's own name. ``inline``: a numba
    decorator (``numba.njit(inline="always", ...)``). Each function is compiled as a copy whose globals
    name the compiled helpers it calls (numba resolves globals when it compiles), so the Python forms
    stay as they are.
    """
    env: dict[str, Callable[..., Any]] = {}

    def own(fn: Callable[..., Any]) -> Callable[..., Any]:
        copy = types.FunctionType(fn.__code__, {**fn.__globals__, **env}, fn.__name__, fn.__defaults__)
        env[fn.__name__] = inline(copy)
        return env[fn.__name__]

    # helpers before the functions that call them
    helpers: tuple[Callable[..., Any], ...] = (
        arc_chord_scalar,
        scalar_clearance,
        _sinc_cos_series,
        _sinc_cos_scalar,
        _half_turn,
        _angle_scalar,
        _fast_motion,
    )
    for fn in helpers:
        own(fn)
    return {
        **env,
        "cost": own(scalar_cost),
        "cost_fast": own(scalar_cost_fast),
        "world": own(scalar_world),
        "world_fast": own(scalar_world_fast),
    }
