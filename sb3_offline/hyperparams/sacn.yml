# SAC-N hyperparameters (An et al., 2021; CORL): EDAC without the diversity term, with the paper's per-dataset N.

default: &sacn_defaults
  policy: MlpPolicy
  offline_steps: 3000000
  n_critics: 10
  eta: 0.0
  learning_rate: 3.0e-4
  batch_size: 256
  gamma: 0.99
  tau: 0.005
  policy_kwargs: "dict(net_arch=[256, 256, 256])"

mujoco/halfcheetah/medium-v0: &sacn_hc
  <<: *sacn_defaults
mujoco/halfcheetah/medium-replay-v0: *sacn_hc
mujoco/halfcheetah/medium-expert-v0: *sacn_hc
mujoco/hopper/medium-v0:
  <<: *sacn_defaults
  n_critics: 500
mujoco/hopper/medium-replay-v0: &sacn_hopper200
  <<: *sacn_defaults
  n_critics: 200
mujoco/hopper/medium-expert-v0: *sacn_hopper200
mujoco/walker2d/medium-v0: &sacn_walker
  <<: *sacn_defaults
  n_critics: 20
mujoco/walker2d/medium-replay-v0: *sacn_walker
mujoco/walker2d/medium-expert-v0: *sacn_walker

sb3-offline/halfcheetah/medium-v0: *sacn_hc
sb3-offline/halfcheetah/medium-replay-v0: *sacn_hc
sb3-offline/halfcheetah/expert-v0: *sacn_hc
sb3-offline/halfcheetah/medium-expert-v0: *sacn_hc

sb3-offline/pendulum/medium-v0: &sacn_pendulum
  <<: *sacn_defaults
  # Measured (seeds 0, 1, 2): normalized 63.1 / 75.2 / 82.9 after 3k steps, 92.7-94.9 from 6k to 12k. An earlier
  # measurement (previous code version and dataset build) was lower and unstable (41 at 8k, 1.6 at 9k); the cause was
  # not identified. With 2x64 networks and raw observations it stayed below random.
  offline_steps: 12000
  online_steps: 0
  n_critics: 10
  normalize_observations: true
  policy_kwargs: "dict(net_arch=[256, 256])"
sb3-offline/pendulum/medium-replay-v0: *sacn_pendulum
sb3-offline/pendulum/medium-expert-v0: *sacn_pendulum
sb3-offline/pendulum/expert-v0: *sacn_pendulum
sb3-offline/pendulum/random-v0: *sacn_pendulum
Pendulum-v1: *sacn_pendulum
