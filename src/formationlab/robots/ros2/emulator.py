"""An emulator of ROS 2 robots behind ``rmw_zenohd``: one Zenoh router that is also every robot's driver.

``Ros2Emulator(N)`` opens a Zenoh session in router mode listening on the endpoint, so that a
:class:`~formationlab.robots.ros2.link.Ros2Link` (or any ``rmw_zenoh`` node) connects to it as to
``rmw_zenohd``. Each robot ``<ns>`` reads ``geometry_msgs/msg/Twist`` from ``/<ns>/cmd_vel``, moves as an
:class:`~formationlab.robots.kinematics.EmulatedRobot` and publishes ``nav_msgs/msg/Odometry`` on
``/<ns>/odom`` at ``odom_rate``: its pose relative to its start pose (frame ``odom``, child ``base_link``),
its body-frame speeds, and the time of the measurement in the header.

Faults on purpose: ``latency`` delays every odometry publication and the application of every command;
``loss`` drops each command and each odometry message with that probability; ``noise`` adds Gaussian
noise to the reported pose. With ``pose_topic`` the emulator also publishes every robot's true world pose
as ``geometry_msgs/msg/PoseStamped`` in frame ``map`` (no loss, no noise), as motion capture would.
All randomness comes from per-robot generators spawned from ``SeedSequence(seed)``.
"""

from __future__ import annotations

import contextlib
import heapq
import itertools
import math
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from formationlab._typing import FloatArray
from formationlab.robots.kinematics import EmulatedRobot
from formationlab.robots.link import LinkError, relative, require_extra
from formationlab.robots.ros2.messages import (
    ODOMETRY,
    POSE_STAMPED,
    TWIST,
    Attachment,
    check_name,
    decode_attachment,
    decode_twist,
    encode_attachment,
    encode_odometry,
    encode_pose_stamped,
    entity_token,
    gid,
    node_token,
    topic_key,
    topic_name,
    typestore,
)
from formationlab.robots.ros2.messages import pose_topic as _pose_topic
from formationlab.robots.ros2.session import DEFAULT_ENDPOINT, make_config, undeclare

if TYPE_CHECKING:
    from formationlab.robots.links import EmulatorOptions

__all__ = ["Ros2Emulator"]

_WHAT = "formationlab robots --link ros2"
#: One publication: (publisher, its GID, payload).
_Put = tuple[Any, bytes, bytes]


def _robots_given(
    count: int, namespaces: Sequence[str] | None, starts: FloatArray | Sequence[Sequence[float]] | None
) -> tuple[int, list[str], FloatArray]:
    """The emulator's robot count, namespaces and start poses, checked.

    The namespaces default to ``robot0``, ``robot1``, ...; the start poses to a column at x = 0, one metre
    apart.
    """
    if int(count) < 1:
        raise ValueError(f"count {count!r}: the emulator needs at least one robot")
    n = int(count)
    ns = [f"robot{i}" for i in range(n)] if namespaces is None else list(namespaces)
    if len(ns) != n:
        raise ValueError(f"{len(ns)} namespaces given for count {n}")
    norm = [check_name(s, "robot namespace", allow_root=True) for s in ns]
    if len(set(norm)) != n:
        raise ValueError(f"namespaces {ns!r} repeat one: each robot needs its own")
    st = np.column_stack([np.zeros(n), np.arange(n, dtype=float), np.zeros(n)]) if starts is None else starts
    start = np.asarray(st, dtype=float)
    if start.shape != (n, 3) or not np.all(np.isfinite(start)):
        raise ValueError(f"starts of shape {start.shape}: ({n}, 3) finite world poses expected")
    return n, ns, start


