"""PACO quality and speed at every size: best path / optimum and seconds, defaults and ablations.

    python benchmarks/paco_quality.py [--seeds 20] [--markdown docs/paco_table.md] [--check]

Maps: S10, S20, S30; seeded random maps of 64², 128², 256² (density 0.25); mazes of 101² and 128²
and rooms-with-doors maps of 100² and 128² (:mod:`sb3_iql.grid.mapgen`). The defaults of
:func:`sb3_iql.paco.search.run_paco` were chosen on seeds 0–19; this benchmark reports them on those
(*tuning*) and on seeds 100–119 (*held out*, never used for a choice), and, on the held-out seeds,
three ablations: no path relinking; the classic inverse-distance heuristic (β = 12); and the first
version's PACO (numpy reference, 128 ants × 60 iterations, inverse heuristic, one-move shortcuts;
not on 256² and the 128² mazes and rooms, where it takes about a minute per run).
Per row: the share of seeds whose best path is within 5 % of the A* optimum, the mean and max
ratio, PACO's ant steps, and the mean and max wall-clock seconds (one core: PACO is single-threaded).

``--check`` exits 1 unless the defaults hold the targets on the held-out seeds: ≥ 90 % within 5 %
on every map, ≤ 0.5 s (mean) at 128² and ≤ 4 s (mean) at 256².
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from sb3_iql import GridMap
from sb3_iql.experiments.machine import machine_summary
from sb3_iql.grid.astar import shortest_path
from sb3_iql.grid.mapgen import maze, rooms
from sb3_iql.grid.maps import load_builtin_map
from sb3_iql.paco.search import run_paco

#: the seeds of each map family: offset + seed, so the tuning and held-out maps differ
MAPS: dict[str, Callable[[int], GridMap]] = {
    "S10": lambda s: load_builtin_map("S10"),
    "S20": lambda s: load_builtin_map("S20"),
    "S30": lambda s: load_builtin_map("S30"),
    "random-64": lambda s: GridMap.random(64, 0.25, seed=1000 + s),
    "random-128": lambda s: GridMap.random(128, 0.25, seed=2000 + s),
    "random-256": lambda s: GridMap.random(256, 0.25, seed=3000 + s),
    "maze-101": lambda s: maze(101, seed=s),
    "maze-128": lambda s: maze(128, seed=s),
    "rooms-100": lambda s: rooms(100, seed=s),
    "rooms-128": lambda s: rooms(128, seed=s),
}
CONFIGS: dict[str, dict[str, Any]] = {
    "defaults": {},
    "no relinking": {"relink": False},
    "inverse heuristic (β 12)": {"heuristic": "inverse", "beta": 12.0},
    "first version (numpy, 128×60)": {
        "engine": "numpy",
        "heuristic": "inverse",
        "beta": 12.0,
        "n_ants": 128,
        "n_iterations": 60,
        "relink": False,
        "polish": "shortcut",
    },
}
TARGETS = {"within": 0.9, "random-128": 0.5, "random-256": 4.0}


def measure(name: str, seeds: range, **kwargs: Any) -> dict[str, Any]:
    ratios, secs, steps = [], [], []
    for s in seeds:
        gm = MAPS[name](s)
        res = run_paco(gm, seed=s, **kwargs)
        ratios.append(res.best_length / shortest_path(gm)[0])
        secs.append(res.seconds)
        steps.append(res.ant_steps)
    r = np.array(ratios)
    return {
        "within": float(np.mean(r <= 1.05 + 1e-12)),
        "mean": float(r.mean()),
        "max": float(r.max()),
        "ant_steps": float(np.mean(steps)),
        "seconds": float(np.mean(secs)),
        "max_seconds": float(np.max(secs)),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--maps", default=",".join(MAPS))
    parser.add_argument("--markdown", default=None)
    parser.add_argument("--check", action="store_true")
    args = parser.parse_args(argv)
    names = [m for m in args.maps.split(",") if m]
    run_paco(load_builtin_map("S10"), seed=0)  # compile (numba caches) before timing
    t0 = time.perf_counter()
    lines = [
        f"Machine: {machine_summary()}. Command: `python benchmarks/paco_quality.py "
        + " ".join(argv if argv is not None else sys.argv[1:])
        + "`.",
        "",
        "| map | seeds | configuration | within 5 % | mean ratio | max ratio | ant steps | seconds (mean / max) |",
        "|---|---|---|---:|---:|---:|---:|---:|",
    ]
    failed = []
    for name in names:
        rows = [("tuning 0–19", "defaults", range(args.seeds))]
        slow = name in ("random-256", "maze-128", "rooms-128")  # the numpy reference takes ~1 min a run there
        rows += [("held out 100–119", c, range(100, 100 + args.seeds)) for c in CONFIGS if not (slow and "numpy" in c)]
        for label, config, seeds in rows:
            m = measure(name, seeds, **CONFIGS[config])
            lines.append(
                f"| {name} | {label} | {config} | {100 * m['within']:.0f} % | {m['mean']:.4f} | {m['max']:.4f} | "
                f"{m['ant_steps']:,.0f} | {m['seconds']:.3f} / {m['max_seconds']:.3f} |"
            )
            print(lines[-1], flush=True)
            if config == "defaults" and label.startswith("held"):
                if m["within"] < TARGETS["within"]:
                    failed.append(f"{name}: {100 * m['within']:.0f} % within 5 %")
                if name in TARGETS and m["seconds"] > TARGETS[name]:
                    failed.append(f"{name}: {m['seconds']:.2f} s > {TARGETS[name]} s")
    lines.append(f"\n{(time.perf_counter() - t0) / 60:.1f} min. Targets missed: {', '.join(failed) or 'none'}.")
    text = "\n".join(lines) + "\n"
    print(text)
    if args.markdown:
        Path(args.markdown).write_text(text)
    return 1 if args.check and failed else 0


if __name__ == "__main__":
    sys.exit(main())
