# Reward shaping alone, for docs/safe_rl.md: fast.yaml (SB3 PPO, same budget) with the reward's
# d_cpa term widened to d_safe_factor 6 (D_safe 57.6 m instead of 38.4 m). The factor also moves
# the scenario's cost and loss-of-separation radius, so evaluate such a policy on the unshaped
# scenario (--scenario RUN_OF_fast/scenario.yaml) to measure it at 38.4 m.
#   acas-marl train --hyperparams fast_shaped_safe --seed 0
acas_marl/Acas2D-v0:
  n_timesteps: 1048576
  n_envs: 512
  vec: batched
  n_steps: 32
  batch_size: 4096
  n_epochs: 10
  learning_rate: 0.001
  eval_episodes: 1000
  normalize: {norm_reward: true}
  timeout: terminal
  env_kwargs:
    reward: {d_safe_factor: 6.0}
    dt: 0.1
    observation: {heading_encoding: sincos}
