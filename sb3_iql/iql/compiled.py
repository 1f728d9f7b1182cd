"""IQL.learn's compiled path: the numba engine (:mod:`sb3_iql.engine`) behind SB3's interface.

:class:`CompiledLearning` is the path as methods of the model, which owns the state they set (as
SB3's ``OffPolicyAlgorithm`` owns its rollout state): :meth:`~CompiledLearning._compiled_grid` says
whether a ``learn`` can run on the kernel, :meth:`~CompiledLearning._learn_compiled` runs it. The
kernel returns every episode's length, return, success, TD errors and greedy check; the model is
left exactly as the step loop would leave it (table, counters, convergence, ε, info buffers) and the
logs the step loop writes are replayed: the same tags at the same steps, one record every
``log_interval`` episodes. ``time/fps`` and ``time/time_elapsed`` are the run's average rate (the
kernel does not time single episodes).
"""

from __future__ import annotations

import time
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.callbacks import CallbackList
from stable_baselines3.common.utils import safe_mean

from sb3_iql.engine import Episodes, LearnSettings, RunOptions, StopRule
from sb3_iql.iql.learner import LearnerSpec
from sb3_iql.iql.tabular import TabularQAlgorithm
from sb3_iql.utils.progress import Bar


def _stop_callback(callback: Any) -> tuple[bool, Any]:
    """``(compilable, the StopTrainingOnConvergence or None)`` for a ``learn`` callback argument."""
    from sb3_iql.common.callbacks import StopTrainingOnConvergence

    if callback is None:
        return True, None
    items = callback.callbacks if isinstance(callback, CallbackList) else callback
    items = items if isinstance(items, list) else [items]
    if not items:  # callback=[] (as `sb3-iql train` passes without metrics) is no callback
        return True, None
    if len(items) == 1 and type(items[0]) is StopTrainingOnConvergence:
        return True, items[0]
    return False, None


def _run_kernel(
    model: CompiledLearning,
    grid: Any,
    total: int,
    stop: StopRule,
    progress: Bar | None,
    versions: Any,
    handler: Any,
    trackers: list[Any],
) -> Episodes:
    """The kernel's run of ``total`` steps on ``grid``: the model's :class:`~sb3_iql.iql.learner.LearnerSpec`
    trains its table, generator and planner in place (as ``run_batch`` trains each of its learners) and feeds
    ``trackers`` every episode."""
    options = RunOptions(
        track_greedy=True, trackers=trackers, chunk_steps=1 << 20,
        progress=None if progress is None else lambda done, _: progress.update(done),
    )  # fmt: skip
    try:
        spec = LearnerSpec.of(model, grid, stop, model._tables)  # the tables of the run's greedy checks
        eps = spec.train(model.q_table, model._rng, total, options, model.planner, versions, handler)
    finally:
        if progress is not None:
            progress.close()
    return eps


