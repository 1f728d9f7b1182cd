"""What a learner knows of a map's moves, kept from one query (start and goal) of the map to the next.

The moves a learner has made — where each led, which collided — hold for any goal on the same map; only
its values depend on the goal. So when a model meets a new query of the map its table was learned on
(:meth:`IQL.set_env <sb3_iql.IQL.set_env>`, or :meth:`IQL.load <sb3_iql.IQL.load>` with an env), it:

* **same map, same goal** (a new start): keeps everything; its values still hold;
* **same map, new goal**: with ``keep_map_knowledge=True`` (the default) and a planning model, it keeps the
  model of the moves it made, re-labelled for the new goal (a move into the old goal is an ordinary move now,
  a move into the new goal terminates, rewards and shaping as the new query gives them), and its values start
  from the closed-form bound for the new goal (:func:`~sb3_iql.iql.warm_start.learner_bound`; no PACO run:
  what it knows of the map replaces what a colony would find); the first ``learn`` then makes them exact on
  the known moves at once (:func:`~sb3_iql.engine.exact.resync`). Without a planning model (a model-free
  learner) or with ``keep_map_knowledge=False`` it starts afresh: the table at ``q_init``, an empty model, its
  warm start run again at the next ``learn``;
* **another map** (the obstacle grid's digest differs): carries nothing — fresh table, empty model — and
  says so in one warning line.

Only the learner's own transitions carry over (and, on a map that changed while it learned, what it was
told of it); nothing of the env's tables beyond the reward of a move it made. Maps that change during
training keep their own mechanism (:mod:`sb3_iql.iql.belief`); this module leaves them alone. The query a
model's table is for is ``model.map_query``, saved with the model.
"""

from __future__ import annotations

import hashlib
import warnings
from typing import Any

import numpy as np

from sb3_iql.engine import GridTables
from sb3_iql.engine.sweeping import TERMINAL, UNKNOWN, SweepArrays, new_model, record


def map_digest(grid: np.ndarray, connectivity: int) -> str:
    """A digest of an obstacle grid (its shape, cells and move connectivity): equal digests, equal moves."""
    cells = np.ascontiguousarray(grid, dtype=np.uint8)
    h = hashlib.sha256(f"{cells.shape[0]}x{cells.shape[1]}/{connectivity}:".encode())
    h.update(cells.tobytes())
    return h.hexdigest()[:16]


def query_record(env: Any) -> dict[str, Any] | None:
    """``{"digest", "start", "goal"}`` of the query a grid env poses (None: not a grid env, or a map
    that changes during training)."""
    from sb3_iql.envs import unwrap_grid_env

    try:
        grid = unwrap_grid_env(env)
    except ValueError:
        return None
    if grid.schedule is not None:
        return None
    gm = grid.grid_map
    return {"digest": map_digest(gm.grid, grid.connectivity), "start": list(gm.start), "goal": list(gm.goal)}


def relabel(m: SweepArrays, old_goal: int, tables: GridTables, shaping: Any) -> int:
    """Re-label, in place, every move of the model ``m`` for a new goal on the same map: ``tables`` of the
    new query (its goal, and the reward of each move as the new query pays it), ``shaping`` its
    :class:`~sb3_iql.iql.uch.RewardShaping` (None: none). The values become unknown (the next
    :func:`~sb3_iql.engine.exact.resync` settles them). Returns the moves kept."""
    known = m.next != UNKNOWN
    m.reward[known] = np.float32(tables.reward[known])  # as the engines record a reward
    m.offset[known] = shaping.offset[known] if shaping is not None else 0.0
    m.scale[known] = shaping.scale[known] if shaping is not None else 0.0
    # a move into the old goal is an ordinary one now, a move into the new goal terminates (a few moves)
    for s, a in np.argwhere(m.next == TERMINAL).tolist():
        record(m, s, a, old_goal, m.reward[s, a], m.offset[s, a], m.scale[s, a])
    for s, a in np.argwhere(m.next == tables.goal).tolist():
        record(m, s, a, TERMINAL, m.reward[s, a], m.offset[s, a], m.scale[s, a])
    m.value[:] = np.nan
    return int(known.sum())


def on_new_query(model: Any) -> None:
    """Compare the query of ``model``'s env with the one its table is for, and keep, re-label or drop what
    it knows (module docstring). Called by ``set_env`` and ``load``."""
    new = query_record(model.env)
    old = getattr(model, "map_query", None)
    if new is None or old is None or getattr(model, "map_belief", None) is not None:
        model.map_query = new if old is None else old
        return
    if new == old:
        return
    other_map = new["digest"] != old["digest"]
    if other_map:
        warnings.warn(
            f"the model's table and map knowledge are for another map (digest {old['digest']}, the env's is "
            f"{new['digest']}): it starts afresh and carries nothing",
            stacklevel=3,
        )
    if other_map or new["goal"] != old["goal"]:
        _new_task(model, carry=not other_map and bool(model.keep_map_knowledge), old_goal=old["goal"])
    model.map_query = new


def _new_task(model: Any, carry: bool, old_goal: list[int]) -> None:
    """New values for the env's goal: with ``carry`` (and a planning model), the closed-form bound for the new
    goal now and the model re-labelled for it; else the table back at ``q_init``, the model emptied and the
    warm start run again at the next ``learn``. The convergence records are cleared either way."""
    from sb3_iql.envs import unwrap_grid_env
    from sb3_iql.iql.warm_start import learner_bound

    model.convergence = None
    grid = unwrap_grid_env(model.env)
    shaping = model.refresh_variant().shaping
    if carry and model.planner is not None:
        model.q_table[:] = learner_bound(model, grid, model.q_init)
        model.warm_started = True  # the bound is the start: no PACO run for a goal on a map it knows
        old = int(old_goal[0]) * grid.grid_map.n_cols + int(old_goal[1])
        relabel(model.planner, old, GridTables.from_env(grid), shaping)
        return
    model.q_table[:] = model.q_init
    model.warm_started = False
    if model.planner is not None:
        model.planner = new_model(*model.q_table.shape)
