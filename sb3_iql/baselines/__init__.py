"""The IQL paper's literature baselines (§4.3): FIQL, DFQL, PP-QL-based CPP and QMABC.

**Re-implementations from public descriptions**: no code of any of them is public and their method
sections could not be read (docs/baselines.md lists the public sources). Each module says what is
verified [V] and what is an inferred choice [I]; every [I] choice is a named parameter.
docs/baselines.md measures them beside plain Q-learning and IQL.

The three Q-learning baselines are built from IQL's own parts, a warm-start callback and/or a
reward shaping on the same :class:`~sb3_iql.IQL`, so a comparison isolates the idea:

========  ==========================================  ==========================================
name      Q-table initialisation                      reward (on top of the env's −ℓ)
========  ==========================================  ==========================================
``fiql``  FPA over waypoint paths (:mod:`.fiql`)      static + dynamic, Euclidean (:mod:`.hao`)
``dfql``  artificial potential field (:mod:`.dfql`)   static + dynamic, Manhattan (:mod:`.hao`)
``ppql``  none (``q_init``)                           predator–prey (:mod:`.ppql`)
========  ==========================================  ==========================================

All three explore ε-greedily with a per-episode decay (ε0 = 0.5, δ = 0.99, floor 0) and keep IQL's
α, γ and ``q_init``. ``qmabc`` (:mod:`.qmabc`) is a bee-colony planner, not a Q-table learner; its
trials are colony iterations.

>>> from sb3_iql.baselines import baseline_kwargs, make_baseline
>>> from sb3_iql.iql.many_seeds import run_batch
>>> run_batch("GridS20-v0", seeds=20, total_timesteps=600_000, **baseline_kwargs("dfql"))  # doctest: +SKIP
>>> make_baseline("fiql", "GridS20-v0", seed=0).learn(100_000)  # an IQL model  # doctest: +SKIP
>>> make_baseline("qmabc", "GridS20-v0", seed=0).run().best_length  # doctest: +SKIP

Layer 9 of 12: may import every layer up to ``iql``.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from sb3_iql.baselines.dfql import APFWarmStart, dfql
from sb3_iql.baselines.fiql import FPAWarmStart, fiql, run_fpa
from sb3_iql.baselines.hao import HaoReward
from sb3_iql.baselines.ppql import PredatorPreyReward, ppql
from sb3_iql.baselines.qmabc import QMABC, QMABCResult, run_qmabc
from sb3_iql.envs import as_grid_env, unwrap_grid_env
from sb3_iql.envs import grid_map_of as _grid_map_of
from sb3_iql.grid.maps import GridMap

#: who asks, in the message of an env that holds no map
WHAT = "the literature baselines"


@dataclass(frozen=True)
class BaselineInfo:
    """One baseline of the registry: its kind, what it is, its source and how to configure it."""

    name: str
    kind: str  # "q-learning" (IQL kwargs) or "planner" (QMABC)
    title: str
    citation: str
    configure: Callable[..., Any]  # q-learning: params -> IQL kwargs; planner: the planner class


BASELINES: dict[str, BaselineInfo] = {
    "fiql": BaselineInfo(
        "fiql",
        "q-learning",
        "FPA-initialised Q-learning with static + dynamic reward",
        "Hao et al., PLoS ONE 18(3): e0283751, 2023, doi:10.1371/journal.pone.0283751",
        fiql,
    ),
    "dfql": BaselineInfo(
        "dfql",
        "q-learning",
        "Dynamic and fast Q-learning: APF Q-table, Manhattan static + dynamic reward, ε decay",
        "Hao, Du, Yan, Ocean Engineering 270: 113632, 2023, doi:10.1016/j.oceaneng.2023.113632",
        dfql,
    ),
    "ppql": BaselineInfo(
        "ppql",
        "q-learning",
        "Predator-prey reward Q-learning (coverage planner adapted to start → goal)",
        "Zhang, Cai, Pang, IEEE Access 11: 29673–29683, 2023, doi:10.1109/ACCESS.2023.3255007",
        ppql,
    ),
    "qmabc": BaselineInfo(
        "qmabc",
        "planner",
        "Q-learning-controlled multi-strategy artificial bee colony over waypoint paths",
        "Ni et al., Expert Systems with Applications 121303, 2024, doi:10.1016/j.eswa.2023.121303",
        QMABC,
    ),
}


def _info(name: str) -> BaselineInfo:
    if name not in BASELINES:
        raise ValueError(f"unknown baseline {name!r}; valid: {', '.join(BASELINES)}")
    return BASELINES[name]


def _split(info: BaselineInfo, kw: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """The baseline's own parameters and the remaining :class:`~sb3_iql.IQL` arguments."""
    from sb3_iql.iql import IQL

    own = set(inspect.signature(info.configure).parameters)
    iql_params = set(inspect.signature(IQL.__init__).parameters) - {"self", "policy", "env", "seed"}
    unknown = set(kw) - own - iql_params
    if unknown:
        raise ValueError(f"unknown arguments {sorted(unknown)} for baseline {info.name!r}")
    return {k: v for k, v in kw.items() if k in own}, {k: v for k, v in kw.items() if k not in own}


