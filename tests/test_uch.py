"""UCH shaping: the schedule, hand-computed rewards, policy invariance of the potential mode, errors."""

from __future__ import annotations

import itertools
import math

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.monitor import Monitor

import sb3_iql  # noqa: F401
from sb3_iql import GridEnv
from sb3_iql.iql.uch import UCHRewardWrapper, UCHShaping, metric, mu_schedule

SQ2 = math.sqrt(2)


def test_mu_schedule_formula_and_limits() -> None:
    assert mu_schedule(0, 0.016) == pytest.approx(0.016 / (2 * math.pi))
    assert mu_schedule(3, 0.016) == pytest.approx(0.016 / (math.pi + math.pi * math.exp(-3)))
    values = [mu_schedule(t, 1.0) for t in range(20)]
    assert all(b > a for a, b in itertools.pairwise(values))
    assert mu_schedule(60, 1.0) == pytest.approx(1 / math.pi)


@pytest.mark.parametrize(
    ("name", "expected"),
    [("euclidean", (1.0, SQ2, 5.0)), ("chebyshev", (1.0, 1.0, 4.0)), ("manhattan", (1.0, 2.0, 7.0))],
)
def test_metrics(name: str, expected: tuple[float, float, float]) -> None:
    got = metric(name, np.array([1, 1, 3]), np.array([0, -1, 4]))
    assert got == pytest.approx(expected)


def _wrapped(distance: str, mode: str, mu0: float = 0.016, gamma: float = 0.9):
    return UCHRewardWrapper(Monitor(GridEnv("S10")), distance=distance, mu0=mu0, mode=mode, gamma=gamma)


@pytest.mark.parametrize(
    ("distance", "diag"),
    [("euclidean", SQ2), ("chebyshev", 1.0), ("manhattan", 2.0)],
)
def test_paper_mode_by_hand(distance: str, diag: float) -> None:
    env = _wrapped(distance, "paper")
    env.reset()
    mu0 = 0.016 / (2 * math.pi)  # episode 0
    _, r, *_, info = env.step(0)  # north from the bottom-left start: a free straight move
    assert r == pytest.approx(-mu0 * 1.0)
    assert info["unshaped_reward"] == -1.0
    _, r, *_, info = env.step(1)  # north-east: diagonal
    assert r == pytest.approx(-mu0 * diag)
    assert info["unshaped_reward"] == pytest.approx(-SQ2)
    # a blocked move (west, off the map) costs the attempted metric length
    _, r, *_, info = env.step(6)
    assert r == pytest.approx(-mu0 * 1.0)
    env.reset()
    _, r, *_ = env.step(0)
    assert r == pytest.approx(-(0.016 / (math.pi + math.pi * math.exp(-1))))  # episode 1


@pytest.mark.parametrize("distance", ["euclidean", "chebyshev", "manhattan"])
def test_potential_mode_by_hand(distance: str) -> None:
    gamma, mu0 = 0.9, 2.0
    env = _wrapped(distance, "potential", mu0=mu0, gamma=gamma)
    grid = env.unwrapped
    gr, gc = grid.grid_map.goal
    phi = lambda cell: -float(metric(distance, cell[0] - gr, cell[1] - gc))  # noqa: E731
    env.reset()
    mu = mu0 / math.pi  # potential mode: the constant limit of the paper's schedule (at t = 0 too)
    _, r, *_ = env.step(1)  # (9,0) -> (8,1)
    assert r == pytest.approx(-SQ2 + mu * (gamma * phi((8, 1)) - phi((9, 0))))


def test_monitor_sees_unshaped_return() -> None:
    env = _wrapped("chebyshev", "paper")
    env.reset()
    total = 0.0
    for a in [0, 0, 1, 1, 2]:
        _, _, _, _, info = env.step(a)
        total += info["unshaped_reward"]
    assert env.env.get_episode_rewards() == []  # episode not over yet
    assert sum(env.env.rewards) == pytest.approx(total)


def value_iteration(grid: GridEnv, gamma: float, shaping: UCHShaping | None, mu: float) -> np.ndarray:
    t = grid.tables
    n_s, n_a = t.next_state.shape
    goal = grid.goal_state
    reward = -t.cost.copy()
    done = t.next_state == goal
    if shaping is not None:
        for s in range(n_s):
            for a in range(n_a):
                reward[s, a] = shaping.shape(reward[s, a], s, a, mu)
    q = np.zeros((n_s, n_a))
    for _ in range(2000):
        v = q.max(axis=1)
        new = reward + gamma * np.where(done, 0.0, v[t.next_state])
        new[goal] = 0.0
        if np.max(np.abs(new - q)) < 1e-12:
            break
        q = new
    return q


