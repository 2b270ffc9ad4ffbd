"""Figures as in the chapter: trajectories with robot triangles, and tracking errors against time.

The only module that imports matplotlib. Files are drawn on figures that belong to no pyplot window, so
saving works with any backend and this module never selects one. Each ``plot_*``
function takes an optional ``ax`` and returns it, so figures can be composed.
"""

from __future__ import annotations

import math
from pathlib import Path as FsPath
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from matplotlib import colormaps
from matplotlib.axes import Axes
from matplotlib.colors import hsv_to_rgb
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Polygon

from formationlab.results.io import atomic_write
from formationlab.results.trajectory import Trajectory

__all__ = [
    "parse_zoom",
    "plot_errors",
    "plot_lambda",
    "plot_pso_stability",
    "plot_trajectories",
    "robot_colors",
    "save_plots",
    "save_pso_stability",
]

Color = tuple[float, float, float]
Window = tuple[float | None, float | None]
#: ``--zoom``: a factor around the motion's centre, or a box ``(x0, x1, y0, y1)`` [m].
Zoom = float | tuple[float, float, float, float] | None
#: More robots than this get their numbers written at the ends of their paths.
_LABEL_ENDS = 10


def robot_colors(n: int, *, leader: bool = False) -> list[Color]:
    """``n`` colours that never repeat: tab10 up to 10, tab20 up to 20, then a golden-ratio hue spread.

    Beyond tab20 the hues step by the golden ratio (neighbours differ most) at three saturation and
    value levels in turn. With ``leader``, robot 0 is black and the followers take the palette.
    """
    m = n - 1 if leader else n
    if m <= 10:
        base = [tuple(c[:3]) for c in colormaps["tab10"].colors[:m]]  # type: ignore[attr-defined]
    else:
        base = [tuple(c[:3]) for c in colormaps["tab20"].colors[: min(m, 20)]]  # type: ignore[attr-defined]
        levels = ((0.95, 0.85), (0.55, 0.65), (1.0, 0.5))
        for i in range(m - 20):
            sat, val = levels[i % 3]
            base.append(tuple(hsv_to_rgb(((0.13 + i * 0.6180339887) % 1.0, sat, val))))
    out = [(0.0, 0.0, 0.0)] if leader and n > 0 else []
    return out + [(float(c[0]), float(c[1]), float(c[2])) for c in base]


def parse_zoom(text: str) -> Zoom:
    """``--zoom``: ``F`` (a factor > 0 around the motion's centre) or ``X0:X1,Y0:Y1`` in metres."""
    try:
        if "," not in text:
            factor = float(text)
            if math.isfinite(factor) and factor > 0:
                return factor
            raise ValueError
        xs, ys = text.split(",")
        box = tuple(float(v) for part in (xs, ys) for v in part.split(":"))
        if len(box) == 4 and all(map(math.isfinite, box)) and box[0] < box[1] and box[2] < box[3]:
            return (box[0], box[1], box[2], box[3])
    except ValueError:
        pass
    raise ValueError(
        f"--zoom = {text!r}: expected a factor > 0 (e.g. 2) or X0:X1,Y0:Y1 in metres (e.g. -20:20,-5:5)"
    )


def _span(t: np.ndarray[Any, Any], window: Window) -> slice:
    """The samples of ``t`` inside the window; ValueError when it holds fewer than two."""
    lo = float(t[0]) if window[0] is None else float(window[0])
    hi = float(t[-1]) if window[1] is None else float(window[1])
    first, last = int(np.searchsorted(t, lo - 1e-9)), int(np.searchsorted(t, hi + 1e-9))
    if last - first < 2 or lo >= hi:
        raise ValueError(
            f"--window = {lo:g}:{hi:g}: holds fewer than two samples of the run's {t[0]:g}..{t[-1]:g} s"
        )
    return slice(first, last)


