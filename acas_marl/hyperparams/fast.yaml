# Fast training: the shipped policy's result in about a minute on 2 CPU cores.
#   acas-marl train --hyperparams fast --seed 0
# The replication configuration (replication.yaml: dt 0.1, sin/cos headings, terminal timeouts,
# reward normalisation) with SB3 PPO configured for throughput instead of its defaults: 512
# encounters stepped together in acas_marl's batched VecEnv, rollouts of 512 x 32 = 16,384
# steps (as replication.yaml's 8 x 2048), minibatches of 4,096 instead of 256, so that a
# gradient step costs one large matrix product instead of sixteen small ones, and a learning
# rate of 1e-3 for the 16 times fewer, larger steps. 2^20 steps (half the replication budget);
# the periodic evaluation (1,000 episodes every 2^15 steps) runs on the batched engine.
# Measured: docs/fast_training.md.
acas_marl/Acas2D-v0:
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
