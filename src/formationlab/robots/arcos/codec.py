"""Bytes of the ARCOS protocol as ARIA/AriaCoda speaks it: framing, command arguments, SIP, config, SYNC2.

Every packet, in both directions, is ``FA FB count id data... ck_hi ck_lo``: ``count`` is the number of
bytes after it (id, data and the two checksum bytes); the checksum is the sum of the id and data bytes
taken as big-endian 16-bit words (modulo 2**16), with an odd last byte XOR-ed into the low byte, sent high
byte first. Multi-byte fields inside the data are little-endian.

Client commands carry no argument, an integer (``0x3B`` + magnitude for values >= 0, ``0x1B`` + magnitude
for negative ones) or a string (``0x2B``, length byte, bytes, NUL). The robot answers with server
information packets (SIP, id ``0x32`` stopped / ``0x33`` moving), a configuration packet (id ``0x20``) on
request, and the three SYNC replies during the handshake (the third carries name, type and subtype).

Two commands exist only in simulators (MobileSim, AMRISim, and ``formationlab robots``): ``SIM_SET_POSE``
(224) puts a robot at a pose of the simulated world, given as three little-endian 4-byte integers (mm, mm,
whole degrees) after an ignored argument-type byte, and ``SIM_STAT`` (237) asks for SIMSTAT packets (id
``0x62``) that carry the robot's true pose in the same units.

Nothing here raises on bytes from the wire: :class:`PacketReader` counts what it cannot use, and every
body decoder returns ``None`` for short or garbled data.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Final

__all__ = [
    "BATTERYINFO",
    "CLOSE",
    "CONFIG",
    "CONFIG_LAYOUT",
    "CONFIG_PACKET",
    "DHEAD",
    "ENABLE",
    "ENCODER",
    "ESTOP",
    "HEAD",
    "INTARG",
    "IOREQUEST",
    "MAX_DATA",
    "MOVE",
    "NINTARG",
    "OPEN",
    "PULSE",
    "ROTATE",
    "RVEL",
    "SETA",
    "SETO",
    "SETRA",
    "SETRV",
    "SETV",
    "SIMSTAT_PACKET",
    "SIM_SET_POSE",
    "SIM_STAT",
    "SIP_MOVING",
    "SIP_STOPPED",
    "SONAR",
    "STOP",
    "STRARG",
    "SYNC0",
    "SYNC1",
    "SYNC2",
    "VEL",
    "VEL2",
    "ConfigPacket",
    "Packet",
    "PacketReader",
    "SimStat",
    "Sip",
    "checksum",
    "decode_config",
    "decode_int_arg",
    "decode_set_pose",
    "decode_simstat",
    "decode_sip",
    "decode_str_arg",
    "decode_sync2",
    "encode",
    "encode_2bytes",
    "encode_config",
    "encode_set_pose",
    "encode_simstat",
    "encode_sip",
    "encode_sync2",
    "frame",
    "split_vel2",
]

SYNC_1: Final = 0xFA
SYNC_2: Final = 0xFB
#: Most data bytes one packet can carry (the count byte is at most 255 and includes id and checksum).
MAX_DATA: Final = 252

# --- command numbers (client -> robot) ---------------------------------------------------------------
SYNC0: Final = 0
SYNC1: Final = 1
SYNC2: Final = 2
PULSE: Final = 0
OPEN: Final = 1
CLOSE: Final = 2
ENABLE: Final = 4
SETA: Final = 5
SETV: Final = 6
SETO: Final = 7
MOVE: Final = 8
ROTATE: Final = 9
SETRV: Final = 10
VEL: Final = 11
HEAD: Final = 12
DHEAD: Final = 13
CONFIG: Final = 18
ENCODER: Final = 19
RVEL: Final = 21
SETRA: Final = 23
SONAR: Final = 28
STOP: Final = 29
VEL2: Final = 32
IOREQUEST: Final = 40
ESTOP: Final = 55
BATTERYINFO: Final = 62
SIM_SET_POSE: Final = 224
SIM_STAT: Final = 237

# --- argument type bytes ------------------------------------------------------------------------------
INTARG: Final = 0x3B
NINTARG: Final = 0x1B
STRARG: Final = 0x2B

# --- packet ids (robot -> client) ---------------------------------------------------------------------
SIP_STOPPED: Final = 0x32
SIP_MOVING: Final = 0x33
CONFIG_PACKET: Final = 0x20
SIMSTAT_PACKET: Final = 0x62


def checksum(body: bytes) -> int:
    """The checksum of a packet's id and data bytes: big-endian word sum, odd last byte XOR-ed in."""
    c = 0
    n = len(body)
    for i in range(0, n - 1, 2):
        c = (c + ((body[i] << 8) | body[i + 1])) & 0xFFFF
    if n % 2:
        c ^= body[-1]
    return c


