"""GridVecEnv behaves exactly as a DummyVecEnv of GridEnv, and works with SB3."""

from __future__ import annotations

import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

from sb3_iql import IQL, GridEnv, GridMap
from sb3_iql.envs import GridVecEnv, unwrap_grid_env


def _compare(grid_map, n_envs: int, steps: int, seed: int, **env_kwargs) -> int:
    fast = GridVecEnv(grid_map, n_envs, **env_kwargs)
    ref = DummyVecEnv([lambda: GridEnv(grid_map, **env_kwargs)] * n_envs)
    assert np.array_equal(fast.reset(), ref.reset())
    rng = np.random.default_rng(seed)
    episodes = 0
    n_actions = fast.action_space.n
    for _ in range(steps):
        actions = rng.integers(n_actions, size=n_envs)
        o1, r1, d1, i1 = fast.step(actions)
        o2, r2, d2, i2 = ref.step(actions)
        assert o1.dtype == o2.dtype and np.array_equal(o1, o2)
        assert r1.dtype == r2.dtype and np.array_equal(r1, r2)
        assert np.array_equal(d1, d2)
        for a, b in zip(i1, i2, strict=True):
            assert a.keys() == b.keys()
            for key, value in b.items():
                if isinstance(value, float):
                    assert a[key] == pytest.approx(value, abs=1e-9), key
                else:
                    assert a[key] == value and type(a[key]) is type(value), key
        episodes += int(d2.sum())
    return episodes


@pytest.mark.parametrize("connectivity", [8, 4])
def test_equivalent_to_dummy_vec_env(connectivity: int) -> None:
    grid = GridMap.random(6, 0.25, seed=2)
    assert _compare(grid, 3, 3_000, seed=0, max_steps=25, connectivity=connectivity) > 50


def test_equivalent_with_goal_reward_on_s10() -> None:
    assert _compare("S10", 2, 2_000, seed=1, goal_reward=3.0, max_steps=60) > 10


def test_sb3_integration() -> None:
    venv = VecMonitor(GridVecEnv("GridS10-v0", n_envs=4))
    assert unwrap_grid_env(venv).grid_map.name == "S10"
    model = IQL(venv, seed=0).learn(20_000)
    assert model.n_envs == 4
    assert len(model.ep_info_buffer) > 0
    assert venv.get_attr("optimal_length") == [GridEnv("S10").optimal_length] * 4
    assert len(venv.get_images()) == 4


def test_errors() -> None:
    with pytest.raises(ValueError, match="n_envs"):
        GridVecEnv("S10", 0)
    venv = GridVecEnv("S10", 2)
    venv.reset()
    with pytest.raises(ValueError, match="Discrete"):
        venv.step(np.array([0, 9]))
    with pytest.raises(ValueError, match="expected 2 actions"):
        venv.step(np.array([0, 1, 2]))


@pytest.mark.parametrize(
    ("actions", "error"),
    [
        (np.array([0.5, 1.0]), TypeError), (np.array([7.9, 0]), TypeError), (np.array([np.nan, 0]), TypeError),
        (np.array([True, False]), TypeError), (["1", "2"], TypeError), ([None, 1], TypeError),
        (np.array([[0], [1]]), ValueError), (np.int64(1), ValueError), (np.array([-1, 0]), ValueError),
    ],
)  # fmt: skip
def test_step_async_refuses_non_integer_or_misshaped_actions(actions, error) -> None:
    venv = GridVecEnv("S10", 2)
    venv.reset()
    with pytest.raises(error, match="actions must"):
        venv.step_async(actions)
    venv.step_async([1, 2])  # a list of ints is fine
    venv.step_wait()