def _fit(ax: Axes, points: np.ndarray[Any, Any], pad: float, zoom: Zoom) -> None:
    """Axes limits around the motion (``points``, shape (..., 2)) with a margin, then the zoom."""
    xy = points.reshape(-1, 2)
    xy = xy[np.isfinite(xy).all(axis=1)]
    if isinstance(zoom, tuple):
        ax.set_xlim(zoom[0], zoom[1])
        ax.set_ylim(zoom[2], zoom[3])
        return
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    centre, half = (lo + hi) / 2, np.maximum((hi - lo) / 2 * 1.05 + pad, 1.0)
    if zoom is not None:  # around where the robots were most, not the (maybe empty) middle of the box
        centre, half = np.median(xy, axis=0), half / zoom
    ax.set_xlim(centre[0] - half[0], centre[0] + half[0])
    ax.set_ylim(centre[1] - half[1], centre[1] + half[1])


def _legend(ax: Axes, n: int) -> None:
    """The legend outside the data, to the right, in columns of at most 25 entries."""
    ax.legend(
        loc="upper left",
        bbox_to_anchor=(1.01, 1.0),
        borderaxespad=0.0,
        fontsize="small" if n <= 10 else "x-small",
        ncol=max(1, math.ceil(n / 25)),
        handlelength=1.2,
        columnspacing=0.8,
    )


def _label_ends(ax: Axes, pos: np.ndarray[Any, Any], colors: list[Color]) -> None:
    """Each robot's number at the end of its path, when there are too many to match by colour alone."""
    if pos.shape[1] <= _LABEL_ENDS:
        return
    for r in range(pos.shape[1]):
        ax.annotate(
            str(r),
            (float(pos[-1, r, 0]), float(pos[-1, r, 1])),
            fontsize=6,
            color=colors[r],
            xytext=(2, 2),
            textcoords="offset points",
        )


def _legend_width(n: int) -> float:
    return 1.1 * max(1, math.ceil(n / 25))


def _triangle(pose: np.ndarray[Any, Any], size: float) -> np.ndarray[Any, Any]:
    """Vertices of an isosceles triangle pointing along the heading, centred on the robot."""
    x, y, th = pose
    local = np.array([[1.0, 0.0], [-0.6, 0.55], [-0.6, -0.55]]) * size
    c, s = np.cos(th), np.sin(th)
    return np.column_stack([x + local[:, 0] * c - local[:, 1] * s, y + local[:, 0] * s + local[:, 1] * c])


def _finish_plan_view(ax: Axes, title: str, n: int) -> None:
    """Equal axes in metres, title, grid and legend (outside the data) of a trajectory plot."""
    ax.set_aspect("equal", adjustable="box")  # the fitted limits stay as set
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title, fontsize="medium")
    ax.grid(True, alpha=0.3)
    _legend(ax, n)


def plot_trajectories(
    result: Trajectory,
    ax: Axes | None = None,
    *,
    n_marks: int = 8,
    window: Window = (None, None),
    zoom: Zoom = None,
) -> Axes:
    """Robot paths with triangles at regular intervals; start poses hollow, the others filled.

    Parameters
    ----------
    result : Trajectory
    ax : matplotlib Axes, optional
    n_marks : int
        Number of filled triangles per robot after the start.
    window : (t0, t1), optional
        Only this time span [s] (either end None: the run's).
    zoom : float or (x0, x1, y0, y1), optional
        A factor around the motion's centre, or the box to show [m]; default: the motion, fitted.
    """
    if ax is None:
        _, ax = plt.subplots(figsize=(7, 6))
    pos = result.poses[_span(result.t, window)]
    span = float(np.ptp(pos[..., :2].reshape(-1, 2), axis=0).max()) or 1.0
    size = 0.012 * span
    marks = np.linspace(0, pos.shape[0] - 1, n_marks + 1).round().astype(int)
    colors = robot_colors(result.n_robots, leader=True)
    for j in range(result.n_robots):
        color = colors[j]
        label = "leader" if j == 0 else f"follower {j}"
        ax.plot(pos[:, j, 0], pos[:, j, 1], color=color, lw=1.6 if j == 0 else 1.0, label=label)
        for k in marks:
            filled = k != 0
            ax.add_patch(
                Polygon(
                    _triangle(pos[k, j], size),
                    closed=True,
                    facecolor=color if filled else "none",
                    edgecolor=color,
                    lw=1.0,
                )
            )
    plot_obstacles(result, ax, window=window)
    _label_ends(ax, pos, colors)
    _fit(ax, pos[..., :2], 2 * size, zoom)
    _finish_plan_view(ax, f"{result.scenario}: trajectories (hollow: start)", result.n_robots)
    return ax


