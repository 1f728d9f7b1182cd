"""Q-table warm starts as SB3 callbacks: the base class and PACO's (paper §3.1, Steps 6–7)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from sb3_iql.envs import GridEnv, unwrap_grid_env


@dataclass
class WarmTable:
    """What a warm start computes for one learner: the table and its costs (``paco_seconds``, ...)."""

    table: np.ndarray
    stats: dict[str, float] = field(default_factory=dict)
    #: what the search behind it returned (PACO: its :class:`~sb3_iql.paco.search.PACOResult`)
    detail: Any = None

    def __repr__(self) -> str:  # SB3's save writes str() of every callback attribute: keep it short
        return f"WarmTable(table={self.table.shape}, stats={self.stats})"


class QTableWarmStart(BaseCallback):
    """Write an initial Q-table into a tabular model when its training starts, once.

    Subclasses implement :meth:`build` (or :meth:`initial_table`). The table is written at the first
    ``on_training_start`` of a model that has not been warm-started yet (``model.warm_started``,
    which ``save``/``load`` keep), so continued training never overwrites what was learned.
    """

    def __init__(self, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.table: np.ndarray | None = None
        #: values logged at training start (``prefix/key``): the last build's stats
        self.log_values: dict[str, float] = {}
        #: what the last warm start of a model (at its training start) built
        self.built: WarmTable | None = None

    def build(self, grid: GridEnv, q_table: np.ndarray, seed: int | None) -> WarmTable:
        """The table to start from and what it cost. Subclasses override it without changing the
        callback's own state, which makes it thread-safe (:func:`sb3_iql.iql.many_seeds.run_batch` builds several
        learners' tables at once); this default calls :meth:`initial_table` and reads
        :attr:`log_values` after it, which is not."""
        table = np.asarray(self.initial_table(grid, q_table, seed), dtype=np.float64)
        return WarmTable(table, dict(self.log_values))

    def initial_table(self, grid: GridEnv, q_table: np.ndarray, seed: int | None) -> np.ndarray:
        """The ``(n_states, n_actions)`` table to start from (``q_table`` is the current one)."""
        raise NotImplementedError(f"{type(self).__name__} must implement build() or initial_table()")

    def _on_training_start(self) -> None:
        if getattr(self.model, "warm_started", False):
            return
        q_table = getattr(self.model, "q_table", None)
        if q_table is None:
            raise ValueError(f"{type(self).__name__} needs a tabular model with a q_table (sb3_iql.IQL)")
        grid = unwrap_grid_env(self.training_env)
        built = self.build(grid, q_table.copy(), self.model.seed)
        table = np.asarray(built.table, dtype=np.float64)
        if table.shape != q_table.shape:
            raise ValueError(f"initial table has shape {table.shape}, the model's is {q_table.shape}")
        q_table[:] = table
        self.table = table
        self.built = built
        self.log_values = dict(built.stats)
        self.model.warm_started = True  # type: ignore[attr-defined]
        for key, value in self.log_values.items():
            self.logger.record(key, value)

    def _on_step(self) -> bool:
        return True

    def _on_training_end(self) -> None:
        self.locals, self.globals = {}, {}  # SB3's save writes str() of every attribute

    def __getstate__(self) -> dict[str, Any]:
        """Saved with the model (it is an IQL argument): without the model, env and frames it saw."""
        state = self.__dict__.copy()
        state.update(model=None, training_env=None, parent=None, locals={}, globals={}, table=None, built=None)
        return state


class PACOWarmStart(QTableWarmStart):
    """Initialise the Q-table from a PACO ant-colony search (:func:`sb3_iql.paco.search.run_paco`).

    PACO returns the pheromone ``τ`` on every (state, action) edge and its best path ``P``. Write
    ``τ̂ = τ / max τ`` and ``q_init`` for the model's constant initial value.

    ``mapping="optimistic"`` (the default) **informs without locking**: every entry starts at an
    optimistic bound of its true value, and PACO's best path is made the greedy path::

        U(s, a)  = the closed-form upper bound of Q*(s, a) (sb3_iql.grid.bounds: octile distance to the
                   goal, discounted), in the learner's own value space: + μ_max · d(s) under UCH's
                   potential shaping (its values are raised by μ d(s)); q_init under any other
                   shaping, for which no closed form exists
        Q0(s, a) = U(s, a) + 1e-9 · τ̂(s, a)                  off P (ties break towards the pheromone)
        Q0(s, a) = max_b Q0(s, b) + bonus                     for (s, a) on P

    Every entry is at least its true value, and Q-learning keeps it so on deterministic moves, so an
    edge that could lie on a shorter path than PACO's is tried as soon as the values along PACO's
    path fall below its bound: learning can leave a suboptimal PACO path and find the optimum. The
    first episode follows PACO's path exactly. Inputs are PACO's output and closed-form distances
    only; an exact planner's cost-to-go is never used.

    What makes this mapping fast is the bound ``U``, not PACO: :class:`BoundWarmStart` writes ``U``
    alone, without running the colony, and reaches the optimum in the same env steps within a few
    per cent (docs/variants.md, the ablation table); the pheromone only breaks ties and ``P`` only
    sets the first episode.

    ``mapping="colony"`` is ``"optimistic"`` with a tighter ``U``: its distance is the shortest
    path under the free-space assumption (:func:`~sb3_iql.grid.bounds.free_space_distance`) over the
    walls the colony saw — the moves of every cell an ant stood on (:func:`colony_cells`) — and
    the octile distance's "no walls" elsewhere. Still admissible (never below a true value). It
    is a shortest-path computation, but over the colony's partial map (what PACO's walks saw),
    never over the true map; where the ants stood on every cell it is exact.
    ``mapping="path"`` is PACO's path alone, without the bound: ``q_init`` everywhere and ``P``
    raised ``bonus`` above it (for the ablation; with ``q_init = 0`` it is plain Q-learning after
    the first episode).

    ``mapping="penalty"`` (the first version's default) writes ``q_init`` on ``P`` and
    ``q_init − scale · (1 − min(τ̂, 1 − 1e-6))`` elsewhere: edges the colony avoided start *below*
    their true value, so with ε = 0 the learner replays PACO's path and never leaves it (a lock:
    d = 1 measures PACO, not learning). ``mapping="bonus"`` is our *reading* of Steps 6–7 (§3.1),
    which say only "the best solution found is output as the initial value of the Q table" and "The
    initial utility value of the ant taking different actions in each state is the IQL algorithm's
    initial value": we take an edge's pheromone as the ants' utility of that action, so
    ``Q0 = q_init + scale · τ̂``, plus ``scale`` on ``P``. The paper gives no formula; its only
    "proportional" is the ants' choice, "the probability of choosing a path is proportional to the
    pheromone concentration on that path" (§3.1, before eq. 4).

    :param scale: depth of the penalty / height of the bonus; None = PACO's best length.
    :param mapping: ``"optimistic"``, ``"colony"``, ``"path"``, ``"penalty"`` or ``"bonus"``.
    :param bonus: how far ``"optimistic"`` raises PACO's path above the best other action of its states.
    :param verbose: verbosity.
    :param paco_kwargs: arguments of :func:`~sb3_iql.paco.search.run_paco` (``n_ants``, ``n_iterations``,
        ``alpha``, ``beta``, ...); its ``seed`` is the model's.
    """

    def __init__(
        self,
        scale: float | None = None,
        mapping: str = "optimistic",
        bonus: float = 1e-3,
        verbose: int = 0,
        **paco_kwargs: Any,
    ) -> None:
        super().__init__(verbose)
        for name, value in (("scale", scale), ("bonus", bonus)):
            if value is not None and not (isinstance(value, int | float) and np.isfinite(value) and value > 0):
                what = "a positive number or None" if name == "scale" else "a positive number"
                raise ValueError(f"{name} must be {what}, got {value!r}")
        if mapping not in MAPPINGS:
            raise ValueError(f"unknown mapping {mapping!r}; valid: {', '.join(MAPPINGS)}")
        if "seed" in paco_kwargs:
            raise ValueError("PACOWarmStart takes the model's seed; do not pass seed=")
        from sb3_iql.paco.search import check_paco_args

        check_paco_args(**paco_kwargs)
        self.scale = scale
        self.mapping = mapping
        self.bonus = float(bonus)
        self.paco_kwargs = paco_kwargs

    @property
    def result(self) -> Any:
        """The :class:`~sb3_iql.paco.search.PACOResult` of the last warm start at a model's training start."""
        return None if self.built is None else self.built.detail

    def build(self, grid: GridEnv, q_table: np.ndarray, seed: int | None) -> WarmTable:
        from sb3_iql.paco.search import run_paco

        t0 = time.perf_counter()
        kwargs = dict(self.paco_kwargs)
        kwargs.setdefault("progress", bool(getattr(self.model, "_progress_bar", False)))  # as learn(progress_bar=)
        result = run_paco(grid.grid_map, seed=seed, connectivity=grid.connectivity, **kwargs)
        seconds = time.perf_counter() - t0
        if not result.best_path:
            raise ValueError(f"PACO found no path on {grid.grid_map.name}; raise n_ants or n_iterations")
        q_init = float(getattr(self.model, "q_init", 0.0))
        states = [grid.grid_map.to_state(cell) for cell in result.best_path]
        if self.mapping in ("optimistic", "colony"):
            seen = colony_cells(result.pheromone, grid.tables) if self.mapping == "colony" else None
            bound = learner_bound(self.model, grid, q_init, seen)
            table = optimistic_table(result.pheromone, states, result.best_actions, bound, self.bonus)
        elif self.mapping == "path":
            flat = np.full(grid.tables.cost.shape, q_init)
            table = optimistic_table(np.zeros_like(flat), states, result.best_actions, flat, self.bonus)
        else:
            scale = result.best_length if self.scale is None else self.scale
            table = pheromone_to_q(result.pheromone, states, result.best_actions, q_init, scale, self.mapping)
        stats = {
            "paco/best_length": result.best_length,
            "paco/optimal_length": grid.optimal_length,
            "paco/iterations": float(result.iterations),
            "paco/seconds": seconds,
            "paco/ant_steps": float(result.ant_steps),
        }
        if self.verbose >= 1:
            print(f"PACO: best length {result.best_length:.4f} (optimal {grid.optimal_length:.4f}) in {seconds:.2f} s")
        return WarmTable(table, stats, result)

    def initial_table(self, grid: GridEnv, q_table: np.ndarray, seed: int | None) -> np.ndarray:
        return self.build(grid, q_table, seed).table


