"""IQL.learn's compiled path: the numba kernel of :mod:`sb3_iql.batch` behind SB3's interface."""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from sb3_iql.metrics import ConvergenceTracker


def compilable(model: Any, callback: Any, progress_bar: bool, reset_num_timesteps: bool) -> Any:
    """The GridEnv if this ``learn`` can run in the compiled kernel unchanged, else None."""
    from gymnasium.wrappers import OrderEnforcing, PassiveEnvChecker
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    from sb3_iql.envs import GridEnv

    if callback is not None or progress_bar or not reset_num_timesteps or callable(model.learning_rate):
        return None
    if model._u_pos < len(model._u_buf) or type(model.env) is not DummyVecEnv or model.env.num_envs != 1:
        return None
    inner, monitored = model.env.envs[0], False
    while isinstance(inner, gym.Wrapper):
        if not isinstance(inner, Monitor | OrderEnforcing | PassiveEnvChecker):
            return None
        monitored |= isinstance(inner, Monitor)
        inner = inner.env
    return inner if monitored and type(inner) is GridEnv else None


def learn_compiled(model: Any, grid: Any, total_timesteps: int, log_interval: int | None, tb_log_name: str) -> None:
    """``IQL.learn`` through :class:`sb3_iql.batch.KernelRun`: table, counters, convergence and ε end as the
    step loop leaves them; the env was not stepped, so the next ``learn`` resets it."""
    from sb3_iql.batch import KernelRun

    model._tracker = ConvergenceTracker(model.convergence_window)
    model.convergence = None
    model.exploration_rate = model.exploration_initial_eps
    warm, model._shaping = model._resolve_variant(model.env)
    warm_list = [warm] if warm is not None and not model._warm_started else None
    total, callback = model._setup_learn(total_timesteps, warm_list, True, tb_log_name, False)
    callback.on_training_start(locals(), globals())
    kernel = KernelRun(model, grid, total)
    steps, lengths, returns, successes, _ = kernel.run(model.q_table, model._rng, False)
    model._td_sum, model._td_count = kernel.td_sum, kernel.td_count
    model.num_timesteps = steps
    model._episode_num = len(lengths)
    for length, ret, ok in zip(lengths.tolist(), returns.tolist(), successes.tolist(), strict=True):
        model._tracker.add(length, ret, ok)
    model.convergence = model._tracker.result
    assert model.ep_info_buffer is not None and model.ep_success_buffer is not None
    window = model._stats_window_size
    model.ep_info_buffer.extend(
        {"r": r, "l": n, "t": 0.0} for n, r in zip(lengths[-window:], returns[-window:], strict=True)
    )
    model.ep_success_buffer.extend(bool(x) for x in successes[-window:])
    model._current_progress_remaining = 1.0 - steps / total
    if model.exploration_decay is not None:
        model.exploration_rate = model._episode_decayed_eps()
    elif model.exploration_initial_eps != model.exploration_final_eps:
        model.exploration_rate = model.exploration_schedule(model._current_progress_remaining)
    model._last_obs = None  # the env was not stepped: the next learn() resets it
    model._ep_len0, model._ep_ret0 = 0, 0.0
    model.logger.record("train/engine", "compiled")
    if model.verbose >= 1:
        print(f"IQL.learn: compiled engine ({steps:,} steps, {model._episode_num:,} episodes)")
    if log_interval is not None:
        model.dump_logs()
    callback.on_training_end()
