"""Five attacks on a live drive, each against the emulators on loopback, each ending as docs/robots.md says.

* extreme status packets (valid checksums, a pose that jumps metres per cycle): exit 3, one line naming the
  robot, the jump and the limit;
* non-finite poses (ROS 2 odometry with NaN): exit 3, one line naming the robot;
* a second client's handshake on a robot's port, a garbage flood on it, 300 idle connections to it: the
  newcomer is refused with one line, the drive is not disturbed (exit 0, every pose fresh).
"""

import json
import math
import socket
import subprocess
import time

import numpy as np
import pytest
from robot_helpers import Lateness, cli, fig510c_start, free_port, free_port_range

import formationlab as fl
from formationlab.robots.arcos import ArcosEmulator, ArcosLink
from formationlab.robots.arcos import codec as c
from formationlab.robots.link import LinkError

#: real time against emulated robots: on one test worker at a time, and run again under load in CI
pytestmark = [pytest.mark.realtime, pytest.mark.xdist_group("realtime")]

SUBTYPES = ("p3dx", "amigo", "amigo")


class JumpingEmulator(ArcosEmulator):
    """Robot ``who`` reports a pose that jumps by up to 29 m a status cycle, ``after`` s after OPEN.

    The packets are well formed (valid checksums): only their content is impossible.
    """

    def __init__(self, *args, who=1, after=1.5, **kwargs):
        super().__init__(*args, **kwargs)
        self.who, self.after = who, after
        self.opened_at = None
        self.jumps = 0
        self._jump_rng = np.random.default_rng(29)

    def _sip(self, r, now):
        if r.index != self.who:
            return super()._sip(r, now)
        if self.opened_at is None:
            self.opened_at = now
        if now - self.opened_at < self.after:
            return super()._sip(r, now)
        saved = r.origin
        dx, dy = self._jump_rng.uniform(-29.0, 29.0, 2)
        r.origin = (saved[0] + dx, saved[1] + dy, saved[2])
        try:
            self.jumps += 1
            return super()._sip(r, now)
        finally:
            r.origin = saved


def _drive(emu, tmp_path, *extra, duration=4.0):
    cmd = cli("drive fig5.10c --link arcos --no-plots --duration", str(duration), *extra)
    cmd += ["--robots", ",".join(emu.addresses), "--out", str(tmp_path / "run")]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _fault_line(err):
    """The one line drive writes when it stops the robots (besides its progress line)."""
    lines = [ln for ln in err.splitlines() if ln.startswith("formationlab:")]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


def test_status_packets_that_jump_metres_a_cycle_stop_every_robot_exit_3(tmp_path):
    with JumpingEmulator(3, port=0, subtypes=SUBTYPES, starts=fig510c_start(), watchdog=10.0) as emu:
        proc = _drive(emu, tmp_path)
        _, err = proc.communicate(timeout=60)
        with emu.lock:
            targets = [(r.v_cmd, r.omega_cmd) for r in emu.robots]
        jumps = emu.jumps
    assert jumps > 0  # the attack happened
    assert proc.returncode == 3, err
    line = _fault_line(err)
    assert line.startswith("formationlab: implausible: robot 1 (" + emu.addresses[1] + ") moved "), line
    assert "can move at most" in line  # the jump and the limit, with what the limit is made of
    assert "1 m/s for" in line
    assert targets == [(0.0, 0.0)] * 3  # every robot was stopped by drive (its watchdog is 10 s)


