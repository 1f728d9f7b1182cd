"""The step loop of a tabular Q-learner on SB3's ``BaseAlgorithm`` (what ``OffPolicyAlgorithm`` is to
DQN): acting from the model's own uniform stream, one rollout per finished episode with the update of
eq. 1 (shaped when a shaping is set), the greedy checks of the settled rule and SB3's log records.
:class:`~sb3_iql.IQL` adds its settings, the warm start and shaping variants and the compiled path."""

from __future__ import annotations

import sys
import time
from typing import Any

import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, ConvertCallback
from stable_baselines3.common.type_aliases import MaybeCallback, Schedule
from stable_baselines3.common.utils import LinearSchedule, safe_mean
from stable_baselines3.common.vec_env import VecEnv

from sb3_iql.common.callbacks import LineProgressCallback, map_version_now
from sb3_iql.common.metrics import Convergence, ConvergenceTracker, GreedyCheck
from sb3_iql.engine import GridTables, greedy_check
from sb3_iql.engine.exact import expansions, repair_step, resync
from sb3_iql.engine.kernel import NO_PATH
from sb3_iql.engine.planning import effective_planning_steps
from sb3_iql.engine.sweeping import TERMINAL, ShapingTables, SweepArrays, new_model, plan_step, planning_budget
from sb3_iql.iql.adaptive import StepLoopChanges
from sb3_iql.iql.learner import planner_kind
from sb3_iql.iql.model_state import ModelState
from sb3_iql.iql.policies import TabularQPolicy
from sb3_iql.iql.uch import RewardShaping
from sb3_iql.utils.progress import is_terminal

_UNIFORM_BLOCK = 1024


