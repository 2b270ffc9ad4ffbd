"""Figures as in the chapter: trajectories with robot triangles, and tracking errors against time.

The only module that imports matplotlib. Files are drawn on figures that belong to no pyplot window, so
saving works with any backend and this module never selects one. Each ``plot_*``
function takes an optional ``ax`` and returns it, so figures can be composed.
"""

from __future__ import annotations

from pathlib import Path as FsPath
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Polygon

from formationlab.results.io import atomic_write
from formationlab.results.trajectory import Trajectory

__all__ = [
    "plot_errors",
    "plot_lambda",
    "plot_pso_stability",
    "plot_trajectories",
    "save_plots",
    "save_pso_stability",
]

_COLORS = [f"C{i}" for i in range(10)]  # the default colour cycle


def _triangle(pose: np.ndarray[Any, Any], size: float) -> np.ndarray[Any, Any]:
    """Vertices of an isosceles triangle pointing along the heading, centred on the robot."""
    x, y, th = pose
    local = np.array([[1.0, 0.0], [-0.6, 0.55], [-0.6, -0.55]]) * size
    c, s = np.cos(th), np.sin(th)
    return np.column_stack([x + local[:, 0] * c - local[:, 1] * s, y + local[:, 0] * s + local[:, 1] * c])


def _finish_plan_view(ax: Axes, title: str, legend_size: str) -> None:
    """Equal axes in metres, title, grid and legend of a trajectory plot."""
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=legend_size)


def plot_trajectories(result: Trajectory, ax: Axes | None = None, *, n_marks: int = 8) -> Axes:
    """Robot paths with triangles at regular intervals; start poses hollow, the others filled.

    Parameters
    ----------
    result : Trajectory
    ax : matplotlib Axes, optional
    n_marks : int
        Number of filled triangles per robot after the start.
    """
    if ax is None:
        _, ax = plt.subplots(figsize=(7, 6))
    pos = result.poses
    span = float(np.ptp(pos[..., :2].reshape(-1, 2), axis=0).max()) or 1.0
    size = 0.012 * span
    marks = np.linspace(0, pos.shape[0] - 1, n_marks + 1).round().astype(int)
    for j in range(result.n_robots):
        color = _COLORS[j % len(_COLORS)]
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
    plot_obstacles(result, ax)
    _finish_plan_view(ax, f"{result.scenario}: trajectories (hollow: start)", "small")
    return ax


def plot_errors(result: Trajectory, axes: np.ndarray[Any, Any] | None = None) -> np.ndarray[Any, Any]:
    """Tracking errors ``e_x, e_y`` [m] and ``e_theta`` [rad] of every follower against time.

    The leader's turn segments are shaded.

    Returns
    -------
    ndarray of Axes, shape (3,)
    """
    if axes is None:
        _, axes = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    labels = ("$e_x$ [m]", "$e_y$ [m]", r"$e_\theta$ [rad]")
    bounds = np.concatenate([[0.0], np.cumsum(result["segments"][:, 0])])
    turns = [
        (bounds[s], bounds[s + 1]) for s in range(len(result["segments"])) if result["segments"][s, 2] != 0
    ]
    for c in range(3):
        ax = axes[c]
        for start, end in turns:  # the leader's turns, shaded
            if start < result.t[-1]:
                ax.axvspan(start, min(end, result.t[-1]), color="0.9", zorder=0)
        for j in range(1, result.n_robots):
            ax.plot(
                result.t,
                result["errors"][:, j, c],
                color=_COLORS[j % len(_COLORS)],
                lw=1.0,
                label=f"follower {j}",
            )
        ax.set_ylabel(labels[c])
        ax.grid(True, alpha=0.3)
    axes[0].set_title(f"{result.scenario}: tracking errors (2.6)")
    axes[0].legend(loc="best", fontsize="small")
    axes[-1].set_xlabel("t [s]")
    return axes


def plot_lambda(result: Trajectory, axes: np.ndarray[Any, Any] | None = None) -> np.ndarray[Any, Any]:
    """The attenuation rates ``lambda_x``, ``lambda_y`` each follower used, against time.

    Returns
    -------
    ndarray of Axes, shape (2,)
    """
    if axes is None:
        _, axes = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    t = result.t[:-1]
    for c, label in enumerate((r"$\lambda_x$ [1/s]", r"$\lambda_y$ [1/s]")):
        ax = axes[c]
        for j in range(1, result.n_robots):
            ax.plot(t, result["lam"][:, j, c], color=_COLORS[j % len(_COLORS)], lw=0.8, label=f"follower {j}")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    mode = result.meta.get("tuning", "fixed")
    axes[0].set_title(f"{result.scenario}: attenuation rates ({mode} tuning)")
    axes[0].legend(loc="best", fontsize="small")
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


def _save(fig: Figure, path: FsPath) -> None:
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=120))


def _figure(nrows: int = 1, figsize: tuple[float, float] = (7, 6), **kw: Any) -> tuple[Figure, Any]:
    """A figure outside pyplot (no window, no backend choice) with ``nrows`` axes."""
    fig = Figure(figsize=figsize, layout="constrained")
    return fig, fig.subplots(nrows, 1, **kw)


