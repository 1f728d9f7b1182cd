"""Seeded generators of structured maps: mazes and rooms with doors (pure numpy).

Random obstacle fields (:meth:`GridMap.random`) suit a goal-directed heuristic: a straight line
is rarely far from a short path. These two do not. A **maze** is a grid of one-cell corridors
(a randomised depth-first spanning tree, with a fraction of extra openings so that several routes
exist); a **rooms** map is a grid of square rooms whose shared walls each have one door at a random
place, so the way to the goal often starts away from it. Same seed, same map; the goal is always
reachable.
"""

from __future__ import annotations

import numpy as np

from sb3_iql.grid.maps import GridMap


def maze(size: int = 101, loops: float = 0.1, seed: int | None = 0) -> GridMap:
    """A ``size × size`` maze of one-cell corridors, start top-left, goal bottom-right.

    :param size: side in cells (≥ 5); corridors lie on odd rows and columns, so an even size keeps
        a solid last row and column.
    :param loops: fraction of the spanning tree's remaining inner walls opened afterwards (0: a
        perfect maze, where every two cells have exactly one simple path).
    :param seed: seed of the generator.
    """
    if int(size) != size or size < 5:
        raise ValueError(f"size must be an integer >= 5, got {size!r}")
    if not 0.0 <= loops <= 1.0:
        raise ValueError(f"loops must be in [0, 1], got {loops!r}")
    rng = np.random.default_rng(seed)
    k = (int(size) - 1) // 2  # cells per side
    grid = np.ones((size, size), dtype=np.uint8)
    grid[1 : 2 * k : 2, 1 : 2 * k : 2] = 0
    seen = np.zeros((k, k), dtype=bool)
    stack = [(0, 0)]
    seen[0, 0] = True
    steps = ((0, 1), (1, 0), (0, -1), (-1, 0))
    while stack:
        r, c = stack[-1]
        options = [
            (r + dr, c + dc) for dr, dc in steps if 0 <= r + dr < k and 0 <= c + dc < k and not seen[r + dr, c + dc]
        ]
        if not options:
            stack.pop()
            continue
        nr, nc = options[int(rng.integers(len(options)))]
        grid[r + nr + 1, c + nc + 1] = 0  # the wall between (r, c) and (nr, nc)
        seen[nr, nc] = True
        stack.append((nr, nc))
    walls = [
        (r, c)
        for r in range(1, 2 * k)
        for c in range(1, 2 * k)
        if grid[r, c] and (r % 2) != (c % 2)  # a wall between two corridor cells
    ]
    n_open = round(loops * len(walls))
    for i in rng.permutation(len(walls))[:n_open]:
        grid[walls[i]] = 0
    return GridMap(grid, (1, 1), (2 * k - 1, 2 * k - 1), name=f"maze{size}")


def rooms(size: int = 100, room: int = 9, door: int = 2, seed: int | None = 0) -> GridMap:
    """A ``size × size`` grid of ``room × room`` rooms separated by one-cell walls, one door of
    ``door`` cells in every shared wall at a random place; start top-left, goal bottom-right.

    :param size: side in cells.
    :param room: inner side of a room (≥ 2).
    :param door: width of a door (1 ≤ door ≤ room).
    :param seed: seed of the generator.
    """
    if int(room) != room or room < 2:
        raise ValueError(f"room must be an integer >= 2, got {room!r}")
    if int(door) != door or not 1 <= door <= room:
        raise ValueError(f"door must be an integer in [1, room], got {door!r}")
    if int(size) != size or size < 2 * room + 1:
        raise ValueError(f"size must be an integer >= 2·room + 1 = {2 * room + 1}, got {size!r}")
    rng = np.random.default_rng(seed)
    pitch = room + 1
    grid = np.zeros((size, size), dtype=np.uint8)
    grid[room::pitch, :] = 1
    grid[:, room::pitch] = 1
    n = -(-size // pitch)  # rooms per side (the last may be cut by the border)
    for i in range(n):
        for j in range(n):
            r0, c0 = i * pitch, j * pitch
            h, w = min(room, size - r0), min(room, size - c0)
            if c0 + room < size and w > 0:  # the wall east of room (i, j)
                span = min(door, h)
                at = r0 + int(rng.integers(0, h - span + 1))
                grid[at : at + span, c0 + room] = 0
            if r0 + room < size and h > 0:  # the wall south of room (i, j)
                span = min(door, w)
                at = c0 + int(rng.integers(0, w - span + 1))
                grid[r0 + room, at : at + span] = 0
    goal = (size - 1, size - 1)
    while grid[goal]:
        goal = (goal[0] - 1, goal[1] - 1)
    return GridMap(grid, (0, 0), goal, name=f"rooms{size}")
