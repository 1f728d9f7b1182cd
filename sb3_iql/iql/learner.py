"""One IQL learner below SB3: :class:`Learner`, its grid env, checked settings and resolved variant.

:class:`~sb3_iql.IQL` is an SB3 ``BaseAlgorithm`` (a policy, a ``VecEnv``, a logger); the batch engine
(:func:`~sb3_iql.iql.many_seeds.run_batch`) needs none of that, only what a learner *is*: its settings record,
its warm start and shaping on the map, the planner they imply and the settled rule's window. :class:`Learner` is
that, built from IQL's own arguments with IQL's own checks (:func:`checked_settings`), and the functions here are
the ones ``IQL`` itself resolves its variant and planner with, so the two cannot drift apart.

What the warm starts and the map-change adapters read of a learner — ``gamma``, ``q_init``, ``seed``,
``shaping``, ``map_changes``, ``reopen_after``, ``planning_threshold``, ``planner_kind`` and
:meth:`variant_on` — an ``IQL`` model and a :class:`Learner` both have.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sb3_iql.engine import Episodes, GridTables, RunOptions, StopRule, train_table
from sb3_iql.engine.planning import effective_planning_steps, resolve_planner
from sb3_iql.engine.settings import LearnSettings
from sb3_iql.engine.sweeping import planning_budget
from sb3_iql.iql.arguments import check_planning, check_settings, check_variant, check_verbose
from sb3_iql.iql.settings import SETTING_NAMES, IQLSettings
from sb3_iql.iql.uch import RewardShaping, UCHShaping
from sb3_iql.iql.variant_parts import Variant, resolve_variant
from sb3_iql.iql.variants import resolve_q_init, variant_letter
from sb3_iql.utils.episode_sample import DEFAULT_LIMIT

__all__ = [
    "IQL_ARGUMENTS",
    "Learner",
    "LearnerSpec",
    "checked_settings",
    "learner_variant",
    "planner_kind",
    "variant_name",
]


def checked_settings(
    preset: str | None,
    given: dict[str, Any],
    env: Any,
    *,
    learning_starts: int = 0,
    stats_window_size: int = 100,
    seed: int | None = None,
    verbose: int = 0,
    warm_start: Any = "auto",
    reward_shaping: Any = "auto",
    map_changes: str = "auto",
    reopen_after: int | None = None,
) -> IQLSettings:
    """Preset ``preset``'s record with the settings the caller gave (``given``: the ones not None), checked as
    ``IQL(...)`` checks them (one-line ``ValueError``\\ s) and with ``q_init`` resolved against ``env``."""
    record = IQLSettings.resolve(preset, **given)
    settings = record.as_dict()
    check_planning(settings)
    check_settings(settings, learning_starts, stats_window_size, seed)
    check_verbose(verbose)
    check_variant(settings, warm_start, reward_shaping, map_changes, reopen_after)
    return record.checked(resolve_q_init(record.q_init, env, record.gamma))


def planner_kind(settings: Any, on_grid: bool, shaping: RewardShaping | None) -> str | None:
    """The planner a learner runs (``"exact"``, ``"sweeping"`` or None; see
    :func:`~sb3_iql.engine.planning.resolve_planner`): ``settings`` is its :class:`IQLSettings` or anything with
    the same ``planning_steps``, ``planning_method`` and ``gamma`` (an ``IQL`` model itself)."""
    constant = shaping is None or shaping.constant_weight
    steps = effective_planning_steps(settings.planning_steps, on_grid)
    return resolve_planner(settings.planning_method, steps, settings.gamma, on_grid, constant)


def learner_variant(env: Any, settings: IQLSettings, warm_start: Any, reward_shaping: Any) -> Variant:
    """The warm start and the shaping a learner's ``warm_start``/``reward_shaping`` ask for on ``env``:
    ``warm_start="auto"`` is the closed-form bound for a learner that plans exactly, PACO for any other."""
    from sb3_iql.envs import unwrap_grid_env

    try:
        on_grid = unwrap_grid_env(env) is not None
    except ValueError:
        on_grid = False

    def on(plans: bool) -> Variant:
        return resolve_variant(
            env, warm_start, reward_shaping, paco_kwargs=settings.paco_kwargs, distance=settings.distance,
            mu0=settings.mu0, uch_mode=settings.uch_mode, gamma=settings.gamma, plans=plans,
        )  # fmt: skip

    variant = on(False)
    if warm_start == "auto" and planner_kind(settings, on_grid, variant.shaping) == "exact":
        variant = on(True)  # the shaping is the same; the warm start the bound
    return variant


def variant_name(variant: Variant) -> str:
    """The paper's variant letter a–d of a resolved variant; ``"custom"`` when its warm start or shaping is
    not PACO's or UCH's (a literature baseline)."""
    from sb3_iql.iql.warm_start import PACOWarmStart

    callback, shaping = variant
    if (callback is not None and not isinstance(callback, PACOWarmStart)) or (
        shaping is not None and not isinstance(shaping, UCHShaping)
    ):
        return "custom"
    return variant_letter(callback is not None, shaping is not None)


#: the arguments of ``IQL.__init__`` besides ``policy`` and ``env`` (tests/test_iql.py checks the list against it)
IQL_ARGUMENTS = frozenset(SETTING_NAMES) | {
    "learning_starts", "warm_start", "reward_shaping", "map_changes", "reopen_after", "preset", "seed",
    "keep_map_knowledge", "stats_window_size", "tensorboard_log", "policy_kwargs", "verbose", "device",
}  # fmt: skip


@dataclass(frozen=True, eq=False)
class Learner:
    """One learner on a grid env, without an SB3 model: its checked settings, the arguments of its variant and
    its seed; the variant (the warm start as a strategy object, the shaping with its tables), the planner and
    the settled rule's window are resolved once, on first use.

    :param grid: the :class:`~sb3_iql.envs.GridEnv` it learns on.
    :param settings: its settings record, checked (:func:`checked_settings`).
    :param learning_starts: env steps before the first update.
    :param warm_start: IQL's ``warm_start`` argument.
    :param reward_shaping: IQL's ``reward_shaping`` argument.
    :param map_changes: IQL's ``map_changes`` argument.
    :param reopen_after: IQL's ``reopen_after`` argument.
    :param seed: the seed the shared set-up uses (each learner of a batch gets its own at its warm start).
    """

    grid: Any
    settings: IQLSettings
    learning_starts: int = 0
    warm_start: Any = "auto"
    reward_shaping: Any = "auto"
    map_changes: str = "auto"
    reopen_after: int | None = None
    seed: int | None = None
    _variants: dict[int, tuple[Any, Variant]] = field(default_factory=dict, repr=False)

    @classmethod
    def from_kwargs(cls, grid: Any, seed: int | None = None, **kwargs: Any) -> Learner:
        """The learner ``IQL(grid, seed=seed, **kwargs)`` would train, checked as it checks its arguments (an
        argument IQL does not take is a ``TypeError``; ``policy_kwargs`` has no meaning without a policy)."""
        unknown = sorted(set(kwargs) - IQL_ARGUMENTS)
        if unknown:
            raise TypeError(f"IQL got an unexpected keyword argument {unknown[0]!r}")
        if kwargs.get("policy_kwargs"):
            raise ValueError("a learner of the batch engine has no policy: pass q_init, not policy_kwargs")
        given = {k: v for k, v in kwargs.items() if k in SETTING_NAMES and v is not None}
        args = {k: kwargs[k] for k in ("learning_starts", "warm_start", "reward_shaping", "map_changes",
                                       "reopen_after") if k in kwargs}  # fmt: skip
        checks = {k: kwargs[k] for k in ("stats_window_size", "verbose") if k in kwargs}
        record = checked_settings(kwargs.get("preset"), given, grid, seed=seed, **args, **checks)
        learner = cls(grid, record, seed=seed, **args)
        learner.variant_on(grid)  # a variant that does not apply: an error now, as IQL(...) raises it
        return learner

    # ---------------------------------------------------------------- what the readers of a learner read
    def __getattr__(self, name: str) -> Any:
        """A setting of the record as an attribute (``learner.gamma``, ``learner.q_init``, ...), as ``IQL`` has
        each setting as an attribute."""
        if name in SETTING_NAMES:
            return getattr(self.settings, name)
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    @property
    def warm(self) -> Any:
        """The warm start on :attr:`grid` (None: none), resolved once."""
        return self.variant_on(self.grid).warm_start

    @property
    def shaping(self) -> RewardShaping | None:
        """The reward shaping on :attr:`grid` (None: none), resolved once."""
        return self.variant_on(self.grid).shaping

    @property
    def variant(self) -> str:
        """The paper's variant letter a–d, or ``"custom"`` (:func:`variant_name`), as ``IQL.variant``."""
        return variant_name(self.variant_on(self.grid))

    def variant_on(self, env: Any) -> Variant:
        """The variant on ``env`` (another version of a changing map), resolved once per env; a warm start
        reads this learner (its ``q_init``, ``gamma`` and ``shaping``) when it builds a table."""
        cached = self._variants.get(id(env))
        if cached is None:
            variant = learner_variant(env, self.settings, self.warm_start, self.reward_shaping)
            if variant.warm_start is not None:
                variant.warm_start.model = self  # type: ignore[assignment]  # what build() reads
            self._variants[id(env)] = cached = (env, variant)  # the env kept: its id stays its own
        return cached[1]

    @functools.cached_property
    def planner_kind(self) -> str | None:
        return planner_kind(self.settings, True, self.shaping)

    @functools.cached_property
    def settled_window(self) -> int:
        """``W`` of the settled rule (:attr:`sb3_iql.IQL.settled_window`)."""
        from sb3_iql.iql.warm_start import admissible_start

        window = self.convergence_window
        if self.planner_kind != "exact" or self.grid.schedule is not None:
            return window
        warm, shaping = self.variant_on(self.grid)
        return 1 if admissible_start(warm, shaping, self.q_init, self.grid, self.gamma) else window

    def engine_settings(self) -> LearnSettings:
        """What the engine reads (:meth:`sb3_iql.IQL.engine_settings`)."""
        steps = effective_planning_steps(self.settings.planning_steps, True)
        return self.settings.learn_settings(self.learning_starts, planning_budget(steps), self.planner_kind == "exact")

    def initial_table(self) -> np.ndarray:
        """The table before any warm start: ``q_init`` everywhere (as :class:`~sb3_iql.iql.policies.TabularQPolicy`)."""
        tables = self.grid.tables
        return np.full(tables.cost.shape, self.q_init, dtype=np.float64)


