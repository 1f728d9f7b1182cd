"""A suite's reports, rebuilt from its stored rows: the per-bucket summary, the CSV, the figure.

* ``OUT/suite-NAME.csv``: one line per row (query and mode), :data:`CSV_FIELDS` (docs/suites.md);
* ``OUT/suite-NAME.md``: the per-bucket summary of each mode and the last-half comparison, as Markdown;
* ``OUT/suite-NAME.png`` (or ``--figure``): env steps per query along the suite, carried against fresh,
  and the wall-clock summed along it (matplotlib, the ``plots`` extra).

Buckets are MovingAI's (``floor(optimal length / 4)``); a suite of more than :data:`MAX_GROUPS` buckets
shows them in ranges of equal width. Medians are over the rows that ran (not the rows a scenario check
refused).
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import Any

import numpy as np

from sb3_iql.experiments.suite.records import MODES
from sb3_iql.utils.outputs import atomic_write

#: the columns of ``suite-NAME.csv``
CSV_FIELDS = (
    "suite", "mode", "position", "query", "line", "bucket", "start_row", "start_col", "goal_row", "goal_col",
    "scen_optimal", "astar_length", "greedy_length", "ok", "error", "env_steps", "backups", "expansions",
    "episodes", "seconds", "settings_id",
)  # fmt: skip
#: the most bucket rows a summary shows per mode (more buckets: ranges of them)
MAX_GROUPS = 12

Rows = dict[str, list[dict[str, Any]]]  # mode → its rows, in run order


def csv_text(rows: Rows) -> str:
    """The CSV of every row, carried first, each mode in run order."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, CSV_FIELDS, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    for mode in MODES:
        for r in rows.get(mode, []):
            cells = {"start_row": r["start"][0], "start_col": r["start"][1]}
            cells |= {"goal_row": r["goal"][0], "goal_col": r["goal"][1]}
            writer.writerow(r | cells)
    return buf.getvalue()


