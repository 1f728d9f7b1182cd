"""A Q-table that follows a changing map: what a change makes stale, and re-planning (pure numpy).

The learner's table is *optimistic* (``PACOWarmStart``'s default mapping, :mod:`sb3_iql.grid.bounds`):
every entry starts at or above its true value ``Q*(s, a)``, and Q-learning on deterministic moves
keeps it so. A change to the map changes ``Q*``; an entry is **stale** when it may now be *below*
its new true value (the learner would never try it again) or when its move's outcome changed.

* **A newly blocked cell** only removes paths: for every move that stays legal ``Q*_new ≤ Q*_old ≤
  Q``, so no bound is invalidated and the learned values — tighter than any closed-form bound —
  are kept (re-initialising them to the closed-form bound would only make the learner re-explore).
  Stale are the moves that now collide: each is set to the collision's bound
  ``r + γ max_b Q(s, b) + (1 − γ) raise(s)`` over the state's legal moves (a collision is never
  optimal; without this the learner bumps into the new wall until α·cost per try brings it down),
  and the blocked cell's own row (never visited again) to its closed-form bound.
* **A newly opened cell** adds paths, so values may *rise*: every path through an opened cell
  ``c`` costs at least ``h_via(x) = min_c octile(x, c) + octile(c, goal) − (2 − √2)`` from a cell
  ``x`` (the slack covers a diagonal that only passes ``c``'s corner), and every path avoiding them
  existed before. So each legal entry becomes ``max(Q(s, a), B(s, a))`` with ``B`` the closed-form
  bound computed from ``max(octile(s', goal), h_via(s'))``: optimistic again exactly where a path
  through the opening *could* be better than what the table says, and only there. Moves that
  become legal, and the opened cell's row, start at ``B``.

Everything else keeps its value. A learner **told** of a change (a ``TellingAdapter``: the new
map is given) applies these rules to the difference between its map and the new one, then re-runs
PACO on the new map from its old pheromone (new edges at ``tau0``, blocked ones at 0) and puts the
colony's best path first, as the warm start does (raising entries keeps the table optimistic). A
learner **not told** (a ``NoticingAdapter``) keeps its belief of the map (the map it started
from) and compares every transition with it: a straight move that used to succeed and now
collides reveals a blocked cell; a diagonal one reveals only that this move collides (a corner
might be the obstacle); a move that used to collide and now succeeds reveals free cells. It applies
the same rules to what it has learned, without PACO. An opening it never tries stays unnoticed: a
greedy learner has no reason to retry a move it learned collides.

Without a closed-form bound (UCH in the paper's mode, a custom shaping, a non-optimistic warm
start) the bound is the constant ``q_init`` and the opening rule only resets the moves that become
legal and the opened cells' rows: no guarantee that a shortcut is found.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import numpy as np

from sb3_iql.grid.bounds import discounted_cost_bound, goal_distance, q_upper_bound, value_upper_bound
from sb3_iql.grid.maps import Cell, GridMap
from sb3_iql.grid.moves import Transitions, transition_rows, transition_tables

SQRT2 = math.sqrt(2.0)


@dataclass(frozen=True)
class ValueBound:
    """The learner's optimistic bound, as the warm start formed it.

    :param gamma: the learner's γ.
    :param goal_reward: the env's goal bonus.
    :param connectivity: 8 or 4.
    :param raise_by: ``(S,)`` the most the shaping raises a state's value (zeros: no shaping); None:
        no closed form (then the bound is the constant ``q_init``).
    :param q_init: the constant bound without a closed form.
    """

    gamma: float
    goal_reward: float = 0.0
    connectivity: int = 8
    raise_by: np.ndarray | None = None
    q_init: float = 0.0

    @property
    def closed_form(self) -> bool:
        return self.raise_by is not None


def closed_bound(gm: GridMap, tables: Any, vb: ValueBound, states: np.ndarray | None = None) -> np.ndarray:
    """``(S, A)``: the warm start's bound of every entry on map ``gm``; with ``states``, ``(k, A)``:
    those rows only (the same values: a row's bound reads only that row of the tables)."""
    if states is None:
        if vb.raise_by is None:
            return np.full(tables.cost.shape, float(vb.q_init))
        q = q_upper_bound(gm, tables, vb.gamma, vb.goal_reward, vb.connectivity)
        return q + vb.raise_by[:, None]
    nxt, cost, blocked = tables.next_state[states], tables.cost[states], tables.blocked[states]
    if vb.raise_by is None:
        return np.full(cost.shape, float(vb.q_init))
    # q_upper_bound's operations on these rows, its value bound (which reads only the goal) kept
    v = _value_bound(gm.shape, gm.goal, vb.gamma, vb.goal_reward, vb.connectivity)
    into_goal = (nxt == gm.goal_state) & ~blocked
    reward = -cost + np.where(into_goal, vb.goal_reward, 0.0)
    q = reward + np.where(into_goal, 0.0, vb.gamma * v[nxt])
    return q + vb.raise_by[states][:, None]


@functools.lru_cache(maxsize=16)
def _value_bound(shape: tuple[int, int], goal: Cell, gamma: float, goal_reward: float, connectivity: int) -> np.ndarray:
    """:func:`~sb3_iql.grid.bounds.value_upper_bound` of a map of ``shape`` and ``goal`` (read only)."""
    n_rows, n_cols = shape
    where = SimpleNamespace(n_states=n_rows * n_cols, n_cols=n_cols, goal=goal, goal_state=goal[0] * n_cols + goal[1])
    v = value_upper_bound(where, gamma, goal_reward, connectivity)
    v.setflags(write=False)
    return v


def near_states(shape: tuple[int, int], cells: Any) -> np.ndarray:
    """The sorted states within one move (Chebyshev distance ≤ 1) of ``cells``: the rows of the
    transition tables (and of every rule of :func:`reinitialise` but the opening's raise) that a
    change of those cells can alter — a move reads only its start, its target and, for a diagonal,
    the two corners, all next to the start."""
    n_rows, n_cols = shape
    c = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    if len(c) == 0:
        return np.zeros(0, dtype=np.int64)
    rc = (c[:, None, :] + _AROUND[None, :, :]).reshape(-1, 2)
    ok = (rc[:, 0] >= 0) & (rc[:, 0] < n_rows) & (rc[:, 1] >= 0) & (rc[:, 1] < n_cols)
    return np.unique(rc[ok, 0] * n_cols + rc[ok, 1])


_AROUND = np.array([(i, j) for i in (-1, 0, 1) for j in (-1, 0, 1)], dtype=np.int64)


def patch_tables(tables: Transitions, grid: np.ndarray, states: np.ndarray, connectivity: int) -> Transitions:
    """``transition_tables(grid)`` from the tables of a map that differs from ``grid`` only in cells
    whose :func:`near_states` are in ``states``: those rows re-computed, on copies."""
    nxt, blocked = tables.next_state.copy(), tables.blocked.copy()
    if len(states):
        nxt[states], blocked[states] = transition_rows(grid, states, connectivity)
    return Transitions(nxt, tables.cost, blocked, tables.moves)


def _octile_to(rows: np.ndarray, cols: np.ndarray, cell: Cell, connectivity: int) -> np.ndarray:
    dr, dc = np.abs(rows - cell[0]).astype(np.float64), np.abs(cols - cell[1]).astype(np.float64)
    if connectivity == 4:
        return dr + dc
    return np.maximum(dr, dc) + (SQRT2 - 1.0) * np.minimum(dr, dc)


def learned_cost(q: np.ndarray, old_tables: Any, gm: GridMap, vb: ValueBound) -> np.ndarray | None:
    """``(S,)``: a lower bound of every cell's old cost to the goal read from an optimistic table
    (``raise(s) + G − max_a Q(s, a)`` over the old map's legal moves), or None (γ < 1 or no closed form)."""
    if vb.raise_by is None or vb.gamma != 1.0:
        return None
    best = np.where(old_tables.blocked, -np.inf, q).max(axis=1)
    cost = vb.raise_by + vb.goal_reward - best
    cost[gm.goal_state] = 0.0
    return np.where(np.isfinite(cost), cost, 0.0)


def via_bound(
    gm: GridMap, tables: Any, opened: Sequence[Cell], vb: ValueBound, learned: np.ndarray | None = None
) -> np.ndarray:
    """``(S, A)``: the closed-form bound with the distance to the goal raised to the least cost of a
    path through the ``opened`` cells (see the module docstring). With ``learned`` (old costs to the
    goal from the table, :func:`learned_cost`), a path's cost after its last move that touches an
    opened cell is at least the learned cost of where that move ends (a free neighbour ``m`` of an
    opened cell): ``h_via(x) = min_m octile(x, m) + learned(m)``."""
    assert vb.raise_by is not None
    kind = "octile" if vb.connectivity == 8 else "manhattan"
    h_goal = goal_distance(gm, kind)
    rows, cols = np.divmod(np.arange(gm.n_states), gm.n_cols)
    h_via = np.full(gm.n_states, np.inf)
    if learned is None:
        for cell in opened:
            h_via = np.minimum(h_via, _octile_to(rows, cols, cell, vb.connectivity) + h_goal[gm.to_state(cell)])
        h_via -= 2.0 - SQRT2 if vb.connectivity == 8 else 0.0  # a diagonal past an opened cell's corner
    else:
        ends = {
            (r + dr, c + dc)
            for r, c in opened
            for dr in (-1, 0, 1)
            for dc in (-1, 0, 1)
            if gm.in_bounds((r + dr, c + dc)) and not gm.grid[r + dr, c + dc]
        } - set(opened)
        for m in sorted(ends):
            s = gm.to_state(m)
            rest = max(float(h_goal[s]), float(learned[s]))
            h_via = np.minimum(h_via, _octile_to(rows, cols, m, vb.connectivity) + rest)
    h = np.maximum(h_goal, h_via)
    v = -discounted_cost_bound(h, vb.gamma)
    if vb.goal_reward > 0:
        fewest = goal_distance(gm, "chebyshev" if vb.connectivity == 8 else "manhattan")
        v = v + vb.goal_reward * np.power(float(vb.gamma), fewest)
    v[gm.goal_state] = 0.0
    nxt = tables.next_state
    into_goal = (nxt == gm.goal_state) & ~tables.blocked
    reward = -tables.cost + np.where(into_goal, vb.goal_reward, 0.0)
    return reward + np.where(into_goal, 0.0, vb.gamma * v[nxt]) + vb.raise_by[:, None]


def collision_values(
    q: np.ndarray, blocked: np.ndarray, cost: np.ndarray, bound: np.ndarray, vb: ValueBound, raise_by: Any
) -> np.ndarray:
    """The bound of every move of the given rows (``(k, A)`` arrays; ``raise_by``: those rows' raise,
    None without a closed form) as a collision: ``−cost + γ max_legal Q(s, ·) + (1 − γ) raise``,
    capped by the closed-form bound (the bound alone where a state has no legal move)."""
    legal = ~blocked
    best = np.where(legal, q, -np.inf).max(axis=1)
    lift = 0.0 if raise_by is None else (1.0 - vb.gamma) * raise_by
    value = -cost + (vb.gamma * best + lift)[:, None]
    return np.where(np.isfinite(best)[:, None], np.minimum(bound, value), bound)


def changed_cells(old: GridMap, new: GridMap) -> tuple[list[Cell], list[Cell]]:
    """``(blocked, opened)``: cells that became obstacles and cells that became free."""
    a, b = old.grid, new.grid
    blocked = [(int(r), int(c)) for r, c in zip(*np.nonzero((a == 0) & (b != 0)), strict=True)]
    opened = [(int(r), int(c)) for r, c in zip(*np.nonzero((a != 0) & (b == 0)), strict=True)]
    return blocked, opened


def reinitialise(
    q: np.ndarray,
    old: GridMap,
    new: GridMap,
    vb: ValueBound,
    old_tables: Any = None,
    new_tables: Any = None,
    use_table: bool = True,
    states: np.ndarray | None = None,
) -> dict[str, int]:
    """Re-initialise in place the entries of ``q`` that the change ``old → new`` makes stale (module
    docstring); the others keep their values. Returns how many entries each rule set.

    :param states: sorted rows outside which the two maps' tables agree (``near_states`` of the changed
        cells): every rule but an opening's raise works on those rows only (the same result; a
        detection of one cell then costs its neighbourhood, not the map). None: all rows."""
    t_old = old_tables if old_tables is not None else transition_tables(old, vb.connectivity)
    t_new = new_tables if new_tables is not None else transition_tables(new, vb.connectivity)
    blocked_cells, opened = changed_cells(old, new)
    n_states = q.shape[0]
    rows = np.arange(n_states) if states is None else np.asarray(states, dtype=np.int64)
    bound = closed_bound(new, t_new, vb, rows)
    new_blocked = t_new.blocked[rows]
    legal = ~new_blocked
    newly_legal = t_old.blocked[rows] & legal
    newly_blocked = ~t_old.blocked[rows] & new_blocked
    opened_rows = np.zeros(n_states, dtype=bool)
    for cell in opened:
        opened_rows[new.to_state(cell)] = True
    closed_rows = np.zeros(n_states, dtype=bool)
    for cell in blocked_cells:
        closed_rows[new.to_state(cell)] = True
    opened_rows, closed_rows = opened_rows[rows], closed_rows[rows]
    stats = {"blocked_cells": len(blocked_cells), "opened_cells": len(opened), "raised": 0, "fresh": 0}
    fresh = newly_legal | (opened_rows[:, None] & legal)
    qr = q[rows]
    if opened:
        learned = learned_cost(q, t_old, old, vb) if use_table else None
        target = bound
        if vb.closed_form:  # an opening may raise any entry of the map
            full = via_bound(new, t_new, opened, vb, learned)
            fresh_all = np.zeros(q.shape, dtype=bool)
            fresh_all[rows] = fresh
            up = ~t_new.blocked & ~fresh_all & (q < full)
            q[up] = full[up]
            stats["raised"] = int(up.sum())
            qr, target = q[rows], full[rows]
        # a move that touches an opened cell may continue on an old path: only the learned bound (which
        # covers a path that leaves the opening where this move ends) or the closed form bounds it
        qr[fresh] = (target if learned is not None else bound)[fresh]
        stats["fresh"] = int(fresh.sum())
    free_new = new.grid.ravel()[rows] == 0
    collide = new_blocked & free_new[:, None] & (newly_blocked | opened_rows[:, None])
    if collide.any():
        raise_rows = None if vb.raise_by is None else vb.raise_by[rows]
        qr[collide] = collision_values(qr, new_blocked, t_new.cost[rows], bound, vb, raise_rows)[collide]
    stats["collisions"] = int(collide.sum())
    qr[closed_rows] = bound[closed_rows]
    q[rows] = qr
    return stats


def raise_path(q: np.ndarray, states: Sequence[int], actions: Sequence[int], bonus: float) -> None:
    """Put a path first (the ``"optimistic"`` warm start's rule): each of its entries ``bonus`` above
    the best other action of its state."""
    s = np.asarray(states[: len(actions)], dtype=np.int64)
    a = np.asarray(actions, dtype=np.int64)
    if len(a):
        q[s, a] = q[s].max(axis=1) + bonus


def replan_pheromone(old: np.ndarray, old_tables: Any, new_tables: Any, tau0: float = 1.0) -> np.ndarray:
    """The colony's starting pheromone on a changed map: the old pheromone where a move stays legal,
    ``tau0`` on moves that became legal, 0 on blocked moves."""
    tau = np.array(old, dtype=np.float64)
    tau[old_tables.blocked & ~new_tables.blocked] = float(tau0)
    tau[new_tables.blocked] = 0.0
    return tau


def reopen_candidates(q: np.ndarray, gm: GridMap, tables: Any, vb: ValueBound) -> list[Cell]:
    """The obstacles of ``gm`` next to a free cell through which a path from the start could cost less
    than the table's cost of the start (all of them without that cost: γ < 1 or no closed form)."""
    grid = gm.grid
    free = grid == 0
    near = np.zeros_like(free)
    padded = np.pad(free, 1)
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            near |= padded[1 + dr : 1 + dr + grid.shape[0], 1 + dc : 1 + dc + grid.shape[1]]
    walls = np.argwhere(~free & near)
    if len(walls) == 0:
        return []
    learned = learned_cost(q, tables, gm, vb)
    if learned is not None:
        rows, cols = walls[:, 0], walls[:, 1]
        via = _octile_to(rows, cols, gm.start, vb.connectivity) + _octile_to(rows, cols, gm.goal, vb.connectivity)
        via -= 2.0 - SQRT2 if vb.connectivity == 8 else 0.0
        walls = walls[via < learned[gm.start_state] - 1e-9]
    return [(int(r), int(c)) for r, c in walls.tolist()]
