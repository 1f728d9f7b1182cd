"""PACO warm start and UCH shaping inside IQL: variants a–d, the paper preset, errors, persistence."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.logger import configure

from sb3_iql import IQL, GridEnv, PACOWarmStart
from sb3_iql.common.callbacks import greedy_rollout
from sb3_iql.iql.variants import PAPER_PRESET, variant_kwargs
from sb3_iql.iql.warm_start import pheromone_to_q


@pytest.mark.parametrize(("letter", "expected"), [("a", "a"), ("b", "b"), ("c", "c"), ("d", "d")])
def test_variant_letters(letter: str, expected: str) -> None:
    assert IQL("GridS10-v0", **variant_kwargs(letter)).variant == expected


def test_defaults_are_iql_on_grids_and_plain_q_learning_elsewhere() -> None:
    from sb3_iql.iql.uch import UCHShaping
    from sb3_iql.iql.warm_start import BoundWarmStart, PACOWarmStart

    default = IQL("GridS20-v0")  # plans exactly, from the bound, with UCH
    warm, shaping = default.variant_on(default.env)
    assert default.planner_kind == "exact" and isinstance(warm, BoundWarmStart) and isinstance(shaping, UCHShaping)
    model_free = IQL("GridS20-v0", planning_steps=0)  # the paper's IQL
    assert model_free.variant == "d" and isinstance(model_free.variant_on(model_free.env).warm_start, PACOWarmStart)
    elsewhere = IQL("CliffWalking-v1")
    assert elsewhere.variant == "a" and elsewhere.planner_kind is None


@pytest.mark.parametrize("kwargs", [{"warm_start": "paco"}, {"reward_shaping": "uch"}])
def test_paco_and_uch_need_a_grid(kwargs: dict) -> None:
    with pytest.raises(ValueError, match="need a grid env"):
        IQL("CliffWalking-v1", **kwargs)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"paco_kwargs": {"n_ants": 0}}, "n_ants"),
        ({"paco_kwargs": {"alpha": -1.0}}, "alpha"),
        ({"paco_kwargs": {"beta": -0.5}}, "beta"),
        ({"paco_kwargs": {"ants": 3}}, "ants"),
        ({"paco_kwargs": {"seed": 3}}, "model's seed"),
        (
            {"paco_kwargs": {"mapping": "linear"}},
            "unknown mapping 'linear'; valid: optimistic, colony, path, penalty, bonus",
        ),
        ({"mu0": 0.0}, "mu0 must be 'auto' or a positive number"),
        ({"mu0": -2.0}, "mu0"),
        ({"distance": "octile"}, "unknown distance 'octile'; valid: euclidean, chebyshev, manhattan"),
        ({"uch_mode": "exact"}, "unknown uch_mode 'exact'; valid: paper, potential"),
        ({"warm_start": "aco"}, "warm_start must be"),
        ({"reward_shaping": "pbrs"}, "reward_shaping must be"),
        ({"preset": "fast"}, "unknown preset 'fast'; valid: paper"),
    ],
)
def test_bad_parameters(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        IQL("GridS10-v0", **kwargs)


def test_paper_preset_and_explicit_override() -> None:
    model = IQL("GridS10-v0", preset="paper")
    for key, value in PAPER_PRESET.items():
        assert getattr(model, key) == value, key
    assert np.all(model.q_table == 9.3397)
    tuned = IQL("GridS10-v0", preset="paper", gamma=0.99, distance="manhattan")
    assert (tuned.gamma, tuned.distance, tuned.q_init) == (0.99, "manhattan", 9.3397)


def test_initial_greedy_path_is_pacos_best_path() -> None:
    for name in ("S10", "S20", "S30"):
        warm = PACOWarmStart()
        model = IQL(f"Grid{name}-v0", warm_start=warm, reward_shaping=None, seed=1)
        model.learn(0)
        assert model._warm_started
        env = GridEnv(name)
        info = greedy_rollout(model, env)
        assert info["success"]
        assert env.trajectory == warm.result.best_path
        assert info["path_length"] == pytest.approx(warm.result.best_length)


@pytest.mark.parametrize("mapping", ["penalty", "bonus"])
def test_pheromone_mapping_by_hand(mapping: str) -> None:
    tau = np.array([[4.0, 1.0], [2.0, 0.0]])
    table = pheromone_to_q(tau, [0, 1], [1], q_init=10.0, scale=2.0, mapping=mapping)
    if mapping == "penalty":
        expected = [[10.0 - 2.0 * 1e-6, 10.0], [10.0 - 2.0 * 0.5, 8.0]]
    else:
        expected = [[12.0, 10.0 + 0.5 + 2.0], [11.0, 10.0]]
    assert table == pytest.approx(np.array(expected))
    assert int(table[0].argmax()) == 1  # the path edge wins its state


def test_warm_start_is_applied_once_and_survives_save_load(tmp_path) -> None:
    model = IQL("GridS10-v0", seed=0, reward_shaping=None, planning_steps=0)
    model.learn(300)
    learned = model.q_table.copy()
    model.learn(0, reset_num_timesteps=False)
    assert np.array_equal(model.q_table, learned)  # not rewritten
    model.save(tmp_path / "m.zip")
    loaded = IQL.load(tmp_path / "m.zip", env=gym.make("GridS10-v0"))
    assert loaded._warm_started and loaded.variant == "b"
    assert (loaded.warm_start, loaded.reward_shaping, loaded.distance, loaded.uch_mode) == (
        "auto",
        None,
        "euclidean",
        "potential",
    )
    loaded.learn(0, reset_num_timesteps=False)
    assert np.array_equal(loaded.q_table, learned)


def test_paco_logs(tmp_path) -> None:
    model = IQL("GridS10-v0", seed=0, warm_start="paco")
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(2_000, log_interval=1)
    header = (tmp_path / "progress.csv").read_text().splitlines()[0].split(",")
    for key in ("paco/best_length", "paco/optimal_length", "paco/iterations", "paco/seconds"):
        assert key in header


@pytest.mark.parametrize("mode", ["potential", "paper"])
def test_shaping_leaves_reported_returns_unshaped(mode: str) -> None:
    model = IQL("GridS10-v0", seed=0, warm_start=None, reward_shaping="uch", uch_mode=mode)
    model.learn(20_000)
    env = GridEnv("S10")
    for ep in model.ep_info_buffer:
        assert ep["r"] <= -env.optimal_length + 1e-6  # unshaped returns are minus a path's cost
    assert model.convergence is not None
    assert model.convergence.e == pytest.approx(-env.optimal_length, abs=1e-5)


def test_iql_variant_d_converges_on_s20_with_the_shortest_path() -> None:
    """Default IQL (variant d) on S20: converged within 50,000 steps, greedy path optimal."""
    model = IQL("GridS20-v0", seed=0).learn(50_000)
    assert model.convergence is not None and model.convergence.d is not None
    info = greedy_rollout(model, GridEnv("S20"))
    assert info["success"] and info["path_length"] == pytest.approx(info["optimal_length"], abs=1e-9)


def test_uch_in_iql_equals_the_wrapper() -> None:
    """The shaping inside IQL and UCHRewardWrapper give the same reward for the same transition."""
    from stable_baselines3.common.monitor import Monitor

    from sb3_iql.iql.uch import UCHRewardWrapper

    model = IQL("GridS10-v0", warm_start=None, distance="chebyshev", uch_mode="paper", mu0=0.5)
    shaping = model._shaping
    assert shaping is not None
    env = UCHRewardWrapper(Monitor(GridEnv("S10")), distance="chebyshev", mode="paper", mu0=0.5, gamma=model.gamma)
    s, _ = env.reset()
    _, r, _, _, info = env.step(3)
    assert r == pytest.approx(shaping.shape(info["unshaped_reward"], s, 3, shaping.mu(0)))


def test_the_warm_start_is_not_a_lock() -> None:
    """PACO cut down to one random ant walk gives a path far above the optimum; the default
    ("optimistic") mapping still ends on the optimum, the first version's "penalty" mapping does not."""
    from sb3_iql import GridMap
    from sb3_iql.common.callbacks import StopTrainingOnConvergence

    grid = GridMap.random(16, 0.2, seed=7)
    ends = {}
    for mapping in ("optimistic", "penalty"):
        warm = PACOWarmStart(mapping=mapping, n_ants=1, n_iterations=1, polish="none", beta=0.0)
        model = IQL(GridEnv(grid), warm_start=warm, seed=0)
        model.learn(2_000_000, callback=StopTrainingOnConvergence())
        env = GridEnv(grid)
        assert warm.result.best_length >= 1.05 * env.optimal_length
        info = greedy_rollout(model, env)
        ends[mapping] = info["path_length"] / env.optimal_length if info["success"] else float("inf")
    assert ends["optimistic"] == pytest.approx(1.0, abs=1e-12)
    assert ends["penalty"] > 1.05


