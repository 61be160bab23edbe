# Cal-QL hyperparameters (Nakamoto et al., 2023; the authors' code; CORL), RL-Zoo style: by dataset id, then
# env id, then `default`. CQL with the policy actions' Q floored at the MC return; offline 1M then online 1M steps,
# half of every online batch from the dataset.

default: &calql_defaults
  policy: MlpPolicy
  offline_steps: 1000000
  online_steps: 1000000
  mixing_ratio: 0.5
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
sb3-offline/halfcheetah/medium-v0: &calql_sb3_halfcheetah
  <<: *calql_defaults
sb3-offline/halfcheetah/medium-replay-v0: *calql_sb3_halfcheetah
sb3-offline/halfcheetah/medium-expert-v0: *calql_sb3_halfcheetah

# The seed study's environments and values (alpha 5, n 4), at the scale of this project's Pendulum recipes.
# PyTorch's layer init and log-std head here, not the references' (orthogonal init, log-std offset): with one
# reference default changed at a time, 3 seeds each, only that change separates from the unchanged Cal-QL, in both
# the final IQM (-257.6 [-287.9, -220.1] against -406.6 [-485.7, -305.9]) and the regret (3302 [2695, 4445] against
# 4857 [4702, 6037]); no max target backup (-328.6 [-445.9, -195.5], 5525 [5041, 6886]) and rows at once (-393.2
# [-478.6, -258.4], 4611 [4611, 6351]) do not. The results page's calql-defaults-pendulum table gives them
# (`sb3-offline report results -o docs/results.md`) from the run of
#   sb3-offline experiment offline-to-online --datasets sb3-offline/pendulum/medium-replay-v0 --algos calql \
#     --seeds 3 --no-study-hyperparams --ablate no-max-backup=calql.max_target_backup:False \
#     "torch-init=calql.policy_kwargs:dict(net_arch=[256, 256], orthogonal_init=False, log_std_offset=None)" \
#     "rows-at-once=calql.replay_buffer_kwargs:dict(complete_episodes=False)" --jobs 1 \
#     -f results/calql-defaults-pendulum
# This entry gives what that run's torch-init setting trained; its other finished cells read the entry before this
# one (`git show 281c707:sb3_offline/hyperparams/calql.yml`), so that command, run again, refuses them: their model
# arguments are no longer the entry's. The two changes went together; the study does not tell them apart. With 3
# seeds an interval spans the seeds' finals: each of its 3 ends above each of the unchanged Cal-QL's 3.
sb3-offline/pendulum/medium-v0: &calql_pendulum
  <<: *calql_defaults
  cql_alpha: 5.0
  n_actions: 4
  offline_steps: 20000
  online_steps: 10000
  normalize_observations: true
  policy_kwargs: "dict(net_arch=[256, 256], orthogonal_init=False, log_std_offset=None)"
sb3-offline/pendulum/medium-replay-v0: *calql_pendulum
sb3-offline/pendulum/medium-expert-v0: *calql_pendulum
sb3-offline/pendulum/expert-v0: *calql_pendulum
sb3-offline/pendulum/random-v0: *calql_pendulum
Pendulum-v1: *calql_pendulum
# This project's MountainCar recipes: the Pendulum entry's values at 10k offline + 10k online steps, a budget this
# CPU affords for the defaults ablation (about 0.7 core-hours a cell here: `sb3-offline experiment offline-to-online
# --datasets sb3-offline/mountaincar-continuous/medium-v0 --algos calql --no-study-hyperparams --plan`).
# The references' defaults stay here: with one of them changed at a time, 3 seeds each, no setting's final IQM nor
# regret interval separates from the unchanged Cal-QL's (final 20.7 [4.3, 48.6]; no max target backup 40.9 [10.2,
# 64.6], PyTorch's init and log-std -6.0 [-22.2, 8.3], rows at once 15.5 [7.2, 26.9]), as the results page's
# calql-defaults-mountaincar table gives them (`sb3-offline report results -o docs/results.md`) from the run of
#   sb3-offline experiment offline-to-online --datasets sb3-offline/mountaincar-continuous/medium-v0 --algos calql \
#     --seeds 3 --no-study-hyperparams --ablate no-max-backup=calql.max_target_backup:False \
#     "torch-init=calql.policy_kwargs:dict(net_arch=[256, 256], orthogonal_init=False, log_std_offset=None)" \
#     "rows-at-once=calql.replay_buffer_kwargs:dict(complete_episodes=False)" --jobs 1 \
#     -f results/calql-defaults-mountaincar
sb3-offline/mountaincar-continuous/medium-v0: &calql_mountaincar
  <<: *calql_pendulum
  offline_steps: 10000
  online_steps: 10000
  policy_kwargs: "dict(net_arch=[256, 256])"
