"""Real benchmark maps: every MovingAI map of tests/data/movingai, one hard query each, every learner.

    python benchmarks/real_maps.py [--maps all] [--seeds 5] [--model-free-seeds 3] [--learners ...] \
        [--json real_maps.json] [--markdown docs/real_maps.md]

The query of a map (the rule, the same in every run):

* a map with a ``.scen`` file: its row of the longest optimal length (the first of them), which the
  project's A* must reproduce to 1e-4;
* a map without one: the longest, by A*'s optimal length, of 20 start/goal pairs drawn with seed 0 in the
  map's largest region (:func:`sb3_iql.grid.queries.hardest_query`).

Per learner and seed (``run_batch(..., n_jobs=1)``: one core): training to the settled rule, or to a budget
of :data:`MODEL_FREE_BUDGET` env steps per free cell for the model-free learners; the final greedy path
against A*'s optimum and false stops (stopped on a longer path); then a re-run of the same seed for
exactly its steps to the optimum (same seed, same run), which measures what they cost: env steps, planning
backups (table entries written) and expansions (states the exact planner settled) per free cell, and the
wall-clock with PACO's share. Beside them, libtcod's compiled A* (python-tcod, the ``[bench]`` extra) on the
same query, the best of five (it may cut corners: only its time compares). Benchmarks are not tests: this
prints a table and writes the Markdown.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from sb3_iql import GridMap, shortest_path
from sb3_iql.experiments.machine import machine_summary
from sb3_iql.grid.maps import read_movingai_grid, read_scenarios
from sb3_iql.grid.queries import hardest_query
from sb3_iql.iql.many_seeds import run_batch
from sb3_iql.iql.variants import variant_kwargs

DATA = Path(__file__).resolve().parents[1] / "tests" / "data" / "movingai"
#: the model-free learners' budget: env steps per free cell (they stop earlier at the settled rule)
MODEL_FREE_BUDGET = 3_000
#: learner → IQL keyword arguments (planning learners: no budget but the settled rule's)
LEARNERS: dict[str, dict[str, Any]] = {
    "QL": variant_kwargs("a"),  # plain Q-learning, model-free
    "IQL model-free": variant_kwargs("d"),  # the paper's IQL: PACO + potential UCH, no planning
    "IQL + sweeping": {**variant_kwargs("d-planning"), "planning_method": "sweeping"},  # the previous planner
    "PACO + planning": variant_kwargs("d-planning"),  # the paper's IQL + the exact planner
    "IQL default": {},  # the defaults: the octile bound + potential UCH + the exact planner
}
MODEL_FREE = ("QL", "IQL model-free")


def maps() -> list[str]:
    """Every map of the data folder, smallest first."""
    return sorted(
        (p.stem for p in DATA.glob("*.map")), key=lambda n: (int((read_movingai_grid(DATA / f"{n}.map") == 0).sum()), n)
    )


def query_of(name: str) -> tuple[GridMap, str, float | None]:
    """The map with its query, the rule that chose it, and the scenario's optimal length (None without)."""
    scen = DATA / f"{name}-random-1.scen"
    if scen.is_file():
        rows = read_scenarios(scen)
        k = max(range(len(rows)), key=lambda i: (rows[i]["optimal_length"], -i))  # the longest, first on ties
        gm = GridMap.from_file(DATA / f"{name}.map", scen=scen, index=k)
        return gm, f"{scen.name} row {k}", float(rows[k]["optimal_length"])
    grid = read_movingai_grid(DATA / f"{name}.map")
    q = hardest_query(grid, 20, 0)
    return q.grid_map(grid, name), f"hardest of 20 seeded pairs (#{q.index})", None


def libtcod_seconds(gm: GridMap, repeats: int = 5) -> float:
    """libtcod's A* (python-tcod) on the query, best of ``repeats`` (diagonals cost √2; it may cut corners)."""
    import tcod

    free = (gm.grid == 0).astype(np.int8)
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        tcod.path.AStar(free, diagonal=math.sqrt(2)).get_path(*gm.start, *gm.goal)
        best = min(best, time.perf_counter() - t0)
    return best


def run_one(gm: GridMap, seed: int, learner: str, free: int) -> dict[str, Any]:
    """One learner to its stop, then the timed re-run to its steps to the optimum."""
    kwargs = LEARNERS[learner]
    budget = MODEL_FREE_BUDGET * free if learner in MODEL_FREE else 10**9
    lr = run_batch(gm, [seed], budget, n_jobs=1, track_greedy=True, **kwargs).learners[0]
    rec: dict[str, Any] = {
        "seed": seed, "steps": lr.timesteps, "stopped": lr.stopped, "optimal": lr.optimal, "ratio": lr.ratio,
        "seconds": lr.seconds, "tto_steps": None, "tto_seconds": None, "tto_backups": None,
        "tto_expansions": None, "paco_seconds": lr.warm_stats.get("paco/seconds", 0.0),
    }  # fmt: skip
    if lr.to_optimum is not None:
        steps = max(1, lr.to_optimum[1])
        again = run_batch(gm, [seed], steps, stop_on_convergence=False, n_jobs=1, **kwargs).learners[0]
        rec |= {
            "tto_steps": lr.to_optimum[1], "tto_seconds": again.seconds, "tto_backups": again.backups,
            "tto_expansions": again.episodes.expansions, "paco_seconds": again.warm_stats.get("paco/seconds", 0.0),
        }  # fmt: skip
    return rec


