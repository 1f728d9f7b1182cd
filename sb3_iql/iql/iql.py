"""IQL: tabular Q-learning as an SB3 ``BaseAlgorithm`` (the core of Improved Q-learning)."""

from __future__ import annotations

import os
import warnings
from collections.abc import Callable
from typing import Any, ClassVar, TypeVar

import gymnasium as gym
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.vec_env import VecEnv

from sb3_iql.common.metrics import Convergence
from sb3_iql.engine.settings import LearnSettings
from sb3_iql.engine.sweeping import planning_budget, upgrade_model
from sb3_iql.iql.arguments import check_flag, check_learn_args, check_load_kwargs, check_setup
from sb3_iql.iql.belief import adapt_loaded, belief_state
from sb3_iql.iql.budget import until_converged, warn_if_long
from sb3_iql.iql.compiled import CompiledLearning
from sb3_iql.iql.knowledge import on_new_query, query_record
from sb3_iql.iql.learner import checked_settings, learner_variant, variant_name
from sb3_iql.iql.policies import TabularQPolicy, check_saved_policy, check_tabular_spaces
from sb3_iql.iql.settings import SETTING_NAMES, IQLSettings, records_given
from sb3_iql.iql.uch import RewardShaping
from sb3_iql.iql.variant_parts import Variant
from sb3_iql.utils.checks import check_timesteps
from sb3_iql.utils.outputs import atomic_save

SelfIQL = TypeVar("SelfIQL", bound="IQL")


def _is_grid(env: Any) -> bool:
    from sb3_iql.envs import unwrap_grid_env

    try:
        unwrap_grid_env(env)
    except ValueError:
        return False
    return True


ENGINES = ("auto", "python", "compiled")


