"""PP-QL-based CPP, adapted to start → goal: Q-learning with the predator–prey reward.

**Re-implementation from public descriptions** of Zhang M., Cai W., Pang L., "Predator-Prey Reward
Based Q-Learning Coverage Path Planning for Mobile Robot", *IEEE Access* 11: 29673–29683, 2023,
doi:10.1109/ACCESS.2023.3255007. Verified [V] from the abstract: a coverage planner whose reward
is a weighted combination of a Predation Avoidance, a Smoothness and a Boundary reward, with a
study of the weights. The formulas were not readable; every form below is inferred [I]
(docs/baselines.md) and a named parameter of :class:`PredatorPreyReward`. For a move
``s --a--> s'`` (``s' = s`` when blocked), added to the env's ``−ℓ(a)``::

    w_pa · R_pa(s')   predation avoidance, the predator fixed at the start cell p:
                      d(s', p)/d_max ("linear")  or  1 − exp(−d(s', p)/σ) ("saturating", σ = N/4)
    w_s  · R_s(s, a)  smoothness: −θ/π, θ ∈ [0, π] the angle between the move and a reference heading
    w_b  · R_b(s')    boundary: +boundary_bonus if s' touches (8-neighbourhood) an obstacle or the edge
    + goal_reward at the goal, − collision_penalty on a blocked move (the point-to-point task terms)

**Not representable in the table form, approximated [I]:** the paper's smoothness term penalises
the turn between the *previous* and the current move, which needs the previous action in the state
(8× the states); IQL's state is the cell. The reference heading is therefore a function of the cell
alone: the direction from the predator to ``s`` (``smoothness_reference="predator"``, default: the
prey keeps fleeing straight; 0 at the predator's own cell) or from ``s`` to the goal (``"goal"``).
The coverage terms (new cell / revisit, the covered cells in R_b, termination at full coverage)
depend on the visited cells and are dropped: the task here is start → goal. A chasing predator
would make the reward non-stationary and is not offered. Distances are Euclidean.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_iql.baselines.hao import check_grid, check_number, constant_one
from sb3_iql.baselines.parts import built_from
from sb3_iql.envs import GridEnv
from sb3_iql.iql.uch import RewardShaping
from sb3_iql.iql.variants import BASELINE_EXPLORATION

PREDATION_FORMS = ("linear", "saturating")
REFERENCES = ("predator", "goal")


def predation_reward(grid: GridEnv, form: str = "linear", sigma: float | None = None) -> np.ndarray:
    """``R_pa`` of every state: how far it is from the predator (the start), in [0, 1]."""
    gm = grid.grid_map
    rows, cols = np.divmod(np.arange(gm.n_states), gm.n_cols)
    d = np.hypot(rows - gm.start[0], cols - gm.start[1])
    if form == "linear":
        return d / float(np.hypot(gm.n_rows - 1, gm.n_cols - 1))
    s = max(gm.shape) / 4.0 if sigma is None else sigma
    return 1.0 - np.exp(-d / s)


def boundary_reward(grid: GridEnv) -> np.ndarray:
    """``R_b`` indicator of every state: 1 if an 8-neighbour is an obstacle or off the map."""
    gm = grid.grid_map
    padded = np.ones((gm.n_rows + 2, gm.n_cols + 2), dtype=bool)
    padded[1:-1, 1:-1] = gm.grid != 0
    near = np.zeros(gm.shape, dtype=bool)
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            if dr or dc:
                near |= padded[1 + dr : 1 + dr + gm.n_rows, 1 + dc : 1 + dc + gm.n_cols]
    return near.ravel().astype(np.float64)


def smoothness_reward(grid: GridEnv, reference: str = "predator") -> np.ndarray:
    """``R_s(s, a) = −θ/π``: the angle between move ``a`` and the cell's reference heading (0 if none)."""
    gm, moves = grid.grid_map, grid.tables.moves
    rows, cols = np.divmod(np.arange(gm.n_states), gm.n_cols)
    if reference == "predator":
        ref = np.stack([rows - gm.start[0], cols - gm.start[1]], axis=1)
    else:
        ref = np.stack([gm.goal[0] - rows, gm.goal[1] - cols], axis=1)
    ref_angle = np.arctan2(ref[:, 0], ref[:, 1])[:, None]
    move_angle = np.arctan2(moves[:, 0], moves[:, 1])[None, :]
    theta = np.abs(np.angle(np.exp(1j * (move_angle - ref_angle))))
    theta[(ref == 0).all(axis=1)] = 0.0
    return -theta / np.pi


