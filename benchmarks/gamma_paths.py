"""Which discount learns the shortest path? Final greedy path / optimum for several γ (not a test).

    python benchmarks/gamma_paths.py [--seeds 5] [--gammas 0.95,0.99,1.0] [--maps S30,random-64,maze-101,rooms-100]

Plain Q-learning (variant a) and IQL (variant d) with the defaults otherwise (α = 0.3,
``q_init = 0``, ε = 0), each run until the settled rule stops it (the greedy path final) or the
budget ends, exactly as ``benchmarks/scaling.py`` runs them (same maps and seeds). A learner that
converges to a path longer than the optimum has learned the *discount*-optimal path.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

sys.path.insert(0, str(Path(__file__).resolve().parent))
from scaling import MAPS, run_one

from sb3_iql.experiments.machine import machine_summary
from sb3_iql.iql.variants import variant_kwargs


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--gammas", default="0.95,0.99,1.0")
    parser.add_argument("--maps", default="S30,random-64,maze-101,rooms-100")
    args = parser.parse_args(argv)
    console = Console(width=140)
    console.print(machine_summary())
    table = Table(title=f"Final greedy path / optimum at the settled stop ({args.seeds} seeds)")
    for col in ("map", "γ", "algorithm", "optimal", "mean ratio", "max ratio", "stopped", "median steps"):
        table.add_column(col, justify="right")
    for name in args.maps.split(","):
        make, seeded = MAPS[name]
        maps = [make(s) for s in range(args.seeds)] if seeded else [make(0)] * args.seeds
        for gamma in (float(g) for g in args.gammas.split(",")):
            for algo, kw in (("QL", variant_kwargs("a")), ("IQL", {})):
                recs = [run_one(m, s, {**kw, "gamma": gamma}) for s, m in enumerate(maps)]
                ratios = np.array([r["ratio"] for r in recs])
                table.add_row(
                    name, f"{gamma:g}", algo, f"{sum(r['optimal'] for r in recs)}/{len(recs)}",
                    f"{np.nanmean(ratios):.4f}", f"{np.nanmax(ratios):.4f}",
                    f"{sum(r['stopped'] for r in recs)}/{len(recs)}", f"{np.median([r['steps'] for r in recs]):,.0f}",
                )  # fmt: skip
                console.print(f"{name} γ={gamma} {algo} done", style="dim")
    console.print(table)


if __name__ == "__main__":
    main()
