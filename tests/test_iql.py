"""IQL as an SB3 algorithm: construction, learning, callbacks, persistence, errors."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3 import DQN
from stable_baselines3.common.callbacks import (
    BaseCallback,
    CallbackList,
    CheckpointCallback,
    EvalCallback,
    StopTrainingOnMaxEpisodes,
)
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

from sb3_iql import IQL, GridEnv, TabularQPolicy, shortest_path
from sb3_iql.common.callbacks import greedy_rollout
from sb3_iql.grid.maps import load_builtin_map

#: variant a (plain Q-learning): the core tests below exercise the Q-learning machinery alone
PLAIN = {"warm_start": None, "reward_shaping": None}


def greedy_length(model: IQL, name: str) -> tuple[float, float]:
    env = GridEnv(name)
    info = greedy_rollout(model, env)
    assert info["success"], "greedy policy does not reach the goal"
    return info["path_length"], env.optimal_length


# ---------------------------------------------------------------- construction
def test_constructor_forms() -> None:
    a = IQL("GridS10-v0")
    b = IQL("TabularQPolicy", "GridS10-v0")
    c = IQL(policy=TabularQPolicy, env=gym.make("GridS10-v0"), learning_rate=0.5, gamma=0.9)
    d = IQL(env="GridS10-v0")
    for m in (a, b, c, d):
        assert isinstance(m.policy, TabularQPolicy)
        assert m.q_table.shape == (100, 8)
    assert c.learning_rate == 0.5 and c.gamma == 0.9
    assert IQL(gym.make("GridS10-v0")).n_envs == 1


def test_q_table_is_a_view_of_the_tensor() -> None:
    model = IQL("GridS10-v0", q_init=9.3397)
    assert np.all(model.q_table == 9.3397)
    model.q_table[3, 2] = -1.5
    assert model.policy.q_table[3, 2].item() == -1.5
    assert model.policy.q_table.dtype == th.float64
    assert "q_table" in model.policy.state_dict()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"learning_rate": 0.0}, r"learning_rate .* \(0, 1\]"),
        ({"learning_rate": 1.5}, r"learning_rate"),
        ({"gamma": 1.01}, r"gamma must be a number in \[0, 1\]"),
        ({"gamma": -0.1}, r"gamma"),
        ({"exploration_initial_eps": -0.1}, r"exploration_initial_eps"),
        ({"exploration_final_eps": 2.0}, r"exploration_final_eps"),
        ({"exploration_fraction": -0.5}, r"exploration_fraction"),
        ({"exploration_decay": 0.0}, r"exploration_decay"),
        ({"learning_starts": -1}, r"learning_starts"),
        ({"q_init": float("nan")}, r"q_init"),
        ({"convergence_window": 0}, r"convergence_window"),
    ],
)
def test_invalid_hyperparameters(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        IQL("GridS10-v0", **kwargs)


@pytest.mark.parametrize("env_id", ["CartPole-v1", "MountainCarContinuous-v0"])
def test_non_discrete_space_is_refused_with_a_hint(env_id: str) -> None:
    with pytest.raises(ValueError, match=r"Discrete observation and action spaces.*DQN"):
        IQL(env_id)


def test_unknown_policy_name() -> None:
    with pytest.raises(ValueError, match="unknown policy 'MlpPolicy'"):
        IQL("MlpPolicy", "GridS10-v0")


def test_learn_without_env() -> None:
    model = IQL("GridS10-v0")
    model.save_path = None
    model.env = None
    with pytest.raises(ValueError, match="needs an env"):
        model.learn(10)


# ---------------------------------------------------------------- learning
def test_learns_shortest_path_on_s10_and_s20() -> None:
    """README settings (the defaults): greedy path as short as A*'s, to 1e-9."""
    for name, budget in (("S10", 60_000), ("S20", 250_000)):
        model = IQL(f"Grid{name}-v0", seed=0, **PLAIN).learn(budget)
        length, optimal = greedy_length(model, name)
        assert length == pytest.approx(optimal, abs=1e-9)
        assert optimal == pytest.approx(shortest_path(load_builtin_map(name))[0])
        assert model.convergence is not None and model.convergence.d is not None


