"""env.step throughput: GridS30-v0 against gymnasium's FrozenLake-v1 and CliffWalking-v1.

Every env is driven by the same loop over a precomputed list of random actions (one list per
action-space size, same seed), resetting at the end of each episode, both on the raw env
(``env.unwrapped``) and through ``gym.make``'s wrappers. Each rate is the median of several
repeats. Run::

    python benchmarks/env_step.py            # 200,000 steps x 5 repeats per row
    python benchmarks/env_step.py --check    # exit 1 if GridS30 unwrapped < 3x FrozenLake unwrapped
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import gymnasium as gym
import numpy as np
from rich.console import Console
from rich.table import Table

import sb3_iql  # noqa: F401  (registers the Grid envs)

ENV_IDS = ("GridS30-v0", "FrozenLake-v1", "CliffWalking-v1")
TARGET_RATIO = 3.0


def step_rate(env: gym.Env, actions: list[int]) -> tuple[float, int]:
    """Steps per second of ``env.step`` over ``actions`` (reset on episode end), and episodes run."""
    step, reset = env.step, env.reset
    reset(seed=0)
    episodes = 0
    t0 = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = step(a)
        if terminated or truncated:
            reset()
            episodes += 1
    return len(actions) / (time.perf_counter() - t0), episodes


def measure(env_id: str, unwrapped: bool, actions: list[int], repeats: int) -> tuple[float, int]:
    env = gym.make(env_id)
    target = env.unwrapped if unwrapped else env
    rates, episodes = [], 0
    for _ in range(repeats):
        rate, episodes = step_rate(target, actions)
        rates.append(rate)
    env.close()
    return statistics.median(rates), episodes


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=200_000, help="steps per repeat (default 200000)")
    parser.add_argument("--repeats", type=int, default=5, help="repeats per row; the median is shown")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random action lists")
    parser.add_argument("--check", action="store_true", help=f"exit 1 if the ratio is below {TARGET_RATIO}")
    args = parser.parse_args(argv)

    rng = np.random.default_rng(args.seed)
    actions_by_n: dict[int, list[int]] = {}
    rows = []
    for env_id in ENV_IDS:
        n = int(gym.make(env_id).action_space.n)
        if n not in actions_by_n:
            actions_by_n[n] = rng.integers(0, n, size=args.steps).tolist()
        for unwrapped in (True, False):
            rate, episodes = measure(env_id, unwrapped, actions_by_n[n], args.repeats)
            rows.append((env_id, unwrapped, n, rate, episodes))

    rates = {(env_id, unwrapped): rate for env_id, unwrapped, _, rate, _ in rows}
    base = rates[("FrozenLake-v1", True)]
    table = Table(
        title=f"env.step rate: {args.steps:,} random actions, median of {args.repeats} "
        f"(gymnasium {gym.__version__}, Python {sys.version.split()[0]})"
    )
    table.add_column("env")
    table.add_column("access")
    table.add_column("actions", justify="right")
    table.add_column("episodes / repeat", justify="right")
    table.add_column("steps/s", justify="right")
    table.add_column("× FrozenLake unwrapped", justify="right")
    for env_id, unwrapped, n, rate, episodes in rows:
        access = "env.unwrapped" if unwrapped else "gym.make"
        table.add_row(env_id, access, str(n), f"{episodes:,}", f"{rate:,.0f}", f"{rate / base:.2f}")
    console = Console(width=None if sys.stdout.isatty() else 110)  # no truncated cells in logs
    console.print(table)
    ratio = rates[("GridS30-v0", True)] / base
    ok = ratio >= TARGET_RATIO
    console.print(
        f"GridS30-v0 unwrapped / FrozenLake-v1 unwrapped = [bold]{ratio:.2f}[/bold] "
        f"(target ≥ {TARGET_RATIO:g}: {'[green]met[/green]' if ok else '[red]not met[/red]'})"
    )
    return 0 if ok or not args.check else 1


if __name__ == "__main__":
    sys.exit(main())
