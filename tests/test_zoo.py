"""RL Zoo drives sb3-offline (the ``[zoo]`` extra): its own train loop, ``-optimize`` with an sqlite storage,
``enjoy --load-best``, ``--trained-agent`` continuation, and RL Zoo's ``normalize`` getting sb3-offline's answer."""

from __future__ import annotations

import os

import numpy as np
import pytest
import torch as th
import yaml

pytest.importorskip("rl_zoo3")
optuna = pytest.importorskip("optuna")

from algorithms import cli_params  # noqa: E402

from sb3_offline.registry import DECLARATIONS, algo_class, names  # noqa: E402
from sb3_offline.zoo import register  # noqa: E402
from sb3_offline.zoo.enjoy import main as enjoy  # noqa: E402
from sb3_offline.zoo.train import main as train  # noqa: E402

TINY = names(box=True)  # every algorithm declared, from its declaration (sb3_offline.registry)
DISCRETE = names(discrete=True)


@pytest.fixture(autouse=True)
def one_thread():
    th.set_num_threads(1)


def _train(algo, dataset, folder, *extra, steps=("offline_steps:200", "online_steps:100")):
    if not DECLARATIONS[algo].online:
        steps = tuple(s for s in steps if not s.startswith("online_steps"))
    params = [*cli_params(algo), *steps]
    argv = ["--algo", algo, "--dataset", dataset, "-f", str(folder), "--seed", "3", "--eval-episodes", "1"]
    train([*argv, "--eval-freq", "150", *extra, "-params", *params])


def test_register_adds_every_algorithm_and_sampler():
    import rl_zoo3
    from rl_zoo3.hyperparams_opt import HYPERPARAMS_CONVERTER, HYPERPARAMS_SAMPLER

    added = register()
    assert set(added) == set(TINY) | set(DISCRETE)
    for name, cls in added.items():
        assert rl_zoo3.ALGOS[name] is cls is algo_class(name)
        assert name in HYPERPARAMS_SAMPLER and name in HYPERPARAMS_CONVERTER


