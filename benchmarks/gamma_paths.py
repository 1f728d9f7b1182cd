"""Which discount learns the shortest path? Greedy path / optimal and d for several γ (not a test).

    python benchmarks/gamma_paths.py [--seeds 5] [--gammas 0.95,0.99,1.0] [--maps S10,S20,S30]

Plain Q-learning (IQL's defaults otherwise: α = 0.3, q_init = 0, ε = 0, random tie-breaking),
each run until the paper's convergence criterion holds or the budget ends.
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np
from rich.console import Console
from rich.table import Table

from sb3_iql import IQL, GridEnv
from sb3_iql.callbacks import StopTrainingOnConvergence, greedy_rollout

BUDGET = {"S10": 200_000, "S20": 600_000, "S30": 1_500_000}


def run(name: str, gamma: float, seed: int, q_init: float) -> dict:
    model = IQL(f"Grid{name}-v0", gamma=gamma, q_init=q_init, seed=seed)
    model.learn(BUDGET[name], callback=StopTrainingOnConvergence())
    env = GridEnv(name)
    info = greedy_rollout(model, env)
    ratio = info["path_length"] / env.optimal_length if info["success"] else float("nan")
    d = model.convergence.d if model.convergence else None
    return {"ratio": ratio, "d": d, "steps": model.num_timesteps}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--gammas", default="0.95,0.99,1.0")
    parser.add_argument("--maps", default="S10,S20,S30")
    parser.add_argument("--q-init", type=float, default=0.0)
    args = parser.parse_args()
    console = Console()
    console.print(f"{platform.node()} · {platform.processor() or platform.machine()} · {time.strftime('%Y-%m-%d')}")
    table = Table(title=f"Greedy path / optimal after convergence (q_init={args.q_init}, {args.seeds} seeds)")
    for col in ("map", "γ", "optimal paths", "mean ratio", "max ratio", "median d", "converged", "median steps"):
        table.add_column(col, justify="right")
    for name in args.maps.split(","):
        for gamma in (float(g) for g in args.gammas.split(",")):
            rows = [run(name, gamma, seed, args.q_init) for seed in range(args.seeds)]
            ratios = np.array([r["ratio"] for r in rows])
            ds = [r["d"] for r in rows if r["d"] is not None]
            table.add_row(
                name,
                f"{gamma:g}",
                f"{int(np.sum(np.abs(ratios - 1) < 1e-9))}/{len(rows)}",
                f"{np.nanmean(ratios):.4f}",
                f"{np.nanmax(ratios):.4f}",
                f"{np.median(ds):.0f}" if ds else "-",
                f"{len(ds)}/{len(rows)}",
                f"{np.median([r['steps'] for r in rows]):.0f}",
            )
    console.print(table)


if __name__ == "__main__":
    main()