def frame(packet_id: int, data: bytes = b"") -> bytes:
    """One complete packet on the wire: sync bytes, count, id, data, checksum (high byte first)."""
    if not 0 <= packet_id <= 255:
        raise ValueError(f"packet id {packet_id} is not a byte (0..255)")
    if len(data) > MAX_DATA:
        raise ValueError(f"packet data of {len(data)} bytes is longer than the {MAX_DATA} a packet can carry")
    body = bytes((packet_id,)) + bytes(data)
    c = checksum(body)
    return bytes((SYNC_1, SYNC_2, len(body) + 2)) + body + bytes((c >> 8, c & 0xFF))


def encode(cmd_id: int, arg: int | str | bytes | None = None) -> bytes:
    """A client command as ARIA's packet sender writes it.

    ``None``: no data (``com``). An ``int`` in [-32768, 32767]: ``0x3B`` and the value as uint16 LE when
    it is >= 0, ``0x1B`` and its magnitude when negative (``comInt``). A ``str``/``bytes`` of at most 199
    bytes: ``0x2B``, a length byte, the bytes and a NUL that the length does not count (``comStr``).
    """
    if arg is None:
        return frame(cmd_id)
    if isinstance(arg, bool) or not isinstance(arg, int | str | bytes):
        raise ValueError(f"command {cmd_id}: argument {arg!r} is not an int, str or bytes")
    if isinstance(arg, int):
        if not -32768 <= arg <= 32767:
            raise ValueError(f"command {cmd_id}: integer argument {arg} is outside [-32768, 32767]")
        kind, mag = (INTARG, arg) if arg >= 0 else (NINTARG, -arg)
        return frame(cmd_id, bytes((kind, mag & 0xFF, mag >> 8)))
    raw = arg.encode("latin-1") if isinstance(arg, str) else bytes(arg)
    if len(raw) > 199:
        raise ValueError(f"command {cmd_id}: string argument of {len(raw)} bytes is longer than 199")
    return frame(cmd_id, bytes((STRARG, len(raw))) + raw + b"\x00")


def encode_2bytes(cmd_id: int, hi: int, lo: int) -> bytes:
    """ARIA's ``com2Bytes``: the 16-bit value ``hi:lo`` taken as signed and sent as an integer argument."""
    value = ((hi & 0xFF) << 8) | (lo & 0xFF)
    if value >= 0x8000:
        value -= 0x10000
    return encode(cmd_id, value)


def split_vel2(value: int) -> tuple[int, int]:
    """A decoded VEL2 argument as ``(left, right)`` wheel units: left is the high byte, both signed."""
    v = value & 0xFFFF
    hi, lo = v >> 8, v & 0xFF
    return (hi - 256 if hi >= 128 else hi, lo - 256 if lo >= 128 else lo)


def decode_int_arg(data: bytes) -> int | None:
    """The integer argument of a command's data (``None`` when it has none or it is garbled)."""
    if len(data) < 3 or data[0] not in (INTARG, NINTARG):
        return None
    mag = data[1] | (data[2] << 8)
    return mag if data[0] == INTARG else -mag


def decode_str_arg(data: bytes) -> bytes | None:
    """The string argument of a command's data (``None`` when it has none or it is garbled)."""
    if len(data) < 2 or data[0] != STRARG:
        return None
    n = data[1]
    if len(data) < 2 + n:
        return None
    return bytes(data[2 : 2 + n])


