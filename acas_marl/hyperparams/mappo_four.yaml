# MAPPO for cooperative_four (acas-marl train --algo mappo --hyperparams mappo_four --seed S):
# mappo.yaml's settings with three changes (docs/cooperative.md, "cooperative_four"): a
# frame-free observation, so the shared actor faces the same problem for each of the four
# aircraft, an entropy bonus, and each aircraft trained on its own reward. The configuration
# of the shipped policy mappo-four:
#   acas-marl train --algo mappo --hyperparams mappo_four --seed 0 --out runs/four-s0
scenario: cooperative_four
env_kwargs:
  # decide every 0.1 s (100-step episodes): gamma = 0.99 then spans the 10 s episode
  dt: 0.1
  # each aircraft's own reward (the scenario's is the team's mean): with the shared reward two
  # aircraft that give way are paid by the others' goals and learn to stay away (2 seeds of 5)
  reward_mode: independent
  # no heading, the goal's bearing from the nose, intruders by bearing and relative heading:
  # nothing depends on the direction an aircraft flies in
  observation: {heading_encoding: ego, intruder_features: relative}
num_envs: 256
rollout_steps: 64
iterations: 124               # 2,031,616 encounter steps (--steps overrides)
epochs: 4
minibatches: 4
learning_rate: 3.0e-4
gamma: 0.99
gae_lambda: 0.95
clip_epsilon: 0.2
# with 0.0, or with this bonus and sincos headings, seed 0 never had all four aircraft home
entropy_coef: 0.01
critic_coef: 1.0
max_grad_norm: 0.5
hidden: [64, 64]
log_std_init: -1.0
reward_scale: 0.01
# one value head per aircraft on the joint observation: after one aircraft reaches its goal
# its return stops while the other's goes on, so a single team value fits neither
critic_share_params: false
# the 10 s limit is part of the task (the observation holds t / T): no bootstrap at a timeout
timeout: terminal
eval_every: 5
eval_episodes: 256
