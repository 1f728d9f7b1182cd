"""FIQL: Q-learning whose Q-table is initialised by the Flower Pollination Algorithm (FPA) over waypoint paths.

**Re-implementation from public descriptions** of Hao B., Zhao J., Du H., Wang Q., Yuan Q., Zhao S.,
"A search and rescue robot search method based on flower pollination algorithm and Q-learning
fusion algorithm", *PLoS ONE* 18(3): e0283751, 2023, doi:10.1371/journal.pone.0283751. Verified
[V] from the abstract: FPA and Q-learning are combined to initialise the Q-table; the reward
combines static and dynamic terms. The FPA follows Yang (2012) and the path → Q mapping Low et al.
(2019, "partially guided Q-learning"); every choice below is inferred [I] (docs/baselines.md) and a
named parameter:

* **Encoding** (also used by :mod:`sb3_iql.baselines.qmabc`): a flower is ``K`` continuous
  waypoints in the map (``K = ⌈max(h, w)/4⌉``: 3, 5, 8 on S10, S20, S30). It decodes to the
  polyline start → round(w1) → … → round(wK) → goal, each segment rasterised into 8-connected
  cells (DDA: ``m = max(|Δr|, |Δc|)`` steps, cell ``i`` at ``⌊p0 + i·Δ/m + ½⌋``).
* **Fitness** (minimised): ``f = L + penalty·n_bad`` with ``L`` the polyline's length (moves of 1
  or √2) and ``n_bad`` its illegal moves (into an obstacle, or a diagonal cutting an obstacle's
  corner); ``penalty = 10·max(h, w)``. The output path is the best flower's polyline with its loops
  removed (so never longer than ``L``).
* **FPA** (Yang 2012): with probability ``switch_prob`` global pollination
  ``x ← x + levy_scale·L(λ)⊙(g* − x)`` with Mantegna Lévy steps (:func:`levy_step`), else local
  pollination ``x ← x + ε·(x_j − x_k)``, ``ε ~ U(0, 1)``; all flowers move at once (synchronous),
  clipped to the map, greedy replacement.
* **Q-table**: on each legal move ``(s_t, a_t)`` of the best path (``T`` moves),
  ``Q0 = q_init + path_value·γ^(T−1−t)`` (the discounted goal reward of following it); elsewhere
  ``q_init − prior_weight·d(s', G)/d_max`` (``prior_weight = 0``: ``q_init``).
* **Reward and exploration**: as DFQL (:mod:`sb3_iql.baselines.dfql`) but with the dynamic term on
  the Euclidean distance; "dynamic grids" are dropped (all obstacles here are static).
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from sb3_iql.baselines.hao import HaoReward, check_grid, check_int, check_number, distance_to_goal
from sb3_iql.baselines.parts import built_from
from sb3_iql.envs import GridEnv
from sb3_iql.grid.maps import Cell, GridMap
from sb3_iql.grid.moves import MOVES_8, SQRT2, transition_tables
from sb3_iql.iql.variants import BASELINE_EXPLORATION
from sb3_iql.iql.warm_start import QTableWarmStart, WarmTable


def default_waypoints(grid_map: GridMap) -> int:
    """``⌈max(h, w) / 4⌉`` waypoints (3, 5, 8 on S10, S20, S30)."""
    return max(1, math.ceil(max(grid_map.shape) / 4))


def mantegna_sigma(lam: float) -> float:
    """σ_u of Mantegna's algorithm: ``[Γ(1+λ)·sin(πλ/2) / (Γ((1+λ)/2)·λ·2^((λ−1)/2))]^(1/λ)``."""
    num = math.gamma(1 + lam) * math.sin(math.pi * lam / 2)
    return (num / (math.gamma((1 + lam) / 2) * lam * 2 ** ((lam - 1) / 2))) ** (1 / lam)


