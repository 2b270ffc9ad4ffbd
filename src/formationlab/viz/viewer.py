"""A run as one self-contained HTML file: a canvas viewer that works offline (nothing is fetched).

The page holds the run's frames as compact JSON (positions in centimetres and angles in milliradians as
integers, each robot's series stored as differences from the previous frame) and a small script that
draws them on a canvas: play and pause, a time scrubber, zoom (wheel) and pan (drag), a tooltip with a
robot's id, pose, command and state, layer toggles (trails, slots, footprints, events), and the error or
distance plot below, linked to the time cursor (click or drag it to move in time).

The URL's hash sets the start: ``#t=12.5`` (time in seconds), ``hide=trails,slots`` (layers off),
``follow=3`` (keep robot 3 in the centre), ``play=1`` and ``canvas=900x500`` (the view's size in pixels,
instead of the window's width and 64 % of its height). The page marks itself ready with
``data-fl="ready"`` on ``<body>`` after its first drawing, or ``data-fl="error"`` with the messages in
``#fl-errors`` when a script error happened.
"""

from __future__ import annotations

import html
import json
import re
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from formationlab._errors import Param, naming
from formationlab.results.io import atomic_write
from formationlab.results.trajectory import Trajectory
from formationlab.viz.frames import (
    FramePlan,
    colors_hex,
    event_log,
    event_marks,
    frame_states,
    robot_labels,
)

__all__ = ["embed_json", "viewer_html", "viewer_payload", "write_viewer"]

POS_SCALE = 100  # centimetres
ANG_SCALE = 1000  # milliradians
_MARK_KINDS = ("freeze", "release", "deadlock", "guard")


def _delta(a: np.ndarray[Any, Any], scale: float) -> list[int]:
    """Series (F, N) as integers ``round(a * scale)``, robot by robot, each as differences along time.

    Non-finite values take the last finite value of the robot (0 before the first).
    """
    a = np.asarray(a, dtype=float)
    filled = a.copy()
    for r in range(a.shape[1]):
        col = filled[:, r]
        ok = np.isfinite(col)
        if not ok.all():
            idx = np.where(ok, np.arange(col.size), 0)
            np.maximum.accumulate(idx, out=idx)
            col[:] = np.where(ok[idx], col[idx], 0.0)
    q = np.round(filled * scale).astype(np.int64)
    d = np.diff(q, axis=0, prepend=np.zeros((1, q.shape[1]), dtype=np.int64))
    out: list[int] = d.T.reshape(-1).tolist()
    return out


def viewer_payload(result: Trajectory, plan: FramePlan, *, follow: int | None = None) -> dict[str, Any]:
    """The data the viewer draws, for the frames ``plan.indices`` (see the module's docstring)."""
    idx = np.asarray(plan.indices, dtype=np.int64)
    n = result.n_robots
    if follow is not None and not 0 <= follow < n:
        raise naming(ValueError, Param("follow"), f" = {follow}: this run has robots 0..{n - 1}")
    poses = result.poses[idx]
    steps = result.commands.shape[0]
    cmd = result.commands[np.clip(idx, 0, max(steps - 1, 0))] if steps else np.zeros((idx.size, n, 2))
    theta = np.unwrap(result.poses[:, :, 2], axis=0)[idx]
    payload: dict[str, Any] = {
        "v": 1,
        "name": result.scenario,
        "controller": result.controller,
        "seed": result.seed,
        "dt": result.dt,
        "n": n,
        "f": int(idx.size),
        "q": {"pos": POS_SCALE, "ang": ANG_SCALE},
        "t": np.diff(np.round(result.t[idx] * 1000).astype(np.int64), prepend=0).tolist(),
        "x": _delta(poses[:, :, 0], POS_SCALE),
        "y": _delta(poses[:, :, 1], POS_SCALE),
        "th": _delta(theta, ANG_SCALE),
        "cv": _delta(cmd[:, :, 0], POS_SCALE),
        "cw": _delta(cmd[:, :, 1], ANG_SCALE),
        "st": frame_states(result, idx).T.reshape(-1).tolist(),
        "foot": np.round(result.footprints, 3).tolist(),
        "colors": colors_hex(result),
        "labels": robot_labels(result),
        "obstacles": result.meta.get("obstacles") or [],
        "site": float(result.meta["site"])
        if result.controller == "swarm" and "site" in result.meta
        else None,
        "follow": follow,
        "speed": plan.speed,
    }
    if "slots" in result:
        slots = result.world_slots()[idx]
        payload["sx"] = _delta(slots[:, :, 0], POS_SCALE)
        payload["sy"] = _delta(slots[:, :, 1], POS_SCALE)
    marks = []
    for k, kind, r, x, y in event_marks(result):
        if idx[0] <= k <= idx[-1]:
            f = int(np.searchsorted(idx, k))
            marks.append([f, _MARK_KINDS.index(kind), r, round(x * POS_SCALE), round(y * POS_SCALE)])
    payload["marks"] = marks
    payload["markKinds"] = list(_MARK_KINDS)
    payload["log"] = event_log(result, float(result.t[idx[0]]), float(result.t[idx[-1]]))
    payload["plot"] = _plot_series(result, idx)
    pts = [poses[:, :, :2].reshape(-1, 2)]
    if "slots" in result:
        s = result.world_slots()[idx].reshape(-1, 2)
        pts.append(s[np.isfinite(s).all(axis=1)])
    p = np.concatenate(pts)
    pad = 0.05 * float(np.ptp(p, axis=0).max()) + float(result.footprints.max(initial=0.0)) + 0.2
    payload["extent"] = [round(float(v), 2) for v in (*(p.min(axis=0) - pad), *(p.max(axis=0) + pad))]
    return payload


