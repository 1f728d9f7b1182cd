"""Named map-change schedules: ``"block-path"``, ``"open-shortcut"`` and ``"doors"`` on any map.

A schedule is defined by a rule that reads the map (A* and Dijkstra are used here to *design* the
change, as one would design a test course; a learner never sees them):

``block-path``
    A wall across the current optimal path: the free cells of a segment perpendicular to the path
    at its middle cell, as wide as it can be (up to ``2·width + 1`` cells) while the goal stays
    reachable. The optimum gets longer; the learned path runs into the new wall.
``open-shortcut``
    The obstacle cell, or pair of adjacent obstacle cells, whose removal shortens the optimal path
    most (:func:`best_opening`). The optimum gets shorter through cells the learner has only ever
    seen blocked: nothing draws a greedy learner there.
``doors``
    Three doors that toggle: door A is the ``block-path`` wall's cells (open in the base map), door
    B the best opening (:func:`best_opening`) once A is closed (not in A), door C the best once A is
    closed away from A and B (no cell of C in A or next to B). Change 1 closes A and opens B,
    change 2 closes B and opens C, change 3 closes C and opens A again.

The triggers are episodes (:data:`EVERY`: the first change at ``EVERY[map]`` episodes, the next ones
``EVERY[map]`` apart). On the built-in maps the resulting cells are listed in docs/changing_maps.md.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import cache

import numpy as np

from sb3_iql.changing.changes import MapChange, MapSchedule
from sb3_iql.grid.astar import cost_to_go, shortest_path
from sb3_iql.grid.maps import Cell, GridMap, load_builtin_map

SCHEDULES = ("block-path", "open-shortcut", "doors")
#: episodes before the first change and between changes, per map name (others: :data:`DEFAULT_EVERY`):
#: about when IQL's defaults have settled on the map (S20 ≈ 1,500 episodes, S30 ≈ 2,000)
EVERY = {"S10": 1000, "S20": 2000, "S30": 2500}
DEFAULT_EVERY = 5000
SQRT2 = math.sqrt(2.0)


def _with(gm: GridMap, block: Sequence[Cell] = (), free: Sequence[Cell] = ()) -> GridMap:
    grid = gm.grid.copy()
    for c in block:
        grid[c] = 1
    for c in free:
        grid[c] = 0
    return GridMap(grid, gm.start, gm.goal, name=gm.name, check_reachable=False)


def path_wall(gm: GridMap, width: int | None = None, min_gain: float = 0.05) -> list[Cell]:
    """The ``block-path`` cells: a wall across the optimal path, perpendicular to it, made of the free
    cells within ``width`` (None: ``max(3, side // 8)``) of a path cell. The path's cells are tried from
    the middle outwards, and at each the narrowest wall that lengthens the optimum by at least
    ``min_gain`` (relative) while the goal stays reachable is taken."""
    width = max(3, min(gm.shape) // 8) if width is None else int(width)
    base, cells = shortest_path(gm)
    if len(cells) < 3:
        raise ValueError(f"{gm.name}: the optimal path is too short to block")
    mid = (len(cells) - 1) // 2
    order = sorted(range(1, len(cells) - 1), key=lambda i: (abs(i - mid), i))
    for i in order:
        (r0, c0), (r1, c1) = cells[i - 1], cells[i + 1]
        dr, dc = int(np.sign(r1 - r0)), int(np.sign(c1 - c0))
        pr, pc = -dc, dr  # perpendicular to the path's direction at cell i
        for w in range(width + 1):
            wall = []
            for k in range(-w, w + 1):
                cell = (cells[i][0] + k * pr, cells[i][1] + k * pc)
                if gm.in_bounds(cell) and not gm.grid[cell] and cell not in (gm.start, gm.goal):
                    wall.append(cell)
            length = shortest_path(_with(gm, block=wall))[0] if wall else base
            if not math.isfinite(length):
                break
            if length >= base * (1 + min_gain):
                return wall
    raise ValueError(
        f"{gm.name}: no wall of width {2 * width + 1} across the optimal path lengthens it by {min_gain:.0%}"
    )


def best_opening(gm: GridMap, exclude: frozenset[Cell] = frozenset(), candidates: int = 16) -> list[Cell]:
    """The obstacle cells whose removal shortens the optimal path most: one cell, or two side by side
    (a door through a wall two cells thick) if that shortens it more. Candidates are scored by the
    best path through them (Dijkstra from the start and from the goal), the best ``candidates``
    checked with A*; cells in ``exclude`` are never opened."""
    to_goal = cost_to_go(gm)
    from_start = cost_to_go(gm.with_endpoints(start=gm.goal, goal=gm.start))  # the move graph is symmetric
    rows, cols = gm.shape

    def around(cells: list[Cell], dist: np.ndarray) -> float:
        best = math.inf
        for r, c in cells:
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    n = (r + dr, c + dc)
                    if (dr or dc) and 0 <= n[0] < rows and 0 <= n[1] < cols and not gm.grid[n] and n not in cells:
                        best = min(best, dist[n[0] * cols + n[1]] + (SQRT2 if dr and dc else 1.0))
        return best

    obstacles = [(int(r), int(c)) for r, c in zip(*np.nonzero(gm.grid), strict=True) if (r, c) not in exclude]
    blocked = set(obstacles)
    doors = [[cell] for cell in obstacles]
    doors += [
        [(r, c), (r + dr, c + dc)] for r, c in obstacles for dr, dc in ((0, 1), (1, 0)) if (r + dr, c + dc) in blocked
    ]
    scores = []
    for door in doors:
        score = around(door, from_start) + around(door, to_goal) + (len(door) - 1)
        if math.isfinite(score):
            scores.append((score, len(door), door))
    base = shortest_path(gm)[0]
    best: tuple[float, list[Cell]] | None = None
    for _, _, door in sorted(scores)[:candidates]:
        length = shortest_path(_with(gm, free=door))[0]
        if length < base - 1e-9 and (best is None or length < best[0] - 1e-9):
            best = (length, door)
    if best is None:
        raise ValueError(f"{gm.name}: no opening of one or two obstacle cells shortens the optimal path")
    return best[1]


def _changes(name: str, gm: GridMap, every: int) -> list[MapChange]:
    if name == "block-path":
        return [MapChange(block=path_wall(gm), at_episode=every, label="wall across the optimal path")]
    if name == "open-shortcut":
        return [MapChange(free=best_opening(gm), at_episode=every, label="a shortcut opens")]
    if name == "doors":
        a = path_wall(gm)
        b = best_opening(_with(gm, block=a), exclude=frozenset(a))
        near_b = {(r + dr, q + dc) for r, q in b for dr in (-1, 0, 1) for dc in (-1, 0, 1)}
        c = best_opening(_with(gm, block=a), exclude=frozenset(near_b) | frozenset(a))  # another door than B
        return [
            MapChange(block=a, free=b, at_episode=every, label="door A closes, door B opens"),
            MapChange(block=b, free=c, at_episode=2 * every, label="door B closes, door C opens"),
            MapChange(block=c, free=a, at_episode=3 * every, label="door C closes, door A opens"),
        ]
    raise ValueError(f"unknown schedule {name!r}; valid: {', '.join(SCHEDULES)}")


def named_schedule(grid_map: GridMap | str, name: str, every: int | None = None) -> MapSchedule:
    """The schedule ``name`` (one of :data:`SCHEDULES`) on a map (a :class:`GridMap` or a built-in name).

    :param every: episodes before the first change and between changes (None: :data:`EVERY`).
    """
    gm = load_builtin_map(grid_map) if isinstance(grid_map, str) else grid_map
    if name not in SCHEDULES:
        raise ValueError(f"unknown schedule {name!r}; valid: {', '.join(SCHEDULES)}")
    every = EVERY.get(gm.name, DEFAULT_EVERY) if every is None else int(every)
    if every < 1:
        raise ValueError(f"every must be a positive number of episodes, got {every!r}")
    return _cached(gm, name, every)


@cache
def _cached(gm: GridMap, name: str, every: int) -> MapSchedule:
    return MapSchedule(gm, _changes(name, gm, every), name=name)


def parse_map_spec(spec: str) -> tuple[str, str | None]:
    """``"S30:block-path"`` → ``("S30", "block-path")``; ``"S30"`` → ``("S30", None)``."""
    base, sep, name = spec.partition(":")
    if not sep:
        return spec, None
    if name not in SCHEDULES:
        raise ValueError(f"unknown schedule {name!r} in map {spec!r}; valid: {', '.join(SCHEDULES)}")
    return base, name
