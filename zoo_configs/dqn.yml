# SB3 DQN on the sb3-iql grid envs (MlpPolicy; SB3 one-hot encodes the Discrete cell index).
#   python -m sb3_iql.cli.zoo train --algo dqn --env GridS20-v0 -conf zoo_configs/dqn.yml
# GridMetricsCallback logs the same grid/* keys as for IQL, so TensorBoard compares like with like.
# Measured (seed 0, docs/zoo.md): the greedy path is optimal after ~18k (S10), ~155k (S20) and ~105k
# (GridRandom) steps; on S30 it reaches the goal from ~450k steps, 2.2 % above the optimum. The long
# ε decay (half the budget, down to 0.1) matters: 0.3 → 0.05 never reached the goal on S20 in 2e5 steps.

GridS10-v0:
  n_timesteps: !!float 5e4
  policy: MlpPolicy
  learning_rate: !!float 1e-3
  gamma: !!float 0.99
  buffer_size: 100000
  learning_starts: 1000
  batch_size: 128
  train_freq: 4
  gradient_steps: 1
  target_update_interval: 500
  exploration_fraction: !!float 0.5
  exploration_initial_eps: !!float 1.0
  exploration_final_eps: !!float 0.1
  policy_kwargs: "dict(net_arch=[128, 128])"
  callback:
    - sb3_iql.common.callbacks.GridMetricsCallback:
        greedy_freq: 2000

GridS20-v0:
  n_timesteps: !!float 3e5
  policy: MlpPolicy
  learning_rate: !!float 1e-3
  gamma: !!float 0.99
  buffer_size: 100000
  learning_starts: 1000
  batch_size: 128
  train_freq: 4
  gradient_steps: 1
  target_update_interval: 500
  exploration_fraction: !!float 0.5
  exploration_initial_eps: !!float 1.0
  exploration_final_eps: !!float 0.1
  policy_kwargs: "dict(net_arch=[128, 128])"
  callback:
    - sb3_iql.common.callbacks.GridMetricsCallback:
        greedy_freq: 5000

GridS30-v0:
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  learning_rate: !!float 1e-3
  gamma: !!float 0.99
  buffer_size: 100000
  learning_starts: 1000
  batch_size: 128
  train_freq: 4
  gradient_steps: 1
  target_update_interval: 500
  exploration_fraction: !!float 0.5
  exploration_initial_eps: !!float 1.0
  exploration_final_eps: !!float 0.1
  policy_kwargs: "dict(net_arch=[128, 128])"
  callback:
    - sb3_iql.common.callbacks.GridMetricsCallback:
        greedy_freq: 10000

GridRandom-v0:
  n_timesteps: !!float 3e5
  env_kwargs:
    size: 20
    obstacle_density: !!float 0.25
    seed: 0
  policy: MlpPolicy
  learning_rate: !!float 1e-3
  gamma: !!float 0.99
  buffer_size: 100000
  learning_starts: 1000
  batch_size: 128
  train_freq: 4
  gradient_steps: 1
  target_update_interval: 500
  exploration_fraction: !!float 0.5
  exploration_initial_eps: !!float 1.0
  exploration_final_eps: !!float 0.1
  policy_kwargs: "dict(net_arch=[128, 128])"
  callback:
    - sb3_iql.common.callbacks.GridMetricsCallback:
        greedy_freq: 5000
