"""The named records PACO's two colonies take (:mod:`sb3_iql.engine.colony`, compiled, and
:mod:`sb3_iql.engine.colony_numpy`, the numpy reference): the map, the settings, and the state
a run carries from one call to the next. Named tuples of arrays and scalars, which numba takes as
kernel arguments; this module imports no numba, so the numpy reference and the search can build
them without loading it.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

#: ``ColonyParams.polish``: the codes of the polishes
POLISH_NONE, POLISH_SHORTCUT, POLISH_OCTILE = 0, 1, 2


class ColonyMap(NamedTuple):
    """The map as the ants see it: its move tables (``(S, A)``, C-contiguous) and endpoints."""

    next_state: np.ndarray  #: int64: where each move ends (the same state when blocked)
    cost: np.ndarray  #: float64: the move's Euclidean length
    blocked: np.ndarray  #: bool: the move collides (not an edge)
    eta_beta: np.ndarray  #: float64: η^β of eq. 4 for the move's destination (0 on blocked moves)
    n_cols: int
    start: int  #: the start state
    goal: int  #: the goal state


class ColonyParams(NamedTuple):
    """The colony's settings as numbers (:func:`sb3_iql.paco.search.run_paco` documents each)."""

    n_ants: int
    alpha: float
    deposit: float  #: the paper's Q
    lambda1: float
    lam: float
    rho_fixed: float  #: < 0: the dynamic ρ(t) of eq. 5
    tau0: float
    max_path_steps: int
    polish: int  #: POLISH_NONE, POLISH_SHORTCUT or POLISH_OCTILE
    window: int  #: look-ahead of the octile polish
    relinking: bool  #: splice the iteration's walks into its best path, and that into the best so far


class ColonyState(NamedTuple):
    """What a run carries between kernel calls and returns, written in place.

    ``best`` holds ``[best_length, best_moves]``; the best path is ``best_states[:moves + 1]`` /
    ``best_actions[:moves]``; the last four hold one entry per iteration.
    """

    tau: np.ndarray  #: (S, A) float64: the pheromone
    best: np.ndarray  #: (2,) float64
    best_states: np.ndarray  #: (S + 1,) int64
    best_actions: np.ndarray  #: (S + 1,) int64
    best_lengths: np.ndarray  #: the best length so far after each iteration
    mean_lengths: np.ndarray  #: the mean walk of each iteration's successful ants (nan if none)
    n_successful: np.ndarray  #: int64
    n_dead_ends: np.ndarray  #: int64

    @classmethod
    def empty(cls, n_states: int, n_actions: int, n_iterations: int) -> ColonyState:
        """A fresh state: no best path (length inf), every per-iteration entry unset."""
        return cls(
            tau=np.empty((n_states, n_actions)),
            best=np.array([np.inf, 0.0]),
            best_states=np.empty(n_states + 1, dtype=np.int64),
            best_actions=np.empty(n_states + 1, dtype=np.int64),
            best_lengths=np.full(n_iterations, np.inf),
            mean_lengths=np.full(n_iterations, np.nan),
            n_successful=np.zeros(n_iterations, dtype=np.int64),
            n_dead_ends=np.zeros(n_iterations, dtype=np.int64),
        )
