"""Q-table warm starts as SB3 callbacks: the base class and PACO's (paper §3.1, Steps 6–7)."""

from __future__ import annotations

import time
from abc import abstractmethod
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from sb3_iql.envs import GridEnv, unwrap_grid_env


class QTableWarmStart(BaseCallback):
    """Write an initial Q-table into a tabular model when its training starts, once.

    Subclasses implement :meth:`initial_table`. The table is written at the first
    ``on_training_start`` of a model that has not been warm-started yet (``model._warm_started``,
    which ``save``/``load`` keep), so continued training never overwrites what was learned.
    """

    def __init__(self, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.table: np.ndarray | None = None
        #: values logged at training start (``prefix/key``), set by :meth:`initial_table`
        self.log_values: dict[str, float] = {}

    @abstractmethod
    def initial_table(self, grid: GridEnv, q_table: np.ndarray, seed: int | None) -> np.ndarray:
        """The ``(n_states, n_actions)`` table to start from (``q_table`` is the current one)."""

    def _on_training_start(self) -> None:
        if getattr(self.model, "_warm_started", False):
            return
        q_table = getattr(self.model, "q_table", None)
        if q_table is None:
            raise ValueError(f"{type(self).__name__} needs a tabular model with a q_table (sb3_iql.IQL)")
        grid = unwrap_grid_env(self.training_env)
        table = np.asarray(self.initial_table(grid, q_table.copy(), self.model.seed), dtype=np.float64)
        if table.shape != q_table.shape:
            raise ValueError(f"initial table has shape {table.shape}, the model's is {q_table.shape}")
        q_table[:] = table
        self.table = table
        self.model._warm_started = True  # type: ignore[attr-defined]
        for key, value in self.log_values.items():
            self.logger.record(key, value)

    def _on_step(self) -> bool:
        return True

    def _on_training_end(self) -> None:
        self.locals, self.globals = {}, {}  # SB3's save writes str() of every attribute

    def __getstate__(self) -> dict[str, Any]:
        """Saved with the model (it is an IQL argument): without the model, env and frames it saw."""
        state = self.__dict__.copy()
        state.update(model=None, training_env=None, parent=None, locals={}, globals={}, table=None)
        return state


class PACOWarmStart(QTableWarmStart):
    """Initialise the Q-table from a PACO ant-colony search (:func:`sb3_iql.paco.run_paco`).

    With ``τ`` the final pheromone on each (state, action) edge, ``τ̂ = τ / max τ`` (over all edges)
    and ``P`` the edges of PACO's best path, the default ``mapping="penalty"`` writes::

        Q0(s, a) = q_init                                   for (s, a) in P
        Q0(s, a) = q_init − scale · (1 − min(τ̂(s, a), 1 − 1e-6))   otherwise

    so edges the colony used often start close to ``q_init`` and edges it never used start
    ``scale`` below it (``scale=None``: PACO's best path length, the cost scale of the map). The
    best path's edges are the unique maxima of their states, so the greedy policy of the written
    table follows PACO's best path from the start to the goal. ``mapping="bonus"`` is the literal
    reading "raise Q in proportion to the pheromone": ``Q0 = q_init + scale · τ̂`` plus ``scale``
    on ``P``. It keeps every entry at least as optimistic as ``q_init`` and so removes no
    exploration (docs/variants.md measures both).

    :param scale: depth of the penalty (or height of the bonus); None = PACO's best length.
    :param mapping: ``"penalty"`` or ``"bonus"``.
    :param verbose: verbosity.
    :param paco_kwargs: arguments of :func:`~sb3_iql.paco.run_paco` (``n_ants``, ``n_iterations``,
        ``alpha``, ``beta``, ...); its ``seed`` is the model's.
    """

    def __init__(
        self, scale: float | None = None, mapping: str = "penalty", verbose: int = 0, **paco_kwargs: Any
    ) -> None:
        super().__init__(verbose)
        if scale is not None and not (isinstance(scale, int | float) and np.isfinite(scale) and scale > 0):
            raise ValueError(f"scale must be a positive number or None, got {scale!r}")
        if mapping not in MAPPINGS:
            raise ValueError(f"unknown mapping {mapping!r}; valid: {', '.join(MAPPINGS)}")
        if "seed" in paco_kwargs:
            raise ValueError("PACOWarmStart takes the model's seed; do not pass seed=")
        from sb3_iql.paco import check_paco_args

        check_paco_args(**paco_kwargs)
        self.scale = scale
        self.mapping = mapping
        self.paco_kwargs = paco_kwargs
        self.result: Any = None

    def __getstate__(self) -> dict[str, Any]:
        state = super().__getstate__()
        state["result"] = None
        return state

    def initial_table(self, grid: GridEnv, q_table: np.ndarray, seed: int | None) -> np.ndarray:
        from sb3_iql.paco import run_paco

        t0 = time.perf_counter()
        result = run_paco(grid.grid_map, seed=seed, connectivity=grid.connectivity, **self.paco_kwargs)
        seconds = time.perf_counter() - t0
        if not result.best_path:
            raise ValueError(f"PACO found no path on {grid.grid_map.name}; raise n_ants or n_iterations")
        self.result = result
        q_init = float(getattr(self.model, "q_init", 0.0))
        scale = result.best_length if self.scale is None else self.scale
        states = [grid.grid_map.to_state(cell) for cell in result.best_path]
        table = pheromone_to_q(result.pheromone, states, result.best_actions, q_init, scale, self.mapping)
        self.log_values = {
            "paco/best_length": result.best_length,
            "paco/optimal_length": grid.optimal_length,
            "paco/iterations": result.iterations,
            "paco/seconds": seconds,
        }
        if self.verbose >= 1:
            print(f"PACO: best length {result.best_length:.4f} (optimal {grid.optimal_length:.4f}) in {seconds:.2f} s")
        return table


MAPPINGS = ("penalty", "bonus")


def pheromone_to_q(
    pheromone: np.ndarray,
    path_states: list[int],
    path_actions: list[int],
    q_init: float,
    scale: float,
    mapping: str = "penalty",
) -> np.ndarray:
    """The pheromone → Q mapping documented in :class:`PACOWarmStart` (pure numpy)."""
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
