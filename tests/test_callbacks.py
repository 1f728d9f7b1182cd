"""GridMetricsCallback and StopTrainingOnConvergence work for IQL, DQN and PPO alike."""

from __future__ import annotations

import pytest
import torch as th
from stable_baselines3 import DQN, PPO
from stable_baselines3.common.logger import configure

from sb3_iql import IQL, GridEnv
from sb3_iql.common.callbacks import GridMetricsCallback, StopTrainingOnConvergence, greedy_rollout


def _logged(model, callback, steps: int, tmp_path, **learn_kwargs) -> dict:
    logger = configure(str(tmp_path), ["csv"])
    model.set_logger(logger)
    model.learn(steps, callback=callback, **learn_kwargs)
    import csv

    with open(tmp_path / "progress.csv") as fh:
        rows = list(csv.DictReader(fh))
    return {k: [r[k] for r in rows if r.get(k)] for k in rows[-1]}


@pytest.mark.parametrize("algo", ["iql", "dqn", "ppo"])
def test_grid_metrics_for_any_algorithm(algo: str, tmp_path) -> None:
    th.set_num_threads(1)
    if algo == "iql":
        model = IQL("GridS10-v0", seed=0)
        steps = 3_000
    elif algo == "dqn":
        model = DQN("MlpPolicy", "GridS10-v0", seed=0, learning_starts=100)
        steps = 1_500
    else:
        model = PPO("MlpPolicy", "GridS10-v0", seed=0, n_steps=512)
        steps = 1_024
    cb = GridMetricsCallback(greedy_freq=500)
    kwargs = {} if algo == "ppo" else {"log_interval": 1}
    logged = _logged(model, cb, steps, tmp_path, **kwargs)
    for key in ("grid/path_length", "grid/success_rate", "grid/collisions", "grid/greedy_path_length"):
        assert logged.get(key), f"{key} not logged for {algo}"
    assert cb.last_greedy is not None and "path_length" in cb.last_greedy


def test_greedy_optimal_step_recorded_for_iql() -> None:
    cb = GridMetricsCallback(greedy_freq=1_000)
    IQL("GridS10-v0", seed=0).learn(60_000, callback=cb)
    assert cb.first_optimal_step is not None and cb.first_optimal_step % 1_000 == 0
    assert cb.last_greedy["path_length"] == pytest.approx(GridEnv("S10").optimal_length)


def test_greedy_rollout_of_a_stuck_policy_ends() -> None:
    model = IQL("GridS10-v0")  # all ties → action 0 (north) from the bottom-left start
    model.q_table[:] = 0.0
    info = greedy_rollout(model, GridEnv("S10"))
    assert info["success"] is False


@pytest.mark.parametrize("engine", ["python", "auto"])
def test_paper_rule_stops_at_the_papers_d(engine: str) -> None:
    cb = StopTrainingOnConvergence(rule="paper")
    model = IQL("GridS10-v0", seed=0).learn(200_000, callback=cb, engine=engine)
    assert cb.convergence is not None
    assert model.convergence == cb.convergence
    assert model._episode_num == cb.convergence.n_episodes == cb.convergence.d + 9 == cb.stopped_episode
    assert model.num_timesteps < 200_000


@pytest.mark.parametrize("engine", ["python", "auto"])
def test_settled_rule_stops_on_a_certified_greedy_path(engine: str) -> None:
    cb = StopTrainingOnConvergence()
    model = IQL("GridS20-v0", seed=3).learn(2_000_000, callback=cb, engine=engine)
    assert cb.stopped_episode == model._episode_num == model.settled
    assert model.settled_window == 1  # the defaults plan exactly from the bound: one check certifies
    checks = model._tracker.greedy[-model.settled_window :]
    assert len({(c.path_id, c.length) for c in checks}) == 1 and all(c.success for c in checks)
    assert checks[-1].residual <= model.convergence_tolerance
    info = greedy_rollout(model, GridEnv("S20"))
    assert info["success"] and info["path_length"] == pytest.approx(info["optimal_length"], abs=1e-9)


def test_settled_rule_for_a_deep_model_and_its_limits() -> None:
    from stable_baselines3 import DQN

    with pytest.raises(ValueError, match="needs a grid env"):
        IQL("CliffWalking-v1").learn(100, callback=StopTrainingOnConvergence())
    cb = StopTrainingOnConvergence(window=3)
    DQN("MlpPolicy", "GridS10-v0", learning_starts=10, seed=0).learn(3_000, callback=cb)
    assert len(cb._tracker.greedy) == cb._tracker.n_episodes > 0
    with pytest.raises(ValueError, match="unknown rule"):
        StopTrainingOnConvergence(rule="fast")


def test_grid_metrics_needs_grid_env_for_greedy() -> None:
    with pytest.raises(ValueError, match="grid env"):
        IQL("CliffWalking-v1").learn(10, callback=GridMetricsCallback(greedy_freq=5))
