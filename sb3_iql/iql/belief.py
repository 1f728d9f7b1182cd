"""What a saved IQL believes about a changing map, kept by ``save`` and checked again by ``load``.

A learner on a map that changes (``map_changes`` ``"told"``, ``"told-table"`` or ``"noticed"``) has
an adapter (:class:`sb3_iql.changing.adapter.MapAdapter`) whose *belief* is the map its table was learned for:
after a wall appeared, the table avoids it. ``IQL.save`` stores that belief with the model
(``model.map_belief``: the believed obstacle grid, the moves known to collide, PACO's pheromone and
the adaptations so far). ``IQL.load`` onto an env, or ``set_env`` after it, rebuilds the adapter
from it and compares the belief with the env's current map. A fresh env of the same id starts at
its base map again, so the two can differ; then one warning line says how many cells differ and
the learner adapts as its setting would:

* ``"told"`` / ``"told-table"`` (and any learner on an env without a schedule, which cannot notice
  anything): it is told the env's map, as at a switch (table rules, and PACO's re-plan for
  ``"told"``), and its planning model, if any, is seeded from the changed moves;
* ``"noticed"`` on a changing map: it keeps its belief and adapts to what its moves reveal.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from sb3_iql.changing.adapter import MapAdapter
from sb3_iql.engine import GridTables
from sb3_iql.engine.changes import told_change
from sb3_iql.grid.maps import GridMap
from sb3_iql.iql.adaptive import knowledge_of, new_adapter, planning_shaping, replanning


def belief_state(model: Any) -> dict[str, Any] | None:
    """What ``model`` believes about its changing map, for ``save`` (None: it keeps no belief)."""
    adapter: MapAdapter | None = model.map_adapter
    if adapter is None:  # not trained since it was loaded (or never on a changing map): keep what it had
        return getattr(model, "map_belief", None)
    return adapter_state(adapter)


def adapter_state(adapter: MapAdapter) -> dict[str, Any]:
    """The belief of ``adapter``: its obstacle grid, moves known to collide, pheromone and adaptations."""
    return {
        "grid": np.array(adapter.belief.grid, dtype=np.uint8),
        "ends": [list(adapter.belief.start), list(adapter.belief.goal)],
        "overrides": sorted((int(s), int(a)) for s, a in adapter._overrides),
        "pheromone": None if adapter.pheromone is None else np.array(adapter.pheromone),
        "events": list(adapter.events),
        "unknown": sorted(adapter._unknown),
        "reopen": (adapter.episodes, adapter.next_reopen, adapter.fruitless, adapter._found, adapter.awaiting_round),
    }


def adapt_loaded(model: Any) -> None:
    """Rebuild a loaded model's adapter from its saved belief and, if the env's current map differs
    from it, warn in one line and adapt (module docstring). No-op without a saved belief."""
    from sb3_iql.envs import unwrap_grid_env

    saved = getattr(model, "map_belief", None)
    if saved is None or model.env is None:
        return
    try:
        grid = unwrap_grid_env(model.env)
    except ValueError:
        return
    now = grid.grid_map
    believed = np.asarray(saved["grid"], dtype=np.uint8)
    if believed.shape != now.grid.shape:
        raise ValueError(
            f"the loaded model believes a {believed.shape[0]}×{believed.shape[1]} map; its env's map is "
            f"{now.grid.shape[0]}×{now.grid.shape[1]}"
        )
    warm, _ = model.refresh_variant()
    knowledge = knowledge_of(model, warm)
    if knowledge == "ignore":
        return
    adapter = new_adapter(model, grid, warm, saved.get("pheromone"), any_map=True)
    assert adapter is not None
    adapter.belief = GridMap(believed, now.start, now.goal, name=now.name, check_reachable=False)
    adapter.__post_init__()  # the belief's tables and bound
    adapter._overrides = {(int(s), int(a)) for s, a in saved.get("overrides", ())}
    adapter._unknown = {(int(r), int(c)) for r, c in saved.get("unknown", ())}
    if adapter.reopening and "reopen" in saved:
        episodes, next_reopen, fruitless, found, awaiting = saved["reopen"]
        adapter.episodes, adapter.next_reopen, adapter.fruitless = int(episodes), int(next_reopen), int(fruitless)
        adapter._found, adapter.awaiting_round = int(found), bool(awaiting)
    adapter._sync_next()
    adapter.events = list(saved.get("events", ()))
    saved_ends = saved.get("ends")
    if saved_ends is not None and tuple(map(tuple, saved_ends)) != (tuple(now.start), tuple(now.goal)):
        warnings.warn(
            f"the loaded model was trained from start {tuple(saved_ends[0])} to goal {tuple(saved_ends[1])}; its "
            f"env's map goes from {now.start} to {now.goal}: its values are for another task",
            stacklevel=3,
        )
    differ = int(np.count_nonzero(believed != now.grid))
    if differ:
        told = knowledge != "noticed" or grid.schedule is None
        how = (
            (
                f"it is told the env's map and adapts as map_changes={knowledge!r} would"
                if knowledge != "noticed"
                else "it is told the env's map (nothing can be noticed on an env whose map does not change)"
            )
            if told
            else "map_changes='noticed': it keeps its belief and adapts to what its moves reveal (to a cell "
            "that opened only with reopen_after)"
        )
        warnings.warn(
            f"the loaded model believes a map that differs from its env's current map (version "
            f"{grid.map_version}) in {differ} cell{'s' if differ > 1 else ''}; {how}",
            stacklevel=3,
        )
        if told:
            _tell(model, adapter, grid)
    model.map_adapter = adapter if grid.schedule is not None else None
    model.map_belief = adapter_state(adapter)


def _tell(model: Any, adapter: MapAdapter, grid: Any) -> None:
    """Tell ``adapter`` the env's current map; seed the model's planning from the changed moves."""
    old_next = np.array(adapter.belief_next)
    adapter.told(model.q_table, grid.grid_map, version=int(grid.map_version))
    if model.planner is not None:
        told = told_change(old_next, GridTables.from_env(grid))
        replanning(model).after(model.q_table, adapter, *planning_shaping(model, model.shaping), told)
