import os

import gymnasium as gym
import numpy as np
import pytest
from minari.data_collector import EpisodeBuffer

from sb3_offline.common.buffers import discounted_returns_to_go
from sb3_offline.datasets import (
    DatasetError,
    DatasetNotFoundError,
    collect_dataset,
    load_offline_data,
    normalized_score,
    write_dataset,
)
from sb3_offline.datasets.recipes import replay_episodes
from sb3_offline.datasets.references import is_recipe_id, parse_recipe_id


def test_loader_matches_raw_minari_episodes(toy_dataset):
    data = load_offline_data(toy_dataset.id)
    assert len(data) == toy_dataset.total_steps == 500
    low, high = toy_dataset.action_space.low, toy_dataset.action_space.high
    pos = 0
    for k, ep in enumerate(toy_dataset.iterate_episodes()):
        t = len(ep.rewards)
        sl = slice(pos, pos + t)
        np.testing.assert_array_equal(data.observations[sl], ep.observations[:-1].astype(np.float32))
        np.testing.assert_array_equal(data.next_observations[sl], ep.observations[1:].astype(np.float32))
        np.testing.assert_allclose(data.actions[sl], (2 * (ep.actions - low) / (high - low) - 1), atol=1e-6)
        np.testing.assert_array_equal(data.rewards[sl], ep.rewards.astype(np.float32))
        np.testing.assert_array_equal(data.terminations[sl], ep.terminations)
        np.testing.assert_array_equal(data.truncations[sl], ep.truncations)
        assert data.episode_ends[k] == pos + t
        pos += t
    assert data.observations.dtype == np.float32
    # The env asserts both kinds of end; the last episode is cut at n_steps and marked truncated.
    assert data.terminations.sum() > 0 and data.truncations.sum() > 0
    assert data.truncations[-1] == 1 and data.terminations[-1] == 0
    assert data.actions.min() >= -1 and data.actions.max() <= 1
    # ToyWalk's bounds are [-3, 1]: an action of -1 (env) is 0 (scaled); the raw and scaled sets differ.
    assert not np.allclose(data.actions[:, 0], np.concatenate([ep.actions[:, 0] for ep in toy_dataset.iterate_episodes()]))


def test_collect_is_reproducible_and_refuses_overwrite(minari_root, toy_dataset):
    with pytest.raises(FileExistsError, match="overwrite=True"):
        collect_dataset(toy_dataset.id, "ToyWalk-v0", n_steps=10)
    again = collect_dataset("tests/toywalk/again-v0", "ToyWalk-v0", "random", n_steps=500, seed=3)
    a, b = load_offline_data(toy_dataset.id), load_offline_data(again.id)
    np.testing.assert_array_equal(a.packed[:, :-1], b.packed[:, :-1])
    replaced = collect_dataset("tests/toywalk/again-v0", "ToyWalk-v0", "random", n_episodes=3, seed=4, overwrite=True)
    assert replaced.total_episodes == 3
    assert not [d for d in os.listdir(minari_root) if d.startswith(".tmp-")], "temporary folders left behind"


def test_collect_from_sb3_model_and_callable(minari_root):
    from stable_baselines3 import SAC

    model = SAC("MlpPolicy", "ToyWalk-v0", seed=0, device="cpu")
    ds = collect_dataset("tests/toywalk/sac-v0", "ToyWalk-v0", model, n_episodes=2, deterministic=True)
    assert ds.total_episodes == 2
    ds2 = collect_dataset("tests/toywalk/const-v0", "ToyWalk-v0", lambda obs: np.array([1.0], np.float32), n_steps=30)
    data = load_offline_data(ds2.id)
    np.testing.assert_allclose(data.actions, 1.0)  # the upper bound scales to +1
    assert ds2.recover_environment(eval_env=True).spec.id == "ToyWalk-v0"


def test_normalized_score_uses_reference_scores(toy_dataset):
    np.testing.assert_allclose(normalized_score(toy_dataset.id, [-5.0, 0.0, 5.0]), [0.0, 50.0, 100.0])
    assert normalized_score(load_offline_data(toy_dataset.id), 2.5) == pytest.approx(75.0)


def test_an_unknown_dataset_suggests_the_closest_ids_and_where_to_see_them_all(toy_dataset):
    with pytest.raises(DatasetNotFoundError) as info:
        load_offline_data("nobody/nothing/none-v0")
    message = str(info.value)
    assert "sb3-offline datasets lists" in message and "collect" in message
    assert "sb3-offline/pendulum/medium-v0" not in message  # no list of every recipe id
    with pytest.raises(DatasetNotFoundError, match=f"Did you mean: {toy_dataset.id}"):  # a local one
        load_offline_data(toy_dataset.id.replace("random", "randm"))
    with pytest.raises(DatasetNotFoundError, match="Did you mean: sb3-offline/acrobot/expert-v0"):  # a recipe
        load_offline_data("sb3-offline/acrobat/expert-v0")


