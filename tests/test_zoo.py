"""rl_zoo3 glue (sb3_iql.cli.zoo): real rl_zoo3 train/enjoy/optimize, every zoo config, bad configs."""

from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip("rl_zoo3")
optuna = pytest.importorskip("optuna")

from rl_zoo3 import ALGOS  # noqa: E402
from rl_zoo3.exp_manager import ExperimentManager  # noqa: E402
from rl_zoo3.hyperparams_opt import HYPERPARAMS_CONVERTER, HYPERPARAMS_SAMPLER  # noqa: E402

from sb3_iql import IQL  # noqa: E402
from sb3_iql.cli.zoo import QL, config_path, convert_iql_params, default_conf, main, register  # noqa: E402
from sb3_iql.common.callbacks import GridMetricsCallback  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = sorted((ROOT / "zoo_configs").glob("*.yml"))
GRID_ENVS = {"GridS10-v0", "GridS20-v0", "GridS30-v0", "GridRandom-v0"}
CASES = [(conf, env) for conf in CONFIGS for env in yaml.safe_load(conf.read_text())]


def test_registration():
    register()
    assert ALGOS["iql"] is IQL and ALGOS["ql"] is QL
    assert {"iql", "ql"} <= set(HYPERPARAMS_SAMPLER) and {"iql", "ql"} <= set(HYPERPARAMS_CONVERTER)
    model = QL("GridS10-v0")
    assert (model.warm_start, model.reward_shaping, model.variant) == (None, None, "a")
    params = {"learning_rate": 0.3, "one_minus_gamma": 0.01, "n_ants": 16, "n_iterations": 7, "distance": "manhattan"}
    assert convert_iql_params(params) == {
        "learning_rate": 0.3,
        "gamma": 0.99,
        "distance": "manhattan",
        "paco_kwargs": {"n_ants": 16, "n_iterations": 7},
    }


def test_configs_cover_the_grid_envs():
    assert {p.stem for p in CONFIGS} == {"iql", "ql", "dqn", "ppo"}
    for conf in CONFIGS:
        entries = yaml.safe_load(conf.read_text())
        assert set(entries) == GRID_ENVS, conf.name
        for env_id, hp in entries.items():
            assert isinstance(hp["n_timesteps"], float | int) and hp["n_timesteps"] > 0, (conf.name, env_id)
            assert "policy" in hp and "callback" in hp, (conf.name, env_id)
            for key, value in hp.items():  # a float written without !!float (e.g. 1e-3) parses as a string
                assert not (isinstance(value, str) and value.replace(".", "").replace("e-", "").isdigit()), key


@pytest.mark.parametrize(("conf", "env_id"), CASES, ids=[f"{c.stem}-{e}" for c, e in CASES])
def test_every_config_builds_its_model(conf, env_id, tmp_path):
    """rl_zoo3's ExperimentManager reads the entry and constructs the model (no training)."""
    register()
    algo = conf.stem
    manager = ExperimentManager(
        argparse.Namespace(), algo, env_id, str(tmp_path / "logs"), eval_freq=-1, seed=0, verbose=0, config=str(conf)
    )
    model, saved = manager.setup_experiment()
    assert type(model) is ALGOS[algo]
    assert model.env.num_envs == saved.get("n_envs", 1)
    assert any(isinstance(cb, GridMetricsCallback) for cb in manager.callbacks)
    if algo in ("iql", "ql"):
        n_cells = model.observation_space.n
        assert model.q_table.shape == (n_cells, 8)
        assert model.variant == ("d" if algo == "iql" else "a")
    model.env.close()


def test_train_then_enjoy_round_trip(tmp_path, monkeypatch, capsys):
    """Train every algo through the one entry point under one -tb root, then enjoy headless."""
    monkeypatch.chdir(tmp_path)
    logs, runs = tmp_path / "logs", tmp_path / "runs"
    budgets = {"iql": 3000, "ql": 3000, "dqn": 500, "ppo": 2048}
    for algo, n in budgets.items():
        argv = ["train", "--algo", algo, "--env", "GridS10-v0", "-conf", str(ROOT / f"zoo_configs/{algo}.yml")]
        assert main([*argv, "-f", str(logs), "-tb", str(runs), "-n", str(n), "--seed", "0", "--num-threads", "1"]) == 0
        assert (logs / algo / "GridS10-v0_1" / "GridS10-v0.zip").is_file()
        assert (logs / algo / "GridS10-v0_1" / "GridS10-v0" / "config.yml").is_file()
    assert sorted(os.listdir(runs / "GridS10-v0")) == ["DQN_1", "IQL_1", "PPO_1", "QL_1"]

    model = IQL.load(logs / "iql" / "GridS10-v0_1" / "GridS10-v0.zip")
    assert model.convergence is not None and model.convergence.d is not None  # IQL converged on S10
    capsys.readouterr()
    assert main(["enjoy", "--algo", "iql", "--env", "GridS10-v0", "-f", str(logs), "--no-render", "-n", "60"]) == 0
    out = capsys.readouterr().out
    assert "Success rate: 100.00%" in out
    assert "Mean episode length: 11.00 +/- 0.00" in out  # the optimal path on S10 has 11 moves
    assert main(["enjoy", "--algo", "ql", "--env", "GridS10-v0", "-f", str(logs), "-n", "20"]) == 0  # no --no-render
    assert "playing with --no-render" in capsys.readouterr().out


