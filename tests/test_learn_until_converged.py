"""``model.learn()`` with no budget (the design card's own line) and the CLI's compiled path."""

from __future__ import annotations

import warnings

import pytest
from stable_baselines3.common.callbacks import BaseCallback

from sb3_iql import IQL, GridEnv
from sb3_iql.cli.commands import main
from sb3_iql.common.callbacks import StopTrainingOnConvergence, greedy_rollout
from sb3_iql.utils.time_estimate import default_budget


def s10_cap() -> int:
    return default_budget(int((GridEnv("S10").grid_map.grid == 0).sum()))


def test_the_users_line_trains_until_settled_on_the_compiled_path() -> None:
    model = IQL("GridS20-v0", seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no "did not hold" warning: it settled
        assert model.learn() is model
    assert model.settled is not None and model.settled == model._episode_num
    assert 0 < model.num_timesteps < default_budget(294)
    info = greedy_rollout(model, GridEnv("S20"))
    assert info["success"] and info["path_length"] == pytest.approx(GridEnv("S20").optimal_length)


def test_no_budget_is_the_same_run_as_a_budget_with_the_stop() -> None:
    a = IQL("GridS10-v0", seed=3).learn()
    b = IQL("GridS10-v0", seed=3).learn(s10_cap(), callback=StopTrainingOnConvergence())
    assert a.num_timesteps == b.num_timesteps
    assert (a.q_table == b.q_table).all()


def test_no_budget_on_the_step_loop_keeps_the_users_callbacks() -> None:
    class Count(BaseCallback):
        def _on_step(self) -> bool:
            return True

    count = Count()
    model = IQL("GridS10-v0", seed=1).learn(callback=count)  # a custom callback: SB3's step loop
    assert count.n_calls == model.num_timesteps > 0
    assert model.settled == model._episode_num


def test_a_given_stop_callback_is_used_not_doubled() -> None:
    stop = StopTrainingOnConvergence(rule="paper")
    model = IQL("GridS10-v0", seed=2).learn(callback=stop)
    assert stop.stopped_episode is not None and stop.stopped_episode == model._episode_num


def test_cap_reached_unconverged_warns_with_the_cap() -> None:
    model = IQL("GridS10-v0", seed=0)
    with pytest.warns(UserWarning, match=rf"did not hold within the cap of {s10_cap():,} env steps"):
        model.learn(callback=StopTrainingOnConvergence(window=10**6))  # a window no run can fill
    assert model.num_timesteps == s10_cap()


def test_verbose_states_the_cap(capsys) -> None:
    IQL("GridS10-v0", seed=0, verbose=1).learn()
    out = capsys.readouterr().out
    assert f"no budget given: training until the settled rule holds, at most {s10_cap():,} env steps" in out


def test_no_budget_needs_a_grid_env() -> None:
    with pytest.raises(ValueError, match=r"needs a grid env .* model.learn\(total_timesteps=...\)"):
        IQL("FrozenLake-v1").learn()


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), 1.5, -1, 2**63, 10**400, True, "100"])
def test_bad_budgets_are_one_line_errors(bad: object) -> None:
    with pytest.raises(ValueError, match=r"total_timesteps must be (a non-negative integer|at most)"):
        IQL("GridS10-v0").learn(bad)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("free", "cap"), [(1, 100_000), (80, 210_000), (86, 230_000), (294, 1_400_000), (5_239, 98_000_000)]
)
def test_default_budget(free: int, cap: int) -> None:
    assert default_budget(free) == cap


def test_cli_train_runs_compiled_with_its_progress_bar(capsys) -> None:
    assert main(["train", "GridS20-v0", "--timesteps", "300000", "--verbose", "1"]) == 0
    out = capsys.readouterr().out
    assert "IQL.learn: compiled engine (300,000 steps" in out
