"""The live loop against in-process emulated robots (``--link local``): replay, timing, stale poses, stops."""

import dataclasses
import json
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from robot_helpers import Lateness, cli

import formationlab as fl
from formationlab.cli import main
from formationlab.results.io import load_result, read_summary
from formationlab.robots.drive import command_bounds, drive
from formationlab.robots.link import PoseSample, RobotLimits, compose, relative
from formationlab.robots.local import LocalLink
from formationlab.robots.session import drive_to_folder, read_poses

#: real time against emulated robots: on one test worker at a time, and run again under load in CI
pytestmark = [pytest.mark.realtime, pytest.mark.xdist_group("realtime")]


AMIGO = RobotLimits(0.75, 5.2, 0.5, 2.0)


def _start(name="fig5.10c", seed=1):
    return fl.Simulation(fl.load_scenario(name), seed).start


def replay(scenario, result, seed):
    """The commands the scenario's controller computes for the recorded poses, cycle by cycle."""
    ctrl = fl.controller_for(scenario, seed)
    ctrl.reset(result.poses[0])
    skipped = result["cycle_skipped"]
    out = np.full_like(result.commands, np.nan)
    for k in range(result.commands.shape[0]):
        if skipped[k]:
            continue
        out[k], _ = ctrl.step(float(result.t[k]), result.poses[k])
    return out, skipped


def test_frame_helpers_invert_each_other():
    a = (1.0, -2.0, 2.5)
    b = (0.3, 4.0, -3.0)
    back = compose(a, relative(a, b))
    assert np.allclose(back[:2], b[:2])
    assert np.isclose(np.cos(back[2] - b[2]), 1.0)
    # and the order matters: composing the other way round is a different pose
    assert not np.allclose(compose(b, relative(a, b))[:2], b[:2])


def test_drive_records_what_the_controller_computes_for_the_recorded_poses():
    sc = fl.load_scenario("fig5.10c")
    link = LocalLink(_start(), AMIGO)
    with Lateness() as late:
        run = drive(sc, link, seed=1, duration=4.0)
    res = run.result
    assert run.status == "done"
    assert res.poses.shape == (41, 3, 3)
    assert res.commands.shape == (40, 3, 2)
    want, skipped = replay(sc, res, 1)
    assert np.array_equal(res.commands[~skipped], want[~skipped])
    # the poses are the emulated robots' true poses (odometry placed by the start poses)
    truth = np.array([(r.x, r.y, r.theta) for r in link.robots])
    assert np.abs(res.poses[-1, :, :2] - truth[:, :2]).max() < 0.05
    # the robots moved: the leader drives its path at 0.25 m/s
    assert 0.8 < res.poses[-1, 0, 0] - res.poses[0, 0, 0] < 1.05
    live = res.meta["live"]
    assert live["cycles"] == 41
    assert abs(live["period_ms"]["p50"] - 100.0) < 5.0 + 1000 * late.worst()
    assert {"cycle_lateness", "cycle_period", "pose_age", "cycle_skipped"} <= set(res.channels)


def test_replay_notices_a_different_seed_or_pose():
    """The replay check can fail: a changed pose changes the commands."""
    sc = fl.load_scenario("fig5.10c")
    res = drive(sc, LocalLink(_start(), AMIGO), seed=1, duration=1.0).result
    tampered = dataclasses.replace(res, poses=res.poses + np.array([0.0, 0.05, 0.0]))
    want, skipped = replay(sc, tampered, 1)
    assert not np.array_equal(res.commands[~skipped], want[~skipped])


def test_commands_are_clipped_to_the_robots_own_limits():
    sc = fl.load_scenario("fig5.10a")
    slow = RobotLimits(0.1, 0.2, 1.0, 3.0)
    bounds = command_bounds(sc, [slow] * 3)
    assert np.allclose(bounds, [[-0.1, 0.1, 0.2]] * 3)
    run = drive(sc, LocalLink(_start("fig5.10a"), slow), seed=1, duration=2.0)
    assert np.abs(run.result.commands[..., 0]).max() <= 0.1 + 1e-12
    assert np.abs(run.result.commands[..., 1]).max() <= 0.2 + 1e-12
    assert run.live["clipped_commands"] > 0  # the leader's 0.25 m/s path is above 0.1 m/s


class FreezingLink(LocalLink):
    """Robot ``who`` stops reporting (its last report ages) from ``after`` seconds on."""

    def __init__(self, starts, who, after):
        super().__init__(starts, AMIGO)
        self.who, self.after, self.frozen_at, self._last = who, after, None, None

    def open(self, timeout):
        super().open(timeout)
        self.t0 = time.monotonic()

    def latest(self):
        out = super().latest()
        if time.monotonic() - self.t0 > self.after:
            if self.frozen_at is None:
                self.frozen_at = time.monotonic()
            out[self.who] = self._last
        else:
            self._last = out[self.who]
        return out


