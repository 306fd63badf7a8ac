# The general policy (docs/generalisation.md): fast.yaml's PPO on the general_train mixture
# (0-3 intruders from any bearing at 20-60 m/s, K = 3 observed intruders), trained longer.
#   acas-marl train --hyperparams general --seed 0
acas_marl/Acas2D-v0:
  scenario: general_train
  n_timesteps: 4194304
  n_envs: 512
  vec: batched
  n_steps: 32
  batch_size: 4096
  n_epochs: 10
  learning_rate: 0.001
  eval_episodes: 1000
  normalize: {norm_reward: true}
  timeout: terminal
