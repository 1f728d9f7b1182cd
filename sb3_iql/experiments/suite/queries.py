"""The queries of a scenario suite: the rows of a MovingAI ``.scen`` file, each checked against its map, or
reproducible queries of the map's largest region; and the selection of them that a suite runs.

A scenario row that cannot be run as it stands — it names another map or another size, its start or goal
is off the map or on a wall, the two are the same cell, the goal is unreachable, or its optimal length is
not the map's (A* on the env's moves, beyond :data:`TOLERANCE`) — keeps its place in the suite with
:attr:`SuiteQuery.problem` set: one line naming the file and its 1-based line. The suite records it as an
error row and runs the rest (docs/suites.md).
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sb3_iql.grid.astar import shortest_path
from sb3_iql.grid.map_files import scenario_map_file
from sb3_iql.grid.maps import Cell, GridMap, read_movingai_grid, read_scenarios
from sb3_iql.grid.queries import seeded_queries
from sb3_iql.utils.checks import check_count

#: how far a length may be from the scenario's optimal length (MovingAI writes 8 decimals)
TOLERANCE = 1e-4
#: the width of a MovingAI bucket: a query's bucket is ``floor(optimal length / 4)`` (seeded queries too)
BUCKET_WIDTH = 4
#: the 8-connected moves without corner cutting of the grid envs (MovingAI's rules)
CONNECTIVITY = 8


@dataclass(frozen=True)
class SuiteQuery:
    """One start/goal query of a suite.

    :param index: its 0-based index: the scenario row (after the ``version`` line), or the seeded query.
    :param start: ``(row, col)``.
    :param goal: ``(row, col)``.
    :param bucket: the scenario's bucket (seeded: ``floor(A* length / 4)``, as MovingAI buckets).
    :param optimal: the scenario's optimal length (None: a seeded query, whose reference is A*'s).
    :param astar: A*'s length on the env's moves (None: the row cannot run).
    :param line: the 1-based line of the ``.scen`` file (None: seeded).
    :param problem: why the row cannot run, one line naming the file and line (None: it can).
    """

    index: int
    start: Cell
    goal: Cell
    bucket: int
    optimal: float | None
    astar: float | None
    line: int | None = None
    problem: str | None = None

    @property
    def reference(self) -> float | None:
        """The length the final greedy path must have: the scenario's, else A*'s."""
        return self.optimal if self.optimal is not None else self.astar

    def identity(self) -> list[Any]:
        """What the query is, as JSON: its index, cells and reference length (the runnable ones)."""
        return [self.index, list(self.start), list(self.goal), self.reference, self.problem is None]


@dataclass(frozen=True)
class Suite:
    """A map and the queries a suite runs on it, in order.

    :param name: the map file's stem (the suite's name in keys, tables and file names).
    :param grid: the obstacle grid (0 free, 1 wall).
    :param queries: the selected queries, in run order.
    :param map_path: the map file.
    :param scen_path: the scenario file (None: seeded queries).
    :param source: how the queries were made: ``{"scen": file name}`` or ``{"seeded": n, "seed": s}``.
    """

    name: str
    grid: np.ndarray
    queries: tuple[SuiteQuery, ...]
    map_path: Path
    scen_path: Path | None
    source: dict[str, Any]

    def grid_map(self, query: SuiteQuery) -> GridMap:
        """The map with ``query``'s start and goal (a runnable query: both free, the goal reachable)."""
        return GridMap(self.grid, query.start, query.goal, name=f"{self.name}#{query.index}", check_reachable=False)

    def selection_digest(self) -> str:
        """16 hex digits of the ordered queries (a carried learner's rows depend on every query before)."""
        text = json.dumps([q.identity() for q in self.queries], separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def _bucket(length: float) -> int:
    """MovingAI's bucket of an optimal length (-1: not a length >= 0)."""
    return int(length // BUCKET_WIDTH) if math.isfinite(length) and length >= 0 else -1


def _cell_problem(grid: np.ndarray, cell: Cell, label: str) -> str | None:
    rows, cols = grid.shape
    if not (0 <= cell[0] < rows and 0 <= cell[1] < cols):
        return f"the {label} (row {cell[0]}, col {cell[1]}) is off the {cols}×{rows} map"
    if grid[cell]:
        return f"the {label} (row {cell[0]}, col {cell[1]}) is on a wall"
    return None


def check_row(row: dict[str, Any], index: int, grid: np.ndarray, map_path: Path, scen: Path) -> SuiteQuery:
    """The query of a :func:`~sb3_iql.grid.maps.read_scenarios` row, checked against the map (module docstring)."""
    where = f"{scen}, line {row['line']}"
    start: Cell = tuple(row["start"])
    goal: Cell = tuple(row["goal"])
    optimal = float(row["optimal_length"])
    problem = None
    named = Path(str(row["map"]).replace("\\", "/")).name
    rows, cols = grid.shape
    if named != map_path.name:
        problem = f"the row is for the map {row['map']!r}, not {map_path.name}"
    elif (row["height"], row["width"]) != (rows, cols):
        problem = f"the row is for a {row['width']}×{row['height']} map, {map_path.name} is {cols}×{rows}"
    else:
        problem = _cell_problem(grid, start, "start") or _cell_problem(grid, goal, "goal")
    if problem is None and start == goal:
        problem = f"the start and the goal are the same cell (row {start[0]}, col {start[1]})"
    astar = None
    if problem is None:
        astar = shortest_path(GridMap(grid, start, goal, check_reachable=False), connectivity=CONNECTIVITY)[0]
        if not math.isfinite(astar):
            problem = "the goal is unreachable from the start (8-connected moves, no corner cutting)"
            astar = None
        elif abs(astar - optimal) > TOLERANCE:
            problem = f"the row's optimal length {optimal:g} is not the map's: A* finds {astar:.8g}"
    problem = None if problem is None else f"{where}: {problem}"
    return SuiteQuery(index, start, goal, _bucket(optimal), optimal, astar, row["line"], problem)


def read_grid(path: Path) -> np.ndarray:
    """The obstacle grid of a map file: a MovingAI ``.map``, or any file :meth:`GridMap.from_file` reads alone."""
    if not path.is_file():
        raise ValueError(f"{path}: no such map file")
    if path.suffix.lower() == ".map":
        return read_movingai_grid(path)
    return np.asarray(GridMap.from_file(path).grid)


def scenario_queries(scen: Path, grid: np.ndarray, map_path: Path) -> list[SuiteQuery]:
    """Every row of ``scen`` as a checked query."""
    return [check_row(row, k, grid, map_path, scen) for k, row in enumerate(read_scenarios(scen))]


def seeded_suite_queries(grid: np.ndarray, n: int, seed: int) -> list[SuiteQuery]:
    """``n`` queries of the largest region (:func:`~sb3_iql.grid.queries.seeded_queries`), A* the reference."""
    return [
        SuiteQuery(q.index, q.start, q.goal, _bucket(q.optimal_length), None, q.optimal_length)
        for q in seeded_queries(grid, n, seed, connectivity=CONNECTIVITY)
    ]


def _in_ranges(values: Sequence[int], allowed: Sequence[int]) -> list[int]:
    wanted = set(allowed)
    return [k for k, v in enumerate(values) if v in wanted]


def select(
    queries: Sequence[SuiteQuery],
    indices: Sequence[int] | None = None,
    buckets: Sequence[int] | None = None,
    sample: int | None = None,
    sample_seed: int = 0,
) -> list[SuiteQuery]:
    """The queries a suite runs, in run order: those of ``indices`` (0-based, in the given order; None: all),
    then of ``buckets`` (None: all), then a seeded ``sample`` of them (``np.random.default_rng(sample_seed)``,
    kept in their order; None: all).

    :raises ValueError: an index past the queries, or a selection that holds none (naming the option).
    """
    chosen = list(queries)
    if indices is not None:
        past = [k for k in indices if not 0 <= k < len(queries)]
        if past:
            raise ValueError(f"--index {past[0]}: the suite has {len(queries)} queries (0-based indices)")
        chosen = [queries[k] for k in indices]
    if buckets is not None:
        chosen = [chosen[k] for k in _in_ranges([q.bucket for q in chosen], buckets)]
        if not chosen:
            found = sorted({q.bucket for q in queries})
            raise ValueError(f"--buckets: no query of the selection is in them (buckets {found[0]}-{found[-1]})")
    if sample is not None:
        check_count(sample, "--sample")
        keep = np.random.default_rng(sample_seed).choice(len(chosen), size=min(sample, len(chosen)), replace=False)
        chosen = [chosen[k] for k in sorted(keep.tolist())]
    if not chosen:
        raise ValueError("the selection holds no query")
    return chosen


def load_suite(
    map_file: str | Path | None = None,
    scen: str | Path | None = None,
    queries: int | None = None,
    query_seed: int = 0,
    indices: Sequence[int] | None = None,
    buckets: Sequence[int] | None = None,
    sample: int | None = None,
    sample_seed: int = 0,
) -> Suite:
    """A suite: a map and its ``.scen`` rows, or ``queries`` seeded queries of its largest region; then
    :func:`select`.

    :param map_file: the map (with ``scen``: optional, default the map its first row names, next to it).
    :param scen: a MovingAI ``.scen`` file (None: seeded queries).
    :param queries: how many seeded queries (only without ``scen``; None: 100).
    :param query_seed: their seed.
    :raises ValueError: one line naming the file or the argument.
    """
    if scen is None and map_file is None:
        raise ValueError("give a map file (MAP or --map FILE) or a scenario file (--scen FILE)")
    if scen is not None and queries is not None:
        raise ValueError("--queries draws seeded queries for a map without a .scen; with --scen select its rows")
    scen_path = None if scen is None else Path(scen)
    if scen_path is not None and not scen_path.is_file():
        raise ValueError(f"{scen_path}: no such scenario file")
    path = Path(map_file) if map_file is not None else scenario_map_file(scen_path, 0)  # type: ignore[arg-type]
    grid = read_grid(path)
    if scen_path is not None:
        every = scenario_queries(scen_path, grid, path)
        if not every:
            raise ValueError(f"{scen_path}: the scenario file has no rows")
        source: dict[str, Any] = {"scen": scen_path.name}
    else:
        n = 100 if queries is None else int(queries)
        every = seeded_suite_queries(grid, n, query_seed)
        source = {"seeded": n, "seed": int(query_seed)}
    chosen = select(every, indices, buckets, sample, sample_seed)
    return Suite(path.stem, grid, tuple(chosen), path, scen_path, source)
