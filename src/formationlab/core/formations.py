"""Formation structures of section 2.3: who follows whom, with which (H, K, L, R).

A formation is a tree over robots ``0..N-1``. Robot 0 is the physical leader (no parent); every other
robot ``j`` tracks a parent ``p < j`` with offsets ``(H, K)`` on the parent (header point, eq. (2.4)) and
``(L, R)`` on itself (virtual point, eq. (2.5)). Single-leader schemes have every parent equal to 0;
multi-leader schemes are chains ``j -> j - 1`` (docs/theory.md §4.3).

The parameter tables are those of docs/theory.md §4.4 (corrected where the chapter's are wrong: E4, E5).
All schemes are given in units of a spacing ``d`` (default 1 m) that scales H, K, L and R together.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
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


def _table(parent: list[int], rows: Sequence[Sequence[float]], d: float, name: str) -> Formation:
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


def _arm(j: int) -> tuple[int, float]:
    """Rank ``k = ceil(j / 2)`` of follower ``j`` on a two-armed pattern and its side (+1 left, -1 right)."""
    return (j + 1) // 2, 1.0 if j % 2 == 1 else -1.0


def wedge(n: int = 4, d: float = 1.0, side: str = "left") -> Formation:
    """Wedge, leader at the apex; slot of rank ``k`` at ``(-k, +-k)`` (odd followers left, even right).

    Ranks 1 and 2 follow the leader with the five-robot table of docs/theory.md §4.4 (``L = k + 1``,
    ``R = -+k``); every later follower continues its arm as a multi-leader chain: it follows the robot one
    rank ahead on its side (``j - 2``) with that robot's rank-1 row ``(1, 0, 2, -+1)``.
    """
    parent, rows = [-1], []
    for j in range(1, n + 1):
        k, s = _arm(j)
        parent.append(0 if k <= 2 else j - 2)
        rows.append((1.0, 0.0, k + 1.0, -s * k) if k <= 2 else (1.0, 0.0, 2.0, -s))
    return _table(parent, rows, d, "wedge")


def wedge_tree(n: int = 4, d: float = 1.0, side: str = "left") -> Formation:
    """Wedge as a tree (docs/theory.md §4.4): rank 1 follows the leader, each later rank the one ahead.

    Every row is ``(1, 0, 2, -+1)``, so each arm is a multi-leader chain of diagonal steps ``(-1, +-1)``.
    """
    parent = [-1] + [0 if j <= 2 else j - 2 for j in range(1, n + 1)]
    return _table(parent, [(1.0, 0.0, 2.0, -_arm(j)[1]) for j in range(1, n + 1)], d, "wedge-tree")


#: Rows ``(H, K, L, R)`` of the five-robot diamonds (docs/theory.md §4.4), followers 1..4 of one block.
_DIAMOND = ((1.0, 0.0, 2.0, -1.0), (1.0, 0.0, 2.0, 1.0), (1.0, 0.0, 3.0, 0.0), (1.0, 0.0, 2.0, 0.0))
_DIAMOND_TREE = ((1.0, 0.0, 2.0, -1.0), (1.0, 0.0, 2.0, 1.0), (1.0, 0.0, 2.0, 1.0), (1.0, 0.0, 2.0, 0.0))


def _diamonds(
    n: int, rows: tuple[tuple[float, ...], ...], local: tuple[int, ...]
) -> tuple[list[int], list[tuple[float, ...]]]:
    """Parents and rows of a column of diamonds.

    Block ``b`` (followers ``4b + 1 .. 4b + 4``) is led by the rear vertex of the block ahead (follower
    ``4b - 1``; the leader for ``b = 0``). ``local`` names each row's parent inside its block: 0 the
    block's leader, ``i`` its ``i``-th follower.
    """
    parent, out = [-1], []
    for j in range(1, n + 1):
        b, i = divmod(j - 1, 4)
        head = 0 if b == 0 else 4 * b - 1
        parent.append(head if local[i] == 0 else 4 * b + local[i])
        out.append(rows[i])
    return parent, out


def diamond(n: int = 4, d: float = 1.0, side: str = "left") -> Formation:
    """Diamonds, leader at the front vertex (docs/theory.md §4.4 proposal): F1 left, F2 right, F3 rear.

    F4 is the centre; further followers form the next diamond behind, led by the rear vertex of the one
    ahead.
    """
    parent, rows = _diamonds(n, _DIAMOND, (0, 0, 0, 0))
    return _table(parent, rows, d, "diamond")


def diamond_tree(n: int = 4, d: float = 1.0, side: str = "left") -> Formation:
    """Diamonds as trees (docs/theory.md §4.4): in each block F3 follows F1, the others the block's head."""
    parent, rows = _diamonds(n, _DIAMOND_TREE, (0, 0, 1, 0))
    return _table(parent, rows, d, "diamond-tree")


def line(n: int, d: float = 1.0, side: str = "left") -> Formation:
    """Line abreast centred on the leader: rank ``k`` at ``(0, +-k)``, two multi-leader line chains (E5).

    Follower ``j`` follows the leader (rank 1) or the robot one rank nearer on its side (``j - 2``), with
    the corrected multi-leader row ``(1, +-1, 1, 0)``.
    """
    parent = [-1] + [0 if j <= 2 else j - 2 for j in range(1, n + 1)]
    return _table(parent, [(1.0, _arm(j)[1], 1.0, 0.0) for j in range(1, n + 1)], d, "line")


def column(n: int, d: float = 1.0, side: str = "left") -> Formation:
    """Column behind the leader: the multi-leader column chain (section 2.3.4), slot ``(-j, 0)``."""
    return _table(list(range(-1, n)), [(0.0, 0.0, 1.0, 0.0)] * n, d, "column")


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
    "line": line,
    "column": column,
}


def build_scheme(name: str, n_followers: int, spacing: float = 1.0, side: str = "left") -> Formation:
    """Build a named scheme of :data:`SCHEMES`.

    Raises
    ------
    ValueError
        For an unknown name, ``n_followers < 1``, ``spacing <= 0`` or a bad ``side``.
    """
    if name not in SCHEMES:
        raise ValueError(
            f"unknown scheme {name!r}; allowed: {', '.join(SCHEMES)}; any other tree: "
            'scheme = "custom" with [[formation.robots]] rows (docs/schemes.md)'
        )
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
