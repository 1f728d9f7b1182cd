"""Which moves of a believed map need a re-opened, untried cell (pure numpy): a noticing learner
expects no outcome of them (:class:`sb3_iql.changing.adapter.NoticingAdapter`), so whatever they
do is news."""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_iql.grid.maps import Cell, GridMap


def untried_moves(gm: GridMap, tables: Any, unknown: set[Cell]) -> np.ndarray:
    """``(S, A)`` bool: the moves legal on ``gm`` (``tables``: its transition tables) that need a cell
    of ``unknown``, as target or, for a diagonal, as a corner (vectorised)."""
    n_rows, n_cols = gm.grid.shape
    marked = np.zeros((n_rows + 2, n_cols + 2), dtype=bool)  # a border of known cells
    for r, c in unknown:
        marked[r + 1, c + 1] = True
    rows, cols = np.divmod(np.arange(gm.n_states), n_cols)
    out = np.zeros(tables.next_state.shape, dtype=bool)
    for a, (dr, dc) in enumerate(np.asarray(tables.moves).tolist()):
        r2, c2 = np.clip(rows + dr, -1, n_rows) + 1, np.clip(cols + dc, -1, n_cols) + 1
        hit = marked[r2, c2]
        if dr and dc:
            hit = hit | marked[r2, cols + 1] | marked[rows + 1, c2]
        out[:, a] = hit
    return out & ~np.asarray(tables.blocked)


def untried_rows(gm: GridMap, tables: Any, unknown: set[Cell], states: np.ndarray) -> np.ndarray:
    """``(k, A)`` bool: :func:`untried_moves` of the rows ``states`` only."""
    n_cols = gm.n_cols
    moves = np.asarray(tables.moves).tolist()
    blocked = np.asarray(tables.blocked)[states].tolist()
    out = np.zeros((len(states), len(moves)), dtype=bool)
    for i, s in enumerate(states.tolist()):
        r, c = divmod(s, n_cols)
        row = blocked[i]
        for a, (dr, dc) in enumerate(moves):
            if row[a]:
                continue
            if (r + dr, c + dc) in unknown or (dr and dc and ((r + dr, c) in unknown or (r, c + dc) in unknown)):
                out[i, a] = True
    return out
