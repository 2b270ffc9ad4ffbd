"""Moving pictures of a run: GIF and MP4 animations drawn with matplotlib, and a single-file HTML viewer.

The frames of an animation are samples of the run, chosen so that the playback lasts ``span / speed``
seconds at ``fps`` frames per second and never holds more than ``max_frames`` frames (the frame rate is
lowered instead). Each frame shows the vehicles as their footprints with a nose toward the heading (a
triangle for a point vehicle), their slots (virtual vehicles), the obstacles, the trails since the first
frame, and, as they happen, freezes (x), dead-lock releases (red ring), dead-locks (red star) and guard
interventions (black square); a frozen vehicle is outlined in black, a releasing one in red. A GIF is
written with Pillow (a matplotlib dependency) and one palette for all frames; MP4 needs the ``[viz]``
extra (imageio, and the ffmpeg binary that the ``imageio-ffmpeg`` wheel ships).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Collection, Iterator
from dataclasses import dataclass
from pathlib import Path as FsPath
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Polygon

from formationlab._errors import Param, naming
from formationlab._typing import FloatArray, IntArray
from formationlab.results.io import atomic_write, load_result
from formationlab.results.trajectory import Trajectory
from formationlab.viz.frames import (
    DEFAULT_FPS,
    FROZEN,
    MAX_FRAMES,
    MAX_HTML_FRAMES,
    RELEASING,
    FramePlan,
    event_marks,
    event_text,
    frame_states,
    parse_window,
    plan_frames,
    robot_colors,
    run_colors,
)

__all__ = [
    "DEFAULT_FPS",
    "FORMATS",
    "FROZEN",
    "LAYERS",
    "RELEASING",
    "AnimationInfo",
    "FramePlan",
    "animate_run",
    "event_marks",
    "frame_states",
    "parse_window",
    "plan_frames",
    "render_frames",
    "require_extra",
    "robot_colors",
    "write_animation",
]

FORMATS = ("gif", "mp4", "html")
#: Layers that can be left out of a picture (as in the viewer).
LAYERS = ("trails", "slots", "footprints", "events")
#: Event marks: kind -> (matplotlib marker, face, edge, size).
_MARKS = {
    "freeze": ("x", "k", "k", 5.0),
    "release": ("o", "none", "red", 9.0),
    "deadlock": ("*", "red", "red", 8.0),
    "guard": ("s", "k", "k", 3.5),
}
#: Font sizes [pt] of a frame's header: the run's name (14 px high at the default 80 dpi), and the key to
#: the marks below it (10 px).
TITLE_PT, KEY_PT = 13.0, 9.0
#: Callback of a long render: frame ``k`` (1-based, done) of ``n``, at simulated time ``t``.
RenderCallback = Callable[[int, int, float], None]


@dataclass(frozen=True)
class AnimationInfo:
    """What :func:`write_animation` wrote."""

    path: FsPath
    format: str
    plan: FramePlan
    size: tuple[int, int]  # width, height [px]; (0, 0) for the HTML viewer

    def describe(self) -> str:
        """``PATH (N frames at F fps, xS, M MB)``, for the command line."""
        p = self.plan
        rate = "" if self.format == "html" else f" at {p.fps:.3g} fps"
        size = self.path.stat().st_size / 1e6
        return f"{self.path} ({p.n_frames} frames{rate}, x{p.speed:.3g}, {size:.2f} MB)"


def require_extra(fmt: str) -> None:
    """ValueError (one line naming ``formationlab[viz]``) when ``fmt`` needs a package that is missing."""
    if fmt not in FORMATS:
        raise naming(ValueError, Param("fmt"), f" = {fmt!r}: allowed {', '.join(FORMATS)}")
    needed = {"gif": ("PIL",), "mp4": ("imageio", "imageio_ffmpeg"), "html": ()}[fmt]
    for module in needed:
        try:
            importlib.import_module(module)
        except ImportError:
            dist = {"PIL": "pillow"}.get(module, module.replace("_", "-"))
            raise naming(
                ValueError,
                Param("fmt", fmt),
                f" needs the Python package {dist!r}: pip install 'formationlab[viz]'",
            ) from None


def _shapes(poses: FloatArray, foot: FloatArray, point_size: float) -> FloatArray:
    """Outlines (N, 5, 2): the footprint with a nose toward the heading, or a triangle for a point.

    A footprint shorter than ``point_size / 2`` (a few pixels) is drawn as the triangle too.
    """
    rect = np.array([[0.5, 0.0], [0.25, 0.5], [-0.5, 0.5], [-0.5, -0.5], [0.25, -0.5]])
    tri = np.array([[1.0, 0.0], [-0.6, 0.55], [-0.6, 0.0], [-0.6, 0.0], [-0.6, -0.55]]) * point_size
    point = (foot <= 0).any(axis=1) | (foot[:, 0] < 0.5 * point_size)
    local = np.where(point[:, None, None], tri[None], rect[None] * foot[:, None, :])
    c, s = np.cos(poses[:, 2])[:, None], np.sin(poses[:, 2])[:, None]
    x = poses[:, 0, None] + local[..., 0] * c - local[..., 1] * s
    y = poses[:, 1, None] + local[..., 0] * s + local[..., 1] * c
    return np.stack([x, y], axis=-1)


def _set_limits(ax: Any, cx: float, cy: float, width: float, ratio: float) -> None:
    """Axes limits ``width`` metres wide around ``(cx, cy)``, as tall as the axes' pixel ratio gives."""
    ax.set_xlim(cx - width / 2, cx + width / 2)
    ax.set_ylim(cy - width * ratio / 2, cy + width * ratio / 2)


