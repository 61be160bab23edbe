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

# This project's HalfCheetah recipes: the default entry's values.
sb3-offline/halfcheetah/medium-v0: &cql_sb3_halfcheetah
  <<: *cql_defaults
sb3-offline/halfcheetah/medium-replay-v0: *cql_sb3_halfcheetah
sb3-offline/halfcheetah/medium-expert-v0: *cql_sb3_halfcheetah

# The seed study's environments and values (alpha 5, n 4), at the scale of this project's Pendulum recipes.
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

# ---------------------------------------------------------------------------------------------------------------------
# D4RL datasets, CORL's per-dataset settings (github.com/tinkoff-ai/CORL, configs/offline/cql/), keyed by Minari
# dataset ids. CORL key -> ours: cql_n_actions -> n_actions, cql_temp -> cql_temperature, cql_lagrange -> lagrange,
# cql_target_action_gap -> target_action_gap, cql_max_target_backup -> max_target_backup, policy_lr ->
# actor_learning_rate, qf_lr -> learning_rate, soft_target_update_rate -> tau, discount -> gamma, normalize ->
# normalize_observations, max_timesteps -> offline_steps, q_n_hidden_layers -> policy_kwargs net_arch qf (CORL's
# actor has 3 hidden layers of 256). Every CORL CQL config below also has batch_size 256, discount 0.99, qf_lr 3e-4,
# soft_target_update_rate 5e-3, cql_n_actions 10, cql_temp 1.0, backup_entropy false, cql_clip_diff_max inf and
# 1M steps, and bc_steps 0, alpha_multiplier 1.0, target_update_period 1, cql_importance_sample true,
# use_automatic_entropy_tuning true (this package's behaviour; no key). orthogonal_init true is CQLPolicy's default;
# our output layers use the Cal-QL authors' gain 1e-2, CORL's sqrt(2). cql_target_action_gap (-1.0 in the
# locomotion and Adroit files) only acts with cql_lagrange, so it is left out where cql_lagrange is false.

# Locomotion (Minari mujoco/<env>/<kind>-v0; Minari publishes medium, expert and simple there, medium-replay and
# medium-expert are D4RL's names). normalize_reward: CORL's locomotion rule, rewards * 1000 / (max - min episode
# return) of the dataset (with reward_scale 1.0 and reward_bias 0.0 in every locomotion file).
# CORL configs/offline/cql/halfcheetah/medium_v2.yaml (and, with the same values, every halfcheetah, hopper and
# walker2d medium / medium_replay / medium_expert / expert _v2.yaml but hopper/medium_v2.yaml): cql_alpha 10.0,
# policy_lr 3e-5, q_n_hidden_layers 3, normalize true, normalize_reward false, cql_lagrange false,
# cql_max_target_backup false, cql_clip_diff_min -inf.
mujoco/halfcheetah/medium-v0: &cql_corl_mujoco
  <<: *cql_defaults
  offline_steps: 1000000
  online_steps: 0
  cql_alpha: 10.0
  n_actions: 10
  cql_temperature: 1.0
  lagrange: false
  max_target_backup: false
  backup_entropy: false
  learning_rate: 3.0e-4
  actor_learning_rate: 3.0e-5
  batch_size: 256
  gamma: 0.99
  tau: 0.005
  normalize_observations: true
  normalize_reward: false
  policy_kwargs: "dict(net_arch=[256, 256, 256])"
# CORL configs/offline/cql/halfcheetah/medium_replay_v2.yaml
mujoco/halfcheetah/medium-replay-v0: *cql_corl_mujoco
# CORL configs/offline/cql/halfcheetah/medium_expert_v2.yaml
mujoco/halfcheetah/medium-expert-v0: *cql_corl_mujoco
# CORL configs/offline/cql/halfcheetah/expert_v2.yaml
mujoco/halfcheetah/expert-v0: *cql_corl_mujoco
# CORL configs/offline/cql/hopper/medium_v2.yaml: normalize_reward true.
mujoco/hopper/medium-v0:
  <<: *cql_corl_mujoco
  normalize_reward: true
# CORL configs/offline/cql/hopper/medium_replay_v2.yaml
mujoco/hopper/medium-replay-v0: *cql_corl_mujoco
# CORL configs/offline/cql/hopper/medium_expert_v2.yaml
mujoco/hopper/medium-expert-v0: *cql_corl_mujoco
# CORL configs/offline/cql/hopper/expert_v2.yaml
mujoco/hopper/expert-v0: *cql_corl_mujoco
# CORL configs/offline/cql/walker2d/medium_v2.yaml
mujoco/walker2d/medium-v0: *cql_corl_mujoco
# CORL configs/offline/cql/walker2d/medium_replay_v2.yaml
mujoco/walker2d/medium-replay-v0: *cql_corl_mujoco
# CORL configs/offline/cql/walker2d/medium_expert_v2.yaml
mujoco/walker2d/medium-expert-v0: *cql_corl_mujoco
# CORL configs/offline/cql/walker2d/expert_v2.yaml
mujoco/walker2d/expert-v0: *cql_corl_mujoco