@pytest.mark.parametrize("algo", list(TINY))
def test_rl_zoo_s_train_loop_trains_and_saves(algo, pendulum_small, tmp_path):
    _train(algo, pendulum_small.id, tmp_path)
    run = tmp_path / algo / "Pendulum-v1_1"  # RL Zoo's layout: <algo>/<env>_<k>/<env>.zip, best_model.zip, ...
    for name in ("Pendulum-v1.zip", "best_model.zip", "evaluations.npz", "Pendulum-v1/config.yml", "Pendulum-v1/args.yml"):
        assert (run / name).is_file(), name
    total = 300 if DECLARATIONS[algo].online else 200  # 200 offline steps, then 100 online where it goes on
    config = dict(yaml.unsafe_load((run / "Pendulum-v1" / "config.yml").read_text()))
    assert config["dataset"] == pendulum_small.id and config["n_timesteps"] == total and config["offline_steps"] == 200
    evaluations = np.load(run / "evaluations.npz")
    assert evaluations["timesteps"].tolist() == [150, 300][: total // 150]  # one in each phase, on one x-axis
    model = algo_class(algo).load(run / "Pendulum-v1.zip")
    assert model.num_timesteps == total and model.offline_steps_done == 200 and model.dataset == pendulum_small.id


@pytest.mark.parametrize("algo", list(DISCRETE))
def test_rl_zoo_trains_the_discrete_algorithms(algo, cartpole_random, tmp_path):
    """RL Zoo's train loop on a Discrete dataset: offline, then online with the algorithm's exploration."""
    _train(algo, cartpole_random.id, tmp_path)
    run = tmp_path / algo / "CartPole-v1_1"
    total = 300 if DECLARATIONS[algo].online else 200
    evaluations = np.load(run / "evaluations.npz")
    assert evaluations["timesteps"].tolist() == [150, 300][: total // 150]
    model = algo_class(algo).load(run / "CartPole-v1.zip")
    assert model.num_timesteps == total and model.offline_steps_done == 200 and model.dataset == cartpole_random.id
    action, _ = model.predict(np.zeros(4, dtype=np.float32), deterministic=True)
    assert action.shape == () and action in (0, 1)


def test_optimize_searches_a_discrete_algorithm(cartpole_random, tmp_path):
    storage = f"sqlite:///{tmp_path / 'study.db'}"
    argv = ["-optimize", "--n-trials", "2", "--storage", storage, "--study-name", "dcql", "--no-optim-plots"]
    argv += ["--sampler", "random", "--pruner", "none", "-n", "120"]
    _train("discrete_cql", cartpole_random.id, tmp_path, *argv, steps=("offline_steps:80", "online_steps:40"))
    study = optuna.load_study(study_name="dcql", storage=storage)
    complete = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    assert len(complete) == 2
    for trial in complete:
        assert {"cql_alpha", "learning_rate", "batch_size_pow", "target_update_interval", "net_arch"} <= set(trial.params)
        assert np.isfinite(trial.value)


def test_optimize_with_an_sqlite_storage_writes_the_study(pendulum_small, tmp_path):
    storage = f"sqlite:///{tmp_path / 'study.db'}"
    argv = ["-optimize", "--n-trials", "2", "--storage", storage, "--study-name", "iql-test", "--no-optim-plots"]
    argv += ["--sampler", "random", "--pruner", "none", "-n", "120"]
    _train("iql", pendulum_small.id, tmp_path, *argv, steps=("offline_steps:80", "online_steps:40"))
    study = optuna.load_study(study_name="iql-test", storage=storage)
    complete = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    assert len(complete) == 2
    for trial in complete:
        searched = {"expectile", "beta", "learning_rate", "actor_learning_rate", "batch_size_pow", "tau", "net_arch"}
        assert searched <= set(trial.params)
        assert np.isfinite(trial.value)
    reports = [name for name in os.listdir(tmp_path / "iql") if name.startswith("report_Pendulum-v1_2-trials-120")]
    assert any(name.endswith(".csv") for name in reports)


def test_the_converter_rebuilds_a_trial_s_hyperparameters():
    from sb3_offline.zoo.hyperparams_opt import CONVERTERS

    params = {"cql_alpha": 5.0, "mixing_ratio": 0.5, "learning_rate": 1e-4, "batch_size_pow": 7, "tau": 0.005}
    kwargs = CONVERTERS["calql"]({**params, "net_arch": "small"})
    assert kwargs == {**{k: v for k, v in params.items() if k != "batch_size_pow"}, "batch_size": 128,
                      "policy_kwargs": {"net_arch": [64, 64]}}  # fmt: skip
    algo_class("calql")("MlpPolicy", "Pendulum-v1", **kwargs)  # constructor arguments as they are


def test_enjoy_loads_the_best_model(pendulum_small, tmp_path, capsys):
    _train("iql", pendulum_small.id, tmp_path)
    capsys.readouterr()
    enjoy(["--algo", "iql", "--env", "Pendulum-v1", "-f", str(tmp_path), "--load-best", "--no-render", "-n", "400"])
    out = capsys.readouterr().out
    assert "best_model.zip" in out and "Mean reward:" in out and "2 Episodes" in out


def test_a_trained_agent_continues_without_a_second_offline_phase(pendulum_small, tmp_path, capsys):
    _train("iql", pendulum_small.id, tmp_path)
    capsys.readouterr()
    first = tmp_path / "iql" / "Pendulum-v1_1" / "Pendulum-v1.zip"
    _train("iql", pendulum_small.id, tmp_path, "-i", str(first), "-n", "40")
    out = capsys.readouterr().out
    assert "Loading pretrained agent" in out and "Offline phase" not in out
    assert "Online phase from step 200 to 240" in out
    model = algo_class("iql").load(tmp_path / "iql" / "Pendulum-v1_2" / "Pendulum-v1.zip")
    assert model.num_timesteps == 240 and model.offline_steps_done == 200


def test_rl_zoo_s_normalize_gets_sb3_offline_s_answer(pendulum_small, tmp_path):
    with pytest.raises(ValueError, match="VecNormalize.*remove `normalize` from the hyperparameters"):
        _train("iql", pendulum_small.id, tmp_path, steps=("offline_steps:10", "online_steps:0", "normalize:True"))


def test_the_env_and_its_kwargs_come_from_the_dataset(tmp_path):
    import gymnasium as gym

    from sb3_offline.datasets import collect_dataset
    from sb3_offline.zoo.train import prepare_argv

    env = gym.make("Pendulum-v1", g=4.0, max_episode_steps=40)
    collect_dataset("tests/pendulum-g4/random-v0", env, "random", n_steps=200, seed=0)
    argv = prepare_argv(["--algo", "iql", "--dataset", "tests/pendulum-g4/random-v0", "--env-kwargs", "g:5.0"])
    assert "--dataset" not in argv and argv[argv.index("--env") + 1] == "Pendulum-v1"
    # merged under the user's --env-kwargs, for the training env and (RL Zoo reads no yml kwargs there) the eval env
    for option in ("--env-kwargs", "--eval-env-kwargs"):
        i = argv.index(option)
        assert argv[i + 1 : i + 3] == ["g:5.0", "max_episode_steps:40"]
    entry = yaml.safe_load(open(argv[argv.index("-conf") + 1]))["Pendulum-v1"]
    assert entry["dataset"] == "tests/pendulum-g4/random-v0"
    assert entry["n_timesteps"] == entry["offline_steps"] + entry["online_steps"]
    # end to end: the evaluation episodes end at the dataset's step limit, 40 (Pendulum-v1's own: 200)
    train(["--algo", "iql", "--dataset", "tests/pendulum-g4/random-v0", "-f", str(tmp_path), "--eval-freq", "20",
           "--eval-episodes", "1", "-params", "offline_steps:20", "online_steps:0", "batch_size:32"])  # fmt: skip
    assert np.load(tmp_path / "iql" / "Pendulum-v1_1" / "evaluations.npz")["ep_lengths"].tolist() == [[40]]


def test_a_dataset_beside_a_conf_file_goes_into_params(tmp_path, pendulum_small):
    from sb3_offline.zoo.train import prepare_argv

    conf = tmp_path / "iql.yml"
    conf.write_text("Pendulum-v1: {policy: MlpPolicy, n_timesteps: 100, offline_steps: 100}\n")
    argv = prepare_argv(["--algo", "iql", "--env", "Pendulum-v1", "--dataset", pendulum_small.id, "-conf", str(conf),
                         "-params", "beta:2.0"])  # fmt: skip
    i = argv.index("-params")
    assert argv[i + 1 : i + 3] == [f"dataset:{pendulum_small.id!r}", "beta:2.0"] and argv.count("-params") == 1
    assert argv[argv.index("-conf") + 1] == str(conf)


def test_a_trained_agent_without_n_runs_what_is_left_of_its_schedule(pendulum_small, tmp_path, capsys):
    _train("iql", pendulum_small.id, tmp_path)
    first = tmp_path / "iql" / "Pendulum-v1_1" / "Pendulum-v1.zip"
    capsys.readouterr()
    _train("iql", pendulum_small.id, tmp_path, "-i", str(first))  # 200 offline + 100 online, all done: 100 online
    assert "Online phase from step 200 to 300" in capsys.readouterr().out


def test_no_dataset_means_online_only_and_offline_steps_need_one():
    from sb3_offline.zoo.train import prepare_argv, zoo_hyperparams

    argv = prepare_argv(["--algo", "iql", "--env", "Pendulum-v1"])
    conf = yaml.safe_load(open(argv[argv.index("-conf") + 1]))["Pendulum-v1"]
    assert conf["offline_steps"] == 0 and "dataset" not in conf and conf["n_timesteps"] == conf["online_steps"]
    with pytest.raises(SystemExit, match="give --dataset"):
        zoo_hyperparams("iql", None, "Pendulum-v1", {"offline_steps": 100})


def test_a_dict_observation_dataset_trains_through_rl_zoo(tmp_path):
    from sb3_offline.datasets import collect_dataset

    ds = collect_dataset("tests/toygoal/zoo-v0", "ToyGoal-v0", "random", n_steps=300, seed=0, overwrite=True)
    argv = ["--algo", "iql", "--dataset", ds.id, "-f", str(tmp_path), "--eval-freq", "40", "--eval-episodes", "1"]
    train([*argv, "-params", "offline_steps:40", "online_steps:40", "batch_size:32", "policy:'MultiInputPolicy'"])
    run = tmp_path / "iql" / "ToyGoal-v0_1"
    assert np.load(run / "evaluations.npz")["timesteps"].tolist() == [40, 80]
    model = algo_class("iql").load(run / "ToyGoal-v0.zip")
    import gymnasium as gym

    obs, _ = gym.make("ToyGoal-v0").reset(seed=0)
    assert isinstance(obs, dict) and model.predict(obs, deterministic=True)[0].shape == (2,)  # the env's own dicts
