"""PACO's compiled ant colony (numba): the walks, the pheromone update and the path polish.

:func:`colony` runs the whole search of :func:`sb3_iql.paco.search.run_paco` on a grid's move tables, one
ant after another on one core. Per iteration ``t`` every ant walks from the start with the
transition rule of eq. 4 over its allowed (legal, not yet visited) moves, backtracking at dead
ends; the pheromone is then updated once by eq. 6 with the volatility ``ρ(t)`` of eq. 5, from the
deposits ``Q / L_k`` of every ant that reached the goal (kept apart during the iteration, so every
ant of iteration ``t`` sees ``τ(t)``).

The iteration's shortest walk is polished (``polish``: 0 none, 1 one-move shortcuts, 2 octile
segments, see :func:`smooth_path`) before it competes for the best path; the pheromone always
comes from the walks themselves.

The kernels take named records (:mod:`sb3_iql.engine.colony_records`: the map, the settings, the
run's state; here: :class:`PathBuffers`, a path's buffers, and :class:`Splice`, the scratch of the splice).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from sb3_iql.engine.colony_records import POLISH_OCTILE, POLISH_SHORTCUT, ColonyMap, ColonyParams, ColonyState

__all__ = ["ColonyMap", "ColonyParams", "ColonyState", "PathBuffers", "Splice", "colony", "relink", "smooth_path"]

_TINY = 1e-300
SQRT2 = math.sqrt(2.0)


class PathBuffers(NamedTuple):
    """The buffers of a path of ``n`` moves: its cells ``states[:n + 1]`` and moves ``actions[:n]`` (int64)."""

    states: np.ndarray
    actions: np.ndarray


class Splice(NamedTuple):
    """The scratch of :func:`relink`: a stamp per state, the prefix lengths of both paths (one entry
    more than the longer path has cells), and where a splice is written before it is copied out."""

    where: np.ndarray  #: (S,) int64
    pref_a: np.ndarray  #: float64
    pref_b: np.ndarray  #: float64
    tmp: PathBuffers


class _Work(NamedTuple):
    """The colony's scratch, allocated once per :func:`colony` call."""

    delta: np.ndarray  #: (S, A) the iteration's deposits, kept apart until its update
    visited: np.ndarray  #: (S,) the stamp of the ant that last visited each cell (its tabu list)
    w: np.ndarray  #: (A,) the roulette wheel's weights
    walk: PathBuffers  #: the walking ant's path (a stack: it backtracks)
    it: PathBuffers  #: the iteration's best path
    splice: Splice


@numba.njit(cache=True, nogil=True)
def _remove_loops(path, n, where, mark):
    """Cut every loop out of the path ``states[:n+1]`` / ``actions[:n]`` in place; the new move count."""
    states, actions = path.states, path.actions
    out = 0
    stamp_base = mark  # where[s] = stamp_base + the index of s in the output
    where[states[0]] = stamp_base
    for i in range(1, n + 1):
        s = states[i]
        k = where[s] - stamp_base
        if 0 <= k <= out and states[k] == s:
            out = k  # back at an earlier cell: drop the loop
            continue
        actions[out] = actions[i - 1]
        out += 1
        states[out] = s
        where[s] = stamp_base + out
    return out


@numba.njit(cache=True, nogil=True)
def _segment(r0, c0, r1, c1, shape, grid, seg, dir_of):
    """Moves of an octile segment from (r0, c0) to (r1, c1) in one of three shapes (0 diagonals
    first, 1 straight first, 2 interleaved), written to the path ``seg``; the number of moves, or -1
    if a move is blocked."""
    next_state, blocked = grid.next_state, grid.blocked
    seg_s, seg_a = seg.states, seg.actions
    dr, dc = r1 - r0, c1 - c0
    sr = 1 if dr > 0 else (-1 if dr < 0 else 0)
    sc = 1 if dc > 0 else (-1 if dc < 0 else 0)
    adr, adc = abs(dr), abs(dc)
    n_diag = min(adr, adc)
    n_straight = max(adr, adc) - n_diag
    diag_a = dir_of[sr + 1, sc + 1]
    straight_a = dir_of[sr + 1, 1] if adr > adc else dir_of[1, sc + 1]
    total = n_diag + n_straight
    s = r0 * grid.n_cols + c0
    seg_s[0] = s
    acc = 0
    for k in range(total):
        if shape == 0:
            diag = k < n_diag
        elif shape == 1:
            diag = k >= n_straight
        else:  # Bresenham-like: spread the diagonals over the segment
            nxt = ((k + 1) * n_diag) // total
            diag = nxt > acc
            if diag:
                acc = nxt
        a = diag_a if diag else straight_a
        if blocked[s, a]:
            return -1
        seg_a[k] = a
        s = next_state[s, a]
        seg_s[k + 1] = s
    return total


