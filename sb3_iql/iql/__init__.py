from sb3_iql.iql.iql import IQL
from sb3_iql.iql.policies import TabularQPolicy

__all__ = ["IQL", "TabularQPolicy"]
