"""The console examples of README.md and docs/*.md: every one parses, names things that exist, and the
commands of the README and of docs/tutorial.md run, in order, as a user would type them."""

import contextlib
import io
import json
import re
import shlex
from pathlib import Path

import pytest

from formationlab.cli import build_parser, main
from formationlab.scenarios import builtin_names, load_scenario

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
CONSOLE = re.compile(r"```console\n(.*?)```", re.DOTALL)

#: Commands of the README not run here, and why (each still parses, and its scenario loads).
NOT_RUN = {
    "compare": "minutes of runs (tests/experiments/test_compare.py runs compare)",
    "sweep": "needs the user's sweep.toml (tests/experiments/test_sweep.py runs sweeps)",
    "drive": "needs robots or an emulator (tests/robots/)",
    "robots": "serves until Ctrl-C (tests/robots/)",
}
#: Commands of the README that take minutes here (swarm runs of 220 s; PSO tuning at every step; 10,000
#: vehicles for 12 minutes), that read what a command of NOT_RUN wrote, or that the next command repeats
#: (``run fig5.8c --animate``).
SKIPPED = {
    "run narrow-passage",
    "run fig5.3 --set tuning=literal",
    "show runs/sweep-sweep",
    "run fig5.8c",
    "run swarm-10k --no-plots",
}


def _commands(page):
    """``(line, argv, redirect)`` of every ``$ formationlab ...`` line in the page's console blocks."""
    out = []
    for block in CONSOLE.findall(page.read_text(encoding="utf-8")):
        for line in block.splitlines():
            if not line.startswith("$ formationlab"):
                continue
            words = shlex.split(line[2:], comments=True)
            if words and words[-1] == "&":
                words = words[:-1]
            redirect = None
            if ">" in words:
                k = words.index(">")
                redirect, words = words[k + 1], words[:k]
            out.append((line, words[1:], redirect))
    return out


ALL = [pytest.param(c, id=f"{p.name}:{c[0][2:60]}") for p in PAGES for c in _commands(p)]


@pytest.mark.parametrize("command", ALL)
def test_every_documented_command_parses_and_names_what_exists(command):
    line, argv, _ = command
    args = build_parser().parse_args(argv)  # a stale flag or a renamed command fails here
    name = getattr(args, "scenario", None) or getattr(args, "name", None)
    start = getattr(args, "start", None)
    for scen in (name, start):
        if scen and not scen.endswith(".toml") and "/" not in scen:
            assert scen in builtin_names(), f"{line}: no built-in {scen!r}"
            load_scenario(scen)


def test_the_documented_commands_can_fail():
    """The parse check is not vacuous: a renamed flag or scenario is caught."""
    with pytest.raises(Exception, match=r"unrecognized arguments|invalid choice"):
        build_parser().parse_args(["run", "fig5.1a", "--t-finale", "3"])
    assert "fig5.1" not in builtin_names()


def _run(line, argv, redirect, capsys):
    """Run one documented command as the shell would (``> FILE`` included); returns its stdout."""
    if redirect is not None:
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            code = main(argv)
        Path(redirect).write_text(buf.getvalue(), encoding="utf-8")
    else:
        code = main(argv)
    out, err = capsys.readouterr()
    assert code in (0, 1), f"{line}: exit {code}: {err}"  # 1: a claim failed under --check
    assert "Traceback" not in err
    return out


@pytest.mark.slow  # every README command in order, about 30 s
def test_the_readme_commands_run_in_order(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("COLUMNS", "80")
    ran = []
    for line, argv, redirect in _commands(ROOT / "README.md"):
        if argv[0] in NOT_RUN or " ".join(argv) in SKIPPED:
            continue
        if argv[0] == "animate" and "mp4" in argv:
            pytest.importorskip("imageio_ffmpeg", reason="MP4 needs the [viz] extra")
        _run(line, argv, redirect, capsys)
        ran.append(argv[0])
    assert {"list", "run", "show", "plot", "export", "animate", "pso-stability"} <= set(ran)
    assert Path("runs/ml/summary.json").is_file()
    assert Path("runs/fig5.8c-s1/animation.gif").is_file()


TUTORIAL = ROOT / "docs" / "tutorial.md"
DIFF = re.compile(r"```diff\n(.*?)```", re.DOTALL)


def _tutorial_not_run(argv):
    """Why a command of the tutorial is not run here (None: it is run)."""
    if argv[0] == "robots":
        return "serves until stopped (a background emulator; tests/robots/ run it)"
    if argv[0] == "drive" and "arcos" in argv:
        return "needs that emulator (examples/drive_emulated_robots.py drives one, tests/test_examples.py)"
    return None


def _tutorial_edits():
    """``(context, [(old, new), ...])`` of each diff block of the tutorial: the edits it tells the reader."""
    out = []
    for block in DIFF.findall(TUTORIAL.read_text(encoding="utf-8")):
        lines = block.splitlines()
        minus = [s[1:] for s in lines if s.startswith("-")]
        plus = [s[1:] for s in lines if s.startswith("+")]
        out.append(([s[1:] for s in lines if s.startswith(" ")], list(zip(minus, plus, strict=True))))
    return out


def _edit(path, context, pairs):
    """Apply the tutorial's edit to ``path``: each old line is there exactly once and becomes the new one."""
    lines = Path(path).read_text(encoding="utf-8").splitlines()
    for c in context:
        assert c in lines, f"{path}: the tutorial's context line {c!r} is not in the exported file"
    for old, new in pairs:
        assert lines.count(old) == 1, f"{path}: the tutorial's line {old!r} is there {lines.count(old)} times"
        lines[lines.index(old)] = new
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")


@pytest.mark.slow
def test_the_tutorial_commands_run_in_order(tmp_path, monkeypatch, capsys):
    """docs/tutorial.md as a reader follows it: its commands in order, its file edit between them, and the
    numbers its text quotes are those of the runs."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("COLUMNS", "100")
    edits = _tutorial_edits()
    assert edits, "the tutorial shows no edit"
    ran, skipped = [], []
    for line, argv, redirect in _commands(TUTORIAL):
        why = _tutorial_not_run(argv)
        if why is not None:
            skipped.append((argv[0], why))
            continue
        _run(line, argv, redirect, capsys)
        ran.append(argv[0])
        if redirect is not None and argv[0] == "export":
            for context, pairs in edits:
                _edit(redirect, context, pairs)
    assert ran == ["list", "run", "run", "animate", "export", "run", "compare", "drive"]
    assert [s[0] for s in skipped] == ["robots", "drive"]
    for name in ("first/trajectories.png", "first/errors.png", "swarm/distance.png", "swarm/animation.html"):
        assert Path("runs", name).is_file(), name
    text = TUTORIAL.read_text(encoding="utf-8")
    first = json.loads(Path("runs/first/summary.json").read_text(encoding="utf-8"))
    mine = json.loads(Path("runs/mine/summary.json").read_text(encoding="utf-8"))
    assert load_scenario("mine.toml").lam[0] == 1.0  # the edit took
    assert mine["settle_time"] < first["settle_time"]  # and did what the text says
    for s in (first, mine):
        quoted = f"{s['settle_time']:.3g} s"
        assert quoted in text, f"the tutorial does not quote settle_time {quoted}"
    rows = json.loads(Path("runs/compare-mine/compare.json").read_text(encoding="utf-8"))
    assert len(rows["runs"]) == 6
    live = json.loads(Path("runs/live/summary.json").read_text(encoding="utf-8"))
    assert live["live"]["status"] == "done"
