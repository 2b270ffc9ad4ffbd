"""The command line's manners: verdict-true claim values, tables that fit 80 columns, suggestions, usage."""

import io
import json
import re
from pathlib import Path

import pytest
from rich.console import Console

from formationlab.cli import main
from formationlab.cli._common import SHORT_HEADERS, _fitted_table, _ProgressBar, claim_value
from formationlab.experiments.compare import LEADER_FOLLOWER_COLUMNS, SWARM_COLUMNS
from formationlab.sim.loop import Progress


@pytest.mark.parametrize(
    ("value", "compare", "threshold", "shown"),
    [
        (0.99996, "<", 1.0, "0.99996"),  # passes: must not read "1 | < 1"
        (1.00001, "<", 1.0, "1.00001"),  # fails: must not read "1 | < 1" either
        (0.90000001, ">", 0.9, "0.90000001"),
        (0.3989123, "<", 1.0, "0.3989"),  # far from the threshold: four digits
        (2.554e-05, "<", 0.05, "2.554e-05"),
        (1.0, "<", 1.0, "1"),  # equal really is equal (and fails)
        (None, "<", 1.0, "n/a"),
    ],
)
def test_claim_values_show_their_verdict(value, compare, threshold, shown):
    assert claim_value(value, compare, threshold) == shown


def _render(table, width):
    buf = io.StringIO()
    Console(file=buf, width=width, color_system=None).print(table)
    return buf.getvalue()


SWARM_ROWS = [
    ['swarm.assignment="nearest"', "0/10", "n/a", "42.2", "1.11", "0/10", "7.51", "1", "2", "25/40"],
    ['swarm.assignment="hungarian"', "10/10", "45.0", "42.1", "0.000837", "0/10", "7.89", "1", "0", "40/40"],
]
LF_ROWS = [
    ["tuning.mode=fixed", "10/10", "5.9", "40.0", "0.0496", "0", "0", "30/30"],
    ["tuning.mode=one-step", "10/10", "4.1", "31.2", "0.0312", "0", "12", "30/30"],
]


@pytest.mark.parametrize(
    ("columns", "rows"), [(SWARM_COLUMNS, SWARM_ROWS), (LEADER_FOLLOWER_COLUMNS, LF_ROWS)]
)
def test_compare_tables_fit_80_columns_and_cut_no_cell(columns, rows):
    headers = [h for h, _ in columns]
    text = _render(_fitted_table("a title", headers, rows, width=80), 80)
    assert max(len(line) for line in text.splitlines()) <= 80, text
    assert "…" not in text
    body = text.split("\n\n")[0]
    for row in rows:  # every value whole, on one line; the variants told apart by what differs
        value = row[0].split("=", 1)[1]
        line = next(line for line in body.splitlines() if line.strip().startswith(value))
        for cell in row[1:]:
            assert re.search(rf"(^|\s){re.escape(cell)}(\s|$)", line), (cell, line)
    assert rows[0][0].split("=")[0] in text  # the common field, once, as the header
    for h in headers[1:]:  # every short header is explained
        if h in SHORT_HEADERS:
            short, meaning = SHORT_HEADERS[h]
            assert f"{short}: {meaning}" in " ".join(text.split()), h


def test_wide_terminals_keep_the_full_headers():
    headers = [h for h, _ in LEADER_FOLLOWER_COLUMNS]
    text = _render(_fitted_table("t", headers, LF_ROWS, width=200), 200)
    assert "max err after settle [m]" in text
    assert "maxerr:" not in text


def test_unknown_scenario_suggests_the_near_names(capsys):
    assert main(["run", "fig5.1"]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1
    assert "did you mean fig5.1a, fig5.1b?" in err
    assert "fig5.10a" not in err
    assert "deadlock-headon" not in err
    assert main(["run", "fig58c"]) == 2
    assert "fig5.8c" in capsys.readouterr().err


def test_unknown_scheme_suggests_the_near_names(tmp_path, capsys):
    assert main(["run", "wedge", "--set", "formation.scheme=wedg", "--out", str(tmp_path / "o")]) == 2
    assert "did you mean wedge? " in capsys.readouterr().err


def test_long_paths_stay_on_one_line_when_piped(tmp_path, capsys, monkeypatch):
    """A 'wrote PATH' line and a one-line error keep a path longer than the 80 columns of a pipe whole."""
    monkeypatch.setenv("COLUMNS", "80")
    deep = tmp_path / ("a-folder-with-a-long-name-" * 3) / "and-a-run-named-at-length"
    assert main(["run", "fig5.1a", "--t-final", "1", "--no-plots", "--out", str(deep)]) == 0
    out = capsys.readouterr().out
    assert f"wrote {deep / 'result.npz'}" in out
    missing = deep / ("no-such-scenario-file-" * 3 + ".toml")
    assert main(["run", str(missing)]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1
    assert str(missing) in err


def test_bare_command_prints_usage(capsys):
    assert main([]) == 2
    err = capsys.readouterr().err
    assert err.startswith("usage: formationlab")
    assert "compare" in err
    assert "error" not in err


def test_argument_errors_name_the_command_once(capsys):
    assert main(["run", "--seed", "x"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("formationlab: error: run: argument --seed")
    assert "error: formationlab" not in err


def test_piped_progress_writes_nothing():
    buf = io.StringIO()
    bar = _ProgressBar(Console(file=buf, width=80), "fig5.1a")  # not a terminal
    bar.start -= 2.0
    bar(Progress(k=50, n_steps=100, t=1.0))
    bar.close()
    assert buf.getvalue() == ""


def test_a_long_piped_run_prints_a_plain_line_a_minute():
    buf = io.StringIO()
    bar = _ProgressBar(Console(file=buf, width=120), "swarm-10k")  # not a terminal: no bar
    bar.start -= 130.0
    bar.last_line -= 61.0  # a minute since the run began
    bar(Progress(k=400, n_steps=1600, t=100.0))
    bar(Progress(k=401, n_steps=1600, t=100.25))  # less than a minute since the last line: nothing
    bar.last_line -= 61.0
    bar(Progress(k=800, n_steps=1600, t=200.0))
    bar(Progress(k=1600, n_steps=1600, t=400.0))  # the end: the summary follows, no line
    bar.close()
    lines = buf.getvalue().splitlines()
    assert lines == [
        "swarm-10k: step 400 of 1600, t = 100.0 s, 2.2 min so far",
        "swarm-10k: step 800 of 1600, t = 200.0 s, 2.2 min so far",
    ]
    assert "\x1b" not in buf.getvalue()  # no terminal codes in a log


def test_show_json_is_the_summary(tmp_path: Path, capsys):
    out_dir = tmp_path / "run"
    assert main(["run", "sl-line-2", "--t-final", "2", "--no-plots", "--out", str(out_dir)]) == 0
    capsys.readouterr()
    assert main(["show", str(out_dir), "--json"]) == 0
    shown = json.loads(capsys.readouterr().out)
    assert shown == json.loads((out_dir / "summary.json").read_text(encoding="utf-8"))
