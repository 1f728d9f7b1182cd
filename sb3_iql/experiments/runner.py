"""The compare runner behind ``sb3-iql compare``: running cells, resume and the summary.

A *cell* (:mod:`sb3_iql.experiments.cells`) is one ``(map, algorithm, variant, distance, seed)`` run, deterministic for
its seed:

* ``iql`` cells (the paper's variants a–d; a and b have no UCH, so no distance) and the Q-learning
  literature baselines train one learner with the compiled engine (:func:`sb3_iql.iql.many_seeds.run_batch`,
  stopping at the paper's convergence criterion), then play the greedy policy once;
* ``qmabc`` (a planner) runs :func:`sb3_iql.baselines.run.run_baseline`;
* ``dqn`` / ``ppo`` cells train SB3's MlpPolicy (``torch.set_num_threads(1)``, :data:`DEEP_HPARAMS`)
  for a budget of steps, playing the greedy policy every ``greedy_every`` steps, and stop at the
  first optimal greedy path (its step count and wall-clock are the result) or report "not reached".

A cell runs on a built-in map (``S10``) or any :class:`~sb3_iql.grid.maps.GridMap` (a map file, see
:mod:`sb3_iql.grid.map_files`). Its *settings* (:func:`~sb3_iql.experiments.cells.cell_settings`: the budget, the deep
steps and
greedy-check interval, the hyperparameters, the map's content, the package version, and every
other key of the run's config) are hashed into its id, ``key@settings_id``: a rerun with other
settings computes new cells, never reuses old ones. Finished cells go to the append-only store
(:mod:`sb3_iql.experiments.store`); a rerun skips every cell already there.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from sb3_iql.experiments.cells import (
    DEEP_HPARAMS,
    DEEP_STEPS,
    GREEDY_EVERY,
    PPO_ENVS,
    Cell,
    budget_of,
    cell_ids,
    make_cells,
    other_settings_note,
)
from sb3_iql.experiments.machine import machine_summary
from sb3_iql.experiments.names import DEEP
from sb3_iql.experiments.reports import COLUMNS, summarize, t_quantile, table_rows, write_summary
from sb3_iql.experiments.store import Store, map_digest
from sb3_iql.experiments.workers import DASK_TIMEOUT, dask_client, run_parallel
from sb3_iql.iql.variants import BASELINE_EPSILON
from sb3_iql.utils.progress import LineProgress

__all__ = ["Cell", "Store", "compare", "log_tabular_tensorboard", "make_cells", "run_cell", "run_compare"]


# ---------------------------------------------------------------------------------------------- cells
def _greedy(model: Any, env: Any) -> tuple[dict[str, Any], list[list[int]]]:
    from sb3_iql.common.callbacks import greedy_rollout

    info = greedy_rollout(model, env)
    return info, [list(map(int, c)) for c in env.trajectory]


def exploration_kwargs(exploration: str) -> dict[str, Any]:
    """The IQL arguments of ``--exploration``: ``native`` (each method's own ε: IQL's ε = 0, the
    baselines' decay), ``zero`` (ε = 0 for every method), ``decay`` (the baselines' decay for every method)."""
    from sb3_iql.iql.variants import EXPLORATIONS

    if exploration not in EXPLORATIONS:
        raise ValueError(f"unknown exploration {exploration!r}; valid: {', '.join(EXPLORATIONS)}")
    return dict(EXPLORATIONS[exploration])


def _tabular(
    cell: Cell, budget: int, stop: str = "settled", exploration: str = "native"
) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    from sb3_iql.envs import as_grid_env
    from sb3_iql.iql.many_seeds import run_batch
    from sb3_iql.iql.variants import variant_kwargs

    # built once and passed on as it is; run_batch trains on its own copy (a map that changes starts at
    # its first version)
    grid = as_grid_env(cell.grid, schedule=cell.schedule)
    rec: dict[str, Any]
    if cell.algo == "qmabc":
        from sb3_iql.baselines.run import run_baseline

        run = run_baseline("qmabc", grid, [cell.seed])[0]
        rec = {"converged": run.converged, "eta": run.eta, "d": run.d, "e": run.e, "greedy_success": run.success}
        rec |= {"greedy_length": run.path_length if run.success else None, "path": []}
        return rec, {}
    if cell.algo == "iql":
        kw = variant_kwargs(cell.variant) | ({"distance": cell.distance} if cell.distance != "-" else {})
    else:
        from sb3_iql.baselines import baseline_kwargs

        kw = baseline_kwargs(cell.algo)
    kw |= exploration_kwargs(exploration)
    lr = run_batch(grid, [cell.seed], budget, stop, n_jobs=1, track_greedy=True, **kw).learners[0]
    rec = lr.record()  # the final greedy path as the run's last check walked it, on the map it ended on
    if "recoveries" in rec:  # a map that changes
        rec["final_map"] = grid.version_env(lr.episodes.extra["version"]).grid_map.to_text()
    curves = {"lengths": lr.episode_lengths, "returns": lr.episode_returns, "successes": lr.episode_successes}
    if not lr.episodes.complete:  # a long run's curves hold every stride-th episode (sb3_iql.utils.episode_sample)
        rec["curve_stride"] = lr.episodes.stride
        curves["steps"] = lr.episodes.ends
    return rec, curves


def _deep(cell: Cell, steps: int, greedy_every: int, tb_root: str | None) -> tuple[dict[str, Any], dict]:
    import torch as th
    from stable_baselines3 import DQN, PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.logger import configure

    from sb3_iql.common.callbacks import GridMetricsCallback
    from sb3_iql.envs import as_grid_env

    th.set_num_threads(1)
    n_envs = PPO_ENVS if cell.algo == "ppo" else 1
    builtin = cell.grid_map is None
    env_id, kw = (f"Grid{cell.map}-v0", {}) if builtin else ("Grid-v0", {"grid_map": cell.grid_map})
    env = make_vec_env(env_id, n_envs=n_envs, seed=cell.seed, env_kwargs=kw)
    cls = {"dqn": DQN, "ppo": PPO}[cell.algo]
    model = cls("MlpPolicy", env, seed=cell.seed, verbose=0, **DEEP_HPARAMS[cell.algo])
    if tb_root:
        model.set_logger(configure(str(Path(tb_root) / cell.run_name), ["tensorboard"]))
    metrics = GridMetricsCallback(greedy_freq=max(1, greedy_every // n_envs))
    lengths: list[float] = []
    t0 = time.perf_counter()
    found: dict[str, float] = {}

    class _Watch(BaseCallback):
        def _on_step(self) -> bool:
            for done, info in zip(self.locals["dones"], self.locals["infos"], strict=True):
                if done and "path_length" in info:
                    lengths.append(-float(info["episode"]["r"]))
            if metrics.first_optimal_step is not None and not found:
                found.update(steps=metrics.first_optimal_step, seconds=time.perf_counter() - t0)
                return False
            return True

    model.learn(steps, callback=[metrics, _Watch()])
    info, path = _greedy(model, as_grid_env(cell.grid))
    rec: dict[str, Any] = {"timesteps": int(model.num_timesteps), "greedy_success": bool(info["success"])}
    rec |= {"steps_to_optimal": found.get("steps"), "seconds_to_optimal": found.get("seconds"), "path": path}
    rec |= {"greedy_length": float(info["path_length"]) if info["success"] else None, "n_episodes": len(lengths)}
    rec["hparams"] = DEEP_HPARAMS[cell.algo] | ({"n_envs": n_envs} if n_envs > 1 else {})
    return rec, {"path_lengths": np.asarray(lengths)}


_WARMED: set[str] = set()


def warm_up(deep: bool) -> float:
    """Load what a cell needs once per process — the numba kernels (compiled, or read from numba's
    cache) and PACO for tabular cells, torch and SB3 for deep ones — so that no cell's ``seconds``
    include it (seconds on a fresh worker, against milliseconds for an S10 cell); the seconds it
    took, 0 once done."""
    kind = "deep" if deep else "tabular"
    if kind in _WARMED:
        return 0.0
    t0 = time.perf_counter()
    if deep:
        import stable_baselines3  # noqa: F401
        import torch  # noqa: F401
    else:
        from sb3_iql.iql.many_seeds import run_batch

        run_batch("GridS10-v0", [0], 200, n_jobs=1, track_greedy=True)  # the kernel, the greedy check, PACO
    _WARMED.add(kind)
    return time.perf_counter() - t0


def run_cell(cell: Cell, config: dict[str, Any]) -> dict[str, Any]:
    """Run one cell (in any process: joblib worker, dask worker); the record with its ``_curves``.

    The record's ``seconds`` leave out the process's one-time start-up (:func:`warm_up`), which
    the first cell of each process reports apart as ``warmup_seconds``.
    """
    from sb3_iql.grid.astar import shortest_path

    warmup = warm_up(cell.algo in DEEP)
    t0 = time.perf_counter()
    if cell.algo in DEEP:
        steps, every = config.get("deep_steps", DEEP_STEPS), config.get("greedy_every", GREEDY_EVERY)
        rec, curves = _deep(cell, steps, every, config.get("tensorboard_log"))
    else:
        rec, curves = _tabular(
            cell, budget_of(cell, config), config.get("stop", "settled"), config.get("exploration", "native")
        )
    # a tabular learner's record has the optimum of the map it ended on; A* only for the others
    opt = rec["optimal_length"] if "optimal_length" in rec else shortest_path(cell.grid)[0]
    base: dict[str, Any] = {"key": cell.key, "map": cell.map, "algo": cell.algo, "variant": cell.variant}
    base |= {"distance": cell.distance, "seed": cell.seed, "label": cell.label, "optimal_length": opt}
    rec = base | rec
    gl = rec.get("greedy_length")
    rec["ratio"] = gl / opt if gl is not None else None
    rec["seconds"] = time.perf_counter() - t0
    if warmup:
        rec["warmup_seconds"] = warmup
    rec["_curves"] = {k: np.asarray(v).tolist() for k, v in curves.items()}
    return rec


def log_tabular_tensorboard(rec: dict[str, Any], curves: dict[str, np.ndarray], root: str, points: int = 500) -> None:
    """Write a finished tabular cell's episode curves as TensorBoard scalars (step = cumulative steps).

    ``grid/path_length`` is −return (the unshaped grid cost: the moves' lengths, collisions included);
    rolling means over 100 episodes as SB3's ``rollout/*`` (over the kept ones of a decimated run's
    ``curve_stride``); at most ``points`` points per run."""
    from stable_baselines3.common.logger import configure

    lengths, returns = curves.get("lengths"), curves.get("returns")
    if lengths is None or returns is None or len(lengths) == 0:
        return
    success = curves["successes"].astype(float)
    cell = Cell(rec["map"], rec["algo"], rec["variant"], rec["distance"], rec["seed"])
    logger = configure(str(Path(root) / cell.run_name), ["tensorboard"])
    stride = int(rec.get("curve_stride") or 1)  # a decimated run: every stride-th episode, its end's steps kept
    steps = np.asarray(curves["steps"]) if "steps" in curves else np.cumsum(lengths)
    every = max(1, math.ceil(len(lengths) / points))
    for i in sorted(set(range(every - 1, len(lengths), every)) | {len(lengths) - 1}):
        lo = max(0, i + 1 - max(1, 100 // stride))
        logger.record("rollout/ep_rew_mean", float(returns[lo : i + 1].mean()))
        logger.record("rollout/ep_len_mean", float(lengths[lo : i + 1].mean()))
        logger.record("grid/path_length", float(-returns[i]))
        logger.record("grid/success_rate", float(success[lo : i + 1].mean()))
        if success[i]:
            logger.record("grid/optimality_ratio", float(-returns[i] / rec["optimal_length"]))
        logger.dump(int(steps[i]))
    logger.close()


#: what ``--exploration`` means, for the summary's header
EXPLORATION_NOTES = {
    "native": f"each method's own (IQL variants ε = 0; FIQL, DFQL, PP-QL ε-greedy, ε = {BASELINE_EPSILON}).",
    "zero": "ε = 0 for every method (exploration by optimism only).",
    "decay": f"ε-greedy, ε = {BASELINE_EPSILON}, for every method (the baselines' schedule).",
}


# ---------------------------------------------------------------------------------------------- run
#: seconds between rebuilds of ``cells.csv`` during a run (it is always rebuilt at the end)
CSV_EVERY = 5.0


def run_compare(
    cells: list[Cell],
    out: str | Path,
    config: dict[str, Any],
    jobs: int | None = None,
    scheduler: str | Any | None = None,
    max_cells: int | None = None,
    on_done: Callable[[dict[str, Any]], None] | None = None,
    store: Store | None = None,
    dask_timeout: float = DASK_TIMEOUT,
) -> tuple[Store, int]:
    """Run the cells whose id (key and settings) is not yet in the store at ``out``; ``(store, cells run)``.

    :param config: ``deep_steps``, ``greedy_every``, ``tensorboard_log``, optionally ``budget``
        (map name → tabular steps), and any other setting (it enters every cell's id).
    :param max_cells: stop after this many new cells (an interrupted run, for resume).
    :param store: the open store of ``out`` (default: open it).
    :param dask_timeout: seconds to wait for the scheduler at ``scheduler``.
    """
    import os

    store = store if store is not None else Store(Path(out))
    ids = cell_ids(cells, config)
    for gm in {map_digest(c.grid): c.grid for c in cells}.values():
        store.save_map(gm)
    todo = [c for c in cells if ids[c.key][0] not in store.records][:max_cells]
    n, last_csv = 0, time.monotonic()
    for result in run_parallel(run_cell, todo, config, jobs or os.cpu_count() or 1, scheduler, dask_timeout):
        rid, settings = ids[result["key"]]
        rec = {"id": rid, "settings_id": rid.rpartition("@")[2], **result, "settings": settings}
        curves = {k: np.asarray(v) for k, v in rec.get("_curves", {}).items()}
        if store.add(rec) and config.get("tensorboard_log") and rec["algo"] not in DEEP:
            log_tabular_tensorboard(rec, curves, config["tensorboard_log"])
        n += 1
        if time.monotonic() - last_csv > CSV_EVERY:
            store.write_csv()
            last_csv = time.monotonic()
        if on_done:
            on_done(rec)
    store.write_csv()
    return store, n


# ---------------------------------------------------------------------------------------------- summary
def compare(
    cells: list[Cell], out: str | Path, config: dict[str, Any], jobs: int | None = None, scheduler: str | Any = None,
    max_cells: int | None = None, command: str = "", console: Any = None, dask_timeout: float = DASK_TIMEOUT,
) -> list[dict[str, Any]]:  # fmt: skip
    """Run (resuming) with a rich progress bar (plain lines where the output is not a terminal), write and
    print the summary of ``cells``; its rows."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
    from rich.table import Table
    from rich.text import Text

    console = console or Console(width=None if sys.stdout.isatty() else 170)
    if isinstance(scheduler, str):  # connect first: an unreachable scheduler fails before any work
        client = dask_client(scheduler, dask_timeout)
        try:
            return compare(cells, out, config, jobs, client, max_cells, command, console, dask_timeout)
        finally:
            client.close()
    store = Store(Path(out))
    ids = cell_ids(cells, config)
    done = sum(1 for rid, _ in ids.values() if rid in store.records)
    for note in (store.note(), other_settings_note(cells, store, ids)):
        if note:
            console.print(f"note: {note}", markup=False)
    if not console.is_terminal:  # a log file or a pipe: a bar would show nothing until the end
        bar = LineProgress(len(cells), "compare", "cells", stream=console.file)
        bar.update(done)
        on_done: Callable[[Any], None] = lambda r: bar.advance()  # noqa: E731
        _, n = run_compare(cells, out, config, jobs, scheduler, max_cells, on_done, store, dask_timeout)
        bar.close()
    else:
        cols = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
        with Progress(*cols, console=console, transient=False) as progress:
            task = progress.add_task("cells", total=len(cells), completed=done)
            _, n = run_compare(
                cells, out, config, jobs, scheduler, max_cells, lambda r: progress.advance(task), store, dask_timeout
            )
    console.print(f"{n} cells run, {done} already done (resumed) → {Path(out) / 'cells.csv'}", markup=False)
    ci = t_quantile(5)[1]
    deep = {a: DEEP_HPARAMS[a] for a in DEEP if any(c.algo == a for c in cells)}
    header = f"Machine: {machine_summary()}.\n\nCommand: `{command}`\n\n"
    header += f"Mean ± 95 % CI over seeds (t quantile from {ci}); "
    header += (
        "η, d, e (the paper's d: 10 equal successful episodes) over the seeds where d was reached; "
        "tabular cells stop at the settled rule (the greedy path unchanged over 10 checks, its Bellman residual "
        "within tolerance); stopped at: that episode; steps and seconds: to the stop, PACO included, each "
        "worker's one-time start-up (numba's kernels, torch) left out (warmup_seconds in cells.jsonl); "
        "steps to optimum: until the greedy path stays optimal (A*, for measurement only); "
        "deep cells: steps and seconds to the first optimal greedy path."
    )
    header += "\n\nExploration of the tabular learners: " + EXPLORATION_NOTES[config.get("exploration", "native")]
    header += " QMABC's d and η count colony iterations: it gets no J against Q-learning's episodes."
    if deep:
        steps, every = config.get("deep_steps", DEEP_STEPS), config.get("greedy_every", GREEDY_EVERY)
        header += f"\n\nDeep hyperparameters (MlpPolicy, torch threads 1): `{json.dumps(deep)}`"
        header += f"; greedy path checked every {every} steps, budget {steps:,} steps."
    with store.locked():  # the summary of what the store holds now, the newest summary wins
        rows = summarize(store.records[rid] for rid, _ in ids.values() if rid in store.records)
        text = write_summary(rows, out, header)
    for m in dict.fromkeys(r["map"] for r in rows):
        table = Table(title=Text(f"{m} · {max(r['n'] for r in rows if r['map'] == m)} seeds"))
        for col in COLUMNS:
            first = col == "algorithm"  # a label stays one line: "[chebyshev]" is what tells two rows apart
            table.add_column(col, justify="left" if first else "right", no_wrap=first)
        for t in table_rows([r for r in rows if r["map"] == m]):
            table.add_row(*map(Text, t))  # plain text: a label's "[chebyshev]" is not rich markup
        console.print(table)
    lines = len(text.splitlines())
    console.print(f"summary: {Path(out) / 'summary.md'} ({lines} lines), summary.csv, summary.json", markup=False)
    return rows
