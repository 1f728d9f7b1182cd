"""Many independent IQL learners on one grid map: :func:`run_batch` over the compiled engine.

:func:`run_batch` trains one learner per seed with exactly the algorithm of :meth:`IQL.learn
<sb3_iql.IQL.learn>` on a single env (``DummyVecEnv`` of the grid env), through the numba kernel
of :mod:`sb3_iql.engine`: same seed, same Q-table and episode lengths as the Python path (tests
check it bit for bit). Learners run in a thread pool of ``n_jobs`` threads (default: the core
count); the kernel releases the GIL, so the threads use every core.

Every learner reports its costs next to its result: env steps, the warm start's work (PACO's ant
steps and seconds) and wall-clock with the warm start included, and — with ``track_greedy`` — the
time to the optimum (the first step after which the greedy path stays optimal, measured against
the exact planner's optimum).

Restrictions of the compiled path: a constant ``learning_rate`` (no schedule), a
:class:`~sb3_iql.GridEnv` (no other env), and no per-step callbacks — use ``IQL.learn`` for those.

A batch expected to take more than a minute says so first (a ``UserWarning`` from
:mod:`sb3_iql.utils.time_estimate`). Ctrl-C stops every learner at its next chunk of
:data:`CHUNK_STEPS` steps (well under a second on the maps of docs/scaling.md) and raises
:class:`BatchInterrupted`, whose ``result`` holds the learners that had finished.
"""

from __future__ import annotations

import dataclasses
import os
import threading
import time
import warnings
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_EXCEPTION, Future, ThreadPoolExecutor, wait
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sb3_iql.common.metrics import Convergence, ConvergenceTracker, GreedyCheck, is_optimal
from sb3_iql.common.recovery import OptimumWatch
from sb3_iql.engine import Episodes, GridTables, LearnSettings, RunOptions, StopRule, greedy_path
from sb3_iql.engine.settings import CONVERGENCE_RULES, STOP_RULES
from sb3_iql.engine.sweeping import ShapingTables, new_model
from sb3_iql.envs import GridEnv, as_grid_env
from sb3_iql.grid.maps import GridMap
from sb3_iql.iql.adaptive import new_adapter, version_shaping, versioned_tables
from sb3_iql.iql.learner import Learner, LearnerSpec
from sb3_iql.iql.policies import TableModel
from sb3_iql.paco.search import stop_when
from sb3_iql.utils.checks import check_count, check_seeds, check_timesteps
from sb3_iql.utils.episode_sample import DEFAULT_LIMIT, check_limit
from sb3_iql.utils.time_estimate import warning


