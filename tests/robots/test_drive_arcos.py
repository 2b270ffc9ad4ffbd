"""`formationlab drive` over ARCOS against the emulator, all on loopback: fig5.10c forms; watchdogs act."""

import json
import os
import signal
import subprocess
import time

import numpy as np
import pytest
from robot_helpers import Lateness, cli, fig510c_start, free_port_range, python_start

import formationlab as fl
from formationlab.results.io import load_result
from formationlab.robots.arcos import ArcosEmulator, ArcosLink
from formationlab.robots.drive import drive
from formationlab.robots.session import drive_to_folder

#: real time against emulated robots: on one test worker at a time, and run again under load in CI
pytestmark = [pytest.mark.realtime, pytest.mark.xdist_group("realtime")]


SUBTYPES = ("p3dx", "amigo", "amigo")


def _replay(scenario, result, seed):
    ctrl = fl.controller_for(scenario, seed)
    ctrl.reset(result.poses[0])
    ok = ~result["cycle_skipped"]
    out = np.full_like(result.commands, np.nan)
    for k in np.flatnonzero(ok):
        out[k], _ = ctrl.step(float(result.t[k]), result.poses[k])
    return out, ok


@pytest.mark.slow  # 20 s of driving in real time
def test_fig510c_over_arcos_forms_the_wedge_and_records_what_the_controller_computed(tmp_path):
    scenario = fl.load_scenario("fig5.10c")
    with (
        ArcosEmulator(3, port=0, subtypes=SUBTYPES, starts=fig510c_start(), seed=3) as emu,
        Lateness() as late,
    ):
        out = drive_to_folder(
            scenario, ArcosLink(emu.addresses), tmp_path / "run", seed=1, duration=20.0, plots=False
        )
        truth = emu.truth()
    res, summary = out.run.result, out.summary
    assert out.run.status == "done"
    assert out.exit_code == 0
    claims = {c["id"]: c for c in summary["claims"]}
    assert claims["established"]["passed"], claims["established"]  # within 0.1 m from 10 s to 20 s
    assert claims["apart"]["passed"]
    want, ok = _replay(scenario, res, 1)
    # the drive's guard rounds each command as ARCOS will (whole mm/s, whole deg/s); nothing else changed
    err = np.abs(res.commands[ok] - want[ok])
    assert (err[..., 0] <= 0.0005 + 1e-12).all(), err[..., 0].max()
    assert (err[..., 1] <= np.radians(0.5) + 1e-12).all(), err[..., 1].max()
    assert summary["guard_interventions"] == 0
    # the odometry, placed by the start poses, agrees with the emulator's truth (within the encoding)
    assert np.abs(res.poses[-1, :, :2] - truth[:, :2]).max() < 0.05
    live = summary["live"]
    assert live["cycles"] == 201
    assert live["link"]["bad_packets"] == 0
    # status packets every 100 ms, plus what a busy machine delays the emulator's and the loop's threads
    assert live["pose_age_ms"]["max"] < 250 + 2000 * late.worst()
    assert load_result(tmp_path / "run")["pose_age"].shape == (200, 3)


class _Muted(ArcosEmulator):
    """Emulated robots that stop sending status packets when :attr:`mute` is set; their sockets stay open."""

    mute = False

    def _sip(self, r, now):
        return b"" if self.mute else super()._sip(r, now)


