"""The exact incremental planner (sb3_iql.engine.exact): after every real step the table is exactly what
the learner's model implies (checked against value iteration over the same model), on static and changing
maps, in both engines; its work grows with the states whose value changes; where it does not apply, the
learner sweeps and says why."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.monitor import Monitor
from step_log import StepLog

from sb3_iql import IQL, GridEnv, GridMap
from sb3_iql.changing.schedules import named_schedule
from sb3_iql.engine import sweeping as sw
from sb3_iql.engine.exact import repair_step, resync
from sb3_iql.engine.planning import resolve_planner
from sb3_iql.iql.variants import variant_kwargs


def model_values(q: np.ndarray, m: sw.SweepArrays, mu: float) -> np.ndarray:
    """The table the model implies, by value iteration (for measurement only): known moves at
    ``r' + V(s')`` (``r'`` with the shaping each was recorded with), untried moves at their entries."""
    nxt = m.next
    r = m.reward + m.offset + mu * m.scale
    unknown, terminal, known = nxt == sw.UNKNOWN, nxt == sw.TERMINAL, nxt >= 0
    idx = np.where(known, nxt, 0)
    v = np.maximum(np.where(unknown, q, -np.inf).max(axis=1), np.where(terminal, r, -np.inf).max(axis=1))
    for _ in range(10 * q.size):
        new = np.maximum(v, np.where(known, r + v[idx], -np.inf).max(axis=1))
        if np.array_equal(new, v):
            break
        v = new
    return np.where(unknown, q, np.where(terminal, r, r + v[idx]))


class CheckExact(BaseCallback):
    """At every step of SB3's loop (the previous step's repair done), the table against value iteration."""

    def __init__(self) -> None:
        super().__init__()
        self.checked = 0

    def _on_step(self) -> bool:
        model = self.model
        mu = model._shaping.mu(0) if model._shaping is not None else 0.0
        implied = model_values(model.q_table, model.planner, mu)
        assert np.array_equal(implied, model.q_table), np.abs(implied - model.q_table).max()
        value = model.planner.value
        assert np.array_equal(value, model.q_table.max(axis=1))
        self.checked += 1
        return True


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("variant", ["a", "bound", "d"])
def test_values_are_exact_after_every_real_step_on_random_maps(seed: int, variant: str) -> None:
    env = GridEnv(GridMap.random(11, 0.3, seed=40 + seed))
    model = IQL(env, seed=seed, **{**variant_kwargs(variant), "planning_steps": "all"})
    assert model.planner_kind == "exact"
    check = CheckExact()
    model.learn(1_500, callback=check)
    assert check.checked == 1_500 and model.planning_expansions > 0


@pytest.mark.parametrize(
    ("schedule", "knowledge", "reopen"),
    [("block-path", "told", None), ("open-shortcut", "told", None), ("doors", "noticed", None),
     ("open-shortcut", "noticed", 20)],
)  # fmt: skip
def test_values_are_exact_after_every_real_step_on_a_changing_map(schedule: str, knowledge: str, reopen: int | None):
    env = Monitor(GridEnv("S10", schedule=named_schedule("S10", schedule, every=15)))
    model = IQL(env, seed=1, planning_steps="all", map_changes=knowledge, reopen_after=reopen)
    check = CheckExact()
    model.learn(3_000, callback=check)
    assert model._episode_num > 30 and model.planner_kind == "exact"  # the changes happened
    assert model._map_adapter is not None and model._map_adapter.events


def test_the_model_holds_only_the_learners_own_and_told_transitions() -> None:
    base = GridEnv("S10", schedule=named_schedule("S10", "block-path", every=20))
    logged = StepLog(base)
    model = IQL(Monitor(logged), seed=0, planning_steps="all", map_changes="told")
    model.learn(3_000, engine="python")
    assert model.planner is not None and model.planner_kind == "exact"
    m = model.planner
    made = {(s, a) for s, a, _, _ in logged.log}
    old, new = (base.version_env(v).tables for v in (0, 1))
    told = {(int(s), int(a)) for s, a in np.argwhere(old.next_state != new.next_state)}
    known = {(int(s), int(a)) for s, a in np.argwhere(m.next != sw.UNKNOWN)}
    assert known <= made | told and made <= known  # everything it did, nothing beyond that and the told moves
    last = {(s, a): (sw.TERMINAL if term else s2) for s, a, s2, term in logged.log}
    for (s, a), s2 in last.items():
        if (s, a) not in told:
            assert m.next[s, a] == s2  # its own moves as it last saw them


@pytest.mark.parametrize(
    ("schedule", "knowledge", "reopen"),
    [("block-path", "told", None), ("doors", "told", None), ("open-shortcut", "noticed", 30)],
)
def test_both_engines_are_one_algorithm_with_the_exact_planner(schedule: str, knowledge: str, reopen: int | None):
    runs = []
    for engine in ("python", "compiled"):
        env = Monitor(GridEnv("S20", schedule=named_schedule("S20", schedule, every=40)))
        model = IQL(env, seed=3, planning_steps="all", map_changes=knowledge, reopen_after=reopen)
        model.learn(8_000, engine=engine)
        runs.append(model)
    a, b = runs
    assert a.planner_kind == "exact" and a._episode_num > 40
    assert a.q_table.tobytes() == b.q_table.tobytes()
    assert (a.planning_backups, a.planning_expansions) == (b.planning_backups, b.planning_expansions)
    for x, y in zip(a.planner, b.planner, strict=True):  # type: ignore[arg-type]
        assert np.array_equal(x, y, equal_nan=True)


def _corridor(k: int, detour: float) -> tuple[np.ndarray, sw.SweepArrays]:
    """A corridor of ``k`` states (0 .. k-1, one action east, one west) the learner has walked: its only
    optimistic untried move is east out of the last state (value 0), its only other way out a detour of
    cost ``detour`` west of state 0; every other untried move is hopeless."""
    q = np.full((k, 4), -1e9)
    m = sw.new_model(k, 4)
    east, west = 0, 1
    for s in range(k - 1):
        sw.record(m, s, east, s + 1, -1.0)
        sw.record(m, s + 1, west, s, -1.0)
    q[k - 1, east] = 0.0
    q[0, west] = -detour
    return q, m


@pytest.mark.parametrize("k", [50, 200])
def test_a_discovered_wall_costs_expansions_linear_in_the_states_it_raises(k: int) -> None:
    detour = 400.0
    q, m = _corridor(k, detour)
    resync(q, m, 1.0, False, 0.0)
    before = m.counts.copy()
    repair_step(q, m, k - 1, 0, k - 1, -1.0, 1.0, sw.NO_SHAPING_TABLES, 0.0)  # east out of the end: a wall
    expanded, backups = int(m.counts[2] - before[2]), int(m.counts[1] - before[1])
    assert expanded == k  # each corridor state re-settled once
    assert backups <= 4 * k
    assert np.allclose(q.max(axis=1), -detour - np.arange(k))  # every state now goes round by the detour
    # prioritized sweeping on the same evidence: values creep down two move lengths per 2-cycle backup
    q2, m2 = _corridor(k, detour)
    sw.queue_all(q2, m2, 1.0, False, 0.0, 1e-9)
    sw.sweep(q2, m2, sw.UNTIL_EMPTY, 1.0, False, 0.0, 1e-9)
    sw.plan_step(q2, m2, k - 1, 0, k - 1, -1.0, sw.UNTIL_EMPTY, 1.0, sw.NO_SHAPING_TABLES, 0.0, 1e-9)
    assert np.allclose(q2, q)
    assert m2.counts[1] > k * detour / 8  # O(k × detour): what the exact repair avoids


def test_saved_and_loaded_learners_continue_identically(tmp_path) -> None:
    model = IQL("GridS20-v0", seed=4, planning_steps="all")
    model.learn(3_000)
    model.save(tmp_path / "m")
    loaded = IQL.load(tmp_path / "m", env=gym.make("GridS20-v0"))
    for x, y in zip(model.planner, loaded.planner, strict=True):  # type: ignore[arg-type]
        assert np.array_equal(x, y, equal_nan=True)
    model.learn(2_000, reset_num_timesteps=False, engine="python")
    loaded.learn(2_000, reset_num_timesteps=False, engine="python")
    assert model.q_table.tobytes() == loaded.q_table.tobytes()
    assert model.planning_expansions == loaded.planning_expansions


def test_a_model_saved_by_the_sweep_is_made_exact_when_it_plans_again(tmp_path) -> None:
    model = IQL("GridS20-v0", seed=4, planning_steps="all", planning_method="sweeping")
    model.learn(3_000)
    model.save(tmp_path / "m")
    loaded = IQL.load(tmp_path / "m", env=gym.make("GridS20-v0"), planning_method="exact")
    loaded.learn(500, reset_num_timesteps=False, engine="python", callback=CheckExact())
    # a planner record of an older version (no value arrays, two counters) gets them on load
    old = sw.SweepArrays(*model.planner[:9], model.planner.offset, model.planner.scale)  # type: ignore[misc, index]
    old = old._replace(counts=old.counts[:2].copy())
    new = sw.upgrade_model(old)
    assert len(new.counts) == 4 and np.isnan(new.value).all() and new.work.shape == (400,)


@pytest.mark.parametrize(
    ("kwargs", "env", "kind"),
    [
        ({}, "GridS10-v0", "exact"),
        ({"gamma": 0.95}, "GridS10-v0", "sweeping"),
        ({"uch_mode": "paper"}, "GridS10-v0", "sweeping"),
        ({"planning_steps": 5}, "GridS10-v0", "sweeping"),
        ({"planning_method": "sweeping"}, "GridS10-v0", "sweeping"),
        ({"warm_start": None, "reward_shaping": None}, "FrozenLake-v1", "sweeping"),
        ({"planning_steps": 0}, "GridS10-v0", None),
    ],
)
def test_the_exact_planner_runs_only_where_the_problem_is_a_shortest_path(kwargs, env, kind) -> None:
    model = IQL(env, **{"planning_steps": "all", **kwargs})
    assert model.planner_kind == kind


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"gamma": 0.95}, "gamma = 0.95 < 1"),
        ({"uch_mode": "paper"}, "weight changes over episodes"),
        ({"planning_steps": 5}, "a budget of backups per step"),
    ],
)
def test_insisting_on_the_exact_planner_where_it_does_not_apply_is_one_line(kwargs, message) -> None:
    with pytest.raises(ValueError, match=f"planning_method='exact' does not apply: .*{message}"):
        IQL("GridS10-v0", **{"planning_steps": "all", "planning_method": "exact", **kwargs})
    with pytest.raises(ValueError, match="not a deterministic grid"):
        resolve_planner("exact", "all", 1.0, False, True)
    with pytest.raises(ValueError, match="unknown planning_method 'fast'"):
        IQL("GridS10-v0", planning_method="fast")


def test_a_shaped_cycle_that_gains_reward_stops_with_an_error_not_forever() -> None:
    q = np.full((2, 2), -1e9)
    m = sw.new_model(2, 2)
    sw.record(m, 0, 0, 1, 1.0)  # two moves that each gain reward: not a shortest-path problem
    sw.record(m, 1, 0, 0, 1.0)
    q[0, 1] = 0.0
    with pytest.raises(ValueError, match="values keep rising"):
        resync(q, m, 1.0, False, 0.0)
    assert math.isfinite(q[0, 1])


def test_the_model_counts_the_backups_the_run_reports() -> None:
    model = IQL("GridS20-v0", seed=0, planning_steps="all")
    model.learn(3_000, engine="python")
    from sb3_iql.iql.many_seeds import run_batch

    learner = run_batch("GridS20-v0", [0], 3_000, stop_on_convergence=False, planning_steps="all").learners[0]
    assert learner.q_table.tobytes() == model.q_table.tobytes()
    assert learner.backups == model.planning_backups > 3_000
