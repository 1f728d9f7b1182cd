"""A noticed learner's re-opening rule (``IQL(map_changes="noticed", reopen_after=R)``): it finds an
opening nobody told it of within a bounded number of episodes, on both engines alike, and its table
stays optimistic; off by default and on maps that do not change."""

from __future__ import annotations

import gymnasium as gym
import pytest
from test_adapter import exact_q

from sb3_iql import IQL
from sb3_iql.changing.changes import MapChange, MapSchedule
from sb3_iql.common.callbacks import StopTrainingOnConvergence, greedy_rollout
from sb3_iql.grid.maps import load_builtin_map
from sb3_iql.grid.moves import transition_tables

AT = 600  # IQL settles on S10 at about episode 550
SHORTCUT = ((3, 7),)  # named_schedule("S10", "open-shortcut"): the optimum falls from 13.90 to 13.31


def _schedule() -> MapSchedule:
    return MapSchedule(load_builtin_map("S10"), [MapChange(free=SHORTCUT, at_episode=AT)])


def _learner(engine: str, planning: int | str, reopen: int | None = 50) -> IQL:
    sched = _schedule()
    env = gym.make("Grid-v0", grid_map=sched.base, schedule=sched)
    model = IQL(env, seed=0, map_changes="noticed", reopen_after=reopen, planning_steps=planning)
    return model.learn(500_000, callback=StopTrainingOnConvergence(), engine=engine)


@pytest.mark.parametrize("planning", [0, "all"])
def test_a_noticed_learner_finds_an_opening_it_was_not_told_of(planning) -> None:
    fast, ref = _learner("compiled", planning), _learner("python", planning)
    assert fast.q_table.tobytes() == ref.q_table.tobytes() and fast.num_timesteps == ref.num_timesteps
    a, b = fast._map_adapter, ref._map_adapter  # the schedule of rounds too (the stopping episode uncounted)
    assert (a.episodes, a.next_reopen, a.fruitless) == (b.episodes, b.next_reopen, b.fruitless)
    assert (fast.settled, fast.convergence) == (ref.settled, ref.convergence)
    grid = fast.env.envs[0].unwrapped
    optimum = grid.schedule.optimal_lengths[1]
    info = greedy_rollout(fast, grid.version_env(1))
    assert info["success"] and info["path_length"] == pytest.approx(optimum, abs=1e-9)
    rounds = [e for e in fast._map_adapter.events if e["kind"] == "reopened"]
    assert [e["episode"] for e in rounds] == [50, 150, 350, 750]  # 50·(1 + 2 + 4 + 8): every round found nothing
    # bounded: the first round after the change comes within reopen_after·2^k episodes, then it settles
    assert AT < grid.episodes_done <= 750 + 50
    # and the table is still optimistic on the new map (value iteration, for measurement only)
    true = exact_q(grid.grid_map, 1.0, fast._map_adapter.bound.raise_by)
    blocked = transition_tables(grid.grid_map).blocked
    mask = ~blocked & (true > -1e5)
    assert (fast.q_table[mask] >= true[mask] - 1e-9).all()


def test_without_reopening_the_opening_stays_unnoticed() -> None:
    model = _learner("compiled", 0, reopen=None)
    grid = model.env.envs[0].unwrapped
    info = greedy_rollout(model, grid.version_env(1))
    assert info["path_length"] == pytest.approx(grid.schedule.optimal_lengths[0], abs=1e-9)  # the old path


def test_reopening_is_off_where_the_map_does_not_change() -> None:
    plain = IQL("GridS10-v0", seed=0, map_changes="noticed").learn(20_000)
    reopening = IQL("GridS10-v0", seed=0, map_changes="noticed", reopen_after=5).learn(20_000)
    assert plain.q_table.tobytes() == reopening.q_table.tobytes()


def test_a_saved_learner_keeps_its_reopening_schedule(tmp_path) -> None:
    model = _learner("compiled", 0)
    model.save(tmp_path / "m.zip")
    env = gym.make("Grid-v0", grid_map=_schedule().versions[1])  # the map it ended on, without a schedule
    with pytest.warns(UserWarning, match=r"in \d cells?; it is told the env's map \(nothing can be noticed"):
        loaded = IQL.load(tmp_path / "m.zip", env=env)  # re-opened cells it never tried are believed free
    assert loaded.reopen_after == 50
    ad = model._map_adapter
    assert tuple(loaded.map_belief["reopen"]) == (ad.episodes, ad.next_reopen, ad.fruitless, ad._found, False)
    assert loaded.map_belief["unknown"] == []  # told the map: nothing untried is left


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"map_changes": "noticed", "reopen_after": 0}, "reopen_after must be a positive number of episodes"),
        ({"map_changes": "noticed", "reopen_after": -3}, "reopen_after must be a positive number of episodes"),
        ({"map_changes": "noticed", "reopen_after": 1.5}, "reopen_after must be a positive number of episodes"),
        ({"map_changes": "noticed", "reopen_after": True}, "reopen_after must be a positive number of episodes"),
        ({"map_changes": "noticed", "reopen_after": "10"}, "reopen_after must be a positive number of episodes"),
        ({"map_changes": "told", "reopen_after": 10}, "needs map_changes='noticed', got 'told'"),
        ({"reopen_after": 10}, "needs map_changes='noticed', got 'auto'"),
    ],
)
def test_bad_reopen_arguments_are_one_line(kwargs, match) -> None:
    with pytest.raises(ValueError, match=match):
        IQL("GridS10-v0", **kwargs)
