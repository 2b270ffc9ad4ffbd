"""The ARCOS codec: the byte examples ARIA produces, round trips, and a reader that never raises."""

import dataclasses
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from formationlab.robots.arcos import codec as c
from formationlab.robots.arcos.params import ANGLE_UNIT, PARAMS, params_for
from formationlab.robots.link import LinkError

# bytes ARIA's packet sender wrote for these commands (the ARCOS protocol as ARIA/AriaCoda speaks it)
ARIA_BYTES = [
    (c.encode(c.SYNC0), "fa fb 03 00 00 00"),
    (c.encode(c.ENABLE, 1), "fa fb 06 04 3b 01 00 05 3b"),
    (c.encode(c.VEL, 300), "fa fb 06 0b 3b 2c 01 37 3c"),
    (c.encode(c.VEL, -300), "fa fb 06 0b 1b 2c 01 37 1c"),
    (c.encode(15, "ab"), "fa fb 08 0f 2b 02 61 62 00 73 8c"),
    (c.encode_2bytes(32, -1, 5), "fa fb 06 20 1b fb 00 1b 1b"),
    (c.encode(c.OPEN, 1), "fa fb 06 01 3b 01 00 02 3b"),
    (c.encode(c.CLOSE, 1), "fa fb 06 02 3b 01 00 03 3b"),
]


@pytest.mark.parametrize(("got", "want"), ARIA_BYTES)
def test_encode_matches_aria_bytes(got, want):
    assert got.hex(" ") == want


def test_pulse_and_sync0_are_the_same_bytes():
    assert c.encode(c.PULSE) == c.encode(c.SYNC0)


def test_checksum_odd_byte_is_xored_into_the_low_byte():
    assert c.checksum(bytes([0x01, 0x02, 0x03])) == 0x0102 ^ 0x03
    assert c.checksum(bytes([0xFF, 0xFF, 0x00, 0x02])) == 0x0001  # wraps modulo 2**16


def test_int_args_decode_on_the_server_side():
    for value in (0, 1, 300, -300, 32767, -32768):
        pkt = c.PacketReader().feed(c.encode(c.VEL, value))[0]
        assert (pkt.id, c.decode_int_arg(pkt.data)) == (c.VEL, value)
    assert c.decode_int_arg(b"") is None
    assert c.decode_int_arg(b"\x2b\x01") is None
    assert c.decode_str_arg(c.PacketReader().feed(c.encode(15, "ab"))[0].data) == b"ab"


def test_vel2_left_is_the_high_byte():
    pkt = c.PacketReader().feed(c.encode_2bytes(c.VEL2, -1, 5))[0]
    value = c.decode_int_arg(pkt.data)
    assert value == -251
    assert c.split_vel2(value) == (-1, 5)
    assert c.split_vel2(c.decode_int_arg(c.PacketReader().feed(c.encode_2bytes(32, 10, -20))[0].data)) == (
        10,
        -20,
    )


def test_encode_rejects_what_aria_rejects():
    with pytest.raises(ValueError, match="32767"):
        c.encode(c.VEL, 40000)
    with pytest.raises(ValueError, match="199"):
        c.encode(15, "x" * 200)
    with pytest.raises(ValueError, match="252"):
        c.frame(0x20, bytes(253))


def test_reader_hunts_sync_through_garbage_and_bad_checksums():
    good = c.encode(c.VEL, 300)
    bad = bytearray(good)
    bad[-1] ^= 0xFF
    r = c.PacketReader()
    out = r.feed(b"\x00\x11\xfa\x22" + bytes(bad) + b"\xfa\xfb\x01" + good)
    assert [(p.id, c.decode_int_arg(p.data)) for p in out] == [(c.VEL, 300)]
    assert r.bad_checksum == 1
    assert r.bad_count == 1
    assert r.garbage_bytes >= 4
    assert r.packets == 1


def test_reader_splits_and_joins_across_feeds():
    stream = b"".join(c.encode(c.VEL, v) for v in range(-5, 6))
    r = c.PacketReader()
    got = [p for i in range(len(stream)) for p in r.feed(stream[i : i + 1])]
    assert [c.decode_int_arg(p.data) for p in got] == list(range(-5, 6))
    assert r.bad_packets == 0
    assert r.garbage_bytes == 0