def test_a_non_finite_ros2_pose_stops_every_robot_exit_3(tmp_path):
    pytest.importorskip("zenoh", reason="the [robots] extra (eclipse-zenoh) is not installed")
    pytest.importorskip("rosbags", reason="the [robots] extra (rosbags) is not installed")
    import zenoh

    from formationlab.robots.ros2 import Ros2Emulator
    from formationlab.robots.ros2 import messages as m

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with Ros2Emulator(3, endpoint=endpoint, starts=fig510c_start(), watchdog=10.0) as emu:
        cmd = cli("drive fig5.10c --link ros2 --no-plots --duration 6 --zenoh", endpoint)
        cmd += ["--robots", "robot0,robot1,robot2", "--out", str(tmp_path / "run")]
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        assert _wait(lambda: all(abs(r.v_cmd) > 0.0 for r in emu.robots), 30)  # being driven
        conf = zenoh.Config()
        conf.insert_json5("mode", '"client"')
        conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
        conf.insert_json5("scouting/multicast/enabled", "false")
        other = zenoh.open(conf)
        try:  # another node publishes the robot's odometry with a NaN position (well-formed CDR)
            other.put(m.topic_key(0, "/robot1/odom", m.ODOMETRY), m.encode_odometry(math.nan, 0, 0, 0, 0, 0))
            _, err = proc.communicate(timeout=60)
        finally:
            other.close()
        targets = [(r.v_cmd, r.omega_cmd) for r in emu.robots]
    assert proc.returncode == 3, err
    line = _fault_line(err)
    assert line.startswith("formationlab: implausible: robot 1 (robot1) reported a non-finite pose"), line
    assert "x = nan" in line
    assert "/robot1/odom" in line
    assert targets == [(0.0, 0.0)] * 3


def test_a_non_finite_pose_from_any_link_stops_every_robot():
    """The loop's own check, whatever the link: a pose of NaN is never driven on."""
    from formationlab.robots.drive import drive
    from formationlab.robots.link import PoseSample
    from formationlab.robots.local import LocalLink

    class NanLink(LocalLink):
        def latest(self):
            out = super().latest()
            if self.sent_count >= 5:
                s = out[2]
                out[2] = PoseSample(s.x, math.inf, s.theta, s.v, s.omega, received=s.received)
            return out

        def send(self, commands):
            self.sent_count = getattr(self, "sent_count", 0) + 1
            super().send(commands)

    link = NanLink(fig510c_start())
    link.sent_count = 0
    run = drive(fl.load_scenario("fig5.10c"), link, seed=1, duration=3.0)
    assert run.status == "implausible"
    assert run.reason.startswith("robot 2 (")
    assert "reported a non-finite pose (x = " in run.reason
    assert "y = inf" in run.reason
    assert run.live["cycles"] == 5  # stopped on the first cycle that saw it: nothing sent on it


def _wait(cond, timeout):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.02)
    return cond()


def _drive_under_attack(tmp_path, attack, seconds=2.5):
    """Drive fig5.10c for 6 s; once the robots move, run ``attack(emu)`` on robot 1's port for ``seconds``.

    Returns ``(returncode, stderr, summary, emulator stats, attack's result, lateness)``.
    """
    with (
        ArcosEmulator(3, port=0, subtypes=SUBTYPES, starts=fig510c_start()) as emu,
        Lateness() as late,
    ):
        proc = _drive(emu, tmp_path, duration=6.0)
        try:
            assert _wait(lambda: all(abs(r.v_cmd) > 0.0 for r in emu.robots), 30), "not driven"
            got = attack(emu, seconds)
            _, err = proc.communicate(timeout=60)
        finally:
            if proc.poll() is None:
                proc.kill()
        stats = emu.stats
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    return proc.returncode, err, summary, stats, got, late


def _undisturbed(code, err, summary, late):
    """The drive ran to its end as if no one else had come: every pose fresh, nothing foreign received."""
    assert code == 0, err
    assert "Traceback" not in err
    live = summary["live"]
    assert live["status"] == "done"
    assert live["link"]["bad_packets"] == 0  # nothing of the other client reached the driving one
    assert live["link"]["garbage_bytes"] == 0
    assert live["link"]["lost"] == 0
    # status packets every 100 ms, plus what a busy machine delays the emulator's and the loop's threads
    assert live["pose_age_ms"]["max"] < 250 + 2000 * late.worst(), live["pose_age_ms"]


def _read_all(sock, timeout=3.0):
    sock.settimeout(timeout)
    data = b""
    while True:
        try:
            chunk = sock.recv(4096)
        except TimeoutError:
            return data, False
        if not chunk:
            return data, True
        data += chunk


