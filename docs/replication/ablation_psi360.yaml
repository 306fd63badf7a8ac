# Ablation of docs/replication.md: acas_marl/hyperparams/replication.yaml with the paper's
# psi/360 heading encoding instead of sin/cos (the only change).
#   acas-marl train --hyperparams docs/replication/ablation_psi360.yaml --seed 0 --out runs/ablation-psi360-s0
acas_marl/Acas2D-v0:
  # 100 evaluation episodes every 2^15 steps (the paper: 10): ten cannot tell a 90 % policy
  # from a 100 % one (0.9^10 = 35 % of its evaluations are 10/10), and the best model is
  # chosen by them. (--eval-episodes overrides it.)
  eval_episodes: 100
  # 2^21 steps in 8 environments: twice the paper's budget, collected in batches of 16,384.
  n_timesteps: 2097152
  n_envs: 8
  # minibatches of 256 (SB3 default 64): a quarter of the gradient steps per sample, which
  # dominate PPO's time (docs/performance.md)
  batch_size: 256
  # Returns of +-1000 next to a shaping reward of ~1 per step: scale rewards by the running std
  # of the discounted return (SB3 VecNormalize, training only; observations untouched).
  normalize: {norm_reward: true}
  env_kwargs:
    # Decide every 0.1 s instead of every 0.01 s (the physics, collision test included, is
    # exact within a step). At 100 Hz the goal lies ~630 decisions ahead: SB3's default
    # gamma = 0.99 (a ~100-step horizon) cannot see its +1000, and PPO learns to fly away from
    # the traffic until the timeout (docs/replication.md). At 10 Hz the same gamma spans the
    # 10 s episode (100 decisions).
    dt: 0.1
    # psi/360 jumps from 1 to 0 at East, where the ownship flies (docs/model.md#reading-the-paper)
    observation: {heading_encoding: paper}
  # The observation holds t / T and the shaping reward's d_t reaches 0 at T: the 10 s limit is
  # part of the task, so a timeout ends the episode without SB3's bootstrap from the value of
  # the last state (as the paper's old-API Gym env did).
  timeout: terminal