def learner_bound(model: Any, grid: GridEnv, q_init: float, seen: np.ndarray | None = None) -> np.ndarray:
    """The optimistic bound of every entry in ``model``'s value space (see :class:`PACOWarmStart`):
    :func:`~sb3_iql.grid.bounds.q_upper_bound`, raised by the shaping's :meth:`value_raise`; ``q_init``
    everywhere under a shaping without one (paper-mode UCH).

    :param seen: ``(S,)`` cells whose moves are known (:func:`colony_cells`): the bound's distance is
        then :func:`~sb3_iql.grid.bounds.free_space_distance` instead of the octile distance.
    """
    from sb3_iql.grid.bounds import free_space_distance, q_upper_bound

    shaping = getattr(model, "shaping", None)
    gamma = float(getattr(model, "gamma", 0.99))
    raise_by = None if shaping is None else (shaping.value_raise() if hasattr(shaping, "value_raise") else None)
    if shaping is not None and raise_by is None:
        return np.full(grid.tables.cost.shape, q_init)
    gm = grid.grid_map
    distance = None if seen is None else free_space_distance(gm, grid.tables, seen)
    bound = q_upper_bound(gm, grid.tables, gamma, grid.goal_reward, grid.connectivity, distance)
    return bound if raise_by is None else bound + raise_by[:, None]


