"""Pinned recipes: the same recipe id gives the same data on every machine, and a changed build is detected."""

from __future__ import annotations

import json
import os
import shutil
import warnings

import numpy as np
import pytest

from sb3_offline.datasets import fingerprint as fp
from sb3_offline.datasets import load_offline_data, pinning, recipes, references

PINNED = [env for env in references.RECIPE_ENVS if references.pinned_folder(env)]
PLAYED = [env for env in PINNED if references.RECIPE_ENVS[env].action_grid_bits is None]  # those with rollouts.npz


def _build(env_key: str, kind: str, n_steps: int | None = None, **kwargs):
    with warnings.catch_warnings():
        # A mismatch with the reference is a UserWarning: fail on it. (Not on every warning: Box2D's SWIG module warns
        # while it initializes, and an error raised there crashes the interpreter.)
        warnings.simplefilter("error", UserWarning)
        return recipes.make_dataset(f"sb3-offline/{env_key}/{kind}-v0", verbose=0, n_steps=n_steps, **kwargs)


def test_every_recipe_is_pinned():
    assert PINNED == ["pendulum", "mountaincar-continuous", "cartpole", "acrobot", "lunarlander", "halfcheetah"]
    for env_key in PINNED:
        folder = references.pinned_folder(env_key)
        assert references.check_pinned_files(folder) == []
        reference = json.load(open(os.path.join(folder, "reference.json")))
        assert sorted(reference["fingerprints"]) == sorted(references.KINDS)
        assert sorted(os.listdir(folder)) == sorted([*references.RECIPE_ENVS[env_key].pinned_files, "reference.json"])
        assert sum(os.path.getsize(os.path.join(folder, f)) for f in os.listdir(folder)) < 4_000_000
    assert PLAYED == ["pendulum", "mountaincar-continuous", "cartpole", "acrobot", "lunarlander"]


@pytest.mark.parametrize("env_key", PINNED)
def test_pinned_recipes_build_to_the_shipped_bytes(tmp_path, monkeypatch, env_key):
    """The kinds made from the shipped files (medium and expert played from ``rollouts.npz``, or HalfCheetah's
    computed by its checkpoints on the float64 grid; medium-replay from ``replay.npz``) build whole to the
    reference's sha256; random, reduced and built twice, matches the reference's fingerprint, and itself."""
    reference = json.load(open(os.path.join(references.pinned_folder(env_key), "reference.json")))["fingerprints"]
    randoms = []
    for name in ("a", "b"):
        monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / name))
        ds = _build(env_key, "random", n_steps=1_000)
        assert fp.compare(ds.storage.metadata[fp.FINGERPRINT_KEY], reference["random"]) == []
        randoms.append(ds.storage.metadata[fp.FINGERPRINT_KEY]["sha256"])
    assert randoms[0] == randoms[1]
    for kind in ("medium", "expert", "medium-replay"):
        ds = _build(env_key, kind)
        assert ds.storage.metadata["sb3_offline_behaviour"] == "pinned"
        assert ds.storage.metadata[fp.FINGERPRINT_KEY]["sha256"] == reference[kind]["sha256"], kind


@pytest.mark.parametrize("env_key", PLAYED)
def test_the_recorded_collections_start_as_the_shipped_checkpoints_act(env_key):
    """``rollouts.npz`` holds the actions the medium and expert checkpoints chose in their seed-0 collections, in
    the env's dtype and shape: the checkpoints rolled out again choose them (a Discrete env's whole first episode,
    exactly; a continuous env's first 100 steps, to 1e-5: further on, another processor's rounding may move its
    episode, which is why the actions are shipped)."""
    import gymnasium as gym

    from sb3_offline.datasets.collect import rollout_episodes

    recipe = references.RECIPE_ENVS[env_key]
    folder = references.pinned_folder(env_key)
    recorded = np.load(os.path.join(folder, references.ROLLOUTS))
    reference = json.load(open(os.path.join(folder, "reference.json")))["fingerprints"]
    assert sorted(recorded.files) == sorted(references.POLICY_KINDS)
    env = gym.make(recipe.env_id)
    discrete = isinstance(env.action_space, gym.spaces.Discrete)
    for kind, offset in references.POLICY_KINDS.items():
        actions = recorded[kind]
        assert actions.shape == (recipe.dataset_steps, *env.action_space.shape)
        assert actions.dtype == env.action_space.dtype
        policy = recipe.behaviour_class.load(os.path.join(folder, f"{kind}.zip"), device="cpu")
        n = reference[kind]["episode_lengths"][0] if discrete else 100
        again = np.concatenate([ep.actions for ep in rollout_episodes(env, policy, n_steps=n, seed=offset)])
        if discrete:
            np.testing.assert_array_equal(again, actions[:n])
        else:
            np.testing.assert_allclose(again, actions[:n], atol=1e-5)


