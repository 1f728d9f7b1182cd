"""PACO, the paper's ant colony search (§3.1) behind IQL's warm start; its kernels are in
:mod:`sb3_iql.engine.colony`.

Layer 4 of 12: may import ``utils``, ``grid`` and ``engine``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from sb3_iql.utils.lazy import lazy_package

if TYPE_CHECKING:
    from sb3_iql.paco.search import PACOParams, PACOResult, run_paco

lazy_package(
    __name__,
    {
        "sb3_iql.paco.search": (
            "PACOParams",
            "PACOResult",
            "run_paco",
        ),
    },
    globals(),
)

__all__ = ["PACOParams", "PACOResult", "run_paco"]
