"""sb3-iql: tabular Q-learning for raster path planning around Improved Q-learning (IQL).

"IQL" here is *Improved Q-learning* (Liu et al., arXiv:2501.05411), a tabular method, not
*Implicit Q-Learning* (Kostrikov et al., 2021, offline RL). ``IQL(env)``'s defaults on a grid env are
this project's, not the paper's: the closed-form octile bound as the initial table, potential UCH and
exact planning on the learner's own model. The paper's IQL (PACO warm start + UCH, model-free) is
``IQL(env, planning_steps=0)``; its own settings ``IQL(env, preset="paper")``.

Importing the package registers ``GridS10-v0``, ``GridS20-v0``, ``GridS30-v0``, ``GridRandom-v0``
and ``Grid-v0`` with gymnasium. The names below are imported on first use, so ``import sb3_iql``
(and the ``sb3-iql`` command's start-up) does not load torch until a model is needed.

The folders are the layers, lowest first (README, Layout): ``utils``, ``grid``,
``engine``, ``paco``, ``changing``, ``envs``, ``common``, ``iql``, ``baselines``, ``experiments``,
``paper``, ``cli``; a module imports only its own layer and those below it, never this package.
"""

from __future__ import annotations

import importlib.abc
import importlib.machinery
import importlib.util
import sys
import warnings
from importlib import import_module
from types import ModuleType
from typing import TYPE_CHECKING, Any

from sb3_iql.envs import register_envs
from sb3_iql.utils.lazy import lazy_export
from sb3_iql.utils.version import __version__

if TYPE_CHECKING:
    from sb3_iql.envs import GridEnv
    from sb3_iql.grid.astar import cost_to_go, shortest_path
    from sb3_iql.grid.maps import GridMap
    from sb3_iql.iql import IQL, TabularQPolicy
    from sb3_iql.iql.uch import UCHRewardWrapper
    from sb3_iql.iql.warm_start import PACOWarmStart

register_envs()

#: module paths before the layer folders (0.2.0: ``sb3_iql.<old>``), each the module that holds it
#: now: zips saved then pickle class paths (the convergence record, a warm-start object), and old
#: imports keep working. Imported on first use (see :class:`_MovedModules`).
_MOVED = {
    "checks": "utils.checks",
    "paths": "utils.outputs",
    "estimate": "utils.time_estimate",
    "history": "utils.episode_sample",
    "moves": "grid.moves",
    "planning": "grid.astar",
    "maps": "grid.maps",
    "mapgen": "grid.mapgen",
    "bounds": "grid.bounds",
    "scenarios": "grid.map_files",
    "changes": "changing.changes",
    "schedules": "changing.schedules",
    "adapt": "changing.adapter",
    "metrics": "common.metrics",
    "recovery": "common.recovery",
    "callbacks": "common.callbacks",
    "uch": "iql.uch",
    "warm_start": "iql.warm_start",
    "batch": "iql.many_seeds",
    "labels": "experiments.names",
    "records": "experiments.records",
    "store": "experiments.store",
    "cells": "experiments.cells",
    "workers": "experiments.workers",
    "system": "experiments.machine",
    "reports": "experiments.reports",
    "plots": "experiments.plots",
    "paper_tables": "paper.tables",
    "reproduction": "paper.reproduction",
    "reproduction_report": "paper.report",
    "argtypes": "cli.arguments",
    "examples": "cli.examples",
    "demo": "cli.demo",
    "zoo": "cli.zoo",
}


class _MovedModules(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Finds ``sb3_iql.<old>`` and answers with the module now at its new path."""

    def find_spec(self, name: str, path: Any = None, target: Any = None) -> importlib.machinery.ModuleSpec | None:
        old = name.removeprefix(__name__ + ".")
        if old == name or old not in _MOVED:
            return None
        return importlib.util.spec_from_loader(name, self)

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        new = f"{__name__}.{_MOVED[spec.name.removeprefix(__name__ + '.')]}"
        warnings.warn(
            f"{spec.name} moved to {new} after sb3-iql 0.2.0: import it from there (a model zip saved by 0.2.0 "
            "still loads; save it again to store the new paths)",
            DeprecationWarning,
            stacklevel=2,
        )
        return import_module(new)

    def exec_module(self, module: ModuleType) -> None:
        pass


if not any(isinstance(f, _MovedModules) for f in sys.meta_path):
    sys.meta_path.insert(0, _MovedModules())  # first: an editable install's finder knows the old paths too


_LAZY = {
    "IQL": "sb3_iql.iql",
    "TabularQPolicy": "sb3_iql.iql",
    "GridEnv": "sb3_iql.envs",
    "GridMap": "sb3_iql.grid.maps",
    "PACOWarmStart": "sb3_iql.iql.warm_start",
    "UCHRewardWrapper": "sb3_iql.iql.uch",
    "cost_to_go": "sb3_iql.grid.astar",
    "shortest_path": "sb3_iql.grid.astar",
}


def __getattr__(name: str) -> Any:
    return lazy_export(__name__, _LAZY, globals(), name)


__all__ = [
    "IQL",
    "GridEnv",
    "GridMap",
    "PACOWarmStart",
    "TabularQPolicy",
    "UCHRewardWrapper",
    "__version__",
    "cost_to_go",
    "register_envs",
    "shortest_path",
]
