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
"""

from __future__ import annotations

import math

import numba
import numpy as np

_TINY = 1e-300
SQRT2 = math.sqrt(2.0)


@numba.njit(cache=True, nogil=True)
def _remove_loops(states, actions, n, where, mark):
    """Cut every loop out of the path ``states[:n+1]`` / ``actions[:n]`` in place; the new move count."""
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
def _segment(r0, c0, r1, c1, shape, next_state, blocked, n_cols, seg_s, seg_a, dir_of):
    """Moves of an octile segment from (r0, c0) to (r1, c1) in one of three shapes (0 diagonals
    first, 1 straight first, 2 interleaved); the number of moves, or -1 if a move is blocked."""
    dr, dc = r1 - r0, c1 - c0
    sr = 1 if dr > 0 else (-1 if dr < 0 else 0)
    sc = 1 if dc > 0 else (-1 if dc < 0 else 0)
    adr, adc = abs(dr), abs(dc)
    n_diag = min(adr, adc)
    n_straight = max(adr, adc) - n_diag
    diag_a = dir_of[sr + 1, sc + 1]
    straight_a = dir_of[sr + 1, 1] if adr > adc else dir_of[1, sc + 1]
    total = n_diag + n_straight
    s = r0 * n_cols + c0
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
def smooth_path(states, actions, n, next_state, blocked, cost, n_cols, window, where, mark):
    """Polish a loop-free path ``states[:n+1]`` / ``actions[:n]`` in place with octile segments.

    From each cell it looks up to ``window`` cells ahead (farthest first) for a later cell that an
    octile segment (the shortest possible move sequence between two cells: the diagonal moves and
    the straight moves of their offset, in one of three orders) reaches through free cells only and
    more cheaply than the path; the first such segment replaces that stretch. Loops the replacement
    makes are cut, and passes repeat until nothing changes. A replacement is strictly shorter, so
    the result is never longer than the input; only the move tables are read (no search, no planner).
    Returns ``(n_moves, length)`` of the polished path (``where`` is a stamp scratch of one entry per
    state; ``mark`` is advanced by the caller).
    """
    cap = states.shape[0]
    seg_s = np.empty(2 * window + 2, dtype=np.int64)
    seg_a = np.empty(2 * window + 2, dtype=np.int64)
    dir_of = np.empty((3, 3), dtype=np.int64)
    # action index of each (sign dr, sign dc), clockwise from north (sb3_iql.grid.moves)
    dir_of[0, 1], dir_of[0, 2], dir_of[1, 2], dir_of[2, 2] = 0, 1, 2, 3
    dir_of[2, 1], dir_of[2, 0], dir_of[1, 0], dir_of[0, 0] = 4, 5, 6, 7
    dir_of[1, 1] = 0
    prefix = np.empty(cap, dtype=np.float64)
    tmp_s = np.empty(cap, dtype=np.int64)
    tmp_a = np.empty(cap, dtype=np.int64)
    changed = True
    passes = 0
    while changed and passes < 8:
        changed = False
        passes += 1
        prefix[0] = 0.0
        for k in range(n):
            prefix[k + 1] = prefix[k] + cost[states[k], actions[k]]
        i = 0
        out = 0  # the new path is written into tmp_s / tmp_a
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
                    m = _segment(ri, ci, rj, cj, shape, next_state, blocked, n_cols, seg_s, seg_a, dir_of)
                    if m >= 0:
                        for k in range(m):
                            tmp_a[out] = seg_a[k]
                            out += 1
                            tmp_s[out] = seg_s[k + 1]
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
        mark += 1
        n = _remove_loops(tmp_s, tmp_a, out, where, mark * (cap + 1))
        _copy_path(tmp_s, tmp_a, n, states, actions)
    length = 0.0
    for k in range(n):
        length += cost[states[k], actions[k]]
    return n, length


@numba.njit(cache=True, nogil=True)
def _shortcut(states, actions, n, next_state, blocked, cost, where, mark):
    """One-move shortcuts (:func:`sb3_iql.paco.search.shortcut_path`) in place; ``(n_moves, length)``."""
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
    length = 0.0
    for k in range(out):
        length += cost[states[k], actions[k]]
    return out, length


@numba.njit(cache=True, nogil=True)
def relink(a_s, a_a, na, b_s, b_a, nb, cost, where, mark, out_s, out_a, pref_a, pref_b):
    """Splice two start → goal paths at their shared cells, keeping the cheaper segment between
    consecutive shared cells (path relinking). Both paths are loop-free; where the second visits the
    next shared cell *before* the previous one, the first path's segment is kept. Loops the splice
    makes are cut. The result is never longer than the first path. Returns its number of moves
    (``out_s[:n+1]``, ``out_a[:n]``); ``where`` is a stamp scratch, ``mark`` a fresh stamp base."""
    pref_a[0] = 0.0
    for k in range(na):
        pref_a[k + 1] = pref_a[k] + cost[a_s[k], a_a[k]]
    pref_b[0] = 0.0
    for k in range(nb):
        pref_b[k + 1] = pref_b[k] + cost[b_s[k], b_a[k]]
    for j in range(nb + 1):
        where[b_s[j]] = mark + j
    out = 0
    out_s[0] = a_s[0]
    ic, jc = 0, 0
    for i in range(1, na + 1):
        st = a_s[i]
        j = where[st] - mark
        if not (0 <= j <= nb and b_s[j] == st):
            continue
        if j > jc and pref_b[j] - pref_b[jc] < pref_a[i] - pref_a[ic] - 1e-12:
            for k in range(jc, j):
                out_a[out] = b_a[k]
                out += 1
                out_s[out] = b_s[k + 1]
        else:
            for k in range(ic, i):
                out_a[out] = a_a[k]
                out += 1
                out_s[out] = a_s[k + 1]
        ic, jc = i, j
    return _remove_loops(out_s, out_a, out, where, mark + nb + 1)


@numba.njit(cache=True, nogil=True)
def _splice(x_s, x_a, nx, lx, y_s, y_a, ny, ly, cost, where, mark, tmp_s, tmp_a, pref_a, pref_b, out_s, out_a):
    """:func:`relink` of paths ``x`` and ``y`` (lengths ``lx``, ``ly``), ``x`` first if strictly shorter,
    else ``y`` (the result is no longer than the first); written to ``out``; returns its moves."""
    if lx < ly:
        m = relink(x_s, x_a, nx, y_s, y_a, ny, cost, where, mark, tmp_s, tmp_a, pref_a, pref_b)
    else:
        m = relink(y_s, y_a, ny, x_s, x_a, nx, cost, where, mark, tmp_s, tmp_a, pref_a, pref_b)
    _copy_path(tmp_s, tmp_a, m, out_s, out_a)
    return m


@numba.njit(cache=True, nogil=True)
def _path_length(states, actions, n, cost):
    total = 0.0
    for k in range(n):
        total += cost[states[k], actions[k]]
    return total


@numba.njit(cache=True, nogil=True)
def _copy_path(src_s, src_a, n, dst_s, dst_a):
    """Copy a path of ``n`` moves (``n + 1`` states)."""
    for k in range(n + 1):
        dst_s[k] = src_s[k]
    for k in range(n):
        dst_a[k] = src_a[k]


@numba.njit(cache=True, nogil=True)
def colony(
    next_state,  # (S, A) int64
    cost,  # (S, A) float64
    blocked,  # (S, A) bool
    eta_beta,  # (S, A) float64: η_j^β of the move (0 on blocked moves)
    n_cols,
    start,
    goal,
    n_ants,
    alpha,
    deposit,
    lambda1,
    lam,
    rho_fixed,  # < 0: the dynamic ρ(t) of eq. 5
    tau0,
    max_path_steps,
    polish,  # 0 none, 1 one-move shortcuts, 2 octile segments
    window,  # look-ahead of the octile polish
    relinking,  # splice the iteration's walks into its best path, and that into the best so far
    rng,
    it_from,  # the iterations it_from .. it_to - 1 of this call (the pheromone and best path carry over)
    it_to,
    best,  # float64 [best_length, best_moves], in and out
    tau,  # (S, A) float64: the pheromone (initialised when it_from == 0)
    best_states,  # (S,) int64 out
    best_actions,  # (S,) int64 out
    best_lengths,  # (n_iterations,) out
    mean_lengths,
    n_successful,  # int64 out
    n_dead_ends,  # int64 out
    given_tau=False,  # tau holds the starting pheromone (a re-plan): do not initialise it
):
    """The colony of :func:`sb3_iql.paco.search.run_paco`, iterations ``it_from .. it_to - 1``; returns the
    ant steps taken (moves plus backtracks)."""
    n_states, n_actions = next_state.shape
    if it_from == 0 and not given_tau:
        for s in range(n_states):
            for a in range(n_actions):
                tau[s, a] = 0.0 if blocked[s, a] else tau0
    delta = np.zeros((n_states, n_actions))
    visited = np.zeros(n_states, dtype=np.int64)
    where = np.zeros(n_states, dtype=np.int64)
    stack_s = np.empty(n_states + 1, dtype=np.int64)
    stack_a = np.empty(n_states + 1, dtype=np.int64)
    it_s = np.empty(n_states + 1, dtype=np.int64)
    it_a = np.empty(n_states + 1, dtype=np.int64)
    w = np.empty(n_actions)
    tmp_s = np.empty(2 * n_states + 2, dtype=np.int64)
    tmp_a = np.empty(2 * n_states + 2, dtype=np.int64)
    pref_a = np.empty(n_states + 2)
    pref_b = np.empty(n_states + 2)
    best_len = best[0]
    best_n = int(best[1])
    ant_steps = 0
    stamp = 0
    mark = 1
    for it in range(it_from, it_to):
        it_best = np.inf
        it_n = 0
        ok_count = 0
        dead_count = 0
        len_sum = 0.0
        for _ant in range(n_ants):
            stamp += 1
            pos = start
            depth = 0
            length = 0.0
            stack_s[0] = start
            visited[start] = stamp
            reached = False
            cornered = False
            for _ in range(max_path_steps):
                ant_steps += 1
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
                if pos == goal:
                    reached = True
                    break
            if cornered:
                dead_count += 1
            if not reached:
                continue
            ok_count += 1
            len_sum += length
            amount = deposit / length
            for k in range(depth):
                delta[stack_s[k], stack_a[k]] += amount
            if relinking and it_n > 0:  # splice: the shorter of the two paths first
                mark += 4 * n_states + 8
                it_n = _splice(
                    stack_s, stack_a, depth, length, it_s, it_a, it_n, it_best, cost, where, mark, tmp_s, tmp_a,
                    pref_a, pref_b, it_s, it_a,
                )  # fmt: skip
                it_best = _path_length(it_s, it_a, it_n, cost)
            elif length < it_best:
                it_best = length
                it_n = depth
                _copy_path(stack_s, stack_a, depth, it_s, it_a)
        rho = rho_fixed if rho_fixed >= 0.0 else lambda1 / (1.0 + math.exp(lam * it / (3.0 * n_ants)))
        keep = 1.0 - rho
        for s in range(n_states):
            for a in range(n_actions):
                tau[s, a] = keep * tau[s, a] + delta[s, a]
                delta[s, a] = 0.0
        n_successful[it] = ok_count
        n_dead_ends[it] = dead_count
        if ok_count > 0:
            mean_lengths[it] = len_sum / ok_count
            cand_len = it_best
            if polish == 1:
                mark += n_states + 2
                it_n, cand_len = _shortcut(it_s, it_a, it_n, next_state, blocked, cost, where, mark)
            elif polish == 2:
                mark += 1
                it_n, cand_len = smooth_path(it_s, it_a, it_n, next_state, blocked, cost, n_cols, window, where, mark)
                mark += 8
            if relinking and best_n > 0:  # and the best so far with this iteration's
                mark += 4 * n_states + 8
                it_n = _splice(
                    it_s, it_a, it_n, cand_len, best_states, best_actions, best_n, best_len, cost, where, mark, tmp_s,
                    tmp_a, pref_a, pref_b, it_s, it_a,
                )  # fmt: skip
                cand_len = _path_length(it_s, it_a, it_n, cost)
            if cand_len < best_len - 1e-9:
                best_len = cand_len
                best_n = it_n
                _copy_path(it_s, it_a, it_n, best_states, best_actions)
        else:
            mean_lengths[it] = np.nan
        best_lengths[it] = best_len
    best[0] = best_len
    best[1] = best_n
    return ant_steps
