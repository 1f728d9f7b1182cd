"""QMABC: a multi-strategy artificial bee colony whose search equation is chosen by Q-learning.

**Re-implementation from public descriptions** of Ni X., Hu W., Fan Q., Cui Y., Qi C., "A Q-learning
based multi-strategy integrated artificial bee colony algorithm with application in unmanned
vehicle path planning", *Expert Systems with Applications* (2024) 121303,
doi:10.1016/j.eswa.2023.121303 (paywalled; the identification of the IQL paper's "QMABC" with it
is itself medium-confidence). Verified [V]: title, authors, that Q-learning integrates several ABC
strategies, and that it plans unmanned-vehicle paths. Everything below is inferred [I]
(docs/baselines.md), each a named parameter of :class:`QMABC`:

* **Encoding and fitness**: FIQL's waypoint paths (:mod:`sb3_iql.baselines.fiql`): ``D = 2K``
  dimensions, ``f = L + penalty·n_bad``, ABC fitness ``fit = 1/(1 + f)``.
* **Strategy pool** (the Q-learning actions; ``φ ~ U(−1, 1)``, ``k ≠ i`` a random source, ``j`` a
  random dimension): ``"rand"`` ``v_j = x_ij + φ(x_ij − x_kj)``; ``"gbest"`` (GABC)
  ``v_j = x_ij + φ(x_ij − x_kj) + ψ(g_j − x_ij)``, ``ψ ~ U(0, psi_max)``; ``"best1"``
  ``v_j = g_j + φ(x_rj − x_kj)``; ``"de"`` ``v = x_i + F·(x_r1 − x_r2)`` on the dimensions picked
  with probability ``modification_rate`` (at least ``j``). Candidates are clipped to the map.
* **Controller**: one Q-table shared by the colony; state = the strategy last used on that food
  source, action = the next strategy (ε-greedy, random ties); reward +1 if the candidate replaced
  the source else −1 (``reward="sign"``) or the relative improvement (``"relative"``);
  ``Q ← Q + α[r + γ max Q(s', ·) − Q]``.
* **Phases** per iteration: employed bees (one per source, all at once), onlookers (roulette on
  ``fit``; of several onlookers on one source the best candidate is applied), then one scout for
  the source that failed more than ``limit = SN·D`` times (random or opposition re-initialisation).
* **Trials** (the paper's convergence metric, transposed): ``d`` = the first iteration opening a
  window of ``window`` iterations whose best-so-far path is feasible and unchanged; ``η = d + W``.
  ``stop_on_convergence`` stops there, as the Q-learners stop at their convergence.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from sb3_iql.baselines.fiql import check_waypoint_args, decode_path, polyline_cost
from sb3_iql.baselines.hao import check_int, check_number
from sb3_iql.engine.rules import paper_continues, paper_holds, streak_after
from sb3_iql.grid.maps import Cell, GridMap

STRATEGIES = ("rand", "gbest", "best1", "de")
REWARDS = ("sign", "relative")
SCOUTS = ("random", "opposition")


def strategy_rand(x_i: np.ndarray, x_k: np.ndarray, j: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """ABC/rand, row-wise: ``v = x_i`` except ``v_j = x_ij + φ(x_ij − x_kj)``."""
    v, rows = x_i.copy(), np.arange(len(x_i))
    v[rows, j] = x_i[rows, j] + phi * (x_i[rows, j] - x_k[rows, j])
    return v


def strategy_gbest(
    x_i: np.ndarray, x_k: np.ndarray, g: np.ndarray, j: np.ndarray, phi: np.ndarray, psi: np.ndarray
) -> np.ndarray:
    """GABC: ``v_j = x_ij + φ(x_ij − x_kj) + ψ(g_j − x_ij)``."""
    v, rows = x_i.copy(), np.arange(len(x_i))
    v[rows, j] = x_i[rows, j] + phi * (x_i[rows, j] - x_k[rows, j]) + psi * (g[j] - x_i[rows, j])
    return v


def strategy_best1(
    x_i: np.ndarray, x_r: np.ndarray, x_k: np.ndarray, g: np.ndarray, j: np.ndarray, phi: np.ndarray
) -> np.ndarray:
    """ABC/best/1: ``v_j = g_j + φ(x_rj − x_kj)``."""
    v, rows = x_i.copy(), np.arange(len(x_i))
    v[rows, j] = g[j] + phi * (x_r[rows, j] - x_k[rows, j])
    return v


def strategy_de(x_i: np.ndarray, x_r1: np.ndarray, x_r2: np.ndarray, mask: np.ndarray, f: float) -> np.ndarray:
    """Multi-dimension DE-like move: ``v = x_i + F·(x_r1 − x_r2)`` where ``mask``."""
    return np.where(mask, x_i + f * (x_r1 - x_r2), x_i)


@dataclass(frozen=True)
class QMABCResult:
    """What :meth:`QMABC.run` returns (the planner interface: best path, its length, trials, seconds)."""

    best_path: list[Cell]
    best_actions: list[int]
    best_length: float
    feasible: bool
    trials: int | None  # d: colony iterations to convergence (None: not converged)
    eta: int | None
    best_iteration: int  # 1-based iteration that first reached the final best fitness
    iterations: int
    evaluations: int
    seconds: float
    history: np.ndarray  # best-so-far fitness after each iteration
    strategy_counts: np.ndarray
    strategy_q: np.ndarray

    @property
    def converged(self) -> bool:
        return self.trials is not None

    @property
    def e(self) -> float | None:
        """The env's (unshaped) return of walking the best path, ``−length``, once converged."""
        return -self.best_length if self.converged else None


