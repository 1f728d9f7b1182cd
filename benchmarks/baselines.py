"""The literature baselines (FIQL, DFQL, PP-QL, QMABC) beside Q-learning and IQL, over many seeds (not a test).

    python benchmarks/baselines.py [--seeds 20] [--maps S10,S20,S30] [--sweep] [--markdown /tmp/baselines_table.md]

The Q-learners (a: plain Q-learning, d: IQL with its defaults, and the FIQL / DFQL / PP-QL
re-implementations of :mod:`sb3_iql.baselines`) each train one learner per seed with the compiled
engine (:func:`sb3_iql.iql.many_seeds.run_batch`, identical to ``IQL.learn``) until the paper's convergence
criterion holds or the budget ends; then the greedy policy is played once. QMABC is a planner: its
trials are colony iterations (the best-so-far path feasible and unchanged for 10 iterations), run
once stopping there and once for its whole 300-iteration budget. Reported: d, η (means over converged
seeds), e (unshaped return; QMABC: −length of its path), greedy path / A* optimum (mean over the seeds
that reach the goal), how many seeds are exactly optimal, Δd and J (eq. 9) against variant a, and the
wall-clock per seed. Two controls isolate the ε schedule the
three Q-learning baselines share: plain Q-learning with it, with IQL's optimistic ``Q0 = 0`` and
with a pessimistic ``Q0 = −100``. ``--sweep`` adds the baselines' sensitivity to the ε schedule and
to the reward terms that lengthen their paths.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

from rich.console import Console
from rich.table import Table

from sb3_iql.baselines import BaselineRun, run_baseline, summarise
from sb3_iql.common.metrics import improvement_index
from sb3_iql.experiments.machine import machine_summary
from sb3_iql.iql.many_seeds import run_batch

BUDGET = {"S10": 200_000, "S20": 600_000, "S30": 1_500_000}
COLS = ("method", "conv.", "d", "η", "e", "greedy/opt", "optimal", "Δd vs a", "J vs a", "s/seed")
DECAY = {"exploration_initial_eps": 0.5, "exploration_decay": 0.99}  # the baselines' default schedule
#: (baseline, label, overrides): the ε schedule, then the reward terms that lengthen the greedy path
SWEEP: list[tuple[str, str, dict[str, Any]]] = [
    *(
        (b, f"ε0={e0} δ={dec}" if dec else "ε = 0", {"exploration_initial_eps": e0, "exploration_decay": dec})
        for b in ("fiql", "dfql", "ppql")
        for e0, dec in ((0.5, 0.99), (0.5, 0.95), (0.5, 0.9), (0.5, 0.8), (0.0, None))
    ),
    ("fiql", "goal_reward=0", {"goal_reward": 0.0}),
    ("dfql", "goal_reward=0", {"goal_reward": 0.0}),
    ("dfql", "dynamic_weight=0", {"dynamic_weight": 0.0}),
    ("dfql", "distance=euclidean", {"distance": "euclidean"}),
    ("ppql", "w_pa=w_s=w_b=0", {"w_pa": 0.0, "w_s": 0.0, "w_b": 0.0}),
]


def iql_runs(name: str, seeds: int, **kwargs: Any) -> list[BaselineRun]:
    res = run_batch(f"Grid{name}-v0", seeds, BUDGET[name], **kwargs)
    return [BaselineRun.from_learner(lr, res.seconds / seeds) for lr in res.learners]


def methods(name: str, seeds: int) -> list[tuple[str, list[BaselineRun]]]:
    budget = BUDGET[name]
    return [
        ("a) Q-learning", iql_runs(name, seeds, warm_start=None, reward_shaping=None)),
        ("a) + ε decay", iql_runs(name, seeds, warm_start=None, reward_shaping=None, **DECAY)),
        ("a) + ε decay, Q0=−100", iql_runs(name, seeds, warm_start=None, reward_shaping=None, q_init=-100.0, **DECAY)),
        ("d) IQL", iql_runs(name, seeds)),
        ("FIQL", run_baseline("fiql", name, seeds, budget)),
        ("DFQL", run_baseline("dfql", name, seeds, budget)),
        ("PP-QL", run_baseline("ppql", name, seeds, budget)),
        ("QMABC (stop at η)", run_baseline("qmabc", name, seeds, stop_on_convergence=True)),
        ("QMABC (300 it.)", run_baseline("qmabc", name, seeds)),
    ]


def row(label: str, s: dict[str, float], base: tuple[float, float, float] | None, episodes: bool) -> tuple[str, ...]:
    ok = s["converged"] > 0
    comparable = base is not None and ok and episodes
    dd = f"{100 * (base[1] - s['d']) / base[1]:+.1f} %" if comparable and base else "—"
    jj = f"{improvement_index(base, (s['eta'], s['d'], s['e'])):.2f} %" if comparable and base else "—"
    return (
        label,
        f"{s['converged']}/{s['n']}",
        f"{s['d']:.1f}",
        f"{s['eta']:.1f}",
        f"{s['e']:.4f}",
        f"{s['ratio']:.4f}" if s["success"] else "—",
        f"{s['optimal']}/{s['n']}",
        dd,
        jj,
        f"{s['seconds']:.3f}",
    )


def emit(console: Console, md: list[str], title: str, cols: tuple[str, ...], rows: list[tuple[str, ...]]) -> None:
    table = Table(title=title)
    for col in cols:
        table.add_column(col, justify="right")
    md += [f"\n### {title}\n", "| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        table.add_row(*r)
        md.append("| " + " | ".join(r) + " |")
    console.print(table)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--maps", default="S10,S20,S30")
    parser.add_argument("--sweep", action="store_true", help="also the ε-schedule sweep of FIQL, DFQL, PP-QL")
    parser.add_argument("--markdown", default=None, help="also write the tables as Markdown here")
    args = parser.parse_args()
    console = Console(width=160)
    header = machine_summary()
    console.print(header)
    md = [f"Machine: {header}. Seeds: 0–{args.seeds - 1}.\n"]
    t_all = time.perf_counter()
    for name in args.maps.split(","):
        rows, base = [], None
        for label, runs in methods(name, args.seeds):
            s = summarise(runs)
            if base is None:  # the first row, plain Q-learning: what Δd and J compare against
                base = (s["eta"], s["d"], s["e"])
            rows.append(row(label, s, base, not label.startswith("QMABC")))
        emit(console, md, f"{name} · {args.seeds} seeds · budget {BUDGET[name]:,} steps", COLS, rows)
    if args.sweep:
        for name in args.maps.split(","):
            rows = []
            for baseline, label, kw in SWEEP:
                s = summarise(run_baseline(baseline, name, args.seeds, BUDGET[name], **kw))
                rows.append(row(f"{baseline.upper()} {label}", s, None, True)[:7])
            emit(console, md, f"{name} · sensitivity of the Q-learning baselines", COLS[:7], rows)
    total = time.perf_counter() - t_all
    console.print(f"total wall-clock: {total:.1f} s")
    md.append(f"\nTotal wall-clock of this run: {total:.1f} s.\n")
    if args.markdown:
        with open(args.markdown, "w") as fh:
            fh.write("\n".join(md))


if __name__ == "__main__":
    main()
