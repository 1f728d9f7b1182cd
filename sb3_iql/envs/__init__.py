"""Gymnasium environments of sb3-iql and their registration."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import gymnasium as gym

from sb3_iql.envs.grid_env import EPISODE_INFO_KEYS, GridEnv, resolve_grid_map
from sb3_iql.maps import GridMap

if TYPE_CHECKING:
    from sb3_iql.envs.vec_env import GridVecEnv

BUILTIN_ENV_IDS = ("GridS10-v0", "GridS20-v0", "GridS30-v0")
#: maps that change (docs/changing_maps.md): env id → (built-in map, schedule of :mod:`sb3_iql.schedules`)
CHANGING_ENV_IDS = {
    f"Grid{m}{label}-v0": (m, name)
    for m in ("S20", "S30")
    for label, name in (("BlockPath", "block-path"), ("OpenShortcut", "open-shortcut"), ("Doors", "doors"))
}
ENV_IDS = (*BUILTIN_ENV_IDS, "GridRandom-v0", "Grid-v0")


def make_random_grid_env(
    size: int | tuple[int, int] = 20, obstacle_density: float = 0.25, seed: int | None = 0, **kwargs: Any
) -> GridEnv:
    """``GridRandom-v0``: a :class:`GridEnv` on :meth:`GridMap.random` (same seed, same map)."""
    return GridEnv(GridMap.random(size, obstacle_density, seed), **kwargs)


def register_envs() -> None:
    """Register the grid envs with gymnasium (idempotent; called on ``import sb3_iql``)."""
    for env_id in BUILTIN_ENV_IDS:
        if env_id not in gym.registry:
            name = env_id[len("Grid") : -len("-v0")]
            gym.register(env_id, entry_point="sb3_iql.envs.grid_env:GridEnv", kwargs={"grid_map": name})
    if "GridRandom-v0" not in gym.registry:
        gym.register("GridRandom-v0", entry_point="sb3_iql.envs:make_random_grid_env")
    if "Grid-v0" not in gym.registry:
        gym.register("Grid-v0", entry_point="sb3_iql.envs.grid_env:GridEnv")
    for env_id, (name, schedule) in CHANGING_ENV_IDS.items():
        if env_id not in gym.registry:
            kwargs = {"grid_map": name, "schedule": schedule}
            gym.register(env_id, entry_point="sb3_iql.envs.grid_env:GridEnv", kwargs=kwargs)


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


def __getattr__(name: str) -> Any:
    """``GridVecEnv`` on first use: it needs Stable-Baselines3 (and so torch), the envs do not."""
    if name == "GridVecEnv":
        from sb3_iql.envs.vec_env import GridVecEnv

        return GridVecEnv
    raise AttributeError(f"module 'sb3_iql.envs' has no attribute {name!r}")


__all__ = [
    "BUILTIN_ENV_IDS",
    "CHANGING_ENV_IDS",
    "ENV_IDS",
    "EPISODE_INFO_KEYS",
    "GridEnv",
    "GridVecEnv",
    "make_random_grid_env",
    "register_envs",
    "resolve_grid_map",
    "unwrap_grid_env",
]
