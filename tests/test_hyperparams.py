"""The packaged hyperparameter files: every entry loads and passes the checks, the D4RL entries carry CORL's values,
and no comment states a measured score (scores belong in generated docs, printed by a script with its command)."""

from __future__ import annotations

import math
import os
import re

import pytest
import yaml

from sb3_offline.common.checks import check_hyperparameters
from sb3_offline.hyperparams import HYPERPARAMS_DIR, load_hyperparams
from sb3_offline.registry import DECLARATIONS

CLASSES = {name: a.load() for name, a in DECLARATIONS.items()}  # every algorithm declared
YML_FILES = sorted(name for name in os.listdir(HYPERPARAMS_DIR) if name.endswith(".yml"))


def _table(algo: str) -> dict:
    with open(os.path.join(HYPERPARAMS_DIR, f"{algo}.yml")) as f:
        return yaml.safe_load(f)


ENTRIES = [(name[: -len(".yml")], key) for name in YML_FILES for key in _table(name[: -len(".yml")])]


def test_every_file_has_a_class():
    assert {name[: -len(".yml")] for name in YML_FILES} <= set(CLASSES)
    assert {a.yml_name for a in DECLARATIONS.values()} <= set(YML_FILES)  # and every algorithm has its file
    assert {"iql.yml", "cql.yml", "calql.yml", "edac.yml", "sacn.yml"} <= set(YML_FILES)


@pytest.mark.parametrize("algo, key", ENTRIES, ids=[f"{a}:{k}" for a, k in ENTRIES])
def test_every_entry_loads_and_passes_the_checks(algo, key):
    matched, params, special = load_hyperparams(CLASSES[algo], algo, key, None)
    assert matched == key
    check_hyperparameters(**params, **{k: v for k, v in special.items() if k == "n_timesteps"})
    for name, value in params.items():
        if isinstance(value, str):  # YAML 1.1 reads 3e-4 (no dot in the mantissa) as a string
            with pytest.raises(ValueError):
                float(value)
        if name.endswith("_kwargs") and value is not None:
            assert isinstance(value, dict), name  # parsed from its string


LOCOMOTION = [
    f"mujoco/{env}/{kind}-v0"
    for env in ("halfcheetah", "hopper", "walker2d")
    for kind in ("medium", "medium-replay", "medium-expert")
]
LOCOMOTION_EXPERT = [f"mujoco/{env}/expert-v0" for env in ("halfcheetah", "hopper", "walker2d")]
ANTMAZE = [
    f"D4RL/antmaze/{maze}-v1"
    for maze in ("umaze", "umaze-diverse", "medium-play", "medium-diverse", "large-play", "large-diverse")
]
ADROIT = [f"D4RL/{task}/{kind}-v2" for task in ("pen", "door", "hammer", "relocate") for kind in ("human", "cloned", "expert")]
ADROIT_CLONED = [f"D4RL/{task}/cloned-v2" for task in ("pen", "door", "hammer", "relocate")]
COVERAGE = {
    # CORL has expert configs for IQL and CQL only; Cal-QL's finetune configs cover AntMaze and Adroit cloned.
    "iql": LOCOMOTION + LOCOMOTION_EXPERT + ANTMAZE + ADROIT,
    "cql": LOCOMOTION + LOCOMOTION_EXPERT + ANTMAZE + ADROIT,
    "calql": LOCOMOTION + ANTMAZE + ADROIT_CLONED,
    "edac": LOCOMOTION + ANTMAZE + ADROIT,
    "sacn": LOCOMOTION + ANTMAZE + ADROIT,
}
PROJECT_KEYS = ["sb3-offline/pendulum/medium-v0", "Pendulum-v1", "default"]


@pytest.mark.parametrize("algo", sorted(COVERAGE))
def test_the_d4rl_datasets_have_entries(algo):
    table = _table(algo)
    missing = [key for key in COVERAGE[algo] + PROJECT_KEYS if key not in table]
    assert not missing, f"{algo}.yml has no entry for {missing}"


def _params(algo: str, key: str) -> dict:
    return load_hyperparams(CLASSES[algo], algo, key, None)[1]


def test_iql_values_are_corls():
    # CORL configs/offline/iql/hopper/medium_v2.yaml: normalize_reward true, tau 0.001, iql_deterministic true.
    p = _params("iql", "mujoco/hopper/medium-v0")
    assert p["normalize_reward"] is True and p["tau"] == 0.001
    assert p["policy_kwargs"]["deterministic_actor"] is True
    # CORL configs/offline/iql/hopper/medium_expert_v2.yaml: beta 6.0, iql_tau 0.5.
    p = _params("iql", "mujoco/hopper/medium-expert-v0")
    assert p["beta"] == 6.0 and p["expectile"] == 0.5
    assert not p.get("normalize_reward") and not p["policy_kwargs"].get("deterministic_actor", False)
    # CORL configs/offline/iql/antmaze/umaze_v2.yaml: iql_tau 0.9, beta 10.0, normalize_reward (AntMaze: reward - 1).
    p = _params("iql", "D4RL/antmaze/umaze-v1")
    assert p["expectile"] == 0.9 and p["beta"] == 10.0 and p["reward_bias"] == -1.0
    assert not p.get("normalize_reward")  # CORL's AntMaze rule is the bias, not the locomotion rescaling
    # CORL configs/offline/iql/pen/human_v1.yaml: iql_tau 0.8.
    assert _params("iql", "D4RL/pen/human-v2")["expectile"] == 0.8