def _episode(obs, actions, rewards, term=None):
    t = len(rewards)
    return EpisodeBuffer(
        id=0,
        observations=np.asarray(obs, np.float32),
        actions=np.asarray(actions, np.float32),
        rewards=np.asarray(rewards, np.float64),
        terminations=np.zeros(t, bool) if term is None else np.asarray(term),
        truncations=np.r_[np.zeros(t - 1, bool), True],
    )


def test_nan_in_data_names_field_and_count(minari_root):
    obs = np.zeros((4, 2))
    ep = _episode(obs, np.zeros((3, 1)), [0.0, np.nan, np.inf])
    ds = write_dataset("tests/toywalk/nan-v0", [ep], "ToyWalk-v0")
    with pytest.raises(DatasetError, match=r"'rewards' holds 2 NaN or inf"):
        load_offline_data(ds.id)


def test_empty_dataset_is_an_error(toy_dataset):
    empty = toy_dataset.filter_episodes(lambda ep: False)
    with pytest.raises(DatasetError, match="empty"):
        load_offline_data(empty)


def test_unsupported_spaces_are_refused(minari_root):
    from sb3_offline import IQL

    with pytest.raises(DatasetError, match="Discrete actions"):
        IQL("MlpPolicy", "CartPole-v1")
    # Dict observations are flattened (tests/test_published.py); Tuple ones are still refused.
    with pytest.raises(DatasetError, match="Tuple observations"):
        collect_dataset(
            "tests/tuple/none-v0",
            gym.wrappers.TransformObservation(
                gym.make("Pendulum-v1"), lambda o: (o,), gym.spaces.Tuple((gym.make("Pendulum-v1").observation_space,))
            ),
            n_steps=5,
        )


def test_returns_to_go_by_hand():
    # episode 1 terminates after 3 steps, episode 2 is truncated after 2: no bootstrap in either.
    rewards = np.array([1.0, 2.0, 3.0, 10.0, 20.0], np.float32)
    g = 0.9
    expected = [1 + g * 2 + g * g * 3, 2 + g * 3, 3, 10 + g * 20, 20]
    np.testing.assert_allclose(discounted_returns_to_go(rewards, np.array([3, 5]), g), expected, rtol=1e-6)


def test_recipe_ids_parse():
    assert parse_recipe_id("sb3-offline/halfcheetah/medium-replay-v0") == ("halfcheetah", "medium-replay")
    assert is_recipe_id("sb3-offline/mountaincar-continuous/random-v0")
    assert not is_recipe_id("sb3-offline/pendulum/medium-v1") and not is_recipe_id("D4RL/pen/human-v2")


def test_replay_episodes_split_at_dones():
    replay = {
        "observations": np.arange(6, dtype=np.float32).reshape(6, 1),
        "next_observations": np.arange(1, 7, dtype=np.float32).reshape(6, 1),
        "actions": np.zeros((6, 1), np.float32),
        "rewards": np.ones(6, np.float32),
        "dones": np.array([0, 1, 0, 0, 1, 0], np.float32),
        "timeouts": np.array([0, 0, 0, 0, 1, 0], np.float32),
    }
    eps = replay_episodes(replay)
    assert [len(e.rewards) for e in eps] == [2, 3, 1]
    assert list(eps[0].terminations) == [False, True] and not eps[0].truncations.any()
    assert list(eps[1].truncations) == [False, False, True] and not eps[1].terminations.any()
    assert eps[2].truncations[-1]  # cut at the end of the replay data
    np.testing.assert_array_equal(eps[1].observations[:, 0], [2, 3, 4, 5])


def test_pendulum_recipe_is_d4rl_like(pendulum_medium):
    data = load_offline_data(pendulum_medium.id)
    meta = data.metadata
    assert meta["ref_min_score"] < meta["ref_max_score"]
    score = normalized_score(data, data.episode_returns().mean())
    # The medium policy sits between random and expert.
    assert 5 < score < 80, score
    assert pendulum_medium.recover_environment(eval_env=True).spec.id == "Pendulum-v1"


