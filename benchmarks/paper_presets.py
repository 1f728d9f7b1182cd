"""Why the literal paper preset does not converge within the budget, and what does: one change at a
time (not a test). The tables of docs/paper.md::

    python benchmarks/paper_presets.py --seeds 10 --budget-scale 0.1   # compare's budget
    python benchmarks/paper_presets.py --seeds 10 --budget-scale 1     # ten times that

Every row trains variant d (and a, b, c as references) with the compiled engine
(:func:`sb3_iql.iql.many_seeds.run_batch`), ``preset="paper"`` plus the row's changes, stopping at the
paper's d or at the budget (``--budget-scale`` × 2M / 6M / 15M steps). Reported per row:
seeds converged (the paper's d), mean d, the final greedy path over the A* optimum, the episodes
run, and two diagnostics of the final table:

* **optimistic**: the share of the table's entries (legal moves) still above 0, the largest value
  any return can have (every step reward is negative), i.e. entries whose optimism has not worn off;
* **Q range / step**: (max Q − min Q over legal moves) divided by the largest per-step reward
  magnitude of the shaped reward: how many steps' worth of cost the table still has to unlearn.
"""

from __future__ import annotations

import argparse
import math
import time
from typing import Any

import numpy as np

from sb3_iql import GridEnv
from sb3_iql.engine.rules import shaped_reward
from sb3_iql.experiments.machine import machine_summary
from sb3_iql.iql.many_seeds import run_batch
from sb3_iql.iql.variants import variant_kwargs

BUDGET = {"S10": 2_000_000, "S20": 6_000_000, "S30": 15_000_000}
#: row name → (variant, changes to preset="paper")
ROWS: dict[str, tuple[str, dict[str, Any]]] = {
    "a (literal)": ("a", {}),
    "c (literal)": ("c", {}),
    "b (literal)": ("b", {}),
    "d (literal)": ("d", {}),
    "d, ε = 0.1 constant": (
        "d",
        {"exploration_initial_eps": 0.1, "exploration_final_eps": 0.1, "exploration_decay": 1.0},
    ),
    "d, ε = 0": ("d", {"exploration_initial_eps": 0.0}),
    "d, q_init = 0": ("d", {"q_init": 0.0}),
    "d, optimistic mapping": ("d", {"paco_kwargs": {"mapping": "optimistic"}}),
    "d, q_init = 0, optimistic mapping": ("d", {"q_init": 0.0, "paco_kwargs": {"mapping": "optimistic"}}),
    "d, μ0 = π": ("d", {"mu0": math.pi}),
    "c, μ0 = π": ("c", {"mu0": math.pi}),
    "d, α = 1": ("d", {"learning_rate": 1.0}),
    "d, q_init = 0, bonus scale 0.1": ("d", {"q_init": 0.0, "paco_kwargs": {"scale": 0.1}}),
    "d, potential UCH": ("d", {"uch_mode": "potential", "mu0": math.pi}),
    "d, potential UCH, q_init = 0": ("d", {"uch_mode": "potential", "mu0": math.pi, "q_init": 0.0}),
    "d, paper-converging": ("d", {"preset": "paper-converging"}),
    "a, paper-converging": ("a", {"preset": "paper-converging"}),
    "c, paper-converging": ("c", {"preset": "paper-converging"}),
}


def diagnostics(q: np.ndarray, grid: GridEnv, shaping: Any) -> tuple[float, float]:
    """``(share of legal entries above 0, Q range over the largest per-step reward magnitude)``."""
    legal = ~grid.tables.blocked
    legal[grid.goal_state] = False
    step = np.abs(-grid.tables.cost)
    if shaping is not None:
        mu = float(shaping.mu(10**6))
        step = np.abs(shaped_reward(-grid.tables.cost, shaping.offset, shaping.scale, mu))
    values = q[legal]
    return float(np.mean(values > 0.0)), float((values.max() - values.min()) / step[legal].max())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--maps", default="S10,S20,S30")
    parser.add_argument("--rows", default=None, help="row names separated by ';' (default: all)")
    parser.add_argument("--budget-scale", type=float, default=1.0, help="× the budgets (2M / 6M / 15M)")
    parser.add_argument("--markdown", default=None)
    args = parser.parse_args()
    names = list(ROWS) if args.rows is None else [r.strip() for r in args.rows.split(";")]
    cols = ("map", "row", "conv.", "d", "greedy/opt", "optimal", "episodes", "env steps", "optimistic")
    cols += ("Q range / step", "s/seed")
    md = [f"Machine: {machine_summary()}. Seeds 0–{args.seeds - 1}.", "", "| " + " | ".join(cols) + " |"]
    md.append("|" + "---|" * len(cols))
    print(md[0])
    t_all = time.perf_counter()
    for m in args.maps.split(","):
        grid = GridEnv(m)
        for name in names:
            variant, change = ROWS[name]
            kw = {"preset": "paper", **variant_kwargs(variant), **change}
            res = run_batch(grid, args.seeds, int(BUDGET[m] * args.budget_scale), True, **kw)
            from sb3_iql import IQL

            shaping = IQL(GridEnv(m), **kw).shaping
            ok = [lr.convergence.d for lr in res.learners if lr.convergence.converged]
            good = [lr.ratio for lr in res.learners if lr.greedy_success]
            diag = np.array([diagnostics(lr.q_table, grid, shaping) for lr in res.learners])
            row = (
                m,
                name,
                f"{len(ok)}/{args.seeds}",
                f"{np.mean(ok):.1f}" if ok else "—",
                f"{np.mean(good):.4f}" if good else "—",
                f"{sum(lr.optimal for lr in res.learners)}/{args.seeds}",
                f"{np.mean([len(lr.episode_lengths) for lr in res.learners]):,.0f}",
                f"{np.mean([lr.timesteps for lr in res.learners]):,.0f}",
                f"{100 * diag[:, 0].mean():.1f} %",
                f"{diag[:, 1].mean():,.0f}",
                f"{np.mean([lr.seconds for lr in res.learners]):.2f}",
            )
            md.append("| " + " | ".join(row) + " |")
            print(" | ".join(row), flush=True)
    md.append(f"\nTotal wall-clock: {time.perf_counter() - t_all:.0f} s.")
    print(md[-1])
    if args.markdown:
        with open(args.markdown, "w") as fh:
            fh.write("\n".join(md) + "\n")


if __name__ == "__main__":
    main()