def test_reader_drops_a_packet_left_silent_past_the_gap():
    pkt = c.encode(c.VEL, 300)
    r = c.PacketReader(gap=0.1)
    assert r.feed(pkt[:5], now=0.0) == []
    assert [p.id for p in r.feed(pkt, now=0.5)] == [c.VEL]
    assert r.truncated == 1
    # within the gap the two halves join
    r2 = c.PacketReader(gap=0.1)
    r2.feed(pkt[:5], now=0.0)
    assert [p.id for p in r2.feed(pkt[5:], now=0.05)] == [c.VEL]
    assert r2.truncated == 0


def _sips():
    s8, s16, u8, u16 = (
        st.integers(-128, 127),
        st.integers(-32768, 32767),
        st.integers(0, 255),
        st.integers(0, 65535),
    )
    u32 = st.integers(0, 2**32 - 1)
    blocks = [
        st.tuples(u16, s8, s8, s8),
        u16,
        u8,
        s16,
        u16,
        s16,
        s8,
        s8,
        u32,
        u32,
    ]

    @st.composite
    def build(draw):
        n = draw(st.integers(0, len(blocks)))
        opt = {name: draw(blocks[i]) for i, (name, _) in enumerate(c.SIP_BLOCKS[:n])}
        return c.Sip(
            x=draw(u16),
            y=draw(u16),
            th=draw(s16),
            left_vel=draw(s16),
            right_vel=draw(s16),
            battery=draw(u8),
            stall=draw(u16),
            control=draw(s16),
            flags=draw(u16),
            compass=draw(u8),
            sonars=tuple(draw(st.lists(st.tuples(s8, u16), max_size=20))),
            moving=draw(st.booleans()),
            **opt,
        )

    return build()


@given(_sips())
def test_sip_round_trip(sip):
    pkts = c.PacketReader().feed(c.encode_sip(sip))
    assert len(pkts) == 1
    assert c.decode_sip(pkts[0].id, pkts[0].data) == sip


def test_sip_with_a_gap_in_optional_blocks_is_refused():
    with pytest.raises(ValueError, match="analog"):
        c.encode_sip(c.Sip(rot_vel=5))


def test_short_sip_is_none():
    data = (
        c.PacketReader()
        .feed(c.encode_sip(c.Sip(rot_vel=1, analog=(0, 0, 0, 0), battery_x10=1, charge_state=0)))[0]
        .data
    )
    assert c.decode_sip(c.SIP_STOPPED, data) is not None
    assert c.decode_sip(c.SIP_STOPPED, data[:-1]) is None  # half a rot-vel block
    assert c.decode_sip(c.SIP_STOPPED, data[:10]) is None
    assert c.decode_sip(0x20, data) is None


@given(
    st.builds(
        c.ConfigPacket,
        name=st.text(alphabet=st.characters(min_codepoint=1, max_codepoint=255), max_size=20),
        subtype=st.sampled_from(["p3dx", "amigo"]),
        watchdog=st.integers(0, 65535),
        trans_vel_max=st.integers(0, 65535),
        drift_factor=st.integers(-32768, 32767),
        config_flags=st.integers(0, 2**32 - 1),
    )
)
def test_config_round_trip(cfg):
    pkt = c.PacketReader().feed(c.encode_config(cfg))[0]
    assert c.decode_config(pkt.id, pkt.data) == cfg


def test_config_layout_names_every_field_in_order():
    names = [f.name for f in dataclasses.fields(c.ConfigPacket) if f.name != "fields_read"]
    assert names == [n for n, _ in c.CONFIG_LAYOUT]


def test_short_config_keeps_defaults_or_is_none():
    data = c.encode_config(c.ConfigPacket(name="r", watchdog=700, trans_vel_max=900, firmware_version="x"))[
        4:-2
    ]
    # cut after the required fields: the rest keep their defaults
    cfg = c.decode_config(c.CONFIG_PACKET, data[:70])
    assert cfg is not None
    assert cfg.watchdog == 700
    assert cfg.fields_read < len(c.CONFIG_LAYOUT)
    assert c.decode_config(c.CONFIG_PACKET, data[:20]) is None


def test_sync2_reply():
    pkt = c.PacketReader().feed(c.encode_sync2("Emu", "Pioneer", "P3DX"))[0]
    assert pkt.id == c.SYNC2
    assert c.decode_sync2(pkt.data) == ("Emu", "Pioneer", "p3dx")
    assert c.decode_sync2(b"only") == ("only", "", "")


