"""docs/reproduction.md from the rows of :func:`sb3_iql.paper.reproduction.run_reproduction`: the paper's
Tables 8–14 beside ours, what can be compared and what cannot."""

from __future__ import annotations

import math
import os
import platform
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from sb3_iql.experiments.names import cell_label
from sb3_iql.iql.variants import VARIANTS
from sb3_iql.paper import tables as paper
from sb3_iql.paper.reproduction import TABLE_ROWS, Row
from sb3_iql.utils.outputs import atomic_write

NAMES = {"fiql": "FIQL", "ppql": "PP-QL-based CPP", "dfql": "DFQL", "qmabc": "QMABC"}
#: the paper's variants a–d → their row labels (compare's, sb3_iql.experiments.names.cell_label)
VARIANT_NAMES = {v: cell_label("iql", v, "-") for v in VARIANTS}

COMPARABLE = """\
* **Our maps are not the paper's.** Its Figs. 9–11 are not machine-readable; S10, S20 and S30 are
  this project's own 10×10, 20×20 and 30×30 maps. Counts of episodes (η, d) therefore cannot be
  compared as numbers, only as **directions**: does a variant need fewer episodes than plain
  Q-learning (a) on the same map, and do the methods come in the same order?
* **The paper's e cannot be compared at all, and its sign cannot be reproduced.** e is the mean
  return of the converged episodes. Eq. 2 and Tables 3–5 define only negative step rewards, so any
  return is ≤ 0, yet the paper reports e = 2543–14850 > 0: its reward had a positive part (a goal
  reward or an offset) that the text does not give. Our e is the unshaped env return (minus the
  path length, collisions included). What compares is the sign of e's change against a: a higher e
  is a shorter path in both.
* **J (eq. 9)** mixes the three relative changes, so its sign and rough size compare; we use the
  return term as (e2 − e1)/|e1| (the printed (e1 − e2)/e2 does not give Table 12 from Tables 9–11).
* **QMABC** is a bee-colony planner: its d and η count colony iterations, not Q-learning episodes.
  It gets no "d vs a" and no J against Q-learning here.
* **The baselines are re-implementations** from public descriptions (docs/baselines.md), run with
  the preset's α, γ, Q0 and ε schedule (the paper: "all algorithms must be run under the same
  conditions"). Quote them as "our re-implementation of X".
* **d vs a** is the relative change of d against variant a under the same preset and map
  (negative: fewer episodes); Table 12's columns keep the paper's form, the improvements
  (a − d)/a in percent. Variants a and b and the baselines do not use μ0, so their rows are the
  same runs under both presets.
* **Converged** means the paper's d was reached (10 consecutive successful training episodes of
  equal length) within the budget; η, d and e are means ± 95 % CI (Student's t) over those seeds.
  "greedy/opt" is the final greedy path over the A* optimum (mean over seeds that reach the goal),
  measured with A* for this report only; under paper-mode UCH the learner's own objective is the
  μ-scaled Chebyshev or Manhattan step cost, not the path length.
"""


def _f(x: float, digits: int = 1) -> str:
    return "—" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:,.{digits}f}"


def _ci(pair: tuple[float, float], digits: int = 1) -> str:
    mean, half = pair
    if math.isnan(mean):
        return "—"
    return _f(mean, digits) + ("" if math.isnan(half) else f" ± {_f(half, digits)}")


def _pct(x: float) -> str:
    return "—" if math.isnan(x) else f"{x:+.1f} %"


def _change(base: float, value: float) -> float:
    """``(value − base) / base`` in percent (negative: fewer episodes than a); nan where undefined."""
    return 100.0 * (value - base) / base if base and not (math.isnan(base) or math.isnan(value)) else math.nan


def _j_terms(base: tuple[float, float, float], row: tuple[float, float, float]) -> tuple[float, ...]:
    """``(η %, d %, e %, J)`` of eq. 9 (return term ``(e2 − e1)/|e1|``); nan where undefined."""
    (eta1, d1, e1), (eta2, d2, e2) = base, row
    if any(math.isnan(x) for x in (eta1, d1, e1, eta2, d2, e2)) or 0 in (eta1, d1, e1):
        return (math.nan,) * 4
    terms = (100 * (eta1 - eta2) / eta1, 100 * (d1 - d2) / d1, 100 * (e2 - e1) / abs(e1))
    return (*terms, sum(terms) / 3)


def _label(row: Row) -> str:
    if row.algo == "iql":
        return VARIANT_NAMES[row.variant] + (f" [{row.distance}]" if row.distance != "-" else " [euclidean]")
    return NAMES[row.algo] + " (re-impl.)"


