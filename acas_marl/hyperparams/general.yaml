# The general policy (docs/generalisation.md): fast.yaml's batched PPO on the general_train
# mixture (0-3 intruders from any bearing at 20-60 m/s, K = 3 observed intruders, a timeout
# costing as much as a collision), with gamma 0.999 (a goal ~70 steps away is worth 93 % of a
# collision's weight instead of 50 %) and initial action noise std 0.37 (log_std_init -1: with
# std 1 the ownship's random turns almost never reached the goal and PPO learned to flee),
# an entropy bonus (ent_coef 0.005: without it the action noise collapsed to std 0.04-0.11 and
# the policy stopped exploring the hard turns random geometries need), 2^24 steps (990 s on
# the shared 2-core machine, 580 s on a quiet one). The changes and the runs that led to them: docs/generalisation.md.
#   acas-marl train --hyperparams general --seed 0
acas_marl/Acas2D-v0:
  scenario: general_train
  n_timesteps: 16777216
  n_envs: 512
  vec: batched
  n_steps: 32
  batch_size: 4096
  n_epochs: 10
  learning_rate: 0.001
  gamma: 0.999
  ent_coef: 0.005
  policy_kwargs: {log_std_init: -1.0}
  eval_episodes: 1000
  normalize: {norm_reward: true}
  timeout: terminal
