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

# This project's HalfCheetah recipes: the default entry's values.
sb3-offline/halfcheetah/medium-v0: &iql_sb3_halfcheetah
  <<: *iql_defaults
sb3-offline/halfcheetah/medium-replay-v0: *iql_sb3_halfcheetah
sb3-offline/halfcheetah/medium-expert-v0: *iql_sb3_halfcheetah

# ---------------------------------------------------------------------------------------------------------------------
# D4RL datasets, CORL's per-dataset settings (github.com/tinkoff-ai/CORL, configs/offline/iql/ and
# configs/finetune/iql/), keyed by Minari dataset ids. CORL key -> ours: iql_tau -> expectile, beta -> beta,
# tau -> tau, discount -> gamma, actor_lr -> actor_learning_rate, qf_lr / vf_lr -> learning_rate,
# normalize -> normalize_observations, max_timesteps / offline_iterations -> offline_steps, online_iterations ->
# online_steps, iql_deterministic -> policy_kwargs deterministic_actor. Every CORL IQL config below also has
# batch_size 256, discount 0.99, actor_lr = qf_lr = vf_lr = 3e-4, normalize true and 1M offline steps; CORL's actor
# and critics are 2x256 MLPs and its actor learning rate follows a cosine schedule (actor_lr_schedule: cosine).

# Locomotion (Minari mujoco/<env>/<kind>-v0; Minari publishes medium, expert and simple there, medium-replay and
# medium-expert are D4RL's names). normalize_reward: CORL's locomotion rule, rewards * 1000 / (max - min episode
# return) of the dataset.
# CORL configs/offline/iql/halfcheetah/medium_v2.yaml (and, with the same values, halfcheetah/medium_replay_v2.yaml,
# halfcheetah/medium_expert_v2.yaml, halfcheetah/expert_v2.yaml, hopper/expert_v2.yaml, walker2d/medium_v2.yaml,
# walker2d/medium_replay_v2.yaml, walker2d/medium_expert_v2.yaml, walker2d/expert_v2.yaml).
mujoco/halfcheetah/medium-v0: &iql_corl_mujoco
  <<: *iql_defaults
  offline_steps: 1000000
  online_steps: 0
  learning_rate: 3.0e-4
  actor_learning_rate: 3.0e-4
  batch_size: 256
  gamma: 0.99
  tau: 0.005
  expectile: 0.7
  beta: 3.0
  normalize_observations: true
  normalize_reward: false
  policy_kwargs: "dict(net_arch=[256, 256])"
# CORL configs/offline/iql/halfcheetah/medium_replay_v2.yaml
mujoco/halfcheetah/medium-replay-v0: *iql_corl_mujoco
# CORL configs/offline/iql/halfcheetah/medium_expert_v2.yaml
mujoco/halfcheetah/medium-expert-v0: *iql_corl_mujoco
# CORL configs/offline/iql/halfcheetah/expert_v2.yaml
mujoco/halfcheetah/expert-v0: *iql_corl_mujoco
# CORL configs/offline/iql/hopper/medium_v2.yaml: iql_deterministic true, tau 0.001, normalize_reward true.
mujoco/hopper/medium-v0: &iql_corl_hopper_deterministic
  <<: *iql_corl_mujoco
  tau: 0.001
  normalize_reward: true
  policy_kwargs: "dict(net_arch=[256, 256], deterministic_actor=True)"
# CORL configs/offline/iql/hopper/medium_replay_v2.yaml: the same values as hopper/medium_v2.yaml.
mujoco/hopper/medium-replay-v0: *iql_corl_hopper_deterministic
# CORL configs/offline/iql/hopper/medium_expert_v2.yaml: iql_tau 0.5, beta 6.0.
mujoco/hopper/medium-expert-v0:
  <<: *iql_corl_mujoco
  expectile: 0.5
  beta: 6.0
# CORL configs/offline/iql/hopper/expert_v2.yaml
mujoco/hopper/expert-v0: *iql_corl_mujoco
# CORL configs/offline/iql/walker2d/medium_v2.yaml
mujoco/walker2d/medium-v0: *iql_corl_mujoco
# CORL configs/offline/iql/walker2d/medium_replay_v2.yaml
mujoco/walker2d/medium-replay-v0: *iql_corl_mujoco
# CORL configs/offline/iql/walker2d/medium_expert_v2.yaml
mujoco/walker2d/medium-expert-v0: *iql_corl_mujoco
# CORL configs/offline/iql/walker2d/expert_v2.yaml
mujoco/walker2d/expert-v0: *iql_corl_mujoco

