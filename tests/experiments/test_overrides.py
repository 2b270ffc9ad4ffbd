"""The override grammar of ``--set`` (formationlab.experiments.overrides)."""

from __future__ import annotations

import pytest

from formationlab.experiments.overrides import parse_overrides


def test_parse_overrides() -> None:
    got = parse_overrides(["tuning=literal", "tuning.box=[0.2, 2]", "dt=0.02", "name=my run", "law=printed"])
    assert got == {
        "tuning.mode": "literal",
        "tuning.box": [0.2, 2],
        "dt": 0.02,
        "name": "my run",  # not TOML: kept as a string
        "law": "printed",
    }
    assert parse_overrides(["tuning=fixed", "tuning.mode=offline"]) == {"tuning.mode": "offline"}  # last wins
    assert parse_overrides(["seed = 3"]) == {"seed": 3}
    assert parse_overrides([]) == {}


@pytest.mark.parametrize("item", ["nokey", "=3", "tuning..box=[1,2]"])
def test_parse_overrides_rejects_with_value_error(item: str) -> None:
    with pytest.raises(ValueError, match="FIELD=VALUE"):
        parse_overrides([item])