def plot_errors(
    result: Trajectory, axes: np.ndarray[Any, Any] | None = None, *, window: Window = (None, None)
) -> np.ndarray[Any, Any]:
    """Tracking errors ``e_x, e_y`` [m] and ``e_theta`` [rad] of every follower against time.

    The leader's turn segments are shaded.

    Returns
    -------
    ndarray of Axes, shape (3,)
    """
    if axes is None:
        _, axes = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    labels = ("$e_x$ [m]", "$e_y$ [m]", r"$e_\theta$ [rad]")
    ks = _span(result.t, window)
    t = result.t[ks]
    colors = robot_colors(result.n_robots, leader=True)
    bounds = np.concatenate([[0.0], np.cumsum(result["segments"][:, 0])])
    turns = [
        (bounds[s], bounds[s + 1]) for s in range(len(result["segments"])) if result["segments"][s, 2] != 0
    ]
    for c in range(3):
        ax = axes[c]
        for start, end in turns:  # the leader's turns, shaded
            if start < t[-1] and end > t[0]:
                ax.axvspan(max(start, t[0]), min(end, t[-1]), color="0.9", zorder=0)
        for j in range(1, result.n_robots):
            ax.plot(t, result["errors"][ks, j, c], color=colors[j], lw=1.0, label=f"follower {j}")
        ax.set_ylabel(labels[c])
        ax.set_xlim(t[0], t[-1])
        ax.grid(True, alpha=0.3)
    axes[0].set_title(f"{result.scenario}: tracking errors (2.6)")
    _legend(axes[0], result.n_robots - 1)
    axes[-1].set_xlabel("t [s]")
    return axes


def plot_lambda(
    result: Trajectory, axes: np.ndarray[Any, Any] | None = None, *, window: Window = (None, None)
) -> np.ndarray[Any, Any]:
    """The attenuation rates ``lambda_x``, ``lambda_y`` each follower used, against time.

    Returns
    -------
    ndarray of Axes, shape (2,)
    """
    if axes is None:
        _, axes = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    ks = _span(result.t[:-1], window)
    t = result.t[:-1][ks]
    colors = robot_colors(result.n_robots, leader=True)
    for c, label in enumerate((r"$\lambda_x$ [1/s]", r"$\lambda_y$ [1/s]")):
        ax = axes[c]
        for j in range(1, result.n_robots):
            ax.plot(t, result["lam"][ks, j, c], color=colors[j], lw=0.8, label=f"follower {j}")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    mode = result.meta.get("tuning", "fixed")
    axes[0].set_title(f"{result.scenario}: attenuation rates ({mode} tuning)")
    _legend(axes[0], result.n_robots - 1)
    axes[-1].set_xlabel("t [s]")
    return axes


def plot_pso_stability(w: float, c1_max: float, c2_max: float, ax: Axes | None = None) -> Axes:
    """Order-1 and order-2 stability regions of PSO in the (w, c) plane, point marked (docs/theory.md §6.3).

    ``c`` is the mean acceleration bound ``(c1_max + c2_max) / 2``; the order-2 boundary is Poli's
    ``12 (1 - w^2) / (7 - 5 w)`` for ``c1_max = c2_max = c``.
    """
    from formationlab.optim.pso import stability

    if ax is None:
        _, ax = plt.subplots(figsize=(6, 5))
    ws = np.linspace(-1.0, 1.0, 401)
    ax.fill_between(
        ws, 0.0, 2.0 * (1.0 + ws), color="C0", alpha=0.2, label="order 1 (mean): 0 < c < 2(1 + w)"
    )
    ax.fill_between(
        ws,
        0.0,
        12.0 * (1.0 - ws**2) / (7.0 - 5.0 * ws),
        color="C2",
        alpha=0.35,
        label="order 2 (mean square): c < 12(1 - w²)/(7 - 5w)",
    )
    verdict = stability(w, c1_max, c2_max)
    c = verdict.c_mean
    marker = "o" if verdict.stable else "x"
    one = "stable" if verdict.order1_stable else "unstable"
    two = "stable" if verdict.order2_stable else "unstable"
    ax.plot([w], [c], marker, color="C3", ms=9, label=f"w = {w:g}, c = {c:g}: mean {one}, mean square {two}")
    ax.axhline(2.0, color="0.5", lw=0.8, ls="--")
    ax.text(-0.95, 2.05, "chapter's c_max = 2", fontsize="small", color="0.4")
    ax.set_xlim(-1.1, 1.1)
    ax.set_ylim(0.0, max(4.2, c + 0.3))
    ax.set_xlabel("inertia weight w")
    ax.set_ylabel("c = (c1_max + c2_max) / 2")
    ax.set_title("PSO stability regions (3.7)-(3.10)")
    ax.legend(loc="upper left", fontsize="small")
    ax.grid(True, alpha=0.3)
    return ax


