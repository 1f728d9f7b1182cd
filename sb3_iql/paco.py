"""PACO: the paper's ant colony search with dynamic pheromone volatility (§3.1, eqs. 4–6).

Pure numpy, no SB3: :func:`run_paco` is the algorithm, :func:`rho_schedule` eq. 5,
:func:`update_pheromone` one step of eq. 6, :func:`shortcut_path` the optional polish of the
best path and :func:`check_paco_args` the argument check; :class:`PACOResult` holds what
:func:`run_paco` returns. The warm start that turns the result into an initial Q-table lives in
:mod:`sb3_iql.warm_start` (``PACOWarmStart``).

The graph is the env's move model (:func:`sb3_iql.moves.transition_tables`): the nodes are the
cells, the edges the legal (not blocked) ``(state, action)`` moves — 8 compass moves, a diagonal
only if both orthogonal cells it passes are free. Pheromone lives on those directed edges.
"""

from __future__ import annotations

import inspect
import math
import numbers
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from sb3_iql.maps import Cell, GridMap
from sb3_iql.moves import transition_tables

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


def _evaporate_and_deposit(
    tau: np.ndarray, states: np.ndarray, actions: np.ndarray, amounts: np.ndarray, rho: float
) -> np.ndarray:
    """``(1 − ρ) τ + Δτ``, ``Δτ`` the sum of ``amounts`` on the edges ``(states[i], actions[i])``."""
    n_states, n_actions = tau.shape
    flat = np.asarray(states, dtype=np.int64) * n_actions + np.asarray(actions, dtype=np.int64)
    delta = np.bincount(flat, weights=amounts, minlength=n_states * n_actions)
    return (1.0 - rho) * tau + delta.reshape(n_states, n_actions)


def update_pheromone(
    tau: np.ndarray,
    paths_edges: Sequence[Sequence[tuple[int, int]] | np.ndarray],
    lengths: Sequence[float] | np.ndarray,
    rho: float,
    deposit: float,
) -> np.ndarray:
    """One pheromone update, eq. 6: ``τ ← (1 − ρ) τ + Σ_k Q / L_k`` on the edges of each path.

    :func:`run_paco` performs exactly this update (through the same kernel) once per iteration.

    :param tau: pheromone ``(n_states, n_actions)``; not modified.
    :param paths_edges: one entry per successful ant: its ``(state, action)`` edges, a list of
        pairs or an ``(n, 2)`` integer array. An edge on several ants' paths gets every deposit.
    :param lengths: the ants' path lengths ``L_k`` (> 0), one per path.
    :param rho: the volatility ρ in ``[0, 1]``.
    :param deposit: the paper's ``Q`` (> 0).
    :returns: the new pheromone array (float64).
    """
    tau = np.asarray(tau, dtype=np.float64)
    if tau.ndim != 2:
        raise ValueError(f"tau must be 2-D (n_states, n_actions), got shape {tau.shape}")
    if len(paths_edges) != len(lengths):
        raise ValueError(f"got {len(paths_edges)} paths but {len(lengths)} lengths")
    if not 0.0 <= rho <= 1.0:
        raise ValueError(f"rho must be in [0, 1], got {rho!r}")
    if not (deposit > 0 and math.isfinite(deposit)):
        raise ValueError(f"deposit (Q) must be a finite number > 0, got {deposit!r}")
    states, actions, amounts = [], [], []
    for edges, length in zip(paths_edges, lengths, strict=True):
        arr = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
        if not length > 0:
            raise ValueError(f"path lengths must be > 0, got {length!r}")
        if arr.size and (arr.min() < 0 or arr[:, 0].max() >= tau.shape[0] or arr[:, 1].max() >= tau.shape[1]):
            raise ValueError(f"an edge (state, action) is outside the pheromone array of shape {tau.shape}")
        states.append(arr[:, 0])
        actions.append(arr[:, 1])
        amounts.append(np.full(len(arr), deposit / float(length)))
    if not states:
        return (1.0 - rho) * tau
    return _evaporate_and_deposit(tau, np.concatenate(states), np.concatenate(actions), np.concatenate(amounts), rho)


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


