"""Learning at scale: plain Q-learning vs IQL (and the paper preset) on maps from 10×10 to 256×256.

    python benchmarks/scaling.py [--seeds 20] [--big-seeds 10] [--maps S10,S20,...] \
        [--markdown docs/scaling.md] [--figure docs/figures/scaling.png] [--json scaling.json]

Per map and learner (one seed each, ``run_batch(..., n_jobs=1)``: one core; the GIL-free kernel on
one thread), training stops at the settled rule (or the step budget). Reported per algorithm:

* ``d``: the paper's convergence episode (10 equal successful episodes; "—" if it never held before
  the stop) and the episode at which the settled rule stopped training;
* time to optimum: the first env step after which the greedy path stays optimal (found with A*, for
  measurement only), and its wall-clock — measured by re-running the same seed for exactly that many
  steps (same seed, same run), PACO included;
* final greedy path / optimum, the share of seeds ending exactly optimal, and the false-stop rate
  (stopped by the rule with a greedy path above the optimum);
* PACO's seconds, ant steps and best path / optimum (IQL only).

Then the ratios IQL / Q-learning of the medians, and a log–log fit of cost against free cells.
Benchmarks are not tests: this prints a table and writes the Markdown and the figure.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from sb3_iql import GridMap
from sb3_iql.experiments.machine import machine_summary
from sb3_iql.grid.mapgen import maze, rooms
from sb3_iql.grid.maps import load_builtin_map, read_scenarios
from sb3_iql.iql.many_seeds import run_batch
from sb3_iql.iql.variants import variant_kwargs

DATA = Path(__file__).resolve().parents[1] / "tests" / "data" / "movingai"


def _movingai(name: str) -> Callable[[int], GridMap]:
    def make(seed: int) -> GridMap:
        scen = DATA / f"{name}-random-1.scen"
        rows = read_scenarios(scen)
        return GridMap.from_file(DATA / f"{name}.map", scen=scen, index=len(rows) - 1)  # the longest bucket

    return make


#: name → (map of a seed, is the map itself seeded)
MAPS: dict[str, tuple[Callable[[int], GridMap], bool]] = {
    "S10": (lambda s: load_builtin_map("S10"), False),
    "S20": (lambda s: load_builtin_map("S20"), False),
    "S30": (lambda s: load_builtin_map("S30"), False),
    "mai-empty-16": (_movingai("empty-16-16"), False),
    "mai-random-32-10": (_movingai("random-32-32-10"), False),
    "mai-random-32-20": (_movingai("random-32-32-20"), False),
    "random-64": (lambda s: GridMap.random(64, 0.25, seed=64_000 + s), True),
    "random-128": (lambda s: GridMap.random(128, 0.25, seed=128_000 + s), True),
    "maze-101": (lambda s: maze(101, seed=101_000 + s), True),
    "rooms-100": (lambda s: rooms(100, seed=100_000 + s), True),
    "random-256": (lambda s: GridMap.random(256, 0.25, seed=256_000 + s), True),
}
ALGOS: dict[str, dict[str, Any]] = {
    "QL": variant_kwargs("a"),  # plain Q-learning, model-free
    "IQL": variant_kwargs("d"),  # the paper's IQL (PACO + potential UCH), model-free: the default until 0.3
    "IQL paper preset": {"preset": "paper"},
    "IQL default": {},  # the defaults: the octile bound + potential UCH + the exact planner on its own model
    "PACO + planning": variant_kwargs("d-planning"),  # the paper's IQL + the same planner
    "IQL bound + planning": variant_kwargs("bound-planning"),  # the bound alone + the planner, no UCH
    "IQL + sweeping": {**variant_kwargs("d-planning"), "planning_method": "sweeping"},  # the previous planner
}


def budget(free_cells: int) -> int:
    """Step budget per learner: far above what plain Q-learning needed in trial runs (≈ 25·n^1.5)."""
    return int(max(2_000_000, 200 * free_cells**1.5))


def run_one(gm: GridMap, seed: int, kwargs: dict[str, Any]) -> dict[str, Any]:
    """One learner to the settled rule, then the timed re-run to its time to optimum."""
    lr = run_batch(gm, [seed], budget(gm.free_cells), n_jobs=1, track_greedy=True, **kwargs).learners[0]
    rec: dict[str, Any] = {
        "seed": seed,
        "d": lr.convergence.d,
        "settled": lr.settled,
        "stopped": lr.stopped,
        "steps": lr.timesteps,
        "episodes": len(lr.episode_lengths),
        "optimal": lr.optimal,
        "ratio": lr.ratio,
        "seconds": lr.seconds,
        "backups": lr.backups,
        "paco_seconds": lr.warm_stats.get("paco/seconds"),
        "paco_ant_steps": lr.warm_stats.get("paco/ant_steps"),
        "paco_ratio": (lr.warm_stats["paco/best_length"] / lr.optimal_length)
        if "paco/best_length" in lr.warm_stats
        else None,
        "tto_steps": None,
        "tto_episodes": None,
        "tto_seconds": None,
        "tto_backups": None,
    }
    if lr.to_optimum is not None:
        episodes, steps = lr.to_optimum
        again = run_batch(gm, [seed], max(1, steps), stop_on_convergence=False, n_jobs=1, **kwargs).learners[0]
        assert again.timesteps == max(1, steps)
        rec |= {"tto_steps": steps, "tto_episodes": episodes, "tto_seconds": again.seconds}
        rec["tto_backups"] = again.backups
        rec["tto_expansions"] = again.episodes.expansions
    return rec


def reference_astar(gm: GridMap, repeats: int = 5) -> dict[str, float]:
    """Wall-clock of a maintained compiled planner on the same map: libtcod's A* (python-tcod), the
    best of ``repeats`` runs, and this project's own A* (:func:`sb3_iql.shortest_path`). libtcod's
    A* may cut obstacle corners, so only its time is comparable, not its length."""
    import tcod

    from sb3_iql import shortest_path

    free = (gm.grid == 0).astype(np.int8)
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        astar = tcod.path.AStar(free, diagonal=math.sqrt(2))
        astar.get_path(gm.start[0], gm.start[1], gm.goal[0], gm.goal[1])
        best = min(best, time.perf_counter() - t0)
    t0 = time.perf_counter()
    shortest_path(gm)
    return {"tcod_seconds": best, "own_seconds": time.perf_counter() - t0}


def median(values: list[Any]) -> float:
    x = [v for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))]
    return float(np.median(x)) if x else math.nan


def summarise(recs: list[dict[str, Any]]) -> dict[str, Any]:
    n = len(recs)
    stopped = [r for r in recs if r["stopped"]]
    reached = [r for r in recs if r["tto_steps"] is not None]
    return {
        "n": n,
        "d": median([r["d"] for r in recs]),
        "d_missing": sum(r["d"] is None for r in recs),
        "settled": median([r["settled"] for r in recs]),
        "stopped": len(stopped),
        "false_stops": sum(not r["optimal"] for r in stopped),
        "optimal": sum(r["optimal"] for r in recs),
        "ratio_max": max((r["ratio"] for r in recs if not math.isnan(r["ratio"])), default=math.nan),
        "reached": len(reached),
        "tto_steps": median([r["tto_steps"] for r in reached]) if len(reached) == n else math.nan,
        "tto_seconds": median([r["tto_seconds"] for r in reached]) if len(reached) == n else math.nan,
        "tto_backups": median([r.get("tto_backups") for r in reached]) if len(reached) == n else math.nan,
        "tto_expansions": median([r.get("tto_expansions") for r in reached]) if len(reached) == n else math.nan,
        "steps": median([r["steps"] for r in recs]),
        "seconds": median([r["seconds"] for r in recs]),
        "paco_seconds": median([r["paco_seconds"] for r in recs]),
        "paco_ant_steps": median([r["paco_ant_steps"] for r in recs]),
        "paco_ratio": median([r["paco_ratio"] for r in recs]),
        "paco_within": (
            sum(r["paco_ratio"] <= 1.05 + 1e-12 for r in recs if r["paco_ratio"] is not None)
            if recs[0]["paco_ratio"] is not None
            else None
        ),
    }


def _fmt(x: Any, digits: int = 0) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "—"
    if isinstance(x, float) and digits == 0:
        return f"{x:,.0f}"
    return f"{x:,.{digits}f}"


#: the maps of one family (random obstacles, density 0.25) whose growth exponent is fitted
FIT_FAMILY = ("S30", "random-64", "random-128", "random-256")


def fit_exponent(free: list[float], cost: list[float]) -> float:
    """Slope of log(cost) on log(free cells) (least squares), over the finite positive points."""
    pts = [(math.log(f), math.log(c)) for f, c in zip(free, cost, strict=True) if c and c > 0 and math.isfinite(c)]
    if len(pts) < 2:
        return math.nan
    x, y = np.array(pts).T
    return float(np.polyfit(x, y, 1)[0])


def figure(rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.4))
    panels = ((axes[0], "tto_steps", "env steps to the optimum"), (axes[1], "tto_seconds", "seconds to the optimum"))
    for ax, key, label in panels:
        for algo, marker in (("QL", "o"), ("IQL", "s")):
            pts = [(r["free"], r[algo][key], r["map"]) for r in rows if algo in r and r[algo][key] > 0]
            if not pts:
                continue
            fam = [(f, c) for f, c, m in pts if m in FIT_FAMILY]
            slope = fit_exponent([f for f, _ in fam], [c for _, c in fam])
            ax.loglog(
                [p[0] for p in pts], [p[1] for p in pts], marker, label=f"{algo} (random maps: slope {slope:.2f})"
            )
            if len(fam) >= 2:
                k, b = np.polyfit(np.log([f for f, _ in fam]), np.log([c for _, c in fam]), 1)
                xs = np.geomspace(min(f for f, _ in fam), max(f for f, _ in fam), 20)
                ax.loglog(xs, np.exp(b) * xs**k, "-", alpha=0.4, color=ax.lines[-1].get_color())
            if algo == "QL":
                for f, c, m in pts:
                    ax.annotate(m, (f, c), fontsize=6, alpha=0.6, xytext=(3, 3), textcoords="offset points")
        if key == "tto_seconds":
            pts2 = [(r["free"], r["IQL"]["paco_seconds"]) for r in rows if "IQL" in r]
            ax.loglog([p[0] for p in pts2], [p[1] for p in pts2], "^", label="PACO alone (in IQL's time)", alpha=0.7)
        ax.set_xlabel("free cells")
        ax.set_ylabel(label + " (median)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--big-seeds", type=int, default=10, help="seeds on the 256×256 maps")
    parser.add_argument("--maps", default=",".join(MAPS))
    parser.add_argument("--algos", default=",".join(ALGOS))
    parser.add_argument("--markdown", default=None)
    parser.add_argument("--figure", default=None)
    parser.add_argument("--json", default=None, help="write every learner's record here")
    parser.add_argument("--add-json", default=None, help="merge the rows of an earlier run's --json (other algorithms)")
    parser.add_argument("--from-json", default=None, help="only write the Markdown and figure of an earlier --json")
    args = parser.parse_args(argv)
    names = [m for m in args.maps.split(",") if m]
    algos = [a for a in args.algos.split(",") if a]
    command = "python benchmarks/scaling.py " + " ".join(argv if argv is not None else sys.argv[1:])
    t0 = time.perf_counter()
    rows: list[dict[str, Any]] = []
    records: dict[str, Any] = {}
    if args.from_json:
        saved = json.loads(Path(args.from_json).read_text())
        rows, records = saved["rows"], saved["records"]
        command = saved.get("command", command)
        names = []
        algos = [a for a in ALGOS if any(a in r for r in rows)]
    for name in names:
        make, seeded = MAPS[name]
        n_seeds = args.big_seeds if "256" in name else args.seeds
        maps = [make(s) for s in range(n_seeds)] if seeded else [make(0)] * n_seeds
        free = float(np.mean([m.free_cells for m in maps]))
        row: dict[str, Any] = {"map": name, "free": free, "shape": maps[0].shape, "seeds": n_seeds}
        refs = [reference_astar(m) for m in (maps if seeded else maps[:1])]
        row["astar"] = {k: median([r[k] for r in refs]) for k in ("tcod_seconds", "own_seconds")}
        for algo in algos:
            recs = [run_one(m, s, ALGOS[algo]) for s, m in enumerate(maps)]
            records[f"{name}/{algo}"] = recs
            row[algo] = summarise(recs)
            s = row[algo]
            print(
                f"{name:18s} {algo:17s} d {_fmt(s['d'])} settled {_fmt(s['settled'])} optimal {s['optimal']}/{s['n']} "
                f"false stops {s['false_stops']}/{s['stopped']} tto {_fmt(s['tto_steps'])} steps "
                f"{_fmt(s['tto_seconds'], 3)} s  PACO {_fmt(s['paco_seconds'], 3)} s",
                flush=True,
            )
        rows.append(row)
    elapsed = time.perf_counter() - t0
    if args.add_json:  # an earlier run's algorithms, on the same maps
        earlier = json.loads(Path(args.add_json).read_text())
        by_map = {r["map"]: r for r in earlier["rows"]}
        known = [a for a in ALGOS if any(a in r for r in earlier["rows"])]
        for row in rows:
            row |= {a: by_map[row["map"]][a] for a in known if a in by_map.get(row["map"], {}) and a not in row}
        records = earlier["records"] | records
        algos = [a for a in ALGOS if a in algos or a in known]
        command += f" (merged with {earlier.get('command', args.add_json)})"
    if args.json:  # first: a report that fails must not cost the run
        Path(args.json).write_text(
            json.dumps({"command": command, "rows": rows, "records": records}, indent=1, default=str)
        )
    text = markdown(rows, algos, command, elapsed)
    print(text)
    if args.markdown:
        Path(args.markdown).write_text(text)
    if args.figure:
        figure(rows, Path(args.figure))


def markdown(rows: list[dict[str, Any]], algos: list[str], command: str, elapsed: float) -> str:
    out = [
        f"Machine: {machine_summary()}. Command: `{command}` ({elapsed / 60:.1f} min). "
        "Medians over seeds; one learner per core-thread (`n_jobs=1`).",
        "",
        "| map | free cells | seeds | algorithm | d (paper) | settled at | optimal at the end | false stops | "
        "steps to optimum | seconds to optimum | PACO s | PACO best/opt (≤ 1.05) |",
        "|---|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        for algo in algos:
            s = r[algo]
            d = _fmt(s["d"]) + (f" ({s['d_missing']} none)" if s["d_missing"] else "")
            paco = "—" if s["paco_within"] is None else f"{s['paco_ratio']:.3f} ({s['paco_within']}/{s['n']})"
            tto = _fmt(s["tto_steps"]) if s["reached"] == s["n"] else f"{s['reached']}/{s['n']} reached"
            out.append(
                f"| {r['map']} | {r['free']:,.0f} | {r['seeds']} | {algo} | {d} | {_fmt(s['settled'])} | "
                f"{s['optimal']}/{s['n']} | {s['false_stops']}/{s['stopped']} | {tto} | {_fmt(s['tto_seconds'], 3)} | "
                f"{_fmt(s['paco_seconds'], 3)} | {paco} |"
            )
    if "IQL default" in algos and "IQL" in algos and "QL" in algos:
        out += planning_table(rows)
    if "QL" in algos and "IQL" in algos:
        out += [
            "",
            "| map | IQL / QL env steps to optimum | IQL / QL seconds to optimum (PACO included) |",
            "|---|---:|---:|",
        ]
        for r in rows:
            q, i = r["QL"], r["IQL"]
            steps, secs = i["tto_steps"] / q["tto_steps"], i["tto_seconds"] / q["tto_seconds"]
            out.append(f"| {r['map']} | {_fmt(steps, 3)} | {_fmt(secs, 3)} |")
        fam = [r for r in rows if r["map"] in FIT_FAMILY]
        out += [
            "",
            f"Growth with the map: least-squares slope of log cost on log free cells over {', '.join(FIT_FAMILY)}.",
            "",
        ]
        for algo in ("QL", "IQL"):
            ks = [
                fit_exponent([r["free"] for r in fam], [r[algo][key] for r in fam])
                for key in ("tto_steps", "tto_seconds")
            ]
            out.append(f"* {algo}: env steps to the optimum ∝ n^{ks[0]:.2f}, seconds to the optimum ∝ n^{ks[1]:.2f}")
    return "\n".join(out) + "\n"


def planning_table(rows: list[dict[str, Any]]) -> list[str]:
    """IQL's defaults (exact planning from the bound) against the model-free IQL and plain QL (ratios of medians of
    one run), their costs (env steps, backups and expansions per free cell) and a compiled A*'s wall-clock."""
    out = [
        "",
        "| map | default / IQL env steps to optimum | env steps / cell | backups / cell | expansions / cell | "
        "default / IQL seconds | default / QL seconds | default seconds to optimum | libtcod A* s | own A* s |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        p, i, q = r["IQL default"], r["IQL"], r["QL"]
        free = r["free"]
        ref = r.get("astar", {})
        out.append(
            f"| {r['map']} | {_fmt(_ratio(p['tto_steps'], i['tto_steps']), 3)} | {_fmt(p['tto_steps'] / free, 1)} | "
            f"{_fmt(p['tto_backups'] / free, 1)} | {_fmt(p['tto_expansions'] / free, 1)} | "
            f"{_fmt(_ratio(p['tto_seconds'], i['tto_seconds']), 3)} | "
            f"{_fmt(_ratio(p['tto_seconds'], q['tto_seconds']), 3)} | {_fmt(p['tto_seconds'], 3)} | "
            f"{_fmt(ref.get('tcod_seconds'), 4)} | {_fmt(ref.get('own_seconds'), 4)} |"
        )
    return out


def _ratio(a: float, b: float) -> float:
    """``a / b``, NaN where ``b`` is 0 or missing (a warm start already optimal: 0 steps to the optimum)."""
    return a / b if b and math.isfinite(b) else math.nan


if __name__ == "__main__":
    main()
