"""``make demo``: train Q-learning and Improved Q-learning (IQL) on a grid env; print the paper's metrics.

    python -m sb3_iql.cli.demo [--env GridS20-v0] [--timesteps 600000] [--seed 0]

Trains variant a (plain Q-learning), the octile bound alone (``warm_start="bound"``: no PACO run),
variant d (IQL: PACO warm start + UCH shaping) and IQL planning on its own model
(``planning_steps="all"``) with the same seed, each until the settled rule stops it, and prints the
paper's η, d, e, the improvement index J of d over a, the greedy path against the A* optimum, and
what each cost: env steps, steps until the greedy path stays optimal, planning backups, PACO's ant
steps and wall-clock (PACO and planning included). The bound's row shows which part buys the speed-up.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table

from sb3_iql.cli.arguments import OneLineParser, budget, env_id, non_negative_int
from sb3_iql.common.callbacks import StopTrainingOnConvergence, greedy_rollout
from sb3_iql.common.metrics import improvement_index, time_to_optimum
from sb3_iql.envs import as_grid_env, unwrap_grid_env
from sb3_iql.grid.maps import GridMap
from sb3_iql.iql import IQL
from sb3_iql.iql.variants import variant_kwargs
from sb3_iql.iql.warm_start import BoundWarmStart, PACOWarmStart, QTableWarmStart
from sb3_iql.utils.outputs import check_output_file

LABELS = {
    "a": "a) Q-learning",
    "bound": "octile bound alone (no PACO)",
    "d": "d) IQL (bound + PACO + UCH)",
    "d-planning": "IQL + planning on its own model",
}


def train_variant(env: str | GridMap, variant: str, timesteps: int, seed: int) -> tuple[dict[str, Any], IQL]:
    """Train one variant until the settled rule stops it (or ``timesteps``); its metrics row and the model.

    :param env: a grid env id or a map."""
    kwargs = variant_kwargs(variant)
    kinds: dict[str, type[QTableWarmStart]] = {"paco": PACOWarmStart, "bound": BoundWarmStart}
    warm = kinds[kwargs["warm_start"]]() if kwargs["warm_start"] in kinds else None
    kwargs["warm_start"] = warm
    model = IQL(as_grid_env(env, what="the demo"), seed=seed, **kwargs)
    t0 = time.perf_counter()
    model.learn(timesteps, callback=StopTrainingOnConvergence(), progress_bar=True)
    seconds = time.perf_counter() - t0
    grid = unwrap_grid_env(model.env)
    greedy = greedy_rollout(model, as_grid_env(grid.grid_map))  # a new env: the greedy play steps it
    conv, tracker = model.convergence, model._tracker
    checks = tracker.greedy
    to_opt = None  # from every episode's records (a run past the tracker's keep_episodes keeps a sample)
    if tracker.history.complete and tracker.checks.complete:
        oks, lengths = [c.success for c in checks], [c.length for c in checks]
        to_opt = time_to_optimum(oks, lengths, tracker.lengths, grid.optimal_length)
    stats = warm.log_values if warm is not None else {}
    return {
        "variant": LABELS.get(variant, variant),
        "eta": conv.eta if conv else None,
        "d": conv.d if conv else None,
        "e": conv.e if conv else None,
        "settled": model.settled,
        "ratio": greedy["path_length"] / grid.optimal_length if greedy["success"] else None,
        "steps": model.num_timesteps,
        "to_optimum": to_opt[1] if to_opt else None,
        "backups": model.planning_backups,
        "paco": f"{stats['paco/ant_steps']:,.0f} ({stats['paco/seconds']:.3f} s)" if "paco/ant_steps" in stats else "—",
        "seconds": seconds,
    }, model


def _fmt(value: Any, digits: int = 4) -> str:
    if value is None:
        return "—"
    return f"{value:.{digits}f}" if isinstance(value, float) else f"{value:,}"


def main(argv: list[str] | None = None) -> None:
    parser = OneLineParser(
        prog="sb3-iql demo", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--env", type=env_id, default="GridS20-v0", help="a grid env id, S10/S20/S30 or a map file")
    parser.add_argument("--timesteps", type=budget, default=600_000, help="budget per variant")
    parser.add_argument("--seed", type=non_negative_int, default=0)
    parser.add_argument("--figure", default="results/iql_greedy_path.png", help="PNG of IQL's path ('': none)")
    args = parser.parse_args(argv)
    if args.figure:  # checked before training
        check_output_file(args.figure, "--figure")
    console = Console(width=None if sys.stdout.isatty() else 150)  # a log file gets the whole table
    env: str = args.env  # an env id or a map file (a .txt with S and G: the demo takes no --start/--goal)
    grid = unwrap_grid_env(as_grid_env(env, what="the demo"))
    console.print(
        f"[bold]{args.env}[/bold]: {grid.grid_map.n_rows}×{grid.grid_map.n_cols} map, "
        f"A* optimal path length {grid.optimal_length:.4f}"
    )
    rows, models = [], {}
    for variant in LABELS:
        console.print(f"Training {LABELS[variant]} (seed {args.seed}) until the settled rule stops it …")
        row, models[variant] = train_variant(env, variant, args.timesteps, args.seed)
        rows.append(row)
    table = Table(title=f"Paper metrics and costs on {args.env} (seed {args.seed}; window W = 10)")
    cols = ("variant", "η", "d", "e (unshaped)", "settled at", "greedy / optimal", "env steps", "steps to optimum")
    for col in (*cols, "planning backups", "PACO ant steps", "seconds"):
        table.add_column(col, justify="left" if col == "variant" else "right")
    for r in rows:
        table.add_row(
            r["variant"], _fmt(r["eta"]), _fmt(r["d"]), _fmt(r["e"]), _fmt(r["settled"]), _fmt(r["ratio"]),
            _fmt(r["steps"]), _fmt(r["to_optimum"]), _fmt(r["backups"]), r["paco"], _fmt(r["seconds"], 2),
        )  # fmt: skip
    console.print(table)
    console.print(
        "d: the paper's convergence episode (10 equal successful episodes). Training stops at the settled rule "
        "(the greedy path unchanged over 10 episodes and consistent with its own values); steps to optimum: env "
        "steps until the greedy path stays A*-optimal; planning backups: full Bellman backups on the learner's "
        "own model (0 without planning); seconds include PACO and planning."
    )
    a, d = models["a"].convergence, models["d"].convergence
    if a is not None and d is not None:
        console.print(f"J (paper eq. 9) of IQL over Q-learning: [bold]{improvement_index(a, d):.2f} %[/bold]")
    bound_steps, iql_steps = rows[1]["to_optimum"], rows[2]["to_optimum"]
    if bound_steps is not None and iql_steps is not None:
        console.print(
            f"What buys the speed-up: the octile bound alone, with no PACO run, reaches the optimum in "
            f"{bound_steps:,} env steps, IQL in {iql_steps:,} (plus PACO's ant steps): optimistic initial values "
            "from an admissible heuristic, as in LRTA*/RTDP; docs/variants.md has the ablation."
        )
    path_env = as_grid_env(grid.grid_map, render_mode="ansi")
    greedy_rollout(models["d"], path_env)
    console.print("IQL's greedy path ('*'):")
    console.print(path_env.render(), end="", markup=False)
    if args.figure:
        Path(args.figure).parent.mkdir(parents=True, exist_ok=True)
        path_env.save_png(args.figure, path=path_env.trajectory)
        console.print(f"path figure: {args.figure}")


if __name__ == "__main__":
    main()