class PredatorPreyReward:
    """Factory ``(grid_env, gamma) -> RewardShaping`` of the predator–prey reward (module docstring).

    Re-implementation from public descriptions; every parameter is an inferred choice [I].

    :param w_pa: weight of predation avoidance. :param w_s: weight of smoothness.
    :param w_b: weight of the boundary reward. :param boundary_bonus: ``b`` of ``R_b``.
    :param predation_form: ``"linear"`` or ``"saturating"``. :param sigma: σ of the saturating form
        (None: ``max(h, w)/4``). :param smoothness_reference: ``"predator"`` or ``"goal"``.
    :param goal_reward: bonus at the goal. :param collision_penalty: penalty of a blocked move.
    """

    def __init__(
        self,
        w_pa: float = 1.0,
        w_s: float = 0.5,
        w_b: float = 0.2,
        boundary_bonus: float = 0.5,
        predation_form: str = "linear",
        sigma: float | None = None,
        smoothness_reference: str = "predator",
        goal_reward: float = 100.0,
        collision_penalty: float = 100.0,
    ) -> None:
        self.w_pa, self.w_s, self.w_b = (check_number(n, v) for n, v in (("w_pa", w_pa), ("w_s", w_s), ("w_b", w_b)))
        self.boundary_bonus = check_number("boundary_bonus", boundary_bonus)
        for name, value, options in (
            ("predation_form", predation_form, PREDATION_FORMS),
            ("smoothness_reference", smoothness_reference, REFERENCES),
        ):
            if value not in options:
                raise ValueError(f"unknown {name} {value!r}; valid: {', '.join(options)}")
        self.predation_form, self.smoothness_reference = predation_form, smoothness_reference
        self.sigma = None if sigma is None else check_number("sigma", sigma, strict=True)
        self.goal_reward = check_number("goal_reward", goal_reward)
        self.collision_penalty = check_number("collision_penalty", collision_penalty)

    def offset(self, grid: GridEnv) -> np.ndarray:
        """The ``(S, A)`` table of all the terms."""
        grid = check_grid(grid, "the predator-prey reward (PP-QL)")
        nxt, blocked = grid.tables.next_state, grid.tables.blocked
        r_pa = predation_reward(grid, self.predation_form, self.sigma)[nxt]
        r_b = self.boundary_bonus * boundary_reward(grid)[nxt]
        r_s = smoothness_reward(grid, self.smoothness_reference)
        task = self.goal_reward * (nxt == grid.goal_state) - self.collision_penalty * blocked
        return self.w_pa * r_pa + self.w_s * r_s + self.w_b * r_b + task

    def __call__(self, grid: GridEnv, gamma: float = 0.99) -> RewardShaping:
        offset = self.offset(grid)
        return RewardShaping(offset, np.zeros_like(offset), constant_one)


@built_from(PredatorPreyReward)
def ppql(reward_shaping: PredatorPreyReward) -> dict[str, Any]:
    """:class:`~sb3_iql.IQL` keyword arguments of PP-QL (no warm start, predator–prey reward, ε decay); all [I].

    Takes the parameters of :class:`PredatorPreyReward`, by name or position
    (:func:`~sb3_iql.baselines.parts.built_from`).
    """
    return {"warm_start": None, "reward_shaping": reward_shaping, **BASELINE_EXPLORATION}
