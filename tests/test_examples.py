"""Every example runs, at tiny scale, so none rots."""

import os
import subprocess
import sys

import pytest

EXAMPLES = os.path.join(os.path.dirname(__file__), "..", "examples")


def _run(script, *args, cwd):
    result = subprocess.run(
        [sys.executable, os.path.join(EXAMPLES, script), *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=600,
        env={**os.environ, "MPLBACKEND": "Agg"},
    )
    assert result.returncode == 0, result.stderr[-3000:]
    return result.stdout


def test_iql_offline_example(pendulum_small, tmp_path):
    out = _run("iql_offline.py", "--dataset", pendulum_small.id, "--steps", "50", "--eval-episodes", "1", cwd=tmp_path)
    assert "normalized score" in out


def test_offline_to_online_example(pendulum_small, tmp_path):
    png = tmp_path / "curve.png"
    out = _run(
        "offline_to_online.py",
        "--dataset",
        pendulum_small.id,
        "--offline-steps",
        "40",
        "--online-steps",
        "40",
        "--eval-freq",
        "20",
        "--out",
        str(png),
        cwd=tmp_path,
    )
    assert png.stat().st_size > 1000 and "learning curve saved" in out


def test_edac_example(pendulum_small, tmp_path):
    args = ["--dataset", pendulum_small.id, "--steps", "30", "--n-critics", "3", "--net-arch", "32", "--eval-episodes", "1"]
    out = _run("edac_halfcheetah.py", *args, cwd=tmp_path)
    assert "EDAC on tests/pendulum/random-v0" in out and "normalized score" in out


def test_calql_vs_cql_example(pendulum_small, tmp_path):
    png = tmp_path / "calql.png"
    args = ["--dataset", pendulum_small.id, "--offline-steps", "30", "--online-steps", "30", "--eval-freq", "15"]
    out = _run("calql_vs_cql.py", *args, "--out", str(png), cwd=tmp_path)
    assert png.stat().st_size > 1000 and "CalQL: normalized score" in out and "CQL: normalized score" in out


def test_afu_examples(pendulum_small, tmp_path):
    out = _run("afu_online.py", "--env", "Pendulum-v1", "--steps", "60", "--learning-starts", "30", "--eval-episodes", "1",
               cwd=tmp_path)  # fmt: skip
    assert "AFU-alpha on Pendulum-v1 after 60 steps" in out
    args = ["--dataset", pendulum_small.id, "--offline-steps", "30", "--online-steps", "30", "--eval-freq", "15"]
    out = _run("afu_offline_to_online.py", *args, cwd=tmp_path)
    assert "(offline): normalized score" in out and "(online): normalized score" in out


@pytest.mark.parametrize("dataset_id", ["tests/examples/sac-v0"])
def test_dataset_from_sb3_model_example(minari_root, tmp_path, dataset_id):
    out = _run(
        "dataset_from_sb3_model.py",
        "--sac-steps",
        "150",
        "--n-steps",
        "400",
        "--iql-steps",
        "20",
        "--dataset-id",
        dataset_id,
        cwd=tmp_path,
    )
    assert "400 transitions" in out and "IQL trained 20 gradient steps" in out
    assert "training SAC" in out and "collecting 400 transitions" in out  # progress, with the bars on stderr
    # 150 SAC steps may not beat a random policy: then the dataset has no (backwards) reference scores
    assert ("warning: the SAC returns" in out) != ("(normalized" in out)


def test_the_tours_evaluate_in_monitored_envs():
    """SB3's EvalCallback warns when its env is not wrapped in a Monitor: the README's and the quickstart's are."""
    root = os.path.join(os.path.dirname(__file__), "..")
    for page in ("README.md", os.path.join("docs", "guide", "quickstart.md")):
        text = open(os.path.join(root, page)).read()
        assert "EvalCallback(" in text and "Monitor(gym.make(" in text, page
        assert "EvalCallback(gym.make(" not in text, page


def test_docs_build_without_warnings(tmp_path):
    pytest.importorskip("sphinx")
    pytest.importorskip("myst_parser")
    docs = os.path.join(os.path.dirname(__file__), "..", "docs")
    result = subprocess.run([sys.executable, "-m", "sphinx", "-W", "-q", docs, str(tmp_path)], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr[-3000:]


def test_pointmaze_dict_example(tmp_path):
    pytest.importorskip("gymnasium_robotics")
    out = _run(
        "pointmaze_dict.py", "--collect-steps", "600", "--offline-steps", "30", "--eval-episodes", "1", cwd=tmp_path
    )
    assert "observations flattened as observation + desired_goal -> 6 columns" in out
    assert "first action from the dict observation ['achieved_goal', 'desired_goal', 'observation']" in out
    assert "mean return over 1 episodes" in out
