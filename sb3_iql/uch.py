"""UCH reward shaping (paper §3.2, Tables 3–5): a schedule μ(t) and a choice of distance metric.

Two modes (DESIGN §2):

``"paper"``
    The step's distance term is replaced by the chosen metric and scaled by μ(t):
    ``r_uch = r + ℓ(s, a) − μ(t) · d_metric(s, a)``, where ``ℓ`` is the env's Euclidean cost of the
    attempted move (so any goal bonus stays) and ``d_metric`` the metric's length of that move. The
    paper's tables print ``−μ(t) r`` and ``ρ(t)`` for ``μ(t)``; we read them as ``μ(t)·(−d)``.
    A blocked move costs the attempted move's metric length, as the env charges it (the paper's
    distance between consecutive states would make collisions free). Note: a scaled metric step
    cost changes which path is optimal (Chebyshev prices a diagonal like a straight move).
``"potential"``
    Potential-based shaping (Ng et al., 1999), which leaves the optimal policy unchanged:
    ``r_uch = r + μ(t) (γ Φ(s') − Φ(s))`` with ``Φ(s) = −d_metric(s, goal)`` and ``Φ = 0`` after a
    terminal transition.

``μ(t) = μ0 / (π + π e^(−t))``, ``t`` the index of the episode (0 for the first).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

from sb3_iql.maps import GridMap

DISTANCES = ("euclidean", "chebyshev", "manhattan")
MODES = ("paper", "potential")


def check_distance(name: str) -> str:
    if name not in DISTANCES:
        raise ValueError(f"unknown distance {name!r}; valid: {', '.join(DISTANCES)}")
    return name


def metric(name: str, d_row: np.ndarray | float, d_col: np.ndarray | float) -> np.ndarray:
    """Length of the displacement ``(d_row, d_col)`` under ``name`` (vectorised)."""
    dr, dc = np.abs(np.asarray(d_row, dtype=np.float64)), np.abs(np.asarray(d_col, dtype=np.float64))
    check_distance(name)
    if name == "euclidean":
        return np.hypot(dr, dc)
    if name == "chebyshev":
        return np.maximum(dr, dc)
    return dr + dc


def mu_schedule(t: float, mu0: float) -> float:
    """Paper's ``μ(t) = μ0 / (π + π e^(−t))``."""
    return mu0 / (math.pi + math.pi * math.exp(-t))


class UCHShaping:
    """The shaping of one map, precomputed as tables; shared by the wrapper and :class:`~sb3_iql.IQL`.

    :param grid_map: the map (its goal defines the potential).
    :param moves: ``(n_actions, 2)`` (d_row, d_col) of the env's actions.
    :param distance: ``"euclidean"``, ``"chebyshev"`` or ``"manhattan"``.
    :param mu0: μ0 > 0.
    :param mode: ``"paper"`` or ``"potential"``.
    :param gamma: discount of the potential term (use the learner's γ).
    :param schedule: optional callable ``t -> μ`` replacing the paper's schedule.
    """

    def __init__(
        self,
        grid_map: GridMap,
        moves: np.ndarray,
        distance: str = "chebyshev",
        mu0: float = 0.016,
        mode: str = "paper",
        gamma: float = 0.99,
        schedule: Callable[[int], float] | None = None,
    ) -> None:
        check_distance(distance)
        if mode not in MODES:
            raise ValueError(f"unknown UCH mode {mode!r}; valid: {', '.join(MODES)}")
        if not (isinstance(mu0, int | float) and math.isfinite(mu0) and mu0 > 0):
            raise ValueError(f"mu0 must be a positive number, got {mu0!r}")
        if not 0.0 <= gamma <= 1.0:
            raise ValueError(f"gamma must be in [0, 1], got {gamma!r}")
        if schedule is not None and not callable(schedule):
            raise ValueError(f"schedule must be a callable t -> mu, got {schedule!r}")
        self.distance, self.mu0, self.mode, self.gamma = distance, float(mu0), mode, float(gamma)
        self.schedule = schedule
        moves = np.asarray(moves)
        step_metric = metric(distance, moves[:, 0], moves[:, 1])
        step_euclid = np.hypot(moves[:, 0], moves[:, 1]).astype(np.float64)
        #: per action: ℓ(a) − μ-free metric length, so paper mode is r + ℓ(a) − μ·d(a)
        self.step_euclid: list[float] = step_euclid.tolist()
        self.step_metric: list[float] = step_metric.tolist()
        rows, cols = np.divmod(np.arange(grid_map.n_states), grid_map.n_cols)
        gr, gc = grid_map.goal
        #: Φ(s) = −d_metric(s, goal) per state
        self.potential: list[float] = (-metric(distance, rows - gr, cols - gc)).tolist()

    def mu(self, t: int) -> float:
        """μ at episode ``t``."""
        return float(self.schedule(t)) if self.schedule is not None else mu_schedule(t, self.mu0)

    def shape(self, reward: float, s: int, a: int, s2: int, terminated: bool, mu: float) -> float:
        """The shaped reward of one transition ``(s, a, r, s2)``; ``mu`` from :meth:`mu`."""
        if self.mode == "paper":
            return reward + self.step_euclid[a] - mu * self.step_metric[a]
        phi_next = 0.0 if terminated else self.potential[s2]
        return reward + mu * (self.gamma * phi_next - self.potential[s])

    def get_state(self) -> dict[str, Any]:
        return {"distance": self.distance, "mu0": self.mu0, "mode": self.mode, "gamma": self.gamma}


class UCHRewardWrapper(gym.Wrapper):
    """UCH reward shaping of a grid env for any algorithm (DQN, PPO, ...).

    Wrap it *outside* ``Monitor`` (``UCHRewardWrapper(Monitor(env))``) so that Monitor, SB3's
    ``rollout/ep_rew_mean`` and every metric see the unshaped reward; the unshaped reward of each
    step is also in ``info["unshaped_reward"]``. :class:`~sb3_iql.IQL` with ``reward_shaping="uch"``
    applies the same shaping inside its update instead, for any VecEnv.

    :param env: an env whose unwrapped core is a :class:`~sb3_iql.GridEnv`.
    :param distance: ``"euclidean"``, ``"chebyshev"`` (paper's choice) or ``"manhattan"``.
    :param mu0: μ0 (paper: 0.016).
    :param mode: ``"paper"`` or ``"potential"``.
    :param gamma: discount used in the potential term (use the learner's γ).
    :param schedule: optional callable ``t -> μ`` (``t`` = episode index) replacing the paper's.
    """

    def __init__(
        self,
        env: gym.Env,
        distance: str = "chebyshev",
        mu0: float = 0.016,
        mode: str = "paper",
        gamma: float = 0.99,
        schedule: Callable[[int], float] | None = None,
    ) -> None:
        super().__init__(env)
        from sb3_iql.envs import unwrap_grid_env

        grid = unwrap_grid_env(env)
        self.shaping = UCHShaping(grid.grid_map, grid.tables.moves, distance, mu0, mode, gamma, schedule)
        self.episode = -1
        self._mu = self.shaping.mu(0)
        self._state = grid.start_state

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        self.episode += 1
        self._mu = self.shaping.mu(self.episode)
        self._state = int(obs)
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        shaped = self.shaping.shape(float(reward), self._state, int(action), int(obs), terminated, self._mu)
        self._state = int(obs)
        info["unshaped_reward"] = float(reward)
        return obs, shaped, terminated, truncated, info
