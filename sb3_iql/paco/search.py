"""PACO: the paper's ant colony search with dynamic pheromone volatility (§3.1, eqs. 4–6).

No SB3: :func:`run_paco` is the algorithm (compiled in :mod:`sb3_iql.engine.colony`, with a numpy
reference in :mod:`sb3_iql.engine.colony_numpy`), :func:`rho_schedule` eq. 5,
:func:`update_pheromone` one step of eq. 6, :func:`shortcut_path` the optional polish of the
best path and :func:`check_paco_args` the argument check; :class:`PACOParams` holds its settings
(checked when built) and :class:`PACOResult` what it returns. The warm start that turns the result
into an initial Q-table lives in :mod:`sb3_iql.iql.warm_start` (``PACOWarmStart``).

The graph is the env's move model (:func:`sb3_iql.grid.moves.transition_tables`): the nodes are the
cells, the edges the legal (not blocked) ``(state, action)`` moves — 8 compass moves, a diagonal
only if both orthogonal cells it passes are free. Pheromone lives on those directed edges.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np

from sb3_iql.engine.colony_numpy import evaporate_and_deposit, rho_schedule, shortcut_path
from sb3_iql.engine.colony_records import (
    POLISH_NONE,
    POLISH_OCTILE,
    POLISH_SHORTCUT,
    ColonyMap,
    ColonyParams,
    ColonyState,
)
from sb3_iql.grid.maps import Cell, GridMap
from sb3_iql.grid.moves import transition_tables
from sb3_iql.utils.progress import Bar

__all__ = [
    "PACOParams",
    "PACOResult",
    "check_paco_args",
    "heuristic_weights",
    "rho_schedule",
    "run_paco",
    "shortcut_path",
    "update_pheromone",
]


def update_pheromone(
    tau: np.ndarray,
    paths_edges: Sequence[Sequence[tuple[int, int]] | np.ndarray],
    lengths: Sequence[float] | np.ndarray,
    rho: float,
    deposit: float,
) -> np.ndarray:
    """One pheromone update, eq. 6: ``τ ← (1 − ρ) τ + Σ_k Q / L_k`` on the edges of each path.

    :func:`run_paco` performs this update once per iteration: the numpy reference engine through
    the same function (:func:`~sb3_iql.engine.colony_numpy.evaporate_and_deposit`), the compiled
    engine in its own loop (``tests/test_paco.py`` checks the two agree).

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
    return evaporate_and_deposit(tau, np.concatenate(states), np.concatenate(actions), np.concatenate(amounts), rho)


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
    :ivar ant_steps: the ants' moves and backtracks summed over every ant and iteration (PACO's work).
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
    ant_steps: int = 0


#: η of eq. 4 (the paper leaves it undefined): the inverse distance to the goal, or its exponential
HEURISTICS = ("inverse", "exponential")
POLISHES = ("octile", "shortcut", "none")
ENGINES = ("compiled", "numpy")
#: β of each heuristic when ``beta=None`` (chosen in docs/paco.md)
DEFAULT_BETA = {"inverse": 12.0, "exponential": 0.5}


def default_ants(n_free: int) -> int:
    """``n_ants=None``: about one ant per √(free cells), between 16 and 128 (the colony grows with the map)."""
    return int(np.clip(round(math.sqrt(n_free)), 16, 128))


def heuristic_weights(grid_map: GridMap, tables: Any, heuristic: str, beta: float) -> np.ndarray:
    """``(S, A)`` η^β of eq. 4 for every move (0 on blocked moves), ``d`` the Euclidean distance to the goal.

    ``"inverse"``: ``η_j = 1 / (d(j, goal) + 1)``, the classic ACO reading; its pull fades with the
    distance (neighbours' ratio ``(1 + 2/d)^β``). ``"exponential"``: ``η_j = exp(−d(j, goal))``, whose
    pull toward the goal is the same at every distance (``e^{β Δd}`` per move); written relative to
    the current cell, which the roulette wheel's normalisation makes equivalent and which cannot
    underflow.
    """
    nxt, blocked = tables.next_state, tables.blocked
    rows, cols = np.divmod(np.arange(nxt.shape[0]), grid_map.n_cols)
    d = np.hypot(rows - grid_map.goal[0], cols - grid_map.goal[1])
    if heuristic == "inverse":
        weight = (1.0 / (d[nxt] + 1.0)) ** float(beta)
    elif heuristic == "exponential":
        weight = np.exp(-float(beta) * (d[nxt] - d[:, None]))
    else:
        raise ValueError(f"unknown heuristic {heuristic!r}; valid: {', '.join(HEURISTICS)}")
    return np.ascontiguousarray(np.where(blocked, 0.0, weight))


