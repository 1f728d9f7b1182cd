"""A noticed change is adapted to on the rows near the cells it changed (``NoticingAdapter._believe``),
and the sweep's ``queue_all`` scans unpacked arrays: both give exactly what the full re-computation
gives (the same tables, bounds, ``belief_next``, Q-table and episodes, on both engines)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from test_adapter import _bound, _random_change, exact_q

from sb3_iql import IQL, GridMap
from sb3_iql.changing.adapter import NoticingAdapter
from sb3_iql.changing.changes import MapSchedule
from sb3_iql.changing.schedules import named_schedule
from sb3_iql.changing.stale import changed_cells, closed_bound, near_states, patch_tables, reinitialise
from sb3_iql.engine.sweeping import _queue_all, new_model, queue_move
from sb3_iql.grid.moves import transition_tables


def _near_changes(old: GridMap, new: GridMap) -> np.ndarray:
    blocked, opened = changed_cells(old, new)
    return near_states(old.shape, blocked + opened)


@pytest.mark.parametrize("seed", range(8))
def test_patched_tables_and_row_bounds_equal_the_full_ones(seed) -> None:
    old, new = _random_change(seed, n_open=seed % 3, n_block=1 + seed % 2)
    rows = _near_changes(old, new)
    t_old, t_new = transition_tables(old), transition_tables(new)
    patched = patch_tables(t_old, new.grid, rows, 8)
    for a, b in zip(patched, t_new, strict=True):
        assert a.tobytes() == b.tobytes()
    outside = np.setdiff1d(np.arange(old.n_states), rows)
    assert (t_old.next_state[outside] == t_new.next_state[outside]).all()
    for gamma, shaped in ((1.0, False), (0.9, True)):
        vb = _bound(old, gamma, shaped)
        assert closed_bound(new, t_new, vb, rows).tobytes() == closed_bound(new, t_new, vb)[rows].tobytes()


@pytest.mark.parametrize("gamma", [1.0, 0.9])
@pytest.mark.parametrize("shaped", [False, True])
@pytest.mark.parametrize("seed", range(8))
def test_the_rules_on_the_changed_rows_equal_the_rules_on_every_row(seed, gamma, shaped) -> None:
    old, new = _random_change(seed, n_open=seed % 3, n_block=(seed + 1) % 3)
    vb = _bound(old, gamma, shaped)
    rng = np.random.default_rng(seed)
    q = exact_q(old, gamma, vb.raise_by) + rng.uniform(0.0, 2.0, (old.n_states, 8))  # a learned, optimistic table
    full, part = q.copy(), q.copy()
    a = reinitialise(full, old, new, vb)
    b = reinitialise(part, old, new, vb, states=_near_changes(old, new))
    assert a == b
    assert full.tobytes() == part.tobytes()


def test_queue_all_queues_as_queue_move_does() -> None:
    rng = np.random.default_rng(0)
    n_states, n_actions = 300, 8
    q = rng.normal(size=(n_states, n_actions))
    ref, fast = new_model(n_states, n_actions), new_model(n_states, n_actions)
    for m in (ref, fast):
        m.next[:] = rng.integers(-2, n_states, (n_states, n_actions)) if m is ref else ref.next
        m.reward[:] = rng.normal(size=m.reward.shape) if m is ref else ref.reward
        m.offset[:] = rng.normal(size=m.offset.shape) if m is ref else ref.offset
        m.scale[:] = rng.normal(size=m.scale.shape) if m is ref else ref.scale
    for s in range(n_states):
        for a in range(n_actions):
            queue_move(q, ref, s, a, 0.9, True, 0.3, 0.5)
    heap = (fast.heap_id, fast.heap_pri, fast.heap_pos, fast.counts)
    _queue_all(q, fast.next, fast.reward, fast.offset, fast.scale, heap, 0.9, True, 0.3, 0.5)
    assert ref.counts[0] > 0
    for name in ("heap_id", "heap_pri", "heap_pos", "counts"):
        assert getattr(ref, name).tobytes() == getattr(fast, name).tobytes()


def _schedule(seed: int) -> MapSchedule:
    return named_schedule(GridMap.random(16, 0.25, seed=seed), "doors", every=30)


def _checked_noticed(monkeypatch) -> list[int]:
    """After every detection, the incremental state equals the state built from the belief alone."""
    calls = []
    original = NoticingAdapter.noticed

    def noticed(self, q, s, a, s2):
        out = original(self, q, s, a, s2)
        t = transition_tables(self.belief, self.bound.connectivity)
        assert all(x.tobytes() == y.tobytes() for x, y in zip(self._tables, t, strict=True))
        if self._bound_of is not None and self._bound_of[0] is self.belief:
            assert self._bound_of[1].tobytes() == closed_bound(self.belief, t, self.bound).tobytes()
        incremental = self.belief_next.copy()
        self._sync_next()
        assert incremental.tobytes() == self.belief_next.tobytes()
        calls.append(s)
        return out

    monkeypatch.setattr(NoticingAdapter, "noticed", noticed)
    return calls


def _full_sync_dirty(self: NoticingAdapter) -> None:
    """The oracle of ``NoticingAdapter._sync_dirty``: every row of ``belief_next`` re-computed."""
    self._sync_next()


def _full_believe(self: NoticingAdapter, q: np.ndarray, grid: np.ndarray, keep=None) -> dict:
    """The oracle of ``NoticingAdapter._believe``: the tables, the table rules and the moves made untried over
    every row of the map (the belief's bound re-built from scratch when it is next read)."""
    gm, tables, vb = self.belief, self._tables, self.bound
    new = GridMap(grid, gm.start, gm.goal, name=gm.name, check_reachable=False)
    t_new = transition_tables(new, vb.connectivity)
    stats = reinitialise(q, gm, new, vb, tables, t_new)
    self._stale(tables, t_new, keep, np.arange(gm.n_states))
    self.belief, self._tables = new, t_new
    return stats


def _run(sched: MapSchedule, engine: str, planning: int | str) -> IQL:
    env = gym.make("Grid-v0", grid_map=sched.base, schedule=sched)
    model = IQL(env, seed=1, map_changes="noticed", reopen_after=20, planning_steps=planning)
    return model.learn(30_000, engine=engine)


@pytest.mark.parametrize("planning", [0, "all"])
@pytest.mark.parametrize("seed", [0, 1])
def test_incremental_noticing_gives_the_full_results_on_both_engines(monkeypatch, seed, planning) -> None:
    sched = _schedule(seed)
    calls = _checked_noticed(monkeypatch)
    runs = {}
    for incremental in (True, False):
        if not incremental:  # the full re-computation in place of the incremental one
            monkeypatch.setattr(NoticingAdapter, "_sync_dirty", _full_sync_dirty)
            monkeypatch.setattr(NoticingAdapter, "_believe", _full_believe)
        for engine in ("compiled", "python"):
            runs[incremental, engine] = _run(sched, engine, planning)
    assert len(calls) > 20  # detections were checked (re-opened walls that turn out walls, the doors)
    ref = runs[False, "python"]
    events = [{k: v for k, v in e.items() if "seconds" not in k} for e in ref._map_adapter.events]
    assert any(e.get("opened_cells") for e in events) and any(e.get("blocked_cells") for e in events)
    for model in runs.values():
        assert model.q_table.tobytes() == ref.q_table.tobytes()
        assert model._tracker.lengths.tolist() == ref._tracker.lengths.tolist()
        assert model._tracker.greedy == ref._tracker.greedy
        assert [{k: v for k, v in e.items() if "seconds" not in k} for e in model._map_adapter.events] == events
        assert model._map_adapter.belief_next.tobytes() == ref._map_adapter.belief_next.tobytes()