class QMABC:
    """Q-learning-controlled multi-strategy ABC over waypoint paths (module docstring); pure numpy.

    :param grid_map: the map. :param seed: seed of ``np.random.default_rng`` (same seed, same result).
    :param n_waypoints: K (None: ``⌈max(h, w)/4⌉``). :param penalty: per illegal move (None: ``10·max(h, w)``).
    :param food_sources: SN. :param iterations: MCN, the iteration budget. :param limit: scout
        threshold (None: ``SN·D``). :param strategies: a subset of :data:`STRATEGIES` (the actions).
    :param q_alpha, q_gamma, q_epsilon: the controller's α, γ, ε. :param reward: ``"sign"`` or
        ``"relative"``. :param psi_max: GABC's ψ range. :param de_factor: F. :param modification_rate:
        MR of ``"de"``. :param scout: ``"random"`` or ``"opposition"``. :param window: W of the trials.
    :param stop_on_convergence: stop at ``η − 1`` iterations instead of ``iterations``.
    """

    def __init__(
        self,
        grid_map: GridMap,
        seed: int | None = None,
        n_waypoints: int | None = None,
        penalty: float | None = None,
        food_sources: int = 20,
        iterations: int = 300,
        limit: int | None = None,
        strategies: tuple[str, ...] = STRATEGIES,
        q_alpha: float = 0.1,
        q_gamma: float = 0.9,
        q_epsilon: float = 0.1,
        reward: str = "sign",
        psi_max: float = 1.5,
        de_factor: float = 0.5,
        modification_rate: float = 0.3,
        scout: str = "random",
        window: int = 10,
        stop_on_convergence: bool = False,
    ) -> None:
        if not isinstance(grid_map, GridMap):
            raise ValueError(f"QMABC needs a sb3_iql.GridMap (or a grid env), got {type(grid_map).__name__}")
        self.grid_map, self.seed = grid_map, seed
        self.k, self.penalty = check_waypoint_args(grid_map, n_waypoints, penalty)
        self.sn = check_int("food_sources", food_sources, 3)
        self.iterations = check_int("iterations", iterations, 1)
        self.limit = self.sn * 2 * self.k if limit is None else check_int("limit", limit, 1)
        bad = [s for s in strategies if s not in STRATEGIES]
        if bad or not strategies or len(set(strategies)) != len(strategies):
            raise ValueError(f"strategies must be distinct names from {STRATEGIES}, got {strategies!r}")
        self.strategies = tuple(strategies)
        for name, value in (("q_alpha", q_alpha), ("q_gamma", q_gamma), ("q_epsilon", q_epsilon)):
            if not 0.0 <= check_number(name, value) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {value!r}")
        self.q_alpha, self.q_gamma, self.q_epsilon = float(q_alpha), float(q_gamma), float(q_epsilon)
        for label, choice, options in (("reward", reward, REWARDS), ("scout", scout, SCOUTS)):
            if choice not in options:
                raise ValueError(f"unknown {label} {choice!r}; valid: {', '.join(options)}")
        self.reward, self.scout = reward, scout
        self.psi_max = check_number("psi_max", psi_max)
        self.de_factor = check_number("de_factor", de_factor, strict=True)
        self.modification_rate = check_number("modification_rate", modification_rate)
        if self.modification_rate > 1:
            raise ValueError(f"modification_rate must be in [0, 1], got {modification_rate!r}")
        self.window = check_int("window", window, 1)
        self.stop_on_convergence = bool(stop_on_convergence)
        self._hi = np.tile([grid_map.n_rows - 1.0, grid_map.n_cols - 1.0], self.k)  # upper bound per dimension

    # ------------------------------------------------------------------ pieces
    def _fitness(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        length, bad = polyline_cost(self.grid_map, x.reshape(len(x), self.k, 2))
        return length + self.penalty * bad, bad

    def _others(self, rng: np.random.Generator, i: np.ndarray) -> np.ndarray:
        """One random source index ≠ ``i`` per bee."""
        return (i + 1 + rng.integers(self.sn - 1, size=len(i))) % self.sn

    def propose(
        self, rng: np.random.Generator, x: np.ndarray, i: np.ndarray, action: np.ndarray, g: np.ndarray
    ) -> np.ndarray:
        """Candidates of the bees working on sources ``i`` with strategies ``action`` (indices)."""
        n, dims = len(i), x.shape[1]
        k, r, r2 = self._others(rng, i), self._others(rng, i), self._others(rng, i)
        j = rng.integers(dims, size=n)
        phi, psi = rng.uniform(-1.0, 1.0, n), rng.uniform(0.0, self.psi_max, n)
        mask = rng.random((n, dims)) < self.modification_rate
        mask[np.arange(n), j] = True
        xi = x[i]
        options = {
            "rand": lambda: strategy_rand(xi, x[k], j, phi),
            "gbest": lambda: strategy_gbest(xi, x[k], g, j, phi, psi),
            "best1": lambda: strategy_best1(xi, x[r], x[k], g, j, phi),
            "de": lambda: strategy_de(xi, x[r], x[r2], mask, self.de_factor),
        }
        v = xi.copy()
        for a, name in enumerate(self.strategies):
            sel = action == a
            if sel.any():
                v[sel] = options[name]()[sel]
        return np.clip(v, 0.0, self._hi)

    def _choose(self, rng: np.random.Generator, q: np.ndarray, states: np.ndarray) -> np.ndarray:
        rows = q[states]
        ties = (rows == rows.max(axis=1, keepdims=True)) * (1.0 + rng.random(rows.shape))
        greedy = ties.argmax(axis=1)
        explore = rng.random(len(states)) < self.q_epsilon
        return np.where(explore, rng.integers(len(self.strategies), size=len(states)), greedy)

    def _learn(self, q: np.ndarray, states: np.ndarray, actions: np.ndarray, rewards: np.ndarray) -> None:
        for s, a, r in zip(states.tolist(), actions.tolist(), rewards.tolist(), strict=True):
            q[s, a] += self.q_alpha * (r + self.q_gamma * q[a].max() - q[s, a])

    def _rewards(self, f_old: np.ndarray, f_new: np.ndarray) -> np.ndarray:
        better = f_new < f_old
        if self.reward == "sign":
            return np.where(better, 1.0, -1.0)
        return np.where(better, (f_old - f_new) / np.maximum(f_old, 1e-12), 0.0)

    # ------------------------------------------------------------------ the colony
    def run(self) -> QMABCResult:
        t0 = time.perf_counter()
        rng = np.random.default_rng(self.seed)
        dims, sn, n_strat = 2 * self.k, self.sn, len(self.strategies)
        x = rng.random((sn, dims)) * self._hi
        f, bad = self._fitness(x)
        trial = np.zeros(sn, dtype=np.int64)
        q, last = np.zeros((n_strat, n_strat)), rng.integers(n_strat, size=sn)
        counts = np.zeros(n_strat, dtype=np.int64)
        b = int(np.argmin(f))
        best_x, best_f, best_bad = x[b].copy(), float(f[b]), int(bad[b])
        history, hist_ok = np.empty(self.iterations), np.zeros(self.iterations, dtype=bool)
        evaluations, streak, d, n_run = sn, 0, None, self.iterations
        all_i = np.arange(sn)
        for it in range(self.iterations):
            for phase in ("employed", "onlooker"):
                if phase == "employed":
                    i = all_i
                else:
                    fit = 1.0 / (1.0 + f)
                    i = rng.choice(sn, size=sn, p=fit / fit.sum())
                actions = self._choose(rng, q, last[i])
                v = self.propose(rng, x, i, actions, best_x)
                fv, bv = self._fitness(v)
                evaluations += sn
                np.add.at(counts, actions, 1)
                self._learn(q, last[i], actions, self._rewards(f[i], fv))
                last[i] = actions
                order = np.lexsort((fv, i))  # per source, its best candidate first
                first = order[np.r_[True, i[order][1:] != i[order][:-1]]]
                win = first[fv[first] < f[i[first]]]
                fails = np.bincount(i, minlength=sn)
                trial += fails
                trial[i[win]] = 0
                x[i[win]], f[i[win]], bad[i[win]] = v[win], fv[win], bv[win]
                b = int(np.argmin(f))
                if f[b] < best_f:
                    best_x, best_f, best_bad = x[b].copy(), float(f[b]), int(bad[b])
            scout = int(np.argmax(trial))
            if trial[scout] > self.limit:
                x[scout] = self._hi - x[scout] if self.scout == "opposition" else rng.random(dims) * self._hi
                f[scout : scout + 1], bad[scout : scout + 1] = self._fitness(x[scout : scout + 1])
                trial[scout] = 0
                evaluations += 1
            history[it], hist_ok[it] = best_f, best_bad == 0
            # the paper's d rule over iterations (sb3_iql.engine.rules): equal feasible best lengths in a row
            same = it > 0 and bool(paper_continues(hist_ok[it - 1], history[it - 1], hist_ok[it], history[it]))
            streak = streak_after(streak, same, bool(hist_ok[it]))
            if d is None and paper_holds(streak, self.window):
                d = it + 2 - self.window
                if self.stop_on_convergence:
                    n_run = it + 1
                    break
        history = history[:n_run]
        path = decode_path(self.grid_map, best_x.reshape(self.k, 2))
        best_iteration = int(np.flatnonzero(history == history[-1])[0]) + 1
        return QMABCResult(
            best_path=path.cells,
            best_actions=path.actions,
            best_length=path.length,
            feasible=path.feasible,
            trials=d,
            eta=None if d is None else d + self.window,
            best_iteration=best_iteration,
            iterations=n_run,
            evaluations=evaluations,
            seconds=time.perf_counter() - t0,
            history=history,
            strategy_counts=counts,
            strategy_q=q,
        )


def run_qmabc(grid_map: GridMap, seed: int | None = None, **params: Any) -> QMABCResult:
    """``QMABC(grid_map, seed, **params).run()``."""
    return QMABC(grid_map, seed, **params).run()