def test_cql_and_calql_values_are_corls():
    # CORL configs/finetune/cal_ql/antmaze/medium_play_v2.yaml.
    p = _params("calql", "D4RL/antmaze/medium-play-v1")
    assert p["reward_scale"] == 10.0 and p["reward_bias"] == -5.0 and p["sparse_reward"] == 0.0
    assert p["lagrange"] is True and p["max_target_backup"] is True and p["cql_clip_diff_min"] == -200
    assert p["cql_alpha"] == 5.0 and p["cql_alpha_online"] == 5.0 and p["target_action_gap"] == 0.8
    assert p["normalize_observations"] is False and not p.get("normalize_reward")
    assert p["policy_kwargs"] == {"net_arch": {"pi": [256, 256, 256], "qf": [256, 256, 256, 256, 256]}}
    # CORL configs/finetune/cal_ql/door/cloned_v1.yaml: no sparse reward, cql_alpha 1.0.
    p = _params("calql", "D4RL/door/cloned-v2")
    assert p.get("sparse_reward") is None and p["cql_alpha"] == 1.0 and p["lagrange"] is False
    # CORL configs/offline/cql/halfcheetah/medium_v2.yaml: policy_lr 3e-5, normalize true.
    p = _params("cql", "mujoco/halfcheetah/medium-v0")
    assert p["actor_learning_rate"] == 3e-5 and p["normalize_observations"] is True
    assert p.get("cql_clip_diff_min", -math.inf) == -math.inf and not p.get("lagrange", False)
    # CORL configs/offline/cql/antmaze/large_diverse_v2.yaml: normalize false.
    assert _params("cql", "D4RL/antmaze/large-diverse-v1")["normalize_observations"] is False


def test_calql_takes_pytorch_s_init_on_the_pendulum_recipes_only():
    # The Cal-QL defaults study (results/calql-defaults-*): PyTorch's init and log-std on Pendulum, the references'
    # on MountainCar and the seed study's other envs, which inherit the Pendulum entry's other values.
    torch_init = {"net_arch": [256, 256], "orthogonal_init": False, "log_std_offset": None}
    for key in ("sb3-offline/pendulum/medium-v0", "sb3-offline/pendulum/medium-replay-v0", "Pendulum-v1"):
        assert _params("calql", key)["policy_kwargs"] == torch_init, key
    for key in ("sb3-offline/mountaincar-continuous/medium-v0", "sb3-offline/mountaincar-continuous/medium-replay-v0",
                "LunarLanderContinuous-v3", "MountainCarContinuous-v0"):  # fmt: skip
        p = _params("calql", key)
        assert p["policy_kwargs"] == {"net_arch": [256, 256]} and (p["cql_alpha"], p["n_actions"]) == (5.0, 4), key


def test_edac_and_sacn_values_are_corls():
    # CORL configs/offline/edac/hopper/medium_v2.yaml: num_critics 50; CORL's EDAC does not normalize observations.
    p = _params("edac", "mujoco/hopper/medium-v0")
    assert p["n_critics"] == 50 and p["normalize_observations"] is False
    # CORL configs/offline/edac/pen/human_v1.yaml: num_critics 20, eta 1000.0.
    p = _params("edac", "D4RL/pen/human-v2")
    assert p["n_critics"] == 20 and p["eta"] == 1000.0
    # CORL configs/offline/sac_n/antmaze/umaze_v2.yaml: num_critics 25.
    p = _params("sacn", "D4RL/antmaze/umaze-v1")
    assert p["n_critics"] == 25 and p["eta"] == 0.0 and p["normalize_observations"] is False


# "Measured ..." or "normalized" then a number within two words ("normalized 28.8", "normalized about -40").
SCORE_COMMENT = re.compile(r"\bmeasured\b|\bnormalized\W+(?:[a-z]+\W+){0,2}?[-+~]?\d", re.IGNORECASE)


@pytest.mark.parametrize("name", YML_FILES)
def test_no_comment_states_a_measured_score(name):
    with open(os.path.join(HYPERPARAMS_DIR, name)) as f:
        bad = [
            f"{name}:{number}: {line.strip()}"
            for number, line in enumerate(f, 1)
            if "#" in line and SCORE_COMMENT.search(line.split("#", 1)[1])
        ]
    assert not bad, "scores belong in generated docs:\n" + "\n".join(bad)


def test_the_score_pattern_catches_scores():
    for text in ("Measured (seed 0): 90", "normalized 28.8 / 84.7", "normalized about -40 from 1.5k"):
        assert SCORE_COMMENT.search(text)
    for text in ("rewards * 1000 / (max - min episode return)", "observations normalized (normalize: true)"):
        assert not SCORE_COMMENT.search(text)