_STOP = threading.local()


@contextmanager
def stop_when(check: Callable[[], bool]) -> Iterator[None]:
    """Within the block, :func:`run_paco` in this thread runs one iteration per kernel call and
    raises ``KeyboardInterrupt`` once ``check()`` is true (how :func:`~sb3_iql.iql.many_seeds.run_batch`
    stops its learners' warm starts on Ctrl-C); the results are the same as without it."""
    before = getattr(_STOP, "check", None)
    _STOP.check = check
    try:
        yield
    finally:
        _STOP.check = before


@dataclass(frozen=True)
class PACOParams:
    """PACO's settings: every keyword of :func:`run_paco` but the seed, the progress bar and the
    starting pheromone. Checked when built: a bad value is a ``ValueError`` naming it.

    :ivar n_ants: ants per iteration ``m`` (> 0); None = :func:`default_ants` of the map's free cells.
    :ivar n_iterations: iterations (> 0).
    :ivar alpha: pheromone exponent α ≥ 0.
    :ivar beta: heuristic exponent β ≥ 0; None = :data:`DEFAULT_BETA` of the heuristic.
    :ivar deposit: the paper's ``Q`` (> 0), pheromone laid per unit of ``1/L_k``.
    :ivar lambda1: λ1 of eq. 5, in ``(0, 2]`` so that ``ρ(t) ≤ λ1/2 ≤ 1``.
    :ivar lam: λ ≥ 0 of eq. 5.
    :ivar rho: a fixed volatility in ``(0, 1]`` instead of eq. 5 (ablation), or None.
    :ivar tau0: the initial pheromone on every legal edge (> 0).
    :ivar connectivity: 8 (the paper) or 4.
    :ivar max_path_steps: the step budget of each ant per iteration (moves plus backtracks);
        None = twice the map's free cells.
    :ivar heuristic: ``"inverse"`` or ``"exponential"`` (:func:`heuristic_weights`).
    :ivar polish: ``"octile"``, ``"shortcut"`` or ``"none"``; None = ``"octile"`` with 8-connected moves,
        ``"shortcut"`` with 4 (the octile polish needs diagonals; the numpy engine: ``"shortcut"``).
    :ivar window: how many cells ahead the octile polish looks (≥ 2).
    :ivar relink: splice the walks into the best path (compiled engine only).
    :ivar engine: ``"compiled"`` or ``"numpy"`` (the reference: ``heuristic="inverse"``, ``polish``
        "shortcut" or "none", ``relink=False``).
    """

    n_ants: int | None = None
    n_iterations: int = 20
    alpha: float = 1.0
    beta: float | None = None
    deposit: float = 10.0
    lambda1: float = 1.0
    lam: float = 30.0
    rho: float | None = None
    tau0: float = 1.0
    connectivity: int = 8
    max_path_steps: int | None = None
    heuristic: str = "exponential"
    polish: str | None = None
    window: int = 32
    relink: bool = True
    engine: str = "compiled"

    def __post_init__(self) -> None:
        _check_numbers(self)
        _check_choices(self)

    @classmethod
    def of(cls, params: PACOParams | None = None, **settings: Any) -> PACOParams:
        """``params`` (None: the defaults) with the fields named in ``settings`` replaced; an unknown
        name is a ``ValueError`` listing the valid ones."""
        if params is not None and not isinstance(params, PACOParams):
            raise TypeError(
                f"params must be a PACOParams or None, got {type(params).__name__}; pass PACO's settings by "
                "keyword (run_paco(grid_map, n_ants=16, ...)) or as PACOParams(...)"
            )
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(settings) - set(names))
        if unknown:
            valid = ", ".join([*names, *RUN_KEYWORDS])
            raise ValueError(f"unknown PACO argument(s) {', '.join(unknown)}; valid: {valid}")
        return cls(**settings) if params is None else dataclasses.replace(params, **settings)