def save_pso_stability(w: float, c1_max: float, c2_max: float, path: FsPath) -> FsPath:
    """Draw :func:`plot_pso_stability` into ``path`` (atomically)."""
    fig, ax = _figure(figsize=(6.5, 5))
    plot_pso_stability(w, c1_max, c2_max, ax)
    _save(fig, FsPath(path))
    return FsPath(path)


def _save(fig: Figure, path: FsPath, dpi: int = 120) -> None:
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=dpi, format=path.suffix[1:]))


def _figure(nrows: int = 1, figsize: tuple[float, float] = (7, 6), **kw: Any) -> tuple[Figure, Any]:
    """A figure outside pyplot (no window, no backend choice) with ``nrows`` axes."""
    fig = Figure(figsize=figsize, layout="constrained")
    return fig, fig.subplots(nrows, 1, **kw)


#: The formats ``save_plots`` writes.
FORMATS = ("png", "svg", "pdf")


def save_plots(
    result: Trajectory,
    out_dir: FsPath,
    *,
    window: Window = (None, None),
    zoom: Zoom = None,
    dpi: int = 120,
    fmt: str = "png",
) -> list[FsPath]:
    """Write a run's plots into ``out_dir`` (atomically) and return their paths.

    Leader-follower runs: ``trajectories``, ``errors`` and, for a tuned run, ``lambda``; swarm runs:
    ``trajectories`` and ``distance`` (with the event raster), each ``.png`` (or ``fmt``: svg, pdf).
    ``window`` restricts every plot to a time span [s]; ``zoom`` (a factor or a box [m]) the plan views.

    Raises
    ------
    ValueError
        For a format, dpi or window that cannot be drawn.
    """
    if fmt not in FORMATS:
        raise ValueError(f"--format = {fmt!r}: allowed: {', '.join(FORMATS)}")
    if not 10 <= dpi <= 1200:
        raise ValueError(f"--dpi = {dpi}: expected 10..1200")
    _span(result.t, window)  # a window outside the run fails before anything is drawn
    out = FsPath(out_dir)
    extra = _legend_width(result.n_robots)
    if result.controller == "swarm":
        return _save_swarm_plots(result, out, window=window, zoom=zoom, dpi=dpi, fmt=fmt)
    fig, ax = _figure(figsize=(7 + extra, 6))
    plot_trajectories(result, ax, window=window, zoom=zoom)
    _save(fig, out / f"trajectories.{fmt}", dpi)
    fig, axes = _figure(3, figsize=(7 + extra, 7), sharex=True)
    plot_errors(result, axes, window=window)
    _save(fig, out / f"errors.{fmt}", dpi)
    written = [out / f"trajectories.{fmt}", out / f"errors.{fmt}"]
    if result.meta.get("tuning", "fixed") != "fixed":
        fig, axes = _figure(2, figsize=(7 + extra, 5), sharex=True)
        plot_lambda(result, axes, window=window)
        _save(fig, out / f"lambda.{fmt}", dpi)
        written.append(out / f"lambda.{fmt}")
    return written


