"""Optimistic bounds on a grid's values: the closed-form octile bound (no search), and the colony's
(:func:`free_space_distance`, a Dijkstra over the true moves of the cells a walker stood on).

On the env's move model (8 compass moves of length 1 or √2, no corner cutting; or 4 moves of
length 1) no path from a cell to the goal is shorter than the **octile** distance
``max(|dr|, |dc|) + (√2 − 1) · min(|dr|, |dc|)`` (Manhattan ``|dr| + |dc|`` for 4 moves): each move
changes the row and the column by at most one. These distances are *admissible*: they never
overestimate a cost, however the obstacles lie.

With discounting the cost of a path is ``Σ_t γ^t c_t``. A move of cost ``c_t ≥ 1`` that starts when
``T_t = Σ_{u<t} c_u ≥ t`` units of cost have been paid has ``γ^t c_t ≥ γ^{T_t} c_t ≥ ∫_{T_t}^{T_t+c_t}
γ^x dx``, so a path of total cost ``C`` has discounted cost at least ``(1 − γ^C) / ln(1/γ)``, and
``C ≥ h`` (the octile distance) gives the discounted lower bound

    ``L(s) = (1 − γ^h(s)) / ln(1/γ)``   (``L = h`` for ``γ = 1``).

So ``V*(s) ≤ −L(s) + max(G, 0) · γ^{m(s) − 1}`` with ``G`` the goal bonus, paid with the last of at
least ``m(s)`` moves (the Chebyshev distance), and ``Q*(s, a) ≤ r(s, a) + γ V_ub(s')`` (no bootstrap
into the goal).
:class:`~sb3_iql.PACOWarmStart`'s default ``"optimistic"`` mapping starts every Q-table entry from
this bound, which Q-learning's updates keep optimistic (deterministic moves).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

SQRT2_M1 = math.sqrt(2.0) - 1.0


def goal_distance(grid_map: Any, kind: str = "octile") -> np.ndarray:
    """``(S,)`` distance of every cell to the goal: ``"octile"``, ``"manhattan"`` or ``"chebyshev"``."""
    rows, cols = np.divmod(np.arange(grid_map.n_states), grid_map.n_cols)
    dr = np.abs(rows - grid_map.goal[0]).astype(np.float64)
    dc = np.abs(cols - grid_map.goal[1]).astype(np.float64)
    if kind == "octile":
        return np.maximum(dr, dc) + SQRT2_M1 * np.minimum(dr, dc)
    if kind == "manhattan":
        return dr + dc
    if kind == "chebyshev":
        return np.maximum(dr, dc)
    raise ValueError(f"unknown distance {kind!r}; valid: octile, manhattan, chebyshev")


def discounted_cost_bound(cost: np.ndarray, gamma: float) -> np.ndarray:
    """``L = (1 − γ^C) / ln(1/γ)``: no path of total cost ``C`` has a smaller discounted cost (``C`` for γ = 1)."""
    cost = np.asarray(cost, dtype=np.float64)
    if not 0.0 < gamma <= 1.0:
        raise ValueError(f"gamma must be in (0, 1], got {gamma!r}")
    if gamma == 1.0:
        return cost.copy()
    return -np.expm1(cost * math.log(gamma)) / -math.log(gamma)


def value_upper_bound(
    grid_map: Any, gamma: float, goal_reward: float = 0.0, connectivity: int = 8, distance: np.ndarray | None = None
) -> np.ndarray:
    """``(S,)`` upper bound of ``V*(s)`` for the env's reward ``−move length`` (+ ``goal_reward`` at the goal).

    :param distance: an admissible ``(S,)`` cost-to-go (never above the true one) in place of the
        octile (Manhattan) distance, e.g. :func:`free_space_distance`.
    """
    h = goal_distance(grid_map, "octile" if connectivity == 8 else "manhattan") if distance is None else distance
    bound = -discounted_cost_bound(h, gamma)
    if goal_reward > 0:
        fewest = goal_distance(grid_map, "chebyshev" if connectivity == 8 else "manhattan")
        bound += goal_reward * np.power(float(gamma), np.maximum(fewest - 1.0, 0.0))  # paid on the last move
    bound[grid_map.goal_state] = 0.0
    return bound


def q_upper_bound(
    grid_map: Any,
    tables: Any,
    gamma: float,
    goal_reward: float = 0.0,
    connectivity: int = 8,
    distance: np.ndarray | None = None,
) -> np.ndarray:
    """``(S, A)`` upper bound of ``Q*(s, a) = r(s, a) + γ V*(s')`` (terminal into the goal).

    :param distance: an admissible cost-to-go in place of the octile one (:func:`value_upper_bound`).
    """
    v = value_upper_bound(grid_map, gamma, goal_reward, connectivity, distance)
    nxt = tables.next_state
    into_goal = (nxt == grid_map.goal_state) & ~tables.blocked
    reward = -tables.cost + np.where(into_goal, goal_reward, 0.0)
    return reward + np.where(into_goal, 0.0, gamma * v[nxt])


def free_space_distance(grid_map: Any, tables: Any, known: np.ndarray) -> np.ndarray:
    """``(S,)`` shortest distance to the goal when only the moves out of ``known`` cells are as the
    env has them and every other cell's moves are assumed legal (the *free-space assumption* of
    planners on partly known maps, e.g. D* Lite): a Dijkstra over the true move tables of the known
    cells. The true move graph is a subgraph of this one, so the distance never exceeds the true one
    (admissible) and is at least the octile distance; where every cell is known it is the exact
    cost-to-go.

    :param grid_map: the map (its shape and goal).
    :param tables: the env's :class:`~sb3_iql.grid.moves.Transitions` (their ``blocked`` is read only at
        ``known`` cells: what a walker standing there saw).
    :param known: ``(S,)`` bool, the cells whose moves were seen.
    """
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra

    known = np.asarray(known, dtype=bool)
    n_states = grid_map.n_states
    if known.shape != (n_states,):
        raise ValueError(f"known must be a ({n_states},) bool array, got shape {known.shape}")
    rows, cols = np.divmod(np.arange(n_states), grid_map.n_cols)
    moves = np.asarray(tables.moves)
    r2, c2 = rows[:, None] + moves[:, 0], cols[:, None] + moves[:, 1]
    on_map = (r2 >= 0) & (r2 < grid_map.n_rows) & (c2 >= 0) & (c2 < grid_map.n_cols)
    legal = np.where(known[:, None], ~np.asarray(tables.blocked), on_map)
    src, act = np.nonzero(legal)
    dst = r2[src, act] * grid_map.n_cols + c2[src, act]
    length = np.hypot(moves[act, 0], moves[act, 1]).astype(np.float64)
    reverse = csr_matrix((length, (dst, src)), shape=(n_states, n_states))  # goal → s walks s → goal backwards
    dist = np.asarray(dijkstra(reverse, directed=True, indices=grid_map.goal_state), dtype=np.float64)
    octile = goal_distance(grid_map, "octile" if moves.shape[0] == 8 else "manhattan")
    return np.where(np.isfinite(dist), np.maximum(dist, octile), octile)  # inf: walled in by known walls
