"""The paper's Tables 9–14 re-run under ``preset="paper"`` and ``preset="paper-converging"``.

One command writes docs/reproduction.md::

    sb3-iql reproduce --seeds 20 --out docs/reproduction.md

For each preset and map (S10, S20, S30) it trains, with the compiled engine
(:func:`sb3_iql.iql.many_seeds.run_batch`, one learner per seed), the rows of Tables 9–11 — variants a and b
(Euclidean raw reward), c and d with the Chebyshev and the Manhattan distance — and the literature
baselines of Tables 13–14 (FIQL, PP-QL-based CPP, DFQL: :mod:`sb3_iql.baselines`, run under the
preset's α, γ, Q0 and ε, so every method explores alike; QMABC, a planner whose d counts colony
iterations). Every Q-learner stops at the preset's rule (both presets: the paper's d) or at the
budget. :mod:`sb3_iql.paper.report` writes the Markdown: the paper's numbers beside ours,
mean ± 95 % CI over seeds.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sb3_iql.experiments.reports import mean_ci
from sb3_iql.grid.maps import BUILTIN_MAP_NAMES
from sb3_iql.iql.settings import DEFAULTS
from sb3_iql.iql.variants import PRESETS as KNOWN_PRESETS
from sb3_iql.iql.variants import variant_kwargs
from sb3_iql.utils.checks import check_seeds

MAPS = BUILTIN_MAP_NAMES  # the paper's three maps
PRESETS = tuple(KNOWN_PRESETS)
#: Tables 9–11: (variant, UCH distance); a and b have no UCH ("-": the Euclidean raw reward of eq. 2)
TABLE_ROWS = (("a", "-"), ("b", "-"), ("c", "chebyshev"), ("c", "manhattan"), ("d", "chebyshev"), ("d", "manhattan"))
#: Tables 13–14's literature baselines, in the paper's order
BASELINE_ROWS = ("fiql", "ppql", "dfql", "qmabc")
#: step budget per learner and map: 10× compare's default, so a run that does not converge has had
#: ~10⁵ (S10) to ~10⁴ (S30) episodes' worth of steps to do so
BUDGETS = {"S10": 2_000_000, "S20": 6_000_000, "S30": 15_000_000}
#: IQL's exploration settings (the ε schedule): a preset's apply instead of a baseline's own
EXPLORATION_KEYS = tuple(k for k in DEFAULTS if k.startswith("exploration_"))


@dataclass
class Row:
    """One row of the report: a method under a preset on a map, over seeds."""

    preset: str
    map: str
    algo: str  # "iql" or a baseline name
    variant: str = "-"
    distance: str = "-"
    n: int = 0
    converged: int = 0
    eta: tuple[float, float] = (float("nan"), float("nan"))
    d: tuple[float, float] = (float("nan"), float("nan"))
    e: tuple[float, float] = (float("nan"), float("nan"))
    episodes: float = float("nan")  # mean episodes run (to the stop or the budget)
    steps: float = float("nan")  # mean env steps run
    success: int = 0  # seeds whose final greedy path reaches the goal
    ratio: float = float("nan")  # mean final greedy length / A* optimum, over those seeds
    optimal: int = 0  # seeds whose final greedy path is exactly optimal
    paco_ant_steps: float = float("nan")
    seconds: float = float("nan")  # mean wall-clock per seed, warm start included
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def key(self) -> tuple[str, str, str]:
        return (self.algo if self.algo != "iql" else self.variant, self.distance, self.map)

    @property
    def means(self) -> tuple[float, float, float]:
        return self.eta[0], self.d[0], self.e[0]


def _ci(values: Sequence[float]) -> tuple[float, float]:
    mean, half, _ = mean_ci(values)
    return mean, half


def _iql_kwargs(algo: str, variant: str, distance: str) -> dict[str, Any]:
    """The IQL arguments of a row (a baseline's own ε schedule removed: the preset's applies)."""
    if algo == "iql":
        return variant_kwargs(variant) | ({"distance": distance} if distance != "-" else {})
    from sb3_iql.baselines import baseline_kwargs

    return {k: v for k, v in baseline_kwargs(algo).items() if k not in EXPLORATION_KEYS}


def run_row(
    preset: str, map_name: str, algo: str, variant: str, distance: str, seeds: list[int], budget: int, n_jobs: int
) -> Row:
    """Train (or plan) one row over ``seeds``."""
    row = Row(preset, map_name, algo, variant, distance, n=len(seeds))
    if algo == "qmabc":
        from sb3_iql.baselines.run import run_baseline

        runs = run_baseline("qmabc", map_name, seeds)
        ok = [r for r in runs if r.converged]
        row.converged = len(ok)
        row.eta, row.d, row.e = (_ci([getattr(r, k) for r in ok]) for k in ("eta", "d", "e"))
        good = [r for r in runs if r.success]
        row.success, row.optimal = len(good), sum(abs(r.ratio - 1) < 1e-9 for r in good)
        row.ratio = float(np.mean([r.ratio for r in good])) if good else float("nan")
        row.seconds = float(np.mean([r.seconds for r in runs]))
        return row
    from sb3_iql.iql.many_seeds import run_batch

    kw = _iql_kwargs(algo, variant, distance)
    res = run_batch(map_name, seeds, budget, True, n_jobs=n_jobs, preset=preset, **kw)  # the env is built there
    conv = [lr.convergence for lr in res.learners if lr.convergence.converged]
    row.converged = len(conv)
    row.eta, row.d, row.e = (_ci([getattr(c, k) for c in conv]) for k in ("eta", "d", "e"))
    row.episodes = float(np.mean([lr.episodes.n_episodes for lr in res.learners]))
    row.steps = float(np.mean([lr.timesteps for lr in res.learners]))
    learners = [lr for lr in res.learners if lr.greedy_success]
    row.success, row.optimal = len(learners), sum(lr.optimal for lr in learners)
    row.ratio = float(np.mean([lr.ratio for lr in learners])) if learners else float("nan")
    paco = [lr.warm_stats["paco/ant_steps"] for lr in res.learners if "paco/ant_steps" in lr.warm_stats]
    row.paco_ant_steps = float(np.mean(paco)) if paco else float("nan")
    row.seconds = float(np.mean([lr.seconds for lr in res.learners]))
    return row


def plan(maps: Sequence[str], presets: Sequence[str], baselines: Sequence[str]) -> list[tuple[str, str, str, str, str]]:
    """Every ``(preset, map, algo, variant, distance)`` row to run, in report order."""
    out = []
    for preset in presets:
        for m in maps:
            out += [(preset, m, "iql", v, dist) for v, dist in TABLE_ROWS]
            out += [(preset, m, b, "-", "-") for b in baselines]
    return out


def run_reproduction(
    seeds: int | Sequence[int] = 20,
    maps: Sequence[str] = MAPS,
    presets: Sequence[str] = PRESETS,
    baselines: Sequence[str] = BASELINE_ROWS,
    budgets: dict[str, int] | None = None,
    n_jobs: int | None = None,
    on_row: Callable[[Row], None] | None = None,
) -> list[Row]:
    """All rows of the report (see the module docstring).

    :param seeds: ``n`` for seeds ``0 .. n-1``, or the seeds.
    :param budgets: map → step budget per learner (default :data:`BUDGETS`).
    :param n_jobs: threads of :func:`~sb3_iql.iql.many_seeds.run_batch` (default: the core count).
    :param on_row: called with each finished row (progress).
    """
    import os

    seed_list = check_seeds(seeds)  # bounded before anything is allocated
    checks = ((maps, MAPS, "map"), (presets, PRESETS, "preset"), (baselines, BASELINE_ROWS, "baseline"))
    for given, valid, what in checks:
        bad = [x for x in given if x not in valid]
        if bad:
            raise ValueError(f"unknown {what} {', '.join(map(repr, bad))}; valid: {', '.join(valid)}")
    budgets = {**BUDGETS, **(budgets or {})}
    jobs = n_jobs or os.cpu_count() or 1
    rows = []
    for preset, m, algo, variant, dist in plan(maps, presets, baselines):
        row = run_row(preset, m, algo, variant, dist, seed_list, int(budgets[m]), jobs)
        rows.append(row)
        if on_row is not None:
            on_row(row)
    return rows