def test_a_pinned_recipe_not_built_here_scores_as_its_build_does(tmp_path, monkeypatch):
    """The results page normalizes a fresh clone's stored returns without building their datasets."""
    from sb3_offline.datasets import normalized_score
    from sb3_offline.datasets.checks import DatasetError
    from sb3_offline.datasets.on_disk import dataset_exists

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    dataset_id, returns = "sb3-offline/cartpole/medium-replay-v0", [20.0, 150.0, 500.0]
    before = normalized_score(dataset_id, returns)
    assert not dataset_exists(dataset_id)  # nothing was built to score them
    ds = _build("cartpole", "medium-replay")
    lo, hi = ds.storage.metadata["ref_min_score"], ds.storage.metadata["ref_max_score"]
    np.testing.assert_allclose(before, 100 * (np.asarray(returns) - lo) / (hi - lo))
    np.testing.assert_allclose(normalized_score(dataset_id, returns), before)
    with pytest.raises(DatasetError):  # an id that is neither on disk nor a pinned recipe still has no scores
        normalized_score("sb3-offline-tests/absent/medium-v0", returns)
    with open(os.path.join(str(tmp_path), *dataset_id.split("/"), "data", "metadata.json"), "w") as f:
        f.write("{not json")
    with pytest.raises(DatasetError):  # a broken build on disk is not taken for an absent one
        normalized_score(dataset_id, returns)
    shutil.rmtree(os.path.join(str(tmp_path), *dataset_id.split("/")))
    # the selection tables: the shipped scores stand for the cells' data only when they trained on its build
    from sb3_offline.experiments.select import _score_scale

    scale, unit = _score_scale(dataset_id, normalized_score, pinned=True)
    assert unit == "normalized score" and np.allclose(scale(returns), before)
    scale, unit = _score_scale(dataset_id, normalized_score, pinned=False)  # a behaviour trained where they ran
    assert unit == "return" and np.allclose(scale(returns), returns)


def test_a_played_back_collection_is_the_checkpoint_s_own_rollout(tmp_path, monkeypatch):
    """On the machine that records it, playing ``rollouts.npz`` again writes what the checkpoint's rollout writes,
    field for field (a tiny behaviour pinned here)."""
    import gymnasium as gym
    from stable_baselines3 import SAC

    from sb3_offline.datasets.collect import rollout_episodes

    tiny = references.EnvRecipe("Pendulum-v1", 200, dataset_steps=450, checkpoint_every=100, eval_episodes=1, ref_episodes=1,
                             sac_kwargs={"learning_starts": 100, "policy_kwargs": {"net_arch": [8]}})  # fmt: skip
    monkeypatch.setitem(references.RECIPE_ENVS, "tiny", tiny)
    folder = pinning.pin_behaviour("tiny", str(tmp_path / "pinned"), verbose=0)
    monkeypatch.setattr(references, "PINNED_DIR", str(tmp_path / "pinned"))
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "data"))
    for kind, offset in references.POLICY_KINDS.items():
        played = list(_build("tiny", kind).iterate_episodes())
        policy = SAC.load(os.path.join(folder, f"{kind}.zip"), device="cpu")
        rolled = rollout_episodes(gym.make("Pendulum-v1"), policy, n_steps=450, seed=offset)
        assert [len(ep.actions) for ep in played] == [len(ep.actions) for ep in rolled] == [200, 200, 50]
        for a, b in zip(played, rolled):
            for field in ("observations", "actions", "rewards", "terminations", "truncations"):
                np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)
                assert getattr(a, field).dtype == getattr(b, field).dtype, field


