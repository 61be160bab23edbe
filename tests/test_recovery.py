"""Nothing lost: saves killed part way, dataset writes killed between their two moves, broken and corrupt folders."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import h5py
import numpy as np
import pytest

from sb3_offline.datasets import collect_dataset, load_offline_data
from sb3_offline.datasets.checks import DatasetError
from sb3_offline.datasets.on_disk import dataset_exists
from sb3_offline.edac import SACN
from sb3_offline.files import atomic_open

HERE = os.path.dirname(__file__)


def _child(script: str, *args: str, env: dict | None = None) -> subprocess.Popen:
    environment = {**os.environ, "OMP_NUM_THREADS": "1", **(env or {})}
    return subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent(script), *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=environment,
        cwd=HERE,
    )


SAVE_LOOP = """
    import sys, time
    import torch as th
    th.set_num_threads(1)
    from sb3_offline.edac import SACN

    path, what = sys.argv[1], sys.argv[2]
    model = SACN("MlpPolicy", "Pendulum-v1", n_critics=20, buffer_size=400_000, seed=0,
                 policy_kwargs=dict(net_arch=[256, 256]))
    model.replay_buffer.online = th.randn(400_000, model.replay_buffer.width)  # a buffer of some size to pickle
    save = model.save if what == "model" else model.save_replay_buffer
    start = time.time()
    save(path)
    print(f"saved {time.time() - start}", flush=True)
    with th.no_grad():
        for p in model.policy.parameters():
            p.add_(1.0)
    model.replay_buffer.online.add_(1.0)
    print("second save", flush=True)
    while True:
        save(path)
"""


@pytest.mark.parametrize("what", ["model", "replay_buffer"])
def test_a_save_killed_part_way_keeps_the_previous_file(tmp_path, what):
    path = str(tmp_path / ("ckpt.zip" if what == "model" else "buffer.pkl"))
    child = _child(SAVE_LOOP, path, what)
    try:
        line = child.stdout.readline()
        assert line.startswith("saved"), child.stderr.read()
        seconds = float(line.split()[1])
        first = open(path, "rb").read()
        assert child.stdout.readline().startswith("second save")
        time.sleep(max(0.05, 0.5 * seconds))  # in the middle of the second save
        child.send_signal(signal.SIGKILL)
        child.wait(30)
    finally:
        child.kill()
    if what == "model":
        model = SACN.load(path, device="cpu")  # a whole zip: the first save or a later complete one
        values = {float(p.detach().flatten()[0]) for p in model.policy.parameters()}
        assert np.isfinite(list(values)).all()
    else:
        content = open(path, "rb").read()
        assert len(content) == len(first)  # the first save's bytes or a later complete one of the same size
        model = SACN("MlpPolicy", "Pendulum-v1", n_critics=2, buffer_size=10, policy_kwargs=dict(net_arch=[8]))
        model.load_replay_buffer(path)
    # The killed writer's temporary sibling is removed by the next save to the same path.
    leftovers = [f for f in os.listdir(tmp_path) if ".tmp-" in f]
    model = SACN("MlpPolicy", "Pendulum-v1", n_critics=2, buffer_size=10, policy_kwargs=dict(net_arch=[8]))
    (model.save if what == "model" else model.save_replay_buffer)(path)
    assert [f for f in os.listdir(tmp_path) if ".tmp-" in f] == []
    assert len(leftovers) <= 1


def test_a_failed_save_leaves_no_partial_file(tmp_path):
    path = tmp_path / "result.json"
    path.write_text('{"old": true}')
    with pytest.raises(TypeError):
        with atomic_open(path) as f:
            json.dump({"a": 1, "b": object()}, f)  # fails half way through the write
    assert json.loads(path.read_text()) == {"old": True}
    assert os.listdir(tmp_path) == ["result.json"]


def test_save_to_a_path_without_suffix_and_to_a_file_object(tmp_path):
    model = SACN("MlpPolicy", "Pendulum-v1", n_critics=2, policy_kwargs=dict(net_arch=[8]))
    model.save(tmp_path / "plain")
    assert sorted(os.listdir(tmp_path)) == ["plain.zip"]
    with open(tmp_path / "other.zip", "wb") as f:
        model.save(f)
    SACN.load(tmp_path / "other.zip")
    SACN.load(tmp_path / "plain")


def _episode_steps(dataset_id: str) -> int:
    return len(load_offline_data(dataset_id))


SWAP_KILLED = """
    import os, signal, sys
    from sb3_offline.datasets import collect_dataset

    real_replace = os.replace

    def replace_then_die(src, dst):
        real_replace(src, dst)
        if os.path.basename(dst) == "replaced":  # the old dataset moved aside, the new one not yet in
            os.kill(os.getpid(), signal.SIGKILL)

    os.replace = replace_then_die
    collect_dataset(sys.argv[1], "Pendulum-v1", "random", n_steps=50, seed=1, overwrite=True)