def _base(rows: Sequence[Row], preset: str, m: str) -> Row | None:
    return next((r for r in rows if (r.preset, r.map, r.algo, r.variant) == (preset, m, "iql", "a")), None)


def _machine() -> list[str]:
    import numba
    import numpy

    from sb3_iql.experiments.machine import cpu_model
    from sb3_iql.utils.version import __version__

    ours = {
        "Processor": f"{cpu_model()}, {os.cpu_count()} cores",
        "RAM": "—",
        "System type": f"{platform.system()} {platform.machine()}",
        "Simulation software": f"Python {platform.python_version()}, numpy {numpy.__version__}, "
        f"numba {numba.__version__}, sb3-iql {__version__}",
    }
    out = ["| | the paper (Table 8) | this run |", "|---|---|---|"]
    out += [f"| {k} | {v} | {ours[k]} |" for k, v in paper.TABLE_8.items()]
    return out


def _presets() -> list[str]:
    from sb3_iql.iql.settings import DEFAULTS, preset_settings
    from sb3_iql.iql.variants import CONVERGING_CHANGES

    lit, conv = preset_settings("paper"), preset_settings("paper-converging")
    out = ["| setting | IQL default | `paper` | `paper-converging` |", "|---|---|---|---|"]
    for key, default in DEFAULTS.items():
        out.append(f"| `{key}` | `{default!r}` | `{lit[key]!r}` | `{conv[key]!r}` |")
    out += ["", "Each change of `paper-converging` from `paper`, and why (measured in docs/paper.md):", ""]
    out += [f"* `{key}`: {why}" for key, why in CONVERGING_CHANGES.items()]
    return out


def _tables_9_11(rows: Sequence[Row], m: str) -> list[str]:
    cols: tuple[str, ...] = ("method", "paper η / d / e", "paper d vs a", "preset", "conv.", "η", "d", "e", "d vs a")
    cols += ("greedy/opt", "optimal", "episodes run", "PACO ant steps", "s/seed")
    out = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    pa = paper.paper_row("9-11", m, "a")
    for variant, dist in TABLE_ROWS:
        ref = paper.paper_row("9-11", m, variant, dist)
        for r in (r for r in rows if (r.map, r.algo, r.variant, r.distance) == (m, "iql", variant, dist)):
            base = _base(rows, r.preset, m)
            ref_s = f"{ref[0]} / {ref[1]} / {ref[2]:,.2f}" if ref else "—"
            pd = _change(pa[1], ref[1]) if ref and pa and variant != "a" else math.nan
            od = _change(base.d[0], r.d[0]) if base is not None and variant != "a" else math.nan
            out.append(
                f"| {_label(r)} | {ref_s} | {_pct(pd)} | `{r.preset}` | {r.converged}/{r.n} | {_ci(r.eta)} | "
                f"{_ci(r.d)} | {_ci(r.e, 3)} | {_pct(od)} | {_f(r.ratio, 4)} | {r.optimal}/{r.n} | "
                f"{_f(r.episodes, 0)} | {_f(r.paco_ant_steps, 0)} | {_f(r.seconds, 2)} |"
            )
    return out


def _table_12(rows: Sequence[Row], maps: Sequence[str], presets: Sequence[str]) -> list[str]:
    cols = ["map", "distance", "paper η % / d % / e % → J"] + [f"`{p}` η % / d % / e % → J" for p in presets]
    out = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for m in maps:
        for dist in ("chebyshev", "manhattan"):
            t = [paper.TABLE_12[(dist, k)].get(m, math.nan) for k in ("eta", "d", "e")]
            cells = [f"{t[0]:.2f} / {t[1]:.2f} / {t[2]:.2f} → {sum(t) / 3:.2f}"]
            for p in presets:
                base = _base(rows, p, m)
                r = next((r for r in rows if (r.preset, r.map, r.variant, r.distance) == (p, m, "d", dist)), None)
                terms = _j_terms(base.means, r.means) if base is not None and r is not None else (math.nan,) * 4
                cells.append(" / ".join(_f(x, 2) for x in terms[:3]) + f" → {_f(terms[3], 2)}")
            out.append(f"| {m} | {dist} | " + " | ".join(cells) + " |")
    return out


