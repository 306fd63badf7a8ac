# MAPPO for cooperative_eight, phase 2 of a four-to-eight curriculum (docs/cooperative.md,
# "cooperative_eight"): mappo_four.yaml's settings on the eight (own rewards, the frame-free
# observation, the entropy bonus), each aircraft observing the three most threatening of its
# seven neighbours, the actor started from the run's own cooperative_four policy. The
# configuration of the shipped policy mappo-eight (seed 0). For seed S:
#   acas-marl train --algo mappo --hyperparams mappo_four --seed S --out runs/four-sS
#   acas-marl train --algo mappo --hyperparams mappo_eight --seed S --out runs/eight-sS
scenario: cooperative_eight
env_kwargs:
  # decide every 0.1 s (100-step episodes): gamma = 0.99 then spans the 10 s episode
  dt: 0.1
  # each aircraft's own reward, as in mappo_four.yaml (with the team's mean, no seed of three
  # brought every aircraft home: the aircraft learnt to keep away from each other)
  reward_mode: independent
  # the four's frame-free observation and its size: the three most threatening intruders
  # (closing ones first, nearest first) of the seven, so the four's actor fits unchanged
  observation: {heading_encoding: ego, intruder_features: relative, n_intruders: 3}
# the four's actor (the centralised critic sees eight aircraft, so it starts afresh);
# "{seed}" is this run's seed
init_policy: runs/four-s{seed}/best_policy.mappo.zip
num_envs: 256
rollout_steps: 64
iterations: 124               # 2,031,616 encounter steps (--steps overrides)
epochs: 4
minibatches: 4
learning_rate: 3.0e-4
gamma: 0.99
gae_lambda: 0.95
clip_epsilon: 0.2
entropy_coef: 0.01
critic_coef: 1.0
max_grad_norm: 0.5
hidden: [64, 64]
log_std_init: -1.0
reward_scale: 0.01
critic_share_params: false
timeout: terminal
eval_every: 5
eval_episodes: 256