# --- the stream reader --------------------------------------------------------------------------------


@dataclass(frozen=True)
class Packet:
    """One verified packet: its id and data bytes (without count and checksum)."""

    id: int
    data: bytes


class PacketReader:
    """Turns a byte stream into verified packets; never raises, counts what it has to drop.

    Parameters
    ----------
    gap : float
        Seconds of silence inside a packet after which the partial packet is dropped as truncated (ARIA
        waits 100 ms). Only used when :meth:`feed` is given the time.

    Attributes
    ----------
    packets : int
        Verified packets returned.
    bad_checksum : int
        Complete packets whose checksum did not match (the reader resynchronises after their first byte).
    bad_count : int
        Packets whose count byte is below 3 (they can never verify).
    truncated : int
        Partial packets dropped after ``gap`` seconds of silence.
    garbage_bytes : int
        Bytes skipped while hunting for the sync bytes.
    """

    def __init__(self, gap: float = 0.1) -> None:
        self.gap = gap
        self._buf = bytearray()
        self._last = 0.0
        self.packets = 0
        self.bad_checksum = 0
        self.bad_count = 0
        self.truncated = 0
        self.garbage_bytes = 0
        self.errors = 0

    @property
    def bad_packets(self) -> int:
        """Packets dropped as bad: bad checksum, bad count or truncated."""
        return self.bad_checksum + self.bad_count + self.truncated

    @property
    def pending(self) -> int:
        """Bytes held back, waiting for the rest of a packet."""
        return len(self._buf)

    def feed(self, data: bytes, now: float | None = None) -> list[Packet]:
        """Add bytes; return the packets they complete. ``now`` (seconds) enables the truncation timeout."""
        try:
            if now is not None:
                if self._buf and now - self._last > self.gap:
                    if len(self._buf) >= 2 and self._buf[0] == SYNC_1 and self._buf[1] == SYNC_2:
                        self.truncated += 1
                        del self._buf[:1]
                        self._buf.extend(data)
                        self._last = now
                        return list(self._parse())
                    self.garbage_bytes += len(self._buf)
                    self._buf.clear()
                self._last = now
            self._buf.extend(data)
            return list(self._parse())
        except Exception:  # the reader must never raise on any input
            self.errors += 1
            self._buf.clear()
            return []

    def _parse(self) -> Iterator[Packet]:
        buf = self._buf
        while True:
            i = buf.find(SYNC_1)
            while i >= 0 and i + 1 < len(buf) and buf[i + 1] != SYNC_2:
                i = buf.find(SYNC_1, i + 1)
            if i < 0:
                self.garbage_bytes += len(buf)
                buf.clear()
                return
            if i:
                self.garbage_bytes += i
                del buf[:i]
            if len(buf) < 3:
                return
            count = buf[2]
            if count < 3:
                self.bad_count += 1
                del buf[:1]
                continue
            if len(buf) < count + 3:
                return
            body = bytes(buf[3 : 3 + count - 2])
            ck = (buf[count + 1] << 8) | buf[count + 2]
            if checksum(body) != ck:
                self.bad_checksum += 1
                del buf[:1]
                continue
            del buf[: count + 3]
            self.packets += 1
            yield Packet(body[0], body[1:])


# --- little-endian field helpers ------------------------------------------------------------------------

_FMT: Final = {"u8": "<B", "s8": "<b", "u16": "<H", "s16": "<h", "u32": "<I", "s32": "<i"}


class _Cursor:
    """Reads fields from a packet body; ``None`` past the end (the caller turns that into ``None``)."""

    def __init__(self, data: bytes) -> None:
        self.data = data
        self.pos = 0

    @property
    def left(self) -> int:
        return len(self.data) - self.pos

    def num(self, kind: str) -> int | None:
        fmt = _FMT[kind]
        n = struct.calcsize(fmt)
        if self.left < n:
            return None
        (v,) = struct.unpack_from(fmt, self.data, self.pos)
        self.pos += n
        return int(v)

    def text(self) -> str | None:
        """A NUL-terminated string; at the end of the data the NUL may be missing (as ARIA reads it)."""
        if self.left <= 0:
            return None
        end = self.data.find(b"\x00", self.pos)
        if end < 0:
            s, self.pos = self.data[self.pos :], len(self.data)
        else:
            s, self.pos = self.data[self.pos : end], end + 1
        return s.decode("latin-1")


