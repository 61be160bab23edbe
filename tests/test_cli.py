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
    run = tmp_path / "iql" / "Pendulum-v1_1"
    assert sorted(p for p in os.listdir(run) if not p.startswith("IQL_")) == sorted(  # RL Zoo's layout, and ours
        ["Pendulum-v1", "Pendulum-v1.zip", "best_model.zip", "config.yml", "evaluations.npz", "result.json"]
    )
    assert sorted(os.listdir(run / "Pendulum-v1")) == ["args.yml", "config.yml"]
    zoo_config = yaml.safe_load(open(run / "Pendulum-v1" / "config.yml"))
    assert zoo_config["dataset"] == pendulum_small.id and zoo_config["offline_steps"] == 30
    assert yaml.safe_load(open(run / "Pendulum-v1" / "args.yml"))["seed"] == 1
    assert any(f.startswith("events.out.tfevents") for f in os.listdir(run / "IQL_1"))
    evaluations = np.load(run / "evaluations.npz")
    assert evaluations["timesteps"].tolist() == [25, 50] and evaluations["results"].shape == (2, 1)
    config = yaml.safe_load(open(run / "config.yml"))
    assert config["hyperparams_key"] == "Pendulum-v1" and config["hyperparams"]["offline_steps"] == 30
    assert config["device"] == "cpu"
    result = json.load(open(run / "result.json"))
    assert result["timesteps"] == 50 and result["normalized_score"] is not None
    recorded = pendulum_small.storage.metadata["sb3_offline_fingerprint"]  # the data the result was measured on
    assert result["dataset_fingerprint"]["sha256"] == recorded["sha256"]
    assert result["dataset_fingerprint"]["dataset"] == pendulum_small.id
    out = capsys.readouterr().out
    assert "normalized score" in out and str(run) in out

    # evaluate the saved model, then a second run gets the next folder number
    assert main(["evaluate", "--algo", "iql", "--model", str(run / "Pendulum-v1.zip"), "--n-episodes", "1"]) == 0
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
    assert (tmp_path / "iql" / "Pendulum-v1_2" / "config.yml").exists()


def test_collect_command(minari_root, capsys):
    assert main(["collect", "--dataset-id", "tests/cli/random-v0", "--env", "ToyWalk-v0", "--n-episodes", "3"]) == 0
    assert "3 episodes" in capsys.readouterr().out
    assert main(["collect", "--dataset-id", "tests/cli/random-v0", "--env", "ToyWalk-v0", "--n-episodes", "3"]) == 2
    assert "already exists" in capsys.readouterr().err
    with pytest.raises(FileExistsError):  # --verbose 2: the traceback
        main(["collect", "--dataset-id", "tests/cli/random-v0", "--env", "ToyWalk-v0", "--n-episodes", "3", "--verbose", "2"])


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
    from sb3_offline.registry import algo_class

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
    run = tmp_path / "edac" / "Pendulum-v1_1"
    assert np.load(run / "evaluations.npz")["timesteps"].tolist() == [10, 20]
    assert yaml.safe_load(open(run / "config.yml"))["hyperparams"]["n_critics"] == 10


def test_cql_and_calql_hyperparams():
    from sb3_offline.registry import algo_class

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
    from sb3_offline.hyperparams import HYPERPARAMS_DIR, read_yaml
    from sb3_offline.registry import algo_class

    cls = algo_class("afu")
    entries = read_yaml(f"{HYPERPARAMS_DIR}/afu.yml")
    for key in entries:
        _, params, _ = load_hyperparams(cls, "afu", key, None)
        params.pop("policy_kwargs")
        cls("MlpPolicy", "Pendulum-v1", **params, _init_setup_model=False)  # every value is accepted
    _, params, _ = load_hyperparams(cls, "afu", "sb3-offline/pendulum/medium-v0", None)
    assert params["bc_coef"] == 1.0 and "bc_coef_online" not in params  # BC offline only: plain AFU once online
    _, params, _ = load_hyperparams(cls, "afu", "sb3-offline/pendulum/random-v0", None)
    assert "bc_coef" not in params and "normalize_observations" not in params  # the default: on with a dataset
    _, params, _ = load_hyperparams(cls, "afu", "Pendulum-v1", None)
    assert params["learning_starts"] == 10_000 and "bc_coef" not in params


