# AFU hyperparameters (Perrin-Gilbert, 2024; the official code perrin-isir/afu), RL-Zoo style: by dataset id, then
# env id, then `default`. 2x256 networks, lr 3e-4, tau 0.01, rho 0.2 (alpha) / 0.3 (beta), 10k random steps online.

default: &afu_defaults
  policy: MlpPolicy
  variant: alpha
  rho: 0.2
  learning_rate: 3.0e-4
  batch_size: 256
  gamma: 0.99
  tau: 0.01
  policy_kwargs: "dict(net_arch=[256, 256])"

# Offline -> online, the seed study's protocol at this project's scale (200k + 200k there).
sb3-offline/pendulum/random-v0: &afu_pendulum_o2o
  <<: *afu_defaults
  offline_steps: 20000
  online_steps: 10000
  learning_starts: 0
  # Observations are normalized by the dataset's statistics (the class default with a dataset); the official AFU code
  # does not normalize: add `normalize_observations: false` to reproduce it exactly.
# The narrow recipes: plain AFU's actor follows Q's extrapolation away from the data; bc_coef (a TD3+BC-style term,
# offline phase only; NOT part of AFU) keeps it near the data. Online, AFU is plain AFU again (bc_coef_online 0).
sb3-offline/pendulum/medium-v0: &afu_pendulum_narrow
  <<: *afu_pendulum_o2o
  bc_coef: 1.0
sb3-offline/pendulum/medium-replay-v0: *afu_pendulum_narrow
sb3-offline/pendulum/medium-expert-v0: *afu_pendulum_narrow
sb3-offline/pendulum/expert-v0: *afu_pendulum_narrow
sb3-offline/mountaincar-continuous/medium-v0:
  <<: *afu_pendulum_o2o
sb3-offline/halfcheetah/medium-v0: &afu_hc
  <<: *afu_defaults
  offline_steps: 1000000
  online_steps: 0
sb3-offline/halfcheetah/medium-replay-v0: *afu_hc
sb3-offline/halfcheetah/medium-expert-v0: *afu_hc
mujoco/halfcheetah/medium-v0: *afu_hc

# Online (no dataset): the paper's 10k random steps, then one gradient step per env step.
Pendulum-v1:
  <<: *afu_defaults
  online_steps: 30000
  learning_starts: 10000
HalfCheetah-v5:
  <<: *afu_defaults
  online_steps: 1000000
  learning_starts: 10000
