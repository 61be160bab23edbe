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
  offline_steps: 20000  # results/offline-cartpole-20k: at 5000 steps the medium-replay curves had not settled
  learning_rate: 1.0e-3
  batch_size: 64
  target_update_interval: 500
sb3-offline/cartpole/medium-replay-v0: *dcql_cartpole
sb3-offline/cartpole/medium-expert-v0: *dcql_cartpole
sb3-offline/cartpole/expert-v0: *dcql_cartpole
sb3-offline/cartpole/random-v0: *dcql_cartpole
CartPole-v1: *dcql_cartpole

# The Acrobot and LunarLander recipes: the CartPole entry's values (this project's budget for classic control on
# 2 CPU cores; the default's Atari schedule copies its target every 8000 steps, too seldom for 20k) at the
# offline tables' 20k steps (results/README.md).
sb3-offline/acrobot/medium-v0: &dcql_classic
  <<: *dcql_defaults
  offline_steps: 20000
  learning_rate: 1.0e-3
  batch_size: 64
  target_update_interval: 500
sb3-offline/acrobot/medium-replay-v0: *dcql_classic
sb3-offline/acrobot/medium-expert-v0: *dcql_classic
sb3-offline/acrobot/expert-v0: *dcql_classic
sb3-offline/acrobot/random-v0: *dcql_classic
sb3-offline/lunarlander/medium-v0: *dcql_classic
sb3-offline/lunarlander/medium-replay-v0: *dcql_classic
sb3-offline/lunarlander/medium-expert-v0: *dcql_classic
sb3-offline/lunarlander/expert-v0: *dcql_classic
sb3-offline/lunarlander/random-v0: *dcql_classic
Acrobot-v1: *dcql_classic
LunarLander-v3: *dcql_classic
