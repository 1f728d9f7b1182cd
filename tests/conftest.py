"""Shared fixtures and an independent reference move model for the grid tests.

The reference model below is written from the paper's rules (docs/paper.md, eq. 2 and §2.3), not from
``sb3_iql.grid.moves``, so the env, the transition tables and the planner are checked against
something they do not share code with.
"""

from __future__ import annotations

import heapq
import math
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

settings.register_profile(
    "sb3_iql",
    deadline=None,
    max_examples=200,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.load_profile("sb3_iql")


def _drop_stale_kernel_caches() -> None:
    """numba keys a kernel's on-disk cache on its own file only: a kernel of ``engine/kernel.py`` cached
    before an edit of a module it calls (``engine/exact.py``, ``engine/sweeping.py``) would run the old code.
    Before the tests, every engine cache older than the newest engine module is dropped (docs/engines.md)."""
    engine = Path(__file__).resolve().parents[1] / "sb3_iql" / "engine"
    newest = max(p.stat().st_mtime for p in engine.glob("*.py"))
    caches = [p for p in (engine / "__pycache__").glob("*.nb[ic]")]
    if any(p.stat().st_mtime < newest for p in caches):
        for p in caches:
            p.unlink(missing_ok=True)


_drop_stale_kernel_caches()

DATA_DIR = Path(__file__).resolve().parent / "data"
MOVINGAI_DIR = DATA_DIR / "movingai"
SQRT2 = math.sqrt(2.0)

#: action -> (d_row, d_col); clockwise from north, row 0 at the top (docs/paper.md, sb3_iql.grid.moves docs)
DELTAS_8 = {0: (-1, 0), 1: (-1, 1), 2: (0, 1), 3: (1, 1), 4: (1, 0), 5: (1, -1), 6: (0, -1), 7: (-1, -1)}
DELTAS_4 = {0: (-1, 0), 1: (0, 1), 2: (1, 0), 3: (0, -1)}


class Reference:
    """Pure-Python move rules: 8 (or 4) moves, no corner cutting, blocked moves stay in place."""

    SQRT2 = SQRT2
    DELTAS_8 = DELTAS_8
    DELTAS_4 = DELTAS_4

    @staticmethod
    def deltas(connectivity: int = 8) -> dict[int, tuple[int, int]]:
        return DELTAS_8 if connectivity == 8 else DELTAS_4

    @staticmethod
    def free(grid, r: int, c: int) -> bool:
        return 0 <= r < len(grid) and 0 <= c < len(grid[0]) and not grid[r][c]

    @classmethod
    def move(cls, grid, cell, delta):
        """``(next_cell, cost, blocked)`` of attempting ``delta`` from ``cell``."""
        (r, c), (dr, dc) = cell, delta
        cost = SQRT2 if dr and dc else 1.0
        ok = cls.free(grid, r + dr, c + dc)
        if dr and dc:
            ok = ok and cls.free(grid, r + dr, c) and cls.free(grid, r, c + dc)
        return ((r + dr, c + dc) if ok else (r, c)), cost, not ok

    @classmethod
    def dijkstra(cls, grid, start, goal, connectivity: int = 8) -> float:
        """Optimal path length under the reference rules (``inf`` if unreachable)."""
        dist = {tuple(start): 0.0}
        heap = [(0.0, tuple(start))]
        while heap:
            d, u = heapq.heappop(heap)
            if u == tuple(goal):
                return d
            if d > dist[u]:
                continue
            for delta in cls.deltas(connectivity).values():
                v, cost, blocked = cls.move(grid, u, delta)
                if blocked:
                    continue
                if d + cost < dist.get(v, math.inf) - 1e-12:
                    dist[v] = d + cost
                    heapq.heappush(heap, (d + cost, v))
        return math.inf

    @classmethod
    def action_for(cls, a, b, connectivity: int = 8) -> int:
        """The action moving from cell ``a`` to the adjacent cell ``b``."""
        delta = (b[0] - a[0], b[1] - a[1])
        for action, d in cls.deltas(connectivity).items():
            if d == delta:
                return action
        raise AssertionError(f"{a} -> {b} is not a single move")


@pytest.fixture(scope="session")
def ref() -> type[Reference]:
    return Reference


@pytest.fixture(scope="session")
def movingai_dir() -> Path:
    return MOVINGAI_DIR


@pytest.fixture
def write(tmp_path):
    """``write(name, text_or_bytes)`` -> path of a file in the test's tmp dir (bytes written verbatim)."""

    def _write(name: str, content: str | bytes) -> Path:
        p = tmp_path / name
        if isinstance(content, bytes):
            p.write_bytes(content)
        else:
            p.write_bytes(content.encode("utf-8"))
        return p

    return _write