def test_a_stored_build_that_is_not_the_reference_is_named_with_how_to_rebuild_it(tmp_path, monkeypatch):
    """A pinned recipe on disk whose bytes are not the reference's (an older build, or another machine's) warns once,
    with the command that rebuilds it; a build here whose episodes agree within the tolerance but whose bytes do not
    warns too."""
    from sb3_offline.datasets import open_dataset

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    dataset_id = "sb3-offline/pendulum/medium-v0"
    _build("pendulum", "medium")
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        open_dataset(dataset_id)  # the reference's bytes: quiet
    real = references._reference

    def moved(folder):  # as if the reference had other bytes of the same episodes
        reference = json.loads(json.dumps(real(folder)))
        reference["fingerprints"]["medium"]["sha256"] = "0" * 64
        return reference

    monkeypatch.setattr(references, "_reference", moved)
    with pytest.warns(UserWarning, match=f"Rebuild it: sb3-offline collect --recipe --dataset-id {dataset_id} --overwrite"):
        open_dataset(dataset_id)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        open_dataset(dataset_id)  # once a process
    with pytest.warns(UserWarning, match="every episode agrees within the fingerprint's tolerance, the bytes do not"):
        recipes.make_dataset(dataset_id, verbose=0, overwrite=True)
    # medium-expert is built from the medium and expert on disk: a stale part is built again first
    _build("pendulum", "expert")
    real_make, calls = recipes.make_dataset, []

    def spy(dataset_id, *args, overwrite=False, **kwargs):
        calls.append((dataset_id, overwrite))
        return real_make(dataset_id, *args, overwrite=overwrite, **kwargs)

    monkeypatch.setattr(recipes, "make_dataset", spy)
    with pytest.warns(UserWarning, match="the bytes do not"):  # medium, built again, still is not the moved reference
        spy("sb3-offline/pendulum/medium-expert-v0", verbose=0)
    assert calls == [("sb3-offline/pendulum/medium-expert-v0", False), (dataset_id, False), (dataset_id, True),
                     ("sb3-offline/pendulum/expert-v0", False)]  # fmt: skip


def test_a_missing_pinned_file_is_named(tmp_path, monkeypatch):
    shutil.copytree(references.PINNED_DIR, tmp_path / "pinned")
    os.remove(tmp_path / "pinned" / "pendulum" / references.ROLLOUTS)
    monkeypatch.setattr(references, "PINNED_DIR", str(tmp_path / "pinned"))
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "data"))
    with pytest.raises(FileNotFoundError, match="rollouts.npz is missing, or the reference .* was not made from it"):
        recipes.make_dataset("sb3-offline/pendulum/medium-v0", verbose=0, n_steps=200)