@numba.njit(cache=True, nogil=True)
def _directions():
    """The action index of each (sign dr + 1, sign dc + 1), clockwise from north (sb3_iql.grid.moves)."""
    dir_of = np.empty((3, 3), dtype=np.int64)
    dir_of[0, 1], dir_of[0, 2], dir_of[1, 2], dir_of[2, 2] = 0, 1, 2, 3
    dir_of[2, 1], dir_of[2, 0], dir_of[1, 0], dir_of[0, 0] = 4, 5, 6, 7
    dir_of[1, 1] = 0
    return dir_of


@numba.njit(cache=True, nogil=True)
def _octile_pass(path, n, grid, window, seg, dir_of, prefix, tmp):
    """One pass of :func:`smooth_path`: the path with its first cheaper octile segment from each cell
    written to ``tmp``; ``(moves written, whether a segment replaced a stretch)``."""
    states, actions, cost, n_cols = path.states, path.actions, grid.cost, grid.n_cols
    tmp_s, tmp_a = tmp.states, tmp.actions
    changed = False
    prefix[0] = 0.0
    for k in range(n):
        prefix[k + 1] = prefix[k] + cost[states[k], actions[k]]
    i = 0
    out = 0
    tmp_s[0] = states[0]
    while i < n:
        ri, ci = states[i] // n_cols, states[i] % n_cols
        done_i = False
        for j in range(min(n, i + window), i + 1, -1):
            rj, cj = states[j] // n_cols, states[j] % n_cols
            adr, adc = abs(rj - ri), abs(cj - ci)
            octile = max(adr, adc) + (SQRT2 - 1.0) * min(adr, adc)
            if octile >= prefix[j] - prefix[i] - 1e-9:
                continue
            for shape in range(3):
                m = _segment(ri, ci, rj, cj, shape, grid, seg, dir_of)
                if m >= 0:
                    for k in range(m):
                        tmp_a[out] = seg.actions[k]
                        out += 1
                        tmp_s[out] = seg.states[k + 1]
                    i = j
                    done_i = True
                    changed = True
                    break
            if done_i:
                break
        if not done_i:
            tmp_a[out] = actions[i]
            out += 1
            tmp_s[out] = states[i + 1]
            i += 1
    return out, changed


@numba.njit(cache=True, nogil=True)
def smooth_path(path, n, grid, window, where, mark):
    """Polish a loop-free path (a :class:`PathBuffers` of ``n`` moves on the :class:`ColonyMap` ``grid``) in
    place with octile segments.

    From each cell it looks up to ``window`` cells ahead (farthest first) for a later cell that an
    octile segment (the shortest possible move sequence between two cells: the diagonal moves and
    the straight moves of their offset, in one of three orders) reaches through free cells only and
    more cheaply than the path; the first such segment replaces that stretch. Loops the replacement
    makes are cut, and passes repeat until nothing changes. A replacement is strictly shorter, so
    the result is never longer than the input. It reads the true map's move tables along each segment,
    cells no ant stood on included: a bounded local search on the map (no planner: no A*, no Dijkstra).
    Returns ``(n_moves, length)`` of the polished path (``where`` is a stamp scratch of one entry per
    state; ``mark`` is advanced by the caller).
    """
    cap = path.states.shape[0]
    seg = PathBuffers(np.empty(2 * window + 2, dtype=np.int64), np.empty(2 * window + 2, dtype=np.int64))
    dir_of = _directions()
    prefix = np.empty(cap, dtype=np.float64)
    tmp = PathBuffers(np.empty(cap, dtype=np.int64), np.empty(cap, dtype=np.int64))
    changed = True
    passes = 0
    while changed and passes < 8:
        passes += 1
        out, changed = _octile_pass(path, n, grid, window, seg, dir_of, prefix, tmp)
        mark += 1
        n = _remove_loops(tmp, out, where, mark * (cap + 1))
        _copy_path(tmp, n, path)
    return n, _path_length(path, n, grid.cost)


