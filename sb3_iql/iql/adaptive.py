"""IQL on a map that changes: its ``map_changes`` option, for the step loop and the compiled engine.

``IQL(env, map_changes=...)`` on a :class:`~sb3_iql.GridEnv` with a schedule (docs/changing_maps.md):

``"auto"`` (default)
    ``"told"`` for a learner with a PACO warm start (IQL, variant b), ``"ignore"`` otherwise
    (plain Q-learning simply continues).
``"told"``
    At the first episode boundary on a new map version the learner is given the new map (as a
    robot's updated occupancy grid): it re-initialises what the change makes stale and re-runs PACO
    from its old pheromone (:class:`sb3_iql.changing.adapter.TellingAdapter`).
``"told-table"``
    The same without the PACO re-plan (the table rules alone).
``"noticed"``
    The learner is not told; it compares every transition with the map it started from and adapts
    to what the transitions reveal (:class:`sb3_iql.changing.adapter.NoticingAdapter`).
``"ignore"``
    Keep learning with the table as it is.

Whatever the setting, rewards and UCH shaping follow the transitions the env makes (potential
shaping depends only on the states a move joins), and the greedy check after an episode plays the
map that episode ran on.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_iql.changing.adapter import MapAdapter, NoticingAdapter, TellingAdapter
from sb3_iql.changing.stale import ValueBound
from sb3_iql.engine import GridTables
from sb3_iql.engine.changes import Replanning
from sb3_iql.engine.versions import VersionedTables

MAP_CHANGES = ("auto", "told", "told-table", "noticed", "ignore")


def check_map_changes(value: Any) -> None:
    if value not in MAP_CHANGES:
        raise ValueError(f"unknown map_changes {value!r}; valid: {', '.join(map(repr, MAP_CHANGES))}")


def knowledge_of(model: Any, warm: Any) -> str:
    """The knowledge setting of ``model``: ``"told"``, ``"told-table"``, ``"noticed"`` or ``"ignore"``."""
    from sb3_iql.iql.warm_start import BoundWarmStart, PACOWarmStart

    if model.map_changes == "auto":
        return "told" if isinstance(warm, PACOWarmStart | BoundWarmStart) else "ignore"
    return str(model.map_changes)


def value_bound(model: Any, grid: Any) -> ValueBound:
    """The learner's optimistic bound (as ``PACOWarmStart``'s optimistic mapping forms it)."""
    shaping = model.shaping
    raise_by: np.ndarray | None
    if shaping is None:
        raise_by = np.zeros(grid.tables.cost.shape[0])
    else:
        raise_by = shaping.value_raise() if hasattr(shaping, "value_raise") else None
    return ValueBound(float(model.gamma), float(grid.goal_reward), int(grid.connectivity), raise_by, model.q_init)


def versioned_tables(model: Any, grid: Any) -> VersionedTables:
    """Every version of ``grid``'s map as the engine sees it, with its shaping tables (the env's
    counts as they are now: call it after the env's reset)."""
    sched = grid.schedule
    tables, offsets, scales = [], [], []
    for v in range(sched.n_versions):
        env_v = grid.version_env(v)
        tables.append(GridTables.from_env(env_v))
        shaping = version_shaping(model, grid, v)
        if shaping is not None:
            offsets.append(np.ascontiguousarray(shaping.offset))
            scales.append(np.ascontiguousarray(shaping.scale))
    has = bool(offsets)
    return VersionedTables(
        tables, offsets if has else None, scales if has else None, sched.kind, [c.trigger[1] for c in sched.changes],
        int(grid.map_version), int(grid.episodes_done), int(grid.steps_done),
    )  # fmt: skip


def version_shaping(model: Any, grid: Any, v: int) -> Any:
    """The model's reward shaping on map version ``v`` (built once per model, env and version)."""
    cache = model.__dict__.setdefault("_version_shapings", {})
    key = (id(grid), v)
    if key not in cache:
        cache[key] = model.variant_on(grid.version_env(v)).shaping if model.shaping is not None else None
    return cache[key]


def new_adapter(
    model: Any, grid: Any, warm: Any, pheromone: np.ndarray | None, any_map: bool = False
) -> MapAdapter | None:
    """A fresh adapter for ``model`` on ``grid``, its strategy chosen here once: a
    :class:`~sb3_iql.changing.adapter.NoticingAdapter` (``"noticed"``) or a
    :class:`~sb3_iql.changing.adapter.TellingAdapter` (``"told"``, ``"told-table"``); None: ``"ignore"``,
    or a map without a schedule unless ``any_map``. ``pheromone``: the warm start's final pheromone (the
    first re-plan's start)."""
    from sb3_iql.iql.warm_start import PACOWarmStart

    knowledge = knowledge_of(model, warm)
    if (grid.schedule is None and not any_map) or knowledge == "ignore":
        return None
    belief, bound = grid.grid_map, value_bound(model, grid)
    versions = grid.schedule.versions if grid.schedule is not None else ()
    bonus = warm.bonus if isinstance(warm, PACOWarmStart) else 1e-3
    if knowledge == "noticed":
        reopen_after = getattr(model, "reopen_after", None)
        return NoticingAdapter(
            belief, bound, versions=versions, seed=model.seed, bonus=bonus, reopen_after=reopen_after
        )
    paco = dict(warm.paco_kwargs) if knowledge == "told" and isinstance(warm, PACOWarmStart) else None
    start = pheromone if paco is not None else None
    return TellingAdapter(
        belief, bound, versions=versions, paco_kwargs=paco, pheromone=start, seed=model.seed, bonus=bonus
    )