@dataclass(frozen=True)
class PACOResult:
    """What :func:`run_paco` returns.

    :ivar pheromone: the final pheromone τ on every directed ``(state, action)`` edge, float64
        ``(n_states, n_actions)``; exactly 0 on blocked moves (they are not edges).
    :ivar best_path: the cells ``(row, col)`` of the best path found, start … goal (``[]`` if no
        ant reached the goal).
    :ivar best_actions: the action indices along ``best_path`` (one fewer than its cells):
        ``best_path[i + 1]`` is where ``best_actions[i]`` leads from ``best_path[i]``.
    :ivar best_length: the Euclidean length of ``best_path`` (``inf`` if none was found).
    :ivar best_lengths: the best-so-far length after each iteration, ``(iterations,)``.
    :ivar mean_lengths: the mean length of each iteration's successful ants (nan if none), as
        walked (before any shortcut).
    :ivar n_successful: how many ants reached the goal in each iteration.
    :ivar n_dead_ends: how many ants met at least one dead end (and backtracked) in each iteration.
    :ivar iterations: the iterations run.
    :ivar seconds: the wall-clock time of the run.
    """

    pheromone: np.ndarray
    best_path: list[Cell]
    best_actions: list[int]
    best_length: float
    best_lengths: np.ndarray
    mean_lengths: np.ndarray
    n_successful: np.ndarray
    n_dead_ends: np.ndarray
    iterations: int
    seconds: float