def test_a_tampered_checkpoint_or_collection_is_detected(tmp_path, monkeypatch):
    from stable_baselines3 import SAC

    shipped = references.PINNED_DIR
    shutil.copytree(shipped, tmp_path / "pinned")
    folder = tmp_path / "pinned" / "pendulum"
    model = SAC.load(folder / "medium.zip", device="cpu")
    with __import__("torch").no_grad():
        model.actor.mu.bias.add_(0.3)  # a changed medium policy
    model.save(folder / "medium.zip")
    monkeypatch.setattr(references, "PINNED_DIR", str(tmp_path / "pinned"))
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "data"))
    with warnings.catch_warnings(record=True) as caught:  # the checkpoint only records rollouts.npz: same data
        warnings.simplefilter("always")
        recipes.make_dataset("sb3-offline/pendulum/medium-v0", verbose=0, n_steps=600)
    messages = " ".join(str(w.message) for w in caught)
    assert "medium.zip is not the pinned file: sha256" in messages and "It only records rollouts.npz" in messages
    assert "differs from the pinned reference" not in messages
    shutil.copy(os.path.join(shipped, "pendulum", "medium.zip"), folder / "medium.zip")
    recorded = dict(np.load(folder / references.ROLLOUTS))
    recorded["medium"] = recorded["medium"] * 0.5  # a changed collection
    np.savez_compressed(folder / references.ROLLOUTS, **recorded)
    with pytest.warns(UserWarning) as caught:
        recipes.make_dataset("sb3-offline/pendulum/medium-v0", verbose=0, n_steps=600, overwrite=True)
    messages = " ".join(str(w.message) for w in caught)
    assert "rollouts.npz is not the pinned file: sha256" in messages and "medium.zip" not in messages
    assert "differs from the pinned reference" in messages and "episode returns differ" in messages
    with pytest.raises(ValueError, match="has 50000 steps, fewer than the 50001 asked for"):
        recipes.make_dataset("sb3-offline/pendulum/medium-v0", verbose=0, n_steps=50_001, overwrite=True)


def test_a_changed_collection_is_detected(tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    real = recipes.rollout_episodes
    monkeypatch.setattr(recipes, "rollout_episodes", lambda *a, seed=0, **k: real(*a, seed=seed + 1, **k))
    with pytest.warns(UserWarning, match="random-v0 as built here .* differs from the pinned reference"):
        recipes.make_dataset("sb3-offline/pendulum/random-v0", verbose=0, n_steps=400)


def test_fingerprint_compare_by_hand():
    episodes = [{"observations": np.zeros((4, 3)), "actions": np.zeros((3, 1)), "rewards": np.full(3, -1.0),
                 "terminations": np.zeros(3), "truncations": np.r_[0, 0, 1]} for _ in range(3)]  # fmt: skip
    reference = fp.fingerprint(episodes)
    assert reference["episode_returns"] == [-3.0] * 3 and reference["total_steps"] == 9
    assert fp.compare(reference, reference) == []
    reduced = fp.fingerprint([*episodes[:2], {**episodes[2], "rewards": np.full(2, -1.0), "actions": np.zeros((2, 1)),
                                              "terminations": np.zeros(2), "truncations": np.r_[0, 1],
                                              "observations": np.zeros((3, 3))}])  # fmt: skip
    assert fp.compare(reduced, reference) == []  # a cut last episode
    close = [{**ep, "rewards": ep["rewards"] + 1e-4} for ep in episodes]
    assert fp.compare(fp.fingerprint(close), reference) == []  # rounding
    assert fp.fingerprint(close)["sha256"] != reference["sha256"]
    far = [{**ep, "rewards": ep["rewards"] + 0.5} for ep in episodes]
    assert "3 of 3 episode returns differ" in fp.compare(fp.fingerprint(far), reference)[0]
    wide = [{**ep, "observations": np.zeros((4, 5))} for ep in episodes]
    assert "observation_shape [5] vs [3]" in fp.compare(fp.fingerprint(wide), reference)[0]


def test_train_behaviour_locally_is_still_available(tmp_path, monkeypatch):
    tiny = references.EnvRecipe("Pendulum-v1", 200, dataset_steps=100, checkpoint_every=100, eval_episodes=1, ref_episodes=1,
                             sac_kwargs={"learning_starts": 100, "policy_kwargs": {"net_arch": [8]}})  # fmt: skip
    monkeypatch.setitem(references.RECIPE_ENVS, "pendulum", tiny)
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    ds = recipes.make_dataset("sb3-offline/pendulum/medium-v0", verbose=0, train_behaviour=True)
    assert ds.storage.metadata["sb3_offline_behaviour"] == "trained locally" and ds.total_steps == 100
    assert os.path.isdir(recipes.behaviour_dir("pendulum", 0))
    assert len(load_offline_data(ds.id)) == 100


@pytest.mark.parametrize("grid", [None, 16])
def test_pin_behaviour_writes_files_that_build_to_their_reference(tmp_path, monkeypatch, grid):
    """What a pinned recipe ships (``rollouts.npz`` only where the collections are played again, not where they act
    on the float64 grid), and a build from it gives the reference's bytes."""
    tiny = references.EnvRecipe("Pendulum-v1", 200, dataset_steps=200, checkpoint_every=100, eval_episodes=1, ref_episodes=1,
                             sac_kwargs={"learning_starts": 100, "policy_kwargs": {"net_arch": [8]}},
                             action_grid_bits=grid)  # fmt: skip
    monkeypatch.setitem(references.RECIPE_ENVS, "tiny", tiny)
    folder = pinning.pin_behaviour("tiny", str(tmp_path / "pinned"), verbose=0)
    assert sorted(os.listdir(folder)) == sorted([*tiny.pinned_files, "reference.json"])
    assert references.PINNED_DIR != str(tmp_path / "pinned")  # restored
    monkeypatch.setattr(references, "PINNED_DIR", str(tmp_path / "pinned"))
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "data"))
    ds = _build("tiny", "medium")
    assert ds.storage.metadata[fp.FINGERPRINT_KEY]["sha256"] == json.load(open(os.path.join(folder, "reference.json")))[
        "fingerprints"]["medium"]["sha256"]  # fmt: skip
    actions = np.concatenate([ep.actions for ep in ds.iterate_episodes()])
    assert np.any(actions * 2**16 != np.round(actions * 2**16)) == (grid is None)
    if grid is not None:
        with pytest.raises(ValueError, match="act on a float64 grid .* there are none to record"):
            pinning.record_rollouts(folder, "tiny")