@dataclass
class LearnerResult:
    """One learner of a batch.

    :ivar convergence: the paper's η, d, e of its training episodes.
    :ivar settled: the 1-based episode at which the settled rule held (None: never, or not checked).
    :ivar stopped: training stopped at the stopping rule (else the budget ran out).
    :ivar timesteps: env steps taken.
    :ivar warm_stats: the warm start's costs (``paco_seconds``, ``paco_ant_steps``, ``paco_best_length``).
    :ivar seconds: wall-clock of this learner, warm start included.
    :ivar to_optimum: ``(episodes, env steps)`` after which the greedy path stays optimal (needs
        ``track_greedy``; None: not optimal at the end, or not tracked).
    :ivar greedy_path: the cells ``(row, col)`` of the final greedy check's path, the start first, as the
        check walked it (a failed one ends before a blocked move, at a revisited cell or when its moves ran out).

    The numbers are exact for any budget (streamed while it runs); ``episodes`` holds every episode's
    records up to ``keep_episodes``, then every ``episodes.stride``-th (:mod:`sb3_iql.utils.episode_sample`).
    """

    seed: int
    q_table: np.ndarray
    initial_table: np.ndarray
    episodes: Episodes
    convergence: Convergence
    settled: int | None
    greedy_length: float
    greedy_success: bool
    optimal_length: float
    warm_stats: dict[str, float] = field(default_factory=dict)
    seconds: float = 0.0
    to_optimum: tuple[int, int] | None = None
    #: planning backups over the episodes of :attr:`to_optimum` (None where it is None)
    backups_to_optimum: int | None = None
    greedy_path: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), dtype=np.int64))

    @property
    def episode_lengths(self) -> np.ndarray:
        return self.episodes.lengths

    @property
    def episode_returns(self) -> np.ndarray:
        return self.episodes.returns

    @property
    def episode_successes(self) -> np.ndarray:
        return self.episodes.successes

    @property
    def timesteps(self) -> int:
        return self.episodes.timesteps

    @property
    def backups(self) -> int:
        """Planning backups taken (0 without ``planning_steps``), beside :attr:`timesteps`."""
        return self.episodes.total_backups

    @property
    def stopped(self) -> bool:
        return self.episodes.stopped

    @property
    def ratio(self) -> float:
        """Final greedy path length over the optimum (nan if the greedy path fails)."""
        return self.greedy_length / self.optimal_length if self.greedy_success else float("nan")

    @property
    def optimal(self) -> bool:
        """The final greedy path is exactly optimal."""
        return self.greedy_success and is_optimal(self.greedy_length, self.optimal_length)

    def record(self) -> dict[str, Any]:
        """This learner as a results record (the fields of a tabular cell of
        :func:`~sb3_iql.experiments.runner.run_cell`): the paper's η, d, e, the costs (env steps, episodes,
        backups, PACO's work), the final greedy path and the optimum of the map it ended on and, on a map that
        changes, its recoveries."""
        c, n, to_opt, stats = self.convergence, self.episodes.n_episodes, self.to_optimum, self.warm_stats
        rec: dict[str, Any] = {"converged": c.converged, "eta": c.eta, "d": c.d, "e": c.e, "n_episodes": n}
        rec |= {"timesteps": self.timesteps, "greedy_success": self.greedy_success, "path": self.greedy_path.tolist()}
        rec |= {"stopped": self.stopped, "stopped_at": n if self.stopped else None}
        rec |= {"steps_to_optimum": to_opt[1] if to_opt else None, "episodes_to_optimum": to_opt[0] if to_opt else None}
        rec |= {"paco_ant_steps": stats.get("paco/ant_steps"), "paco_seconds": stats.get("paco/seconds")}
        rec |= {"backups": self.backups, "backups_to_optimum": self.backups_to_optimum}
        rec["greedy_length"] = self.greedy_length if self.greedy_success else None
        changes = self.episodes.extra.get("recoveries")
        if changes is not None:
            rec |= {"map_changes": [change["episode"] for change in changes], "recoveries": changes}
        rec["optimal_length"] = self.optimal_length
        return rec


#: steps per kernel call: a Ctrl-C is seen between two calls (≈ 0.2 s at the compiled rate); a learner that
#: plans takes a sixteenth of it (its steps cost planning work: up to ≈ 1 µs each while it explores)
CHUNK_STEPS = 1 << 22


@dataclass
class BatchResult:
    """All learners of :func:`run_batch`, in seed order, plus the wall-clock of the batch."""

    learners: list[LearnerResult]
    seconds: float
    variant: str

    @property
    def q_tables(self) -> np.ndarray:
        """``(n, S, A)``."""
        return np.stack([lr.q_table for lr in self.learners])

    @property
    def timesteps(self) -> int:
        return int(sum(lr.timesteps for lr in self.learners))


class BatchInterrupted(KeyboardInterrupt):
    """Ctrl-C stopped :func:`run_batch`; :attr:`result` holds the learners that had finished (in seed order)."""

    def __init__(self, result: BatchResult, n_seeds: int) -> None:
        super().__init__(
            f"run_batch: interrupted; {len(result.learners)} of {n_seeds} learners had finished (kept in .result)"
        )
        self.result = result


class _Cancelled(Exception):
    """Raised inside a learner's thread at its next chunk once the batch is interrupted."""


def prepare(env: str | GridMap | GridEnv, seed: int, **iql_kwargs: Any) -> tuple[Learner, GridEnv, Any]:
    """The learner whose settings every learner of a batch shares (:class:`~sb3_iql.iql.learner.Learner`, no SB3
    model), its grid env and warm start.

    A given :class:`GridEnv` is copied (:func:`~sb3_iql.envs.fresh_grid_env`): a map that changes must start at
    its first version whatever the caller's env has been through."""
    grid = as_grid_env(env, fresh=True, what="run_batch").unwrapped  # gymnasium's wrappers are not stepped
    if not isinstance(grid, GridEnv):
        raise ValueError("run_batch needs a grid env")
    learner = Learner.from_kwargs(grid, seed=seed, **iql_kwargs)
    if callable(learner.settings.learning_rate):
        raise ValueError("the batch engine needs a constant learning_rate; use IQL.learn for schedules")
    return learner, grid, learner.warm


