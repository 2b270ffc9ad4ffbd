"""An ARCOS robot server for tests and demos: ``N`` emulated Pioneers/AmigoBots on ``N`` TCP ports.

Robot ``k`` listens on ``host:port + k`` (as MobileSim does) and speaks the ARCOS protocol as ARIA/AriaCoda
expects it: it answers the SYNC0/1/2 handshake (the SYNC2 reply names the robot, its type and subtype),
sends a SIP every ``sip_period`` seconds after OPEN, answers CONFIG with a configuration packet and obeys
the motion commands. The robots move with :class:`~formationlab.robots.kinematics.EmulatedRobot` (exact
arcs, acceleration limits, command watchdog).

One client per robot: while a client drives a robot (it has opened it and sent a packet within the last
:data:`HOLD` seconds), another connection to that robot's port is refused with one line of text and
closed; the driving client sees nothing of it. A client that has not opened its robot, or has fallen
silent for longer, is replaced by the next one, as a crashed client must not lock its robot. Refused
connections are served by the same thread at a bounded cost (one accept, one short write, a bounded
read), so a garbage flood, hundreds of idle connections or a second handshake on one port never hold
back the status packets of the others.

Both modes answer the two simulator commands as MobileSim and AMRISim do: ``SIM_SET_POSE`` (224) moves a
robot's true pose and leaves its odometry alone, ``SIM_STAT`` (237) sends one SIMSTAT packet (argument 1 or
none) or one just before every SIP (argument 2; 0 stops them), with the true pose in whole mm and whole
degrees. ``mode="mobilesim"`` reproduces what was measured against AMRISim (docs/robots.md, "Rehearsing
against AMRISim"): the robots start at ``(0, -k m)`` heading 0, ports go to the robots in the alphabetical
order of their names, every robot says ``('AMRISim', 'Pioneer', 'p3dx')`` in its SYNC2 reply and sends the
same configuration packet (3000 mm/s, 150 deg/s, 300 mm/s², watchdog 2000 ms, serial number ``SIM``), its
odometry is reset to zero when a client connects or leaves, and its watchdog only warns: a robot whose
client falls silent drives on (it stops when the connection closes).

Faults can be injected: ``latency`` delays every outgoing packet and every incoming command, ``loss``
drops packets in either direction, ``noise`` perturbs the reported poses. Each robot draws from its own
generator (spawned from ``seed``); nothing touches global random state.

All sockets are served by one thread (``selectors``); :meth:`ArcosEmulator.start` runs it in the
background, :meth:`ArcosEmulator.serve` in the calling thread until an event is set.
"""

from __future__ import annotations

import contextlib
import heapq
import itertools
import math
import selectors
import socket
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from types import TracebackType
from typing import TYPE_CHECKING

import numpy as np

from formationlab._errors import Param, naming
from formationlab._typing import FloatArray
from formationlab.robots.arcos import codec as c
from formationlab.robots.arcos.params import PARAMS, RobotParams
from formationlab.robots.kinematics import EmulatedRobot
from formationlab.robots.link import RobotLimits, compose, relative

if TYPE_CHECKING:
    from formationlab.robots.links import EmulatorOptions

__all__ = ["MODES", "ArcosEmulator", "free_port_range"]

#: The emulator's modes: its own robots, or robots as AMRISim/MobileSim presents them.
MODES = ("formationlab", "mobilesim")
#: What AMRISim's robots all report in their configuration packet, whatever their model.
_MOBILESIM_CONFIG = {"trans_vel_max": 3000, "rot_vel_max": 150, "trans_accel": 300, "watchdog_ms": 2000}

#: Outgoing bytes a connection may hold back before SIPs to it are skipped (the client does not read).
_MAX_BACKLOG = 1 << 16
_SELECT_MAX = 0.02
#: Seconds a client that opened its robot holds it after its last packet (then another may replace it).
HOLD = 2.0
#: Seconds a refused connection is kept (write side shut, its input discarded) so that the client reads the
#: refusal line before the connection closes; at most :data:`_MAX_REFUSED` at a time, the rest are closed.
_REFUSED_LINGER = 1.0
_MAX_REFUSED = 64
#: Connections accepted per listener in one pass of the server loop (the rest wait for the next pass).
_ACCEPTS_PER_STEP = 16
#: Bytes read from one connection in one pass of the server loop.
_READ_MAX = 65536


@dataclass
class _Conn:
    sock: socket.socket
    robot: _Robot
    peer: str
    reader: c.PacketReader = field(default_factory=c.PacketReader)
    out: bytearray = field(default_factory=bytearray)
    opened: bool = False
    next_sip: float = math.inf
    closed: bool = False
    writing: bool = False
    last_packet: float = -math.inf
    simstat_each: bool = False  # SIM_STAT 2: a SIMSTAT before every SIP
    last_sip: float = math.nan


