# TD3+BC hyperparameters, RL-Zoo style: looked up by dataset id, then env id, then `default`.
# Keys are TD3BC's constructor arguments, plus `n_timesteps` and `policy`.

# Fujimoto & Gu (2021; github.com/sfujim/TD3_BC main.py) and CORL (configs/offline/td3_bc/**, all 18 Gym-MuJoCo files
# identical but their env): alpha 2.5, policy noise 0.2, noise clip 0.5, policy delay 2, Adam 3e-4 for the actor and
# the critics, batch 256, gamma 0.99, tau 0.005, 2x256 networks, state normalization (std + 1e-3), no reward
# normalization, 1M steps.
default: &td3_bc_defaults
  policy: MlpPolicy
  offline_steps: 1000000
  online_steps: 0
  learning_rate: 3.0e-4
  batch_size: 256
  gamma: 0.99
  tau: 0.005
  alpha: 2.5
  policy_noise: 0.2
  noise_clip: 0.5
  policy_delay: 2
  normalize_observations: true
  normalize_reward: false
  policy_kwargs: "dict(net_arch=[256, 256])"

# The project's own small datasets: the budgets of the other algorithms' entries on them.
sb3-offline/pendulum/medium-v0: &td3_bc_pendulum
  <<: *td3_bc_defaults
  offline_steps: 20000
  online_steps: 5000
sb3-offline/pendulum/medium-replay-v0: *td3_bc_pendulum
sb3-offline/pendulum/medium-expert-v0: *td3_bc_pendulum
sb3-offline/pendulum/expert-v0: *td3_bc_pendulum
sb3-offline/pendulum/random-v0: *td3_bc_pendulum
Pendulum-v1: *td3_bc_pendulum
sb3-offline/mountaincar-continuous/medium-v0: &td3_bc_mountaincar
  <<: *td3_bc_defaults
  offline_steps: 50000
  online_steps: 20000
MountainCarContinuous-v0: *td3_bc_mountaincar
sb3-offline/halfcheetah/medium-v0: *td3_bc_defaults
sb3-offline/halfcheetah/medium-replay-v0: *td3_bc_defaults
sb3-offline/halfcheetah/medium-expert-v0: *td3_bc_defaults

# D4RL locomotion (Minari ids): CORL's configs/offline/td3_bc/<env>/<kind>_v2.yaml, all the default entry's values.
mujoco/halfcheetah/medium-v0: *td3_bc_defaults
mujoco/halfcheetah/medium-replay-v0: *td3_bc_defaults
mujoco/halfcheetah/medium-expert-v0: *td3_bc_defaults
mujoco/halfcheetah/expert-v0: *td3_bc_defaults
mujoco/hopper/medium-v0: *td3_bc_defaults
mujoco/hopper/medium-replay-v0: *td3_bc_defaults
mujoco/hopper/medium-expert-v0: *td3_bc_defaults
mujoco/hopper/expert-v0: *td3_bc_defaults
mujoco/walker2d/medium-v0: *td3_bc_defaults
mujoco/walker2d/medium-replay-v0: *td3_bc_defaults
mujoco/walker2d/medium-expert-v0: *td3_bc_defaults
mujoco/walker2d/expert-v0: *td3_bc_defaults
