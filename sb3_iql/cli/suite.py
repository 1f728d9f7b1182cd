"""``sb3-iql suite``: every query of a map's ``.scen`` file (or N seeded queries) trained to its certified
optimum, fresh per query or with the map carried (docs/suites.md).

sb3-iql suite --scen tests/data/movingai/random-32-32-10-random-1.scen --carry --fresh
sb3-iql suite tests/data/movingai/Paris_1_256.map --queries 100 --carry --out results-paris
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

from rich.console import Console
from rich.table import Table
from rich.text import Text

from sb3_iql.cli.arguments import budget, indices, learner_options, non_negative_int, positive_int, seed, seed_count
from sb3_iql.utils.outputs import check_output_dir, check_output_file


def add_parser(sub: Any) -> None:
    """The ``suite`` subcommand of ``sub`` (the parser's subparsers)."""
    p = sub.add_parser("suite", help="a map's .scen queries (or N seeded ones), fresh and carried: docs/suites.md")
    p.add_argument("map_file", nargs="?", default=None, metavar="MAP", help="the map file (or --map)")
    p.add_argument("--map", default=None, metavar="FILE", help="the map file (default: the one --scen's rows name)")
    p.add_argument("--scen", default=None, metavar="FILE", help="a MovingAI .scen: its rows are the queries")
    p.add_argument("--queries", type=seed_count, default=None, metavar="N", help="no --scen: N seeded queries (100)")
    p.add_argument("--query-seed", type=seed, default=0, help="the seed of the seeded queries (0)")
    p.add_argument(
        "--index", "--scen-index", type=indices, default=None, metavar="K,...", help="0-based queries: 0,3,5-7"
    )
    p.add_argument("--buckets", type=indices, default=None, metavar="B,...", help="MovingAI buckets: 0,3,5-7")
    p.add_argument("--sample", type=positive_int, default=None, metavar="N", help="a seeded sample of N of them")
    p.add_argument("--sample-seed", type=seed, default=0, help="the sample's seed (0)")
    p.add_argument("--carry", action="store_true", help="one learner for the whole suite, the map carried (set_env)")
    p.add_argument("--fresh", action="store_true", help="a new learner per query (the default without --carry)")
    learner = p.add_argument_group("the learner (as sb3-iql train)")
    learner.add_argument("--algo", choices=("iql", "ql"), default="iql", help="ql: plain Q-learning (variant a)")
    learner_options(learner, variant="default")  # the learner whose map knowledge carries
    learner.add_argument("--timesteps", type=budget, default=None, help="each query's cap (default: learn()'s own)")
    learner.add_argument("--load", default=None, metavar="MODEL.zip", help="a saved model every learner starts from")
    p.add_argument("--out", default="results-suite", help="queries.jsonl, models/, suite-NAME.csv/.md (resumes)")
    p.add_argument("--figure", default=None, metavar="PNG", help="the figure (default OUT/suite-NAME.png)")
    p.add_argument("--no-figure", action="store_true", help="no figure (matplotlib not needed)")
    p.add_argument(
        "--checkpoint-every", type=positive_int, default=None, metavar="N",
        help="a carried learner's checkpoint every N queries (default: by cost, at most a tenth of the time)",
    )  # fmt: skip
    p.add_argument("--no-progress", action="store_true", help="no progress bar (a line per query without a terminal)")
    p.add_argument("--max-queries", type=non_negative_int, default=None, help=argparse.SUPPRESS)
    p.set_defaults(func=cmd_suite)


def _modes(args: argparse.Namespace) -> tuple[str, ...]:
    return ("carried",) * args.carry + ("fresh",) * (args.fresh or not args.carry)


def _line(row: dict[str, Any], done: int, total: int) -> str:
    where = f"row {row['query']} (line {row['line']})" if row["line"] is not None else f"query {row['query']}"
    what = "ok" if row["ok"] else f"ERROR: {row['error']}"
    if row["env_steps"] is None:
        return f"{row['mode']} {done}/{total} {where}: {what}"
    return f"{row['mode']} {done}/{total} {where}: {row['env_steps']:,} env steps, {row['seconds']:.3f} s, {what}"


def _print_summary(console: Console, title: str, report: dict[str, Any]) -> None:
    from sb3_iql.experiments.suite.report import COLUMNS, half_line, table_rows

    table = Table(title=Text(title))
    for head, _, _ in COLUMNS:
        table.add_column(head, justify="left" if head in ("mode", "buckets") else "right")
    for cells in table_rows(report["summary"]):
        table.add_row(*map(Text, cells))
    console.print(table)
    console.print(half_line(report["last_half"]), markup=False)


def _check_outputs(args: argparse.Namespace) -> None:
    check_output_dir(args.out, "--out")
    if args.figure is not None:
        check_output_file(args.figure, "--figure", ".png")
    if not args.no_figure:
        from sb3_iql.experiments.plots import _plt

        _plt()  # the plots extra: a one-line error before any work, not after the suite


def cmd_suite(args: argparse.Namespace) -> int:
    """Run the suite; exit code 0 if every row of it is ok, 1 if any is an error row."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from sb3_iql.experiments.machine import machine_summary
    from sb3_iql.experiments.suite import Learner, load_suite, run_suite, suite_rows
    from sb3_iql.experiments.suite.records import SuiteStore, row_ids
    from sb3_iql.experiments.suite.report import figure, write_reports

    if args.map is not None and args.map_file is not None:
        raise ValueError("give the map as MAP or --map FILE, not both")
    try:
        _check_outputs(args)
    except ImportError as exc:
        raise ValueError(f"{exc}, or pass --no-figure") from None
    learner = Learner(
        args.algo, args.variant, args.distance, args.preset, args.seed, args.timesteps, args.stop_rule, args.load
    )
    suite = load_suite(
        args.map or args.map_file, args.scen, args.queries, args.query_seed, args.index, args.buckets, args.sample,
        args.sample_seed,
    )  # fmt: skip
    tty = sys.stdout.isatty()
    console = Console(width=None if tty else 150)
    err = Console(stderr=True, width=None if sys.stderr.isatty() else 400)
    for q in suite.queries:
        if q.problem:
            err.print(f"warning: {q.problem}; the row is skipped (an error row)", markup=False, highlight=False)
    modes = _modes(args)
    store = SuiteStore(args.out)
    todo = sum(rid not in store.records for m in modes for rid, _ in row_ids(suite, learner, m))
    title = f"{suite.name}: {len(suite.queries)} queries ({', '.join(modes)})"
    console.print(f"{title}; {todo} to run → {args.out}", markup=False)
    t0, done = time.perf_counter(), [0]
    cols = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    with Progress(*cols, console=console, disable=not tty or args.no_progress) as progress:
        task = progress.add_task(suite.name, total=todo)

        def on_row(row: dict[str, Any]) -> None:
            done[0] += 1
            progress.advance(task)
            if not tty and not args.no_progress:
                console.print(_line(row, done[0], todo), markup=False, highlight=False)

        def on_note(text: str) -> None:
            err.print(text, markup=False, highlight=False)

        run_suite(suite, learner, store, modes, on_row, on_note, args.max_queries, args.checkpoint_every)
    seconds = time.perf_counter() - t0
    rows = {m: suite_rows(suite, learner, store, m) for m in ("carried", "fresh")}
    rows = {m: r for m, r in rows.items() if r}
    header = f"{title} · {machine_summary()}"
    report = write_reports(suite.name, rows, len(suite.queries), args.out, header)
    _print_summary(console, title, report)
    paths = [report["csv"], report["md"]]
    if not args.no_figure:
        paths.append(figure(rows, args.figure or store.out / f"suite-{suite.name}.png", title))
    console.print(f"{done[0]} queries run in {seconds:.1f} s → {', '.join(map(str, paths))}", markup=False)
    bad = sum(not r["ok"] for rs in rows.values() for r in rs)
    if bad:
        err.print(f"sb3-iql suite: {bad} error row(s): see the error column of {report['csv']}", markup=False)
    return 1 if bad else 0
