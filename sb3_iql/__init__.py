"""sb3-iql: Improved Q-learning (IQL; PACO warm start + UCH reward shaping) for raster path planning.

"IQL" here is *Improved Q-learning* (Liu et al., arXiv:2501.05411), a tabular method, not
*Implicit Q-Learning* (Kostrikov et al., 2021, offline RL).

Importing the package registers ``GridS10-v0``, ``GridS20-v0``, ``GridS30-v0``, ``GridRandom-v0``
and ``Grid-v0`` with gymnasium.
"""

from sb3_iql.envs import GridEnv, register_envs
from sb3_iql.iql import IQL, TabularQPolicy
from sb3_iql.maps import GridMap
from sb3_iql.planning import cost_to_go, shortest_path
from sb3_iql.uch import UCHRewardWrapper
from sb3_iql.warm_start import PACOWarmStart

register_envs()

__version__ = "0.1.0"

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