def save_plots(result: Trajectory, out_dir: FsPath) -> list[FsPath]:
    """Write a run's plots into ``out_dir`` (atomically) and return their paths.

    Leader-follower runs: ``trajectories.png``, ``errors.png`` and, for a tuned run, ``lambda.png``;
    swarm runs: ``trajectories.png`` and ``distance.png``.
    """
    if result.controller == "swarm":
        return _save_swarm_plots(result, FsPath(out_dir))
    out = FsPath(out_dir)
    fig, ax = _figure(figsize=(7, 6))
    plot_trajectories(result, ax)
    _save(fig, out / "trajectories.png")
    fig, axes = _figure(3, figsize=(7, 7), sharex=True)
    plot_errors(result, axes)
    _save(fig, out / "errors.png")
    written = [out / "trajectories.png", out / "errors.png"]
    if result.meta.get("tuning", "fixed") != "fixed":
        fig, axes = _figure(2, figsize=(7, 5), sharex=True)
        plot_lambda(result, axes)
        _save(fig, out / "lambda.png")
        written.append(out / "lambda.png")
    return written


def _rectangle(pose: np.ndarray[Any, Any], length: float, width: float) -> np.ndarray[Any, Any]:
    x, y, th = pose
    # the footprint with its front corners cut toward a nose, so the heading shows
    local = np.array([[0.5, 0.0], [0.25, 0.5], [-0.5, 0.5], [-0.5, -0.5], [0.25, -0.5]]) * [length, width]
    c, s = np.cos(th), np.sin(th)
    return np.column_stack([x + local[:, 0] * c - local[:, 1] * s, y + local[:, 0] * s + local[:, 1] * c])


def plot_obstacles(result: Trajectory, ax: Axes) -> None:
    """The run's obstacles (grey) and the guard's interventions (small black squares)."""
    for ob in result.meta.get("obstacles") or []:
        if ob.get("shape") == "circle":
            ax.add_patch(Circle(tuple(ob["center"]), float(ob["radius"]), facecolor="0.75", edgecolor="0.4"))
        else:
            ax.add_patch(Polygon(np.asarray(ob["vertices"]), closed=True, facecolor="0.75", edgecolor="0.4"))
    k = np.flatnonzero(np.asarray(result.channels.get("guarded", np.zeros((0, 0))), dtype=bool).any(axis=1))
    if k.size:
        hit = np.asarray(result["guarded"], dtype=bool)[k]
        pts = np.concatenate([result.poses[kk, hit[i], :2] for i, kk in enumerate(k)])
        ax.plot(pts[:, 0], pts[:, 1], "s", color="k", ms=2.5, label="guard")


def plot_swarm_trajectories(result: Trajectory, ax: Axes | None = None, *, n_marks: int = 6) -> Axes:
    """Vehicle paths with their rectangles at regular intervals (hollow at the start).

    The virtual vehicles' tracks are dashed; freezes (x) and dead-lock releases (red circles) are marked.
    """
    if ax is None:
        _, ax = plt.subplots(figsize=(7, 6))
    foot = result.footprints
    pos = result.poses
    marks = np.linspace(0, pos.shape[0] - 1, n_marks + 1).round().astype(int)
    for r in range(pos.shape[1]):
        color = _COLORS[r % len(_COLORS)]
        ax.plot(pos[:, r, 0], pos[:, r, 1], color=color, lw=1.0, label=f"vehicle {r}")
        ax.plot(result["slots"][:, r, 0], result["slots"][:, r, 1], color=color, lw=0.6, ls="--", alpha=0.6)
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
        fz = np.flatnonzero(np.diff(np.concatenate([[False], result["frozen"][:, r]]).astype(int)) == 1)
        ax.plot(pos[fz, r, 0], pos[fz, r, 1], "x", color="k", ms=5)
        rel = np.flatnonzero(np.diff(np.concatenate([[False], result["released"][:, r]]).astype(int)) == 1)
        ax.plot(pos[rel, r, 0], pos[rel, r, 1], "o", mfc="none", mec="red", ms=9)
    site = float(result.meta["site"])
    ax.plot([-site, site, site, -site, -site], [-site, -site, site, site, -site], color="0.6", lw=0.8)
    plot_obstacles(result, ax)
    _finish_plan_view(
        ax,
        f"{result.scenario}: trajectories (hollow: start; x freeze; red o release; square guard)",
        "x-small",
    )
    return ax


def plot_slot_distance(result: Trajectory, ax: Axes | None = None) -> Axes:
    """Distance of every vehicle from its virtual vehicle against time; frozen and releasing steps marked."""
    if ax is None:
        _, ax = plt.subplots(figsize=(7, 4))
    d = result.slot_distance
    for r in range(d.shape[1]):
        color = _COLORS[r % len(_COLORS)]
        ax.plot(result.t, d[:, r], color=color, lw=1.0, label=f"vehicle {r}")
        k = np.flatnonzero(result["frozen"][:, r])
        ax.plot(result.t[k], d[k, r], ".", color=color, ms=2)
        k = np.flatnonzero(result["released"][:, r])
        ax.plot(result.t[k], d[k, r], "o", mfc="none", mec="red", ms=4)
    radius = float(result.meta["radius"])
    ax.axhline(radius, color="0.4", ls="--", lw=0.8, label=f"reach radius {radius:g} m")
    ax.set_yscale("symlog", linthresh=1.0)
    ax.set_ylim(bottom=0.0)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("distance to slot [m]")
    ax.set_title(f"{result.scenario}: distance to slot (dots frozen, red o releasing)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="x-small")
    return ax


def _save_swarm_plots(result: Trajectory, out: FsPath) -> list[FsPath]:
    """Write ``trajectories.png`` and ``distance.png`` of a swarm run (atomically)."""
    fig, ax = _figure(figsize=(7.5, 7))
    plot_swarm_trajectories(result, ax)
    _save(fig, out / "trajectories.png")
    fig, ax = _figure(figsize=(7.5, 4.5))
    plot_slot_distance(result, ax)
    _save(fig, out / "distance.png")
    return [out / "trajectories.png", out / "distance.png"]
