"""sb3-iql: Improved Q-learning (IQL; PACO warm start + UCH reward shaping) for raster path planning.

"IQL" here is *Improved Q-learning* (Liu et al., arXiv:2501.05411), a tabular method, not
*Implicit Q-Learning* (Kostrikov et al., 2021, offline RL).

Importing the package registers ``GridS10-v0``, ``GridS20-v0``, ``GridS30-v0``, ``GridRandom-v0``
and ``Grid-v0`` with gymnasium. The names below are imported on first use, so ``import sb3_iql``
(and the ``sb3-iql`` command's start-up) does not load torch until a model is needed.
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

from sb3_iql.envs import register_envs

if TYPE_CHECKING:
    from sb3_iql.envs import GridEnv
    from sb3_iql.iql import IQL, TabularQPolicy
    from sb3_iql.maps import GridMap
    from sb3_iql.planning import cost_to_go, shortest_path
    from sb3_iql.uch import UCHRewardWrapper
    from sb3_iql.warm_start import PACOWarmStart

register_envs()

__version__ = "0.2.0"

_LAZY = {
    "IQL": "sb3_iql.iql",
    "TabularQPolicy": "sb3_iql.iql",
    "GridEnv": "sb3_iql.envs",
    "GridMap": "sb3_iql.maps",
    "PACOWarmStart": "sb3_iql.warm_start",
    "UCHRewardWrapper": "sb3_iql.uch",
    "cost_to_go": "sb3_iql.planning",
    "shortest_path": "sb3_iql.planning",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'sb3_iql' has no attribute {name!r}")


__all__ = [
    "IQL",
    "GridEnv",
    "GridMap",
    "PACOWarmStart",
    "TabularQPolicy",
    "UCHRewardWrapper",
    "__version__",
    "cost_to_go",
    "register_envs",
    "shortest_path",
]
