"""The compiled engine: numba kernels below every learner (no SB3 in here).

:mod:`sb3_iql.engine.qlearning` is IQL's Q-learning on a grid's transition tables; both
``IQL.learn``'s compiled path and :func:`sb3_iql.iql.many_seeds.run_batch` call :func:`train_table`.

Layer 3 of 12: may import ``sb3_iql.utils`` and ``sb3_iql.grid``; no SB3, no torch.
"""

from sb3_iql.engine.qlearning import (
    STOP_RULES,
    Episodes,
    GridTables,
    LearnSettings,
    RunOptions,
    StopRule,
    greedy_check,
    train_table,
)
from sb3_iql.engine.sweeping import ShapingTables

__all__ = [
    "STOP_RULES",
    "Episodes",
    "GridTables",
    "LearnSettings",
    "RunOptions",
    "ShapingTables",
    "StopRule",
    "greedy_check",
    "train_table",
]
