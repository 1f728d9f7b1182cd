# The paper's IQL (Improved Q-learning, Liu et al. 2025; variant d): PACO Q-table warm start + UCH reward
# shaping, model-free (planning_steps: 0), with this project's settings written out.
# rl_zoo3 format; train with
#   python -m sb3_iql.cli.zoo train --algo iql --env GridS20-v0 -conf zoo_configs/iql.yml
# Budgets: this learner's greedy path stays optimal after a median of 1.2k (S10), 28.5k (S20) and 71k
# (S30) env steps (docs/results.md); the budgets leave room for it to settle and for the eval callback.
# γ 1 and q_init 0 (optimistic, ε = 0) learn shortest paths; the paper's Table 7 is `preset: paper` (see
# docs/gamma.md for why it is not the default). IQL's own defaults (sb3_iql.IQL) are not the paper's: the
# octile bound instead of PACO and planning on the learner's own model (warm_start: bound, planning_steps: all).

GridS10-v0:
  n_timesteps: !!float 1e4
  policy: TabularQPolicy
  learning_rate: !!float 0.3
  gamma: !!float 1.0
  q_init: !!float 0.0
  exploration_initial_eps: !!float 0.0
  exploration_final_eps: !!float 0.0
  warm_start: paco
  reward_shaping: uch
  planning_steps: 0
  distance: euclidean
  uch_mode: potential
  paco_kwargs:
    n_ants: 128
    n_iterations: 60
  callback:
    - sb3_iql.common.callbacks.GridMetricsCallback:
        greedy_freq: 500

GridS20-v0:
  n_timesteps: !!float 1e5
  policy: TabularQPolicy
  learning_rate: !!float 0.3
  gamma: !!float 1.0
  q_init: !!float 0.0
  exploration_initial_eps: !!float 0.0
  exploration_final_eps: !!float 0.0
  warm_start: paco
  reward_shaping: uch
  planning_steps: 0
  distance: euclidean
  uch_mode: potential
  paco_kwargs:
    n_ants: 128
    n_iterations: 60
  callback:
    - sb3_iql.common.callbacks.GridMetricsCallback:
        greedy_freq: 1000

GridS30-v0:
  n_timesteps: !!float 2e5
  policy: TabularQPolicy
  learning_rate: !!float 0.3
  gamma: !!float 1.0
  q_init: !!float 0.0
  exploration_initial_eps: !!float 0.0
  exploration_final_eps: !!float 0.0
  warm_start: paco
  reward_shaping: uch
  planning_steps: 0
  distance: euclidean
  uch_mode: potential
  paco_kwargs:
    n_ants: 128
    n_iterations: 60
  callback:
    - sb3_iql.common.callbacks.GridMetricsCallback:
        greedy_freq: 2000

# A seeded random solvable map; change it with env_kwargs (or --env-kwargs size:30 seed:3).
GridRandom-v0:
  n_timesteps: !!float 1e5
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
  warm_start: paco
  reward_shaping: uch
  planning_steps: 0
  distance: euclidean
  uch_mode: potential
  paco_kwargs:
    n_ants: 128
    n_iterations: 60
  callback:
    - sb3_iql.common.callbacks.GridMetricsCallback:
        greedy_freq: 1000
