"""Running a suite: one learner per query (fresh) or one learner moved from query to query (carried).

Per query the learner trains until its stopping rule holds
(:class:`~sb3_iql.common.callbacks.StopTrainingOnConvergence`: for IQL's defaults the settled rule, one greedy
check that certifies the path optimal), then plays its greedy path once. The row records the env steps,
planning backups and expansions of that ``learn``, the settled episode, the greedy length against the
reference (the scenario's optimal length, or A*'s for a seeded query), and the wall-clock of the learner's
part: env, model (``IQL(...)``, or ``set_env`` of the carried one) and ``learn`` — not the greedy play, A*,
the store or a checkpoint.

A suite resumes: rows already in the store are not run again. A carried learner's state survives a kill
in its **checkpoints** (``OUT/models/``, :meth:`IQL.save <sb3_iql.IQL.save>`, whole or absent): a resumed
suite loads the latest one and **replays** the queries between it and the first missing row — the same
learner on the same queries, so the same rows, which are checked against the stored ones and not stored
again — then goes on. How often: ``checkpoint_every`` queries, or (None) once the learning since the last
checkpoint has taken ten times as long as writing one (a replay after a kill then costs at most that).
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from sb3_iql.experiments.suite.queries import CONNECTIVITY, TOLERANCE, Suite, SuiteQuery
from sb3_iql.experiments.suite.records import MODES, RESULTS, ROW_FIELDS, Learner, SuiteStore, row_ids

#: a checkpoint is written once the learning since the last one took this many times its writing
CHECKPOINT_RATIO = 10.0

Row = dict[str, Any]
Note = Callable[[str], None]
_WARMED: set[str] = set()


def warm_up(learner: Learner) -> float:
    """Load the kernels a learner runs (compiled, or read from numba's cache) once per process, on a 4×4
    map, carried to a second goal, so that no row's seconds include it; the seconds it took (0 once done)."""
    from sb3_iql.envs import as_grid_env
    from sb3_iql.grid.maps import GridMap
    from sb3_iql.iql import IQL

    key = repr(learner.kwargs())
    if key in _WARMED:
        return 0.0
    t0 = time.perf_counter()
    grid = np.zeros((4, 4), dtype=np.uint8)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = IQL(as_grid_env(GridMap(grid, (0, 0), (3, 3))), **learner.kwargs()).learn()
        model.set_env(as_grid_env(GridMap(grid, (3, 0), (0, 3))))
        model.learn()
    _WARMED.add(key)
    return time.perf_counter() - t0


def greedy_length(model: Any, gm: Any) -> float | None:
    """The length of ``model``'s deterministic path (``model.predict``) from ``gm``'s start to its goal on the
    env's moves (:func:`~sb3_iql.grid.moves.transition_tables`, shared by every query of the map), None if it
    bumps into a wall or comes back to a cell (a deterministic policy would repeat either forever).

    The same path as :func:`~sb3_iql.common.callbacks.greedy_rollout` on a new ``GridEnv``, without the env's
    per-step look-up table, whose building costs seconds per query on a 256² map."""
    from sb3_iql.grid.moves import transition_tables

    tables = transition_tables(gm.grid, CONNECTIVITY)
    state, goal, length, seen = gm.to_state(gm.start), gm.to_state(gm.goal), 0.0, set()
    while state != goal:
        if state in seen:
            return None
        seen.add(state)
        action = int(model.predict(np.asarray(state), deterministic=True)[0])
        if tables.blocked[state, action]:
            return None
        length += float(tables.cost[state, action])
        state = int(tables.next_state[state, action])
    return length


def learn_query(model: Any, suite: Suite, query: SuiteQuery, learner: Learner) -> tuple[Any, dict[str, Any]]:
    """Train on ``query``: a new model if ``model`` is None (``learner.load``'s, or a new ``IQL``), else
    ``model`` moved to it (``set_env``); the model and the row's measured fields (warnings in ``notes``)."""
    from sb3_iql.common.callbacks import StopTrainingOnConvergence
    from sb3_iql.envs import as_grid_env
    from sb3_iql.iql import IQL

    gm = suite.grid_map(query)
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = as_grid_env(gm)
        if model is not None:
            model.set_env(env)
        elif learner.load is not None:
            model = IQL.load(learner.load, env=env)
        else:
            model = IQL(env, **learner.kwargs())
        backups, expansions = model.planning_backups, model.planning_expansions
        stop = StopTrainingOnConvergence(rule=learner.stop_rule)
        model.learn(learner.timesteps, callback=stop)
    seconds = time.perf_counter() - t0
    length = greedy_length(model, gm)
    out = {"env_steps": int(model.num_timesteps), "backups": model.planning_backups - backups}
    out |= {"expansions": model.planning_expansions - expansions, "episodes": stop.stopped_episode}
    out |= {"settled": stop.stopped_episode is not None, "greedy_success": length is not None}
    out |= {"greedy_length": length, "seconds": seconds}
    out["notes"] = list(dict.fromkeys(str(w.message).splitlines()[0] for w in caught))
    out["rule"] = stop.rule_for(model)
    return model, out


def _error(query: SuiteQuery, got: dict[str, Any]) -> str | None:
    """Why a row is not ok (None: it is)."""
    if query.problem is not None:
        return query.problem
    if not got["settled"]:
        return f"the {got['rule']} rule did not hold within {got['env_steps']:,} env steps"
    if not got["greedy_success"]:
        return "the final greedy path does not reach the goal"
    ref, length = float(query.reference), float(got["greedy_length"])  # type: ignore[arg-type]
    if abs(length - ref) > TOLERANCE:
        what = "the scenario's optimal length" if query.optimal is not None else "A*'s length"
        return f"the final greedy length {length:.8g} is not {what} {ref:.8g} (off by {abs(length - ref):.2g})"
    return None


def make_row(suite: Suite, mode: str, position: int, query: SuiteQuery, rid: str, settings: dict, got: dict) -> Row:
    """The stored row of ``query`` (``got``: :func:`learn_query`'s fields; ``{}`` for a row that cannot run)."""
    row: Row = dict.fromkeys(ROW_FIELDS)
    row |= {"id": rid, "key": rid.rpartition("@")[0], "settings_id": rid.rpartition("@")[2], "settings": settings}
    row |= {"suite": suite.name, "mode": mode, "position": position, "query": query.index, "line": query.line}
    row |= {"bucket": query.bucket, "start": list(query.start), "goal": list(query.goal)}
    row |= {"scen_optimal": query.optimal, "astar_length": query.astar, "seconds": 0.0, "notes": []}
    row |= {"settled": False, "greedy_success": False}
    row |= {k: v for k, v in got.items() if k in ROW_FIELDS}
    row["error"] = _error(query, got) if got else query.problem
    row["ok"] = row["error"] is None
    return row


class _Budget:
    """``max_queries``: how many new rows a call may still run (None: all)."""

    def __init__(self, n: int | None) -> None:
        self.left = math.inf if n is None else int(n)

    def take(self) -> bool:
        if self.left <= 0:
            return False
        self.left -= 1
        return True


def _run_fresh(
    suite: Suite, learner: Learner, store: SuiteStore, budget: _Budget, on_row: Callable[[Row], None]
) -> None:
    for k, ((rid, settings), q) in enumerate(zip(row_ids(suite, learner, "fresh"), suite.queries, strict=True)):
        if rid in store.records:
            continue
        if not budget.take():
            return
        got = {} if q.problem else learn_query(None, suite, q, learner)[1]
        row = make_row(suite, "fresh", k, q, rid, settings, got)
        store.add(row)
        on_row(row)


class Checkpoints:
    """A carried learner's saved states, ``OUT/models/SUITE-carried-SETTINGS_ID-P.zip`` (``P``: the queries it
    has run); the newest is kept, older ones are removed once a newer one is whole."""

    def __init__(self, store: SuiteStore, suite: Suite, sid: str) -> None:
        self.folder = store.out / "models"
        self.prefix = f"{suite.name}-carried-{sid}-"
        self.cost: float | None = None  # seconds the last write took

    def _found(self) -> dict[int, Path]:
        out = {}
        for path in self.folder.glob(f"{self.prefix}*.zip"):
            tail = path.name[len(self.prefix) : -len(".zip")]
            if tail.isdigit():
                out[int(tail)] = path
        return out

    def latest(self, upto: int, note: Note) -> tuple[Any, int]:
        """The newest saved learner that has run at most ``upto`` queries, and how many (``(None, 0)``: none)."""
        import zipfile

        from sb3_iql.iql import IQL

        for p, path in sorted(self._found().items(), reverse=True):
            if p > upto:
                continue
            try:
                return IQL.load(path), p
            except (ValueError, OSError, zipfile.BadZipFile, EOFError) as exc:
                note(f"note: {path}: not a readable checkpoint ({type(exc).__name__}); trying an older one")
        return None, 0

    def save(self, model: Any, position: int) -> Path:
        t0 = time.perf_counter()
        path = self.folder / f"{self.prefix}{position}.zip"
        model.save(path)
        for p, old in self._found().items():
            if p != position:
                old.unlink(missing_ok=True)
        self.cost = time.perf_counter() - t0
        return path


def _check_replay(row: Row, stored: Row, store: SuiteStore) -> None:
    for k in RESULTS:
        if row[k] != stored[k]:
            raise ValueError(
                f"{store.jsonl}: replaying query {row['query']} of {row['suite']} to rebuild the carried learner gave "
                f"{k} {row[k]!r}, the stored row {stored[k]!r}: the rows are not this learner's; use another --out"
            )


def _run_carried(
    suite: Suite, learner: Learner, store: SuiteStore, budget: _Budget, on_row: Callable[[Row], None],
    note: Note, checkpoint_every: int | None,
) -> Path | None:  # fmt: skip
    """The carried suite from its first missing row; the last checkpoint written (None: none)."""
    ids = row_ids(suite, learner, "carried")
    missing = [k for k, (rid, _) in enumerate(ids) if rid not in store.records]
    if not missing:
        return None
    ckpt = Checkpoints(store, suite, ids[0][0].rpartition("@")[2])
    model, start = ckpt.latest(missing[0], note)
    if start < missing[0]:
        note(f"note: {suite.name}: replaying carried queries {start}-{missing[0] - 1} (stored) to rebuild the learner")
    since, done, written = 0.0, 0, None
    for k in range(start, len(ids)):
        (rid, settings), q = ids[k], suite.queries[k]
        stored = store.records.get(rid)
        if stored is None and not budget.take():
            break
        got: dict[str, Any] = {}
        if q.problem is None:
            model, got = learn_query(model, suite, q, learner)
        row = make_row(suite, "carried", k, q, rid, settings, got)
        if stored is not None:
            _check_replay(row, stored, store)
            continue
        store.add(row)
        on_row(row)
        since, done = since + row["seconds"], done + 1
        if checkpoint_every:
            due = done % checkpoint_every == 0
        else:
            due = ckpt.cost is None or since >= CHECKPOINT_RATIO * ckpt.cost
        if model is not None and (due or k == len(ids) - 1):
            written, since = ckpt.save(model, k + 1), 0.0
    return written


def run_suite(
    suite: Suite,
    learner: Learner,
    out: str | Path | SuiteStore,
    modes: tuple[str, ...] = ("carried",),
    on_row: Callable[[Row], None] | None = None,
    on_note: Note | None = None,
    max_queries: int | None = None,
    checkpoint_every: int | None = None,
) -> SuiteStore:
    """Run (resuming) every query of ``suite`` in each of ``modes``; the store at ``out`` (a folder, or its open
    :class:`SuiteStore`).

    :param on_row: called with each new row once it is stored.
    :param on_note: called with one line for each note (``note: ...``: a skipped store line, a replay) and each
        warning of the learner (``warning: ...``, each distinct one once: another map's model carries nothing, a
        cap reached unsettled).
    :param max_queries: stop after this many new rows (all modes together; an interrupted run, for tests).
    :param checkpoint_every: a carried learner's checkpoint every this many new rows (None: by cost, module
        docstring).
    """
    for mode in modes:
        if mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    store = out if isinstance(out, SuiteStore) else SuiteStore(out)
    seen: set[str] = set()

    def note(text: str, key: str | None = None) -> None:
        if (key or text) not in seen and on_note is not None:
            seen.add(key or text)
            on_note(text)

    def row_done(row: Row) -> None:
        for text in row["notes"]:  # a learner's warning once, at the first row that gave it
            note(f"warning: {row['suite']} {row['mode']} query {row['query']}: {text}", key=text)
        if on_row is not None:
            on_row(row)

    if store.note():
        note(f"note: {store.note()}")
    warm_up(learner)
    budget = _Budget(max_queries)
    for mode in dict.fromkeys(modes):
        if mode == "fresh":
            _run_fresh(suite, learner, store, budget, row_done)
        else:
            _run_carried(suite, learner, store, budget, row_done, note, checkpoint_every)
    return store


def suite_rows(suite: Suite, learner: Learner, store: SuiteStore, mode: str) -> list[Row]:
    """The stored rows of ``suite`` in ``mode``, in run order (``position`` that of this suite)."""
    out = []
    for k, (rid, _) in enumerate(row_ids(suite, learner, mode)):
        if rid in store.records:
            out.append(store.records[rid] | {"position": k})
    return out
