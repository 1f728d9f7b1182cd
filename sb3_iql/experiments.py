"""The compare runner behind ``sb3-iql compare``: cells, parallel execution, resume and the summary.

A *cell* is one ``(map, algorithm, variant, distance, seed)`` run, deterministic for its seed:

* ``iql`` cells (the paper's variants a–d; a and b have no UCH, so no distance) and the Q-learning
  literature baselines train one learner with the compiled engine (:func:`sb3_iql.batch.run_batch`,
  stopping at the paper's convergence criterion), then play the greedy policy once;
* ``qmabc`` (a planner) runs :func:`sb3_iql.baselines.run_baseline`;
* ``dqn`` / ``ppo`` cells train SB3's MlpPolicy (``torch.set_num_threads(1)``, :data:`DEEP_HPARAMS`)
  for a budget of steps, playing the greedy policy every ``greedy_every`` steps, and stop at the
  first optimal greedy path (its step count and wall-clock are the result) or report "not reached".

Results are appended to ``cells.jsonl`` (the source of truth) and ``cells.csv`` as each cell
finishes; a rerun skips every cell already in ``cells.jsonl``. Episode curves go to ``curves/``.
"""

from __future__ import annotations

import csv
import json
import math
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sb3_iql.labels import DEEP, MAPS, VARIANT_NAMES, baselines
from sb3_iql.reports import COLUMNS, summarize, t_quantile, table_rows, write_summary
from sb3_iql.system import machine_summary

DISTANCES = ("euclidean", "chebyshev", "manhattan")
#: tabular step budget per learner and map (as benchmarks/variants.py)
BUDGET = {"S10": 200_000, "S20": 600_000, "S30": 1_500_000}
# fmt: off
DEEP_HPARAMS: dict[str, dict[str, Any]] = {
    "dqn": {"learning_rate": 1e-3, "gamma": 0.99, "buffer_size": 50_000, "learning_starts": 1000, "batch_size": 64,
            "train_freq": 4, "target_update_interval": 1000, "exploration_fraction": 0.3,
            "exploration_final_eps": 0.05, "policy_kwargs": {"net_arch": [128, 128]}},
    "ppo": {"n_steps": 256, "batch_size": 256, "n_epochs": 10, "learning_rate": 3e-4, "gamma": 0.99, "ent_coef": 0.01,
            "policy_kwargs": {"net_arch": {"pi": [128, 128], "vf": [128, 128]}}},
}  # as zoo_configs/dqn.yml and ppo.yml (PPO with 4 envs here)
# fmt: on
PPO_ENVS = 4
FIELDS = (
    "key", "map", "algo", "variant", "distance", "seed", "label", "converged", "eta", "d", "e", "n_episodes",
    "timesteps", "greedy_success", "greedy_length", "optimal_length", "ratio", "steps_to_optimal",
    "seconds_to_optimal", "seconds",
)  # fmt: skip
TIMING = ("seconds", "seconds_to_optimal")


@dataclass(frozen=True)
class Cell:
    map: str
    algo: str
    variant: str = "-"
    distance: str = "-"
    seed: int = 0

    @property
    def key(self) -> str:
        return f"{self.map}/{self.algo}/{self.variant}/{self.distance}/{self.seed}"

    @property
    def label(self) -> str:
        if self.algo == "iql":
            name = VARIANT_NAMES[self.variant]
            return f"{self.variant}) {name}" + (f" [{self.distance}]" if self.distance != "-" else "")
        return self.algo.upper() if self.algo in DEEP else self.algo.upper() + " (re-impl.)"

    @property
    def run_name(self) -> str:
        """The TensorBoard run name: algorithm, map and seed."""
        algo = (
            self.algo if self.algo != "iql" else f"iql-{self.variant}" + (f"-{self.distance}" * (self.distance != "-"))
        )
        return f"{algo}_{self.map}_s{self.seed}"


def _choices(given: Iterable[str], valid: Iterable[str], what: str) -> list[str]:
    valid = list(valid)
    out = [g.strip() for g in given if g.strip()]
    bad = [g for g in out if g not in valid]
    if bad:
        raise ValueError(f"unknown {what} {', '.join(map(repr, bad))}; valid: {', '.join(valid)}")
    return out


