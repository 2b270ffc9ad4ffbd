"""The ARCOS link: ``N`` Pioneer/AmigoBot robots (or MobileSim, or our emulator) over TCP or serial.

Each robot is one address: ``HOST:PORT`` (IPv4, a hostname, or ``[IPv6]:PORT``) is TCP, ``/dev/...`` or
``COMn`` is a serial port (needs pyserial). :meth:`ArcosLink.open` connects to all robots in parallel and
runs the handshake of the ARCOS protocol as ARIA/AriaCoda speaks it: SYNC0, SYNC1, SYNC2 (with retries;
the SYNC2 reply names the robot and its subtype), OPEN, CONFIG (used when the configuration packet comes
within about a second), ENABLE 1 (until the SIP flags confirm it).

One background thread reads every robot's packets. :meth:`ArcosLink.latest` reports each robot's newest
SIP as a pose in its odometry frame with the first SIP as origin, as ARIA does: the differences between
successive SIPs are integrated (x, y in 15-bit raw units with ARIA's wrap rule). :meth:`ArcosLink.send`
writes VEL [whole mm/s] and RVEL [whole deg/s] for every robot (:meth:`ArcosLink.quantize` says what
a command becomes); there is no keep-alive thread, so a client that hangs lets the robots' watchdogs stop
them.

Against a simulator (MobileSim, AMRISim, ``formationlab robots``) the link can also place the robots
(:meth:`ArcosLink.place`, ``SIM_SET_POSE``), read their true pose once (:meth:`ArcosLink.truth`) or with
every SIP (:meth:`ArcosLink.simstat_source`, SIMSTAT): a simulator sends the SIMSTAT of a cycle just
before that cycle's SIP, so each SIMSTAT is paired with the SIP that follows it.
"""

from __future__ import annotations

import contextlib
import ipaddress
import math
import selectors
import socket
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from formationlab._typing import FloatArray
from formationlab.robots.arcos import codec as c
from formationlab.robots.arcos.params import RobotParams, params_for
from formationlab.robots.link import LinkError, PoseSample, RobotLimits, require_extra

if TYPE_CHECKING:
    from formationlab.robots.links import LinkOptions

__all__ = ["ArcosLink", "SimstatPoses", "parse_address"]

_FORMS = "HOST:PORT (IPv4, hostname or [IPv6]:PORT) for TCP, /dev/... or COMn for serial"
#: Seconds to wait for one handshake reply before sending the request again.
SYNC_RETRY = 0.3
#: Seconds after OPEN during which a configuration packet is waited for.
CONFIG_WINDOW = 1.0
#: How the line begins that ``formationlab robots`` sends to a second client of a robot being driven.
REFUSAL = b"formationlab robots: "
#: What a simulator calls itself in its SYNC2 reply, or its configuration packet's serial number (ARIA's
#: test, and AMRISim's name).
SIMULATOR_NAMES = ("MobileSim", "AMRISim")
SIMULATOR_SERIAL = "SIM"
#: Seconds to wait for a SIMSTAT before asking again.
SIMSTAT_RETRY = 0.3


def parse_address(address: str) -> tuple[str, str, int]:
    """``("tcp", host, port)`` or ``("serial", device, 0)``; :class:`LinkError` for anything else."""
    text = address.strip()
    if text.startswith("/dev/") or (text.upper().startswith("COM") and text[3:].isdigit()):
        return ("serial", text, 0)
    host, sep, port_text = text.rpartition(":")
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
        try:
            ipaddress.IPv6Address(host)
        except ValueError:
            host = ""
    elif ":" in host:
        host = ""  # a bare IPv6 address is ambiguous: it needs brackets
    if not sep or not host or not port_text.isdigit() or not 1 <= int(port_text) <= 65535:
        raise LinkError(f"robot address {address!r} is not valid; allowed: {_FORMS}")
    return ("tcp", host, int(port_text))


class _Transport(Protocol):
    def fileno(self) -> int: ...
    def write(self, data: bytes) -> None: ...
    def recv(self, timeout: float) -> bytes: ...
    def read_ready(self) -> bytes: ...
    def close(self) -> None: ...


