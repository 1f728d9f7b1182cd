"""Recovery after a map change: IQL adapting vs continuing, plain Q-learning continuing, retraining.

    python benchmarks/changing_maps.py [--seeds 20] [--maps S20,S30,rooms128] [--jobs 1] \
        [--markdown docs/changing_maps.md] [--figure docs/figures/changing_maps.png] [--json out.json] \
        [--learners "IQL reopen,IQL+P noticed"]

``--learners`` runs only those learners (and the phase 0 they continue from), for timing one of
them: each record's ``wall_seconds`` has every learner's seconds (phase 0 apart); no summary.

``--json FILE`` is rewritten after every seed (a run cut short keeps the seeds it finished).
``--markdown FILE`` writes the tables between the lines ``<!-- results -->`` and ``<!-- /results -->``
of ``FILE`` if it has them (docs/changing_maps.md does), else the whole file.

Maps: S20, S30 and ``rooms(128, seed=128)`` (128×128 rooms of 9×9 cells, doors of 2). Schedules
(:mod:`sb3_iql.changing.schedules`): ``block-path`` (a wall across the optimal path), ``open-shortcut`` (the
opening that shortens the optimum most) and ``doors`` (three doors toggling: three changes).

Per map and seed, every learner first trains on the base map until the settled rule holds (the
greedy path unchanged over 10 checks, its Bellman residual ≤ 1e-3; one core, the compiled engine).
Then each change is applied at that episode boundary and training continues on the new version
until the settled rule holds again (or the phase's step budget ends), for:

* **IQL told**: the paper's IQL (model-free, variant d) told of the change (the new map is given):
  re-initialises what the change makes stale and re-runs PACO from its old pheromone
  (``IQL(map_changes="told")``, :mod:`sb3_iql.changing.adapter`);
* **IQL noticed**: not told; adapts to what its transitions reveal (``map_changes="noticed"``);
* **IQL continuing**: keeps its table, no re-warm (``map_changes="ignore"``);
* **QL continuing**: plain Q-learning (variant a) keeps its table;
* **IQL scratch**: a fresh IQL (PACO included) trained on the new version alone;
* **IQL+P told / noticed / scratch**: IQL's defaults, which plan on their own model with the exact planner
  from the octile bound (no PACO run: a told change re-initialises the table by its rules, without a re-plan);
  a told change enters the model and the values are repaired at once;
* **IQL reopen / IQL+P reopen**: noticed learners with the re-opening rule (``reopen_after=REOPEN``
  episodes; :meth:`sb3_iql.changing.adapter.NoticingAdapter.reopen`), which run it from phase 0 on (its cost on the
  static base map is phase 0's, against the same learner without it);
* **A***: the time of one A* search on the new version (the planning reference).

Planning backups are counted beside env steps (``backups``: to the new optimum).

A change's recovery is measured on the greedy check after every episode (the deterministic greedy
path from the start): episodes and env steps from the change until the greedy path is optimal for
the new map (A*'s length, for measurement only) and stays so until the phase ends; its wall-clock
is the adaptation (PACO re-plan included) plus the learning to that step, measured by re-running
the phase from its start for exactly that many steps (same seed, same run). For ``doors`` the three
changes are summed (a seed recovers only if it recovers from every change); scratch is summed over
the same versions. A learner that does not recover (ends a phase on another path) counts as ∞.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from changing_maps_report import markdown, phase0_rows, summarise, write_markdown

from sb3_iql import GridEnv, GridMap
from sb3_iql.changing.adapter import MapAdapter, map_adapter
from sb3_iql.changing.schedules import SCHEDULES, named_schedule
from sb3_iql.common.metrics import GreedyCheck, is_optimal, time_to_optimum
from sb3_iql.engine import LearnSettings, RunOptions, StopRule, train_table
from sb3_iql.engine.changes import Replanning, told_change
from sb3_iql.engine.sweeping import new_model
from sb3_iql.grid.astar import shortest_path
from sb3_iql.grid.mapgen import rooms
from sb3_iql.grid.maps import load_builtin_map
from sb3_iql.iql.adaptive import value_bound, versioned_tables
from sb3_iql.iql.many_seeds import prepare, run_batch
from sb3_iql.iql.variants import variant_kwargs
from sb3_iql.iql.warm_start import PACOWarmStart

MAPS = {
    "S20": lambda: load_builtin_map("S20"),
    "S30": lambda: load_builtin_map("S30"),
    "rooms128": lambda: rooms(128, seed=128),
}
#: episodes before a noticed learner's first re-opening round (then doubling while rounds find nothing)
REOPEN = 100
#: every phase plays the greedy check after every episode (the curves and the time to the optimum)
GREEDY = RunOptions(track_greedy=True, keep_episodes=None)  # every episode: the curves and times read them
#: the learners of phase 0 (the base map, until settled): their IQL arguments
PHASE0 = {
    "IQL": variant_kwargs("d"),  # the paper's IQL, model-free (PACO + potential UCH)
    "QL": variant_kwargs("a"),
    "IQL+P": {},  # IQL's defaults: the octile bound + potential UCH + the exact planner on its own model
    "IQL reopen": {**variant_kwargs("d"), "map_changes": "noticed", "reopen_after": REOPEN},
    "IQL+P reopen": {"map_changes": "noticed", "reopen_after": REOPEN},
}
#: each continuing learner: (its phase-0 learner, what it knows of a change)
CHAINS = {"IQL told": ("IQL", "told"), "IQL noticed": ("IQL", "noticed"), "IQL continuing": ("IQL", "ignore"),
          "QL continuing": ("QL", "ignore"), "IQL+P told": ("IQL+P", "told"), "IQL+P noticed": ("IQL+P", "noticed"),
          "IQL reopen": ("IQL reopen", "noticed"), "IQL+P reopen": ("IQL+P reopen", "noticed")}  # fmt: skip
#: the learners retrained from scratch on each new version: their IQL arguments
SCRATCH = {"IQL scratch": variant_kwargs("d"), "IQL+P scratch": {}}
LEARNERS = (*CHAINS, *SCRATCH)


def budget(grid_map: GridMap) -> int:
    """Env steps per phase: ``max(2M, 50·free^1.5)``, above what plain Q-learning needs from scratch."""
    return int(max(2_000_000, 50 * grid_map.free_cells**1.5))


class _Shaping:
    """A version's shaping tables with the model's μ(t) (what train_table reads)."""

    def __init__(self, base: Any, offset: np.ndarray, scale: np.ndarray) -> None:
        self.base, self.offset, self.scale = base, offset, scale

    def mu(self, t: int) -> float:
        return float(self.base.mu(t))

    def mu_array(self, t: np.ndarray) -> np.ndarray:
        return np.asarray(self.base.mu_array(t))


@dataclass
class Learner:
    """One learner on the base map after phase 0, ready to be continued."""

    model: Any
    grid: GridEnv
    warm: Any
    settings: LearnSettings
    stop: StopRule
    shapings: list[Any]
    tables: list[Any]
    q: np.ndarray
    rng: np.random.Generator
    episodes: int
    pheromone: np.ndarray | None
    phase0: dict[str, Any]
    planner: Any = None
    adapter: MapAdapter | None = None


def _tto(eps: Any, optimal: float) -> tuple[int, int] | None:
    ig = None if eps.initial_greedy is None else GreedyCheck(*eps.initial_greedy)
    initial_ok = ig is not None and bool(ig.success) and is_optimal(ig.length, optimal)
    return time_to_optimum(eps.greedy_success, eps.greedy_length, eps.lengths, optimal, initial_ok)


def _curve(eps: Any, optimal: float, initial: Any) -> list[float]:
    """Greedy path length / optimum after every episode (the check before the first as element 0);
    ``inf`` where the greedy path fails."""
    check = GreedyCheck(*initial)
    first = [check.length / optimal if check.success else math.inf]
    return first + [
        g / optimal if ok else math.inf for ok, g in zip(eps.greedy_success, eps.greedy_length, strict=True)
    ]


def _first(curve: list[float]) -> int | None:
    """The first episode (0: before any) after which the greedy path is optimal, even if it leaves it again."""
    return next((k for k, r in enumerate(curve) if abs(r - 1.0) <= 1e-9), None)


def phase0(gm: GridMap, sched: Any, seed: int, algo: str) -> Learner:
    """Train on the base map until settled (the state every schedule continues from)."""
    model, grid, warm = prepare(GridEnv(gm, schedule=sched), seed, **PHASE0[algo])
    versions = versioned_tables(model, grid)
    shapings = [
        None if model.shaping is None else _Shaping(model.shaping, versions.offsets[v], versions.scales[v])
        for v in range(len(versions.tables))
    ]
    t0 = time.perf_counter()
    q, pheromone, paco_s = model.initial_table(), None, 0.0
    if warm is not None:
        built = warm.build(grid, q.copy(), seed)
        q, paco_s = np.ascontiguousarray(built.table), built.stats.get("paco/seconds", 0.0)
        pheromone = built.detail.pheromone if built.detail is not None else None  # the bound has no colony
    rng = np.random.default_rng(seed)
    settings = model.engine_settings()
    stop = StopRule("settled", model.convergence_window, model.convergence_tolerance)
    planner = new_model(*q.shape) if settings.planning_steps > 0 else None
    adapter = None
    if model.reopen_after is not None:  # a noticed learner's re-opening rounds run from the start
        bound = value_bound(model, grid)
        adapter = map_adapter(sched.versions[0], bound, "noticed", sched.versions, None, None, seed, 1e-3, REOPEN)
    eps = train_table(
        q, rng, versions.tables[0], settings, budget(gm), shapings[0], stop, planner=planner, handler=adapter,
        options=GREEDY,
    )  # fmt: skip
    to_opt = _tto(eps, sched.optimal_lengths[0])
    rec = {"steps": eps.timesteps, "episodes": eps.n_episodes, "stopped": eps.stopped, "paco_seconds": paco_s,
           "seconds": time.perf_counter() - t0, "to_optimum": to_opt, "backups": int(eps.backups.sum()),
           "backups_to_optimum": None if to_opt is None else int(eps.backups[: to_opt[0]].sum()),
           "rounds": 0 if adapter is None else sum(e["kind"] == "reopened" for e in adapter.events)}  # fmt: skip
    return Learner(
        model, grid, warm, settings, stop, shapings, versions.tables, q, rng, eps.n_episodes, pheromone, rec,
        planner, adapter,
    )  # fmt: skip


def chain(base: Learner, gm: GridMap, sched: Any, seed: int, knowledge: str) -> list[dict[str, Any]]:
    """Continue a copy of ``base`` through every change of ``sched``; one record per change."""
    q, rng, n_ep = base.q.copy(), copy.deepcopy(base.rng), base.episodes
    planner = copy.deepcopy(base.planner)
    adapter = copy.deepcopy(base.adapter)
    if adapter is not None:
        adapter.versions = sched.versions
    elif knowledge in ("told", "noticed"):
        paco = dict(base.warm.paco_kwargs) if knowledge == "told" and isinstance(base.warm, PACOWarmStart) else None
        bound = value_bound(base.model, base.grid)
        adapter = map_adapter(sched.versions[0], bound, knowledge, sched.versions, paco, base.pheromone, seed)
    out = []
    for v in range(1, sched.n_versions):
        t0 = time.perf_counter()
        event: dict[str, Any] = {}
        if knowledge == "told":
            event = adapter.told(q, sched.versions[v], v)
            if planner is not None:  # the sweep starts from the changed moves
                shp = base.shapings[v]
                told = told_change(base.tables[v - 1].next_state, base.tables[v])
                tables = None if shp is None else (shp.offset, shp.scale)
                Replanning.of(planner, base.settings).after(q, None, tables, 0.0 if shp is None else shp.mu(n_ep), told)
        elif adapter is not None:
            adapter.on_change(q, v - 1, v)  # a noticed learner is not told: a stop only waits for a round
        adapt_s = time.perf_counter() - t0
        handler = adapter if knowledge == "noticed" else None
        snap = (q.copy(), copy.deepcopy(rng), copy.deepcopy(handler), copy.deepcopy(planner))
        eps = train_table(
            q, rng, base.tables[v], base.settings, budget(gm), base.shapings[v], base.stop, planner=planner,
            handler=handler, episode_offset=n_ep, options=GREEDY,
        )  # fmt: skip
        opt = sched.optimal_lengths[v]
        to_opt = _tto(eps, opt)
        learn_s = 0.0
        if to_opt is not None and to_opt[1] > 0:  # the timed re-run to exactly that step
            q2, rng2, h2, p2 = snap
            t1 = time.perf_counter()
            again = train_table(
                q2, rng2, base.tables[v], base.settings, to_opt[1], base.shapings[v], None, planner=p2, handler=h2,
                episode_offset=n_ep, options=GREEDY,
            )  # fmt: skip
            learn_s = time.perf_counter() - t1
            assert again.timesteps == to_opt[1]
        curve = _curve(eps, opt, eps.initial_greedy)
        first = _first(curve)
        lengths = (-eps.returns / opt).tolist()  # each training episode's path cost over the new optimum
        out.append({
            "version": v, "steps_run": eps.timesteps, "episodes_run": eps.n_episodes, "stopped": eps.stopped,
            "episodes": None if to_opt is None else to_opt[0], "steps": None if to_opt is None else to_opt[1],
            "seconds": None if to_opt is None else adapt_s + learn_s, "adapt_seconds": adapt_s,
            "paco_seconds": event.get("paco_seconds", 0.0), "first_optimal_episode": first,
            "detections": len(eps.extra.get("detections", [])), "curve": curve, "lengths": lengths,
            "backups": None if to_opt is None else int(eps.backups[: to_opt[0]].sum()),
        })  # fmt: skip
        n_ep += eps.n_episodes
    return out


def scratch(version_map: GridMap, seed: int, kwargs: dict[str, Any]) -> dict[str, Any]:
    """A fresh IQL on one version: its time to the optimum, and the timed re-run to it (PACO included)."""
    lr = run_batch(version_map, [seed], budget(version_map), n_jobs=1, track_greedy=True, **kwargs).learners[0]
    rec: dict[str, Any] = {"steps_run": lr.timesteps, "episodes": None, "steps": None, "seconds": None}
    rec["backups"] = None
    init = lr.episodes.initial_greedy
    rec["curve"] = _curve(lr.episodes, lr.optimal_length, init)
    rec["first_optimal_episode"] = _first(rec["curve"])
    rec["lengths"] = (-lr.episodes.returns / lr.optimal_length).tolist()
    if lr.to_optimum is not None:
        episodes, steps = lr.to_optimum
        again = run_batch(version_map, [seed], max(1, steps), stop_on_convergence=False, n_jobs=1, **kwargs)
        again = again.learners[0]
        rec["backups"] = int(lr.episodes.backups[:episodes].sum())
        rec |= {
            "episodes": episodes,
            "steps": steps,
            "seconds": again.seconds,
            "paco_seconds": lr.warm_stats.get("paco/seconds"),
        }
    return rec


def astar_seconds(version_map: GridMap, repeats: int = 3) -> float:
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        shortest_path(version_map)
        best = min(best, time.perf_counter() - t0)
    return best


def run_seed(name: str, seed: int, learners: tuple[str, ...] = LEARNERS) -> dict[str, Any]:
    gm = MAPS[name]()
    scheds = {s: named_schedule(gm, s) for s in SCHEDULES}
    first = next(iter(scheds.values()))
    wall: dict[str, Any] = {"phase0": {}, "learners": dict.fromkeys(learners, 0.0)}
    bases = {}
    for algo in PHASE0:
        if any(CHAINS[label][0] == algo for label in learners if label in CHAINS):
            t0 = time.perf_counter()
            bases[algo] = phase0(gm, first, seed, algo)
            wall["phase0"][algo] = time.perf_counter() - t0
    rec: dict[str, Any] = {
        "map": name,
        "seed": seed,
        "phase0": {a: b.phase0 for a, b in bases.items()},
        "schedules": {},
        "wall_seconds": wall,
    }
    scratch_of: dict[tuple[str, bytes], dict[str, Any]] = {}
    for sname, sched in scheds.items():
        per: dict[str, Any] = {}
        rebased = {algo: b if b.grid.schedule is sched else _rebase(b, gm, sched) for algo, b in bases.items()}
        for label, (algo, knowledge) in CHAINS.items():
            if label in learners:
                t0 = time.perf_counter()
                per[label] = chain(rebased[algo], gm, sched, seed, knowledge)
                wall["learners"][label] += time.perf_counter() - t0
        for label, kwargs in SCRATCH.items():
            if label not in learners:
                continue
            t0 = time.perf_counter()
            runs = []
            for v in range(1, sched.n_versions):
                key = (label, sched.versions[v].grid.tobytes())
                if key not in scratch_of:
                    astar = {"astar_seconds": astar_seconds(sched.versions[v])}
                    scratch_of[key] = scratch(sched.versions[v], seed, kwargs) | astar
                runs.append(dict(scratch_of[key], version=v))
            per[label] = runs
            wall["learners"][label] += time.perf_counter() - t0
        rec["schedules"][sname] = per
    return rec


def _rebase(base: Learner, gm: GridMap, sched: Any) -> Learner:
    """``base`` (trained on the base map) with the tables and shapings of another schedule's versions."""
    model, grid = base.model, GridEnv(gm, schedule=sched)
    versions = versioned_tables(model, grid)
    shapings = [
        None if model.shaping is None else _Shaping(model.shaping, versions.offsets[v], versions.scales[v])
        for v in range(len(versions.tables))
    ]
    return Learner(model, grid, base.warm, base.settings, base.stop, shapings, versions.tables, base.q, base.rng,
                   base.episodes, base.pheromone, base.phase0, base.planner, base.adapter)  # fmt: skip