def test_optimistic_mapping_keeps_every_entry_above_its_true_value() -> None:
    """Every entry of the written table is at least Q* (computed exactly here, for the check only),
    and PACO's path is the greedy path of the table."""
    from sb3_iql.grid.astar import cost_to_go

    for gamma in (1.0, 0.99):
        warm = PACOWarmStart()
        model = IQL("GridS20-v0", warm_start=warm, reward_shaping=None, gamma=gamma, seed=2)
        model.learn(0)
        grid = model.env.envs[0].unwrapped
        t = grid.tables
        if gamma == 1.0:
            v = -cost_to_go(grid.grid_map)
        else:  # discounted values by value iteration on the move tables
            v = np.zeros(grid.grid_map.n_states)
            for _ in range(3000):
                q = -t.cost + gamma * np.where(t.next_state == grid.goal_state, 0.0, v[t.next_state])
                v = q.max(axis=1)
                v[grid.goal_state] = 0.0
        q_star = -t.cost + gamma * np.where(t.next_state == grid.goal_state, 0.0, v[t.next_state])
        free = grid.grid_map.grid.reshape(-1) == 0
        assert np.all(model.q_table[free] >= q_star[free] - 1e-9)
        env = GridEnv("S20")
        greedy_rollout(model, env)
        assert env.trajectory == warm.result.best_path


