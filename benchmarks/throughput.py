"""Transitions per second of tabular learning on GridS20-v0, in one run (a benchmark, not a test).

    python benchmarks/throughput.py [--steps 200000] [--dqn-steps 5000] [--no-paper]

Rows: ``IQL.learn`` without callbacks (it dispatches to the compiled kernel); the compiled batch
engine (``sb3_iql.iql.many_seeds.run_batch``, plain Q-learning, fixed budget, threads over learners on both
cores) at n = 1, 16, 256 learners; a bare numba loop written here (env tables + ε-greedy + TD
update, no bookkeeping, one core) as the machine's limit; numpy stepping 256 independent tables
as arrays; ``IQL.learn`` through SB3's step loop (``engine="python"``, one env, plain
Q-learning); ``DummyVecEnv`` + ``Monitor`` stepping the same env with random actions and no
learning (the floor cost of SB3's loop); a CleanRL-style loop (``gym.make`` env, numpy Q-table,
ε-greedy, no SB3); SB3's ``DQN.learn`` with ``torch.set_num_threads(1)``. Every IQL row is plain model-free
Q-learning (``planning_steps=0``), so the loop is measured, not PACO or the planner. The two ratio columns are
each row's rate over the step loop's and over the batch engine's at n = 256 (above 1: faster), computed
within this one run. Then the wall-clock of the whole paper experiment (S10, S20, S30 × variants a–d × 20 seeds,
each to convergence): compiled, and ``IQL.learn`` one run after another, extrapolated from 2 seeds
per cell.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import gymnasium as gym
import numba
import numpy as np
import torch as th
from rich.console import Console
from rich.table import Table
from stable_baselines3 import DQN
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

import sb3_iql  # noqa: F401  (registers the envs)
from sb3_iql import IQL
from sb3_iql.experiments.machine import machine_summary
from sb3_iql.iql.many_seeds import run_batch

ENV_ID = "GridS20-v0"


def rate(fn, steps: int) -> float:
    t0 = time.perf_counter()
    fn(steps)
    return steps / (time.perf_counter() - t0)


#: plain model-free Q-learning (variant a): IQL's defaults plan on their own model, which this does not measure
PLAIN = {"warm_start": None, "reward_shaping": None, "planning_steps": 0}


def iql_learn(steps: int) -> None:
    IQL(ENV_ID, seed=0, **PLAIN).learn(steps, engine="python")


def iql_learn_auto(steps: int) -> None:
    IQL(ENV_ID, seed=0, **PLAIN).learn(steps)  # no callback: IQL.learn dispatches to the kernel


def batch(n: int) -> Callable[[int], None]:
    def go(steps: int) -> None:
        run_batch(ENV_ID, n, steps // n, stop_on_convergence=False, **PLAIN)

    return go


@numba.njit(cache=True)
def _bare(q, nxt, rew, goal, start, steps, eps, alpha, gamma, seed):  # pragma: no cover - benchmark
    np.random.seed(seed)  # noqa: NPY002  (numba's legacy generator is its fastest)
    n, _, n_a = q.shape
    for i in range(n):
        s = start
        for _ in range(steps):
            if np.random.random() < eps:  # noqa: NPY002
                a = np.random.randint(n_a)  # noqa: NPY002
            else:
                a = 0
                for b in range(1, n_a):
                    if q[i, s, b] > q[i, s, a]:
                        a = b
            s2 = nxt[s, a]
            target = rew[s, a]
            if s2 != goal:
                m = q[i, s2, 0]
                for b in range(1, n_a):
                    m = max(m, q[i, s2, b])
                target += gamma * m
            q[i, s, a] += alpha * (target - q[i, s, a])
            s = start if s2 == goal else s2


def bare_numba(n: int) -> Callable[[int], None]:
    env = gym.make(ENV_ID).unwrapped
    nxt, rew = env.tables.next_state, -env.tables.cost

    def go(steps: int) -> None:
        q = np.zeros((n, *nxt.shape))
        _bare(q, nxt, rew, env.goal_state, env.start_state, steps // n, 0.1, 0.3, 0.99, 0)

    _bare(np.zeros((1, *nxt.shape)), nxt, rew, env.goal_state, env.start_state, 10, 0.1, 0.3, 0.99, 0)  # compile
    return go


def numpy_arrays(n: int) -> Callable[[int], None]:
    env = gym.make(ENV_ID).unwrapped
    nxt, rew = env.tables.next_state, -env.tables.cost

    def go(steps: int) -> None:
        rng = np.random.default_rng(0)
        q = np.zeros((n, *nxt.shape))
        idx = np.arange(n)
        s = np.full(n, env.start_state)
        for _ in range(steps // n):
            greedy = q[idx, s].argmax(axis=1)
            a = np.where(rng.random(n) < 0.1, rng.integers(8, size=n), greedy)
            s2 = nxt[s, a]
            done = s2 == env.goal_state
            target = rew[s, a] + np.where(done, 0.0, 0.99 * q[idx, s2].max(axis=1))
            q[idx, s, a] += 0.3 * (target - q[idx, s, a])
            s = np.where(done, env.start_state, s2)

    return go


def dummy_vec_env(steps: int) -> None:
    venv = DummyVecEnv([lambda: Monitor(gym.make(ENV_ID))])
    venv.reset()
    actions = np.random.default_rng(0).integers(8, size=(steps, 1))
    for a in actions:
        venv.step(a)


def cleanrl_loop(steps: int, alpha: float = 0.3, gamma: float = 0.99, eps: float = 0.1) -> None:
    env = gym.make(ENV_ID)
    rng = np.random.default_rng(0)
    q = np.zeros((env.observation_space.n, env.action_space.n))
    obs, _ = env.reset(seed=0)
    for _ in range(steps):
        action = int(rng.integers(8)) if rng.random() < eps else int(q[obs].argmax())
        next_obs, reward, terminated, truncated, _ = env.step(action)
        target = reward + (0.0 if terminated else gamma * q[next_obs].max())
        q[obs, action] += alpha * (target - q[obs, action])
        obs = next_obs
        if terminated or truncated:
            obs, _ = env.reset()


def dqn_learn(steps: int) -> None:
    DQN("MlpPolicy", ENV_ID, seed=0, learning_starts=500).learn(steps)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=200_000)
    parser.add_argument("--dqn-steps", type=int, default=5_000)
    parser.add_argument("--batch-steps", type=int, default=20_000_000)
    parser.add_argument("--no-paper", dest="paper", action="store_false", help="skip the paper experiment")
    args = parser.parse_args()
    th.set_num_threads(1)  # deep baseline on one thread, as every benchmark here
    console = Console()
    console.print(machine_summary())
    run_batch(ENV_ID, 1, 1_000, **PLAIN)  # compile (cached on disk after the first run)
    rows = {
        "batch engine, n = 1": rate(batch(1), args.batch_steps),
        "batch engine, n = 16": rate(batch(16), args.batch_steps),
        "batch engine, n = 256": rate(batch(256), args.batch_steps),
        "bare numba loop (one core, no bookkeeping), n = 256": rate(bare_numba(256), args.batch_steps),
        "numpy, 256 tables stepped as arrays": rate(numpy_arrays(256), args.steps),
        "IQL.learn, no callback (compiled dispatch)": rate(iql_learn_auto, args.batch_steps // 4),
        "IQL.learn (1 env, plain Q-learning)": rate(iql_learn, args.steps),
        "DummyVecEnv + Monitor, random actions, no learning": rate(dummy_vec_env, args.steps),
        "CleanRL-style loop (gym.make, numpy Q)": rate(cleanrl_loop, args.steps),
        "DQN.learn (torch 1 thread)": rate(dqn_learn, args.dqn_steps),
    }
    iql = rows["IQL.learn (1 env, plain Q-learning)"]
    engine = rows["batch engine, n = 256"]
    table = Table(title=f"Transitions/s on {ENV_ID} (plain Q-learning)")
    table.add_column("engine")
    table.add_column("transitions/s", justify="right")
    table.add_column("× IQL.learn step loop", justify="right")
    table.add_column("× engine n = 256", justify="right")
    for name, value in rows.items():
        table.add_row(name, f"{value:,.0f}", f"{value / iql:,.3g}×", f"{value / engine:.3g}×")
    console.print(table)
    if args.paper:
        paper_experiment(console)


def paper_experiment(console: Console, seeds: int = 20, sample: int = 2) -> None:
    """Wall-clock of S10, S20, S30 × a–d × ``seeds`` seeds to the settled stop, compiled vs SB3's step loop
    (``IQL.learn(engine="python")``; the default ``IQL.learn`` would take the compiled path too)."""
    from sb3_iql.common.callbacks import StopTrainingOnConvergence
    from sb3_iql.iql.variants import variant_kwargs

    budget = {"S10": 200_000, "S20": 600_000, "S30": 1_500_000}
    compiled = python = 0.0
    steps = 0
    for name, limit in budget.items():
        for variant in "abcd":
            kwargs = variant_kwargs(variant)
            t0 = time.perf_counter()
            result = run_batch(f"Grid{name}-v0", seeds, limit, **kwargs)
            compiled += time.perf_counter() - t0
            steps += result.timesteps
            t0 = time.perf_counter()
            for seed in range(sample):
                model = IQL(f"Grid{name}-v0", seed=seed, **kwargs)
                model.learn(limit, callback=StopTrainingOnConvergence(), engine="python")
            python += (time.perf_counter() - t0) * seeds / sample
    console.print(
        f"Whole paper experiment (3 maps × a–d × {seeds} seeds, {steps:,} env steps): "
        f"compiled {compiled:.1f} s; IQL.learn (step loop) one after another ≈ {python:.0f} s "
        f"(extrapolated from {sample} seeds per cell) → {python / compiled:.0f}× faster"
    )


if __name__ == "__main__":
    main()
