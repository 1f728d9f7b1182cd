"""The Hao group's "static + dynamic" reward, shared by FIQL and DFQL, as a :class:`RewardShaping`.

**Re-implementation from public descriptions**, not the authors' code (none is public). FIQL
(Hao B., Zhao J., Du H., Wang Q., Yuan Q., Zhao S., *PLoS ONE* 18(3): e0283751, 2023,
doi:10.1371/journal.pone.0283751) and DFQL (Hao B., Du H., Yan Z., *Ocean Engineering* 270: 113632,
2023, doi:10.1016/j.oceaneng.2023.113632) both state [V] a reward that combines a *static* part
(goal, obstacles) and a *dynamic*, distance-based part that pulls the agent towards the target
(DFQL: built on the Manhattan distance). Their equations are not public; the forms below are
inferred choices [I] (docs/baselines.md), each a named parameter of :class:`HaoReward`.

On top of the env's reward ``r = −ℓ(a)`` (kept: it is the common MDP of every method here), the
shaping adds, for a move ``s --a--> s'``::

    + goal_reward                       if s' is the goal                          [I] R_goal = 100
    − collision_penalty                 if the move is blocked (agent stays put)   [I] R_obs = 100
    + dynamic_weight · Δ(s, s')         if s' is not the goal                      [I] β = 1
      Δ = d(s, G) − d(s', G)  ("difference")  or  sign(d(s, G) − d(s', G))  ("sign")

``d`` is ``distance`` ("manhattan" for DFQL, "euclidean" for FIQL [I]). The Hao papers appear to
*end* the episode on a collision; the common harness keeps the agent in place instead (every method
here sees the same env), and a shaping cannot change termination. A blocked move has ``s' = s``,
so its dynamic term is 0. Everything depends only on ``(s, a → s')``, so it is exactly a constant
``(S, A)`` offset table (schedule μ ≡ 1, scale 0).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from sb3_iql.envs import GridEnv
from sb3_iql.grid.maps import GridMap
from sb3_iql.iql.uch import RewardShaping, check_distance, metric

DYNAMIC_FORMS = ("difference", "sign")


def check_number(name: str, value: Any, minimum: float | None = 0.0, strict: bool = False) -> float:
    """``value`` as a float, or a ``ValueError`` naming ``name`` (finite, ``>= minimum`` or ``> minimum``)."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    if minimum is not None and (value <= minimum if strict else value < minimum):
        raise ValueError(f"{name} must be {'>' if strict else '>='} {minimum}, got {value!r}")
    return float(value)


def check_int(name: str, value: Any, minimum: int) -> int:
    """``value`` as an int, or a ``ValueError`` naming ``name`` (an integer ``>= minimum``)."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def check_grid(env: Any, what: str) -> GridEnv:
    """The :class:`GridEnv` ``env`` is (or wraps), or a ``ValueError`` naming the method."""
    from sb3_iql.envs import unwrap_grid_env

    try:
        return unwrap_grid_env(env)
    except ValueError:
        raise ValueError(
            f"{what} needs a grid env (an sb3_iql GridEnv such as 'GridS20-v0'), got {type(env).__name__}"
        ) from None


def distance_to_goal(grid_map: GridMap, distance: str) -> np.ndarray:
    """``d(s, goal)`` under ``distance`` for every state (row-major), ignoring obstacles."""
    check_distance(distance)
    rows, cols = np.divmod(np.arange(grid_map.n_states), grid_map.n_cols)
    return metric(distance, rows - grid_map.goal[0], cols - grid_map.goal[1])


def constant_one(t: int) -> float:
    """The schedule μ(t) ≡ 1 of shapings that do not change over episodes."""
    return 1.0


def static_dynamic_offset(
    grid: GridEnv,
    goal_reward: float = 100.0,
    collision_penalty: float = 100.0,
    dynamic_weight: float = 1.0,
    distance: str = "manhattan",
    dynamic_form: str = "difference",
) -> np.ndarray:
    """The ``(S, A)`` table of the static + dynamic terms (module docstring), vectorised."""
    if dynamic_form not in DYNAMIC_FORMS:
        raise ValueError(f"unknown dynamic_form {dynamic_form!r}; valid: {', '.join(DYNAMIC_FORMS)}")
    nxt, blocked = grid.tables.next_state, grid.tables.blocked
    to_goal = nxt == grid.goal_state
    d = distance_to_goal(grid.grid_map, distance)
    delta = d[:, None] - d[nxt]
    if dynamic_form == "sign":
        delta = np.sign(delta)
    dynamic = np.where(to_goal, 0.0, dynamic_weight * delta)
    return goal_reward * to_goal - collision_penalty * blocked + dynamic


class HaoReward:
    """Factory ``(grid_env, gamma) -> RewardShaping`` of the static + dynamic reward (module docs).

    Pass it as ``IQL(..., reward_shaping=HaoReward(...))``; it is picklable, so models save.
    Re-implementation from public descriptions (FIQL, DFQL; see the module docstring).

    :param goal_reward: [I] static bonus on reaching the goal (≥ 0).
    :param collision_penalty: [I] static penalty of a blocked move (≥ 0), on top of the env's −ℓ.
    :param dynamic_weight: [I] β of the dynamic term (≥ 0; 0 switches it off).
    :param distance: [V for DFQL: Manhattan] / [I for FIQL: Euclidean] metric of the dynamic term:
        ``"manhattan"``, ``"euclidean"`` or ``"chebyshev"``.
    :param dynamic_form: [I] ``"difference"`` (β·(d(s,G) − d(s',G))) or ``"sign"`` (±β).
    """

    def __init__(
        self,
        goal_reward: float = 100.0,
        collision_penalty: float = 100.0,
        dynamic_weight: float = 1.0,
        distance: str = "manhattan",
        dynamic_form: str = "difference",
    ) -> None:
        self.goal_reward = check_number("goal_reward", goal_reward)
        self.collision_penalty = check_number("collision_penalty", collision_penalty)
        self.dynamic_weight = check_number("dynamic_weight", dynamic_weight)
        check_distance(distance)
        if dynamic_form not in DYNAMIC_FORMS:
            raise ValueError(f"unknown dynamic_form {dynamic_form!r}; valid: {', '.join(DYNAMIC_FORMS)}")
        self.distance = distance
        self.dynamic_form = dynamic_form

    def __call__(self, grid: GridEnv, gamma: float = 0.99) -> RewardShaping:
        grid = check_grid(grid, "the static + dynamic reward")
        offset = static_dynamic_offset(
            grid, self.goal_reward, self.collision_penalty, self.dynamic_weight, self.distance, self.dynamic_form
        )
        return RewardShaping(offset, np.zeros_like(offset), constant_one)

    def __repr__(self) -> str:
        return (
            f"HaoReward(goal_reward={self.goal_reward}, collision_penalty={self.collision_penalty}, "
            f"dynamic_weight={self.dynamic_weight}, distance={self.distance!r}, dynamic_form={self.dynamic_form!r})"
        )