def run_paco(
    grid_map: GridMap,
    n_ants: int = 128,
    n_iterations: int = 60,
    alpha: float = 1.0,
    beta: float = 12.0,
    deposit: float = 10.0,
    lambda1: float = 1.0,
    lam: float = 30.0,
    rho: float | None = None,
    tau0: float = 1.0,
    seed: int | None = None,
    connectivity: int = 8,
    max_path_steps: int | None = None,
    shortcut: bool = True,
) -> PACOResult:
    """Ant colony search for a short start → goal path: the paper's PACO (§3.1, eqs. 4–6).

    Each iteration ``t`` sends ``m = n_ants`` ants from the start. They move together, as numpy
    arrays (one loop over steps, every ant advances at once). An ant at cell ``i`` picks a legal
    move to a cell ``j`` it has not visited yet (its tabu list) with probability (eq. 4)

        ``p_ij ∝ τ_ij^α · η_j^β``,   ``η_j = 1 / (d(j, goal) + 1)``,

    ``d`` the Euclidean distance in cells (so ``η = 1`` at the goal). ``τ_ij`` is the pheromone
    on the directed edge ``(i, action)``, initially ``tau0`` on every legal move.

    **Dead ends: backtracking.** An ant with no legal non-tabu move steps back to the previous
    cell of its path (the dead cell stays tabu, the step is removed from its path and length) and
    chooses again there: a randomised depth-first search. Its path therefore never holds a loop,
    and in a map where the goal is reachable every ant reaches it within ``2 · n_free_cells``
    steps (each cell is entered and left at most once). An ant that exhausts ``max_path_steps``
    (default ``2 · n_free_cells``) or backtracks past the start (goal unreachable) fails.

    **Pheromone update** (eq. 6, :func:`update_pheromone`) after every iteration:
    ``τ ← (1 − ρ(t)) τ + Σ_k Q / L_k`` over the edges of each successful ant ``k``'s path
    (``Q = deposit``, ``L_k`` the Euclidean path length), with the dynamic volatility of eq. 5,
    ``ρ(t) = λ1 / (1 + exp(λ t / (3m)))`` (:func:`rho_schedule`), or the constant ``rho`` if one
    is given (the fixed-ρ ablation).

    **Best path.** The shortest path of each iteration is polished with :func:`shortcut_path`
    (``shortcut=True``: greedy one-move shortcuts along the path's own cells, never longer, no
    planner) and kept if it beats the best so far. The pheromone is never changed by the polish.
    With ``shortcut=False`` the best path is exactly an ant's walk.

    The defaults (``n_ants=128, n_iterations=60, β=12, Q=10, λ1=1, λ=30, τ0=1``) put the best
    path within 5 % of the optimum in every one of 20 seeds on S10, S20 and S30, in ≈ 0.25 s on S30
    (``docs/paco.md``). Deterministic for a given ``seed`` (``np.random.default_rng(seed)``).

    :param grid_map: the map (start, goal, obstacles).
    :param n_ants: ants per iteration ``m`` (> 0).
    :param n_iterations: iterations (> 0).
    :param alpha: pheromone exponent α ≥ 0.
    :param beta: heuristic exponent β ≥ 0.
    :param deposit: the paper's ``Q`` (> 0), pheromone laid per unit of ``1/L_k``.
    :param lambda1: λ1 of eq. 5, in ``(0, 2]`` so that ``ρ(t) ≤ λ1/2 ≤ 1``.
    :param lam: λ ≥ 0 of eq. 5.
    :param rho: a fixed volatility in ``(0, 1]`` instead of eq. 5 (ablation), or None.
    :param tau0: the initial pheromone on every legal edge (> 0).
    :param seed: seed of ``np.random.default_rng``.
    :param connectivity: 8 (the paper) or 4.
    :param max_path_steps: the step budget of each ant per iteration (moves plus backtracks).
    :param shortcut: polish each iteration's best path with :func:`shortcut_path`.
    """
    _check_params(n_ants, n_iterations, alpha, beta, deposit, lambda1, lam, rho, tau0, connectivity, max_path_steps)
    if not isinstance(grid_map, GridMap):
        raise ValueError(f"grid_map must be a sb3_iql.GridMap, got {type(grid_map).__name__}")
    t_start = time.perf_counter()
    rng = np.random.default_rng(seed)
    tables = transition_tables(grid_map, connectivity)
    nxt, cost, blocked = tables.next_state, tables.cost, tables.blocked
    n_states = nxt.shape[0]
    n_free = int((grid_map.grid == 0).sum())
    max_steps = 2 * n_free if max_path_steps is None else int(max_path_steps)

    rows, cols = np.divmod(np.arange(n_states), grid_map.n_cols)
    eta = 1.0 / (np.hypot(rows - grid_map.goal[0], cols - grid_map.goal[1]) + 1.0)
    eta_beta = np.where(blocked, 0.0, eta[nxt] ** float(beta))  # η_j^β on edge (i, a) → j
    tau = np.where(blocked, 0.0, float(tau0))
    free_edge = ~blocked

    best_length = math.inf
    best_states = np.empty(0, dtype=np.int64)
    best_acts = np.empty(0, dtype=np.int64)
    best_lengths = np.full(n_iterations, np.inf)
    mean_lengths = np.full(n_iterations, np.nan)
    n_successful = np.zeros(n_iterations, dtype=np.int64)
    n_dead_ends = np.zeros(n_iterations, dtype=np.int64)

    for it in range(n_iterations):
        weight = tau * eta_beta if alpha == 1.0 else tau ** float(alpha) * eta_beta
        weight[free_edge] += _TINY  # an allowed edge stays choosable if τ^α η^β underflowed to 0
        stack_s, stack_a, depth, length, reached, cornered = _walk(
            weight, nxt, cost, free_edge, grid_map.start_state, grid_map.goal_state, n_ants, max_steps, rng
        )
        rho_t = float(rho) if rho is not None else float(rho_schedule(it, lambda1, lam, n_ants))
        ok = np.flatnonzero(reached)
        n_successful[it] = len(ok)
        n_dead_ends[it] = int(cornered.sum())
        if len(ok) == 0:
            tau = (1.0 - rho_t) * tau
            best_lengths[it] = best_length
            continue
        lk = length[ok]
        mean_lengths[it] = lk.mean()
        ant = ok[int(np.argmin(lk))]
        d = int(depth[ant])
        cand_s, cand_a, cand_len = stack_s[: d + 1, ant], stack_a[:d, ant], float(length[ant])
        if shortcut:
            cand_s, cand_a, cand_len = shortcut_path(cand_s, nxt, blocked, cost)
        if cand_len < best_length - 1e-9:
            best_length, best_states, best_acts = cand_len, cand_s.copy(), cand_a.copy()
        # eq. 6 on the ants' own walks: Q / L_k on each edge of each successful ant's path
        dk = depth[ok]
        n_rows = int(dk.max())
        mask = np.arange(n_rows)[:, None] < dk[None, :]
        amounts = np.broadcast_to(deposit / lk, mask.shape)[mask]
        tau = _evaporate_and_deposit(tau, stack_s[:n_rows][:, ok][mask], stack_a[:n_rows][:, ok][mask], amounts, rho_t)
        best_lengths[it] = best_length

    return PACOResult(
        pheromone=tau,
        best_path=[grid_map.to_cell(int(s)) for s in best_states],
        best_actions=[int(a) for a in best_acts],
        best_length=best_length,
        best_lengths=best_lengths,
        mean_lengths=mean_lengths,
        n_successful=n_successful,
        n_dead_ends=n_dead_ends,
        iterations=n_iterations,
        seconds=time.perf_counter() - t_start,
    )


