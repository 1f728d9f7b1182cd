"""What makes IQL fast, part by part: the ablation of docs/variants.md on the maps of scaling.py.

    python benchmarks/ablation.py [--seeds 20] [--big-seeds 10] [--maps S10,S20,...] \
        [--parts a,bound,path,b,colony,d,d-paper-uch] [--markdown out.md] [--json out.json]

The parts are :data:`sb3_iql.iql.variants.ABLATION`: plain Q-learning (a), the octile bound alone
with no PACO run (``warm_start="bound"``), PACO's path alone on a flat table (``mapping="path"``),
bound + PACO (variant b), the colony-tightened bound + PACO (``mapping="colony"``), + potential UCH
(variant d, IQL's default) and PACO + the paper's UCH. Each learner runs as in scaling.py
(:func:`scaling.run_one`: one seed, one thread, the settled rule or the budget, then the timed re-run
to its time to the optimum, PACO included). The ``held-out`` maps (mazes and rooms of seeds that no
other benchmark uses) test the colony bound on maps where the octile bound is weak.
Benchmarks are not tests: this prints a table and writes the Markdown.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from scaling import MAPS, _fmt, run_one, summarise

from sb3_iql.experiments.machine import machine_summary
from sb3_iql.grid.mapgen import maze, rooms
from sb3_iql.iql.variants import ABLATION, variant_kwargs

HELD_OUT = {
    "maze-41 (held out)": (lambda s: maze(41, seed=41_900 + s), True),
    "maze-101 (held out)": (lambda s: maze(101, seed=101_900 + s), True),
    "rooms-100 (held out)": (lambda s: rooms(100, seed=100_900 + s), True),
}
ALL_MAPS = {**MAPS, **HELD_OUT}


def markdown(rows: list[dict[str, Any]], parts: list[str], command: str, elapsed: float) -> str:
    out = [
        f"Machine: {machine_summary()}. Command: `{command}` ({elapsed / 60:.1f} min). "
        "Medians over seeds; one learner per core-thread (`n_jobs=1`); ratios within this run.",
        "",
        "| map | seeds | part | settled at (episode) | optimal at the end | false stops | steps to optimum | "
        "steps / bound's | seconds to optimum | PACO ant steps | PACO s |",
        "|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        ref = r.get("bound", {}).get("tto_steps", float("nan"))
        for part in parts:
            s = r[part]
            tto = _fmt(s["tto_steps"]) if s["reached"] == s["n"] else f"{s['reached']}/{s['n']} reached"
            ratio = s["tto_steps"] / ref if ref and s["reached"] == s["n"] else float("nan")
            out.append(
                f"| {r['map']} | {r['seeds']} | {part} | {_fmt(s['settled'])} | {s['optimal']}/{s['n']} | "
                f"{s['false_stops']}/{s['stopped']} | {tto} | {_fmt(ratio, 3)} | {_fmt(s['tto_seconds'], 3)} | "
                f"{_fmt(s['paco_ant_steps'])} | {_fmt(s['paco_seconds'], 3)} |"
            )
    out += ["", *summary(rows, parts)]
    same = [r["b_equals_d"] for r in rows if "b_equals_d" in r]
    if same:
        total = sum(n for _, n in same)
        out += ["", f"b and d: the same env steps to the settled stop in {sum(k for k, _ in same)} of {total} runs."]
    return "\n".join(out) + "\n"


def summary(rows: list[dict[str, Any]], parts: list[str]) -> list[str]:
    """One line per map: each part's median env steps to the optimum, and the ratios that say which
    part buys what (b / bound: what PACO adds to the bound; colony / bound, also with PACO's ant
    steps counted as steps)."""

    def tto(r: dict[str, Any], part: str) -> float:
        s = r.get(part)
        return float(s["tto_steps"]) if s and s["reached"] == s["n"] else float("nan")

    out = [
        'Env steps to the optimum (medians; "n/N": reached in n of N seeds):',
        "",
        "| map | " + " | ".join(parts) + " | b / bound | colony / bound | colony + ant steps / bound |",
        "|---|" + "---:|" * (len(parts) + 3),
    ]
    for r in rows:
        cells = [_fmt(tto(r, p)) if r[p]["reached"] == r[p]["n"] else f"{r[p]['reached']}/{r[p]['n']}" for p in parts]
        bound = tto(r, "bound")
        ants = float(r["colony"]["paco_ant_steps"]) if "colony" in r else float("nan")
        nan = float("nan")
        ratios = (
            [tto(r, "b") / bound, tto(r, "colony") / bound, (tto(r, "colony") + ants) / bound] if bound else [nan] * 3
        )
        out.append(f"| {r['map']} | " + " | ".join(cells) + " | " + " | ".join(_fmt(x, 3) for x in ratios) + " |")
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--big-seeds", type=int, default=10, help="seeds on the 256×256 maps")
    parser.add_argument("--maps", default=",".join(ALL_MAPS))
    parser.add_argument("--parts", default=",".join(ABLATION))
    parser.add_argument("--markdown", default=None)
    parser.add_argument("--json", default=None, help="write every learner's record here")
    parser.add_argument("--from-json", default=None, help="only write the Markdown of an earlier --json")
    args = parser.parse_args(argv)
    if args.from_json:
        saved = json.loads(Path(args.from_json).read_text())
        done = [p for p in ABLATION if p in saved["rows"][0]]
        text = markdown(saved["rows"], done, saved["command"], saved.get("elapsed", float("nan")))
        print(text)
        if args.markdown:
            Path(args.markdown).write_text(text)
        return
    names = [m for m in args.maps.split(",") if m]
    parts = [p for p in args.parts.split(",") if p]
    for name in names:
        if name not in ALL_MAPS:
            parser.error(f"unknown map {name!r}; valid: {', '.join(ALL_MAPS)}")
    for part in parts:
        if part not in ABLATION:
            parser.error(f"unknown part {part!r}; valid: {', '.join(ABLATION)}")
    command = "python benchmarks/ablation.py " + " ".join(argv if argv is not None else sys.argv[1:])
    t0 = time.perf_counter()
    rows: list[dict[str, Any]] = []
    records: dict[str, Any] = {}
    for name in names:
        make, seeded = ALL_MAPS[name]
        n_seeds = args.big_seeds if "256" in name else args.seeds
        maps = [make(s) for s in range(n_seeds)] if seeded else [make(0)] * n_seeds
        row: dict[str, Any] = {"map": name, "free": float(np.mean([m.free_cells for m in maps]))}
        row["seeds"] = n_seeds
        for part in parts:
            recs = [run_one(m, s, variant_kwargs(part)) for s, m in enumerate(maps)]
            records[f"{name}/{part}"] = recs
            row[part] = s = summarise(recs)
            print(
                f"{name:20s} {part:12s} settled {_fmt(s['settled'])} optimal {s['optimal']}/{s['n']} "
                f"tto {_fmt(s['tto_steps'])} steps {_fmt(s['tto_seconds'], 3)} s  "
                f"PACO {_fmt(s['paco_ant_steps'])} ant steps {_fmt(s['paco_seconds'], 3)} s",
                flush=True,
            )
        if "b" in parts and "d" in parts:
            pairs = zip(records[f"{name}/b"], records[f"{name}/d"], strict=True)
            row["b_equals_d"] = (sum(b["steps"] == d["steps"] for b, d in pairs), n_seeds)
        rows.append(row)
        write(args, rows, records, parts, command, time.perf_counter() - t0)  # after every map: a partial run shows
    print(markdown(rows, parts, command, time.perf_counter() - t0))


def write(
    args: argparse.Namespace,
    rows: list[dict[str, Any]],
    records: dict[str, Any],
    parts: list[str],
    command: str,
    elapsed: float,
) -> None:
    """Write the Markdown and the JSON of the maps done so far."""
    if args.markdown:
        Path(args.markdown).write_text(markdown(rows, parts, command, elapsed))
    if args.json:
        Path(args.json).write_text(
            json.dumps(
                {"command": command, "elapsed": elapsed, "rows": rows, "records": records}, indent=1, default=str
            )
        )


if __name__ == "__main__":
    main()
