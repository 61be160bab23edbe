# DiscreteQRCQL (CQL on QR-DQN) hyperparameters, RL-Zoo style: by dataset id, then env id, then `default`.
# default: the CQL authors' Atari settings (200 quantiles, lr 5e-5 with Adam eps 0.01/batch, batch 32, target copy
# every 2000 gradient steps, alpha 1.0 as on 10 % of the DQN replay data) with a (256, 256) MLP for vector states.
# The CartPole recipe's entry is this project's own budget for 2 CPU cores, as DiscreteCQL's, with 50 quantiles: the
# quantile-Huber loss compares every pair of quantiles, so 200 cost 16 times the loss's work of 50.

default: &qrcql_defaults
  policy: MlpPolicy
  offline_steps: 100000
  online_steps: 0
  cql_alpha: 1.0
  learning_rate: 5.0e-5
  batch_size: 32
  gamma: 0.99
  target_update_interval: 2000
  policy_kwargs: "dict(net_arch=[256, 256], n_quantiles=200)"

sb3-offline/cartpole/medium-v0: &qrcql_cartpole
  <<: *qrcql_defaults
  offline_steps: 20000  # results/offline-cartpole-20k: at 5000 steps the medium-replay curves had not settled
  learning_rate: 1.0e-3
  batch_size: 64
  target_update_interval: 500
  policy_kwargs: "dict(net_arch=[256, 256], n_quantiles=50)"
sb3-offline/cartpole/medium-replay-v0: *qrcql_cartpole
sb3-offline/cartpole/medium-expert-v0: *qrcql_cartpole
sb3-offline/cartpole/expert-v0: *qrcql_cartpole
sb3-offline/cartpole/random-v0: *qrcql_cartpole
CartPole-v1: *qrcql_cartpole

# The Acrobot and LunarLander recipes: the CartPole entry's values (this project's budget for classic control on
# 2 CPU cores; the default's Atari schedule copies its target every 2000 steps, too seldom for 20k) at the
# offline tables' 20k steps (results/README.md).
sb3-offline/acrobot/medium-v0: &qrcql_classic
  <<: *qrcql_defaults
  offline_steps: 20000
  learning_rate: 1.0e-3
  batch_size: 64
  target_update_interval: 500
  policy_kwargs: "dict(net_arch=[256, 256], n_quantiles=50)"
sb3-offline/acrobot/medium-replay-v0: *qrcql_classic
sb3-offline/acrobot/medium-expert-v0: *qrcql_classic
sb3-offline/acrobot/expert-v0: *qrcql_classic
sb3-offline/acrobot/random-v0: *qrcql_classic
sb3-offline/lunarlander/medium-v0: *qrcql_classic
sb3-offline/lunarlander/medium-replay-v0: *qrcql_classic
sb3-offline/lunarlander/medium-expert-v0: *qrcql_classic
sb3-offline/lunarlander/expert-v0: *qrcql_classic
sb3-offline/lunarlander/random-v0: *qrcql_classic
Acrobot-v1: *qrcql_classic
LunarLander-v3: *qrcql_classic
