"""ArcosLink against ArcosEmulator on loopback: handshake, odometry, watchdog, faults, timeouts."""

import math
import socket
import sys
import time

import numpy as np
import pytest
from robot_helpers import Lateness

from formationlab.robots.arcos import codec as c
from formationlab.robots.arcos.emulator import ArcosEmulator
from formationlab.robots.arcos.link import ArcosLink, parse_address
from formationlab.robots.kinematics import arc
from formationlab.robots.link import Link, LinkError, relative

#: real time against emulated robots: on one test worker at a time, and run again under load in CI
pytestmark = [pytest.mark.realtime, pytest.mark.xdist_group("realtime")]


def _drive(link, cmd, seconds, period=0.05):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        link.send(np.array(cmd, dtype=float))
        time.sleep(period)


def _wait(pred, timeout=3.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.01)
    return False


def _next_sample(link, k=0, timeout=1.0):
    before = link.latest()[k].received
    assert _wait(lambda: link.latest()[k].received > before, timeout)
    return link.latest()[k]


@pytest.mark.parametrize(
    ("subtype", "rtype"),
    [("p3dx", "Pioneer"), ("amigo", "AmigoBot"), ("p3dx-sh", "Pioneer"), ("amigo-sh", "AmigoBot")],
)
def test_handshake_names_subtype_and_config_limits(subtype, rtype):
    with ArcosEmulator(1, port=0, subtypes=(subtype,)) as emu, Lateness() as late:
        with emu.lock:
            emu.robots[0].v_max = 0.5  # reported in the config packet as the current maximum
        link = ArcosLink(emu.addresses)
        assert isinstance(link, Link)
        t0 = time.monotonic()
        link.open(3.0)
        took = time.monotonic() - t0
        try:
            assert took < 1.0 + 2 * late.worst()
            assert link.robot_info() == [("emu0", rtype, subtype)]
            assert link.limits()[0].v_max == pytest.approx(0.5)
            assert link.latest()[0].pose == (0.0, 0.0, 0.0)
            assert _wait(lambda: emu.robots[0].enabled)
        finally:
            link.close()
        assert _wait(lambda: not emu.robots[0].enabled)


@pytest.mark.parametrize(
    ("subtype", "start", "w_deg"),
    [
        ("p3dx", (15.85, -0.2, 0.0), 20),  # x crosses the 15-bit wrap of raw units (32768 * 0.485 mm)
        ("amigo", (-3.0, 7.0, 3.0), 30),  # the heading crosses +-pi
    ],
)
def test_odometry_follows_the_exact_arc_and_the_truth(subtype, start, w_deg):
    v, w = 0.3, math.radians(w_deg)
    with ArcosEmulator(1, port=0, subtypes=(subtype,), starts=[start]) as emu:
        with emu.lock:  # v and omega ramp in step (0.05 s each): the path stays on the circle of radius v/w
            emu.robots[0].accel = v / 0.05
            emu.robots[0].rot_accel = w / 0.05
        link = ArcosLink(emu.addresses)
        link.open(3.0)
        try:
            s0 = emu.truth()[0]
            _drive(link, [[v, w]], 1.0)
            link.send(np.zeros((1, 2)))
            assert _wait(lambda: not emu.robots[0].moving)
            sample = _next_sample(link)
            sample = _next_sample(link)
            truth = relative(tuple(s0[:3]), tuple(emu.truth()[0, :3]))
        finally:
            link.close()
    assert truth[2] > 0.25  # it turned
    # against the emulator's truth relative to the start
    assert math.hypot(sample.x - truth[0], sample.y - truth[1]) < 0.0015
    assert abs(sample.theta - truth[2]) < 0.004
    # against the exact arc for the heading the link reports
    ax, ay, _ = arc(0.0, 0.0, 0.0, v, w, sample.theta / w)
    assert math.hypot(sample.x - ax, sample.y - ay) < 0.0015
    assert sample.v == 0.0


