"""Readings of the paper's ambiguous passages that no other test pins (docs/paper.md, the reading table)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sb3_iql import IQL, GridEnv
from sb3_iql.grid.maps import load_builtin_map
from sb3_iql.grid.moves import transition_tables
from sb3_iql.iql.uch import metric, mu_schedule
from sb3_iql.paco.search import heuristic_weights


def test_mu_t_counts_training_episodes_from_0_inside_iql() -> None:
    """μ(t) of Tables 3–5: t is the index of the training episode (0 for the first), not a step count.

    With α = 1 and γ = 0 the first update writes the shaped reward itself: −μ(0)·d_chebyshev(move)."""
    kw = {"warm_start": None, "reward_shaping": "uch", "uch_mode": "paper", "distance": "chebyshev", "mu0": 0.016}
    model = IQL("GridS10-v0", learning_rate=1.0, gamma=0.0, seed=0, **kw).learn(1, engine="python")
    grid = GridEnv("S10")
    s = grid.start_state
    moved = np.flatnonzero(model.q_table[s] != 0.0)
    assert len(moved) == 1
    a = int(moved[0])
    d_row, d_col = grid.tables.moves[a]
    expected = -mu_schedule(0, 0.016) * float(metric("chebyshev", d_row, d_col))
    assert model.q_table[s, a] == pytest.approx(expected, abs=1e-7)  # float32 env reward: −√2 + √2 ≈ 2e-8
    assert mu_schedule(0, 0.016) == pytest.approx(0.016 / (2 * math.pi))  # t = 0: μ0 / (π + π e^0)


def test_raw_reward_s_double_prime_is_the_cell_before_the_move() -> None:
    """Eq. 2: r = −‖s − s''‖ with s'' the agent's previous cell: a move's reward is minus its own length;
    a blocked move (s = s'') is charged the attempted length, not the 0 the formula would give."""
    grid = GridEnv("S10")
    t = grid.tables
    rows, cols = np.divmod(np.arange(t.next_state.shape[0]), grid.grid_map.n_cols)
    nr, nc = np.divmod(t.next_state, grid.grid_map.n_cols)
    moved = ~t.blocked
    dist = np.hypot(nr - rows[:, None], nc - cols[:, None])
    np.testing.assert_allclose(t.cost[moved], dist[moved])
    attempted = np.hypot(*t.moves.T.astype(float))
    np.testing.assert_allclose(t.cost[t.blocked], np.broadcast_to(attempted, t.cost.shape)[t.blocked])
    assert np.all(t.cost[t.blocked] > 0)


def test_eq4_eta_default_is_the_exponential_of_minus_the_goal_distance() -> None:
    """η of eq. 4 is undefined in the paper: run_paco's default is η_j = exp(−d(j, goal)), β = 0.5, so a
    move's weight relative to staying is e^(−β Δd) whatever the distance to the goal."""
    from sb3_iql.paco.search import DEFAULT_BETA, PACOParams

    assert PACOParams().heuristic == "exponential" and DEFAULT_BETA["exponential"] == 0.5
    gm = load_builtin_map("S20")
    tables = transition_tables(gm)
    w = heuristic_weights(gm, tables, "exponential", 0.5)
    rows, cols = np.divmod(np.arange(gm.n_states), gm.n_cols)
    d = np.hypot(rows - gm.goal[0], cols - gm.goal[1])
    legal = ~tables.blocked
    expected = np.exp(-0.5 * (d[tables.next_state] - d[:, None]))
    np.testing.assert_allclose(w[legal], expected[legal])
    assert np.all(w[tables.blocked] == 0.0)


def test_every_test_the_reading_table_names_exists() -> None:
    """docs/paper.md's "Pinned by" column names real test functions."""
    import re
    from pathlib import Path

    root = Path(__file__).resolve().parent
    named = set(re.findall(r"`(test_[a-z0-9_]+)`", (root.parent / "docs" / "paper.md").read_text()))
    defined = {m for p in root.glob("test_*.py") for m in re.findall(r"^def (test_[a-z0-9_]+)", p.read_text(), re.M)}
    assert len(named) > 40
    assert named <= defined, sorted(named - defined)
