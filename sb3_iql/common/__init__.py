"""What every algorithm's training shares, IQL or not: the paper's metrics (pure numpy), recovery after
a map change, and SB3 callbacks that log them for any algorithm (IQL, DQN, PPO, ...).

Layer 7 of 12: may import every layer up to ``envs``; ``sb3_iql.common.callbacks`` does not load
numba (the engine is imported only when IQL asks a callback for its stop rule).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from sb3_iql.utils.lazy import lazy_package

if TYPE_CHECKING:
    from sb3_iql.common.callbacks import GridMetricsCallback, StopTrainingOnConvergence
    from sb3_iql.common.metrics import Convergence, ConvergenceTracker, convergence

lazy_package(
    __name__,
    {
        "sb3_iql.common.metrics": (
            "Convergence",
            "ConvergenceTracker",
            "convergence",
        ),
        "sb3_iql.common.callbacks": (
            "GridMetricsCallback",
            "StopTrainingOnConvergence",
        ),
    },
    globals(),
)

__all__ = ["Convergence", "ConvergenceTracker", "GridMetricsCallback", "StopTrainingOnConvergence", "convergence"]
