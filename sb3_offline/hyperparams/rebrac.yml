# ReBRAC hyperparameters, RL-Zoo style: looked up by dataset id, then env id, then `default`.
# Keys are ReBRAC's constructor arguments, plus `n_timesteps` and `policy`.

# Tarasov et al. (2023; github.com/tinkoff-ai/ReBRAC configs/rebrac/**) = CORL (algorithms/offline/rebrac.py,
# configs/offline/rebrac/**, identical values): Adam 1e-3 for the actor and the critics, batch 1024, gamma 0.99, tau
# 0.005, 3x256 networks with LayerNorm in the critics, policy noise 0.2, noise clip 0.5, policy delay 2, normalize_q on,
# no state or reward normalization, 1000 epochs of 1000 updates; actor_bc_coef / critic_bc_coef per dataset (below),
# 1.0 / 1.0 in CORL's dataclass.
default: &rebrac_defaults
  policy: MlpPolicy
  offline_steps: 1000000
  learning_rate: 1.0e-3
  batch_size: 1024
  gamma: 0.99
  tau: 0.005
  actor_bc_coef: 1.0
  critic_bc_coef: 1.0
  normalize_q: true
  policy_noise: 0.2
  noise_clip: 0.5
  policy_delay: 2
  normalize_observations: false
  normalize_reward: false
  policy_kwargs: "dict(net_arch=[256, 256, 256])"

# The project's own small datasets: the other algorithms' budgets on them, and penalty weights not tuned here (CORL's
# hopper-medium values, 0.01 / 0.01, from the middle of its table).
sb3-offline/pendulum/medium-v0: &rebrac_pendulum
  <<: *rebrac_defaults
  offline_steps: 20000
  actor_bc_coef: 0.01
  critic_bc_coef: 0.01
sb3-offline/pendulum/medium-replay-v0: *rebrac_pendulum
sb3-offline/pendulum/medium-expert-v0: *rebrac_pendulum
sb3-offline/pendulum/expert-v0: *rebrac_pendulum
sb3-offline/pendulum/random-v0: *rebrac_pendulum
Pendulum-v1: *rebrac_pendulum
sb3-offline/mountaincar-continuous/medium-v0: &rebrac_mountaincar
  <<: *rebrac_pendulum
  offline_steps: 50000
MountainCarContinuous-v0: *rebrac_mountaincar
# This project's HalfCheetah recipes: CORL's values for the D4RL dataset of the same name.
sb3-offline/halfcheetah/medium-v0: &rebrac_halfcheetah_medium
  <<: *rebrac_defaults
  actor_bc_coef: 0.001
  critic_bc_coef: 0.01
sb3-offline/halfcheetah/medium-replay-v0: &rebrac_halfcheetah_medium_replay
  <<: *rebrac_defaults
  actor_bc_coef: 0.01
  critic_bc_coef: 0.001
sb3-offline/halfcheetah/medium-expert-v0: &rebrac_halfcheetah_medium_expert
  <<: *rebrac_defaults
  actor_bc_coef: 0.01
  critic_bc_coef: 0.1

# D4RL locomotion (Minari ids): CORL's configs/offline/rebrac/<env>/<kind>_v2.yaml, actor_bc_coef / critic_bc_coef.
mujoco/halfcheetah/medium-v0: *rebrac_halfcheetah_medium                 # 0.001 / 0.01
mujoco/halfcheetah/medium-replay-v0: *rebrac_halfcheetah_medium_replay   # 0.01 / 0.001
mujoco/halfcheetah/medium-expert-v0: *rebrac_halfcheetah_medium_expert   # 0.01 / 0.1
mujoco/halfcheetah/expert-v0:                                            # 0.01 / 0.01
  <<: *rebrac_defaults
  actor_bc_coef: 0.01
  critic_bc_coef: 0.01
mujoco/hopper/medium-v0:                                                 # 0.01 / 0.01
  <<: *rebrac_defaults
  actor_bc_coef: 0.01
  critic_bc_coef: 0.01
mujoco/hopper/medium-replay-v0:                                          # 0.05 / 0.5
  <<: *rebrac_defaults
  actor_bc_coef: 0.05
  critic_bc_coef: 0.5
mujoco/hopper/medium-expert-v0:                                          # 0.1 / 0.01
  <<: *rebrac_defaults
  actor_bc_coef: 0.1
  critic_bc_coef: 0.01
mujoco/hopper/expert-v0:                                                 # 0.1 / 0.1
  <<: *rebrac_defaults
  actor_bc_coef: 0.1
  critic_bc_coef: 0.1
mujoco/walker2d/medium-v0:                                               # 0.05 / 0.1
  <<: *rebrac_defaults
  actor_bc_coef: 0.05
  critic_bc_coef: 0.1
mujoco/walker2d/medium-replay-v0:                                        # 0.05 / 0.01
  <<: *rebrac_defaults
  actor_bc_coef: 0.05
  critic_bc_coef: 0.01
mujoco/walker2d/medium-expert-v0:                                        # 0.01 / 0.01
  <<: *rebrac_defaults
  actor_bc_coef: 0.01
  critic_bc_coef: 0.01
mujoco/walker2d/expert-v0:                                               # 0.01 / 0.5
  <<: *rebrac_defaults
  actor_bc_coef: 0.01
  critic_bc_coef: 0.5