def _plot_series(result: Trajectory, idx: np.ndarray[Any, Any]) -> dict[str, Any]:
    """The plot below the view: position errors (leader-follower) or slot distances (swarm), in mm."""
    if result.controller == "leader-follower" and "errors" in result:
        y = result.position_error[idx]
        label, robots, log = "position error [m]", list(range(1, result.n_robots)), False
    else:
        y = result.slot_distance[idx]
        label, robots, log = "distance to slot [m]", list(range(result.n_robots)), True
    robots = [r for r in robots if np.isfinite(y[:, r]).any()]
    return {"label": label, "robots": robots, "log": log, "scale": 1000, "y": _delta(y, 1000)}


#: Characters that could end or change the data's ``<script>`` element (``</script``, ``<!--``, ``-->``)
#: or be read as markup, written as JSON escapes: ``JSON.parse`` gives the same strings back.
_JSON_HTML_SAFE = str.maketrans(
    {"<": "\\u003c", ">": "\\u003e", "&": "\\u0026", "\u2028": "\\u2028", "\u2029": "\\u2029"}
)


def embed_json(payload: Any) -> str:
    r"""``payload`` as JSON that is safe inside ``<script type="application/json">``.

    ``<``, ``>`` and ``&`` occur in JSON only inside strings, where escapes such as ``\u003c`` mean the
    same, so no value (a run name such as ``<!--<script>``) can close the element or switch the HTML
    parser into a state that swallows the rest of the page.
    """
    return json.dumps(payload, separators=(",", ":"), allow_nan=False).translate(_JSON_HTML_SAFE)


def viewer_html(payload: dict[str, Any]) -> str:
    """The HTML page of a payload: data, style and script in one file.

    The run's name goes into ``<title>`` HTML-escaped and into the data JSON-escaped
    (:func:`embed_json`); the page shows it with ``textContent``, so any name is shown verbatim.
    """
    title = html.escape(f"formationlab: {payload['name']}")
    # one pass over the template: a name that contains "%DATA%" or "%SCRIPT%" stays as it is
    parts = {"%TITLE%": title, "%DATA%": embed_json(payload), "%SCRIPT%": _SCRIPT}
    return re.sub("%(?:TITLE|DATA|SCRIPT)%", lambda m: parts[m[0]], _PAGE)


def write_viewer(
    result: Trajectory, path: FsPath | str, plan: FramePlan, *, follow: int | None = None
) -> FsPath:
    """Write the viewer of ``result`` (frames ``plan.indices``) to ``path``, atomically."""
    text = viewer_html(viewer_payload(result, plan, follow=follow))
    out = FsPath(path)

    def write(tmp: FsPath) -> None:
        tmp.write_text(text, encoding="utf-8")

    atomic_write(out, write)
    return out