def test_a_second_handshake_on_a_driven_robot_is_refused_with_one_line(tmp_path):
    def attack(emu, seconds):
        addr = ("127.0.0.1", emu.ports[1])
        with socket.create_connection(addr) as s:  # a second client's handshake, as ARIA starts it
            s.sendall(c.encode(c.SYNC0) + c.encode(c.SYNC1) + c.encode(c.SYNC2) + c.encode(c.OPEN, 1))
            raw = _read_all(s)
        link = ArcosLink([emu.addresses[1]])  # and formationlab's own link, as a second drive would
        with pytest.raises(LinkError) as caught:
            link.open(2.0)
        time.sleep(seconds)
        return raw, str(caught.value)

    code, err, summary, stats, ((data, closed), refused), late = _drive_under_attack(tmp_path, attack)
    assert closed  # the emulator closed the second connection itself
    assert data.endswith(b"\n")
    assert data.count(b"\n") == 1  # one line, no ARCOS packet
    text = data.decode()
    assert text.startswith("formationlab robots: robot 1 on port ")
    assert "is being driven by another client" in text
    assert "being driven by another client" in refused  # the link says why it could not connect
    assert stats["refused"] == 2
    assert stats["replaced"] == 0
    _undisturbed(code, err, summary, late)


def test_a_garbage_flood_on_a_driven_robots_port_does_not_disturb_the_drive(tmp_path):
    def attack(emu, seconds):
        rng = np.random.default_rng(7)
        junk = rng.integers(0, 256, 1 << 20, dtype=np.uint8).tobytes()
        end, sent, connections = time.monotonic() + seconds, 0, 0
        while time.monotonic() < end:
            try:
                with socket.create_connection(("127.0.0.1", emu.ports[1]), timeout=1.0) as s:
                    connections += 1
                    while time.monotonic() < end:
                        s.sendall(junk)
                        sent += len(junk)
            except OSError:  # refused and closed by the emulator: flood again
                continue
        return sent, connections

    code, err, summary, stats, (sent, connections), late = _drive_under_attack(tmp_path, attack)
    assert sent > 1 << 20  # the flood happened
    assert connections >= 1
    assert stats["refused"] == connections  # every flooding connection was refused
    assert stats["replaced"] == 0
    _undisturbed(code, err, summary, late)


def test_300_idle_connections_to_a_driven_robot_do_not_disturb_the_drive(tmp_path):
    def attack(emu, seconds):
        socks = []
        try:
            for _ in range(300):
                socks.append(socket.create_connection(("127.0.0.1", emu.ports[1]), timeout=5.0))
            time.sleep(seconds)
            return len(socks)
        finally:
            for s in socks:
                s.close()

    code, err, summary, stats, opened, late = _drive_under_attack(tmp_path, attack)
    assert opened == 300
    assert stats["refused"] == 300
    assert stats["replaced"] == 0
    _undisturbed(code, err, summary, late)


def test_formationlab_robots_refuses_a_second_client_of_a_driven_robot():
    """The command a user runs: `formationlab robots --link arcos`; the first client keeps its robot."""
    base = free_port_range(2)
    emu = subprocess.Popen(
        cli("robots --link arcos --count 2 --port", str(base)),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    first = ArcosLink([f"127.0.0.1:{base}", f"127.0.0.1:{base + 1}"])
    try:
        assert "emulating 2 arcos robot(s)" in emu.stdout.readline()
        first.open(5.0)
        first.send(np.array([[0.1, 0.0], [0.1, 0.0]]))
        second = ArcosLink([f"127.0.0.1:{base + 1}"])
        with pytest.raises(LinkError, match="is being driven by another client") as caught:
            second.open(2.0)
        assert f"robot 127.0.0.1:{base + 1}: " in str(caught.value)
        assert f"robot 1 on port {base + 1}" in str(caught.value)
        before = first.latest()[1].received
        assert _wait(lambda: first.latest()[1].received > before + 0.3, 3.0)  # its status packets go on
        assert first.lost() == ["", ""]
        assert first.stats()["garbage_bytes"] == 0
    finally:
        first.close()
        emu.terminate()
        emu.communicate(timeout=10)