#: :func:`run_paco`'s keywords that are not :class:`PACOParams` fields
RUN_KEYWORDS = ("seed", "progress", "initial_pheromone")


def run_paco(
    grid_map: GridMap,
    params: PACOParams | None = None,
    *,
    seed: int | None = None,
    progress: bool = False,
    initial_pheromone: np.ndarray | None = None,
    **settings: Any,
) -> PACOResult:
    """Ant colony search for a short start → goal path: the paper's PACO (§3.1, eqs. 4–6).

    Each iteration ``t`` sends ``m = n_ants`` ants from the start. An ant at cell ``i`` picks a legal
    move to a cell ``j`` it has not visited yet (its tabu list) with probability (eq. 4)

        ``p_ij ∝ τ_ij^α · η_j^β``,

    ``η`` the heuristic (:func:`heuristic_weights`). ``τ_ij`` is the pheromone on the directed edge
    ``(i, action)``, initially ``tau0`` on every legal move.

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

    **Best path.** With ``relink=True`` every successful walk of an iteration is spliced into the
    iteration's best path at their shared cells, keeping the cheaper segment between each two
    (path relinking, :func:`sb3_iql.engine.colony.relink`), and the result into the best path so
    far; without, the iteration's shortest walk is its candidate. The candidate is polished
    (``polish="octile"``: octile segments, :func:`sb3_iql.engine.colony.smooth_path`; ``"shortcut"``:
    one-move shortcuts, :func:`shortcut_path`; ``"none"``) and kept if it beats the best so far.
    Relinking only recombines what the ants walked; the octile polish is a local search on the true map
    (segments up to ``window`` cells ahead, through cells no ant need have stood on; docs/paco.md). Neither
    lengthens a path, and the pheromone always comes from the walks themselves (eq. 6).

    ``engine="compiled"`` runs the colony in numba (:func:`sb3_iql.engine.colony.colony`), one ant
    after another; ``"numpy"`` is the reference implementation, all ants of an iteration stepped
    together as arrays (inverse heuristic only, ``polish`` "shortcut" or "none"). The two draw their
    random numbers in another order: same distribution, not the same paths. Deterministic for a
    given ``seed`` (``np.random.default_rng(seed)``).

    :param grid_map: the map (start, goal, obstacles).
    :param params: the settings as a :class:`PACOParams`; None = the defaults.
    :param seed: seed of ``np.random.default_rng``.
    :param progress: show a rich progress bar over the iterations.
    :param initial_pheromone: start from this ``(n_states, n_actions)`` pheromone instead of ``tau0``
        everywhere (a re-plan on a changed map from the colony's old pheromone; blocked moves get 0;
        compiled engine only).
    :param settings: :class:`PACOParams` fields by keyword (``n_ants=16, relink=False``), over ``params``
        (the fields document each).
    """
    p = PACOParams.of(params, **settings)
    if not isinstance(grid_map, GridMap):
        raise ValueError(f"grid_map must be a sb3_iql.GridMap, got {type(grid_map).__name__}")
    t_start = time.perf_counter()
    rng = np.random.default_rng(seed)
    tables = transition_tables(grid_map, p.connectivity)
    grid, colony_params = _colony_inputs(grid_map, tables, p)
    n_states, n_actions = tables.next_state.shape
    state = ColonyState.empty(n_states, n_actions, p.n_iterations)
    if initial_pheromone is not None:
        if p.engine == "numpy":
            raise ValueError("initial_pheromone needs engine='compiled'")
        state.tau[...] = _initial_tau(initial_pheromone, tables.blocked)
    if p.engine == "numpy":
        from sb3_iql.engine.colony_numpy import colony_numpy

        ant_steps = colony_numpy(grid, colony_params, state, rng, p.n_iterations)
    else:
        ant_steps = _run_compiled(
            grid, colony_params, state, rng, p.n_iterations, progress, initial_pheromone is not None
        )
    return _result(grid_map, state, time.perf_counter() - t_start, ant_steps)