def make_adapter(model: Any, grid: Any, warm: Any) -> MapAdapter | None:
    """The model's adapter, kept across ``learn`` calls (``model.map_adapter``: its belief is what
    the table knows); the first one starts from the warm start's pheromone (``warm.built``)."""
    existing = model.map_adapter
    if existing is not None and grid.schedule is not None and existing.versions is grid.schedule.versions:
        return existing
    built = getattr(warm, "built", None)
    pheromone = None if built is None or built.detail is None else built.detail.pheromone
    adapter = new_adapter(model, grid, warm, pheromone)
    model.map_adapter = adapter
    return adapter


def _innermost(env: Any) -> Any:
    """The VecEnv under every VecEnvWrapper (a wrapper keeps its own, empty, ``reset_infos``)."""
    from stable_baselines3.common.vec_env import VecEnvWrapper

    while isinstance(env, VecEnvWrapper):
        env = env.venv
    return env


class StepLoopChanges:
    """What IQL's step loop does on an env with a schedule: each env's map version (from the VecEnv's
    ``reset_infos``), the shaping of the version each transition ran on, the greedy check's map, and
    the learner's adapter — in the order the compiled engine does it (transitions, then switches)."""

    def __init__(self, model: Any, grid: Any, warm: Any) -> None:
        self.model, self.grid = model, grid
        self.adapter = make_adapter(model, grid, warm)
        self.tables = [GridTables.from_env(grid.version_env(v)) for v in range(grid.schedule.n_versions)]
        self.venv = _innermost(model.env)
        self.env_version = [int(info.get("map_version", 0)) for info in self.venv.reset_infos]
        self.known = max(self.env_version)
        self.replanning = replanning(model)

    def shaping(self, i: int) -> Any:
        """The shaping of env ``i``'s current episode."""
        return version_shaping(self.model, self.grid, self.env_version[i])

    def greedy_map(self, info: dict[str, Any]) -> tuple[GridTables, Any]:
        """The tables and shaping of the map the finished episode (its ``info``) ran on."""
        v = int(info.get("map_version", 0))
        return self.tables[v], version_shaping(self.model, self.grid, v)

    def after_step(
        self, q: np.ndarray, states: list[int], actions: list[int], new_obs: Any, dones: list[bool], infos: list
    ) -> None:
        """After the step's updates: the transitions a ``"noticed"`` learner checks, then the switches, then a
        noticed learner's re-opening round (:class:`~sb3_iql.engine.changes.Replanning`'s reactions, as the
        compiled engine's :class:`~sb3_iql.engine.changes.MapChangeDriver` calls them)."""
        adapter, replanning = self.adapter, self.replanning
        if adapter is not None and adapter.detect:
            obs = np.asarray(new_obs).ravel().tolist()
            for i, (s, a) in enumerate(zip(states, actions, strict=True)):
                s2 = int(infos[i]["terminal_observation"]) if dones[i] else int(obs[i])
                if s2 != adapter.belief_next[s, a]:
                    replanning.detected(q, adapter, (s, a, s2), *self._planning_shaping(self.env_version[i]))
        if True in dones:
            reset_infos = self.venv.reset_infos
            for i, done in enumerate(dones):
                if done:
                    self.env_version[i] = int(reset_infos[i].get("map_version", self.env_version[i]))
            newest = max(self.env_version)
            if newest > self.known:
                if adapter is not None:
                    tables = (self.tables[self.known], self.tables[newest])
                    replanning.switched(q, adapter, self.known, newest, tables, *self._planning_shaping(newest))
                self.known = newest
            if adapter is not None and adapter.reopening:  # a noticed learner's re-opening round, as the engine
                adapter.episodes += sum(map(bool, dones))
                if adapter.round_due:
                    replanning.reopened(q, adapter, *self._planning_shaping(self.known))

    def _planning_shaping(self, version: int) -> tuple[Any, float]:
        """The shaping tables ``(offset, scale)`` of map ``version`` as the planning reads them (None: unshaped)
        and the μ of the next episode, as the compiled engine."""
        return planning_shaping(self.model, version_shaping(self.model, self.grid, version))


def replanning(model: Any) -> Replanning:
    """``model``'s reactions to a changing map (:class:`~sb3_iql.engine.changes.Replanning`)."""
    return Replanning(model.planner, model.gamma, float(model.planning_threshold), model.planner_kind == "exact")


def planning_shaping(model: Any, shaping: Any) -> tuple[Any, float]:
    """``shaping``'s tables ``(offset, scale)`` as the planning reads them (None: unshaped, or ``model`` unshaped)
    and its μ at ``model``'s next episode."""
    if model.shaping is None or shaping is None:
        return None, 0.0
    return (shaping.offset, shaping.scale), shaping.mu(model._episode_num)
