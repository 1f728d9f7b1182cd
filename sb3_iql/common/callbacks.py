"""SB3 callbacks that log the grid metrics for any algorithm (IQL, DQN, PPO, ...)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from sb3_iql.common.metrics import DEFAULT_TOLERANCE, Convergence, ConvergenceTracker, GreedyCheck
from sb3_iql.engine.settings import CONVERGENCE_RULES
from sb3_iql.envs import GridEnv, unwrap_grid_env

if TYPE_CHECKING:
    from sb3_iql.engine import StopRule


def greedy_rollout(model: Any, env: GridEnv, max_steps: int | None = None) -> dict[str, Any]:
    """Play ``model``'s deterministic policy once on ``env`` from its start; the episode-end info.

    Works with any SB3 model (``model.predict``). The episode stops at the goal, at
    ``max_steps`` (default: the env's) or at the first blocked move (a deterministic policy that
    bumps into a wall repeats it forever); longer cycles run until ``max_steps``.
    """
    obs, _ = env.reset()
    limit = env.max_steps if max_steps is None else int(max_steps)
    info: dict[str, Any] = {}
    for _ in range(limit):
        action, _ = model.predict(np.asarray(obs), deterministic=True)
        new_obs, _, terminated, truncated, info = env.step(int(action))
        if terminated or truncated:
            return info
        if new_obs == obs:  # blocked move under a deterministic policy: it will repeat forever
            break
        obs = new_obs
    return env.episode_info(success=False)


class GridMetricsCallback(BaseCallback):
    """Log the grid metrics of training episodes (and optionally of the greedy policy).

    At the end of each episode of any env, records (averaged until the next log dump):
    ``grid/path_length``, ``grid/optimality_ratio`` (path length over ``optimal_length``, successful
    episodes only), ``grid/success_rate`` and ``grid/collisions``. With ``greedy_freq > 0`` it also
    plays the deterministic policy every ``greedy_freq`` steps on a copy of the grid env and records
    ``grid/greedy_path_length``, ``grid/greedy_optimality_ratio``, ``grid/greedy_success``, and the
    first step at which the greedy path was optimal (``first_optimal_step``).

    Works for every SB3 algorithm: the keys come from the env's ``info``, not from the model.

    :param greedy_freq: steps between greedy evaluations (0: never).
    :param verbose: verbosity.
    """

    def __init__(self, greedy_freq: int = 0, verbose: int = 0) -> None:
        super().__init__(verbose)
        if greedy_freq < 0:
            raise ValueError(f"greedy_freq must be >= 0, got {greedy_freq}")
        self.greedy_freq = int(greedy_freq)
        self.first_optimal_step: int | None = None
        self.last_greedy: dict[str, Any] | None = None
        self._eval_env: GridEnv | None = None

    def _init_callback(self) -> None:
        if self.greedy_freq:
            grid = unwrap_grid_env(self.training_env)
            self._eval_env = GridEnv(grid.grid_map, max_steps=grid.max_steps, connectivity=grid.connectivity)

    def _on_step(self) -> bool:
        dones = self.locals.get("dones")
        if dones is not None and dones.any():
            infos = self.locals["infos"]
            record = self.logger.record_mean
            for i in np.flatnonzero(dones):
                info = infos[i]
                if "path_length" not in info:
                    continue
                record("grid/path_length", info["path_length"])
                record("grid/success_rate", float(info["success"]))
                record("grid/collisions", info["collisions"])
                if info["success"]:
                    record("grid/optimality_ratio", info["path_length"] / info["optimal_length"])
        if self.greedy_freq and self.n_calls % self.greedy_freq == 0:
            self.evaluate_greedy()
        return True

    def evaluate_greedy(self) -> dict[str, Any]:
        """Play the greedy policy now and record its path metrics."""
        assert self._eval_env is not None, "greedy evaluation needs greedy_freq > 0"
        info = greedy_rollout(self.model, self._eval_env)
        ratio = info["path_length"] / info["optimal_length"] if info["success"] else float("nan")
        self.logger.record("grid/greedy_path_length", info["path_length"])
        self.logger.record("grid/greedy_success", float(info["success"]))
        if info["success"]:
            self.logger.record("grid/greedy_optimality_ratio", ratio)
            if self.first_optimal_step is None and ratio <= 1.0 + 1e-9:
                self.first_optimal_step = self.num_timesteps
        self.last_greedy = info
        return info


def map_version_now(env: Any) -> int:
    """The current map version of a grid env (0: no schedule, or not a grid env)."""
    try:
        return int(unwrap_grid_env(env).map_version)
    except ValueError:
        return 0


def _last_map_version(env: Any) -> int:
    """The last map version of a grid env's schedule (0: no schedule, or not a grid env)."""
    try:
        grid = unwrap_grid_env(env)
    except ValueError:
        return 0
    return 0 if grid.schedule is None else grid.schedule.n_versions - 1


