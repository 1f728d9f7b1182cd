"""``make demo``: train plain Q-learning, the paper's IQL and IQL's defaults on a grid env; print the paper's
metrics and what each cost.

    python -m sb3_iql.cli.demo [--env GridS20-v0] [--timesteps 600000] [--seed 0]

Three learners with the same seed, each until the settled rule stops it (or the budget):

* plain Q-learning (variant a: no warm start, no shaping, model-free);
* the paper's IQL (variant d: PACO's ant-colony warm start + UCH shaping, model-free), with this project's
  γ = 1, ε = 0 and stopping rule (its PACO mapping writes the octile bound under PACO's path);
* IQL's defaults, ``IQL(env)``: the closed-form octile bound (no PACO run) + potential UCH + exact planning
  on the learner's own model. None of the three is in the paper.

It prints the paper's η, d, e, the improvement index J of the paper's IQL over Q-learning, the greedy
path against the A* optimum, and what each cost: env steps, steps until the greedy path stays optimal,
planning backups, PACO's ant steps and wall-clock (PACO and planning included).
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
from sb3_iql.utils.outputs import check_output_file

#: the demo's learners: name → (row label, what it is: the IQL call and its parts)
LEARNERS = {
    "a": (
        "a) plain Q-learning",
        "IQL(env, warm_start=None, reward_shaping=None, planning_steps=0): no warm start, no shaping, model-free",
    ),
    "d": (
        "d) the paper's IQL",
        "IQL(env, planning_steps=0): PACO's warm start (its optimistic mapping writes the octile bound under PACO's "
        "path) + potential UCH, model-free",
    ),
    "default": (
        "IQL's defaults",
        "IQL(env): the octile bound (no PACO run) + potential UCH + exact planning on its own model; not in the paper",
    ),
}
LABELS = {name: label for name, (label, _) in LEARNERS.items()}


def train_variant(env: str | GridMap, variant: str, timesteps: int, seed: int) -> tuple[dict[str, Any], IQL]:
    """Train one variant until the settled rule stops it (or ``timesteps``); its metrics row and the model.

    :param env: a grid env id or a map."""
    kwargs = variant_kwargs(variant)
    model = IQL(as_grid_env(env, what="the demo"), seed=seed, **kwargs)
    t0 = time.perf_counter()
    model.learn(timesteps, callback=StopTrainingOnConvergence(), progress_bar=True)
    seconds = time.perf_counter() - t0
    grid = unwrap_grid_env(model.env)
    greedy = greedy_rollout(model, as_grid_env(grid.grid_map))  # a new env: the greedy play steps it
    conv, tracker = model.convergence, model.tracker
    checks = tracker.greedy
    to_opt = None  # from every episode's records (a run past the tracker's keep_episodes keeps a sample)
    if tracker.history.complete and tracker.checks.complete:
        successes, lengths = [c.success for c in checks], [c.length for c in checks]
        to_opt = time_to_optimum(successes, lengths, tracker.lengths, grid.optimal_length)
    assert model.env is not None
    warm = model.variant_on(model.env).warm_start  # the callback that wrote the initial table
    stats = getattr(warm, "log_values", {})  # PACO's seconds and ant steps (the bound has none)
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
    parser.add_argument(
        "--figure", default="results/iql_greedy_path.png", help="PNG of the greedy path of IQL's defaults ('': none)"
    )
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
    for variant in LEARNERS:
        console.print(f"Training {LABELS[variant]} (seed {args.seed}) until the settled rule stops it …")
        row, models[variant] = train_variant(env, variant, args.timesteps, args.seed)
        rows.append(row)
    table = Table(title=f"Paper metrics and costs on {args.env} (seed {args.seed}; window W = 10)")
    cols = ("learner", "η", "d", "e (unshaped)", "settled at", "greedy / optimal", "env steps", "steps to optimum")
    for col in (*cols, "planning backups", "PACO ant steps", "seconds"):
        table.add_column(col, justify="left" if col == "learner" else "right", no_wrap=col == "learner")
    for r in rows:
        table.add_row(
            r["variant"], _fmt(r["eta"]), _fmt(r["d"]), _fmt(r["e"]), _fmt(r["settled"]), _fmt(r["ratio"]),
            _fmt(r["steps"]), _fmt(r["to_optimum"]), _fmt(r["backups"]), r["paco"], _fmt(r["seconds"], 2),
        )  # fmt: skip
    console.print(table)
    for label, what in LEARNERS.values():
        console.print(f"  {label} = {what}", markup=False)
    console.print(
        "d: the paper's convergence episode (10 equal successful episodes; —: not before the stop). Training stops "
        "at the settled rule (the greedy path unchanged and consistent with its own values); steps to optimum: env "
        "steps until the "
        "greedy path stays A*-optimal; planning backups: full Bellman backups on the learner's own model (0 "
        "without planning); seconds include PACO and planning."
    )
    a, d = models["a"].convergence, models["d"].convergence
    if a is not None and d is not None:
        console.print(
            f"J (paper eq. 9) of the paper's IQL over Q-learning: [bold]{improvement_index(a, d):.2f} %[/bold]"
        )
    console.print(
        "IQL's defaults are not the paper's algorithm: their speed comes from the octile bound (an admissible "
        "heuristic as the initial table, as LRTA* and RTDP start) and from planning on the learner's own model, "
        "neither of which the paper has; on top of the bound potential UCH changes no choice. The paper's IQL is "
        "IQL(env, planning_steps=0); its own settings preset='paper' (docs/paper.md)."
    )
    path_env = as_grid_env(grid.grid_map, render_mode="ansi")
    greedy_rollout(models["default"], path_env)
    console.print("The greedy path of IQL's defaults ('*'):")
    console.print(path_env.render(), end="", markup=False)
    if args.figure:
        Path(args.figure).parent.mkdir(parents=True, exist_ok=True)
        path_env.save_png(args.figure, path=path_env.trajectory)
        console.print(f"path figure: {args.figure}")


if __name__ == "__main__":
    main()
