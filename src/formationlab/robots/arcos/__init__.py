"""The ARCOS link (Pioneer / AmigoBot robots over TCP or serial) and its emulator.

The protocol is the one ARIA/AriaCoda speaks to ARCOS firmware and to MobileSim: :mod:`.codec` holds its
bytes, :mod:`.params` the per-subtype units, :mod:`.link` the client (:class:`ArcosLink`) and
:mod:`.emulator` a server that moves emulated robots (:class:`ArcosEmulator`). Only the serial transport
needs an optional package (pyserial, imported when a serial address is opened); TCP uses the standard
library. The link is the ``arcos`` entry of ``LINKS`` (``robots/links.py``).

A robot model is one ``RobotParams`` row (its ARIA conversion factors and limits) in ``PARAMS`` of
:mod:`.params`; a command or packet of the protocol is encoded and decoded in :mod:`.codec`.
tests/robots/arcos/ checks the bytes (test_codec.py) and the link against the emulator (test_link.py).
"""

from __future__ import annotations

from formationlab.robots.arcos.emulator import ArcosEmulator
from formationlab.robots.arcos.link import ArcosLink

__all__ = ["ArcosEmulator", "ArcosLink"]
