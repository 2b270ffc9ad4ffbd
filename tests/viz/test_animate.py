"""Animations of a run (formationlab.viz.animate) and `formationlab animate` / `run --animate`."""

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest
from matplotlib.colors import to_rgb

from formationlab.cli import main
from formationlab.results.io import load_result
from formationlab.results.trajectory import Trajectory
from formationlab.viz.animate import (
    FROZEN,
    RELEASING,
    event_marks,
    frame_states,
    parse_window,
    plan_frames,
    render_frames,
    robot_colors,
    run_colors,
    write_animation,
)

iio = pytest.importorskip("imageio.v3", reason="the [viz] extra (imageio) reads the animations back")


def _cli(capsys: pytest.CaptureFixture[str], *argv: object) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    cap = capsys.readouterr()
    return code, cap.out, cap.err


# --- which frames -----------------------------------------------------------------------------------


def test_default_speed_plays_a_60s_run_in_12s_and_caps_longer_ones_at_15s():
    t = np.arange(0.0, 60.0 + 1e-9, 0.25)
    plan = plan_frames(t)
    assert plan.speed == 5.0
    assert plan.fps == 20.0
    assert (plan.n_frames - 1) / plan.fps == pytest.approx(12.0, abs=0.1)
    long = plan_frames(np.arange(0.0, 300.0 + 1e-9, 0.25))
    assert long.speed == 20.0  # 300 s in 15 s
    assert (long.n_frames - 1) / long.fps == pytest.approx(15.0, abs=0.1)
    slow = plan_frames(t, speed=1.0)  # 60 s of playback would need 1200 frames: the cap lowers the fps
    assert slow.n_frames <= 400
    assert (slow.n_frames - 1) / slow.fps == pytest.approx(60.0, rel=0.01)


def test_window_selects_its_samples_and_bad_settings_name_the_flag():
    t = np.arange(0.0, 30.0 + 1e-9, 0.25)
    plan = plan_frames(t, window=parse_window("10:20"), speed=1.0)
    assert t[plan.indices[0]] == 10.0
    assert t[plan.indices[-1]] == 20.0
    assert np.all(np.diff(plan.indices) > 0)
    assert parse_window(":5") == (None, 5.0)
    for text in ("5", "a:3", "9:2", "nan:3"):
        with pytest.raises(ValueError, match=r"^window = "):
            parse_window(text)
    with pytest.raises(ValueError, match=r"^window = 20:40"):
        plan_frames(t, window=(20.0, 40.0))
    with pytest.raises(ValueError, match=r"^fps = "):
        plan_frames(t, fps=0.0)
    with pytest.raises(ValueError, match=r"^speed = "):
        plan_frames(t, speed=-1.0)


# --- what is drawn ----------------------------------------------------------------------------------


def test_colours_do_not_repeat_at_50_robots():
    assert robot_colors(10) == [to_rgb(f"C{i}") for i in range(10)]
    fifty = robot_colors(50)
    assert len(set(fifty)) == 50
    assert fifty[0] != fifty[1]


def _toy_swarm(frozen_step: int) -> Trajectory:
    T, n = 21, 2
    poses = np.zeros((T, n, 3))
    poses[:, 0, 0] = np.arange(T)
    poses[:, 1, 1] = 5.0
    frozen = np.zeros((T - 1, n), dtype=bool)
    frozen[frozen_step, 1] = True
    return Trajectory(
        scenario="toy",
        seed=0,
        dt=1.0,
        t=np.arange(T, dtype=float),
        poses=poses,
        commands=np.zeros((T - 1, n, 2)),
        footprints=np.full((n, 2), [3.0, 2.0]),
        channels={"frozen": frozen, "released": np.zeros((T - 1, n), dtype=bool), "slots": poses[:, :, :2]},
        meta={"controller": "swarm", "site": 50.0},
    )