@dataclass
class _Refused:
    """A refused connection: its input is read and dropped until it closes or ``until`` passes."""

    sock: socket.socket
    until: float


@dataclass
class _Robot:
    index: int
    params: RobotParams
    body: EmulatedRobot
    rng: np.random.Generator
    name: str
    reported: str = ""  # the name its SYNC2 reply and configuration packet give (default: ``name``)
    listener: socket.socket | None = None
    port: int = 0
    conn: _Conn | None = None
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    decel: float = 0.0
    rot_decel: float = 0.0


def free_port_range(count: int, host: str = "127.0.0.1", tries: int = 200) -> int:
    """A base port ``P`` with ``P .. P + count - 1`` all free on ``host`` now (for ``--port P``).

    Free at the moment of the call: another program may take one before the emulator binds it.
    """
    rng = np.random.default_rng()
    for _ in range(tries):
        base = int(rng.integers(20000, 60000 - count))
        socks: list[socket.socket] = []
        try:
            for k in range(count):
                s = socket.socket()
                socks.append(s)
                s.bind((host, base + k))
            return base
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise OSError(f"no {count} free consecutive ports on {host} after {tries} tries")


def _settings_checked(
    count: int,
    subtypes: Sequence[str],
    port: int,
    starts: FloatArray | Sequence[Sequence[float]] | None,
    numbers: tuple[float, float, float, float, float],
) -> tuple[Sequence[str], FloatArray]:
    """:class:`ArcosEmulator`'s settings, checked: its subtypes and its robots' start poses.

    One subtype given as text becomes a tuple; the start poses default to 1 m apart on the x axis.
    ``numbers`` is ``(latency, loss, noise, watchdog, sip_period)``.
    """
    latency, loss, noise, watchdog, sip_period = numbers
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        raise ValueError(f"ArcosEmulator count = {count!r}: must be an integer >= 1")
    if isinstance(subtypes, str):
        subtypes = (subtypes,)
    if len(subtypes) not in (1, count):
        raise ValueError(
            f"ArcosEmulator subtypes: {len(subtypes)} given for {count} robots; give 1 or {count}"
        )
    for s in subtypes:
        if s.lower() not in PARAMS:
            raise ValueError(f"ArcosEmulator subtype {s!r} is unknown; known subtypes: {', '.join(PARAMS)}")
    if not 0 <= port <= 65535 or (port and port + count - 1 > 65535):
        raise ValueError(
            f"ArcosEmulator port = {port}: ports {port}..{port + count - 1} must lie in 1..65535"
        )
    for name, value, ok, allowed in (
        ("latency", latency, latency >= 0, ">= 0"),
        ("loss", loss, 0 <= loss < 1, "in [0, 1)"),
        ("noise", noise, noise >= 0, ">= 0"),
        ("watchdog", watchdog, watchdog >= 0, ">= 0"),
        ("sip_period", sip_period, sip_period > 0, "> 0"),
    ):
        if not (math.isfinite(value) and ok):
            raise ValueError(f"ArcosEmulator {name} = {value!r}: must be {allowed}")
    if starts is None:
        poses = np.column_stack([np.arange(count, dtype=float), np.zeros(count), np.zeros(count)])
    else:
        poses = np.asarray(starts, dtype=float)
        if poses.shape != (count, 3) or not np.all(np.isfinite(poses)):
            raise ValueError(f"ArcosEmulator starts: shape {poses.shape}, must be ({count}, 3) finite poses")
    return subtypes, poses


def _mobilesim_layout(
    count: int, subtypes: Sequence[str], names: Sequence[str] | None, starts: FloatArray | None
) -> tuple[list[str], list[str], FloatArray]:
    """AMRISim's robots: names, subtypes and start poses in port order.

    Ports go to the robots in the alphabetical order of their names (default ``robot0`` ...), and without
    a map robot ``k`` (in that order) starts at ``(0, -k m)`` heading 0.
    """
    given = [f"robot{k}" for k in range(count)] if names is None else [str(n) for n in names]
    if len(given) != count or len(set(given)) != count or not all(given):
        raise ValueError(f"ArcosEmulator names {given!r}: give {count} different, non-empty names")
    subs = list(subtypes) if len(subtypes) == count else [subtypes[0]] * count
    order = sorted(range(count), key=lambda k: given[k])
    poses = np.column_stack([np.zeros(count), -np.arange(count, dtype=float), np.zeros(count)])
    return [given[k] for k in order], [subs[k] for k in order], poses if starts is None else starts


