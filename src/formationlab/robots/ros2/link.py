"""The ROS 2 link: drive robots through ``rmw_zenoh`` with a plain Zenoh session (no ROS 2 install).

Each robot is a ROS 2 namespace ``<ns>``: the link publishes ``geometry_msgs/msg/Twist`` on
``/<ns>/cmd_vel`` and reads ``nav_msgs/msg/Odometry`` from ``/<ns>/odom``, through one Zenoh client session
connected only to the router's endpoint (``rmw_zenohd``, ``tcp/127.0.0.1:7447`` by default). It declares
the liveliness tokens of its node, publishers and subscribers, so that ``ros2 node list`` and ``ros2 topic
info`` show it.

:class:`PoseStampedSource` reads an external pose source (motion capture) that publishes
``geometry_msgs/msg/PoseStamped`` in a shared ``map`` frame. ``Ros2Link.pose_source(topic)`` makes one on
the link's own session (one connection, one node); a stand-alone one opens its own session.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from formationlab._typing import FloatArray
from formationlab.robots.link import LinkError, PoseSample, RobotLimits, require_extra
from formationlab.robots.ros2.messages import (
    DEFAULT_NODE,
    ODOMETRY,
    POSE_STAMPED,
    TWIST,
    Attachment,
    NonFinite,
    check_name,
    decode_odometry,
    decode_pose_stamped,
    encode_attachment,
    encode_twist,
    gid,
    pose_topic,
    topic_key,
    topic_name,
    typestore,
)
from formationlab.robots.ros2.session import DEFAULT_ENDPOINT, Node, undeclare

if TYPE_CHECKING:
    from formationlab.robots.links import LinkOptions

__all__ = ["DEFAULT_LIMITS", "PoseStampedSource", "Ros2Link"]

#: The limits a ROS 2 robot is assumed to have (ROS 2 has no standard way to ask a robot for them).
DEFAULT_LIMITS = RobotLimits(v_max=1.0, omega_max=2.0)
_WHAT = "--link ros2"


def _namespaces(namespaces: Sequence[str]) -> tuple[str, ...]:
    if isinstance(namespaces, str):
        namespaces = [namespaces]
    names = tuple(namespaces)
    if not names:
        raise LinkError("--link ros2 needs at least one robot namespace")
    seen: set[str] = set()
    for ns in names:
        norm = check_name(ns, "robot namespace", allow_root=True)
        if norm in seen:
            raise LinkError(f"robot namespace {ns!r} is given twice: each robot needs its own namespace")
        seen.add(norm)
    return names


def _missing(names: Sequence[str], topics: Sequence[str], kind: str, timeout: float, endpoint: str) -> str:
    shown = ", ".join(f"{n!r} ({t})" for n, t in list(zip(names, topics, strict=True))[:5])
    more = f" and {len(names) - 5} more" if len(names) > 5 else ""
    which = "robot" if len(names) == 1 else "robots"
    return f"no {kind} from {which} {shown}{more} within {timeout:g} s through the Zenoh router at {endpoint}"


def _declare_and_wait(
    declare: Callable[[], None],
    receiver: _Receiver,
    close: Callable[[], None],
    deadline: float,
    names: Sequence[str],
    topics: Sequence[str],
    kind: str,
    timeout: float,
    endpoint: str,
) -> None:
    """Declare the subscriptions, then wait for every robot's first sample; on any failure ``close`` first.

    :class:`LinkError` names the robots still silent at ``deadline`` (``kind``: "odometry", "pose").
    """
    try:
        declare()
        silent = receiver.wait_all(deadline)
    except BaseException:
        close()
        raise
    if silent:
        close()
        raise LinkError(
            _missing([names[i] for i in silent], [topics[i] for i in silent], kind, timeout, endpoint)
        )


class _Receiver:
    """The newest sample per robot on one topic each, decoded in Zenoh's callback threads."""

    def __init__(self, n: int, decode: Callable[[bytes], PoseSample], topics: Sequence[str]) -> None:
        self._decode = decode
        self._cond = threading.Condition()
        self.latest: list[PoseSample | None] = [None] * n
        self.topics = tuple(topics)
        #: per robot, the first well-formed report that cannot be true (a non-finite pose); "" while none
        self.faults = [""] * n
        self.received = 0
        self.bad = 0

    def callback(self, i: int) -> Callable[[Any], None]:
        def on_sample(sample: Any) -> None:
            try:
                pose = self._decode(bytes(sample.payload.to_bytes()))
            except NonFinite as exc:  # well formed but impossible: the robot's reports are not to be trusted
                with self._cond:
                    self.bad += 1
                    self.faults[i] = self.faults[i] or f"reported a {exc} on {self.topics[i]}"
                return
            except Exception:  # bad CDR, wrong length, a zero quaternion: count it, keep the last good one
                with self._cond:
                    self.bad += 1
                return
            with self._cond:
                self.latest[i] = pose
                self.received += 1
                self._cond.notify_all()

        return on_sample

    def wait_all(self, deadline: float) -> list[int]:
        """Wait until every robot has reported or ``deadline`` passes; the indices still silent."""
        with self._cond:
            while True:
                silent = [i for i, p in enumerate(self.latest) if p is None]
                left = deadline - time.monotonic()
                if not silent or left <= 0:
                    return silent
                self._cond.wait(min(left, 0.05))

    def snapshot(self) -> list[PoseSample | None]:
        with self._cond:
            return list(self.latest)

    def reset(self) -> None:
        with self._cond:
            self.latest = [None] * len(self.latest)
            self.faults = [""] * len(self.latest)

    def fault_list(self) -> list[str]:
        with self._cond:
            return list(self.faults)