def _walk(
    weight: np.ndarray,
    nxt: np.ndarray,
    cost: np.ndarray,
    free_edge: np.ndarray,
    start: int,
    goal: int,
    n_ants: int,
    max_steps: int,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One iteration's walks of all ants at once (tabu lists, backtracking at dead ends).

    Returns the path stacks ``stack_s (n, m)`` (states; ant ``k``'s path is
    ``stack_s[:depth[k] + 1, k]``) and ``stack_a`` (its actions, ``stack_a[:depth[k], k]``), and
    per ant ``depth``, ``length``, ``reached`` and ``cornered`` (met a dead end and backtracked).
    """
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
    for step in range(max_steps):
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
    return stack_s, stack_a, depth, length, reached, cornered


def _is_int(value: Any) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def _is_real(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)


def check_paco_args(**kwargs: Any) -> None:
    """Validate keyword arguments meant for :func:`run_paco` (all but ``grid_map``) without running it.

    Raises the same ``ValueError`` as :func:`run_paco` for a bad value, and one listing the valid
    names for an unknown argument. Missing arguments take :func:`run_paco`'s defaults.
    """
    params = {k: p.default for k, p in inspect.signature(run_paco).parameters.items() if k != "grid_map"}
    unknown = sorted(set(kwargs) - set(params))
    if unknown:
        raise ValueError(f"unknown PACO argument(s) {', '.join(unknown)}; valid: {', '.join(params)}")
    v = {**params, **kwargs}
    _check_params(
        v["n_ants"],
        v["n_iterations"],
        v["alpha"],
        v["beta"],
        v["deposit"],
        v["lambda1"],
        v["lam"],
        v["rho"],
        v["tau0"],
        v["connectivity"],
        v["max_path_steps"],
    )


def _check_params(
    n_ants: Any,
    n_iterations: Any,
    alpha: Any,
    beta: Any,
    deposit: Any,
    lambda1: Any,
    lam: Any,
    rho: Any,
    tau0: Any,
    connectivity: Any,
    max_path_steps: Any,
) -> None:
    if not (_is_int(n_ants) and n_ants > 0):
        raise ValueError(f"n_ants must be an integer > 0, got {n_ants!r}")
    if not (_is_int(n_iterations) and n_iterations > 0):
        raise ValueError(f"n_iterations must be an integer > 0, got {n_iterations!r}")
    if not (_is_real(alpha) and alpha >= 0):
        raise ValueError(f"alpha (pheromone exponent) must be a finite number >= 0, got {alpha!r}")
    if not (_is_real(beta) and beta >= 0):
        raise ValueError(f"beta (heuristic exponent) must be a finite number >= 0, got {beta!r}")
    if not (_is_real(deposit) and deposit > 0):
        raise ValueError(f"deposit (the paper's Q) must be a finite number > 0, got {deposit!r}")
    if not (_is_real(lambda1) and 0 < lambda1 <= 2):
        raise ValueError(f"lambda1 must be in (0, 2] so that rho(t) = lambda1/(1+e^x) <= 1, got {lambda1!r}")
    if not (_is_real(lam) and lam >= 0):
        raise ValueError(f"lam (the rate of eq. 5) must be a finite number >= 0, got {lam!r}")
    if rho is not None and not (_is_real(rho) and 0 < rho <= 1):
        raise ValueError(f"rho must be None (dynamic, eq. 5) or a fixed volatility in (0, 1], got {rho!r}")
    if not (_is_real(tau0) and tau0 > 0):
        raise ValueError(f"tau0 (initial pheromone) must be a finite number > 0, got {tau0!r}")
    if connectivity not in (4, 8) or isinstance(connectivity, bool):
        raise ValueError(f"connectivity must be 4 or 8, got {connectivity!r}")
    if max_path_steps is not None and not (_is_int(max_path_steps) and max_path_steps > 0):
        raise ValueError(f"max_path_steps must be None or an integer > 0, got {max_path_steps!r}")