def _robots(
    subtypes: Sequence[str], poses: FloatArray, seed: int | None, watchdog: float, mobilesim: bool = False
) -> list[_Robot]:
    """The emulated robots at ``poses``, disabled until a client enables them, each with its own stream.

    ``mobilesim``: every robot is a p3dx as AMRISim reports it (its limits from AMRISim's configuration
    packet), and its watchdog never stops it.
    """
    count = poses.shape[0]
    rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(count)]
    now = time.monotonic()
    robots: list[_Robot] = []
    for k in range(count):
        p = PARAMS[(subtypes[k] if len(subtypes) == count else subtypes[0]).lower()]
        lim = p.limits()
        if mobilesim:
            p = PARAMS["p3dx"]
            cfg = _MOBILESIM_CONFIG
            lim = RobotLimits(
                cfg["trans_vel_max"] / 1000.0,
                math.radians(cfg["rot_vel_max"]),
                cfg["trans_accel"] / 1000.0,
                math.radians(p.rot_accel),
            )
        body = EmulatedRobot(
            x=float(poses[k, 0]),
            y=float(poses[k, 1]),
            theta=float(poses[k, 2]),
            v_max=lim.v_max,
            omega_max=lim.omega_max,
            accel=float(lim.accel or 0.3),
            rot_accel=float(lim.rot_accel or 1.7),
            watchdog=0.0 if mobilesim else watchdog,
            now=now,
            enabled=False,
        )
        robots.append(_Robot(k, p, body, rngs[k], name=f"emu{k}", reported="AMRISim" if mobilesim else ""))
    return robots