def baseline_kwargs(name: str, **kw: Any) -> dict[str, Any]:
    """The :class:`~sb3_iql.IQL` / :func:`~sb3_iql.iql.many_seeds.run_batch` keyword arguments of a Q-learning
    baseline (``fiql``, ``dfql``, ``ppql``). ``kw`` mixes the baseline's own parameters (see its
    module) and any other IQL argument (``gamma=``, ``learning_rate=``, ...), which override."""
    info = _info(name)
    if info.kind != "q-learning":
        raise ValueError(f"{name!r} is a planner, not a Q-learning baseline: use make_baseline({name!r}, env).run()")
    own, rest = _split(info, kw)
    return {**info.configure(**own), **rest}


def grid_map_of(env: Any) -> GridMap:
    """The map of a GridMap, a built-in map name (``"S20"``), a grid env id or a grid env
    (:func:`sb3_iql.envs.grid_map_of`)."""
    return _grid_map_of(env, WHAT)


def make_baseline(name: str, env: Any, seed: int | None = None, **kw: Any) -> Any:
    """A configured baseline on ``env`` (an env id, a :class:`GridMap`, a map name or a grid env).

    ``fiql``/``dfql``/``ppql``: an :class:`~sb3_iql.IQL` model (call ``.learn``); ``qmabc``: a
    :class:`~sb3_iql.baselines.qmabc.QMABC` planner (call ``.run()``). Deterministic for ``seed``.
    """
    info = _info(name)
    if info.kind == "planner":
        return QMABC(grid_map_of(env), seed, **kw)
    from sb3_iql.iql import IQL

    return IQL(as_grid_env(env, what=WHAT), seed=seed, **baseline_kwargs(name, **kw))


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
    from sb3_iql.iql.many_seeds import greedy_info, run_batch

    info = _info(name)
    seed_list = list(range(seeds)) if isinstance(seeds, int) else [int(s) for s in seeds]
    # the caller's env itself, once (no map round trip): run_batch copies it where it trains, and the
    # greedy check plays on version_env(v), a copy, so that the caller's env never moves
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
    for lr in res.learners:
        final = grid.version_env(int(lr.episodes.extra.get("version", 0)))  # a map that changes: its last version
        g = greedy_info(lr.q_table, final)
        c = lr.convergence
        out.append(
            BaselineRun(lr.seed, c.converged, c.d, c.eta, c.e, bool(g["success"]), float(g["path_length"]),
                        final.optimal_length, per_seed, lr.settled)
        )  # fmt: skip
    return out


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


__all__ = [
    "BASELINES",
    "QMABC",
    "APFWarmStart",
    "BaselineInfo",
    "BaselineRun",
    "FPAWarmStart",
    "HaoReward",
    "PredatorPreyReward",
    "QMABCResult",
    "baseline_kwargs",
    "grid_map_of",
    "make_baseline",
    "run_baseline",
    "run_fpa",
    "run_qmabc",
    "summarise",
]
