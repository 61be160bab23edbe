"""Data is never lost or falsified: concurrent writers of one dataset id, data edited in place, a damaged
``source.npz``, a second Ctrl-C while the first one's save runs. Each case checks the message and what is on disk."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from sb3_offline.cli import main
from sb3_offline.datasets import collect_dataset, load_offline_data
from sb3_offline.files import InUseError

HOLD = textwrap.dedent("""
    import sys, time
    from sb3_offline.datasets.collect import writing
    with writing(sys.argv[1]):
        print("held", flush=True)
        time.sleep(60)
""")


@pytest.fixture
def writer_of(minari_root):
    """A second process writing a dataset id (holding it as a writer does) for the test's duration."""
    procs = []

    def start(dataset_id: str) -> subprocess.Popen:
        proc = subprocess.Popen([sys.executable, "-c", HOLD, dataset_id], stdout=subprocess.PIPE, text=True,
                                env={**os.environ, "MINARI_DATASETS_PATH": str(minari_root)})  # fmt: skip
        procs.append(proc)
        assert proc.stdout.readline().strip() == "held"
        return proc

    yield start
    for proc in procs:
        proc.kill()
        proc.wait()


def test_a_second_collection_of_one_id_is_refused_while_the_first_writes(writer_of, capsys):
    first = writer_of("me/pend/x-v0")
    with pytest.raises(InUseError, match=rf"Dataset 'me/pend/x-v0' is in use by process {first.pid} on this machine.*"
                                         "This writer is refused: nothing was written"):  # fmt: skip
        collect_dataset("me/pend/x-v0", "Pendulum-v1", n_steps=20)
    argv = ["collect", "--dataset-id", "me/pend/x-v0", "--env", "Pendulum-v1", "--n-steps", "20", "--seed", "2"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "This writer is refused: nothing was written" in err
    from sb3_offline.datasets.on_disk import dataset_state

    assert dataset_state("me/pend/x-v0") == "absent"  # the refused one wrote nothing
    first.kill()
    first.wait()
    # its writer gone (killed, as by Ctrl-C or a crash), its lock is taken over: the next collection writes
    assert collect_dataset("me/pend/x-v0", "Pendulum-v1", n_steps=20).total_steps == 20


def test_a_recipe_build_waits_for_another_build_of_it(writer_of, monkeypatch, capsys):
    """Two builds of one recipe make the same bytes: the second waits, then finds the first's on disk."""
    from sb3_offline.datasets import collect as collect_module
    from sb3_offline.datasets import recipes

    first = writer_of("sb3-offline/pendulum/random-v0")
    monkeypatch.setattr(collect_module, "WAIT_POLL", 0.05)
    built = []
    real = recipes._make_dataset
    looks = iter(range(1000))

    def sleep(seconds):  # the first build ends while the second waits
        if next(looks) == 3:
            first.kill()
            first.wait()

    monkeypatch.setattr(collect_module.time, "sleep", sleep)
    monkeypatch.setattr(recipes, "_make_dataset", lambda *a: built.append(a) or real(*a))
    ds = recipes.make_dataset("sb3-offline/pendulum/random-v0", n_steps=50)
    assert ds.total_steps == 50 and len(built) == 1
    assert "waiting for another process that writes sb3-offline/pendulum/random-v0" in capsys.readouterr().out


def _edit_rewards(dataset_id: str, delta: float) -> str:
    """Add ``delta`` to every reward of a local dataset, in place in its hdf5 file (as h5py would by hand)."""
    import h5py

    from sb3_offline.datasets.on_disk import dataset_folder

    path = os.path.join(dataset_folder(dataset_id), "data", "main_data.hdf5")
    with h5py.File(path, "r+") as f:
        for name in f:
            if "rewards" in f[name]:
                f[name]["rewards"][...] = f[name]["rewards"][...] + delta
    return path


def test_the_fingerprint_is_computed_from_the_bytes_trained_on(minari_root):
    ds = collect_dataset("me/pend/edited-v0", "Pendulum-v1", n_steps=60, seed=3)
    recorded = ds.storage.metadata["sb3_offline_fingerprint"]
    data = load_offline_data("me/pend/edited-v0")
    assert data.fingerprint["sha256"] == recorded["sha256"]  # read back, the bytes written
    _edit_rewards("me/pend/edited-v0", 5.0)
    with pytest.warns(UserWarning, match=r"me/pend/edited-v0.*not the bytes it was written with"):
        edited = load_offline_data("me/pend/edited-v0")
    assert edited.fingerprint["sha256"] != recorded["sha256"]
    assert np.allclose(edited.episode_returns(), data.episode_returns() + 5.0 * np.diff(np.r_[0, data.episode_ends]))
    from sb3_offline.run import dataset_summary

    assert dataset_summary(edited)["sha256"] == edited.fingerprint["sha256"]  # what result.json records


def test_a_pinned_recipe_whose_bytes_were_edited_is_refused(pendulum_medium, tmp_path, monkeypatch, capsys):
    import shutil

    from sb3_offline.datasets.checks import DatasetError
    from sb3_offline.datasets.on_disk import dataset_folder

    copy = tmp_path / "datasets"  # a copy of the session's pinned build, edited there (other tests read the original)
    shutil.copytree(dataset_folder(pendulum_medium.id), copy / pendulum_medium.id)
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(copy))
    assert load_offline_data(pendulum_medium.id).fingerprint["sha256"] == pendulum_medium.storage.metadata[
        "sb3_offline_fingerprint"]["sha256"]  # fmt: skip
    path = _edit_rewards(pendulum_medium.id, 5.0)
    with pytest.raises(DatasetError, match=rf"{pendulum_medium.id}.*{path}.*not the bytes.*--overwrite"):
        load_offline_data(pendulum_medium.id)
    argv = ["train", "--algo", "iql", "--dataset", pendulum_medium.id, "-n", "10", "--eval-episodes", "1"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "sb3-offline collect --recipe --dataset-id" in err


def test_a_damaged_source_file_is_called_damaged_not_blamed_on_the_env(tmp_path):
    """A bit flipped in an experiment's ``source.npz``: refused as a damaged file before anything is played."""
    import json

    from sb3_offline.datasets.checks import DatasetError
    from sb3_offline.experiments.offline_to_online import SOURCE_FILE, folder_source

    about = {"dataset": "experiments/pendulum/x-v0", "env_id": "Pendulum-v1", "sources": [], "description": "",
             "sha256": "0" * 64}  # fmt: skip
    actions = np.random.default_rng(0).uniform(-2, 2, size=(20000, 1)).astype(np.float32)
    path = tmp_path / SOURCE_FILE
    np.savez_compressed(path, about=np.array(json.dumps(about)), seeds=np.arange(100), lengths=np.full(100, 200),
                        actions=actions)  # fmt: skip
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x10
    path.write_bytes(bytes(data))
    with pytest.raises(DatasetError, match=rf"{path} is damaged: .*CRC-32.*git checkout -- {path}") as error:
        folder_source(str(tmp_path), about["dataset"], "Pendulum-v1", (), 100, 50, 1)
    assert "computes otherwise" not in str(error.value)
    path.write_bytes(bytes(data[: len(data) // 3]))  # a truncated copy
    with pytest.raises(DatasetError, match=rf"{path} is damaged: it does not read as a zip file"):
        folder_source(str(tmp_path), about["dataset"], "Pendulum-v1", (), 100, 50, 1)


def test_a_second_ctrl_c_while_the_first_one_s_save_runs_keeps_the_files(tmp_path, pendulum_small, monkeypatch, capsys):
    """The first Ctrl-C stops the training; a second one, while the final evaluation and the save run, is held: the
    model and ``result.json`` are written whole, and the command ends with its one line and 130."""
    import json
    import signal

    from sb3_offline import IQL

    # Ctrl-C as a terminal gives it (a suite started in the background runs with SIGINT ignored)
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    learn, save = IQL.learn, IQL.save

    def learn_then_ctrl_c(self, total_timesteps, *args, **kwargs):
        learn(self, 20, *args, **kwargs)
        raise KeyboardInterrupt  # the first Ctrl-C, mid-training

    def save_with_ctrl_c(self, path, *args, **kwargs):
        os.kill(os.getpid(), signal.SIGINT)  # the second, as the save begins
        return save(self, path, *args, **kwargs)

    monkeypatch.setattr(IQL, "learn", learn_then_ctrl_c)
    monkeypatch.setattr(IQL, "save", save_with_ctrl_c)
    argv = ["train", "--algo", "iql", "--dataset", pendulum_small.id, "--offline-steps", "1000", "--online-steps", "0",
            "--eval-freq", "10", "--eval-episodes", "1", "--no-progress", "-f", str(tmp_path / "logs"),
            "-params", "policy_kwargs:dict(net_arch=[16])", "batch_size:32"]  # fmt: skip
    try:
        assert main(argv) == 130
    finally:
        signal.signal(signal.SIGINT, before)
    out, err = capsys.readouterr()
    run = tmp_path / "logs" / "iql" / "Pendulum-v1_1"
    stopped = json.load(open(run / "result.json"))["interrupted_at"]
    assert stopped > 0 and IQL.load(run / "Pendulum-v1.zip").num_timesteps == stopped
    assert f"interrupted at step {stopped}" in out and err.strip() == (
        "sb3-offline: saving the model and its result: Ctrl-C is held until that is done")


def test_a_killed_writer_s_temporary_files_go_at_the_next_write_in_their_folder(tmp_path):
    """A checkpoint save killed by SIGKILL leaves ``.<name>.zip.tmp-<pid>-...``; checkpoints change their names, so
    the next write of any file in the folder removes it (a live writer's are kept)."""
    from sb3_offline.files import HOST, atomic_open

    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    left = tmp_path / f".rl_model_100_steps.zip.tmp-{dead.pid}-{HOST}-0123456789ab.zip"
    alive = tmp_path / f".rl_model_200_steps.zip.tmp-{os.getpid()}-{HOST}-0123456789ab.zip"
    left.write_bytes(b"half a zip")
    alive.write_bytes(b"being written")
    with atomic_open(tmp_path / "rl_model_300_steps.json") as f:
        f.write("{}")
    assert not left.exists() and alive.exists() and (tmp_path / "rl_model_300_steps.json").read_text() == "{}"


@pytest.mark.parametrize("extra,expected", [
    (["--gym-packages", "not_a_module"], "--gym-packages: cannot import 'not_a_module'"),
    (["--env-kwargs", "gravity:5.0"], "--env-kwargs {'gravity': 5.0}: Pendulum-v1 does not take them"),
    (["--eval-freq", "-5"], "argument --eval-freq: -5 is below 0"),
    (["-params", "policy:'CnnPolicy'"], "policy 'CnnPolicy' (Pendulum-v1) is not one of iql's: MlpPolicy"),
])  # fmt: skip
def test_a_mistaken_train_option_is_one_line_naming_it(extra, expected, tmp_path, capsys):
    argv = ["train", "--algo", "iql", "--env", "Pendulum-v1", "--online-steps", "10", "--eval-episodes", "1",
            "-f", str(tmp_path / "logs"), *extra]  # fmt: skip
    try:
        rc = main(argv)
    except SystemExit as exit_:  # the parser's own errors
        rc = exit_.code
    assert rc == 2
    err = capsys.readouterr().err
    assert expected in err and "Traceback" not in err, err
    assert not (tmp_path / "logs").exists()


def test_an_algorithm_for_other_actions_is_refused_naming_those_that_fit(tmp_path, capsys):
    argv = ["train", "--algo", "discrete_cql", "--env", "Pendulum-v1", "--online-steps", "10", "-f", str(tmp_path)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--algo discrete_cql does not act in Pendulum-v1, whose actions are continuous" in err
    assert "iql" in err.split("the algorithms for them are")[1]


def test_a_log_folder_that_is_a_file_is_one_line(tmp_path, capsys):
    (tmp_path / "file").write_text("")
    argv = ["train", "--algo", "iql", "--env", "Pendulum-v1", "--online-steps", "10", "--eval-episodes", "1",
            "-f", str(tmp_path / "file")]  # fmt: skip
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(tmp_path / "file") in err and "Not a directory" in err


@pytest.mark.parametrize("signum", ["SIGTERM", "SIGINT"])
def test_a_stopped_experiment_driver_says_in_one_line_how_to_go_on(tmp_path, signum):
    import signal
    import time

    folder = tmp_path / "run"
    argv = [sys.executable, "-m", "sb3_offline.cli", "experiment", "uniform", "--env", "Pendulum-v1", "--algos", "sac",
            "--steps", "1000000", "--eval-episodes", "1", "-f", str(folder), "--jobs", "0", "--quiet",
            "-params", "policy_kwargs:dict(net_arch=[16])", "batch_size:32"]  # fmt: skip
    process = subprocess.Popen(argv, env={**os.environ, "OMP_NUM_THREADS": "1"}, stderr=subprocess.PIPE, text=True,
                               preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))  # fmt: skip
    deadline = time.time() + 300
    while not (folder / "experiment.json").exists() and process.poll() is None and time.time() < deadline:
        time.sleep(0.05)
    time.sleep(2)  # into the cell's training
    process.send_signal(getattr(signal, signum))
    try:
        _, err = process.communicate(timeout=120)
    finally:
        if process.poll() is None:
            process.kill()
    number = getattr(signal, signum).value
    assert process.returncode == (130 if signum == "SIGINT" else 128 + number), err
    how = "Ctrl-C" if signum == "SIGINT" else f"signal {number}"
    assert err.strip().splitlines()[-1] == (f"sb3-offline experiment: stopped by {how}. Its finished cells are kept (and "
                                            "running ones' checkpoints): the same command goes on from them.")  # fmt: skip
    assert "Traceback" not in err


def _tiny_experiment(folder) -> list[str]:
    return ["experiment", "uniform", "--env", "Pendulum-v1", "--algos", "sac", "--seeds", "1", "--steps", "40",
            "--eval-freq", "20", "--eval-episodes", "1", "-f", str(folder), "--jobs", "0", "--quiet",
            "-params", "policy_kwargs:dict(net_arch=[16])", "batch_size:32"]  # fmt: skip


@pytest.mark.parametrize("name,damage", [
    ("result.json", lambda data: data[: len(data) // 2]),
    ("evaluations.npz", lambda data: data[:100]),
])  # fmt: skip
def test_a_damaged_cell_file_is_one_line_naming_it_and_the_fix(name, damage, tmp_path, capsys):
    folder = tmp_path / "run"
    assert main(_tiny_experiment(folder)) == 0
    path = folder / "cells" / "sac__Pendulum-v1__seed0" / name
    kept = damage(path.read_bytes())
    path.write_bytes(kept)
    capsys.readouterr()
    assert main(_tiny_experiment(folder)) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{path} is damaged" in err, err
    assert f"remove {folder / 'cells' / 'sac__Pendulum-v1__seed0'} and the same command runs that cell again" in err
    assert path.read_bytes() == kept  # nothing rewritten over it


def test_a_damaged_checkpoint_is_one_line_naming_it(tmp_path, pendulum_small):
    from sb3_offline.experiments.cell import Cell
    from sb3_offline.experiments.training import train_cell
    from sb3_offline.files import DamagedFileError

    cell = Cell("offline", "iql", 0, 60, dataset=pendulum_small.id, eval_freq=30, eval_episodes=1,
                hyperparams={"policy_kwargs": {"net_arch": [16]}, "batch_size": 32})  # fmt: skip
    checkpoints = tmp_path / "ck"
    train_cell(cell, str(checkpoints), 30)
    (step,) = [p for p in checkpoints.iterdir() if p.is_dir()]
    buffer = step / "replay_buffer.pkl"
    buffer.write_bytes(buffer.read_bytes()[:1000])
    with pytest.raises(DamagedFileError, match=rf"{step} is damaged .*: remove {checkpoints} and the cell starts over"):
        train_cell(cell, str(checkpoints), 30)


def test_an_experiment_on_an_unknown_dataset_leaves_nothing_behind(tmp_path, capsys):
    folder = tmp_path / "run"
    argv = ["experiment", "offline", "--datasets", "me/nothere/x-v0", "--algos", "iql", "--steps", "10", "-f", str(folder),
            "--jobs", "0"]  # fmt: skip
    assert main(argv) == 2
    assert "Dataset 'me/nothere/x-v0' is not on disk" in capsys.readouterr().err
    assert not folder.exists()


def test_a_nan_hyperparameter_gets_no_hint_to_write_nan(tmp_path, capsys):
    argv = ["train", "--algo", "iql", "--env", "Pendulum-v1", "--online-steps", "10", "-params", "gamma:nan",
            "-f", str(tmp_path)]  # fmt: skip
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "gamma='nan' is not allowed: gamma must be a number in (0, 1]." in err and "write nan" not in err


def test_a_zip_whose_spaces_do_not_load_here_says_so(tmp_path):
    """A zip saved by another layout: its pickled space names a class that is gone. SB3 would drop the space with a
    warning and fail on "observation_space and action_space were not given"; the load says which and what to do."""
    import base64
    import json
    import zipfile

    from sb3_offline import IQL

    model = IQL("MlpPolicy", "Pendulum-v1", policy_kwargs={"net_arch": [8]}, online_steps=0)
    model.save(tmp_path / "m.zip")
    with zipfile.ZipFile(tmp_path / "m.zip") as archive:
        members = {name: archive.read(name) for name in archive.namelist()}
    data = json.loads(members["data"])
    data["observation_space"][":serialized:"] = base64.b64encode(b"cgone_module\nSpace\n.").decode()
    members["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(tmp_path / "old.zip", "w") as archive:
        for name, content in members.items():
            archive.writestr(name, content)
    with pytest.raises(ValueError, match=r"old.zip: its observation_space does not load here \(ModuleNotFoundError.*"
                                         r"custom_objects=\{'observation_space': env.observation_space\}"):  # fmt: skip
        IQL.load(tmp_path / "old.zip")
    import gymnasium as gym

    space = gym.make("Pendulum-v1").observation_space
    assert IQL.load(tmp_path / "old.zip", custom_objects={"observation_space": space}).observation_space == space


def test_a_protocol_names_what_an_algorithm_lacks_for_it(tmp_path, capsys):
    argv = ["experiment", "select", "--datasets", "sb3-offline/pendulum/medium-v0", "--algos", "discrete_cql",
            "--steps", "10", "-f", str(tmp_path / "s")]  # fmt: skip
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "the select protocol trains offline, with Box actions: 'discrete_cql' acts on Discrete actions only" in err
    assert not (tmp_path / "s").exists()


def test_selection_among_one_candidate_is_refused_before_it_runs(tmp_path, capsys):
    argv = ["experiment", "select", "--datasets", "sb3-offline/pendulum/medium-v0", "--algos", "iql", "--steps", "10",
            "--checkpoints", "1", "-f", str(tmp_path / "s")]  # fmt: skip
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "this command gives 1 per seed" in err and "--checkpoints 2 or more" in err
    assert not (tmp_path / "s").exists()


def test_a_tensorboard_folder_that_cannot_be_made_leaves_no_run_folder(tmp_path, capsys):
    (tmp_path / "file").write_text("")
    argv = ["train", "--algo", "iql", "--env", "Pendulum-v1", "--online-steps", "10", "--eval-episodes", "1",
            "-tb", str(tmp_path / "file" / "tb"), "-f", str(tmp_path / "logs")]  # fmt: skip
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"-tb / --tensorboard-log {tmp_path / 'file' / 'tb'}: cannot be made" in err
    assert not (tmp_path / "logs").exists()


def test_observations_wider_than_the_metadata_name_the_dataset_and_episode(minari_root):
    import h5py

    from sb3_offline.datasets.loading import DatasetError, dataset_folder

    collect_dataset("me/pend/wide-v0", "Pendulum-v1", n_steps=30, seed=1)
    path = os.path.join(dataset_folder("me/pend/wide-v0"), "data", "main_data.hdf5")
    with h5py.File(path, "r+") as f:
        group = f["episode_0"]
        wide = np.concatenate([group["observations"][()], np.zeros((len(group["observations"]), 1))], axis=1)
        del group["observations"]
        group["observations"] = wide.astype(np.float32)
    with pytest.raises(DatasetError, match=r"Dataset 'me/pend/wide-v0': episode 0's observations have shape \(4,\) per "
                                           r"step, and the dataset's observation space .* gives \(3,\)"):  # fmt: skip
        load_offline_data("me/pend/wide-v0")


def test_a_listing_piped_into_head_ends_without_a_traceback():
    listing = subprocess.Popen([sys.executable, "-m", "sb3_offline.cli", "datasets"], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE)  # fmt: skip
    listing.stdout.close()  # the reader gone before the listing is written, as `| head -1` is once it has its line
    err = listing.stderr.read().decode()
    assert listing.wait(120) == 141 and "Traceback" not in err and "BrokenPipeError" not in err, err


def test_a_waiting_recipe_build_takes_over_an_unreadable_lock(minari_root, capsys):
    """A recipe build waits for another build of it; a lock file that does not read (damaged, another tool's file) is
    taken over once filelock has seen it unchanged for 2 s, not waited on forever. (An empty one is not: filelock
    takes it for an older filelock's holder, which writes no record; the waiting message names the file.)"""
    import time

    from sb3_offline.datasets.collect import writing

    path = os.path.join(str(minari_root), ".locks", "sb3-offline__pendulum__nobody-v0.lock")
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "w") as f:
        f.write("not a lock record\n")
    start = time.time()
    with writing("sb3-offline/pendulum/nobody-v0", wait=True, verbose=1):
        assert "filelock" in open(path).read()
    assert time.time() - start < 30 and "waiting for another process" in capsys.readouterr().out
    assert not os.path.exists(path)
