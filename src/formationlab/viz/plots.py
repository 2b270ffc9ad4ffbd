"""Figures as in the chapter: trajectories with robot triangles, and tracking errors against time.

Files are drawn on figures that belong to no pyplot window, so saving works with any backend and this
module never selects one. Each ``plot_*`` function takes an optional ``ax`` and returns it, so figures can
be composed; :func:`trajectory_figure` is the plan view as ``save_plots`` writes it, its size fitted to
the scene's shape (with a zoomed panel for a long, thin scene). Colours come from
:mod:`formationlab.viz.palette` (the same as the animations' and the viewer's). A run's name is written
as it is: titles are not read as mathtext, so a ``$`` in a name is a dollar sign.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path as FsPath
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Patch, Polygon, Rectangle

from formationlab._errors import Param, naming
from formationlab.results.io import atomic_write
from formationlab.results.trajectory import Trajectory
from formationlab.viz.palette import Color, robot_colors, run_colors

__all__ = [
    "distance_figure",
    "parse_zoom",
    "plan_view_box",
    "plot_errors",
    "plot_events",
    "plot_lambda",
    "plot_pso_stability",
    "plot_slot_distance",
    "plot_swarm_trajectories",
    "plot_trajectories",
    "robot_colors",
    "run_colors",
    "save_plots",
    "save_pso_stability",
    "trajectory_figure",
]

Window = tuple[float | None, float | None]
#: ``--zoom``: a factor around the motion's centre, or a box ``(x0, x1, y0, y1)`` [m].
Zoom = float | tuple[float, float, float, float] | None
#: More robots than this get their numbers written at the ends of their paths.
_LABEL_ENDS = 10
#: The shading of the leader's turns in ``errors.png``, and its legend entry.
TURN_SHADE, TURN_LABEL = "0.9", "shaded: leader turning"
#: The event raster labels every vehicle's row up to this many vehicles.
RASTER_LABEL_ALL = 100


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
    raise naming(
        ValueError,
        Param("zoom"),
        f" = {text!r}: expected a factor > 0 (e.g. 2) or X0:X1,Y0:Y1 in metres (e.g. -20:20,-5:5)",
    )


def _span(t: np.ndarray[Any, Any], window: Window) -> slice:
    """The samples of ``t`` inside the window; ValueError when it holds fewer than two."""
    lo = float(t[0]) if window[0] is None else float(window[0])
    hi = float(t[-1]) if window[1] is None else float(window[1])
    first, last = int(np.searchsorted(t, lo - 1e-9)), int(np.searchsorted(t, hi + 1e-9))
    if last - first < 2 or lo >= hi:
        raise naming(
            ValueError,
            Param("window"),
            f" = {lo:g}:{hi:g}: holds fewer than two samples of the run's {t[0]:g}..{t[-1]:g} s",
        )
    return slice(first, last)


Box = tuple[float, float, float, float]


def _limits(points: np.ndarray[Any, Any], pad: float, zoom: Zoom) -> Box:
    """The view ``(x0, x1, y0, y1)`` around the motion (``points``, shape (..., 2)) with a margin, zoomed."""
    if isinstance(zoom, tuple):
        return zoom
    xy = points.reshape(-1, 2)
    xy = xy[np.isfinite(xy).all(axis=1)]
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    centre, half = (lo + hi) / 2, np.maximum((hi - lo) / 2 * 1.05 + pad, 1.0)
    if zoom is not None:  # around where the robots were most, not the (maybe empty) middle of the box
        centre, half = np.median(xy, axis=0), half / zoom
    return (
        float(centre[0] - half[0]),
        float(centre[0] + half[0]),
        float(centre[1] - half[1]),
        float(centre[1] + half[1]),
    )


def _fit(ax: Axes, box: Box) -> None:
    ax.set_xlim(box[0], box[1])
    ax.set_ylim(box[2], box[3])


def _legend_kw(n: int) -> dict[str, Any]:
    """A legend of ``n`` entries outside the data, to the right, in columns of at most 25 entries."""
    return {
        "loc": "upper left",
        "bbox_to_anchor": (1.01, 1.0),
        "borderaxespad": 0.0,
        "fontsize": "small" if n <= 10 else "x-small",
        "ncol": max(1, math.ceil(n / 25)),
        "handlelength": 1.2,
        "columnspacing": 0.8,
    }


def _legend(ax: Axes, n: int) -> None:
    """The legend outside the data, to the right, in columns of at most 25 entries."""
    ax.legend(**_legend_kw(n))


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


def _finish_plan_view(ax: Axes, title: str, n: int, legend: bool = True) -> None:
    """Equal axes in metres, title, grid and legend (outside the data) of a trajectory plot."""
    ax.set_aspect("equal", adjustable="box")  # the fitted limits stay as set
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title, fontsize="medium", parse_math=False)
    ax.grid(True, alpha=0.3)
    if legend:
        _legend(ax, n)


def _plan_motion(result: Trajectory, window: Window) -> tuple[np.ndarray[Any, Any], float]:
    """What a plan view is fitted to (the poses, and a swarm's slots; shape (T, M, 2)) and its margin."""
    ks = _span(result.t, window)
    pos = result.poses[ks, :, :2]
    if result.controller == "swarm" and "slots" in result:
        foot = result.footprints
        pts = np.concatenate([pos, result["slots"][ks][..., :2]], axis=1)
        return pts, float(np.max(foot)) if foot.size else 1.0
    span = float(np.ptp(pos.reshape(-1, 2), axis=0).max()) or 1.0
    return pos, 2 * 0.012 * span


def plan_view_box(result: Trajectory, *, window: Window = (None, None), zoom: Zoom = None) -> Box:
    """The view ``(x0, x1, y0, y1)`` [m] that the plan view of ``result`` is fitted to."""
    points, pad = _plan_motion(result, window)
    return _limits(points, pad, zoom)


def plot_trajectories(
    result: Trajectory,
    ax: Axes | None = None,
    *,
    n_marks: int = 8,
    window: Window = (None, None),
    zoom: Zoom = None,
    marks: Sequence[int] | None = None,
    legend: bool = True,
    title: str | None = None,
) -> Axes:
    """Robot paths with triangles at regular intervals; start poses hollow, the others filled.

    A robot whose footprint is larger than the triangle at the view's scale is drawn as its footprint
    (a rectangle with a nose toward its heading) instead.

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
    marks : sequence of int, optional
        The samples (in the window, 0 its first) to draw the robots at, instead of ``n_marks``.
    legend, title : optional
        Leave the legend out; another title (default: the run's name and what the marks mean).
    """
    if ax is None:
        _, ax = plt.subplots(figsize=_plan_figsize(result, plan_view_box(result, window=window, zoom=zoom)))
    pos = result.poses[_span(result.t, window)]
    box = plan_view_box(result, window=window, zoom=zoom)
    span = float(np.ptp(pos[..., :2].reshape(-1, 2), axis=0).max()) or 1.0
    if zoom is not None:  # the marks keep their size on the page
        span = max(box[1] - box[0], box[3] - box[2])
    size = 0.012 * span
    ks = _marks(pos.shape[0], n_marks, marks)
    colors = run_colors(result)
    foot = result.footprints
    for j in range(result.n_robots):
        color = colors[j]
        label = "leader" if j == 0 else f"follower {j}"
        ax.plot(pos[:, j, 0], pos[:, j, 1], color=color, lw=1.6 if j == 0 else 1.0, label=label)
        body = foot[j, 0] > 1.6 * size and foot[j, 1] > 0
        for k in ks:
            filled = k != 0
            outline = _rectangle(pos[k, j], foot[j, 0], foot[j, 1]) if body else _triangle(pos[k, j], size)
            ax.add_patch(
                Polygon(
                    outline,
                    closed=True,
                    facecolor=color if filled else "none",
                    edgecolor=color,
                    lw=1.0,
                )
            )
    plot_obstacles(result, ax, window=window)
    _label_ends(ax, pos, colors)
    _fit(ax, box)
    _finish_plan_view(
        ax, title or f"{result.scenario}: trajectories (hollow: start)", result.n_robots, legend
    )
    return ax


def _marks(n_samples: int, n_marks: int, marks: Sequence[int] | None) -> list[int]:
    """The samples at which a plan view draws the robots: ``marks``, or ``n_marks + 1`` evenly spread."""
    if marks is not None:
        return sorted({int(k) for k in marks if 0 <= int(k) < n_samples})
    return [int(k) for k in np.linspace(0, n_samples - 1, n_marks + 1).round().astype(int)]


def plot_errors(
    result: Trajectory, axes: np.ndarray[Any, Any] | None = None, *, window: Window = (None, None)
) -> np.ndarray[Any, Any]:
    """Tracking errors ``e_x, e_y`` [m] and ``e_theta`` [rad] of every follower against time.

    The leader's turn segments (of its path's segments, those with a turn rate other than 0) are shaded,
    and the legend says so.

    Returns
    -------
    ndarray of Axes, shape (3,)
    """
    if axes is None:
        _, axes = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    labels = ("$e_x$ [m]", "$e_y$ [m]", r"$e_\theta$ [rad]")
    ks = _span(result.t, window)
    t = result.t[ks]
    colors = run_colors(result)
    bounds = np.concatenate([[0.0], np.cumsum(result["segments"][:, 0])])
    turns = [
        (bounds[s], bounds[s + 1]) for s in range(len(result["segments"])) if result["segments"][s, 2] != 0
    ]
    shaded = False
    for c in range(3):
        ax = axes[c]
        for start, end in turns:  # the leader's turns, shaded
            if start < t[-1] and end > t[0]:
                ax.axvspan(max(start, t[0]), min(end, t[-1]), color=TURN_SHADE, zorder=0)
                shaded = True
        for j in range(1, result.n_robots):
            ax.plot(t, result["errors"][ks, j, c], color=colors[j], lw=1.0, label=f"follower {j}")
        ax.set_ylabel(labels[c])
        ax.set_xlim(t[0], t[-1])
        ax.grid(True, alpha=0.3)
    axes[0].set_title(f"{result.scenario}: tracking errors (2.6)", parse_math=False)
    handles, names = axes[0].get_legend_handles_labels()
    if shaded:
        handles.append(Patch(facecolor=TURN_SHADE, edgecolor="0.75", label=TURN_LABEL))
        names.append(TURN_LABEL)
    axes[0].legend(handles, names, **_legend_kw(result.n_robots - 1 + shaded))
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
    colors = run_colors(result)
    for c, label in enumerate((r"$\lambda_x$ [1/s]", r"$\lambda_y$ [1/s]")):
        ax = axes[c]
        for j in range(1, result.n_robots):
            ax.plot(t, result["lam"][ks, j, c], color=colors[j], lw=0.8, label=f"follower {j}")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    mode = result.meta.get("tuning", "fixed")
    axes[0].set_title(f"{result.scenario}: attenuation rates ({mode} tuning)", parse_math=False)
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


#: A plan view whose fitted box is less tall than this fraction of its width gets a zoomed panel below.
ELONGATED = 0.15
#: The plan view's axes: width [in] of a scene that is not tall, and the height range [in].
_PLAN_W, _PLAN_H = 7.0, (1.6, 6.2)
#: Margins [in] around a plan view's axes: left (tick labels, y label), bottom (x label), a title line.
_LEFT, _BOTTOM, _TITLE_LINE = 0.85, 0.6, 0.24


def _plan_axes(result: Trajectory, box: Box) -> tuple[float, float]:
    """Width and height [in] of one plan view's axes: the box's shape within limits."""
    aspect = (box[3] - box[2]) / max(box[1] - box[0], 1e-9)
    low = max(_PLAN_H[0], 0.19 * min(_legend_rows(result), 25) + 0.2)  # the legend fits beside it
    width = _PLAN_W
    height = float(np.clip(width * aspect, low, _PLAN_H[1]))
    if width * aspect > _PLAN_H[1]:  # a tall scene: narrower axes, not a taller page
        width = max(3.5, _PLAN_H[1] / aspect)
    return width, height


def _legend_rows(result: Trajectory) -> int:
    return result.n_robots + (1 if result.controller == "swarm" else 0)


def _title_h(result: Trajectory) -> float:
    return (2 if result.controller == "swarm" else 1) * _TITLE_LINE + 0.15


def _plan_figsize(result: Trajectory, box: Box) -> tuple[float, float]:
    """A figure for one plan view of ``box``: its axes (:func:`_plan_axes`), the legend, the titles."""
    width, height = _plan_axes(result, box)
    return _LEFT + width + 0.25 + _legend_width(_legend_rows(result)), _BOTTOM + height + _title_h(result)


def _zoom_spot(result: Trajectory, box: Box, window: Window) -> tuple[float, float]:
    """Where a long scene's zoomed panel looks: the obstacles in the view, else where the robots were most."""
    ks = _span(result.t, window)
    pts = []
    for ob in result.meta.get("obstacles") or []:
        if ob.get("shape") == "circle":
            c, rad = np.asarray(ob["center"], dtype=float), float(ob["radius"])
            v = np.array([c - rad, c + rad])
        else:
            v = np.asarray(ob["vertices"], dtype=float)
        lo, hi = v.min(axis=0), v.max(axis=0)
        if hi[0] >= box[0] and lo[0] <= box[1] and hi[1] >= box[2] and lo[1] <= box[3]:
            pts.append(v)
    if pts:
        v = np.concatenate(pts)
        lo = np.maximum(v.min(axis=0), [box[0], box[2]])
        hi = np.minimum(v.max(axis=0), [box[1], box[3]])
        x, y = (lo + hi) / 2
    else:
        x, y = np.median(result.poses[ks, :, :2].reshape(-1, 2), axis=0)
    return float(x), float(y)


def trajectory_figure(result: Trajectory, *, window: Window = (None, None), zoom: Zoom = None) -> Figure:
    """The plan view of ``result`` as ``save_plots`` writes it (``trajectories.png``).

    The axes take the shape of the fitted scene within limits (7 in wide, 1.6 to 6.2 in tall and tall
    enough for the legend) and the figure is sized around them, so that a long or a tall scene does not
    float in white space; the view is widened in one direction to fill its axes with square metres. A
    scene less tall than :data:`ELONGATED` times its width (a 40 m x 2 m passage) gets a zoomed panel
    below the overview: as tall as the scene, around its obstacles (else where the robots were most),
    with the robots drawn at the instant when they were closest to that spot; the overview outlines the
    zoomed box.
    """
    swarm = result.controller == "swarm"
    plot = plot_swarm_trajectories if swarm else plot_trajectories
    box = plan_view_box(result, window=window, zoom=zoom)
    bw, bh = box[1] - box[0], box[3] - box[2]
    right = 0.25 + _legend_width(_legend_rows(result))
    title = _title_h(result)
    if bh >= ELONGATED * bw:
        width, height = _plan_axes(result, box)
        fw, fh = _LEFT + width + right, _BOTTOM + height + title
        fig = Figure(figsize=(fw, fh))
        ax = fig.add_axes((_LEFT / fw, _BOTTOM / fh, width / fw, height / fh))
        plot(result, ax, window=window, zoom=zoom)
        _fill(ax, height / width)
        return fig
    # a long, thin scene: the whole of it in a strip, and a readable part of it below
    width = _PLAN_W
    strip = max(1.0, width * bh / bw)
    panel = float(np.clip(0.19 * min(_legend_rows(result), 25) + 0.4, 2.6, 4.0))
    low_title = _TITLE_LINE + 0.15
    fw, fh = _LEFT + width + right, _BOTTOM + panel + low_title + _BOTTOM + strip + title
    fig = Figure(figsize=(fw, fh))
    top = fig.add_axes((_LEFT / fw, (fh - title - strip) / fh, width / fw, strip / fh))
    low = fig.add_axes((_LEFT / fw, _BOTTOM / fh, width / fw, panel / fh))
    plot(result, top, window=window, zoom=zoom, legend=False)
    _fill(top, strip / width)
    cx, cy = _zoom_spot(result, box, window)
    half_w = 0.5 * bh * width / panel  # the panel's shape, as tall as the scene
    cx = float(np.clip(cx, box[0] + half_w, box[1] - half_w))
    inner = (cx - half_w, cx + half_w, box[2], box[3])
    ks = _span(result.t, window)
    pos = result.poses[ks, :, :2]
    near = int(np.argmin(np.hypot(pos[..., 0].mean(axis=1) - cx, pos[..., 1].mean(axis=1) - cy)))
    plot(
        result,
        low,
        window=window,
        zoom=inner,
        marks=[near],
        title=f"the outlined box, closer: robots at t = {result.t[ks][near]:.4g} s",
    )
    low.title.set_fontsize("small")
    _fill(low, panel / width)
    (x0, x1), (y0, y1) = low.get_xlim(), low.get_ylim()
    top.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, edgecolor="0.2", lw=1.0, zorder=5))
    return fig


