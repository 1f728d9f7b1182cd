"""Map knowledge across queries (sb3_iql.iql.knowledge): a learner moved to a new goal of the same map keeps
only its own transitions, re-labelled; its values start from the bound; another map carries nothing."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.monitor import Monitor
from step_log import StepLog

from sb3_iql import IQL, GridEnv, GridMap, shortest_path
from sb3_iql.engine import sweeping as sw
from sb3_iql.grid.queries import seeded_queries
from sb3_iql.iql.knowledge import map_digest
from sb3_iql.iql.many_seeds import greedy_info


def _env(gm: GridMap, log: list | None = None) -> gym.Env:
    inner = GridEnv(gm)
    return Monitor(StepLog(inner, log) if log is not None else inner)


def test_carried_knowledge_holds_only_the_learners_own_transitions() -> None:
    gm = GridMap.random(14, 0.25, seed=5)
    queries = seeded_queries(gm, 3, seed=1)
    log: list[tuple[int, int, int, bool]] = []
    model = None
    for q in queries:
        env = _env(q.grid_map(gm.grid), log)
        if model is None:
            model = IQL(env, seed=0, planning_steps="all")
        else:
            model.set_env(env)
        model.learn(engine="python")  # a wrapper that is not Monitor's: SB3's step loop, so every step is logged
    assert model is not None and model.planner is not None
    m, goal = model.planner, queries[-1].grid_map(gm.grid).goal_state
    known = {(int(s), int(a)) for s, a in np.argwhere(m.next != sw.UNKNOWN)}
    assert known == {(s, a) for s, a, _, _ in log}  # every move it made, over all three queries, and nothing else
    last = {(s, a): s2 for s, a, s2, _ in log}
    for (s, a), s2 in last.items():  # as it last saw each, labelled for the current goal
        assert m.next[s, a] == (sw.TERMINAL if s2 == goal else s2)


@pytest.mark.parametrize("seed", range(4))
def test_carried_and_fresh_learners_reach_the_same_optimal_lengths(seed: int) -> None:
    gm = GridMap.random(16, 0.3, seed=100 + seed)
    carried, steps = None, {"carried": 0, "fresh": 0}
    for k, q in enumerate(seeded_queries(gm, 8, seed=seed)):
        qm = q.grid_map(gm.grid)
        if carried is None:
            carried = IQL(_env(qm), seed=seed, planning_steps="all")
        else:
            carried.set_env(_env(qm))
        carried.learn()
        fresh = IQL(_env(qm), seed=seed, planning_steps="all").learn()
        optimum = shortest_path(qm)[0]
        for name, model in (("carried", carried), ("fresh", fresh)):
            assert model.settled is not None
            info = greedy_info(model.q_table, GridEnv(qm))
            assert info["success"] and abs(info["path_length"] - optimum) < 1e-9
            steps[name] += model.num_timesteps if k else 0  # the first query: the same learner
    assert steps["carried"] < steps["fresh"], (
        steps
    )  # what it knows of the map saves env steps (docs/suites.md: how many)


def _learned(gm: GridMap, **kwargs) -> IQL:
    model = IQL(_env(gm), seed=0, planning_steps="all", **kwargs)
    model.learn()
    return model


def test_a_new_goal_starts_from_the_bound_with_the_moves_it_knows() -> None:
    gm = GridMap.random(16, 0.25, seed=2)
    q1, q2 = seeded_queries(gm, 2, seed=3)
    model = _learned(q1.grid_map(gm.grid))
    known = int((model.planner.next != sw.UNKNOWN).sum())  # type: ignore[union-attr]
    model.set_env(_env(q2.grid_map(gm.grid)))
    assert model._warm_started and model.map_query["goal"] == list(q2.goal)
    assert int((model.planner.next != sw.UNKNOWN).sum()) == known  # type: ignore[union-attr]
    assert np.isnan(model.planner.value).all()  # type: ignore[union-attr]  # values settled at the next learn
    model.learn()
    assert model.settled is not None and greedy_info(model.q_table, GridEnv(q2.grid_map(gm.grid)))["success"]
    # off: the model starts afresh too
    off = _learned(q1.grid_map(gm.grid), keep_map_knowledge=False)
    off.set_env(_env(q2.grid_map(gm.grid)))
    assert not off._warm_started and int((off.planner.next != sw.UNKNOWN).sum()) == 0  # type: ignore[union-attr]


def test_a_new_start_keeps_everything() -> None:
    gm = GridMap.random(16, 0.25, seed=2)
    model = _learned(gm)
    table, planner = model.q_table.copy(), [np.array(x) for x in model.planner]  # type: ignore[union-attr]
    other = next(c for c in zip(*np.nonzero(gm.grid == 0), strict=True) if tuple(c) not in (gm.start, gm.goal))
    model.set_env(_env(gm.with_endpoints(start=other)))
    assert np.array_equal(model.q_table, table)
    assert all(np.array_equal(x, y, equal_nan=True) for x, y in zip(planner, model.planner, strict=True))  # type: ignore[arg-type]


def test_another_map_carries_nothing_and_says_so_in_one_line() -> None:
    a, b = GridMap.random(16, 0.25, seed=2), GridMap.random(16, 0.25, seed=3)
    assert map_digest(a.grid, 8) != map_digest(b.grid, 8)
    model = _learned(a)
    with pytest.warns(UserWarning, match="another map .* carries nothing") as caught:
        model.set_env(_env(b))
    assert len(caught) == 1
    assert int((model.planner.next != sw.UNKNOWN).sum()) == 0  # type: ignore[union-attr]
    assert not model._warm_started and (model.q_table == model.q_init).all()


def test_the_knowledge_is_saved_and_a_load_onto_a_new_goal_carries_it(tmp_path) -> None:
    gm = GridMap.random(16, 0.25, seed=2)
    q1, q2 = seeded_queries(gm, 2, seed=3)
    model = _learned(q1.grid_map(gm.grid))
    model.save(tmp_path / "m")
    loaded = IQL.load(tmp_path / "m", env=_env(q2.grid_map(gm.grid)))
    model.set_env(_env(q2.grid_map(gm.grid)))
    assert loaded.map_query == model.map_query
    assert np.array_equal(loaded.q_table, model.q_table)
    assert all(np.array_equal(x, y, equal_nan=True) for x, y in zip(loaded.planner, model.planner, strict=True))  # type: ignore[arg-type]
    model.learn()
    loaded.learn()
    assert model.q_table.tobytes() == loaded.q_table.tobytes()