def median(values: list[Any]) -> float:
    x = [v for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))]
    return float(np.median(x)) if x else math.nan


def summarise(recs: list[dict[str, Any]], free: int) -> dict[str, Any]:
    reached = [r for r in recs if r["tto_steps"] is not None]
    full = len(reached) == len(recs)

    def per_cell(key: str) -> float:
        return median([r[key] for r in reached]) / free if full else math.nan

    return {
        "n": len(recs),
        "optimal": sum(r["optimal"] for r in recs),
        "false_stops": sum(r["stopped"] and not r["optimal"] for r in recs),
        "reached": len(reached),
        "steps_per_cell": per_cell("tto_steps"),
        "backups_per_cell": per_cell("tto_backups"),
        "expansions_per_cell": per_cell("tto_expansions"),
        "seconds": median([r["tto_seconds"] for r in reached]) if full else math.nan,
        "paco_seconds": median([r["paco_seconds"] for r in reached]) if full else math.nan,
    }


def _fmt(x: Any, digits: int = 0) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "—"
    return f"{x:,.{digits}f}"


def markdown(rows: list[dict[str, Any]], learners: list[str], command: str, elapsed: float) -> str:
    out = [
        f"Machine: {machine_summary()}. Command: `{command}` ({elapsed / 60:.1f} min). Medians over seeds; one learner "
        f"per core (`n_jobs=1`); model-free budget {MODEL_FREE_BUDGET:,} env steps per free cell.",
        "",
        "| map | free cells | query | optimum (A*) | libtcod A* s | learner | seeds | optimal at the end | "
        "false stops | env steps / cell | backups / cell | expansions / cell | seconds to optimum | PACO s | "
        "× libtcod |",
        "|---|---:|---|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        for learner in learners:
            if learner not in r:
                continue
            s = r[learner]
            steps = _fmt(s["steps_per_cell"], 2) if s["reached"] == s["n"] else f"{s['reached']}/{s['n']} reached"
            times = s["seconds"] / r["libtcod_seconds"] if r["libtcod_seconds"] else math.nan
            out.append(
                f"| {r['map']} | {r['free']:,} | {r['query']} | {r['optimum']:.4f} | {r['libtcod_seconds']:.5f} | "
                f"{learner} | {s['n']} | {s['optimal']}/{s['n']} | {s['false_stops']} | {steps} | "
                f"{_fmt(s['backups_per_cell'], 1)} | {_fmt(s['expansions_per_cell'], 1)} | {_fmt(s['seconds'], 3)} | "
                f"{_fmt(s['paco_seconds'], 3)} | {_fmt(times, 0)} |"
            )
    return "\n".join(out) + "\n"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--maps", default="all", help="comma-separated map stems, or all")
    parser.add_argument("--seeds", type=int, default=5, help="seeds of the planning learners")
    parser.add_argument("--model-free-seeds", type=int, default=3)
    parser.add_argument("--sweeping-seeds", type=int, default=2, help="seeds of the previous planner (slow)")
    parser.add_argument("--learners", default=",".join(LEARNERS))
    parser.add_argument("--json", default=None, help="every learner's record, rewritten after each map")
    parser.add_argument("--markdown", default=None)
    args = parser.parse_args(argv)
    names = maps() if args.maps == "all" else [m for m in args.maps.split(",") if m]
    learners = [x for x in args.learners.split(",") if x]
    for x in learners:
        if x not in LEARNERS:
            parser.error(f"unknown learner {x!r}; valid: {', '.join(LEARNERS)}")
    command = "python benchmarks/real_maps.py " + " ".join(argv if argv is not None else sys.argv[1:])
    t0 = time.perf_counter()
    rows: list[dict[str, Any]] = []
    records: dict[str, Any] = {}
    for name in names:
        gm, rule, scen_optimum = query_of(name)
        optimum, _ = shortest_path(gm)
        if scen_optimum is not None and abs(optimum - scen_optimum) > 1e-4:
            raise SystemExit(f"{name}: A* gives {optimum} but the scenario says {scen_optimum}")
        free = gm.free_cells
        row: dict[str, Any] = {
            "map": name, "free": free, "shape": list(gm.shape), "query": rule, "optimum": optimum,
            "start": list(gm.start), "goal": list(gm.goal), "libtcod_seconds": libtcod_seconds(gm),
        }  # fmt: skip
        for learner in learners:
            n = args.model_free_seeds if learner in MODEL_FREE else args.seeds
            n = args.sweeping_seeds if learner == "IQL + sweeping" else n
            recs = [run_one(gm, seed, learner, free) for seed in range(n)]
            records[f"{name}/{learner}"] = recs
            row[learner] = s = summarise(recs, free)
            print(
                f"{name:26s} {learner:17s} optimal {s['optimal']}/{s['n']} reached {s['reached']} steps/cell "
                f"{_fmt(s['steps_per_cell'], 2)} backups/cell {_fmt(s['backups_per_cell'], 1)} "
                f"expansions/cell {_fmt(s['expansions_per_cell'], 1)} seconds {_fmt(s['seconds'], 3)} "
                f"(PACO {_fmt(s['paco_seconds'], 3)})",
                flush=True,
            )
        rows.append(row)
        if args.json:
            Path(args.json).write_text(json.dumps({"command": command, "rows": rows, "records": records}, indent=1))
    text = markdown(rows, learners, command, time.perf_counter() - t0)
    print(text)
    if args.markdown:
        Path(args.markdown).write_text(text)


if __name__ == "__main__":
    main()
