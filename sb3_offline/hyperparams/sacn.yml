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

# This project's recipes (HalfCheetah as the paper's halfcheetah rows).
sb3-offline/halfcheetah/medium-v0: &sacn_hc
  <<: *sacn_defaults
sb3-offline/halfcheetah/medium-replay-v0: *sacn_hc
sb3-offline/halfcheetah/expert-v0: *sacn_hc
sb3-offline/halfcheetah/medium-expert-v0: *sacn_hc

sb3-offline/pendulum/medium-v0: &sacn_pendulum
  <<: *sacn_defaults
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

# ---------------------------------------------------------------------------------------------------------------------
# D4RL datasets, CORL's per-dataset settings (github.com/tinkoff-ai/CORL, configs/offline/sac_n/<env>/<kind>_v2.yaml,
# Adroit <task>/<kind>_v1.yaml), keyed by Minari dataset ids. CORL key -> ours: num_critics -> n_critics,
# actor_learning_rate / critic_learning_rate -> learning_rate (alpha_learning_rate, equal to them, is not a key
# here), num_epochs * num_updates_on_epoch -> offline_steps. Every CORL SAC-N config below has num_epochs 3000 x
# num_updates_on_epoch 1000 = 3M steps, batch_size 256, gamma 0.99, tau 0.005, all learning rates 3e-4, hidden_dim
# 256 (3 hidden layers in actor and critics) and normalize_reward false; SAC-N has no eta (0 here).
# CORL's EDAC does not normalize observations; set true (the class default with a dataset) to normalize.
# (CORL's SAC-N, algorithms/offline/sac_n.py, does not either.)
# Locomotion: Minari mujoco/<env>/<kind>-v0 (CORL has no SAC-N expert config).
# CORL configs/offline/sac_n/halfcheetah/medium_v2.yaml (and, with the same values, halfcheetah/medium_replay_v2.yaml,
# halfcheetah/medium_expert_v2.yaml): num_critics 10.
mujoco/halfcheetah/medium-v0: &sacn_corl
  <<: *sacn_defaults
  offline_steps: 3000000
  n_critics: 10
  eta: 0.0
  learning_rate: 3.0e-4
  batch_size: 256
  gamma: 0.99
  tau: 0.005
  normalize_reward: false
  normalize_observations: false
  policy_kwargs: "dict(net_arch=[256, 256, 256])"
# CORL configs/offline/sac_n/halfcheetah/medium_replay_v2.yaml
mujoco/halfcheetah/medium-replay-v0: *sacn_corl
# CORL configs/offline/sac_n/halfcheetah/medium_expert_v2.yaml
mujoco/halfcheetah/medium-expert-v0: *sacn_corl
# CORL configs/offline/sac_n/hopper/medium_v2.yaml: num_critics 500.
mujoco/hopper/medium-v0:
  <<: *sacn_corl
  n_critics: 500
# CORL configs/offline/sac_n/hopper/medium_replay_v2.yaml (and, with the same values, hopper/medium_expert_v2.yaml):
# num_critics 200.
mujoco/hopper/medium-replay-v0: &sacn_corl_hopper200
  <<: *sacn_corl
  n_critics: 200
# CORL configs/offline/sac_n/hopper/medium_expert_v2.yaml
mujoco/hopper/medium-expert-v0: *sacn_corl_hopper200
# CORL configs/offline/sac_n/walker2d/medium_v2.yaml (and, with the same values, walker2d/medium_replay_v2.yaml,
# walker2d/medium_expert_v2.yaml): num_critics 20.
mujoco/walker2d/medium-v0: &sacn_corl_walker
  <<: *sacn_corl
  n_critics: 20
# CORL configs/offline/sac_n/walker2d/medium_replay_v2.yaml
mujoco/walker2d/medium-replay-v0: *sacn_corl_walker
# CORL configs/offline/sac_n/walker2d/medium_expert_v2.yaml
mujoco/walker2d/medium-expert-v0: *sacn_corl_walker

# AntMaze (Minari D4RL/antmaze/<maze>-v1). These datasets have dict observations (observation, achieved_goal,
# desired_goal), flattened as observation then desired_goal (docs/guide/published.md). CORL's SAC-N leaves AntMaze rewards
# as they are (normalize_reward false).
# CORL configs/offline/sac_n/antmaze/umaze_v2.yaml (and, with the same values, umaze_diverse_v2.yaml,
# medium_play_v2.yaml, medium_diverse_v2.yaml, large_play_v2.yaml, large_diverse_v2.yaml): num_critics 25.
D4RL/antmaze/umaze-v1: &sacn_corl_antmaze
  <<: *sacn_corl
  n_critics: 25
# CORL configs/offline/sac_n/antmaze/umaze_diverse_v2.yaml
D4RL/antmaze/umaze-diverse-v1: *sacn_corl_antmaze
# CORL configs/offline/sac_n/antmaze/medium_play_v2.yaml
D4RL/antmaze/medium-play-v1: *sacn_corl_antmaze
# CORL configs/offline/sac_n/antmaze/medium_diverse_v2.yaml
D4RL/antmaze/medium-diverse-v1: *sacn_corl_antmaze
# CORL configs/offline/sac_n/antmaze/large_play_v2.yaml
D4RL/antmaze/large-play-v1: *sacn_corl_antmaze
# CORL configs/offline/sac_n/antmaze/large_diverse_v2.yaml
D4RL/antmaze/large-diverse-v1: *sacn_corl_antmaze

# Adroit (Minari D4RL/<task>/<kind>-v2; CORL's files are the D4RL v1 datasets, <task>/<kind>_v1.yaml).
# CORL configs/offline/sac_n/pen/human_v1.yaml (and, with the same values, every pen, door, hammer and relocate
# human / cloned / expert _v1.yaml): num_critics 100.
D4RL/pen/human-v2: &sacn_corl_adroit
  <<: *sacn_corl
  n_critics: 100
# CORL configs/offline/sac_n/pen/cloned_v1.yaml
D4RL/pen/cloned-v2: *sacn_corl_adroit
# CORL configs/offline/sac_n/pen/expert_v1.yaml
D4RL/pen/expert-v2: *sacn_corl_adroit
# CORL configs/offline/sac_n/door/human_v1.yaml
D4RL/door/human-v2: *sacn_corl_adroit
# CORL configs/offline/sac_n/door/cloned_v1.yaml
D4RL/door/cloned-v2: *sacn_corl_adroit
# CORL configs/offline/sac_n/door/expert_v1.yaml
D4RL/door/expert-v2: *sacn_corl_adroit
# CORL configs/offline/sac_n/hammer/human_v1.yaml
D4RL/hammer/human-v2: *sacn_corl_adroit
# CORL configs/offline/sac_n/hammer/cloned_v1.yaml
D4RL/hammer/cloned-v2: *sacn_corl_adroit
# CORL configs/offline/sac_n/hammer/expert_v1.yaml
D4RL/hammer/expert-v2: *sacn_corl_adroit
# CORL configs/offline/sac_n/relocate/human_v1.yaml
D4RL/relocate/human-v2: *sacn_corl_adroit
# CORL configs/offline/sac_n/relocate/cloned_v1.yaml
D4RL/relocate/cloned-v2: *sacn_corl_adroit
# CORL configs/offline/sac_n/relocate/expert_v1.yaml
D4RL/relocate/expert-v2: *sacn_corl_adroit
