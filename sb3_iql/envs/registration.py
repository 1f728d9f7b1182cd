"""The grid env ids and their registration with gymnasium (no env code: the entry points are strings)."""

from __future__ import annotations

import gymnasium as gym

from sb3_iql.grid.maps import BUILTIN_MAP_NAMES

#: ``GridS10-v0`` ...: one env id per built-in map
BUILTIN_ENV_IDS = tuple(f"Grid{name}-v0" for name in BUILTIN_MAP_NAMES)
#: maps that change (docs/changing_maps.md): env id → (built-in map, schedule of :mod:`sb3_iql.changing.schedules`)
CHANGING_ENV_IDS = {
    f"Grid{m}{label}-v0": (m, name)
    for m in ("S20", "S30")
    for label, name in (("BlockPath", "block-path"), ("OpenShortcut", "open-shortcut"), ("Doors", "doors"))
}
ENV_IDS = (*BUILTIN_ENV_IDS, "GridRandom-v0", "Grid-v0")


def register_envs() -> None:
    """Register the grid envs with gymnasium (idempotent; called on ``import sb3_iql``)."""
    for name, env_id in zip(BUILTIN_MAP_NAMES, BUILTIN_ENV_IDS, strict=True):
        if env_id not in gym.registry:
            gym.register(env_id, entry_point="sb3_iql.envs.grid_env:GridEnv", kwargs={"grid_map": name})
    if "GridRandom-v0" not in gym.registry:
        gym.register("GridRandom-v0", entry_point="sb3_iql.envs:make_random_grid_env")
    if "Grid-v0" not in gym.registry:
        gym.register("Grid-v0", entry_point="sb3_iql.envs.grid_env:GridEnv")
    for env_id, (name, schedule) in CHANGING_ENV_IDS.items():
        if env_id not in gym.registry:
            kwargs = {"grid_map": name, "schedule": schedule}
            gym.register(env_id, entry_point="sb3_iql.envs.grid_env:GridEnv", kwargs=kwargs)
