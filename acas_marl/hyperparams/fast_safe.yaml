# Constrained fast training (docs/safe_rl.md): fast.yaml's setup with a PID-Lagrangian PPO
# (Stooke, Achiam, Abbeel 2020) on the safety cost, 1 for every step an intruder is inside
# D_safe = 38.4 m. cost_limit is the bound on the mean episode cost, in steps of 0.1 s; the
# multiplier is held at 0 for the first 2^18 steps (warmup_steps), while the policy learns to
# reach its goal.
#   acas-marl train --hyperparams fast_safe --seed 0
acas_marl/Acas2D-v0:
  algo: pid-lag
  cost_limit: 0.1
  lagrangian: {kp: 0.05, ki: 0.01, kd: 0.05, warmup_steps: 262144}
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