def _saved_run(logs: Path, algo: str, env_id: str) -> tuple[dict, dict]:
    """rl_zoo3's saved ``args.yml`` and ``config.yml`` (OrderedDicts it dumps itself) of the first run."""
    run = logs / algo / f"{env_id}_1" / env_id
    return tuple(dict(yaml.unsafe_load((run / f"{name}.yml").read_text())) for name in ("args", "config"))  # type: ignore[return-value]


def test_the_shipped_configs_are_the_defaults():
    """The package's zoo_configs (the repository's folder, shipped as sb3_iql.zoo_configs) back ``-conf``."""
    for conf in CONFIGS:
        assert config_path(conf.stem).read_bytes() == conf.read_bytes()
    assert config_path("a2c") is None
    assert default_conf("iql", "GridS20-v0") == default_conf("iql", "Taxi-v4") == str(config_path("iql"))
    assert default_conf("ql", "GridS10-v0") == str(config_path("ql"))
    assert default_conf("dqn", "GridS20-v0") == str(config_path("dqn"))  # our file has this env
    assert default_conf("dqn", "CartPole-v1") is None  # rl_zoo3's own hyperparams/dqn.yml
    assert default_conf("a2c", "GridS20-v0") is None


def test_train_without_conf_from_any_folder(tmp_path, monkeypatch, capsys):
    """No ``-conf`` from a folder without zoo_configs/: iql and ql train with the shipped config;
    dqn on CartPole-v1 with rl_zoo3's own hyperparameters, as ``python -m rl_zoo3.train`` would."""
    monkeypatch.chdir(tmp_path)
    logs = tmp_path / "logs"
    common = ["-f", str(logs), "--seed", "0", "--num-threads", "1"]
    for algo in ("iql", "ql"):
        assert main(["train", "--algo", algo, "--env", "GridS10-v0", "-n", "1000", *common]) == 0
        assert f"Using the config {config_path(algo)}" in capsys.readouterr().out
        args, config = _saved_run(logs, algo, "GridS10-v0")
        assert args["conf_file"] == str(config_path(algo))
        shipped = yaml.safe_load(config_path(algo).read_text())["GridS10-v0"]
        assert config["warm_start"] == shipped["warm_start"] and config["learning_rate"] == shipped["learning_rate"]
    model = IQL.load(logs / "ql" / "GridS10-v0_1" / "GridS10-v0.zip")
    assert (model.warm_start, model.reward_shaping) == (None, None)

    assert main(["train", "--algo", "dqn", "--env", "CartPole-v1", "-n", "300", *common]) == 0
    assert "Using the config" not in capsys.readouterr().out
    args, config = _saved_run(logs, "dqn", "CartPole-v1")
    assert args["conf_file"] is None
    own = Path(sys.modules["rl_zoo3"].__file__).parent / "hyperparams" / "dqn.yml"
    rl_zoo3_own = yaml.safe_load(own.read_text())["CartPole-v1"]
    assert config["learning_rate"] == rl_zoo3_own["learning_rate"]
    assert config["target_update_interval"] == rl_zoo3_own["target_update_interval"]


def test_two_workers_share_one_study(tmp_path):
    """Two processes optimise one optuna study (journal file storage); both contribute trials."""
    storage, n_trials = tmp_path / "study.log", 2
    procs = []
    for i in range(2):
        cmd = [sys.executable, "-m", "sb3_iql.cli.zoo", "train", "--algo", "iql", "--env", "GridS10-v0"]
        cmd += ["-conf", str(ROOT / "zoo_configs/iql.yml"), "-optimize", "--storage", str(storage)]
        cmd += ["--study-name", "zoo-test", "--n-trials", str(n_trials), "-n", "1000", "--sampler", "random"]
        cmd += ["--pruner", "none", "--no-optim-plots", "--eval-episodes", "1", "--seed", str(i)]
        cmd += ["-f", str(tmp_path / f"logs{i}"), "--num-threads", "1"]
        procs.append(subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True))
    for p in procs:
        out, _ = p.communicate(timeout=120)
        assert p.returncode == 0, out[-3000:]
    backend = optuna.storages.journal.JournalFileBackend(str(storage))
    study = optuna.load_study(study_name="zoo-test", storage=optuna.storages.JournalStorage(backend))
    # a sampled PACO setting that finds no path is pruned by rl_zoo3; every trial must have finished
    trials = study.get_trials(states=[optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED])
    assert len(trials) == len(study.trials) == 2 * n_trials
    workers = [t.user_attrs["worker"] for t in trials]
    host = socket.gethostname()
    assert sorted(set(workers)) == sorted(f"{host}:{p.pid}" for p in procs)
    assert all(workers.count(w) == n_trials for w in set(workers))
    for t in trials:
        assert {"learning_rate", "one_minus_gamma", "q_init", "mu0", "distance", "n_ants", "n_iterations"} <= set(
            t.params
        )
        assert t.state is optuna.trial.TrialState.PRUNED or np.isfinite(t.value)
    for i in range(2):
        assert list((tmp_path / f"logs{i}" / "iql").glob("report_GridS10-v0_*.csv"))