def test_same_seed_same_q_table_and_different_seed_differs() -> None:
    tables = [IQL("GridS10-v0", seed=s).learn(5_000).q_table.copy() for s in (7, 7, 8)]
    assert np.array_equal(tables[0], tables[1])
    assert not np.array_equal(tables[0], tables[2])


def test_exploration_schedules() -> None:
    model = IQL("GridS10-v0", exploration_initial_eps=1.0, exploration_final_eps=0.1, exploration_fraction=0.5)
    model.learn(2_000)
    assert model.exploration_rate == pytest.approx(0.1)
    decay = IQL("GridS10-v0", exploration_initial_eps=0.5, exploration_final_eps=0.0, exploration_decay=0.9)
    decay.learn(3_000)
    assert decay.exploration_rate == pytest.approx(0.5 * 0.9**decay._episode_num)


def test_learning_starts_takes_random_actions_without_updates() -> None:
    model = IQL("GridS10-v0", learning_starts=500, seed=1, **PLAIN)
    model.learn(500)
    assert np.all(model.q_table == 0.0)
    model.learn(200, reset_num_timesteps=False)
    assert np.any(model.q_table != 0.0)


def test_terminal_transition_does_not_bootstrap() -> None:
    env = GridEnv("S10", goal_reward=5.0)
    model = IQL(env, q_init=100.0, learning_rate=1.0, gamma=1.0, seed=0, **PLAIN)
    model.learn(4_000)
    g = env.grid_map
    # the move from the cell left of the goal (row 0, col 8) east reaches it: Q = −1 + 5 exactly
    s = g.to_state((0, 8))
    assert model.q_table[s, 2] == pytest.approx(4.0)


def test_truncation_bootstraps_from_terminal_observation() -> None:
    env = GridEnv("S10", max_steps=1)
    model = IQL(env, q_init=10.0, learning_rate=1.0, gamma=0.5, seed=0, **PLAIN)
    model.learn(1)
    s = env.grid_map.start_state
    a = int(np.flatnonzero(model.q_table[s] != 10.0)[0])
    cost = float(env.tables.cost[s, a])
    # truncated after one step: target = −cost + γ · max Q(s') = −cost + 0.5 · 10
    assert model.q_table[s, a] == pytest.approx(-cost + 5.0, rel=1e-6)


def test_reset_num_timesteps_false_continues() -> None:
    model = IQL("GridS10-v0", seed=0).learn(1_000)
    episodes = model._episode_num
    model.learn(500, reset_num_timesteps=False)
    assert model.num_timesteps == 1_500
    assert model._episode_num >= episodes


# ---------------------------------------------------------------- other tabular envs
def test_cliff_walking_optimal_return() -> None:
    model = IQL("CliffWalking-v1", seed=0, gamma=1.0).learn(30_000)
    mean, std = evaluate_policy(model, model.get_env(), n_eval_episodes=3, deterministic=True)
    assert mean == -13 and std == 0


def test_frozen_lake_8x8_deterministic() -> None:
    env = gym.make("FrozenLake-v1", map_name="8x8", is_slippery=False)
    model = IQL(env, seed=0, q_init=1.0, gamma=0.99).learn(30_000)
    mean, _ = evaluate_policy(model, model.get_env(), n_eval_episodes=2, deterministic=True)
    assert mean == 1.0


def test_taxi() -> None:
    model = IQL("Taxi-v4", seed=0, gamma=0.99, q_init=0.0, exploration_initial_eps=0.2, exploration_fraction=0.5)
    model.learn(150_000)
    eval_env = gym.make("Taxi-v4")
    mean, _ = evaluate_policy(model, eval_env, n_eval_episodes=50, deterministic=True)
    assert mean > 5.0  # optimal policy averages ~8