class ArcosEmulator:
    """``count`` emulated ARCOS robots, robot ``k`` on TCP ``host:port + k``.

    Parameters
    ----------
    count : int
        Number of robots.
    host : str
        Address to listen on.
    port : int
        Port of robot 0; robot ``k`` uses ``port + k``. ``0`` gives every robot a free port (see
        :attr:`ports`).
    subtypes : sequence of str
        One subtype for all robots, or one per robot (``"p3dx"``, ``"p3dx-sh"``, ``"amigo"``, ...).
    starts : array (count, 3), optional
        World poses ``(x, y, theta)`` at power-on [m, m, rad]; by default the robots stand 1 m apart on
        the x axis.
    latency : float
        Seconds by which every outgoing packet and every incoming command is delayed.
    loss : float
        Probability in [0, 1) of dropping each packet, in either direction.
    noise : float
        Standard deviation of the noise added to reported poses (metres on x, y; radians on heading).
    watchdog : float
        Seconds without a command after which a robot brakes to a stop (0: never).
    sip_period : float
        Seconds between SIPs.
    seed : int, optional
        Seed of the per-robot random generators (loss and noise).
    mode : {"formationlab", "mobilesim"}
        ``"mobilesim"``: the robots as AMRISim presents them (see the module's description); their
        default start poses are ``(0, -k m, 0)``, and ``watchdog`` is not used: their configuration
        packet says 2000 ms, as AMRISim's do, and, as AMRISim's, they never stop for it.
    names : sequence of str, optional
        The robots' names (default ``emu0`` ..., in mobilesim mode ``robot0`` ...). In mobilesim mode the
        ports go to them in alphabetical order, with ``subtypes`` given in the order of ``names``.
    """

    @classmethod
    def from_options(cls, count: int, options: EmulatorOptions) -> ArcosEmulator:
        """``formationlab robots --link arcos``: ``count`` robots on ``--port`` and up.

        ``--subtypes`` gives one subtype for all or one each; ValueError names the option that does not fit.
        """
        port, subtypes = options.port, list(options.subtypes)
        if not 1 <= port <= 65535 - count:
            raise naming(
                ValueError,
                Param("port"),
                f" = {port}: robots use ports {port}..{port + count - 1}, must be <= 65535",
            )
        subs = subtypes if len(subtypes) == count else [subtypes[0]] * count if len(subtypes) == 1 else None
        if subs is None:
            raise naming(ValueError, Param("subtypes"), f": give one subtype or {count}, got {len(subtypes)}")
        return cls(count, port=port, subtypes=tuple(subs), mode=options.mode, **options.common)

    def __init__(
        self,
        count: int,
        *,
        host: str = "127.0.0.1",
        port: int = 8101,
        subtypes: Sequence[str] = ("p3dx",),
        starts: FloatArray | Sequence[Sequence[float]] | None = None,
        latency: float = 0.0,
        loss: float = 0.0,
        noise: float = 0.0,
        watchdog: float = 0.5,
        sip_period: float = 0.1,
        seed: int | None = None,
        mode: str = "formationlab",
        names: Sequence[str] | None = None,
    ) -> None:
        subtypes, poses = _settings_checked(
            count, subtypes, port, starts, (latency, loss, noise, watchdog, sip_period)
        )
        if mode not in MODES:
            raise ValueError(f"ArcosEmulator mode = {mode!r}: allowed {', '.join(MODES)}")
        self.mode = mode
        #: The robots' names in port order (robot ``k`` on ``port + k``).
        self.names = [f"emu{k}" for k in range(count)] if names is None else list(names)
        if mode == "mobilesim":
            self.names, subtypes, poses = _mobilesim_layout(
                count, subtypes, names, None if starts is None else poses
            )
        elif len(self.names) != count:
            raise ValueError(f"ArcosEmulator names: {len(self.names)} given for {count} robots")
        self.host = host
        self.base_port = port
        self.latency = float(latency)
        self.loss = float(loss)
        self.noise = float(noise)
        self.watchdog = float(watchdog)
        self.sip_period = float(sip_period)
        self._robots = _robots(subtypes, poses, seed, self.watchdog, mobilesim=mode == "mobilesim")
        for r, name in zip(self._robots, self.names, strict=True):
            r.name = name
        self._lock = threading.RLock()
        self._sel: selectors.DefaultSelector | None = None
        self._events: list[tuple[float, int, str, _Conn, bytes | c.Packet]] = []
        self._seq = itertools.count()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._refused: list[_Refused] = []
        #: ``(robot, time.monotonic())`` of every VEL command applied (after any injected latency).
        self.command_log: deque[tuple[int, float]] = deque(maxlen=100_000)
        #: Called (in the server thread, holding :attr:`lock`) just before and just after ``SIM_SET_POSE``
        #: moves a robot: a truth recorder writes the jump where it happens.
        self.on_move: list[Callable[[], None]] = []
        self._stats = dict.fromkeys(
            (
                "connections",
                "sips",
                "commands",
                "dropped_in",
                "dropped_out",
                "dropped_sips",
                "bad_packets",
                "garbage_bytes",
                "eof_stops",
                "ignored",
                "replaced",
                "refused",
                "skipped_sips",
            ),
            0,
        )

    # --- public ---------------------------------------------------------------------------------------

    @property
    def robots(self) -> list[EmulatedRobot]:
        """The emulated robots (world-frame truth). Read them while holding :attr:`lock`."""
        return [r.body for r in self._robots]

    @property
    def lock(self) -> threading.RLock:
        """The lock the server thread holds while it changes robots."""
        return self._lock

    @property
    def ports(self) -> list[int]:
        """The TCP port of every robot (known after :meth:`start`)."""
        return [r.port for r in self._robots]

    @property
    def addresses(self) -> list[str]:
        """``host:port`` of every robot, as :class:`~formationlab.robots.arcos.link.ArcosLink` takes them."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return [f"{host}:{p}" for p in self.ports]

    @property
    def stats(self) -> dict[str, int]:
        """Counters: connections, sips, commands, dropped_in/out, bad_packets, eof_stops, watchdog_stops."""
        with self._lock:
            out = dict(self._stats)
            out["watchdog_stops"] = sum(r.body.watchdog_stops for r in self._robots)
            out["connected"] = sum(1 for r in self._robots if r.conn is not None)
            return out

    def truth(self) -> FloatArray:
        """Every robot's world state now: rows ``(x, y, theta, v, omega)``."""
        now = time.monotonic()
        with self._lock:
            for r in self._robots:
                r.body.advance(now)
            return np.array(
                [[r.body.x, r.body.y, r.body.theta, r.body.v, r.body.omega] for r in self._robots]
            )

    def inject(self, robot: int, data: bytes) -> bool:
        """Write raw bytes to robot ``robot``'s client (for fault tests); False when it has none."""
        with self._lock:
            conn = self._robots[robot].conn
            if conn is None or conn.closed:
                return False
            self._write(conn, bytes(data))
            return True

    def start(self) -> ArcosEmulator:
        """Listen on every robot's port and serve in a background thread; returns ``self``."""
        self._bind()
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="arcos-emulator", daemon=True)
        self._thread.start()
        return self

    def serve(self, stop_event: threading.Event) -> None:
        """Listen (if not yet) and serve in this thread until ``stop_event`` is set or :meth:`close`."""
        if self._sel is None:
            self._bind()
        while not (stop_event.is_set() or self._stop.is_set()):
            self._step()
        self._teardown()

    def close(self) -> None:
        """Stop serving and close every socket. Idempotent."""
        self._stop.set()
        t = self._thread
        if t is not None and t is not threading.current_thread():
            t.join(timeout=5.0)
        self._thread = None
        if t is None:
            self._teardown()

    def __enter__(self) -> ArcosEmulator:
        return self.start()

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    # --- sockets ----------------------------------------------------------------------------------------

    def _bind(self) -> None:
        if self._sel is not None:
            raise ValueError("ArcosEmulator is already listening")
        sel = selectors.DefaultSelector()
        family = socket.AF_INET6 if ":" in self.host else socket.AF_INET
        bound: list[socket.socket] = []
        try:
            for r in self._robots:
                port = self.base_port + r.index if self.base_port else 0
                s = socket.socket(family, socket.SOCK_STREAM)
                bound.append(s)
                try:
                    s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                    s.bind((self.host, port))
                    s.listen(64)
                except OSError as e:
                    raise OSError(
                        e.errno,
                        f"ARCOS emulator robot {r.index}: cannot listen on {self.host}:{port}: {e.strerror}",
                    ) from None
                s.setblocking(False)
                r.listener, r.port = s, int(s.getsockname()[1])
                sel.register(s, selectors.EVENT_READ, r)
        except BaseException:
            for s in bound:
                s.close()
            sel.close()
            for r in self._robots:
                r.listener = None
            raise
        self._sel = sel

    def _teardown(self) -> None:
        with self._lock:
            now = time.monotonic()
            for r in self._robots:
                if r.conn is not None:
                    self._drop(r.conn, now, eof=False)
                if r.listener is not None:
                    r.listener.close()
                    r.listener = None
            for ref in self._refused:
                ref.sock.close()
            self._refused.clear()
            if self._sel is not None:
                self._sel.close()
                self._sel = None
            self._events.clear()

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                self._step()
        finally:
            self._teardown()

    def _step(self) -> None:
        sel = self._sel
        if sel is None:
            self._stop.set()
            return
        now = time.monotonic()
        due = min([self._events[0][0]] if self._events else [], default=math.inf)
        for r in self._robots:
            if r.conn is not None and r.conn.opened:
                due = min(due, r.conn.next_sip)
        ready = sel.select(max(0.0, min(_SELECT_MAX, due - now)))
        with self._lock:
            for key, mask in ready:
                data = key.data
                if isinstance(data, _Robot):
                    self._accept(data)
                elif isinstance(data, _Refused):
                    self._discard(data)
                elif isinstance(data, _Conn):
                    if mask & selectors.EVENT_READ:
                        self._read(data)
                    if mask & selectors.EVENT_WRITE and not data.closed:
                        self._flush(data)
            now = time.monotonic()
            self._expire_refused(now)
            while self._events and self._events[0][0] <= now:
                _, _, kind, conn, payload = heapq.heappop(self._events)
                if conn.closed:
                    continue
                if kind == "in" and isinstance(payload, c.Packet):
                    self._handle(conn, payload, now)
                elif isinstance(payload, bytes):
                    self._write(conn, payload)
            for r in self._robots:
                rc = r.conn
                if rc is not None and rc.opened and rc.next_sip <= now:
                    if rc.simstat_each:  # the SIMSTAT of a cycle comes just before its SIP
                        self._send(rc, self._simstat(rc, now), now)
                    rc.last_sip = now
                    if not self._send(rc, self._sip(r, now), now):
                        self._stats["dropped_sips"] += 1
                    self._stats["sips"] += 1
                    rc.next_sip += self.sip_period
                    if rc.next_sip <= now:
                        rc.next_sip = now + self.sip_period

    def _accept(self, r: _Robot) -> None:
        """Accept the connections waiting on robot ``r``'s port (a bounded number per pass)."""
        if r.listener is None or self._sel is None:
            raise RuntimeError(f"emulated robot {r.index}: accept before its port was bound")
        for _ in range(_ACCEPTS_PER_STEP):
            try:
                sock, addr = r.listener.accept()
            except OSError:  # none left (BlockingIOError) or one that vanished before it was accepted
                return
            sock.setblocking(False)
            now = time.monotonic()
            held = r.conn
            if held is not None and held.opened and now - held.last_packet <= HOLD:
                self._refuse(sock, r, held, now)
                continue
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            if held is not None:  # a new client replaces one that does not drive its robot
                self._stats["replaced"] += 1
                self._drop(held, now, eof=False)
            conn = _Conn(sock, r, peer=str(addr), last_packet=now)
            r.conn = conn
            if self.mode == "mobilesim":  # AMRISim resets odometry on every connect and disconnect
                self._reset_odometry(r, now)
            self._sel.register(sock, selectors.EVENT_READ, conn)
            self._stats["connections"] += 1

    def _refuse(self, sock: socket.socket, r: _Robot, held: _Conn, now: float) -> None:
        """Tell a second client, in one line, that robot ``r`` is being driven, and close its connection.

        The line goes out at once; the connection is kept for a moment with its write side shut, its
        input read and dropped, so that the line arrives before the close (closing a socket with unread
        input would reset the connection and could lose the line).
        """
        self._stats["refused"] += 1
        line = (
            f"formationlab robots: robot {r.index} on port {r.port} is being driven by another client"
            f" ({held.peer}); one client per robot\n"
        )
        try:
            sock.send(line.encode())
            sock.shutdown(socket.SHUT_WR)
        except OSError:
            sock.close()
            return
        if len(self._refused) >= _MAX_REFUSED or self._sel is None:
            sock.close()
            return
        ref = _Refused(sock, now + _REFUSED_LINGER)
        self._refused.append(ref)
        self._sel.register(sock, selectors.EVENT_READ, ref)

    def _discard(self, ref: _Refused) -> None:
        """Read and drop what a refused client sends (once per pass); close it when it closes."""
        data = _recv(ref.sock)
        if data is None:
            return
        if not data:
            ref.until = -math.inf
            self._expire_refused(time.monotonic())

    def _expire_refused(self, now: float) -> None:
        """Close the refused connections whose time is up."""
        if not self._refused:
            return
        keep = []
        for ref in self._refused:
            if ref.until > now:
                keep.append(ref)
                continue
            if self._sel is not None:
                with contextlib.suppress(KeyError, ValueError):
                    self._sel.unregister(ref.sock)
            ref.sock.close()
        self._refused = keep

    def _read(self, conn: _Conn) -> None:
        now = time.monotonic()
        data = _recv(conn.sock)
        if data is None:
            return
        if not data:
            self._drop(conn, now, eof=True)
            return
        conn.last_packet = now
        before = conn.reader.bad_packets, conn.reader.garbage_bytes
        packets = conn.reader.feed(data, now)
        self._stats["bad_packets"] += conn.reader.bad_packets - before[0]
        self._stats["garbage_bytes"] += conn.reader.garbage_bytes - before[1]
        rng = conn.robot.rng
        for pkt in packets:
            if self.loss and rng.random() < self.loss:
                self._stats["dropped_in"] += 1
                continue
            if self.latency:
                heapq.heappush(self._events, (now + self.latency, next(self._seq), "in", conn, pkt))
            else:
                self._handle(conn, pkt, now)

    def _send(self, conn: _Conn, packet: bytes, now: float) -> bool:
        """Send (or delay) one packet; False when the injected loss dropped it."""
        if self.loss and conn.robot.rng.random() < self.loss:
            self._stats["dropped_out"] += 1
            return False
        if self.latency:
            heapq.heappush(self._events, (now + self.latency, next(self._seq), "out", conn, packet))
        else:
            self._write(conn, packet)
        return True

    def _write(self, conn: _Conn, packet: bytes) -> None:
        if len(conn.out) > _MAX_BACKLOG:
            self._stats["skipped_sips"] += 1
            return
        conn.out += packet
        self._flush(conn)

    def _flush(self, conn: _Conn) -> None:
        try:
            n = conn.sock.send(conn.out)
            del conn.out[:n]
        except (BlockingIOError, InterruptedError):
            pass
        except OSError:
            self._drop(conn, time.monotonic(), eof=True)
            return
        want = bool(conn.out)
        if want != conn.writing and self._sel is not None:
            conn.writing = want
            events = selectors.EVENT_READ | (selectors.EVENT_WRITE if want else 0)
            self._sel.modify(conn.sock, events, conn)

    def _drop(self, conn: _Conn, now: float, *, eof: bool) -> None:
        """Close a connection and stop its robot (a vanished client must not leave a robot driving)."""
        if conn.closed:
            return
        conn.closed = True
        r = conn.robot
        if r.conn is conn:
            r.conn = None
        r.body.stop(now)
        r.body.enabled = False
        if self.mode == "mobilesim":
            self._reset_odometry(r, now)
        if eof:
            self._stats["eof_stops"] += 1
        if self._sel is not None:
            with contextlib.suppress(KeyError, ValueError):
                self._sel.unregister(conn.sock)
        conn.sock.close()

    # --- the robot ---------------------------------------------------------------------------------------

    def _reset_odometry(self, r: _Robot, now: float) -> None:
        """Odometry starts again at (0, 0, 0) where the robot stands."""
        r.body.advance(now)
        r.origin = (r.body.x, r.body.y, r.body.theta)

    def _simulator(self, conn: _Conn, pkt: c.Packet, now: float) -> None:
        """``SIM_SET_POSE`` and ``SIM_STAT``, as MobileSim and AMRISim answer them.

        ``SIM_SET_POSE`` puts the robot at the pose (whole mm, whole degrees) and keeps its odometry: the
        odometry origin moves with the robot, so that the SIPs go on from where they were.
        """
        r, body = conn.robot, conn.robot.body
        if pkt.id == c.SIM_SET_POSE:
            pose = c.decode_set_pose(pkt.data)
            if pose is None:
                self._stats["ignored"] += 1
                return
            for hook in self.on_move:
                hook()
            odometry = relative(r.origin, (body.x, body.y, body.theta))
            body.x, body.y = pose[0] / 1000.0, pose[1] / 1000.0
            body.theta = math.remainder(math.radians(pose[2]), math.tau)
            r.origin = compose((body.x, body.y, body.theta), _inverse(odometry))
            for hook in self.on_move:
                hook()
            return
        arg = c.decode_int_arg(pkt.data)
        if arg is None or arg == 1:
            self._send(conn, self._simstat(conn, now), now)
        elif arg in (0, 2):
            conn.simstat_each = arg == 2
        else:
            self._stats["ignored"] += 1

    def _simstat(self, conn: _Conn, now: float) -> bytes:
        """The SIMSTAT packet of ``conn``'s robot now: its true pose in whole mm and whole degrees."""
        b = conn.robot.body
        b.advance(now)
        last = now - conn.last_sip if math.isfinite(conn.last_sip) else self.sip_period
        step = round(self.sip_period * 1000)
        stat = c.SimStat(
            sim_interval=step,
            real_interval=step,
            last_interval=max(0, min(65535, round(last * 1000))),
            x=round(b.x * 1000.0),
            y=round(b.y * 1000.0),
            th=round(math.degrees(math.remainder(b.theta, math.tau))),
        )
        return c.encode_simstat(stat)

    def _handle(self, conn: _Conn, pkt: c.Packet, now: float) -> None:
        r = conn.robot
        body = r.body
        arg = c.decode_int_arg(pkt.data)
        self._stats["commands"] += 1
        body.advance(now)
        if conn.opened:
            body.last_command = now  # every command feeds the watchdog (PULSE exists only for that)
        cid = pkt.id
        if cid in (c.SIM_SET_POSE, c.SIM_STAT):
            self._simulator(conn, pkt, now)
            return
        if cid == c.SYNC0:
            if not conn.opened:
                self._send(conn, c.frame(c.SYNC0), now)
        elif cid == c.SYNC1 and arg is None:
            self._send(conn, c.frame(c.SYNC1), now)
        elif cid == c.OPEN:
            if not conn.opened:
                conn.opened = True
                conn.next_sip = now
        elif cid == c.SYNC2 and arg is None:
            p = r.params
            self._send(conn, c.encode_sync2(r.reported or r.name, p.robot_type, p.subtype), now)
        elif cid == c.CLOSE:
            conn.opened = False
            conn.next_sip = math.inf
            body.stop(now)
            body.enabled = False
        elif arg is None and cid not in (c.STOP, c.SETO, c.CONFIG):
            self._stats["ignored"] += 1
        elif cid == c.ENABLE:
            body.enabled = bool(arg)
        elif cid == c.VEL:
            body.command((arg or 0) / 1000.0, body.omega_cmd, now)
            self.command_log.append((r.index, now))
        elif cid in (c.RVEL, c.ROTATE):
            body.command(body.v_cmd, math.radians(arg or 0), now)
        elif cid == c.VEL2:
            left, right = c.split_vel2(arg or 0)
            lv, rv = left * r.params.vel2_divisor, right * r.params.vel2_divisor
            body.command((lv + rv) / 2000.0, (rv - lv) / 2.0 * r.params.diff_conv, now)
        elif cid == c.STOP:
            body.stop(now)
        elif cid == c.SETV and arg is not None and arg > 0:
            body.v_max = min(arg, r.params.max_vel) / 1000.0
        elif cid == c.SETRV and arg is not None and arg > 0:
            body.omega_max = math.radians(min(arg, r.params.max_rot_vel))
        elif cid == c.SETA and arg:
            if arg > 0:
                body.accel = arg / 1000.0
            else:
                r.decel = -arg / 1000.0  # recorded only: the emulated robot brakes at its accel
        elif cid == c.SETRA and arg:
            if arg > 0:
                body.rot_accel = math.radians(arg)
            else:
                r.rot_decel = math.radians(-arg)
        elif cid == c.SETO:
            r.origin = (body.x, body.y, body.theta)
        elif cid == c.CONFIG:
            self._send(conn, c.encode_config(self._config(r)), now)
        else:
            self._stats["ignored"] += 1

    def _config(self, r: _Robot) -> c.ConfigPacket:
        p, b = r.params, r.body
        if self.mode == "mobilesim":
            return _mobilesim_config(r.reported or r.name, round(self.sip_period * 1000))
        return c.ConfigPacket(
            robot_type=p.robot_type,
            subtype=p.subtype,
            serial_number="EMU",
            rot_vel_top=round(p.max_rot_vel),
            trans_vel_top=round(p.max_vel),
            rot_accel_top=round(p.rot_accel * 3),
            trans_accel_top=round(p.accel * 3),
            pwm_max=1000,
            name=r.name,
            sip_cycle=max(1, min(255, round(self.sip_period * 1000))),
            watchdog=min(65535, round(self.watchdog * 1000)),
            rot_vel_max=round(math.degrees(b.omega_max)),
            trans_vel_max=round(b.v_max * 1000),
            rot_accel=round(math.degrees(b.rot_accel)),
            rot_decel=round(math.degrees(b.rot_accel)),
            trans_accel=round(b.accel * 1000),
            trans_decel=round(b.accel * 1000),
            firmware_version="formationlab-emulator",
        )

    def _sip(self, r: _Robot, now: float) -> bytes:
        b, p = r.body, r.params
        b.advance(now)
        x, y, th = relative(r.origin, (b.x, b.y, b.theta))
        if self.noise:
            dx, dy, dth = r.rng.normal(0.0, self.noise, 3)
            x, y, th = x + dx, y + dy, math.atan2(math.sin(th + dth), math.cos(th + dth))
        v_mm = b.v * 1000.0
        half = b.omega / p.diff_conv
        th_raw = round(th / p.angle_conv)

        def s16(value: float) -> int:
            return max(-32768, min(32767, round(value)))

        sip = c.Sip(
            x=round(x * 1000.0 / p.dist_conv) & 0x7FFF,
            y=round(y * 1000.0 / p.dist_conv) & 0x7FFF,
            th=s16(th_raw),
            left_vel=s16((v_mm - half) / p.vel_conv),
            right_vel=s16((v_mm + half) / p.vel_conv),
            battery=130,
            control=s16(th_raw),
            flags=1 if b.enabled else 0,
            moving=b.moving,
            analog=(0, 0, 0, 0),
            battery_x10=130,
            charge_state=0,
            rot_vel=s16(math.degrees(b.omega) * 10.0),
            fault_flags=0,
        )
        return c.encode_sip(sip)


