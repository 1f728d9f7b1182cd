"""The learner's side of a changing map (pure numpy): one belief of the map and two strategies that keep
it in step with the env, :class:`TellingAdapter` (told each new map) and :class:`NoticingAdapter`
(infers what changed from its own transitions, and holds re-opening rounds). :class:`MapAdapter` is
their base (the belief, and what being given a map does to it); :func:`map_adapter` builds the class of a
knowledge setting. What a change makes stale, and the rules that re-initialise it, are in
:mod:`sb3_iql.changing.stale`.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from sb3_iql.changing.stale import (
    ValueBound,
    closed_bound,
    collision_values,
    near_states,
    patch_tables,
    raise_path,
    reinitialise,
    reopen_candidates,
    replan_pheromone,
)
from sb3_iql.changing.untried import untried_moves, untried_rows
from sb3_iql.grid.maps import Cell, GridMap
from sb3_iql.grid.moves import transition_tables

KNOWLEDGE = ("told", "noticed", "ignore")
#: ``belief_next`` of a move through a re-opened, untried cell: no outcome is expected
UNKNOWN_OUTCOME = -3


@dataclass
class MapAdapter:
    """The learner's belief of a changing map (an :class:`~sb3_iql.engine.versions.ChangeHandler`).

    The base keeps the belief and is what ``"ignore"`` needs (a change alters nothing); its two
    strategies are :class:`TellingAdapter` and :class:`NoticingAdapter`. :func:`map_adapter` builds the
    class of a ``knowledge`` setting.

    :param belief: the map the learner believes in (the one it started from).
    :param bound: its :class:`ValueBound`.
    :param knowledge: the class's own setting (:attr:`kind`, its default): ``"ignore"`` for the base (keep
        learning, nothing else), ``"told"`` for a :class:`TellingAdapter` (adapt at every switch to the new
        version, given), ``"noticed"`` for a :class:`NoticingAdapter` (compare every transition with the
        belief).
    :param versions: the env's map versions (what a told learner is given).
    :param paco_kwargs: :func:`~sb3_iql.paco.search.run_paco` arguments of the re-plan; None = no PACO.
    :param pheromone: the warm start's final pheromone (the re-plan starts from it).
    :param seed: seed of the re-plans (re-plan ``k`` uses ``SeedSequence([seed, k])``).
    :param bonus: how far PACO's path is raised above the best other action.
    :param reopen_after: a noticed learner's re-opening rule (:meth:`NoticingAdapter.reopen`): the
        first round after this many episodes, the next one ``reopen_after · 2^k`` episodes after a
        round, ``k`` the rounds in a row that found nothing; None: never (the only value the other
        classes take).
    """

    belief: GridMap
    bound: ValueBound
    knowledge: str = "ignore"
    versions: Sequence[GridMap] = ()
    paco_kwargs: dict[str, Any] | None = None
    pheromone: np.ndarray | None = None
    seed: int | None = None
    bonus: float = 1e-3
    reopen_after: int | None = None
    #: one record per adaptation: what it changed and what it cost
    events: list[dict[str, Any]] = field(default_factory=list)
    #: episodes seen (the engines keep it), the episode of the next re-opening round, rounds in a row
    #: that found nothing, and whether a map change came after the last round (a stop waits for one);
    #: kept (and saved) by every class, used by a noticing one
    episodes: int = 0
    next_reopen: int = 0
    fruitless: int = 0
    awaiting_round: bool = False
    #: the knowledge setting a class implements
    kind: ClassVar[str] = "ignore"

    def __post_init__(self) -> None:
        if self.knowledge != self.kind:
            if self.knowledge not in KNOWLEDGE:
                raise ValueError(f"unknown knowledge setting {self.knowledge!r}; valid: {', '.join(KNOWLEDGE)}")
            raise ValueError(
                f"a {type(self).__name__} is {self.kind!r}, not {self.knowledge!r}: build the adapter of a knowledge "
                f"setting with map_adapter(belief, bound, {self.knowledge!r}, ...)"
            )
        self._tables = transition_tables(self.belief, self.bound.connectivity)
        self._overrides: set[tuple[int, int]] = set()  # moves known to collide though the belief allows them
        self._bound_of: tuple[GridMap, np.ndarray] | None = None  # the closed-form bound of the belief
        self._unknown: set[Cell] = set()  # re-opened cells no move has tried since (any outcome is news)
        self._found = 0  # re-opened cells found free since the last round
        self._untried: list[tuple[int, int]] = []  # moves made untried, not yet taken by the engine
        self._dirty: list[Any] = []  # rows of belief_next to re-compute at the next _sync_dirty
        self._sync_next()
        self._check_reopen()

    def _check_reopen(self) -> None:
        """``reopen_after`` is for a noticed learner only (:meth:`NoticingAdapter._check_reopen`)."""
        if self.reopen_after is not None:
            raise ValueError(
                f"reopen_after must be a positive number of episodes, for a noticed learner; got "
                f"{self.reopen_after!r} with knowledge {self.knowledge!r}"
            )

    def _sync_next(self) -> None:
        """``belief_next`` from the belief's tables, the untried cells and the overrides (every row)."""
        self._dirty = []
        nxt = np.array(self._tables.next_state, dtype=np.int64)
        if self._unknown:  # a move through a re-opened cell has no believed outcome: whatever happens is news
            nxt[untried_moves(self.belief, self._tables, self._unknown)] = UNKNOWN_OUTCOME
        for s, a in self._overrides:  # a move seen to collide collides, whatever else is untried
            nxt[s, a] = s
        self.belief_next = np.ascontiguousarray(nxt)

    @property
    def detect(self) -> bool:
        """Whether the engines pause after a step whose outcome differs from ``belief_next``."""
        return False

    @property
    def reopening(self) -> bool:
        return self.reopen_after is not None

    @property
    def round_due(self) -> bool:
        """Whether a re-opening round is due now (after its ``next_reopen``-th episode)."""
        return self.reopening and self.episodes >= self.next_reopen

    @property
    def may_stop(self) -> bool:
        """Whether a stopping rule may stop this learner: not while a re-opening round is due after a
        map change (the learner does not know of the change; the experiment that made it does)."""
        return not (self.reopening and self.awaiting_round)

    # ------------------------------------------------------------------ ChangeHandler
    def on_change(self, q: np.ndarray, old: int, new: int) -> None:
        """The env moved from version ``old`` to ``new``: the base learns nothing of it (a stop waits for
        the next re-opening round of a learner that holds them)."""
        self.awaiting_round = True

    def on_detect(self, q: np.ndarray, s: int, a: int, s2: int) -> None:
        """A surprising transition: the base does not watch for them (:attr:`detect` is False)."""

    def reopen(self, q: np.ndarray) -> None:
        """A re-opening round: only a noticing learner holds them (:meth:`NoticingAdapter.reopen`)."""
        raise TypeError(f"a {type(self).__name__} holds no re-opening rounds")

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

    def take_untried(self) -> list[tuple[int, int]]:
        """The moves made untried since the last call (a planning model forgets them), once."""
        out, self._untried = self._untried, []
        return out