def test_measured_speeds_come_from_the_sip():
    with ArcosEmulator(1, port=0, subtypes=("amigo",)) as emu, ArcosLink(emu.addresses) as link:
        link.open(3.0)
        _drive(link, [[0.2, math.radians(30)]], 1.2)
        s = link.latest()[0]
        assert s.v == pytest.approx(0.2, abs=0.002)
        assert s.omega == pytest.approx(math.radians(30), abs=0.002)


def test_watchdog_stops_a_robot_when_commands_cease():
    for watchdog, stops in ((0.3, True), (0.0, False)):
        with ArcosEmulator(1, port=0, watchdog=watchdog) as emu, ArcosLink(emu.addresses) as link:
            link.open(3.0)
            _drive(link, [[0.3, 0.0]], 0.4)
            time.sleep(0.3 + 1.0)  # the watchdog, then braking at 0.3 m/s^2 from <= 0.12 m/s
            v = emu.truth()[0, 3]
            if stops:
                assert v == 0.0
                assert emu.stats["watchdog_stops"] == 1
            else:
                assert v > 0.05
                assert emu.stats["watchdog_stops"] == 0


def _raw_client(port):
    s = socket.create_connection(("127.0.0.1", port), timeout=2.0)
    reader = c.PacketReader()

    def expect(pid):
        end = time.monotonic() + 2.0
        while time.monotonic() < end:
            for p in reader.feed(s.recv(4096)):
                if p.id == pid:
                    return p
        raise AssertionError(f"no packet {pid}")

    for i in range(3):
        s.sendall(c.encode(i))
        expect(i)
    s.sendall(c.encode(c.OPEN, 1) + c.encode(c.ENABLE, 1))
    expect(c.SIP_STOPPED)
    return s, expect


def test_abruptly_closed_client_stops_its_robot():
    with ArcosEmulator(1, port=0, watchdog=0.0) as emu:  # no watchdog: only the EOF can stop it
        s, _ = _raw_client(emu.ports[0])
        s.sendall(c.encode(c.VEL, 300))
        assert _wait(lambda: emu.truth()[0, 3] > 0.05)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, b"\x01\x00\x00\x00\x00\x00\x00\x00")
        s.close()  # reset, no CLOSE
        assert _wait(lambda: emu.stats["eof_stops"] == 1, 1.0)
        with emu.lock:
            assert emu.robots[0].v_cmd == 0.0
            assert not emu.robots[0].enabled
        assert _wait(lambda: emu.truth()[0, 3] == 0.0, 1.5)


def test_emulator_obeys_vel2_setv_stop_enable_and_close():
    with ArcosEmulator(1, port=0, watchdog=0.0) as emu:
        s, expect = _raw_client(emu.ports[0])
        s.sendall(c.encode_2bytes(c.VEL2, 5, 10))  # left 100 mm/s, right 200 mm/s
        assert _wait(lambda: emu.robots[0].v_cmd == pytest.approx(0.15))
        assert emu.robots[0].omega_cmd == pytest.approx(50 * 0.0056)
        s.sendall(c.encode(c.SETV, 100) + c.encode(c.VEL, 300))
        assert _wait(lambda: emu.robots[0].v_cmd == pytest.approx(0.1))
        s.sendall(c.encode(c.STOP))
        assert _wait(lambda: emu.robots[0].v_cmd == 0.0)
        s.sendall(c.encode(c.ENABLE, 0))
        assert _wait(lambda: not emu.robots[0].enabled)
        s.sendall(c.encode(c.CONFIG, 1))
        cfg = c.decode_config(c.CONFIG_PACKET, expect(c.CONFIG_PACKET).data)
        assert cfg.trans_vel_max == 100
        assert cfg.subtype == "p3dx"
        s.sendall(c.encode(c.CLOSE, 1))
        time.sleep(0.3)
        s.setblocking(False)
        while True:  # drain what was sent before CLOSE
            try:
                if not s.recv(65536):
                    break
            except BlockingIOError:
                break
        time.sleep(0.35)
        s.setblocking(False)
        with pytest.raises(BlockingIOError):
            s.recv(65536)  # no SIPs after CLOSE
        s.close()


