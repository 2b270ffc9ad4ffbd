"""A quick start on the base install: what ``import formationlab``, ``--version`` and ``list`` import,
``list``'s table, and the one-line message of each command whose optional extra is missing (simulated
here by hiding the extra's modules: ``sys.modules[name] = None`` makes importing them fail)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

import formationlab
from formationlab.cli import main
from formationlab.cli.listing import builtin_rows, list_lines, needs_of
from formationlab.control.swarm import kernel
from formationlab.scenarios import ScenarioError, builtin_names, load_scenario

HEAVY = ("numpy", "scipy", "matplotlib", "numba", "rich", "zenoh", "dask", "imageio")

PROBE = """\
import json, sys
{setup}
print(json.dumps(sorted({{m.split(".")[0] for m in sys.modules}} & set({heavy!r}))), file=sys.stderr)
"""


def _loaded_after(setup: str) -> list[str]:
    """The heavy top-level packages in sys.modules after running ``setup`` in a fresh interpreter."""
    code = PROBE.format(setup=setup, heavy=HEAVY)
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False
    )
    assert proc.returncode == 0, proc.stderr
    return list(json.loads(proc.stderr.strip().splitlines()[-1]))


def test_import_formationlab_imports_nothing_heavy() -> None:
    assert _loaded_after("import formationlab") == []


def test_version_and_list_import_nothing_heavy() -> None:
    version = "from formationlab.cli import main\ntry:\n    main(['--version'])\nexcept SystemExit:\n    pass"
    assert _loaded_after(version) == []
    assert _loaded_after("from formationlab.cli import main\nassert main(['list']) == 0") == []


def test_a_public_name_is_imported_on_first_use() -> None:
    loaded = _loaded_after("import formationlab\nformationlab.Trajectory")
    assert "numpy" in loaded  # its module came in with the name (numpy, nothing else heavy)
    assert "matplotlib" not in loaded


def test_every_public_name_resolves_to_its_module_object() -> None:
    import importlib

    for module, names in formationlab._LAZY.items():
        for name in names:
            assert getattr(formationlab, name) is getattr(importlib.import_module(module), name), name
    lazy = {name for names in formationlab._LAZY.values() for name in names}
    assert set(formationlab.__all__) == lazy | {"__version__"}
    assert set(formationlab.__all__) <= set(dir(formationlab))
    with pytest.raises(AttributeError, match="no_such_name"):
        formationlab.no_such_name  # noqa: B018


def test_list_fits_80_columns_and_names_every_builtin(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("COLUMNS", "80")
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    lines = out.splitlines()
    assert max(len(line) for line in lines) <= 80
    listed = [line.split()[0] for line in lines[3 : 3 + len(builtin_names())]]
    assert listed == builtin_names()  # one line each, in order, nothing wrapped
    row = next(line for line in lines if line.startswith("swarm-10k "))
    assert " fast " in row  # the extra it needs
    wide = list_lines(200)
    assert max(len(line) for line in wide) > 80  # a wider terminal shows more of the descriptions
    assert len(wide) == len(lines)


def test_list_rows_match_the_loaded_scenarios() -> None:
    for name, figure, description, needs in builtin_rows():
        if name.startswith("swarm-"):  # thousands of vehicles: the same reader, only slower to build
            continue
        scenario = load_scenario(name)
        assert (scenario.name, scenario.figure, scenario.description) == (name, figure, description)
        compiled = getattr(getattr(scenario, "params", None), "backend", "numpy") == "numba"
        assert needs == ({"fast": ("numba",)} if compiled else {}), name  # static-1k runs compiled


def test_list_marks_exactly_the_builtins_that_need_a_missing_extra(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from formationlab.control.safety import cbf, orca

    monkeypatch.setattr(kernel, "available", lambda: False)
    monkeypatch.setattr(orca, "available", lambda: False)
    monkeypatch.setattr(cbf, "available", lambda: False)
    rows = builtin_rows()
    assert [r[0] for r in rows] == builtin_names()
    for name, _, _, needs in rows:
        if not needs:
            load_scenario(name)  # loads without any extra
            continue
        with pytest.raises(ScenarioError) as refused:
            load_scenario(name)
        named = [e for e in ("fast", "safety") if f"formationlab[{e}]" in str(refused.value)]
        assert named == list(needs), name
    assert any(needs for *_, needs in rows)  # swarm-1k, swarm-10k: the compiled backend


def test_needs_of_reads_the_fields_that_need_an_extra() -> None:
    text = 'name = "x"\n[swarm]\nbackend = "numba"\n[safety]\nmethod = "cbf"\n[[claims]]\nid = "a"\n'
    assert needs_of(text) == {"fast": ("numba",), "safety": ("qpsolvers", "clarabel")}
    assert needs_of('[safety]\nmethod = "orca"\n') == {"safety": ("pyrvo",)}
    assert needs_of('[swarm]\nbackend = "numpy"\n[safety]\nmethod = "freeze"\n') == {}


def test_list_says_which_extra_is_missing(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "numba", None)
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert "extra fast: not installed: pip install 'formationlab[fast]'" in out
    assert "swarm-10k" in out


def _one_line(capsys: pytest.CaptureFixture[str], argv: list[str], extra: str) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1, err
    assert f"pip install 'formationlab[{extra}]'" in err, err
    return err


def test_run_without_numba_names_the_extra(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.setitem(sys.modules, "numba", None)
    _one_line(capsys, ["run", "swarm-1k", "--out", str(tmp_path / "r")], "fast")
    _one_line(capsys, ["run", "fig5.8a", "--set", 'swarm.backend="numba"', "--out", str(tmp_path)], "fast")
    assert not (tmp_path / "r").exists()


def test_run_without_the_safety_packages_names_the_extra(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    for module in ("pyrvo", "qpsolvers", "clarabel"):
        monkeypatch.setitem(sys.modules, module, None)
    for method in ("orca", "cbf"):
        argv = ["run", "fig5.8a", "--set", f'safety.method="{method}"', "--out", str(tmp_path / method)]
        _one_line(capsys, argv, "safety")


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("startup") / "run"
    assert main(["run", "sl-line-2", "--out", str(out), "--t-final", "2", "--no-plots"]) == 0
    return out


@pytest.mark.parametrize(
    ("hidden", "argv", "extra"),
    [
        (("imageio",), ["animate", "RUN", "--format", "mp4"], "viz"),
        (
            ("mcap_ros2", "mcap_ros2.writer"),
            ["export", "RUN", "--format", "mcap", "--out", "OUT.mcap"],
            "robots",
        ),
        (("zenoh",), ["robots", "--link", "ros2", "--count", "1"], "robots"),
        (("serial",), ["drive", "fig5.10a", "--link", "arcos", "--robots", "/dev/a,/dev/b,/dev/c"], "robots"),
    ],
)
def test_a_command_without_its_extra_says_which_in_one_line(
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    tmp_path: Path,
    run_dir: Path,
    hidden: tuple[str, ...],
    argv: list[str],
    extra: str,
) -> None:
    for module in hidden:
        monkeypatch.setitem(sys.modules, module, None)
    argv = [str(run_dir) if a == "RUN" else str(tmp_path / "x.mcap") if a == "OUT.mcap" else a for a in argv]
    if argv[0] == "drive":
        argv += ["--out", str(tmp_path / "live")]
    _one_line(capsys, argv, extra)


def test_drive_mcap_without_its_packages_stops_before_driving(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.setitem(sys.modules, "mcap_ros2.writer", None)
    argv = ["drive", "fig5.10a", "--link", "local", "--mcap", str(tmp_path / "r.mcap")]
    err = _one_line(capsys, [*argv, "--duration", "1", "--out", str(tmp_path / "live")], "robots")
    assert "driving" not in err
    assert not (tmp_path / "live").exists()


def test_sweep_on_dask_without_dask_names_the_extra(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    spec = tmp_path / "s.toml"
    spec.write_text('scenario = "sl-line-2"\nseeds = "0"\n[set]\nt_final = 1\n', encoding="utf-8")
    monkeypatch.setitem(sys.modules, "distributed", None)
    _one_line(capsys, ["sweep", str(spec), "--executor", "dask", "--out", str(tmp_path / "sw")], "dask")


def test_compiling_is_said_only_when_the_cache_lacks_the_kernel(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    class Cold:
        _cache = None  # is_cached cannot read it: it says so, as for an empty cache

    monkeypatch.setattr(kernel, "_announced", False)
    monkeypatch.setattr(kernel, "is_cached", lambda d: d is not Cold)
    with caplog.at_level("WARNING", logger=kernel.__name__):
        kernel.announce_compile(object())  # cached: silent
        assert caplog.messages == []
        kernel.announce_compile(Cold)
        kernel.announce_compile(Cold)  # once a process
    assert caplog.messages == [kernel.COMPILING]
    monkeypatch.undo()
    assert kernel.is_cached(Cold) is False


def test_is_cached_reads_numbas_own_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Against real numba: False before a cached function's first compile, True once it is on disk."""
    pytest.importorskip("numba", reason="the compiled backend's extra (formationlab[fast]) is missing")
    (tmp_path / "tiny_kernel.py").write_text(
        "import numba\n\n@numba.njit(cache=True)\ndef twice(x):\n    return 2.0 * x\n", encoding="utf-8"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    import tiny_kernel  # type: ignore[import-not-found]

    assert kernel.is_cached(tiny_kernel.twice) is False
    assert tiny_kernel.twice(1.5) == 3.0
    assert kernel.is_cached(tiny_kernel.twice) is True


def test_list_long_shows_every_description_whole_within_the_width(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("COLUMNS", "80")
    assert main(["list"]) == 0
    short = capsys.readouterr().out
    assert "\u2026" in short  # the table cuts long descriptions ...
    assert "formationlab list --long" in short.splitlines()[-1]  # ... and says where they are whole
    assert main(["list", "--long"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert max(len(line) for line in lines) <= 80
    for name, figure, description, needs in builtin_rows():
        head = lines.index(next(line for line in lines if line.startswith(f"{name}: ")))
        assert lines[head].startswith(f"{name}: {figure}")
        assert ("needs fast" in lines[head]) == ("fast" in needs)
        body = []
        for line in lines[head + 1 :]:
            if not line:
                break
            body.append(line.strip())
        assert " ".join(body) == " ".join(description.split())  # every word, in order