_PAGE = """<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>%TITLE%</title>
<meta name="viewport" content="width=device-width,initial-scale=1">
<style>
body{margin:0;font:13px system-ui,sans-serif;background:#f4f4f4;color:#222}
#bar{display:flex;gap:8px;align-items:center;padding:5px 8px;background:#fff;border-bottom:1px solid #ccc;
flex-wrap:wrap}
#bar label{white-space:nowrap}
#scrub{flex:1;min-width:160px}
#clock{font-family:monospace;min-width:13em}
#wrap{position:relative}
#main{display:block;width:100%;height:64vh;background:#fff;cursor:grab;touch-action:none}
#plot{display:block;width:100%;height:24vh;background:#fff;border-top:1px solid #ccc;cursor:crosshair}
#log{position:absolute;right:6px;bottom:6px;margin:0;font:11px monospace;background:rgba(255,255,255,.85);
border:1px solid #ccc;padding:3px 5px;pointer-events:none}
#log:empty{display:none}
#tip{position:fixed;pointer-events:none;background:rgba(255,255,255,.96);border:1px solid #888;
padding:4px 6px;font:12px monospace;display:none;white-space:pre;z-index:2}
#legend{font-size:11px;color:#555}
#fl-errors{color:#b00;margin:4px 8px}
</style></head>
<body data-fl="loading">
<script>
window.flErrors = [];
window.addEventListener('error', function (ev) {
  window.flErrors.push(String(ev.message) + ' (line ' + ev.lineno + ')');
  var box = document.getElementById('fl-errors');
  if (box) { box.hidden = false; box.textContent = window.flErrors.join('\\n'); }
  document.body.setAttribute('data-fl', 'error');
});
</script>
<div id="bar">
<strong id="name"></strong>
<button id="play" title="space">play</button>
<input id="scrub" type="range" min="0" max="0" value="0" step="1">
<span id="clock"></span>
<label>speed <select id="speed"></select></label>
<label>follow <select id="follow"><option value="-1">none</option></select></label>
<label><input type="checkbox" id="L-trails" checked> trails</label>
<label><input type="checkbox" id="L-slots" checked> slots</label>
<label><input type="checkbox" id="L-footprints" checked> footprints</label>
<label><input type="checkbox" id="L-events" checked> events</label>
<button id="fit" title="double-click the view">fit</button>
<span id="legend">x freeze · red o release · red * dead-lock · ■ guard ·
black/red edge: frozen/releasing</span>
</div>
<div id="wrap"><canvas id="main"></canvas><pre id="log"></pre></div>
<canvas id="plot"></canvas>
<div id="tip"></div>
<pre id="fl-errors" hidden></pre>
<div id="fl-status" hidden></div>
<script id="fl-data" type="application/json">%DATA%</script>
<script>
%SCRIPT%
</script>
</body></html>
"""