def _ran(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [r for r in rows if r["env_steps"] is not None]


def _median(values: list[float]) -> float | None:
    return float(np.median(values)) if values else None


def _group_width(rows: Rows) -> int:
    buckets = [r["bucket"] for rs in rows.values() for r in rs]
    if not buckets:
        return 1
    return max(1, math.ceil((max(buckets) - min(buckets) + 1) / MAX_GROUPS))


def _stats(rows: list[dict[str, Any]]) -> dict[str, Any]:
    ran = _ran(rows)
    ok = sum(r["ok"] for r in rows)
    return {
        "queries": len(rows), "optimal": ok, "errors": len(rows) - ok,
        "optimal_share": ok / len(rows) if rows else None,
        "median_env_steps": _median([r["env_steps"] for r in ran]),
        "median_backups": _median([r["backups"] for r in ran]),
        "seconds": float(sum(r["seconds"] for r in rows)),
        "median_seconds": _median([r["seconds"] for r in ran]),
    }  # fmt: skip


def summary(rows: Rows) -> list[dict[str, Any]]:
    """Per mode: one row per bucket (or range of buckets), then ``all``."""
    width = _group_width(rows)
    out = []
    for mode in MODES:
        mine = rows.get(mode, [])
        groups: dict[int, list[dict[str, Any]]] = {}
        for r in mine:
            groups.setdefault(r["bucket"] // width, []).append(r)
        for g in sorted(groups):
            label = str(g) if width == 1 else f"{g * width}-{g * width + width - 1}"
            out.append({"mode": mode, "buckets": label, **_stats(groups[g])})
        if mine:
            out.append({"mode": mode, "buckets": "all", **_stats(mine)})
    return out


def last_half(rows: Rows, n_queries: int) -> dict[str, Any]:
    """The median env steps per query over the suite's last half (positions ``n // 2`` on), carried against
    fresh. Fresh's median is over the same queries where it ran them, else over all its rows (a fresh
    learner's cost does not depend on where its query stands in the suite)."""
    half = n_queries // 2
    carried = _ran([r for r in rows.get("carried", []) if r["position"] >= half])
    fresh_all = _ran(rows.get("fresh", []))
    asked = {r["query"] for r in carried}
    fresh = [r for r in fresh_all if r["query"] in asked] or fresh_all
    c, f = _median([r["env_steps"] for r in carried]), _median([r["env_steps"] for r in fresh])
    return {
        "from_position": half, "carried_queries": len(carried), "carried_median": c, "fresh_queries": len(fresh),
        "fresh_same_queries": bool(asked & {r["query"] for r in fresh_all}), "fresh_median": f,
        "ratio": c / f if c is not None and f else None,
    }  # fmt: skip


def _fmt(value: Any, digits: int = 1) -> str:
    if value is None:
        return "—"
    if isinstance(value, float):
        return f"{value:,.{digits}f}"
    return f"{value:,}" if isinstance(value, int) else str(value)


#: the summary's columns: (heading, field, digits)
COLUMNS = (
    ("mode", "mode", 0), ("buckets", "buckets", 0), ("queries", "queries", 0), ("optimal", "optimal_share", 3),
    ("errors", "errors", 0), ("median env steps", "median_env_steps", 1), ("median backups", "median_backups", 0),
    ("wall-clock s", "seconds", 3), ("median s/query", "median_seconds", 4),
)  # fmt: skip


def table_rows(rows: list[dict[str, Any]]) -> list[list[str]]:
    """The summary's cells as text (:data:`COLUMNS`)."""
    return [[_fmt(r[field], digits) for _, field, digits in COLUMNS] for r in rows]


def half_line(half: dict[str, Any]) -> str:
    """The last-half comparison as one sentence."""
    if half["carried_median"] is None or half["fresh_median"] is None:
        return "last half: needs carried and fresh rows"
    where = "the same queries" if half["fresh_same_queries"] else "all its queries"
    return (
        f"last half (positions {half['from_position']} on): median env steps carried {half['carried_median']:,.1f} "
        f"over {half['carried_queries']} queries, fresh {half['fresh_median']:,.1f} over {half['fresh_queries']} "
        f"({where}); carried/fresh = {half['ratio']:.4f}"
    )


def markdown(title: str, rows: list[dict[str, Any]], half: dict[str, Any]) -> str:
    heads = [h for h, _, _ in COLUMNS]
    lines = [f"## {title}", "", "| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    lines += ["| " + " | ".join(cells) + " |" for cells in table_rows(rows)]
    return "\n".join([*lines, "", half_line(half), ""])


def figure(rows: Rows, path: str | Path, title: str) -> Path:
    """Env steps per query along the suite (log scale) and the wall-clock summed along it, carried against
    fresh (the ``plots`` extra: a one-line ``ImportError`` without it)."""
    from sb3_iql.experiments.plots import _plt

    plt = _plt()
    fig, (steps, clock) = plt.subplots(1, 2, figsize=(11, 4))
    colour = {"carried": "tab:blue", "fresh": "tab:orange"}
    for mode in MODES:
        ran = _ran(rows.get(mode, []))
        if not ran:
            continue
        x = [r["position"] for r in ran]
        y = [max(1, r["env_steps"]) for r in ran]
        if mode == "fresh":
            steps.scatter(x, y, s=12, color=colour[mode], label=f"fresh ({len(ran)})", zorder=3)
        else:
            steps.plot(x, y, label=f"carried ({len(ran)})", color=colour[mode], marker=".", ms=4, lw=0.8)
        every = rows[mode]
        seconds = np.cumsum([r["seconds"] for r in every])
        clock.plot([r["position"] for r in every], seconds, label=mode, color=colour[mode], lw=1.5)
    steps.set(yscale="log", xlabel="query (position in the suite)", ylabel="env steps to the certified optimum")
    clock.set(xlabel="query (position in the suite)", ylabel="wall-clock, summed (s)")
    for ax in (steps, clock):
        ax.grid(alpha=0.3)
        ax.legend()
    fig.suptitle(title)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return atomic_write(path, buf.getvalue(), parents=True)


def write_reports(name: str, rows: Rows, n_queries: int, out: str | Path, title: str) -> dict[str, Any]:
    """``suite-NAME.csv`` and ``suite-NAME.md`` in ``out``; the summary rows and the last-half comparison."""
    out = Path(out)
    table, half = summary(rows), last_half(rows, n_queries)
    atomic_write(out / f"suite-{name}.csv", csv_text(rows))
    atomic_write(out / f"suite-{name}.md", markdown(title, table, half))
    return {"summary": table, "last_half": half, "csv": out / f"suite-{name}.csv", "md": out / f"suite-{name}.md"}
