"""The compiled searches behind :mod:`sb3_iql.grid.astar` (numba; imported on first use, so importing the
package does not load numba)."""

from __future__ import annotations

import math

import numba
import numpy as np

_SQRT2_1 = math.sqrt(2.0) - 1.0


@numba.njit(cache=True, nogil=True, inline="always")
def _less(f, g, s, i, j, ties):
    """Whether heap entry ``i`` orders before ``j``: by ``f`` alone, or with ``ties`` by ``(f, g, state)``, as
    heapq orders the tuples."""
    if f[i] != f[j] or not ties:
        return f[i] < f[j]
    if g[i] != g[j]:
        return g[i] < g[j]
    return s[i] < s[j]


@numba.njit(cache=True, nogil=True, inline="always")
def _swap(f, g, s, i, j, ties):
    f[i], f[j] = f[j], f[i]
    if ties:  # g is read only to break ties
        g[i], g[j] = g[j], g[i]
    s[i], s[j] = s[j], s[i]


@numba.njit(cache=True, nogil=True, inline="always")
def _pop(f, g, s, size, ties):
    """Remove the heap's root (``size`` entries left after it): the last entry to the root, sifted down."""
    if size == 0:
        return
    f[0], g[0], s[0] = f[size], g[size], s[size]
    i = 0
    while True:
        left = 2 * i + 1
        if left >= size:
            return
        small = left
        if left + 1 < size and _less(f, g, s, left + 1, left, ties):
            small = left + 1
        if not _less(f, g, s, small, i, ties):
            return
        _swap(f, g, s, i, small, ties)
        i = small


@numba.njit(cache=True, nogil=True, inline="always")
def _sift_up(f, g, s, i, ties):
    """The heap's entry ``i`` (just added) up to its place."""
    while i > 0:
        up = (i - 1) >> 1
        if not _less(f, g, s, i, up, ties):
            return
        _swap(f, g, s, i, up, ties)
        i = up


@numba.njit(cache=True, nogil=True)
def astar(nxt, cost, blocked, n_cols, start, goal, connectivity):
    """A* from ``start`` to ``goal`` on the move tables: ``(length, parent)`` (``inf`` if unreachable;
    ``parent[v]`` the state ``v`` was reached from). The heap pops the least ``(f, g, state)`` and takes a
    better label only beyond 1e-12, so the path is the one a heapq A* of the same rule returns."""
    n_states, n_actions = nxt.shape
    gr, gc = goal // n_cols, goal % n_cols
    best = np.full(n_states, np.inf)
    parent = np.full(n_states, -1, dtype=np.int64)
    closed = np.zeros(n_states, dtype=np.bool_)
    cap = 16
    hf, hg, hs = np.empty(cap), np.empty(cap), np.empty(cap, dtype=np.int64)
    size = 0
    best[start] = 0.0
    hf[0], hg[0], hs[0], size = _h(start, gr, gc, n_cols, connectivity), 0.0, start, 1
    while size > 0:
        d, u = hg[0], hs[0]
        size -= 1
        _pop(hf, hg, hs, size, True)
        if closed[u]:
            continue
        if u == goal:
            return d, parent
        closed[u] = True
        for a in range(n_actions):
            v = nxt[u, a]
            if blocked[u, a] or closed[v]:
                continue
            nd = d + cost[u, a]
            if nd < best[v] - 1e-12:
                best[v] = nd
                parent[v] = u
                if size == cap:
                    cap *= 2
                    hf, hg, hs = _grow(hf, cap), _grow(hg, cap), _grow(hs, cap)
                hf[size], hg[size], hs[size] = nd + _h(v, gr, gc, n_cols, connectivity), nd, v
                _sift_up(hf, hg, hs, size, True)
                size += 1
    return np.inf, parent


@numba.njit(cache=True, nogil=True, inline="always")
def _h(state, gr, gc, n_cols, connectivity):
    """The octile distance to the goal (Manhattan with 4-connected moves)."""
    dr, dc = abs(state // n_cols - gr), abs(state % n_cols - gc)
    if connectivity == 4:
        return float(dr + dc)
    return max(dr, dc) + _SQRT2_1 * min(dr, dc)


@numba.njit(cache=True, nogil=True)
def _grow(a, cap):
    out = np.empty(cap, dtype=a.dtype)
    out[: a.shape[0]] = a
    return out


@numba.njit(cache=True, nogil=True)
def dijkstra(nxt, cost, blocked, goal):
    """Optimal cost from every state to ``goal`` over the (symmetric) move tables."""
    n_states, n_actions = nxt.shape
    dist = np.full(n_states, np.inf)
    dist[goal] = 0.0
    cap = 16
    hd, hs = np.empty(cap), np.empty(cap, dtype=np.int64)
    hd[0], hs[0], size = 0.0, goal, 1
    while size > 0:
        d, u = hd[0], hs[0]
        size -= 1
        _pop(hd, hd, hs, size, False)  # by distance alone (no second key: hd stands in for it, never swapped)
        if d > dist[u]:
            continue
        for a in range(n_actions):
            if blocked[u, a]:
                continue
            v = nxt[u, a]
            nd = d + cost[u, a]
            if nd < dist[v] - 1e-12:
                dist[v] = nd
                if size == cap:
                    cap *= 2
                    hd, hs = _grow(hd, cap), _grow(hs, cap)
                hd[size], hs[size] = nd, v
                _sift_up(hd, hd, hs, size, False)
                size += 1
    return dist