class CompiledLearning(TabularQAlgorithm):
    """``learn`` on the compiled kernel, for a tabular Q-learner whose subclass (:class:`~sb3_iql.IQL`)
    gives the settings declared here and :meth:`variant_on`.

    What a compiled run reads of the model: its settings (:meth:`engine_settings`, ``convergence_window``,
    ``convergence_tolerance``,
    ``planner``, ``verbose``), its warm start and shaping (:meth:`variant_on`) and, for the log
    records, its logger, schedules and ``_stats_window_size``. What it changes: the kernel trains
    ``q_table``, the generator ``_rng`` and the ``planner`` in place; :meth:`_start_compiled_run` sets
    the state a fresh step loop starts from (tracker, ``convergence``, ε, shaping, greedy-check
    tables, SB3's ``_setup_learn``) and :meth:`_end_compiled_run` the state it ends in (counters,
    ``convergence``, info buffers, progress, ε, no last observation: the env was not stepped, so the
    next ``learn`` resets it).
    """

    def engine_settings(self) -> LearnSettings:
        """What the engine reads of the model's settings (:meth:`sb3_iql.IQL.engine_settings`)."""
        raise NotImplementedError

    def _compiled_grid(self, callback: Any, reset_num_timesteps: bool) -> Any:
        """The GridEnv if this ``learn`` can run in the compiled kernel unchanged, else None.

        The kernel runs a fresh run on one Monitor-wrapped grid env with a constant learning rate, with
        no callback other than one :class:`~sb3_iql.common.callbacks.StopTrainingOnConvergence` (which it
        implements); the progress bar is drawn between the kernel's chunks.
        """
        from gymnasium.wrappers import OrderEnforcing, PassiveEnvChecker
        from stable_baselines3.common.monitor import Monitor
        from stable_baselines3.common.vec_env import DummyVecEnv

        from sb3_iql.envs import GridEnv

        ok, _ = _stop_callback(callback)
        if not ok or not reset_num_timesteps or callable(self.learning_rate):
            return None
        env = self.env
        if self._u_pos < len(self._u_buf) or type(env) is not DummyVecEnv or env.num_envs != 1:
            return None
        inner, monitored = env.envs[0], False
        while isinstance(inner, gym.Wrapper):
            if not isinstance(inner, Monitor | OrderEnforcing | PassiveEnvChecker):
                return None
            monitored |= isinstance(inner, Monitor)
            inner = inner.env
        return inner if monitored and type(inner) is GridEnv else None

    def _learn_compiled(
        self,
        grid: Any,
        total_timesteps: int,
        callback: Any,
        log_interval: int | None,
        tb_log_name: str,
        progress_bar: bool,
    ) -> None:
        """``learn`` through :func:`sb3_iql.engine.train_table`: table, counters, convergence and ε
        end as the step loop leaves them; the env was not stepped, so the next ``learn`` resets it."""
        _, stop_cb = _stop_callback(callback)
        start_version = int(getattr(grid, "map_version", 0))  # the env's map now
        warm, total, cb = self._start_compiled_run(start_version, stop_cb, total_timesteps, tb_log_name)
        stop = StopRule("none") if stop_cb is None else stop_cb.stop_rule(self)
        progress = Bar(total, "IQL.learn", "env steps") if progress_bar else None
        versions = handler = None
        if grid.schedule is not None:  # a changing map: every version's tables, and the learner's adapter
            from sb3_iql.iql.adaptive import make_adapter, versioned_tables

            versions, handler = versioned_tables(self, grid), make_adapter(self, grid, warm)
        trackers = [self._tracker] if stop_cb is None else [self._tracker, stop_cb.start_record(self, start_version)]
        t0 = time.perf_counter()
        backups_before = self.planning_backups
        eps = _run_kernel(self, grid, total, stop, progress, versions, handler, trackers)
        if versions is not None:  # the env's counters as the step loop would leave them
            grid.set_schedule_state(
                versions.episodes_done + eps.n_episodes, versions.steps_done + eps.timesteps, eps.extra["version"]
            )
        seconds = time.perf_counter() - t0
        self._end_compiled_run(eps, total, stop_cb)
        if self.verbose >= 1:
            plans = f", {eps.total_backups:,} planning backups" if self.planner is not None else ""
            print(
                f"IQL.learn: compiled engine ({eps.timesteps:,} steps{plans}, {eps.n_episodes:,} episodes, "
                f"{seconds:.2f} s)"
            )
        if log_interval is not None and self.logger.output_formats:  # records nobody reads are not replayed
            self._replay_logs(eps, total, int(log_interval), seconds, backups_before)
        cb.on_training_end()

    def _start_compiled_run(self, version: int, stop_cb: Any, total_timesteps: int, tb_log_name: str) -> Any:
        """The state a fresh step loop starts from, and SB3's set-up of ``learn`` with the callbacks the
        kernel runs (the warm start, if not yet applied, and ``stop_cb``), started.

        :return: ``(the warm-start callback or None, the checked budget, the callback list)``
        """
        self._start_run(version)
        warm, _ = self.refresh_variant()
        self._prepare_greedy_checks()
        given = [stop_cb] if stop_cb is not None else []
        cbs = [warm, *given] if warm is not None and not self._warm_started else given
        total, cb = self._setup_learn(total_timesteps, cbs or None, True, tb_log_name, False)
        cb.on_training_start(locals(), globals())
        return warm, total, cb

    def _end_compiled_run(self, eps: Episodes, total: int, stop_cb: Any) -> None:
        """The state the step loop ends in after the kernel's episodes ``eps`` of a ``total``-step run
        (and ``stop_cb``'s results, if it stopped the run)."""
        self._td_sum, self._td_count = 0.0, 0
        self.num_timesteps = eps.timesteps
        self._episode_num = eps.n_episodes
        self.convergence = result = self._tracker.result  # fed every episode by the kernel's run
        if result is not None and self.verbose >= 1:
            print(f"Converged: eta={result.eta} d={result.d} e={result.e:.4f}")
        if stop_cb is not None:
            stop_cb.record(eps)
        # a stop leaves the step loop before the stopping step's info buffers, progress, ε and log dump
        stopped = int(eps.stopped)
        self._fill_info_buffers(eps, eps.n_episodes - stopped)
        self._current_progress_remaining = 1.0 - (eps.timesteps - stopped) / total
        self.exploration_rate = eps.exploration_rate
        self._last_obs = None  # the env was not stepped: the next learn() resets it
        self._ep_len0, self._ep_ret0 = 0, 0.0

    def _fill_info_buffers(self, eps: Episodes, n: int) -> None:
        """SB3's episode info buffers as the step loop leaves them after its first ``n`` episodes (from the
        run's last episodes, kept in full: :attr:`Episodes.tail`)."""
        assert self.ep_info_buffer is not None and self.ep_success_buffer is not None
        tail = eps.tail
        first = eps.n_episodes - len(tail["length"])  # the episode of tail[0]
        lo, hi = max(0, n - self._stats_window_size, first) - first, n - first
        lengths, returns = tail["length"][lo:hi].tolist(), tail["ret"][lo:hi].tolist()
        self.ep_info_buffer.extend({"r": r, "l": steps, "t": 0.0} for steps, r in zip(lengths, returns, strict=True))
        self.ep_success_buffer.extend(bool(x) for x in tail["success"][lo:hi])

    def _replayed_eps(self, steps: int, total: int, episodes: int) -> float:
        """ε as the step loop has it after ``steps`` steps and ``episodes`` finished episodes."""
        if self.exploration_decay is not None:
            return float(self._episode_decayed_eps(episodes))
        if self.exploration_initial_eps != self.exploration_final_eps:
            return float(self.exploration_schedule(1.0 - steps / total))
        return float(self.exploration_initial_eps)

    def _replay_logs(self, eps: Episodes, total: int, log_interval: int, seconds: float, backups_before: int) -> None:
        """Write the records :meth:`IQL.dump_logs` writes every ``log_interval`` episodes, from the
        kernel's per-episode results (x-value: the env steps at the end of that episode).

        A run whose records were decimated (``eps.stride > 1``, :mod:`sb3_iql.utils.episode_sample`) is replayed at the
        kept episodes at least ``log_interval`` apart: steps, TD error and backups stay exact (from the
        records' running totals), the rolling means are over the kept episodes of the window, and
        ``train/records_stride`` says the stride. ``backups_before``: the planning backups before this run."""
        stride = eps.stride
        rate = int(eps.timesteps / seconds) if seconds > 0 else 0
        window = max(1, self._stats_window_size // stride)
        tracker = self._tracker
        conv = tracker.result
        # the episode whose end completed the window (a tracker's result has an eta)
        conv_at = None if conv is None or conv.eta is None else conv.eta - 1
        lr = float(self.lr_schedule(1.0))
        record = self.logger.record
        ends = eps.ends
        n_done = eps.n_episodes - int(eps.stopped)
        if stride == 1:
            points = np.arange(log_interval, n_done + 1, log_interval) - 1  # the logged episodes' entries
        else:
            kept = eps.episode_index + 1  # episodes done at each kept entry
            marks = kept[kept <= n_done] // log_interval
            points = np.flatnonzero(np.diff(marks, prepend=0) > 0)
        td_from = 0
        for i, p in enumerate(points.tolist()):
            k = p * stride + 1  # episodes done
            steps = int(ends[p])
            lo = max(0, p + 1 - window)
            record("time/episodes", k, exclude="tensorboard")
            record("rollout/ep_rew_mean", safe_mean(eps.returns[lo : p + 1].tolist()))
            record("rollout/ep_len_mean", safe_mean(eps.lengths[lo : p + 1].tolist()))
            record("rollout/success_rate", safe_mean([bool(x) for x in eps.successes[lo : p + 1]]))
            record("rollout/exploration_rate", self._replayed_eps(steps, total, k))
            record("time/fps", rate)
            record("time/time_elapsed", int(seconds * steps / max(1, eps.timesteps)), exclude="tensorboard")
            record("time/total_timesteps", steps, exclude="tensorboard")
            record("train/learning_rate", lr)
            if stride == 1:
                n_td, td = int(eps.td_counts[td_from : p + 1].sum()), sum(eps.td_sums[td_from : p + 1].tolist(), 0.0)
            else:  # the run's totals between the two logged episodes
                run = eps.running
                n_td = int(run["td_count"][p]) - (int(run["td_count"][td_from - 1]) if td_from else 0)
                td = float(run["td_sum"][p]) - (float(run["td_sum"][td_from - 1]) if td_from else 0.0)
            if n_td:
                record("train/td_error", td / n_td)  # summed as the loop sums (stride 1)
            td_from = p + 1
            if conv is not None and conv_at is not None and conv_at <= k:
                record("convergence/eta", conv.eta)
                record("convergence/d", conv.d)
                record("convergence/e", conv.e)
            if tracker.settled is not None and tracker.settled <= k:
                record("convergence/settled_episode", tracker.settled)
            if self.planner is not None:
                done = int(eps.backups[: p + 1].sum()) if stride == 1 else int(eps.running["backups"][p])
                record("train/planning_backups", backups_before + done)
            if stride > 1:
                record("train/records_stride", stride)
            if i == 0:
                record("train/engine", "compiled", exclude="tensorboard")
            self.logger.dump(step=steps)