# ---------------------------------------------------------------- inference
def test_predict_shapes_and_tie_rule() -> None:
    model = IQL("GridS10-v0")
    action, state = model.predict(5, deterministic=True)
    assert action.shape == () and state is None and int(action) == 0  # all ties → lowest index
    model.q_table[5] = [0, 1, 3, 3, 0, 0, 0, 0]
    assert int(model.predict(np.int64(5), deterministic=True)[0]) == 2
    batch, _ = model.predict(np.array([5, 6, 5]), deterministic=True)
    assert batch.shape == (3,) and batch.tolist() == [2, 0, 2]
    dqn = DQN("MlpPolicy", "CartPole-v1")
    assert dqn.predict(np.zeros(4, dtype=np.float32))[0].shape == ()


def test_predict_errors() -> None:
    model = IQL("GridS10-v0")
    with pytest.raises(ValueError, match=r"observation 100 is outside"):
        model.predict(100)
    with pytest.raises(ValueError, match="outside"):
        model.predict(np.array([3, -1]))
    with pytest.raises(ValueError, match="reset"):
        model.predict((3, {}))
    with pytest.raises(ValueError, match="shape"):
        model.predict(np.zeros((2, 2), dtype=int))


def test_stochastic_predict_uses_exploration_rate() -> None:
    model = IQL("GridS10-v0", seed=0)
    model.q_table[5, 4] = 1.0
    model.exploration_rate = 1.0
    actions = {int(model.predict(5, deterministic=False)[0]) for _ in range(200)}
    assert len(actions) == 8
    model.exploration_rate = 0.0
    assert {int(model.predict(5, deterministic=False)[0]) for _ in range(20)} == {4}


# ---------------------------------------------------------------- persistence
def test_save_load_round_trip(tmp_path) -> None:
    model = IQL("GridS10-v0", seed=3, gamma=0.97, q_init=-1.0, learning_rate=0.4).learn(3_000)
    path = tmp_path / "iql.zip"
    model.save(path)
    loaded = IQL.load(path, env=gym.make("GridS10-v0"))
    assert np.array_equal(loaded.q_table, model.q_table)
    assert loaded.q_table.tobytes() == model.q_table.tobytes()
    assert (loaded.gamma, loaded.q_init, loaded.learning_rate) == (0.97, -1.0, 0.4)
    assert loaded.num_timesteps == 3_000
    # without env: predict works
    bare = IQL.load(path)
    for s in range(100):
        assert int(bare.predict(s, deterministic=True)[0]) == int(model.predict(s, deterministic=True)[0])
    # q_table view of a loaded model is live
    loaded.q_table[0, 0] = 123.0
    assert loaded.policy.q_table[0, 0].item() == 123.0
    # continued training after load
    loaded.learn(500, reset_num_timesteps=False)
    assert loaded.num_timesteps == 3_500


def test_save_load_keeps_the_random_stream_and_progress(tmp_path) -> None:
    half = IQL("GridS10-v0", seed=5, **PLAIN).learn(2_000)
    half.save(tmp_path / "half.zip")
    resumed = IQL.load(tmp_path / "half.zip", env=gym.make("GridS10-v0"))
    assert resumed._rng.bit_generator.state == half._rng.bit_generator.state
    assert (resumed._u_buf, resumed._u_pos) == (half._u_buf, half._u_pos)
    assert resumed._tracker.lengths.tolist() == half._tracker.lengths.tolist()
    assert resumed._episode_num == half._episode_num
    # the next draws are the same as the original model's would have been
    assert [resumed._uniform() for _ in range(5)] == [half._uniform() for _ in range(5)]


