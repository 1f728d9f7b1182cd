"""A run's settings as the engine reads them: the learning settings, the stopping rule, and the record the
kernel takes (:class:`KernelSettings`, built by :meth:`LearnSettings.kernel`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

#: ``planning_steps`` meaning "until the queue is empty" (the exact planner: until the values are exact)
UNTIL_EMPTY = int(np.iinfo(np.int64).max // 4)

#: the rules a learner can stop at, the project's one list of them: the settled rule (IQL's default) and the
#: paper's d (W equal successful episodes); :mod:`sb3_iql.common.metrics` says what each one is
CONVERGENCE_RULES = ("settled", "paper")
#: the kernel's stopping rules → their codes: "none" (run the budget out) and each of :data:`CONVERGENCE_RULES`
STOP_RULES = {"settled": 2, "paper": 1, "none": 0}
assert set(STOP_RULES) == {"none", *CONVERGENCE_RULES}


class KernelSettings(NamedTuple):
    """What the kernel reads of a run's settings, the same for every call of the run."""

    total: int  # the run's step budget
    lr: float
    gamma: float
    eps_initial: float
    eps_final: float
    eps_fraction: float
    eps_decay: float  # <= 0: the linear schedule over timesteps
    learning_starts: int
    window: int  # W of both stopping rules
    tolerance: float  # settled: largest Bellman residual along the greedy path
    track_greedy: bool  # play the greedy check after every episode
    plan_n: int  # planning backups after each real step (0: none; sb3_iql.engine.sweeping)
    plan_theta: float  # smallest Bellman error queued for a backup
    plan_exact: bool  # the exact planner (sb3_iql.engine.exact) instead of the sweep


@dataclass(frozen=True)
class LearnSettings:
    """IQL's learning settings as numbers (``eps_decay = 0``: the linear schedule over timesteps)."""

    learning_rate: float
    gamma: float
    eps_initial: float = 0.0
    eps_final: float = 0.0
    eps_fraction: float = 0.1
    eps_decay: float = 0.0
    learning_starts: int = 0
    #: planning backups after each real step (0: none; :data:`~sb3_iql.engine.sweeping.UNTIL_EMPTY`)
    planning_steps: int = 0
    #: smallest Bellman error a planning backup is queued for
    planning_threshold: float = 1e-9
    #: plan with the exact incremental planner (:mod:`sb3_iql.engine.exact`) instead of the sweep
    planning_exact: bool = False

    def __post_init__(self) -> None:
        if self.planning_exact and self.planning_steps != UNTIL_EMPTY:
            raise ValueError("planning_exact needs planning_steps = UNTIL_EMPTY (the exact planner repairs fully)")

    def kernel(self, total: int, stop: StopRule, track_greedy: bool) -> KernelSettings:
        """The kernel's record of these settings for a run of ``total`` steps stopped by ``stop``."""
        return KernelSettings(
            int(total), float(self.learning_rate), float(self.gamma), float(self.eps_initial), float(self.eps_final),
            float(self.eps_fraction), float(self.eps_decay), int(self.learning_starts), int(stop.window),
            float(stop.tolerance), bool(track_greedy), int(self.planning_steps), float(self.planning_threshold),
            bool(self.planning_exact),
        )  # fmt: skip


@dataclass(frozen=True)
class StopRule:
    """When the kernel stops: ``"none"``, ``"paper"`` (the paper's d: ``window`` equal successful
    episodes) or ``"settled"`` (the greedy path unchanged over ``window`` greedy checks and its largest
    Bellman residual at most ``tolerance``; see :mod:`sb3_iql.common.metrics`)."""

    rule: str = "none"
    window: int = 10
    tolerance: float = 1e-3

    def __post_init__(self) -> None:
        if self.rule not in STOP_RULES:
            raise ValueError(f"unknown stopping rule {self.rule!r}; valid: {', '.join(STOP_RULES)}")
        if int(self.window) != self.window or self.window < 1:
            raise ValueError(f"window must be a positive integer, got {self.window!r}")
        if not (isinstance(self.tolerance, int | float) and self.tolerance >= 0 and math.isfinite(self.tolerance)):
            raise ValueError(f"tolerance must be a finite number >= 0, got {self.tolerance!r}")