def _put(kind: str, value: int, what: str) -> bytes:
    try:
        return struct.pack(_FMT[kind], value)
    except struct.error:
        raise ValueError(f"{what} = {value} does not fit in a {kind}") from None


def _put_text(value: str, what: str) -> bytes:
    raw = value.encode("latin-1", errors="replace")
    if b"\x00" in raw:
        raise ValueError(f"{what} {value!r} contains a NUL byte")
    return raw + b"\x00"


# --- SIP ------------------------------------------------------------------------------------------------

#: The optional trailing SIP blocks in order: (attribute, field kinds).
SIP_BLOCKS: Final[tuple[tuple[str, tuple[str, ...]], ...]] = (
    ("analog", ("u16", "s8", "s8", "s8")),
    ("battery_x10", ("u16",)),
    ("charge_state", ("u8",)),
    ("rot_vel", ("s16",)),
    ("fault_flags", ("u16",)),
    ("lat_vel", ("s16",)),
    ("temperature", ("s8",)),
    ("state_of_charge", ("s8",)),
    ("uc_time", ("u32",)),
    ("flags3", ("u32",)),
)


@dataclass(frozen=True)
class Sip:
    """A server information packet in robot units (the subtype's factors turn them into mm, rad, mm/s).

    ``x``, ``y`` are raw unsigned 15-bit positions, ``th`` the signed raw heading, ``left_vel`` and
    ``right_vel`` raw wheel speeds, ``rot_vel`` (optional block d) the turn rate in 0.1 deg/s. The
    optional blocks are present up to the last one that is not ``None``: ``analog`` is (port, analog,
    digin, digout).
    """

    x: int = 0
    y: int = 0
    th: int = 0
    left_vel: int = 0
    right_vel: int = 0
    battery: int = 0
    stall: int = 0
    control: int = 0
    flags: int = 0
    compass: int = 0
    sonars: tuple[tuple[int, int], ...] = ()
    moving: bool = False
    analog: tuple[int, int, int, int] | None = None
    battery_x10: int | None = None
    charge_state: int | None = None
    rot_vel: int | None = None
    fault_flags: int | None = None
    lat_vel: int | None = None
    temperature: int | None = None
    state_of_charge: int | None = None
    uc_time: int | None = None
    flags3: int | None = None

    @property
    def motors_enabled(self) -> bool:
        """Bit 0 of the flags."""
        return bool(self.flags & 1)


_SIP_CORE: Final = (
    ("x", "u16"),
    ("y", "u16"),
    ("th", "s16"),
    ("left_vel", "s16"),
    ("right_vel", "s16"),
    ("battery", "u8"),
    ("stall", "u16"),
    ("control", "s16"),
    ("flags", "u16"),
    ("compass", "u8"),
)


def encode_sip(sip: Sip) -> bytes:
    """The packet (id 0x33 when ``moving``, else 0x32) of a SIP; ``ValueError`` if a field does not fit."""
    out = bytearray()
    for name, kind in _SIP_CORE:
        out += _put(kind, getattr(sip, name), f"SIP {name}")
    if len(sip.sonars) > 127:
        raise ValueError(f"SIP with {len(sip.sonars)} sonar readings: at most 127")
    out += _put("s8", len(sip.sonars), "SIP sonar count")
    for num, rng in sip.sonars:
        out += _put("s8", num, "SIP sonar number") + _put("u16", rng, "SIP sonar range")
    blocks = [getattr(sip, name) for name, _ in SIP_BLOCKS]
    last = max((i for i, b in enumerate(blocks) if b is not None), default=-1)
    for i in range(last + 1):
        name, kinds = SIP_BLOCKS[i]
        value = blocks[i]
        if value is None:
            raise ValueError(f"SIP block {name!r} is missing but a later optional block is present")
        values = value if isinstance(value, tuple) else (value,)
        for kind, v in zip(kinds, values, strict=True):
            out += _put(kind, v, f"SIP {name}")
    return frame(SIP_MOVING if sip.moving else SIP_STOPPED, bytes(out))