sb3-offline/mountaincar-continuous/medium-replay-v0: *calql_mountaincar
# The seed study's other environments, by env id and budget (200k offline steps,
# Cal-QL then 200k online); datasets of your own, e.g. from SAC or AFU evaluation episodes.
LunarLanderContinuous-v3: &calql_seed_study
  <<: *calql_pendulum
  offline_steps: 200000
  online_steps: 200000
  policy_kwargs: "dict(net_arch=[256, 256])"
MountainCarContinuous-v0: *calql_seed_study

# ---------------------------------------------------------------------------------------------------------------------
# D4RL datasets, keyed by Minari dataset ids. CORL (github.com/tinkoff-ai/CORL) key -> ours: cql_alpha_online ->
# cql_alpha_online, cql_n_actions -> n_actions, cql_temp -> cql_temperature, cql_lagrange -> lagrange,
# cql_target_action_gap -> target_action_gap, cql_max_target_backup -> max_target_backup, policy_lr ->
# actor_learning_rate, qf_lr -> learning_rate, soft_target_update_rate -> tau, discount -> gamma, normalize ->
# normalize_observations, is_sparse_reward true -> sparse_reward 0.0 (AntMaze's failure reward, in env units),
# offline_iterations / online_iterations -> offline_steps / online_steps, q_n_hidden_layers -> policy_kwargs net_arch qf
# (CORL's actor has 3 hidden layers of 256). orthogonal_init true is CQLPolicy's default; our output layers use the
# Cal-QL authors' gain 1e-2, CORL's sqrt(2). bc_steps 0, alpha_multiplier 1.0, target_update_period 1,
# cql_importance_sample true and use_automatic_entropy_tuning true (every CORL Cal-QL file) are this package's
# behaviour: no key.

# Locomotion (Minari mujoco/<env>/<kind>-v0). CORL has no locomotion Cal-QL config (configs/finetune/cal_ql/ covers
# AntMaze and Adroit only). These entries take CORL's offline CQL locomotion settings for what Cal-QL shares with CQL
# (configs/offline/cql/<env>/<kind>_v2.yaml: policy_lr 3e-5 -> actor_learning_rate, normalize true), which is also
# the policy_lr default of CORL's algorithms/finetune/cal_ql.py, and this file's Cal-QL defaults for the rest
# (cql_alpha 10, 10 actions, 3x256, max target backup, 1M offline then 1M online steps, mixing_ratio 0.5).
mujoco/halfcheetah/medium-v0: &calql_mujoco
  <<: *calql_defaults
  actor_learning_rate: 3.0e-5
  normalize_observations: true
mujoco/halfcheetah/medium-replay-v0: *calql_mujoco
mujoco/halfcheetah/medium-expert-v0: *calql_mujoco
mujoco/hopper/medium-v0: *calql_mujoco
mujoco/hopper/medium-replay-v0: *calql_mujoco
mujoco/hopper/medium-expert-v0: *calql_mujoco
mujoco/walker2d/medium-v0: *calql_mujoco
mujoco/walker2d/medium-replay-v0: *calql_mujoco
mujoco/walker2d/medium-expert-v0: *calql_mujoco