def _tables_13_14(rows: Sequence[Row], m: str) -> list[str]:
    cols: tuple[str, ...] = ("method", "paper η / d / e", "paper d vs a", "preset", "conv.", "η", "d", "e")
    cols += ("d vs a", "J vs a", "greedy/opt", "optimal", "s/seed")
    out = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    pa = paper.paper_row("13-14", m, "a")
    for algo in ("a", "d", "fiql", "ppql", "dfql", "qmabc"):
        ref = paper.paper_row("13-14", m, algo)
        mine = [
            r
            for r in rows
            if r.map == m
            and ((r.algo == algo) or (r.algo == "iql" and r.variant == algo and r.distance in ("-", "chebyshev")))
        ]
        for r in mine:
            base = _base(rows, r.preset, m)
            planner = r.algo == "qmabc"
            ref_s = f"{ref[0]} / {ref[1]} / {ref[2]:,.2f}" if ref else "—"
            pd = _change(pa[1], ref[1]) if ref and pa and algo != "a" else math.nan
            od = _change(base.d[0], r.d[0]) if base is not None and algo != "a" and not planner else math.nan
            j = _j_terms(base.means, r.means)[3] if base is not None and algo != "a" and not planner else math.nan
            note = " (colony iterations)" if planner else ""
            out.append(
                f"| {_label(r)} | {ref_s} | {_pct(pd)} | `{r.preset}` | {r.converged}/{r.n} | {_ci(r.eta)}{note} | "
                f"{_ci(r.d)}{note} | {_ci(r.e, 3)} | {_pct(od)} | {_f(j, 2)} | {_f(r.ratio, 4)} | "
                f"{r.optimal}/{r.n} | {_f(r.seconds, 2)} |"
            )
    return out


def _directions(rows: Sequence[Row], presets: Sequence[str]) -> list[str]:
    """Per preset: in how many (map, row) pairs our d moves against a in the paper's direction."""
    out = []
    for p in presets:
        agree = total = missing = 0
        for r in rows:
            if r.preset != p or (r.algo == "iql" and r.variant == "a") or r.algo == "qmabc":
                continue
            table = "9-11" if r.algo == "iql" else "13-14"
            ref, ref_a = paper.paper_row(table, r.map, r.variant if r.algo == "iql" else r.algo, r.distance), None
            ref_a = paper.paper_row(table, r.map, "a")
            base = _base(rows, p, r.map)
            if ref is None or ref_a is None:
                continue
            total += 1
            if base is None or math.isnan(base.d[0]) or math.isnan(r.d[0]):
                missing += 1
                continue
            agree += (r.d[0] < base.d[0]) == (ref[1] < ref_a[1])
        out.append(
            f"* `{p}`: our d moves against a in the paper's direction in {agree} of {total} rows "
            f"the paper reports ({missing} without a d on our side: no seed, or no seed of a, converged)."
        )
    return out


def write_report(rows: Sequence[Row], path: str | Path, command: str, seconds: float, budgets: dict[str, int]) -> str:
    """Write the report to ``path`` (Markdown) and return it."""
    maps = list(dict.fromkeys(r.map for r in rows))
    presets = list(dict.fromkeys(r.preset for r in rows))
    n = max((r.n for r in rows), default=0)
    budget_s = ", ".join(f"{m} {budgets[m]:,}" for m in maps if m in budgets)
    md: list[str] = ["# Reproduction: the paper's Tables 8–14 beside ours", ""]
    md += [
        "*Adaptive Path-Planning for Autonomous Robots: A UCH-Enhanced Q-Learning Approach* (Liu, Wang, Wang,",
        'Liu; arXiv:2501.05411), re-run under `preset="paper"` (the text as literally as it allows) and',
        '`preset="paper-converging"` (the literal preset with one change, μ0 = π for 0.016). Every number',
        "below is written by the command; docs/paper.md explains each reading and discusses the results.",
        "",
        f"* Command: `{command}`",
        f"* Date: {time.strftime('%Y-%m-%d %H:%M %Z')}; wall-clock {seconds:,.0f} s; {n} seeds (0–{n - 1}) per row.",
        f"* Budget per learner (env steps): {budget_s}; every Q-learner stops at the paper's d (both presets).",
        "",
        "## Machine (Table 8)",
        "",
        *_machine(),
        "",
        "## What can be compared, and what cannot",
        "",
        COMPARABLE,
        "## The presets",
        "",
        *_presets(),
        "",
        "## Direction of the change against Q-learning",
        "",
        *_directions(rows, presets),
        "",
    ]
    for m in maps:
        md += [f"## Tables 9–11: the variants on {m}", "", *_tables_9_11(rows, m), ""]
    md += ["## Table 12: d against a, per distance", "", *_table_12(rows, maps, presets), ""]
    for m in maps:
        if any(r.map == m and r.algo != "iql" for r in rows):
            which = {"S10": "Table 13", "S20": "Table 14"}.get(m, "not in the paper")
            md += [f"## The literature baselines on {m} ({which})", "", *_tables_13_14(rows, m), ""]
    text = "\n".join(md)
    atomic_write(path, text, parents=True)
    return text


__all__: list[Any] = ["write_report"]
