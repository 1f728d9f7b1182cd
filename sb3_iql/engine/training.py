"""The driver of the compiled engine: :func:`train_table` trains one Q-table in place with exactly the
algorithm of :meth:`IQL.learn <sb3_iql.IQL.learn>` on a single grid env.

It knows nothing of SB3: its inputs are arrays (:class:`~sb3_iql.engine.tables.GridTables`), numbers
(:class:`~sb3_iql.engine.settings.LearnSettings`) and a :class:`~sb3_iql.engine.settings.StopRule`, and what
it reports beside the table is set by a :class:`RunOptions`; both ``IQL.learn``'s compiled path and
:func:`sb3_iql.iql.many_seeds.run_batch` call it. The kernel (:mod:`sb3_iql.engine.kernel`) runs in chunks of at
most ``chunk_steps`` steps so that a caller can show progress between them; between two chunks the driver
handles the kernel's pauses (:class:`~sb3_iql.engine.changes.MapChangeDriver`) and its full buffers
(:class:`~sb3_iql.engine.records.EpisodeRecords`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_iql.engine.changes import MapChangeDriver, extra_of
from sb3_iql.engine.exact import expansions, resync
from sb3_iql.engine.kernel import KERNEL_STATE, NO_PATH, NO_PLANNER, ChunkLimits, greedy_check, learn_kernel
from sb3_iql.engine.records import EpisodeRecords, Episodes, GreedyCheck, RunOptions
from sb3_iql.engine.settings import STOP_RULES, LearnSettings, StopRule
from sb3_iql.engine.sweeping import SweepArrays
from sb3_iql.engine.tables import GridTables


def train_table(
    q: np.ndarray,
    rng: np.random.Generator,
    tables: GridTables,
    settings: LearnSettings,
    total_timesteps: int,
    shaping: Any = None,
    stop: StopRule | None = None,
    *,
    planner: SweepArrays | None = None,
    versions: Any = None,
    handler: Any = None,
    episode_offset: int = 0,
    options: RunOptions | None = None,
) -> Episodes:
    """Train ``q`` in place for up to ``total_timesteps`` steps (or until ``stop`` fires).

    :param q: the ``(S, A)`` float64 C-contiguous table.
    :param rng: the learner's generator (``np.random.default_rng(seed)``): its stream is the model's.
    :param tables: the grid (:class:`GridTables`).
    :param settings: the learning settings (:class:`LearnSettings`).
    :param total_timesteps: the step budget (any size: memory is bounded by ``options.keep_episodes``).
    :param shaping: a :class:`~sb3_iql.iql.uch.RewardShaping` (``offset``, ``scale``, ``mu(t)``) or None.
    :param stop: the stopping rule (default: none).
    :param planner: the learner's model (:func:`~sb3_iql.engine.sweeping.new_model`), updated in place;
        needed when ``settings.planning_steps > 0`` (prioritized sweeping after every real step).
    :param versions: a changing map (:class:`~sb3_iql.engine.versions.VersionedTables`): ``tables`` is
        ignored, the kernel runs on the current version's tables (and shaping tables) and switches at
        the episode boundaries where changes are due; ``stop`` only applies once no change is left.
    :param handler: the learner's :class:`~sb3_iql.engine.versions.ChangeHandler` (told of each
        switch; with ``handler.detect``, paused after every transition that contradicts its belief).
    :param episode_offset: episodes already run by this learner (μ(t) continues from there).
    :param options: how the run reports and what it keeps (:class:`RunOptions`; default: the defaults).
    """
    opts = options if options is not None else RunOptions()
    stop = stop or StopRule()
    total = int(total_timesteps)
    changes = MapChangeDriver(q, tables, shaping, settings, planner, versions, handler)
    kernel_planner = _checked_planner(q, changes.tables, settings, planner)
    greedy = opts.track_greedy or stop.rule == "settled"
    if opts.watch is not None and not greedy:
        raise ValueError("an OptimumWatch needs the greedy checks: track_greedy=True or the settled rule")
    mu0 = shaping.mu(int(episode_offset)) if shaping is not None else 0.0
    state = np.zeros(1, dtype=KERNEL_STATE)
    st = state[0]  # a view: the kernel's state between calls
    st["s"], st["eps"] = changes.tables.start, settings.eps_initial
    initial = None
    if greedy:  # the check of the table before training (mark 1)
        st["mark"] = 1
        stamp = np.zeros(q.shape[0], dtype=np.int64)
        initial = GreedyCheck.of(
            greedy_check(q, changes.tables, settings.gamma, changes.shaping, mu0, stamp, 1, NO_PATH)
        )
    if settings.planning_exact:  # the table exact for the model before the first step (after a warm start)
        st["ep_backups"] = resync(q, kernel_planner, settings.gamma, changes.shaping.active, mu0)
    records = EpisodeRecords(opts, greedy, versions, total)
    expanded = expansions(kernel_planner)
    run = _Run(q, rng, changes, settings.kernel(total, stop, opts.track_greedy), state, records, kernel_planner)
    done_steps = run.until_done(STOP_RULES[stop.rule], shaping, int(episode_offset), opts)
    records.flush(int(st["n_ep"]), done_steps, last=True)
    extra = extra_of(versions, changes.version, handler, changes.detections)
    return records.episodes(st, done_steps, initial, extra, expansions(kernel_planner) - expanded)


class _Run:
    """One :func:`train_table` run's kernel calls: chunk after chunk, with the pauses and full buffers between."""

    def __init__(self, q: np.ndarray, rng: Any, changes: MapChangeDriver, kernel_settings: Any, state: np.ndarray,
                 records: EpisodeRecords, planner: Any) -> None:  # fmt: skip
        self.q, self.rng, self.changes, self.settings = q, rng, changes, kernel_settings
        self.state, self.records, self.planner = state, records, planner

    def until_done(self, rule: int, shaping: Any, episode_offset: int, opts: RunOptions) -> int:
        """Run the kernel until the budget is spent or the rule stops it; the env steps done."""
        st, changes, records, total = self.state[0], self.changes, self.records, self.settings.total
        done_steps = 0
        while True:
            mu_table = records.mu_table(shaping, episode_offset)
            pause_ep, pause_step, chunk_rule = changes.limits(rule, int(st["n_ep"]), done_steps)
            limit = min(total, done_steps + int(opts.chunk_steps))
            chunk = ChunkLimits(limit, chunk_rule, pause_ep, pause_step, changes.detect, changes.belief, mu_table)
            learn_kernel(
                self.q, self.rng, changes.tables, changes.shaping, self.settings, chunk, self.state, records.buffers,
                self.planner,
            )  # fmt: skip
            done_steps = int(st["steps"])
            pause = int(st["pause"])
            st["pause"] = 0
            mu_now = float(mu_table[min(int(st["n_ep"]) - records.base, len(mu_table) - 1)])
            changes.after_pause(st, pause, done_steps, mu_now)
            if opts.progress is not None and not pause:
                opts.progress(done_steps, total)
            if st["stopped"] or done_steps >= total:
                return done_steps
            records.make_room(st, done_steps)


def _checked_planner(q: np.ndarray, tables: GridTables, settings: LearnSettings, planner: SweepArrays | None) -> Any:
    """The planner argument of the kernel, once ``q`` and the planning settings are checked."""
    if q.dtype != np.float64 or not q.flags.c_contiguous or q.shape != tables.next_state.shape:
        raise ValueError(f"q must be a C-contiguous float64 array of shape {tables.next_state.shape}")
    plan_n = int(settings.planning_steps)
    if plan_n < 0:
        raise ValueError(f"planning_steps must be >= 0, got {plan_n}")
    if plan_n > 0 and (planner is None or planner.next.shape != q.shape):
        raise ValueError(f"planning_steps > 0 needs a planner (sweeping.new_model) of shape {q.shape}")
    return NO_PLANNER if planner is None else planner
