"""UCH reward shaping (paper §3.2, Tables 3–5): a schedule μ(t) and a choice of distance metric.

Two modes (the readings of Tables 3–5 are argued in docs/paper.md):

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
    ``r_uch = r + μ (γ Φ(s') − Φ(s))`` with ``Φ(s) = −d_metric(s, goal)`` and ``Φ = 0`` after a
    terminal transition, and a **constant** ``μ = μ0 / π`` (the limit of the paper's schedule; 1 with
    the default μ0 = π).

The paper's schedule ``μ(t) = μ0 / (π + π e^(−t))``, ``t`` the index of the episode (0 for the first),
scales the paper mode. Potential mode does not use it: shaping with any constant μ leaves every
optimal action unchanged, and a μ that grows during training breaks what IQL's warm start relies on
— an entry updated while μ was small ends below its true value once μ has grown (measured with
IQL's defaults after 200,000 steps: 17 entries of a random 30×30 map's table and 6 of a 64×64 one
below their true value, by up to 0.07 and 0.16; none with a constant μ), so the settled rule's
certificate (:mod:`sb3_iql.common.metrics`) would not hold.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

from sb3_iql.engine.rules import shaped_reward
from sb3_iql.grid.maps import GridMap
from sb3_iql.grid.moves import Transitions

DISTANCES = ("euclidean", "chebyshev", "manhattan")
MODES = ("paper", "potential")
#: μ0 when none is given: the paper's 0.016 in "paper" mode; π in "potential" mode, so that
#: μ = μ0 / π = 1 and the potential is the full distance to the goal.
DEFAULT_MU0 = {"paper": 0.016, "potential": math.pi}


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


class RewardShaping:
    """Additive shaping of a deterministic grid env, as two ``(S, A)`` tables and a schedule::

        r' = r + offset[s, a] + μ(t) · scale[s, a]        (t = episode index)

    Any shaping that depends on the transition ``(s, a) → s'`` and the episode (UCH, and the
    literature baselines' rewards) fits this form, because the grid's transitions are
    deterministic. :class:`~sb3_iql.IQL` (``reward_shaping=``), its compiled engine and
    :class:`UCHRewardWrapper` all apply it through :meth:`shape`.

    :param offset: ``(n_states, n_actions)`` constant term.
    :param scale: ``(n_states, n_actions)`` term multiplied by ``μ(t)``.
    :param schedule: ``t -> μ(t)``.
    """

    def __init__(self, offset: np.ndarray, scale: np.ndarray, schedule: Callable[[int], float]) -> None:
        offset = np.ascontiguousarray(offset, dtype=np.float64)
        scale = np.ascontiguousarray(scale, dtype=np.float64)
        if offset.shape != scale.shape or offset.ndim != 2:
            raise ValueError(
                f"offset and scale must be (n_states, n_actions) arrays, got {offset.shape}, {scale.shape}"
            )
        if not callable(schedule):
            raise ValueError(f"schedule must be a callable t -> mu, got {schedule!r}")
        self.offset, self.scale, self.schedule = offset, scale, schedule
        self._rows: tuple[list[list[float]], list[list[float]]] | None = None  # for shape(), built on first use

    def mu(self, t: int) -> float:
        """μ at episode ``t``."""
        return float(self.schedule(t))

    def value_raise(self) -> np.ndarray | None:
        """``(S,)``: the most this shaping raises any optimal value of a state above the unshaped one,
        for every episode's μ, or None where no closed form is known (the default)."""
        return None

    @property
    def constant_weight(self) -> bool:
        """Whether μ is the same in every episode (then the exact planner applies at γ = 1); False
        where the schedule is not known to be constant (the default)."""
        return False

    def shape(self, reward: float, s: int, a: int, mu: float) -> float:
        """The shaped reward of taking action ``a`` in state ``s``; ``mu`` from :meth:`mu`."""
        if self._rows is None:  # Python lists: a step of SB3's loop reads them ~10× faster than the arrays
            self._rows = self.offset.tolist(), self.scale.tolist()
        offset, scale = self._rows
        return shaped_reward(reward, offset[s][a], scale[s][a], mu)


