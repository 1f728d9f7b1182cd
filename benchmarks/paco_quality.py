"""PACO quality and speed: best path / optimum over many seeds, dynamic ρ (eq. 5) against fixed ρ.

For each map (S10, S20, S30) and each volatility rule — the dynamic ρ(t) of eq. 5 with
:func:`sb3_iql.paco.run_paco`'s defaults, and fixed ρ = 0.1 and ρ = 0.5 with everything else
equal — it runs PACO once per seed, with the best-path polish (``shortcut=True``, the default) and
without it (the ants' raw walks), and prints: the fraction of seeds whose best path is within 5 %
of ``shortest_path``'s length, the mean and max ratio, the mean ratio of the last iteration's mean
ant path (how tightly the colony has converged), the mean iteration at which the best-so-far first
got within 5 %, the share of ants that met a dead end (and backtracked) in the first iteration
and over all iterations, and the mean and max wall-clock seconds. Run::

    python benchmarks/paco_quality.py                    # 20 seeds, the table of docs/paco.md
    python benchmarks/paco_quality.py --sweep            # + one-at-a-time sensitivity of the defaults on S30
    python benchmarks/paco_quality.py --markdown out.md  # also write the tables as Markdown
    python benchmarks/paco_quality.py --check            # exit 1 unless defaults: >= 90 % within 5 %, S30 < 1 s
"""

from __future__ import annotations

import argparse
import datetime
import inspect
import os
import platform
import sys
from dataclasses import dataclass
from typing import Any

import numpy as np
from rich.console import Console
from rich.table import Table

from sb3_iql.maps import load_builtin_map
from sb3_iql.paco import run_paco
from sb3_iql.planning import shortest_path
from sb3_iql.system import cpu_model

TOLERANCE = 1.05
DEFAULT_ANTS = int(inspect.signature(run_paco).parameters["n_ants"].default)
TARGET_FRACTION = 0.9
TARGET_SECONDS = 1.0

#: One-at-a-time variations of the defaults for ``--sweep`` (S30, raw walks: shortcut=False).
SWEEP: list[tuple[str, dict[str, Any]]] = [
    ("defaults", {}),
    ("beta=5", {"beta": 5.0}),
    ("beta=8", {"beta": 8.0}),
    ("beta=16", {"beta": 16.0}),
    ("n_ants=32", {"n_ants": 32}),
    ("n_ants=64", {"n_ants": 64}),
    ("n_iterations=30", {"n_iterations": 30}),
    ("deposit=1", {"deposit": 1.0}),
    ("deposit=1e-6 (no learning)", {"deposit": 1e-6}),
    ("lam=3", {"lam": 3.0}),
    ("lam=10", {"lam": 10.0}),
    ("alpha=2", {"alpha": 2.0}),
]


@dataclass
class Row:
    map: str
    rule: str
    shortcut: bool
    within: float
    mean_ratio: float
    max_ratio: float
    colony_ratio: float
    first_iter: float
    dead_first: float
    dead_mean: float
    mean_s: float
    max_s: float


def measure(name: str, rule: str, shortcut: bool, seeds: range, **kwargs: Any) -> Row:
    gm = load_builtin_map(name)
    opt = shortest_path(gm)[0]
    ratios, colony, first, secs, dead_first, dead_mean = [], [], [], [], [], []
    for seed in seeds:
        res = run_paco(gm, seed=seed, shortcut=shortcut, **kwargs)
        ratios.append(res.best_length / opt)
        colony.append(res.mean_lengths[-1] / opt)
        hit = np.flatnonzero(res.best_lengths <= TOLERANCE * opt + 1e-9)
        first.append(hit[0] if len(hit) else np.nan)
        secs.append(res.seconds)
        n_ants = kwargs.get("n_ants", DEFAULT_ANTS)
        dead_first.append(res.n_dead_ends[0] / n_ants)
        dead_mean.append(res.n_dead_ends.mean() / n_ants)
    r = np.asarray(ratios)
    return Row(
        name,
        rule,
        shortcut,
        float(np.mean(r <= TOLERANCE + 1e-12)),
        float(r.mean()),
        float(r.max()),
        float(np.nanmean(colony)),
        float(np.nanmean(first)) if np.isfinite(first).any() else float("nan"),
        float(np.mean(dead_first)),
        float(np.mean(dead_mean)),
        float(np.mean(secs)),
        float(np.max(secs)),
    )