def test_a_sac_behaviour_on_the_float64_grid_takes_predict_s_stochastic_action():
    """``float64_gridded_sac``: SAC's stochastic action (the same distribution as ``predict``; from the same torch
    seed, the float64 normal draws are float32's to about 1e-6), on multiples of 2**-16, in the action space's scale;
    and another implementation (a batched float64 forward in torch; the actor's is NumPy's) puts none of 2,000
    actions on another grid point."""
    import torch as th
    from stable_baselines3 import SAC

    from sb3_offline.datasets.actors import float64_gridded_sac

    th.set_num_threads(1)
    model = SAC("MlpPolicy", "Pendulum-v1", seed=0, policy_kwargs={"net_arch": [32, 32]}, device="cpu")
    observations = np.random.default_rng(0).normal(size=(2_000, 3)).astype(np.float32)
    act = float64_gridded_sac(model, 16)
    th.manual_seed(5)
    mine = np.array([act(o) for o in observations])
    th.manual_seed(5)
    theirs = np.array([model.predict(o, deterministic=False)[0] for o in observations])
    assert mine.dtype == np.float32 and mine.shape == (2_000, 1)
    assert np.all(np.abs(mine) <= 2.0) and np.max(np.abs(mine)) > 1.0  # Pendulum's torque is in [-2, 2]
    np.testing.assert_allclose(mine, theirs, atol=2 * 2.0**-16 + 1e-5)
    scaled = mine / 2.0
    np.testing.assert_array_equal(scaled * 2**16, np.round(scaled * 2**16))
    actor = __import__("copy").deepcopy(model.actor).double()
    th.manual_seed(5)
    noise = th.cat([th.randn(1, 1, dtype=th.float64) for _ in observations])  # the actor's draws, one at a time
    with th.no_grad():
        latent = actor.latent_pi(actor.features_extractor(th.as_tensor(observations).double()))
        log_std = th.clamp(actor.log_std(latent), -20, 2)
        batched = th.tanh(actor.mu(latent) + log_std.exp() * noise).numpy()
    np.testing.assert_array_equal(np.round(batched * 2**16) / 2**16, scaled)
    with pytest.raises(TypeError, match="needs an SB3 SAC with an MlpPolicy and no gSDE"):
        float64_gridded_sac(SAC("MlpPolicy", "Pendulum-v1", use_sde=True, device="cpu"), 16)
    elu = SAC("MlpPolicy", "Pendulum-v1", policy_kwargs={"net_arch": [8], "activation_fn": th.nn.ELU}, device="cpu")
    with pytest.raises(TypeError, match="takes Linear, ReLU and Tanh layers, not ELU"):
        float64_gridded_sac(elu, 16)


