"""The move model shared by the env, the planners and the learners.

Actions are compass moves numbered clockwise from north (row 0 is the top of the map):

====== ===== ===== ===== ===== ===== ===== ===== =====
action   0     1     2     3     4     5     6     7
name     N     NE    E     SE    S     SW    W     NW
====== ===== ===== ===== ===== ===== ===== ===== =====

With ``connectivity=4`` the actions are ``N, E, S, W`` (numbered 0–3). A diagonal move is legal
only if both orthogonal cells it passes are free (no corner cutting, as the paper's Fig. 5 and the
MovingAI benchmarks). A move off the map, into an obstacle or across a corner leaves the agent in
place, costs the attempted move's length (1 or √2) and counts as a collision.
"""

from __future__ import annotations

from typing import Any, NamedTuple, Protocol

import numpy as np

#: A cell as ``(row, col)``, row 0 at the top.
Cell = tuple[int, int]


class MapLike(Protocol):
    """What the move model and the planners read of a map (:class:`sb3_iql.GridMap` has it)."""

    grid: np.ndarray
    start: Cell
    goal: Cell

    @property
    def shape(self) -> tuple[int, int]: ...

    @property
    def n_cols(self) -> int: ...

    @property
    def n_states(self) -> int: ...

    @property
    def goal_state(self) -> int: ...

    def in_bounds(self, cell: Cell) -> bool: ...


SQRT2 = float(np.sqrt(2.0))
#: (d_row, d_col) of the 8 moves, clockwise from north.
MOVES_8 = np.array([(-1, 0), (-1, 1), (0, 1), (1, 1), (1, 0), (1, -1), (0, -1), (-1, -1)], dtype=np.int64)
MOVES_4 = MOVES_8[::2].copy()
MOVE_NAMES_8 = ("N", "NE", "E", "SE", "S", "SW", "W", "NW")
MOVE_NAMES_4 = MOVE_NAMES_8[::2]


def moves_for(connectivity: int) -> np.ndarray:
    """The ``(n_actions, 2)`` array of (d_row, d_col) for 8- or 4-connected moves."""
    if connectivity == 8:
        return MOVES_8
    if connectivity == 4:
        return MOVES_4
    raise ValueError(f"connectivity must be 4 or 8, got {connectivity!r}")


class Transitions(NamedTuple):
    """Deterministic transition tables of a map, indexed ``[state, action]``.

    ``next_state`` is where the move ends (the same state when blocked), ``cost`` the attempted
    move's Euclidean length, ``blocked`` whether the move was refused (a collision).
    """

    next_state: np.ndarray  # int64 (S, A)
    cost: np.ndarray  # float64 (S, A)
    blocked: np.ndarray  # bool (S, A)
    moves: np.ndarray  # int64 (A, 2)


#: the tables of the last few obstacle grids (a suite builds an env per query of one map): grid bytes → tables
_TABLES: dict[tuple[tuple[int, ...], int, bytes], Transitions] = {}
_TABLES_KEPT = 4


def transition_tables(grid_map: MapLike | np.ndarray | Any, connectivity: int = 8) -> Transitions:
    """Build the next-state, cost and collision tables of every (state, action) in one pass.

    The tables of the last few grids are kept and shared (every query of a map has the same tables): treat
    them as read-only, or copy them first (as :func:`sb3_iql.changing.stale.patch_tables` does).

    :param grid_map: a map (anything with a ``grid`` array, such as :class:`sb3_iql.GridMap`) or
        the 0/1 obstacle array itself.
    """
    grid = np.asarray(getattr(grid_map, "grid", grid_map), dtype=np.uint8)
    moves = moves_for(connectivity)
    key = (grid.shape, int(connectivity), grid.tobytes())
    kept = _TABLES.get(key)
    if kept is not None:
        return kept
    next_state, blocked = transition_rows(grid, np.arange(grid.size), connectivity)
    diagonal = (moves[:, 0] != 0) & (moves[:, 1] != 0)
    cost = np.where(diagonal[None, :], SQRT2, 1.0) * np.ones_like(next_state, dtype=np.float64)
    tables = Transitions(next_state, cost, blocked, moves)
    if len(_TABLES) >= _TABLES_KEPT:
        del _TABLES[next(iter(_TABLES))]
    _TABLES[key] = tables
    return tables


def transition_rows(grid: np.ndarray, states: np.ndarray, connectivity: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """``(next_state, blocked)`` of the rows ``states`` of :func:`transition_tables` (the same values:
    a change of a few cells re-computes only the rows of the cells within one move of them)."""
    grid = np.asarray(grid)
    moves = moves_for(connectivity)
    n_rows, n_cols = grid.shape
    here = np.asarray(states, dtype=np.int64)
    rows, cols = np.divmod(here, n_cols)
    padded = np.ones((n_rows + 2, n_cols + 2), dtype=bool)  # border of obstacles
    padded[1:-1, 1:-1] = grid != 0

    def free(r: np.ndarray, c: np.ndarray) -> np.ndarray:
        return ~padded[r + 1, c + 1]

    dr, dc = moves[:, 0][None, :], moves[:, 1][None, :]
    r2, c2 = rows[:, None] + dr, cols[:, None] + dc
    r2c, c2c = np.clip(r2, -1, n_rows), np.clip(c2, -1, n_cols)
    ok = free(r2c, c2c)
    diagonal = (dr != 0) & (dc != 0)
    # no corner cutting: both orthogonal neighbours of a diagonal move must be free
    side_a = free(np.clip(rows[:, None] + dr, -1, n_rows), np.broadcast_to(cols[:, None], r2.shape))
    side_b = free(np.broadcast_to(rows[:, None], r2.shape), np.clip(cols[:, None] + dc, -1, n_cols))
    ok &= ~diagonal | (side_a & side_b)
    ok &= free(rows, cols)[:, None]  # moves out of an obstacle cell never happen; keep them in place
    next_state = np.where(ok, r2 * n_cols + c2, here[:, None]).astype(np.int64)
    return next_state, ~ok
