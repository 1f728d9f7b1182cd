"""Improved Q-learning: the ``IQL`` algorithm, its tabular policy, the step loop, the compiled path, the
variants a-d, UCH reward shaping, the warm starts, map changes and many-seed runs
(:mod:`sb3_iql.iql.many_seeds`).

Layer 8 of 12: may import every layer up to ``common``. ``IQL`` and ``TabularQPolicy`` are imported on
first use, so ``sb3_iql.iql.uch`` does not load torch.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from sb3_iql.utils.lazy import lazy_export

if TYPE_CHECKING:
    from sb3_iql.iql.iql import IQL
    from sb3_iql.iql.policies import TabularQPolicy

_LAZY = {"IQL": "sb3_iql.iql.iql", "TabularQPolicy": "sb3_iql.iql.policies"}


def __getattr__(name: str) -> Any:
    return lazy_export(__name__, _LAZY, globals(), name)


__all__ = ["IQL", "TabularQPolicy"]