def test_a_freeze_between_two_frames_still_shows():
    r = _toy_swarm(frozen_step=7)
    idx = np.array([0, 5, 10, 15, 20])
    st = frame_states(r, idx)
    assert st[2, 1] & FROZEN  # step 7 lies in the frame that covers steps 6..10
    assert not (st[[0, 1, 3, 4], 1] & FROZEN).any()
    assert not (st[:, 0] & (FROZEN | RELEASING)).any()
    # sampling only the frames' own steps would miss it
    assert not np.asarray(r["frozen"])[idx[:-1], 1].any()


def test_deadlock_and_release_marks_sit_where_they_happened(deadlock_run: Path):
    r = load_result(deadlock_run)
    marks = event_marks(r)
    kinds = {m[1] for m in marks}
    assert {"deadlock", "release"} <= kinds
    dead = next(m for m in marks if m[1] == "deadlock")
    assert r.t[dead[0]] == pytest.approx(8.0)
    assert (dead[3], dead[4]) == pytest.approx(tuple(r.poses[dead[0], dead[2], :2]))


def _colour_pixels(frame: np.ndarray, rgb: tuple[float, float, float], tol: int = 12) -> np.ndarray:
    target = np.round(np.array(rgb) * 255).astype(int)
    return np.argwhere(np.abs(frame.astype(int) - target).max(axis=2) <= tol)


def test_vehicles_are_drawn_in_their_colours_where_they_are(swarm_run: Path):
    r = load_result(swarm_run)
    plan = plan_frames(r.t, max_frames=3)
    frames = list(render_frames(r, plan, layers=("footprints",)))  # no slots, trails or marks
    assert len(frames) == 3
    assert frames[0].shape == (512, 640, 3)
    colours = robot_colors(r.n_robots)
    centroids = []
    for f in (0, 2):
        per_robot = []
        for c in colours:
            px = _colour_pixels(frames[f], c)
            assert len(px) >= 8, "every vehicle's body is drawn in its colour"
            per_robot.append(px.mean(axis=0))
        centroids.append(np.array(per_robot))
    # the robots move right (+x, the image's columns) between the first and the last frame
    moved = centroids[1][:, 1] - centroids[0][:, 1]
    dx = r.poses[plan.indices[-1], :, 0] - r.poses[plan.indices[0], :, 0]
    assert np.all(np.sign(moved[np.abs(dx) > 3]) == np.sign(dx[np.abs(dx) > 3]))
    with_slots = next(iter(render_frames(r, plan, layers=("footprints", "slots"))))
    assert len(_colour_pixels(with_slots, colours[0])) > len(_colour_pixels(frames[0], colours[0]))


# --- files written and read back --------------------------------------------------------------------


def test_gif_is_written_and_decodes_to_its_frames(swarm_run: Path, tmp_path: Path):
    r = load_result(swarm_run)
    info = write_animation(r, tmp_path / "a.gif", fps=10, speed=7.5)
    assert info.plan.n_frames == 41  # 30 s at 7.5x = 4 s at 10 fps, + 1
    frames = iio.imread(info.path, index=None)
    assert frames.shape[:3] == (41, 512, 640)
    assert not np.array_equal(frames[0], frames[-1])
    assert iio.immeta(info.path, index=0)["duration"] == 100  # ms per frame
    assert info.path.stat().st_size < 1_500_000


def test_mp4_is_written_and_decodes_to_its_frames(swarm_run: Path, tmp_path: Path):
    pytest.importorskip("imageio_ffmpeg", reason="the [viz] extra ships the ffmpeg binary")
    import imageio.v2 as v2

    r = load_result(swarm_run)
    info = write_animation(r, tmp_path / "a.mp4", max_frames=12, follow=2)
    reader = v2.get_reader(str(info.path), format="FFMPEG")
    try:
        assert reader.count_frames() == info.plan.n_frames == 12
        assert tuple(reader.get_meta_data()["size"]) == (640, 512)
        assert reader.get_meta_data()["fps"] == pytest.approx(info.plan.fps, rel=0.01)
    finally:
        reader.close()


