"""The table of robot links (robots/links.py) is the one list: the CLI's choices and options come from it,
every entry names classes that build themselves from the options, and the session builds what it names."""

import importlib
import re
import subprocess
import sys

import numpy as np
import pytest

from formationlab.cli import build_parser
from formationlab.robots import LINKS, LinkOptions
from formationlab.robots.link import Link, RobotLimits
from formationlab.robots.links import emulated, link_kind, with_option
from formationlab.robots.session import make_emulator, make_link, make_pose_source


def _subparser(name):
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    return sub.choices[name]


def _choices(name):
    link = next(a for a in _subparser(name)._actions if a.dest == "link")
    return tuple(link.choices)


def _options(name):
    return {s for a in _subparser(name)._actions for s in a.option_strings}


def _load(path):
    module, _, name = path.partition(":")
    return getattr(importlib.import_module(module), name)


def test_the_command_line_takes_its_choices_from_the_table():
    assert _choices("drive") == tuple(k.name for k in LINKS) == ("arcos", "ros2", "local")
    assert _choices("robots") == emulated() == ("arcos", "ros2")


@pytest.mark.parametrize("entry", LINKS, ids=[k.name for k in LINKS])
def test_every_entry_names_classes_that_build_themselves(entry):
    cls = _load(entry.link)
    assert cls.kind == entry.name
    assert callable(cls.from_options)
    for method in ("open", "latest", "send", "stop", "close"):
        assert callable(getattr(cls, method)), f"{entry.name}: {method}"
    if entry.emulator is not None:
        assert callable(_load(entry.emulator).from_options)
        assert entry.where
    assert set(entry.options) <= _options("drive"), entry.name
    assert set(entry.emulator_options) <= _options("robots"), entry.name
    assert (entry.extra is None) == (not entry.packages)
    assert link_kind(entry.name) is entry


def test_the_option_help_names_the_links_that_read_it():
    assert with_option("--robot-limits") == ("ros2", "local")
    assert with_option("--port", emulator=True) == ("arcos",)
    baud = next(a for a in _subparser("drive")._actions if "--baud" in a.option_strings)
    assert baud.help == "serial baud rate (arcos)"


def test_make_link_builds_what_the_entry_names():
    arcos = make_link("arcos", ["127.0.0.1:8101", "127.0.0.1:8102"], baud=19200)
    assert type(arcos).__name__ == "ArcosLink"
    assert arcos.names == ("127.0.0.1:8101", "127.0.0.1:8102")
    ros = make_link("ros2", ["r0", "r1"], zenoh="tcp/127.0.0.1:1", domain=3, limits=RobotLimits(0.4, 1.0))
    assert type(ros).__name__ == "Ros2Link"
    assert ros.kind == "ros2"
    local = make_link("local", [], starts=np.zeros((2, 3)), limits=RobotLimits(0.3, 1.0))
    assert isinstance(local, Link)
    assert local.names == ("local0", "local1")
    built = link_kind("local").make(LinkOptions((), starts=np.zeros((1, 3))))
    assert built.names == ("local0",)


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: make_link("serialbus", ["a"]), r"^--link = 'serialbus': allowed arcos, ros2, local$"),
        (lambda: make_link("local", ["a"]), r"^--link local: the robots' start poses are needed$"),
        (lambda: make_emulator("local", 2), r"^--link = 'local': the emulator speaks arcos or ros2$"),
        (lambda: make_emulator("arcos", 2, port=65535), r"^--port = 65535: robots use ports 65535..65536"),
        (
            lambda: make_emulator("arcos", 3, subtypes=("p3dx", "amigo")),
            r"^--subtypes: give one subtype or 3",
        ),
        (
            lambda: make_pose_source(make_link("local", [], starts=np.zeros((1, 3))), "/mocap/{ns}"),
            r"^--pose-topic = '/mocap/\{ns\}': only with --link ros2$",
        ),
    ],
    ids=["unknown", "local-without-starts", "no-emulator", "port", "subtypes", "pose-topic"],
)
def test_wrong_choices_keep_their_one_line(call, message):
    """The command line's line, with its flags; a Python caller reads the parameter's name instead."""
    from formationlab.cli._common import flagged

    with pytest.raises(ValueError, match=r"\S") as info:
        call()
    assert re.match(message, flagged(info.value))
    if "pose-topic" not in message and "emulator speaks" not in message:  # not robots/session.py's own
        assert not str(info.value).startswith("--")  # the library names the parameter (link, port, ...)


def test_the_table_is_read_without_numpy():
    code = "import sys\nfrom formationlab.robots.links import LINKS\nprint('numpy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_only_the_table_and_the_links_name_a_link():
    import ast
    from pathlib import Path

    import formationlab.robots.links as links

    src = Path(links.__file__).resolve().parents[1]
    own = {src / "robots" / "links.py", src / "robots" / "local.py"}
    named = [
        f"{path.relative_to(src)}:{node.lineno}"
        for path in sorted(src.rglob("*.py"))
        if path not in own and not {"arcos", "ros2"} & set(path.relative_to(src).parts)
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8")))
        if isinstance(node, ast.Constant) and node.value in ("arcos", "ros2")
    ]
    assert named == []