def make_cells(
    maps: Iterable[str],
    seeds: int | Iterable[int],
    variants: Iterable[str] = "abcd",
    distances: Iterable[str] = ("euclidean",),
    baseline_names: Iterable[str] = (),
    deep: Iterable[str] = (),
    deep_seeds: int | Iterable[int] | None = None,
) -> list[Cell]:
    """Every cell of a comparison, validated (``ValueError`` naming the valid choices)."""
    maps_ = _choices(maps, MAPS, "map")
    vs = _choices(variants, VARIANT_NAMES, "variant")
    ds = _choices(distances, DISTANCES, "distance")
    bs = _choices(baseline_names, baselines(), "baseline")
    dp = _choices(deep, DEEP, "deep algorithm")
    seed_list = list(range(seeds)) if isinstance(seeds, int) else list(seeds)
    dseeds = seed_list if deep_seeds is None else list(range(deep_seeds)) if isinstance(deep_seeds, int) else deep_seeds
    cells: list[Cell] = []
    for m in maps_:
        for v in vs:
            for dist in ds if v in "cd" else ["-"]:
                cells += [Cell(m, "iql", v, dist, s) for s in seed_list]
        cells += [Cell(m, b, seed=s) for b in bs for s in seed_list]
        cells += [Cell(m, a, seed=s) for a in dp for s in dseeds]
    return cells


# ---------------------------------------------------------------------------------------------- cells
def _greedy(model: Any, env: Any) -> tuple[dict[str, Any], list[list[int]]]:
    from sb3_iql.callbacks import greedy_rollout

    info = greedy_rollout(model, env)
    return info, [list(map(int, c)) for c in env.trajectory]


def _tabular(cell: Cell, budget: int) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    from sb3_iql.batch import _TableModel, run_batch
    from sb3_iql.envs import GridEnv
    from sb3_iql.iql.variants import variant_kwargs

    grid = GridEnv(cell.map)
    rec: dict[str, Any]
    if cell.algo == "qmabc":
        from sb3_iql.baselines import run_baseline

        run = run_baseline("qmabc", grid, [cell.seed])[0]
        rec = {"converged": run.converged, "eta": run.eta, "d": run.d, "e": run.e, "greedy_success": run.success}
        rec |= {"greedy_length": run.path_length if run.success else None, "path": []}
        return rec, {}
    if cell.algo == "iql":
        kw = variant_kwargs(cell.variant) | ({"distance": cell.distance} if cell.distance != "-" else {})
    else:
        from sb3_iql.baselines import baseline_kwargs

        kw = baseline_kwargs(cell.algo)
    lr = run_batch(grid, [cell.seed], budget, n_jobs=1, **kw).learners[0]
    info, path = _greedy(_TableModel(lr.q_table), grid)
    c = lr.convergence
    rec = {"converged": c.converged, "eta": c.eta, "d": c.d, "e": c.e, "n_episodes": len(lr.episode_lengths)}
    rec |= {"timesteps": lr.timesteps, "greedy_success": bool(info["success"]), "path": path}
    rec["greedy_length"] = float(info["path_length"]) if info["success"] else None
    curves = {"lengths": lr.episode_lengths, "returns": lr.episode_returns, "successes": lr.episode_successes}
    return rec, curves


def _deep(cell: Cell, steps: int, greedy_every: int, tb_root: str | None) -> tuple[dict[str, Any], dict]:
    import torch as th
    from stable_baselines3 import DQN, PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.logger import configure

    from sb3_iql.callbacks import GridMetricsCallback
    from sb3_iql.envs import GridEnv

    th.set_num_threads(1)
    n_envs = PPO_ENVS if cell.algo == "ppo" else 1
    env = make_vec_env(f"Grid{cell.map}-v0", n_envs=n_envs, seed=cell.seed)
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
    info, path = _greedy(model, GridEnv(cell.map))
    rec: dict[str, Any] = {"timesteps": int(model.num_timesteps), "greedy_success": bool(info["success"])}
    rec |= {"steps_to_optimal": found.get("steps"), "seconds_to_optimal": found.get("seconds"), "path": path}
    rec |= {"greedy_length": float(info["path_length"]) if info["success"] else None, "n_episodes": len(lengths)}
    rec["hparams"] = DEEP_HPARAMS[cell.algo] | ({"n_envs": n_envs} if n_envs > 1 else {})
    return rec, {"path_lengths": np.asarray(lengths)}