def _inverse(p: tuple[float, float, float]) -> tuple[float, float, float]:
    """The pose ``q`` with ``p ⊕ q = 0``."""
    c_, s_ = math.cos(p[2]), math.sin(p[2])
    return (-c_ * p[0] - s_ * p[1], s_ * p[0] - c_ * p[1], -p[2])


def _mobilesim_config(name: str, sip_ms: int) -> c.ConfigPacket:
    """The configuration packet every AMRISim robot sends, whatever its model (as measured)."""
    cfg = _MOBILESIM_CONFIG
    return c.ConfigPacket(
        robot_type="Pioneer",
        subtype="p3dx",
        serial_number="SIM",
        rot_vel_top=cfg["rot_vel_max"],
        trans_vel_top=cfg["trans_vel_max"],
        rot_accel_top=round(PARAMS["p3dx"].rot_accel),
        trans_accel_top=cfg["trans_accel"],
        pwm_max=1000,
        name=name,
        sip_cycle=max(1, min(255, sip_ms)),
        watchdog=cfg["watchdog_ms"],
        rot_vel_max=cfg["rot_vel_max"],
        trans_vel_max=cfg["trans_vel_max"],
        rot_accel=round(PARAMS["p3dx"].rot_accel),
        rot_decel=round(PARAMS["p3dx"].rot_accel),
        trans_accel=cfg["trans_accel"],
        trans_decel=cfg["trans_accel"],
        firmware_version="formationlab-emulator (mobilesim)",
    )


def _recv(sock: socket.socket) -> bytes | None:
    """What a non-blocking socket holds: None when nothing is there yet, ``b""`` when it closed or failed."""
    try:
        return sock.recv(_READ_MAX)
    except (BlockingIOError, InterruptedError):
        return None
    except OSError:
        return b""
