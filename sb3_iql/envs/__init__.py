"""Gymnasium environments of sb3-iql and their registration.

Layer 6 of 12: may import ``utils``, ``grid``, ``engine``, ``paco`` and ``changing``; registration
happens here (``register_envs``, called by ``import sb3_iql``), never by a side-effect import.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from sb3_iql.envs.coerce import as_grid_env, fresh_grid_env, grid_map_of, unwrap_grid_env
from sb3_iql.envs.grid_env import EPISODE_INFO_KEYS, GridEnv, resolve_grid_map
from sb3_iql.envs.registration import BUILTIN_ENV_IDS, CHANGING_ENV_IDS, ENV_IDS, register_envs
from sb3_iql.grid.maps import GridMap

if TYPE_CHECKING:
    from sb3_iql.envs.vec_env import GridVecEnv


def make_random_grid_env(
    size: int | tuple[int, int] = 20, obstacle_density: float = 0.25, seed: int | None = 0, **kwargs: Any
) -> GridEnv:
    """``GridRandom-v0``: a :class:`GridEnv` on :meth:`GridMap.random` (same seed, same map)."""
    return GridEnv(GridMap.random(size, obstacle_density, seed), **kwargs)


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
    "as_grid_env",
    "fresh_grid_env",
    "grid_map_of",
    "make_random_grid_env",
    "register_envs",
    "resolve_grid_map",
    "unwrap_grid_env",
]
