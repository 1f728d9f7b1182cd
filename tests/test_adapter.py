"""What a map change makes stale: the table rules keep every entry optimistic (checked against the
exact values, computed here for measurement only), PACO's re-plan, and a learner's inferences."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sb3_iql import GridMap
from sb3_iql.changing.adapter import MapAdapter, map_adapter
from sb3_iql.changing.stale import ValueBound, raise_path, reinitialise, replan_pheromone
from sb3_iql.common.recovery import segments
from sb3_iql.grid.moves import transition_tables
from sb3_iql.iql.uch import UCHShaping
from sb3_iql.paco.search import run_paco


def exact_q(gm: GridMap, gamma: float, raise_by: np.ndarray) -> np.ndarray:
    """Q* of every entry (value iteration on the move tables), raised by the shaping's ``raise_by``."""
    t = transition_tables(gm)
    v = np.zeros(gm.n_states)
    into_goal = (t.next_state == gm.goal_state) & ~t.blocked
    for _ in range(4 * gm.n_states):
        q = -t.cost + np.where(into_goal, 0.0, gamma * v[t.next_state])
        new = q.max(axis=1)
        new[gm.goal_state] = 0.0
        new[gm.grid.ravel() != 0] = -1e6  # obstacles: never a value anything bootstraps from
        if np.allclose(new, v, atol=1e-13, rtol=0):
            break
        v = new
    return -t.cost + np.where(into_goal, 0.0, gamma * v[t.next_state]) + raise_by[:, None]


def _bound(gm: GridMap, gamma: float, shaped: bool) -> ValueBound:
    if not shaped:
        return ValueBound(gamma, raise_by=np.zeros(gm.n_states))
    uch = UCHShaping(gm, transition_tables(gm), "euclidean", math.pi, "potential", gamma)
    return ValueBound(gamma, raise_by=uch.value_raise())


def _check_optimistic(q: np.ndarray, gm: GridMap, vb: ValueBound) -> None:
    t = transition_tables(gm)
    true = exact_q(gm, vb.gamma, vb.raise_by)
    reachable = true.max(axis=1) > -1e5
    mask = ~t.blocked & reachable[:, None] & (true > -1e5)
    assert (q[mask] >= true[mask] - 1e-9).all(), float((true - q)[mask].max())


def _with(gm: GridMap, block=(), free=()) -> GridMap:
    grid = gm.grid.copy()
    for c in block:
        grid[c] = 1
    for c in free:
        grid[c] = 0
    return GridMap(grid, gm.start, gm.goal, check_reachable=False)


def _random_change(seed: int, n_open: int, n_block: int) -> tuple[GridMap, GridMap]:
    rng = np.random.default_rng(seed)
    old = GridMap.random(12, 0.3, seed=seed)
    walls = [tuple(map(int, c)) for c in np.argwhere(old.grid)]
    free = [tuple(map(int, c)) for c in np.argwhere(old.grid == 0) if tuple(c) not in (old.start, old.goal)]
    opened = [walls[i] for i in rng.choice(len(walls), n_open, replace=False)] if n_open else []
    blocked = [free[i] for i in rng.choice(len(free), n_block, replace=False)] if n_block else []
    return old, _with(old, block=blocked, free=opened)


@pytest.mark.parametrize("gamma", [1.0, 0.9])
@pytest.mark.parametrize("shaped", [False, True])
@pytest.mark.parametrize("use_table", [True, False])
@pytest.mark.parametrize("seed", range(12))
def test_the_rules_keep_an_exact_table_optimistic_for_the_new_map(seed, gamma, shaped, use_table) -> None:
    old, new = _random_change(seed, n_open=1 + seed % 3, n_block=seed % 2)
    reach = exact_q(new, 1.0, np.zeros(new.n_states)).max(axis=1)
    if reach[new.start_state] < -1e5:
        pytest.skip("this change cuts the goal off")
    vb = _bound(old, gamma, shaped)
    q = exact_q(old, gamma, vb.raise_by)
    before = q.copy()
    stats = reinitialise(q, old, new, vb, use_table=use_table)
    _check_optimistic(q, new, vb)
    assert stats["opened_cells"] == 1 + seed % 3 and stats["raised"] + stats["fresh"] > 0
    t_old, t_new = transition_tables(old), transition_tables(new)
    assert (q >= before - 1e-12)[~t_old.blocked & ~t_new.blocked].all()  # an opening only raises