class IQL(CompiledLearning):
    """Tabular Q-learning (paper eq. 1) with SB3's training loop, logger and callbacks.

    ``Q(s,a) += α (r + γ max_a' Q(s',a') − Q(s,a))``; a terminal transition does not bootstrap,
    a truncated one bootstraps from ``infos[i]["terminal_observation"]``. Every env of a VecEnv
    updates the one table, in env order, after each vectorised step; with several envs, UCH's
    μ(t) uses the number of episodes finished by all envs. Rewards are what the VecEnv returns:
    ``DummyVecEnv`` and :class:`~sb3_iql.envs.GridVecEnv` store them as float32,
    ``SubprocVecEnv`` as float64, so the same seed gives slightly different tables on the two.

    The paper's convergence metrics (``model.convergence``) track the first env's episodes; an
    episode counts as successful if ``info["is_success"]`` says so, else if it terminated rather
    than being truncated (on FrozenLake a hole also terminates: pass ``is_success`` there).

    Training acts ε-greedily, greedy ties broken at random from the model's seeded generator (so seeds
    differ even at ε = 0); ``predict(..., deterministic=True)`` breaks ties towards the lowest action.

    **The defaults are not the paper's IQL.** On a grid env ``IQL(env)`` starts from the closed-form octile
    bound (:class:`~sb3_iql.iql.warm_start.BoundWarmStart`, no PACO run), shapes with potential UCH and plans
    on its own model with the exact planner (``planning_steps="auto"``: ``"all"`` there); none of the three
    is in the paper. The paper's variants (§4.2), all model-free, are chosen by two arguments and
    ``planning_steps=0``: a) ``warm_start=None, reward_shaping=None`` (Q-learning), b) PACO warm start
    only, c) UCH shaping only, d) both: ``IQL(env, planning_steps=0)``, the paper's IQL (``warm_start="auto"``
    is PACO for any learner that does not plan exactly). On any other tabular env the default is plain
    model-free Q-learning; asking for ``"paco"`` or ``"uch"`` on an env without a map is an error.

    The defaults learn shortest paths on the grid envs: γ = 1, ``q_init = 0`` (optimistic for step costs),
    ε = 0, potential UCH with the Euclidean distance (docs/gamma.md). ``preset="paper"`` is the paper as
    literally as its text allows (Table 7, ε-greedy with a per-episode decay, PACO's ``"bonus"`` mapping,
    the paper's UCH and d rule) for every setting not given; ``get_settings()`` lists what a model resolved,
    docs/paper.md why each value.

    :param policy: ``"TabularQPolicy"`` (or the class). ``IQL(env)`` with the env as the only
        positional argument also works.
    :param env: an env, an env id or a VecEnv with ``Discrete`` observations and actions.
    :param learning_rate: α, a float in (0, 1] or a schedule of the remaining progress
        (evaluated at the start of each rollout).
    :param gamma: discount factor in [0, 1].
    :param q_init: constant initial value of every Q(s, a).
        ``"optimistic"``: an upper bound on any return, from the env's rewards and γ
        (:func:`~sb3_iql.iql.variants.optimistic_q_init`; 20 on Taxi-v4), for envs with positive
        rewards, where 0 is not optimistic.
    :param exploration_initial_eps: initial ε.
    :param exploration_final_eps: final ε.
    :param exploration_fraction: fraction of ``total_timesteps`` over which ε decays linearly
        (as DQN).
    :param exploration_decay: if set, ε decays per *episode* instead:
        ``ε_k = max(final, initial · decay**k)`` after ``k`` finished episodes; None: the linear decay.
    :param learning_starts: steps of uniformly random actions and no update before learning.
    :param warm_start: ``"auto"``, ``"paco"`` (:class:`~sb3_iql.PACOWarmStart`), ``"bound"`` (the
        closed-form bound alone, :class:`~sb3_iql.iql.warm_start.BoundWarmStart`), ``None`` or any
        warm-start callback (e.g. a configured ``PACOWarmStart``); applied once, at the first
        ``learn``.
    :param reward_shaping: ``"auto"``, ``"uch"`` (:mod:`sb3_iql.iql.uch`, applied inside the update so
        Monitor and every metric see the unshaped reward), ``None``, a
        :class:`~sb3_iql.iql.uch.RewardShaping` or a callable ``(grid_env, gamma) -> RewardShaping``
        (how the literature baselines plug in their rewards).
    :param distance: UCH's metric: ``"euclidean"``, ``"chebyshev"`` or ``"manhattan"``.
    :param mu0: UCH's μ0; ``"auto"``: 0.016 in ``"paper"`` mode, π in ``"potential"`` mode (μ → 1).
    :param uch_mode: ``"potential"`` (policy-invariant) or ``"paper"`` (the paper's
        scaled cost).
    :param paco_kwargs: arguments of :class:`~sb3_iql.PACOWarmStart` for ``warm_start="paco"``
        (merged over the preset's: ``preset="paper"`` sets ``mapping="bonus"``).
    :param map_changes: what the learner does when a grid env's map changes (a schedule,
        docs/changing_maps.md): ``"auto"`` (``"told"`` with a PACO warm start, else ``"ignore"``),
        ``"told"`` (given the new map: re-initialise what it makes stale, re-plan with PACO),
        ``"told-table"`` (the same without PACO), ``"noticed"`` (adapt to what its transitions
        reveal) or ``"ignore"`` (see :mod:`sb3_iql.iql.adaptive`).
    :param reopen_after: a ``"noticed"`` learner's re-opening rule, so that it can find openings it is
        not told of: after this many episodes, the walls it believes in that could shorten its path
        (every wall next to a free cell when its bound has no closed form: γ < 1, the paper's UCH)
        become untried again (the next round ``reopen_after · 2^k`` episodes later, ``k`` the rounds
        in a row that found nothing; :meth:`sb3_iql.changing.adapter.NoticingAdapter.reopen`). None (default): never;
        it only acts on an env whose map changes.
    :param preset: ``"paper"`` or ``"paper-converging"`` (:data:`~sb3_iql.iql.variants.PRESETS`):
        its values for every setting of :class:`~sb3_iql.iql.settings.IQLSettings` the caller does not pass
        (a setting passed as None counts as not passed).
    :param convergence_window: ``W`` of the paper's convergence metrics and of the settled rule
        (see :mod:`sb3_iql.common.metrics`; 10 is Table 7's "convergence iterations average").
    :param convergence_tolerance: the settled rule's bound on the Bellman residual along the greedy
        path (``preset="paper"``: Table 7's "convergence target" 0.25, inert under the
        preset's ``convergence_rule="paper"``: :meth:`inert_settings`).
    :param convergence_rule: the rule :class:`~sb3_iql.common.callbacks.StopTrainingOnConvergence` and
        :func:`~sb3_iql.iql.many_seeds.run_batch` stop at by default: ``"settled"`` or
        ``"paper"`` (the paper's d; ``preset="paper"``).
    :param planning_steps: planning on the learner's own model (:mod:`sb3_iql.engine.sweeping`):
        after every real step, up to this many prioritized-sweeping backups over the transitions the
        learner has made (``"all"``: until the model's values are what it implies; 0: none, model-free
        Q-learning, the paper's algorithm); ``"auto"``: ``"all"`` on a grid env, 0 on any other env
        (docs/planning.md). The model is kept in ``model.planner`` and saved with it.
    :param planning_threshold: the smallest Bellman error queued for a planning backup (prioritized
        sweeping only).
    :param planning_method: ``"auto"`` (default): with ``planning_steps="all"``, the exact incremental
        planner (:mod:`sb3_iql.engine.exact`: after every step the values are exactly what the model
        implies, repaired with work proportional to the states whose value changes) where the problem is
        a deterministic shortest path (a grid env, γ = 1, no shaping or UCH's potential form), and
        prioritized sweeping elsewhere or with a budget of ``planning_steps=n`` backups; ``"exact"``
        insists on the exact planner (a ``ValueError`` where it does not apply, saying why);
        ``"sweeping"`` always sweeps. ``model.planner_kind`` says which one runs.
    :param keep_map_knowledge: when the model meets a new goal on the same map (``set_env``, ``load`` with an
        env), keep its planning model of the moves it has made, re-labelled for the new goal, while its values
        start afresh from the warm start (:mod:`sb3_iql.iql.knowledge`); False: start the model afresh too.
        Another map carries nothing either way (one warning line).
    :param stats_window_size: episodes averaged in ``rollout/*`` logs.
    :param tensorboard_log: TensorBoard log folder (None: no TensorBoard).
    :param policy_kwargs: extra arguments of the policy.
    :param verbose: 0 none, 1 training logs, 2 debug.
    :param seed: seed of every random choice; same seed, same Q-table.
    :param device: kept for SB3's signature; the table always lives on the CPU (a numpy view).
    :param _init_setup_model: build the table at construction (False when loading).
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"TabularQPolicy": TabularQPolicy}
    policy: TabularQPolicy
    # the settings of IQLSettings that TabularQAlgorithm does not declare, set by _set_settings
    q_init: float
    mu0: float | str | None
    distance: str
    uch_mode: str
    paco_kwargs: dict[str, Any] | None
    exploration_fraction: float
    convergence_window: int
    convergence_tolerance: float
    convergence_rule: str
    _given_settings: frozenset[str]

    @records_given
    def __init__(
        self,
        policy: str | type[TabularQPolicy] | GymEnv = "TabularQPolicy",
        env: GymEnv | str | None = None,
        learning_rate: float | Schedule = 0.3,
        gamma: float = 1.0,
        q_init: float | str = 0.0,
        exploration_initial_eps: float = 0.0,
        exploration_final_eps: float = 0.0,
        exploration_fraction: float = 0.1,
        exploration_decay: float | None = None,
        learning_starts: int = 0,
        warm_start: str | BaseCallback | None = "auto",
        reward_shaping: str | RewardShaping | Callable[..., RewardShaping] | None = "auto",
        distance: str = "euclidean",
        mu0: float | str = "auto",
        uch_mode: str = "potential",
        paco_kwargs: dict[str, Any] | None = None,
        map_changes: str = "auto",
        reopen_after: int | None = None,
        preset: str | None = None,
        convergence_window: int = 10,
        convergence_tolerance: float = 1e-3,
        convergence_rule: str = "settled",
        planning_steps: int | str = "auto",
        planning_threshold: float = 1e-9,
        planning_method: str = "auto",
        keep_map_knowledge: bool = True,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        given = {k: v for k, v in locals().items() if k in self._given_settings}
        policy, env = self._policy_and_env(policy, env)
        record = checked_settings(  # the preset's record with what the caller gave, checked
            preset, given, env, learning_starts=learning_starts, stats_window_size=stats_window_size, seed=seed,
            verbose=verbose, warm_start=warm_start, reward_shaping=reward_shaping, map_changes=map_changes,
            reopen_after=reopen_after,
        )  # fmt: skip
        check_setup(env, policy_kwargs, device, _init_setup_model)
        super().__init__(
            policy=policy,  # type: ignore[arg-type]
            env=env,
            learning_rate=record.learning_rate,
            policy_kwargs=policy_kwargs,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device="cpu",  # the table is a numpy view of a CPU tensor, whatever the machine has
            support_multi_env=True,
            seed=seed,
        )
        self._set_settings(record, learning_starts, warm_start, reward_shaping)
        self.map_changes = map_changes
        check_flag(keep_map_knowledge, "keep_map_knowledge")
        self.keep_map_knowledge = keep_map_knowledge
        #: the query (map digest, start, goal) the table is for (sb3_iql.iql.knowledge), saved with the model
        self.map_query = query_record(self.env) if self.env is not None else None
        self.reopen_after = None if reopen_after is None else int(reopen_after)
        self.preset = preset
        self._warm_started = False
        #: what the learner believes about a changing map, kept by ``save`` (:mod:`sb3_iql.iql.belief`)
        self.map_belief: dict[str, Any] | None = None
        self._shaping: RewardShaping | None = None
        if self.env is not None:
            self.refresh_variant()  # errors at construction
            _ = self.planner_kind  # planning_method="exact" where it does not apply: an error now
        self.exploration_rate = self.exploration_initial_eps
        self.convergence: Convergence | None = None
        if _init_setup_model:
            self._setup_model()

    def _policy_and_env(self, policy: Any, env: Any) -> tuple[Any, Any]:
        """``(policy, env)`` with ``IQL(env)`` read as ``IQL("TabularQPolicy", env)``, an env id made, and
        the env's spaces checked."""
        if env is None and not (
            (isinstance(policy, str) and policy in self.policy_aliases)
            or (isinstance(policy, type) and issubclass(policy, BasePolicy))
        ):
            policy, env = "TabularQPolicy", policy  # IQL("GridS20-v0") / IQL(env)
        if isinstance(policy, str) and policy not in self.policy_aliases:
            raise ValueError(f"unknown policy {policy!r}; IQL has {sorted(self.policy_aliases)}")
        if isinstance(env, str):
            env = self._make_env(env)
        if isinstance(env, gym.Env | VecEnv):
            check_tabular_spaces(env.observation_space, env.action_space)
        return policy, env

    def _set_settings(self, record: IQLSettings, learning_starts: int, warm_start: Any, reward_shaping: Any) -> None:
        """The checked settings record and the variant's arguments as the model's attributes (what SB3 saves;
        ``model.settings`` reads them back as a record). SB3's constructor has set ``learning_rate``."""
        for key in SETTING_NAMES[1:]:
            setattr(self, key, getattr(record, key))
        self.learning_starts = int(learning_starts)
        self.warm_start = warm_start
        self.reward_shaping = reward_shaping

    # ------------------------------------------------------------------ setup
    @staticmethod
    def _make_env(env_id: str) -> gym.Env:
        from sb3_iql.envs.registration import register_envs

        register_envs()  # the grid env ids, without importing the top-level package
        return gym.make(env_id)

    @classmethod
    def load(
        cls: type[SelfIQL],
        path: Any,
        env: GymEnv | None = None,
        device: Any = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        **kwargs: Any,
    ) -> SelfIQL:
        """SB3's ``load`` (``env`` may be an env id); a zip saved by another algorithm (DQN, PPO, ...) is a
        one-line ``ValueError``, and so is a keyword argument the constructor would refuse
        (``learning_rate=-1``: :func:`~sb3_iql.iql.arguments.check_load_kwargs`). A model saved on a
        changing map is checked against ``env``'s current map (:mod:`sb3_iql.iql.belief`: one warning
        line if it differs, then it adapts)."""
        check_saved_policy(path)
        if isinstance(env, str):  # an env id, as IQL("GridS20-v0") takes one
            from stable_baselines3.common.base_class import maybe_make_env

            env = maybe_make_env(env, 0)
        kwargs = check_load_kwargs(kwargs, env)  # SB3 sets them on the model as they are: checked first
        model = super().load(path, env, device, custom_objects, print_system_info, force_reset, **kwargs)
        if model.planner is not None:  # a model saved by an older version gets the arrays it lacks
            model.planner = upgrade_model(model.planner)
        adapt_loaded(model)  # a changing map's belief against the env's current map
        if env is not None:
            on_new_query(model)  # another goal or another map than the table's
        return model

    def save(self, path: Any, exclude: Any = None, include: Any = None) -> None:
        """SB3's ``save``, with what the learner believes about a changing map (``map_belief``).

        A path (``model`` is saved as ``model.zip``, as SB3 does) is written whole or not at all
        (:func:`~sb3_iql.utils.outputs.atomic_save`): a full disk raises an ``OSError`` naming the path,
        leaves no file there and the model as it was, so ``save`` can be called again with another path.
        A file object is written directly.
        """
        self.map_belief = belief_state(self)
        if not isinstance(path, str | os.PathLike):
            super().save(path, exclude, include)
            return
        atomic_save(path, lambda buf: super(IQL, self).save(buf, exclude, include))

    def set_env(self, env: GymEnv, force_reset: bool = True) -> None:
        """SB3's ``set_env``; a loaded model's belief about a changing map is checked against ``env``."""
        state = belief_state(self)  # what the learner believes now (its adapter's, if it has one)
        super().set_env(env, force_reset)
        if state is not None:
            self.map_belief, self._map_adapter = state, None
            adapt_loaded(self)
        on_new_query(self)  # another goal or another map than the table's (sb3_iql.iql.knowledge)

    def set_parameters(self, load_path_or_dict: Any, exact_match: bool = True, device: Any = "auto") -> None:
        """SB3's ``set_parameters``; a table set this way counts as initialised (no warm start after)."""
        super().set_parameters(load_path_or_dict, exact_match=exact_match, device="cpu")
        self._warm_started = True

    # ------------------------------------------------------------------ variants
    def variant_on(self, env: VecEnv) -> Variant:
        """The warm-start callback and the shaping that ``warm_start``/``reward_shaping`` ask for on ``env``
        (:func:`~sb3_iql.iql.learner.learner_variant`), built once per env and settings (a shaping's tables
        take a pass over the map)."""
        parts = (self.warm_start, self.reward_shaping, self.distance, self.mu0, self.uch_mode, self.gamma)
        key = (id(env), *(p if isinstance(p, str | float | int | type(None)) else id(p) for p in parts))
        key += (repr(self.paco_kwargs), self.planning_steps, self.planning_method)
        cache = self.__dict__.setdefault("_variants", {})
        if key not in cache:
            if len(cache) >= 8:  # a few envs at a time (a changing map's versions); the env is kept with its parts
                del cache[next(iter(cache))]
            cache[key] = (env, learner_variant(env, self.settings, self.warm_start, self.reward_shaping))
        return cache[key][1]

    @property
    def variant(self) -> str:
        """The paper's variant letter on this env: a (Q-learning) … d (IQL); ``"custom"`` when the
        warm start or the shaping is not PACO's or UCH's (e.g. a literature baseline)."""
        if self.env is None:
            raise ValueError("the variant depends on the env: set one first")
        return variant_name(self.variant_on(self.env))

    def get_settings(self) -> dict[str, Any]:
        """The value of every setting a preset can set, as this model resolved it (``preset``, then
        the arguments: see :data:`~sb3_iql.iql.variants.PRESETS` and docs/paper.md). Some may change
        nothing (Table 7's convergence target under the paper's rule): :meth:`inert_settings`."""
        return self.settings.as_dict()

    @property
    def settings(self) -> IQLSettings:
        """The model's settings as one frozen record (:class:`~sb3_iql.iql.settings.IQLSettings`): what
        :meth:`get_settings` returns as a dict, and what the engine reads (``settings.learn_settings``)."""
        return IQLSettings(**{key: getattr(self, key) for key in SETTING_NAMES})

    def engine_settings(self) -> LearnSettings:
        """What the engine reads of this model on its env (a constant learning rate only): its settings with the
        planning resolved on the env (:attr:`effective_planning_steps`, :attr:`planner_kind`)."""
        budget = planning_budget(self.effective_planning_steps)
        return self.settings.learn_settings(self.learning_starts, budget, self.planner_kind == "exact")

    def inert_settings(self) -> dict[str, str]:
        """The settings of :meth:`get_settings` that change nothing this model does, with why."""
        from sb3_iql.iql.variants import inert_settings

        return inert_settings(self.get_settings())

    # ------------------------------------------------------------------ learning
    def learn(
        self: SelfIQL,
        total_timesteps: int | None = None,
        callback: MaybeCallback = None,
        log_interval: int | None = 100,
        tb_log_name: str = "IQL",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
        engine: str = "auto",
    ) -> SelfIQL:
        """Train for ``total_timesteps`` env steps (summed over envs), or, without a budget, until the
        model's convergence rule holds.

        :param total_timesteps: the step budget. None (``model.learn()``, grid envs only): train until
            the model's ``convergence_rule`` holds (a :class:`~sb3_iql.common.callbacks.StopTrainingOnConvergence`
            is added unless ``callback`` has one), under a cap derived from the map's free cells
            (:func:`sb3_iql.utils.time_estimate.default_budget`: 10× plain Q-learning's expected steps, 1.4 M on
            GridS20-v0), which ``verbose >= 1`` prints; a run that reaches the cap unconverged warns.
        :param log_interval: dump the logs every this many episodes (None: never).
        :param engine: ``"auto"`` runs the compiled kernel (:mod:`sb3_iql.engine`, the same
            algorithm bit for bit, ~1000× faster) when nothing needs the per-step Python loop — a
            fresh run (``reset_num_timesteps=True``) on one Monitor-wrapped grid env, a constant
            learning rate, and no callback other than one
            :class:`~sb3_iql.common.callbacks.StopTrainingOnConvergence` (which the kernel implements) — and
            SB3's step loop otherwise; ``"python"`` always takes the step loop; ``"compiled"``
            insists on the kernel. The compiled path replays the step loop's log records (the same
            tags at the same steps) and records ``train/engine = compiled`` once (not in TensorBoard).
        """
        if self.env is None:
            raise ValueError("IQL.learn() needs an env: pass one to IQL(...) or call model.set_env(env)")
        check_learn_args(callback, log_interval)
        stop_cb = None
        if total_timesteps is None:
            total_timesteps, callback, stop_cb = until_converged(self, callback)
        else:
            total_timesteps = check_timesteps(total_timesteps, low=0)
        grid = self._engine_grid(engine, callback, reset_num_timesteps, int(total_timesteps))
        self._progress_bar = bool(progress_bar)  # the PACO warm start shows its progress too
        if grid is not None:  # the compiled kernel, where it runs unchanged
            self._learn_compiled(grid, int(total_timesteps), callback, log_interval, tb_log_name, progress_bar)
        else:
            self._learn_step_loop(
                total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar
            )
        if stop_cb is not None and stop_cb.stopped_episode is None:
            warnings.warn(
                f"IQL.learn(): the {stop_cb.rule_for(self)} rule did not hold within the cap of "
                f"{total_timesteps:,} env steps; call learn() again to continue, or pass a larger total_timesteps",
                stacklevel=2,
            )
        return self

    def _engine_grid(self, engine: str, callback: MaybeCallback, reset_num_timesteps: bool, total: int) -> Any:
        """The grid env that ``learn`` runs on the compiled kernel (None: SB3's step loop), ``engine`` checked;
        a run expected to take minutes says so first."""
        if engine not in ENGINES:
            raise ValueError(f"unknown engine {engine!r}; valid: {', '.join(ENGINES)}")
        grid = None if engine == "python" else self._compiled_grid(callback, reset_num_timesteps)
        if engine == "compiled" and grid is None:
            raise ValueError(
                "engine='compiled' needs a fresh run on one Monitor-wrapped grid env with a constant learning rate "
                "and no callback other than one StopTrainingOnConvergence; use engine='auto' or 'python'"
            )
        warn_if_long(self, total, callback, "compiled" if grid is not None else "python")
        return grid if total > 0 else None