def greedy_path(grid: GridEnv, q: np.ndarray) -> list[int]:
    s, path = grid.start_state, [grid.start_state]
    for _ in range(200):
        s = int(grid.tables.next_state[s, int(q[s].argmax())])
        path.append(s)
        if s == grid.goal_state:
            break
    return path


@pytest.mark.parametrize("distance", ["euclidean", "chebyshev", "manhattan"])
def test_potential_mode_keeps_the_optimal_policy(distance: str) -> None:
    grid = GridEnv("S10")
    gamma = 0.99
    plain = value_iteration(grid, gamma, None, 0.0)
    shaping = UCHShaping(grid.grid_map, grid.tables, distance, mu0=math.pi, mode="potential", gamma=gamma)
    shaped = value_iteration(grid, gamma, shaping, 1.0)
    assert greedy_path(grid, plain) == greedy_path(grid, shaped)
    assert greedy_path(grid, plain)[-1] == grid.goal_state
    # Q_shaped = Q − μ Φ(s) for every free state (Ng et al.)
    phi = np.array(shaping.potential)
    free = grid.grid_map.grid.reshape(-1) == 0
    free[grid.goal_state] = False
    assert np.allclose((shaped - plain)[free], -phi[free, None], atol=1e-6)


def test_paper_mode_chebyshev_prices_moves_not_length() -> None:
    """Why the potential mode exists: Chebyshev step costs price a diagonal like a straight move."""
    grid = GridEnv("S10")
    shaping = UCHShaping(grid.grid_map, grid.tables, "chebyshev", mu0=math.pi, mode="paper", gamma=1.0)
    q = value_iteration(grid, 1.0, shaping, 1.0)
    # the paper-mode value of the start is minus the number of moves of a fewest-moves path (BFS)
    t = grid.tables
    depth = {grid.start_state: 0}
    queue = [grid.start_state]
    for u in queue:
        for v, blocked in zip(t.next_state[u].tolist(), t.blocked[u].tolist(), strict=True):
            if not blocked and v not in depth:
                depth[v] = depth[u] + 1
                queue.append(v)
    assert -q[grid.start_state].max() == pytest.approx(depth[grid.goal_state])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"distance": "cosine"}, r"unknown distance 'cosine'; valid: euclidean, chebyshev, manhattan"),
        ({"mu0": 0.0}, r"mu0 must be a positive number"),
        ({"mu0": -1.0}, r"mu0"),
        ({"mode": "exact"}, r"unknown UCH mode 'exact'; valid: paper, potential"),
        ({"gamma": 2.0}, r"gamma"),
        ({"schedule": 3}, r"schedule must be a callable"),
    ],
)
def test_errors(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        UCHRewardWrapper(gym.make("GridS10-v0"), **kwargs)


def test_non_grid_env_is_refused() -> None:
    with pytest.raises(ValueError, match="grid env"):
        UCHRewardWrapper(gym.make("CliffWalking-v1"))


def test_custom_schedule() -> None:
    env = UCHRewardWrapper(GridEnv("S10"), mode="paper", distance="chebyshev", mu0=1.0, schedule=lambda t: 0.5)
    env.reset()
    _, r, *_ = env.step(0)
    assert r == pytest.approx(-0.5)


def test_potential_mode_keeps_a_constant_mu_and_training_keeps_the_table_optimistic() -> None:
    """IQL's defaults (PACO's optimistic table + potential UCH, γ = 1) on a random 30×30 map: after
    200,000 steps every entry is still at or above its exact shaped value Q*(s, a) + μ d(s) — the
    premise of the settled rule's certificate. With the paper's growing μ(t) in potential mode 17
    entries of this very run ended below it (by up to 0.069)."""
    from sb3_iql import IQL, GridMap
    from sb3_iql.grid.astar import cost_to_go

    grid = GridEnv(GridMap.random(30, 0.25, seed=1))
    model = IQL(grid, seed=0).learn(200_000)
    shaping = model._shaping
    t = grid.tables
    v = -cost_to_go(grid.grid_map)  # exact values, for the check only
    q_star = -t.cost + np.where(t.next_state == grid.goal_state, 0.0, v[t.next_state])
    rows = np.isfinite(v) & (np.arange(grid.grid_map.n_states) != grid.goal_state)
    shaped_star = q_star + shaping.value_raise()[:, None]
    assert np.all(model.q_table[rows] >= shaped_star[rows] - 1e-9)
    assert {shaping.mu(t) for t in (0, 1, 5, 1000)} == {1.0}
