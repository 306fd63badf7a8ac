# Constrained fast training (docs/safe_rl.md): fast_safe.yaml with the Lagrangian PPO of
# Ray, Achiam, Amodei 2019 (gradient ascent on the multiplier) instead of the PID-Lagrangian
# PPO of Stooke, Achiam, Abbeel 2020, on the safety cost, 1 for every step an intruder is inside
# D_safe = 38.4 m. cost_limit is the bound on the mean episode cost, in steps of 0.1 s.
#   acas-marl train --hyperparams fast_safe_lag --seed 0
acas_marl/Acas2D-v0:
  algo: ppo-lag
  cost_limit: 0.1
  lagrangian: {lambda_lr: 0.05, warmup_steps: 262144}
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
    dt: 0.1
    observation: {heading_encoding: sincos}