def test_train_calql_offline_to_online_from_the_cli(tmp_path, pendulum_small):
    args = ["train", "--algo", "calql", "--dataset", pendulum_small.id, "--env", "Pendulum-v1", "--offline-steps", "20",
            "--online-steps", "20", "--eval-freq", "20", "--eval-episodes", "1", "-f", str(tmp_path), "--no-progress",
            "-params", "n_actions:2", "policy_kwargs:dict(net_arch=[32])"]  # fmt: skip
    assert main(args) == 0
    run = tmp_path / "calql" / "Pendulum-v1_1"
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
    assert main(["train", "--algo", "afu", "-f", str(tmp_path)]) == 2


def _error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err  # one line, no traceback
    return err[0]


def test_hyperparameters_are_checked_before_a_recipe_is_built(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "empty"))
    recipe = ["train", "--algo", "iql", "--dataset", "sb3-offline/pendulum/medium-v0", "-f", str(tmp_path / "logs")]
    assert main([*recipe, "-params", "betta:3.0"]) == 2
    line = _error_line(capsys)
    assert "-params: unknown hyperparameter(s) betta for IQL" in line and "Valid keys:" in line and "expectile" in line
    assert main([*recipe, "-params", "gamma:1.5"]) == 2
    assert "gamma=1.5 is not allowed" in _error_line(capsys)
    assert main([*recipe, "-n", "-3"]) == 2
    assert "n_timesteps=-3" in _error_line(capsys)
    conf = tmp_path / "h.yml"
    conf.write_text("default:\n  learning_rate: 3e-4\n")  # YAML 1.1: a string
    assert main([*recipe, "-conf", str(conf)]) == 2
    assert "YAML 1.1" in _error_line(capsys)
    assert not (tmp_path / "empty").exists() and not (tmp_path / "logs").exists()  # nothing built, no run folder


def test_params_values_and_errors_name_their_key(capsys):
    from sb3_offline.cli import parse_value

    assert parse_value("variant", "beta") == "beta"
    assert parse_value("ent_coef", "auto_0.1") == "auto_0.1"
    assert parse_value("beta", "3.0") == 3.0 and parse_value("mixing_ratio", "None") is None
    assert parse_value("policy_kwargs", "dict(net_arch=[8], activation_fn=nn.Tanh)") == {
        "net_arch": [8],
        "activation_fn": nn.Tanh,
    }
    for key, value in (("replay_buffer_kwargs", "dict(x=os.sep)"), ("policy_kwargs", "dict(")):
        with pytest.raises(SystemExit):
            main(["train", "--algo", "afu", "--env", "Pendulum-v1", "-params", f"{key}:{value}"])
        assert f"{key}:" in capsys.readouterr().err


def test_train_without_a_dataset_runs_online_for_every_algorithm(tmp_path, capsys):
    from sb3_offline.registry import names

    for algo in names(online=True, box=True):  # each yml's Pendulum-v1 entry sets offline steps
        args = ["train", "--algo", algo, "--env", "Pendulum-v1", "--online-steps", "40", "--eval-freq", "40",
                "--eval-episodes", "1", "-f", str(tmp_path), "--no-progress", "--threads", "1", "-params",
                "batch_size:16", "learning_starts:20", "policy_kwargs:dict(net_arch=[8])"]  # fmt: skip
        assert main(args) == 0, capsys.readouterr().err
        result = json.load(open(tmp_path / algo / "Pendulum-v1_1" / "result.json"))
        assert result["timesteps"] == 40
    assert main(["train", "--algo", "iql", "--env", "Pendulum-v1", "--offline-steps", "10", "-f", str(tmp_path)]) == 2
    assert "offline_steps=10 needs --dataset" in _error_line(capsys)


def test_zero_timesteps_means_zero(tmp_path, pendulum_small):
    args = ["train", "--algo", "iql", "--dataset", pendulum_small.id, "-n", "0", "--eval-episodes", "1", "-f", str(tmp_path),
            "--no-progress"]  # fmt: skip
    assert main(args) == 0
    assert json.load(open(tmp_path / "iql" / "Pendulum-v1_1" / "result.json"))["timesteps"] == 0