@numba.njit(cache=True, nogil=True)
def _shortcut(path, n, grid, where, mark):
    """One-move shortcuts (:func:`sb3_iql.paco.search.shortcut_path`) in place; ``(n_moves, length)``."""
    states, actions, next_state, blocked = path.states, path.actions, grid.next_state, grid.blocked
    n_actions = next_state.shape[1]
    base = mark
    for k in range(n + 1):
        where[states[k]] = base + k
    out = 0
    i = 0
    tmp_s = states.copy()
    tmp_a = actions.copy()
    while i < n:
        s = tmp_s[i]
        far, far_a = i + 1, tmp_a[i]
        for a in range(n_actions):
            if blocked[s, a]:
                continue
            k = where[next_state[s, a]] - base
            if k > far and k <= n and tmp_s[k] == next_state[s, a]:
                far, far_a = k, a
        actions[out] = far_a
        out += 1
        states[out] = tmp_s[far]
        i = far
    return out, _path_length(path, out, grid.cost)


@numba.njit(cache=True, nogil=True)
def _prefix_lengths(path, n, cost, pref):
    pref[0] = 0.0
    for k in range(n):
        pref[k + 1] = pref[k] + cost[path.states[k], path.actions[k]]


@numba.njit(cache=True, nogil=True)
def _append(src, lo, hi, out, n_out):
    """Append the moves ``lo .. hi - 1`` of path ``src`` to ``out`` (``n_out`` moves so far); the new count."""
    for k in range(lo, hi):
        out.actions[n_out] = src.actions[k]
        n_out += 1
        out.states[n_out] = src.states[k + 1]
    return n_out


@numba.njit(cache=True, nogil=True)
def relink(a, na, b, nb, cost, out, work, mark):
    """Splice two start → goal paths (:class:`PathBuffers` ``a`` of ``na`` moves and ``b`` of ``nb``) at their
    shared cells, keeping the cheaper segment between consecutive shared cells (path relinking).
    Both paths are loop-free; where the second visits the next shared cell *before* the previous
    one, the first path's segment is kept. Loops the splice makes are cut. The result is never
    longer than the first path. Returns its number of moves (written to the path ``out``); ``work``
    is a :class:`Splice` (its ``tmp`` unused here), ``mark`` a fresh stamp base."""
    pref_a, pref_b, where = work.pref_a, work.pref_b, work.where
    _prefix_lengths(a, na, cost, pref_a)
    _prefix_lengths(b, nb, cost, pref_b)
    for j in range(nb + 1):
        where[b.states[j]] = mark + j
    n_out = 0
    out.states[0] = a.states[0]
    ic, jc = 0, 0
    for i in range(1, na + 1):
        st = a.states[i]
        j = where[st] - mark
        if not (0 <= j <= nb and b.states[j] == st):
            continue
        if j > jc and pref_b[j] - pref_b[jc] < pref_a[i] - pref_a[ic] - 1e-12:
            n_out = _append(b, jc, j, out, n_out)
        else:
            n_out = _append(a, ic, i, out, n_out)
        ic, jc = i, j
    return _remove_loops(out, n_out, where, mark + nb + 1)


@numba.njit(cache=True, nogil=True)
def _splice(x, nx, lx, y, ny, ly, cost, work, mark, out):
    """:func:`relink` of paths ``x`` and ``y`` (lengths ``lx``, ``ly``), ``x`` first if strictly shorter,
    else ``y`` (the result is no longer than the first); written to ``out``; returns its moves."""
    if lx < ly:
        m = relink(x, nx, y, ny, cost, work.tmp, work, mark)
    else:
        m = relink(y, ny, x, nx, cost, work.tmp, work, mark)
    _copy_path(work.tmp, m, out)
    return m


@numba.njit(cache=True, nogil=True)
def _path_length(path, n, cost):
    total = 0.0
    for k in range(n):
        total += cost[path.states[k], path.actions[k]]
    return total