@pytest.mark.parametrize("seed", range(6))
def test_blocking_keeps_the_learned_values_and_fixes_the_new_collisions(seed) -> None:
    old, new = _random_change(seed, n_open=0, n_block=3)
    if exact_q(new, 1.0, np.zeros(new.n_states)).max(axis=1)[new.start_state] < -1e5:
        pytest.skip("this change cuts the goal off")
    vb = _bound(old, 1.0, True)
    q = exact_q(old, 1.0, vb.raise_by)
    before = q.copy()
    stats = reinitialise(q, old, new, vb)
    t_old, t_new = transition_tables(old), transition_tables(new)
    both = ~t_old.blocked & ~t_new.blocked
    assert np.array_equal(q[both], before[both])  # no bound is invalidated by a new obstacle
    collide = ~t_old.blocked & t_new.blocked & (new.grid.ravel() == 0)[:, None]
    assert stats["collisions"] == int(collide.sum()) > 0
    best = np.where(t_new.blocked, -np.inf, q).max(axis=1)
    s, a = np.nonzero(collide & np.isfinite(best)[:, None])
    assert len(s) and np.all(q[s, a] <= best[s] - t_new.cost[s, a] + 1e-12)  # below the state's best legal move
    _check_optimistic(q, new, vb)


def test_raise_path_and_the_replan_pheromone() -> None:
    q = np.zeros((4, 3))
    q[0, 2] = 1.0
    raise_path(q, [0, 1, 2], [1, 0], 0.5)
    assert q[0, 1] == 1.5 and q[1, 0] == 0.5 and q[0].argmax() == 1
    old, new = _random_change(0, n_open=2, n_block=2)
    t_old, t_new = transition_tables(old), transition_tables(new)
    tau = replan_pheromone(np.full(t_old.cost.shape, 3.0) * ~t_old.blocked, t_old, t_new, tau0=1.0)
    assert (tau[t_new.blocked] == 0).all()
    assert (tau[t_old.blocked & ~t_new.blocked] == 1.0).all()
    assert (tau[~t_old.blocked & ~t_new.blocked] == 3.0).all()


def test_paco_starts_from_a_given_pheromone() -> None:
    gm = GridMap.random(16, 0.2, seed=4)
    first = run_paco(gm, seed=1, n_iterations=5)
    again = run_paco(gm, seed=1, n_iterations=5, initial_pheromone=first.pheromone)
    same = run_paco(gm, seed=1, n_iterations=5, initial_pheromone=first.pheromone)
    assert np.array_equal(again.pheromone, same.pheromone) and again.best_path
    assert not np.array_equal(again.pheromone, run_paco(gm, seed=1, n_iterations=5).pheromone)
    blocked = transition_tables(gm).blocked
    assert (again.pheromone[blocked] == 0).all()
    with pytest.raises(ValueError, match="initial_pheromone must have shape"):
        run_paco(gm, seed=1, initial_pheromone=np.ones((3, 8)))
    with pytest.raises(ValueError, match="initial_pheromone must be finite"):
        run_paco(gm, seed=1, initial_pheromone=-first.pheromone)
    with pytest.raises(ValueError, match="needs engine='compiled'"):
        run_paco(
            gm,
            seed=1,
            engine="numpy",
            heuristic="inverse",
            polish="none",
            relink=False,
            initial_pheromone=first.pheromone,
        )


def test_a_learner_not_told_infers_what_its_transitions_reveal() -> None:
    gm = GridMap.from_text("S....\n.....\n.....\n.....\n....G\n")
    vb = _bound(gm, 1.0, False)
    adapter = map_adapter(gm, vb, "noticed")
    q = exact_q(gm, 1.0, vb.raise_by)
    s = gm.to_state((1, 1))
    east = 2
    adapter.on_detect(q, s, east, s)  # a straight move collides: the cell east is an obstacle now
    assert adapter.belief.grid[1, 2] == 1 and adapter.belief_next[s, east] == s
    southeast = 3
    adapter.on_detect(q, gm.to_state((2, 2)), southeast, gm.to_state((2, 2)))  # a diagonal: only the move
    assert adapter.belief.grid[3, 3] == 0 and adapter.belief_next[gm.to_state((2, 2)), southeast] == gm.to_state((2, 2))
    adapter.on_detect(q, s, east, gm.to_state((1, 2)))  # it moves again: the cell is free
    assert adapter.belief.grid[1, 2] == 0 and adapter.belief_next[s, east] == gm.to_state((1, 2))
    assert [e["inferred"] for e in adapter.events] == ["cells", "move", "cells"]
    with pytest.raises(ValueError, match="unknown knowledge"):
        map_adapter(gm, vb, "guess")
    assert type(map_adapter(gm, vb, "told")).__name__ == "TellingAdapter"
    assert MapAdapter(gm, vb).knowledge == "ignore" and not MapAdapter(gm, vb).detect  # the base is 'ignore'
    with pytest.raises(ValueError, match=r"map_adapter\(belief, bound, 'told'"):
        MapAdapter(gm, vb, "told")  # the base is not a told learner: one line says how to build one


def test_segments_of_a_run() -> None:
    assert segments(10, [], 0) == [(0, 0, 10)]
    assert segments(10, [(3, 100, 1), (7, 200, 3)], 0) == [(0, 0, 3), (1, 3, 7), (3, 7, 10)]
