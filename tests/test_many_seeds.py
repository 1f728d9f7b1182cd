"""The compiled batch engine is IQL.learn, faster: same seed, same table, for every variant."""

from __future__ import annotations

import numpy as np
import pytest

from sb3_iql import IQL, GridEnv, GridMap
from sb3_iql.common.callbacks import GridMetricsCallback, StopTrainingOnConvergence
from sb3_iql.iql.many_seeds import run_batch
from sb3_iql.iql.variants import variant_kwargs

CASES = [
    ("a", {}),
    ("b", {}),
    ("c", {}),
    ("d", {}),
    ("c", {"uch_mode": "paper", "distance": "chebyshev"}),
    ("d", {"distance": "manhattan", "learning_starts": 150}),
    ("a", {"exploration_initial_eps": 0.5, "exploration_final_eps": 0.05, "exploration_fraction": 0.3}),
    ("c", {"exploration_initial_eps": 0.4, "exploration_decay": 0.95}),
    ("d", {"preset": "paper"}),
]


@pytest.mark.parametrize(("variant", "extra"), CASES)
def test_kernel_equals_python_path(variant: str, extra: dict) -> None:
    kwargs = {**variant_kwargs(variant), **extra}
    for env_id, steps in (("GridS10-v0", 4_000), ("GridS20-v0", 12_000)):
        model = IQL(env_id, seed=11, **kwargs).learn(steps, engine="python")
        learner = run_batch(env_id, [11], steps, stop_on_convergence=False, **kwargs).learners[0]
        assert learner.q_table.tobytes() == model.q_table.tobytes()
        assert learner.timesteps == model.num_timesteps
        assert len(learner.episode_lengths) == model._episode_num
        assert learner.episode_lengths.tolist() == model._tracker.lengths.tolist()
        assert learner.episode_returns.tolist() == pytest.approx(model._tracker.returns.tolist(), abs=1e-6)


def test_stop_on_convergence_matches_the_callback() -> None:
    model_free = {"warm_start": None, "planning_steps": 0}  # d and η happen (a planning learner stops first)
    model = IQL("GridS20-v0", seed=4, **model_free).learn(300_000, callback=StopTrainingOnConvergence())
    learner = run_batch("GridS20-v0", [4], 300_000, **model_free).learners[0]
    assert learner.timesteps == model.num_timesteps
    assert learner.q_table.tobytes() == model.q_table.tobytes()
    assert (learner.convergence.d, learner.convergence.eta) == (model.convergence.d, model.convergence.eta)
    assert learner.convergence.e == pytest.approx(model.convergence.e, abs=1e-6)


def test_learner_i_equals_a_batch_of_one_and_threads_do_not_matter() -> None:
    kwargs = {"warm_start": None, "exploration_initial_eps": 0.2, "exploration_fraction": 0.5}
    batch = run_batch("GridS10-v0", [5, 6, 7, 8], 6_000, n_jobs=2, **kwargs)
    again = run_batch("GridS10-v0", [5, 6, 7, 8], 6_000, n_jobs=1, **kwargs)
    assert np.array_equal(batch.q_tables, again.q_tables)
    single = run_batch("GridS10-v0", [7], 6_000, **kwargs).learners[0]
    assert np.array_equal(batch.learners[2].q_table, single.q_table)
    assert np.array_equal(batch.learners[2].episode_lengths, single.episode_lengths)
    assert not np.array_equal(batch.learners[0].q_table, batch.learners[1].q_table)
    assert batch.q_tables.shape == (4, 100, 8)


def test_accepts_maps_and_reports_convergence() -> None:
    grid = GridMap.random(12, 0.2, seed=3)
    result = run_batch(grid, 3, 100_000, track_greedy=True, **variant_kwargs("d"))
    assert result.variant == "d"
    for learner in result.learners:
        assert learner.stopped and learner.settled == len(learner.episode_lengths)
        assert learner.optimal and learner.ratio == pytest.approx(1.0)
        episodes, steps = learner.to_optimum
        assert 0 <= episodes <= learner.settled and steps <= learner.timesteps
        assert learner.warm_stats["paco/ant_steps"] > 0 and learner.seconds > learner.warm_stats["paco/seconds"]


