"""The ``[tuning]`` table of a scenario file: validation, defaults and the claim ``compare`` field."""

from __future__ import annotations

from pathlib import Path

import pytest

from formationlab.control.tuning import TUNING_MODES, TuningSpec
from formationlab.optim.pso import CLERC_KENNEDY
from formationlab.scenarios import ScenarioError, load_scenario


def _tuned_error(path: Path) -> str:
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    message = str(info.value)
    assert "\n" not in message
    return message


TABLE_BAD = [
    pytest.param(
        "tuning.max_reinit",
        "max_reinit = 10\nspeed = 3",
        "tuning.speed = 3",
        "unknown field",
        id="unknown-key",
    ),
    pytest.param("tuning.mode", 'mode = "bogus"', 'tuning.mode = "bogus"', '"offline"', id="mode-bogus"),
    pytest.param("tuning.mode", 'mode = "Literal"', 'tuning.mode = "Literal"', '"literal"', id="mode-case"),
    pytest.param(
        "tuning.mode", 'mode = "one_step"', 'tuning.mode = "one_step"', '"one-step"', id="mode-underscore"
    ),
    pytest.param(
        "tuning.box",
        "box = [2.0, 0.1]",
        "tuning.box = [2.0, 0.1]",
        "lambda_min <= lambda_max",
        id="box-reversed",
    ),
    pytest.param(
        "tuning.box", "box = [0.0, 2.0]", "tuning.box = [0.0, 2.0]", "0 < lambda_min", id="box-zero"
    ),
    pytest.param(
        "tuning.box", "box = [-0.5, 2.0]", "tuning.box = [-0.5, 2.0]", "0 < lambda_min", id="box-negative"
    ),
    pytest.param(
        "tuning.box", "box = [0.1, 2.0, 3.0]", "tuning.box = [0.1, 2.0, 3.0]", "list of 2", id="box-three"
    ),
    pytest.param("tuning.box", "box = [0.5]", "tuning.box = [0.5]", "list of 2", id="box-one"),
    pytest.param("tuning.particles", "particles = 0", "tuning.particles = 0", ">= 1", id="particles-zero"),
    pytest.param(
        "tuning.particles",
        "particles = 1_000_000_000",
        "tuning.particles = 1000000000",
        "<= 10000",
        id="particles-1e9-integer",
    ),
    pytest.param(
        "tuning.particles",
        "particles = 1e9",
        "tuning.particles = 1000000000.0",
        "particles",
        id="particles-1e9",
    ),
    pytest.param(
        "tuning.particles", "particles = 2.5", "tuning.particles = 2.5", "particles", id="particles-float"
    ),
    pytest.param(
        "tuning.iterations", "iterations = 0", "tuning.iterations = 0", ">= 1", id="iterations-zero"
    ),
    pytest.param("tuning.w", 'w = "0.7"', 'tuning.w = "0.7"', "inertia weight", id="w-string"),
    pytest.param("tuning.w", "w = 100", "tuning.w = 100", "+-10", id="w-100"),
    pytest.param("tuning.w", "w = -100", "tuning.w = -100", "+-10", id="w-minus-100"),
    pytest.param("tuning.w", "w = nan", "tuning.w = nan", "finite", id="w-nan"),
    pytest.param("tuning.c1_max", "c1_max = -0.1", "tuning.c1_max = -0.1", ">= 0", id="c1-negative"),
    pytest.param("tuning.c2_max", "c2_max = 50", "tuning.c2_max = 50", "<= 10", id="c2-50"),
    pytest.param("tuning.c2_max", "c2_max = inf", "tuning.c2_max = inf", "finite", id="c2-inf"),
    pytest.param(
        "tuning.max_reinit", "max_reinit = -1", "tuning.max_reinit = -1", ">= 0", id="reinit-negative"
    ),
]


@pytest.mark.parametrize(("field", "line", "shown", "fragment"), TABLE_BAD)
def test_tuning_table_rejects(
    tmp_path: Path, tuned, field: str, line: str, shown: str, fragment: str
) -> None:
    path = tuned.write(tmp_path, {field: line})
    message = _tuned_error(path)
    # The file, the field and the value (an integer written for a float field may come back as "100.0").
    assert message.startswith((f"{path}: {shown}: ", f"{path}: {shown}.0: ")), message
    assert fragment in message, message


def test_tuning_table_base_file_is_valid(tmp_path: Path, tuned) -> None:
    spec = load_scenario(tuned.write(tmp_path)).tuning
    assert spec.mode == "one-step"
    assert spec.box == (0.1, 2.0)
    assert (spec.options.n_particles, spec.options.max_iter, spec.options.max_reinit) == (8, 6, 10)
    assert (spec.options.w, spec.options.c1_max, spec.options.c2_max) == (0.7298, 1.49618, 1.49618)


@pytest.mark.parametrize("table", ["", "[tuning]\n"], ids=["absent", "empty"])
def test_tuning_table_defaults(tmp_path: Path, tuned, table: str) -> None:
    start, end = tuned.text.index("[tuning]\n"), tuned.text.index("[[claims]]")
    text = tuned.text[:start] + table + "\n" + tuned.text[end:]
    assert "particles" not in text
    path = tmp_path / "untuned.toml"
    path.write_text(text, encoding="utf-8")
    sc = load_scenario(path)
    spec = sc.tuning
    assert spec.mode == "fixed"
    assert spec.box == (0.1, 2.0)
    assert spec.options.n_particles == 10
    assert spec.options.max_iter == 10
    assert spec.options.w == 0.7298
    assert (spec.options.c1_max, spec.options.c2_max) == (CLERC_KENNEDY[1], CLERC_KENNEDY[2])
    assert spec.options.max_reinit == 10
    assert spec == TuningSpec()
    assert sc.lam == (0.5, 0.5)  # fixed mode runs the file's gains


@pytest.mark.parametrize("mode", TUNING_MODES)
def test_tuning_table_all_modes_load(tmp_path: Path, tuned, mode: str) -> None:
    sc = load_scenario(tuned.write(tmp_path, {"tuning.mode": f'mode = "{mode}"'}))
    assert sc.tuning.mode == mode
    assert sc.tuning.box == (0.1, 2.0)
    assert sc.tuning.options.n_particles == 8
    assert sc.tuning.options.max_iter == 6


@pytest.mark.parametrize("op", ["==", ">=", "gt", ""])
def test_tuning_table_claim_compare_rejected(tmp_path: Path, tuned, op: str) -> None:
    path = tmp_path / "bad-compare.toml"
    path.write_text(tuned.edit(tuned.text, 'compare = ">"', f'compare = "{op}"'), encoding="utf-8")
    message = _tuned_error(path)
    assert message.startswith(f'{path}: claims[0].compare = "{op}": '), message
    assert '"<", ">"' in message
