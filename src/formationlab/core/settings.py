"""Declared settings: a table's fields (name, type, default, range, doc) and its cross-field rules as data.

A :class:`Table` is the one declaration of a group of settings (a scenario file's ``[swarm]`` table, for
example): the scenario reader reads a file's table from it, the parameter dataclass takes its defaults
from it (:meth:`Table.defaults`), and docs/scenarios.md's field table is rendered from it. Its entries are
read in order: a :class:`Setting` reads one field, a :class:`Rule` checks the fields read before it, so
a message always names the first problem in the table's order.
"""

from __future__ import annotations

import dataclasses
import typing
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Literal

__all__ = [
    "MAX_COORDINATE",
    "MAX_SPACING",
    "MAX_SPEED",
    "MAX_TURN_RATE",
    "PRESETS",
    "REQUIRED",
    "Preset",
    "Rule",
    "Setting",
    "Table",
    "choices_of",
    "literal_values",
    "one_of",
]

#: Largest speed [m/s] and turn rate [rad/s] a scenario may give (mobile robots, with a wide margin).
MAX_SPEED = 100.0
MAX_TURN_RATE = 100.0
#: Largest formation spacing [m].
MAX_SPACING = 1e4
#: Largest coordinate [m] (and heading [rad]) accepted in a scenario file.
MAX_COORDINATE = 1e6

#: A scenario's top-level ``preset``: which defaults its declared tables get. ``"extended"`` (the default):
#: every field's :attr:`Setting.default`, the best measured settings; ``"chapter"``: the chapter's value
#: where a field has one (:attr:`Setting.chapter`), which the figure built-ins keep.
Preset = Literal["extended", "chapter"]
PRESETS: tuple[str, ...] = ("extended", "chapter")


class _Required:
    """The default of a field that must be given."""

    def __repr__(self) -> str:
        return "REQUIRED"


#: Default of a setting without one: the field is required.
REQUIRED: Any = _Required()


def choices_of(kind: Any) -> tuple[str, ...] | None:
    """The values of a ``Literal[...]`` type, in their written order; ``None`` for any other type."""
    if typing.get_origin(kind) is Literal:
        return tuple(str(c) for c in typing.get_args(kind))
    return None


def literal_values(kind: Any) -> tuple[str, ...]:
    """The values of a ``Literal[...]`` type, in their written order.

    >>> literal_values(Literal["turn-rate", "bicycle"])
    ('turn-rate', 'bicycle')
    """
    values = choices_of(kind)
    if values is None:
        raise TypeError(f"{kind!r} is not a Literal type")
    return values


def one_of(values: tuple[str, ...]) -> Any:
    """The ``Literal[...]`` type of ``values``: a :class:`Setting`'s kind for choices listed elsewhere.

    >>> literal_values(one_of(("line", "custom")))
    ('line', 'custom')
    """
    return Literal.__getitem__(tuple(values))


@dataclass(frozen=True)
class Setting:
    """One field of a table.

    Attributes
    ----------
    name : str
        The key in the file and the attribute of the parameter dataclass.
    kind : type
        ``float``, ``int``, ``bool``, ``str``, a ``Literal[...]`` (the allowed strings, in the order the
        messages list them) or ``list`` (``length`` numbers).
    default : object
        The value when the field is absent (:data:`REQUIRED`: it must be given); a callable is called
        with the values read before it (``[bounds] v_min``: ``-v_max``).
    doc : str
        One line saying what it is, with its unit; a number's messages quote it, ``must be > 0 (doc)``.
    gt, ge, le : float, optional
        Bounds of a number (``le`` also of an integer); every number is also within +-1e9.
    allow_inf : bool
        A number may be ``inf`` (or ``-inf``).
    length : int
        The number of entries of a ``list``.
    note : str
        Markdown for the docs table only (links, where it applies).
    shown : str
        The default as the docs table shows it (``pi/3`` as a formula), when not its plain value.
    chapter : object
        The default under ``preset = "chapter"`` where it differs from ``default`` (the chapter's value);
        ``REQUIRED`` (not given): the same as ``default``.
    class_default : object
        The default of the parameter dataclass where it keeps another (the chapter's) value; the file's
        default is ``default``. ``REQUIRED`` (not given): the same as ``default``.
    read : callable, optional
        For a field whose shape depends on other fields or tables (``N - 1`` follower poses): reads and
        checks it, ``read(table_reader, setting, values) -> value``, instead of ``kind``; ``shape`` then
        names its type in the docs.
    shape : str
        The docs' type of a field with ``read``.
    """

    name: str
    kind: Any
    default: Any = REQUIRED
    doc: str = ""
    gt: float | None = None
    ge: float | None = None
    le: float | None = None
    allow_inf: bool = False
    length: int = 0
    note: str = ""
    shown: str = ""
    chapter: Any = REQUIRED
    class_default: Any = REQUIRED
    read: Callable[..., Any] | None = None
    shape: str = ""

    @property
    def allowed(self) -> tuple[str, ...] | None:
        """The allowed strings (the values of the ``Literal`` type), ``None`` for other kinds."""
        return choices_of(self.kind)

    def default_for(self, preset: str) -> Any:
        """The file's default under ``preset`` (:data:`PRESETS`)."""
        return self.chapter if preset == "chapter" and self.chapter is not REQUIRED else self.default

    @property
    def default_for_class(self) -> Any:
        """The parameter dataclass's default."""
        return self.default if self.class_default is REQUIRED else self.class_default


