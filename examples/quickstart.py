"""Quickstart: train IQL on GridS20-v0, look at the paper's metrics, save, load and plan.

python examples/quickstart.py [--timesteps 500000]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import gymnasium as gym
from stable_baselines3.common.evaluation import evaluate_policy

import sb3_iql  # noqa: F401  (registers the Grid envs)
from sb3_iql import IQL, GridEnv
from sb3_iql.common.callbacks import StopTrainingOnConvergence, greedy_rollout


def main(timesteps: int = 500_000) -> None:
    model = IQL("GridS20-v0", seed=0)  # variant d: PACO warm start + UCH shaping
    # stop once the greedy path is settled (unchanged, and its values consistent along it)
    model.learn(total_timesteps=timesteps, callback=StopTrainingOnConvergence())
    print("convergence (paper's eta, d, e):", model.convergence)
    print(f"settled after {model.settled} episodes, {model.num_timesteps:,} env steps")

    env = GridEnv("S20", render_mode="ansi")
    info = greedy_rollout(model, env)
    print(f"greedy path {info['path_length']:.4f} vs optimal {info['optimal_length']:.4f}, {info['turns']} turns")
    print(env.render())

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "iql_s20"
        model.save(path)
        loaded = IQL.load(path, env=gym.make("GridS20-v0"))
        mean, std = evaluate_policy(loaded, loaded.get_env(), n_eval_episodes=1, deterministic=True)
        print(f"loaded model: return {mean:.4f} ± {std:.4f}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--timesteps", type=int, default=500_000)
    main(parser.parse_args().timesteps)