def colony_cells(pheromone: np.ndarray, tables: Any) -> np.ndarray:
    """``(S,)`` bool: the cells some ant of the colony stood on, read from the pheromone — a legal
    edge above the evaporated-only level (the least positive τ) received a deposit (eq. 6), so an ant
    walked it: both its cells were stood on, and an ant standing on a cell sees its legal moves."""
    tau = np.asarray(pheromone, dtype=np.float64)
    seen = np.zeros(tau.shape[0], dtype=bool)
    positive = tau[tau > 0]
    if positive.size == 0:
        return seen
    src, act = np.nonzero(tau > positive.min() * (1.0 + 1e-9))
    seen[src] = True
    seen[np.asarray(tables.next_state)[src, act]] = True
    return seen


class BoundWarmStart(QTableWarmStart):
    """The closed-form bound alone, no PACO run: every entry starts at the optimistic upper bound of
    its true value (:func:`~sb3_iql.grid.bounds.q_upper_bound`, the octile distance to the goal; raised
    by ``μ d(s)`` under potential UCH), as an LRTA*/RTDP-style learner starts from an admissible
    heuristic. ``IQL(warm_start="bound")``. Needs a shaping with a closed-form raise (none, or
    potential-mode UCH).

    :param verbose: verbosity.
    """

    def build(self, grid: GridEnv, q_table: np.ndarray, seed: int | None) -> WarmTable:
        t0 = time.perf_counter()
        shaping = getattr(self.model, "shaping", None)
        if shaping is not None and (not hasattr(shaping, "value_raise") or shaping.value_raise() is None):
            raise ValueError("warm_start='bound' has no closed form under this shaping (paper-mode UCH)")
        table = learner_bound(self.model, grid, float(getattr(self.model, "q_init", 0.0)))
        return WarmTable(table, {"bound/seconds": time.perf_counter() - t0})