def stop_rule_of(stop_on_convergence: bool | str, learner: Learner) -> StopRule:
    """The kernel's :class:`~sb3_iql.engine.StopRule` for ``run_batch``'s ``stop_on_convergence``."""
    if stop_on_convergence is True:
        name = learner.convergence_rule  # "settled" unless the learner's preset says otherwise
    elif stop_on_convergence is False:
        name = "none"
    else:
        name = str(stop_on_convergence)
        if name not in STOP_RULES:
            valid = ", ".join(repr(rule) for rule in CONVERGENCE_RULES)
            raise ValueError(f"stop_on_convergence must be True, False, {valid} or 'none', got {name!r}")
    window = learner.settled_window if name == "settled" else learner.convergence_window
    return StopRule(name, window, learner.convergence_tolerance)


def run_batch(
    env: str | GridMap | GridEnv,
    seeds: Sequence[int] | int,
    total_timesteps: int,
    stop_on_convergence: bool | str = True,
    n_jobs: int | None = None,
    track_greedy: bool = False,
    keep_episodes: int | None = DEFAULT_LIMIT,
    **iql_kwargs: Any,
) -> BatchResult:
    """Train one IQL learner per seed with the compiled kernel.

    :param env: an env id (``"GridS20-v0"``), a :class:`GridMap` or a :class:`GridEnv`.
    :param seeds: the learners' seeds, or ``n`` for seeds ``0 .. n-1``.
    :param total_timesteps: step budget per learner (any size: memory is bounded by ``keep_episodes``).
    :param stop_on_convergence: ``True``: stop at the learner's ``convergence_rule`` (the settled rule
        unless a preset says otherwise); ``"settled"``: the greedy path unchanged and its Bellman
        residual within the learner's ``convergence_tolerance`` (see :mod:`sb3_iql.common.metrics`);
        ``"paper"``: at the paper's d; ``False``: run the whole budget.
    :param n_jobs: threads (default: ``os.cpu_count()``).
    :param track_greedy: play the greedy check after every episode (for the time to the optimum).
    :param keep_episodes: per-episode records each learner keeps in full (``episodes``); past that many
        episodes they are decimated to every ``stride``-th, so memory stays bounded whatever the budget.
        d, settled, the time to the optimum and the totals are exact either way. None: keep all.
    :param iql_kwargs: any :class:`~sb3_iql.IQL` argument (variant, preset, γ, ε schedule, ...).
    :return: per-learner Q-tables, episode statistics, :class:`~sb3_iql.common.metrics.Convergence` and costs.
    :raises BatchInterrupted: on Ctrl-C, once every thread has stopped (within a kernel chunk); its
        ``result`` holds the learners that had finished.
    """
    seed_list = check_seeds(seeds)
    keep = check_limit(keep_episodes)
    total_timesteps = check_timesteps(total_timesteps)
    workers = (os.cpu_count() or 1) if n_jobs is None else check_count(n_jobs, "n_jobs")
    t0 = time.perf_counter()
    try:  # the shared set-up: seconds on a large map
        learner, grid, warm = prepare(env, seed_list[0], **iql_kwargs)
        stop = stop_rule_of(stop_on_convergence, learner)
        spec = LearnerSpec.of(
            learner, grid, stop, warm=warm, q_start=learner.initial_table(),
            changing=_changing(learner, grid, warm),  # a map with a schedule: every version, a fresh adapter each
            track_greedy=track_greedy, keep_episodes=keep,
        )  # fmt: skip
    except KeyboardInterrupt:
        raise BatchInterrupted(BatchResult([], time.perf_counter() - t0, "?"), len(seed_list)) from None
    _warn_if_long(learner, grid, warm, total_timesteps, stop, len(seed_list), int(workers))
    cancel = threading.Event()

    def one(seed: int) -> LearnerResult:
        return train_learner(spec, seed, int(total_timesteps), cancel)

    return _run_learners(one, seed_list, int(workers), cancel, learner.variant, t0)


