"""sb3-iql: tabular Q-learning for raster path planning around Improved Q-learning (IQL, Liu et al. 2025;
not Implicit Q-Learning).

IQL's defaults (``--variant default``) are this project's learner, not the paper's: the closed-form octile
bound as the initial table, potential UCH and exact planning on the learner's own model. The paper's IQL
(PACO warm start + UCH, model-free) is ``--variant d``; its own settings (Table 7) ``--preset paper``.

Commands: train, compare, reproduce, plot, suite, demo and zoo (rl_zoo3 with iql and ql registered).

sb3-iql train GridS20-v0 --seed 0 --save iql_s20          # IQL's defaults, until the settled rule holds
sb3-iql train GridS20-v0 --variant d --seed 0             # the paper's IQL: PACO + UCH, model-free
sb3-iql train GridS20-v0 --algo dqn --timesteps 50000 --tensorboard-log runs/
sb3-iql train --map arena.map --scen arena.map.scen --scen-index 3
sb3-iql compare --maps S10 --map maze.png --start 0,0 --goal 31,31 --seeds 5 --out results/maze
sb3-iql reproduce --seeds 20 --out docs/reproduction.md
sb3-iql suite arena.map --scen arena.map.scen --carry --fresh --out results-suite/
sb3-iql compare --maps S30:block-path,S30:doors --variants a,d --seeds 5 --out results/changing
sb3-iql demo
sb3-iql zoo train --algo iql --env GridS20-v0
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table

from sb3_iql.cli.arguments import (
    OneLineParser,
    budget,
    cell,
    env_id,
    fail,
    indices,
    learner_options,
    non_negative_int,
    positive_float,
    positive_int,
    seed_count,
)
from sb3_iql.cli.suite import add_parser as add_suite_parser
from sb3_iql.engine.settings import STOP_RULES
from sb3_iql.experiments.names import EXPLORATIONS
from sb3_iql.grid.maps import BUILTIN_MAP_NAMES
from sb3_iql.iql.uch import DISTANCES
from sb3_iql.iql.variants import BASELINE_EPSILON, PRESETS
from sb3_iql.utils.outputs import atomic_save, check_output_dir, check_output_file, zip_path

ALGOS = ("iql", "ql", "dqn", "ppo")
#: ``train``'s budget for the deep algorithms when none is given
DEEP_TIMESTEPS = 200_000


def _map_files(args: argparse.Namespace, positional: str | None = None) -> list[Any]:
    """The maps of ``--map``/``--start``/``--goal``/``--scen``/``--scen-index`` (``[]`` if none given)."""
    from sb3_iql.grid.map_files import load_maps

    map_file = args.map or positional
    if args.scen_index is not None and args.scen is None:
        raise ValueError("--scen-index needs --scen FILE (a MovingAI scenario file)")
    if (args.start is not None or args.goal is not None) and map_file is None:
        raise ValueError("--start/--goal need a map file: --map FILE")
    if map_file is None and args.scen is None:
        return []
    return load_maps(map_file, args.start, args.goal, args.scen, args.scen_index or [0])


def _train_env(args: argparse.Namespace) -> Any:
    """The env id or :class:`GridMap` to train on."""
    import gymnasium as gym

    if args.env is not None and args.map is not None:
        raise ValueError("give the env or --map FILE, not both")
    positional = args.env if args.env is not None and args.env not in gym.registry else None
    maps = _map_files(args, positional)
    if len(maps) > 1:
        raise ValueError(f"train runs one scenario: give one --scen-index, got {len(maps)}")
    if maps:
        return maps[0]
    if args.env is None:
        raise ValueError("give an env (GridS20-v0, S20, a gymnasium id) or a map file (--map FILE, --scen FILE)")
    return args.env


def _make_model(args: argparse.Namespace, env: Any) -> Any:
    import gymnasium as gym

    from sb3_iql.envs import as_grid_env
    from sb3_iql.iql import IQL
    from sb3_iql.iql.variants import learner_kwargs

    if not (isinstance(env, str) and env in gym.registry):  # a map (any tabular env id goes as it is)
        env = as_grid_env(env, what="sb3-iql train")
    common = {"seed": args.seed, "verbose": args.verbose, "tensorboard_log": args.tensorboard_log}
    if args.algo in ("iql", "ql"):
        return IQL(env, **learner_kwargs(args.algo, args.variant, args.distance, args.preset), **common)
    import torch as th
    from stable_baselines3 import DQN, PPO

    th.set_num_threads(1)
    return {"dqn": DQN, "ppo": PPO}[args.algo]("MlpPolicy", env, **common)


def cmd_train(args: argparse.Namespace) -> int:
    from sb3_iql.common.callbacks import (
        GridMetricsCallback,
        LineProgressCallback,
        StopTrainingOnConvergence,
        greedy_rollout,
    )
    from sb3_iql.envs import GridEnv, unwrap_grid_env
    from sb3_iql.utils.progress import is_terminal

    console = Console()
    if args.save is not None:  # checked before training: a bad path must not cost the model
        check_output_file(args.save, "--save", ".zip")
    if args.tensorboard_log:
        check_output_dir(args.tensorboard_log, "--tensorboard-log")
    env = _train_env(args)
    env_name = env if isinstance(env, str) else env.name
    model = _make_model(args, env)
    from sb3_iql.iql.warm_start import PACOWarmStart
    from sb3_iql.utils.numba_cache import CORE, ENV, PACO

    tabular = args.algo in ("iql", "ql")
    paco = tabular and isinstance(model.variant_on(model.env).warm_start, PACOWarmStart)
    note_compile("train", (CORE + PACO if paco else CORE) if tabular else ENV)
    try:
        grid = unwrap_grid_env(model.get_env())
    except ValueError:
        grid = None
    # the grid/* TensorBoard tags need SB3's step loop; without a TensorBoard log IQL runs compiled
    metrics = grid is not None and (args.tensorboard_log is not None or not tabular)
    callbacks: list[Any] = [GridMetricsCallback()] if metrics else []
    if args.stop_on_convergence:
        rule = args.stop_rule if grid is not None else "paper"  # the settled rule plays the greedy path of a grid
        callbacks.append(StopTrainingOnConvergence(rule=rule))
    steps = args.timesteps
    if steps is None and not tabular:
        steps = DEEP_TIMESTEPS
    if steps is None and grid is None:  # learn() without a budget needs a grid env's fixed start
        raise ValueError(f"{env_name} is not a grid env: give a budget, --timesteps N (until-settled needs a map)")
    progress = not args.no_progress
    if progress and not tabular and not is_terminal():  # SB3's bar shows nothing in a log file
        callbacks.append(LineProgressCallback(args.algo))
        progress = False
    name = f"{args.algo}_{env_name}_s{args.seed}"
    t0 = time.perf_counter()
    model.learn(steps, callback=callbacks or None, tb_log_name=name, progress_bar=progress)
    seconds = time.perf_counter() - t0
    table = Table(title=f"{args.algo} on {env_name} (seed {args.seed})")
    table.add_column("metric")
    table.add_column("value", justify="right")
    conv = getattr(model, "convergence", None) or (callbacks[-1].convergence if args.stop_on_convergence else None)
    for label, value in (("η", conv and conv.eta), ("d", conv and conv.d), ("e", conv and conv.e)):
        table.add_row(
            label, "not converged" if value is None else f"{value:.4f}" if isinstance(value, float) else str(value)
        )
    if grid is not None:
        info = greedy_rollout(model, GridEnv(grid.grid_map, max_steps=grid.max_steps, connectivity=grid.connectivity))
        ratio = info["path_length"] / grid.optimal_length if info["success"] else None
        table.add_row("greedy path length", f"{info['path_length']:.4f}" if info["success"] else "goal not reached")
        table.add_row("optimal length (A*)", f"{grid.optimal_length:.4f}")
        table.add_row("greedy / optimal", "—" if ratio is None else f"{ratio:.4f}")
    if tabular and grid is not None:
        settled = getattr(model, "settled", None)
        table.add_row("settled at episode", "not settled" if settled is None else f"{settled:,}")
    table.add_row("env steps", f"{model.num_timesteps:,}")
    if getattr(model, "planning_backups", 0):
        table.add_row("planning backups", f"{model.planning_backups:,}")
    table.add_row("seconds", f"{seconds:.2f}")
    console.print(table)
    if args.save is not None:
        console.print(f"saved to {_save_or_keep(model, args.save)}", markup=False)
    return 0


def _save_or_keep(model: Any, path: str) -> Path:
    """Save the trained model to ``path`` (whole or not at all); the path written.

    :raises OSError: one line naming ``path`` and where the model was kept instead (a new folder in the
        system's temporary folder), so that a full disk does not cost the training.
    """
    try:
        return atomic_save(path, model.save)
    except OSError as exc:
        keep = Path(tempfile.mkdtemp(prefix="sb3-iql-")) / zip_path(path).name
        try:
            atomic_save(keep, model.save)
        except OSError as again:
            raise OSError(f"{exc}; keeping the model in {keep} failed too ({again}): it is lost") from None
        raise OSError(f"{exc}; the trained model was kept in {keep} instead") from None


def cmd_compare(args: argparse.Namespace) -> int:
    from sb3_iql.experiments import runner as ex

    check_output_dir(args.out, "--out")
    if args.tensorboard_log:
        check_output_dir(args.tensorboard_log, "--tensorboard-log")
    split = lambda v: [x for x in (v or "").split(",") if x.strip()]  # noqa: E731
    files = _map_files(args)
    maps = split(args.maps) if args.maps is not None else ([] if files else ["S10", "S20"])
    cells = ex.make_cells(
        [*maps, *files], args.seeds, split(args.variants), split(args.distances), split(args.baselines),
        split(args.deep), args.deep_seeds,
    )  # fmt: skip
    config: dict[str, Any] = {"deep_steps": args.deep_steps, "greedy_every": args.greedy_every}
    config["tensorboard_log"] = args.tensorboard_log
    config["stop"] = args.stop
    if args.exploration != "native":  # native is the default: its cells keep their ids
        config["exploration"] = args.exploration
    if args.timesteps:
        config["budget"] = dict.fromkeys(dict.fromkeys(c.map for c in cells), args.timesteps)
    command = "sb3-iql " + " ".join(sys.argv[1:]) if args.command_line is None else args.command_line
    from sb3_iql.utils.numba_cache import CORE, ENV, PACO

    tabular = any(c.algo not in ("dqn", "ppo") for c in cells)
    paco = uses_paco([c.variant for c in cells if c.algo == "iql"])
    kernels = (CORE + PACO if paco else CORE) if tabular else ENV
    note_compile("compare", kernels)
    ex.compare(
        cells, args.out, config, args.jobs, args.dask_scheduler, args.max_cells, command, dask_timeout=args.dask_timeout
    )
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    from sb3_iql.paper.report import write_report
    from sb3_iql.paper.reproduction import BUDGETS, Row, plan, run_reproduction

    check_output_file(args.out, "--out", ".md")
    split = lambda v: [x.strip() for x in (v or "").split(",") if x.strip()]  # noqa: E731
    maps = split(args.maps)
    budgets = dict.fromkeys(maps, args.timesteps) if args.timesteps else {m: BUDGETS.get(m, 0) for m in maps}
    command = "sb3-iql " + " ".join(sys.argv[1:]) if args.command_line is None else args.command_line
    t0 = time.perf_counter()

    total, done = len(plan(maps, split(args.presets), split(args.baselines))), []
    from sb3_iql.utils.numba_cache import KERNEL_MODULES

    note_compile("reproduce", KERNEL_MODULES)

    def progress(row: Row) -> None:
        done.append(row)
        what = row.algo if row.algo != "iql" else f"{row.variant} {row.distance}"
        print(
            f"[{len(done)}/{total}, {time.perf_counter() - t0:.0f} s] {row.preset:>16} {row.map} {what:<14} "
            f"converged {row.converged}/{row.n}, {row.seconds:.2f} s/seed",
            flush=True,
        )

    rows = run_reproduction(args.seeds, maps, split(args.presets), split(args.baselines), budgets, args.jobs, progress)
    seconds = time.perf_counter() - t0
    write_report(rows, args.out, command, seconds, budgets)
    print(f"wrote {args.out} ({seconds:.0f} s)")
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    from sb3_iql.experiments.plots import plot_all

    try:
        paths = plot_all(args.results, args.out, args.settings)
    except ImportError as exc:  # matplotlib: the plots extra
        print(f"sb3-iql plot: error: {exc}", file=sys.stderr)
        return 2
    for path in paths:
        print(path)
    return 0


def _map_options(parser: argparse.ArgumentParser, several: bool) -> None:
    group = parser.add_argument_group("map files (.txt, .map, .npy, .png)")
    group.add_argument("--map", default=None, metavar="FILE", help="a map file; with --start/--goal or --scen")
    group.add_argument("--start", type=cell, default=None, metavar="R,C", help="start cell (0-based row,col)")
    group.add_argument("--goal", type=cell, default=None, metavar="R,C", help="goal cell (0-based row,col)")
    group.add_argument("--scen", default=None, metavar="FILE", help="MovingAI .scen: start and goal from its rows")
    group.add_argument(
        "--scen-index", type=indices, default=None, metavar="K" + (",K,..." if several else ""),
        help="0-based scenario rows" + (" (0,3,5-7: one map per row, named STEM#K)" if several else " (default 0)"),
    )  # fmt: skip


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog="sb3-iql", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    _add_train_parser(sub)
    _add_compare_parser(sub)
    _add_reproduce_parser(sub)
    _add_plot_parser(sub)
    add_suite_parser(sub)
    sub.add_parser(
        "demo", help="plain Q-learning, the paper's IQL and IQL's defaults on GridS20-v0 (what `make demo` runs)"
    )
    sub.add_parser(
        "zoo", help="rl_zoo3 train/enjoy/--optimize with iql (Improved Q-learning) and ql registered (zoo train -h)"
    )
    return parser


def _add_train_parser(sub: Any) -> None:
    train = sub.add_parser("train", help="train one model and print the paper's metrics")
    train.add_argument(
        "env", nargs="?", type=env_id, default=None, help="GridS20-v0, S20, any tabular gymnasium id or a map file"
    )
    train.add_argument(
        "--algo", choices=ALGOS, default="iql", help="iql: Improved Q-learning; ql: Q-learning; dqn, ppo: SB3's"
    )
    learner_options(train, variant="default")
    train.add_argument(
        "--timesteps", type=budget, default=None,
        help="env-step budget (default: iql and ql on a grid train until the stopping rule holds, under a cap "
        f"from the map's size, as IQL.learn() does; dqn, ppo {DEEP_TIMESTEPS:,})",
    )  # fmt: skip
    train.add_argument("--tensorboard-log", default=None)
    train.add_argument("--save", default=None, help="save the model to this path (checked before training)")
    train.add_argument(
        "--stop-on-convergence", action="store_true",
        help="with --timesteps: stop once the --stop-rule holds (without a budget iql and ql always do)",
    )  # fmt: skip
    train.add_argument("--no-progress", action="store_true", help="no progress bar")
    train.add_argument("--verbose", type=non_negative_int, default=0)
    _map_options(train, several=False)
    train.set_defaults(func=cmd_train)


def _add_compare_parser(sub: Any) -> None:
    cmp = sub.add_parser(
        "compare", help="variants a-d, IQL's defaults, baselines, DQN and PPO over seeds: the paper's tables"
    )
    cmp.add_argument(
        "--maps", default=None,
        help="comma-separated, of S10,S20,S30 (default S10,S20 without map files); MAP:SCHEDULE is a map that "
        "changes (S30:block-path, S30:open-shortcut, S30:doors; docs/changing_maps.md)",
    )  # fmt: skip
    cmp.add_argument("--seeds", type=seed_count, default=20, help="seeds 0..N-1 per tabular cell")
    cmp.add_argument(
        "--variants", default="a,b,c,d",
        help="the paper's variants a-d (§4.2, model-free), the ablation's parts (bound, path, colony, d-paper-uch: "
        "docs/variants.md) and the planning learners (default: IQL's defaults; d-planning, bound-planning)",
    )  # fmt: skip
    cmp.add_argument("--distances", default="euclidean", help="UCH distances of variants c, d: " + ",".join(DISTANCES))
    cmp.add_argument("--baselines", default="", help="literature re-implementations (sb3_iql.baselines)")
    cmp.add_argument("--deep", default="", help="SB3 deep baselines: dqn,ppo")
    cmp.add_argument("--deep-steps", type=budget, default=50_000, help="step budget per deep cell")
    cmp.add_argument("--deep-seeds", type=seed_count, default=None, help="seeds of deep cells (default: --seeds)")
    cmp.add_argument("--greedy-every", type=positive_int, default=1000, help="steps between greedy checks (deep)")
    cmp.add_argument(
        "--timesteps", type=budget, default=None,
        help="tabular budget (default per map: 200k/600k/1.5M; map files 1,600 per cell, at least 200k)",
    )  # fmt: skip
    cmp.add_argument(
        "--stop", choices=tuple(STOP_RULES), default="settled",
        help="when tabular cells stop: the settled rule (default), the paper's d, or at the budget",
    )  # fmt: skip
    cmp.add_argument(
        "--exploration", choices=EXPLORATIONS, default="native",
        help=f"tabular learners' ε: native (each method's own), zero (ε = 0 for all), decay ({BASELINE_EPSILON} "
        "for all)",
    )  # fmt: skip
    cmp.add_argument("--tensorboard-log", default=None, help="TensorBoard root (one run per cell)")
    cmp.add_argument("--out", default="results", help="cells.jsonl, curves/, summary.* (a rerun resumes)")
    cmp.add_argument("--jobs", type=positive_int, default=None, help="worker processes (default: core count)")
    cmp.add_argument("--dask-scheduler", default=None, help="tcp://HOST:PORT: run the cells on a dask cluster")
    cmp.add_argument(
        "--dask-timeout", type=positive_float, default=10.0, metavar="SECONDS", help="wait for the scheduler (10)"
    )
    cmp.add_argument("--max-cells", type=positive_int, default=None, help=argparse.SUPPRESS)
    cmp.add_argument("--command-line", default=None, help=argparse.SUPPRESS)
    _map_options(cmp, several=True)
    cmp.set_defaults(func=cmd_compare)


def _add_reproduce_parser(sub: Any) -> None:
    rep = sub.add_parser("reproduce", help="the paper's Tables 9-14 under its presets: docs/reproduction.md")
    rep.add_argument("--seeds", type=seed_count, default=20, help="seeds 0..N-1 per row")
    rep.add_argument("--maps", default=",".join(BUILTIN_MAP_NAMES))
    rep.add_argument("--presets", default=",".join(PRESETS))
    rep.add_argument("--baselines", default="fiql,ppql,dfql,qmabc", help="literature baselines ('' for none)")
    rep.add_argument("--timesteps", type=budget, default=None, help="budget per learner (default per map: 2M/6M/15M)")
    rep.add_argument("--jobs", type=positive_int, default=None, help="threads (default: core count)")
    rep.add_argument("--out", default="docs/reproduction.md")
    rep.add_argument("--command-line", default=None, help=argparse.SUPPRESS)
    rep.set_defaults(func=cmd_reproduce)


def _add_plot_parser(sub: Any) -> None:
    plot = sub.add_parser("plot", help="figures (PNG) from a compare results folder (only read)")
    plot.add_argument("--results", default="results")
    plot.add_argument("--out", default="docs/figures")
    plot.add_argument(
        "--settings", default=None, metavar="ID|latest",
        help="cells of which settings, when the folder holds several per algorithm and map",
    )  # fmt: skip
    plot.set_defaults(func=cmd_plot)


def _run_demo(rest: list[str]) -> int:
    from sb3_iql.cli.demo import main as demo_main

    if not any(a in ("-h", "--help") for a in rest):
        from sb3_iql.utils.numba_cache import KERNEL_MODULES

        note_compile("demo", KERNEL_MODULES)

    demo_main(rest)
    return 0


def _handled(fn: Any, *args: Any) -> int:
    """``fn(*args)``; our validation and I/O errors become one line and exit code 2."""
    try:
        return int(fn(*args) or 0)
    except (ValueError, OSError) as exc:  # one line, no traceback
        return fail(str(exc))
    except MemoryError as exc:  # the engine's own refusal says what to change; a bare one is a real crash
        if not str(exc):
            raise
        return fail(str(exc))


def _run_zoo(rest: list[str]) -> int:
    try:
        from sb3_iql.cli.zoo import main as zoo_main
    except ImportError as exc:
        print(f"sb3-iql zoo needs the zoo extra: pip install 'sb3-iql[zoo]' ({exc})", file=sys.stderr)
        return 2
    if rest[:1] == ["train"] and not any(a in ("-h", "--help") for a in rest):
        from sb3_iql.utils.numba_cache import CORE, PACO

        algo = rest[rest.index("--algo") + 1] if "--algo" in rest[:-1] else ""
        if algo in ("iql", "ql"):  # the shipped iql.yml runs PACO
            note_compile("zoo", CORE + PACO if algo == "iql" else CORE)
    result = zoo_main(rest)
    return int(result or 0)


#: what Ctrl-C leaves behind, per command (exit code 130, as a shell reports SIGINT)
INTERRUPTED = {
    "compare": "the finished cells are kept in --out; rerun the same command to resume",
    "reproduce": "nothing was written; rerun to start again",
    "train": "the model was not saved",
    "suite": "the finished queries are kept in --out; rerun the same command to resume",
}


def note_compile(command: str, modules: tuple[str, ...]) -> None:
    """Say so on stderr, in one line, before a command's first kernel call compiles numba's kernels.

    :param modules: the kernel modules the command will run (:mod:`sb3_iql.utils.numba_cache`)."""
    from sb3_iql.utils.numba_cache import compile_note

    note = compile_note(modules=modules)
    if note is not None:
        print(f"sb3-iql {command}: {note}", file=sys.stderr, flush=True)


def uses_paco(variants: list[str]) -> bool:
    """Whether any of these ``--variants`` runs PACO's colony (its kernels compile on first use)."""
    from sb3_iql.iql.variants import variant_kwargs

    return any(variant_kwargs(v).get("warm_start") == "paco" for v in variants)


def _line_buffered() -> None:
    """Print each line as it is written when stdout is a file or a pipe (Python buffers 8 KiB there)."""
    from sb3_iql.utils.progress import is_terminal

    reconfigure = getattr(sys.stdout, "reconfigure", None)
    if reconfigure is not None and not is_terminal():
        with contextlib.suppress(ValueError, OSError):  # a closed or detached stream: leave it
            reconfigure(line_buffering=True)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    command = argv[0] if argv else ""
    _line_buffered()
    try:
        if command in ("demo", "zoo"):  # their own parsers take every remaining argument
            return _handled(_run_demo, argv[1:]) if command == "demo" else _run_zoo(argv[1:])
        args = build_parser().parse_args(argv)
        return _handled(args.func, args)
    except KeyboardInterrupt:  # one line, no traceback; the workers stop with the process group
        print(f"sb3-iql {command}: interrupted; {INTERRUPTED.get(command, 'stopped')}", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
