"""Improved Q-learning: the ``IQL`` algorithm, its tabular policy, the step loop, the compiled path, the
variants a-d, UCH reward shaping, the warm starts, map changes and many-seed runs
(:mod:`sb3_iql.iql.many_seeds`).

Layer 8 of 12: may import every layer up to ``common``. Its main names (``IQL``, ``TabularQPolicy``,
``run_batch`` and its results, ``IQLSettings``) are imported on first use, so ``sb3_iql.iql.uch`` does not load
torch.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from sb3_iql.utils.lazy import lazy_package

if TYPE_CHECKING:
    from sb3_iql.iql.iql import IQL
    from sb3_iql.iql.many_seeds import BatchResult, LearnerResult, run_batch
    from sb3_iql.iql.policies import TabularQPolicy
    from sb3_iql.iql.settings import IQLSettings

lazy_package(
    __name__,
    {
        "sb3_iql.iql.iql": ("IQL",),
        "sb3_iql.iql.policies": ("TabularQPolicy",),
        "sb3_iql.iql.many_seeds": ("BatchResult", "LearnerResult", "run_batch"),
        "sb3_iql.iql.settings": ("IQLSettings",),
    },
    globals(),
)

__all__ = ["IQL", "BatchResult", "IQLSettings", "LearnerResult", "TabularQPolicy", "run_batch"]