def _fill(ax: Axes, shape: float) -> None:
    """Widen a plan view's limits in one direction to its axes' ``shape`` (height over width).

    With equal metres the axes would otherwise shrink to the fitted view's shape and leave white space;
    the fitted view stays in the middle of the widened one.
    """
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    if (y1 - y0) < shape * (x1 - x0):
        half = 0.5 * shape * (x1 - x0)
        ax.set_ylim((y0 + y1) / 2 - half, (y0 + y1) / 2 + half)
    else:
        half = 0.5 * (y1 - y0) / shape
        ax.set_xlim((x0 + x1) / 2 - half, (x0 + x1) / 2 + half)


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
        raise naming(ValueError, Param("fmt"), f" = {fmt!r}: allowed: {', '.join(FORMATS)}")
    if not 10 <= dpi <= 1200:
        raise naming(ValueError, Param("dpi"), f" = {dpi}: expected 10..1200")
    _span(result.t, window)  # a window outside the run fails before anything is drawn
    out = FsPath(out_dir)
    extra = _legend_width(result.n_robots)
    if result.controller == "swarm":
        return _save_swarm_plots(result, out, window=window, zoom=zoom, dpi=dpi, fmt=fmt)
    _save(trajectory_figure(result, window=window, zoom=zoom), out / f"trajectories.{fmt}", dpi)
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
    marks: Sequence[int] | None = None,
    legend: bool = True,
    title: str | None = None,
) -> Axes:
    """Vehicle paths with their rectangles at regular intervals (hollow at the start), fitted to the motion.

    The virtual vehicles' tracks are dashed; freezes (x) and dead-lock releases (red circles) are marked,
    smaller and translucent when crowded so that they do not merge. ``window``, ``zoom``, ``marks``,
    ``legend`` and ``title`` as in :func:`plot_trajectories`.
    """
    box = plan_view_box(result, window=window, zoom=zoom)
    if ax is None:
        _, ax = plt.subplots(figsize=_plan_figsize(result, box))
    ks = _span(result.t, window)
    foot = result.footprints
    pos, slots = result.poses[ks], result["slots"][ks]
    frozen, released = result["frozen"][ks], result["released"][ks]
    n = pos.shape[1]
    crowded = n > _LABEL_ENDS
    colors = run_colors(result)
    at = _marks(pos.shape[0], n_marks, marks)
    for r in range(n):
        color = colors[r]
        ax.plot(pos[:, r, 0], pos[:, r, 1], color=color, lw=0.8 if crowded else 1.0, label=f"vehicle {r}")
        ax.plot(slots[:, r, 0], slots[:, r, 1], color=color, lw=0.6, ls="--", alpha=0.6)
        for k in at:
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
    _fit(ax, box)
    _finish_plan_view(
        ax,
        title
        or f"{result.scenario}: trajectories\n(hollow: start; dashed: slots; x freeze; red o release; "
        "square guard)",
        n,
        legend,
    )
    return ax


