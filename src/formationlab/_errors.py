"""Errors that name the parameters of the function they come from, as a Python caller wrote them.

A library error about an argument names the parameter (``out_dir = runs/x: ...``, ``executor="dask":
needs ...``), never a command-line flag the caller did not type. :func:`naming` builds such an error from
text and :class:`Param` parts and keeps the parts, so that the command line can print the same message
with its own flag names (``--out``, ``--executor dask``; its table is ``formationlab.cli._common.FLAGS``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TypeVar

__all__ = ["Param", "message_parts", "naming"]

E = TypeVar("E", bound=BaseException)
_PARTS = "_formationlab_message_parts"


@dataclass(frozen=True)
class Param:
    """A parameter named in an error message, with the value that matters where one does.

    ``Param("out_dir")`` reads ``out_dir``; ``Param("executor", "dask")`` reads ``executor="dask"`` and
    ``Param("force", True)`` reads ``force=True``.
    """

    name: str
    value: str | bool | None = None

    def __str__(self) -> str:
        if self.value is None:
            return self.name
        return f'{self.name}="{self.value}"' if isinstance(self.value, str) else f"{self.name}={self.value!r}"


def naming(cls: type[E], *parts: str | Param) -> E:
    """``cls(message)``, the message joined from ``parts``, which the error keeps for the command line."""
    exc = cls("".join(map(str, parts)))
    setattr(exc, _PARTS, parts)
    return exc


def message_parts(exc: BaseException) -> tuple[str | Param, ...] | None:
    """The parts :func:`naming` built ``exc``'s message from; None for any other error."""
    parts = getattr(exc, _PARTS, None)
    return parts if isinstance(parts, tuple) else None
