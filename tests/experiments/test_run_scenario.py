"""``run_scenario`` on a tuned scenario file: the tuner's record, and claims judged with ``compare``."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import formationlab
from formationlab.scenarios import load_scenario


@pytest.fixture(scope="module")
def one_step_run(tmp_path_factory: pytest.TempPathFactory, tuned) -> tuple[Any, dict[str, Any]]:
    path = tuned.write(tmp_path_factory.mktemp("one-step"))
    sc = load_scenario(path)
    assert sc.tuning.mode == "one-step"
    assert sc.t_final == 3.0
    return formationlab.run_scenario(sc, rng=1)


def test_tuning_table_one_step_run(one_step_run: tuple[Any, dict[str, Any]]) -> None:
    result, summary = one_step_run
    assert summary["tuning"] == "one-step"
    fallbacks = summary["tuning_fallbacks"]
    assert isinstance(fallbacks, int)
    assert not isinstance(fallbacks, bool)
    assert fallbacks >= 0
    means = summary["lambda_mean"]
    assert len(means) == 5
    assert means[0] is None  # the leader has no lambda
    for row in means[1:]:
        assert len(row) == 2
        assert all(0.1 <= x <= 2.0 for x in row), row
    lam = np.asarray(result["lam"])
    assert lam.shape == (60, 5, 2)  # 3 s at dt = 0.05
    assert 0.1 <= lam[:, 1:].min() <= lam[:, 1:].max() <= 2.0


def test_tuning_table_claim_compare_greater(
    tmp_path, tuned, one_step_run: tuple[Any, dict[str, Any]]
) -> None:
    _, summary = one_step_run
    (claim,) = summary["claims"]
    assert claim["id"] == "still-gathering"
    assert claim["compare"] == ">"
    assert claim["value"] > claim["threshold"] == 1.0
    assert claim["passed"] is True
    # The same claim judged with "<" (the kind's default) fails on the same value.
    path = tmp_path / "less.toml"
    path.write_text(tuned.edit(tuned.text, 'compare = ">"\n', ""), encoding="utf-8")
    _, other = formationlab.run_scenario(load_scenario(path), rng=1)
    (flipped,) = other["claims"]
    assert flipped["compare"] == "<"
    assert flipped["value"] == pytest.approx(claim["value"])
    assert flipped["passed"] is False
