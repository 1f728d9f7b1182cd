"""``IQL.learn``'s budget when it is given none (train until the model's convergence rule holds, under a
cap from the map's free cells), and the warning before a grid run expected to take minutes
(:mod:`sb3_iql.utils.time_estimate`). Both read the model and change nothing on it."""

from __future__ import annotations

import warnings
from typing import Any

from stable_baselines3.common.callbacks import CallbackList
from stable_baselines3.common.type_aliases import MaybeCallback


def until_converged(model: Any, callback: MaybeCallback) -> tuple[int, MaybeCallback, Any]:
    """``learn()``'s budget, callbacks and stopping callback when no ``total_timesteps`` is given."""
    from sb3_iql.common.callbacks import StopTrainingOnConvergence
    from sb3_iql.envs import unwrap_grid_env
    from sb3_iql.utils.time_estimate import default_budget

    try:
        grid = unwrap_grid_env(model.env)
    except ValueError:
        raise ValueError(
            "IQL.learn() without total_timesteps trains until the convergence rule holds, which needs a grid "
            "env (a fixed start); on this env give a budget: model.learn(total_timesteps=...)"
        ) from None
    given: list[Any] = (
        list(callback.callbacks) if isinstance(callback, CallbackList)
        else list(callback) if isinstance(callback, list)
        else [] if callback is None
        else [callback]
    )  # fmt: skip
    stops = [c for c in given if isinstance(c, StopTrainingOnConvergence)]
    stop_cb = stops[0] if stops else StopTrainingOnConvergence()
    if not stops:
        given.append(stop_cb)
    free = grid.grid_map.free_cells
    cap = default_budget(free)
    if model.verbose >= 1:
        print(
            f"IQL.learn(): no budget given: training until the {stop_cb.rule_for(model)} rule holds, at most "
            f"{cap:,} env steps (10x plain Q-learning's expected steps on {free:,} free cells)"
        )
    return cap, (given[0] if len(given) == 1 else given), stop_cb


def warn_if_long(model: Any, total_timesteps: int, callback: MaybeCallback, engine: str) -> None:
    """Say so before a grid run expected to take minutes starts (:mod:`sb3_iql.utils.time_estimate`)."""
    from sb3_iql.common.callbacks import StopTrainingOnConvergence
    from sb3_iql.envs import unwrap_grid_env
    from sb3_iql.utils.time_estimate import warning

    try:
        grid = unwrap_grid_env(model.env)
    except ValueError:
        return
    given: Any = callback.callbacks if isinstance(callback, CallbackList) else callback
    stops = any(isinstance(c, StopTrainingOnConvergence) for c in (given if isinstance(given, list) else [given]))
    free = grid.grid_map.free_cells
    from sb3_iql.iql.warm_start import PACOWarmStart

    kind = "plan" if model.planner_kind == "exact" else "iql" if model.variant == "d" else "ql"
    paco = isinstance(model.variant_on(model.env).warm_start, PACOWarmStart) and not model.warm_started
    text = warning(free, grid.grid_map.shape, total_timesteps, stops, kind, engine, paco)
    if text is not None:
        warnings.warn(f"IQL.learn: {text}; progress_bar=True shows progress", stacklevel=3)