def admissible_start(warm: Any, shaping: Any, q_init: float, env: Any, gamma: float) -> bool:
    """Whether a learner's initial table is at or above every true value (admissible, as an A*
    heuristic): the bound (:class:`BoundWarmStart`), PACO's ``"optimistic"`` and ``"colony"`` mappings under
    a shaping with a closed-form raise, or no warm start and no shaping with ``q_init`` at least the
    env's bound on any return (:func:`~sb3_iql.iql.variants.optimistic_q_init`). Anything else: False."""
    from sb3_iql.iql.variants import optimistic_q_init

    closed_form = shaping is None or shaping.value_raise() is not None
    if isinstance(warm, BoundWarmStart):
        return closed_form
    if isinstance(warm, PACOWarmStart):
        return closed_form and warm.mapping in ("optimistic", "colony")
    if warm is None and shaping is None:
        try:
            return q_init >= optimistic_q_init(env, gamma)
        except ValueError:
            return False
    return False


MAPPINGS = ("optimistic", "colony", "path", "penalty", "bonus")
#: weight of the pheromone in the "optimistic" mapping: it only orders otherwise equal bounds
PHEROMONE_TIE_BREAK = 1e-9


def optimistic_table(
    pheromone: np.ndarray, path_states: list[int], path_actions: list[int], bound: np.ndarray, bonus: float
) -> np.ndarray:
    """The ``"optimistic"`` mapping of :class:`PACOWarmStart` (pure numpy): ``bound`` plus a pheromone
    tie-break everywhere, and PACO's path raised ``bonus`` above the best other action of its states."""
    tau = np.asarray(pheromone, dtype=np.float64)
    peak = float(tau.max())
    norm = tau / peak if peak > 0 else np.zeros_like(tau)
    table = np.asarray(bound, dtype=np.float64) + PHEROMONE_TIE_BREAK * norm
    s = np.asarray(path_states[: len(path_actions)], dtype=np.int64)
    a = np.asarray(path_actions, dtype=np.int64)
    table[s, a] = table[s].max(axis=1) + bonus
    return table


def pheromone_to_q(
    pheromone: np.ndarray,
    path_states: list[int],
    path_actions: list[int],
    q_init: float,
    scale: float,
    mapping: str = "penalty",
) -> np.ndarray:
    """The ``"penalty"`` and ``"bonus"`` mappings documented in :class:`PACOWarmStart` (pure numpy)."""
    tau = np.asarray(pheromone, dtype=np.float64)
    peak = float(tau.max())
    norm = tau / peak if peak > 0 else np.zeros_like(tau)
    s = np.asarray(path_states[: len(path_actions)], dtype=np.int64)
    a = np.asarray(path_actions, dtype=np.int64)
    if mapping == "bonus":
        table = q_init + scale * norm
        table[s, a] += scale
        return table
    norm = np.minimum(norm, 1.0 - 1e-6)
    norm[s, a] = 1.0
    return q_init - scale * (1.0 - norm)