def run_cell(cell: Cell, config: dict[str, Any]) -> dict[str, Any]:
    """Run one cell (in any process: joblib worker, dask worker); the record with its ``_curves``."""
    from sb3_iql.envs import GridEnv

    t0 = time.perf_counter()
    if cell.algo in DEEP:
        rec, curves = _deep(cell, config["deep_steps"], config["greedy_every"], config.get("tensorboard_log"))
    else:
        rec, curves = _tabular(cell, (config.get("budget") or {}).get(cell.map, BUDGET[cell.map]))
    opt = GridEnv(cell.map).optimal_length
    base: dict[str, Any] = {"key": cell.key, "map": cell.map, "algo": cell.algo, "variant": cell.variant}
    base |= {"distance": cell.distance, "seed": cell.seed, "label": cell.label, "optimal_length": opt}
    rec = base | rec
    gl = rec.get("greedy_length")
    rec["ratio"] = gl / opt if gl is not None else None
    rec["seconds"] = time.perf_counter() - t0
    rec["_curves"] = {k: np.asarray(v).tolist() for k, v in curves.items()}
    return rec


# ---------------------------------------------------------------------------------------------- store
@dataclass
class Store:
    """``cells.jsonl`` (truth), ``cells.csv`` (rebuilt from it at open) and ``curves/*.npz``."""

    out: Path
    records: dict[str, dict[str, Any]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.out.mkdir(parents=True, exist_ok=True)
        (self.out / "curves").mkdir(exist_ok=True)
        jl = self.out / "cells.jsonl"
        if jl.exists():
            for line in jl.read_text().splitlines():
                try:
                    rec = json.loads(line)
                except json.JSONDecodeError:  # a line cut by a kill: that cell is redone
                    continue
                self.records[rec["key"]] = rec
        jl.write_text("".join(json.dumps(r) + "\n" for r in self.records.values()))
        with open(self.out / "cells.csv", "w", newline="") as fh:
            writer = csv.DictWriter(fh, FIELDS, extrasaction="ignore")
            writer.writeheader()
            writer.writerows(self.records.values())

    def add(self, rec: dict[str, Any]) -> None:
        curves = rec.pop("_curves", {})
        if curves:
            np.savez_compressed(self.out / "curves" / (rec["key"].replace("/", "_") + ".npz"), **curves)
        with open(self.out / "cells.jsonl", "a") as fh:
            fh.write(json.dumps(rec) + "\n")
        with open(self.out / "cells.csv", "a", newline="") as fh:
            csv.DictWriter(fh, FIELDS, extrasaction="ignore").writerow(rec)
        self.records[rec["key"]] = rec


def curves_of(out: Path, key: str) -> dict[str, np.ndarray]:
    path = Path(out) / "curves" / (key.replace("/", "_") + ".npz")
    return dict(np.load(path)) if path.exists() else {}


def log_tabular_tensorboard(rec: dict[str, Any], curves: dict[str, np.ndarray], root: str, points: int = 500) -> None:
    """Write a finished tabular cell's episode curves as TensorBoard scalars (step = cumulative steps).

    ``grid/path_length`` is −return (the unshaped grid cost: the moves' lengths, collisions included);
    rolling means over 100 episodes as SB3's ``rollout/*``; at most ``points`` points per run."""
    from stable_baselines3.common.logger import configure

    lengths, returns = curves.get("lengths"), curves.get("returns")
    if lengths is None or returns is None or len(lengths) == 0:
        return
    success = curves["successes"].astype(float)
    cell = Cell(rec["map"], rec["algo"], rec["variant"], rec["distance"], rec["seed"])
    logger = configure(str(Path(root) / cell.run_name), ["tensorboard"])
    steps = np.cumsum(lengths)
    every = max(1, math.ceil(len(lengths) / points))
    for i in sorted(set(range(every - 1, len(lengths), every)) | {len(lengths) - 1}):
        lo = max(0, i - 99)
        logger.record("rollout/ep_rew_mean", float(returns[lo : i + 1].mean()))
        logger.record("rollout/ep_len_mean", float(lengths[lo : i + 1].mean()))
        logger.record("grid/path_length", float(-returns[i]))
        logger.record("grid/success_rate", float(success[lo : i + 1].mean()))
        if success[i]:
            logger.record("grid/optimality_ratio", float(-returns[i] / rec["optimal_length"]))
        logger.dump(int(steps[i]))
    logger.close()


# ---------------------------------------------------------------------------------------------- run
def _parallel(cells: list[Cell], config: dict[str, Any], jobs: int, scheduler: str | Any | None) -> Iterator[dict]:
    if scheduler is not None:
        from distributed import Client, as_completed

        client = scheduler if isinstance(scheduler, Client) else Client(scheduler)
        try:
            futures = [client.submit(run_cell, c, config, key=f"cell-{c.key}", pure=False) for c in cells]
            for fut in as_completed(futures):
                yield fut.result()
        finally:
            if not isinstance(scheduler, Client):
                client.close()
    elif jobs == 1:
        yield from (run_cell(c, config) for c in cells)
    else:
        from joblib import Parallel, delayed

        yield from Parallel(n_jobs=jobs, return_as="generator_unordered")(delayed(run_cell)(c, config) for c in cells)


def run_compare(
    cells: list[Cell],
    out: str | Path,
    config: dict[str, Any],
    jobs: int | None = None,
    scheduler: str | Any | None = None,
    max_cells: int | None = None,
    on_done: Callable[[dict[str, Any]], None] | None = None,
) -> tuple[Store, int]:
    """Run the cells not yet in ``out/cells.jsonl``; ``(store, number of cells run)``.

    :param config: ``deep_steps``, ``greedy_every``, ``tensorboard_log`` and optionally ``budget``
        (map → tabular steps).
    :param max_cells: stop after this many new cells (an interrupted run, for resume).
    """
    import os

    store = Store(Path(out))
    todo = [c for c in cells if c.key not in store.records][:max_cells]
    n = 0
    for rec in _parallel(todo, config, jobs or os.cpu_count() or 1, scheduler):
        curves = {k: np.asarray(v) for k, v in rec.get("_curves", {}).items()}
        store.add(rec)
        if config.get("tensorboard_log") and rec["algo"] not in DEEP:
            log_tabular_tensorboard(rec, curves, config["tensorboard_log"])
        n += 1
        if on_done:
            on_done(rec)
    return store, n


# ---------------------------------------------------------------------------------------------- summary


def compare(
    cells: list[Cell], out: str | Path, config: dict[str, Any], jobs: int | None = None, scheduler: str | None = None,
    max_cells: int | None = None, command: str = "", console: Any = None,
) -> list[dict[str, Any]]:  # fmt: skip
    """Run (resuming) with a rich progress bar, write and print the summary; the summary rows."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
    from rich.table import Table

    console = console or Console(width=None if sys.stdout.isatty() else 170)
    done = sum(1 for c in cells if c.key in Store(Path(out)).records)
    cols = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    with Progress(*cols, console=console, transient=False) as progress:
        task = progress.add_task("cells", total=len(cells), completed=done)
        _, n = run_compare(cells, out, config, jobs, scheduler, max_cells, lambda r: progress.advance(task))
    console.print(f"{n} cells run, {done} already done (resumed) → {out}/cells.csv")
    keys = {c.key for c in cells}
    rows = summarize(r for r in Store(Path(out)).records.values() if r["key"] in keys)
    ci = t_quantile(5)[1]
    deep = {a: DEEP_HPARAMS[a] for a in DEEP if any(c.algo == a for c in cells)}
    header = f"Machine: {machine_summary()}.\n\nCommand: `{command}`\n\n"
    header += f"Mean ± 95 % CI over seeds (t quantile from {ci}); "
    header += "η, d, e over converged seeds; steps/seconds: to convergence (deep: to the first optimal greedy path)."
    if deep:
        header += f"\n\nDeep hyperparameters (MlpPolicy, torch threads 1): `{json.dumps(deep)}`"
        header += f"; greedy path checked every {config['greedy_every']} steps, budget {config['deep_steps']:,} steps."
    text = write_summary(rows, out, header)
    for m in dict.fromkeys(r["map"] for r in rows):
        table = Table(title=f"{m} · {max(r['n'] for r in rows if r['map'] == m)} seeds")
        for col in COLUMNS:
            table.add_column(col, justify="left" if col == "algorithm" else "right")
        for t in table_rows([r for r in rows if r["map"] == m]):
            table.add_row(*t)
        console.print(table)
    console.print(f"summary: {out}/summary.md ({len(text.splitlines())} lines), summary.csv, summary.json")
    return rows
