"""Bounded per-episode records: a run of any budget keeps at most ``keep_episodes`` entries, and the
numbers it reports (d, settled, time to the optimum, totals) are exact whatever the records keep."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sb3_iql.common.metrics import ConvergenceTracker, convergence, settled_episode, time_to_optimum
from sb3_iql.common.recovery import OptimumWatch, segments
from sb3_iql.utils.episode_sample import EpisodeSample, check_limit


def _cuts(n: int, points: list[int]) -> list[tuple[int, int]]:
    """Consecutive blocks of ``range(n)`` cut at ``points``."""
    edges = sorted({0, n, *(p % (n + 1) for p in points)})
    return list(itertools.pairwise(edges)) or [(0, 0)]


@given(st.integers(0, 300), st.integers(2, 40), st.integers(0, 8), st.lists(st.integers(0, 300), max_size=6))
def test_a_sample_keeps_every_stride_th_episode_within_its_limit(n: int, limit: int, tail: int, points) -> None:
    sample = EpisodeSample({"x": np.int64}, limit, tail)
    for lo, hi in _cuts(n, points):
        sample.extend({"x": np.arange(lo, hi)})
    assert sample.n_episodes == n and len(sample["x"]) <= limit
    assert sample["x"].tolist() == list(range(0, n, sample.stride)) == sample.episodes.tolist()
    assert sample.complete == (n <= limit) and sample.last("x").tolist() == list(range(max(0, n - tail), n))
    one = EpisodeSample({"x": np.int64}, limit, 0)
    for i in range(n):  # the step loop's one-at-a-time path keeps the same entries
        one.append((i,))
    assert one["x"].tolist() == sample["x"].tolist() and one.stride == sample.stride


def test_a_limit_is_an_integer_of_at_least_two_or_none() -> None:
    assert check_limit(None) is None and check_limit(2) == 2
    for bad in (1, 0, 2.5, True, "10"):
        with pytest.raises(ValueError, match="keep_episodes must be an integer >= 2 or None"):
            check_limit(bad)  # type: ignore[arg-type]


_episode = st.tuples(st.integers(5, 7), st.booleans(), st.booleans(), st.sampled_from([10.0, 11.0]), st.integers(0, 3))


@settings(max_examples=150)
@given(
    st.lists(_episode, max_size=80),
    st.integers(1, 4),
    st.lists(st.integers(0, 80), max_size=5),
    st.lists(st.integers(0, 80), max_size=3),
    st.booleans(),
)
def test_streamed_numbers_equal_those_of_the_whole_record(episodes, window: int, points, changes, initial) -> None:
    """Fed in blocks (the kernel's flushes), with map changes: the tracker's d and settled episode
    and the watch's time to the optimum and recoveries are those computed from all episodes at once."""
    n = len(episodes)
    lengths = np.array([e[0] for e in episodes], dtype=np.int64)
    ok = np.array([e[1] for e in episodes], dtype=bool)
    greedy_success = np.array([e[2] for e in episodes], dtype=bool)
    greedy_length = np.array([e[3] for e in episodes])
    greedy_path_id = (greedy_length * 10).astype(np.int64)
    greedy_residual = np.zeros(n)
    backups = np.array([e[4] for e in episodes], dtype=np.int64)
    switches = [(ep, 0, v + 1) for v, ep in enumerate(sorted({c % (n + 1) for c in changes}))]
    optima = [10.0 + (v % 2) for v in range(len(switches) + 1)]
    tracker = ConvergenceTracker(window, 1e-3, keep_episodes=2)
    watch = OptimumWatch(optima)
    watch.initial_optimal(initial)
    for lo, hi in _cuts(n, points):
        checks = (greedy_success[lo:hi], greedy_length[lo:hi], greedy_path_id[lo:hi], greedy_residual[lo:hi])
        tracker.extend_run(lengths[lo:hi], -lengths[lo:hi].astype(float), ok[lo:hi], checks, switches, lo)
        watch.extend(greedy_success[lo:hi], greedy_length[lo:hi], lengths[lo:hi], backups[lo:hi], switches, lo)
    since = max([ep for ep, _, _ in switches if ep < n] or [0]) if switches else 0
    whole = convergence(lengths, -lengths.astype(float), window, ok, since=since)
    got = tracker.result
    assert ((got.d, got.eta, got.e) if got else (None, None, None)) == (whole.d, whole.eta, whole.e)
    assert tracker.settled == settled_episode(
        greedy_success, greedy_length, greedy_path_id, greedy_residual, window, 1e-3, since
    )
    assert tracker.n_episodes == n and len(tracker.lengths) <= 2
    parts = segments(n, switches)
    for record, (v, lo, hi) in zip(watch.recoveries(), parts[1:], strict=True):
        found = time_to_optimum(greedy_success[lo:hi], greedy_length[lo:hi], lengths[lo:hi], optima[v])
        assert (record["episode"], record["n_episodes"]) == (lo, hi - lo)
        assert (record["episodes"], record["steps"]) == ((None, None) if found is None else found)
        assert record["steps_run"] == int(lengths[lo:hi].sum())
    v, lo, hi = parts[-1]
    found = time_to_optimum(
        greedy_success[lo:hi], greedy_length[lo:hi], lengths[lo:hi], optima[v], initial and len(parts) == 1
    )
    assert watch.to_optimum() == found
    expected = None if found is None else int(backups[lo : lo + found[0]].sum())
    assert watch.backups_to_optimum() == expected


def _learner_numbers(lr) -> tuple:
    e = lr.episodes
    return (
        lr.q_table.tobytes(), lr.timesteps, e.n_episodes, lr.backups, lr.convergence, lr.settled, lr.to_optimum,
        lr.backups_to_optimum, e.extra.get("recoveries"), e.tail["length"].tolist(), e.exploration_rate,
    )  # fmt: skip


@pytest.mark.parametrize(
    ("env_id", "kwargs"),
    [
        ("GridS20-v0", {"planning_steps": 4}),
        ("GridS20BlockPath-v0", {"map_changes": "told"}),
        ("GridS20BlockPath-v0", {"map_changes": "noticed", "reopen_after": 50}),
    ],
)
def test_run_batch_numbers_are_exact_when_its_records_are_decimated(monkeypatch, env_id: str, kwargs: dict) -> None:
    """Issue 21 item 7: with records bounded at 64 episodes and the kernel's buffers flushed every 32
    episodes, a run far past the stop gives the same table and numbers as one that keeps every episode,
    and its records are every stride-th episode of those."""
    import sb3_iql.engine.records as engine
    from sb3_iql.iql.many_seeds import run_batch

    args = (env_id, [3], 200_000)
    full = run_batch(*args, stop_on_convergence=False, track_greedy=True, keep_episodes=None, **kwargs).learners[0]
    monkeypatch.setattr(engine, "FLUSH_EPISODES", 32)
    short = run_batch(*args, stop_on_convergence=False, track_greedy=True, keep_episodes=64, **kwargs).learners[0]
    assert _learner_numbers(short) == _learner_numbers(full)
    e, f = short.episodes, full.episodes
    assert f.complete and not e.complete and len(e.lengths) <= 64 < e.n_episodes
    for name in ("lengths", "returns", "greedy_length", "backups", "ends"):
        assert getattr(e, name).tolist() == getattr(f, name)[:: e.stride].tolist()
    assert e.episode_index.tolist() == list(range(0, f.n_episodes, e.stride))
    assert short.convergence.converged and short.to_optimum is not None


def test_the_compiled_path_feeds_the_model_and_its_stopping_rule_every_episode(monkeypatch, tmp_path) -> None:
    """IQL.learn's compiled run flushed every 16 episodes ends as the step loop: the same tracker,
    the same stop and the same logged records (a map change on the way)."""
    from stable_baselines3.common.logger import configure

    import sb3_iql.engine.records as engine
    from sb3_iql import IQL
    from sb3_iql.common.callbacks import StopTrainingOnConvergence

    monkeypatch.setattr(engine, "FLUSH_EPISODES", 16)
    runs = {}
    for name, how in (("python", "python"), ("compiled", "compiled")):
        model = IQL("GridS20BlockPath-v0", seed=4, map_changes="told")
        model.set_logger(configure(str(tmp_path / name), ["csv"]))
        stop = StopTrainingOnConvergence()
        model.learn(400_000, callback=stop, engine=how, log_interval=25)
        runs[name] = (model, stop, (tmp_path / name / "progress.csv").read_text().splitlines())
    (slow, slow_stop, slow_log), (fast, fast_stop, fast_log) = runs["python"], runs["compiled"]
    assert fast.q_table.tobytes() == slow.q_table.tobytes() and fast._episode_num == slow._episode_num
    assert (fast.convergence, fast._tracker.settled) == (slow.convergence, slow._tracker.settled)
    assert fast._tracker.lengths.tolist() == slow._tracker.lengths.tolist()
    assert (fast_stop.stopped_episode, fast_stop.convergence) == (slow_stop.stopped_episode, slow_stop.convergence)
    assert fast_stop.stopped_episode is not None and len(fast_log) == len(slow_log) > 3
    assert [e["l"] for e in fast.ep_info_buffer] == [e["l"] for e in slow.ep_info_buffer]


def test_a_tracker_saved_with_its_history_in_lists_loads_and_goes_on() -> None:
    """A model saved before the history was bounded (tests/data: saved at commit fa5d1d7 after 3,000
    steps on GridS10-v0) loads with its tracker upgraded and trains on."""
    from pathlib import Path

    from sb3_iql import IQL

    model = IQL.load(Path(__file__).parent / "data" / "iql_s10_fa5d1d7.zip", env="GridS10-v0")
    t = model._tracker
    assert (t.n_episodes, model._episode_num, model.num_timesteps) == (270, 270, 3_000)
    assert t.result is not None and t.result.d == 1 and t.holds("paper")
    model.learn(1_000, reset_num_timesteps=False)
    assert model._tracker.n_episodes > 270 and model.num_timesteps == 4_000


def test_a_decimated_curve_is_drawn_at_its_true_episodes() -> None:
    from sb3_iql.experiments.plots import _on_one_axis

    full = np.arange(100.0)
    x, mat = _on_one_axis([full, full[::8]], [1, 8])  # one run kept every episode, the other every 8th
    assert x[0] == 1 and x[-1] == 100 and np.all(np.diff(x) > 0)
    assert mat[0].tolist() == (x - 1).tolist()  # episode x's value
    assert mat[1].tolist() == ((x - 1) // 8 * 8).tolist()  # the last kept episode's value
    x, mat = _on_one_axis([full, full[:50]], [1, 1])  # no decimation: every episode, the short one held
    assert x.tolist() == list(range(1, 101)) and mat[1][-1] == 49