def _odom_sample(raw: bytes) -> PoseSample:
    r = decode_odometry(raw)
    return PoseSample(r.x, r.y, r.yaw, r.v, r.omega, received=time.monotonic(), stamp=r.stamp)


def _pose_sample(raw: bytes) -> PoseSample:
    r = decode_pose_stamped(raw)
    return PoseSample(r.x, r.y, r.yaw, received=time.monotonic(), stamp=r.stamp)


class Ros2Link:
    """A :class:`~formationlab.robots.link.Link` to ROS 2 robots, one namespace each, over ``rmw_zenoh``.

    Parameters
    ----------
    namespaces : sequence of str
        One ROS 2 namespace per robot (``robot1`` or ``/robot1``; ``/`` for a robot without one).
    endpoint : str
        The Zenoh router to connect to (the only one: scouting is off).
    domain_id : int
        The ROS 2 domain id (``ROS_DOMAIN_ID``).
    node : str
        The node name this link shows to ROS 2 tools.
    limits : RobotLimits or sequence of RobotLimits, optional
        The robots' limits, one for all or one per robot (default :data:`DEFAULT_LIMITS`).

    Raises
    ------
    LinkError
        A namespace, the node name or the endpoint is not valid, or ``zenoh``/``rosbags`` is missing.
    """

    kind = "ros2"

    @classmethod
    def from_options(cls, options: LinkOptions) -> Ros2Link:
        """``--link ros2``: the namespaces of ``--robots`` through ``--zenoh`` in ``--domain``.

        Every robot gets the ``--robot-limits`` (:mod:`formationlab.robots.links`).
        """
        limits = None if options.limits is None else [options.limits] * len(options.robots)
        return cls(list(options.robots), endpoint=options.zenoh, domain_id=options.domain, limits=limits)

    def __init__(
        self,
        namespaces: Sequence[str],
        *,
        endpoint: str = DEFAULT_ENDPOINT,
        domain_id: int = 0,
        node: str = DEFAULT_NODE,
        limits: RobotLimits | Sequence[RobotLimits] | None = None,
    ) -> None:
        self.names = _namespaces(namespaces)
        n = len(self.names)
        if not 0 <= int(domain_id) <= 232:
            raise LinkError(f"ROS 2 domain id {domain_id!r} is out of range: allowed are 0..232")
        if "/" in node:
            raise LinkError(f"ROS 2 node name {node!r} is not valid: it may not contain '/'")
        check_name(node, "ROS 2 node name")
        require_extra("rosbags", _WHAT)
        typestore()
        self.endpoint = endpoint
        self.domain_id = int(domain_id)
        self._node = Node(endpoint, self.domain_id, node)
        if limits is None:
            limits = DEFAULT_LIMITS
        if isinstance(limits, RobotLimits):
            self._limits = [limits] * n
        else:
            self._limits = list(limits)
            if len(self._limits) != n:
                raise LinkError(f"{len(self._limits)} robot limits given for {n} robot namespaces")
        self.cmd_topics = tuple(topic_name(ns, "cmd_vel") for ns in self.names)
        self.odom_topics = tuple(topic_name(ns, "odom") for ns in self.names)
        self._odom = _Receiver(n, _odom_sample, self.odom_topics)
        self._pubs: list[Any] = []
        self._gids: list[bytes] = []
        self._seq = [0] * n
        self._entities: list[Any] = []
        self._send_lock = threading.Lock()
        self._open = False
        self._sent = 0
        self._send_errors = 0

    # --- Link ----------------------------------------------------------------------------------------

    def open(self, timeout: float) -> None:
        """Connect to the router and wait for every robot's first odometry, ``timeout`` s in all.

        Raises
        ------
        LinkError
            No router at the endpoint, or a robot sent no odometry within ``timeout`` (named).
        """
        if self._open:
            return
        deadline = time.monotonic() + timeout
        self._node.acquire(timeout)
        self._open = True
        _declare_and_wait(
            self._declare,
            self._odom,
            self.close,
            deadline,
            self.names,
            self.odom_topics,
            "odometry",
            timeout,
            self.endpoint,
        )

    def _declare(self) -> None:
        node, session = self._node, self._node.session
        zenoh = require_extra("zenoh", _WHAT)
        self._odom.reset()
        for i, (cmd, odom) in enumerate(zip(self.cmd_topics, self.odom_topics, strict=True)):
            eid = node.new_entity()
            self._pubs.append(
                session.declare_publisher(
                    topic_key(self.domain_id, cmd, TWIST),
                    encoding=zenoh.Encoding.APPLICATION_CDR,
                    # batched, not express: express samples each take a slot of the transmit queue, and
                    # bursts of one Twist per robot then drop many of them on a busy machine
                )
            )
            self._gids.append(gid(node.zid, eid))
            self._entities.append(node.entity_token(eid, "MP", cmd, TWIST))
            sid = node.new_entity()
            self._entities.append(
                session.declare_subscriber(
                    topic_key(self.domain_id, odom, ODOMETRY, any_hash=True), self._odom.callback(i)
                )
            )
            self._entities.append(node.entity_token(sid, "MS", odom, ODOMETRY))

    def latest(self) -> list[PoseSample | None]:
        """The newest odometry of every robot: pose in its ``odom`` frame, body-frame speeds, header stamp."""
        return self._odom.snapshot()

    def faults(self) -> list[str]:
        """Per robot, the first odometry that cannot be true (a non-finite pose), ``""`` while none came.

        ``drive`` stops every robot on one (status ``implausible``); the link itself keeps the last good pose.
        """
        return self._odom.fault_list()

    def limits(self) -> list[RobotLimits]:
        """The limits given to the constructor (ROS 2 does not report them)."""
        return list(self._limits)

    def send(self, commands: FloatArray) -> None:
        """Publish one Twist ``(linear.x, angular.z) = (v, omega)`` per robot; shape ``(N, 2)``."""
        cmd = np.asarray(commands, dtype=float)
        if cmd.shape != (len(self.names), 2):
            raise ValueError(f"commands of shape {cmd.shape} for {len(self.names)} robots: (N, 2) expected")
        if not self._open:
            raise LinkError(f"the ROS 2 link to {self.endpoint} is not open")
        with self._send_lock:
            for i, (v, w) in enumerate(cmd.tolist()):
                if not (math.isfinite(v) and math.isfinite(w)):
                    v, w = 0.0, 0.0
                try:
                    self._publish(i, encode_twist(v, w))
                except Exception:  # zenoh.ZError: the session is gone
                    self._send_errors += 1
                    raise LinkError(
                        f"cannot send to robot {self.names[i]!r} through the Zenoh router at {self.endpoint}"
                    ) from None

    def _publish(self, i: int, payload: bytes) -> None:
        self._seq[i] += 1
        att = encode_attachment(Attachment(self._seq[i], time.time_ns(), self._gids[i]))
        self._pubs[i].put(payload, attachment=att)
        self._sent += 1

    def stop(self) -> None:
        """Publish a zero Twist to every robot. Never raises."""
        if not self._open:
            return
        zero = encode_twist(0.0, 0.0)
        with self._send_lock:
            for i in range(len(self._pubs)):
                try:
                    self._publish(i, zero)
                except Exception:  # a closed session: the robots' watchdogs stop them
                    self._send_errors += 1

    def close(self) -> None:
        """Stop the robots, undeclare everything and close the session. Idempotent; never raises."""
        if not self._open:
            return
        self.stop()
        self._open = False
        undeclare(self._pubs + self._entities)
        self._pubs, self._entities, self._gids = [], [], []
        self._node.release()

    def stats(self) -> dict[str, int]:
        """``received`` (good odometry), ``bad_packets`` (malformed, ignored), ``sent``, ``send_errors``."""
        return {
            "received": self._odom.received,
            "bad_packets": self._odom.bad,
            "sent": self._sent,
            "send_errors": self._send_errors,
        }

    def pose_source(self, topic: str) -> PoseStampedSource:
        """A :class:`PoseStampedSource` for these robots on this link's session and node."""
        return PoseStampedSource(
            self.names, topic, endpoint=self.endpoint, domain_id=self.domain_id, _node=self._node
        )

    def __enter__(self) -> Ros2Link:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class PoseStampedSource:
    """A :class:`~formationlab.robots.link.PoseSource` reading ``geometry_msgs/msg/PoseStamped`` per robot.

    Parameters
    ----------
    namespaces : sequence of str
        The robots' namespaces (the same order as the link's).
    topic : str
        The pose topic: a template with ``{ns}`` (``/mocap/{ns}/pose``) or a name relative to each
        namespace (``pose`` → ``/<ns>/pose``).
    endpoint, domain_id
        As for :class:`Ros2Link`; a stand-alone source opens its own session (node ``formationlab_poses``).

    Notes
    -----
    The poses are in the source's shared frame (``map``); ``latest()`` gives ``v``/``omega`` as NaN.
    """

    def __init__(
        self,
        namespaces: Sequence[str],
        topic: str,
        *,
        endpoint: str = DEFAULT_ENDPOINT,
        domain_id: int = 0,
        _node: Node | None = None,
    ) -> None:
        self.names = _namespaces(namespaces)
        require_extra("rosbags", _WHAT)
        typestore()
        self.endpoint = endpoint
        self.domain_id = int(domain_id)
        self.topics = tuple(pose_topic(ns, topic) for ns in self.names)
        self._node = _node if _node is not None else Node(endpoint, self.domain_id, "formationlab_poses")
        self._poses = _Receiver(len(self.names), _pose_sample, self.topics)
        self._entities: list[Any] = []
        self._open = False

    def open(self, timeout: float) -> None:
        """Subscribe and wait for every robot's first pose; :class:`LinkError` naming the silent ones."""
        if self._open:
            return
        deadline = time.monotonic() + timeout
        self._node.acquire(timeout)
        self._open = True

        def declare() -> None:
            self._poses.reset()
            for i, t in enumerate(self.topics):
                sid = self._node.new_entity()
                self._entities.append(
                    self._node.session.declare_subscriber(
                        topic_key(self.domain_id, t, POSE_STAMPED, any_hash=True), self._poses.callback(i)
                    )
                )
                self._entities.append(self._node.entity_token(sid, "MS", t, POSE_STAMPED))

        _declare_and_wait(
            declare,
            self._poses,
            self.close,
            deadline,
            self.names,
            self.topics,
            "pose",
            timeout,
            self.endpoint,
        )

    def latest(self) -> list[PoseSample | None]:
        """The newest pose of every robot in the source's frame."""
        return self._poses.snapshot()

    def stats(self) -> dict[str, int]:
        """``received`` and ``bad_packets`` (malformed, ignored)."""
        return {"received": self._poses.received, "bad_packets": self._poses.bad}

    def faults(self) -> list[str]:
        """Per robot, the first pose that cannot be true (not finite), ``""`` while none came."""
        return self._poses.fault_list()

    def close(self) -> None:
        """Undeclare the subscribers; the session closes with its last user. Idempotent; never raises."""
        if not self._open:
            return
        self._open = False
        undeclare(self._entities)
        self._entities = []
        self._node.release()

    def __enter__(self) -> PoseStampedSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