def plot_slot_distance(result: Trajectory, ax: Axes | None = None, *, window: Window = (None, None)) -> Axes:
    """Distance of every vehicle from its virtual vehicle against time (the events: :func:`plot_events`)."""
    if ax is None:
        _, ax = plt.subplots(figsize=(7, 4))
    ks = _span(result.t, window)
    d, t = result.slot_distance[ks], result.t[ks]
    colors = run_colors(result)
    for r in range(d.shape[1]):
        ax.plot(t, d[:, r], color=colors[r], lw=1.0, label=f"vehicle {r}")
    radius = float(result.meta["radius"])
    ax.axhline(radius, color="0.4", ls="--", lw=0.8, label=f"reach radius {radius:g} m")
    ax.set_yscale("symlog", linthresh=1.0)
    ax.set_ylim(bottom=0.0)
    ax.set_xlim(t[0], t[-1])
    ax.set_ylabel("distance to slot [m]")
    ax.set_title(f"{result.scenario}: distance to slot", fontsize="medium", parse_math=False)
    ax.grid(True, alpha=0.3)
    _legend(ax, d.shape[1] + 1)
    return ax


def plot_events(result: Trajectory, ax: Axes | None = None, *, window: Window = (None, None)) -> Axes:
    """One row per vehicle against time: frozen spans as bars in its colour, releasing spans red below.

    Readable however crowded the run: every vehicle's events have a row of their own, labelled with the
    vehicle's number (every row up to :data:`RASTER_LABEL_ALL` vehicles; beyond, every k-th row so that
    the labels do not overlap).
    """
    if ax is None:
        _, ax = plt.subplots(figsize=(7, 3))
    ks = _span(result.t, window)
    t = result.t[ks]
    dt = float(np.median(np.diff(result.t))) if result.t.size > 1 else 1.0
    colors = run_colors(result)
    n = result.poses.shape[1]
    for r in range(n):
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
    ax.set_ylim(n - 0.5, -0.5)
    step = 1 if n <= RASTER_LABEL_ALL else math.ceil(n / RASTER_LABEL_ALL)
    rows = list(range(0, n, step))
    # the labels as large as the rows allow (the layout takes about a sixth of the axes' first height)
    fig = ax.get_figure(root=True)
    height = ax.get_position().height * (fig.get_figheight() if isinstance(fig, Figure) else 3.0)
    row_pt = 0.85 * height * 72.0 / len(rows)
    ax.set_yticks(rows, [str(r) for r in rows], fontsize=float(np.clip(0.75 * row_pt, 4.0, 9.0)))
    ax.set_xlim(t[0], t[-1])
    ax.set_xlabel("t [s]")
    ax.set_ylabel("vehicle")
    ax.set_title("events: frozen (bar in the vehicle's colour), releasing (red, below)", fontsize="small")
    ax.grid(True, axis="x", alpha=0.3)
    return ax