GOOD = {"n_timesteps": 1000, "policy": "TabularQPolicy"}
BAD_CONFIGS = {
    "unknown-key": (
        {"lerning_rate": 0.1},
        "unknown hyperparameter 'lerning_rate' for iql (did you mean 'learning_rate'?)",
    ),
    "wrong-type": ({"gamma": "high"}, "gamma: expected"),
    "float-as-string": ({"learning_rate": "1e-3"}, "!!float 1e-3"),
    "out-of-range": ({"gamma": 1.5}, "gamma must be"),
    "int-expected": ({"learning_starts": 10.5}, "learning_starts: expected int"),
    "bad-distance": ({"distance": "taxicab"}, "unknown distance 'taxicab'"),
    "bad-paco-key": ({"paco_kwargs": {"n_ant": 5}}, "unknown PACO argument(s) n_ant"),
    "bad-callback": (
        {"callback": ["sb3_iql.common.callbacks.NoSuchCallback"]},
        "callback: sb3_iql.common.callbacks.NoSuchCallback",
    ),
    "bad-callback-kwarg": (
        {"callback": [{"sb3_iql.common.callbacks.GridMetricsCallback": {"greedy_freq": -1}}]},
        "greedy_freq",
    ),
    "reserved": ({"seed": 3}, "'seed' is set by rl_zoo3 (--seed"),
    "steps-as-string": ({"n_timesteps": "5e4"}, "n_timesteps must be a positive number"),
}


def _run_bad(capsys, argv):
    rc = main(argv)
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    return err


@pytest.mark.parametrize("case", list(BAD_CONFIGS))
def test_bad_config_is_one_clear_line(case, tmp_path, capsys):
    change, message = BAD_CONFIGS[case]
    conf = tmp_path / "bad.yml"
    conf.write_text(yaml.safe_dump({"GridS10-v0": {**GOOD, **change}}))
    err = _run_bad(capsys, ["train", "--algo", "iql", "--env", "GridS10-v0", "-conf", str(conf), "-f", str(tmp_path)])
    assert message in err
    assert not (tmp_path / "iql").exists()  # rl_zoo3 never started


def test_bad_command_lines(tmp_path, capsys):
    conf = tmp_path / "c.yml"
    conf.write_text("GridS20-v0:\n  n_timesteps: 100\n  policy: TabularQPolicy\n  gamma: [0.9\n")
    base = ["train", "--algo", "iql", "-f", str(tmp_path)]
    assert "invalid YAML" in _run_bad(capsys, [*base, "--env", "GridS20-v0", "-conf", str(conf)])
    conf.write_text(yaml.safe_dump({"GridS20-v0": GOOD}))
    assert "has no entry for GridS10-v0" in _run_bad(capsys, [*base, "--env", "GridS10-v0", "-conf", str(conf)])
    assert "did you mean 'GridS20-v0'" in _run_bad(capsys, [*base, "--env", "GridS2O-v0", "-conf", str(conf)])
    assert "config file not found" in _run_bad(capsys, [*base, "--env", "GridS20-v0", "-conf", str(tmp_path / "x.yml")])
    bad_override = [*base, "--env", "GridS20-v0", "-conf", str(conf), "-params", "gamma:2.0"]
    assert "gamma must be" in _run_bad(capsys, bad_override)
    conf.write_text(yaml.safe_dump({"GridS20-v0": {"n_timesteps": 100}}))
    dqn = ["train", "--algo", "dqn", "--env", "GridS20-v0", "-conf", str(conf), "-f", str(tmp_path)]
    assert "missing required hyperparameter(s) policy" in _run_bad(capsys, dqn)
    enjoy = ["enjoy", "--algo", "iql", "--env", "GridS20-v0", "-f", str(tmp_path / "nothing"), "--no-render"]
    assert "no trained iql model for GridS20-v0" in _run_bad(capsys, enjoy)
    assert main(["fly"]) == 2


def test_a_zoo_run_can_plan_and_logs_its_backups(tmp_path, monkeypatch, capsys):
    """``-params "planning_steps:'all'"`` (docs/zoo.md): the model plans, the backups are in the log."""
    monkeypatch.chdir(tmp_path)
    argv = ["train", "--algo", "iql", "--env", "GridS10-v0", "-f", "logs", "-n", "3000", "--seed", "0"]
    assert main([*argv, "-params", "planning_steps:'all'"]) == 0
    model = IQL.load(tmp_path / "logs" / "iql" / "GridS10-v0_1" / "GridS10-v0.zip")
    assert model.planning_steps == "all" and model.planning_backups > 0
    assert "planning_backups" in capsys.readouterr().out  # SB3's logger, beside the env steps
