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

Everything else keeps its value. A learner **told** of a change (:meth:`MapAdapter.told`: the new
map is given) applies these rules to the difference between its map and the new one, then re-runs
PACO on the new map from its old pheromone (new edges at ``tau0``, blocked ones at 0) and puts the
colony's best path first, as the warm start does (raising entries keeps the table optimistic). A
learner **not told** (:meth:`MapAdapter.noticed`) keeps its belief of the map (the map it started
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
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any, ClassVar

import numpy as np

from sb3_iql.grid.bounds import discounted_cost_bound, goal_distance, q_upper_bound, value_upper_bound
from sb3_iql.grid.maps import Cell, GridMap
from sb3_iql.grid.moves import Transitions, transition_rows, transition_tables

KNOWLEDGE = ("told", "noticed", "ignore")
#: ``belief_next`` of a move through a re-opened, untried cell: no outcome is expected
UNKNOWN_OUTCOME = -3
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


def _collision_values(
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
        qr[collide] = _collision_values(qr, new_blocked, t_new.cost[rows], bound, vb, raise_rows)[collide]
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


@dataclass
class MapAdapter:
    """The learner's side of a changing map (an :class:`~sb3_iql.engine.versions.ChangeHandler`).

    :param belief: the map the learner believes in (the one it started from).
    :param bound: its :class:`ValueBound`.
    :param knowledge: ``"told"`` (adapt at every switch to the new version, given), ``"noticed"``
        (compare every transition with the belief) or ``"ignore"`` (keep learning, nothing else).
    :param versions: the env's map versions (what a told learner is given).
    :param paco_kwargs: :func:`~sb3_iql.paco.search.run_paco` arguments of the re-plan; None = no PACO.
    :param pheromone: the warm start's final pheromone (the re-plan starts from it).
    :param seed: seed of the re-plans (re-plan ``k`` uses ``SeedSequence([seed, k])``).
    :param bonus: how far PACO's path is raised above the best other action.
    :param reopen_after: a noticed learner's re-opening rule (:meth:`reopen`): the first round after
        this many episodes, the next one ``reopen_after · 2^k`` episodes after a round, ``k`` the
        rounds in a row that found nothing; None: never.
    """

    belief: GridMap
    bound: ValueBound
    knowledge: str = "told"
    versions: Sequence[GridMap] = ()
    paco_kwargs: dict[str, Any] | None = None
    pheromone: np.ndarray | None = None
    seed: int | None = None
    bonus: float = 1e-3
    reopen_after: int | None = None
    #: one record per adaptation: what it changed and what it cost
    events: list[dict[str, Any]] = field(default_factory=list)
    #: a noticed change re-computes only the rows of the tables, bounds and ``belief_next`` within
    #: one move of the cells it changed (False: every row, as a told change does; the same result,
    #: which the tests check)
    incremental: ClassVar[bool] = True
    #: episodes seen (the engines keep it), the episode of the next re-opening round, rounds in a row
    #: that found nothing, and whether a map change came after the last round (a stop waits for one)
    episodes: int = 0
    next_reopen: int = 0
    fruitless: int = 0
    awaiting_round: bool = False

    def __post_init__(self) -> None:
        if self.knowledge not in KNOWLEDGE:
            raise ValueError(f"unknown knowledge setting {self.knowledge!r}; valid: {', '.join(KNOWLEDGE)}")
        self._tables = transition_tables(self.belief, self.bound.connectivity)
        self._overrides: set[tuple[int, int]] = set()  # moves known to collide though the belief allows them
        self._bound_of: tuple[GridMap, np.ndarray] | None = None  # the closed-form bound of the belief
        self._unknown: set[Cell] = set()  # re-opened cells no move has tried since (any outcome is news)
        self._found = 0  # re-opened cells found free since the last round
        self._untried: list[tuple[int, int]] = []  # moves made untried, not yet taken by the engine
        self._dirty: list[Any] = []  # rows of belief_next to re-compute at the next _sync_dirty
        self._sync_next()
        if self.reopen_after is not None:
            if self.knowledge != "noticed" or int(self.reopen_after) != self.reopen_after or self.reopen_after < 1:
                raise ValueError(
                    f"reopen_after must be a positive number of episodes, for a noticed learner; got "
                    f"{self.reopen_after!r} with knowledge {self.knowledge!r}"
                )
            self.next_reopen = self.next_reopen or int(self.reopen_after)

    @property
    def detect(self) -> bool:
        return self.knowledge == "noticed"

    def _belief_bound(self) -> np.ndarray:
        """``(S, A)`` closed-form bound of the believed map (built once per belief)."""
        if self._bound_of is None or self._bound_of[0] is not self.belief:
            self._bound_of = (self.belief, closed_bound(self.belief, self._tables, self.bound))
        return self._bound_of[1]

    def _sync_next(self) -> None:
        """``belief_next`` from the belief's tables, the untried cells and the overrides (every row)."""
        self._dirty = []
        nxt = np.array(self._tables.next_state, dtype=np.int64)
        if self._unknown:  # a move through a re-opened cell has no believed outcome: whatever happens is news
            nxt[self._unknown_moves()] = UNKNOWN_OUTCOME
        for s, a in self._overrides:  # a move seen to collide collides, whatever else is untried
            nxt[s, a] = s
        self.belief_next = np.ascontiguousarray(nxt)

    def _sync_dirty(self) -> None:
        """:meth:`_sync_next` on the rows marked dirty since the last sync (the others cannot have
        changed: every change of the tables, the untried cells or the overrides marks its rows), on a
        copy (an engine may still hold the old array)."""
        if not self.incremental:
            self._sync_next()
            return
        marked = [np.asarray(d, dtype=np.int64).reshape(-1) for d in self._dirty]
        self._dirty = []
        states = np.unique(np.concatenate(marked)) if marked else np.zeros(0, dtype=np.int64)
        nxt = np.array(self.belief_next)
        if len(states):
            sub = np.array(self._tables.next_state[states], dtype=np.int64)
            if self._unknown:
                sub[self._unknown_rows(states)] = UNKNOWN_OUTCOME
            where = {int(x): i for i, x in enumerate(states.tolist())}
            for s, a in self._overrides:
                if s in where:
                    sub[where[s], a] = s
            nxt[states] = sub
        self.belief_next = np.ascontiguousarray(nxt)

    def _mark(self, cells: Any) -> None:
        """The rows of ``belief_next`` near ``cells`` may change (:func:`near_states`)."""
        self._dirty.append(near_states(self.belief.grid.shape, cells))

    def _unknown_rows(self, states: np.ndarray) -> np.ndarray:
        """``(k, A)`` bool: :meth:`_unknown_moves` of the rows ``states`` only."""
        tables, unknown = self._tables, self._unknown
        n_cols = self.belief.n_cols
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

    def _cells_of(self, s: int, a: int) -> list[Cell]:
        """The cells the move ``(s, a)`` needs free: its target and, for a diagonal, both corners."""
        dr, dc = (int(x) for x in self._tables.moves[a])
        r, c = self.belief.to_cell(s)
        return [(r + dr, c + dc), (r + dr, c), (r, c + dc)] if dr and dc else [(r + dr, c + dc)]

    def _unknown_moves(self) -> np.ndarray:
        """``(S, A)`` bool: the believed-legal moves that need a re-opened, untried cell (vectorised)."""
        gm, tables = self.belief, self._tables
        n_rows, n_cols = gm.grid.shape
        unknown = np.zeros((n_rows + 2, n_cols + 2), dtype=bool)  # a border of known cells
        for r, c in self._unknown:
            unknown[r + 1, c + 1] = True
        rows, cols = np.divmod(np.arange(gm.n_states), n_cols)
        out = np.zeros(tables.next_state.shape, dtype=bool)
        for a, (dr, dc) in enumerate(np.asarray(tables.moves).tolist()):
            r2, c2 = np.clip(rows + dr, -1, n_rows) + 1, np.clip(cols + dc, -1, n_cols) + 1
            hit = unknown[r2, c2]
            if dr and dc:
                hit = hit | unknown[r2, cols + 1] | unknown[rows + 1, c2]
            out[:, a] = hit
        return out & ~np.asarray(tables.blocked)

    @property
    def reopening(self) -> bool:
        return self.reopen_after is not None

    @property
    def may_stop(self) -> bool:
        """Whether a stopping rule may stop this learner: not while a re-opening round is due after a
        map change (the learner does not know of the change; the experiment that made it does)."""
        return not (self.reopening and self.awaiting_round)

    # ------------------------------------------------------------------ ChangeHandler
    def on_change(self, q: np.ndarray, old: int, new: int) -> None:
        if self.knowledge == "told":
            self.told(q, self.versions[new], version=new)
        self.awaiting_round = True

    def on_detect(self, q: np.ndarray, s: int, a: int, s2: int) -> None:
        self.noticed(q, s, a, s2)

    # ------------------------------------------------------------------ told
    def told(self, q: np.ndarray, new_map: GridMap, version: int | None = None) -> dict[str, Any]:
        """The new map is given: re-initialise what the difference makes stale, re-plan with PACO."""
        t0 = time.perf_counter()
        t_new = transition_tables(new_map, self.bound.connectivity)
        event: dict[str, Any] = {"kind": "told", "version": version}
        event |= reinitialise(q, self.belief, new_map, self.bound, self._tables, t_new)
        if self.paco_kwargs is not None:
            event |= self._replan(q, new_map, t_new)
        self.belief, self._tables, self._overrides = new_map, t_new, set()
        self._unknown = set()  # told the whole map: nothing is untried
        self._sync_next()
        event["seconds"] = time.perf_counter() - t0
        self.events.append(event)
        return event

    def _replan(self, q: np.ndarray, new_map: GridMap, t_new: Any) -> dict[str, Any]:
        from sb3_iql.paco.search import run_paco

        kwargs = dict(self.paco_kwargs or {})
        kwargs.pop("progress", None)
        tau0 = float(kwargs.get("tau0", 1.0))
        start = None if self.pheromone is None else replan_pheromone(self.pheromone, self._tables, t_new, tau0)
        k = len(self.events)
        seed = None if self.seed is None else int(np.random.SeedSequence([int(self.seed), k]).generate_state(1)[0])
        result = run_paco(new_map, seed=seed, connectivity=self.bound.connectivity, initial_pheromone=start, **kwargs)
        out: dict[str, Any] = {"paco_seconds": result.seconds, "paco_ant_steps": result.ant_steps}
        out["paco_best_length"] = result.best_length
        if result.best_path:
            states = [new_map.to_state(cell) for cell in result.best_path]
            raise_path(q, states, result.best_actions, self.bonus)
            self.pheromone = result.pheromone
        return out

    # ------------------------------------------------------------------ noticed
    def noticed(self, q: np.ndarray, s: int, a: int, s2: int) -> dict[str, Any]:
        """The move ``(s, a)`` led to ``s2`` against the belief: infer what changed, re-initialise."""
        t0 = time.perf_counter()
        gm, tables = self.belief, self._tables
        dr, dc = (int(x) for x in tables.moves[a])
        r, c = gm.to_cell(s)
        event: dict[str, Any] = {"kind": "noticed", "state": int(s), "action": int(a), "next_state": int(s2)}
        grid = gm.grid.copy()
        untried = [cell for cell in self._cells_of(s, a) if cell in self._unknown]
        if untried and s2 != s:  # a re-opened cell is free after all: its walled neighbours may be too
            self._unknown -= set(untried)
            self._found += len(untried)
            self._mark(untried)
            self._sync_dirty()
            near = {(r2 + i, c2 + j) for r2, c2 in untried for i in (-1, 0, 1) for j in (-1, 0, 1) if (i or j)}
            walls = [cell for cell in sorted(near) if gm.in_bounds(cell) and gm.grid[cell]]
            event |= {"inferred": "open", "cells": len(untried), "reopened": len(walls)}
            if walls:
                event |= self._reopen_cells(q, walls)
            event["seconds"] = time.perf_counter() - t0
            self.events.append(event)
            return event
        if untried and len(untried) == 1 and (dr and dc):  # a diagonal whose one untried cell is the wall
            (cell,) = untried
            self._unknown.discard(cell)
            self._mark([cell])
            grid[cell] = 1
            event |= {"inferred": "cells"} | self._believe(q, grid, keep=(s, a))
            self._sync_dirty()
            event["seconds"] = time.perf_counter() - t0
            self.events.append(event)
            return event
        if not (dr and dc):  # a straight move settles its target (a diagonal with two untried cells does not)
            self._unknown.discard((r + dr, c + dc))
            self._mark([(r + dr, c + dc)])
        if s2 == s:  # it collided: the believed move is blocked now
            if dr and dc:  # a diagonal: the target or a corner; only this move is known to collide
                self._overrides.add((s, a))
                self._dirty.append([s])
                self._sync_dirty()
                row = slice(s, s + 1)
                blocked = tables.blocked[row].copy()
                blocked[0, a] = True
                raise_row = None if self.bound.raise_by is None else self.bound.raise_by[row]
                q[s, a] = _collision_values(
                    q[row], blocked, tables.cost[row], self._belief_bound()[row], self.bound, raise_row
                )[0, a]
                event |= {"inferred": "move", "seconds": time.perf_counter() - t0}
                self.events.append(event)
                return event
            grid[r + dr, c + dc] = 1
        else:  # it moved: the target (and, for a diagonal, both corners) are free
            grid[r + dr, c + dc] = 0
            if dr and dc:
                grid[r + dr, c] = grid[r, c + dc] = 0
            self._overrides.discard((s, a))
            self._dirty.append([s])
        event |= {"inferred": "cells"} | self._believe(q, grid, keep=(s, a))
        if s2 != s and not event["opened_cells"]:  # only an override was wrong: the move itself is fresh
            q[s, a] = self._belief_bound()[s, a]
        self._sync_dirty()
        event["seconds"] = time.perf_counter() - t0
        self.events.append(event)
        return event

    # ------------------------------------------------------------------ re-opening (noticed learners)
    def reopen(self, q: np.ndarray) -> None:
        """One re-opening round: every believed obstacle through which a path could be shorter than the
        learner's current one (:func:`reopen_candidates`) is believed free but *untried* again, with the
        table's opening rule (values raised where a path through it could be shorter). The first move
        through such a cell settles it (:meth:`noticed`): an obstacle again, or free, and then its
        walled neighbours are re-opened too (an opening is often wider than one cell). The next round
        comes ``reopen_after · 2^k`` episodes on, ``k`` the rounds in a row after which no cell was found
        free. The moves whose outcome is untried again: :meth:`take_untried`."""
        t0 = time.perf_counter()
        self.fruitless = 0 if self._found else self.fruitless + 1
        dropped = sorted(self._overrides)  # diagonals seen to collide are tried again, at their bound
        self._overrides.clear()
        self._dirty.append([s for s, _ in dropped])
        if dropped:
            states, actions = np.array(dropped).T
            q[states, actions] = np.maximum(q[states, actions], self._belief_bound()[states, actions])
            self._untried.extend(dropped)
        cells = [c for c in reopen_candidates(q, self.belief, self._tables, self.bound) if c not in self._unknown]
        event: dict[str, Any] = {"kind": "reopened", "episode": self.episodes, "cells": len(cells)}
        event["found"], self._found = self._found, 0
        event["moves_retried"] = len(dropped)
        if cells:
            event |= self._reopen_cells(q, cells)
        else:
            self._sync_dirty()
        self.awaiting_round = False
        assert self.reopen_after is not None
        self.next_reopen = self.episodes + int(self.reopen_after) * 2 ** min(self.fruitless, 40)
        event["seconds"] = time.perf_counter() - t0
        self.events.append(event)

    def _reopen_cells(self, q: np.ndarray, cells: list[Cell]) -> dict[str, int]:
        """Believe ``cells`` free and untried: the opening rule on the table, their moves untried (the
        moves through them change outcome, so :meth:`_believe` lists them for the model to forget)."""
        grid = self.belief.grid.copy()
        for cell in cells:
            grid[cell] = 0
        stats = self._believe(q, grid)
        self._unknown |= set(cells)
        self._mark(cells)
        self._sync_dirty()
        return stats

    def _believe(self, q: np.ndarray, grid: np.ndarray, keep: tuple[int, int] | None = None) -> dict[str, int]:
        """Believe the obstacle ``grid`` from now on: the table rules on the difference, the moves whose
        outcome it alters listed for a planning model to forget (:meth:`_stale`); the caller syncs
        ``belief_next`` (the rows near the changed cells are marked). Returns the table rules' counts.
        Incremental (:attr:`incremental`): the tables, the belief's bound and the rules on the rows near
        the changed cells only."""
        gm, tables, vb = self.belief, self._tables, self.bound
        new = GridMap(grid, gm.start, gm.goal, name=gm.name, check_reachable=False)
        if not self.incremental:
            t_new = transition_tables(new, vb.connectivity)
            stats = reinitialise(q, gm, new, vb, tables, t_new)
            self._stale(tables, t_new, keep)
            self.belief, self._tables = new, t_new
            return stats
        rows = near_states(grid.shape, np.argwhere(gm.grid != new.grid))
        t_new = patch_tables(tables, new.grid, rows, vb.connectivity)
        stats = reinitialise(q, gm, new, vb, tables, t_new, states=rows)
        self._stale(tables, t_new, keep, rows)
        if self._bound_of is not None and self._bound_of[0] is gm:  # the bound's other rows stay
            bound = self._bound_of[1].copy()
            bound[rows] = closed_bound(new, t_new, vb, rows)
            self._bound_of = (new, bound)
        self.belief, self._tables = new, t_new
        self._dirty.append(rows)
        return stats

    def _stale(
        self, old_tables: Any, new_tables: Any, keep: tuple[int, int] | None = None, states: np.ndarray | None = None
    ) -> None:
        """The moves whose believed outcome a change of belief altered (but ``keep``, the move just made):
        a planning model forgets what it saw them do (a collision into a cell now believed free would
        keep the cell's value down). ``states``: sorted rows outside which the tables agree."""
        old_next, new_next = np.asarray(old_tables.next_state), np.asarray(new_tables.next_state)
        if states is None:
            changed = np.argwhere(old_next != new_next).tolist()
        else:
            found = np.argwhere(old_next[states] != new_next[states])
            changed = np.column_stack([states[found[:, 0]], found[:, 1]]).tolist()
        self._untried.extend((int(s), int(a)) for s, a in changed if (s, a) != keep)

    def take_untried(self) -> list[tuple[int, int]]:
        """The moves made untried since the last call (a planning model forgets them), once."""
        out, self._untried = self._untried, []
        return out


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
