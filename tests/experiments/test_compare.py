"""Seed lists and the per-variant aggregate of a comparison (formationlab.experiments.compare)."""

from __future__ import annotations

import csv
import json
import math
import re
from pathlib import Path
from typing import Any

import pytest

from formationlab.experiments.compare import (
    METRICS,
    SWARM_METRICS,
    aggregate,
    compare_columns,
    parse_seeds,
    write_compare,
)
from formationlab.results.summary import SUMMARY_KEYS


@pytest.mark.parametrize(
    ("text", "seeds"),
    [
        ("0-3,7", [0, 1, 2, 3, 7]),
        ("5", [5]),
        ("2-2", [2]),
        (" 1 , 4 ,7", [1, 4, 7]),
        ("0-9", list(range(10))),
        ("10-12,0", [10, 11, 12, 0]),
    ],
)
def test_parse_seeds(text: str, seeds: list[int]) -> None:
    assert parse_seeds(text) == seeds


@pytest.mark.parametrize("text", ["", "x", "5-1", "-1", "1-", "1.5", "0-3,", "a-b", "1-2-3", "0x3"])
def test_parse_seeds_rejects(text: str) -> None:
    with pytest.raises(ValueError, match=re.escape(repr(text))):
        parse_seeds(text)


def _row(
    variant: str, seed: int, settle: float | None, iae: float, err: float | None, **kw: int
) -> dict[str, Any]:
    return {
        "variant": variant,
        "seed": seed,
        "settle_time": settle,
        "iae": iae,
        "max_error_after_settle": err,
        "zero_dynamics_violations": kw.get("zdv", 0),
        "tuning_fallbacks": kw.get("fb", 0),
        "claims_passed": kw.get("passed", 0),
        "claims_total": kw.get("total", 2),
    }


def test_aggregate_medians_totals_and_none() -> None:
    rows = [
        _row("a", 0, 10.0, 5.0, 0.01, zdv=1, fb=2, passed=2),
        _row("b", 0, None, 100.0, None, fb=7),
        _row("a", 1, None, 7.0, None, fb=3, passed=0),
        _row("a", 2, 20.0, 9.0, 0.03, zdv=4, passed=1),
        _row("b", 1, None, math.nan, None, fb=1, passed=1),
        _row("a", 3, 31.0, 100.0, 0.02, total=3),
    ]
    a, b = aggregate(rows)
    assert a == {
        "variant": "a",
        "runs": 4,
        "settled": 3,
        "settle_time_median": 20.0,  # over the runs that settled
        "iae_median": 8.0,
        "max_error_after_settle_median": 0.02,
        "zero_dynamics_violations": 5,
        "tuning_fallbacks": 5,
        "claims_passed": 3,
        "claims_total": 9,
    }
    assert b["variant"] == "b"  # first-seen order, though the rows interleave
    assert b["runs"] == 2
    assert b["settled"] == 0
    assert b["settle_time_median"] is None
    assert b["max_error_after_settle_median"] is None
    assert b["iae_median"] == 100.0  # NaN left out
    assert b["tuning_fallbacks"] == 8
    assert (b["claims_passed"], b["claims_total"]) == (1, 4)
    json.dumps([a, b])  # plain JSON, as compare.json needs


def test_aggregate_all_none_and_empty() -> None:
    (only,) = aggregate([_row("x", 0, None, math.nan, None)])
    assert only["settle_time_median"] is None
    assert only["iae_median"] is None
    assert only["settled"] == 0
    assert aggregate([]) == []


def test_metrics_are_summary_keys() -> None:
    # a comparison row copies its metrics from summary.json: each must be a key of that summary
    assert set(METRICS) <= set(SUMMARY_KEYS["leader-follower"])
    assert set(SWARM_METRICS) <= set(SUMMARY_KEYS["swarm"])


def test_compare_columns_and_write_compare(tmp_path: Path) -> None:
    rows = [_row("a", 0, 10.0, 5.0, 0.01, passed=2), _row("a", 1, None, 7.0, None)]
    summary = aggregate(rows)
    headers, cells = compare_columns(summary)
    assert headers[0] == "variant"
    assert len(cells) == 1
    assert len(cells[0]) == len(headers)
    assert cells[0][:3] == ["a", "1/2", "10.0"]  # variant, settled runs, median settle time
    written = write_compare(tmp_path, rows, summary)
    assert [p.name for p in written] == ["compare.json", "compare.csv"]
    data = json.loads((tmp_path / "compare.json").read_text(encoding="utf-8"))
    assert data == {"runs": rows, "summary": summary}
    with (tmp_path / "compare.csv").open(encoding="utf-8", newline="") as fh:
        back = list(csv.DictReader(fh))
    assert [r["seed"] for r in back] == ["0", "1"]
    assert back[1]["settle_time"] == ""  # None is an empty cell
    assert sorted(p.name for p in tmp_path.iterdir()) == ["compare.csv", "compare.json"]  # no temporary files