def levy_step(z_u: np.ndarray | float, v: np.ndarray | float, lam: float = 1.5) -> Any:
    """Mantegna's Lévy step ``L = σ_u·z_u / |v|^(1/λ)`` from standard normals ``z_u`` and ``v``."""
    return (
        mantegna_sigma(lam) * np.asarray(z_u, dtype=np.float64) / np.abs(np.asarray(v, dtype=np.float64)) ** (1 / lam)
    )


def _endpoints(grid_map: GridMap, waypoints: np.ndarray) -> np.ndarray:
    """``(n, K+2, 2)`` integer polyline vertices: start, the rounded waypoints, goal."""
    n = waypoints.shape[0]
    inner = np.floor(waypoints + 0.5).astype(np.int64)
    start = np.broadcast_to(np.asarray(grid_map.start, dtype=np.int64), (n, 1, 2))
    goal = np.broadcast_to(np.asarray(grid_map.goal, dtype=np.int64), (n, 1, 2))
    return np.concatenate([start, inner, goal], axis=1)


def _segments(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rasterised cells ``(n, K+1, M+1, 2)`` of every segment and the mask of the real ones (``i ≤ m``)."""
    a, b = points[:, :-1], points[:, 1:]
    delta = b - a
    m = np.abs(delta).max(axis=2)
    steps = np.arange(int(m.max()) + 1)
    upto = np.minimum(steps[None, None, :], m[..., None])  # padding repeats the segment's end (in the map)
    frac = upto[..., None] * delta[:, :, None, :] / np.maximum(m, 1)[..., None, None]
    cells = np.floor(a[:, :, None, :] + frac + 0.5).astype(np.int64)
    return cells, steps[None, None, :] <= m[..., None]


def polyline_cost(grid_map: GridMap, waypoints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Length ``L`` and illegal-move count ``n_bad`` of each flower's polyline, ``(n, K, 2)`` → ``(n,), (n,)``."""
    cells, real = _segments(_endpoints(grid_map, np.asarray(waypoints, dtype=np.float64)))
    src, dst = cells[:, :, :-1], cells[:, :, 1:]
    move = real[:, :, 1:]
    d = dst - src
    diagonal = (d[..., 0] != 0) & (d[..., 1] != 0)
    grid = grid_map.grid.astype(bool)
    into = grid[dst[..., 0], dst[..., 1]]
    corner = diagonal & (grid[dst[..., 0], src[..., 1]] | grid[src[..., 0], dst[..., 1]])
    length = np.where(move, np.where(diagonal, SQRT2, 1.0), 0.0).sum(axis=(1, 2))
    bad = (move & (into | corner)).sum(axis=(1, 2))
    return length, bad


@dataclass(frozen=True)
class WaypointPath:
    """A decoded path: cells start … goal (loops removed), the actions, length and illegal moves."""

    cells: list[Cell]
    actions: list[int]
    length: float
    n_bad: int

    @property
    def feasible(self) -> bool:
        """Every move is legal (the path can be walked on the env)."""
        return self.n_bad == 0


def decode_path(grid_map: GridMap, waypoints: np.ndarray) -> WaypointPath:
    """The path of one flower (``(K, 2)`` waypoints): polyline cells with loops removed."""
    cells, real = _segments(_endpoints(grid_map, np.asarray(waypoints, dtype=np.float64)[None]))
    seq: list[Cell] = []
    where: dict[Cell, int] = {}
    for seg, ok in zip(cells[0], real[0], strict=True):
        for r, c in seg[ok].tolist():
            cell = (int(r), int(c))
            if cell in where:  # a loop (or a repeated joint): cut back to the first visit
                del seq[where[cell] + 1 :]
                where = {x: i for i, x in enumerate(seq)}
                continue
            where[cell] = len(seq)
            seq.append(cell)
    tables = transition_tables(grid_map)
    index = {(int(dr), int(dc)): a for a, (dr, dc) in enumerate(MOVES_8.tolist())}
    actions = [index[(b[0] - a[0], b[1] - a[1])] for a, b in itertools.pairwise(seq)]
    states = [grid_map.to_state(c) for c in seq[:-1]]
    blocked = tables.blocked[states, actions] if actions else np.zeros(0, dtype=bool)
    length = float(tables.cost[states, actions].sum()) if actions else 0.0
    return WaypointPath(seq, actions, length, int(blocked.sum()))


FPA_ARGS = ("n_waypoints", "population", "iterations", "switch_prob", "levy_lambda", "levy_scale", "penalty")


@dataclass(frozen=True)
class FPAResult:
    """What :func:`run_fpa` returns; ``best_fitness`` per iteration in ``history``."""

    path: WaypointPath
    waypoints: np.ndarray
    best_fitness: float
    history: np.ndarray
    iterations: int
    evaluations: int
    seconds: float


def run_fpa(
    grid_map: GridMap,
    seed: int | None = None,
    n_waypoints: int | None = None,
    population: int = 25,
    iterations: int = 200,
    switch_prob: float = 0.8,
    levy_lambda: float = 1.5,
    levy_scale: float = 0.1,
    penalty: float | None = None,
    initial: np.ndarray | None = None,
) -> FPAResult:
    """Flower pollination over waypoint paths (module docstring); deterministic for ``seed``.

    :param initial: optional ``(population, K, 2)`` starting flowers (default: uniform in the map).
    """
    if not isinstance(grid_map, GridMap):
        raise ValueError(f"run_fpa needs a sb3_iql.GridMap, got {type(grid_map).__name__}")
    k, pen = check_waypoint_args(grid_map, n_waypoints, penalty)
    n, t_max = check_int("population", population, 2), check_int("iterations", iterations, 1)
    p = check_number("switch_prob", switch_prob)
    if p > 1:
        raise ValueError(f"switch_prob must be in [0, 1], got {switch_prob!r}")
    lam = check_number("levy_lambda", levy_lambda, strict=True)
    if lam > 2:
        raise ValueError(f"levy_lambda must be in (0, 2], got {levy_lambda!r}")
    scale = check_number("levy_scale", levy_scale, strict=True)
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    hi = np.array([grid_map.n_rows - 1, grid_map.n_cols - 1], dtype=np.float64)
    x = rng.uniform(0.0, 1.0, (n, k, 2)) * hi if initial is None else np.array(initial, dtype=np.float64)
    if x.shape != (n, k, 2):
        raise ValueError(f"initial must have shape {(n, k, 2)}, got {x.shape}")

    def fitness(pop: np.ndarray) -> np.ndarray:
        length, bad = polyline_cost(grid_map, pop)
        return length + pen * bad

    f = fitness(x)
    history = np.empty(t_max)
    for t in range(t_max):
        g = x[int(np.argmin(f))]
        glob = rng.random(n) < p
        step = levy_step(rng.standard_normal((n, k, 2)), rng.standard_normal((n, k, 2)), lam)
        j, m = rng.integers(n, size=n), rng.integers(n, size=n)
        eps = rng.random(n)[:, None, None]
        cand = np.where(glob[:, None, None], x + scale * step * (g - x), x + eps * (x[j] - x[m]))
        cand = np.clip(cand, 0.0, hi)
        fc = fitness(cand)
        better = fc < f
        x[better], f[better] = cand[better], fc[better]
        history[t] = f.min()
    best = x[int(np.argmin(f))].copy()
    path = decode_path(grid_map, best)
    return FPAResult(path, best, float(f.min()), history, t_max, n * (t_max + 1), time.perf_counter() - t0)


def check_waypoint_args(grid_map: GridMap, n_waypoints: int | None, penalty: float | None) -> tuple[int, float]:
    """``K`` and the penalty per illegal move, with their defaults."""
    k = default_waypoints(grid_map) if n_waypoints is None else check_int("n_waypoints", n_waypoints, 1)
    pen = 10.0 * max(grid_map.shape) if penalty is None else check_number("penalty", penalty, strict=True)
    return k, pen


def path_table(
    grid: GridEnv,
    path: WaypointPath,
    q_init: float,
    gamma: float,
    path_value: float = 100.0,
    prior_weight: float = 0.0,
) -> np.ndarray:
    """The Q-table of the module docstring: the discounted ``path_value`` on the path's legal moves."""
    nxt = grid.tables.next_state
    if prior_weight:
        d = distance_to_goal(grid.grid_map, "euclidean")
        table = q_init - prior_weight * d[nxt] / max(float(d.max()), 1e-12)
    else:
        table = np.full(nxt.shape, float(q_init))
    states = np.array([grid.grid_map.to_state(c) for c in path.cells[:-1]], dtype=np.int64)
    actions = np.asarray(path.actions, dtype=np.int64)
    if len(actions):
        legal = ~grid.tables.blocked[states, actions]
        t = np.arange(len(actions))
        values = q_init + path_value * gamma ** (len(actions) - 1 - t)
        table[states[legal], actions[legal]] = values[legal]
    return table


class FPAWarmStart(QTableWarmStart):
    """FIQL's FPA Q-table initialisation as an IQL warm start (re-implementation from public descriptions).

    Runs :func:`run_fpa` with the learner's seed and writes :func:`path_table` (module docstring).

    :param path_value: [I] value written on the path's last move (discounted backwards by γ).
    :param prior_weight: [I] κ of the weak distance prior off the path (0 = none).
    :param fpa_kwargs: :func:`run_fpa` arguments (``population``, ``iterations``, ``switch_prob``, ...).
    """

    def __init__(self, path_value: float = 100.0, prior_weight: float = 0.0, verbose: int = 0, **fpa_kwargs: Any):
        super().__init__(verbose)
        self.path_value = check_number("path_value", path_value)
        self.prior_weight = check_number("prior_weight", prior_weight)
        if "seed" in fpa_kwargs:
            raise ValueError("FPAWarmStart takes the model's seed; do not pass seed=")
        unknown = set(fpa_kwargs) - set(FPA_ARGS)
        if unknown:
            raise ValueError(f"unknown FPA arguments {sorted(unknown)}")
        self.fpa_kwargs = fpa_kwargs

    def initial_table(self, grid: GridEnv, q_table: np.ndarray, seed: int | None) -> np.ndarray:
        return self.build(grid, q_table, seed).table

    def build(self, grid: GridEnv, q_table: np.ndarray, seed: int | None) -> WarmTable:
        grid = check_grid(grid, "FPAWarmStart (FIQL)")
        if grid.connectivity != 8:
            raise ValueError("FPAWarmStart decodes 8-connected waypoint paths; the env has connectivity 4")
        result = run_fpa(grid.grid_map, seed=seed, **self.fpa_kwargs)
        q_init = float(getattr(self.model, "q_init", 0.0))
        gamma = float(getattr(self.model, "gamma", 0.99))
        stats = {
            "fiql/fpa_length": result.path.length,
            "fiql/fpa_feasible": float(result.path.feasible),
            "fiql/fpa_seconds": result.seconds,
        }
        return WarmTable(
            path_table(grid, result.path, q_init, gamma, self.path_value, self.prior_weight), stats, result
        )


@built_from(FPAWarmStart, HaoReward, distance="euclidean")
def fiql(warm_start: FPAWarmStart, reward_shaping: HaoReward) -> dict[str, Any]:
    """:class:`~sb3_iql.IQL` keyword arguments of FIQL (FPA warm start, Hao reward, ε decay); all [I].

    Takes the parameters of :class:`FPAWarmStart` (``path_value``, ``prior_weight``, and its
    :func:`run_fpa` arguments as one dict ``fpa_kwargs``) then of
    :class:`~sb3_iql.baselines.hao.HaoReward` with ``distance="euclidean"``, by name or position
    (:func:`~sb3_iql.baselines.parts.built_from`).
    """
    return {"warm_start": warm_start, "reward_shaping": reward_shaping, **BASELINE_EXPLORATION}
