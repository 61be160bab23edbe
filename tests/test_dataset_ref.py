"""A dataset id resolved once (sb3_offline.datasets.resolve): what it is without opening it, and read at most once by
the commands that pass it down."""

from __future__ import annotations

import dataclasses
import json
import pickle

import minari
import numpy as np
import pytest

from sb3_offline.cli import main
from sb3_offline.datasets import DatasetNotFoundError, DatasetRef, load_offline_data, normalized_score, resolve
from sb3_offline.datasets import ids as dataset_ids
from sb3_offline.datasets import recipes as dataset_recipes
from sb3_offline.experiments.cell import Cell
from sb3_offline.experiments.runner import run_experiment

TINY = {"policy_kwargs": {"net_arch": [16]}, "batch_size": 32}


@pytest.fixture
def reads(monkeypatch):
    """How often a dataset's rows are read (``read_offline_data``) and a recipe built (``make_dataset``), by id."""
    counts: dict[str, list[str]] = {"read": [], "built": [], "opened": [], "minari": []}
    real_read, real_make, real_open = dataset_ids.read_offline_data, dataset_recipes.make_dataset, dataset_ids.open_stored

    def read(ds):
        counts["read"].append(ds.id)
        return real_read(ds)

    def make(dataset_id, *args, **kwargs):
        counts["built"].append(dataset_id)
        return real_make(dataset_id, *args, **kwargs)

    def open_stored(dataset, *args, **kwargs):
        counts["opened"].append(dataset)
        return real_open(dataset, *args, **kwargs)

    real_minari_load = minari.load_dataset

    def minari_load(dataset_id, *args, **kwargs):  # every open, whichever module asks
        counts["minari"].append(dataset_id)
        return real_minari_load(dataset_id, *args, **kwargs)

    monkeypatch.setattr(dataset_ids, "open_stored", open_stored)
    monkeypatch.setattr(minari, "load_dataset", minari_load)
    monkeypatch.setattr(dataset_ids, "read_offline_data", read)
    monkeypatch.setattr(dataset_ids, "make_dataset", make)
    return counts


def test_an_id_is_classified_without_opening_it(pendulum_small, minari_root, reads):
    assert resolve(pendulum_small.id).kind == "local"
    assert resolve("nobody/nothing/here-v0").kind == "remote"
    recipe = resolve("sb3-offline/halfcheetah/medium-v0")  # a recipe not built here
    assert recipe.kind == "recipe" and not recipe.on_disk
    # its env and its pinned reference scores come without building it
    assert recipe.env_id == "HalfCheetah-v5" and recipe.reference_scores()[1] > 4000
    assert reads == {"read": [], "built": [], "opened": [], "minari": []}
    with pytest.raises(DatasetNotFoundError, match="not on disk"):
        resolve("nobody/nothing/here-v0").open()


def test_a_ref_reads_its_rows_once_and_knows_their_fingerprint(pendulum_small, reads):
    ref = resolve(pendulum_small.id)
    assert ref.fingerprint is None
    data = ref.load()
    assert ref.load() is data and load_offline_data(ref) is data and reads["read"] == [pendulum_small.id]
    assert ref.fingerprint["sha256"] == pendulum_small.storage.metadata["sb3_offline_fingerprint"]["sha256"]
    assert ref.env_id == "Pendulum-v1" and ref.metadata["ref_max_score"] == -150.0
    returns = np.array([-900.0, -300.0])
    assert np.allclose(ref.normalized_score(returns), normalized_score(pendulum_small.id, returns))
    # a worker gets the id, not the rows: it reads its own copy
    sent = pickle.loads(pickle.dumps(ref))
    assert sent == ref and sent.fingerprint is None and sent.load() is not data
    # OfflineData read from an id resolves to a ref that holds it; data built in code has no id to resolve
    assert resolve(data).load() is data
    with pytest.raises(ValueError, match="no dataset id"):
        resolve(dataclasses.replace(data, from_id=False))


