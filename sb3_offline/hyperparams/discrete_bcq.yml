# DiscreteBCQ hyperparameters, RL-Zoo style: by dataset id, then env id, then `default`.
# default: d3rlpy's DiscreteBCQ (lr 6.25e-5, batch 32, target copy every 8000 gradient steps, threshold 0.3) with the
# authors' imitator regularizer weight 0.01 (see sb3_offline/discrete/bcq.py) and an MLP (256, 256).

default: &dbcq_defaults
  policy: MlpPolicy
  offline_steps: 100000
  online_steps: 0
  threshold: 0.3
  imitation_beta: 0.01
  learning_rate: 6.25e-5
  batch_size: 32
  gamma: 0.99
  target_update_interval: 8000
  policy_kwargs: "dict(net_arch=[256, 256])"

# This project's pinned CartPole recipes: a small task, so a faster learning rate and target copies than Atari's.
sb3-offline/cartpole/medium-v0: &dbcq_cartpole
  <<: *dbcq_defaults
  offline_steps: 5000
  learning_rate: 1.0e-3
  batch_size: 64
  target_update_interval: 500
sb3-offline/cartpole/medium-replay-v0: *dbcq_cartpole
sb3-offline/cartpole/medium-expert-v0: *dbcq_cartpole
sb3-offline/cartpole/expert-v0: *dbcq_cartpole
sb3-offline/cartpole/random-v0: *dbcq_cartpole
CartPole-v1: *dbcq_cartpole