def test_a_dqn_behaviour_takes_its_greedy_action_from_float64_q_values():
    """Q-values a quarter float32 ulp apart tie in float32 (and which one wins then depends on the processor's
    kernels); the collection's actor decides them in float64, and keeps DQN's epsilon-greedy draws otherwise."""
    import gymnasium as gym
    import torch as th
    from stable_baselines3 import DQN

    from sb3_offline.datasets.actors import make_actor

    env = gym.make("CartPole-v1")
    model = DQN("MlpPolicy", env, policy_kwargs={"net_arch": []}, seed=0)
    layer = model.q_net.q_net[0]
    with th.no_grad():  # Q0 = o0, Q1 = o0 + o1
        layer.weight.zero_()
        layer.bias.zero_()
        layer.weight[0, 0] = layer.weight[1, 0] = layer.weight[1, 1] = 1.0
    obs = np.array([1.0, 2.0**-25, 0.0, 0.0], dtype=np.float32)
    assert model.predict(obs, deterministic=True)[0] == 0  # float32: 1 + 2^-25 rounds to 1, a tie, the first wins
    assert make_actor(model, env, deterministic=True)(obs) == 1
    model.exploration_rate = 0.5
    rng_state = model.action_space.np_random.bit_generator.state
    np.random.seed(3)
    expected = [model.predict(np.zeros(4, np.float32))[0] for _ in range(50)]
    model.action_space.np_random.bit_generator.state = rng_state
    np.random.seed(3)
    actor = make_actor(model, env)
    assert [actor(np.zeros(4, np.float32)) for _ in range(50)] == expected and 0 < np.mean(expected) < 1
    frozen = DQN("MlpPolicy", gym.make("FrozenLake-v1"), seed=0)  # a Discrete observation: SB3 one-hot encodes it
    assert make_actor(frozen, frozen.get_env(), deterministic=True)(np.int64(3)) == frozen.predict(3, deterministic=True)[0]



@pytest.mark.parametrize("env_id", ["Pendulum-v1", "HalfCheetah-v5"])
def test_a_behaviour_run_kept_as_its_actions_plays_back_to_its_replay_buffer(env_id, tmp_path):
    """``replay_actions_only`` recipes (HalfCheetah) ship the behaviour run's actions and first reset seed only: played
    again, they give back SB3's replay buffer bit for bit, episode ends included; a changed action is caught."""
    import torch as th
    from stable_baselines3 import SAC

    from sb3_offline.datasets.checks import DatasetError

    th.set_num_threads(1)
    model = SAC("MlpPolicy", env_id, seed=3, learning_starts=50, policy_kwargs={"net_arch": [16]}, device="cpu")
    model.learn(260 if env_id == "Pendulum-v1" else 1100)  # Pendulum's episodes end at 200 steps, HalfCheetah's 1000
    rb, n = model.replay_buffer, model.replay_buffer.pos
    replay = {"observations": rb.observations[:n, 0], "next_observations": rb.next_observations[:n, 0],
              "actions": model.policy.unscale_action(rb.actions[:n, 0]), "rewards": rb.rewards[:n, 0],
              "dones": rb.dones[:n, 0], "timeouts": rb.timeouts[:n, 0]}  # fmt: skip
    assert replay["dones"].sum() == 1
    compact = recipes.compact_replay(replay, env_id, 3)
    assert sorted(compact) == ["actions", "first_reset_seed", "sha256"]
    again = recipes.replay_transitions(env_id, compact["actions"], int(compact["first_reset_seed"]))
    for key, value in replay.items():
        np.testing.assert_array_equal(again[key], value)
    # medium-replay plays them again, checked against the digest of what the pinning machine got
    folder = tmp_path / "behaviour"
    folder.mkdir()
    np.savez_compressed(folder / "replay.npz", **compact)
    recipe = references.EnvRecipe(env_id, 0, 0, 1, replay_actions_only=True)
    loaded = recipes.load_replay(str(folder), recipe)
    assert all(np.array_equal(loaded[k], replay[k]) for k in replay)
    np.savez_compressed(folder / "replay.npz", **{**compact, "sha256": np.array("0" * 64)})
    with pytest.raises(DatasetError, match="gave other transitions than on the machine that pinned them"):
        recipes.load_replay(str(folder), recipe)
    changed = {**replay, "actions": replay["actions"].copy()}
    changed["actions"][5] *= 0.5
    with pytest.raises(ValueError, match="does not give back its observations"):
        recipes.compact_replay(changed, env_id, 3)


