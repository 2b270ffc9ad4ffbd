"""The simulator side of ARCOS on loopback: SIM_SET_POSE, SIMSTAT, and the emulator's MobileSim mode.

What the MobileSim mode reproduces is what was measured against AMRISim (docs/robots.md, "Rehearsing
against AMRISim"); each test names the fact it checks.
"""

import math
import time

import numpy as np
import pytest
from robot_helpers import Lateness

from formationlab.robots.arcos import codec as c
from formationlab.robots.arcos.emulator import ArcosEmulator
from formationlab.robots.arcos.link import ArcosLink
from formationlab.robots.link import LinkError

#: real time against emulated robots: on one test worker at a time, and run again under load in CI
pytestmark = [pytest.mark.realtime, pytest.mark.xdist_group("realtime")]

SUBTYPES = ("p3dx", "amigo", "amigo")


def _wait(pred, timeout=3.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.01)
    return False


def test_mobilesim_mode_starts_robots_down_the_y_axis_and_reports_every_one_as_an_amrisim_p3dx():
    with ArcosEmulator(3, port=0, mode="mobilesim", subtypes=SUBTYPES) as emu:
        assert np.array_equal(emu.truth()[:, :3], [[0, 0, 0], [0, -1, 0], [0, -2, 0]])
        with ArcosLink(emu.addresses) as link:
            link.open(3.0)
            assert link.robot_info() == [("AMRISim", "Pioneer", "p3dx")] * 3
            assert link.simulators() == [True, True, True]
            # the one CONFIG every AMRISim robot sends: 3000 mm/s, 150 deg/s, 300 mm/s²
            for lim in link.limits():
                assert lim.v_max == 3.0
                assert lim.omega_max == pytest.approx(math.radians(150))
                assert lim.accel == pytest.approx(0.3)
            assert {r.config.watchdog for r in link._robots} == {2000}
            assert {r.config.serial_number for r in link._robots} == {"SIM"}


def test_mobilesim_mode_gives_ports_in_the_alphabetical_order_of_the_names():
    emu = ArcosEmulator(3, port=0, mode="mobilesim", subtypes=SUBTYPES, names=("zeta", "alpha", "mid"))
    # port k goes to the k-th name in alphabetical order, and that robot starts at (0, -k m)
    assert emu.names == ["alpha", "mid", "zeta"]
    assert [r.name for r in emu._robots] == ["alpha", "mid", "zeta"]
    assert np.array_equal(emu.truth()[:, 1], [0.0, -1.0, -2.0])
    with pytest.raises(ValueError, match="give 3 different, non-empty names"):
        ArcosEmulator(3, port=0, mode="mobilesim", names=("a", "a", "b"))
    with pytest.raises(ValueError, match=r"mode = 'stage': allowed formationlab, mobilesim"):
        ArcosEmulator(1, port=0, mode="stage")


def test_mobilesim_mode_resets_odometry_when_a_client_connects():
    with ArcosEmulator(1, port=0, mode="mobilesim", starts=[[2.0, 3.0, 1.0]]) as emu:
        with ArcosLink(emu.addresses) as link:
            link.open(3.0)
            assert _wait(lambda: link._robots[0].sips > 0)
            first = link._robots[0].last_raw
            link.send(np.array([[0.3, 0.0]]))
            time.sleep(0.5)
        assert _wait(lambda: emu.truth()[0, 3] == 0.0)  # stopped when its client left
        # a new client: its first SIP says (0, 0, 0) again, wherever the robot is now
        with ArcosLink(emu.addresses) as again:
            again.open(3.0)
            assert _wait(lambda: again._robots[0].sips > 0)
            assert again._robots[0].last_raw == (0, 0, 0) == first
            assert abs(emu.truth()[0, 0] - 2.0) > 0.02  # it had moved


def test_set_pose_moves_the_true_pose_not_the_odometry_and_simstat_reads_it_back():
    with ArcosEmulator(2, port=0, mode="mobilesim") as emu, ArcosLink(emu.addresses) as link:
        link.open(3.0)
        assert link.truth() == [(0.0, 0.0, 0.0), (0.0, -1.0, 0.0)]
        before = link.latest()
        want = np.array([[1.2344, -0.5676, math.radians(90.6)], [-2.0, 3.0, math.radians(-179.6)]])
        placed = link.place(want)
        # whole mm and whole degrees: the pose a simulator really takes
        assert np.allclose(placed[:, :2], [[1.234, -0.568], [-2.0, 3.0]], atol=1e-12)
        assert placed[0, 2] == pytest.approx(math.radians(91), abs=1e-12)
        assert abs(placed[1, 2]) == pytest.approx(math.pi, abs=1e-12)  # -180 deg is 180 deg
        assert np.allclose(emu.truth()[:, :3], placed, atol=1e-9)
        time.sleep(0.3)
        after = link.latest()
        for b, a in zip(before, after, strict=True):
            assert a.received > b.received
            assert a.pose == pytest.approx(b.pose, abs=1e-9)  # odometry unchanged by the move
        assert link.truth() == [tuple(p) for p in placed]


