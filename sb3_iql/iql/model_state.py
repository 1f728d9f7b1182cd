"""The state of a tabular model that its helpers read and write (the warm start, the map-change adapter, the
stopping callback, map knowledge across queries), as public properties of the model, so that no module reaches
into another's private attributes. The values stay in the model's private attributes, as before: those SB3
saves (``_warm_started``, ``_tracker``) load from a zip saved before these properties existed, and the others
are rebuilt after a load as they always were."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from stable_baselines3.common.vec_env import VecEnv

    from sb3_iql.changing.adapter import MapAdapter
    from sb3_iql.common.metrics import ConvergenceTracker, GreedyCheck
    from sb3_iql.engine import GridTables
    from sb3_iql.iql.uch import RewardShaping
    from sb3_iql.iql.variant_parts import Variant


class ModelState:
    """A mixin of :class:`~sb3_iql.iql.tabular.TabularQAlgorithm`: what its helpers may read and set."""

    env: VecEnv | None
    _shaping: RewardShaping | None
    _tracker: ConvergenceTracker
    _tables: GridTables | None
    _last_greedy: GreedyCheck | None
    _warm_started: bool

    def variant_on(self, env: VecEnv) -> Variant:
        """The warm start and the shaping of the model's settings on ``env``."""
        raise NotImplementedError

    def refresh_variant(self) -> Variant:
        """The variant of the model's env (:meth:`variant_on`, cached), its shaping made the model's
        (:attr:`shaping`): after the env or its goal changed."""
        assert self.env is not None
        variant = self.variant_on(self.env)
        self._shaping = variant.shaping
        return variant

    @property
    def shaping(self) -> RewardShaping | None:
        """The reward shaping of the current run on the model's env (None: none)."""
        return self._shaping

    @property
    def warm_started(self) -> bool:
        """Whether the table is initialised (by its warm start, a loaded table or a carried bound): ``learn``
        runs the warm start only while this is False."""
        return bool(getattr(self, "_warm_started", False))

    @warm_started.setter
    def warm_started(self, value: bool) -> None:
        self._warm_started = bool(value)

    @property
    def map_adapter(self) -> MapAdapter | None:
        """The learner's side of a changing map (:mod:`sb3_iql.changing.adapter`), kept across ``learn`` calls
        (None: none yet)."""
        adapter: Any = self.__dict__.get("_map_adapter")
        return adapter

    @map_adapter.setter
    def map_adapter(self, adapter: MapAdapter | None) -> None:
        self.__dict__["_map_adapter"] = adapter

    @property
    def checks_greedy(self) -> bool:
        """Whether the model plays its own greedy check after each training episode (on a grid env)."""
        return getattr(self, "_tables", None) is not None

    @property
    def last_greedy(self) -> GreedyCheck | None:
        """The greedy check after the latest training episode of the step loop (None: none yet)."""
        return getattr(self, "_last_greedy", None)

    @property
    def tracker(self) -> ConvergenceTracker:
        """The convergence records of the model's training episodes and greedy checks."""
        return self._tracker