@pytest.mark.parametrize(
    ("gamma", "goal_reward", "shaping"),
    [(0.95, 10.0, None), (0.99, 100.0, None), (0.97, 5.0, "uch"), (1.0, 0.0, "uch")],
)
def test_the_closed_form_bound_is_above_every_true_value(gamma: float, goal_reward: float, shaping) -> None:
    """sb3_iql.grid.bounds (and the optimistic mapping's table) against exact values by value iteration on
    the move tables: with a goal bonus, with discounting, and under UCH's potential shaping."""
    from sb3_iql.grid.bounds import q_upper_bound

    env = GridEnv("S20", goal_reward=goal_reward)
    t, goal = env.tables, env.goal_state
    into_goal = (t.next_state == goal) & ~t.blocked
    reward = -t.cost + np.where(into_goal, goal_reward, 0.0)
    v = np.zeros(env.grid_map.n_states)
    for _ in range(5000):
        q_star = reward + gamma * np.where(into_goal, 0.0, v[t.next_state])
        v = q_star.max(axis=1)
    free = env.grid_map.grid.reshape(-1) == 0
    free[goal] = False  # terminal: never acted from
    bound = q_upper_bound(env.grid_map, t, gamma, goal_reward)
    assert np.all(bound[free] >= q_star[free] - 1e-9)
    model = IQL(env, warm_start=PACOWarmStart(), reward_shaping=shaping, gamma=gamma, seed=0)
    model.learn(0)
    raise_by = model._shaping.value_raise() if shaping else np.zeros(env.grid_map.n_states)
    assert np.all(model.q_table[free] >= (q_star + raise_by[:, None])[free] - 1e-9)


def test_every_variant_has_one_label_and_compare_reads_the_same_names() -> None:
    from sb3_iql.experiments.names import DISTANCE_VARIANTS, EXPLORATIONS, VARIANT_NAMES
    from sb3_iql.iql.variants import ABLATION, LABELS, PLANNING, VARIANTS
    from sb3_iql.iql.variants import EXPLORATIONS as EXPLORATION_KWARGS

    assert set(LABELS) == {*VARIANTS, *ABLATION, *PLANNING}
    assert VARIANT_NAMES is LABELS and DISTANCE_VARIANTS == ("c", "d")
    assert EXPLORATIONS == tuple(EXPLORATION_KWARGS) == ("native", "zero", "decay")