# AntMaze (Minari D4RL/antmaze/<maze>-v1). These datasets have dict observations (observation, achieved_goal,
# desired_goal), flattened as observation then desired_goal (docs/guide/published.md); the env needs gymnasium-robotics.
# CORL configs/finetune/cal_ql/antmaze/umaze_v2.yaml (and, with the same values, umaze_diverse_v2.yaml,
# medium_play_v2.yaml, medium_diverse_v2.yaml, large_play_v2.yaml, large_diverse_v2.yaml): cql_alpha 5.0,
# cql_alpha_online 5.0, cql_lagrange true, cql_target_action_gap 0.8, cql_max_target_backup true,
# cql_clip_diff_min -200, policy_lr 1e-4, qf_lr 3e-4, q_n_hidden_layers 5, normalize false, reward_scale 10.0,
# reward_bias -5.0, is_sparse_reward true, mixing_ratio 0.5, 1M offline + 1M online iterations, batch_size 256.
# CORL's normalize_reward true only makes its modify_reward run: that rescales locomotion returns only, then applies
# reward * reward_scale + reward_bias, which is what reward_scale / reward_bias do here (so no normalize_reward).
D4RL/antmaze/umaze-v1: &calql_corl_antmaze
  <<: *calql_defaults
  offline_steps: 1000000
  online_steps: 1000000
  mixing_ratio: 0.5
  cql_alpha: 5.0
  cql_alpha_online: 5.0
  n_actions: 10
  cql_temperature: 1.0
  lagrange: true
  target_action_gap: 0.8
  max_target_backup: true
  backup_entropy: false
  cql_clip_diff_min: -200.0
  learning_rate: 3.0e-4
  actor_learning_rate: 1.0e-4
  batch_size: 256
  gamma: 0.99
  tau: 0.005
  normalize_observations: false
  reward_scale: 10.0
  reward_bias: -5.0
  sparse_reward: 0.0
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256, 256], qf=[256, 256, 256, 256, 256]))"
# CORL configs/finetune/cal_ql/antmaze/umaze_diverse_v2.yaml
D4RL/antmaze/umaze-diverse-v1: *calql_corl_antmaze
# CORL configs/finetune/cal_ql/antmaze/medium_play_v2.yaml
D4RL/antmaze/medium-play-v1: *calql_corl_antmaze
# CORL configs/finetune/cal_ql/antmaze/medium_diverse_v2.yaml
D4RL/antmaze/medium-diverse-v1: *calql_corl_antmaze
# CORL configs/finetune/cal_ql/antmaze/large_play_v2.yaml
D4RL/antmaze/large-play-v1: *calql_corl_antmaze
# CORL configs/finetune/cal_ql/antmaze/large_diverse_v2.yaml
D4RL/antmaze/large-diverse-v1: *calql_corl_antmaze

# Adroit (Minari D4RL/<task>/cloned-v2; CORL's files are the D4RL v1 datasets, and configs/finetune/cal_ql/ has
# cloned only). CORL configs/finetune/cal_ql/pen/cloned_v1.yaml (and, with the same values, door/cloned_v1.yaml,
# hammer/cloned_v1.yaml, relocate/cloned_v1.yaml): cql_alpha 1.0, cql_alpha_online 1.0, cql_lagrange false,
# q_n_hidden_layers 3, normalize false, normalize_reward false, reward_scale 1.0, reward_bias 0.0,
# is_sparse_reward false (no sparse_reward), and cql_clip_diff_min -200, cql_max_target_backup true, policy_lr 1e-4,
# mixing_ratio 0.5, 1M offline + 1M online iterations as on AntMaze. cql_target_action_gap 0.8 only acts with
# cql_lagrange, so it is left out.
D4RL/pen/cloned-v2: &calql_corl_adroit
  <<: *calql_defaults
  offline_steps: 1000000
  online_steps: 1000000
  mixing_ratio: 0.5
  cql_alpha: 1.0
  cql_alpha_online: 1.0
  n_actions: 10
  cql_temperature: 1.0
  lagrange: false
  max_target_backup: true
  backup_entropy: false
  cql_clip_diff_min: -200.0
  learning_rate: 3.0e-4
  actor_learning_rate: 1.0e-4
  batch_size: 256
  gamma: 0.99
  tau: 0.005
  normalize_observations: false
  normalize_reward: false
  policy_kwargs: "dict(net_arch=[256, 256, 256])"
# CORL configs/finetune/cal_ql/door/cloned_v1.yaml
D4RL/door/cloned-v2: *calql_corl_adroit
# CORL configs/finetune/cal_ql/hammer/cloned_v1.yaml
D4RL/hammer/cloned-v2: *calql_corl_adroit
# CORL configs/finetune/cal_ql/relocate/cloned_v1.yaml
D4RL/relocate/cloned-v2: *calql_corl_adroit