def train_learner(spec: LearnerSpec, seed: int, total_timesteps: int, cancel: threading.Event) -> LearnerResult:
    """One learner of a batch: its warm start for ``seed``, a kernel run of up to ``total_timesteps`` steps
    (stopped by ``spec.stop``; ``cancel`` set: stopped at the next chunk), and its result."""
    t1 = time.perf_counter()

    def progress(done: int, total: int) -> None:  # between two kernel chunks, in the learner's thread
        if cancel.is_set():
            raise _Cancelled

    settings = spec.settings
    assert spec.q_start is not None  # a batch's spec has its table before the warm start
    table, stats, detail = _start_table(spec.warm, spec.grid, spec.q_start, seed, cancel)
    q = np.ascontiguousarray(table, dtype=np.float64).copy()
    versions, handler = spec.changing(detail) if spec.changing else (None, None)
    planner = new_model(*q.shape) if settings.planning_steps > 0 else None
    # the run's numbers are streamed (exact for any budget); the per-episode records are kept up to keep_episodes
    tracker = ConvergenceTracker(spec.window, spec.stop.tolerance, keep_episodes=2, settled_window=spec.settled_window)
    optima = _optima(spec.grid, versions)
    watch = OptimumWatch(optima, 0 if versions is None else versions.version) if spec.track_greedy else None
    options = RunOptions(
        track_greedy=spec.track_greedy,
        trackers=[tracker],
        watch=watch,
        chunk_steps=CHUNK_STEPS if settings.planning_steps == 0 else CHUNK_STEPS >> 4,
        progress=progress,
        keep_episodes=spec.keep_episodes,
    )
    eps = spec.train(q, np.random.default_rng(seed), total_timesteps, options, planner, versions, handler)
    if handler is not None:
        eps.extra["adaptations"] = handler.events
    conv = _convergence(tracker, eps, spec.window)
    final, path, optimal = _final_state(spec, q, eps, versions)
    to_opt, to_opt_backups = _to_optimum(watch, eps, versions, optima[0])
    return LearnerResult(
        seed=seed, q_table=q, initial_table=table, episodes=eps, convergence=conv, settled=tracker.settled,
        greedy_length=final.length, greedy_success=final.success, optimal_length=optimal, warm_stats=stats,
        seconds=time.perf_counter() - t1, to_optimum=to_opt, backups_to_optimum=to_opt_backups, greedy_path=path,
    )  # fmt: skip


def _start_table(
    warm: Any, grid: GridEnv, q_start: np.ndarray, seed: int, cancel: threading.Event
) -> tuple[np.ndarray, dict[str, float], Any]:
    """A learner's initial table, its warm start's costs and the warm start's detail (PACO's result, or None)."""
    if warm is None:
        return q_start, {}, None
    with stop_when(cancel.is_set):  # PACO too stops at its next iteration on Ctrl-C
        built = warm.build(grid, q_start.copy(), seed)
    return np.asarray(built.table, dtype=np.float64), built.stats, built.detail


def _optima(grid: GridEnv, versions: Any) -> list[float]:
    """The optimal length of every map version of the run (one without a schedule)."""
    if versions is None:
        return [grid.optimal_length]
    return [grid.version_tables(k).optimal_length for k in range(len(versions.tables))]


def _convergence(tracker: ConvergenceTracker, eps: Episodes, window: int) -> Convergence:
    """The paper's η, d, e of the run (counted since its last map change), over all its episodes."""
    switches = eps.extra.get("switches", [])
    if switches and switches[-1][0] >= eps.n_episodes > tracker.since:  # a change after the last episode
        tracker.restart(switches[-1][2])
    conv = tracker.result or Convergence(None, None, None, window, eps.n_episodes, tracker.since)
    return dataclasses.replace(conv, n_episodes=eps.n_episodes)


def _final_state(
    batch: LearnerSpec, q: np.ndarray, eps: Episodes, versions: Any
) -> tuple[GreedyCheck, np.ndarray, float]:
    """The greedy check of the final table, the cells of its path and the optimal length, on the map version
    the run ended on."""
    tables, shaping, optimal = batch.tables, batch.shaping, batch.grid.optimal_length
    if versions is not None:  # the final map version
        v = eps.extra["version"]
        tables, optimal = versions.tables[v], batch.grid.version_tables(v).optimal_length
        shaping = version_shaping(batch.learner, batch.grid, v)
    check, states = _final_greedy(q, tables, batch.settings, shaping, eps.n_episodes)
    return check, np.column_stack(np.divmod(states, batch.grid.grid_map.n_cols)), optimal