_SCRIPT = r"""
(function () {
'use strict';
const D = JSON.parse(document.getElementById('fl-data').textContent);
const N = D.n, F = D.f, QP = D.q.pos, QA = D.q.ang;
function undelta(a, s) {
  if (!a) return null;
  const out = new Float64Array(a.length);
  for (let r = 0; r < N; r++) {
    let c = 0;
    for (let k = 0; k < F; k++) { const i = r * F + k; c += a[i]; out[i] = c / s; }
  }
  return out;
}
const T = new Float64Array(F);
{ let c = 0; for (let k = 0; k < F; k++) { c += D.t[k]; T[k] = c / 1000; } }
const X = undelta(D.x, QP), Y = undelta(D.y, QP), TH = undelta(D.th, QA);
const CV = undelta(D.cv, QP), CW = undelta(D.cw, QA);
const SX = undelta(D.sx, QP), SY = undelta(D.sy, QP);
const PY = undelta(D.plot.y, D.plot.scale);
const ST = D.st;
const FROZEN = 1, RELEASING = 2, GUARDED = 4, SATURATED = 8;
const $ = (id) => document.getElementById(id);
const main = $('main'), plot = $('plot'), mctx = main.getContext('2d'), pctx = plot.getContext('2d');
const layers = {trails: true, slots: true, footprints: true, events: true};
let frame = 0, playing = false, simT = T[0], lastWall = null, speed = D.speed || 5;
let view = {cx: 0, cy: 0, s: 1}, follow = D.follow === null ? -1 : D.follow;
let mouse = null, drag = null, plotCache = null, dpr = window.devicePixelRatio || 1;
const W = () => main.clientWidth, H = () => main.clientHeight;
const sx = (x) => W() / 2 + (x - view.cx) * view.s;
const sy = (y) => H() / 2 - (y - view.cy) * view.s;

function fit() {
  const e = D.extent, w = Math.max(e[2] - e[0], 1e-3), h = Math.max(e[3] - e[1], 1e-3);
  view.cx = (e[0] + e[2]) / 2; view.cy = (e[1] + e[3]) / 2;
  view.s = Math.min(W() / w, H() / h);
}
function resize() {
  dpr = window.devicePixelRatio || 1;
  for (const c of [main, plot]) {
    c.width = Math.max(1, Math.round(c.clientWidth * dpr));
    c.height = Math.max(1, Math.round(c.clientHeight * dpr));
  }
  plotCache = null;
}
function niceStep(span) {
  const raw = span / 8, p = Math.pow(10, Math.floor(Math.log10(raw))), m = raw / p;
  return p * (m < 1.5 ? 1 : m < 3.5 ? 2 : m < 7.5 ? 5 : 10);
}
function grid(ctx) {
  const x0 = view.cx - W() / 2 / view.s, x1 = view.cx + W() / 2 / view.s;
  const y0 = view.cy - H() / 2 / view.s, y1 = view.cy + H() / 2 / view.s;
  const step = niceStep(Math.max(x1 - x0, y1 - y0));
  ctx.strokeStyle = '#e6e6e6'; ctx.lineWidth = 1; ctx.fillStyle = '#888'; ctx.font = '10px sans-serif';
  ctx.beginPath();
  for (let x = Math.ceil(x0 / step) * step; x <= x1; x += step) {
    ctx.moveTo(sx(x), 0); ctx.lineTo(sx(x), H());
  }
  for (let y = Math.ceil(y0 / step) * step; y <= y1; y += step) {
    ctx.moveTo(0, sy(y)); ctx.lineTo(W(), sy(y));
  }
  ctx.stroke();
  for (let x = Math.ceil(x0 / step) * step; x <= x1; x += step) {
    ctx.fillText(+x.toFixed(6) + ' m', sx(x) + 2, H() - 3);
  }
  for (let y = Math.ceil(y0 / step) * step; y <= y1; y += step) {
    ctx.fillText(+y.toFixed(6) + ' m', 2, sy(y) - 2);
  }
}
function obstacles(ctx) {
  ctx.fillStyle = '#bfbfbf'; ctx.strokeStyle = '#666'; ctx.lineWidth = 1;
  for (const ob of D.obstacles) {
    ctx.beginPath();
    if (ob.shape === 'circle') {
      ctx.arc(sx(ob.center[0]), sy(ob.center[1]), ob.radius * view.s, 0, 2 * Math.PI);
    } else {
      ob.vertices.forEach((v, i) => (i ? ctx.lineTo(sx(v[0]), sy(v[1])) : ctx.moveTo(sx(v[0]), sy(v[1]))));
      ctx.closePath();
    }
    ctx.fill(); ctx.stroke();
  }
  if (D.site !== null) {
    ctx.strokeStyle = '#999';
    ctx.strokeRect(sx(-D.site), sy(D.site), 2 * D.site * view.s, 2 * D.site * view.s);
  }
}
function body(ctx, r, k) {
  const i = r * F + k, x = X[i], y = Y[i], th = TH[i], c = Math.cos(th), s = Math.sin(th);
  const L = D.foot[r][0], Wd = D.foot[r][1];
  let pts;
  if (L > 0 && Wd > 0 && L * view.s >= 5) {
    pts = [[0.5, 0], [0.25, 0.5], [-0.5, 0.5], [-0.5, -0.5], [0.25, -0.5]].map((p) => [p[0] * L, p[1] * Wd]);
  } else {
    const z = 9 / view.s;
    pts = [[z, 0], [-0.6 * z, 0.55 * z], [-0.6 * z, -0.55 * z]];
  }
  ctx.beginPath();
  pts.forEach((p, j) => {
    const px = sx(x + p[0] * c - p[1] * s), py = sy(y + p[0] * s + p[1] * c);
    j ? ctx.lineTo(px, py) : ctx.moveTo(px, py);
  });
  ctx.closePath();
  const st = ST[i];
  ctx.fillStyle = D.colors[r]; ctx.fill();
  ctx.lineWidth = st & (FROZEN | RELEASING) ? 2.5 : 1;
  ctx.strokeStyle = st & FROZEN ? '#000' : st & RELEASING ? '#e00' : 'rgba(0,0,0,.45)';
  ctx.stroke();
}
function mark(ctx, kind, x, y) {
  const px = sx(x), py = sy(y);
  ctx.beginPath();
  if (kind === 0) {
    ctx.strokeStyle = '#000'; ctx.lineWidth = 1.3;
    ctx.moveTo(px - 4, py - 4); ctx.lineTo(px + 4, py + 4);
    ctx.moveTo(px - 4, py + 4); ctx.lineTo(px + 4, py - 4);
    ctx.stroke();
  } else if (kind === 1) {
    ctx.strokeStyle = '#e00'; ctx.lineWidth = 1.5; ctx.arc(px, py, 7, 0, 2 * Math.PI); ctx.stroke();
  } else if (kind === 2) {
    ctx.fillStyle = '#e00';
    for (let j = 0; j < 10; j++) {
      const a = -Math.PI / 2 + j * Math.PI / 5, rr = j % 2 ? 3.5 : 8;
      const qx = px + rr * Math.cos(a), qy = py + rr * Math.sin(a);
      j ? ctx.lineTo(qx, qy) : ctx.moveTo(qx, qy);
    }
    ctx.closePath(); ctx.fill();
  } else {
    ctx.fillStyle = '#000'; ctx.fillRect(px - 2.5, py - 2.5, 5, 5);
  }
}
function drawMain() {
  const ctx = mctx;
  ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  ctx.clearRect(0, 0, W(), H());
  if (follow >= 0) { view.cx = X[follow * F + frame]; view.cy = Y[follow * F + frame]; }
  grid(ctx); obstacles(ctx);
  if (layers.trails) {
    ctx.lineWidth = 1.2; ctx.globalAlpha = 0.55;
    for (let r = 0; r < N; r++) {
      ctx.strokeStyle = D.colors[r]; ctx.beginPath();
      for (let k = 0; k <= frame; k++) {
        const i = r * F + k; k ? ctx.lineTo(sx(X[i]), sy(Y[i])) : ctx.moveTo(sx(X[i]), sy(Y[i]));
      }
      ctx.stroke();
    }
    ctx.globalAlpha = 1;
  }
  if (layers.slots && SX) {
    ctx.lineWidth = 1.2;
    for (let r = 0; r < N; r++) {
      const i = r * F + frame;
      ctx.strokeStyle = D.colors[r]; ctx.beginPath();
      ctx.arc(sx(SX[i]), sy(SY[i]), 4.5, 0, 2 * Math.PI); ctx.stroke();
    }
  }
  if (layers.events) {
    for (const m of D.marks) {
      if (m[0] > frame) break;
      mark(ctx, m[1], m[3] / QP, m[4] / QP);
    }
  }
  for (let r = 0; r < N; r++) {
    if (layers.footprints) body(ctx, r, frame);
    else {
      const i = r * F + frame; ctx.fillStyle = D.colors[r]; ctx.beginPath();
      ctx.arc(sx(X[i]), sy(Y[i]), 3, 0, 2 * Math.PI); ctx.fill();
    }
    if (layers.events && ST[r * F + frame] & GUARDED) mark(ctx, 3, X[r * F + frame], Y[r * F + frame]);
  }
  const log = $('log');
  if (layers.events && D.log.length) {
    let hi = 0, lo = D.log.length;
    while (hi < lo) { const m = (hi + lo) >> 1; if (D.log[m][0] <= T[frame] + 1e-9) hi = m + 1; else lo = m; }
    log.textContent = D.log.slice(Math.max(0, hi - 6), hi)
      .map((e) => e[0].toFixed(2).padStart(7) + ' ' + e[1]).join('\n');
  } else log.textContent = '';
  $('clock').textContent = 't = ' + T[frame].toFixed(2) + ' s / ' + T[F - 1].toFixed(1) + ' s';
  const rect = main.getBoundingClientRect();
  const st = $('fl-status');
  st.setAttribute('data-frame', frame);
  st.setAttribute('data-t', T[frame]);
  const ox = rect.left + window.scrollX + W() / 2 - view.cx * view.s;
  const oy = rect.top + window.scrollY + H() / 2 + view.cy * view.s;
  st.setAttribute('data-map', ox.toFixed(2) + ',' + oy.toFixed(2) + ',' + view.s.toFixed(5));
  tooltip();
}
function yPlot(v) { return D.plot.log ? Math.log10(1 + Math.max(v, 0)) : v; }
let PYMAX = 1e-9;
for (const r of D.plot.robots) for (let k = 0; k < F; k++) PYMAX = Math.max(PYMAX, yPlot(PY[r * F + k]));
function plotFrame() {
  const w = plot.clientWidth, h = plot.clientHeight, ml = 48, mr = 10, mt = 16, mb = 18;
  const ymax = PYMAX;
  const t0 = T[0], t1 = T[F - 1] > T[0] ? T[F - 1] : T[0] + 1;
  return {w, h, ml, mr, mt, mb, ymax: ymax * 1.05, t0, t1,
    px: (t) => ml + (t - t0) / (t1 - t0) * (w - ml - mr),
    py: (v) => h - mb - yPlot(v) / (ymax * 1.05) * (h - mt - mb)};
}
function drawPlot() {
  const P = plotFrame();
  if (!plotCache) {
    plotCache = document.createElement('canvas');
    plotCache.width = plot.width; plotCache.height = plot.height;
    const c = plotCache.getContext('2d');
    c.setTransform(dpr, 0, 0, dpr, 0, 0);
    c.fillStyle = '#fff'; c.fillRect(0, 0, P.w, P.h);
    c.strokeStyle = '#999'; c.lineWidth = 1; c.strokeRect(P.ml, P.mt, P.w - P.ml - P.mr, P.h - P.mt - P.mb);
    c.fillStyle = '#444'; c.font = '11px sans-serif';
    c.fillText(D.plot.label + (D.plot.log ? ' (log scale)' : ''), P.ml + 4, 12);
    const ticks = D.plot.log ? [0, 1, 10, 100, 1000, 10000] : [0, 0.25, 0.5, 0.75, 1].map((f) => f * P.ymax);
    for (const v of ticks) {
      if (yPlot(v) > P.ymax) continue;
      c.fillText(+v.toPrecision(3) + '', 4, P.py(v) + 4);
      c.strokeStyle = '#eee'; c.beginPath();
      c.moveTo(P.ml, P.py(v)); c.lineTo(P.w - P.mr, P.py(v)); c.stroke();
    }
    c.fillText(P.t0.toFixed(0) + ' s', P.ml, P.h - 4);
    c.fillText(P.t1.toFixed(0) + ' s', P.w - P.mr - 40, P.h - 4);
    c.lineWidth = 1;
    for (const r of D.plot.robots) {
      c.strokeStyle = D.colors[r]; c.beginPath();
      for (let k = 0; k < F; k++) {
        const x = P.px(T[k]), y = P.py(PY[r * F + k]); k ? c.lineTo(x, y) : c.moveTo(x, y);
      }
      c.stroke();
    }
  }
  pctx.setTransform(1, 0, 0, 1, 0, 0);
  pctx.drawImage(plotCache, 0, 0);
  pctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  const x = P.px(T[frame]);
  pctx.strokeStyle = '#000'; pctx.lineWidth = 1; pctx.beginPath();
  pctx.moveTo(x, P.mt); pctx.lineTo(x, P.h - P.mb);
  pctx.stroke();
  for (const r of D.plot.robots) {
    pctx.fillStyle = D.colors[r]; pctx.beginPath(); pctx.arc(x, P.py(PY[r * F + frame]), 2.5, 0, 2 * Math.PI);
    pctx.fill();
  }
}
function draw() { drawMain(); drawPlot(); }
function setFrame(k) {
  frame = Math.max(0, Math.min(F - 1, k | 0));
  $('scrub').value = frame;
  simT = T[frame];
  draw();
}
function frameAt(t) {
  let lo = 0, hi = F - 1;
  while (lo < hi) { const m = (lo + hi + 1) >> 1; if (T[m] <= t + 1e-9) lo = m; else hi = m - 1; }
  if (lo + 1 < F && Math.abs(T[lo + 1] - t) < Math.abs(T[lo] - t)) lo += 1;
  return lo;
}
function stateText(s) {
  const words = [];
  if (s & FROZEN) words.push('frozen');
  if (s & RELEASING) words.push('releasing');
  if (s & GUARDED) words.push('guarded');
  if (s & SATURATED) words.push('saturated');
  return words.length ? words.join(', ') : 'moving';
}
function tooltip() {
  const tip = $('tip');
  if (!mouse || drag) { tip.style.display = 'none'; return; }
  let best = -1, bd = 1e9;
  for (let r = 0; r < N; r++) {
    const i = r * F + frame, d = Math.hypot(sx(X[i]) - mouse.x, sy(Y[i]) - mouse.y);
    const reach = Math.max(10, 0.5 * Math.max(D.foot[r][0], D.foot[r][1]) * view.s);
    if (d < reach && d < bd) { bd = d; best = r; }
  }
  if (best < 0) { tip.style.display = 'none'; return; }
  const i = best * F + frame, deg = ((TH[i] * 180 / Math.PI) % 360 + 540) % 360 - 180;
  tip.textContent = D.labels[best] + ' (id ' + best + ')\n' +
    'x ' + X[i].toFixed(2) + ' m  y ' + Y[i].toFixed(2) + ' m  θ ' + deg.toFixed(1) + '°\n' +
    'v ' + CV[i].toFixed(2) + ' m/s  ω ' + CW[i].toFixed(3) + ' rad/s\n' +
    (SX ? 'slot ' + SX[i].toFixed(2) + ', ' + SY[i].toFixed(2) + ' m\n' : '') + 'state: ' + stateText(ST[i]);
  tip.style.display = 'block';
  tip.style.left = (mouse.cx + 14) + 'px'; tip.style.top = (mouse.cy + 14) + 'px';
}
function tick(now) {
  if (!playing) return;
  if (lastWall !== null) simT += (now - lastWall) / 1000 * speed;
  lastWall = now;
  if (simT >= T[F - 1]) { simT = T[F - 1]; setPlaying(false); }
  frame = frameAt(simT);
  $('scrub').value = frame;
  draw();
  if (playing) requestAnimationFrame(tick);
}
function setPlaying(on) {
  if (on && frame >= F - 1) { frame = 0; simT = T[0]; }
  playing = on; lastWall = null; $('play').textContent = on ? 'pause' : 'play';
  if (on) requestAnimationFrame(tick);
}
function readHash() {
  const h = new URLSearchParams(location.hash.replace(/^#/, ''));
  if (h.has('hide')) for (const name of h.get('hide').split(',')) {
    if (name in layers) { layers[name] = false; $('L-' + name).checked = false; }
  }
  if (h.has('follow')) {
    follow = Math.max(-1, Math.min(N - 1, parseInt(h.get('follow'), 10) || 0)); $('follow').value = follow;
  }
  if (h.has('t')) setFrame(frameAt(parseFloat(h.get('t')) || 0));
  if (h.get('play') === '1') setPlaying(true);
}
function speedText(v) {
  // at most 3 significant digits: 14.666666666666666 shows as 14.7×
  return +v.toPrecision(3) + '×';
}
function init() {
  $('name').textContent = D.name;
  const size = /(?:^#|&)canvas=(\d+)x(\d+)/.exec(location.hash);
  if (size) { main.style.width = size[1] + 'px'; main.style.height = size[2] + 'px'; }
  $('scrub').max = F - 1;
  const sel = $('speed');
  const speeds = [0.5, 1, 2, 5, 10, 20, 50, 100, speed].filter((v, i, a) => a.indexOf(v) === i);
  for (const v of speeds.sort((a, b) => a - b)) {
    const o = document.createElement('option'); o.value = v; o.textContent = speedText(v); sel.appendChild(o);
  }
  sel.value = speed;
  sel.onchange = () => { speed = parseFloat(sel.value); };
  const fsel = $('follow');
  for (let r = 0; r < N; r++) {
    const o = document.createElement('option'); o.value = r; o.textContent = D.labels[r]; fsel.appendChild(o);
  }
  fsel.value = follow;
  fsel.onchange = () => { follow = parseInt(fsel.value, 10); if (follow < 0) fit(); draw(); };
  $('play').onclick = () => setPlaying(!playing);
  $('scrub').oninput = (e) => { setPlaying(false); setFrame(parseInt(e.target.value, 10)); };
  $('fit').onclick = () => { fit(); draw(); };
  for (const name of Object.keys(layers)) {
    $('L-' + name).onchange = (e) => { layers[name] = e.target.checked; draw(); };
  }
  main.addEventListener('wheel', (e) => {
    e.preventDefault();
    const r = main.getBoundingClientRect(), mx = e.clientX - r.left, my = e.clientY - r.top;
    const wx = view.cx + (mx - W() / 2) / view.s, wy = view.cy - (my - H() / 2) / view.s;
    view.s *= Math.exp(-e.deltaY * 0.0015);
    view.cx = wx - (mx - W() / 2) / view.s; view.cy = wy + (my - H() / 2) / view.s;
    draw();
  }, {passive: false});
  main.addEventListener('pointerdown', (e) => {
    drag = {x: e.clientX, y: e.clientY, cx: view.cx, cy: view.cy}; main.setPointerCapture(e.pointerId);
  });
  main.addEventListener('pointermove', (e) => {
    const r = main.getBoundingClientRect();
    mouse = {x: e.clientX - r.left, y: e.clientY - r.top, cx: e.clientX, cy: e.clientY};
    if (drag) {
      if (follow >= 0) { follow = -1; $('follow').value = -1; }
      view.cx = drag.cx - (e.clientX - drag.x) / view.s; view.cy = drag.cy + (e.clientY - drag.y) / view.s;
      drawMain();
    } else tooltip();
  });
  main.addEventListener('pointerup', () => { drag = null; });
  main.addEventListener('pointerleave', () => { mouse = null; tooltip(); });
  main.addEventListener('dblclick', () => { fit(); draw(); });
  const seek = (e) => {
    const P = plotFrame(), r = plot.getBoundingClientRect();
    const t = P.t0 + (e.clientX - r.left - P.ml) / (P.w - P.ml - P.mr) * (P.t1 - P.t0);
    setPlaying(false); setFrame(frameAt(t));
  };
  plot.addEventListener('pointerdown', (e) => { seek(e); plot.setPointerCapture(e.pointerId); });
  plot.addEventListener('pointermove', (e) => { if (e.buttons) seek(e); });
  window.addEventListener('keydown', (e) => {
    if (e.target.tagName === 'SELECT' || e.target.tagName === 'INPUT' && e.target.type !== 'range') return;
    if (e.key === ' ') { e.preventDefault(); setPlaying(!playing); }
    else if (e.key === 'ArrowRight') setFrame(frame + 1);
    else if (e.key === 'ArrowLeft') setFrame(frame - 1);
  });
  window.addEventListener('resize', () => { resize(); if (follow < 0) fit(); draw(); });
  window.addEventListener('hashchange', readHash);
  resize(); fit(); setFrame(0); readHash();
  if (!window.flErrors.length) document.body.setAttribute('data-fl', 'ready');
  $('fl-status').textContent = 'ready: ' + N + ' robots, ' + F + ' frames';
}
init();
})();
"""