def _colony_inputs(grid_map: GridMap, tables: Any, p: PACOParams) -> tuple[ColonyMap, ColonyParams]:
    """The kernels' records of a map and its settings, the defaults (``None``) resolved."""
    n_free = grid_map.free_cells
    beta = DEFAULT_BETA[p.heuristic] if p.beta is None else float(p.beta)
    eta_beta = heuristic_weights(grid_map, tables, p.heuristic, beta)
    grid = ColonyMap(tables.next_state, tables.cost, tables.blocked, eta_beta, grid_map.n_cols,
                     grid_map.start_state, grid_map.goal_state)  # fmt: skip
    polish = default_polish(p.polish, p.connectivity, p.engine)
    params = ColonyParams(
        n_ants=default_ants(n_free) if p.n_ants is None else int(p.n_ants),
        alpha=float(p.alpha), deposit=float(p.deposit), lambda1=float(p.lambda1), lam=float(p.lam),
        rho_fixed=-1.0 if p.rho is None else float(p.rho), tau0=float(p.tau0),
        max_path_steps=2 * n_free if p.max_path_steps is None else int(p.max_path_steps),
        polish={"octile": POLISH_OCTILE, "shortcut": POLISH_SHORTCUT, "none": POLISH_NONE}[polish],
        window=int(p.window), relinking=bool(p.relink),
    )  # fmt: skip
    return grid, params


