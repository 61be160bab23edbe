# DiscreteCQL hyperparameters, RL-Zoo style: by dataset id, then env id, then `default`.
# default: d3rlpy's DiscreteCQL (lr 6.25e-5, batch 32, target copy every 8000 gradient steps, alpha 1.0) with its
# MLP encoder (256, 256). The CartPole recipe's entry is this project's own budget for 2 CPU cores.

default: &dcql_defaults
  policy: MlpPolicy
  offline_steps: 100000
  online_steps: 0
  cql_alpha: 1.0
  learning_rate: 6.25e-5
  batch_size: 32
  gamma: 0.99
  target_update_interval: 8000
  policy_kwargs: "dict(net_arch=[256, 256])"

# This project's pinned CartPole recipes: a small task, so a faster learning rate and target copies than Atari's.
sb3-offline/cartpole/medium-v0: &dcql_cartpole
  <<: *dcql_defaults
  offline_steps: 5000
  learning_rate: 1.0e-3
  batch_size: 64
  target_update_interval: 500
sb3-offline/cartpole/medium-replay-v0: *dcql_cartpole
sb3-offline/cartpole/medium-expert-v0: *dcql_cartpole
sb3-offline/cartpole/expert-v0: *dcql_cartpole
sb3-offline/cartpole/random-v0: *dcql_cartpole
CartPole-v1: *dcql_cartpole