def test_set_env_and_parameters() -> None:
    model = IQL("GridS10-v0", seed=0).learn(2_000)
    params = model.get_parameters()
    assert set(params) == {"policy"} and "q_table" in params["policy"]
    other = IQL("GridS10-v0", seed=1)
    other.set_parameters(params)
    assert np.array_equal(other.q_table, model.q_table)
    other.set_env(gym.make("GridS10-v0"))
    other.learn(100)
    with pytest.raises(ValueError):
        other.set_env(gym.make("GridS20-v0"))


# ---------------------------------------------------------------- callbacks and vec envs
class ProtocolRecorder(BaseCallback):
    def __init__(self) -> None:
        super().__init__()
        self.events: list[str] = []
        self.total = None
        self.steps = 0

    def _on_training_start(self) -> None:
        self.events.append("training_start")
        self.total = self.locals["total_timesteps"]

    def _on_rollout_start(self) -> None:
        self.events.append("rollout_start")

    def _on_step(self) -> bool:
        self.steps += 1
        assert {"actions", "rewards", "dones", "infos", "new_obs"} <= set(self.locals)
        return True

    def _on_rollout_end(self) -> None:
        self.events.append("rollout_end")

    def _on_training_end(self) -> None:
        self.events.append("training_end")


def test_callback_protocol() -> None:
    rec = ProtocolRecorder()
    IQL("GridS10-v0", seed=0).learn(700, callback=rec)
    assert rec.total == 700 and rec.steps == 700
    assert rec.events[0] == "training_start" and rec.events[-1] == "training_end"
    assert rec.events[1] == "rollout_start" and rec.events[-2] == "rollout_end"
    assert rec.events.count("rollout_start") == rec.events.count("rollout_end") > 1


def test_callback_returning_false_stops() -> None:
    class StopAt(BaseCallback):
        def _on_step(self) -> bool:
            return self.n_calls < 37

    model = IQL("GridS10-v0").learn(1_000, callback=StopAt())
    assert model.num_timesteps == 37


def test_sb3_callbacks(tmp_path) -> None:
    eval_env = gym.make("GridS10-v0")
    callbacks = CallbackList(
        [
            CheckpointCallback(save_freq=100, save_path=str(tmp_path / "ckpt"), name_prefix="iql"),
            EvalCallback(eval_env, eval_freq=100, n_eval_episodes=1, log_path=str(tmp_path / "eval"), verbose=0),
            StopTrainingOnMaxEpisodes(max_episodes=30),
        ]
    )
    model = IQL("GridS10-v0", seed=0).learn(50_000, callback=callbacks)
    assert model._episode_num == 30
    assert sorted(p.name for p in (tmp_path / "ckpt").iterdir())[0].startswith("iql_")
    assert (tmp_path / "eval" / "evaluations.npz").exists()
    loaded = IQL.load(next((tmp_path / "ckpt").iterdir()))
    assert loaded.q_table.shape == (100, 8)


def test_progress_bar() -> None:
    IQL("GridS10-v0").learn(300, progress_bar=True)


@pytest.mark.parametrize("vec_cls", [DummyVecEnv, SubprocVecEnv])
def test_several_envs_update_one_table(vec_cls) -> None:
    # worker processes import nothing: the "module:" prefix makes gymnasium import sb3_iql there
    venv = make_vec_env("sb3_iql:GridS10-v0", n_envs=2, vec_env_cls=vec_cls, seed=0)
    model = IQL(venv, seed=0).learn(30_000)
    assert model.n_envs == 2 and model.num_timesteps == 30_000
    length, optimal = greedy_length(model, "S10")
    assert length == pytest.approx(optimal)
    venv.close()