def test_a_pinned_checkpoint_keeps_what_acting_needs(tmp_path):
    """``acting_only``: the shipped behaviour zips act as the trained model does (the same stochastic actions from the
    same torch seed) with their critics zeroed and compressed away, and still load as SB3 models."""
    import torch as th
    from stable_baselines3 import SAC

    th.set_num_threads(1)
    model = SAC("MlpPolicy", "Pendulum-v1", seed=0, learning_starts=10, policy_kwargs={"net_arch": [64, 64]}, device="cpu")
    model.learn(30)
    path = str(tmp_path / "behaviour.zip")
    model.save(path)
    before = os.path.getsize(path)
    pinning.acting_only(path, SAC)
    assert os.path.getsize(path) < before / 2
    loaded = SAC.load(path, device="cpu")
    assert all(float(p.abs().max()) == 0.0 for p in loaded.policy.critic.parameters())
    observations = np.random.default_rng(0).normal(size=(20, 3)).astype(np.float32)
    th.manual_seed(1)
    mine = loaded.predict(observations, deterministic=False)[0]
    th.manual_seed(1)
    np.testing.assert_array_equal(mine, model.predict(observations, deterministic=False)[0])


def test_a_failed_reference_build_leaves_the_reference_as_it_was(tmp_path, monkeypatch):
    shutil.copytree(os.path.join(references.PINNED_DIR, "pendulum"), tmp_path / "pendulum")
    before = (tmp_path / "pendulum" / "reference.json").read_bytes()

    def broken(*args, **kwargs):
        raise RuntimeError("the build failed")

    monkeypatch.setattr(pinning, "make_dataset", broken)
    with pytest.raises(RuntimeError, match="the build failed"):
        pinning.write_reference("pendulum", str(tmp_path), verbose=0)
    assert (tmp_path / "pendulum" / "reference.json").read_bytes() == before


def test_pin_script_refuses_to_record_rollouts_for_a_grid_env_and_leaves_its_files(tmp_path):
    """``scripts/pin_recipes.py --record-rollouts`` on an env whose collections act on the float64 grid exits
    non-zero, naming the env and why, before it writes anything."""
    import subprocess
    import sys

    grid_env = next(env for env in PINNED if references.RECIPE_ENVS[env].action_grid_bits is not None)
    out = tmp_path / "pinned"
    shutil.copytree(references.pinned_folder(grid_env), out / grid_env)
    before = {name: (out / grid_env / name).read_bytes() for name in os.listdir(out / grid_env)}
    script = os.path.join(os.path.dirname(__file__), os.pardir, "scripts", "pin_recipes.py")
    done = subprocess.run([sys.executable, script, grid_env, "--record-rollouts", "--out", str(out)],
                          capture_output=True, text=True, timeout=300, env={**os.environ, "OMP_NUM_THREADS": "1"})  # fmt: skip
    assert done.returncode == 1
    assert f"{grid_env}: {grid_env}'s medium and expert collections act on a float64 grid" in done.stderr
    assert {name: (out / grid_env / name).read_bytes() for name in os.listdir(out / grid_env)} == before
