# The configuration of the shipped policy (docs/replication.md): the paper's protocol (SB3 PPO
# defaults, 2^20 steps, 10 evaluation episodes every 2^15 steps) with two documented changes.
#   acas-marl train --hyperparams replication --seed 0
acas_marl/Acas2D-v0:
  # SB3's default gamma = 0.99 discounts over ~100 steps = 1 s of flight (40 m), while the
  # goal lies 630 steps ahead (0.99^630 = 0.002): the +1000 goal reward is invisible from the
  # start and PPO settles on circling until timeout. 0.999 spans the 10 s episode.
  gamma: 0.999
  env_kwargs:
    # psi/360 jumps from 1 to 0 at East, where the ownship flies (NOTES.md)
    observation: {heading_encoding: sincos}
  # The observation holds t / T and the shaping reward's d_t reaches 0 at T: the 10 s limit is
  # part of the task, so a timeout ends the episode without SB3's bootstrap from the value of
  # the last state (which, unanchored, made circling until the timeout look as good as the goal).
  timeout: terminal