class _IgnoresSetPose(ArcosEmulator):
    """A simulator started with ``--ignore-command 224``: the robot stays where it is."""

    def _simulator(self, conn, pkt, now):
        if pkt.id != c.SIM_SET_POSE:
            super()._simulator(conn, pkt, now)


def test_place_reads_back_where_the_robot_really_is_when_the_simulator_ignores_set_pose():
    with _IgnoresSetPose(1, port=0, mode="mobilesim", starts=[[0.5, 0.5, 0.0]]) as emu:
        link = ArcosLink(emu.addresses)
        link.open(3.0)
        try:
            placed = link.place(np.array([[3.0, 4.0, 0.0]]), timeout=1.0)
        finally:
            link.close()
    assert np.allclose(placed, [[0.5, 0.5, 0.0]])


class _NoSimstat(ArcosEmulator):
    """A real robot: it ignores the simulator commands."""

    def _simulator(self, conn, pkt, now):
        self._stats["ignored"] += 1


def test_place_names_the_robots_that_are_no_simulators():
    with _NoSimstat(2, port=0) as emu, ArcosLink(emu.addresses) as link:
        link.open(3.0)
        assert link.simulators() == [False, False]
        assert link.truth() == [None, None]  # not asked: they do not say they are simulators
        t0 = time.monotonic()
        with pytest.raises(
            LinkError, match=r"^robot\(s\) 127\.0\.0\.1:\d+, 127\.0\.0\.1:\d+ sent no SIMSTAT: placing robots"
        ):
            link.place(np.zeros((2, 3)), timeout=0.5)
        assert time.monotonic() - t0 < 3.0


def test_simstat_source_pairs_each_simstat_with_the_sip_that_follows_it():
    """The link side of the pairing, packet by packet: a SIMSTAT waits for the next SIP."""
    with ArcosEmulator(1, port=0) as emu, ArcosLink(emu.addresses) as link:
        link.open(3.0)
        link.close()  # its reader stops; the packets below are fed by hand
        r = link._robots[0]
        r.truth = r.pending = None
        sip = c.Sip(x=0, y=0, th=0)

        def feed(pid, data, now):
            link._packet(r, c.Packet(pid, data), now)

        feed(c.SIMSTAT_PACKET, c.encode_simstat(c.SimStat(x=1000, y=0, th=0))[4:-2], 10.0)
        assert r.truth is None  # not before its SIP
        feed(c.SIP_MOVING, c.encode_sip(sip)[4:-2], 10.01)
        assert (r.truth.x, r.truth.received) == (1.0, 10.01)
        feed(c.SIP_MOVING, c.encode_sip(sip)[4:-2], 10.1)  # a SIP without its SIMSTAT keeps the last pair
        assert (r.truth.x, r.truth.received) == (1.0, 10.01)
        feed(c.SIMSTAT_PACKET, c.encode_simstat(c.SimStat(x=1025, y=-3, th=-90))[4:-2], 10.2)
        feed(c.SIP_MOVING, c.encode_sip(sip)[4:-2], 10.21)
        assert (r.truth.x, r.truth.y, r.truth.theta, r.truth.received) == (1.025, -0.003, -math.pi / 2, 10.21)


def test_simstat_source_follows_the_moving_robot_within_the_units():
    """Against the emulator: SIMSTAT before every SIP, in whole mm and degrees, never a cycle behind."""
    with (
        ArcosEmulator(1, port=0, mode="mobilesim", watchdog=2.0) as emu,
        ArcosLink(emu.addresses) as link,
        Lateness() as late,
    ):
        link.open(3.0)
        source = link.simstat_source()
        source.open(2.0)
        end = time.monotonic() + 1.5
        worst = 0.0
        while time.monotonic() < end:
            link.send(np.array([[0.25, 0.0]]))
            time.sleep(0.05)
            s = source.latest()[0]
            with emu.lock:
                b = emu.robots[0]
                b.advance(time.monotonic())
                # where the robot was when that SIP arrived: back from now at its speed
                x_then = b.x - b.v * (time.monotonic() - s.received)
            worst = max(worst, abs(s.x - x_then))
        source.close()
    # a SIMSTAT paired with the SIP before it would be a whole cycle (25 mm at 0.25 m/s) behind
    assert worst < 0.0015 + 0.25 * (0.01 + late.worst())
    assert s.x > 0.1
    assert s.v == pytest.approx(0.25, abs=0.01)