def test_handshake_timeout_against_a_silent_server():
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)  # accepts the TCP connection in the backlog, never answers
    addr = f"127.0.0.1:{srv.getsockname()[1]}"
    try:
        with Lateness() as late:
            t0 = time.monotonic()
            with pytest.raises(LinkError, match=rf"robot {addr}: no answer to SYNC0 .*silent"):
                ArcosLink([addr]).open(0.8)
            assert time.monotonic() - t0 < 1.5 + 2 * late.worst()
    finally:
        srv.close()


def test_refused_port_names_the_address():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    with ArcosEmulator(1, port=0) as emu, Lateness() as late:
        good = emu.addresses[0]
        t0 = time.monotonic()
        with pytest.raises(LinkError, match=rf"robot 127\.0\.0\.1:{port}: connection refused") as e:
            ArcosLink([good, f"127.0.0.1:{port}"]).open(2.0)
        assert good not in str(e.value)
        assert time.monotonic() - t0 < 2.0 + 2 * late.worst()
        assert _wait(lambda: emu.stats["connected"] == 0)  # the good robot's connection was released


def test_garbage_in_the_stream_is_counted_and_decoding_goes_on():
    with ArcosEmulator(1, port=0) as emu, ArcosLink(emu.addresses) as link:
        link.open(3.0)
        corrupt = bytearray(c.encode_sip(c.Sip(x=1000)))
        corrupt[6] ^= 0x55
        assert emu.inject(0, b"\x00\x01garbage\xfa" + bytes(corrupt) + b"\xfa\xfb\x02")
        time.sleep(0.3)
        st = link.stats()
        assert st["bad_packets"] >= 2
        assert st["garbage_bytes"] >= 9
        sips = st["sips"]
        _drive(link, [[0.2, 0.0]], 0.6)
        assert link.stats()["sips"] >= sips + 4
        assert link.latest()[0].x > 0.0  # the corrupt SIP (x = 1000 raw) did not move the pose
        assert link.latest()[0].x < 0.1


def test_loss_drops_sips_and_commands():
    seen = {}
    for loss in (0.0, 0.3):
        with ArcosEmulator(1, port=0, loss=loss, seed=3) as emu, ArcosLink(emu.addresses) as link:
            link.open(5.0)
            time.sleep(0.2)  # late handshake replies settle
            _next_sample(link)  # just after a SIP arrived no other one is on its way
            with emu.lock:  # from here on every SIP is either dropped or reaches the link
                st0, link0 = emu.stats, link.stats()
            _drive(link, [[0.1, 0.0]], 1.0)
            time.sleep(0.05)
            _next_sample(link)
            with emu.lock:
                st, link1 = emu.stats, link.stats()
            made = st["sips"] - st0["sips"]
            got = link1["sips"] - link0["sips"]
            assert got == made - (st["dropped_sips"] - st0["dropped_sips"])
            # every command the link sent was either dropped or obeyed
            dropped_in = st["dropped_in"] - st0["dropped_in"]
            assert st["commands"] - st0["commands"] + dropped_in == link1["sent"] - link0["sent"]
            seen[loss] = (got / made, dropped_in)
    assert seen[0.0] == (1.0, 0)
    assert seen[0.3][0] < 0.95
    assert seen[0.3][1] > 0


def test_latency_delays_what_the_link_sees():
    delays = {}
    for latency in (0.0, 0.2):
        with ArcosEmulator(1, port=0, latency=latency) as emu, ArcosLink(emu.addresses) as link:
            link.open(5.0)
            t0 = time.monotonic()
            end = t0 + 2.0
            while time.monotonic() < end and link.latest()[0].v == 0.0:
                link.send(np.array([[0.3, 0.0]]))
                time.sleep(0.02)
            delays[latency] = time.monotonic() - t0
    assert delays[0.0] < 0.2
    assert delays[0.2] > 0.4  # one latency in, one out


def test_noise_perturbs_reported_poses_of_a_robot_at_rest():
    spread = {}
    for noise in (0.0, 0.01):
        with ArcosEmulator(1, port=0, noise=noise, seed=7) as emu, ArcosLink(emu.addresses) as link:
            link.open(3.0)
            xs = [_next_sample(link).x for _ in range(8)]
            spread[noise] = float(np.std(xs))
    assert spread[0.0] == 0.0
    assert 0.003 < spread[0.01] < 0.03


