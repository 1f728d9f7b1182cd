"""Running a literature baseline over seeds, in the same terms for every method: :func:`run_baseline`
and :func:`summarise` (also importable from :mod:`sb3_iql.baselines`, which loads this module on
first use so that the registry does not load the batch runner).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from sb3_iql.baselines import WHAT, baseline_info, baseline_kwargs
from sb3_iql.baselines.qmabc import QMABC
from sb3_iql.envs import as_grid_env, unwrap_grid_env

__all__ = ["BaselineRun", "run_baseline", "summarise"]


@dataclass(frozen=True)
class BaselineRun:
    """One seed of :func:`run_baseline`, in the same terms for every method."""

    seed: int
    converged: bool  # the paper's d was reached (planner: a feasible path)
    d: int | None
    eta: int | None
    e: float | None
    success: bool  # the greedy policy (planner: the best path) reaches the goal
    path_length: float
    optimal_length: float
    seconds: float
    settled: int | None = None  # Q-learners: the episode at which the settled rule held (sb3_iql.common.metrics)

    @classmethod
    def from_learner(cls, lr: Any, seconds: float) -> BaselineRun:
        """A Q-learner of :func:`~sb3_iql.iql.many_seeds.run_batch` (a ``LearnerResult``): its final greedy
        check, on the map version it ended on; ``seconds``: its share of the batch's wall-clock."""
        c = lr.convergence
        return cls(lr.seed, c.converged, c.d, c.eta, c.e, lr.greedy_success, lr.greedy_length, lr.optimal_length,
                   seconds, lr.settled)  # fmt: skip

    @property
    def ratio(self) -> float:
        """Path length / A* optimum (``inf`` if the goal is not reached)."""
        return self.path_length / self.optimal_length if self.success else float("inf")


def run_baseline(
    name: str,
    env: Any,
    seeds: Sequence[int] | int,
    total_timesteps: int | None = None,
    stop_on_convergence: bool | str = True,
    **kw: Any,
) -> list[BaselineRun]:
    """Run a baseline for each seed; Q-learners with the compiled engine (:func:`~sb3_iql.iql.many_seeds.run_batch`,
    stopping at ``stop_on_convergence`` — the settled rule by default —, ``total_timesteps`` the budget per
    seed), the planner with :meth:`QMABC.run`."""
    from sb3_iql.iql.many_seeds import run_batch

    info = baseline_info(name)
    seed_list = list(range(seeds)) if isinstance(seeds, int) else [int(s) for s in seeds]
    # the caller's env itself, once (no map round trip): run_batch copies it where it trains, so that the
    # caller's env never moves
    grid = unwrap_grid_env(as_grid_env(env, what=WHAT))
    out = []
    if info.kind == "planner":
        for seed in seed_list:
            r = QMABC(grid.grid_map, seed, **kw).run()
            out.append(
                BaselineRun(
                    seed, r.converged, r.trials, r.eta, r.e, r.feasible, r.best_length, grid.optimal_length, r.seconds
                )
            )
        return out
    if total_timesteps is None:
        raise ValueError(f"run_baseline({name!r}) needs total_timesteps (the step budget per seed)")
    res = run_batch(grid, seed_list, total_timesteps, stop_on_convergence, **baseline_kwargs(name, **kw))
    per_seed = res.seconds / len(seed_list)
    return [BaselineRun.from_learner(lr, per_seed) for lr in res.learners]


def summarise(runs: Sequence[BaselineRun]) -> dict[str, float]:
    """Means over converged seeds (d, η, e), success count, mean path/optimal over successful seeds."""
    ok = [r for r in runs if r.converged]
    good = [r.ratio for r in runs if r.success]
    nan = float("nan")
    return {
        "converged": len(ok),
        "n": len(runs),
        "d": float(np.mean([r.d for r in ok])) if ok else nan,
        "eta": float(np.mean([r.eta for r in ok])) if ok else nan,
        "e": float(np.mean([r.e for r in ok])) if ok else nan,
        "success": len(good),
        "ratio": float(np.mean(good)) if good else nan,
        "optimal": sum(abs(x - 1.0) < 1e-9 for x in good),
        "seconds": float(np.mean([r.seconds for r in runs])) if runs else nan,
    }
