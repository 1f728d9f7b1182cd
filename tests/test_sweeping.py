"""Planning on the learner's own model (prioritized sweeping): the model, identity of the two paths,
optimism, persistence, cost accounting, and today's algorithm unchanged at ``planning_steps=0``."""

from __future__ import annotations

import hashlib
import math
import re

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.logger import configure
from step_log import StepLog
from test_adapter import _bound, _check_optimistic

from sb3_iql import IQL, GridEnv, GridMap
from sb3_iql.engine import sweeping as sw
from sb3_iql.engine.planning import after_change
from sb3_iql.grid.mapgen import maze
from sb3_iql.iql.many_seeds import run_batch
from sb3_iql.iql.variants import variant_kwargs

#: sha256[:16] of the Q-table after ``IQL(env, seed=0, **variant_kwargs(v)).learn(30_000)``, recorded on
#: the commit before planning existed (79465f1): ``planning_steps=0`` must stay that algorithm exactly
PINNED = {
    "GridS10-v0/a": "cda441767c5e2c22",
    "GridS10-v0/b": "335a172c3b5f343e",
    "GridS10-v0/c": "f9643d8b344bf167",
    "GridS10-v0/d": "cb96b945e237be08",
    "GridS20-v0/a": "14b0406bd49991cc",
    "GridS20-v0/b": "57b12f32dfbedeaf",
    "GridS20-v0/c": "efe1e74d876ff7b0",
    "GridS20-v0/d": "db425f3beca56a5e",
    "GridS30-v0/a": "0a8af5333b215010",
    "GridS30-v0/b": "4a857d3d8dabddba",
    "GridS30-v0/c": "5a9e633d54790624",
    "GridS30-v0/d": "e6e68f74d435f028",
}


def digest(q: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(q).tobytes()).hexdigest()[:16]


@pytest.mark.parametrize("key", sorted(PINNED))
def test_no_planning_is_todays_algorithm(key: str) -> None:
    env_id, variant = key.split("/")
    model = IQL(env_id, seed=0, **variant_kwargs(variant))
    model.learn(30_000)
    assert model.planner is None and model.planning_backups == 0
    assert digest(model.q_table) == PINNED[key]


def test_paper_preset_stays_model_free() -> None:
    model = IQL("GridS10-v0", preset="paper", planning_steps=None)
    assert model.get_settings()["planning_steps"] == 0 and model.planner is None
    model.learn(2_000, engine="python")
    assert model.planning_backups == 0


@pytest.mark.parametrize("variant", ["a", "b", "c", "d"])
@pytest.mark.parametrize("steps", [3, "all"])
def test_step_loop_and_compiled_engine_are_one_algorithm(variant: str, steps: int | str) -> None:
    runs = []
    for engine in ("python", "compiled"):
        model = IQL("GridS20-v0", seed=5, **{**variant_kwargs(variant), "planning_steps": steps})
        model.learn(15_000, engine=engine)
        runs.append(model)
    a, b = runs
    assert a.planning_backups == b.planning_backups > 0
    assert a.q_table.tobytes() == b.q_table.tobytes()
    assert a.planner is not None and b.planner is not None
    for x, y in zip(a.planner, b.planner, strict=True):
        assert np.array_equal(x, y, equal_nan=True)
    assert a._episode_num == b._episode_num