def _extent(result: Trajectory, first: int, last: int) -> tuple[float, float, float, float]:
    """Bounds of the motion (poses and slots) in samples ``first..last``, padded."""
    pts = [result.poses[first : last + 1, :, :2].reshape(-1, 2)]
    if "slots" in result:
        s = result.world_slots()[first : last + 1].reshape(-1, 2)
        pts.append(s[np.isfinite(s).all(axis=1)])
    p = np.concatenate(pts)
    lo, hi = p.min(axis=0), p.max(axis=0)
    pad = 0.06 * float(max(hi - lo)) + float(result.footprints.max(initial=0.0)) + 0.2
    return float(lo[0] - pad), float(hi[0] + pad), float(lo[1] - pad), float(hi[1] + pad)


def render_frames(
    result: Trajectory,
    plan: FramePlan,
    *,
    follow: int | None = None,
    size: tuple[int, int] = (640, 512),
    dpi: float = 80.0,
    layers: Collection[str] = LAYERS,
    callback: RenderCallback | None = None,
) -> Iterator[np.ndarray[Any, Any]]:
    """Yield the frames of ``plan`` as RGB arrays (height, width, 3) of ``size`` = (width, height) pixels.

    ``follow`` keeps robot ``follow`` at the centre of a view that does not zoom; else the view is fitted to
    the motion in the frames' time span. ``layers`` are those of :data:`LAYERS` to draw (the vehicles
    always are; without ``"footprints"`` as dots).
    """
    unknown = set(layers) - set(LAYERS)
    if unknown:
        raise ValueError(f"layers: {', '.join(sorted(unknown))}: allowed {', '.join(LAYERS)}")
    n = result.n_robots
    if follow is not None and not 0 <= follow < n:
        raise naming(ValueError, Param("follow"), f" = {follow}: this run has robots 0..{n - 1}")
    idx = plan.indices
    extent = _extent(result, int(idx[0]), int(idx[-1]))
    x0, x1, y0, y1 = extent
    foot = np.asarray(result.footprints, dtype=float)
    if follow is not None:
        half = max(12.0, 8.0 * float(foot.max(initial=0.0)), 0.15 * max(x1 - x0, y1 - y0))
        span = 2.0 * half
    else:
        span = max(x1 - x0, y1 - y0)
    fig, canvas, ax, ratio = _figure(result, extent, size, dpi)
    scene = _Scene(result, ax, idx, foot, 0.018 * span, layers)
    background = None
    if follow is None:
        canvas.draw()
        background = canvas.copy_from_bbox(fig.bbox)
    for f, k in enumerate(idx.tolist()):
        if follow is not None:
            cx, cy = (float(c) for c in result.poses[k, follow, :2])
            _set_limits(ax, cx, cy, span, ratio)
        scene.show(f, k, plan.speed)
        if background is None:
            canvas.draw()
        else:
            canvas.restore_region(background)
        for art in scene.dynamic:
            ax.draw_artist(art)
        frame = np.asarray(canvas.buffer_rgba())[..., :3].copy()
        if callback is not None:
            callback(f + 1, idx.size, float(result.t[k]))
        yield frame


