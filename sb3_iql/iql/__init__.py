"""Improved Q-learning: the ``IQL`` algorithm, its tabular policy, the step loop, the compiled path, the
variants a-d, UCH reward shaping, the warm starts, map changes and many-seed runs
(:mod:`sb3_iql.iql.many_seeds`).

Layer 8 of 12: may import every layer up to ``common``. ``IQL`` and ``TabularQPolicy`` are imported on
first use, so ``sb3_iql.iql.uch`` does not load torch.
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from sb3_iql.iql.iql import IQL
    from sb3_iql.iql.policies import TabularQPolicy

_LAZY = {"IQL": "sb3_iql.iql.iql", "TabularQPolicy": "sb3_iql.iql.policies"}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'sb3_iql.iql' has no attribute {name!r}")


__all__ = ["IQL", "TabularQPolicy"]