def _rectangle(pose: np.ndarray[Any, Any], length: float, width: float) -> np.ndarray[Any, Any]:
    x, y, th = pose
    # the footprint with its front corners cut toward a nose, so the heading shows
    local = np.array([[0.5, 0.0], [0.25, 0.5], [-0.5, 0.5], [-0.5, -0.5], [0.25, -0.5]]) * [length, width]
    c, s = np.cos(th), np.sin(th)
    return np.column_stack([x + local[:, 0] * c - local[:, 1] * s, y + local[:, 0] * s + local[:, 1] * c])


def plot_obstacles(result: Trajectory, ax: Axes, *, window: Window = (None, None)) -> None:
    """The run's obstacles (grey) and the guard's interventions in the window (small black squares)."""
    for ob in result.meta.get("obstacles") or []:
        if ob.get("shape") == "circle":
            ax.add_patch(Circle(tuple(ob["center"]), float(ob["radius"]), facecolor="0.75", edgecolor="0.4"))
        else:
            ax.add_patch(Polygon(np.asarray(ob["vertices"]), closed=True, facecolor="0.75", edgecolor="0.4"))
    ks = _span(result.t, window)
    guarded = np.asarray(result.channels.get("guarded", np.zeros((0, 0))), dtype=bool)
    k = np.flatnonzero(guarded.any(axis=1)) if guarded.size else np.zeros(0, dtype=int)
    k = k[(k >= ks.start) & (k < ks.stop)]
    if k.size:
        hit = guarded[k]
        pts = np.concatenate([result.poses[kk, hit[i], :2] for i, kk in enumerate(k)])
        ax.plot(pts[:, 0], pts[:, 1], "s", color="k", ms=2.5, alpha=0.6, label="guard")


def _onsets(flags: np.ndarray[Any, Any]) -> np.ndarray[Any, Any]:
    """Indices where a boolean series turns on."""
    return np.flatnonzero(np.diff(np.concatenate([[False], flags]).astype(int)) == 1)


def plot_swarm_trajectories(
    result: Trajectory,
    ax: Axes | None = None,
    *,
    n_marks: int = 6,
    window: Window = (None, None),
    zoom: Zoom = None,
) -> Axes:
    """Vehicle paths with their rectangles at regular intervals (hollow at the start), fitted to the motion.

    The virtual vehicles' tracks are dashed; freezes (x) and dead-lock releases (red circles) are marked,
    smaller and translucent when crowded so that they do not merge. ``window`` and ``zoom`` as in
    :func:`plot_trajectories`.
    """
    if ax is None:
        _, ax = plt.subplots(figsize=(7, 6))
    ks = _span(result.t, window)
    foot = result.footprints
    pos, slots = result.poses[ks], result["slots"][ks]
    frozen, released = result["frozen"][ks], result["released"][ks]
    n = pos.shape[1]
    crowded = n > _LABEL_ENDS
    colors = robot_colors(n)
    marks = np.linspace(0, pos.shape[0] - 1, n_marks + 1).round().astype(int)
    for r in range(n):
        color = colors[r]
        ax.plot(pos[:, r, 0], pos[:, r, 1], color=color, lw=0.8 if crowded else 1.0, label=f"vehicle {r}")
        ax.plot(slots[:, r, 0], slots[:, r, 1], color=color, lw=0.6, ls="--", alpha=0.6)
        for k in marks:
            ax.add_patch(
                Polygon(
                    _rectangle(pos[k, r], foot[r, 0], foot[r, 1]),
                    closed=True,
                    facecolor="none" if k == 0 else color,
                    edgecolor=color,
                    lw=0.8,
                )
            )
        fz = _onsets(frozen[:, r])
        ax.plot(pos[fz, r, 0], pos[fz, r, 1], "x", color="k", ms=3.5 if crowded else 5, mew=0.8, alpha=0.7)
        rel = _onsets(released[:, r])
        ax.plot(pos[rel, r, 0], pos[rel, r, 1], "o", mfc="none", mec="red", ms=6 if crowded else 9, alpha=0.8)
    site = float(result.meta["site"])
    ax.plot([-site, site, site, -site, -site], [-site, -site, site, site, -site], color="0.6", lw=0.8)
    plot_obstacles(result, ax, window=window)
    _label_ends(ax, pos, colors)
    pad = float(np.max(foot)) if foot.size else 1.0
    _fit(ax, np.concatenate([pos[..., :2], slots[..., :2]], axis=1), pad, zoom)
    _finish_plan_view(
        ax,
        f"{result.scenario}: trajectories\n(hollow: start; dashed: slots; x freeze; red o release; "
        "square guard)",
        n,
    )
    return ax