def _figure(
    result: Trajectory, extent: tuple[float, float, float, float], size: tuple[int, int], dpi: float
) -> tuple[Figure, Any, Any, float]:
    """The figure of an animation: its canvas, the axes fitted to ``extent``, the header, the obstacles.

    Returns the figure, its canvas, the axes and their height over their width in pixels.
    """
    x0, x1, y0, y1 = extent
    fig = Figure(figsize=(size[0] / dpi, size[1] / dpi), dpi=dpi)
    canvas: Any = FigureCanvasAgg(fig)  # its blitting methods are untyped
    # the header: the run's name as a title, the key to the marks below it (both verbatim, no mathtext)
    title_px, key_px = TITLE_PT * dpi / 72.0, KEY_PT * dpi / 72.0
    head = (1.25 * title_px + 1.3 * key_px + 8.0) / size[1]
    ax = fig.add_axes((0.09, 0.08, 0.89, 0.92 - head))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)
    box = ax.get_position()
    ratio = box.height * size[1] / (box.width * size[0])  # axes height over width, in pixels
    _set_limits(ax, (x0 + x1) / 2, (y0 + y1) / 2, max(x1 - x0, (y1 - y0) / ratio), ratio)
    fig.text(
        0.5,
        1.0 - 3.0 / size[1],
        result.scenario,
        ha="center",
        va="top",
        fontsize=TITLE_PT,
        fontweight="bold",
        parse_math=False,
    )
    fig.text(
        0.5,
        1.0 - (4.0 + 1.25 * title_px) / size[1],
        "x freeze, red o release, red * dead-lock, square guard; black/red edge frozen/releasing",
        ha="center",
        va="top",
        fontsize=KEY_PT,
        parse_math=False,
    )
    for ob in result.meta.get("obstacles") or []:
        if ob.get("shape") == "circle":
            ax.add_patch(Circle(tuple(ob["center"]), float(ob["radius"]), facecolor="0.75", edgecolor="0.4"))
        else:
            ax.add_patch(Polygon(np.asarray(ob["vertices"]), closed=True, facecolor="0.75", edgecolor="0.4"))
    if result.controller == "swarm" and "site" in result.meta:
        site = float(result.meta["site"])
        ax.plot([-site, site, site, -site, -site], [-site, -site, site, site, -site], color="0.6", lw=0.8)
    return fig, canvas, ax, ratio


