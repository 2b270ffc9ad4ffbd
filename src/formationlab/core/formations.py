"""Formation structures of section 2.3: who follows whom, with which (H, K, L, R).

A formation is a tree over robots ``0..N-1``. Robot 0 is the physical leader (no parent); every other
robot ``j`` tracks a parent ``p < j`` with offsets ``(H, K)`` on the parent (header point, eq. (2.4)) and
``(L, R)`` on itself (virtual point, eq. (2.5)). Single-leader schemes have every parent equal to 0;
multi-leader schemes are chains ``j -> j - 1`` (docs/theory.md §4.3).

The parameter tables are those of docs/theory.md §4.4 (corrected where the chapter's are wrong: E4, E5).
All schemes are given in units of a spacing ``d`` (default 1 m) that scales H, K, L and R together.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from formationlab._typing import FloatArray, IntArray

__all__ = [
    "SCHEMES",
    "SIDED_SCHEMES",
    "Formation",
    "build_scheme",
]


@dataclass(frozen=True)
class Formation:
    """A leader-follower tree.

    Attributes
    ----------
    parent : ndarray of int, shape (N,)
        Parent of each robot; ``-1`` for the leader (robot 0 only).
    offsets : ndarray, shape (N, 4)
        ``H, K, L, R`` of each follower; NaN for the leader.
    name : str
        Scheme name, for reports.
    """

    parent: IntArray
    offsets: FloatArray
    name: str = "custom"
    levels: tuple[IntArray, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        parent = np.asarray(self.parent, dtype=np.int64)
        offsets = np.asarray(self.offsets, dtype=float)
        n = parent.shape[0]
        if parent.ndim != 1 or n < 1:
            raise ValueError("parent must be a non-empty 1-D array")
        if offsets.shape != (n, 4):
            raise ValueError(f"offsets must have shape ({n}, 4), got {offsets.shape}")
        if parent[0] != -1:
            raise ValueError("robot 0 is the leader and must have parent -1")
        for j in range(1, n):
            if not 0 <= parent[j] < j:
                raise ValueError(
                    f"robot {j}: parent {parent[j]} must be an earlier robot (0..{j - 1}), "
                    "so that its command is known when robot j's is computed (docs/theory.md §4.3)"
                )
            if not np.all(np.isfinite(offsets[j])):
                raise ValueError(f"robot {j}: offsets H, K, L, R must be finite, got {offsets[j].tolist()}")
            if offsets[j, 2] == 0.0:
                raise ValueError(
                    f"robot {j}: L = 0 makes eq. (2.11) singular (det A = L); "
                    "for a line use H = L != 0 (docs/theory.md §4.2)"
                )
        offsets = offsets.copy()
        offsets[0] = np.nan
        parent.setflags(write=False)
        offsets.setflags(write=False)
        object.__setattr__(self, "parent", parent)
        object.__setattr__(self, "offsets", offsets)
        depth = np.zeros(n, dtype=np.int64)
        for j in range(1, n):
            depth[j] = depth[parent[j]] + 1
        levels = tuple(np.flatnonzero(depth == d).astype(np.int64) for d in range(1, int(depth.max()) + 1))
        object.__setattr__(self, "levels", levels)

    @property
    def n_robots(self) -> int:
        """Number of robots, leader included."""
        return int(self.parent.shape[0])

    def relative_slots(self) -> FloatArray:
        """Slot of each robot relative to its parent, ``(H - L, K - R)`` (docs/theory.md §4.1), shape (N, 2).

        Longitudinal and lateral-left coordinates in the parent's frame at zero error and aligned
        headings. NaN for the leader.
        """
        off = self.offsets
        return np.stack([off[:, 0] - off[:, 2], off[:, 1] - off[:, 3]], axis=-1)

    def slots(self) -> FloatArray:
        """Slot of each robot in the physical leader's frame, shape (N, 2); ``(0, 0)`` for the leader.

        With all headings aligned (straight motion at zero error) slots add up along the tree.
        """
        rel = self.relative_slots()
        out = np.zeros((self.n_robots, 2))
        for j in range(1, self.n_robots):
            out[j] = out[self.parent[j]] + rel[j]
        return out

    def world_slots(self, leader_pose: ArrayLike) -> FloatArray:
        """World positions of the slots for a leader pose (or poses), shape (..., N, 2)."""
        pose = np.asarray(leader_pose, dtype=float)
        s = self.slots()
        c, si = np.cos(pose[..., 2])[..., None], np.sin(pose[..., 2])[..., None]
        x = pose[..., 0][..., None] + s[:, 0] * c - s[:, 1] * si
        y = pose[..., 1][..., None] + s[:, 0] * si + s[:, 1] * c
        return np.stack([x, y], axis=-1)


def _table(
    parent: list[int], rows: list[tuple[float, float, float, float]], d: float, name: str
) -> Formation:
    off = np.full((len(parent), 4), np.nan)
    off[1:] = np.asarray(rows, dtype=float) * d
    return Formation(parent=np.asarray(parent, dtype=np.int64), offsets=off, name=name)


def _side(side: str) -> float:
    if side not in ("left", "right"):
        raise ValueError(f"side = {side!r}: allowed 'left' or 'right'")
    return 1.0 if side == "left" else -1.0


def sl_line_1(n: int, d: float = 1.0, side: str = "left") -> Formation:
    """Single-leader line, case 1 (section 2.3.1): ``H = L = d``, ``K = 0``, ``R_j = -j R``; slot (0, jR)."""
    s = _side(side)
    return _table([-1] + [0] * n, [(1, 0, 1, -s * j) for j in range(1, n + 1)], d, "sl-line-1")


def sl_line_2(n: int, d: float = 1.0, side: str = "left") -> Formation:
    """Single-leader line, case 2 (section 2.3.1): ``H = L = d``, ``K_j = j K``, ``R = 0``; slot (0, jK)."""
    s = _side(side)
    return _table([-1] + [0] * n, [(1, s * j, 1, 0) for j in range(1, n + 1)], d, "sl-line-2")


def sl_column_1(n: int, d: float = 1.0, side: str = "left") -> Formation:
    """Single-leader column, case 1, corrected (E4): ``H = K = R = 0``, ``L_j = j L``; slot (-jL, 0)."""
    return _table([-1] + [0] * n, [(0, 0, j, 0) for j in range(1, n + 1)], d, "sl-column-1")


def sl_column_1_printed(n: int, d: float = 1.0, side: str = "left") -> Formation:
    """Single-leader column case 1 as printed (E4): ``L_j = L`` for all j, so every slot is (-L, 0)."""
    return _table([-1] + [0] * n, [(0, 0, 1, 0) for _ in range(1, n + 1)], d, "sl-column-1-printed")


def sl_column_2(n: int, d: float = 1.0, side: str = "left") -> Formation:
    """Single-leader column, case 2 (section 2.3.2): ``H = L``, ``L_j = (j + 1) L``; slot (-jL, 0)."""
    return _table([-1] + [0] * n, [(1, 0, j + 1, 0) for j in range(1, n + 1)], d, "sl-column-2")


def ml_line(n: int, d: float = 1.0, side: str = "left") -> Formation:
    """Multi-leader line, corrected (E5): chain, ``H = L = d``, ``K``, ``R = 0``; slot (0, jK)."""
    s = _side(side)
    return _table(list(range(-1, n)), [(1, s, 1, 0)] * n, d, "ml-line")


def ml_column(n: int, d: float = 1.0, side: str = "left") -> Formation:
    """Multi-leader column (section 2.3.4): chain, ``H = K = R = 0``, ``L``; slot (-jL, 0)."""
    return _table(list(range(-1, n)), [(0, 0, 1, 0)] * n, d, "ml-column")


def line_52(n: int, d: float = 1.0, side: str = "left") -> Formation:
    """Section 5.2 line: chain with ``L = 1, H = 1, R = +1`` (right, outer) or ``R = -1`` (left, inner)."""
    r = -_side(side)
    return _table(list(range(-1, n)), [(1, 0, 1, r)] * n, d, f"line-{side}")


def _fixed_five(name: str, n: int) -> None:
    if n != 4:
        raise ValueError(f"scheme {name!r} is defined for 4 followers (5 robots), got n_followers = {n}")


def wedge(n: int = 4, d: float = 1.0, side: str = "left") -> Formation:
    """Five-robot wedge, leader at the apex (docs/theory.md §4.4 proposal); slots (-1, +-1), (-2, +-2)."""
    _fixed_five("wedge", n)
    return _table([-1, 0, 0, 0, 0], [(1, 0, 2, -1), (1, 0, 2, 1), (1, 0, 3, -2), (1, 0, 3, 2)], d, "wedge")


def wedge_tree(n: int = 4, d: float = 1.0, side: str = "left") -> Formation:
    """Five-robot wedge as a tree (docs/theory.md §4.4): F3 follows F1 and F4 follows F2, all ``L = 2``."""
    _fixed_five("wedge-tree", n)
    return _table(
        [-1, 0, 0, 1, 2], [(1, 0, 2, -1), (1, 0, 2, 1), (1, 0, 2, -1), (1, 0, 2, 1)], d, "wedge-tree"
    )


def diamond(n: int = 4, d: float = 1.0, side: str = "left") -> Formation:
    """Five-robot diamond, leader at the front vertex (docs/theory.md §4.4 proposal); F3 rear, F4 centre."""
    _fixed_five("diamond", n)
    return _table([-1, 0, 0, 0, 0], [(1, 0, 2, -1), (1, 0, 2, 1), (1, 0, 3, 0), (1, 0, 2, 0)], d, "diamond")


def diamond_tree(n: int = 4, d: float = 1.0, side: str = "left") -> Formation:
    """Five-robot diamond as a tree (docs/theory.md §4.4): F3 follows F1, the others the leader, L = 2."""
    _fixed_five("diamond-tree", n)
    return _table(
        [-1, 0, 0, 1, 0], [(1, 0, 2, -1), (1, 0, 2, 1), (1, 0, 2, 1), (1, 0, 2, 0)], d, "diamond-tree"
    )


SchemeBuilder = Callable[[int, float, str], Formation]

#: Schemes whose followers can be put on either side of the leader (the ``side`` argument); the others
#: ignore it.
SIDED_SCHEMES: tuple[str, ...] = ("sl-line-1", "sl-line-2", "ml-line", "line-52")

#: Built-in schemes by name: builder ``(n_followers, spacing, side) -> Formation``.
SCHEMES: dict[str, SchemeBuilder] = {
    "sl-line-1": sl_line_1,
    "sl-line-2": sl_line_2,
    "sl-column-1": sl_column_1,
    "sl-column-1-printed": sl_column_1_printed,
    "sl-column-2": sl_column_2,
    "ml-line": ml_line,
    "ml-column": ml_column,
    "line-52": line_52,
    "wedge": wedge,
    "wedge-tree": wedge_tree,
    "diamond": diamond,
    "diamond-tree": diamond_tree,
}


def build_scheme(name: str, n_followers: int, spacing: float = 1.0, side: str = "left") -> Formation:
    """Build a named scheme of :data:`SCHEMES`.

    Raises
    ------
    ValueError
        For an unknown name, ``n_followers < 1``, ``spacing <= 0`` or a bad ``side``.
    """
    if name not in SCHEMES:
        raise ValueError(f"unknown scheme {name!r}; allowed: {', '.join(SCHEMES)}")
    if n_followers < 1:
        raise ValueError(f"n_followers = {n_followers} must be >= 1")
    if not spacing > 0:
        raise ValueError(f"spacing = {spacing} must be > 0")
    return SCHEMES[name](n_followers, spacing, side)


def formation_from_rows(parent: ArrayLike, offsets: ArrayLike, name: str = "custom") -> Formation:
    """Build a user-defined tree: follower rows ``(H, K, L, R)`` with their parents (leader excluded).

    Parameters
    ----------
    parent : array_like of int, shape (N - 1,)
        Parent of followers 1..N-1.
    offsets : array_like, shape (N - 1, 4)
        Their ``H, K, L, R``.
    """
    par = np.concatenate([[-1], np.asarray(parent, dtype=np.int64)])
    off = np.vstack([np.full((1, 4), np.nan), np.asarray(offsets, dtype=float).reshape(-1, 4)])
    return Formation(parent=par, offsets=off, name=name)