def test_logger_keys_reach_tensorboard(tmp_path) -> None:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    model = IQL("GridS10-v0", seed=0, tensorboard_log=str(tmp_path))
    model.learn(40_000, log_interval=20, tb_log_name="iql_s10")
    runs = list(tmp_path.iterdir())
    assert [r.name for r in runs] == ["iql_s10_1"]
    acc = EventAccumulator(str(runs[0]))
    acc.Reload()
    tags = set(acc.Tags()["scalars"])
    for tag in (
        "rollout/ep_rew_mean",
        "rollout/ep_len_mean",
        "rollout/success_rate",
        "rollout/exploration_rate",
        "train/td_error",
        "time/fps",
        "convergence/d",
        "convergence/eta",
        "convergence/e",
    ):
        assert tag in tags, tag


# ---------------------------------------------------------------- review findings (regressions)
def test_table_stays_on_the_cpu_whatever_the_device() -> None:
    with pytest.warns(UserWarning, match="CPU"):
        model = IQL("GridS10-v0", device="meta")
    assert model.policy.q_table.device.type == "cpu"
    assert model.q_table.shape == (100, 8)


def test_saving_a_callback_warm_start_stays_small(tmp_path) -> None:
    from stable_baselines3.common.vec_env import SubprocVecEnv

    from sb3_iql import PACOWarmStart

    venv = make_vec_env("sb3_iql:GridS10-v0", n_envs=2, vec_env_cls=SubprocVecEnv)
    model = IQL(venv, warm_start=PACOWarmStart(), seed=0).learn(500)
    model.save(tmp_path / "m.zip")
    venv.close()
    plain = IQL("GridS10-v0", seed=0).learn(500)
    plain.save(tmp_path / "p.zip")
    assert (tmp_path / "m.zip").stat().st_size < 3 * (tmp_path / "p.zip").stat().st_size  # no model copy inside
    assert IQL.load(tmp_path / "m.zip").warm_start.model is None


def test_continuing_after_a_stop_does_not_invent_a_transition() -> None:
    from sb3_iql.common.callbacks import StopTrainingOnConvergence

    model = IQL("GridS10-v0", seed=0, **PLAIN).learn(100_000, callback=StopTrainingOnConvergence(), engine="python")
    before = model.q_table.copy()
    start = model.env.envs[0].unwrapped.start_state
    assert int(model._last_obs[0]) == start  # the env auto-reset at the goal
    model.learn(1, reset_num_timesteps=False)
    changed = np.argwhere(model.q_table != before)
    assert all(int(s) == start for s, _ in changed)


def test_set_parameters_counts_as_initialisation() -> None:
    src = IQL("GridS10-v0", seed=0, **PLAIN).learn(3_000)
    dst = IQL("GridS10-v0", seed=1)  # variant d: would write a PACO table at learn()
    dst.set_parameters(src.get_parameters())
    dst.learn(1)
    assert np.sum(np.any(dst.q_table != src.q_table, axis=1)) <= 1


def test_function_callback_with_warm_start() -> None:
    calls = []

    def cb(locals_, globals_) -> bool:
        calls.append(1)
        return True

    IQL("GridS10-v0", seed=0).learn(50, callback=cb)
    assert len(calls) == 50


def test_second_learn_restarts_the_exploration_schedule() -> None:
    model = IQL("GridS10-v0", exploration_initial_eps=0.5, exploration_decay=0.9, **PLAIN).learn(3_000)
    assert model.exploration_rate < 0.5
    seen = []

    class Probe(BaseCallback):
        def _on_step(self) -> bool:
            seen.append(self.model.exploration_rate)
            return True

    model.learn(1, callback=Probe())
    assert seen == [0.5]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"policy_kwargs": {"q_init": 5.0}}, "q_init"),
        ({"gamma": True}, "gamma"),
        ({"q_init": "x"}, "q_init"),
    ],
)
def test_more_invalid_input(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        IQL("GridS10-v0", **kwargs)


def test_numpy_scalars_are_fine() -> None:
    model = IQL("GridS10-v0", gamma=np.float32(0.99), learning_rate=np.float64(0.3))
    assert model.gamma == pytest.approx(0.99)


def test_no_env_error() -> None:
    with pytest.raises(ValueError, match="needs an env"):
        IQL()
