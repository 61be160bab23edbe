# DiscreteIQL hyperparameters, RL-Zoo style: by dataset id, then env id, then `default`.
# default: Katakomba's small-scale IQL (expectile 0.8, temperature 1.0, lr 3e-4, tau 0.005), batch 256, MLP (256, 256).

default: &diql_defaults
  policy: MlpPolicy
  offline_steps: 100000
  online_steps: 0
  expectile: 0.8
  beta: 1.0
  learning_rate: 3.0e-4
  batch_size: 256
  gamma: 0.99
  tau: 0.005
  policy_kwargs: "dict(net_arch=[256, 256])"

# This project's pinned CartPole recipes: the defaults at a budget for 2 CPU cores.
sb3-offline/cartpole/medium-v0: &diql_cartpole
  <<: *diql_defaults
  offline_steps: 5000
sb3-offline/cartpole/medium-replay-v0: *diql_cartpole
sb3-offline/cartpole/medium-expert-v0: *diql_cartpole
sb3-offline/cartpole/expert-v0: *diql_cartpole
sb3-offline/cartpole/random-v0: *diql_cartpole
CartPole-v1: *diql_cartpole