@pytest.mark.parametrize("how", ["vanish", "fall silent"])
def test_robots_that_vanish_or_fall_silent_mid_drive_stop_everything_and_exit_3(tmp_path, how):
    """Closed connections are ``link lost`` at the next cycle; open but silent ones go ``stale``."""
    start = python_start()
    late = Lateness().__enter__()
    emu = _Muted(3, port=0, subtypes=SUBTYPES, starts=fig510c_start()).start()
    cmd = cli("drive fig5.10c --link arcos --no-plots")
    cmd += ["--robots", ",".join(emu.addresses), "--out", str(tmp_path / "run"), "--stale", "0.4"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and not any(r.v != 0 for r in emu.robots):
            time.sleep(0.05)
        time.sleep(2.0)
        if how == "vanish":
            emu.close()  # the robots vanish: their connections close
        else:
            emu.mute = True  # no more status packets, the connections stay open
        gone = time.monotonic()
        _, err = proc.communicate(timeout=20)
        took = time.monotonic() - gone
    finally:
        emu.close()
    assert proc.returncode == 3, err
    assert "Traceback" not in err
    late.__exit__()
    assert took < 10.0 + 3 * start  # the process exits (after writing its folder): no hang
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    if how == "vanish":
        assert "formationlab: link lost: robot " in err
        assert "connection closed by the robot" in err
        assert summary["live"]["status"] == "link lost"
        assert summary["live"]["stale_age_s"] is None  # it stopped the robots before any pose went stale
        return
    assert "pose of robot" in err
    assert "--stale 0.4" in err
    assert summary["live"]["status"] == "stale"
    # the stop was sent when the newest pose was at most --stale plus a period old (the 100 ms SIP period
    # adds up to one more period of age before the check notices)
    assert 0.4 < summary["live"]["stale_age_s"] <= 0.4 + 0.1 + 0.02 + 2 * late.worst()


def test_sigkill_of_drive_lets_the_robots_watchdogs_stop_them(tmp_path):
    with (
        ArcosEmulator(3, port=0, subtypes=SUBTYPES, starts=fig510c_start(), watchdog=0.5) as emu,
        Lateness() as late,
    ):
        cmd = cli("drive fig5.10c --link arcos --no-plots")
        cmd += ["--robots", ",".join(emu.addresses), "--out", str(tmp_path / "run")]
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and not all(abs(r.v) > 0.05 for r in emu.robots):
            time.sleep(0.05)
        with emu.lock:
            assert all(abs(r.v) > 0.05 for r in emu.robots)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
        killed = time.monotonic()
        # the socket closes with the process: the emulator stops at once; the watchdog covers a hung one
        time.sleep(0.5 + 0.3)
        deadline = killed + 2.0 + 2 * late.worst()
        while True:
            with emu.lock:
                for r in emu.robots:
                    r.advance(time.monotonic())
                speeds = [abs(r.v) for r in emu.robots]
            if max(speeds) == 0.0 or time.monotonic() > deadline:
                break
            time.sleep(0.02)
        assert max(speeds) == 0.0, speeds
        assert time.monotonic() - killed < 2.0 + 2 * late.worst()


def test_a_hung_client_is_stopped_by_the_watchdog_alone():
    """A client that keeps its sockets open but stops sending: only the watchdog can stop the robots."""
    with ArcosEmulator(2, port=0, starts=[[0, 0, 0], [0, 2, 0]], watchdog=0.5) as emu, Lateness() as late:
        link = ArcosLink(emu.addresses)
        link.open(3.0)
        try:
            for _ in range(10):
                link.send(np.array([[0.3, 0.0], [0.3, 0.0]]))
                time.sleep(0.05)
            last = time.monotonic()
            time.sleep(0.5 + 1.0)  # watchdog, then braking from 0.3 m/s
            while True:
                with emu.lock:
                    for r in emu.robots:
                        r.advance(time.monotonic())
                    stopped = all(r.v == 0.0 for r in emu.robots)
                    stops = [r.watchdog_stops for r in emu.robots]
                if stopped or time.monotonic() > last + 2.5 + 2 * late.worst():
                    break
                time.sleep(0.02)
            assert stopped
            assert min(stops) >= 1
            assert time.monotonic() - last < 2.5 + 2 * late.worst()
        finally:
            link.close()


@pytest.mark.parametrize(
    ("latency", "loss", "noise"),
    [
        (0.03, 0.0, 0.0),
        pytest.param(0.0, 0.1, 0.0, marks=pytest.mark.slow),  # about 7 s each in real time
        pytest.param(0.0, 0.0, 0.02, marks=pytest.mark.slow),
    ],
)
def test_injected_faults_keep_the_period_and_the_claims_report_honestly(latency, loss, noise):
    scenario = fl.load_scenario("fig5.10c")
    with (
        ArcosEmulator(
            3,
            port=0,
            subtypes=SUBTYPES,
            starts=fig510c_start(),
            latency=latency,
            loss=loss,
            noise=noise,
            seed=5,
        ) as emu,
        Lateness() as late,
    ):
        run = drive(scenario, ArcosLink(emu.addresses), seed=1, duration=6.0, stale=1.0, connect_timeout=8.0)
    live = run.live
    assert run.status == "done", run.reason
    # the loop keeps its period: the median cycle is the scenario's 100 ms, and the 61 cycles all ran or
    # were skipped on schedule (a loop that waited on the link would run late and fewer cycles)
    assert abs(live["period_ms"]["p50"] - 100.0) < 5.0 + 1000 * late.worst()
    assert live["cycles"] + live["skipped_cycles"] == 61
    if latency:  # the link's delay does not hold the loop: sending never waits for the robot
        assert live["lateness_ms"]["p50"] < 5.0 + 1000 * late.worst()
    if loss:
        assert live["pose_age_ms"]["max"] >= 200.0  # a lost status packet doubles a pose's age
    if noise:
        # 2 cm of noise on every report: the leader's recorded path is no longer straight
        lead = run.result.poses[:50, 0, 1]
        assert np.std(np.diff(lead)) > 0.01


def test_drive_and_robots_commands_over_arcos(tmp_path):
    """The user's path: `formationlab robots` in one process, `formationlab drive` in another."""
    base = free_port_range(3)
    emu = subprocess.Popen(
        cli(
            "robots --link arcos --count 3 --port",
            str(base),
            "--subtypes p3dx,amigo,amigo --start fig5.10c --latency 20 --seed 4",
        ),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert f"127.0.0.1:{base}..{base + 2}" in emu.stdout.readline()
        robots = ",".join(f"127.0.0.1:{base + k}" for k in range(3))
        drive = subprocess.run(
            cli(
                "drive fig5.10c --link arcos --robots",
                robots,
                "--duration 4 --out",
                tmp_path / "run",
                "--mcap",
                tmp_path / "run.mcap",
            ),
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert drive.returncode == 0, drive.stderr
        summary = json.loads((tmp_path / "run" / "summary.json").read_text())
        assert summary["live"]["cycles"] == 41
        assert summary["live"]["link"]["bad_packets"] == 0
        assert (tmp_path / "run" / "trajectories.png").is_file()
        assert (tmp_path / "run.mcap").is_file()
        show = subprocess.run(
            cli("show", tmp_path / "run"),
            capture_output=True,
            text=True,
        )
        assert show.returncode == 0
        assert "skipped_cycles" in show.stdout
    finally:
        emu.terminate()
        emu.communicate(timeout=10)


def test_robots_command_bad_input_is_exit_2():
    for argv, words in [
        (["robots", "--link", "arcos", "--count", "0"], "--count"),
        (["robots", "--link", "arcos", "--count", "2", "--loss", "1.5"], "--loss = 1.5"),
        (["robots", "--link", "arcos", "--count", "2", "--subtypes", "p3dx,amigo,amigo"], "--subtypes"),
        (["robots", "--link", "arcos", "--count", "2", "--subtypes", "roomba"], "roomba"),
        (["robots", "--link", "arcos", "--count", "2", "--port", "65535"], "--port = 65535"),
        (
            ["robots", "--link", "arcos", "--count", "3", "--start", "fig5.8a"],
            "7 vehicles, 3 robots expected",
        ),
    ]:
        proc = subprocess.run(cli(*argv), capture_output=True, text=True)
        assert proc.returncode == 2, (argv, proc.stderr)
        assert words in proc.stderr, (argv, proc.stderr)
        assert "Traceback" not in proc.stderr


def test_a_serial_link_through_pyserial(tmp_path):
    """A pseudo-terminal stands in for the robot's serial port; a relay joins it to an emulated robot."""
    import pty
    import selectors
    import socket
    import threading

    pytest.importorskip("serial", reason="the [robots] extra (pyserial) is not installed")
    master, slave = pty.openpty()
    import tty

    tty.setraw(slave)
    device = os.ttyname(slave)
    with ArcosEmulator(1, port=0, subtypes=("amigo",), starts=[[0.0, 0.0, 0.0]]) as emu:
        sock = socket.create_connection(("127.0.0.1", emu.ports[0]))
        stop = threading.Event()

        def relay():
            sel = selectors.DefaultSelector()
            sel.register(master, selectors.EVENT_READ, "pty")
            sel.register(sock, selectors.EVENT_READ, "tcp")
            while not stop.is_set():
                for key, _ in sel.select(0.05):
                    try:
                        if key.data == "pty":
                            sock.sendall(os.read(master, 4096))
                        else:
                            os.write(master, sock.recv(4096))
                    except OSError:
                        return

        t = threading.Thread(target=relay, daemon=True)
        t.start()
        link = ArcosLink([device], baud=115200)
        try:
            link.open(5.0)
            assert link.robot_info()[0][2] == "amigo"
            for _ in range(20):
                link.send(np.array([[0.2, 0.0]]))
                time.sleep(0.05)
            sample = link.latest()[0]
            assert 0.05 < sample.x < 0.25  # about 1 s at up to 0.2 m/s, with the acceleration ramp
            assert abs(sample.y) < 1e-3
        finally:
            link.close()
            stop.set()
            t.join(2)
            sock.close()
            os.close(master)
            os.close(slave)


def test_a_robot_that_does_not_answer_the_handshake_is_exit_2_naming_it(tmp_path):
    import socket

    silent = socket.socket()
    silent.bind(("127.0.0.1", 0))
    silent.listen()
    port = silent.getsockname()[1]
    start = python_start()
    with ArcosEmulator(2, port=0, subtypes=SUBTYPES[:2], starts=fig510c_start()[:2]) as emu:
        robots = ",".join([*emu.addresses, f"127.0.0.1:{port}"])
        t0 = time.monotonic()
        cmd = cli("drive fig5.10c --link arcos")
        cmd += ["--robots", robots, "--connect-timeout", "1.5", "--out", str(tmp_path / "run")]
        proc = subprocess.run(
            cmd,
            capture_output=True,
            text=True,
            timeout=60,
        )
        took = time.monotonic() - t0
        with emu.lock:
            assert all(r.v_cmd == 0.0 for r in emu.robots)  # the robots that did answer were not driven
    silent.close()
    assert proc.returncode == 2
    assert f"127.0.0.1:{port}" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert "Traceback" not in proc.stderr
    start = max(start, python_start())  # the machine may have got busier while it ran
    assert took < 1.5 + 5.0 + 3 * start  # the timeout, plus starting drive's Python as measured: not a hang
    assert not (tmp_path / "run").exists()


def test_ctrl_c_sends_stop_commands_to_the_robots(tmp_path):
    """The robots stop because drive told them to: their watchdog (10 s here) cannot explain it."""
    with ArcosEmulator(3, port=0, subtypes=SUBTYPES, starts=fig510c_start(), watchdog=10.0) as emu:
        cmd = cli("drive fig5.10c --link arcos --no-plots")
        cmd += ["--robots", ",".join(emu.addresses), "--out", str(tmp_path / "run")]
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and not all(abs(r.v_cmd) > 0.05 for r in emu.robots):
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
        with emu.lock:
            targets = [(r.v_cmd, r.omega_cmd) for r in emu.robots]
            stops = emu.stats["watchdog_stops"]
    assert proc.returncode == 130, err
    assert targets == [(0.0, 0.0)] * 3
    assert stops == 0
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["live"]["status"] == "interrupted"
