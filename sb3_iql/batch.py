"""The compiled batch engine: many independent IQL learners on one grid map, in numba.

:func:`run_batch` trains one learner per seed with exactly the algorithm of :meth:`IQL.learn
<sb3_iql.IQL.learn>` on a single env (``DummyVecEnv`` of the grid env): the same ε-greedy with the
same uniform stream and tie rule, the same float32 reward buffer, TD update, UCH shaping and
PACO-initialised table. Same seed, same Q-table and episode lengths as the Python path (tests
check it bit for bit). Learners run in a thread pool of ``n_jobs`` threads (default: the core
count); the kernel releases the GIL, so the threads use every core.

Restrictions of the compiled path: a constant ``learning_rate`` (no schedule), a
:class:`~sb3_iql.GridEnv` (no other env), and no per-step callbacks — use ``IQL.learn`` for those.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np

from sb3_iql.envs import GridEnv
from sb3_iql.maps import GridMap
from sb3_iql.metrics import Convergence, convergence


@numba.njit(cache=True, nogil=True)
def _learn_kernel(
    q,  # (S, A) float64, updated in place
    rng,  # np.random.Generator
    next_state,  # (S, A) int64
    reward,  # (S, A) float64: the env's reward of each transition
    blocked,  # (S, A) bool
    goal,
    start,
    max_steps,
    total_timesteps,
    lr,
    gamma,
    eps_initial,
    eps_final,
    eps_fraction,
    eps_decay,  # <= 0: linear schedule over timesteps
    learning_starts,
    has_shaping,
    offset,  # (S, A) float64: RewardShaping.offset
    scale,  # (S, A) float64: RewardShaping.scale
    mu_table,  # (max_episodes + 1,) μ(t)
    window,
    stop_on_convergence,
    ep_len,  # (max_episodes,) int64 out
    ep_ret,  # (max_episodes,) float64 out
    ep_success,  # (max_episodes,) bool out
    ep_collisions,  # (max_episodes,) int64 out
):
    n_actions = q.shape[1]
    max_episodes = ep_len.shape[0]
    s = start
    t_ep = 0
    ret = 0.0
    coll = 0
    n_ep = 0
    streak = 0
    eps = eps_initial
    constant_eps = eps_decay > 0.0 or eps_initial == eps_final
    mu = mu_table[0]
    steps = 0
    td_sum = 0.0
    td_count = 0
    ties = np.empty(n_actions, dtype=np.int64)
    while steps < total_timesteps:
        # ---- action: IQL._select_actions
        if steps < learning_starts or (eps > 0.0 and rng.random() < eps):
            a = int(rng.random() * n_actions)
        else:
            best = q[s, 0]
            for b in range(1, n_actions):
                if q[s, b] > best:
                    best = q[s, b]
            k = 0
            for b in range(n_actions):
                if q[s, b] == best:
                    ties[k] = b
                    k += 1
            a = ties[0] if k == 1 else ties[int(rng.random() * k)]
        # ---- env step: GridEnv.step
        s2 = next_state[s, a]
        r_env = reward[s, a]
        r = np.float64(np.float32(r_env))  # DummyVecEnv's float32 reward buffer
        t_ep += 1
        ret += r_env
        if blocked[s, a]:
            coll += 1
        terminated = s2 == goal
        truncated = (t_ep >= max_steps) and not terminated
        steps += 1
        done = terminated or truncated
        if done:
            # Monitor's episode return (rounded as Monitor does) and the convergence tracker
            if n_ep < max_episodes:
                ep_len[n_ep] = t_ep
                ep_ret[n_ep] = ret
                ep_success[n_ep] = terminated
                ep_collisions[n_ep] = coll
            same = terminated and n_ep > 0 and ep_success[n_ep - 1] and ep_len[n_ep - 1] == t_ep
            streak = streak + 1 if same else (1 if terminated else 0)
            n_ep += 1
            if stop_on_convergence and streak >= window:
                break  # StopTrainingOnConvergence stops before this step's update
        # ---- TD update (after the callbacks in IQL.learn)
        if steps > learning_starts:
            if not done:
                s_boot = s2
            elif truncated:
                s_boot = s2  # terminal_observation
            else:
                s_boot = -1
            if has_shaping:
                r = r + offset[s, a] + mu * scale[s, a]
            if s_boot >= 0:
                best = q[s_boot, 0]
                for b in range(1, n_actions):
                    if q[s_boot, b] > best:
                        best = q[s_boot, b]
                r += gamma * best
            td = r - q[s, a]
            q[s, a] += lr * td
            td_sum += abs(td)
            td_count += 1
        if not constant_eps:
            progress = 1.0 - steps / total_timesteps
            if (1 - progress) > eps_fraction:
                eps = eps_final
            else:
                eps = eps_initial + (1 - progress) * (eps_final - eps_initial) / eps_fraction
        if done:
            if eps_decay > 0.0:
                eps = max(eps_final, eps_initial * math.pow(eps_decay, float(n_ep)))
            mu = mu_table[min(n_ep, mu_table.shape[0] - 1)]
            s = start
            t_ep = 0
            ret = 0.0
            coll = 0
        else:
            s = s2
    return steps, n_ep, td_sum, td_count


@dataclass
class LearnerResult:
    """One learner of a batch."""

    seed: int
    q_table: np.ndarray
    episode_lengths: np.ndarray
    episode_returns: np.ndarray
    episode_successes: np.ndarray
    episode_collisions: np.ndarray
    timesteps: int
    convergence: Convergence
    initial_table: np.ndarray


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


def _fewest_moves(env: GridEnv) -> int:
    depth = {env.start_state: 0}
    queue = [env.start_state]
    nxt, blk = env.tables.next_state.tolist(), env.tables.blocked.tolist()
    for u in queue:
        for v, b in zip(nxt[u], blk[u], strict=True):
            if not b and v not in depth:
                depth[v] = depth[u] + 1
                queue.append(v)
    return depth.get(env.goal_state, 1)


def prepare(env: str | GridMap | GridEnv, seed: int, **iql_kwargs: Any) -> tuple[Any, GridEnv, Any]:
    """The ``IQL`` model whose settings every learner shares, its grid env and warm-start callback."""
    from sb3_iql.iql import IQL

    model = IQL(_as_env(env), seed=seed, **iql_kwargs)
    grid = model.env.envs[0].unwrapped  # type: ignore[union-attr]
    if not isinstance(grid, GridEnv):
        raise ValueError("run_batch needs a grid env")
    if callable(model.learning_rate):
        raise ValueError("the batch engine needs a constant learning_rate; use IQL.learn for schedules")
    warm, _ = model._resolve_variant(model.env)  # type: ignore[arg-type]
    if warm is not None:
        warm.init_callback(model)
    return model, grid, warm


def _as_env(env: str | GridMap | GridEnv) -> Any:
    if isinstance(env, GridMap):
        return GridEnv(env)
    if isinstance(env, GridEnv):
        return GridEnv(env.grid_map, env.goal_reward, env.max_steps, env.connectivity)
    return env


class KernelRun:
    """The kernel's inputs for one model's settings on one grid; :meth:`run` trains one table."""

    def __init__(self, model: Any, grid: GridEnv, total_timesteps: int) -> None:
        self.model, self.grid, self.total = model, grid, int(total_timesteps)
        self.max_episodes = self.total // max(1, min(_fewest_moves(grid), grid.max_steps)) + 1
        shaping = model._shaping
        self.shaping = shaping
        self.mu_table = np.array([shaping.mu(t) for t in range(self.max_episodes + 1)] if shaping else [0.0])
        self.offset = np.ascontiguousarray(shaping.offset) if shaping is not None else np.zeros((1, 1))
        self.scale = np.ascontiguousarray(shaping.scale) if shaping is not None else np.zeros((1, 1))
        self.rewards = np.array([[r for (_, r, _, _) in row] for row in grid._table], dtype=np.float64)

    def run(
        self, q: np.ndarray, rng: np.random.Generator, stop_on_convergence: bool
    ) -> tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Train ``q`` in place; ``(steps, lengths, returns, successes, collisions)`` per episode."""
        m, g, n_max = self.model, self.grid, self.max_episodes
        lengths = np.zeros(n_max, dtype=np.int64)
        returns = np.zeros(n_max)
        success = np.zeros(n_max, dtype=np.bool_)
        collisions = np.zeros(n_max, dtype=np.int64)
        steps, n_ep, self.td_sum, self.td_count = _learn_kernel(
            q,
            rng,
            g.tables.next_state,
            self.rewards,
            g.tables.blocked,
            g.goal_state,
            g.start_state,
            g.max_steps,
            self.total,
            float(m.learning_rate),
            float(m.gamma),
            float(m.exploration_initial_eps),
            float(m.exploration_final_eps),
            float(m.exploration_fraction),
            float(m.exploration_decay or 0.0),
            int(m.learning_starts),
            self.shaping is not None,
            self.offset,
            self.scale,
            self.mu_table,
            int(m.convergence_window),
            bool(stop_on_convergence),
            lengths,
            returns,
            success,
            collisions,
        )
        n = min(n_ep, n_max)
        rounded = np.round(returns[:n], 6)  # Monitor rounds episode returns to 6 decimals
        return int(steps), lengths[:n].copy(), rounded, success[:n].copy(), collisions[:n].copy()