def decode_sip(packet_id: int, data: bytes) -> Sip | None:
    """The SIP in a packet's data (``None`` when the id is not 0x32/0x33 or the data is short/garbled)."""
    if packet_id not in (SIP_STOPPED, SIP_MOVING):
        return None
    cur = _Cursor(data)
    core: dict[str, int] = {}
    for name, kind in _SIP_CORE:
        v = cur.num(kind)
        if v is None:
            return None
        core[name] = v
    count = cur.num("s8")
    if count is None:
        return None
    sonars = []
    for _ in range(max(0, count)):
        num, rng = cur.num("s8"), cur.num("u16")
        if num is None or rng is None:
            return None
        sonars.append((num, rng))
    opt: dict[str, object] = {}
    for name, kinds in SIP_BLOCKS:
        if cur.left <= 0:
            break
        values = [cur.num(k) for k in kinds]
        if any(v is None for v in values):
            return None
        opt[name] = tuple(values) if len(values) > 1 else values[0]
    return Sip(moving=packet_id == SIP_MOVING, sonars=tuple(sonars), **core, **opt)  # type: ignore[arg-type]


# --- configuration packet 0x20 ----------------------------------------------------------------------------

#: The fields of the configuration packet in the order ARIA parses them: (attribute, kind).
CONFIG_LAYOUT: Final[tuple[tuple[str, str], ...]] = (
    ("robot_type", "str"),
    ("subtype", "str"),
    ("serial_number", "str"),
    ("four_motors", "u8"),
    ("rot_vel_top", "u16"),
    ("trans_vel_top", "u16"),
    ("rot_accel_top", "u16"),
    ("trans_accel_top", "u16"),
    ("pwm_max", "u16"),
    ("name", "str"),
    ("sip_cycle", "u8"),
    ("host_baud", "u8"),
    ("aux1_baud", "u8"),
    ("has_gripper", "u16"),
    ("front_sonar", "u16"),
    ("rear_sonar", "u8"),
    ("low_battery", "u16"),
    ("rev_count", "u16"),
    ("watchdog", "u16"),
    ("normal_mpacs", "u8"),
    ("stall_val", "u16"),
    ("stall_count", "u16"),
    ("joy_vel", "u16"),
    ("joy_rot_vel", "u16"),
    ("rot_vel_max", "u16"),
    ("trans_vel_max", "u16"),
    ("rot_accel", "u16"),
    ("rot_decel", "u16"),
    ("rot_kp", "u16"),
    ("rot_kv", "u16"),
    ("rot_ki", "u16"),
    ("trans_accel", "u16"),
    ("trans_decel", "u16"),
    ("trans_kp", "u16"),
    ("trans_kv", "u16"),
    ("trans_ki", "u16"),
    ("front_bumps", "u8"),
    ("rear_bumps", "u8"),
    ("has_charger", "u8"),
    ("sonar_cycle", "u8"),
    ("reset_baud", "u8"),
    ("gyro_type", "u8"),
    ("drift_factor", "s16"),
    ("aux2_baud", "u8"),
    ("aux3_baud", "u8"),
    ("ticks_mm", "u16"),
    ("shutdown_voltage", "u16"),
    ("firmware_version", "str"),
    ("gyro_cw", "u16"),
    ("gyro_ccw", "u16"),
    ("kinematics_delay", "u8"),
    ("lat_vel_top", "u16"),
    ("lat_accel_top", "u16"),
    ("lat_vel_max", "u16"),
    ("lat_accel", "u16"),
    ("lat_decel", "u16"),
    ("powerbot_charge_threshold", "u16"),
    ("pdb_port", "u8"),
    ("gyro_rate_limit", "u16"),
    ("high_temperature_shutdown", "s8"),
    ("power_bits", "u16"),
    ("battery_type", "u8"),
    ("state_of_charge_low", "u16"),
    ("state_of_charge_shutdown", "u16"),
    ("firmware_bootloader_version", "str"),
    ("config_flags", "u32"),
    ("gyro_fw_version", "s16"),
)

