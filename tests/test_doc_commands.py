"""The console examples of README.md and docs/*.md: every one parses, names things that exist, and the
README's own commands run, in order, as a user would type them."""

import contextlib
import io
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


def test_the_readme_commands_run_in_order(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("COLUMNS", "80")
    ran = []
    for line, argv, redirect in _commands(ROOT / "README.md"):
        if argv[0] in NOT_RUN or " ".join(argv) in SKIPPED:
            continue
        if argv[0] == "animate" and "mp4" in argv:
            pytest.importorskip("imageio_ffmpeg", reason="MP4 needs the [viz] extra")
        if redirect is not None:
            buf = io.StringIO()
            with contextlib.redirect_stdout(buf):
                code = main(argv)
            Path(redirect).write_text(buf.getvalue(), encoding="utf-8")
        else:
            code = main(argv)
        err = capsys.readouterr().err
        assert code in (0, 1), f"{line}: exit {code}: {err}"  # 1: a claim failed under --check
        assert "Traceback" not in err
        ran.append(argv[0])
    assert {"list", "run", "show", "plot", "export", "animate", "pso-stability"} <= set(ran)
    assert Path("runs/ml/summary.json").is_file()
    assert Path("runs/fig5.8c-s1/animation.gif").is_file()
