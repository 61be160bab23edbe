"""`sb3-offline train` on RL Zoo's conventions: its yml keys (applied, or refused with the reason), its flags, its run
folder layout (so that RL Zoo's own `enjoy` plays our runs)."""

from __future__ import annotations

import json
import os
import re
import sys

import numpy as np
import pytest
import torch as th
import yaml

from sb3_offline.cli import main
from sb3_offline.hyperparams import load_hyperparams
from sb3_offline.iql import IQL

SMALL = ["batch_size:16", "policy_kwargs:dict(net_arch=[8])"]


@pytest.fixture(autouse=True)
def one_thread():
    th.set_num_threads(1)


def _train(tmp_path, dataset, *extra, params=(), conf=None, steps=("--offline-steps", "20", "--online-steps", "10")):
    argv = ["train", "--algo", "iql", "--eval-freq", "15", "--eval-episodes", "1", "-f", str(tmp_path / "logs")]
    argv += ["--seed", "2", "--no-progress", *steps, *extra]
    if dataset:
        argv += ["--dataset", dataset, "--env", "Pendulum-v1"]
    if conf is not None:
        path = tmp_path / "conf.yml"
        path.write_text(yaml.safe_dump({"Pendulum-v1": conf}))
        argv += ["-conf", str(path)]
    return main([*argv, "-params", *SMALL, *params])


def _run(tmp_path, k=1):
    return tmp_path / "logs" / "iql" / f"Pendulum-v1_{k}"


def _error(capsys) -> str:
    return capsys.readouterr().err.strip().splitlines()[-1]


def test_lin_schedules_become_linear_schedules(tmp_path, pendulum_small):
    _, params, _ = load_hyperparams(IQL, "iql", None, "Pendulum-v1", None, {"learning_rate": "lin_3e-4"})
    schedule = params["learning_rate"]
    assert schedule(1.0) == pytest.approx(3e-4) and schedule(0.5) == pytest.approx(1.5e-4) and schedule(0.0) == 0.0
    assert _train(tmp_path, pendulum_small.id, params=["learning_rate:lin_1e-3"]) == 0
    model = IQL.load(_run(tmp_path) / "Pendulum-v1.zip")
    assert model.lr_schedule(0.25) == pytest.approx(2.5e-4)
    with pytest.raises(ValueError, match="only learning_rate takes a schedule"):
        load_hyperparams(IQL, "iql", None, "Pendulum-v1", None, {"actor_learning_rate": "lin_3e-4"})


@pytest.mark.parametrize(
    "key,value,message",
    [
        ("normalize", True, r"normalize: True: VecNormalize.*normalize_observations=True"),
        ("frame_stack", 4, r"frame_stack: 4: a dataset's rows are single observations"),
        ("n_envs", 0, r"n_envs must be an int >= 1"),
        ("noise_type", "pink", r"noise_type 'pink'"),
    ],
)
def test_rl_zoo_keys_that_make_no_sense_here_are_refused(key, value, message, tmp_path, pendulum_small, capsys):
    conf = {"policy": "MlpPolicy", key: value, **({"noise_std": 0.1} if key == "noise_type" else {})}
    assert _train(tmp_path, pendulum_small.id, conf=conf) == 2
    assert re.search(message, _error(capsys))
    assert not (tmp_path / "logs").exists() or not os.listdir(tmp_path / "logs" / "iql")  # refused before any run


def test_env_wrapper_callback_and_monitor_kwargs_apply_as_in_rl_zoo(tmp_path, pendulum_small):
    pytest.importorskip("rl_zoo3")  # RL Zoo's own get_wrapper_class / get_callback_list
    from toy_env import StepCounter

    checkpoints = tmp_path / "from-callback"
    callback = {"stable_baselines3.common.callbacks.CheckpointCallback": {"save_freq": 20, "save_path": str(checkpoints)}}
    conf = {"policy": "MlpPolicy", "env_wrapper": "toy_env.StepCounter", "callback": [callback]}
    conf["monitor_kwargs"] = "dict(info_keywords=())"
    StepCounter.steps = 0
    assert _train(tmp_path, pendulum_small.id, conf=conf) == 0
    # 10 online steps, and 2 evaluations of one 200-step episode (at 15, and at 30: the final one, which result.json
    # reports, not played twice): every env wrapped
    assert StepCounter.steps == 10 + 2 * 200
    assert sorted(os.listdir(checkpoints)) == ["rl_model_20_steps.zip"]
    zoo_config = yaml.safe_load(open(_run(tmp_path) / "Pendulum-v1" / "config.yml"))
    assert zoo_config["env_wrapper"] == conf["env_wrapper"]  # for RL Zoo's enjoy