class _Tcp:
    def __init__(self, sock: socket.socket) -> None:
        self.sock = sock

    def fileno(self) -> int:
        return self.sock.fileno()

    def write(self, data: bytes) -> None:
        self.sock.sendall(data)

    def recv(self, timeout: float) -> bytes:
        """Bytes that arrive within ``timeout`` s (``b""`` if none); ``EOFError`` when the peer closed."""
        r, _, _ = _select_one(self.sock, timeout)
        if not r:
            return b""
        data = self.sock.recv(65536)
        if not data:
            raise EOFError("connection closed by the robot")
        return data

    def read_ready(self) -> bytes:
        """The bytes waiting (after the selector said so); ``EOFError`` when the peer closed."""
        data = self.sock.recv(65536)
        if not data:
            raise EOFError("connection closed by the robot")
        return data

    def close(self) -> None:
        self.sock.close()


def _select_one(sock: socket.socket, timeout: float) -> tuple[list[Any], list[Any], list[Any]]:
    sel = selectors.DefaultSelector()
    try:
        sel.register(sock, selectors.EVENT_READ)
        return ([1] if sel.select(max(0.0, timeout)) else [], [], [])
    finally:
        sel.close()


class _Serial:
    def __init__(self, port: Any) -> None:
        self.port = port

    def fileno(self) -> int:
        return int(self.port.fileno())

    def write(self, data: bytes) -> None:
        self.port.write(data)

    def recv(self, timeout: float) -> bytes:
        self.port.timeout = max(0.0, timeout)
        first = bytes(self.port.read(1))
        if not first:
            return b""
        self.port.timeout = 0
        return first + bytes(self.port.read(4096))

    def read_ready(self) -> bytes:
        self.port.timeout = 0
        return bytes(self.port.read(max(1, int(self.port.in_waiting))))

    def close(self) -> None:
        self.port.close()


@dataclass
class _Robot:
    address: str
    transport: _Transport | None = None
    reader: c.PacketReader = field(default_factory=c.PacketReader)
    params: RobotParams | None = None
    name: str = ""
    robot_type: str = ""
    config: c.ConfigPacket | None = None
    first: bool = True
    last_raw: tuple[int, int, int] = (0, 0, 0)
    pose: tuple[float, float, float] = (0.0, 0.0, 0.0)  # mm, mm, rad from the first SIP's encoder pose
    th0: float = 0.0
    sample: PoseSample | None = None
    enabled_seen: bool = False
    lost: str = ""
    sips: int = 0
    send_lock: threading.Lock = field(default_factory=threading.Lock)
    simstats: int = 0  # SIMSTAT packets received
    simstat: c.SimStat | None = None  # the newest one
    pending: c.SimStat | None = None  # the newest one not yet paired with the SIP that follows it
    truth: PoseSample | None = None  # the true pose of the newest SIMSTAT-SIP pair


