"""Exact optimal-path reference: A* / Dijkstra on exactly the env's move rules (pure numpy/heapq)."""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence

import numpy as np

from sb3_iql.grid.moves import Cell, MapLike, transition_tables


def _octile(a: Cell, b: Cell) -> float:
    dr, dc = abs(a[0] - b[0]), abs(a[1] - b[1])
    return max(dr, dc) + (math.sqrt(2.0) - 1.0) * min(dr, dc)


def shortest_path(
    grid_map: MapLike,
    start: Sequence[int] | None = None,
    goal: Sequence[int] | None = None,
    connectivity: int = 8,
) -> tuple[float, list[Cell]]:
    """Length and cells of a shortest path from ``start`` to ``goal`` (default: the map's).

    A* with the octile heuristic (admissible and consistent for 8-connected moves of cost 1 and
    √2; Manhattan for ``connectivity=4``) on the env's move rules: no corner cutting, so the
    result is the optimum any learner on the env can reach. Returns ``(inf, [])`` if the goal is
    unreachable. Ties are broken deterministically, so the returned cells are reproducible.
    """
    s = tuple(grid_map.start if start is None else start)
    g = tuple(grid_map.goal if goal is None else goal)
    for label, cell in (("start", s), ("goal", g)):
        if not grid_map.in_bounds(cell):  # type: ignore[arg-type]
            raise ValueError(f"{label} {cell} is off the map of shape {grid_map.shape}")
        if grid_map.grid[cell]:
            raise ValueError(f"{label} {cell} is on an obstacle")
    tables = transition_tables(grid_map, connectivity)
    nxt, cost, blocked = tables.next_state.tolist(), tables.cost.tolist(), tables.blocked.tolist()
    n_cols = grid_map.n_cols
    s_idx, g_idx = s[0] * n_cols + s[1], g[0] * n_cols + g[1]
    gc = (g[0], g[1])

    def h(state: int) -> float:
        cell = divmod(state, n_cols)
        if connectivity == 4:
            return float(abs(cell[0] - gc[0]) + abs(cell[1] - gc[1]))
        return _octile(cell, gc)

    best = {s_idx: 0.0}
    parent: dict[int, int] = {}
    heap = [(h(s_idx), 0.0, s_idx)]
    closed: set[int] = set()
    while heap:
        _, d, u = heapq.heappop(heap)
        if u in closed:
            continue
        if u == g_idx:
            cells = [divmod(u, n_cols)]
            while u in parent:
                u = parent[u]
                cells.append(divmod(u, n_cols))
            return d, cells[::-1]
        closed.add(u)
        for a, v in enumerate(nxt[u]):
            if blocked[u][a] or v in closed:
                continue
            nd = d + cost[u][a]
            if nd < best.get(v, math.inf) - 1e-12:
                best[v] = nd
                parent[v] = u
                heapq.heappush(heap, (nd + h(v), nd, v))
    return math.inf, []


def cost_to_go(grid_map: MapLike, connectivity: int = 8) -> np.ndarray:
    """Optimal cost from every state to the goal (``inf`` for obstacles and unreachable cells).

    Dijkstra from the goal; the move graph is symmetric (a move and its reverse are legal
    together and cost the same), so this is the cost of reaching the goal from each cell.
    """
    tables = transition_tables(grid_map, connectivity)
    nxt, cost, blocked = tables.next_state.tolist(), tables.cost.tolist(), tables.blocked.tolist()
    dist = np.full(grid_map.n_states, np.inf)
    g = grid_map.goal_state
    dist[g] = 0.0
    heap = [(0.0, g)]
    while heap:
        d, u = heapq.heappop(heap)
        if d > dist[u]:
            continue
        for a, v in enumerate(nxt[u]):
            if blocked[u][a]:
                continue
            nd = d + cost[u][a]
            if nd < dist[v] - 1e-12:
                dist[v] = nd
                heapq.heappush(heap, (nd, v))
    return dist