def test_user_errors_print_one_line_and_exit_2(tmp_path, capsys, minari_root):
    assert main(["evaluate", "--algo", "iql", "--model", "missing.zip"]) == 2
    assert "--model missing.zip: no such file" in _error_line(capsys)
    assert main(["train", "--algo", "iql", "--dataset", "nobody/nothing-v0", "-f", str(tmp_path)]) == 2
    assert "'nobody/nothing-v0' is not on disk" in _error_line(capsys)
    assert main(["collect", "--dataset-id", "../outside/random-v0", "--env", "Pendulum-v1"]) == 2
    assert "Invalid dataset id '../outside/random-v0'" in _error_line(capsys)
    assert main(["collect", "--dataset-id", "tests/cli/recipe-v0", "--recipe"]) == 2
    assert "not a recipe id" in _error_line(capsys)
    assert main(["collect", "--dataset-id", "tests/cli/policy-v0", "--env", "Pendulum-v1", "--policy", "gone.zip"]) == 2
    assert "--policy gone.zip: no such file" in _error_line(capsys)
    assert main(["collect", "--dataset-id", "tests/cli/refs-v0", "--env", "Pendulum-v1", "--ref-min-score", "1"]) == 2
    assert "without ref_max_score" in _error_line(capsys)
    with pytest.raises(ValueError, match="missing.zip"):  # --verbose 2: the traceback
        main(["evaluate", "--algo", "iql", "--model", "missing.zip", "--verbose", "2"])


@pytest.mark.skipif(__import__("torch").cuda.is_available(), reason="checks a machine without CUDA")
def test_device_cuda_without_cuda_is_an_error(tmp_path, capsys):
    assert main(["train", "--algo", "afu", "--env", "Pendulum-v1", "--device", "cuda", "-f", str(tmp_path)]) == 2
    assert "CUDA is not available" in _error_line(capsys)
    assert not (tmp_path / "afu").exists()


