"""The tables of benchmarks/changing_maps.py: per map, schedule and learner, over seeds (numpy only).

A change's recovery is the episodes, env steps, planning backups and seconds from the change until
the greedy path is optimal for the new map and stays so; ``doors`` sums its three changes (a seed
recovers only if it recovers from every one). The targets are those of the issues that asked for them.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from sb3_iql.changing.schedules import SCHEDULES
from sb3_iql.experiments.machine import machine_summary

#: IQL told recovers in >= 95 % of seeds, in <= 20 % of scratch's and <= 50 % of QL's steps
TARGETS = {"recovered": 0.95, "vs_scratch": 0.2, "vs_ql": 0.5}
#: with planning, told, from a wall across the path: <= 10 % of QL continuing, <= 20 % of its own scratch
PLANNING_TARGETS = {"vs_ql": 0.1, "vs_scratch": 0.2}
#: the noticed learners with re-opening find the opening in >= 95 % of seeds
REOPEN_TARGET = 0.95


def _total(changes: list[dict[str, Any]], key: str) -> float:
    values = [c.get(key) for c in changes]
    return math.inf if any(v is None for v in values) else float(sum(values))


def _ratio(a: float, b: float) -> float:
    return a / b if math.isfinite(a) and math.isfinite(b) and b > 0 else math.inf


def summarise(records: list[dict[str, Any]], learners: tuple[str, ...]) -> list[dict[str, Any]]:
    """One row per (map, schedule): every learner's recoveries, medians over seeds, and the targets."""
    rows = []
    maps = list(dict.fromkeys(r["map"] for r in records))
    for m in maps:
        recs = [r for r in records if r["map"] == m]
        for sname in SCHEDULES:
            row: dict[str, Any] = {"map": m, "schedule": sname, "n": len(recs)}
            for label in learners:
                per_seed = [r["schedules"][sname][label] for r in recs]
                steps = [_total(c, "steps") for c in per_seed]
                row[label] = {
                    "first": float(np.median([_total(c, "first_optimal_episode") for c in per_seed])),
                    "recovered": sum(math.isfinite(s) for s in steps),
                    "episodes": float(np.median([_total(c, "episodes") for c in per_seed])),
                    "steps": float(np.median(steps)),
                    "backups": float(np.median([_total(c, "backups") for c in per_seed])),
                    "seconds": float(np.median([_total(c, "seconds") for c in per_seed])),
                }
            row["astar_seconds"] = float(
                np.median([sum(c["astar_seconds"] for c in r["schedules"][sname]["IQL scratch"]) for r in recs])
            )
            told = row["IQL told"]["steps"]
            row["vs_scratch"] = _ratio(told, row["IQL scratch"]["steps"])
            row["vs_ql"] = _ratio(told, row["QL continuing"]["steps"])
            row["pass"] = {
                "recovered": row["IQL told"]["recovered"] >= TARGETS["recovered"] * len(recs),
                "vs_scratch": row["vs_scratch"] <= TARGETS["vs_scratch"],
                "vs_ql": row["vs_ql"] <= TARGETS["vs_ql"],
            }
            if "IQL+P told" in learners:
                planned = row["IQL+P told"]["steps"]
                row["planning"] = {
                    "vs_ql": _ratio(planned, row["QL continuing"]["steps"]),
                    "vs_scratch": _ratio(planned, row["IQL+P scratch"]["steps"]),
                }
            rows.append(row)
    return rows