def test_a_stale_pose_stops_every_robot_within_stale_plus_a_period():
    sc = fl.load_scenario("fig5.10c")
    link = FreezingLink(_start(), who=2, after=1.0)
    t0 = time.monotonic()
    run = drive(sc, link, seed=1, duration=20.0, stale=0.3)
    ended = time.monotonic()
    assert run.status == "stale"
    assert "robot 2" in run.reason
    assert "--stale 0.3" in run.reason
    assert ended - link.frozen_at <= 0.3 + sc.dt + 0.15  # stop commands take 3 x 20 ms
    assert ended - t0 < 3.0
    assert all(r.v_cmd == 0.0 and r.omega_cmd == 0.0 for r in link.robots)
    # and the record ends at the last complete cycle
    assert run.result.t[-1] < 1.6


def test_a_robot_that_never_reports_is_an_error_naming_it():
    class Silent(LocalLink):
        def latest(self):
            out = super().latest()
            out[1] = None
            return out

    with pytest.raises(ValueError, match=r"no pose from local1 within 0\.3 s"):
        drive(fl.load_scenario("fig5.10c"), Silent(_start(), AMIGO), seed=1, connect_timeout=0.3)


class SlowLink(LocalLink):
    """Every 10th send takes 2.5 periods: the loop must skip, not queue, the cycles it missed."""

    n = 0

    def send(self, commands):
        super().send(commands)
        SlowLink.n += 1
        if SlowLink.n % 10 == 5:
            time.sleep(0.25)


def test_late_cycles_are_counted_and_skipped_never_queued():
    sc = fl.load_scenario("fig5.10c")
    run = drive(sc, SlowLink(_start(), AMIGO), seed=1, duration=4.0)
    res, live = run.result, run.live
    assert live["skipped_cycles"] >= 4
    assert res["cycle_skipped"].sum() == live["skipped_cycles"]
    lateness = res["cycle_lateness"][~res["cycle_skipped"]]
    # a cycle never starts more than a period after its deadline: the missed ones were skipped, not run
    # late in a burst (queued, every cycle after the first slow send would lag by 0.15 s or more)
    assert lateness.max() < sc.dt
    assert np.median(lateness) < 0.01
    assert (~res["cycle_skipped"]).sum() + live["skipped_cycles"] == res.commands.shape[0]
    assert live["late_cycles"] >= 1
    want, skipped = replay(sc, res, 1)
    assert np.array_equal(res.commands[~skipped], want[~skipped])


def test_a_stop_request_ends_the_run_stops_the_robots_and_writes_the_folder(tmp_path):
    sc = fl.load_scenario("fig5.10b")
    link = LocalLink(_start("fig5.10b"), AMIGO)
    stop = threading.Event()
    threading.Timer(1.0, stop.set).start()
    out = drive_to_folder(sc, link, tmp_path / "run", seed=1, plots=False, stop=stop)
    assert out.run.status == "interrupted"
    assert out.exit_code == 130
    assert all(r.v_cmd == 0.0 and r.omega_cmd == 0.0 for r in link.robots)
    summary = read_summary(tmp_path / "run")
    assert summary["live"]["status"] == "interrupted"
    assert summary["t_final"] < 2.0
    assert load_result(tmp_path / "run").poses.shape[0] == summary["live"]["cycles"]


