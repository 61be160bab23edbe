# IQL hyperparameters, RL-Zoo style: looked up by dataset id, then env id, then `default`.
# Keys are IQL's constructor arguments, plus `n_timesteps` (offline + online steps) and `policy`.
# `policy_kwargs` may be a string such as "dict(net_arch=[256, 256], activation_fn=nn.ReLU)": it is parsed
# safely (literals and named activation / optimizer classes), never eval'd.

default: &iql_defaults
  policy: MlpPolicy
  offline_steps: 1000000      # CORL, MuJoCo
  online_steps: 0
  learning_rate: 3.0e-4
  batch_size: 256
  gamma: 0.99
  tau: 0.005
  expectile: 0.7
  beta: 3.0
  max_weight: 100.0
  normalize_observations: true
  actor_lr_schedule: cosine
  policy_kwargs: "dict(net_arch=[256, 256])"

# The project's own small datasets: budgets that fit 2 CPU cores.
sb3-offline/pendulum/medium-v0: &iql_pendulum
  <<: *iql_defaults
  offline_steps: 20000
  online_steps: 5000
sb3-offline/pendulum/medium-replay-v0: *iql_pendulum
sb3-offline/pendulum/medium-expert-v0: *iql_pendulum
sb3-offline/pendulum/expert-v0: *iql_pendulum
sb3-offline/pendulum/random-v0: *iql_pendulum
Pendulum-v1: *iql_pendulum

sb3-offline/mountaincar-continuous/medium-v0: &iql_mountaincar
  <<: *iql_defaults
  offline_steps: 50000
  online_steps: 20000
  gamma: 0.99
MountainCarContinuous-v0: *iql_mountaincar

# Seed study (AFU paper's protocols): expectile 0.9, beta 3.0, 200k offline + 200k online.
LunarLanderContinuous-v3:
  <<: *iql_defaults
  offline_steps: 200000
  online_steps: 200000
  expectile: 0.9

# D4RL / Minari MuJoCo datasets (CORL's settings).
mujoco/halfcheetah/medium-v0: &iql_mujoco
  <<: *iql_defaults
mujoco/halfcheetah/medium-replay-v0: *iql_mujoco
mujoco/halfcheetah/medium-expert-v0: *iql_mujoco
sb3-offline/halfcheetah/medium-v0: *iql_mujoco
sb3-offline/halfcheetah/medium-replay-v0: *iql_mujoco
sb3-offline/halfcheetah/medium-expert-v0: *iql_mujoco
