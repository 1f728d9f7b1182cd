# Plain tabular Q-learning (the paper's variant a): IQL with warm_start: null, reward_shaping: null.
# rl_zoo3 format; train with
#   python -m sb3_iql.cli.zoo train --algo ql --env GridS20-v0 -conf zoo_configs/ql.yml
# Budgets: plain Q-learning converges after ~18k (S10), ~137k (S20, GridRandom) and ~480k (S30)
# steps with these settings (10 seeds, docs/zoo.md); the budgets add some margin.
# Exploration comes from the optimistic q_init 0 (step costs are negative), so ε = 0.

GridS10-v0:
  n_timesteps: !!float 3e4
  policy: TabularQPolicy
  learning_rate: !!float 0.3
  gamma: !!float 1.0
  q_init: !!float 0.0
  exploration_initial_eps: !!float 0.0
  exploration_final_eps: !!float 0.0
  warm_start: null
  reward_shaping: null
  callback:
    - sb3_iql.common.callbacks.GridMetricsCallback:
        greedy_freq: 1000

GridS20-v0:
  n_timesteps: !!float 1.6e5
  policy: TabularQPolicy
  learning_rate: !!float 0.3
  gamma: !!float 1.0
  q_init: !!float 0.0
  exploration_initial_eps: !!float 0.0
  exploration_final_eps: !!float 0.0
  warm_start: null
  reward_shaping: null
  callback:
    - sb3_iql.common.callbacks.GridMetricsCallback:
        greedy_freq: 2000

GridS30-v0:
  n_timesteps: !!float 5.5e5
  policy: TabularQPolicy
  learning_rate: !!float 0.3
  gamma: !!float 1.0
  q_init: !!float 0.0
  exploration_initial_eps: !!float 0.0
  exploration_final_eps: !!float 0.0
  warm_start: null
  reward_shaping: null
  callback:
    - sb3_iql.common.callbacks.GridMetricsCallback:
        greedy_freq: 5000

GridRandom-v0:
  n_timesteps: !!float 1.6e5
  env_kwargs:
    size: 20
    obstacle_density: !!float 0.25
    seed: 0
  policy: TabularQPolicy
  learning_rate: !!float 0.3
  gamma: !!float 1.0
  q_init: !!float 0.0
  exploration_initial_eps: !!float 0.0
  exploration_final_eps: !!float 0.0
  warm_start: null
  reward_shaping: null
  callback:
    - sb3_iql.common.callbacks.GridMetricsCallback:
        greedy_freq: 2000