@numba.njit(cache=True, nogil=True)
def _copy_path(src, n, dst):
    """Copy a path of ``n`` moves (``n + 1`` states)."""
    for k in range(n + 1):
        dst.states[k] = src.states[k]
    for k in range(n):
        dst.actions[k] = src.actions[k]


@numba.njit(cache=True, nogil=True)
def _new_work(n_states, n_actions):
    def buffer(n):
        return PathBuffers(np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64))

    splice = Splice(np.zeros(n_states, dtype=np.int64), np.empty(n_states + 2), np.empty(n_states + 2),
                    buffer(2 * n_states + 2))  # fmt: skip
    return _Work(np.zeros((n_states, n_actions)), np.zeros(n_states, dtype=np.int64), np.empty(n_actions),
                 buffer(n_states + 1), buffer(n_states + 1), splice)  # fmt: skip


@numba.njit(cache=True, nogil=True)
def _walk(grid, params, tau, rng, stamp, work):
    """One ant's walk from the start (eq. 4 over its allowed moves, backtracking at dead ends) into
    ``work.walk``, its cells stamped ``stamp`` in ``work.visited``; returns ``(moves, length,
    reached the goal, met a dead end, steps taken)``."""
    next_state, cost, blocked, eta_beta = grid.next_state, grid.cost, grid.blocked, grid.eta_beta
    visited, w, stack_s, stack_a = work.visited, work.w, work.walk.states, work.walk.actions
    alpha = params.alpha
    n_actions = next_state.shape[1]
    pos = grid.start
    depth = 0
    length = 0.0
    stack_s[0] = pos
    visited[pos] = stamp
    cornered = False
    steps = 0
    for _ in range(params.max_path_steps):
        steps += 1
        total = 0.0
        for a in range(n_actions):
            wa = 0.0
            if not blocked[pos, a] and visited[next_state[pos, a]] != stamp:
                t = tau[pos, a]
                wa = (t if alpha == 1.0 else t**alpha) * eta_beta[pos, a] + _TINY
            w[a] = wa
            total += wa
        if total <= 0.0:  # dead end: step back (the dead cell stays tabu)
            cornered = True
            depth -= 1
            if depth < 0:
                break  # back past the start: the goal is unreachable
            pos = stack_s[depth]
            length -= cost[pos, stack_a[depth]]
            continue
        u = rng.random() * total
        acc = 0.0
        pick = n_actions - 1
        for a in range(n_actions):
            acc += w[a]
            if w[a] > 0.0 and u < acc:
                pick = a
                break
        while w[pick] <= 0.0:  # rounding at the top end of the wheel
            pick -= 1
        stack_a[depth] = pick
        length += cost[pos, pick]
        pos = next_state[pos, pick]
        depth += 1
        stack_s[depth] = pos
        visited[pos] = stamp
        if pos == grid.goal:
            return depth, length, True, cornered, steps
    return depth, length, False, cornered, steps


class _Ants(NamedTuple):
    """What an iteration's ants did (:func:`_ants`)."""

    it_n: int  #: moves of the iteration's best path (``work.it``)
    it_best: float  #: its length
    successful: int
    dead_ends: int
    length_sum: float  #: the summed walks of the successful ants
    steps: int
    stamp: int
    mark: int


@numba.njit(cache=True, nogil=True)
def _ants(grid, params, tau, rng, work, stamp, mark):
    """Every ant of one iteration walks on ``τ``; their deposits ``Q / L_k`` go to ``work.delta`` and the
    iteration's best path (the shortest walk, or the walks spliced together) to ``work.it``."""
    n_states = grid.next_state.shape[0]
    it_best = np.inf
    it_n = 0
    ok_count = 0
    dead_count = 0
    len_sum = 0.0
    steps = 0
    for _ant in range(params.n_ants):
        stamp += 1
        depth, length, reached, cornered, walked = _walk(grid, params, tau, rng, stamp, work)
        steps += walked
        if cornered:
            dead_count += 1
        if not reached:
            continue
        ok_count += 1
        len_sum += length
        amount = params.deposit / length
        for k in range(depth):
            work.delta[work.walk.states[k], work.walk.actions[k]] += amount
        if params.relinking and it_n > 0:  # splice: the shorter of the two paths first
            mark += 4 * n_states + 8
            it_n = _splice(work.walk, depth, length, work.it, it_n, it_best, grid.cost, work.splice, mark, work.it)
            it_best = _path_length(work.it, it_n, grid.cost)
        elif length < it_best:
            it_best = length
            it_n = depth
            _copy_path(work.walk, depth, work.it)
    return _Ants(it_n, it_best, ok_count, dead_count, len_sum, steps, stamp, mark)


