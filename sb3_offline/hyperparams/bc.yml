# BC hyperparameters, RL-Zoo style: looked up by dataset id, then env id, then `default`.
# Keys are BC's constructor arguments, plus `n_timesteps` and `policy`. BC learns from a dataset only
# (online_steps 0).

# CORL's BC (algorithms/offline/any_percent_bc.py, configs/offline/bc/**): Adam 3e-4, batch 256, 2x256 tanh actor,
# state normalization, 1M steps; "10 % BC" (configs/offline/bc_10/**) keeps the best 10 % of the episodes by their
# undiscounted return (top_fraction 0.1, top_discount 1).
default: &bc_defaults
  policy: MlpPolicy
  offline_steps: 1000000
  learning_rate: 3.0e-4
  batch_size: 256
  top_fraction: 1.0
  top_discount: 1.0
  normalize_observations: true
  policy_kwargs: "dict(net_arch=[256, 256])"

# The project's own small datasets: the budgets of the other algorithms' entries on them.
sb3-offline/pendulum/medium-v0: &bc_pendulum
  <<: *bc_defaults
  offline_steps: 20000
sb3-offline/pendulum/medium-replay-v0: *bc_pendulum
sb3-offline/pendulum/medium-expert-v0: *bc_pendulum
sb3-offline/pendulum/expert-v0: *bc_pendulum
sb3-offline/pendulum/random-v0: *bc_pendulum
Pendulum-v1: *bc_pendulum
sb3-offline/mountaincar-continuous/medium-v0: &bc_mountaincar
  <<: *bc_defaults
  offline_steps: 50000
MountainCarContinuous-v0: *bc_mountaincar
sb3-offline/halfcheetah/medium-v0: *bc_defaults
sb3-offline/halfcheetah/medium-replay-v0: *bc_defaults
sb3-offline/halfcheetah/medium-expert-v0: *bc_defaults

# Discrete actions (the same loss as a classifier: cross-entropy on the dataset's actions)
sb3-offline/cartpole/medium-v0: &bc_discrete
  <<: *bc_defaults
  offline_steps: 20000
sb3-offline/cartpole/medium-replay-v0: *bc_discrete
sb3-offline/acrobot/medium-v0: *bc_discrete
sb3-offline/acrobot/medium-replay-v0: *bc_discrete
sb3-offline/lunarlander/medium-v0: *bc_discrete
sb3-offline/lunarlander/medium-replay-v0: *bc_discrete
CartPole-v1: *bc_discrete

# D4RL locomotion (Minari ids), CORL's configs/offline/bc/<env>/<kind>_v2.yaml: all the default entry's values.
mujoco/halfcheetah/medium-v0: *bc_defaults
mujoco/halfcheetah/medium-replay-v0: *bc_defaults
mujoco/halfcheetah/medium-expert-v0: *bc_defaults
mujoco/hopper/medium-v0: *bc_defaults
mujoco/hopper/medium-replay-v0: *bc_defaults
mujoco/hopper/medium-expert-v0: *bc_defaults
mujoco/walker2d/medium-v0: *bc_defaults
mujoco/walker2d/medium-replay-v0: *bc_defaults
mujoco/walker2d/medium-expert-v0: *bc_defaults
