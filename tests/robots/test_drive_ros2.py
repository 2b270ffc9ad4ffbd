"""`formationlab drive` over ROS 2 (rmw_zenoh wire format) against the emulator acting as the router."""

import subprocess
import time

import numpy as np
import pytest

import formationlab as fl

pytest.importorskip("zenoh", reason="the [robots] extra (eclipse-zenoh) is not installed")
pytest.importorskip("rosbags", reason="the [robots] extra (rosbags) is not installed")

from robot_helpers import Lateness, cli, fig510c_start, free_port, python_start

from formationlab.results.io import load_result, read_summary
from formationlab.robots.drive import drive
from formationlab.robots.ros2 import Ros2Emulator, Ros2Link
from formationlab.robots.session import drive_to_folder

#: real time against emulated robots: on one test worker at a time, and run again under load in CI
pytestmark = [pytest.mark.realtime, pytest.mark.xdist_group("realtime")]


@pytest.mark.slow  # 20 s of driving in real time
def test_fig510c_over_ros2_forms_the_wedge_and_records_what_the_controller_computed(tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    scenario = fl.load_scenario("fig5.10c")
    names = ["pioneer", "amigo1", "amigo2"]
    with (
        Ros2Emulator(3, endpoint=endpoint, namespaces=names, starts=fig510c_start(), seed=2) as emu,
        Lateness() as late,
    ):
        out = drive_to_folder(
            scenario,
            Ros2Link(names, endpoint=endpoint),
            tmp_path / "run",
            seed=1,
            duration=20.0,
            plots=False,
            mcap=tmp_path / "run.mcap",
        )
        truth = emu.truth()
    res = out.run.result
    assert out.run.status == "done", out.run.reason
    claims = {c["id"]: c for c in out.summary["claims"]}
    assert claims["established"]["passed"], claims["established"]
    assert claims["apart"]["passed"]
    ctrl = fl.controller_for(scenario, 1)
    ctrl.reset(res.poses[0])
    ok = ~res["cycle_skipped"]
    for k in np.flatnonzero(ok):
        cmd, _ = ctrl.step(float(res.t[k]), res.poses[k])
        assert np.array_equal(cmd, res.commands[k]), k
    assert np.abs(res.poses[-1, :, :2] - truth[:, :2]).max() < 0.05
    live = read_summary(tmp_path / "run")["live"]
    assert live["link"]["bad_packets"] == 0
    assert live["pose_age_ms"]["max"] < 100 + 2000 * late.worst()  # as fresh as the machine lets it be
    assert (tmp_path / "run.mcap").stat().st_size > 10_000
    assert load_result(tmp_path / "run").poses.shape == (201, 3, 3)


def test_drive_and_robots_commands_over_ros2(tmp_path):
    """The user's path: `formationlab robots` in one process, `formationlab drive` in another."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    emu = subprocess.Popen(
        cli("robots --link ros2 --count 3 --zenoh", endpoint, "--start fig5.10c --noise 0.005 --seed 4"),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert "emulating 3 ros2 robot(s)" in emu.stdout.readline()
        drive = subprocess.run(
            cli(
                "drive fig5.10c --link ros2 --zenoh",
                endpoint,
                "--robots robot0,robot1,robot2 --duration 4 --out",
                tmp_path / "run",
                "--no-plots",
            ),
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert drive.returncode == 0, drive.stderr
        assert "live run: timing and link" in drive.stdout
        summary = read_summary(tmp_path / "run")
        assert summary["live"]["cycles"] == 41
        assert summary["live"]["status"] == "done"
        # the emulator's noise shows in the recorded poses: the leader does not drive a clean line
        poses = load_result(tmp_path / "run").poses
        assert np.std(np.diff(poses[:, 0, 1])) > 0.002
    finally:
        emu.terminate()
        emu.communicate(timeout=10)


def test_killing_the_ros2_robots_mid_drive_exits_3(tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    start = python_start()
    late = Lateness().__enter__()
    emu = Ros2Emulator(3, endpoint=endpoint, starts=fig510c_start()).start()
    cmd = cli("drive fig5.10c --link ros2 --zenoh", endpoint)
    cmd += [
        "--robots",
        "robot0,robot1,robot2",
        "--out",
        str(tmp_path / "run"),
        "--no-plots",
        "--stale",
        "0.3",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and emu.stats["commands"] < 30:
            time.sleep(0.05)
        assert emu.stats["commands"] >= 30
    finally:
        emu.close()
    gone = time.monotonic()
    _, err = proc.communicate(timeout=20)
    assert proc.returncode == 3, err
    assert "pose of robot" in err
    assert "Traceback" not in err
    late.__exit__()
    assert time.monotonic() - gone < 10.0 + 3 * start  # no hang
    live = read_summary(tmp_path / "run")["live"]
    assert live["status"] == "stale"
    assert 0.3 < live["stale_age_s"] <= 0.3 + 0.1 + 0.02 + 2 * late.worst()  # --stale plus a period


def test_a_namespace_with_no_robot_is_exit_2_naming_it(tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with Ros2Emulator(2, endpoint=endpoint):
        proc = subprocess.run(
            cli(
                "drive fig5.10c --link ros2 --zenoh",
                endpoint,
                "--robots robot0,robot1,ghost --connect-timeout 1 --out",
                tmp_path / "run",
            ),
            capture_output=True,
            text=True,
            timeout=60,
        )
    assert proc.returncode == 2
    assert "ghost" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "run").exists()


def _at_rest(emu, timeout=10.0):
    """Wait until the emulator's robots stand still: two true poses 0.1 s apart are the same."""
    end = time.monotonic() + timeout
    before = emu.truth()
    while time.monotonic() < end:
        time.sleep(0.1)
        now = emu.truth()
        if np.array_equal(now, before):
            return
        before = now
    raise AssertionError(f"the robots still move after {timeout} s")


def test_an_external_pose_source_replaces_odometry():
    """Motion capture (PoseStamped in the scenario frame) is used as is: a wrong --initial does not matter."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    scenario = fl.load_scenario("fig5.10c")
    start = fig510c_start()
    wrong = start + np.array([5.0, -3.0, 1.0])
    names = ["robot0", "robot1", "robot2"]
    with Ros2Emulator(3, endpoint=endpoint, starts=start, pose_topic="/mocap/{ns}/pose") as emu:
        link = Ros2Link(names, endpoint=endpoint)
        mocap = drive(
            scenario, link, seed=1, duration=3.0, initial=wrong, poses=link.pose_source("/mocap/{ns}/pose")
        )
        truth = emu.truth()
        _at_rest(emu)  # the stop at the end of a drive brakes: the next drive starts from robots at rest
        # the same with odometry: the wrong placement is taken at its word
        odo = drive(scenario, Ros2Link(names, endpoint=endpoint), seed=1, duration=0.5, initial=wrong)
    assert mocap.status == "done", mocap.reason
    assert np.abs(mocap.result.poses[0] - start).max() < 1e-6
    assert np.abs(mocap.result.poses[-1, :, :2] - truth[:, :2]).max() < 0.05
    assert np.abs(odo.result.poses[0] - wrong).max() < 1e-6


def test_sigkill_of_drive_lets_the_ros2_robots_watchdogs_stop_them(tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with Ros2Emulator(3, endpoint=endpoint, starts=fig510c_start(), watchdog=0.5) as emu:
        cmd = cli("drive fig5.10c --link ros2 --zenoh", endpoint)
        cmd += ["--robots", "robot0,robot1,robot2", "--out", str(tmp_path / "run"), "--no-plots"]
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and not all(abs(r.v) > 0.05 for r in emu.robots):
            time.sleep(0.05)
        assert all(abs(r.v) > 0.05 for r in emu.robots)
        proc.kill()
        proc.wait(timeout=10)
        time.sleep(0.5 + 0.6)  # the watchdog, then braking from about 0.3 m/s at 1 m/s²
        emu.truth()  # brings every robot to now, under the emulator's lock
        assert max(abs(r.v) for r in emu.robots) == 0.0
        assert emu.stats["watchdog_stops"] >= 3


def test_a_pose_source_start_off_the_scenario_is_refused_unless_measured():
    """PoseStamped in the scenario frame says where the robots are: a start 5 m off is refused."""
    from formationlab.robots.start import StartRefused

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    scenario = fl.load_scenario("fig5.10c")
    off = fig510c_start() + np.array([5.0, 0.0, 0.0])
    names = ["robot0", "robot1", "robot2"]
    with Ros2Emulator(3, endpoint=endpoint, starts=off, pose_topic="/mocap/{ns}/pose") as emu:
        link = Ros2Link(names, endpoint=endpoint)
        with pytest.raises(StartRefused) as refused:
            drive(scenario, link, seed=1, duration=0.5, poses=link.pose_source("/mocap/{ns}/pose"))
        lines = str(refused.value).splitlines()
        assert [line.split(" (")[0] for line in lines] == ["robot 0", "robot 1", "robot 2"]
        assert all("(the pose source)" in line and ": 5.000 m and 0.0 deg off" in line for line in lines)
        assert max(abs(r.v) for r in emu.robots) == 0.0  # refused before the first command
        link = Ros2Link(names, endpoint=endpoint)
        run = drive(
            scenario, link, seed=1, duration=0.5, initial=off, poses=link.pose_source("/mocap/{ns}/pose")
        )
    assert run.status == "done", run.reason
    assert np.abs(run.result.poses[0] - off).max() < 1e-6