def test_recipes_are_deterministic_for_a_seed(tmp_path, monkeypatch):
    """A whole recipe pipeline at toy scale, built twice in two roots: the same arrays."""
    from sb3_offline.datasets import recipes, references

    toy = references.EnvRecipe(
        "ToyWalk-v0",
        sac_steps=300,
        dataset_steps=200,
        checkpoint_every=100,
        eval_episodes=2,
        ref_episodes=2,
        sac_kwargs={"learning_starts": 100},
    )
    monkeypatch.setitem(references.RECIPE_ENVS, "toywalk", toy)
    built = []
    for name in ("a", "b"):
        monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / name))
        for kind in ("medium-replay", "medium-expert"):
            recipes.make_dataset(f"sb3-offline/toywalk/{kind}-v0", seed=1, verbose=0)
        built.append(
            {kind: load_offline_data(f"sb3-offline/toywalk/{kind}-v0") for kind in ("medium-replay", "medium-expert")}
        )
    for kind in ("medium-replay", "medium-expert"):
        np.testing.assert_array_equal(built[0][kind].packed[:, :-1], built[1][kind].packed[:, :-1])
        assert built[0][kind].metadata["ref_max_score"] == built[1][kind].metadata["ref_max_score"]
    assert len(built[0]["medium-expert"]) == 400  # medium + expert, 200 each


class _Broken(gym.Wrapper):
    """ToyWalk whose reward (or observation) is NaN at step 3 of episode 1."""

    def __init__(self, field):
        super().__init__(gym.make("ToyWalk-v0"))
        self.field, self.episode = field, -1

    def reset(self, **kwargs):
        self.episode, self.t = self.episode + 1, 0
        return self.env.reset(**kwargs)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.t += 1
        if self.episode == 1 and self.t == 3:
            if self.field == "rewards":
                reward = np.nan
            else:
                obs = np.array([np.inf, 0.0], np.float32)
        return obs, reward, terminated, truncated, info


@pytest.mark.parametrize("field", ["rewards", "observations"])
def test_collect_refuses_nan_or_inf_values_before_writing(minari_root, field):
    from sb3_offline.datasets.on_disk import dataset_state

    dataset_id = f"tests/toywalk/broken-{field}-v0"
    step = 2 if field == "rewards" else 3  # transition 2's reward, or the observation after 3 steps (transition 3's)
    with pytest.raises(DatasetError, match=rf"field '{field}' holds 1 NaN or inf values.*episode 1, step {step}"):
        collect_dataset(dataset_id, _Broken(field), lambda obs: np.array([0.5], np.float32), n_episodes=3, seed=0)
    assert dataset_state(dataset_id) == "absent"


def test_collect_refuses_actions_outside_the_action_space_before_writing(minari_root):
    from sb3_offline.datasets.on_disk import dataset_state

    with pytest.raises(DatasetError, match=r"30 of 30 transitions .* outside the action space.*episode 0, step 0"):
        collect_dataset("tests/toywalk/wild-v0", "ToyWalk-v0", lambda obs: np.array([5.0], np.float32), n_steps=30)
    assert dataset_state("tests/toywalk/wild-v0") == "absent"


def test_an_expert_reference_below_the_random_one_is_warned_of(minari_root, recwarn):
    with pytest.warns(UserWarning, match="below the random one.*run backwards"):
        collect_dataset("tests/refs/backwards-v0", "ToyWalk-v0", "random", n_steps=30, ref_min_score=1.0,
                        ref_max_score=-1.0)  # fmt: skip
    collect_dataset("tests/refs/forwards-v0", "ToyWalk-v0", "random", n_steps=30, ref_min_score=-1.0, ref_max_score=1.0)
    assert not [w for w in recwarn if "run backwards" in str(w.message)]


def test_the_create_extra_is_minari_s_own():
    tomllib = pytest.importorskip("tomllib")
    with open(os.path.join(os.path.dirname(__file__), "..", "pyproject.toml"), "rb") as f:
        extras = tomllib.load(f)["project"]["optional-dependencies"]
    assert [r for r in extras["create"] if r.startswith("minari[create]")], extras["create"]


def test_minari_s_data_collector_writes_a_dataset_the_algorithms_train_on(minari_root):
    pytest.importorskip("jax")  # pip install "sb3-offline[create]"
    from minari import DataCollector

    from sb3_offline import IQL

    env = DataCollector(gym.make("Pendulum-v1"))
    env.reset(seed=0)
    for _ in range(300):
        *_, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()
    env.create_dataset("tests/collector/random-v0", algorithm_name="random")
    assert len(load_offline_data("tests/collector/random-v0")) == 300
    IQL("MlpPolicy", None, dataset="tests/collector/random-v0", offline_steps=5, batch_size=32).learn()