HEADERS = [
    "map",
    "ρ rule",
    "shortcut",
    "within 5 %",
    "mean best/opt",
    "max best/opt",
    "last-iter mean ant/opt",
    "iter to 5 %",
    "dead-end ants, iter 0",
    "dead-end ants, all iters",
    "mean s",
    "max s",
]


def cells(row: Row) -> list[str]:
    return [
        row.map,
        row.rule,
        "yes" if row.shortcut else "no",
        f"{row.within:.0%}",
        f"{row.mean_ratio:.4f}",
        f"{row.max_ratio:.4f}",
        f"{row.colony_ratio:.3f}",
        f"{row.first_iter:.1f}",
        f"{row.dead_first:.1%}",
        f"{row.dead_mean:.1%}",
        f"{row.mean_s:.3f}",
        f"{row.max_s:.3f}",
    ]


def render(console: Console, title: str, rows: list[Row], first_col: str | None = None) -> list[list[str]]:
    table = Table(title=title)
    headers = HEADERS if first_col is None else [first_col, *HEADERS[3:]]
    for h in headers:
        table.add_column(h, justify="left" if h in ("map", "ρ rule", first_col) else "right")
    out = []
    for row in rows:
        c = cells(row) if first_col is None else [row.rule, *cells(row)[3:]]
        table.add_row(*c)
        out.append(c)
    console.print(table)
    return [headers, *out]


def markdown(table: list[list[str]]) -> str:
    head, *body = table
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in body]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20, help="seeds per row (default 20)")
    parser.add_argument("--maps", nargs="+", default=["S10", "S20", "S30"], help="built-in maps")
    parser.add_argument("--rho", nargs="+", type=float, default=[0.1, 0.5], help="fixed ρ values to compare")
    parser.add_argument("--sweep", action="store_true", help="also the one-at-a-time sensitivity on S30")
    parser.add_argument("--markdown", metavar="FILE", help="write the tables as Markdown to FILE")
    parser.add_argument("--check", action="store_true", help="exit 1 unless the defaults meet the targets")
    args = parser.parse_args(argv)

    console = Console(width=None if sys.stdout.isatty() else 200)
    seeds = range(args.seeds)
    machine = f"{os.cpu_count()} CPUs, {cpu_model()}, Python {platform.python_version()}, numpy {np.__version__}"
    console.print(f"[bold]PACO quality[/] — {datetime.date.today()} — {machine}")
    load_builtin_map(args.maps[0])  # import / load warm-up before anything is timed
    run_paco(load_builtin_map(args.maps[0]), n_iterations=2, seed=0)

    rules: list[tuple[str, float | None]] = [("dynamic (eq. 5)", None)] + [(f"fixed {r:g}", r) for r in args.rho]
    rows = []
    for name in args.maps:
        for rule, rho in rules:
            for shortcut in (True, False):
                rows.append(measure(name, rule, shortcut, seeds, rho=rho))
    md = [f"{args.seeds} seeds per row, run_paco defaults except ρ and shortcut.", ""]
    md.append(markdown(render(console, f"PACO best path vs optimum ({args.seeds} seeds)", rows)))

    if args.sweep:
        sweep_rows = [measure("S30", label, False, seeds, **kw) for label, kw in SWEEP]
        t = render(console, f"S30, raw walks (shortcut=False), {args.seeds} seeds: one change from the defaults",
                   sweep_rows, first_col="setting")  # fmt: skip
        md += ["", markdown(t)]

    if args.markdown:
        with open(args.markdown, "w") as f:
            f.write("\n".join(md) + "\n")
        console.print(f"wrote {args.markdown}")

    if args.check:
        default_rows = [r for r in rows if r.rule.startswith("dynamic") and r.shortcut]
        bad = [r.map for r in default_rows if r.within < TARGET_FRACTION]
        slow = [r.map for r in default_rows if r.map == "S30" and r.mean_s >= TARGET_SECONDS]
        if bad or slow:
            console.print(f"[red]FAIL[/]: below {TARGET_FRACTION:.0%} within 5 %: {bad}; S30 too slow: {slow}")
            return 1
        console.print("[green]OK[/]: defaults meet the quality and time targets")
    return 0


if __name__ == "__main__":
    sys.exit(main())