class _Scene:
    """The moving artists of an animation (trails, slots, vehicles, event marks, clock, event log)."""

    def __init__(
        self,
        result: Trajectory,
        ax: Any,
        idx: IntArray,
        foot: FloatArray,
        point_size: float,
        layers: Collection[str],
    ) -> None:
        n, first = result.n_robots, int(idx[0])
        self.result, self.foot, self.point_size, self.first = result, foot, point_size, first
        colors = run_colors(result)
        self.edge: list[Any] = [tuple(0.6 * c for c in col) for col in colors]
        self.slots = result.world_slots() if "slots" in result else None
        self.states = frame_states(result, idx)
        marks = event_marks(result)
        self.events = sorted(result.events, key=lambda e: float(e.get("t", 0.0)))
        self.ev_t = np.array([float(e.get("t", 0.0)) for e in self.events])
        self.trails = [
            ax.plot([], [], color=colors[r], lw=0.9, alpha=0.55, animated=True)[0] for r in range(n)
        ]
        self.slot_art = ax.scatter(
            np.zeros(n), np.zeros(n), s=28, facecolors="none", edgecolors=colors, lw=1.0, animated=True
        )
        self.bodies = PolyCollection(
            list(_shapes(result.poses[first], foot, point_size)),
            facecolors=colors,
            edgecolors=self.edge,
            lw=0.8,
            animated=True,
        )
        ax.add_collection(self.bodies)
        self.mark_art = {
            kind: ax.plot([], [], m, mfc=face, mec=ec, ms=ms, ls="none", animated=True)[0]
            for kind, (m, face, ec, ms) in _MARKS.items()
        }
        self.mark_k = np.array([m[0] for m in marks], dtype=np.int64)
        self.mark_kind = np.array([m[1] for m in marks], dtype=object)
        self.mark_xy = np.array([[m[3], m[4]] for m in marks], dtype=float).reshape(-1, 2)
        self.clock = ax.text(
            0.015, 0.985, "", transform=ax.transAxes, va="top", ha="left", fontsize=10, family="monospace",
            bbox={"facecolor": "white", "alpha": 0.8, "edgecolor": "0.7"}, animated=True,
        )  # fmt: skip
        self.log = ax.text(
            0.985, 0.015, "", transform=ax.transAxes, va="bottom", ha="right", fontsize=7.5,
            family="monospace", bbox={"facecolor": "white", "alpha": 0.75, "edgecolor": "0.8"}, animated=True,
        )  # fmt: skip
        if "footprints" not in layers:
            self.bodies.set_visible(False)
        self.dots = ax.scatter(
            np.zeros(n), np.zeros(n), s=12, c=colors, animated=True, visible="footprints" not in layers
        )
        self.dynamic: list[Any] = [
            *(self.trails if "trails" in layers else []),
            *([self.slot_art] if "slots" in layers else []),
            self.bodies,
            self.dots,
            *(self.mark_art.values() if "events" in layers else []),
            self.clock,
            *([self.log] if "events" in layers else []),
        ]

    def show(self, f: int, k: int, speed: float) -> None:
        """Move every artist to sample ``k``, the ``f``-th frame (played at ``speed``)."""
        poses, t, first = self.result.poses, self.result.t, self.first
        for r, trail in enumerate(self.trails):
            trail.set_data(poses[first : k + 1, r, 0], poses[first : k + 1, r, 1])
        if self.slots is not None:
            sl = self.slots[k]
            self.slot_art.set_offsets(np.where(np.isfinite(sl), sl, np.nan))
        self.bodies.set_verts(list(_shapes(poses[k], self.foot, self.point_size)))
        self.dots.set_offsets(poses[k, :, :2])
        st = self.states[f].tolist()
        self.bodies.set_edgecolor(
            ["k" if s & FROZEN else "red" if s & RELEASING else self.edge[r] for r, s in enumerate(st)]
        )
        self.bodies.set_linewidth([2.0 if s & (FROZEN | RELEASING) else 0.8 for s in st])
        shown = (self.mark_k >= first) & (self.mark_k <= k)
        for kind, art in self.mark_art.items():
            sel = shown & (self.mark_kind == kind)
            art.set_data(self.mark_xy[sel, 0], self.mark_xy[sel, 1])
        self.clock.set_text(f"t = {t[k]:7.2f} s  x{speed:.3g}")
        recent = np.flatnonzero((self.ev_t <= t[k] + 1e-9) & (self.ev_t >= t[k] - 4.0 * speed))[-5:]
        self.log.set_text("\n".join(f"{self.ev_t[j]:6.2f} {event_text(self.events[j])}" for j in recent))
        self.log.set_visible(recent.size > 0)