def test_run_folders_are_race_free(tmp_path):
    import threading

    from sb3_offline.run.folder import run_folder

    n = 8
    barrier = threading.Barrier(n)
    made, errors = [], []

    def start():
        barrier.wait()
        try:
            made.append(run_folder(str(tmp_path), "iql", "Pendulum-v1"))
        except OSError as e:
            errors.append(e)

    for _ in range(5):
        threads = [threading.Thread(target=start) for _ in range(n)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    assert errors == [] and len(set(made)) == 5 * n
    assert sorted(os.listdir(tmp_path / "iql")) == sorted(f"Pendulum-v1_{k}" for k in range(1, 5 * n + 1))


def test_building_a_recipe_evaluates_in_a_monitored_env(tmp_path, monkeypatch):
    import warnings

    from sb3_offline.datasets import recipes, references

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    sac = {"learning_starts": 100, "policy_kwargs": {"net_arch": [8]}}
    tiny = references.EnvRecipe("Pendulum-v1", 200, dataset_steps=100, checkpoint_every=100, eval_episodes=1, ref_episodes=1,
                             sac_kwargs=sac)  # fmt: skip
    monkeypatch.setitem(references.RECIPE_ENVS, "tiny-pendulum", tiny)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        recipes.build_behaviour("tiny-pendulum", seed=0, verbose=0)
    assert not [w for w in caught if "Monitor" in str(w.message)]


def test_a_run_is_reproducible_for_a_seed(tmp_path, pendulum_small):
    """Training and evaluation episodes are seeded: the same command gives the same result on one machine."""
    results = []
    for _ in range(2):
        args = ["train", "--algo", "iql", "--dataset", pendulum_small.id, "--env", "Pendulum-v1", "--offline-steps", "20",
                "--online-steps", "10", "--eval-freq", "15", "--eval-episodes", "2", "-f", str(tmp_path), "--seed", "3",
                "--no-progress", "--threads", "1", "-params", "batch_size:16", "policy_kwargs:dict(net_arch=[8])"]  # fmt: skip
        assert main(args) == 0
    for k in (1, 2):
        run = tmp_path / "iql" / f"Pendulum-v1_{k}"
        results.append((json.load(open(run / "result.json"))["mean_return"], np.load(run / "evaluations.npz")["results"]))
    assert results[0][0] == results[1][0]
    np.testing.assert_array_equal(results[0][1], results[1][1])


def test_cli_review_cases(tmp_path, capsys, minari_root, monkeypatch):
    from sb3_offline.cli import parse_value

    for bad in ("0.9x", "1O.5", "dict("):
        with pytest.raises(ValueError, match="expectile"):
            parse_value("expectile", bad)
    # no dataset and nothing to train online: said, not a silent zero-step run
    conf = tmp_path / "h.yml"
    conf.write_text("default:\n  offline_steps: 100\n  online_steps: 0\n")
    assert main(["train", "--algo", "edac", "--env", "Pendulum-v1", "-conf", str(conf), "-f", str(tmp_path)]) == 2
    assert "online_steps is 0" in _error_line(capsys)
    assert main(["train", "--algo", "edac", "--env", "Pendulum-v1", "-params", "offline_steps:5", "-f", str(tmp_path)]) == 2
    assert "needs --dataset" in _error_line(capsys)
    # RL Zoo's integer-valued floats for step counts
    conf.write_text("default:\n  online_steps: !!float 2e1\n  learning_starts: !!float 1e1\n  n_timesteps: !!float 2e1\n")
    args = ["train", "--algo", "afu", "--env", "Pendulum-v1", "-conf", str(conf), "--eval-freq", "20", "--eval-episodes",
            "1", "-f", str(tmp_path), "--no-progress", "-params", "batch_size:8",
            "policy_kwargs:dict(net_arch=[8])"]  # fmt: skip
    assert main(args) == 0
    assert json.load(open(tmp_path / "afu" / "Pendulum-v1_1" / "result.json"))["timesteps"] == 20
    # an error raised while training is not a user error: its traceback shows
    from sb3_offline.afu import AFU

    monkeypatch.setattr(AFU, "learn", lambda self, *a, **k: (_ for _ in ()).throw(ValueError("a bug inside learn")))
    with pytest.raises(ValueError, match="a bug inside learn"):
        main(args)


def test_collect_recipe_returns_an_existing_dataset(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    from sb3_offline.datasets import recipes

    recipes.make_dataset("sb3-offline/pendulum/random-v0", verbose=0, n_steps=200)
    assert main(["collect", "--dataset-id", "sb3-offline/pendulum/random-v0", "--recipe"]) == 0
    assert "200 transitions" in capsys.readouterr().out


def test_a_run_whose_output_is_not_a_terminal_prints_a_status_line_at_its_interval(tmp_path, pendulum_small, capsys,
                                                                                   monkeypatch):  # fmt: skip
    """Under pytest stdout is not a terminal (as in a log file, CI or nohup): no bar, a line every interval instead;
    then ``sb3-offline plot`` draws the run's evaluations, the switch to online steps marked."""
    import re

    argv = ["train", "--algo", "iql", "--dataset", pendulum_small.id, "--env", "Pendulum-v1", "--offline-steps", "30",
            "--online-steps", "20", "--eval-freq", "25", "--eval-episodes", "1", "-f", str(tmp_path),
            "-params", "batch_size:32", "policy_kwargs:dict(net_arch=[16])"]  # fmt: skip
    monkeypatch.setenv("SB3_OFFLINE_STATUS_INTERVAL", "0.000001")
    assert main(argv) == 0
    out = capsys.readouterr().out
    lines = [line for line in out.splitlines() if line.startswith("step ")]
    assert len(lines) >= 10  # (about one per step, at this interval)
    status = re.compile(r"step [\d,]+ / 50 \(\d+ %, (offline|online)\), [\d,]+ steps/s(, last evaluation -?[\d.]+ at step "
                        r"(25|50))?(, about [\dhmins ]+ left)?")  # fmt: skip
    assert all(status.fullmatch(line) for line in lines), lines
    assert any(", offline)" in line for line in lines) and any(", online)" in line for line in lines)
    assert any("last evaluation" in line and "at step 25" in line for line in lines)
    run = tmp_path / "iql" / "Pendulum-v1_1"
    assert f"plot its evaluations: sb3-offline plot {run}" in out
    # --status-interval wins over the environment; 0: no line; --no-progress on a terminal gets the lines too
    assert main([*argv, "--status-interval", "0"]) == 0
    assert not [line for line in capsys.readouterr().out.splitlines() if line.startswith("step ")]
    monkeypatch.setattr("sys.stdout.isatty", lambda: True, raising=False)
    assert main([*argv, "--no-progress", "--status-interval", "0.000001"]) == 0
    assert [line for line in capsys.readouterr().out.splitlines() if line.startswith("step ")]
    monkeypatch.setenv("SB3_OFFLINE_STATUS_INTERVAL", "soon")
    assert main(argv) == 2
    assert "SB3_OFFLINE_STATUS_INTERVAL 'soon': give the seconds between two status lines" in capsys.readouterr().err
    # RL Zoo's plot_train has no training episodes to draw in the offline phase: `sb3-offline plot` draws the evaluations
    assert main(["plot", str(run)]) == 0
    assert sorted(os.listdir(run / "plots")) == ["evaluations.csv", "evaluations.png"]
    with open(run / "plots" / "evaluations.csv") as f:
        rows = [line.strip().split(",") for line in f]
    evaluations = np.load(run / "evaluations.npz")
    assert rows[0] == ["timestep", "mean", "std", "lowest", "highest"]
    assert [int(r[0]) for r in rows[1:]] == evaluations["timesteps"].tolist() == [25, 50]
    np.testing.assert_allclose([float(r[1]) for r in rows[1:]], evaluations["results"].mean(axis=1))
