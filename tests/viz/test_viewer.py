"""The single-file HTML viewer (formationlab.viz.viewer): its data, its size, and the page in Chromium."""

import dataclasses
import html
import json
import os
import re
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from matplotlib.colors import to_rgb
from matplotlib.image import imread

from formationlab.results.io import load_result
from formationlab.results.trajectory import Trajectory
from formationlab.viz.animate import frame_states, write_animation
from formationlab.viz.viewer import viewer_html, viewer_payload


def _undelta(a: list[int], n: int, f: int, scale: float) -> np.ndarray:
    """The viewer's decoding, in numpy: (F, N)."""
    return np.cumsum(np.asarray(a, dtype=float).reshape(n, f), axis=1).T / scale


def _swarm(n: int, T: int, dt: float = 0.25) -> Trajectory:
    rng = np.random.default_rng(5)
    steps = rng.normal(0.0, 0.3, (T, n, 3))
    poses = np.cumsum(steps, axis=0) + np.column_stack([np.arange(n) * 6.0, np.zeros(n), np.zeros(n)])
    frozen = rng.random((T - 1, n)) < 0.02
    return Trajectory(
        scenario="random-walk",
        seed=5,
        dt=dt,
        t=np.arange(T) * dt,
        poses=poses,
        commands=rng.normal(0.0, 1.0, (T - 1, n, 2)),
        footprints=np.full((n, 2), [3.0, 2.0]),
        channels={
            "slots": poses[:, :, :2] + 1.0,
            "frozen": frozen,
            "released": np.zeros((T - 1, n), dtype=bool),
            "assignment": np.arange(n),
            "slot_speeds": np.ones(n),
        },
        events=[{"t": 1.0, "type": "deadlock", "robots": [0, 1]}],
        meta={"controller": "swarm", "site": 500.0, "radius": 3.0},
    )


def test_payload_decodes_to_the_run(swarm_run: Path, tmp_path: Path):
    r = load_result(swarm_run)
    info = write_animation(r, tmp_path / "v.html")
    assert info.plan.n_frames == r.t.size  # 121 samples: all kept
    text = info.path.read_text(encoding="utf-8")
    data = json.loads(
        re.search(r'<script id="fl-data" type="application/json">(.*?)</script>', text, re.S)[1]
    )
    n, f = data["n"], data["f"]
    assert (n, f) == (7, 121)
    assert np.cumsum(data["t"]) / 1000 == pytest.approx(r.t)
    x, y = _undelta(data["x"], n, f, 100), _undelta(data["y"], n, f, 100)
    assert np.abs(x - r.poses[:, :, 0]).max() <= 0.005 + 1e-9
    assert np.abs(y - r.poses[:, :, 1]).max() <= 0.005 + 1e-9
    th = _undelta(data["th"], n, f, 1000)
    assert np.abs(np.angle(np.exp(1j * (th - r.poses[:, :, 2])))).max() <= 0.0005 + 1e-9
    sx = _undelta(data["sx"], n, f, 100)
    assert np.abs(sx - r.world_slots()[:, :, 0]).max() <= 0.005 + 1e-9
    cv = _undelta(data["cv"], n, f, 100)
    assert np.abs(cv[:-1] - r.commands[:, :, 0]).max() <= 0.005 + 1e-9
    dist = _undelta(data["plot"]["y"], n, f, 1000)
    assert np.abs(dist - r.slot_distance).max() <= 0.0005 + 1e-9
    assert data["st"] == frame_states(r, np.arange(f)).T.reshape(-1).tolist()
    assert data["marks"], "the freezes at the start are marked"


def test_leader_follower_plot_is_the_followers_position_error(lf_run: Path):
    r = load_result(lf_run)
    from formationlab.viz.animate import FramePlan

    plan = FramePlan(indices=np.arange(0, r.t.size, 10), fps=20.0, speed=1.0)
    data = viewer_payload(r, plan)
    assert data["plot"]["robots"] == list(range(1, r.n_robots))  # the leader has no error
    err = _undelta(data["plot"]["y"], data["n"], data["f"], 1000)
    assert np.abs(err[:, 1:] - r.position_error[plan.indices, 1:]).max() <= 0.0005 + 1e-9