def write_animation(
    result: Trajectory,
    path: FsPath | str,
    *,
    fmt: str | None = None,
    fps: float = DEFAULT_FPS,
    speed: float | None = None,
    window: tuple[float | None, float | None] = (None, None),
    follow: int | None = None,
    max_frames: int | None = None,
    callback: RenderCallback | None = None,
) -> AnimationInfo:
    """Write an animation of ``result`` (GIF, MP4) or the HTML viewer to ``path``, atomically.

    ``fmt`` defaults to the suffix of ``path``. Raises ValueError (one line) for bad settings or a missing
    optional package.
    """
    out = FsPath(path)
    fmt = fmt or out.suffix.lower().lstrip(".")
    require_extra(fmt)
    if out.suffix.lower() != f".{fmt}":
        raise naming(
            ValueError, Param("path"), f" = {out}: expected a .{fmt} file name for ", Param("fmt", fmt)
        )
    if fmt == "html":
        from formationlab.viz.viewer import write_viewer

        plan = plan_frames(
            result.t, fps=fps, speed=speed, window=window, max_frames=max_frames or MAX_HTML_FRAMES
        )
        plan = _all_samples_upto(result.t, plan, max_frames or MAX_HTML_FRAMES)
        write_viewer(result, out, plan, follow=follow)
        return AnimationInfo(out, fmt, plan, (0, 0))
    plan = plan_frames(result.t, fps=fps, speed=speed, window=window, max_frames=max_frames or MAX_FRAMES)
    size = (640, 512)
    frames = render_frames(result, plan, follow=follow, size=size, callback=callback)
    if fmt == "gif":

        def write(tmp: FsPath) -> None:
            _write_gif(tmp, list(frames), plan.fps)

    else:
        v2 = importlib.import_module("imageio.v2")

        def write(tmp: FsPath) -> None:
            writer = v2.get_writer(
                str(tmp),
                format="FFMPEG",
                mode="I",
                fps=plan.fps,
                codec="libx264",
                pixelformat="yuv420p",
                macro_block_size=16,
                ffmpeg_log_level="error",
            )
            try:
                for frame in frames:
                    writer.append_data(frame)
            finally:
                writer.close()

    atomic_write(out, write)
    return AnimationInfo(out, fmt, plan, size)


def animate_run(
    run_dir: FsPath | str,
    out: FsPath | str | None = None,
    *,
    format: str | None = None,
    window: str | None = None,
    **kw: Any,
) -> AnimationInfo:
    """Animate the run folder ``run_dir`` into ``out`` (default ``run_dir/animation.FORMAT``).

    ``format`` defaults to the suffix of ``out``, else ``gif``; ``window`` is ``"T0:T1"`` text; the other
    keywords go to :func:`write_animation`. Every problem (a missing run, a bad setting, a missing package)
    is a ValueError with one line.
    """
    suffix = FsPath(out).suffix.lower().lstrip(".") if out is not None else ""
    fmt = format or (suffix if suffix in FORMATS else "gif")
    require_extra(fmt)
    path = FsPath(out) if out is not None else FsPath(run_dir) / f"animation.{fmt}"
    if path.suffix.lower() != f".{fmt}" or path.is_dir():
        raise naming(
            ValueError, Param("out"), f" = {path}: expected a .{fmt} file name for ", Param("format", fmt)
        )
    span = parse_window(window) if window is not None else (None, None)
    try:
        result = load_result(run_dir)
    except FileNotFoundError as exc:
        raise ValueError(str(exc)) from None
    return write_animation(result, path, fmt=fmt, window=span, **kw)


def _write_gif(path: FsPath, frames: list[np.ndarray[Any, Any]], fps: float) -> None:
    """Write RGB frames as a looping GIF with one palette for all frames (Pillow).

    One shared palette, taken from a few frames spread over the run, keeps the unchanged pixels of
    consecutive frames identical, so that each frame stores only what moved (about a quarter of the size
    of a palette per frame, and much faster to write).
    """
    from PIL import Image

    picks = np.linspace(0, len(frames) - 1, min(len(frames), 6)).round().astype(int)
    sample = Image.fromarray(np.concatenate([frames[i] for i in picks]))
    palette = sample.quantize(255, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    images = [Image.fromarray(f).quantize(palette=palette, dither=Image.Dither.NONE) for f in frames]
    images[0].save(
        path, format="GIF", save_all=True, append_images=images[1:], duration=round(1000 / fps), loop=0
    )


def _all_samples_upto(t: FloatArray, plan: FramePlan, cap: int) -> FramePlan:
    """For the viewer: every sample of the window when they fit under ``cap``, else evenly thinned."""
    first, last = int(plan.indices[0]), int(plan.indices[-1])
    count = last - first + 1
    if count <= cap:
        indices = np.arange(first, last + 1, dtype=np.int64)
    else:
        indices = np.unique(np.linspace(first, last, cap).round().astype(np.int64))
    return FramePlan(indices=indices, fps=plan.fps, speed=plan.speed)