def phase0_rows(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Phase 0 (the static base map) per map and learner: the re-opening rule's cost where nothing changes."""
    out = []
    for m in dict.fromkeys(r["map"] for r in records):
        recs = [r for r in records if r["map"] == m]
        for algo in recs[0]["phase0"]:
            runs = [r["phase0"][algo] for r in recs]
            to_opt = [math.inf if x["to_optimum"] is None else x["to_optimum"][1] for x in runs]
            out.append(
                {
                    "map": m,
                    "learner": algo,
                    "n": len(runs),
                    "optimal": sum(math.isfinite(t) for t in to_opt),
                    "steps_to_optimum": float(np.median(to_opt)),
                    "steps": float(np.median([x["steps"] for x in runs])),
                    "backups": float(np.median([x.get("backups", 0) for x in runs])),
                    "rounds": float(np.median([x.get("rounds", 0) for x in runs])),
                    "seconds": float(np.median([x["seconds"] for x in runs])),
                }
            )
    return out


def _fmt(x: float, digits: int = 0) -> str:
    if not math.isfinite(x):
        return "∞"
    return f"{x:,.{digits}f}"


def _mark(ok: bool) -> str:
    return "✓" if ok else "✗"


def markdown(
    rows: list[dict[str, Any]], learners: tuple[str, ...], command: str, seconds: float, phase0: list[dict[str, Any]]
) -> str:
    lines = [
        f"Machine: {machine_summary()} UTC. Command: `{command}` ({seconds / 60:.1f} min).",
        "",
        "Per map and schedule, over seeds: how many recover (reach the new optimum and stay on it), and the "
        "median episodes, env steps, planning backups and seconds from the change (∞: over half the seeds do "
        "not recover); first optimal: the median episode after which the greedy path was optimal for the "
        "first time, even if it left it again (0: right after the change). doors: the three changes summed. "
        "A*: one search on the new map(s).",
        "",
        "| map | schedule | learner | recovered | episodes | env steps | backups | seconds | first optimal (episode) |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        for label in learners:
            x = r[label]
            lines.append(
                f"| {r['map']} | {r['schedule']} | {label} | {x['recovered']}/{r['n']} | {_fmt(x['episodes'])} | "
                f"{_fmt(x['steps'])} | {_fmt(x['backups'])} | {_fmt(x['seconds'], 3)} | {_fmt(x['first'])} |"
            )
        lines.append(f"| {r['map']} | {r['schedule']} | A* re-plan | | | | | {r['astar_seconds']:.4f} | |")
    lines += [
        "",
        "Targets for IQL told (recovered ≥ 95 % of seeds; env steps ≤ 20 % of scratch, ≤ 50 % of QL continuing):",
        "",
        "| map | schedule | recovered | told / scratch | told / QL continuing |",
        "|---|---|---:|---:|---:|",
    ]
    for r in rows:
        ok = {k: _mark(v) for k, v in r["pass"].items()}
        vs_ql = "QL does not recover" if not math.isfinite(r["QL continuing"]["steps"]) else _fmt(r["vs_ql"], 2)
        lines.append(
            f"| {r['map']} | {r['schedule']} | {r['IQL told']['recovered']}/{r['n']} {ok['recovered']} | "
            f"{_fmt(r['vs_scratch'], 2)} {ok['vs_scratch']} | {vs_ql} {ok['vs_ql']} |"
        )
    if rows and "planning" in rows[0]:
        lines += [
            "",
            "Targets with planning (block-path: IQL+P told's env steps ≤ 10 % of QL continuing's and ≤ 20 % of "
            "IQL+P scratch's; open-shortcut: the noticed learners with re-opening recover in ≥ 95 % of seeds):",
            "",
            "| map | schedule | IQL+P told / QL continuing | IQL+P told / IQL+P scratch | IQL reopen | IQL+P reopen |",
            "|---|---|---:|---:|---:|---:|",
        ]
        for r in rows:
            p = r["planning"]
            tgt = r["schedule"] == "block-path"
            shortcut = r["schedule"] == "open-shortcut"
            cells = [
                f"{_fmt(p['vs_ql'], 3)} {_mark(p['vs_ql'] <= PLANNING_TARGETS['vs_ql']) if tgt else ''}",
                f"{_fmt(p['vs_scratch'], 3)} {_mark(p['vs_scratch'] <= PLANNING_TARGETS['vs_scratch']) if tgt else ''}",
            ]
            for label in ("IQL reopen", "IQL+P reopen"):
                got = r[label]["recovered"]
                mark = _mark(got >= REOPEN_TARGET * r["n"]) if shortcut else ""
                cells.append(f"{got}/{r['n']} {mark}")
            lines.append(f"| {r['map']} | {r['schedule']} | " + " | ".join(cells) + " |")
    if phase0:
        lines += [
            "",
            "Phase 0, the static base map (medians): the re-opening rule's cost where nothing changes is the "
            "difference between a learner and the same learner with `reopen`.",
            "",
            "| map | learner | optimal at the end | env steps to the optimum | env steps to settled | backups "
            "| re-opening rounds | seconds |",
            "|---|---|---:|---:|---:|---:|---:|---:|",
        ]
        for p0 in phase0:
            lines.append(
                f"| {p0['map']} | {p0['learner']} | {p0['optimal']}/{p0['n']} | {_fmt(p0['steps_to_optimum'])} | "
                f"{_fmt(p0['steps'])} | {_fmt(p0['backups'])} | {_fmt(p0['rounds'])} | {_fmt(p0['seconds'], 3)} |"
            )
    return "\n".join(lines) + "\n"


BEGIN, END = "<!-- results -->", "<!-- /results -->"


def write_markdown(path: Path, text: str) -> None:
    """``text`` between the results markers of ``path``, or as the whole file."""
    old = path.read_text() if path.is_file() else ""
    if BEGIN in old and END in old:
        head, rest = old.split(BEGIN, 1)
        text = f"{head}{BEGIN}\n{text}{END}{rest.split(END, 1)[1]}"
    path.write_text(text)
