"""DFQL: Q-learning with an artificial-potential-field (APF) Q-table and a Manhattan static + dynamic reward.

**Re-implementation from public descriptions** of Hao B., Du H., Yan Z., "A path planning approach
for unmanned surface vehicles based on dynamic and fast Q-learning", *Ocean Engineering* 270:
113632, 2023, doi:10.1016/j.oceaneng.2023.113632 (paywalled; its method section was not readable).
Verified [V] from the abstract and a structured summary: APF initialises the Q-table as a-priori
knowledge; the reward combines static and dynamic terms built on the Manhattan distance; the
learning rate and a decay rate were tuned. Everything else is an inferred choice [I]
(docs/baselines.md), each a named parameter here:

* **APF** (offline mode only; the map is static and fully known): ``ρ_G(s)`` the Euclidean distance
  to the goal, ``ρ_O(s)`` the Euclidean distance to the nearest obstacle or to the ring of cells
  just outside the map; ``U_att = k_att·ρ_G`` (``attractive="linear"``, default) or
  ``½·k_att·ρ_G²`` (``"quadratic"``); ``U_rep = ½·k_rep·(1/ρ_O − 1/ρ0)²`` where ``ρ_O ≤ ρ0``, else 0;
  the goal's repulsive term is dropped so the goal is the global minimum; ``U = U_att + U_rep``
  normalised to ``U_n ∈ [0, 1]`` over the free cells (obstacles get 1).
* **Q-table**: ``Q0(s, a) = q_init − q_scale·U_n(s')`` for a legal move ``s → s'``, and
  ``q_init − q_scale − invalid_margin`` for a blocked one, so the greedy policy of the initial
  table steps to the lowest-potential neighbour (it descends the potential).
* **Reward**: :class:`~sb3_iql.baselines.hao.HaoReward` with ``distance="manhattan"``.
* **Exploration**: ε-greedy decaying per episode, ``ε_k = max(ε_final, ε0·δ^k)`` (IQL's
  ``exploration_decay``), ε0 = 0.5, δ = 0.99, ε_final = 0: every baseline's
  :data:`~sb3_iql.iql.variants.BASELINE_EXPLORATION`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_iql.baselines.hao import HaoReward, check_grid, check_number
from sb3_iql.baselines.parts import built_from
from sb3_iql.envs import GridEnv
from sb3_iql.grid.maps import GridMap
from sb3_iql.iql.variants import BASELINE_EXPLORATION
from sb3_iql.iql.warm_start import QTableWarmStart, WarmTable

ATTRACTIVE_FORMS = ("linear", "quadratic")


def obstacle_distance(grid_map: GridMap) -> np.ndarray:
    """Euclidean distance of every cell (row-major) to the nearest obstacle or off-map cell (0 on obstacles)."""
    h, w = grid_map.shape
    padded = np.ones((h + 2, w + 2), dtype=bool)
    padded[1:-1, 1:-1] = grid_map.grid != 0
    blocked = np.argwhere(padded) - 1  # obstacle cells and the ring around the map, in map coordinates
    rows, cols = np.divmod(np.arange(h * w), w)
    d = np.hypot(rows[:, None] - blocked[None, :, 0], cols[:, None] - blocked[None, :, 1])
    return d.min(axis=1)


def apf_potential(
    grid_map: GridMap,
    k_att: float = 1.0,
    attractive: str = "linear",
    k_rep: float = 10.0,
    rho0: float = 2.0,
) -> np.ndarray:
    """The normalised potential ``U_n`` of every state (module docstring): 0 at the goal, ≤ 1 elsewhere."""
    if attractive not in ATTRACTIVE_FORMS:
        raise ValueError(f"unknown attractive form {attractive!r}; valid: {', '.join(ATTRACTIVE_FORMS)}")
    check_number("k_att", k_att, strict=True)
    check_number("k_rep", k_rep)
    check_number("rho0", rho0, strict=True)
    rows, cols = np.divmod(np.arange(grid_map.n_states), grid_map.n_cols)
    rho_g = np.hypot(rows - grid_map.goal[0], cols - grid_map.goal[1])
    u_att = k_att * rho_g if attractive == "linear" else 0.5 * k_att * rho_g**2
    rho_o = obstacle_distance(grid_map)
    free = grid_map.grid.ravel() == 0
    near = (rho_o <= rho0) & free  # free cells have ρ_O ≥ 1
    u_rep = np.zeros_like(rho_o)
    u_rep[near] = 0.5 * k_rep * (1.0 / rho_o[near] - 1.0 / rho0) ** 2
    u_rep[grid_map.goal_state] = 0.0
    u = u_att + u_rep
    lo, hi = u[free].min(), u[free].max()
    u_n = (u - lo) / (hi - lo) if hi > lo else np.zeros_like(u)
    u_n[~free] = 1.0
    return u_n


def apf_table(
    grid: GridEnv, potential: np.ndarray, q_init: float = 0.0, q_scale: float = 10.0, invalid_margin: float = 1.0
) -> np.ndarray:
    """``Q0(s, a) = q_init − q_scale·U_n(s')``; blocked moves ``q_init − q_scale − invalid_margin``."""
    nxt, blocked = grid.tables.next_state, grid.tables.blocked
    return np.where(blocked, q_init - q_scale - invalid_margin, q_init - q_scale * potential[nxt])


class APFWarmStart(QTableWarmStart):
    """DFQL's APF Q-table initialisation as an IQL warm start (re-implementation from public descriptions).

    Deterministic (the APF has no randomness; the seed is unused). See the module docstring for the
    formulas; every parameter is an inferred choice [I].

    :param k_att: attractive gain (> 0).
    :param attractive: ``"linear"`` (``k_att·ρ_G``) or ``"quadratic"`` (``½·k_att·ρ_G²``).
    :param k_rep: repulsive gain (≥ 0; 0 = no repulsion).
    :param rho0: repulsion range in cells (> 0).
    :param q_scale: λ_Q, depth of the potential in Q units (> 0).
    :param invalid_margin: how far below every legal move a blocked move starts (≥ 0).
    """

    def __init__(
        self,
        k_att: float = 1.0,
        attractive: str = "linear",
        k_rep: float = 10.0,
        rho0: float = 2.0,
        q_scale: float = 10.0,
        invalid_margin: float = 1.0,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        if attractive not in ATTRACTIVE_FORMS:
            raise ValueError(f"unknown attractive form {attractive!r}; valid: {', '.join(ATTRACTIVE_FORMS)}")
        self.k_att = check_number("k_att", k_att, strict=True)
        self.attractive = attractive
        self.k_rep = check_number("k_rep", k_rep)
        self.rho0 = check_number("rho0", rho0, strict=True)
        self.q_scale = check_number("q_scale", q_scale, strict=True)
        self.invalid_margin = check_number("invalid_margin", invalid_margin)

    def potential(self, grid: GridEnv) -> np.ndarray:
        """``U_n`` of ``grid``'s map."""
        return apf_potential(grid.grid_map, self.k_att, self.attractive, self.k_rep, self.rho0)

    def initial_table(self, grid: GridEnv, q_table: np.ndarray, seed: int | None) -> np.ndarray:
        return self.build(grid, q_table, seed).table

    def build(self, grid: GridEnv, q_table: np.ndarray, seed: int | None) -> WarmTable:
        grid = check_grid(grid, "APFWarmStart (DFQL)")
        q_init = float(getattr(self.model, "q_init", 0.0))
        u_n = self.potential(grid)
        stats = {"dfql/potential_start": float(u_n[grid.start_state])}
        return WarmTable(apf_table(grid, u_n, q_init, self.q_scale, self.invalid_margin), stats)


@built_from(APFWarmStart, HaoReward)
def dfql(warm_start: APFWarmStart, reward_shaping: HaoReward) -> dict[str, Any]:
    """:class:`~sb3_iql.IQL` keyword arguments of DFQL (APF warm start, Hao reward, ε decay).

    Takes the parameters of :class:`APFWarmStart` (``k_att`` … ``invalid_margin``) then of
    :class:`~sb3_iql.baselines.hao.HaoReward` (``goal_reward`` … ``dynamic_form``), by name or
    position (:func:`~sb3_iql.baselines.parts.built_from`). Every one is an inferred choice [I]
    (module docstring); the Q-learning settings not named here (α, γ, ``q_init``) stay IQL's, so the
    comparison isolates DFQL's ideas. The ε schedule is every baseline's
    :data:`~sb3_iql.iql.variants.BASELINE_EXPLORATION` (IQL arguments such as ``exploration_decay=``
    given to :func:`~sb3_iql.baselines.baseline_kwargs` override it).
    """
    return {"warm_start": warm_start, "reward_shaping": reward_shaping, **BASELINE_EXPLORATION}