class ArcosLink:
    """A :class:`~formationlab.robots.link.Link` to ARCOS robots.

    Parameters
    ----------
    addresses : sequence of str
        One address per robot: ``HOST:PORT`` (TCP) or a serial device (``/dev/ttyUSB0``, ``COM3``).
    baud : int
        Serial speed (ignored for TCP).
    connect_timeout : float
        Seconds a TCP connect may take (at most the ``open`` timeout).
    """

    kind = "arcos"
    #: Seconds a command takes to reach a robot and act, and a status packet to come back (the guard's
    #: latency; a serial line or loopback adds well under the 10 ms the loop allows; ``drive --latency``).
    latency = 0.0

    @classmethod
    def from_options(cls, options: LinkOptions) -> ArcosLink:
        """``--link arcos``: the robots of ``--robots`` at ``--baud`` (:mod:`formationlab.robots.links`)."""
        return cls(list(options.robots), baud=options.baud)

    def __init__(self, addresses: Sequence[str], *, baud: int = 9600, connect_timeout: float = 5.0) -> None:
        if isinstance(addresses, str):
            addresses = [addresses]
        if not addresses:
            raise LinkError("the ARCOS link needs at least one robot address; allowed: " + _FORMS)
        self._targets = [parse_address(a) for a in addresses]
        if len(set(addresses)) != len(addresses):
            raise LinkError(f"robot addresses {list(addresses)} name one robot twice")
        self.names: tuple[str, ...] = tuple(addresses)
        self.baud = int(baud)
        self.connect_timeout = float(connect_timeout)
        self._robots = [_Robot(a) for a in addresses]
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._open = False
        self._closed = False
        self._counts = dict.fromkeys(("sent", "send_errors", "other_packets", "bad_sips", "lost"), 0)

    # --- open -------------------------------------------------------------------------------------------

    def open(self, timeout: float) -> None:
        """Connect and hand-shake every robot in parallel; :class:`LinkError` naming any that fails."""
        if self._open:
            return
        if self._closed:
            raise LinkError("the ARCOS link was closed; make a new one")
        deadline = time.monotonic() + timeout
        errors: list[str | None] = [None] * len(self._robots)

        def one(k: int) -> None:
            try:
                self._handshake(k, deadline)
            except LinkError as e:
                errors[k] = str(e)
            except Exception as e:  # anything else from a device is still that robot's failure
                errors[k] = f"robot {self.names[k]}: {type(e).__name__}: {e}"

        threads = [threading.Thread(target=one, args=(k,), daemon=True) for k in range(len(self._robots))]
        for t in threads:
            t.start()
        for t in threads:
            t.join(max(0.0, deadline - time.monotonic()) + 2.0)
        failed = [e for e in errors if e]
        failed += [
            f"robot {self.names[k]}: handshake did not finish" for k, t in enumerate(threads) if t.is_alive()
        ]
        if failed:
            self._release()
            # each message once: a missing package is one message, not one a robot
            raise LinkError("; ".join(dict.fromkeys(failed)))
        self._open = True
        self._thread = threading.Thread(target=self._read_loop, name="arcos-link-reader", daemon=True)
        self._thread.start()

    def _connect(self, k: int, deadline: float) -> _Transport:
        kind, host, port = self._targets[k]
        addr = self.names[k]
        if kind == "serial":
            serial = require_extra("serial", "serial ARCOS links")
            try:
                return _Serial(serial.Serial(host, baudrate=self.baud, timeout=0))
            except Exception as e:
                raise LinkError(f"robot {addr}: cannot open the serial port: {e}") from None
        wait = max(0.01, min(self.connect_timeout, deadline - time.monotonic()))
        try:
            sock = socket.create_connection((host, port), timeout=wait)
        except ConnectionRefusedError:
            raise LinkError(f"robot {addr}: connection refused (nothing listens on that port)") from None
        except TimeoutError:
            raise LinkError(f"robot {addr}: no TCP connection within {wait:.1f} s") from None
        except OSError as e:
            raise LinkError(f"robot {addr}: cannot connect: {e.strerror or e}") from None
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        sock.settimeout(0.5)  # bounds sendall; reads go through select
        return _Tcp(sock)

    def _handshake(self, k: int, deadline: float) -> None:
        """Connect to robot ``k`` and open it (SYNC0-2, then OPEN, CONFIG, ENABLE) before ``deadline``."""
        r = self._robots[k]
        tr = self._connect(k, deadline)
        r.transport = tr
        handshake = _Handshake(self, r, self.names[k], tr, deadline)
        handshake.sync()
        handshake.open()

    def _early(self, r: _Robot, pkt: c.Packet) -> None:
        """A packet that arrived during the handshake."""
        if pkt.id == c.CONFIG_PACKET and r.config is None:
            r.config = c.decode_config(pkt.id, pkt.data)
        else:
            self._packet(r, pkt, time.monotonic())

    # --- reading ------------------------------------------------------------------------------------------

    def _packet(self, r: _Robot, pkt: c.Packet, now: float) -> None:
        if pkt.id in (c.SIP_STOPPED, c.SIP_MOVING):
            sip = c.decode_sip(pkt.id, pkt.data)
            if sip is None or r.params is None:
                self._counts["bad_sips"] += 1
                return
            self._integrate(r, sip, now)
            self._pair(r)
        elif pkt.id == c.SIMSTAT_PACKET:
            stat = c.decode_simstat(pkt.id, pkt.data)
            if stat is None:
                self._counts["bad_sips"] += 1
                return
            with self._lock:
                r.simstat = r.pending = stat
                r.simstats += 1
        elif pkt.id in (0xFF, 0xFE) and r.sips:
            self._lose(r, "the robot's microcontroller reset")
        elif pkt.id == c.CONFIG_PACKET and r.config is None:
            r.config = c.decode_config(pkt.id, pkt.data)
        else:
            self._counts["other_packets"] += 1

    def _integrate(self, r: _Robot, sip: c.Sip, now: float) -> None:
        p = r.params
        if p is None:
            raise RuntimeError(f"robot {r.name}: a status packet before the handshake gave its subtype")
        raw = (sip.x & 0x7FFF, sip.y & 0x7FFF, sip.th)
        if r.first:
            r.first = False
            r.th0 = raw[2] * p.angle_conv
            r.pose = (0.0, 0.0, r.th0)
        else:
            qx, qy = raw[0] - r.last_raw[0], raw[1] - r.last_raw[1]
            qx = qx - 0x8000 if qx > 0x1000 else qx + 0x8000 if qx < -0x1000 else qx
            qy = qy - 0x8000 if qy > 0x1000 else qy + 0x8000 if qy < -0x1000 else qy
            dth = (raw[2] - r.last_raw[2]) * p.angle_conv
            dth = math.atan2(math.sin(dth), math.cos(dth))
            r.pose = (r.pose[0] + qx * p.dist_conv, r.pose[1] + qy * p.dist_conv, r.pose[2] + dth)
        r.last_raw = raw
        # the encoder pose in the frame of the first SIP
        cs, sn = math.cos(r.th0), math.sin(r.th0)
        ex, ey = r.pose[0] / 1000.0, r.pose[1] / 1000.0
        th = r.pose[2] - r.th0
        left, right = sip.left_vel * p.vel_conv, sip.right_vel * p.vel_conv
        omega = (
            math.radians(sip.rot_vel / 10.0)
            if sip.rot_vel is not None
            else (right - left) / 2.0 * p.diff_conv
        )
        sample = PoseSample(
            x=cs * ex + sn * ey,
            y=-sn * ex + cs * ey,
            theta=math.atan2(math.sin(th), math.cos(th)),
            v=(left + right) / 2000.0,
            omega=omega,
            received=now,
        )
        with self._lock:
            r.sample = sample
            r.sips += 1
            r.enabled_seen = r.enabled_seen or sip.motors_enabled

    def _pair(self, r: _Robot) -> None:
        """The SIMSTAT that came before this SIP, as the robot's true pose at the SIP (its speeds too)."""
        stat, sip = r.pending, r.sample
        if stat is None or sip is None:
            return
        x, y, th = _simstat_pose(stat)
        with self._lock:
            r.truth = PoseSample(x, y, th, v=sip.v, omega=sip.omega, received=sip.received)
            r.pending = None

    def _lose(self, r: _Robot, why: str) -> None:
        if not r.lost:
            r.lost = why
            self._counts["lost"] += 1

    def _read_loop(self) -> None:
        sel = selectors.DefaultSelector()
        try:
            for r in self._robots:
                if r.transport is not None:
                    sel.register(r.transport.fileno(), selectors.EVENT_READ, r)
            while not self._stop.is_set():
                if not sel.get_map():
                    self._stop.wait(0.05)
                    continue
                for key, _ in sel.select(0.05):
                    r = key.data
                    tr = r.transport
                    try:
                        data = tr.read_ready() if tr is not None else b""
                    except (EOFError, OSError) as e:
                        self._lose(r, f"connection lost: {e}")
                        sel.unregister(key.fd)
                        continue
                    now = time.monotonic()
                    for pkt in r.reader.feed(data, now) if data else []:
                        try:
                            self._packet(r, pkt, now)
                        except Exception:  # a packet must never stop the reader
                            self._counts["bad_sips"] += 1
        except Exception:  # the reader thread must not die silently mid-run: mark every robot lost
            for r in self._robots:
                self._lose(r, "link reader failed")
        finally:
            sel.close()

    # --- the Link interface ---------------------------------------------------------------------------

    def latest(self) -> list[PoseSample | None]:
        """The newest SIP of every robot as a pose in its odometry frame (first SIP = origin)."""
        with self._lock:
            return [r.sample for r in self._robots]

    def limits(self) -> list[RobotLimits]:
        """Every robot's limits: from its configuration packet when one came, else from its subtype."""
        out = []
        for r in self._robots:
            p = r.params or params_for("default")
            base = p.limits()
            cfg = r.config
            if cfg is None:
                out.append(base)
                continue

            def pick(*values: int) -> float | None:
                return next((float(v) for v in values if v > 0), None)

            v = pick(cfg.trans_vel_max, cfg.trans_vel_top)
            w = pick(cfg.rot_vel_max, cfg.rot_vel_top)
            a = pick(cfg.trans_accel, cfg.trans_accel_top)
            ra = pick(cfg.rot_accel, cfg.rot_accel_top)
            out.append(
                RobotLimits(
                    v_max=v / 1000.0 if v else base.v_max,
                    omega_max=math.radians(w) if w else base.omega_max,
                    accel=a / 1000.0 if a else base.accel,
                    rot_accel=math.radians(ra) if ra else base.rot_accel,
                )
            )
        return out

    def _units(self, commands: FloatArray) -> list[tuple[int, int]]:
        """Every command as the robot gets it: VEL in whole mm/s, RVEL in whole deg/s, within its limits.

        A non-finite command becomes a stop.
        """
        cmd = np.asarray(commands, dtype=float)
        if cmd.shape != (len(self._robots), 2):
            raise ValueError(f"ARCOS link commands: shape {cmd.shape}, must be ({len(self._robots)}, 2)")
        out = []
        for k, lim in enumerate(self.limits()):
            v, w = float(cmd[k, 0]), float(cmd[k, 1])
            if not (math.isfinite(v) and math.isfinite(w)):
                v = w = 0.0
            vm = math.floor(lim.v_max * 1000.0)
            wm = math.floor(math.degrees(lim.omega_max))
            mm = int(max(-vm, min(vm, round(v * 1000.0))))
            deg = int(max(-wm, min(wm, round(math.degrees(w)))))
            out.append((max(-32768, min(32767, mm)), deg))
        return out

    def quanta(self) -> list[tuple[float, float]]:
        """Per robot, the steps its commands come in: 1 mm/s of speed and 1 deg/s of turn rate [SI]."""
        return [(0.001, math.radians(1.0))] * len(self._robots)

    def quantize(self, commands: FloatArray) -> FloatArray:
        """The commands ``(v, omega)`` [m/s, rad/s] the robots will really drive: what :meth:`send` sends.

        ARCOS takes ``VEL`` in whole mm/s and ``RVEL`` in whole degrees per second: -0.1 rad/s (-5.73
        deg/s) is driven as -6 deg/s (-0.1047 rad/s).
        """
        units = self._units(commands)
        return np.array([[mm / 1000.0, math.radians(deg)] for mm, deg in units]).reshape(-1, 2)

    def send(self, commands: FloatArray) -> None:
        """VEL [mm/s] and RVEL [deg/s] to every robot, rounded and clipped to its limits."""
        for r, (mm, deg) in zip(self._robots, self._units(commands), strict=True):
            self._write(r, c.encode(c.VEL, mm) + c.encode(c.RVEL, deg), 2)

    # --- simulators: placement and the true pose ------------------------------------------------------

    def simulators(self) -> list[bool]:
        """Whether each robot is a simulator: its SYNC2 name or its configuration's serial number says so."""
        return [
            r.name in SIMULATOR_NAMES or (r.config is not None and r.config.serial_number == SIMULATOR_SERIAL)
            for r in self._robots
        ]

    def place(self, poses: FloatArray, timeout: float = 5.0) -> FloatArray:
        """Move every simulated robot to ``poses`` (``SIM_SET_POSE``); the poses they really took, (N, 3).

        A pose goes out in whole mm and whole degrees; each robot's true pose is then read back (SIMSTAT),
        and asked again until it is the rounded pose or ``timeout`` s have passed (a lost command, a
        simulator that ignores it). :class:`LinkError` names the robots that sent no SIMSTAT at all: they
        are not simulators.
        """
        want = np.asarray(poses, dtype=float)
        if want.shape != (len(self._robots), 3) or not np.isfinite(want).all():
            raise ValueError(f"place: poses of shape {want.shape}, must be ({len(self._robots)}, 3) finite")
        rounded = [(round(p[0] * 1000.0), round(p[1] * 1000.0), round(math.degrees(p[2]))) for p in want]
        got: list[c.SimStat | None] = [None] * len(self._robots)
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            todo = [k for k, g in enumerate(got) if g is None or _simstat_key(g) != _wrapped(rounded[k])]
            if not todo:
                break
            for k in todo:
                self._write(self._robots[k], c.encode_set_pose(*rounded[k]), 1)
            for k, stat in self._read_back(todo, min(SIMSTAT_RETRY, end - time.monotonic())).items():
                got[k] = stat
        return np.array([_simstat_pose(g) for g in self._answered(got, "placing robots (SIM_SET_POSE)")])

    def truth(self, timeout: float = 1.0) -> list[tuple[float, float, float] | None]:
        """Every simulated robot's true pose now (one SIMSTAT each), ``None`` for a robot that is not one.

        A robot that says it is a simulator but sends no SIMSTAT within ``timeout`` s is ``None`` too.
        """
        sims = [k for k, is_sim in enumerate(self.simulators()) if is_sim]
        got: dict[int, c.SimStat] = {}
        end = time.monotonic() + timeout
        while sims and len(got) < len(sims) and time.monotonic() < end:
            ask = [k for k in sims if k not in got]
            got.update(self._read_back(ask, min(SIMSTAT_RETRY, end - time.monotonic())))
        return [_simstat_pose(got[k]) if k in got else None for k in range(len(self._robots))]

    def _read_back(self, robots: Sequence[int], wait: float) -> dict[int, c.SimStat]:
        """Ask ``robots`` for one SIMSTAT each; those that came within ``wait`` s."""
        with self._lock:
            before = {k: self._robots[k].simstats for k in robots}
        for k in robots:
            self._write(self._robots[k], c.encode(c.SIM_STAT, 1), 1)
        end = time.monotonic() + max(0.0, wait)
        out: dict[int, c.SimStat] = {}
        while True:
            with self._lock:
                for k in robots:
                    r = self._robots[k]
                    if r.simstats > before[k] and r.simstat is not None:
                        out[k] = r.simstat
            if len(out) == len(robots) or time.monotonic() >= end:
                return out
            time.sleep(0.005)

    def _answered(self, got: Sequence[c.SimStat | None], what: str) -> list[c.SimStat]:
        """``got`` when every robot answered; else :class:`LinkError` naming those that did not."""
        silent = [self.names[k] for k, g in enumerate(got) if g is None]
        if silent:
            raise LinkError(
                f"robot(s) {', '.join(silent)} sent no SIMSTAT: {what} needs a simulator"
                " (MobileSim, AMRISim or formationlab robots)"
            )
        return [g for g in got if g is not None]

    def simstat_source(self) -> SimstatPoses:
        """The simulator's true poses as a pose source (``--pose-source simstat``), in its world frame."""
        return SimstatPoses(self)

    def _write(self, r: _Robot, data: bytes, packets: int) -> bool:
        tr = r.transport
        if tr is None or r.lost:
            return False
        with r.send_lock:
            try:
                tr.write(data)
            except Exception as e:  # a vanished peer must not crash the caller
                self._counts["send_errors"] += 1
                self._lose(r, f"send failed: {e}")
                return False
        self._counts["sent"] += packets
        return True

    def stop(self) -> None:
        """VEL 0 and RVEL 0 to every robot. Never raises."""
        for r in self._robots:
            with contextlib.suppress(Exception):  # best effort
                self._write(r, c.encode(c.VEL, 0) + c.encode(c.RVEL, 0), 2)

    def close(self) -> None:
        """Stop the robots, disable their motors, send CLOSE and release the connections. Idempotent."""
        if self._closed:
            return
        self._closed = True
        try:
            self.stop()
            for r in self._robots:
                self._write(r, c.encode(c.ENABLE, 0) + c.encode(c.CLOSE, 1), 2)
        except Exception:
            pass
        self._release()

    def _release(self) -> None:
        self._stop.set()
        t = self._thread
        if t is not None and t is not threading.current_thread():
            t.join(timeout=2.0)
        self._thread = None
        for r in self._robots:
            tr, r.transport = r.transport, None
            if tr is not None:
                with contextlib.suppress(Exception):
                    tr.close()
        self._open = False

    def stats(self) -> dict[str, int]:
        """Counters: received, sips, bad_packets, garbage_bytes, sent, send_errors, lost, ..."""
        out = dict(self._counts)
        out["received"] = sum(r.reader.packets for r in self._robots)
        out["sips"] = sum(r.sips for r in self._robots)
        out["bad_packets"] = sum(r.reader.bad_packets for r in self._robots) + self._counts["bad_sips"]
        out["garbage_bytes"] = sum(r.reader.garbage_bytes for r in self._robots)
        return out

    def lost(self) -> list[str]:
        """Why each robot's link was lost (``""`` while it is fine)."""
        return [r.lost for r in self._robots]

    def robot_info(self) -> list[tuple[str, str, str]]:
        """``(name, type, subtype)`` each robot reported in its SYNC2 reply."""
        return [(r.name, r.robot_type, r.params.subtype if r.params else "") for r in self._robots]

    def __enter__(self) -> ArcosLink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _simstat_pose(stat: c.SimStat) -> tuple[float, float, float]:
    """A SIMSTAT's true pose in SI units: mm to m, whole degrees to radians in (-π, π]."""
    return (stat.x / 1000.0, stat.y / 1000.0, math.remainder(math.radians(stat.th), math.tau))