class Ros2Emulator:
    """``count`` emulated ROS 2 robots behind an emulated ``rmw_zenohd``.

    Parameters
    ----------
    count : int
        Number of robots.
    endpoint : str
        Where the router listens (clients connect there).
    namespaces : sequence of str, optional
        The robots' namespaces (default ``robot0`` … ``robot<count-1>``).
    starts : array_like, shape (count, 3), optional
        World start poses ``(x, y, theta)`` (default: a column at ``x = 0``, 1 m apart in ``y``).
    odom_rate : float
        Odometry messages per second and robot.
    latency : float
        Seconds by which every odometry publication and every command's application is delayed.
    loss : float
        Probability in ``[0, 1)`` that a command or an odometry message is dropped.
    noise : float
        Standard deviation of the Gaussian noise on the reported pose (metres on x and y, radians on
        the heading).
    watchdog : float
        Seconds without ``cmd_vel`` after which a robot brakes to a stop (0: never).
    v_max, omega_max, accel, rot_accel : float
        The robots' limits [m/s, rad/s, m/s², rad/s²].
    pose_topic : str, optional
        Also publish the true world poses on this topic (a template with ``{ns}`` or a relative name).
    domain_id : int
        The ROS 2 domain id.
    seed : int, optional
        Seed of the loss and noise streams.
    """

    @classmethod
    def from_options(cls, count: int, options: EmulatorOptions) -> Ros2Emulator:
        """``formationlab robots --link ros2``: ``count`` robots behind the router at ``--zenoh``."""
        return cls(count, endpoint=options.zenoh, **options.common)

    def __init__(
        self,
        count: int,
        *,
        endpoint: str = DEFAULT_ENDPOINT,
        namespaces: Sequence[str] | None = None,
        starts: FloatArray | Sequence[Sequence[float]] | None = None,
        odom_rate: float = 50.0,
        latency: float = 0.0,
        loss: float = 0.0,
        noise: float = 0.0,
        watchdog: float = 0.5,
        v_max: float = 0.5,
        omega_max: float = 2.0,
        accel: float = 1.0,
        rot_accel: float = 3.0,
        pose_topic: str | None = None,
        domain_id: int = 0,
        seed: int | None = None,
    ) -> None:
        n, ns, start = _robots_given(count, namespaces, starts)
        for name, val, ok, allowed in (
            ("odom_rate", odom_rate, odom_rate > 0, "> 0 Hz"),
            ("latency", latency, latency >= 0, ">= 0 s"),
            ("loss", loss, 0 <= loss < 1, "in [0, 1)"),
            ("noise", noise, noise >= 0, ">= 0"),
            ("v_max", v_max, v_max > 0, "> 0 m/s"),
            ("omega_max", omega_max, omega_max > 0, "> 0 rad/s"),
            ("accel", accel, accel > 0, "> 0 m/s²"),
            ("rot_accel", rot_accel, rot_accel > 0, "> 0 rad/s²"),
        ):
            if not (math.isfinite(val) and ok):
                raise ValueError(f"emulator {name} = {val!r}: allowed is {allowed}")
        require_extra("zenoh", _WHAT)
        typestore()
        make_config(endpoint, router=True)  # a bad endpoint fails now
        self.endpoint = endpoint
        self.domain_id = int(domain_id)
        self.namespaces = tuple(ns)
        self.starts = start
        self.odom_rate = float(odom_rate)
        self.latency = float(latency)
        self.loss = float(loss)
        self.noise = float(noise)
        self.cmd_topics = tuple(topic_name(s, "cmd_vel") for s in ns)
        self.odom_topics = tuple(topic_name(s, "odom") for s in ns)
        self.pose_topics = None if pose_topic is None else tuple(_pose_topic(s, pose_topic) for s in ns)
        now = time.monotonic()
        self.robots = [
            EmulatedRobot(
                float(start[i, 0]),
                float(start[i, 1]),
                float(start[i, 2]),
                v_max=v_max,
                omega_max=omega_max,
                accel=accel,
                rot_accel=rot_accel,
                watchdog=watchdog,
                now=now,
            )
            for i in range(n)
        ]
        self._init_state(n, seed)

    def _init_state(self, n: int, seed: int | None) -> None:
        """The random streams, the event queue, the counters and the (not yet opened) session."""
        # two streams per robot: commands (loss) and odometry (loss, noise), each drawn in one thread's order
        streams = [s.spawn(2) for s in np.random.SeedSequence(seed).spawn(n)]
        self._cmd_rng = [np.random.default_rng(c) for c, _ in streams]
        self._odom_rng = [np.random.default_rng(o) for _, o in streams]
        self._lock = threading.Lock()
        self._wake = threading.Condition(self._lock)
        self._events: list[tuple[float, int, Callable[[], None] | None, list[_Put]]] = []
        self._order = itertools.count()
        self._counts = dict.fromkeys(
            (
                "commands",
                "commands_dropped",
                "bad_packets",
                "odom_published",
                "odom_dropped",
                "poses_published",
            ),
            0,
        )
        #: per command: (robot, sequence number, time.monotonic() applied, delay [s] since the sender's stamp)
        self.command_log: deque[tuple[int, int, float, float]] = deque(maxlen=100_000)
        self._session: Any = None
        self._entities: list[Any] = []
        self._odom_pubs: list[tuple[Any, bytes]] = []  # (publisher, GID)
        self._pose_pubs: list[tuple[Any, bytes]] = []
        self._seq: dict[bytes, int] = {}
        self._thread: threading.Thread | None = None
        self._stopping = False
        self._closed = threading.Event()

    # --- life cycle ----------------------------------------------------------------------------------

    def start(self) -> Ros2Emulator:
        """Listen on the endpoint and start the robots; :class:`LinkError` naming it when that fails."""
        if self._session is not None:
            return self
        zenoh = require_extra("zenoh", _WHAT)
        try:
            self._session = zenoh.open(make_config(self.endpoint, router=True))
        except Exception:  # zenoh.ZError: address in use, or not this machine's
            raise LinkError(
                f"the ROS 2 emulator cannot listen on {self.endpoint}: the port is in use or the address "
                "is not this machine's"
            ) from None
        self._closed.clear()
        zid = str(self._session.zid())
        now = time.monotonic()
        with self._lock:
            for r in self.robots:
                r.now = max(r.now, now)
        ids = itertools.count()
        for i, ns in enumerate(self.namespaces):
            nid = next(ids)
            norm = check_name(ns, "robot namespace", allow_root=True)
            self._entities.append(self._token(node_token(self.domain_id, zid, nid, "emulated_robot", norm)))
            sid, pid = next(ids), next(ids)
            self._entities.append(
                self._session.declare_subscriber(
                    topic_key(self.domain_id, self.cmd_topics[i], TWIST, any_hash=True), self._on_command(i)
                )
            )
            self._entities.append(
                self._token(
                    entity_token(
                        self.domain_id,
                        zid,
                        nid,
                        sid,
                        "MS",
                        "emulated_robot",
                        self.cmd_topics[i],
                        TWIST,
                        namespace=norm,
                    )
                )
            )
            self._odom_pubs.append((self._publisher(zenoh, self.odom_topics[i], ODOMETRY), gid(zid, pid)))
            self._entities.append(
                self._token(
                    entity_token(
                        self.domain_id,
                        zid,
                        nid,
                        pid,
                        "MP",
                        "emulated_robot",
                        self.odom_topics[i],
                        ODOMETRY,
                        namespace=norm,
                    )
                )
            )
            if self.pose_topics is not None:
                self._pose_pubs.append(
                    (self._publisher(zenoh, self.pose_topics[i], POSE_STAMPED), gid(zid, next(ids)))
                )
        self._stopping = False
        self._thread = threading.Thread(target=self._loop, name="ros2-emulator", daemon=True)
        self._thread.start()
        return self

    def _token(self, key: str) -> Any:
        return self._session.liveliness().declare_token(key)

    def _publisher(self, zenoh: Any, topic: str, typename: str) -> Any:
        return self._session.declare_publisher(
            topic_key(self.domain_id, topic, typename), encoding=zenoh.Encoding.APPLICATION_CDR
        )

    def close(self) -> None:
        """Stop the thread, undeclare everything and close the router. Idempotent; never raises."""
        with self._wake:
            self._stopping = True
            self._wake.notify_all()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        session, self._session = self._session, None
        undeclare(self._entities + [p for p, _ in self._odom_pubs + self._pose_pubs])
        self._entities, self._odom_pubs, self._pose_pubs = [], [], []
        if session is not None:
            with contextlib.suppress(Exception):  # already closed
                session.close()
        self._closed.set()

    def run_until(self, event: threading.Event) -> None:
        """Serve until ``event`` is set (or the emulator is closed), then close."""
        self.start()
        try:
            while not event.wait(0.1):
                if self._closed.is_set():
                    break
        finally:
            self.close()

    def __enter__(self) -> Ros2Emulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- state ---------------------------------------------------------------------------------------

    def truth(self, now: float | None = None) -> FloatArray:
        """Every robot's true world pose ``(x, y, theta)`` at ``now`` (default: the present), shape (N, 3)."""
        t = time.monotonic() if now is None else now
        with self._lock:
            for r in self.robots:
                r.advance(t)
            return np.array([[r.x, r.y, r.theta] for r in self.robots])

    def truth_odom(self, now: float | None = None) -> FloatArray:
        """Every robot's true pose relative to its start pose (what a perfect odometry reports)."""
        world = self.truth(now)
        return np.array([relative(tuple(self.starts[i]), tuple(world[i])) for i in range(len(self.robots))])

    @property
    def stats(self) -> dict[str, int]:
        """The emulator's counters.

        ``commands`` (applied), ``commands_dropped``, ``bad_packets`` (malformed Twists, ignored),
        ``odom_published``, ``odom_dropped``, ``poses_published``, ``watchdog_stops``.
        """
        with self._lock:
            out = dict(self._counts)
            out["watchdog_stops"] = sum(r.watchdog_stops for r in self.robots)
        return out

    # --- inside: commands ----------------------------------------------------------------------------

    def _on_command(self, i: int) -> Callable[[Any], None]:
        def on_sample(sample: Any) -> None:
            try:
                v, w = decode_twist(bytes(sample.payload.to_bytes()))
                att = sample.attachment
                sent = decode_attachment(bytes(att.to_bytes())) if att is not None else None
            except Exception:  # malformed Twist or attachment: counted, ignored
                with self._lock:
                    self._counts["bad_packets"] += 1
                return
            with self._wake:
                if self.loss > 0 and self._cmd_rng[i].random() < self.loss:
                    self._counts["commands_dropped"] += 1
                    return
                if self.latency > 0:
                    self._schedule(time.monotonic() + self.latency, lambda: self._apply(i, v, w, sent), [])
                else:
                    self._apply(i, v, w, sent)

        return on_sample

    def _apply(self, i: int, v: float, w: float, sent: Attachment | None) -> None:
        """Apply a command now (the lock is held)."""
        now = time.monotonic()
        self.robots[i].command(v, w, now)
        self._counts["commands"] += 1
        if sent is None:
            self.command_log.append((i, -1, now, math.nan))
        else:
            self.command_log.append((i, sent.seq, now, 1e-9 * (time.time_ns() - sent.stamp_ns)))

    def _schedule(self, at: float, action: Callable[[], None] | None, puts: list[_Put]) -> None:
        """At ``at``, run ``action`` (with the lock) and publish ``puts`` (without it), in the thread."""
        heapq.heappush(self._events, (at, next(self._order), action, puts))
        self._wake.notify_all()

    # --- inside: the thread --------------------------------------------------------------------------

    def _loop(self) -> None:
        period = 1.0 / self.odom_rate
        next_tick = time.monotonic()
        while True:
            puts: list[_Put] = []
            with self._wake:
                while not self._stopping:
                    now = time.monotonic()
                    due = min(next_tick, self._events[0][0] if self._events else math.inf)
                    if due <= now:
                        break
                    self._wake.wait(due - now)
                if self._stopping:
                    return
                now = time.monotonic()
                while self._events and self._events[0][0] <= now:
                    _, _, action, later = heapq.heappop(self._events)
                    if action is not None:
                        action()
                    puts += later
                if next_tick <= now:
                    measured = self._measure(now)
                    if self.latency > 0:
                        self._schedule(now + self.latency, None, measured)
                    else:
                        puts += measured
                    next_tick += period
                    if next_tick < now:  # fell behind: skip ticks rather than burst
                        next_tick = now + period
            self._put_all(puts)

    def _measure(self, now: float) -> list[_Put]:
        """Every robot's odometry (and true pose) at ``now``, encoded (the lock is held)."""
        stamp = time.time()
        out: list[_Put] = []
        for i, r in enumerate(self.robots):
            r.advance(now)
            if self._pose_pubs:
                out.append((*self._pose_pubs[i], encode_pose_stamped(r.x, r.y, r.theta, stamp)))
                self._counts["poses_published"] += 1
            rng = self._odom_rng[i]
            if self.loss > 0 and rng.random() < self.loss:
                self._counts["odom_dropped"] += 1
                continue
            x, y, th = relative(tuple(self.starts[i]), (r.x, r.y, r.theta))
            if self.noise > 0:
                dx, dy, dth = rng.normal(0.0, self.noise, 3)
                x, y, th = x + dx, y + dy, math.atan2(math.sin(th + dth), math.cos(th + dth))
            out.append((*self._odom_pubs[i], encode_odometry(x, y, th, r.v, r.omega, stamp)))
            self._counts["odom_published"] += 1
        return out

    def _put_all(self, puts: list[_Put]) -> None:
        """Publish (without the lock: only this thread publishes, so the sequence numbers need none)."""
        for pub, g, payload in puts:
            seq = self._seq[g] = self._seq.get(g, 0) + 1
            try:
                pub.put(payload, attachment=encode_attachment(Attachment(seq, time.time_ns(), g)))
            except Exception:  # the session is closing
                return
