"""The paper's ablation a–d, every distance and both UCH modes, over many seeds (not a test).

    python benchmarks/variants.py [--seeds 20] [--maps S10,S20,S30] [--markdown docs/variants_table.md]

Each (map, setting, variant, distance, mode) cell trains one learner per seed with the compiled
engine (:func:`sb3_iql.iql.many_seeds.run_batch`, identical to ``IQL.learn``) until the paper's convergence
criterion holds or the budget ends, then plays the greedy policy once. Settings: "ours" (IQL's
defaults) and "paper" (``preset="paper"``: α 0.3, γ 0.95, Q0 9.3397, μ0 0.016). Reported: the
mean of d and η over converged seeds, e (unshaped), the greedy path / A* optimum, the reduction of
d against variant a of the same setting, and J (eq. 9) of the means against variant a.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from rich.console import Console
from rich.table import Table

from sb3_iql.common.metrics import improvement_index
from sb3_iql.experiments.machine import machine_summary
from sb3_iql.iql.many_seeds import run_batch

BUDGET = {"S10": 200_000, "S20": 600_000, "S30": 1_500_000}
DISTANCES = ("euclidean", "chebyshev", "manhattan")


def cells() -> list[tuple[str, dict]]:
    out: list[tuple[str, dict]] = [("a", {"warm_start": None, "reward_shaping": None})]
    out.append(("b", {"warm_start": "paco", "reward_shaping": None}))
    for variant, warm in (("c", None), ("d", "paco")):
        for mode in ("potential", "paper"):
            for dist in DISTANCES:
                out.append((variant, {"warm_start": warm, "reward_shaping": "uch", "distance": dist, "uch_mode": mode}))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--maps", default="S10,S20,S30")
    parser.add_argument("--settings", default="ours,paper")
    parser.add_argument("--markdown", default=None, help="also write the tables as Markdown here")
    args = parser.parse_args()
    console = Console(width=150)
    header = machine_summary()
    console.print(header)
    md = [f"Machine: {header}. Seeds: 0–{args.seeds - 1}.\n"]
    t_all = time.perf_counter()
    for name in args.maps.split(","):
        for setting in args.settings.split(","):
            preset = {"preset": "paper"} if setting == "paper" else {}
            table = Table(title=f"{name} · {setting} settings · {args.seeds} seeds · budget {BUDGET[name]:,} steps")
            cols = ("variant", "mode", "distance", "conv.", "d", "η", "e", "greedy/opt", "optimal", "Δd vs a", "J vs a")
            for col in cols:
                table.add_column(col, justify="right")
            md.append(f"\n### {name}, {setting} settings\n")
            md.append("| " + " | ".join(cols) + " |")
            md.append("|" + "---|" * len(cols))
            base = None
            for variant, kwargs in cells():
                res = run_batch(f"Grid{name}-v0", args.seeds, BUDGET[name], **preset, **kwargs)
                conv = [lr.convergence for lr in res.learners]
                ok = [c for c in conv if c.converged]
                ratios_a = np.array([lr.ratio if lr.greedy_success else np.inf for lr in res.learners])
                d = float(np.mean([c.d for c in ok])) if ok else float("nan")
                eta = float(np.mean([c.eta for c in ok])) if ok else float("nan")
                e = float(np.mean([c.e for c in ok])) if ok else float("nan")
                if variant == "a":
                    base = (eta, d, e)
                dd = f"{100 * (base[1] - d) / base[1]:+.1f} %" if base and ok else "—"
                jj = f"{improvement_index(base, (eta, d, e)):.2f} %" if base and ok and variant != "a" else "—"
                finite = ratios_a[np.isfinite(ratios_a)]
                row = (
                    variant,
                    kwargs.get("uch_mode", "—") if kwargs.get("reward_shaping") else "—",
                    kwargs.get("distance", "—") if kwargs.get("reward_shaping") else "—",
                    f"{len(ok)}/{len(conv)}",
                    f"{d:.1f}",
                    f"{eta:.1f}",
                    f"{e:.4f}",
                    f"{finite.mean():.4f}" if len(finite) else "—",
                    f"{int(np.sum(np.abs(ratios_a - 1) < 1e-9))}/{len(ratios_a)}",
                    dd,
                    jj,
                )
                table.add_row(*row)
                md.append("| " + " | ".join(row) + " |")
            console.print(table)
    total = time.perf_counter() - t_all
    console.print(f"total wall-clock: {total:.1f} s")
    md.append(f"\nTotal wall-clock of this run: {total:.1f} s.\n")
    if args.markdown:
        with open(args.markdown, "w") as fh:
            fh.write("\n".join(md))


if __name__ == "__main__":
    main()