@pytest.mark.parametrize(
    ("args", "kwargs", "match"),
    [
        (("GridS10-v0", [], 10), {}, "at least one seed"),
        (("GridS10-v0", 2, 0), {}, "total_timesteps"),
        (("GridS10-v0", 2, 10), {"learning_rate": lambda p: 0.3 * p}, "constant learning_rate"),
        (("CliffWalking-v1", 2, 10), {}, "grid env"),
        (("GridS10-v0", 2, 10), {"n_jobs": 0}, "n_jobs"),
    ],
)
def test_errors(args: tuple, kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        run_batch(*args, **kwargs)


@pytest.mark.parametrize(("variant", "extra"), [*CASES, ("default", {}), ("default", {"map_changes": "noticed"})])
def test_the_batch_learner_is_the_model_without_sb3(variant: str, extra: dict) -> None:
    """run_batch's learner (no SB3 model) resolves every setting, the variant, the planner and the settled
    window exactly as IQL(...) does."""
    from sb3_iql.iql.learner import Learner

    kwargs = {**(variant_kwargs(variant) if variant != "default" else {}), **extra}
    model = IQL("GridS20-v0", seed=3, **kwargs)
    learner = Learner.from_kwargs(GridEnv("S20"), seed=3, **kwargs)
    assert learner.settings == model.settings
    assert learner.engine_settings() == model.engine_settings()
    assert (learner.variant, learner.planner_kind, learner.settled_window) == (
        model.variant,
        model.planner_kind,
        model.settled_window,
    )
    assert type(learner.warm) is type(model.variant_on(model.env).warm_start)
    assert learner.initial_table().tobytes() == model.q_table.tobytes()


def test_the_batch_learner_takes_iql_arguments_and_checks_them_as_iql_does() -> None:
    import inspect

    from sb3_iql.iql.learner import IQL_ARGUMENTS

    params = set(inspect.signature(IQL.__init__).parameters) - {"self", "policy", "env", "_init_setup_model"}
    assert params == IQL_ARGUMENTS
    with pytest.raises(TypeError, match="unexpected keyword argument 'learning_rat'"):
        run_batch("GridS10-v0", 1, 10, learning_rat=0.5)
    for bad in ({"learning_rate": -1.0}, {"gamma": 2.0}, {"planning_method": "magic"}, {"reopen_after": 3}):
        with pytest.raises(ValueError) as by_iql:
            IQL("GridS10-v0", **bad)
        with pytest.raises(ValueError) as by_batch:
            run_batch("GridS10-v0", 1, 10, **bad)
        assert str(by_batch.value) == str(by_iql.value)


@pytest.mark.parametrize("variant", ["a", "b", "c", "d"])
def test_iql_learn_dispatches_to_the_kernel_and_ends_in_the_same_state(variant: str, tmp_path) -> None:
    from stable_baselines3.common.logger import configure

    kwargs = variant_kwargs(variant)
    slow = IQL("GridS20-v0", seed=2, **kwargs)
    slow.set_logger(configure(str(tmp_path / "slow"), ["csv"]))
    slow.learn(30_000, engine="python", log_interval=10)
    fast = IQL("GridS20-v0", seed=2, **kwargs)
    fast.set_logger(configure(str(tmp_path / "fast"), ["csv"]))
    fast.learn(30_000, log_interval=10)  # no callback: the compiled path
    assert (tmp_path / "fast" / "progress.csv").read_text().count("compiled") == 1
    rows = {k: _csv_rows(tmp_path / k / "progress.csv") for k in ("slow", "fast")}
    assert len(rows["fast"]) == len(rows["slow"]) == slow._episode_num // 10 >= 2
    for a, b in zip(rows["slow"], rows["fast"], strict=True):  # the same records, up to wall-clock
        timing = {"time/fps", "time/time_elapsed", "train/engine", "paco/seconds"}
        assert {k: v for k, v in a.items() if k not in timing} == {k: v for k, v in b.items() if k not in timing}
    assert fast.q_table.tobytes() == slow.q_table.tobytes()
    assert (fast.num_timesteps, fast._episode_num) == (slow.num_timesteps, slow._episode_num)
    assert fast.convergence == slow.convergence
    assert fast._tracker.lengths.tolist() == slow._tracker.lengths.tolist()
    assert [e["l"] for e in fast.ep_info_buffer] == [e["l"] for e in slow.ep_info_buffer]
    assert fast.exploration_rate == slow.exploration_rate
    # and it keeps learning through the step loop afterwards
    fast.learn(1_000, reset_num_timesteps=False)
    assert fast.num_timesteps == 31_000


def test_engine_choice() -> None:
    model = IQL("GridS10-v0", seed=0)
    with pytest.raises(ValueError, match="unknown engine 'gpu'"):
        model.learn(10, engine="gpu")
    with pytest.raises(ValueError, match="engine='compiled' needs"):
        model.learn(10, engine="compiled", callback=GridMetricsCallback())
    model.learn(10, engine="compiled", progress_bar=True, callback=StopTrainingOnConvergence())


def _csv_rows(path) -> list[dict[str, str]]:
    import csv

    with open(path) as fh:
        return list(csv.DictReader(fh))


@pytest.mark.slow
def test_a_huge_budget_costs_the_episodes_run_not_the_budget() -> None:
    """run_batch(total_timesteps=10**9) with the settled stop: memory grows with the episodes actually run
    (buffers double), so the call stays far below 200 MB and returns in about the time of a short run."""
    import subprocess
    import sys

    code = """
import resource, time, tracemalloc
from sb3_iql.iql.many_seeds import run_batch
run_batch("GridS10-v0", [0], 1_000, n_jobs=1)  # imports, numba caches, PACO: not what is measured
rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
tracemalloc.start()
t0 = time.perf_counter()
res = run_batch("GridS10-v0", [0, 1], 10**9, n_jobs=1)
seconds = time.perf_counter() - t0
peak = tracemalloc.get_traced_memory()[1]
rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(seconds, peak, (rss1 - rss0) * 1024, all(lr.stopped for lr in res.learners), res.timesteps)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    seconds, peak, rss_growth, stopped, steps = float(out[0]), int(out[1]), int(out[2]), out[3] == "True", int(out[4])
    assert stopped and steps < 100_000
    assert seconds < 2.0, seconds
    assert peak < 200e6 and rss_growth < 200e6, (peak, rss_growth)


def test_a_run_expected_to_take_minutes_says_so_before_it_starts() -> None:
    from stable_baselines3.common.callbacks import StopTrainingOnMaxEpisodes

    from sb3_iql.utils.time_estimate import training_seconds

    model = IQL(GridEnv(GridMap.random(128, 0.25, seed=0)), seed=0)
    with pytest.warns(
        UserWarning, match=r"128×128 map \(12,354 free cells\) should take about [\d,]+ min for the whole"
    ):
        model.learn(10**9, callback=StopTrainingOnMaxEpisodes(1), engine="python")  # stops after one episode
    assert model._episode_num == 1
    seconds, steps = training_seconds(12_354, 10**10, stops=True)
    assert steps < 10**10 and 0.1 < seconds < 60  # the default IQL settles a 128×128 map in well under a minute
    assert training_seconds(786_000, 10**10, stops=True)[0] > 60  # a 1024×1024 map takes minutes


@pytest.mark.parametrize(
    "extra",
    [
        {},
        {"exploration_initial_eps": 0.3, "exploration_decay": 0.9},
        {"exploration_initial_eps": 0.3, "exploration_fraction": 0.5},
    ],
)
@pytest.mark.parametrize("rule", ["settled", "paper"])
def test_a_stopped_run_ends_as_the_step_loop_leaves_it(extra: dict, rule: str, tmp_path) -> None:
    """After StopTrainingOnConvergence stops a run, the compiled path leaves the model and the callback
    exactly as SB3's step loop does: ε, progress, info buffers, log records, the callback's results."""
    from stable_baselines3.common.logger import configure

    models, callbacks, rows = {}, {}, {}
    for engine in ("python", "compiled"):
        cb = StopTrainingOnConvergence(rule=rule)
        model = IQL("GridS10-v0", seed=3, warm_start=None, **extra)
        model.set_logger(configure(str(tmp_path / engine), ["csv"]))
        model.learn(500_000, callback=cb, engine=engine, log_interval=7)
        models[engine], callbacks[engine], rows[engine] = model, cb, _csv_rows(tmp_path / engine / "progress.csv")
    slow, fast = models["python"], models["compiled"]
    assert fast.num_timesteps == slow.num_timesteps < 500_000
    assert fast.q_table.tobytes() == slow.q_table.tobytes()
    assert fast.exploration_rate == slow.exploration_rate
    assert fast._current_progress_remaining == slow._current_progress_remaining
    assert list(fast.ep_info_buffer) == [dict(e, t=0.0) for e in slow.ep_info_buffer]
    assert list(fast.ep_success_buffer) == list(slow.ep_success_buffer)
    assert callbacks["compiled"].convergence == callbacks["python"].convergence
    assert callbacks["compiled"].stopped_episode == callbacks["python"].stopped_episode == slow._episode_num
    timing = {"time/fps", "time/time_elapsed", "train/engine"}
    strip = lambda rs: [{k: v for k, v in r.items() if k not in timing} for r in rs]  # noqa: E731
    assert strip(rows["compiled"]) == strip(rows["python"])


def test_train_table_refuses_a_chunk_that_cannot_make_progress() -> None:
    from sb3_iql.engine import GridTables, LearnSettings, RunOptions, train_table

    grid = GridEnv("S10")
    q = np.zeros((grid.grid_map.n_states, 8))
    for bad in ({"chunk_steps": 0}, {"chunk_steps": 2.5}, {"initial_capacity": 0}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            train_table(q, np.random.default_rng(0), GridTables.from_env(grid), LearnSettings(0.3, 1.0), 100,
                        options=RunOptions(**bad))  # fmt: skip


def test_records_that_would_not_fit_in_memory_stop_with_one_clear_line() -> None:
    """Asked to keep every episode (``keep_episodes=None``), a budget of tiny episodes without a stopping
    rule needs per-episode records beyond the memory: a MemoryError that says so (and the table keeps
    what was learned), not the machine's OOM killer."""
    from sb3_iql.engine import GridTables, LearnSettings, RunOptions, train_table

    grid = GridEnv("S10")
    q = np.zeros((grid.grid_map.n_states, 8))
    with pytest.raises(MemoryError, match=r"per-episode records of 65,536 episodes need .* smaller total_timesteps"):
        train_table(q, np.random.default_rng(0), GridTables.from_env(grid), LearnSettings(0.3, 1.0), 10**7,
                    options=RunOptions(memory_limit=400_000, keep_episodes=None))  # fmt: skip
    assert q.min() < 0  # it learned before it stopped


RECORD_CASES = [
    ("S10", "d", 3_000, None),  # the paper's IQL, settled
    ("S20", "a", 3_000, None),  # plain Q-learning, short: greedy paths that fail (cycles, walls)
    ("S20", "default", 20_000, None),  # IQL's defaults (the bound, exact planning)
    ("S20", "d", 30_000, "block-path"),  # a map that changes: the path on the version the run ended on
]


@pytest.mark.parametrize(("name", "variant", "steps", "schedule"), RECORD_CASES)
def test_a_learner_record_holds_the_path_its_last_greedy_check_walked(
    name: str, variant: str, steps: int, schedule: str | None
) -> None:
    """The record of a compare cell comes from the run (no re-play of the greedy policy on a GridEnv): a path that
    reaches the goal is the one the policy plays, cell for cell, with the env's length bit for bit; one that fails
    ends where the check stopped (before a blocked move, at the first revisited cell, or out of moves)."""
    from sb3_iql.changing.schedules import named_schedule
    from sb3_iql.common.callbacks import greedy_rollout
    from sb3_iql.iql.policies import TableModel

    kwargs = variant_kwargs(variant) if variant != "default" else {}
    env = GridEnv(name, schedule=None if schedule is None else named_schedule(name, schedule, every=30))
    seen = set()
    for seed in range(4):
        lr = run_batch(env, [seed], steps, track_greedy=True, n_jobs=1, **kwargs).learners[0]
        rec = lr.record()
        final = env.version_env(int(lr.episodes.extra.get("version", 0)))
        info = greedy_rollout(TableModel(lr.q_table), final)
        assert rec["greedy_success"] is bool(info["success"]) is lr.greedy_success
        assert rec["optimal_length"] == final.optimal_length
        path = rec["path"]
        assert path[0] == list(final.grid_map.start)
        if info["success"]:
            assert path == [list(map(int, c)) for c in final.trajectory]
            assert rec["greedy_length"] == float(info["path_length"])
            assert path[-1] == list(final.grid_map.goal)
        else:
            assert rec["greedy_length"] is None
            assert len({tuple(c) for c in path[:-1]}) == len(path) - 1  # no cell twice before its last
            assert path == [list(map(int, c)) for c in final.trajectory][: len(path)]  # the policy's own moves
        assert ("recoveries" in rec) is (schedule is not None)
        seen.add(rec["greedy_success"])
    if variant == "a":
        assert False in seen  # failing paths are covered
