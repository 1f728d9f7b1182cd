"""A grid env as the numba kernels see it: its move tables, start, goal and horizon as one named record."""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np


class GridTables(NamedTuple):
    """A deterministic grid env as the kernels see it (all ``(S, A)`` arrays are C-contiguous; a
    named tuple, so the numba kernels take it as one argument).

    :param next_state: int64 next state of each move (the same state when blocked).
    :param reward: the env's reward of each move (``−cost``, plus the goal bonus on moves into the goal).
    :param cost: the move's Euclidean length (what ``path_length`` sums).
    :param blocked: whether the move collides.
    :param start: the start state.
    :param goal: the goal state.
    :param max_steps: the env's truncation horizon.
    """

    next_state: np.ndarray
    reward: np.ndarray
    cost: np.ndarray
    blocked: np.ndarray
    start: int
    goal: int
    max_steps: int

    @classmethod
    def from_env(cls, grid: Any) -> GridTables:
        """The tables of a :class:`~sb3_iql.GridEnv` (its move tables, goal bonus and horizon)."""
        t = grid.tables
        into_goal = t.next_state == grid.goal_state
        reward = -t.cost + np.where(into_goal & ~t.blocked, grid.goal_reward, 0.0)
        return cls(
            np.ascontiguousarray(t.next_state, dtype=np.int64),
            np.ascontiguousarray(reward, dtype=np.float64),
            np.ascontiguousarray(t.cost, dtype=np.float64),
            np.ascontiguousarray(t.blocked, dtype=np.bool_),
            int(grid.start_state),
            int(grid.goal_state),
            int(grid.max_steps),
        )