@pytest.mark.parametrize(
    "sig", [signal.SIGINT, pytest.param(signal.SIGTERM, marks=pytest.mark.slow)]
)  # 7 s each
def test_ctrl_c_and_sigterm_stop_the_robots_and_write_the_run_folder(tmp_path, sig):
    cmd = cli("drive fig5.10c --link local --out", tmp_path)
    proc = subprocess.Popen([*cmd, "--no-plots"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert "driving 3 robot(s) over local: Ctrl-C stops them" in proc.stderr.readline()
    time.sleep(1.0)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert "every robot was sent a stop" in err
    assert signal.Signals(sig).name in err
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["live"]["status"] == "interrupted"
    result = load_result(tmp_path)
    assert 0 < result.t[-1] < 10.0
    assert np.isfinite(result.poses).all()


def test_drive_cli_bad_input_is_exit_2_with_one_line(tmp_path, capsys):
    assert main(["drive", "fig5.10c", "--link", "arcos"]) == 2
    assert "--link arcos needs --robots" in capsys.readouterr().err
    assert main(["drive", "fig5.10c", "--link", "arcos", "--robots", "127.0.0.1:1,127.0.0.1:2"]) == 2
    assert "2 robot(s) given, fig5.10c has 3 vehicles" in capsys.readouterr().err
    bad = tmp_path / "poses.json"
    bad.write_text("[[0, 0, 0], [0.1, 0, 0], [5, 5, 0]]")
    assert (
        main(["drive", "fig5.10c", "--link", "local", "--initial", str(bad), "--out", str(tmp_path / "o")])
        == 2
    )
    err = capsys.readouterr().err
    assert "the measured start overlaps: vehicles 0 and 1" in err
    assert "Traceback" not in err
    assert not (tmp_path / "o").exists()
    assert main(["drive", "fig5.10c", "--link", "local", "--stale", "0"]) == 2
    assert "--stale" in capsys.readouterr().err


def test_missing_extra_is_exit_2_naming_it(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "zenoh", None)
    assert (
        main(["drive", "fig5.10c", "--link", "ros2", "--robots", "r0,r1,r2", "--connect-timeout", "1"]) == 2
    )
    err = capsys.readouterr().err
    assert "eclipse-zenoh" in err
    assert "formationlab[robots]" in err


def test_read_poses_from_files_and_scenarios(tmp_path):
    j = tmp_path / "p.json"
    j.write_text(json.dumps({"poses": [[0, 0, 0], [1, 2, 0.5]]}))
    assert read_poses(str(j), 2).tolist() == [[0, 0, 0], [1, 2, 0.5]]
    t = tmp_path / "p.toml"
    t.write_text("poses = [[0, 0, 0], [1, 2, 0.5]]\n")
    assert read_poses(str(t), 2).tolist() == [[0, 0, 0], [1, 2, 0.5]]
    assert np.array_equal(read_poses("fig5.10c", 3, seed=4), _start("fig5.10c", 4))
    with pytest.raises(ValueError, match=r"p.json: 2 poses given, 3 robots expected"):
        read_poses(str(j), 3)
    j.write_text("[[0, 0], [1, 2]]")
    with pytest.raises(ValueError, match=r"rows, got shape \(2, 2\)"):
        read_poses(str(j), 2)
    j.write_text("[[0, 0, NaN]]")
    with pytest.raises(ValueError, match="finite"):
        read_poses(str(j), 1)


def test_mcap_of_a_live_run_opens_with_the_ros2_types(tmp_path):
    reader = pytest.importorskip("mcap_ros2.reader", reason="the [robots] extra (mcap-ros2-support)")
    sc = fl.load_scenario("fig5.10c")
    out = drive_to_folder(
        sc,
        LocalLink(_start(), AMIGO),
        tmp_path / "run",
        seed=1,
        duration=1.0,
        plots=False,
        mcap=tmp_path / "r.mcap",
    )
    res = out.run.result
    counts: dict[str, int] = {}
    first = None
    for m in reader.read_ros2_messages(str(tmp_path / "r.mcap")):
        counts[m.channel.topic] = counts.get(m.channel.topic, 0) + 1
        if m.channel.topic == "/robot1/odom" and first is None:
            first = m.ros_msg
            assert m.schema.name == "nav_msgs/msg/Odometry"
    assert counts["/robot0/odom"] == res.poses.shape[0]
    assert counts["/robot2/cmd_vel"] == res.commands.shape[0]
    assert counts["/robot1/slot"] == res.poses.shape[0]
    assert np.isclose(first.pose.pose.position.x, res.poses[0, 1, 0])
    yaw = 2 * np.arctan2(first.pose.pose.orientation.z, first.pose.pose.orientation.w)
    assert np.isclose(np.cos(yaw - res.poses[0, 1, 2]), 1.0)


def test_pose_sample_defaults():
    s = PoseSample(1.0, 2.0, 0.5)
    assert s.pose == (1.0, 2.0, 0.5)
    assert np.isnan(s.v)


def test_robot_limits_from_the_command_line(tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["drive", "fig5.10a", "--link", "local", "--duration", "2", "--robot-limits", "0.1,0.2"]
    assert main([*argv, "--out", str(out), "--no-plots"]) == 0
    res = load_result(out)
    assert np.abs(res.commands[..., 0]).max() <= 0.1 + 1e-12
    assert np.abs(res.commands[..., 1]).max() <= 0.2 + 1e-12
    assert main(["drive", "fig5.10a", "--link", "local", "--robot-limits", "fast"]) == 2
    assert "--robot-limits = 'fast': expected V_MAX,OMEGA_MAX" in capsys.readouterr().err


def test_a_live_run_never_replaces_another_without_force(tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["drive", "fig5.10c", "--link", "local", "--duration", "0.5", "--no-plots", "--out", str(out)]
    assert main(argv) == 0
    first = read_summary(out)["provenance"]["run_key"]
    assert first.startswith("live-local-")
    assert main(argv) == 2
    assert "holds another run" in capsys.readouterr().err
    assert read_summary(out)["provenance"]["run_key"] == first
    assert main([*argv, "--force"]) == 0
    assert read_summary(out)["provenance"]["run_key"] != first