def _slim(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The records without the per-episode curves (the figures' data)."""
    slim = json.loads(json.dumps(records, default=float))
    for rec in slim:
        for per in rec["schedules"].values():
            for runs in per.values():
                for run in runs:
                    run.pop("curve", None)
                    run.pop("lengths", None)
    return slim


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--maps", default=",".join(MAPS))
    parser.add_argument("--jobs", type=int, default=1, help="threads (one seed of one map each)")
    parser.add_argument("--markdown", default=None)
    parser.add_argument("--figure", default=None)
    parser.add_argument("--json", default=None)
    parser.add_argument("--schedules-figure", default=None, help="draw the maps' schedules to this PNG and exit")
    parser.add_argument("--learners", default=",".join(LEARNERS), help="only these learners (timing; no summary)")
    args = parser.parse_args(argv)
    maps = [m for m in args.maps.split(",") if m]
    learners = tuple(label for label in LEARNERS if label in args.learners.split(","))
    unknown = set(args.learners.split(",")) - set(LEARNERS)
    if unknown:
        parser.error(f"unknown learners {sorted(unknown)}; valid: {', '.join(LEARNERS)}")
    if args.schedules_figure:
        from changing_maps_plots import schedules_figure

        schedules_figure({m: MAPS[m]() for m in maps}, Path(args.schedules_figure))
        return 0
    command = "python benchmarks/changing_maps.py " + " ".join(argv if argv is not None else sys.argv[1:])
    t0 = time.perf_counter()
    tasks = [(m, s) for m in maps for s in range(args.seeds)]
    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        records = []
        for rec in pool.map(lambda t: run_seed(*t, learners), tasks):
            records.append(rec)
            told = [c["steps"] for c in rec["schedules"]["block-path"].get("IQL told", [])]
            wall = rec["wall_seconds"]
            took = ", ".join(
                [f"phase 0 {k} {v:.1f} s" for k, v in wall["phase0"].items()]
                + [f"{k} {v:.1f} s" for k, v in wall["learners"].items()]
            )
            print(
                f"{rec['map']} seed {rec['seed']}: done ({time.perf_counter() - t0:.0f} s; block-path told {told}; "
                f"{took})",
                flush=True,
            )
            if args.json:  # after every seed, so a run cut short keeps the seeds it finished
                rows_so_far = summarise(records, learners) if learners == LEARNERS else None
                done = {"rows": rows_so_far, "records": _slim(records), "seconds": time.perf_counter() - t0}
                Path(args.json).write_text(json.dumps(done, default=float, indent=1))
    seconds = time.perf_counter() - t0
    if learners != LEARNERS:  # a timing run: the records only
        if args.json:
            Path(args.json).write_text(json.dumps({"records": _slim(records), "seconds": seconds}, default=float))
        return 0
    rows = summarise(records, LEARNERS)
    text = markdown(rows, LEARNERS, command, seconds, phase0_rows(records))
    print(text)
    if args.markdown:
        write_markdown(Path(args.markdown), text)
    if args.json:  # without the per-episode curves (the figures' data)
        slim = _slim(records)
        Path(args.json).write_text(json.dumps({"rows": rows, "records": slim}, default=float, indent=1))
    if args.figure:
        from changing_maps_plots import figure

        figure(records, LEARNERS, Path(args.figure))
    return 0


if __name__ == "__main__":
    sys.exit(main())