def _to_optimum(
    watch: OptimumWatch | None, eps: Episodes, versions: Any, first_optimum: float
) -> tuple[tuple[int, int] | None, int | None]:
    """``(episodes, env steps)`` after which the greedy path stays optimal, and the planning backups
    over them (on a changing map: the recovery from its last change; None: not tracked or not reached)."""
    if watch is None:
        return None, None
    initial = eps.initial_greedy
    watch.initial_optimal(initial is not None and initial.success and is_optimal(initial.length, first_optimum))
    if versions is not None:
        eps.extra["recoveries"] = recoveries = watch.recoveries()
        last = recoveries[-1] if recoveries else None
        to_opt = None if last is None or last["steps"] is None else (last["episodes"], last["steps"])
    else:
        to_opt = watch.to_optimum()
    return to_opt, (watch.backups_to_optimum() if to_opt is not None else None)


def _run_learners(
    one: Callable[[int], LearnerResult],
    seeds: list[int],
    workers: int,
    cancel: threading.Event,
    variant: str,
    t0: float,
) -> BatchResult:
    """Every learner, one after another or in ``workers`` threads; Ctrl-C raises :class:`BatchInterrupted`."""
    learners: list[LearnerResult] = []
    try:
        if workers == 1 or len(seeds) == 1:
            for seed in seeds:
                learners.append(one(seed))
        else:
            learners = _in_threads(one, seeds, workers, cancel)
    except KeyboardInterrupt as exc:
        done = exc.args[0] if isinstance(exc, _Interrupted) else learners
        raise BatchInterrupted(BatchResult(done, time.perf_counter() - t0, variant), len(seeds)) from None
    return BatchResult(learners, time.perf_counter() - t0, variant)


class _Interrupted(KeyboardInterrupt):
    """Ctrl-C in :func:`_in_threads`, with the learners that had finished."""


def _in_threads(one: Any, seeds: list[int], workers: int, cancel: threading.Event) -> list[LearnerResult]:
    """``[one(s) for s in seeds]`` on ``workers`` threads; on Ctrl-C, every thread stopped before raising."""
    pool = ThreadPoolExecutor(max_workers=workers)
    futures: list[Future] = [pool.submit(one, s) for s in seeds]
    try:
        while not all(f.done() for f in futures):  # a short wait: the main thread stays responsive to Ctrl-C
            done, _ = wait(futures, timeout=0.1, return_when=FIRST_EXCEPTION)
            if any(f.exception() is not None for f in done):
                break
        return [f.result() for f in futures]
    except KeyboardInterrupt:
        cancel.set()  # each running learner raises _Cancelled at its next chunk
        pool.shutdown(wait=True, cancel_futures=True)
        finished = [f.result() for f in futures if f.done() and not f.cancelled() and not f.exception()]
        raise _Interrupted(finished) from None
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _warn_if_long(learner: Learner, grid: GridEnv, warm: Any, total: int, stop: StopRule, n: int, workers: int) -> None:
    """Say so before a batch expected to take minutes starts (:mod:`sb3_iql.utils.time_estimate`)."""
    free = grid.grid_map.free_cells
    from sb3_iql.iql.warm_start import PACOWarmStart

    kind = "plan" if learner.planner_kind == "exact" else "iql" if learner.variant == "d" else "ql"
    paco = isinstance(warm, PACOWarmStart)
    text = warning(free, grid.grid_map.shape, total, stop.rule != "none", kind, "compiled", paco, n, workers)
    if text is not None:
        warnings.warn(f"run_batch: {text}; Ctrl-C stops it, keeping the learners that finished", stacklevel=3)


def _changing(learner: Learner, grid: GridEnv, warm: Any) -> Any:
    """None for a map without a schedule; else ``paco_result -> (versions, adapter)`` for one learner."""
    if grid.schedule is None:
        return None
    versions = versioned_tables(learner, grid)

    def make(detail: Any) -> tuple[Any, Any]:
        pheromone = None if detail is None else detail.pheromone
        return dataclasses.replace(versions, switches=[]), new_adapter(learner, grid, warm, pheromone)

    return make


def _final_greedy(
    q: np.ndarray, tables: GridTables, settings: LearnSettings, shaping: Any, n_ep: int
) -> tuple[GreedyCheck, np.ndarray]:
    """The greedy check of the final table (the μ of the next episode) and the states of its path."""
    mu = shaping.mu(n_ep) if shaping is not None else 0.0
    check, states = greedy_path(q, tables, settings.gamma, ShapingTables.of(shaping), mu)
    return GreedyCheck.of(check), states


def greedy_info(q_table: np.ndarray, env: GridEnv) -> dict[str, Any]:
    """Episode-end info of the greedy policy of ``q_table`` (lowest index on ties) on ``env``."""
    from sb3_iql.common.callbacks import greedy_rollout

    return greedy_rollout(TableModel(q_table), env)