# AntMaze (Minari D4RL/antmaze/<maze>-v1). These datasets have dict observations (observation, achieved_goal,
# desired_goal), flattened as observation then desired_goal (docs/guide/published.md); the env needs gymnasium-robotics.
# CORL configs/offline/cql/antmaze/umaze_v2.yaml (and, with the same values, umaze_diverse_v2.yaml,
# medium_play_v2.yaml, medium_diverse_v2.yaml, large_play_v2.yaml, large_diverse_v2.yaml): cql_alpha 5.0,
# cql_lagrange true, cql_target_action_gap 0.8, cql_max_target_backup true, cql_clip_diff_min -200, policy_lr 1e-4,
# q_n_hidden_layers 5, normalize false, reward_scale 10.0, reward_bias -5.0. CORL's normalize_reward true only makes
# its modify_reward run: that rescales locomotion returns only, then applies reward * reward_scale + reward_bias,
# which is what reward_scale / reward_bias do here (so no normalize_reward). configs/finetune/cql/antmaze/<maze>_v2.yaml
# has the same values plus cql_alpha_online 5.0 and online_iterations 1000000.
D4RL/antmaze/umaze-v1: &cql_corl_antmaze
  <<: *cql_corl_mujoco
  cql_alpha: 5.0
  lagrange: true
  target_action_gap: 0.8
  max_target_backup: true
  cql_clip_diff_min: -200.0
  actor_learning_rate: 1.0e-4
  normalize_observations: false
  reward_scale: 10.0
  reward_bias: -5.0
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256, 256], qf=[256, 256, 256, 256, 256]))"
# CORL configs/offline/cql/antmaze/umaze_diverse_v2.yaml
D4RL/antmaze/umaze-diverse-v1: *cql_corl_antmaze
# CORL configs/offline/cql/antmaze/medium_play_v2.yaml
D4RL/antmaze/medium-play-v1: *cql_corl_antmaze
# CORL configs/offline/cql/antmaze/medium_diverse_v2.yaml
D4RL/antmaze/medium-diverse-v1: *cql_corl_antmaze
# CORL configs/offline/cql/antmaze/large_play_v2.yaml
D4RL/antmaze/large-play-v1: *cql_corl_antmaze
# CORL configs/offline/cql/antmaze/large_diverse_v2.yaml
D4RL/antmaze/large-diverse-v1: *cql_corl_antmaze

# Adroit (Minari D4RL/<task>/<kind>-v2; CORL's files are the D4RL v1 datasets, <task>/<kind>_v1.yaml).
# CORL configs/offline/cql/pen/human_v1.yaml (and, with the same values, every pen, door, hammer and relocate
# human / cloned / expert _v1.yaml): cql_alpha 1.0, policy_lr 1e-4, q_n_hidden_layers 3, normalize true,
# normalize_reward false, cql_lagrange false, cql_max_target_backup false, cql_clip_diff_min -inf.
# configs/finetune/cql/<task>/cloned_v1.yaml differs: cql_clip_diff_min -200, cql_max_target_backup true,
# normalize false, cql_alpha_online 1.0 and online_iterations 1000000.
D4RL/pen/human-v2: &cql_corl_adroit
  <<: *cql_corl_mujoco
  cql_alpha: 1.0
  actor_learning_rate: 1.0e-4
# CORL configs/offline/cql/pen/cloned_v1.yaml
D4RL/pen/cloned-v2: *cql_corl_adroit
# CORL configs/offline/cql/pen/expert_v1.yaml
D4RL/pen/expert-v2: *cql_corl_adroit
# CORL configs/offline/cql/door/human_v1.yaml
D4RL/door/human-v2: *cql_corl_adroit
# CORL configs/offline/cql/door/cloned_v1.yaml
D4RL/door/cloned-v2: *cql_corl_adroit
# CORL configs/offline/cql/door/expert_v1.yaml
D4RL/door/expert-v2: *cql_corl_adroit
# CORL configs/offline/cql/hammer/human_v1.yaml
D4RL/hammer/human-v2: *cql_corl_adroit
# CORL configs/offline/cql/hammer/cloned_v1.yaml
D4RL/hammer/cloned-v2: *cql_corl_adroit
# CORL configs/offline/cql/hammer/expert_v1.yaml
D4RL/hammer/expert-v2: *cql_corl_adroit
# CORL configs/offline/cql/relocate/human_v1.yaml
D4RL/relocate/human-v2: *cql_corl_adroit
# CORL configs/offline/cql/relocate/cloned_v1.yaml
D4RL/relocate/cloned-v2: *cql_corl_adroit
# CORL configs/offline/cql/relocate/expert_v1.yaml
D4RL/relocate/expert-v2: *cql_corl_adroit