def test_fifty_robots_by_a_thousand_frames_stay_small_and_fast(tmp_path: Path):
    r = _swarm(50, 2001)  # decimated to 1000 frames
    t0 = time.perf_counter()
    info = write_animation(r, tmp_path / "big.html")
    elapsed = time.perf_counter() - t0
    assert info.plan.n_frames == 1000
    size = info.path.stat().st_size
    assert size < 2_500_000, size  # about 1.3 MB for a 50-vehicle run of fig5.8c
    assert elapsed < 5.0


def test_page_is_self_contained_and_data_cannot_close_the_script():
    r = _swarm(2, 5)
    r = dataclasses.replace(r, scenario="x</script><script>alert(1)//")
    from formationlab.viz.animate import FramePlan

    page = viewer_html(viewer_payload(r, FramePlan(np.arange(5), 20.0, 1.0)))
    assert "http://" not in page
    assert "https://" not in page
    assert "<script src" not in page
    assert "<link" not in page
    assert page.count("</script>") == 3  # the error trap, the data and the script
    assert "&lt;/script&gt;" in page  # the title is escaped


# --- in a real browser ------------------------------------------------------------------------------


def _chromium() -> str:
    for name in ("chromium", "chromium-browser", "google-chrome", "chrome"):
        path = shutil.which(name)
        if path:
            return path
    pytest.skip(
        "no chromium on PATH (Debian: apt-get install chromium); the HTML viewer is not browser-tested"
    )