def _wrapped(pose: tuple[int, int, int]) -> tuple[int, int, int]:
    """A pose in whole mm and degrees with its heading in (-180, 180]."""
    th = (pose[2] + 180) % 360 - 180
    return (pose[0], pose[1], 180 if th == -180 else th)


def _simstat_key(stat: c.SimStat) -> tuple[int, int, int]:
    return _wrapped((stat.x, stat.y, stat.th))


class SimstatPoses:
    """The true poses a simulator reports (SIMSTAT before every SIP), as a pose source of the link's robots.

    :meth:`open` asks every robot for a SIMSTAT before each SIP (``SIM_STAT 2``; the link must be open) and
    waits for each robot's first one; :meth:`close` asks them to stop. Each report is the SIMSTAT paired
    with the SIP that follows it: its pose is the SIMSTAT's (whole mm, whole degrees), its speeds and its
    arrival time the SIP's.
    """

    def __init__(self, link: ArcosLink) -> None:
        self.link = link
        self.names = link.names

    def open(self, timeout: float) -> None:
        """``SIM_STAT 2`` to every robot, until each has sent a SIMSTAT and a SIP after it."""
        link = self.link
        end = time.monotonic() + timeout
        while True:
            latest = self.latest()
            missing = [k for k, s in enumerate(latest) if s is None]
            if not missing:
                return
            if time.monotonic() >= end:
                link._answered(
                    [None if k in missing else c.SimStat() for k in range(len(latest))],
                    "their true pose (SIMSTAT)",
                )
            for k in missing:
                link._write(link._robots[k], c.encode(c.SIM_STAT, 2), 1)
            stop = min(end, time.monotonic() + SIMSTAT_RETRY)
            while time.monotonic() < stop and any(s is None for s in self.latest()):
                time.sleep(0.005)

    def latest(self) -> list[PoseSample | None]:
        """The newest true pose of every robot (``None`` before its first SIMSTAT-SIP pair)."""
        with self.link._lock:
            return [r.truth for r in self.link._robots]

    def lost(self) -> list[str]:
        """The link's: why each robot's connection is gone."""
        return self.link.lost()

    def close(self) -> None:
        """``SIM_STAT 0`` to every robot (best effort)."""
        for r in self.link._robots:
            with contextlib.suppress(Exception):
                self.link._write(r, c.encode(c.SIM_STAT, 0), 1)