@dataclass(frozen=True)
class LearnerSpec:
    """What one learner is trained from, built once per ``learn`` or per batch (and read by a batch's threads):
    the learner (a :class:`Learner`, or an ``IQL`` model on its compiled path), the map and its kernel tables, the
    engine's settings, the shaping, the stop rule and its windows; for :func:`~sb3_iql.iql.many_seeds.run_batch`
    also the warm start, the table before it, the map's changes (a fresh adapter per learner) and what to record.
    :meth:`train` is the one call both ``IQL.learn``'s compiled path and ``run_batch`` train a table with."""

    learner: Any
    grid: Any
    tables: GridTables
    settings: LearnSettings
    shaping: Any
    stop: StopRule
    window: int
    settled_window: int
    warm: Any = None
    q_start: np.ndarray | None = None
    changing: Any = None
    track_greedy: bool = False
    keep_episodes: int | None = DEFAULT_LIMIT

    @classmethod
    def of(cls, learner: Any, grid: Any, stop: StopRule, tables: GridTables | None = None, **batch: Any) -> LearnerSpec:
        """The spec of ``learner`` (a :class:`Learner` or an ``IQL`` model) on ``grid`` with ``stop``; ``tables``:
        ``grid``'s kernel tables if the caller has them already; ``batch``: the batch's fields (``warm``,
        ``q_start``, ``changing``, ``track_greedy``, ``keep_episodes``)."""
        return cls(
            learner, grid, GridTables.from_env(grid) if tables is None else tables, learner.engine_settings(),
            learner.shaping, stop, learner.convergence_window, learner.settled_window, **batch,
        )  # fmt: skip

    def train(
        self,
        q: np.ndarray,
        rng: np.random.Generator,
        total: int,
        options: RunOptions,
        planner: Any = None,
        versions: Any = None,
        handler: Any = None,
    ) -> Episodes:
        """Train ``q`` (in place, with ``rng`` and the learner's own ``planner`` model) for up to ``total`` env
        steps on the compiled engine (:func:`~sb3_iql.engine.train_table`), stopped by :attr:`stop`; on a map with
        a schedule ``versions`` are its versions' tables and ``handler`` the learner's adapter."""
        return train_table(
            q, rng, self.tables, self.settings, total, self.shaping, self.stop,
            planner=planner, versions=versions, handler=handler, options=options,
        )  # fmt: skip
