"""Array and random-stream types, defined once for the whole package."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

__all__ = ["BoolArray", "FloatArray", "IntArray", "RngLike"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]
#: What public entry points accept as randomness: a seed, a Generator, one Generator per swarm, or None.
RngLike = int | np.random.Generator | Sequence[np.random.Generator] | None