def run_batch(
    env: str | GridMap | GridEnv,
    seeds: Sequence[int] | int,
    total_timesteps: int,
    stop_on_convergence: bool = True,
    n_jobs: int | None = None,
    **iql_kwargs: Any,
) -> BatchResult:
    """Train one IQL learner per seed with the compiled kernel.

    :param env: an env id (``"GridS20-v0"``), a :class:`GridMap` or a :class:`GridEnv`.
    :param seeds: the learners' seeds, or ``n`` for seeds ``0 .. n-1``.
    :param total_timesteps: step budget per learner.
    :param stop_on_convergence: stop each learner as ``StopTrainingOnConvergence`` would.
    :param n_jobs: threads (default: ``os.cpu_count()``).
    :param iql_kwargs: any :class:`~sb3_iql.IQL` argument (variant, preset, γ, ε schedule, ...).
    :return: per-learner Q-tables, episode statistics and :class:`~sb3_iql.metrics.Convergence`.
    """
    seed_list = list(range(seeds)) if isinstance(seeds, int) else [int(s) for s in seeds]
    if not seed_list:
        raise ValueError("run_batch needs at least one seed")
    if int(total_timesteps) != total_timesteps or total_timesteps < 1:
        raise ValueError(f"total_timesteps must be a positive integer, got {total_timesteps!r}")
    t0 = time.perf_counter()
    model, grid, warm = prepare(env, seed_list[0], **iql_kwargs)
    kernel = KernelRun(model, grid, int(total_timesteps))
    q_start = model.q_table.copy()

    def one(seed: int) -> LearnerResult:
        table = (
            q_start if warm is None else np.asarray(warm.initial_table(grid, q_start.copy(), seed), dtype=np.float64)
        )
        q = table.copy()
        steps, lengths, returns, success, collisions = kernel.run(q, np.random.default_rng(seed), stop_on_convergence)
        conv = convergence(lengths, returns, model.convergence_window, successes=success)
        return LearnerResult(seed, q, lengths, returns, success, collisions, steps, conv, table)

    workers = (os.cpu_count() or 1) if n_jobs is None else int(n_jobs)
    if workers < 1:
        raise ValueError(f"n_jobs must be >= 1, got {n_jobs}")
    if workers == 1 or len(seed_list) == 1:
        learners = [one(seed) for seed in seed_list]
    else:
        with ThreadPoolExecutor(max_workers=workers) as pool:
            learners = list(pool.map(one, seed_list))
    return BatchResult(learners, time.perf_counter() - t0, model.variant)


class _TableModel:
    """The deterministic policy of a Q-table, with ``predict`` as SB3 models have it."""

    def __init__(self, q_table: np.ndarray) -> None:
        self.q_table = q_table

    def predict(self, obs: Any, deterministic: bool = True) -> tuple[np.ndarray, None]:
        return np.asarray(self.q_table[int(obs)].argmax()), None


def greedy_info(q_table: np.ndarray, env: GridEnv) -> dict[str, Any]:
    """Episode-end info of the greedy policy of ``q_table`` (lowest index on ties) on ``env``."""
    from sb3_iql.callbacks import greedy_rollout

    return greedy_rollout(_TableModel(q_table), env)
