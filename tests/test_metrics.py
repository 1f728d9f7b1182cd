"""The paper's metrics: convergence (η, d, e) and J (eq. 9) against its own tables."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from sb3_iql.common.metrics import (
    Convergence,
    ConvergenceTracker,
    GreedyCheck,
    convergence,
    improvement_index,
    is_optimal,
    settled_episode,
    time_to_optimum,
)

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


# ----------------------------------------------------------------------------- the settled rule
def _holds_at(checks: list[GreedyCheck], j: int, window: int, tol: float) -> bool:
    """Brute-force definition: after check j (0-based) the last W checks are one successful path
    (same id, same length) and the latest residual is within tol."""
    if j + 1 < window:
        return False
    last = checks[j + 1 - window : j + 1]
    same = len({(c.path_id, c.length) for c in last}) == 1
    return same and all(c.success for c in last) and checks[j].residual <= tol


@given(
    st.lists(
        st.builds(
            GreedyCheck,
            st.booleans(),
            st.sampled_from([10.0, 11.0]),
            st.integers(1, 3),
            st.sampled_from([0.0, 5e-4, 0.3]),
        ),
        max_size=60,
    ),
    st.integers(1, 6),
)
def test_settled_rule_never_fires_while_the_greedy_path_changes(checks, window: int) -> None:
    tol = 1e-3
    success, length, path_id, residual = zip(*checks, strict=True) if checks else ((), (), (), ())
    k = settled_episode(success, length, path_id, residual, window, tol)
    first = next((j + 1 for j in range(len(checks)) if _holds_at(checks, j, window, tol)), None)
    assert k == first
    if k is not None:  # the greedy path was the same over the whole window before the stop
        assert len({(checks[j].path_id, checks[j].length) for j in range(k - window, k)}) == 1
    tracker = ConvergenceTracker(window, tol)
    for i, c in enumerate(checks):
        tracker.add(5, -5.0, True, c)
        assert tracker.holds("settled") == _holds_at(checks, i, window, tol)
    assert tracker.settled == k


def test_papers_d_is_unchanged_on_recorded_runs() -> None:
    """Episode sequences recorded from real runs (plain QL on S10; ε-decay QL and γ = 0.95 IQL on S20),
    with the d and η the implementation before the settled rule gave for them."""
    import json
    from pathlib import Path

    recorded = json.loads((Path(__file__).parent / "data" / "recorded_episodes.json").read_text())
    for rec in recorded:
        c = convergence(rec["lengths"], [-float(x) for x in rec["lengths"]], 10, successes=rec["successes"])
        assert (c.d, c.eta) == (rec["d"], rec["eta"]), rec["env"]
        tracker = ConvergenceTracker(10)
        for length, success in zip(rec["lengths"], rec["successes"], strict=True):
            tracker.add(length, -float(length), success)
        assert tracker.result is not None and tracker.result.d == rec["d"]


def test_time_to_optimum() -> None:
    lengths = [30, 20, 20, 20]
    assert time_to_optimum([True, True, True, True], [14.0, 12.0, 12.0, 12.0], lengths, 12.0) == (2, 50)
    assert time_to_optimum([True] * 4, [12.0, 14.0, 12.0, 12.0], lengths, 12.0) == (3, 70)
    assert time_to_optimum([True] * 4, [12.0] * 4, lengths, 12.0) == (1, 30)
    assert time_to_optimum([True] * 4, [12.0] * 4, lengths, 12.0, initial_optimal=True) == (0, 0)
    assert time_to_optimum([True, True, True, False], [12.0] * 4, lengths, 12.0) is None
    assert time_to_optimum([], [], [], 12.0) is None
    assert is_optimal(12.0 + 1e-12, 12.0) and not is_optimal(12.001, 12.0)


@given(
    st.lists(
        st.tuples(st.integers(5, 7), st.booleans(), st.booleans(), st.integers(1, 2), st.sampled_from([0.0, 2e-3])),
        max_size=50,
    ),
    st.integers(1, 4),
    st.integers(0, 5),
)
def test_extend_is_add_one_at_a_time(episodes, window: int, more: int) -> None:
    """The vectorised extend (IQL's compiled path) leaves the tracker exactly as add() does, and a
    stream continued afterwards goes on the same way."""
    lengths = np.array([e[0] for e in episodes], dtype=np.int64)
    ok = np.array([e[1] for e in episodes], dtype=bool)
    greedy = (
        np.array([e[2] for e in episodes], dtype=bool),
        np.array([10.0 + e[3] for e in episodes]),
        np.array([e[3] for e in episodes], dtype=np.int64),
        np.array([e[4] for e in episodes]),
    )
    a, b = ConvergenceTracker(window, 1e-3), ConvergenceTracker(window, 1e-3)
    for i in range(len(lengths)):
        a.add(int(lengths[i]), -float(lengths[i]), bool(ok[i]), tuple(x[i].item() for x in greedy))
    b.extend(lengths, -lengths.astype(float), ok, greedy)
    for _ in range(more):  # continuing the stream
        for t in (a, b):
            t.add(6, -6.0, True, (True, 11.0, 1, 0.0))
    assert (a.result, a.settled, a._streak, a._settled_streak) == (b.result, b.settled, b._streak, b._settled_streak)
    for x, y in ((a.lengths, b.lengths), (a.returns, b.returns), (a.successes, b.successes)):
        assert x.tolist() == y.tolist()
    assert a.greedy == b.greedy and a.n_episodes == b.n_episodes == len(episodes) + more


@pytest.mark.parametrize(
    ("env_id", "kwargs"),
    [
        ("GridS20-v0", {"warm_start": None, "reward_shaping": None, "planning_steps": 0}),
        ("GridS30-v0", {"planning_steps": 0}),
        ("GridS20-v0", {"gamma": 0.99, "planning_steps": 0}),
        ("GridS30-v0", {}),  # the defaults: exact planning from the bound, certified by one check
    ],
)
def test_after_the_settled_rule_holds_the_greedy_path_never_changes(env_id: str, kwargs: dict) -> None:
    """Recorded runs that keep training long after the stop would have come: from the episode the
    settled rule names on, every greedy check reaches the goal on a path of the same, optimal length.
    (The cells may still switch between equally short paths as their values converge.)"""
    from sb3_iql.iql.many_seeds import run_batch

    stopped = run_batch(env_id, [0, 1, 2], 3_000_000, **kwargs).learners
    for lr in stopped:
        more = run_batch(env_id, [lr.seed], 3 * lr.timesteps, stop_on_convergence=False, track_greedy=True, **kwargs)
        eps = more.learners[0].episodes
        window = 1 if "planning_steps" not in kwargs else 10
        k = settled_episode(eps.greedy_success, eps.greedy_length, eps.greedy_path_id, eps.greedy_residual, window)
        assert k == lr.settled  # the same rule, on the recorded checks
        assert eps.greedy_success[k - 1 :].all()
        assert all(is_optimal(x, lr.optimal_length) for x in eps.greedy_length[k - 1 :].tolist()), (env_id, lr.seed)


def test_a_restart_measures_the_episodes_after_it_on_every_path() -> None:
    """ConvergenceTracker.restart (a map change), extend_run and the functions' ``since`` agree, with
    episode numbers counted from the start of training (issue 21 item 20)."""
    rng = np.random.default_rng(7)
    n, at = 300, 120
    lengths = np.where(np.arange(n) % 50 < 30, 17, rng.integers(15, 20, n))
    returns = -lengths.astype(float)
    ok = rng.random(n) > 0.05
    greedy = (ok, lengths.astype(float), (np.arange(n) // 40).astype(np.int64), np.where(np.arange(n) % 7, 0.0, 1.0))
    one = ConvergenceTracker(5)
    for i in range(n):
        if i == at:
            one.restart(1)
        one.add(int(lengths[i]), float(returns[i]), bool(ok[i]), tuple(g[i] for g in greedy))  # type: ignore[arg-type]
    many = ConvergenceTracker(5)
    many.extend_run(lengths, returns, ok, greedy, [(at, 0, 1)])
    assert one.since == many.since == at and one.version == many.version == 1
    assert one.result == many.result
    whole_run = convergence(lengths, returns, 5, ok, since=at)  # n_episodes: the whole run's, not the stop's
    assert one.result is not None and whole_run.n_episodes == n
    assert (one.result.eta, one.result.d, one.result.e) == (whole_run.eta, whole_run.d, whole_run.e)
    assert one.result.d > at and one.result.since == whole_run.since == at
    assert one.settled == many.settled == settled_episode(*greedy, window=5, since=at)
    assert one.settled is not None and one.settled > at
    whole = ConvergenceTracker(5)
    whole.extend(lengths, returns, ok, greedy)
    assert whole.result is not None and whole.result.d < at  # without the restart: the first stretch's answer
