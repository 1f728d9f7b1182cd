"""PACO's numpy reference colony: every ant of an iteration stepped together as arrays.

The same algorithm as the compiled :func:`sb3_iql.engine.colony.colony` (eqs. 4–6, tabu lists,
backtracking, the one-move shortcut polish), kept as the reference the tests compare it with in
distribution, and as a readable statement of the algorithm. Also home to the pure numpy pieces of
PACO that :mod:`sb3_iql.paco.search` exports: :func:`rho_schedule` (eq. 5), :func:`evaporate_and_deposit`
(eq. 6) and :func:`shortcut_path`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from sb3_iql.engine.colony_records import POLISH_NONE, ColonyMap, ColonyParams, ColonyState

#: Added to the weight of every legal edge, so an allowed edge stays choosable even if
#: τ^α η^β underflowed to 0 (far below any weight that can matter otherwise).
_TINY = 1e-300


def rho_schedule(t: float | np.ndarray, lambda1: float, lam: float, n_ants: int) -> Any:
    """Dynamic pheromone volatility, eq. 5: ``ρ(t) = λ1 / (1 + exp(λ t / (3 m)))``.

    :param t: iteration index ``t`` (0-based; a scalar or an array).
    :param lambda1: the adjustment coefficient λ1; ``ρ(0) = λ1 / 2``.
    :param lam: the rate λ ≥ 0 (λ > 0: strictly decreasing in ``t`` towards 0; λ = 0: constant λ1/2).
    :param n_ants: the number of ants ``m``.
    :returns: a float for scalar ``t``, else an array of the shape of ``t``.
    """
    x = np.asarray(t, dtype=np.float64) * (float(lam) / (3.0 * n_ants))
    out = float(lambda1) * np.exp(-np.logaddexp(0.0, x))  # λ1 / (1 + e^x) without overflow
    return float(out) if np.ndim(out) == 0 else out


def evaporate_and_deposit(
    tau: np.ndarray, states: np.ndarray, actions: np.ndarray, amounts: np.ndarray, rho: float
) -> np.ndarray:
    """``(1 − ρ) τ + Δτ``, ``Δτ`` the sum of ``amounts`` on the edges ``(states[i], actions[i])``."""
    n_states, n_actions = tau.shape
    flat = np.asarray(states, dtype=np.int64) * n_actions + np.asarray(actions, dtype=np.int64)
    delta = np.bincount(flat, weights=amounts, minlength=n_states * n_actions)
    return (1.0 - rho) * tau + delta.reshape(n_states, n_actions)


def shortcut_path(
    states: Sequence[int] | np.ndarray, next_state: np.ndarray, blocked: np.ndarray, cost: np.ndarray
) -> tuple[np.ndarray, np.ndarray, float]:
    """Greedy neighbour shortcuts of a loop-free path: from each cell jump to the *latest* later
    cell of the path that one legal move reaches.

    A single move (length ≤ √2) replacing two or more moves (length ≥ 2) is strictly shorter, so
    the result is never longer than the input; it only uses the move tables (no planner).

    :param states: the path's states, start … goal, no state twice.
    :param next_state: ``(S, A)`` next-state table; ``blocked`` and ``cost`` likewise.
    :returns: ``(states, actions, length)`` of the shortened path.
    """
    states = np.asarray(states, dtype=np.int64)
    where = np.full(next_state.shape[0], -1, dtype=np.int64)
    where[states] = np.arange(len(states))
    reach = np.where(blocked[states], -1, where[next_state[states]])  # path index of each move
    far, far_action = reach.max(axis=1), reach.argmax(axis=1)
    out_s, out_a = [int(states[0])], []
    i = 0
    while i < len(states) - 1:  # far[i] > i: the path's own next cell is one legal move away
        out_a.append(int(far_action[i]))
        i = int(far[i])
        out_s.append(int(states[i]))
    s_arr, a_arr = np.asarray(out_s, dtype=np.int64), np.asarray(out_a, dtype=np.int64)
    return s_arr, a_arr, float(cost[s_arr[:-1], a_arr].sum())


def colony_numpy(
    grid: ColonyMap, params: ColonyParams, state: ColonyState, rng: np.random.Generator, n_iterations: int
) -> int:
    """The whole colony (``params.polish``: one-move shortcuts or none; no relinking) on the same
    records as the compiled :func:`~sb3_iql.engine.colony.colony`: fills ``state`` (the pheromone, the
    best path and the per-iteration arrays) and returns the ant steps taken."""
    nxt, cost, blocked = grid.next_state, grid.cost, grid.blocked
    alpha, deposit, lambda1, lam, n_ants = params.alpha, params.deposit, params.lambda1, params.lam, params.n_ants
    tau = np.where(blocked, 0.0, float(params.tau0))
    free_edge = ~blocked
    best_length = math.inf
    best_states = np.empty(0, dtype=np.int64)
    best_acts = np.empty(0, dtype=np.int64)
    ant_steps = 0
    for it in range(n_iterations):
        weight = tau * grid.eta_beta if alpha == 1.0 else tau ** float(alpha) * grid.eta_beta
        weight[free_edge] += _TINY  # an allowed edge stays choosable if τ^α η^β underflowed to 0
        stack_s, stack_a, depth, length, reached, cornered, walked = _walk(weight, grid, free_edge, params, rng)
        ant_steps += walked
        rho_t = params.rho_fixed if params.rho_fixed >= 0.0 else float(rho_schedule(it, lambda1, lam, n_ants))
        ok = np.flatnonzero(reached)
        state.n_successful[it] = len(ok)
        state.n_dead_ends[it] = int(cornered.sum())
        if len(ok) == 0:
            tau = (1.0 - rho_t) * tau
            state.best_lengths[it] = best_length
            continue
        lk = length[ok]
        state.mean_lengths[it] = lk.mean()
        ant = ok[int(np.argmin(lk))]
        d = int(depth[ant])
        cand_s, cand_a, cand_len = stack_s[: d + 1, ant], stack_a[:d, ant], float(length[ant])
        if params.polish != POLISH_NONE:
            cand_s, cand_a, cand_len = shortcut_path(cand_s, nxt, blocked, cost)
        if cand_len < best_length - 1e-9:
            best_length, best_states, best_acts = cand_len, cand_s.copy(), cand_a.copy()
        # eq. 6 on the ants' own walks: Q / L_k on each edge of each successful ant's path
        dk = depth[ok]
        n_rows = int(dk.max())
        mask = np.arange(n_rows)[:, None] < dk[None, :]
        amounts = np.broadcast_to(deposit / lk, mask.shape)[mask]
        tau = evaporate_and_deposit(tau, stack_s[:n_rows][:, ok][mask], stack_a[:n_rows][:, ok][mask], amounts, rho_t)
        state.best_lengths[it] = best_length
    state.tau[...] = tau
    state.best[:] = best_length, len(best_acts)
    state.best_states[: len(best_states)] = best_states
    state.best_actions[: len(best_acts)] = best_acts
    return ant_steps


def _walk(
    weight: np.ndarray, grid: ColonyMap, free_edge: np.ndarray, params: ColonyParams, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """One iteration's walks of all ants at once (tabu lists, backtracking at dead ends).

    Returns the path stacks ``stack_s (n, m)`` (states; ant ``k``'s path is
    ``stack_s[:depth[k] + 1, k]``) and ``stack_a`` (its actions, ``stack_a[:depth[k], k]``), and
    per ant ``depth``, ``length``, ``reached`` and ``cornered`` (met a dead end and backtracked), and
    the number of ant steps taken (moves plus backtracks).
    """
    nxt, cost, start, goal = grid.next_state, grid.cost, grid.start, grid.goal
    n_ants, max_steps = params.n_ants, params.max_path_steps
    n_states, n_actions = nxt.shape
    pos = np.full(n_ants, start, dtype=np.int64)
    visited = np.zeros(n_ants * n_states, dtype=bool)  # ant k's tabu list: visited[k·S : (k+1)·S]
    visited[np.arange(n_ants) * n_states + start] = True
    # a path never repeats a cell, so depth <= min(max_steps, n_states - 1); the stacks grow on demand
    cap = min(max_steps, n_states - 1) + 1
    stack_s = np.empty((min(cap, 256), n_ants), dtype=np.int64)
    stack_a = np.empty_like(stack_s)
    stack_s[0] = start
    depth = np.zeros(n_ants, dtype=np.int64)
    length = np.zeros(n_ants)
    reached = np.zeros(n_ants, dtype=bool)
    cornered = np.zeros(n_ants, dtype=bool)  # met at least one dead end
    idx = np.arange(n_ants)  # the ants still walking
    walked = 0
    for step in range(max_steps):
        walked += len(idx)
        if step + 1 >= len(stack_s) and len(stack_s) < cap:  # depth after this step <= step + 1
            extra = min(len(stack_s), cap - len(stack_s))
            stack_s = np.concatenate((stack_s, np.empty((extra, n_ants), dtype=np.int64)))
            stack_a = np.concatenate((stack_a, np.empty((extra, n_ants), dtype=np.int64)))
        cur = pos[idx]
        allowed = free_edge[cur] & ~visited[nxt[cur] + (idx * n_states)[:, None]]
        cum = np.cumsum(weight[cur] * allowed, axis=1)
        total = cum[:, -1]
        can = total > 0
        backtracked = None
        if not can.all():  # dead ends: step back one cell (the dead cell stays tabu)
            back = idx[~can]
            cornered[back] = True
            depth[back] -= 1
            backtracked = back[depth[back] >= 0]  # past the start: the goal is unreachable, fail
            d = depth[backtracked]
            prev = stack_s[d, backtracked]
            length[backtracked] -= cost[prev, stack_a[d, backtracked]]
            pos[backtracked] = prev
            idx, cur, cum, total = idx[can], cur[can], cum[can], total[can]
        # roulette wheel: the first action whose cumulative weight exceeds u · total
        r = rng.random(len(idx)) * total
        a = np.minimum((cum <= r[:, None]).sum(axis=1), n_actions - 1)
        new = nxt[cur, a]
        d = depth[idx]
        stack_a[d, idx] = a
        stack_s[d + 1, idx] = new
        depth[idx] = d + 1
        visited[idx * n_states + new] = True
        length[idx] += cost[cur, a]
        pos[idx] = new
        arrived = new == goal
        reached[idx[arrived]] = True
        idx = idx[~arrived]
        if backtracked is not None:
            idx = np.concatenate((idx, backtracked))
        if len(idx) == 0:
            break
    return stack_s, stack_a, depth, length, reached, cornered, walked
