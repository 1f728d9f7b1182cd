"""``q_init="optimistic"``: an upper bound on every action value, from the env's rewards and γ.

The Taxi test checks the point of it: with the defaults (ε = 0) and ``q_init = 0`` a few of
Taxi's 300 start states keep a suboptimal greedy route; with the optimistic value every one of
them gets the optimal return, computed here by value iteration on Taxi's own transition model.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from stable_baselines3.common.env_util import make_vec_env

import sb3_iql  # noqa: F401  (registers the grid envs)
from sb3_iql import IQL
from sb3_iql.iql.variants import optimistic_q_init, reward_bounds


def value_iteration(env: gym.Env, gamma: float, sweeps: int = 2000) -> np.ndarray:
    """Q* of a toy-text env from its model ``P[s][a] = [(prob, next_state, reward, terminated)]``."""
    model = env.unwrapped.P
    n_states, n_actions = env.observation_space.n, env.action_space.n
    q = np.zeros((n_states, n_actions))

    def backup(outcomes: list, v: np.ndarray) -> float:
        return sum(p * (r + (0.0 if done else gamma * v[s2])) for p, s2, r, done in outcomes)

    for _ in range(sweeps):
        v = q.max(axis=1)
        new = np.array([[backup(model[s][a], v) for a in range(n_actions)] for s in range(n_states)])
        if np.max(np.abs(new - q)) < 1e-12:
            return new
        q = new
    raise AssertionError("value iteration did not converge")


def greedy_returns(q_table: np.ndarray, env: gym.Env, starts: np.ndarray, max_steps: int = 200) -> np.ndarray:
    """Undiscounted return of the greedy policy (lowest index on ties) from each start state."""
    model = env.unwrapped.P
    returns = []
    for s in starts:
        total = 0.0
        for _ in range(max_steps):
            ((prob, s, r, done),) = model[s][int(np.argmax(q_table[s]))]
            assert prob == 1.0  # Taxi is deterministic
            total += r
            if done:
                break
        returns.append(total)
    return np.array(returns)


class RangeEnv(gym.Env):
    """A one-state env that declares its rewards only through ``reward_range``."""

    observation_space = spaces.Discrete(1)
    action_space = spaces.Discrete(2)
    reward_range = (0.0, 2.0)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[int, dict]:
        super().reset(seed=seed)
        return 0, {}

    def step(self, action: Any) -> tuple[int, float, bool, bool, dict]:
        return 0, float(2 * int(action)), False, False, {}


def test_bounds_of_the_toy_text_and_grid_envs() -> None:
    assert reward_bounds(gym.make("Taxi-v4")) == (20.0, -1.0)  # a delivery ends the episode
    assert reward_bounds(gym.make("FrozenLake-v1")) == (1.0, 0.0)
    assert reward_bounds(gym.make("CliffWalking-v1")) == (-1.0, -1.0)
    assert reward_bounds(gym.make("GridS10-v0")) == (-1.0, -1.0)  # the cheapest move costs 1
    assert reward_bounds(gym.make("GridS10-v0", goal_reward=10.0)) == (9.0, -1.0)
    assert reward_bounds(make_vec_env("Taxi-v4", n_envs=2)) == (20.0, -1.0)  # a VecEnv: its first env
    assert optimistic_q_init(gym.make("Taxi-v4"), 0.99) == 20.0
    assert optimistic_q_init(gym.make("GridS10-v0"), 0.99) == -1.0
    assert optimistic_q_init(RangeEnv(), 0.5) == pytest.approx(4.0)  # r_max / (1 − γ): no terminal info
    with pytest.raises(ValueError, match="unbounded"):
        optimistic_q_init(RangeEnv(), 1.0)


@pytest.mark.parametrize(("env_id", "gamma"), [("Taxi-v4", 0.99), ("FrozenLake-v1", 0.99), ("CliffWalking-v1", 1.0)])
def test_the_bound_is_an_upper_bound_on_q_star(env_id: str, gamma: float) -> None:
    env = gym.make(env_id)
    bound = optimistic_q_init(env, gamma)
    q_star = value_iteration(env, gamma)
    assert q_star.max() <= bound + 1e-9
    assert q_star.max() >= bound - 2.0  # and not a loose one: within a step of the best action value


def test_iql_resolves_optimistic_to_a_number() -> None:
    model = IQL("Taxi-v4", q_init="optimistic", gamma=0.99)
    assert model.q_init == 20.0 and np.all(model.q_table == 20.0)
    assert IQL("GridS10-v0", q_init="optimistic").q_init == -1.0
    with pytest.raises(ValueError, match="finite number or 'optimistic'"):
        IQL("Taxi-v4", q_init="pessimistic")
    with pytest.raises(ValueError, match="pass an env"):
        IQL(env=None, q_init="optimistic", _init_setup_model=False)


@pytest.mark.slow
def test_taxi_every_start_state_optimal(tmp_path) -> None:
    """The defaults (α 0.3, γ 0.99, ε = 0) with the optimistic q_init: all 300 start states optimal.

    (With q_init = 0, two of them keep a longer route: a mean of 7.917 instead of 7.930.)
    """
    env = gym.make("Taxi-v4")
    starts = np.flatnonzero(env.unwrapped.initial_state_distrib)
    assert len(starts) == 300
    optimum = value_iteration(env, gamma=1.0).max(axis=1)[starts]  # undiscounted: 21 − moves
    assert optimum.mean() == pytest.approx(7.93)

    model = IQL("Taxi-v4", q_init="optimistic", seed=0).learn(300_000)  # seeds 0-9 all optimal here
    returns = greedy_returns(model.q_table, env, starts)
    assert np.array_equal(returns, optimum), f"{int(np.sum(returns != optimum))} of 300 start states suboptimal"
    assert returns.mean() == pytest.approx(7.93)
    model.save(tmp_path / "taxi")
    assert IQL.load(tmp_path / "taxi").q_init == 20.0  # the resolved number is what is saved
