"""The two parts of a paper variant that an IQL model builds on an env: its warm-start callback and its
reward shaping (:meth:`IQL.variant_on <sb3_iql.IQL.variant_on>`, from its ``warm_start``
and ``reward_shaping`` settings; the letters a-d: :func:`~sb3_iql.iql.variants.variant_letter`)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

from stable_baselines3.common.callbacks import BaseCallback

from sb3_iql.iql.uch import DEFAULT_MU0, RewardShaping, UCHShaping


class Variant(NamedTuple):
    """A model's warm start and reward shaping on one env (None: that part is off)."""

    #: applied once, at the first ``learn`` (a :class:`~sb3_iql.PACOWarmStart`, a bound, a baseline's)
    warm_start: BaseCallback | None
    #: applied inside the update (UCH's or a baseline's)
    shaping: RewardShaping | None


def resolve_variant(
    env: Any,
    warm_start: str | BaseCallback | None,
    reward_shaping: str | RewardShaping | Callable[..., RewardShaping] | None,
    *,
    paco_kwargs: dict[str, Any] | None,
    distance: str,
    mu0: float | str | None,
    uch_mode: str,
    gamma: float,
    plans: bool = False,
) -> Variant:
    """The warm-start callback and the shaping that ``warm_start``/``reward_shaping`` ask for on ``env``
    (the arguments of :class:`~sb3_iql.IQL` of those names); asking for a part that needs a map on an env
    without one is a ``ValueError``.

    ``"auto"`` on a grid env: UCH, and as the warm start the closed-form bound for a learner that plans with
    the exact planner (``plans``: there PACO's colony buys no env steps and costs most of the wall-clock,
    docs/planning.md) or PACO for any other (the paper's IQL, variant d); on another env neither."""
    from sb3_iql.envs import GridEnv, unwrap_grid_env
    from sb3_iql.iql.warm_start import BoundWarmStart, PACOWarmStart

    try:
        grid: GridEnv | None = unwrap_grid_env(env)
    except ValueError:
        grid = None
    auto_warm = ("bound" if plans else "paco") if grid is not None else None
    warm = auto_warm if warm_start == "auto" else warm_start
    shaping = ("uch" if grid is not None else None) if reward_shaping == "auto" else reward_shaping
    custom = shaping is not None and not isinstance(shaping, str)
    if grid is None and (warm in ("paco", "bound") or shaping == "uch" or custom):
        raise ValueError(
            "warm_start='paco' and reward_shaping='uch' need a grid env (an sb3_iql GridEnv such as "
            f"'GridS20-v0'); this env is {env.observation_space} → {env.action_space} without a map. "
            "Use warm_start=None, reward_shaping=None for plain Q-learning."
        )
    callback: BaseCallback | None = None
    if warm == "paco":
        callback = PACOWarmStart(**(paco_kwargs or {}))
    elif warm == "bound":
        callback = BoundWarmStart()
    elif isinstance(warm, BaseCallback):
        callback = warm
    uch: RewardShaping | None = None
    if shaping == "uch":
        assert grid is not None
        mu = DEFAULT_MU0[uch_mode] if mu0 is None or isinstance(mu0, str) else float(mu0)
        uch = UCHShaping(grid.grid_map, grid.tables, distance, mu, uch_mode, gamma)
    elif custom:
        assert grid is not None
        uch = shaping if isinstance(shaping, RewardShaping) else shaping(grid, gamma)  # type: ignore[misc, operator]
        if not isinstance(uch, RewardShaping) or uch.offset.shape != grid.tables.cost.shape:
            raise ValueError(
                f"reward_shaping must give a RewardShaping with {grid.tables.cost.shape} tables for this env"
            )
    return Variant(callback, uch)
