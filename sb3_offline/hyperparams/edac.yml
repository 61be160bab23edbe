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

# This project's recipes (HalfCheetah as the paper's halfcheetah rows).
sb3-offline/halfcheetah/medium-v0: &edac_hc
  <<: *edac_defaults
sb3-offline/halfcheetah/medium-replay-v0: *edac_hc
sb3-offline/halfcheetah/expert-v0: *edac_hc
sb3-offline/halfcheetah/medium-expert-v0:
  <<: *edac_defaults
  eta: 5.0

# Small datasets, budgets that fit 2 CPU cores.
sb3-offline/pendulum/medium-v0: &edac_pendulum
  <<: *edac_defaults
  # With one action dimension the normalized action gradients are +-1, so the diversity term only pushes the critics'
  # slopes to opposite signs.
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

# ---------------------------------------------------------------------------------------------------------------------
# D4RL datasets, CORL's per-dataset settings (github.com/tinkoff-ai/CORL, configs/offline/edac/<env>/<kind>_v2.yaml,
# Adroit <task>/<kind>_v1.yaml), keyed by Minari dataset ids. CORL key -> ours: num_critics -> n_critics, eta -> eta,
# actor_learning_rate / critic_learning_rate -> learning_rate (alpha_learning_rate, equal to them, is not a key
# here), num_epochs * num_updates_on_epoch -> offline_steps. Every CORL EDAC config below has num_epochs 3000 x
# num_updates_on_epoch 1000 = 3M steps, batch_size 256, gamma 0.99, tau 0.005, all learning rates 3e-4, hidden_dim
# 256 (3 hidden layers in actor and critics) and normalize_reward false.
# CORL's EDAC does not normalize observations; set true (the class default with a dataset) to normalize.
# Locomotion: Minari mujoco/<env>/<kind>-v0 (CORL has no EDAC expert config).
# CORL configs/offline/edac/halfcheetah/medium_v2.yaml: num_critics 10, eta 1.0.
mujoco/halfcheetah/medium-v0: &edac_corl
  <<: *edac_defaults
  offline_steps: 3000000
  n_critics: 10
  eta: 1.0
  learning_rate: 3.0e-4
  batch_size: 256
  gamma: 0.99
  tau: 0.005
  normalize_reward: false
  normalize_observations: false
  policy_kwargs: "dict(net_arch=[256, 256, 256])"
# CORL configs/offline/edac/halfcheetah/medium_replay_v2.yaml: num_critics 10, eta 1.0.
mujoco/halfcheetah/medium-replay-v0: *edac_corl
# CORL configs/offline/edac/halfcheetah/medium_expert_v2.yaml: num_critics 10, eta 5.0.
mujoco/halfcheetah/medium-expert-v0: &edac_corl_eta5
  <<: *edac_corl
  eta: 5.0
# CORL configs/offline/edac/hopper/medium_v2.yaml (and, with the same values, hopper/medium_replay_v2.yaml,
# hopper/medium_expert_v2.yaml): num_critics 50, eta 1.0.
mujoco/hopper/medium-v0: &edac_corl_hopper
  <<: *edac_corl
  n_critics: 50
# CORL configs/offline/edac/hopper/medium_replay_v2.yaml
mujoco/hopper/medium-replay-v0: *edac_corl_hopper
# CORL configs/offline/edac/hopper/medium_expert_v2.yaml
mujoco/hopper/medium-expert-v0: *edac_corl_hopper
# CORL configs/offline/edac/walker2d/medium_v2.yaml: num_critics 10, eta 1.0.
mujoco/walker2d/medium-v0: *edac_corl
# CORL configs/offline/edac/walker2d/medium_replay_v2.yaml: num_critics 10, eta 1.0.
mujoco/walker2d/medium-replay-v0: *edac_corl
# CORL configs/offline/edac/walker2d/medium_expert_v2.yaml: num_critics 10, eta 5.0.
mujoco/walker2d/medium-expert-v0: *edac_corl_eta5

# AntMaze (Minari D4RL/antmaze/<maze>-v1). These datasets have dict observations (observation, achieved_goal,
# desired_goal), flattened as observation then desired_goal (docs/guide/published.md). CORL's EDAC leaves AntMaze rewards
# as they are (normalize_reward false).
# CORL configs/offline/edac/antmaze/umaze_v2.yaml (and, with the same values, umaze_diverse_v2.yaml,
# medium_play_v2.yaml, medium_diverse_v2.yaml, large_play_v2.yaml, large_diverse_v2.yaml): num_critics 10, eta 1.0.
D4RL/antmaze/umaze-v1: *edac_corl
# CORL configs/offline/edac/antmaze/umaze_diverse_v2.yaml
D4RL/antmaze/umaze-diverse-v1: *edac_corl
# CORL configs/offline/edac/antmaze/medium_play_v2.yaml
D4RL/antmaze/medium-play-v1: *edac_corl
# CORL configs/offline/edac/antmaze/medium_diverse_v2.yaml
D4RL/antmaze/medium-diverse-v1: *edac_corl
# CORL configs/offline/edac/antmaze/large_play_v2.yaml
D4RL/antmaze/large-play-v1: *edac_corl
# CORL configs/offline/edac/antmaze/large_diverse_v2.yaml
D4RL/antmaze/large-diverse-v1: *edac_corl

# Adroit (Minari D4RL/<task>/<kind>-v2; CORL's files are the D4RL v1 datasets, <task>/<kind>_v1.yaml).
# CORL configs/offline/edac/pen/human_v1.yaml: num_critics 20, eta 1000.0.
D4RL/pen/human-v2:
  <<: *edac_corl
  n_critics: 20
  eta: 1000.0
# CORL configs/offline/edac/pen/cloned_v1.yaml (and, with the same values, pen/expert_v1.yaml): num_critics 20,
# eta 10.0.
D4RL/pen/cloned-v2: &edac_corl_pen
  <<: *edac_corl
  n_critics: 20
  eta: 10.0
# CORL configs/offline/edac/pen/expert_v1.yaml
D4RL/pen/expert-v2: *edac_corl_pen
# CORL configs/offline/edac/door/human_v1.yaml (and, with the same values, every door, hammer and relocate
# human / cloned / expert _v1.yaml): num_critics 50, eta 200.0.
D4RL/door/human-v2: &edac_corl_adroit
  <<: *edac_corl
  n_critics: 50
  eta: 200.0
# CORL configs/offline/edac/door/cloned_v1.yaml
D4RL/door/cloned-v2: *edac_corl_adroit
# CORL configs/offline/edac/door/expert_v1.yaml
D4RL/door/expert-v2: *edac_corl_adroit
# CORL configs/offline/edac/hammer/human_v1.yaml
D4RL/hammer/human-v2: *edac_corl_adroit
# CORL configs/offline/edac/hammer/cloned_v1.yaml
D4RL/hammer/cloned-v2: *edac_corl_adroit
# CORL configs/offline/edac/hammer/expert_v1.yaml
D4RL/hammer/expert-v2: *edac_corl_adroit
# CORL configs/offline/edac/relocate/human_v1.yaml
D4RL/relocate/human-v2: *edac_corl_adroit
# CORL configs/offline/edac/relocate/cloned_v1.yaml
D4RL/relocate/cloned-v2: *edac_corl_adroit
# CORL configs/offline/edac/relocate/expert_v1.yaml
D4RL/relocate/expert-v2: *edac_corl_adroit