@dataclass
class TellingAdapter(MapAdapter):
    """A learner told of every change (``"told"``, ``"told-table"`` without ``paco_kwargs``): at each
    switch it is given the new version (:meth:`told`)."""

    knowledge: str = "told"
    kind: ClassVar[str] = "told"

    def on_change(self, q: np.ndarray, old: int, new: int) -> None:
        self.told(q, self.versions[new], version=new)
        super().on_change(q, old, new)


@dataclass
class NoticingAdapter(MapAdapter):
    """A learner not told (``"noticed"``): it compares every transition with its belief (:attr:`detect`),
    infers what changed from each surprise (:meth:`noticed`) and, with ``reopen_after``, holds
    re-opening rounds (:meth:`reopen`) so that it can find openings too."""

    knowledge: str = "noticed"
    kind: ClassVar[str] = "noticed"

    def _check_reopen(self) -> None:
        if self.reopen_after is not None:
            if int(self.reopen_after) != self.reopen_after or self.reopen_after < 1:
                raise ValueError(
                    f"reopen_after must be a positive number of episodes, for a noticed learner; got "
                    f"{self.reopen_after!r} with knowledge {self.knowledge!r}"
                )
            self.next_reopen = self.next_reopen or int(self.reopen_after)

    @property
    def detect(self) -> bool:
        return True

    def on_detect(self, q: np.ndarray, s: int, a: int, s2: int) -> None:
        self.noticed(q, s, a, s2)

    def _belief_bound(self) -> np.ndarray:
        """``(S, A)`` closed-form bound of the believed map (built once per belief)."""
        if self._bound_of is None or self._bound_of[0] is not self.belief:
            self._bound_of = (self.belief, closed_bound(self.belief, self._tables, self.bound))
        return self._bound_of[1]

    def _sync_dirty(self) -> None:
        """:meth:`_sync_next` on the rows marked dirty since the last sync (the others cannot have
        changed: every change of the tables, the untried cells or the overrides marks its rows), on a
        copy (an engine may still hold the old array). A noticed change re-computes only the rows within one
        move of the cells it changed; the tests check that every row re-computed gives the same."""
        marked = [np.asarray(d, dtype=np.int64).reshape(-1) for d in self._dirty]
        self._dirty = []
        states = np.unique(np.concatenate(marked)) if marked else np.zeros(0, dtype=np.int64)
        nxt = np.array(self.belief_next)
        if len(states):
            sub = np.array(self._tables.next_state[states], dtype=np.int64)
            if self._unknown:
                sub[untried_rows(self.belief, self._tables, self._unknown, states)] = UNKNOWN_OUTCOME
            where = {int(x): i for i, x in enumerate(states.tolist())}
            for s, a in self._overrides:
                if s in where:
                    sub[where[s], a] = s
            nxt[states] = sub
        self.belief_next = np.ascontiguousarray(nxt)

    def _mark(self, cells: Any) -> None:
        """The rows of ``belief_next`` near ``cells`` may change (:func:`near_states`)."""
        self._dirty.append(near_states(self.belief.grid.shape, cells))

    def _cells_of(self, s: int, a: int) -> list[Cell]:
        """The cells the move ``(s, a)`` needs free: its target and, for a diagonal, both corners."""
        dr, dc = (int(x) for x in self._tables.moves[a])
        r, c = self.belief.to_cell(s)
        return [(r + dr, c + dc), (r + dr, c), (r, c + dc)] if dr and dc else [(r + dr, c + dc)]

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
                q[s, a] = collision_values(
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
        Incremental: the tables, the belief's bound and the rules on the rows near the changed cells only."""
        gm, tables, vb = self.belief, self._tables, self.bound
        new = GridMap(grid, gm.start, gm.goal, name=gm.name, check_reachable=False)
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

    def _stale(self, old_tables: Any, new_tables: Any, keep: tuple[int, int] | None, states: np.ndarray) -> None:
        """The moves whose believed outcome a change of belief altered (but ``keep``, the move just made):
        a planning model forgets what it saw them do (a collision into a cell now believed free would
        keep the cell's value down). ``states``: sorted rows outside which the tables agree."""
        old_next, new_next = np.asarray(old_tables.next_state), np.asarray(new_tables.next_state)
        found = np.argwhere(old_next[states] != new_next[states])
        changed = np.column_stack([states[found[:, 0]], found[:, 1]]).tolist()
        self._untried.extend((int(s), int(a)) for s, a in changed if (s, a) != keep)


_CLASSES: dict[str, type[MapAdapter]] = {"told": TellingAdapter, "noticed": NoticingAdapter, "ignore": MapAdapter}


def map_adapter(belief: GridMap, bound: ValueBound, knowledge: str, *args: Any, **kwargs: Any) -> MapAdapter:
    """The adapter of a ``knowledge`` setting (``"told"``: a :class:`TellingAdapter`, ``"noticed"``: a
    :class:`NoticingAdapter`, ``"ignore"``: the base) with :class:`MapAdapter`'s other arguments."""
    if knowledge not in _CLASSES:
        raise ValueError(f"unknown knowledge setting {knowledge!r}; valid: {', '.join(KNOWLEDGE)}")
    return _CLASSES[knowledge](belief, bound, knowledge, *args, **kwargs)