@numba.njit(cache=True, nogil=True)
def _update_pheromone(tau, delta, params, it):
    """Eq. 6 with the ρ of eq. 5 (or the fixed one): ``τ ← (1 − ρ(t)) τ + Δτ``; clears ``Δτ``."""
    if params.rho_fixed >= 0.0:
        rho = params.rho_fixed
    else:
        rho = params.lambda1 / (1.0 + math.exp(params.lam * it / (3.0 * params.n_ants)))
    keep = 1.0 - rho
    n_states, n_actions = tau.shape
    for s in range(n_states):
        for a in range(n_actions):
            tau[s, a] = keep * tau[s, a] + delta[s, a]
            delta[s, a] = 0.0


@numba.njit(cache=True, nogil=True)
def _keep_best(grid, params, state, work, it_n, cand_len, mark):
    """Polish the iteration's best path, relink it with the best so far, and keep it if shorter; the new mark."""
    n_states = grid.next_state.shape[0]
    where = work.splice.where
    if params.polish == POLISH_SHORTCUT:
        mark += n_states + 2
        it_n, cand_len = _shortcut(work.it, it_n, grid, where, mark)
    elif params.polish == POLISH_OCTILE:
        mark += 1
        it_n, cand_len = smooth_path(work.it, it_n, grid, params.window, where, mark)
        mark += 8
    best = PathBuffers(state.best_states, state.best_actions)
    best_len, best_n = state.best[0], int(state.best[1])
    if params.relinking and best_n > 0:  # and the best so far with this iteration's
        mark += 4 * n_states + 8
        it_n = _splice(work.it, it_n, cand_len, best, best_n, best_len, grid.cost, work.splice, mark, work.it)
        cand_len = _path_length(work.it, it_n, grid.cost)
    if cand_len < best_len - 1e-9:
        state.best[0] = cand_len
        state.best[1] = it_n
        _copy_path(work.it, it_n, best)
    return mark


@numba.njit(cache=True, nogil=True)
def colony(grid, params, state, rng, it_from, it_to, given_tau=False):
    """The colony of :func:`sb3_iql.paco.search.run_paco` on the :class:`ColonyMap` ``grid`` with the
    :class:`ColonyParams` ``params``, iterations ``it_from .. it_to - 1`` of the run whose
    :class:`ColonyState` is ``state`` (the pheromone and best path carry over between calls; the
    pheromone is initialised to ``tau0`` when ``it_from == 0``, unless ``given_tau``: a re-plan from a
    starting pheromone). Draws from the numpy generator ``rng``; returns the ant steps taken (moves
    plus backtracks)."""
    n_states, n_actions = grid.next_state.shape
    tau = state.tau
    if it_from == 0 and not given_tau:
        for s in range(n_states):
            for a in range(n_actions):
                tau[s, a] = 0.0 if grid.blocked[s, a] else params.tau0
    work = _new_work(n_states, n_actions)
    ant_steps = 0
    stamp = 0
    mark = 1
    for it in range(it_from, it_to):
        ants = _ants(grid, params, tau, rng, work, stamp, mark)
        stamp, mark = ants.stamp, ants.mark
        ant_steps += ants.steps
        _update_pheromone(tau, work.delta, params, it)
        state.n_successful[it] = ants.successful
        state.n_dead_ends[it] = ants.dead_ends
        if ants.successful > 0:
            state.mean_lengths[it] = ants.length_sum / ants.successful
            mark = _keep_best(grid, params, state, work, ants.it_n, ants.it_best, mark)
        else:
            state.mean_lengths[it] = np.nan
        state.best_lengths[it] = state.best[0]
    return ant_steps