def _browse(page: Path, fragment: str, profile: Path, screenshot: Path | None = None) -> str:
    args = [
        _chromium(),
        "--headless",
        "--disable-gpu",
        "--hide-scrollbars",
        "--no-first-run",
        "--mute-audio",
        "--force-device-scale-factor=1",
        f"--user-data-dir={profile}",
        "--window-size=1100,800",
        "--virtual-time-budget=4000",
    ]
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        args.append("--no-sandbox")  # chromium refuses to run as root with its sandbox
    args += [f"--screenshot={screenshot}"] if screenshot is not None else ["--dump-dom"]
    proc = subprocess.run([*args, f"{page.as_uri()}#{fragment}"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc.stdout


def _status(dom: str) -> dict[str, str]:
    body = re.search(r"<body([^>]*)>", dom)
    status = re.search(r'<div id="fl-status"([^>]*)>([^<]*)</div>', dom)
    errors = re.search(r'<pre id="fl-errors"[^>]*>([^<]*)</pre>', dom)
    assert body, dom[:500]
    assert status, dom[:500]
    assert errors, dom[:500]
    attrs = dict(re.findall(r'([\w-]+)="([^"]*)"', body[1] + status[1]))
    attrs["text"], attrs["errors"] = status[2], errors[1]
    return attrs


def _near(img: np.ndarray, px: float, py: float, rgb: tuple[float, float, float], radius: int = 3) -> bool:
    h, w = img.shape[:2]
    xs = slice(max(0, round(px) - radius), min(w, round(px) + radius + 1))
    ys = slice(max(0, round(py) - radius), min(h, round(py) + radius + 1))
    target = np.round(np.array(rgb) * 255)
    patch = img[ys, xs, :3].astype(float)
    return bool((np.abs(patch - target).max(axis=2) <= 10).any())


def test_viewer_in_headless_chromium(swarm_run: Path, tmp_path: Path):
    _chromium()
    r = load_result(swarm_run)
    page = write_animation(r, tmp_path / "v.html").path
    profile = tmp_path / "profile"
    shots = {}
    for t in (0.0, 25.0):
        # a fixed canvas: a screenshot's window is taller than --dump-dom's, which would change the fit
        frag = f"t={t:g}&hide=trails,slots,events&canvas=1000x520"
        dom = _browse(page, frag, profile)
        st = _status(dom)
        assert st["data-fl"] == "ready", st
        assert st["errors"] == ""
        assert float(st["data-t"]) == t
        ox, oy, s = (float(v) for v in st["data-map"].split(","))
        shot = tmp_path / f"t{t:g}.png"
        _browse(page, frag, profile, screenshot=shot)
        img = np.round(imread(shot) * 255).astype(np.uint8)
        shots[t] = img
        k = int(np.searchsorted(r.t, t))
        for i in range(r.n_robots):
            x, y = r.poses[k, i, :2]
            assert _near(img, ox + s * x, oy - s * y, to_rgb(f"C{i}")), f"vehicle {i} at t = {t:g} s"
        # the vehicles are not also somewhere else: a spot 15 m away does not have vehicle 0's colour
        x, y = r.poses[k, 0, :2]
        assert not _near(img, ox + s * (x + 15), oy - s * (y + 15), to_rgb("C0"), radius=2)
    changed = (np.abs(shots[0.0].astype(int) - shots[25.0].astype(int)).max(axis=2) > 30).mean()
    assert changed > 0.003, "the two scrubber positions give different pictures"


def test_a_script_error_is_caught_and_shown(swarm_run: Path, tmp_path: Path):
    _chromium()
    r = load_result(swarm_run)
    page = write_animation(r, tmp_path / "v.html").path
    text = page.read_text(encoding="utf-8").replace("function fit() {", "function fit() { null.boom();", 1)
    broken = tmp_path / "broken.html"
    broken.write_text(text, encoding="utf-8")
    st = _status(_browse(broken, "t=1", tmp_path / "profile"))
    assert st["data-fl"] == "error"
    assert "null" in st["errors"] or "boom" in st["errors"]


# --- hostile names and the speed box -----------------------------------------------------------------

HOSTILE = "<!--<script>x</script><b>&amp; $x$ \\ \u2028 '\""


def _data(page: str) -> dict:
    blocks = re.findall(r'<script id="fl-data" type="application/json">(.*?)</script>', page, re.S)
    assert len(blocks) == 1
    return json.loads(blocks[0])


@pytest.mark.parametrize("name", ["<!--<script>", HOSTILE, "a</SCRIPT ><!-- -->", "%DATA% %SCRIPT%"])
def test_a_hostile_name_is_escaped_in_the_title_and_in_the_data(name: str):
    from formationlab.viz.animate import FramePlan

    r = dataclasses.replace(_swarm(2, 5), scenario=name)
    page = viewer_html(viewer_payload(r, FramePlan(np.arange(5), 20.0, 1.0)))
    assert _data(page)["name"] == name  # JSON.parse (json.loads) gives the name back verbatim
    assert page.lower().count("<script") == 3  # the error trap, the data and the script: no more
    assert page.lower().count("</script") == 3
    head, body = page.split('<script id="fl-data"', 1)
    assert "<!--" not in body  # nothing in the data can open an HTML comment (or a double-escaped script)
    title = re.search(r"<title>(.*?)</title>", head, re.S)[1]
    assert html.unescape(title) == f"formationlab: {name}"
    assert "<" not in title
    assert "%TITLE%" not in page


def test_a_hostile_name_leaves_the_viewer_working_in_chromium(swarm_run: Path, tmp_path: Path):
    _chromium()
    r = dataclasses.replace(load_result(swarm_run), scenario="<!--<script>")
    page = write_animation(r, tmp_path / "v.html", speed=44.0 / 3.0).path  # 14.666666666666666x
    dom = _browse(page, "t=5&canvas=800x400", tmp_path / "profile")
    st = _status(dom)
    assert st["data-fl"] == "ready", st  # the script ran: before, the name swallowed the page
    assert st["errors"] == ""
    assert st["text"] == "ready: 7 robots, 121 frames"  # the data loaded
    assert re.search(r'<strong id="name">&lt;!--&lt;script&gt;</strong>', dom), "shown verbatim"
    options = re.findall(r"<option[^>]*>([^<]*)</option>", dom)
    assert "14.7×" in options
    assert not any("14.666" in o for o in options)
