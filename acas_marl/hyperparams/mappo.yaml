# MAPPO / IPPO (acas-marl train --algo mappo|ippo --hyperparams mappo): the keys are the fields
# of acas_marl.training.mappo.MappoConfig, and scenario, eval_every (iterations),
# eval_episodes, env_kwargs. A starting point, not tuned: no shipped policy was trained with it.
scenario: cooperative_pair
env_kwargs: {dt: 0.05}          # 200-step episodes
num_envs: 256
rollout_steps: 64
iterations: 200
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
critic_share_params: true
eval_every: 10
eval_episodes: 256