class TabularQAlgorithm(ModelState, BaseAlgorithm):
    """Acting and the Python step loop of a tabular Q-learner; the settings are the subclass's
    (:class:`~sb3_iql.IQL` sets every attribute declared here)."""

    policy: TabularQPolicy
    gamma: float
    exploration_initial_eps: float
    exploration_final_eps: float
    exploration_decay: float | None
    exploration_rate: float
    exploration_schedule: Schedule
    learning_starts: int
    planning_steps: int | str
    planning_threshold: float
    planning_method: str
    planner: SweepArrays | None
    convergence: Convergence | None
    _shaping: RewardShaping | None
    _tracker: ConvergenceTracker
    _tables: GridTables | None
    _last_greedy: GreedyCheck | None
    _stamp: np.ndarray
    _mark: int
    _rng: np.random.Generator
    _u_buf: list[float]
    _u_pos: int
    _ep_len0: int
    _ep_ret0: float
    _td_sum: float
    _td_count: int
    convergence_window: int
    convergence_tolerance: float
    q_init: float
    exploration_fraction: float
    _warm_started: bool

    @property
    def q_table(self) -> np.ndarray:
        """The ``(n_states, n_actions)`` Q-table as a numpy view of the policy's tensor."""
        return self.policy.q_values

    def _start_run(self, version: int) -> None:
        """A fresh run's convergence tracking (from map version ``version``) and ε, on either engine."""
        self._tracker = ConvergenceTracker(
            self.convergence_window, self.convergence_tolerance, version, settled_window=self.settled_window
        )
        self.convergence = None
        self.exploration_rate = self.exploration_initial_eps

    # ------------------------------------------------------------------ setup
    def _setup_model(self) -> None:
        self._setup_lr_schedule()
        if not hasattr(self, "_rng"):  # a loaded model keeps its generator's state
            self.set_random_seed(self.seed)
        self.exploration_schedule = LinearSchedule(
            self.exploration_initial_eps, self.exploration_final_eps, self.exploration_fraction
        )
        policy_kwargs = {"q_init": self.q_init, **self.policy_kwargs}
        self.policy = self.policy_class(  # type: ignore[assignment]
            self.observation_space, self.action_space, self.lr_schedule, **policy_kwargs
        )
        self.policy = self.policy.to(self.device)
        if not hasattr(self, "_tracker"):
            self._tracker = ConvergenceTracker(self.convergence_window, self.convergence_tolerance)
        self._tables: GridTables | None = None
        self._last_greedy: GreedyCheck | None = None
        self._ep_len0 = 0
        self._ep_ret0 = 0.0
        self._td_sum, self._td_count = 0.0, 0
        planner = getattr(self, "planner", None)  # a loaded model keeps its model of the env
        shape = (self.policy.n_states, self.policy.n_actions)
        # without an env (IQL.load(path)): whether it was saved with a model
        plans = self.effective_planning_steps != 0 if self.env is not None else planner is not None
        if plans and (planner is None or planner.next.shape != shape):
            self.planner = new_model(*shape)
        elif not plans:
            self.planner = None

    def set_random_seed(self, seed: int | None = None) -> None:
        """Seed SB3's global generators, the env's action space and the model's own generator."""
        super().set_random_seed(seed)
        self._rng = np.random.default_rng(seed)
        self._u_buf: list[float] = []
        self._u_pos = 0

    def _excluded_save_params(self) -> list[str]:
        return [
            *super()._excluded_save_params(),
            "_shaping",
            "_tables",
            "_last_greedy",
            "_stamp",
            "_mark",
            "_progress_bar",
            "_changes",
            "_map_adapter",
            "_version_shapings",
            "_variants",
        ]

    def _learn_step_loop(
        self,
        total_timesteps: int,
        callback: MaybeCallback,
        log_interval: int | None,
        tb_log_name: str,
        reset_num_timesteps: bool,
        progress_bar: bool,
    ) -> None:
        """``learn`` on SB3's step loop: the warm start (if not yet applied) before the given callbacks,
        then one :meth:`collect_rollouts` per finished episode until the budget is spent or a callback stops."""
        assert self.env is not None
        if reset_num_timesteps:
            self._start_run(map_version_now(self.env))
        warm, _ = self.refresh_variant()
        self._prepare_greedy_checks()
        if warm is not None and not self._warm_started:
            given = callback if isinstance(callback, list) else [] if callback is None else [callback]
            callback = [warm, *(c if isinstance(c, BaseCallback) else ConvertCallback(c) for c in given)]
        if progress_bar and not is_terminal():  # SB3's bar shows nothing in a log file: plain lines instead
            given = callback if isinstance(callback, list) else [] if callback is None else [callback]
            callback, progress_bar = [*given, LineProgressCallback("IQL.learn")], False
        env_reset = reset_num_timesteps or self._last_obs is None
        total_timesteps, callback = self._setup_learn(
            int(total_timesteps), callback, reset_num_timesteps, tb_log_name, progress_bar
        )
        if env_reset or not hasattr(self, "_ep_len0"):
            self._ep_len0, self._ep_ret0 = 0, 0.0
        self._td_sum, self._td_count = 0.0, 0
        callback.on_training_start(locals(), globals())
        assert self.env is not None
        self._changes = self._step_loop_changes(warm)
        if self.planner is not None and self.planner_kind == "exact":  # as the compiled engine: after the warm start
            mu = self._shaping.mu(self._episode_num) if self._shaping is not None else 0.0
            resync(self.q_table, self.planner, self.gamma, self._shaping is not None, mu)
        while self.num_timesteps < total_timesteps:
            if not self.collect_rollouts(self.env, callback, log_interval):
                break
        callback.on_training_end()

    # ------------------------------------------------------------------ acting
    def _uniform(self) -> float:
        """Next draw of the model's uniform stream: ``rng.random(1024)`` blocks consumed in order."""
        if self._u_pos >= len(self._u_buf):
            self._u_buf = self._rng.random(_UNIFORM_BLOCK).tolist()
            self._u_pos = 0
        u = self._u_buf[self._u_pos]
        self._u_pos += 1
        return u

    def _select_actions(self, states: list[int], eps: float) -> list[int]:
        """ε-greedy with uniformly random tie-breaking, one env after another.

        Per env: before ``learning_starts`` ``a = ⌊u·A⌋``; otherwise, if ε > 0, draw ``u`` and
        explore (``a = ⌊u'·A⌋``) when ``u < ε``; else take the greedy set (all actions with the
        maximal Q) and, if it has ``k > 1`` members, pick member ``⌊u·k⌋`` (in action order).
        Each ``u`` is one :meth:`_uniform` draw, so the compiled engine can replay the stream.
        """
        q = self.policy.q_values
        n_actions = self.policy.n_actions
        uniform = self._uniform
        random_phase = self.num_timesteps < self.learning_starts
        out = []
        for s in states:
            if random_phase or (eps > 0.0 and uniform() < eps):
                out.append(int(uniform() * n_actions))
                continue
            row = q[s].tolist()
            best = max(row)
            ties = [a for a, v in enumerate(row) if v == best]
            out.append(ties[0] if len(ties) == 1 else ties[int(uniform() * len(ties))])
        return out

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """Greedy action(s) (lowest index on ties); ε-greedy with the current exploration rate
        when ``deterministic=False``, as DQN."""
        actions, state = self.policy.predict(observation, state, episode_start, deterministic=True)
        if not deterministic and self.exploration_rate > 0.0:
            flat = actions.reshape(-1)
            for i in range(len(flat)):
                if self._uniform() < self.exploration_rate:
                    flat[i] = int(self._uniform() * self.policy.n_actions) + self.policy.action_start
            actions = flat.reshape(actions.shape)
        return actions, state

    # ------------------------------------------------------------------ the step loop
    def collect_rollouts(self, env: VecEnv, callback: BaseCallback, log_interval: int | None) -> bool:
        """Step the envs and update the table until an episode ends (one rollout).

        :return: False if a callback asked to stop.
        """
        self.policy.set_training_mode(False)
        callback.on_rollout_start()
        lr = float(self.lr_schedule(self._current_progress_remaining))
        q = self.policy.q_values
        obs_start = self.policy.obs_start
        action_start = self.policy.action_start
        n_envs = env.num_envs
        continue_training = True
        constant_eps = self.exploration_decay is not None or self.exploration_initial_eps == self.exploration_final_eps
        td_sum = 0.0
        shaping = self._shaping
        mu = shaping.mu(self._episode_num) if shaping is not None else 0.0
        changes: StepLoopChanges | None = getattr(self, "_changes", None)
        plan_n = planning_budget(self.effective_planning_steps) if self.planner is not None else 0
        # the kernel's record of the shaping, built once (a changing map may switch it between steps)
        plan = (
            plan_n,
            plan_n > 0 and self.planner_kind == "exact",
            ShapingTables.of(shaping) if plan_n and changes is None else None,
        )
        while self.num_timesteps < self._total_timesteps:
            states = np.asarray(self._last_obs).ravel().tolist()
            if obs_start:
                states = [o - obs_start for o in states]
            chosen = self._select_actions(states, self.exploration_rate)
            actions = np.array(chosen, dtype=np.int64)
            if action_start:
                actions += action_start
            new_obs, rewards, dones, infos = env.step(actions)
            self.num_timesteps += n_envs
            reward_list = rewards.tolist()
            done_list = dones.tolist()
            self._ep_len0 += 1
            self._ep_ret0 += reward_list[0]
            if True in done_list:  # counted before the callbacks, so they see the finished episodes
                n_finished = done_list.count(True)
                self._episode_num += n_finished
                if done_list[0]:
                    self._track_first_env_episode(infos[0], mu)
            callback.update_locals(locals())
            if not callback.on_step():
                # SB3 skips this step's update; the env has moved on (and maybe auto-reset)
                self._last_obs, self._last_episode_starts = new_obs, dones  # type: ignore[assignment]
                continue_training = False
                break
            self._update_info_buffer(infos, dones)
            if self.num_timesteps > self.learning_starts:
                td_sum += self._td_updates(states, chosen, reward_list, done_list, new_obs, infos, lr, mu, plan)
                self._td_count += n_envs
            if changes is not None:  # after the updates, as the compiled engine: transitions, then switches
                changes.after_step(q, states, chosen, new_obs, done_list, infos)
            self._last_obs = new_obs  # type: ignore[assignment]
            self._last_episode_starts = dones
            self._current_progress_remaining = 1.0 - self.num_timesteps / self._total_timesteps
            if not constant_eps:
                self.exploration_rate = self.exploration_schedule(self._current_progress_remaining)
            if True in done_list:
                self._td_sum += td_sum
                td_sum = 0.0
                self._on_episodes_end(n_finished, log_interval)
                break
        self._td_sum += td_sum
        callback.on_rollout_end()
        return continue_training

    def _td_updates(
        self, states: list[int], chosen: list[int], rewards: list[float], dones: list[bool], new_obs: Any,
        infos: list[dict[str, Any]], lr: float, mu: float, plan: tuple[int, bool, Any],
    ) -> float:  # fmt: skip
        """The TD update of every env's step, in env order, each followed by the planning on the learner's
        model as the compiled engine plans (``plan``: backups per step, exact, the shaping's kernel tables or
        None on a changing map); returns the sum of ``|td|``."""
        q, gamma, obs_start, shaping = self.policy.q_values, self.gamma, self.policy.obs_start, self._shaping
        changes: StepLoopChanges | None = getattr(self, "_changes", None)
        plan_n, exact, plan_shaping = plan
        next_states = np.asarray(new_obs).ravel().tolist()
        td_sum = 0.0
        for i in range(len(states)):
            s, a, r = states[i], chosen[i], rewards[i]
            if not dones[i]:
                s2 = next_states[i] - obs_start
            elif infos[i].get("TimeLimit.truncated", False) and "terminal_observation" in infos[i]:
                s2 = int(infos[i]["terminal_observation"]) - obs_start
            else:
                s2 = -1  # terminal: no bootstrap, Φ = 0
            if shaping is not None:
                r = (shaping if changes is None else changes.shaping(i)).shape(r, s, a, mu)
            if s2 >= 0:
                r += gamma * max(q[s2].tolist())
            td = r - q[s, a]
            q[s, a] += lr * td
            td_sum += abs(td)
            if plan_n:  # planning on the learner's own model, as the compiled engine
                tables = plan_shaping
                if tables is None:
                    tables = ShapingTables.of(None if shaping is None else changes.shaping(i))  # type: ignore[union-attr]
                s_model = s2 if s2 >= 0 else TERMINAL
                if exact:
                    repair_step(q, self.planner, s, a, s_model, rewards[i], gamma, tables, mu)
                else:
                    plan_step(
                        q, self.planner, s, a, s_model, rewards[i], plan_n, gamma, tables, mu, self.planning_threshold
                    )
        return td_sum

    def _prepare_greedy_checks(self) -> None:
        """The grid tables and shaping arrays of :meth:`_greedy_check` (None off grid envs)."""
        from sb3_iql.envs import unwrap_grid_env

        try:
            self._tables = GridTables.from_env(unwrap_grid_env(self.env))
        except ValueError:
            self._tables = None
        self._last_greedy = None
        self._stamp = np.zeros(self.policy.n_states, dtype=np.int64)
        self._mark = 0

    def _step_loop_changes(self, warm: Any) -> StepLoopChanges | None:
        """The step loop's handling of a grid env whose map changes (None: a map without a schedule)."""
        from sb3_iql.envs import unwrap_grid_env

        try:
            grid = unwrap_grid_env(self.env)
        except ValueError:
            return None
        return None if grid.schedule is None else StepLoopChanges(self, grid, warm)

    def _greedy_check(self, mu: float, info: dict[str, Any] | None = None) -> GreedyCheck | None:
        """The greedy check of the current table (:func:`sb3_iql.engine.greedy_check`), on grid envs
        (on a changing map: on the map of the episode that ``info`` ends)."""
        t = self._tables
        if t is None:
            return None
        shaping = self._shaping
        changes = getattr(self, "_changes", None)
        if changes is not None and info is not None:
            t, shaping = changes.greedy_map(info)
        self._mark += 1
        q = self.policy.q_values
        check = greedy_check(q, t, self.gamma, ShapingTables.of(shaping), mu, self._stamp, self._mark, NO_PATH)
        return GreedyCheck.of(check)

    @property
    def planning_backups(self) -> int:
        """Planning backups taken over the model's life (0 without planning), beside ``num_timesteps``."""
        return 0 if self.planner is None else int(self.planner.counts[1])

    @property
    def planning_expansions(self) -> int:
        """States the exact planner has settled over the model's life (0 for the sweep and without planning)."""
        return 0 if self.planner is None else expansions(self.planner)

    def _on_grid(self) -> bool:
        """Whether the model's env is a grid env (deterministic moves, a map)."""
        from sb3_iql.envs import unwrap_grid_env

        try:
            return self.env is not None and unwrap_grid_env(self.env) is not None
        except ValueError:
            return False

    @property
    def effective_planning_steps(self) -> int | str:
        """``planning_steps`` as this learner runs it on its env (``"auto"``: ``"all"`` on a grid env, 0 elsewhere)."""
        return effective_planning_steps(self.planning_steps, self._on_grid())

    @property
    def settled_window(self) -> int:
        """``W`` of the settled rule: 1 for a learner that plans with the exact planner from an admissible
        start (:func:`~sb3_iql.iql.warm_start.admissible_start`) on a map that does not change — every move
        of a greedy path with no residual is then known and its value is the path's own cost, every other
        value an upper bound, so one such check certifies the path optimal — else ``convergence_window``."""
        from sb3_iql.envs import unwrap_grid_env
        from sb3_iql.iql.warm_start import admissible_start

        if self.env is None or self.planner_kind != "exact" or unwrap_grid_env(self.env).schedule is not None:
            return self.convergence_window
        warm, shaping = self.variant_on(self.env)
        return 1 if admissible_start(warm, shaping, self.q_init, self.env, self.gamma) else self.convergence_window

    @property
    def planner_kind(self) -> str | None:
        """The planner this learner runs on its env (:func:`~sb3_iql.engine.planning.resolve_planner`):
        ``"exact"`` (the exact incremental planner, :mod:`sb3_iql.engine.exact`), ``"sweeping"``
        (prioritized sweeping, :mod:`sb3_iql.engine.sweeping`) or None (no planning)."""
        return planner_kind(self, self._on_grid(), self._shaping)  # its attributes: no settings record built

    @property
    def settled(self) -> int | None:
        """The 1-based training episode at which the settled rule first held (:mod:`sb3_iql.common.metrics`);
        on a changing map, first held after the last change (``model.convergence.since``)."""
        tracker = getattr(self, "_tracker", None)
        return None if tracker is None else tracker.settled

    def _track_first_env_episode(self, info: dict[str, Any], mu: float) -> None:
        """Feed the first env's finished episode (and the greedy check after it) to the tracker."""
        success = bool(info.get("is_success", not info.get("TimeLimit.truncated", False)))
        # Monitor's return sums float64 env rewards (the VecEnv's reward buffer is float32)
        episode = info.get("episode")
        ret = float(episode["r"]) if episode is not None else self._ep_ret0
        self._last_greedy = self._greedy_check(mu, info)
        result = self._tracker.add(self._ep_len0, ret, success, self._last_greedy, info.get("map_version"))
        self._ep_len0, self._ep_ret0 = 0, 0.0
        self.convergence = self._tracker.result  # None again after a map change, until it holds anew
        if result is not None and self.verbose >= 1:
            print(f"Converged: eta={result.eta} d={result.d} e={result.e:.4f}")

    def _episode_decayed_eps(self, episodes: int) -> float:
        """ε of the per-episode decay after ``episodes`` finished episodes (the compiled path's formula too)."""
        assert self.exploration_decay is not None
        return max(self.exploration_final_eps, self.exploration_initial_eps * self.exploration_decay**episodes)

    def _on_episodes_end(self, n_finished: int, log_interval: int | None) -> None:
        """Per-episode ε decay and log dumps for the episodes counted in this step."""
        if self.exploration_decay is not None:
            self.exploration_rate = self._episode_decayed_eps(self._episode_num)
        if log_interval is not None:
            for k in range(self._episode_num - n_finished + 1, self._episode_num + 1):
                if k % log_interval == 0:
                    self.dump_logs()

    def dump_logs(self) -> None:
        """Write the training logs (SB3's keys plus ``train/td_error`` and ``convergence/*``)."""
        assert self.ep_info_buffer is not None and self.ep_success_buffer is not None
        elapsed = max((time.time_ns() - self.start_time) / 1e9, sys.float_info.epsilon)
        fps = int((self.num_timesteps - self._num_timesteps_at_start) / elapsed)
        record = self.logger.record
        record("time/episodes", self._episode_num, exclude="tensorboard")
        if len(self.ep_info_buffer) > 0 and len(self.ep_info_buffer[0]) > 0:
            record("rollout/ep_rew_mean", safe_mean([ep["r"] for ep in self.ep_info_buffer]))
            record("rollout/ep_len_mean", safe_mean([ep["l"] for ep in self.ep_info_buffer]))
        if len(self.ep_success_buffer) > 0:
            record("rollout/success_rate", safe_mean(self.ep_success_buffer))
        record("rollout/exploration_rate", self.exploration_rate)
        record("time/fps", fps)
        record("time/time_elapsed", int(elapsed), exclude="tensorboard")
        record("time/total_timesteps", self.num_timesteps, exclude="tensorboard")
        record("train/learning_rate", float(self.lr_schedule(self._current_progress_remaining)))
        if self._td_count:
            record("train/td_error", self._td_sum / self._td_count)
            self._td_sum, self._td_count = 0.0, 0
        if self.convergence is not None:
            record("convergence/eta", self.convergence.eta)
            record("convergence/d", self.convergence.d)
            record("convergence/e", self.convergence.e)
        if self.settled is not None:
            record("convergence/settled_episode", self.settled)
        if self.planner is not None:
            record("train/planning_backups", self.planning_backups)
        self.logger.dump(step=self.num_timesteps)
