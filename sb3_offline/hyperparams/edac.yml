# EDAC hyperparameters (An et al., 2021; CORL), RL-Zoo style: by dataset id, then env id, then `default`.
# Per-dataset N (n_critics) and eta from the paper's table for the D4RL v2 MuJoCo datasets.

default: &edac_defaults
  policy: MlpPolicy
  offline_steps: 3000000
  n_critics: 10
  eta: 1.0
  learning_rate: 3.0e-4
  batch_size: 256
  gamma: 0.99
  tau: 0.005
  policy_kwargs: "dict(net_arch=[256, 256, 256])"

mujoco/halfcheetah/medium-v0: &edac_hc
  <<: *edac_defaults
mujoco/halfcheetah/medium-replay-v0: *edac_hc
mujoco/halfcheetah/medium-expert-v0:
  <<: *edac_defaults
  eta: 5.0
mujoco/hopper/medium-v0: &edac_hopper
  <<: *edac_defaults
  n_critics: 50
mujoco/hopper/medium-replay-v0: *edac_hopper
mujoco/hopper/medium-expert-v0: *edac_hopper
mujoco/walker2d/medium-v0: &edac_walker
  <<: *edac_defaults
mujoco/walker2d/medium-replay-v0: *edac_walker
mujoco/walker2d/medium-expert-v0:
  <<: *edac_defaults
  eta: 5.0

# This project's recipes (HalfCheetah as the paper's halfcheetah rows).
sb3-offline/halfcheetah/medium-v0: *edac_hc
sb3-offline/halfcheetah/medium-replay-v0: *edac_hc
sb3-offline/halfcheetah/expert-v0: *edac_hc
sb3-offline/halfcheetah/medium-expert-v0:
  <<: *edac_defaults
  eta: 5.0

# Small datasets, budgets that fit 2 CPU cores.
sb3-offline/pendulum/medium-v0: &edac_pendulum
  <<: *edac_defaults
  # Measured (seed 0): normalized 49.2 / 93.1 / 93.2 / 94.8 after 3k / 6k / 9k / 12k steps. With one action dimension
  # the normalized action gradients are +-1, so the diversity term only pushes the critics' slopes to opposite signs.
  offline_steps: 12000
  online_steps: 0
  n_critics: 10
  normalize_observations: true
  policy_kwargs: "dict(net_arch=[256, 256])"
sb3-offline/pendulum/medium-replay-v0: *edac_pendulum
sb3-offline/pendulum/medium-expert-v0: *edac_pendulum
sb3-offline/pendulum/expert-v0: *edac_pendulum
sb3-offline/pendulum/random-v0: *edac_pendulum
Pendulum-v1: *edac_pendulum