class StopTrainingOnConvergence(BaseCallback):
    """Stop training once a convergence rule holds (see :mod:`sb3_iql.common.metrics`).

    ``rule="settled"`` (the default unless the model's ``convergence_rule`` says otherwise, as
    ``IQL(preset="paper")`` does): the deterministic greedy path, played after every training episode
    of the first env, has been the same successful path for ``window`` episodes and its largest
    Bellman residual is at most ``tolerance``. For :class:`~sb3_iql.IQL` the greedy check is the
    model's own (its table, reward shaping and residual; the compiled engine implements this
    callback exactly). For other algorithms (DQN, PPO, ...) it plays ``model.predict(...,
    deterministic=True)`` on a copy of the grid env; they have no table to take a residual of, so
    for them the rule is the path's stability alone. It needs a grid env (a fixed start).

    ``rule="paper"``: the paper's d, ``window`` consecutive successful training episodes of equal
    length — which can fire while the table is still changing (see :mod:`sb3_iql.common.metrics`).

    After training, :attr:`convergence` holds the paper's η, d, e of the episodes seen (None if not
    converged) and :attr:`stopped_episode` the episode at which the rule stopped training (None: it
    did not). On a grid env whose map changes (a schedule), it never stops on an episode run before
    the last change (as the compiled engine).

    :param rule: ``"settled"`` or ``"paper"``; None = the model's ``convergence_rule`` (IQL), else settled.
    :param window: ``W``; None = the model's ``convergence_window`` (IQL) or 10.
    :param tolerance: the settled rule's residual bound; None = the model's ``convergence_tolerance``
        (IQL) or :data:`sb3_iql.common.metrics.DEFAULT_TOLERANCE`.
    :param verbose: 1 prints a line when training stops.
    """

    def __init__(
        self, rule: str | None = None, window: int | None = None, tolerance: float | None = None, verbose: int = 0
    ) -> None:
        super().__init__(verbose)
        if rule is not None and rule not in CONVERGENCE_RULES:
            raise ValueError(f"unknown rule {rule!r}; valid: {', '.join(CONVERGENCE_RULES)}")
        if window is not None and (int(window) != window or window < 1):
            raise ValueError(f"window must be a positive integer or None, got {window!r}")
        if tolerance is not None and not (isinstance(tolerance, int | float) and 0 <= tolerance < float("inf")):
            raise ValueError(f"tolerance must be a finite number >= 0 or None, got {tolerance!r}")
        self.rule = rule
        self.window = window
        self.tolerance = tolerance
        self.convergence: Convergence | None = None
        self.stopped_episode: int | None = None
        self._tracker = ConvergenceTracker()
        self._eval_env: GridEnv | None = None
        self._active = rule or "settled"
        self._last_version = 0

    def rule_for(self, model: Any) -> str:
        """The rule in force for ``model``: ``rule``, else the model's ``convergence_rule`` (IQL), else settled."""
        return self.rule if self.rule is not None else str(getattr(model, "convergence_rule", "settled"))

    def _paper_window(self, model: Any) -> int:
        return self.window if self.window is not None else int(getattr(model, "convergence_window", 10))

    def stop_rule(self, model: Any) -> StopRule:
        """The engine's :class:`~sb3_iql.engine.StopRule` of this callback for ``model`` (its window: the
        rule's, which for the settled rule is the model's ``settled_window`` if it has one)."""
        rule = self.rule_for(model)
        window = self._paper_window(model)
        if rule == "settled" and self.window is None:
            window = int(getattr(model, "settled_window", window))
        tol = self.tolerance if self.tolerance is not None else getattr(model, "convergence_tolerance", None)
        from sb3_iql.engine import StopRule

        return StopRule(rule, window, DEFAULT_TOLERANCE if tol is None else float(tol))

    def _new_tracker(self, model: Any, version: int) -> ConvergenceTracker:
        """A fresh tracker of this callback's rule for ``model`` (the paper's window, and the rule's)."""
        rule = self.stop_rule(model)
        self._active = rule.rule
        settled = rule.window if rule.rule == "settled" else None
        return ConvergenceTracker(
            self._paper_window(model), rule.tolerance, version, greedy_checks=rule.rule == "settled",
            settled_window=settled,
        )  # fmt: skip

    def _on_training_start(self) -> None:
        self._tracker = self._new_tracker(self.model, map_version_now(self.training_env))
        self.convergence, self.stopped_episode = None, None
        self._eval_env = None
        self._last_version = _last_map_version(self.training_env)
        if self._active == "settled" and not getattr(self.model, "checks_greedy", False):  # not an IQL on a grid
            try:
                grid = unwrap_grid_env(self.training_env)
            except ValueError:
                grid = None
            if grid is None or hasattr(self.model, "q_table"):
                raise ValueError(
                    "StopTrainingOnConvergence(rule='settled') needs a grid env (it plays the greedy path from the "
                    "start); use rule='paper' on other envs"
                )
            self._eval_env = GridEnv(grid.grid_map, max_steps=grid.max_steps, connectivity=grid.connectivity)

    def _greedy(self) -> GreedyCheck:
        """The greedy check after this episode: IQL's own, or a rollout of ``model.predict``."""
        if self._eval_env is None:
            return self.model.last_greedy  # type: ignore[attr-defined]
        info = greedy_rollout(self.model, self._eval_env)
        path = tuple(self._eval_env.grid_map.to_state(c) for c in self._eval_env.trajectory)
        return GreedyCheck(bool(info["success"]), float(info["path_length"]), hash(path), 0.0)

    def _on_step(self) -> bool:
        dones = self.locals.get("dones")
        if dones is None or not dones[0]:
            return True
        info = self.locals["infos"][0]
        episode = info.get("episode")
        if episode is None:
            raise ValueError("StopTrainingOnConvergence needs Monitor-wrapped envs (info['episode'])")
        success = bool(info.get("is_success", not info.get("TimeLimit.truncated", False)))
        greedy = self._greedy() if self._active == "settled" else None
        self._tracker.add(int(episode["l"]), float(episode["r"]), success, greedy, info.get("map_version"))
        self.convergence = self._tracker.result
        adapter = getattr(self.model, "map_adapter", None)  # a noticed learner waits for a re-opening round
        may_stop = adapter is None or adapter.may_stop
        if self._tracker.holds(self._active) and info.get("map_version", 0) >= self._last_version and may_stop:
            self.stopped_episode = self._tracker.n_episodes
            if self.verbose >= 1:
                print(f"Stopping training: the {self._active} rule holds at episode {self.stopped_episode}")
            return False
        return True

    def start_record(self, model: Any, version: int = 0) -> ConvergenceTracker:
        """A fresh tracker of this callback's rule for ``model``, which IQL's compiled path feeds every
        episode of its run (then :meth:`record`); ``version``: the env's map version at the start."""
        self._tracker = self._new_tracker(model, version)
        return self._tracker

    def record(self, eps: Any) -> None:
        """Set the results as the step loop would have (used by IQL's compiled path, whose run fed the
        tracker of :meth:`start_record`): ``eps`` the kernel's :class:`~sb3_iql.engine.Episodes`."""
        self.convergence = self._tracker.result
        self.stopped_episode = eps.n_episodes if eps.stopped else None
        if eps.stopped and self.verbose >= 1:
            print(f"Stopping training: the {self._active} rule holds at episode {self.stopped_episode}")


class LineProgressCallback(BaseCallback):
    """Progress of a ``learn`` as plain lines (:class:`~sb3_iql.utils.progress.LineProgress`), for any SB3
    algorithm: what ``progress_bar=True`` shows where the output is not a terminal (a log file, a pipe),
    where SB3's bar would print nothing until the run ends.

    :param what: the lines' first word.
    :param every: seconds between two lines.
    """

    def __init__(self, what: str = "learn", every: float | None = None) -> None:
        super().__init__(0)
        self.what, self.every = what, every
        self.lines: Any = None

    def _on_training_start(self) -> None:
        from sb3_iql.utils.progress import EVERY_SECONDS, LineProgress

        total = int(self.locals.get("total_timesteps", 0) or 0) - self.model.num_timesteps
        every = EVERY_SECONDS if self.every is None else self.every
        self.lines = LineProgress(total, self.what, "env steps", every=every)
        self.start = self.model.num_timesteps
        self.lines.update(0)

    def _on_step(self) -> bool:
        self.lines.update(self.model.num_timesteps - self.start)
        return True

    def _on_training_end(self) -> None:
        if self.lines is not None:
            self.lines.update(self.model.num_timesteps - self.start)
            self.lines.close()
        self.locals, self.globals = {}, {}
