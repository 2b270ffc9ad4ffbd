"""Fuzz the input boundary: hundreds of malformed variants of built-ins; each exit 2, one line, no files.

The variants come from a seeded generator: every mutation is invalid by construction (a value outside
the field's range, of the wrong type, a number too large for a float, an unknown field, a broken file),
so an exit code other than 2 is a crack in the boundary, and a traceback is a bug that leaked out.
"""

from __future__ import annotations

import os
import random
import subprocess
import sys
from pathlib import Path

import pytest

from formationlab.cli import main
from formationlab.scenarios import builtin_text

HUGE = "1" + "0" * 400  # an integer no float can hold
LEADER_FOLLOWER = ("fig5.1a", "sl-line-2", "fig5.3", "fig5.5")
SWARM = ("fig5.8a", "fig5.9a", "narrow-passage")

#: (field, invalid values) for --set, and the text the message must contain (default: the field).
COMMON = [
    ("dt", ["0", "-0.1", "nan", "inf", '"x"', "true", "[1]", "1e300", HUGE]),
    ("t_final", ["0", "-1", "nan", "inf", '"x"', "1e300", HUGE]),
    ("seed", ["-1", "1.5", '"1"', "1" + "0" * 30, HUGE]),
    ("name", ['".hidden"', '"a/b"', '""', "3"]),
    ("controller", ['"pid"', "1"]),
    ("bogus_field", ["1", '"x"']),
    ("safety.method", ['"magic"', "0"]),
]
LF_FIELDS = [
    ("gains.lambda_x", ["0", "-1", "nan", '"x"', "1e300", HUGE]),
    ("gains.lambda_y", ["0", "-2", "inf", "[0.5]"]),
    ("gains.bogus", ["1"]),
    ("formation.spacing", ["0", "-1", "1e300", "nan", '"a"', HUGE]),
    ("formation.scheme", ['"nope"', "1", "[]"]),
    ("formation.n_followers", ["0", "-3", "1.5", '"4"', "1" + "0" * 30]),
    ("leader.pose", ["[0, 0]", '["a", 0, 0]', "[1e300, 0, 0]", f"[{HUGE}, 0, 0]", "[nan, 0, 0]"]),
    ("bounds.v_max", ["0", "-1", "1e300", "1000", '"fast"']),
    ("bounds.omega_max", ["0", "-1", "1e300", "1000"]),
    ("tuning.mode", ['"bogus"', "3"]),
    ("tuning.box", ["[2, 1]", "[0, 1]", "[1]", '["a", "b"]', f"[0.1, {HUGE}]"]),
    ("tuning.particles", ["0", "1.5", "100000"]),
    ("initial.mode", ['"teleport"']),
    ("initial.distance", ["[5, 1]", "[-1, 2]", f"[0, {HUGE}]"]),
    ("integrator", ['"euler"']),
    ("tolerance", ["0", "-1", "1e300"]),
    ("safety.cone", ["0", "4", "1e300"]),
]
SWARM_FIELDS = [
    ("vehicles.count", ["0", "-1", "1.5", "1" + "0" * 30, '"7"']),
    ("vehicles.length", ["0", "-1", "1e300", "[1, 2]", HUGE]),
    ("swarm.v_max", ["0", "-1", "1e300", "1000", '"x"']),
    ("swarm.cone", ["0", "4", "1e300"]),
    ("swarm.gamma_max", ["0", "1e300", "1000"]),
    ("swarm.particles", ["0", "1.5", "1000000000"]),
    ("swarm.iterations", ["0", "-1"]),
    ("swarm.steering", ['"wheels"']),
    ("swarm.k_back", ["1e300", HUGE]),
    ("swarm.s_safe", ["-1", "1e300"]),
    ("formation.pattern", ['"blob"', "1"]),
    ("formation.spacing", ["0", "1e300", HUGE]),
    ("formation.speed_first", ["-1", "1e300"]),
    ("initial.x", ["[1, 0]", "[-1e308, 1e308]", f"[{HUGE}, 0]", "[0]", "[-1000, -900]"]),
    ("initial.y", ["[3, -3]", f"[-{HUGE}, 0]", "[500, 600]"]),
    ("initial.min_separation", ["-1", "1e300"]),
]
#: Changes of several fields that are invalid only together: (overrides, the field the message names).
LF_COMBOS = [
    (
        ["initial.mode=poses", "initial.poses=[[-1, 0, 0], [-1, 0, 0], [-2, 1, 0], [-3, 1, 0]]"],
        "initial.poses",
    ),
    (
        ['claims=[{id = "x", kind = "max_position_error", threshold = 1, follower = 99}]'],
        "claims[0].follower",
    ),
    (['claims=[{id = "x", kind = "path_length_ratio", threshold = 1, reference = "fig5.8a"}]'], "reference"),
    (["integrator=rk4", "gains.lambda_x=1000"], "dt"),
    (["tuning.mode=literal", "tuning.box=[0.1, 500]", "integrator=rk4"], "dt"),
]
SWARM_COMBOS = [
    (["initial.mode=poses", "initial.poses=" + str([[0, 0, 0]] * 7)], "initial"),
    (
        [
            "formation.pattern=custom",
            "formation.points=" + str([[0, 0], [0, 0], *[[10 * k, 5] for k in range(5)]]),
        ],
        "formation.points",
    ),
    (['claims=[{id = "x", kind = "establishment_ratio", threshold = 1, reference = "fig5.1a"}]'], "claims"),
]