#: The fields a configuration packet must hold to be used (older firmware stops after fewer fields).
CONFIG_REQUIRED: Final = 36  # through trans_ki


@dataclass(frozen=True)
class ConfigPacket:
    """The robot's configuration packet; speeds in mm/s and deg/s, accelerations per second, watchdog in ms.

    ``fields_read`` is how many fields of :data:`CONFIG_LAYOUT` the decoded packet held (the rest keep
    their defaults).
    """

    robot_type: str = ""
    subtype: str = ""
    serial_number: str = ""
    four_motors: int = 0
    rot_vel_top: int = 0
    trans_vel_top: int = 0
    rot_accel_top: int = 0
    trans_accel_top: int = 0
    pwm_max: int = 0
    name: str = ""
    sip_cycle: int = 0
    host_baud: int = 0
    aux1_baud: int = 0
    has_gripper: int = 0
    front_sonar: int = 0
    rear_sonar: int = 0
    low_battery: int = 0
    rev_count: int = 0
    watchdog: int = 0
    normal_mpacs: int = 0
    stall_val: int = 0
    stall_count: int = 0
    joy_vel: int = 0
    joy_rot_vel: int = 0
    rot_vel_max: int = 0
    trans_vel_max: int = 0
    rot_accel: int = 0
    rot_decel: int = 0
    rot_kp: int = 0
    rot_kv: int = 0
    rot_ki: int = 0
    trans_accel: int = 0
    trans_decel: int = 0
    trans_kp: int = 0
    trans_kv: int = 0
    trans_ki: int = 0
    front_bumps: int = 0
    rear_bumps: int = 0
    has_charger: int = 0
    sonar_cycle: int = 0
    reset_baud: int = 0
    gyro_type: int = 0
    drift_factor: int = 0
    aux2_baud: int = 0
    aux3_baud: int = 0
    ticks_mm: int = 0
    shutdown_voltage: int = 0
    firmware_version: str = ""
    gyro_cw: int = 0
    gyro_ccw: int = 0
    kinematics_delay: int = 0
    lat_vel_top: int = 0
    lat_accel_top: int = 0
    lat_vel_max: int = 0
    lat_accel: int = 0
    lat_decel: int = 0
    powerbot_charge_threshold: int = 0
    pdb_port: int = 0
    gyro_rate_limit: int = 0
    high_temperature_shutdown: int = -128
    power_bits: int = 0
    battery_type: int = 0
    state_of_charge_low: int = 0
    state_of_charge_shutdown: int = 0
    firmware_bootloader_version: str = ""
    config_flags: int = 0
    gyro_fw_version: int = 0
    fields_read: int = field(default=len(CONFIG_LAYOUT), compare=False)


def encode_config(cfg: ConfigPacket) -> bytes:
    """The complete 0x20 packet of a configuration (all fields); ``ValueError`` if one does not fit."""
    out = bytearray()
    for name, kind in CONFIG_LAYOUT:
        value = getattr(cfg, name)
        out += _put_text(value, f"config {name}") if kind == "str" else _put(kind, value, f"config {name}")
    return frame(CONFIG_PACKET, bytes(out))


def decode_config(packet_id: int, data: bytes) -> ConfigPacket | None:
    """The configuration in a 0x20 packet (``None`` for another id or fewer than the required fields)."""
    if packet_id != CONFIG_PACKET:
        return None
    cur = _Cursor(data)
    values: dict[str, int | str] = {}
    for name, kind in CONFIG_LAYOUT:
        v = cur.text() if kind == "str" else cur.num(kind)
        if v is None:
            break
        values[name] = v
    if len(values) < CONFIG_REQUIRED:
        return None
    return ConfigPacket(fields_read=len(values), **values)  # type: ignore[arg-type]


# --- SYNC2 reply ------------------------------------------------------------------------------------------


def encode_sync2(name: str, robot_type: str, subtype: str) -> bytes:
    """The robot's reply to SYNC2: id 2 and the NUL-terminated name, type and subtype."""
    data = _put_text(name, "robot name") + _put_text(robot_type, "robot type") + _put_text(subtype, "subtype")
    return frame(SYNC2, data)