def test_n_envs_steps_several_envs_online(tmp_path, pendulum_small):
    assert _train(tmp_path, pendulum_small.id, conf={"policy": "MlpPolicy", "n_envs": 2}) == 0
    model = IQL.load(_run(tmp_path) / "Pendulum-v1.zip")
    assert model.n_envs == 2 and model.num_timesteps == 30  # 20 offline, then 5 steps of 2 envs
    # --eval-freq 15 counts timesteps in both phases: one gradient step offline, two env steps online
    assert np.load(_run(tmp_path) / "evaluations.npz")["timesteps"].tolist() == [15, 30]


def test_noise_type_gives_sb3_s_action_noise(tmp_path, pendulum_small):
    from stable_baselines3.common.noise import NormalActionNoise

    conf = {"policy": "MlpPolicy", "noise_type": "normal", "noise_std": 0.2, "policy_kwargs": "dict(deterministic_actor=True)"}
    assert _train(tmp_path, pendulum_small.id, conf=conf) == 0
    config = yaml.safe_load(open(_run(tmp_path) / "config.yml"))
    assert "NormalActionNoise" in config["hyperparams"]["action_noise"]
    model = IQL.load(_run(tmp_path) / "Pendulum-v1.zip")
    assert isinstance(model.action_noise, NormalActionNoise) and np.allclose(model.action_noise._sigma, 0.2)


def test_save_freq_tensorboard_and_env_kwargs_flags(tmp_path, pendulum_small):
    tb = tmp_path / "tb"
    argv = ["--save-freq", "10", "-tb", str(tb), "--env-kwargs", "g:4.0", "-P", "--num-threads", "1"]
    assert _train(tmp_path, pendulum_small.id, *argv) == 0
    run = _run(tmp_path)
    assert sorted(p for p in os.listdir(run) if p.startswith("rl_model")) == [f"rl_model_{k}_steps.zip" for k in (10, 20, 30)]
    assert any(f.startswith("events.out.tfevents") for f in os.listdir(tb / "Pendulum-v1" / "IQL_1"))
    config = yaml.safe_load(open(run / "config.yml"))
    assert config["env_spec"]["kwargs"]["g"] == 4.0 and config["eval_env_spec"]["kwargs"]["g"] == 4.0
    args = yaml.safe_load(open(run / "Pendulum-v1" / "args.yml"))
    assert args["env_kwargs"] == {"g": 4.0} and args["save_freq"] == 10


