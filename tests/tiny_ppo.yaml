# Tiny PPO settings for the training tests: SB3 checks the step budget only between rollouts
# of n_steps per env, so budgets of a few hundred steps need short rollouts.
acas_marl/Acas2D-v0:
  n_steps: 128
  batch_size: 64
  n_epochs: 2