def decode_sync2(data: bytes) -> tuple[str, str, str]:
    """``(name, type, subtype)`` of a SYNC2 reply; missing strings are empty, the subtype lower-case."""
    cur = _Cursor(data)
    parts = [cur.text() or "" for _ in range(3)]
    return (parts[0], parts[1], parts[2].lower())


# --- simulator commands: SIM_SET_POSE and SIMSTAT ------------------------------------------------------


def encode_set_pose(x_mm: int, y_mm: int, th_deg: int) -> bytes:
    """``SIM_SET_POSE``: move a simulated robot to ``(x, y)`` [mm] heading ``th`` [whole degrees].

    The data is an argument-type byte the simulators ignore (0) and three little-endian signed 4-byte
    integers. A simulator moves the robot's true pose and leaves its odometry as it was.
    """
    return frame(
        SIM_SET_POSE, b"\x00" + _put("s32", x_mm, "x") + _put("s32", y_mm, "y") + _put("s32", th_deg, "th")
    )


def decode_set_pose(data: bytes) -> tuple[int, int, int] | None:
    """``(x_mm, y_mm, th_deg)`` of a ``SIM_SET_POSE`` command's data (``None`` when it is short)."""
    if len(data) < 13:
        return None
    x, y, th = struct.unpack_from("<iii", data, 1)
    return (int(x), int(y), int(th))


@dataclass(frozen=True)
class SimStat:
    """A SIMSTAT packet (id 0x62): the simulator's state and the robot's true pose.

    ``x``, ``y``, ``z`` are in mm and ``th`` in whole degrees, as MobileSim and AMRISim send them (so a
    true heading is known to about one degree). ``sim_interval`` and ``real_interval`` are the configured
    simulated and real time of one simulation step, ``last_interval`` the real time the last one took [ms].
    The geographic fields and the odometry error (mm and degrees times 10**6) are sent as documented; a
    simulator without a georeferenced map sends ``gps = -1``.
    """

    flags: int = 0
    sim_interval: int = 100
    real_interval: int = 100
    last_interval: int = 100
    x: int = 0
    y: int = 0
    z: int = 0
    th: int = 0
    lat: int = 0
    lon: int = 0
    alt: int = 0
    gps: int = -1
    odo_error: tuple[int, int, int] = (0, 0, 0)


_SIMSTAT_CORE: Final = (
    ("flags", "u32"),
    ("sim_interval", "u16"),
    ("real_interval", "u16"),
    ("last_interval", "u16"),
    ("x", "s32"),
    ("y", "s32"),
    ("z", "s32"),
    ("th", "s32"),
    ("lat", "s32"),
    ("lon", "s32"),
    ("alt", "s32"),
    ("gps", "s8"),
)


def encode_simstat(stat: SimStat) -> bytes:
    """The SIMSTAT packet: two reserved zero bytes, then the fields of :class:`SimStat` in order."""
    out = bytearray(b"\x00\x00")
    for name, kind in _SIMSTAT_CORE:
        out += _put(kind, getattr(stat, name), f"SIMSTAT {name}")
    for v in stat.odo_error:
        out += _put("s32", v, "SIMSTAT odometry error")
    return frame(SIMSTAT_PACKET, bytes(out))


def decode_simstat(packet_id: int, data: bytes) -> SimStat | None:
    """The SIMSTAT in a 0x62 packet's data; ``None`` for another id or data that ends before the true pose.

    The fields after the true heading (geographic position, odometry error) are read when present.
    """
    if packet_id != SIMSTAT_PACKET:
        return None
    cur = _Cursor(data)
    cur.pos = 2  # the two reserved bytes
    values: dict[str, int] = {}
    for name, kind in _SIMSTAT_CORE:
        v = cur.num(kind)
        if v is None:
            break
        values[name] = v
    if "th" not in values:
        return None
    errs = [cur.num("s32") for _ in range(3)]
    if all(e is not None for e in errs):
        values["odo_error"] = tuple(errs)  # type: ignore[assignment]
    return SimStat(**values)  # type: ignore[arg-type]
