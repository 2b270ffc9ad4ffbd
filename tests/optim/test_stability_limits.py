"""``stability`` refuses PSO coefficients it cannot judge (huge, infinite or NaN)."""

from __future__ import annotations

import math
import re

import pytest

import formationlab.optim.pso
from formationlab.optim.pso import stability


@pytest.mark.parametrize(
    ("w", "c1", "c2"),
    [(1e200, 1.0, 1.0), (-1e200, 1.0, 1.0), (0.7, 1e200, 1.0), (0.7, 1.0, -1e200), (math.inf, 1.0, 1.0)],
)
def test_stability_refuses_huge_coefficients(w: float, c1: float, c2: float) -> None:
    with pytest.raises(ValueError, match=re.escape("within +-1e6")):
        stability(w, c1, c2)


def test_stability_refuses_huge_w_exactly() -> None:
    with pytest.raises(ValueError, match=re.escape("w = 1e+200")):
        formationlab.optim.pso.stability(1e200, 1, 1)


@pytest.mark.parametrize(("c1", "c2"), [(math.nan, 1.0), (1.0, math.nan)])
def test_stability_refuses_nan_coefficients(c1: float, c2: float) -> None:
    with pytest.raises(ValueError, match=re.escape("within +-1e6")):
        stability(0.7, c1, c2)