class _Handshake:
    """One robot's handshake: what it has answered so far (for the errors), its packets in order."""

    def __init__(self, link: ArcosLink, r: _Robot, addr: str, tr: _Transport, deadline: float) -> None:
        self.link, self.r, self.addr, self.tr, self.deadline = link, r, addr, tr, deadline
        self.what = "connected but silent"
        self.refusal = ""
        self.start = time.monotonic()

    def wait_packet(self, until: float) -> c.Packet | None:
        """The robot's next packet before ``until`` (and the deadline), others of the same read kept."""
        while True:
            left = min(until, self.deadline) - time.monotonic()
            if left <= 0:
                return None
            try:
                data = self.tr.recv(left)
            except (EOFError, OSError):
                raise LinkError(
                    f"robot {self.addr}: closed the connection during the handshake ({self.what})"
                    + (f": {self.refusal}" if self.refusal else "")
                ) from None
            if data.startswith(REFUSAL) and not self.r.sips:  # the emulator's one line to a second client
                self.refusal = data.split(b"\n", 1)[0].decode("ascii", "replace")
            pkts = self.r.reader.feed(data, time.monotonic()) if data else []
            if pkts:
                for extra in pkts[1:]:
                    self.link._early(self.r, extra)
                return pkts[0]

    def fail(self, step: str) -> LinkError:
        """The error for a ``step`` not done in time, with what the robot did answer."""
        timeout = self.deadline - self.start
        return LinkError(f"robot {self.addr}: {step} within the {timeout:.1f} s timeout ({self.what})")

    def sync(self) -> None:
        """SYNC0, SYNC1, SYNC2, each until answered; SYNC2's reply names the robot and its subtype."""
        r, tr, state, silent = self.r, self.tr, 0, 0
        while state < 3:
            if time.monotonic() >= self.deadline:
                raise self.fail(f"no answer to SYNC{state}")
            tr.write(c.encode(state))
            until = time.monotonic() + min(1.0, SYNC_RETRY * 2**silent)
            pkt = self.wait_packet(until)
            while pkt is not None and pkt.id < state:  # a late duplicate of an earlier reply
                pkt = self.wait_packet(until)
            if pkt is None:  # ask again; after three silent tries start over, as ARIA does
                silent += 1
                if silent >= 3:
                    state = silent = 0
                continue
            silent = 0
            if pkt.id == state:
                if state == 2:
                    r.name, r.robot_type, subtype = c.decode_sync2(pkt.data)
                    try:
                        r.params = params_for(subtype, self.addr)
                    except LinkError:
                        tr.write(c.encode(c.CLOSE, 1))
                        raise
                state += 1
                self.what = f"answered SYNC{state - 1}"
            elif pkt.id in (c.SIP_STOPPED, c.SIP_MOVING):
                tr.write(c.encode(c.CLOSE, 1))  # a previous connection is still open: close it, start over
                self.what = "sent SIPs before OPEN"
                state = 0
            else:
                self.what = f"wrong reply: packet id 0x{pkt.id:02X} to SYNC{state}"
                state = 0

    def open(self) -> None:
        """OPEN until the first SIP; CONFIG until its packet or the window closes; ENABLE until confirmed."""
        r = self.r
        opened_at = time.monotonic()
        next_open = next_config = next_enable = 0.0
        while True:
            now = time.monotonic()
            if now >= self.deadline:
                if r.sips == 0:
                    raise self.fail("no SIP after OPEN")
                raise self.fail("motors not enabled (e-stop or motor switch?)")
            out = b""
            if r.sips == 0 and now >= next_open:
                out += c.encode(c.OPEN, 1)
                next_open = now + SYNC_RETRY
            if r.config is None and now - opened_at < CONFIG_WINDOW and now >= next_config:
                out += c.encode(c.CONFIG, 1)
                next_config = now + 0.2
            if r.sips and not r.enabled_seen and now >= next_enable:
                out += c.encode(c.ENABLE, 1)
                next_enable = now + SYNC_RETRY
            if out:
                self.tr.write(out)
            if r.sips and r.enabled_seen and (r.config is not None or now - opened_at >= CONFIG_WINDOW):
                return
            pkt = self.wait_packet(time.monotonic() + 0.05)
            if pkt is not None:
                self.link._early(r, pkt)
                if r.sips:
                    self.what = "sends SIPs"