@dataclass(frozen=True)
class Rule:
    """A condition on a table's fields that their ranges cannot say, checked when the reader reaches it.

    A relation between fields (``v_min < v_max``) or a bound with its own message (``|w| <= 10``).

    Attributes
    ----------
    name : str
        A short name that says what it keeps (``"bicycle-steering-angle"``).
    field : str
        The field the message names (its value is shown).
    broken : callable
        ``broken(values) -> bool``: whether the values read so far (a mapping by field name) break it.
    allowed : str or callable
        What is allowed, the end of the message ``FILE: TABLE.FIELD = VALUE: ALLOWED``; ``{name}`` parts
        are filled from the values (``"must be >= dt = {dt:g}"``). A callable ``allowed(values) -> str``
        writes a message the values alone do not hold (a package to install); ``doc`` then says the rule.
    uses : tuple of str
        The fields it reads (besides ``field``): a parameter dataclass checks it only when it has them all.
    doc : str
        The rule in one line for the docs (default: ``allowed``).
    shown : callable, optional
        ``shown(values)``: the value the message shows, where the rule is on a value derived from the
        field's (the swarm's start region as scaled); default: the field's value.
    """

    name: str
    field: str
    broken: Callable[[Mapping[str, Any]], bool]
    allowed: str | Callable[[Mapping[str, Any]], str]
    uses: tuple[str, ...] = ()
    doc: str = ""
    shown: Callable[[Mapping[str, Any]], Any] | None = None

    def value(self, values: Mapping[str, Any]) -> Any:
        """The value the message shows: the field's, or :attr:`shown`'s."""
        return values[self.field] if self.shown is None else self.shown(values)

    def message(self, values: Mapping[str, Any]) -> str:
        """``allowed`` with the values filled in."""
        if callable(self.allowed):
            return self.allowed(values)
        return self.allowed.format(**values)

    def check(self, values: Mapping[str, Any]) -> None:
        """Raise ``ValueError("field = value: allowed")`` when the values break the rule (for dataclasses)."""
        if self.broken(values):
            raise ValueError(f"{self.field} = {self.value(values)!r}: {self.message(values)}")


@dataclass(frozen=True)
class Table:
    """The declaration of one table: its settings and rules, in the order they are read and checked."""

    name: str
    entries: tuple[Setting | Rule, ...]

    @property
    def settings(self) -> tuple[Setting, ...]:
        """The fields, in order."""
        return tuple(e for e in self.entries if isinstance(e, Setting))

    @property
    def rules(self) -> tuple[Rule, ...]:
        """The cross-field rules, in order."""
        return tuple(e for e in self.entries if isinstance(e, Rule))

    def __getitem__(self, name: str) -> Setting:
        for s in self.settings:
            if s.name == name:
                return s
        raise KeyError(name)

    def defaults(self, *, for_class: bool = False) -> dict[str, Any]:
        """Each field's default by name; ``for_class``: the dataclass's (:attr:`Setting.class_default`)."""
        return {s.name: s.default_for_class if for_class else s.default for s in self.settings}

    def for_preset(self, preset: str) -> Table:
        """The table with each field's default under ``preset`` (:meth:`Setting.default_for`)."""
        entries = tuple(
            dataclasses.replace(e, default=e.default_for(preset)) if isinstance(e, Setting) else e
            for e in self.entries
        )
        return Table(self.name, entries)

    def check(self, values: Mapping[str, Any]) -> None:
        """Check every rule whose fields ``values`` holds, raising ``ValueError`` for the first broken one."""
        for rule in self.rules:
            if all(k in values for k in (rule.field, *rule.uses)):
                rule.check(values)