def _variants(n: int, seed: int = 2024) -> list[tuple[str, list[str], str]]:
    """``n`` distinct (scenario, --set items, expected fragment) triples; every one is invalid."""
    rng = random.Random(seed)
    out: dict[tuple[str, tuple[str, ...]], str] = {}
    while len(out) < n:
        swarm = rng.random() < 0.45
        name = rng.choice(SWARM if swarm else LEADER_FOLLOWER)
        fields = COMMON + (SWARM_FIELDS if swarm else LF_FIELDS)
        combos = SWARM_COMBOS if swarm else LF_COMBOS
        if rng.random() < 0.12:
            items, fragment = rng.choice(combos)
        else:
            field, values = rng.choice(fields)
            items, fragment = [f"{field}={rng.choice(values)}"], field
            if rng.random() < 0.3:  # and a second bad value: the message names one of them
                other, values2 = rng.choice(fields)
                if other != field:
                    items.append(f"{other}={rng.choice(values2)}")
                    fragment = ""
        out.setdefault((name, tuple(items)), fragment)
    return [(name, list(items), frag) for (name, items), frag in out.items()]


def _file_variants(tmp_path: Path) -> list[tuple[Path, str]]:
    """Broken scenario files: unknown field, invalid TOML, not UTF-8, too large, duplicate tables."""
    tmp_path.mkdir()
    out = []
    for name in (*LEADER_FOLLOWER, *SWARM):
        text = builtin_text(name)
        cases = {
            "unknown": (text + "\nbogus_key = 1\n").encode(),
            "toml": (text + "\n= = =\n").encode(),
            "utf8": text.encode() + b"\n# \xff\xfe\n",
            "big": text.encode() + b"#" * (2 << 20),
            "table": (text + "\n[leader]\npose = [0, 0, 0]\n").encode(),
            "nul": text.encode().replace(b"\n", b"\n\x00", 1),
        }
        for label, data in cases.items():
            path = tmp_path / f"{name}-{label}.toml"
            path.write_bytes(data)
            out.append((path, str(path)))
    folder = tmp_path / "folder.toml"
    folder.mkdir()
    out += [(folder, str(folder)), (Path("/dev/zero"), "/dev/zero"), (tmp_path / "none.toml", "no such file")]
    return out


def _check(capsys: pytest.CaptureFixture[str], argv: list[str], fragment: str, tmp_path: Path) -> None:
    code = main(argv)  # a bug would raise here: the test shows its traceback
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == 2, (argv, err)
    assert len(lines) == 1, (argv, err)
    assert lines[0].startswith("formationlab: error: "), (argv, err)
    assert "Traceback" not in err
    assert fragment in lines[0], (argv, fragment, err)
    assert not (tmp_path / "runs").exists(), argv
    assert not (tmp_path / "out").exists(), argv


def test_hundreds_of_malformed_variants_are_each_exit_2_with_one_line_and_nothing_written(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    variants = _variants(330)
    files = _file_variants(tmp_path / "in")  # 45 files
    assert len(variants) + len(files) >= 300
    for i, (name, items, fragment) in enumerate(variants):
        argv = ["run", name, *(a for item in items for a in ("--set", item)), "--t-final", "1"]
        if i % 2:
            argv += ["--out", str(tmp_path / "out")]
        _check(capsys, argv, fragment, tmp_path)
    for path, fragment in files:
        _check(capsys, ["run", str(path), "--out", str(tmp_path / "out")], fragment, tmp_path)


def test_the_fuzz_can_fail_a_valid_variant_is_not_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = [
        "run",
        "fig5.1a",
        "--set",
        "gains.lambda_x=0.8",
        "--t-final",
        "0.5",
        "--out",
        str(tmp_path / "out"),
    ]
    with pytest.raises(AssertionError):
        _check(capsys, argv, "", tmp_path)


def test_huge_seed_and_empty_out_are_named(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "fig5.1a", "--seed", "9" * 300, "--out", str(tmp_path / "o")]) == 2
    assert "--seed" in capsys.readouterr().err
    assert main(["run", "fig5.1a", "--out", ""]) == 2
    assert "--out" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")
def test_a_fifo_as_the_scenario_is_refused_without_waiting(tmp_path: Path) -> None:
    fifo = tmp_path / "pipe.toml"
    os.mkfifo(fifo)
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2] / "src")}
    proc = subprocess.run(
        [sys.executable, "-m", "formationlab", "run", str(fifo), "--out", str(tmp_path / "out")],
        capture_output=True,
        text=True,
        timeout=60,
        env=env,
        check=False,
    )
    assert proc.returncode == 2
    assert "not a regular file" in proc.stderr
    assert not (tmp_path / "out").exists()


def test_a_bug_keeps_its_traceback(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # only the package's named input errors are exit 2: a plain ValueError from inside is not hidden
    def broken(*args: object, **kw: object) -> None:
        raise ValueError("an internal bug")

    monkeypatch.setattr("formationlab.experiments.runner.run_scenario", broken)
    with pytest.raises(ValueError, match="an internal bug"):
        main(["run", "fig5.1a", "--t-final", "0.5", "--out", str(tmp_path / "out")])