def test_normalizing_offline_data_does_not_open_its_dataset_again(pendulum_small, monkeypatch):
    data = load_offline_data(pendulum_small.id)
    from sb3_offline.datasets import loading

    monkeypatch.setattr(loading, "open_stored", lambda *a, **k: pytest.fail("opened the dataset again"))
    lo, hi = data.metadata["ref_min_score"], data.metadata["ref_max_score"]
    expected = 100 * (-500.0 - lo) / (hi - lo)
    assert normalized_score(data, -500.0) == pytest.approx(expected)


def test_train_reads_its_dataset_once(pendulum_small, reads, tmp_path):
    argv = ["train", "--algo", "iql", "--dataset", pendulum_small.id, "-f", str(tmp_path), "--offline-steps", "20",
            "--eval-freq", "0", "--eval-episodes", "1", "-params", "policy_kwargs:dict(net_arch=[16])",
            "batch_size:32"]  # fmt: skip
    assert main(argv) == 0
    # opened once for its env, its rows, both envs, the RL Zoo files and the result; its rows read once
    assert reads["opened"] == [pendulum_small.id] and reads["read"] == [pendulum_small.id]
    assert reads["minari"] == [pendulum_small.id]  # no module opens it again by itself
    (result,) = tmp_path.glob("iql/*/result.json")
    assert json.loads(result.read_text())["dataset_fingerprint"]["dataset"] == pendulum_small.id


def test_seeds_side_by_side_read_their_dataset_once(pendulum_small, reads, tmp_path):
    cells = [Cell("offline", "iql", seed, 20, dataset=pendulum_small.id, eval_freq=0, eval_episodes=1, hyperparams=TINY)
             for seed in (0, 1, 2)]  # fmt: skip
    results = run_experiment(cells, str(tmp_path / "run"), jobs=0, progress=False, batch_seeds=True)
    assert len(results[f"iql/{pendulum_small.id}"]["final_returns"]) == 3
    assert reads["read"] == [pendulum_small.id]  # the three replicas train on one read of the rows
    # the same folder again, with a new seed: the folder's check reads the bytes once, the new cell once
    reads["read"].clear()
    more = [*cells, dataclasses.replace(cells[0], seed=3)]
    run_experiment(more, str(tmp_path / "run"), jobs=0, progress=False, batch_seeds=True)
    assert reads["read"] == [pendulum_small.id] * 2


def test_a_ref_is_the_public_type(pendulum_small):
    assert isinstance(resolve(pendulum_small.id), DatasetRef)
    assert resolve(resolve(pendulum_small.id)).id == pendulum_small.id


def test_a_result_records_the_bytes_read_whether_or_not_its_rows_were_loaded_through_the_ref(minari_root):
    """A resumed cell's model reads its rows itself: its result still records the bytes read (as a fresh cell's
    does), not what the dataset's writer recorded, so the folder's data check compares like with like."""
    import os

    from sb3_offline.datasets import collect_dataset
    from sb3_offline.datasets.fingerprint import FINGERPRINT_KEY
    from sb3_offline.run import dataset_summary

    ds = collect_dataset("tests/refprint/random-v0", "Pendulum-v1", "random", n_steps=50, seed=1)
    path = os.path.join(minari_root, ds.id, "data", "metadata.json")
    metadata = json.load(open(path))
    read = metadata[FINGERPRINT_KEY]["sha256"]
    metadata[FINGERPRINT_KEY]["sha256"] = "0" * 64  # what a writer recorded differs from the bytes
    json.dump(metadata, open(path, "w"))
    with pytest.warns(UserWarning, match="not the bytes it was written with"):
        assert dataset_summary(resolve(ds.id))["sha256"] == read  # not loaded through the ref: read here
    ref = resolve(ds.id)
    with pytest.warns(UserWarning):
        ref.load()
    assert dataset_summary(ref)["sha256"] == read
