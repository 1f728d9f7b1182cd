"""IQL's settings as one frozen record: :class:`IQLSettings`.

The record's field defaults are IQL's own defaults (the values ``IQL.__init__``'s signature shows), a
preset is the record with the preset's values applied by :func:`dataclasses.replace`
(:meth:`IQLSettings.preset`), and a model's record is the preset's with the arguments its caller gave
applied on top (:meth:`IQLSettings.resolve`). ``model.settings`` is the record of a model,
``model.get_settings()`` the same as a dict, and :meth:`IQLSettings.learn_settings` what the engine
reads of it (:class:`~sb3_iql.engine.LearnSettings`).
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TypeVar

from sb3_iql.engine.settings import LearnSettings
from sb3_iql.iql.variants import MERGED, PRESETS

__all__ = ["DEFAULTS", "SETTING_NAMES", "IQLSettings", "preset_settings", "records_given"]


@dataclass(frozen=True)
class IQLSettings:
    """Every setting a preset can set, with IQL's defaults (docs/paper.md: why each, and the paper's).

    :param learning_rate: α, or a schedule of the remaining progress.
    :param gamma: the discount factor.
    :param q_init: every Q(s, a)'s initial value, or ``"optimistic"``.
    :param mu0: UCH's μ0; ``"auto"``: 0.016 in ``"paper"`` mode, π in ``"potential"`` mode.
    :param distance: UCH's metric.
    :param uch_mode: ``"potential"`` or ``"paper"``.
    :param exploration_initial_eps: initial ε.
    :param exploration_final_eps: final ε.
    :param exploration_fraction: the fraction of the budget over which ε decays linearly.
    :param exploration_decay: a per-episode decay of ε instead (None: the linear one).
    :param paco_kwargs: arguments of the PACO warm start (None: its own defaults).
    :param convergence_window: W of the paper's metrics and of the settled rule.
    :param convergence_tolerance: the settled rule's bound on the greedy path's Bellman residual.
    :param convergence_rule: ``"settled"`` or ``"paper"`` (the paper's d).
    :param planning_steps: ``"auto"``, ``"all"`` or a number of backups after each real step.
    :param planning_threshold: the smallest Bellman error a sweep queues.
    :param planning_method: ``"auto"``, ``"exact"`` or ``"sweeping"``.
    """

    learning_rate: Any = 0.3
    gamma: float = 1.0
    q_init: float | str = 0.0
    mu0: float | str = "auto"
    distance: str = "euclidean"
    uch_mode: str = "potential"
    exploration_initial_eps: float = 0.0
    exploration_final_eps: float = 0.0
    exploration_fraction: float = 0.1
    exploration_decay: float | None = None
    paco_kwargs: dict[str, Any] | None = None
    convergence_window: int = 10
    convergence_tolerance: float = 1e-3
    convergence_rule: str = "settled"
    planning_steps: int | str = "auto"
    planning_threshold: float = 1e-9
    planning_method: str = "auto"

    @classmethod
    def preset(cls, name: str | None) -> IQLSettings:
        """The record of preset ``name`` (None: IQL's defaults)."""
        if name is None:
            return cls()
        if name not in PRESETS:
            raise ValueError(f"unknown preset {name!r}; valid: {', '.join(PRESETS)}")
        return dataclasses.replace(cls(), **_copied(PRESETS[name]))

    @classmethod
    def resolve(cls, preset: str | None, **given: Any) -> IQLSettings:
        """Preset ``preset``'s record with ``given`` applied: each setting the caller's value where given (not
        None), else the preset's, else IQL's default; ``paco_kwargs`` merges the caller's keys over the preset's."""
        base = cls.preset(preset)
        changes = {}
        for key, value in given.items():
            if key not in SETTING_NAMES:
                raise TypeError(f"IQLSettings has no setting {key!r}")
            if value is None:
                continue
            old = getattr(base, key)
            changes[key] = {**old, **value} if key in MERGED and isinstance(old, dict) else value
        return dataclasses.replace(base, **_copied(changes))

    def checked(self, q_init: float) -> IQLSettings:
        """The record once IQL has checked it (:mod:`sb3_iql.iql.arguments`): ``q_init`` resolved to a number
        (``"optimistic"`` against the env) and every number as the type the engine takes."""
        floats: dict[str, Any] = {key: float(getattr(self, key)) for key in _FLOATS}
        window = int(self.convergence_window)
        return dataclasses.replace(self, q_init=float(q_init), convergence_window=window, **floats)

    def as_dict(self) -> dict[str, Any]:
        """The settings as a dict, in field order (what ``IQL.get_settings()`` returns)."""
        return {f.name: _copy(getattr(self, f.name)) for f in dataclasses.fields(self)}

    def learn_settings(self, learning_starts: int, planning_steps: int, exact: bool) -> LearnSettings:
        """What the engine reads: these settings as numbers, with the planning budget in backups
        (:func:`~sb3_iql.engine.sweeping.planning_budget` of the effective ``planning_steps``) and whether the
        exact planner runs, both resolved on the env (:attr:`sb3_iql.IQL.planner_kind`)."""
        if callable(self.learning_rate):
            raise ValueError("the compiled engine needs a constant learning_rate; use IQL.learn for schedules")
        return LearnSettings(
            float(self.learning_rate), float(self.gamma), float(self.exploration_initial_eps),
            float(self.exploration_final_eps), float(self.exploration_fraction), float(self.exploration_decay or 0.0),
            int(learning_starts), int(planning_steps), float(self.planning_threshold), bool(exact),
        )  # fmt: skip


#: the names of the settings, in :class:`IQLSettings`' field order
SETTING_NAMES: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(IQLSettings))


_FLOATS = (
    "gamma", "exploration_initial_eps", "exploration_final_eps", "exploration_fraction", "convergence_tolerance",
    "planning_threshold",
)  # fmt: skip

#: IQL's own defaults as a dict (:class:`IQLSettings`' field defaults)
DEFAULTS: dict[str, Any] = {f.name: f.default for f in dataclasses.fields(IQLSettings)}


def preset_settings(preset: str) -> dict[str, Any]:
    """Every setting of ``preset`` (IQL's default where the preset sets none), as IQL resolves it."""
    return IQLSettings.preset(preset).as_dict()


def _copy(value: Any) -> Any:
    return dict(value) if isinstance(value, dict) else value


def _copied(values: dict[str, Any]) -> dict[str, Any]:
    return {k: _copy(v) for k, v in values.items()}


F = TypeVar("F", bound=Callable[..., None])


def records_given(init: F) -> F:
    """Decorate an ``__init__`` so that ``self._given_settings`` names the settings its caller passed (not
    None): a preset then sets every other one, although the signature shows IQL's concrete defaults."""
    signature = inspect.signature(init)

    @functools.wraps(init)
    def wrapper(self: Any, *args: Any, **kwargs: Any) -> None:
        bound = signature.bind_partial(self, *args, **kwargs).arguments
        self._given_settings = frozenset(k for k in SETTING_NAMES if bound.get(k) is not None)
        init(self, *args, **kwargs)

    return wrapper  # type: ignore[return-value]
