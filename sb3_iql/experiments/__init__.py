"""``sb3-iql compare`` and what it is made of: the names it shares with its reports, cells (one run of
a map, algorithm, variant, distance and seed), the results store and its record checks, workers,
the machine summary, the runner, reports and figures.

Layer 10 of 12: may import every layer up to ``baselines``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from sb3_iql.utils.lazy import lazy_export

if TYPE_CHECKING:
    from sb3_iql.experiments.plots import plot_all
    from sb3_iql.experiments.runner import compare, run_compare
    from sb3_iql.experiments.store import Store

#: the main names, imported on first use (the runner loads SB3 and torch)
_LAZY = {
    "compare": "sb3_iql.experiments.runner",
    "run_compare": "sb3_iql.experiments.runner",
    "plot_all": "sb3_iql.experiments.plots",
    "Store": "sb3_iql.experiments.store",
}


def __getattr__(name: str) -> Any:
    return lazy_export(__name__, _LAZY, globals(), name)


__all__ = ["Store", "compare", "plot_all", "run_compare"]