def plot_slot_distance(result: Trajectory, ax: Axes | None = None, *, window: Window = (None, None)) -> Axes:
    """Distance of every vehicle from its virtual vehicle against time (the events: :func:`plot_events`)."""
    if ax is None:
        _, ax = plt.subplots(figsize=(7, 4))
    ks = _span(result.t, window)
    d, t = result.slot_distance[ks], result.t[ks]
    colors = robot_colors(d.shape[1])
    for r in range(d.shape[1]):
        ax.plot(t, d[:, r], color=colors[r], lw=1.0, label=f"vehicle {r}")
    radius = float(result.meta["radius"])
    ax.axhline(radius, color="0.4", ls="--", lw=0.8, label=f"reach radius {radius:g} m")
    ax.set_yscale("symlog", linthresh=1.0)
    ax.set_ylim(bottom=0.0)
    ax.set_xlim(t[0], t[-1])
    ax.set_ylabel("distance to slot [m]")
    ax.set_title(f"{result.scenario}: distance to slot", fontsize="medium")
    ax.grid(True, alpha=0.3)
    _legend(ax, d.shape[1] + 1)
    return ax


def plot_events(result: Trajectory, ax: Axes | None = None, *, window: Window = (None, None)) -> Axes:
    """One row per vehicle against time: frozen spans as bars in its colour, releasing spans red below.

    Readable however crowded the run: every vehicle's events have a row of their own.
    """
    if ax is None:
        _, ax = plt.subplots(figsize=(7, 3))
    ks = _span(result.t, window)
    t = result.t[ks]
    dt = float(np.median(np.diff(result.t))) if result.t.size > 1 else 1.0
    colors = robot_colors(result.poses.shape[1])
    for r in range(result.poses.shape[1]):
        for flags, color, y0, h in (
            (result["frozen"][ks, r], colors[r], r - 0.4, 0.55),
            (result["released"][ks, r], "red", r + 0.2, 0.25),
        ):
            on = _onsets(flags)
            off = np.flatnonzero(np.diff(np.concatenate([flags, [False]]).astype(int)) == -1)
            if on.size:
                ax.broken_barh(
                    [(t[a], t[b] - t[a] + dt) for a, b in zip(on, off, strict=True)], (y0, h), color=color
                )
    ax.set_ylim(result.poses.shape[1] - 0.5, -0.5)
    ax.set_xlim(t[0], t[-1])
    ax.set_xlabel("t [s]")
    ax.set_ylabel("vehicle")
    ax.set_title("events: frozen (bar in the vehicle's colour), releasing (red, below)", fontsize="small")
    ax.grid(True, axis="x", alpha=0.3)
    return ax


def _save_swarm_plots(
    result: Trajectory, out: FsPath, *, window: Window, zoom: Zoom, dpi: int, fmt: str
) -> list[FsPath]:
    """Write ``trajectories`` and ``distance`` (with the event raster below) of a swarm run (atomically)."""
    n = result.poses.shape[1]
    extra = _legend_width(n + 1)
    fig, ax = _figure(figsize=(7.5 + extra, 7))
    plot_swarm_trajectories(result, ax, window=window, zoom=zoom)
    _save(fig, out / f"trajectories.{fmt}", dpi)
    fig = Figure(figsize=(7.5 + extra, 4.5 + min(4.0, 0.08 * n)), layout="constrained")
    axes = fig.subplots(2, 1, sharex=True, height_ratios=[3, 1 + min(3.0, n / 15)])
    plot_slot_distance(result, axes[0], window=window)
    plot_events(result, axes[1], window=window)
    _save(fig, out / f"distance.{fmt}", dpi)
    return [out / f"trajectories.{fmt}", out / f"distance.{fmt}"]