def _run_compiled(
    grid: ColonyMap,
    params: ColonyParams,
    state: ColonyState,
    rng: np.random.Generator,
    n_iterations: int,
    progress: bool,
    given_tau: bool,
) -> int:
    """The compiled colony, in chunks of iterations when a progress bar or a stop check
    (:func:`stop_when`) wants them (chunks give the same results as one call); the ant steps."""
    from sb3_iql.engine.colony import colony

    ant_steps = 0
    bar = Bar(n_iterations, "PACO", "iterations") if progress else None
    stop = getattr(_STOP, "check", None)
    step = max(1, n_iterations // 50) if progress else 1 if stop is not None else n_iterations
    try:
        for lo in range(0, n_iterations, step):
            hi = min(n_iterations, lo + step)
            ant_steps += colony(grid, params, state, rng, lo, hi, given_tau)
            if bar is not None:
                bar.update(hi, f"best {state.best_lengths[hi - 1]:.2f}")
            if stop is not None and stop():
                raise KeyboardInterrupt("PACO stopped: the run was interrupted")
    finally:
        if bar is not None:
            bar.close()
    return ant_steps


def _result(grid_map: GridMap, state: ColonyState, seconds: float, ant_steps: int) -> PACOResult:
    best_length, n_moves = float(state.best[0]), int(state.best[1])
    found = np.isfinite(best_length)
    best_states = state.best_states[: n_moves + 1] if found else np.empty(0, dtype=np.int64)
    best_acts = state.best_actions[:n_moves] if found else np.empty(0, dtype=np.int64)
    return PACOResult(
        pheromone=state.tau,
        best_path=[grid_map.to_cell(int(s)) for s in best_states],
        best_actions=[int(a) for a in best_acts],
        best_length=best_length,
        best_lengths=state.best_lengths,
        mean_lengths=state.mean_lengths,
        n_successful=state.n_successful,
        n_dead_ends=state.n_dead_ends,
        iterations=len(state.best_lengths),
        seconds=seconds,
        ant_steps=int(ant_steps),
    )


def _initial_tau(pheromone: np.ndarray, blocked: np.ndarray) -> np.ndarray:
    """A copy of a given pheromone, checked, with 0 on the map's blocked moves."""
    tau = np.array(pheromone, dtype=np.float64)
    if tau.shape != blocked.shape:
        raise ValueError(f"initial_pheromone must have shape {blocked.shape} (states, actions), got {tau.shape}")
    if not np.isfinite(tau).all() or (tau < 0).any() or not (tau[~blocked] > 0).any():
        raise ValueError("initial_pheromone must be finite, >= 0, and > 0 on some legal move")
    tau[blocked] = 0.0
    return np.ascontiguousarray(tau)


def _is_int(value: Any) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def _is_real(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)


def check_paco_args(**kwargs: Any) -> None:
    """Validate keyword arguments meant for :func:`run_paco` (all but ``grid_map``) without running it.

    Raises the same ``ValueError`` as :func:`run_paco` for a bad setting, and one listing the valid
    names for an unknown argument. Missing arguments take :func:`run_paco`'s defaults.
    """
    PACOParams.of(**{k: v for k, v in kwargs.items() if k not in RUN_KEYWORDS})


def default_polish(polish: str | None, connectivity: Any, engine: Any) -> str:
    """``polish=None``: octile segments where there are diagonals and the compiled engine, else shortcuts."""
    if polish is not None:
        return polish
    return "octile" if connectivity == 8 and engine == "compiled" else "shortcut"


def _check_choices(p: PACOParams) -> None:
    heuristic, engine, window, relink = p.heuristic, p.engine, p.window, p.relink
    polish = default_polish(p.polish, p.connectivity, engine)
    if heuristic not in HEURISTICS:
        raise ValueError(f"unknown heuristic {heuristic!r}; valid: {', '.join(HEURISTICS)}")
    if polish not in POLISHES:
        raise ValueError(f"unknown polish {polish!r}; valid: {', '.join(POLISHES)}")
    if not (_is_int(window) and window >= 2):
        raise ValueError(f"window must be an integer >= 2, got {window!r}")
    if engine not in ENGINES:
        raise ValueError(f"unknown engine {engine!r}; valid: {', '.join(ENGINES)}")
    if engine == "numpy" and (heuristic != "inverse" or polish == "octile" or relink):
        raise ValueError(
            "engine='numpy' (the reference) has heuristic='inverse', polish 'shortcut' or 'none' and relink=False only"
        )
    if not isinstance(relink, bool):
        raise ValueError(f"relink must be True or False, got {relink!r}")
    if polish == "octile" and p.connectivity == 4:
        raise ValueError("polish='octile' needs 8-connected moves; use polish='shortcut' with connectivity=4")


def _check_numbers(p: PACOParams) -> None:
    if p.n_ants is not None and not (_is_int(p.n_ants) and p.n_ants > 0):
        raise ValueError(f"n_ants must be an integer > 0, got {p.n_ants!r}")
    if not (_is_int(p.n_iterations) and p.n_iterations > 0):
        raise ValueError(f"n_iterations must be an integer > 0, got {p.n_iterations!r}")
    if not (_is_real(p.alpha) and p.alpha >= 0):
        raise ValueError(f"alpha (pheromone exponent) must be a finite number >= 0, got {p.alpha!r}")
    if p.beta is not None and not (_is_real(p.beta) and p.beta >= 0):
        raise ValueError(f"beta (heuristic exponent) must be a finite number >= 0, got {p.beta!r}")
    if not (_is_real(p.deposit) and p.deposit > 0):
        raise ValueError(f"deposit (the paper's Q) must be a finite number > 0, got {p.deposit!r}")
    if not (_is_real(p.lambda1) and 0 < p.lambda1 <= 2):
        raise ValueError(f"lambda1 must be in (0, 2] so that rho(t) = lambda1/(1+e^x) <= 1, got {p.lambda1!r}")
    if not (_is_real(p.lam) and p.lam >= 0):
        raise ValueError(f"lam (the rate of eq. 5) must be a finite number >= 0, got {p.lam!r}")
    if p.rho is not None and not (_is_real(p.rho) and 0 < p.rho <= 1):
        raise ValueError(f"rho must be None (dynamic, eq. 5) or a fixed volatility in (0, 1], got {p.rho!r}")
    if not (_is_real(p.tau0) and p.tau0 > 0):
        raise ValueError(f"tau0 (initial pheromone) must be a finite number > 0, got {p.tau0!r}")
    if p.connectivity not in (4, 8) or isinstance(p.connectivity, bool):
        raise ValueError(f"connectivity must be 4 or 8, got {p.connectivity!r}")
    if p.max_path_steps is not None and not (_is_int(p.max_path_steps) and p.max_path_steps > 0):
        raise ValueError(f"max_path_steps must be None or an integer > 0, got {p.max_path_steps!r}")
