"""SB3 callbacks that log the grid metrics for any algorithm (IQL, DQN, PPO, ...)."""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from sb3_iql.envs import GridEnv, unwrap_grid_env
from sb3_iql.metrics import Convergence, ConvergenceTracker


def greedy_rollout(model: Any, env: GridEnv, max_steps: int | None = None) -> dict[str, Any]:
    """Play ``model``'s deterministic policy once on ``env`` from its start; the episode-end info.

    Works with any SB3 model (``model.predict``). The episode stops at the goal, at
    ``max_steps`` (default: the env's) or at the first blocked move (a deterministic policy that
    bumps into a wall repeats it forever); longer cycles run until ``max_steps``.
    """
    obs, _ = env.reset()
    limit = env.max_steps if max_steps is None else int(max_steps)
    info: dict[str, Any] = {}
    for _ in range(limit):
        action, _ = model.predict(np.asarray(obs), deterministic=True)
        new_obs, _, terminated, truncated, info = env.step(int(action))
        if terminated or truncated:
            return info
        if new_obs == obs:  # blocked move under a deterministic policy: it will repeat forever
            break
        obs = new_obs
    return env.episode_info(success=False)


class GridMetricsCallback(BaseCallback):
    """Log the grid metrics of training episodes (and optionally of the greedy policy).

    At the end of each episode of any env, records (averaged until the next log dump):
    ``grid/path_length``, ``grid/optimality_ratio`` (path length over ``optimal_length``, successful
    episodes only), ``grid/success_rate`` and ``grid/collisions``. With ``greedy_freq > 0`` it also
    plays the deterministic policy every ``greedy_freq`` steps on a copy of the grid env and records
    ``grid/greedy_path_length``, ``grid/greedy_optimality_ratio``, ``grid/greedy_success``, and the
    first step at which the greedy path was optimal (``first_optimal_step``).

    Works for every SB3 algorithm: the keys come from the env's ``info``, not from the model.

    :param greedy_freq: steps between greedy evaluations (0: never).
    :param verbose: verbosity.
    """

    def __init__(self, greedy_freq: int = 0, verbose: int = 0) -> None:
        super().__init__(verbose)
        if greedy_freq < 0:
            raise ValueError(f"greedy_freq must be >= 0, got {greedy_freq}")
        self.greedy_freq = int(greedy_freq)
        self.first_optimal_step: int | None = None
        self.last_greedy: dict[str, Any] | None = None
        self._eval_env: GridEnv | None = None

    def _init_callback(self) -> None:
        if self.greedy_freq:
            grid = unwrap_grid_env(self.training_env)
            self._eval_env = GridEnv(grid.grid_map, max_steps=grid.max_steps, connectivity=grid.connectivity)

    def _on_step(self) -> bool:
        dones = self.locals.get("dones")
        if dones is not None and dones.any():
            infos = self.locals["infos"]
            record = self.logger.record_mean
            for i in np.flatnonzero(dones):
                info = infos[i]
                if "path_length" not in info:
                    continue
                record("grid/path_length", info["path_length"])
                record("grid/success_rate", float(info["success"]))
                record("grid/collisions", info["collisions"])
                if info["success"]:
                    record("grid/optimality_ratio", info["path_length"] / info["optimal_length"])
        if self.greedy_freq and self.n_calls % self.greedy_freq == 0:
            self.evaluate_greedy()
        return True

    def evaluate_greedy(self) -> dict[str, Any]:
        """Play the greedy policy now and record its path metrics."""
        assert self._eval_env is not None, "greedy evaluation needs greedy_freq > 0"
        info = greedy_rollout(self.model, self._eval_env)
        ratio = info["path_length"] / info["optimal_length"] if info["success"] else float("nan")
        self.logger.record("grid/greedy_path_length", info["path_length"])
        self.logger.record("grid/greedy_success", float(info["success"]))
        if info["success"]:
            self.logger.record("grid/greedy_optimality_ratio", ratio)
            if self.first_optimal_step is None and ratio <= 1.0 + 1e-9:
                self.first_optimal_step = self.num_timesteps
        self.last_greedy = info
        return info


class StopTrainingOnConvergence(BaseCallback):
    """Stop training once the paper's convergence criterion holds (see :mod:`sb3_iql.metrics`).

    Tracks the first env's training episodes (lengths, Monitor's unshaped returns, success) for any
    SB3 algorithm; for :class:`~sb3_iql.IQL` the result equals ``model.convergence``. The
    result is kept in :attr:`convergence`.

    :param window: ``W``, consecutive identical successful episodes required (paper: 10).
    :param verbose: 1 prints a line when training stops.
    """

    def __init__(self, window: int = 10, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.window = int(window)
        self.convergence: Convergence | None = None
        self._tracker = ConvergenceTracker(self.window)

    def _on_training_start(self) -> None:
        self._tracker = ConvergenceTracker(self.window)
        self.convergence = None

    def _on_step(self) -> bool:
        dones = self.locals.get("dones")
        if dones is None or not dones[0]:
            return True
        info = self.locals["infos"][0]
        episode = info.get("episode")
        if episode is None:
            raise ValueError("StopTrainingOnConvergence needs Monitor-wrapped envs (info['episode'])")
        success = bool(info.get("is_success", not info.get("TimeLimit.truncated", False)))
        result = self._tracker.add(int(episode["l"]), float(episode["r"]), success)
        if result is not None:
            self.convergence = result
            if self.verbose >= 1:
                print(f"Stopping training: converged at episode d={result.d} (eta={result.eta}, e={result.e:.4f})")
            return False
        return True