def test_fifty_robots_at_20_hz():
    n = 50
    with ArcosEmulator(n, port=0, seed=1) as emu, ArcosLink(emu.addresses) as link, Lateness() as late:
        t0 = time.monotonic()
        link.open(10.0)
        took = time.monotonic() - t0
        before = [s.received for s in link.latest()]
        sips = link.stats()["sips"]
        _drive(link, [[0.2, 0.1]] * n, 1.0)
        after = link.latest()
        assert took < 3.0 + 2 * late.worst()
        assert all(a.received > b for a, b in zip(after, before, strict=True))
        assert link.stats()["sips"] - sips >= n * 8  # SIPs kept their 10 Hz
        assert np.all(emu.truth()[:, 3] > 0.15)
        assert link.stats()["send_errors"] == 0


def test_send_to_a_vanished_robot_does_not_raise():
    emu = ArcosEmulator(2, port=0).start()
    link = ArcosLink(emu.addresses)
    link.open(3.0)
    emu.close()
    for _ in range(20):
        link.send(np.zeros((2, 2)))
        time.sleep(0.02)
    assert all(link.lost())
    link.stop()
    link.close()
    link.close()


def test_serial_address_without_pyserial(monkeypatch):
    monkeypatch.setitem(sys.modules, "serial", None)
    with pytest.raises(LinkError, match=r"serial ARCOS links needs .*pyserial"):
        ArcosLink(["/dev/ttyUSB0"]).open(1.0)


@pytest.mark.parametrize(
    ("text", "want"),
    [
        ("127.0.0.1:8101", ("tcp", "127.0.0.1", 8101)),
        ("robot.local:9", ("tcp", "robot.local", 9)),
        ("[::1]:8102", ("tcp", "::1", 8102)),
        ("/dev/ttyUSB0", ("serial", "/dev/ttyUSB0", 0)),
        ("COM3", ("serial", "COM3", 0)),
    ],
)
def test_address_forms(text, want):
    assert parse_address(text) == want


@pytest.mark.parametrize(
    "text", ["127.0.0.1", "::1:8101", "host:0", "host:70000", "[nope]:1", ":8101", "COMx"]
)
def test_bad_address_names_it_and_the_forms(text):
    with pytest.raises(LinkError, match=r"robot address .* allowed: HOST:PORT"):
        ArcosLink([text])


def test_emulator_bind_failure_names_the_port():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen(1)
    port = s.getsockname()[1]
    try:
        with pytest.raises(OSError, match=rf"robot 0: cannot listen on 127\.0\.0\.1:{port}"):
            ArcosEmulator(1, port=port).start()
    finally:
        s.close()


def test_emulator_rejects_bad_settings():
    with pytest.raises(ValueError, match="subtype 'p9'"):
        ArcosEmulator(1, subtypes=("p9",))
    with pytest.raises(ValueError, match="loss"):
        ArcosEmulator(1, loss=1.0)
    with pytest.raises(ValueError, match=r"starts: shape \(2, 3\), must be \(1, 3\)"):
        ArcosEmulator(1, starts=[[0, 0, 0], [1, 1, 1]])


def test_serve_blocks_until_the_event_is_set():
    import threading

    stop = threading.Event()
    emu = ArcosEmulator(2, port=0)
    t = threading.Thread(target=emu.serve, args=(stop,))
    emu_ports = []
    t.start()
    assert _wait(lambda: all(emu.ports))
    emu_ports = emu.ports
    with ArcosLink(emu.addresses) as link:
        link.open(3.0)
        assert link.stats()["sips"] >= 2
    assert t.is_alive()
    stop.set()
    t.join(2.0)
    assert not t.is_alive()
    with pytest.raises(LinkError, match="refused"):  # the ports are closed again
        ArcosLink([f"127.0.0.1:{emu_ports[0]}"]).open(1.0)
