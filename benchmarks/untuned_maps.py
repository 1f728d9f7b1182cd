"""The inferred constants, re-checked on maps that were not used to choose them (not a test).

    python benchmarks/untuned_maps.py [--seeds 10] [--markdown FILE]

The constants the paper does not give were chosen on S10/S20/S30 and on seeds 0–19 (PACO also on
held-out seeds 100–119) of random, maze and rooms maps of 64–256 cells a side. Here every map is
new: the MovingAI benchmark maps in tests/data (the longest scenario bucket, ``--seeds`` scenarios
from the end of the file), random maps of another size and density, and mazes and rooms of other
sizes and shapes, all with seeds from 9000. Per map kind:

* **PACO** with its defaults (ants, iterations, α, β, deposit, λ1, λ, heuristic): best path / A*
  optimum, share within 5 %, seconds;
* **the learners**, each to the settled rule: the paper's IQL (variant d, model-free: PACO's optimistic
  mapping over the octile bound, potential UCH with μ0 = π, α = 0.3, γ = 1), the octile bound alone (no
  PACO run), plain Q-learning (a), all three model-free, and IQL's defaults (the bound + potential UCH +
  exact planning): share of seeds whose final greedy path is exactly optimal (d, a), median env steps
  until the greedy path stays optimal (all four);
* **the presets**: seeds where the paper's d was reached within the map's default budget, for
  ``preset="paper"`` and ``preset="paper-converging"`` (its μ0 = π was chosen on S10–S30).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from sb3_iql import GridMap
from sb3_iql.experiments.cells import default_budget
from sb3_iql.experiments.machine import machine_summary
from sb3_iql.grid.astar import shortest_path
from sb3_iql.grid.mapgen import maze, rooms
from sb3_iql.grid.maps import read_scenarios
from sb3_iql.iql.many_seeds import run_batch
from sb3_iql.iql.variants import variant_kwargs
from sb3_iql.paco.search import run_paco

DATA = Path(__file__).resolve().parents[1] / "tests" / "data" / "movingai"
SEED0 = 9000


def _movingai(name: str) -> Callable[[int], GridMap]:
    def make(i: int) -> GridMap:
        scen = DATA / f"{name}-random-1.scen"
        rows = read_scenarios(scen)
        return GridMap.from_file(DATA / f"{name}.map", scen=scen, index=len(rows) - 1 - i)

    return make


KINDS: dict[str, Callable[[int], GridMap]] = {
    "MovingAI empty-16-16": _movingai("empty-16-16"),
    "MovingAI random-32-32-10": _movingai("random-32-32-10"),
    "MovingAI random-32-32-20": _movingai("random-32-32-20"),
    "random 48×48, density 0.15": lambda s: GridMap.random(48, 0.15, seed=SEED0 + s),
    "random 40×40, density 0.30": lambda s: GridMap.random(40, 0.30, seed=SEED0 + s),
    "maze 61×61, loops 0.05": lambda s: maze(61, loops=0.05, seed=SEED0 + s),
    "rooms 61×61, rooms 5, doors 1": lambda s: rooms(61, room=5, door=1, seed=SEED0 + s),
}


def _median(x: list[float]) -> float:
    return float(np.median(x)) if x else float("nan")


#: the learners to the settled rule, each model-free but the last: name → IQL keywords
LEARNERS = {
    "d": variant_kwargs("d"),  # the paper's IQL: PACO (its optimistic mapping, over the bound) + potential UCH
    "bound": variant_kwargs("bound"),  # the octile bound alone, no PACO run
    "a": variant_kwargs("a"),  # plain Q-learning
    "default": variant_kwargs("default"),  # IQL's defaults: the bound + potential UCH + exact planning
}


def check_kind(make: Callable[[int], GridMap], seeds: int) -> tuple[str, ...]:
    paco, paco_s, lit, conv = [], [], 0, 0
    optimal = dict.fromkeys(LEARNERS, 0)
    to_opt: dict[str, list[float]] = {name: [] for name in LEARNERS}
    for s in range(seeds):
        gm = make(s)
        opt = shortest_path(gm)[0]
        t0 = time.perf_counter()
        res = run_paco(gm, seed=s)
        paco_s.append(time.perf_counter() - t0)
        paco.append(res.best_length / opt)
        budget = default_budget(gm)
        for name, kwargs in LEARNERS.items():
            lr = run_batch(gm, [s], budget, n_jobs=1, track_greedy=True, **kwargs).learners[0]
            optimal[name] += lr.optimal
            if lr.to_optimum is not None:
                to_opt[name].append(lr.to_optimum[1])
        for preset in ("paper", "paper-converging"):
            lr = run_batch(gm, [s], budget, n_jobs=1, preset=preset, **variant_kwargs("d")).learners[0]
            if lr.convergence.converged:
                lit, conv = (lit + 1, conv) if preset == "paper" else (lit, conv + 1)
    ratios = np.array(paco)
    return (
        f"{ratios.mean():.4f}",
        f"{ratios.max():.4f}",
        f"{int(np.sum(ratios <= 1.05 + 1e-12))}/{seeds}",
        f"{np.mean(paco_s):.2f}",
        *(f"{optimal[name]}/{seeds}" for name in ("d", "a")),
        *(f"{_median(to_opt[name]):,.0f}" for name in LEARNERS),
        f"{lit}/{seeds}",
        f"{conv}/{seeds}",
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--markdown", default=None)
    args = parser.parse_args()
    cols = ("map kind", "PACO best/opt mean", "max", "≤ 1.05", "PACO s", "d optimal", "QL optimal")
    cols += ("d steps to opt.", "bound steps to opt.", "QL steps to opt.", "defaults steps to opt.")
    cols += ("`paper` d reached", "`paper-converging` d reached")
    md = [f"Machine: {machine_summary()}. {args.seeds} maps (or scenarios) per kind.", ""]
    md += ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    t0 = time.perf_counter()
    for name, make in KINDS.items():
        row = (name, *check_kind(make, args.seeds))
        md.append("| " + " | ".join(row) + " |")
        print(" | ".join(row), flush=True)
    md.append(f"\nTotal wall-clock: {time.perf_counter() - t0:.0f} s.")
    print(md[-1])
    if args.markdown:
        Path(args.markdown).write_text("\n".join(md) + "\n")


if __name__ == "__main__":
    main()
