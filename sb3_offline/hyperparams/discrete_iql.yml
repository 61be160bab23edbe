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
  offline_steps: 20000  # results/offline-cartpole-20k: at 5000 steps the medium-replay curves had not settled
sb3-offline/cartpole/medium-replay-v0: *diql_cartpole
sb3-offline/cartpole/medium-expert-v0: *diql_cartpole
sb3-offline/cartpole/expert-v0: *diql_cartpole
sb3-offline/cartpole/random-v0: *diql_cartpole
CartPole-v1: *diql_cartpole

# The Acrobot and LunarLander recipes: the default's values (soft target updates suit short runs) at the offline
# tables' 20k steps (results/README.md).
sb3-offline/acrobot/medium-v0: &diql_classic
  <<: *diql_defaults
  offline_steps: 20000
sb3-offline/acrobot/medium-replay-v0: *diql_classic
sb3-offline/acrobot/medium-expert-v0: *diql_classic
sb3-offline/acrobot/expert-v0: *diql_classic
sb3-offline/acrobot/random-v0: *diql_classic
sb3-offline/lunarlander/medium-v0: *diql_classic
sb3-offline/lunarlander/medium-replay-v0: *diql_classic
sb3-offline/lunarlander/medium-expert-v0: *diql_classic
sb3-offline/lunarlander/expert-v0: *diql_classic
sb3-offline/lunarlander/random-v0: *diql_classic
Acrobot-v1: *diql_classic
LunarLander-v3: *diql_classic
