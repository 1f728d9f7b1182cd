# SB3 PPO on the sb3-iql grid envs (MlpPolicy; SB3 one-hot encodes the Discrete cell index).
#   python -m sb3_iql.cli.zoo train --algo ppo --env GridS20-v0 -conf zoo_configs/ppo.yml
# GridMetricsCallback logs the same grid/* keys as for IQL, so TensorBoard compares like with like.
# Measured (seed 0, docs/zoo.md): the greedy path is optimal after ~33k (S10), ~96k (S20) and ~180k
# (GridRandom) steps; on S30 it settles 3.4 % above the optimum. ent_coef 0.01 instead of 0.05 never
# reached the goal on GridRandom-v0 within 3e5 steps.

GridS10-v0:
  n_timesteps: !!float 1e5
  policy: MlpPolicy
  n_envs: 8
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  learning_rate: !!float 3e-4
  gamma: !!float 0.99
  gae_lambda: !!float 0.95
  ent_coef: !!float 0.05
  clip_range: !!float 0.2
  policy_kwargs: "dict(net_arch=dict(pi=[128, 128], vf=[128, 128]))"
  callback:
    - sb3_iql.common.callbacks.GridMetricsCallback:
        greedy_freq: 250

GridS20-v0:
  n_timesteps: !!float 3e5
  policy: MlpPolicy
  n_envs: 8
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  learning_rate: !!float 3e-4
  gamma: !!float 0.99
  gae_lambda: !!float 0.95
  ent_coef: !!float 0.05
  clip_range: !!float 0.2
  policy_kwargs: "dict(net_arch=dict(pi=[128, 128], vf=[128, 128]))"
  callback:
    - sb3_iql.common.callbacks.GridMetricsCallback:
        greedy_freq: 625

GridS30-v0:
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  n_envs: 8
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  learning_rate: !!float 3e-4
  gamma: !!float 0.99
  gae_lambda: !!float 0.95
  ent_coef: !!float 0.01  # 0.05 found the same path but its greedy policy broke down at some evals
  clip_range: !!float 0.2
  policy_kwargs: "dict(net_arch=dict(pi=[128, 128], vf=[128, 128]))"
  callback:
    - sb3_iql.common.callbacks.GridMetricsCallback:
        greedy_freq: 1250

GridRandom-v0:
  n_timesteps: !!float 3e5
  env_kwargs:
    size: 20
    obstacle_density: !!float 0.25
    seed: 0
  policy: MlpPolicy
  n_envs: 8
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  learning_rate: !!float 3e-4
  gamma: !!float 0.99
  gae_lambda: !!float 0.95
  ent_coef: !!float 0.05
  clip_range: !!float 0.2
  policy_kwargs: "dict(net_arch=dict(pi=[128, 128], vf=[128, 128]))"
  callback:
    - sb3_iql.common.callbacks.GridMetricsCallback:
        greedy_freq: 625
