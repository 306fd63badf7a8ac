# MAPPO / IPPO (acas-marl train --algo mappo|ippo --hyperparams mappo): the keys are the fields
# of acas_marl.training.mappo.MappoConfig, and scenario, eval_every (iterations),
# eval_episodes, env_kwargs. Phase 1 of the MAPPO curriculum for cooperative_pair
# (docs/cooperative.md): the pair with 0.5 m collision radii, so both aircraft learn to fly to
# their goals; phase 2 (mappo_curriculum.yaml) starts from this run's best policy:
#   acas-marl train --algo mappo --hyperparams mappo_ghost --seed S --out runs/pair-ghost-sS
scenario: docs/cooperative/pair_ghost.yaml
env_kwargs:
  # decide every 0.1 s (100-step episodes): gamma = 0.99 then spans the 10 s episode
  dt: 0.1
  # psi/360 jumps from 1 to 0 at East, where both aircraft fly
  observation: {heading_encoding: sincos}
num_envs: 256
rollout_steps: 64
iterations: 19                # 311,296 encounter steps (--steps overrides)
epochs: 4
minibatches: 4
learning_rate: 3.0e-4
gamma: 0.99
gae_lambda: 0.95
clip_epsilon: 0.2
entropy_coef: 0.0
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
