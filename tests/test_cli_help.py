"""The command explains itself: its help, every option's help and default, the datasets table, the suggestions for
an unknown dataset id, and the export command."""

import argparse

import numpy as np
import pytest
import torch as th

from sb3_offline.cli import HelpFormatter, build_parser, main


def _parsers(parser: argparse.ArgumentParser, name: str = "sb3-offline"):
    """Every parser of the command, its commands' and their protocols' (name, parser)."""
    yield name, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub_name, sub in action.choices.items():
                yield from _parsers(sub, f"{name} {sub_name}")


def _error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


def test_the_help_names_every_command_in_plain_text(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    assert "``" not in out and "`" not in out
    commands = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction)).choices
    assert {"train", "collect", "evaluate", "export", "datasets", "experiment", "plot", "report"} <= set(commands)
    for command in commands:
        assert f"\n    {command}" in out, command  # listed, with its one-line help


def test_every_option_has_a_help_and_shows_its_default():
    for name, parser in _parsers(build_parser()):
        assert parser.formatter_class is HelpFormatter, name
        formatter = parser._get_formatter()
        for action in parser._actions:
            if isinstance(action, (argparse._HelpAction, argparse._SubParsersAction)):
                continue
            option = f"{name} {'/'.join(action.option_strings) or action.dest}"
            assert action.help, f"{option} has no help"
            default = action.default
            if default not in (None, "", [], {}) and action.nargs != 0 and not action.required:
                assert "default" in formatter._get_help_string(action), f"{option} does not show its default {default!r}"


def test_the_defaults_show_in_a_command_s_help(capsys):
    with pytest.raises(SystemExit):
        main(["train", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "--seed SEED seed of the model, the batches and the online env (default: 0)" in out
    assert "--device DEVICE torch device" in out and "(default: auto)" in out
    assert "--no-progress hide the progress bar" in out and "(default: True)" not in out  # a flag shows none


def test_evaluate_takes_rl_zoo_s_n():
    parse = build_parser().parse_args
    assert parse(["evaluate", "--algo", "iql", "--model", "m.zip", "-n", "3"]).n_episodes == 3
    assert parse(["evaluate", "--algo", "iql", "--model", "m.zip", "--n-episodes", "4"]).n_episodes == 4


def test_an_unknown_dataset_id_gets_the_closest_ids(tmp_path, capsys, minari_root):
    assert main(["train", "--algo", "iql", "--dataset", "sb3-offline/pendulum/medum-v0", "-f", str(tmp_path)]) == 2
    line = _error_line(capsys)
    assert "is not on disk" in line and "Did you mean: sb3-offline/pendulum/medium-v0" in line
    assert "halfcheetah" not in line and "sb3-offline datasets lists" in line  # not every recipe id
    assert main(["collect", "--dataset-id", "sb3-offline/pendulm/expert-v0", "--recipe"]) == 2
    line = _error_line(capsys)
    assert "not a recipe id; the closest: sb3-offline/pendulum/expert-v0" in line and "acrobot" not in line


def test_the_datasets_command_lists_recipes_local_and_published_ids(pendulum_small, capsys):
    assert main(["datasets"]) == 0
    rows = {line.split()[0]: line.split() for line in capsys.readouterr().out.splitlines() if line.strip()}
    assert rows["id"] == ["id", "source", "env", "transitions", "episodes", "on", "disk"]
    assert rows["sb3-offline/pendulum/medium-replay-v0"][1:5] == ["recipe", "Pendulum-v1", "2,500", "13"]
    assert rows[pendulum_small.id] == [pendulum_small.id, "local", "Pendulum-v1", "2,000", "10", "yes"]
    assert rows["mujoco/hopper/medium-v0"][1] == "published"
    assert main(["datasets", "--source", "local", "--on-disk"]) == 0
    listed = [line.split()[0] for line in capsys.readouterr().out.split("\n\n")[0].splitlines()[1:]]
    assert pendulum_small.id in listed and not any(i.startswith(("sb3-offline/", "mujoco/")) for i in listed)


@pytest.mark.parametrize("fmt", ["torchscript", "onnx"])
def test_export_writes_a_file_that_acts_as_the_model(fmt, pendulum_small, tmp_path, capsys):
    if fmt == "onnx":
        ort = pytest.importorskip("onnxruntime")
    from sb3_offline import IQL

    model = IQL("MlpPolicy", None, dataset=pendulum_small.id, offline_steps=5, batch_size=32,
                policy_kwargs={"net_arch": [16]}).learn()  # fmt: skip
    model.save(tmp_path / "iql.zip")
    assert main(["export", "--algo", "iql", "--model", str(tmp_path / "iql.zip"), "--format", fmt]) == 0
    out = capsys.readouterr().out
    path = tmp_path / ("iql.pt" if fmt == "torchscript" else "iql.onnx")
    assert str(path) in out and "checked on 100 observations" in out
    obs = np.random.default_rng(0).standard_normal((10, 3)).astype(np.float32)
    if fmt == "torchscript":
        actions = th.jit.load(str(path))(th.as_tensor(obs)).detach().numpy()
    else:
        actions = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"]).run(None, {"observation": obs})[0]
    np.testing.assert_allclose(actions, model.predict(obs, deterministic=True)[0], rtol=1e-5, atol=1e-5)
    assert main(["export", "--algo", "iql", "--model", str(tmp_path / "gone.zip")]) == 2
    assert "--model" in _error_line(capsys)
