# CQL hyperparameters (Kumar et al., 2020; the Cal-QL authors' code; CORL), RL-Zoo style: by dataset id, then env
# id, then `default`. SAC backbone with twin 3x256 critics; conservative weight 10, 10 actions of each kind.

default: &cql_defaults
  policy: MlpPolicy
  offline_steps: 1000000
  online_steps: 0
  cql_alpha: 10.0
  n_actions: 10
  cql_temperature: 1.0
  learning_rate: 3.0e-4
  actor_learning_rate: 1.0e-4
  batch_size: 256
  gamma: 0.99
  tau: 0.005
  policy_kwargs: "dict(net_arch=[256, 256, 256])"

mujoco/halfcheetah/medium-v0: &cql_mujoco
  <<: *cql_defaults
mujoco/halfcheetah/medium-replay-v0: *cql_mujoco
mujoco/halfcheetah/medium-expert-v0: *cql_mujoco
mujoco/hopper/medium-v0: *cql_mujoco
mujoco/hopper/medium-replay-v0: *cql_mujoco
mujoco/hopper/medium-expert-v0: *cql_mujoco
mujoco/walker2d/medium-v0: *cql_mujoco
mujoco/walker2d/medium-replay-v0: *cql_mujoco
mujoco/walker2d/medium-expert-v0: *cql_mujoco
sb3-offline/halfcheetah/medium-v0: *cql_mujoco
sb3-offline/halfcheetah/medium-replay-v0: *cql_mujoco
sb3-offline/halfcheetah/medium-expert-v0: *cql_mujoco

# The seed study's environments and values (alpha 5, n 4), at the scale of this project's Pendulum recipes.
# Measured (CQL offline on the medium recipe, seed 0): normalized 37.3 / 83.2 / 90.6 after 2k / 4k / 6k steps.
sb3-offline/pendulum/medium-v0: &cql_pendulum
  <<: *cql_defaults
  cql_alpha: 5.0
  n_actions: 4
  offline_steps: 20000
  online_steps: 0
  normalize_observations: true
  policy_kwargs: "dict(net_arch=[256, 256])"
sb3-offline/pendulum/medium-replay-v0: *cql_pendulum
sb3-offline/pendulum/medium-expert-v0: *cql_pendulum
sb3-offline/pendulum/expert-v0: *cql_pendulum
sb3-offline/pendulum/random-v0: *cql_pendulum
Pendulum-v1: *cql_pendulum
# The seed study's other environments, by env id and budget (200k offline steps,
# Cal-QL then 200k online); datasets of your own, e.g. from SAC or AFU evaluation episodes.
LunarLanderContinuous-v3: &cql_seed_study
  <<: *cql_pendulum
  offline_steps: 200000
  online_steps: 0
MountainCarContinuous-v0: *cql_seed_study