"""


def test_a_dataset_write_killed_between_its_two_moves_loses_nothing(minari_root):
    dataset_id = "tests/swap/random-v0"
    collect_dataset(dataset_id, "Pendulum-v1", "random", n_steps=300, seed=0)
    child = _child(SWAP_KILLED, dataset_id)
    child.wait(120)
    assert child.returncode == -signal.SIGKILL, child.stderr.read()
    assert [e for e in os.listdir(minari_root) if e.startswith(".tmp-")]  # the old data sits in the dead writer's folder
    assert _episode_steps(dataset_id) == 300  # moved back on the next read
    assert not [e for e in os.listdir(minari_root) if e.startswith(".tmp-")]
    collect_dataset(dataset_id, "Pendulum-v1", "random", n_steps=40, seed=0, overwrite=True)
    assert _episode_steps(dataset_id) == 40


def test_leftover_temporary_folders_of_dead_writers_are_cleaned(minari_root):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    from sb3_offline.files import HOST

    stale = os.path.join(minari_root, f".tmp-{dead.pid}-{HOST}-0123456789ab")
    os.makedirs(os.path.join(stale, "junk"))
    mine = os.path.join(minari_root, f".tmp-{os.getpid()}-{HOST}-0123456789ab")  # a live writer's: kept
    os.makedirs(mine)
    collect_dataset("tests/clean/random-v0", "Pendulum-v1", "random", n_steps=20, seed=0)
    assert not os.path.exists(stale) and os.path.exists(mine)
    os.rmdir(mine)


def test_collect_refuses_a_folder_that_holds_data_but_does_not_load(minari_root):
    dataset_id = "tests/broken/random-v0"
    collect_dataset(dataset_id, "Pendulum-v1", "random", n_steps=400, seed=0)
    data_dir = os.path.join(minari_root, dataset_id, "data")
    os.remove(os.path.join(data_dir, "metadata.json"))
    size = os.path.getsize(os.path.join(data_dir, "main_data.hdf5"))
    with pytest.raises(DatasetError, match=f"{dataset_id}.*overwrite=True"):
        collect_dataset(dataset_id, "Pendulum-v1", "random", n_steps=100, seed=0)
    assert os.path.getsize(os.path.join(data_dir, "main_data.hdf5")) == size
    with open(os.path.join(data_dir, "metadata.json"), "w") as f:
        f.write("{not json")
    with pytest.raises(DatasetError, match="overwrite=True"):
        collect_dataset(dataset_id, "Pendulum-v1", "random", n_steps=100, seed=0)
    collect_dataset(dataset_id, "Pendulum-v1", "random", n_steps=100, seed=0, overwrite=True)
    assert dataset_exists(dataset_id) and _episode_steps(dataset_id) == 100


def _damage(dataset_id: str, root: str, how: str) -> str:
    data_dir = os.path.join(root, dataset_id, "data")
    if how == "metadata":
        path = os.path.join(data_dir, "metadata.json")
        with open(path, "w") as f:
            f.write('{"total_steps": 3')
        return path
    path = os.path.join(data_dir, "main_data.hdf5")
    if how == "truncated":
        os.truncate(path, os.path.getsize(path) // 2)
    else:  # the hdf5 signature overwritten
        with open(path, "r+b") as f:
            f.write(b"\0" * 16)
    return path


@pytest.mark.parametrize("how", ["metadata", "truncated", "header"])
def test_corrupt_files_name_the_dataset_the_file_and_the_fix(tmp_path, monkeypatch, how):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    for dataset_id, fix in (("tests/corrupt/random-v0", "overwrite=True"), ("sb3-offline/pendulum/random-v0", "make_dataset")):
        collect_dataset(dataset_id, "Pendulum-v1", "random", n_steps=300, seed=0)
        path = _damage(dataset_id, str(tmp_path), how)
        with pytest.raises(DatasetError) as info:
            load_offline_data(dataset_id)
        message = str(info.value)
        assert dataset_id in message and fix in message
        assert os.path.basename(path) in message or os.path.join(str(tmp_path), dataset_id) in message
    if how != "metadata":
        assert h5py.is_hdf5(path) == (how == "truncated")  # the damage is the one named


def test_corrupt_published_dataset_says_download_again(tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    collect_dataset("mujoco/fake/random-v0", "Pendulum-v1", "random", n_steps=50, seed=0)
    _damage("mujoco/fake/random-v0", str(tmp_path), "truncated")
    with pytest.raises(DatasetError, match="minari download mujoco/fake/random-v0"):
        load_offline_data("mujoco/fake/random-v0")


def test_collect_checks_id_and_write_access_before_any_step(tmp_path, monkeypatch):
    steps = []

    def policy(obs):
        steps.append(1)
        return np.zeros(1, dtype=np.float32)

    for bad in ("no-version", "../escape/random-v0", "/abs/random-v0", "a/../../b/random-v0"):
        with pytest.raises(DatasetError, match="Invalid dataset id"):
            collect_dataset(bad, "Pendulum-v1", policy, n_steps=10)
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(blocker / "datasets"))
    with pytest.raises(DatasetError, match="not writable"):
        collect_dataset("tests/ro/random-v0", "Pendulum-v1", policy, n_steps=10)
    assert steps == []


def test_checkpoint_callback_files_go_through_the_atomic_save(tmp_path, pendulum_small):
    from stable_baselines3.common.callbacks import CheckpointCallback

    model = SACN("MlpPolicy", None, dataset=pendulum_small.id, offline_steps=10, batch_size=16, n_critics=2,
                 policy_kwargs=dict(net_arch=[8]))  # fmt: skip
    model.learn(callback=CheckpointCallback(save_freq=5, save_path=str(tmp_path), save_replay_buffer=True))
    files = sorted(os.listdir(tmp_path))
    assert files == ["rl_model_10_steps.zip", "rl_model_5_steps.zip", "rl_model_replay_buffer_10_steps.pkl",
                     "rl_model_replay_buffer_5_steps.pkl"]  # fmt: skip
    assert SACN.load(tmp_path / "rl_model_10_steps.zip").num_timesteps == 10


def test_an_error_between_the_two_moves_puts_the_old_dataset_back(minari_root, monkeypatch):
    dataset_id = "tests/swaperror/random-v0"
    collect_dataset(dataset_id, "Pendulum-v1", "random", n_steps=300, seed=0)
    real = os.replace

    def fail_second(src, dst):
        if os.path.basename(src) == "random-v0" and ".tmp-" in src:  # the new dataset moving in
            raise OSError("disk full")
        real(src, dst)

    monkeypatch.setattr(os, "replace", fail_second)
    with pytest.raises(OSError, match="disk full"):
        collect_dataset(dataset_id, "Pendulum-v1", "random", n_steps=50, seed=1, overwrite=True)
    monkeypatch.setattr(os, "replace", real)
    assert _episode_steps(dataset_id) == 300
    assert not [e for e in os.listdir(minari_root) if e.startswith(".tmp-")]


def test_temporary_names_of_another_host_are_never_cleaned():
    from sb3_offline import files

    assert files.writer_pid(f".tmp-123-{files.HOST}-0123456789ab") == 123
    other = "0" * 8 if files.HOST != "0" * 8 else "1" * 8
    assert files.writer_pid(f".tmp-123-{other}-0123456789ab") is None
    assert files.writer_pid(".tmp-0123456789abcdef") is None
