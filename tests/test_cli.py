import json
import os

import numpy as np
import pytest
import yaml
from torch import nn

from sb3_offline.cli import main
from sb3_offline.hyperparams import load_hyperparams
from sb3_offline.hyperparams.safe_eval import parse_kwargs
from sb3_offline.iql import IQL


def test_train_end_to_end(tmp_path, pendulum_small, capsys):
    rc = main(
        [
            "train",
            "--algo",
            "iql",
            "--dataset",
            pendulum_small.id,
            "--env",
            "Pendulum-v1",
            "--offline-steps",
            "30",
            "--online-steps",
            "20",
            "--eval-freq",
            "25",
            "--eval-episodes",
            "1",
            "-f",
            str(tmp_path),
            "--seed",
            "1",
            "--no-progress",
            "-params",
            "batch_size:32",
            "policy_kwargs:dict(net_arch=[16])",
        ]
    )
    assert rc == 0
    run = tmp_path / "iql" / "tests-pendulum-random-v0_1"
    assert sorted(p for p in os.listdir(run) if not p.startswith("IQL_")) == [
        "config.yml",
        "evaluations.npz",
        "result.json",
        "tests-pendulum-random-v0.zip",
    ]
    assert any(f.startswith("events.out.tfevents") for f in os.listdir(run / "IQL_1"))
    evaluations = np.load(run / "evaluations.npz")
    assert evaluations["timesteps"].tolist() == [25, 50] and evaluations["results"].shape == (2, 1)
    config = yaml.safe_load(open(run / "config.yml"))
    assert config["hyperparams_key"] == "Pendulum-v1" and config["hyperparams"]["offline_steps"] == 30
    result = json.load(open(run / "result.json"))
    assert result["timesteps"] == 50 and result["normalized_score"] is not None
    out = capsys.readouterr().out
    assert "normalized score" in out and str(run) in out

    # evaluate the saved model, then a second run gets the next folder number
    assert main(["evaluate", "--algo", "iql", "--model", str(run / "tests-pendulum-random-v0.zip"), "--n-episodes", "1"]) == 0
    assert "normalized_score" in json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    main(
        [
            "train",
            "--algo",
            "iql",
            "--dataset",
            pendulum_small.id,
            "--offline-steps",
            "5",
            "--online-steps",
            "0",
            "--eval-freq",
            "100",
            "--eval-episodes",
            "1",
            "-f",
            str(tmp_path),
            "--no-progress",
        ]
    )
    assert (tmp_path / "iql" / "tests-pendulum-random-v0_2" / "config.yml").exists()


def test_collect_command(minari_root, capsys):
    assert main(["collect", "--dataset-id", "tests/cli/random-v0", "--env", "ToyWalk-v0", "--n-episodes", "3"]) == 0
    assert "3 episodes" in capsys.readouterr().out
    with pytest.raises(FileExistsError):
        main(["collect", "--dataset-id", "tests/cli/random-v0", "--env", "ToyWalk-v0", "--n-episodes", "3"])


def test_hyperparams_lookup_order(tmp_path):
    conf = tmp_path / "h.yml"
    conf.write_text(yaml.safe_dump({"default": {"beta": 1.0}, "Pendulum-v1": {"beta": 2.0}, "some/data-v0": {"beta": 3.0}}))
    assert load_hyperparams(IQL, "iql", "some/data-v0", "Pendulum-v1", str(conf))[1]["beta"] == 3.0
    assert load_hyperparams(IQL, "iql", "other/data-v0", "Pendulum-v1", str(conf))[1]["beta"] == 2.0
    assert load_hyperparams(IQL, "iql", "other/data-v0", "Hopper-v5", str(conf))[1]["beta"] == 1.0
    key, params, special = load_hyperparams(IQL, "iql", "sb3-offline/pendulum/medium-v0", None)
    assert key == "sb3-offline/pendulum/medium-v0" and params["offline_steps"] == 20000
    assert params["policy_kwargs"] == {"net_arch": [256, 256]} and special["policy"] == "MlpPolicy"


def test_unknown_hyperparameter_key_is_an_error(tmp_path):
    conf = tmp_path / "h.yml"
    conf.write_text(yaml.safe_dump({"default": {"betta": 1.0}}))
    with pytest.raises(ValueError, match=r"unknown hyperparameter\(s\) betta.*Valid keys:.*beta"):
        load_hyperparams(IQL, "iql", None, None, str(conf))


def test_policy_kwargs_are_parsed_safely():
    assert parse_kwargs("dict(net_arch=[64, 64], activation_fn=nn.Tanh, log_std_min=-5)") == {
        "net_arch": [64, 64],
        "activation_fn": nn.Tanh,
        "log_std_min": -5,
    }
    assert parse_kwargs("{'activation_fn': th.nn.ReLU}") == {"activation_fn": nn.ReLU}
    for bad in ("__import__('os').system('echo hi')", "dict(x=open('f'))", "dict(a=os.sep)", "[1, 2]"):
        with pytest.raises(ValueError):
            parse_kwargs(bad)