def test_the_model_holds_exactly_the_transitions_made() -> None:
    logged = StepLog(GridEnv(GridMap.random(12, 0.25, seed=3)))
    model = IQL(logged, seed=0, planning_steps="all")
    model.learn(4_000)  # a wrapper that is not Monitor: SB3's step loop
    assert model.planner is not None
    made = {(s, a): (sw.TERMINAL if term else s2) for s, a, s2, term in logged.log}
    states, actions = np.nonzero(model.planner.next != sw.UNKNOWN)
    known = {(int(s), int(a)): int(model.planner.next[s, a]) for s, a in zip(states, actions, strict=True)}
    assert known == made  # nothing it did not do, everything it did
    # the predecessor lists are exactly the inverse of the model
    n_actions = model.planner.next.shape[1]
    for s in range(model.planner.next.shape[0]):
        preds, p = set(), int(model.planner.pred_head[s])
        while p >= 0:
            preds.add((p // n_actions, p % n_actions))
            p = int(model.planner.pred_next[p])
        assert preds == {k for k, v in known.items() if v == s}


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("variant", ["a", "b", "d"])
def test_planning_never_makes_an_entry_pessimistic(seed: int, variant: str) -> None:
    gm = GridMap.random(14, 0.3, seed=100 + seed)
    for steps in (5_000, 40_000):  # mid-run and (near) the end
        model = IQL(GridEnv(gm), seed=seed, **{**variant_kwargs(variant), "planning_steps": "all"})
        model.learn(steps)
        _check_optimistic(model.q_table, gm, _bound(gm, model.gamma, shaped=variant in "cd"))


def test_planning_reaches_the_optimum_in_far_fewer_env_steps_on_a_maze() -> None:
    gm = maze(21, seed=4)
    plain = run_batch(gm, 3, 3_000_000, track_greedy=True, n_jobs=1, planning_steps=0).learners
    planned = run_batch(gm, 3, 3_000_000, track_greedy=True, n_jobs=1, planning_steps="all").learners
    assert all(lr.optimal for lr in plain + planned)
    assert all(lr.to_optimum is not None for lr in plain + planned)
    ratio = np.median([p.to_optimum[1] for p in planned]) / np.median([p.to_optimum[1] for p in plain])  # type: ignore[index]
    assert ratio < 0.1, ratio
    assert all(p.backups > p.timesteps for p in planned)  # the cost is reported beside the steps
    assert all(p.backups == 0 for p in plain)


def test_the_model_survives_save_and_load(tmp_path) -> None:
    model = IQL("GridS10-v0", seed=2, planning_steps=10)
    model.learn(3_000)
    model.save(tmp_path / "m")
    loaded = IQL.load(tmp_path / "m", env=gym.make("GridS10-v0"))
    assert loaded.planning_steps == 10 and loaded.planner is not None
    for x, y in zip(model.planner, loaded.planner, strict=True):  # type: ignore[arg-type]
        assert np.array_equal(x, y, equal_nan=True)
    assert loaded.planning_backups == model.planning_backups > 0


def test_backups_are_logged_beside_env_steps_on_both_paths(tmp_path) -> None:
    values = []
    for engine in ("python", "compiled"):
        model = IQL("GridS10-v0", seed=1, planning_steps=4)
        model.set_logger(configure(str(tmp_path / engine), ["csv"]))
        model.learn(5_000, log_interval=5, engine=engine)
        text = (tmp_path / engine / "progress.csv").read_text().splitlines()
        header = text[0].split(",")
        col = header.index("train/planning_backups")
        values.append([row.split(",")[col] for row in text[1:]])
    assert values[0] == values[1] and values[0]


BAD_STEPS = re.escape("planning_steps must be 'all', 'auto' or an integer >= 0")


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"planning_steps": -1}, BAD_STEPS),
        ({"planning_steps": 1.5}, BAD_STEPS),
        ({"planning_steps": "some"}, BAD_STEPS),
        ({"planning_steps": True}, BAD_STEPS),
        ({"planning_steps": 10**30}, "planning_steps must be below 2,305,843,009,213,693,951"),
        ({"planning_threshold": -1.0}, "planning_threshold must be a finite number >= 0"),
        ({"planning_threshold": math.nan}, "planning_threshold must be a finite number >= 0"),
    ],
)
def test_bad_planning_arguments(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        IQL("GridS10-v0", **kwargs)


@pytest.mark.parametrize(
    ("schedule", "knowledge"), [("block-path", "told"), ("open-shortcut", "noticed"), ("doors", "told")]
)
def test_planning_over_map_changes_is_one_algorithm(schedule: str, knowledge: str) -> None:
    from stable_baselines3.common.monitor import Monitor

    from sb3_iql.changing.schedules import named_schedule

    runs = []
    for engine in ("python", "compiled"):
        env = Monitor(GridEnv("S20", schedule=named_schedule("S20", schedule, every=40)))
        model = IQL(env, seed=3, planning_steps="all", map_changes=knowledge)
        model.learn(8_000, engine=engine)
        runs.append(model)
    a, b = runs
    assert a._episode_num > 40  # the change happened
    assert a.q_table.tobytes() == b.q_table.tobytes() and a.planning_backups == b.planning_backups


def test_a_told_change_enters_the_model_and_is_swept() -> None:
    from sb3_iql.changing.schedules import named_schedule
    from sb3_iql.engine import GridTables

    schedule = named_schedule("S20", "block-path", every=10**6)
    grid = GridEnv("S20", schedule=schedule)
    old, new = (GridTables.from_env(grid.version_env(v)) for v in (0, 1))
    model = IQL("GridS20-v0", seed=0, planning_steps="all", planning_method="sweeping", reward_shaping=None)
    model.learn()
    q, m = model.q_table, model.planner
    assert m is not None
    before = q.copy()
    known = int((m.next != sw.UNKNOWN).sum())
    after_change(q, m, 1.0, None, 0.0, 1e-9, (old.next_state, new.next_state, new.reward, new.blocked, new.goal))
    assert int((m.next != sw.UNKNOWN).sum()) > known and m.counts[0] > 0  # the wall's moves are known now, queued
    changed = np.argwhere(old.next_state != new.next_state)
    assert all(m.next[s, a] in (new.next_state[s, a], sw.TERMINAL) for s, a in changed if not new.blocked[s].all())
    sw.sweep(q, m, sw.UNTIL_EMPTY, 1.0, False, 0.0, 1e-9)
    start = GridEnv("S20").start_state
    new_optimum = grid.version_tables(1).optimal_length
    # the old path is walled: the start's value falls by backups alone, and stays optimistic
    assert before[start].max() > q[start].max() >= -new_optimum - 1e-9
