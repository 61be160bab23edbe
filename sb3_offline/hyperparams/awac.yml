# AWAC hyperparameters, RL-Zoo style: looked up by dataset id, then env id, then `default`.
# Keys are AWAC's constructor arguments, plus `n_timesteps` and `policy`.

# CORL (algorithms/offline/awac.py, configs/offline/awac/**, all 18 Gym-MuJoCo files identical but their env):
# awac_lambda 0.3333, Adam 3e-4 for the actor and the critics, batch 256, gamma 0.99, tau 0.005, 3x256 networks, the
# Gaussian actor's log-std clamped to [-20, 2], exp_adv_max 100, state normalization (std + 1e-3), 1M steps.
default: &awac_defaults
  policy: MlpPolicy
  offline_steps: 1000000
  online_steps: 0
  learning_rate: 3.0e-4
  batch_size: 256
  gamma: 0.99
  tau: 0.005
  awac_lambda: 0.3333
  max_weight: 100.0
  normalize_observations: true
  normalize_reward: false
  policy_kwargs: "dict(net_arch=[256, 256, 256])"

# The project's own small datasets: the budgets of the other algorithms' entries on them.
sb3-offline/pendulum/medium-v0: &awac_pendulum
  <<: *awac_defaults
  offline_steps: 20000
  online_steps: 5000
sb3-offline/pendulum/medium-replay-v0: *awac_pendulum
sb3-offline/pendulum/medium-expert-v0: *awac_pendulum
sb3-offline/pendulum/expert-v0: *awac_pendulum
sb3-offline/pendulum/random-v0: *awac_pendulum
Pendulum-v1: *awac_pendulum
sb3-offline/mountaincar-continuous/medium-v0: &awac_mountaincar
  <<: *awac_defaults
  offline_steps: 50000
  online_steps: 20000
MountainCarContinuous-v0: *awac_mountaincar
sb3-offline/halfcheetah/medium-v0: *awac_defaults
sb3-offline/halfcheetah/medium-replay-v0: *awac_defaults
sb3-offline/halfcheetah/medium-expert-v0: *awac_defaults

# D4RL locomotion (Minari ids): CORL's configs/offline/awac/<env>/<kind>_v2.yaml, all the default entry's values.
mujoco/halfcheetah/medium-v0: *awac_defaults
mujoco/halfcheetah/medium-replay-v0: *awac_defaults
mujoco/halfcheetah/medium-expert-v0: *awac_defaults
mujoco/halfcheetah/expert-v0: *awac_defaults
mujoco/hopper/medium-v0: *awac_defaults
mujoco/hopper/medium-replay-v0: *awac_defaults
mujoco/hopper/medium-expert-v0: *awac_defaults
mujoco/hopper/expert-v0: *awac_defaults
mujoco/walker2d/medium-v0: *awac_defaults
mujoco/walker2d/medium-replay-v0: *awac_defaults
mujoco/walker2d/medium-expert-v0: *awac_defaults
mujoco/walker2d/expert-v0: *awac_defaults

# Offline-to-online, CORL's configs/finetune/awac/** (AntMaze, Adroit cloned): 1M offline + 1M online steps, one
# gradient step per env step, awac_lambda 0.1, online rows appended to the dataset's buffer (uniform sampling);
# AntMaze rewards r - 1 (CORL's normalize_reward for antmaze).
D4RL/antmaze/umaze-v1: &awac_corl_antmaze
  <<: *awac_defaults
  offline_steps: 1000000
  online_steps: 1000000
  awac_lambda: 0.1
  reward_bias: -1.0
D4RL/antmaze/umaze-diverse-v1: *awac_corl_antmaze
D4RL/antmaze/medium-play-v1: *awac_corl_antmaze
D4RL/antmaze/medium-diverse-v1: *awac_corl_antmaze
D4RL/antmaze/large-play-v1: *awac_corl_antmaze
D4RL/antmaze/large-diverse-v1: *awac_corl_antmaze
D4RL/pen/cloned-v2: &awac_corl_adroit
  <<: *awac_defaults
  offline_steps: 1000000
  online_steps: 1000000
  awac_lambda: 0.1
D4RL/door/cloned-v2: *awac_corl_adroit
D4RL/hammer/cloned-v2: *awac_corl_adroit
D4RL/relocate/cloned-v2: *awac_corl_adroit