def distance_figure(result: Trajectory, *, window: Window = (None, None)) -> Figure:
    """``distance.png`` of a swarm run: the distances to the slots, and the event raster below.

    The raster gets about 0.12 in a vehicle (1.3 to 9 in), so that every row's label fits.
    """
    n = result.poses.shape[1]
    raster = float(np.clip(0.12 * min(n, RASTER_LABEL_ALL), 1.3, 9.0))
    fig = Figure(figsize=(7.5 + _legend_width(n + 1), 3.6 + raster + 0.9), layout="constrained")
    axes = fig.subplots(2, 1, sharex=True, height_ratios=[3.6, raster])
    plot_slot_distance(result, axes[0], window=window)
    plot_events(result, axes[1], window=window)
    return fig


def _save_swarm_plots(
    result: Trajectory, out: FsPath, *, window: Window, zoom: Zoom, dpi: int, fmt: str
) -> list[FsPath]:
    """Write ``trajectories`` and ``distance`` (with the event raster below) of a swarm run (atomically)."""
    _save(trajectory_figure(result, window=window, zoom=zoom), out / f"trajectories.{fmt}", dpi)
    _save(distance_figure(result, window=window), out / f"distance.{fmt}", dpi)
    return [out / f"trajectories.{fmt}", out / f"distance.{fmt}"]