@given(st.lists(st.binary(max_size=300), max_size=8), st.lists(st.floats(0, 1), max_size=8))
def test_reader_and_decoders_never_raise(chunks, times):
    r = c.PacketReader()
    t = 0.0
    for i, chunk in enumerate(chunks):
        t += times[i] if i < len(times) else 0.0
        for p in r.feed(chunk, now=t if i % 2 else None):
            c.decode_sip(p.id, p.data)
            c.decode_config(p.id, p.data)
            c.decode_sync2(p.data)
            c.decode_int_arg(p.data)
            c.decode_str_arg(p.data)
    assert r.errors == 0


@given(st.integers(0, 255), st.binary(max_size=300))
def test_body_decoders_never_raise(pid, data):
    c.decode_sip(pid, data)
    c.decode_sip(c.SIP_MOVING, data)
    c.decode_config(c.CONFIG_PACKET, data)
    c.decode_sync2(data)
    c.decode_int_arg(data)
    c.decode_str_arg(data)
    if data[:1] in (b"\x3b", b"\x1b") and len(data) >= 3:
        c.split_vel2(c.decode_int_arg(data))


@given(st.binary(max_size=60), st.integers(0, 252))
def test_reader_finds_a_packet_after_any_prefix(prefix, n):
    pkt = c.frame(0x42, bytes(range(n % 256))[:n])
    r = c.PacketReader()
    # a false header in the prefix may claim up to 255 bytes: enough packets follow to cover it
    got = r.feed(prefix + pkt * (1 + 300 // len(pkt)))
    assert got[-1] == c.Packet(0x42, bytes(range(n % 256))[:n])


def test_params_known_and_unknown():
    assert params_for("P3DX").dist_conv == 0.485
    assert params_for("amigo").vel_conv == 0.6154
    assert {"p3dx", "p3dx-sh", "amigo", "amigo-sh", "default"} <= set(PARAMS)
    with pytest.raises(LinkError, match=r"robot 10\.0\.0\.1:8101: unknown ARCOS subtype 'p9'.*p3dx-sh"):
        params_for("p9", "10.0.0.1:8101")


@given(st.integers(-(2**31), 2**31 - 1), st.integers(-(2**31), 2**31 - 1), st.integers(-(2**31), 2**31 - 1))
def test_set_pose_is_three_little_endian_ints_after_an_ignored_type_byte(x, y, th):
    pkt = c.PacketReader().feed(c.encode_set_pose(x, y, th))[0]
    assert pkt.id == c.SIM_SET_POSE == 224
    assert pkt.data[0] == 0
    assert len(pkt.data) == 13
    assert pkt.data[1:5] == x.to_bytes(4, "little", signed=True)
    assert c.decode_set_pose(pkt.data) == (x, y, th)
    assert c.decode_set_pose(pkt.data[:12]) is None


def test_simstat_layout_is_the_documented_one():
    """Two reserved bytes, flags u32, three intervals u16, true x/y/z/th s32 (mm, deg), geo, gps, error."""
    stat = c.SimStat(flags=4, last_interval=107, x=-12345, y=678, z=0, th=-179, gps=-1, odo_error=(1, -2, 3))
    pkt = c.PacketReader().feed(c.encode_simstat(stat))[0]
    assert pkt.id == c.SIMSTAT_PACKET == 0x62
    d = pkt.data
    assert d[:2] == b"\x00\x00"
    assert int.from_bytes(d[2:6], "little") == 4
    assert int.from_bytes(d[10:12], "little") == 107
    assert int.from_bytes(d[12:16], "little", signed=True) == -12345
    assert int.from_bytes(d[24:28], "little", signed=True) == -179
    assert c.decode_simstat(pkt.id, d) == stat
    # a simulator that stops after the true heading is still read; one that stops before is not
    assert c.decode_simstat(pkt.id, d[:28]) == c.SimStat(flags=4, last_interval=107, x=-12345, y=678, th=-179)
    assert c.decode_simstat(pkt.id, d[:27]) is None
    assert c.decode_simstat(c.SIP_MOVING, d) is None


@given(st.binary(max_size=80))
def test_simulator_decoders_never_raise(data):
    c.decode_set_pose(data)
    c.decode_simstat(c.SIMSTAT_PACKET, data)


def test_heading_unit_is_the_firmwares_4096_a_turn():
    assert params_for("p3dx").angle_conv * 4096 == pytest.approx(2 * math.pi, abs=1e-12)
    assert all(p.angle_conv == ANGLE_UNIT for p in PARAMS.values())
