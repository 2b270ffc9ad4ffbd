"""One Zenoh session shared by a node's entities: its configuration, opening, ids and liveliness tokens.

A client session (the link, the pose source) connects only to the given endpoint; a router session (the
emulator, standing in for ``rmw_zenohd``) listens only on it. Multicast and gossip scouting are off in
both, so nothing leaves the endpoint's interface (loopback by default).
"""

from __future__ import annotations

import contextlib
import json
import threading
from typing import Any

from formationlab.robots.link import LinkError, require_extra
from formationlab.robots.ros2.messages import entity_token, node_token

__all__ = ["DEFAULT_ENDPOINT", "Node", "make_config"]

#: Where ``rmw_zenohd`` listens by default (the loopback form, so nothing leaves the machine).
DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
_WHAT = "--link ros2"


def make_config(endpoint: str, *, router: bool, timeout: float = 0.0) -> Any:
    """A ``zenoh.Config``: client connecting to ``endpoint`` (retrying for ``timeout`` s) or router on it.

    Raises :class:`LinkError` naming the endpoint when Zenoh does not accept it.
    """
    zenoh = require_extra("zenoh", _WHAT)
    conf = zenoh.Config()
    try:
        if router:
            conf.insert_json5("mode", '"router"')
            conf.insert_json5("listen/endpoints", json.dumps([endpoint]))
            conf.insert_json5("scouting/delay", "0")  # a router waits 500 ms for peers by default
        else:
            conf.insert_json5("mode", '"client"')
            conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
            conf.insert_json5("connect/timeout_ms", str(max(1, round(1000 * timeout))))
        conf.insert_json5("scouting/multicast/enabled", "false")
        conf.insert_json5("scouting/gossip/enabled", "false")
        conf.insert_json5("transport/shared_memory/enabled", "false")
    except Exception:  # zenoh.ZError: the endpoint does not parse
        raise LinkError(
            f"Zenoh endpoint {endpoint!r} is not valid: allowed is <protocol>/<address>:<port>, "
            "e.g. tcp/127.0.0.1:7447"
        ) from None
    return conf


class Node:
    """A ROS 2 node on one Zenoh session in client mode, opened by the first user and closed by the last.

    Parameters
    ----------
    endpoint : str
        The router's endpoint (checked here: a bad one raises :class:`LinkError`).
    domain_id : int
        The ROS 2 domain (the first part of every key expression).
    name : str
        The node's name in its liveliness token.
    """

    def __init__(self, endpoint: str, domain_id: int, name: str) -> None:
        make_config(endpoint, router=False)  # validates the endpoint now, and that zenoh is there
        self.endpoint = endpoint
        self.domain_id = int(domain_id)
        self.name = name
        self.session: Any = None
        self.zid = ""
        self.node_id = 0
        self._users = 0
        self._next_id = 0
        self._tokens: list[Any] = []
        self._lock = threading.Lock()

    def acquire(self, timeout: float) -> None:
        """Open the session (first user) or count one more user; :class:`LinkError` when no router answers."""
        with self._lock:
            if self._users == 0:
                zenoh = require_extra("zenoh", _WHAT)
                try:
                    self.session = zenoh.open(make_config(self.endpoint, router=False, timeout=timeout))
                except Exception:  # zenoh.ZError: nothing listens there
                    raise LinkError(
                        f"no Zenoh router answered at {self.endpoint} within {timeout:g} s "
                        "(is rmw_zenohd, or `formationlab robots --link ros2`, running there?)"
                    ) from None
                self.zid = str(self.session.zid())
                self.node_id = self._new_id()
                self._tokens = [self.token(node_token(self.domain_id, self.zid, self.node_id, self.name))]
            self._users += 1

    def release(self) -> None:
        """One user less; the last one undeclares the node's token and closes the session. Never raises."""
        with self._lock:
            if self._users == 0:
                return
            self._users -= 1
            if self._users > 0:
                return
            session, self.session = self.session, None
            tokens, self._tokens = self._tokens, []
        undeclare(tokens)
        with contextlib.suppress(Exception):  # a session the router dropped
            session.close()

    def _new_id(self) -> int:
        self._next_id += 1
        return self._next_id - 1

    def new_entity(self) -> int:
        """A fresh entity id (one counter hands out node and entity ids, as in rmw_zenoh)."""
        with self._lock:
            return self._new_id()

    def token(self, key: str) -> Any:
        """Declare a liveliness token on the session."""
        return self.session.liveliness().declare_token(key)

    def entity_token(self, entity_id: int, kind: str, topic: str, typename: str) -> Any:
        """Declare the ``MP``/``MS`` liveliness token of one of the node's publishers or subscribers."""
        return self.token(
            entity_token(self.domain_id, self.zid, self.node_id, entity_id, kind, self.name, topic, typename)
        )


def undeclare(entities: list[Any]) -> None:
    """Undeclare Zenoh entities (publishers, subscribers, tokens); never raises."""
    for e in entities:
        with contextlib.suppress(Exception):  # already undeclared with its closed session
            e.undeclare()
