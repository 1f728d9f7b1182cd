"""The compiled engine: numba kernels below every learner (no SB3 in here).

:func:`train_table` (:mod:`sb3_iql.engine.training`) trains one Q-table with IQL's exact algorithm on a grid's
transition tables; both ``IQL.learn``'s compiled path and :func:`sb3_iql.iql.many_seeds.run_batch` call it. The
modules: :mod:`~sb3_iql.engine.tables` (a grid as the kernels see it), :mod:`~sb3_iql.engine.settings` (the
run's settings and stopping rule), :mod:`~sb3_iql.engine.kernel` (the step loop and the greedy check),
:mod:`~sb3_iql.engine.records` (per-episode records in bounded memory), :mod:`~sb3_iql.engine.changes` (maps
that change), :mod:`~sb3_iql.engine.training` (the driver), :mod:`~sb3_iql.engine.exact` and
:mod:`~sb3_iql.engine.sweeping` (the planners), :mod:`~sb3_iql.engine.planning` (which planner runs),
:mod:`~sb3_iql.engine.versions` (a changing map's tables), and PACO's kernel (``colony*``). The contract the
engines keep: docs/engines.md.

Layer 3 of 12: may import ``sb3_iql.utils`` and ``sb3_iql.grid``; no SB3, no torch. The names below are
imported on first use, so ``sb3_iql.engine.records`` (the record types) loads no numba.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from sb3_iql.utils.lazy import lazy_export

if TYPE_CHECKING:
    from sb3_iql.engine.kernel import greedy_check, greedy_path
    from sb3_iql.engine.records import Episodes, GreedyCheck, RunOptions
    from sb3_iql.engine.settings import STOP_RULES, LearnSettings, StopRule
    from sb3_iql.engine.sweeping import ShapingTables
    from sb3_iql.engine.tables import GridTables
    from sb3_iql.engine.training import train_table

_LAZY = {
    "STOP_RULES": "sb3_iql.engine.settings",
    "Episodes": "sb3_iql.engine.records",
    "GreedyCheck": "sb3_iql.engine.records",
    "GridTables": "sb3_iql.engine.tables",
    "LearnSettings": "sb3_iql.engine.settings",
    "RunOptions": "sb3_iql.engine.records",
    "ShapingTables": "sb3_iql.engine.sweeping",
    "StopRule": "sb3_iql.engine.settings",
    "greedy_check": "sb3_iql.engine.kernel",
    "greedy_path": "sb3_iql.engine.kernel",
    "train_table": "sb3_iql.engine.training",
}


def __getattr__(name: str) -> Any:
    return lazy_export(__name__, _LAZY, globals(), name)


__all__ = [
    "STOP_RULES",
    "Episodes",
    "GreedyCheck",
    "GridTables",
    "LearnSettings",
    "RunOptions",
    "ShapingTables",
    "StopRule",
    "greedy_check",
    "greedy_path",
    "train_table",
]
