"""Transitions per second of tabular learning on GridS20-v0, in one run (a benchmark, not a test).

    python benchmarks/throughput.py [--steps 200000] [--dqn-steps 5000]

Rows: ``IQL.learn`` (one env, default settings); SB3's ``DummyVecEnv`` + ``Monitor`` stepping
the same env with random actions and no learning (the floor cost of SB3's loop); a CleanRL-style
loop (``gym.make`` env, numpy Q-table, ε-greedy, no SB3); SB3's ``DQN.learn`` with
``torch.set_num_threads(1)``. Ratios are computed within this one run.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import gymnasium as gym
import numpy as np
import torch as th
from rich.console import Console
from rich.table import Table
from stable_baselines3 import DQN
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

import sb3_iql  # noqa: F401  (registers the envs)
from sb3_iql import IQL

ENV_ID = "GridS20-v0"


def rate(fn, steps: int) -> float:
    t0 = time.perf_counter()
    fn(steps)
    return steps / (time.perf_counter() - t0)


def iql_learn(steps: int) -> None:
    IQL(ENV_ID, seed=0).learn(steps)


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
    args = parser.parse_args()
    th.set_num_threads(1)  # deep baseline on one thread, as every benchmark here
    console = Console()
    with open("/proc/cpuinfo") as fh:
        cpu = next((ln.split(":", 1)[1].strip() for ln in fh if ln.startswith("model name")), "?")
    console.print(f"{cpu} · {os.cpu_count()} cores · Python {platform.python_version()} · {time.strftime('%Y-%m-%d')}")
    rows = {
        "IQL.learn (1 env, defaults)": rate(iql_learn, args.steps),
        "DummyVecEnv + Monitor, random actions, no learning": rate(dummy_vec_env, args.steps),
        "CleanRL-style loop (gym.make, numpy Q)": rate(cleanrl_loop, args.steps),
        "DQN.learn (torch 1 thread)": rate(dqn_learn, args.dqn_steps),
    }
    iql = rows["IQL.learn (1 env, defaults)"]
    table = Table(title=f"Transitions/s on {ENV_ID}")
    table.add_column("engine")
    table.add_column("transitions/s", justify="right")
    table.add_column("IQL.learn / this", justify="right")
    for name, value in rows.items():
        table.add_row(name, f"{value:,.0f}", f"{iql / value:.2f}×")
    console.print(table)


if __name__ == "__main__":
    main()