class UCHShaping(RewardShaping):
    """UCH of one map (see the module docstring), as :class:`RewardShaping` tables.

    ``"paper"``: ``offset = ℓ(a)``, ``scale = −d_metric(a)``; ``"potential"``: ``offset = 0``,
    ``scale = γ Φ(s') − Φ(s)`` with ``Φ(goal) = 0``.

    :param grid_map: the map (its goal defines the potential).
    :param transitions: the env's :class:`~sb3_iql.grid.moves.Transitions` tables.
    :param distance: ``"euclidean"``, ``"chebyshev"`` or ``"manhattan"``.
    :param mu0: μ0 > 0.
    :param mode: ``"paper"`` or ``"potential"``.
    :param gamma: discount of the potential term (use the learner's γ).
    :param schedule: optional callable ``t -> μ`` replacing the paper's schedule.
    """

    def __init__(
        self,
        grid_map: GridMap,
        transitions: Transitions,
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
        self._custom_schedule = schedule is not None
        moves = transitions.moves
        n_states = transitions.next_state.shape[0]
        if mode == "paper":
            step_metric = metric(distance, moves[:, 0], moves[:, 1])
            step_euclid = np.hypot(moves[:, 0], moves[:, 1]).astype(np.float64)
            offset = np.broadcast_to(step_euclid, transitions.cost.shape)
            scale = np.broadcast_to(-step_metric, transitions.cost.shape)
        else:
            rows, cols = np.divmod(np.arange(n_states), grid_map.n_cols)
            gr, gc = grid_map.goal
            #: Φ(s) = −d_metric(s, goal) per state (0 at the goal)
            self.potential = -metric(distance, rows - gr, cols - gc)
            offset = np.zeros(transitions.cost.shape)
            scale = self.gamma * self.potential[transitions.next_state] - self.potential[:, None]
        if schedule is None:  # paper mode: the paper's μ(t); potential mode: its limit, constant
            mu_inf = self.mu0 / math.pi
            schedule = (lambda t: mu_schedule(t, self.mu0)) if mode == "paper" else (lambda t: mu_inf)
        super().__init__(offset, scale, schedule)

    def mu_array(self, t: np.ndarray) -> np.ndarray:
        """μ(t) for an array of episode indices, exactly as :meth:`mu` (μ is constant from t = 64 on,
        where π e^(−t) is below half an ulp of π)."""
        t = np.asarray(t, dtype=np.int64)
        if self._custom_schedule:
            return np.array([self.mu(int(x)) for x in t.ravel()]).reshape(t.shape)
        if self.mode == "potential":
            return np.full(t.shape, self.mu0 / math.pi)
        early = np.array([self.mu(k) for k in range(64)])
        return np.where(t < 64, early[np.minimum(t, 63)], self.mu0 / math.pi)

    def value_raise(self) -> np.ndarray | None:
        """Potential mode: shaping adds ``μ (γ Φ(s') − Φ(s))`` per step, so an optimal value rises by
        ``−μ Φ(s) = μ d(s)`` (telescoping; Φ = 0 after the goal), ``μ = μ0/π``. Paper mode and custom
        schedules: None (no closed form, and a changing μ does not keep the values optimistic)."""
        if self.mode != "potential":
            return None
        if self._custom_schedule:
            return None
        return -(self.mu0 / math.pi) * self.potential

    @property
    def constant_weight(self) -> bool:
        """Potential mode with its own schedule: μ = μ0/π in every episode."""
        return self.mode == "potential" and not self._custom_schedule


class UCHRewardWrapper(gym.Wrapper):
    """UCH reward shaping of a grid env for any algorithm (DQN, PPO, ...).

    Wrap it *outside* ``Monitor`` (``UCHRewardWrapper(Monitor(env))``) so that Monitor, SB3's
    ``rollout/ep_rew_mean`` and every metric see the unshaped reward; the unshaped reward of each
    step is also in ``info["unshaped_reward"]``. :class:`~sb3_iql.IQL` with ``reward_shaping="uch"``
    applies the same shaping inside its update instead, for any VecEnv.

    The defaults are IQL's (Euclidean, potential mode, μ0 = π); the paper's UCH is
    ``distance="chebyshev", mode="paper", mu0=0.016``.

    :param env: an env whose unwrapped core is a :class:`~sb3_iql.GridEnv`.
    :param distance: ``"euclidean"``, ``"chebyshev"`` (paper's choice) or ``"manhattan"``.
    :param mu0: μ0; None = π in potential mode, the paper's 0.016 in paper mode.
    :param mode: ``"potential"`` or ``"paper"``.
    :param gamma: discount used in the potential term (use the learner's γ).
    :param schedule: optional callable ``t -> μ`` (``t`` = episode index) replacing the paper's.
    """

    def __init__(
        self,
        env: gym.Env,
        distance: str = "euclidean",
        mu0: float | None = None,
        mode: str = "potential",
        gamma: float = 0.99,
        schedule: Callable[[int], float] | None = None,
    ) -> None:
        super().__init__(env)
        if mode not in MODES:
            raise ValueError(f"unknown UCH mode {mode!r}; valid: {', '.join(MODES)}")
        mu0 = DEFAULT_MU0[mode] if mu0 is None else mu0
        from sb3_iql.envs import unwrap_grid_env

        grid = unwrap_grid_env(env)
        self.shaping = UCHShaping(grid.grid_map, grid.tables, distance, mu0, mode, gamma, schedule)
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
        shaped = self.shaping.shape(float(reward), self._state, int(action), self._mu)
        self._state = int(obs)
        info["unshaped_reward"] = float(reward)
        return obs, shaped, terminated, truncated, info