# AntMaze (Minari D4RL/antmaze/<maze>-v1). These datasets have dict observations (observation, achieved_goal,
# desired_goal), flattened as observation then desired_goal (docs/guide/published.md); the env needs gymnasium-robotics.
# CORL configs/offline/iql/antmaze/umaze_v2.yaml (and, with the same values, umaze_diverse_v2.yaml,
# medium_play_v2.yaml, medium_diverse_v2.yaml, large_play_v2.yaml, large_diverse_v2.yaml): iql_tau 0.9, beta 10.0,
# normalize_reward true, which on AntMaze is CORL's reward - 1 -> reward_bias -1.0 (not our normalize_reward).
# configs/finetune/iql/antmaze/<maze>_v2.yaml has the same values, with offline_iterations 1000000 and
# online_iterations 1000000: for offline-to-online add --online-steps 1000000.
D4RL/antmaze/umaze-v1: &iql_corl_antmaze
  <<: *iql_corl_mujoco
  expectile: 0.9
  beta: 10.0
  reward_bias: -1.0
# CORL configs/offline/iql/antmaze/umaze_diverse_v2.yaml
D4RL/antmaze/umaze-diverse-v1: *iql_corl_antmaze
# CORL configs/offline/iql/antmaze/medium_play_v2.yaml
D4RL/antmaze/medium-play-v1: *iql_corl_antmaze
# CORL configs/offline/iql/antmaze/medium_diverse_v2.yaml
D4RL/antmaze/medium-diverse-v1: *iql_corl_antmaze
# CORL configs/offline/iql/antmaze/large_play_v2.yaml
D4RL/antmaze/large-play-v1: *iql_corl_antmaze
# CORL configs/offline/iql/antmaze/large_diverse_v2.yaml
D4RL/antmaze/large-diverse-v1: *iql_corl_antmaze

# Adroit (Minari D4RL/<task>/<kind>-v2; CORL's files are the D4RL v1 datasets, <task>/<kind>_v1.yaml).
# CORL configs/offline/iql/pen/human_v1.yaml (and, with the same values, every pen, door, hammer and relocate
# human / cloned / expert _v1.yaml): iql_tau 0.8, beta 3.0, normalize_reward false. CORL's actor_dropout 0.1 is not
# implemented here. configs/finetune/iql/<task>/cloned_v1.yaml has the same values, with offline_iterations 1000000
# and online_iterations 1000000: for offline-to-online add --online-steps 1000000.
D4RL/pen/human-v2: &iql_corl_adroit
  <<: *iql_corl_mujoco
  expectile: 0.8
  beta: 3.0
# CORL configs/offline/iql/pen/cloned_v1.yaml
D4RL/pen/cloned-v2: *iql_corl_adroit
# CORL configs/offline/iql/pen/expert_v1.yaml
D4RL/pen/expert-v2: *iql_corl_adroit
# CORL configs/offline/iql/door/human_v1.yaml
D4RL/door/human-v2: *iql_corl_adroit
# CORL configs/offline/iql/door/cloned_v1.yaml
D4RL/door/cloned-v2: *iql_corl_adroit
# CORL configs/offline/iql/door/expert_v1.yaml
D4RL/door/expert-v2: *iql_corl_adroit
# CORL configs/offline/iql/hammer/human_v1.yaml
D4RL/hammer/human-v2: *iql_corl_adroit
# CORL configs/offline/iql/hammer/cloned_v1.yaml
D4RL/hammer/cloned-v2: *iql_corl_adroit
# CORL configs/offline/iql/hammer/expert_v1.yaml
D4RL/hammer/expert-v2: *iql_corl_adroit
# CORL configs/offline/iql/relocate/human_v1.yaml
D4RL/relocate/human-v2: *iql_corl_adroit
# CORL configs/offline/iql/relocate/cloned_v1.yaml
D4RL/relocate/cloned-v2: *iql_corl_adroit
# CORL configs/offline/iql/relocate/expert_v1.yaml
D4RL/relocate/expert-v2: *iql_corl_adroit
