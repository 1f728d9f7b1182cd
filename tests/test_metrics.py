"""The paper's metrics: convergence (η, d, e) and J (eq. 9) against its own tables."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from sb3_iql.metrics import Convergence, ConvergenceTracker, convergence, improvement_index

# (η, d, e) from the paper's Tables 9-11: variant a (Euclidean) and d (Chebyshev)
TABLES = {
    "10x10": ((157, 147, 2543.26), (133, 123, 2726.95), 12.95),
    "20x20": ((486, 476, 8794.61), (376, 366, 9594.86), 18.28),
    "30x30": ((779, 769, 14096.71), (707, 697, 14849.47), 7.98),
}


@pytest.mark.parametrize("size", sorted(TABLES))
def test_improvement_index_reproduces_table_12(size: str) -> None:
    a, d, expected = TABLES[size]
    assert improvement_index(a, d) == pytest.approx(expected, abs=0.006)


def test_table_12_terms_10x10() -> None:
    (eta1, d1, e1), (eta2, d2, e2), _ = TABLES["10x10"]
    assert 100 * (eta1 - eta2) / eta1 == pytest.approx(15.29, abs=0.005)
    assert 100 * (d1 - d2) / d1 == pytest.approx(16.33, abs=0.005)
    assert 100 * (e2 - e1) / abs(e1) == pytest.approx(7.23, abs=0.01)


def test_improvement_index_with_negative_returns_rewards_less_cost() -> None:
    base = Convergence(eta=110, d=100, e=-40.0, window=10, n_episodes=200)
    better = Convergence(eta=90, d=80, e=-36.0, window=10, n_episodes=200)
    assert improvement_index(base, better) > 0
    assert improvement_index(better, base) < 0
    with pytest.raises(ValueError, match="converged"):
        improvement_index(base, Convergence(None, None, None, 10, 5))


def test_convergence_basic() -> None:
    lengths = [30, 25, 27, 20, 20, 20, 20]
    returns = [-30.0, -25, -27, -20, -20, -20, -20]
    c = convergence(lengths, returns, window=3)
    assert (c.d, c.eta, c.e) == (4, 7, -20.0)
    assert convergence(lengths, returns, window=5).d is None


def test_window_of_truncated_episodes_does_not_count() -> None:
    lengths = [100] * 12 + [20] * 10
    ok = [False] * 12 + [True] * 10
    c = convergence(lengths, [-1.0] * 22, window=10, successes=ok)
    assert c.d == 13 and c.eta == 23


@given(
    st.lists(st.tuples(st.integers(5, 8), st.booleans()), min_size=0, max_size=60),
    st.integers(1, 6),
)
def test_tracker_matches_batch(episodes: list[tuple[int, bool]], window: int) -> None:
    lengths = [ln for ln, _ in episodes]
    ok = [s for _, s in episodes]
    returns = [-float(ln) for ln in lengths]
    batch = convergence(lengths, returns, window, successes=ok)
    tracker = ConvergenceTracker(window)
    for ln, r, s in zip(lengths, returns, ok, strict=True):
        tracker.add(ln, r, s)
    if batch.d is None:
        assert tracker.result is None
    else:
        assert tracker.result is not None
        assert (tracker.result.d, tracker.result.eta, tracker.result.e) == (batch.d, batch.eta, batch.e)
        # brute force definition
        k = batch.d - 1
        assert all(ok[k : k + window]) and np.std(lengths[k : k + window]) == 0
        for j in range(k):
            assert not (all(ok[j : j + window]) and np.std(lengths[j : j + window]) == 0)


def test_bad_input() -> None:
    with pytest.raises(ValueError, match="window"):
        convergence([1], [1.0], window=0)
    with pytest.raises(ValueError, match="equal length"):
        convergence([1, 2], [1.0])