@pytest.mark.parametrize("algo", ["edac", "sacn"])
def test_edac_and_sacn_hyperparams(algo):
    from sb3_offline.cli import algo_class

    cls = algo_class(algo)
    _, params, _ = load_hyperparams(cls, algo, "mujoco/hopper/medium-v0", None)
    assert params["n_critics"] == (50 if algo == "edac" else 500)
    _, params, _ = load_hyperparams(cls, algo, "mujoco/halfcheetah/medium-expert-v0", None)
    assert params["eta"] == (5.0 if algo == "edac" else 0.0) and params["n_critics"] == 10
    _, params, _ = load_hyperparams(cls, algo, "sb3-offline/halfcheetah/medium-v0", None)
    assert params["policy_kwargs"] == {"net_arch": [256, 256, 256]}


def test_train_edac_from_the_cli(tmp_path, pendulum_small):
    rc = main(
        [
            "train",
            "--algo",
            "edac",
            "--dataset",
            pendulum_small.id,
            "--offline-steps",
            "20",
            "--eval-freq",
            "10",
            "--eval-episodes",
            "1",
            "-f",
            str(tmp_path),
            "--no-progress",
        ]
    )
    assert rc == 0
    run = tmp_path / "edac" / "tests-pendulum-random-v0_1"
    assert np.load(run / "evaluations.npz")["timesteps"].tolist() == [10, 20]
    assert yaml.safe_load(open(run / "config.yml"))["hyperparams"]["n_critics"] == 10


def test_cql_and_calql_hyperparams():
    from sb3_offline.cli import algo_class

    for algo in ("cql", "calql"):
        cls = algo_class(algo)
        _, params, _ = load_hyperparams(cls, algo, "mujoco/hopper/medium-v0", None)
        assert params["cql_alpha"] == 10.0 and params["n_actions"] == 10
        assert params["policy_kwargs"] == {"net_arch": [256, 256, 256]}
        _, params, _ = load_hyperparams(cls, algo, "sb3-offline/pendulum/medium-replay-v0", None)
        assert params["cql_alpha"] == 5.0 and params["n_actions"] == 4  # the seed study's values
    _, params, _ = load_hyperparams(algo_class("calql"), "calql", "default", None)
    assert params["mixing_ratio"] == 0.5 and params["online_steps"] == 1_000_000


def test_afu_hyperparams_every_entry_is_valid(pendulum_small):
    from sb3_offline.cli import algo_class
    from sb3_offline.hyperparams import HYPERPARAMS_DIR, read_yaml

    cls = algo_class("afu")
    entries = read_yaml(f"{HYPERPARAMS_DIR}/afu.yml")
    for key in entries:
        _, params, _ = load_hyperparams(cls, "afu", key, None)
        params.pop("policy_kwargs")
        cls("MlpPolicy", "Pendulum-v1", **params, _init_setup_model=False)  # every value is accepted
    _, params, _ = load_hyperparams(cls, "afu", "sb3-offline/pendulum/medium-v0", None)
    assert params["bc_coef"] == 1.0 and "bc_coef_online" not in params  # BC offline only: plain AFU once online
    _, params, _ = load_hyperparams(cls, "afu", "sb3-offline/pendulum/random-v0", None)
    assert "bc_coef" not in params and params["normalize_observations"] is True
    _, params, _ = load_hyperparams(cls, "afu", "Pendulum-v1", None)
    assert params["learning_starts"] == 10_000 and "bc_coef" not in params


def test_train_calql_offline_to_online_from_the_cli(tmp_path, pendulum_small):
    args = ["train", "--algo", "calql", "--dataset", pendulum_small.id, "--env", "Pendulum-v1", "--offline-steps", "20",
            "--online-steps", "20", "--eval-freq", "20", "--eval-episodes", "1", "-f", str(tmp_path), "--no-progress",
            "-params", "n_actions:2", "policy_kwargs:dict(net_arch=[32])"]  # fmt: skip
    assert main(args) == 0
    run = tmp_path / "calql" / "tests-pendulum-random-v0_1"
    assert np.load(run / "evaluations.npz")["timesteps"].tolist() == [20, 40]
    config = yaml.safe_load(open(run / "config.yml"))["hyperparams"]
    assert config["mixing_ratio"] == 0.5 and config["n_actions"] == 2


def test_train_afu_online_only_from_the_cli(tmp_path):
    args = ["train", "--algo", "afu", "--env", "Pendulum-v1", "--online-steps", "60", "--eval-freq", "30",
            "--eval-episodes", "1", "-f", str(tmp_path), "--no-progress", "-params", "learning_starts:30",
            "policy_kwargs:dict(net_arch=[32])"]  # fmt: skip
    assert main(args) == 0
    run = tmp_path / "afu" / "Pendulum-v1_1"
    assert np.load(run / "evaluations.npz")["timesteps"].tolist() == [30, 60]
    config = yaml.safe_load(open(run / "config.yml"))
    assert config["hyperparams_key"] == "Pendulum-v1" and config["dataset"] is None
    with pytest.raises(SystemExit, match="--env"):
        main(["train", "--algo", "afu", "-f", str(tmp_path)])
