"""``sb3-iql compare`` and what it is made of: the names it shares with its reports, cells (one run of
a map, algorithm, variant, distance and seed), the results store and its record checks, workers,
the machine summary, the runner, reports and figures.

Layer 10 of 12: may import every layer up to ``baselines``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from sb3_iql.utils.lazy import lazy_package

if TYPE_CHECKING:
    from sb3_iql.experiments.plots import plot_all
    from sb3_iql.experiments.runner import compare, run_compare
    from sb3_iql.experiments.store import Store

lazy_package(  # the main names, imported on first use (the runner loads SB3 and torch)
    __name__,
    {
        "sb3_iql.experiments.runner": ("compare", "run_compare"),
        "sb3_iql.experiments.plots": ("plot_all",),
        "sb3_iql.experiments.store": ("Store",),
    },
    globals(),
)

__all__ = ["Store", "compare", "plot_all", "run_compare"]