def test_gym_packages_are_imported_before_the_env_is_made(tmp_path, monkeypatch):
    (tmp_path / "my_envs.py").write_text(
        "import gymnasium as gym\n"
        "gym.register('MyPendulum-v0', entry_point='gymnasium.envs.classic_control.pendulum:PendulumEnv', "
        "max_episode_steps=25)\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    argv = ["train", "--algo", "iql", "--env", "MyPendulum-v0", "--gym-packages", "my_envs", "--online-steps", "30"]
    argv += ["--eval-freq", "100", "--eval-episodes", "1", "-f", str(tmp_path / "logs"), "--no-progress", "-params", *SMALL]
    assert main(argv) == 0
    result = json.load(open(tmp_path / "logs" / "iql" / "MyPendulum-v0_1" / "result.json"))
    assert result["episode_lengths"] == [25]
    sys.modules.pop("my_envs", None)


def test_trained_agent_goes_on_without_a_second_offline_phase(tmp_path, pendulum_small, capsys):
    assert _train(tmp_path, pendulum_small.id) == 0
    first = _run(tmp_path) / "Pendulum-v1.zip"
    capsys.readouterr()
    assert _train(tmp_path, pendulum_small.id, "-i", str(first), "--verbose", "1", steps=("-n", "15")) == 0
    out = capsys.readouterr().out
    assert "Offline phase" not in out and "Online phase from step 20 to 35" in out
    model = IQL.load(_run(tmp_path, 2) / "Pendulum-v1.zip")
    assert model.num_timesteps == 35 and model.offline_steps_done == 20
    assert yaml.safe_load(open(_run(tmp_path, 2) / "config.yml"))["trained_agent"] == str(first)


def test_rl_zoo_s_enjoy_plays_a_run_of_sb3_offline_train(tmp_path, pendulum_small, capsys):
    pytest.importorskip("rl_zoo3")
    from sb3_offline.zoo.enjoy import main as enjoy

    assert _train(tmp_path, pendulum_small.id) == 0
    capsys.readouterr()
    enjoy(["--algo", "iql", "--env", "Pendulum-v1", "-f", str(tmp_path / "logs"), "--no-render", "-n", "200", "--load-best"])
    out = capsys.readouterr().out
    assert "best_model.zip" in out and "Mean reward:" in out
    assert np.isfinite(float(out.split("Mean reward:")[1].split("+/-")[0]))


def test_rl_zoo_s_plots_read_the_runs_of_sb3_offline_train(tmp_path, pendulum_small, monkeypatch):
    pytest.importorskip("seaborn")
    import pickle

    from rl_zoo3.plots.all_plots import all_plots

    assert _train(tmp_path, pendulum_small.id, "--eval-episodes", "2") == 0  # RL Zoo's table fails on 1 run of 1 episode
    out = tmp_path / "plots"
    argv = ["all_plots", "-a", "iql", "-e", "Pendulum-v1", "-f", str(tmp_path / "logs"), "--no-display", "-o", str(out)]
    monkeypatch.setattr(sys, "argv", argv)
    all_plots()
    results = pickle.load(open(f"{out}.pkl", "rb"))
    (curves,) = results["Pendulum-v1"].values()  # one curve: the run of iql on Pendulum-v1
    assert curves["timesteps"].tolist() == [15, 30] and np.isfinite(curves["mean"]).all()


def test_frame_stack_applies_online_only(tmp_path):
    argv = ["train", "--algo", "iql", "--env", "Pendulum-v1", "--online-steps", "20", "--eval-freq", "100", "--eval-episodes",
            "1", "-f", str(tmp_path / "logs"), "--no-progress", "-params", *SMALL]  # fmt: skip
    path = tmp_path / "conf.yml"
    path.write_text(yaml.safe_dump({"Pendulum-v1": {"policy": "MlpPolicy", "frame_stack": 2}}))
    assert main([*argv, "-conf", str(path)]) == 0
    model = IQL.load(_run(tmp_path) / "Pendulum-v1.zip")
    assert model.observation_space.shape == (6,)  # two Pendulum observations side by side


def test_rl_zoo_keys_without_the_zoo_extra_say_how_to_get_it(tmp_path, pendulum_small, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "rl_zoo3", None)  # as if rl_zoo3 were not installed
    monkeypatch.setitem(sys.modules, "rl_zoo3.utils", None)
    assert _train(tmp_path, pendulum_small.id, conf={"policy": "MlpPolicy", "env_wrapper": "toy_env.StepCounter"}) == 2
    assert "the yml key 'env_wrapper' is RL Zoo's: install the [zoo] extra" in _error(capsys)


def test_a_yml_written_for_rl_zoo_names_its_dataset(tmp_path, pendulum_small):
    conf = {"policy": "MlpPolicy", "dataset": pendulum_small.id, "n_timesteps": 30, "offline_steps": 20}
    assert _train(tmp_path, None, "--env", "Pendulum-v1", conf=conf, steps=()) == 0
    config = yaml.safe_load(open(_run(tmp_path) / "config.yml"))
    assert config["dataset"] == pendulum_small.id and config["hyperparams"]["offline_steps"] == 20
