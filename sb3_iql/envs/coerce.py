"""One way to turn "an env, a map or an id" into a grid env: :func:`as_grid_env` (and :func:`grid_map_of`
for callers that need the map only, :func:`unwrap_grid_env` for the :class:`GridEnv` inside wrappers).

Every entry point that takes ``env`` as an env, a :class:`~sb3_iql.grid.maps.GridMap`, a built-in map
name or an env id (``run_batch``, the baselines' registry and runner, ``compare``'s cells, the CLI)
goes through :func:`as_grid_env`, so they accept the same things and fail with the same message.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, overload

import gymnasium as gym

from sb3_iql.envs.grid_env import GridEnv
from sb3_iql.grid.maps import BUILTIN_MAP_NAMES, GridMap, builtin_map_name, load_builtin_map

__all__ = ["as_grid_env", "fresh_grid_env", "grid_map_of", "unwrap_grid_env"]


def _not_a_grid(what: str, env: Any) -> ValueError:
    inner = getattr(env, "unwrapped", env)  # the env inside gymnasium's wrappers: FrozenLakeEnv, not TimeLimit
    return ValueError(f"{what} needs a grid env (an sb3_iql GridEnv such as 'GridS20-v0'), got {type(inner).__name__}")


def unwrap_grid_env(env: Any) -> GridEnv:
    """The :class:`GridEnv` inside ``env`` (gymnasium wrappers, a VecEnv's first env, ...)."""
    from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

    inner = env
    if isinstance(inner, VecEnv):
        while isinstance(inner, VecEnvWrapper):
            inner = inner.venv
        # DummyVecEnv returns the env itself; SubprocVecEnv a pickled copy (read-only use)
        inner = inner.get_attr("unwrapped", [0])[0]
    base = getattr(inner, "unwrapped", inner)
    if isinstance(base, GridEnv):
        return base
    raise ValueError(
        f"expected a grid env (sb3_iql GridEnv, e.g. 'GridS20-v0'), got {type(base).__name__}; "
        "PACO and UCH need the map"
    )


def fresh_grid_env(env: GridEnv, **env_kwargs: Any) -> GridEnv:
    """A new :class:`GridEnv` with ``env``'s settings (``env_kwargs`` added), at its first map version.

    For a caller that will reset and step the env it was given: ``env`` itself may have stepped, and
    with a schedule its map version and episode count are state that a new learner must not inherit
    (the schedule object is shared: it holds no state).
    """
    base = env.grid_map if env.schedule is None else env.schedule.base
    return GridEnv(base, env.goal_reward, env.max_steps, env.connectivity, schedule=env.schedule, **env_kwargs)


@overload
def as_grid_env(env: GridMap | GridEnv, *, fresh: bool = ..., what: str = ..., **env_kwargs: Any) -> GridEnv: ...
@overload
def as_grid_env(env: Any, *, fresh: bool = ..., what: str = ..., **env_kwargs: Any) -> gym.Env: ...
def as_grid_env(env: Any, *, fresh: bool = False, what: str = "this method", **env_kwargs: Any) -> gym.Env:
    """A grid env from an env, a map or an id, built once and passed on as it is.

    * a :class:`~sb3_iql.grid.maps.GridMap`, a built-in map name (``"S20"``, any case) or a map file
      path: a new :class:`GridEnv` on it, ``env_kwargs`` its other arguments (``schedule=``, ...);
    * an env id (``"GridS20-v0"``, ``"GridS30BlockPath-v0"``, ``"Grid-v0"``): ``gym.make(id,
      **env_kwargs)``, gymnasium's wrappers kept;
    * an env that is or wraps a :class:`GridEnv`: the env itself, wrappers kept (no copy). With
      ``fresh=True`` a bare :class:`GridEnv` is copied by :func:`fresh_grid_env`, for callers that step
      it and must not move or advance the caller's env.

    :param what: who asks, for the error message.
    :raises ValueError: anything that is no grid env, naming ``what``.
    """
    from sb3_iql.envs.registration import register_envs

    if isinstance(env, GridMap):
        return GridEnv(env, **env_kwargs)
    if isinstance(env, GridEnv) and fresh:
        return fresh_grid_env(env, **env_kwargs)
    if isinstance(env, str):
        name = builtin_map_name(env)
        if name is not None:
            return GridEnv(name, **env_kwargs)
        register_envs()  # the grid env ids, without importing the top-level package
        if env not in gym.registry and Path(env).is_file():
            return GridEnv(env, **env_kwargs)
        if env not in gym.registry:
            names = "/".join(BUILTIN_MAP_NAMES)
            raise ValueError(f"{what} needs a grid env: {env!r} is no env id, built-in map name ({names}) or map file")
        env = gym.make(env, **env_kwargs)
    elif env_kwargs:
        raise ValueError(f"{what}: env arguments {sorted(env_kwargs)} need a map or an id, not an env")
    try:
        unwrap_grid_env(env)
    except ValueError:
        raise _not_a_grid(what, env) from None
    return env


def grid_map_of(env: Any, what: str = "this method") -> GridMap:
    """The map of a :class:`~sb3_iql.grid.maps.GridMap` (itself), a built-in map name, a map file, a grid
    env id or a grid env (its current map version), without building an env where none is needed."""

    if isinstance(env, GridMap):
        return env
    name = builtin_map_name(env)
    if name is not None:
        return load_builtin_map(name)
    return unwrap_grid_env(as_grid_env(env, what=what)).grid_map