def _text_rows(frame: np.ndarray, top: int, bottom: int) -> list[tuple[int, int]]:
    """Runs of image rows in ``top:bottom`` that hold dark (text) pixels, as (first, height)."""
    dark = (frame[top:bottom].max(axis=2) < 110).any(axis=1)
    runs, start = [], None
    for i, d in enumerate([*dark.tolist(), False]):
        if d and start is None:
            start = i
        elif not d and start is not None:
            runs.append((top + start, i - start))
            start = None
    return runs


def test_the_title_is_readable_and_shows_the_name_verbatim(swarm_run: Path):
    r = dataclasses.replace(load_result(swarm_run), scenario="fig5.8c seed$_$")  # as mathtext: an error
    frame = next(iter(render_frames(r, plan_frames(r.t, max_frames=2))))
    runs = _text_rows(frame, 0, 60)  # the header above the axes: the name, then the key to the marks
    assert len(runs) >= 2, runs
    (_, name_h), (_, key_h) = runs[0], runs[1]
    assert name_h >= 12, f"the name is {name_h} px high"  # 6-8 px before: unreadable in a GIF
    assert key_h >= 8, f"the key is {key_h} px high"


def test_point_robots_are_drawn_too(lf_run: Path, tmp_path: Path):
    r = load_result(lf_run)
    assert not r.footprints.any()  # point robots
    frame = next(iter(render_frames(r, plan_frames(r.t, max_frames=2))))
    for c in run_colors(r):  # the leader black, as in the plots and the viewer
        assert len(_colour_pixels(frame, c)) >= 10


# --- the command line -------------------------------------------------------------------------------


def test_animate_command_writes_the_file(capsys, swarm_run: Path, tmp_path: Path):
    out = tmp_path / "w.gif"
    code, text, err = _cli(capsys, "animate", swarm_run, "--window", "5:15", "--fps", "4", "--out", out)
    assert code == 0, err
    assert f"wrote {out}" in text.replace("\n", "")
    assert iio.imread(out, index=None).shape[0] == 9  # 10 s at 5x (the default) = 2 s at 4 fps, + 1


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--window", "20:10"], "--window"),
        (["--window", "0:99"], "--window = 0:99"),
        (["--follow", "7"], "--follow = 7: this run has robots 0..6"),
        (["--out", "x.png"], "--out = x.png: expected a .gif"),
        (["--format", "webm"], "invalid choice"),
        (["--fps", "0"], "--fps"),
    ],
)
def test_animate_bad_input_is_one_line_and_exit_2(capsys, swarm_run: Path, args, needle):
    code, _, err = _cli(capsys, "animate", swarm_run, *args)
    assert code == 2
    assert needle in err
    assert err.startswith("formationlab: error:")
    assert err.count("\n") == 1


def test_animate_of_a_missing_run_is_exit_2(capsys, tmp_path: Path):
    code, _, err = _cli(capsys, "animate", tmp_path / "none")
    assert code == 2
    assert "result.npz: no such file" in err
    assert err.count("\n") == 1


def test_missing_extra_names_it(capsys, swarm_run: Path, monkeypatch):
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # import fails as if not installed
    code, _, err = _cli(capsys, "animate", swarm_run, "--format", "mp4")
    assert code == 2
    assert "formationlab[viz]" in err
    assert "imageio-ffmpeg" in err
    assert err.count("\n") == 1


def test_run_animate_writes_one_next_to_the_plots(capsys, tmp_path: Path):
    out = tmp_path / "r"
    code, _, err = _cli(capsys, "run", "sl-line-2", "--t-final", "2", "--out", out, "--animate")
    assert code == 0, err
    assert (out / "animation.gif").is_file()
    assert (out / "trajectories.png").is_file()
    assert iio.imread(out / "animation.gif", index=None).shape[1:3] == (512, 640)
