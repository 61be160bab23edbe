"""Discrete actions: the data path (Discrete datasets) and DiscreteCQL on SB3's DQN network."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces

from sb3_offline import IQL, DiscreteCQL
from sb3_offline.common.buffers import OfflineReplayBufferSamples
from sb3_offline.datasets import collect_dataset, load_offline_data
from sb3_offline.datasets.checks import DatasetError, check_discrete_actions
from sb3_offline.datasets.layout import PackedLayout
from sb3_offline.datasets.loading import OfflineData
from sb3_offline.discrete import DiscreteBCQ, DiscreteIQL, DiscreteQRCQL


def test_a_discrete_dataset_loads_as_action_indices(cartpole_random):
    data = load_offline_data(cartpole_random.id)
    assert data.action_space == spaces.Discrete(2) and data.actions.shape == (1000, 1)
    stored = np.concatenate([ep.actions for ep in cartpole_random.iterate_episodes()])
    np.testing.assert_array_equal(data.actions[:, 0], stored)  # indices as they are, not scaled to [-1, 1]
    with pytest.raises(DatasetError, match=r"not indices of Discrete\(3\).*episode 0, step 1"):
        check_discrete_actions(np.array([[0.0], [3.0], [1.0]]), spaces.Discrete(3), "X", np.array([3]))
    with pytest.raises(DatasetError, match="not indices"):
        check_discrete_actions(np.array([[0.5]]), spaces.Discrete(3), "X")


def test_each_algorithm_takes_its_kind_of_actions(cartpole_random, pendulum_small):
    with pytest.raises(DatasetError, match="Discrete actions.*use DiscreteCQL"):
        IQL("MlpPolicy", None, dataset=cartpole_random.id)
    with pytest.raises(DatasetError, match="takes"):
        DiscreteCQL("MlpPolicy", None, dataset=pendulum_small.id)
    with pytest.raises(DatasetError, match="does not match"):
        DiscreteCQL("MlpPolicy", gym.make("Acrobot-v1"), dataset=cartpole_random.id)


def _batch(model, n: int = 6, seed: int = 0) -> OfflineReplayBufferSamples:
    g = th.Generator().manual_seed(seed)
    obs_dim = model.observation_space.shape[0]
    return OfflineReplayBufferSamples(
        observations=th.randn(n, obs_dim, generator=g), actions=th.randint(0, 2, (n, 1), generator=g).float(),
        next_observations=th.randn(n, obs_dim, generator=g), dones=th.tensor([[0.0], [1.0], [0.0], [0.0], [1.0], [0.0]]),
        rewards=th.randn(n, 1, generator=g),
    )  # fmt: skip


def test_the_loss_against_a_brute_force_computation(cartpole_random):
    model = DiscreteCQL("MlpPolicy", None, dataset=cartpole_random.id, offline_steps=0, seed=0)
    # Different target and online weights, so that Double DQN's choice and valuation come from different nets.
    with th.no_grad():
        for p in model.policy.q_net_target.parameters():
            p.add_(0.1 * th.randn_like(p))
    data = _batch(model)
    terms = model.losses(data)
    td, penalty = terms["loss/td"], terms["train/cql_penalty"]
    q, q_target = model.policy.q_net, model.policy.q_net_target
    td_terms, penalty_terms = [], []
    with th.no_grad():
        for i in range(6):
            values = q(data.observations[i : i + 1])[0].tolist()
            a = int(data.actions[i, 0])
            next_online = q(data.next_observations[i : i + 1])[0].tolist()
            best = max(range(2), key=lambda k: next_online[k])
            y = float(data.rewards[i, 0]) + 0.99 * (1 - float(data.dones[i, 0])) * float(
                q_target(data.next_observations[i : i + 1])[0, best]
            )
            err = values[a] - y
            td_terms.append(0.5 * err**2 if abs(err) < 1 else abs(err) - 0.5)  # Huber, beta 1
            penalty_terms.append(np.log(sum(np.exp(v) for v in values)) - values[a])
    assert float(td.detach()) == pytest.approx(np.mean(td_terms), rel=1e-5)
    assert float(penalty.detach()) == pytest.approx(np.mean(penalty_terms), rel=1e-5)


def test_qr_cql_s_loss_against_a_brute_force_computation(cartpole_random):
    """Quantile-Huber TD (kappa 1, summed over the current quantiles, averaged over the target ones and the batch;
    the target net's quantile mean picks the next action) plus the penalty on the quantile mean."""
    model = DiscreteQRCQL("MlpPolicy", None, dataset=cartpole_random.id, offline_steps=0, seed=0,
                          policy_kwargs={"n_quantiles": 5, "net_arch": [16]})  # fmt: skip
    with th.no_grad():
        for p in model.policy.quantile_net_target.parameters():
            p.add_(0.1 * th.randn_like(p))
    data = _batch(model)
    terms = model.losses(data)
    z, z_target, n = model.policy.quantile_net, model.policy.quantile_net_target, 5
    taus = [(k + 0.5) / n for k in range(n)]
    td_terms, penalty_terms = [], []
    with th.no_grad():
        for i in range(6):
            now = z(data.observations[i : i + 1])[0]  # [n, 2]
            nxt = z_target(data.next_observations[i : i + 1])[0]
            a = int(data.actions[i, 0])
            best = max(range(2), key=lambda k: float(nxt[:, k].mean()))
            ys = [float(data.rewards[i, 0]) + 0.99 * (1 - float(data.dones[i, 0])) * float(nxt[j, best]) for j in range(n)]
            total = 0.0
            for k in range(n):  # current quantile k
                for y in ys:  # target sample
                    u = y - float(now[k, a])
                    huber = 0.5 * u**2 if abs(u) <= 1 else abs(u) - 0.5
                    total += abs(taus[k] - (u < 0)) * huber / n
            td_terms.append(total)
            q = [float(now[:, k].mean()) for k in range(2)]
            penalty_terms.append(np.log(sum(np.exp(v) for v in q)) - q[a])
    assert float(terms["loss/td"].detach()) == pytest.approx(np.mean(td_terms), rel=1e-5)
    assert float(terms["train/cql_penalty"]) == pytest.approx(np.mean(penalty_terms), rel=1e-5)
    assert model.policy.optimizer.defaults["eps"] == pytest.approx(0.01 / 32)  # the authors' Adam epsilon


def _one_action_data() -> OfflineData:
    """A 2-action toy whose data always takes action 0: 20 episodes of 10 steps, reward 1, random 2-D states."""
    rng = np.random.default_rng(0)
    obs_space = spaces.Box(-np.inf, np.inf, (2,), np.float32)
    layout = PackedLayout.of(obs_space, spaces.Discrete(2))
    packed = np.zeros((200, layout.width), np.float32)
    cols = layout.fields(packed)
    cols["observations"][:] = rng.normal(size=(200, 2))
    cols["next_observations"][:] = rng.normal(size=(200, 2))
    cols["rewards"][:] = 1.0
    cols["terminations"][9::10] = 1.0
    return OfflineData(packed, np.arange(10, 201, 10), obs_space, spaces.Discrete(2), "tests/one-action")


@pytest.mark.parametrize("rows,n", [(7, 5), (32, 200)])
def test_the_quantile_huber_td_is_sb3_contrib_s_loss(rows, n):
    """The fused quantile-Huber loss against sb3-contrib's ``quantile_huber_loss``: the same value and gradient, on
    pairs on both sides of kappa = 1 and of zero."""
    from sb3_contrib.common.utils import quantile_huber_loss

    from sb3_offline.discrete.qrcql import quantile_huber_td

    gen = th.Generator().manual_seed(rows)
    target = th.randn(rows, n, generator=gen) * 2.0
    grads, values = [], []
    for loss in (lambda c: quantile_huber_loss(c, target, sum_over_quantiles=True), lambda c: quantile_huber_td(c, target)):
        current = (th.randn(rows, n, generator=th.Generator().manual_seed(0)) * 2.0).requires_grad_()
        value = loss(current)
        value.backward()
        values.append(value.item())
        grads.append(current.grad)
    assert values[1] == pytest.approx(values[0], rel=1e-6)
    assert th.equal(grads[1], grads[0])


@pytest.mark.parametrize("cls", [DiscreteCQL, DiscreteQRCQL])
def test_the_penalty_pushes_down_the_action_the_data_never_takes(cls):
    data = _one_action_data()
    gaps = {}
    extra = {"policy_kwargs": {"n_quantiles": 10}} if cls is DiscreteQRCQL else {}
    for alpha in (0.0, 1.0):
        model = cls("MlpPolicy", None, dataset=data, offline_steps=300, cql_alpha=alpha, learning_rate=1e-3,
                    target_update_interval=50, seed=0, **extra)  # fmt: skip
        model.learn()
        with th.no_grad():
            q = model.policy.q_estimate(th.as_tensor(data.observations), th.zeros(len(data), 1))
            q = th.cat([q, model.policy.q_estimate(th.as_tensor(data.observations), th.ones(len(data), 1))], dim=1)
        gaps[alpha] = float((q[:, 1] - q[:, 0]).mean())
        if alpha:
            assert (model.predict(data.observations, deterministic=True)[0] == 0).all()
    assert gaps[1.0] < gaps[0.0] - 0.5 and gaps[1.0] < -0.5, gaps


@pytest.mark.parametrize("cls", [DiscreteCQL, DiscreteBCQ, DiscreteIQL, DiscreteQRCQL])
def test_save_load_continues_bit_for_bit(cartpole_random, tmp_path, cls):
    def make():
        extra = {} if cls is DiscreteIQL else {"target_update_interval": 20}  # IQL's targets follow by Polyak averaging
        if cls is DiscreteQRCQL:
            extra["policy_kwargs"] = {"n_quantiles": 8}
        return cls("MlpPolicy", None, dataset=cartpole_random.id, offline_steps=60, seed=3, **extra)

    straight = make().learn()
    half = make().learn(30)
    half.save(tmp_path / "model.zip")
    resumed = cls.load(tmp_path / "model.zip").learn()
    assert resumed.num_timesteps == 60
    for p, q in zip(straight.policy.parameters(), resumed.policy.parameters()):
        th.testing.assert_close(p, q, rtol=0, atol=0)


def test_offline_then_online_with_dqn_s_exploration(cartpole_random):
    offline = DiscreteCQL("MlpPolicy", None, dataset=cartpole_random.id, offline_steps=20, seed=0).learn()
    states = load_offline_data(cartpole_random.id).observations[:200]
    greedy = offline.policy.q_net(th.as_tensor(states)).argmax(1).numpy()
    np.testing.assert_array_equal(offline.predict(states)[0], greedy)  # no exploration before the online phase
    env = gym.make("CartPole-v1")
    model = DiscreteCQL("MlpPolicy", env, dataset=cartpole_random.id, offline_steps=50, online_steps=400, seed=0,
                        exploration_fraction=0.5)  # fmt: skip
    model.learn(250)  # 50 offline, then 200 of the 400 online steps: epsilon has fallen to the end of its schedule
    assert model.replay_buffer.n_online == 200
    assert model.exploration_rate == pytest.approx(0.05)
    obs = env.observation_space.sample()[None]
    greedy = model.policy.q_net(th.as_tensor(obs)).argmax(1).numpy()
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], greedy)
    model.exploration_rate = 1.0
    draws = {int(model.predict(obs)[0][0]) for _ in range(50)}
    assert draws == {0, 1}  # epsilon 1: uniform random


def test_bcq_s_loss_against_a_brute_force_computation(cartpole_random):
    model = DiscreteBCQ("MlpPolicy", None, dataset=cartpole_random.id, offline_steps=0, seed=0, threshold=0.3)
    data = _batch(model)
    terms = model.losses(data)
    policy = model.policy
    nll, reg, td_terms = [], [], []
    with th.no_grad():
        for i in range(6):
            logits = policy.imitator_logits(data.observations[i : i + 1])[0].tolist()
            a = int(data.actions[i, 0])
            nll.append(np.log(sum(np.exp(v) for v in logits)) - logits[a])
            reg.append(np.mean(np.square(logits)))
            # The next action: the best Q among the actions whose imitator probability is > 0.3 x the largest.
            nxt = data.next_observations[i : i + 1]
            probs = np.exp(policy.imitator_logits(nxt)[0].numpy())
            allowed = [k for k in range(2) if probs[k] / probs.max() > 0.3]
            q_next = policy.q_net(nxt)[0].tolist()
            best = max(allowed, key=lambda k: q_next[k])
            y = float(data.rewards[i, 0]) + 0.99 * (1 - float(data.dones[i, 0])) * float(policy.q_net_target(nxt)[0, best])
            err = float(policy.q_net(data.observations[i : i + 1])[0, a]) - y
            td_terms.append(0.5 * err**2 if abs(err) < 1 else abs(err) - 0.5)
    assert float(terms["loss/imitation"].detach()) == pytest.approx(np.mean(nll) + 0.01 * np.mean(reg), rel=1e-5)
    assert float(terms["loss/td"].detach()) == pytest.approx(np.mean(td_terms), rel=1e-5)


def test_bcq_keeps_to_the_actions_the_data_takes():
    data = _one_action_data()
    model = DiscreteBCQ("MlpPolicy", None, dataset=data, offline_steps=200, learning_rate=1e-3, seed=0)
    model.learn()
    # d3rlpy's default logit weight 0.5 caps the imitator's gap near 1.04 on two actions: the unseen action stays allowed
    capped = DiscreteBCQ("MlpPolicy", None, dataset=data, offline_steps=200, learning_rate=1e-3, seed=0,
                         imitation_beta=0.5).learn()  # fmt: skip
    with th.no_grad():
        logits = capped.policy.imitator_logits(th.as_tensor(data.observations))
    assert float((logits[:, 0] - logits[:, 1]).mean()) < -np.log(0.3)
    with th.no_grad():
        model.policy.q_net.q_net[-1].bias[1] += 100.0  # Q now prefers the action the data never takes, by far
    assert (model.predict(data.observations, deterministic=True)[0] == 0).all()  # the imitator does not allow it
    model.policy.threshold = 0.0  # every action allowed: plain argmax
    assert (model.predict(data.observations, deterministic=True)[0] == 1).all()


def test_iql_s_losses_against_a_brute_force_computation(cartpole_random):
    model = DiscreteIQL("MlpPolicy", None, dataset=cartpole_random.id, offline_steps=0, seed=0, expectile=0.8, beta=1.0)
    with th.no_grad():
        for p in model.policy.q_net_target.parameters():
            p.add_(0.1 * th.randn_like(p))
    data = _batch(model)
    terms = model.losses(data)
    policy = model.policy
    value, q_terms, actor = [], [], []
    with th.no_grad():
        for i in range(6):
            obs, nxt, a = data.observations[i : i + 1], data.next_observations[i : i + 1], int(data.actions[i, 0])
            feats = policy.features(obs)
            q_t = min(float(policy.q_net_target(feats)[j, 0, a]) for j in range(2))
            v = float(policy.value_net(feats)[0, 0])
            u = q_t - v
            value.append((0.8 if u >= 0 else 0.2) * u**2)
            y = float(data.rewards[i, 0]) + 0.99 * (1 - float(data.dones[i, 0])) * float(
                policy.value_net(policy.features(nxt))[0, 0]
            )
            q_terms.append(sum((float(policy.q_net(feats)[j, 0, a]) - y) ** 2 for j in range(2)))
            logits = policy.actor(feats)[0].tolist()
            log_prob = logits[a] - np.log(sum(np.exp(x) for x in logits))
            actor.append(-min(np.exp(1.0 * u), 100.0) * log_prob)
    assert float(terms["loss/value"].detach()) == pytest.approx(np.mean(value), rel=1e-5)
    assert float(terms["loss/q"].detach()) == pytest.approx(np.mean(q_terms), rel=1e-5)  # the two critics' MSEs summed
    assert float(terms["loss/actor"].detach()) == pytest.approx(np.mean(actor), rel=1e-5)


def test_iql_s_policy_takes_the_data_s_action_and_samples_online(cartpole_random):
    data = _one_action_data()
    model = DiscreteIQL("MlpPolicy", None, dataset=data, offline_steps=200, learning_rate=1e-3, batch_size=64, seed=0)
    model.learn()
    assert (model.predict(data.observations, deterministic=True)[0] == 0).all()
    env = gym.make("CartPole-v1")
    online = DiscreteIQL("MlpPolicy", env, dataset=cartpole_random.id, offline_steps=20, online_steps=100, seed=0,
                         batch_size=64)  # fmt: skip
    online.learn()
    assert online.replay_buffer.n_online == 100
    obs = np.repeat(env.reset(seed=0)[0][None], 400, axis=0)
    with th.no_grad():
        p1 = float(th.softmax(online.policy.logits(th.as_tensor(obs[:1])), dim=1)[0, 1])
    drawn = online.predict(obs)[0]
    assert abs(drawn.mean() - p1) < 0.1 and 0.05 < p1 < 0.95  # drawn from the categorical policy, not its argmax


def test_the_cli_and_the_runner_train_the_discrete_algorithms(cartpole_random, tmp_path):
    import json

    from sb3_offline.cli import main

    assert main(["train", "--algo", "discrete_bcq", "--dataset", cartpole_random.id, "-n", "30", "--eval-episodes", "1",
                 "-f", str(tmp_path / "logs"), "--no-progress"]) == 0  # fmt: skip
    result = json.loads((tmp_path / "logs" / "discrete_bcq" / "CartPole-v1_1" / "result.json").read_text())
    assert result["timesteps"] == 30
    assert main(["experiment", "offline", "--datasets", cartpole_random.id, "--algos", "discrete_cql", "discrete_iql",
                 "--steps", "20", "--seeds", "1", "--eval-freq", "20", "--eval-episodes", "1", "--jobs", "0", "--quiet",
                 "-f", str(tmp_path / "exp")]) == 0  # fmt: skip
    results = json.loads((tmp_path / "exp" / "results.json").read_text())
    assert sorted(results) == [f"{a}/{cartpole_random.id}" for a in ("discrete_cql", "discrete_iql")]


def test_discrete_estimates_and_spaces(cartpole_random):
    from sb3_offline.ope import estimate

    model = DiscreteCQL("MlpPolicy", None, dataset=cartpole_random.id, offline_steps=10, seed=0,
                        validation_fraction=0.2).learn()  # fmt: skip
    data = model.validation_data
    got = estimate(model, data)
    greedy = model.policy.q_net(th.as_tensor(data.observations)).argmax(1).numpy()
    assert got["action_difference"] == pytest.approx(np.mean(greedy != data.actions[:, 0]))  # a mismatch rate
    q = model.policy.q_net(th.as_tensor(data.observations)).detach().numpy()
    assert got["dataset_q"] == pytest.approx(np.mean(q[np.arange(len(q)), data.actions[:, 0].astype(int)]), rel=1e-5)
    with pytest.raises(DatasetError, match="starting at 1"):
        from sb3_offline.datasets.checks import check_spaces

        check_spaces(spaces.Box(-1, 1, (2,)), spaces.Discrete(3, start=1), "Env X", discrete=True)


@pytest.fixture(scope="module")
def grid_dataset(minari_root):
    """MiniGrid's published layout (``D4RL/minigrid/*``): Dict(direction, image 7x7x3 uint8, mission Text)."""
    return collect_dataset("tests/toygrid/random-v0", "ToyGrid-v0", "random", n_steps=600, seed=0)


def test_minigrid_s_dict_round_trips_from_the_dataset_to_predict(grid_dataset, tmp_path):
    """The flat row is direction (one-hot, 4 columns) then the image raveled (147); the mission (one string in every
    step) is left out. A model trained on it takes the env's own dict observations, mission included."""
    import minari
    from stable_baselines3.common.evaluation import evaluate_policy

    data = load_offline_data(grid_dataset.id)
    assert data.observation_space.shape == (151,) and data.observation_keys == ("direction", "image", "mission")
    episode = next(iter(minari.load_dataset(grid_dataset.id).iterate_episodes()))
    t = len(episode.rewards)
    np.testing.assert_array_equal(data.observations[:t, :4], np.eye(4)[episode.observations["direction"][:-1]])
    np.testing.assert_array_equal(data.observations[:t, 4:], episode.observations["image"][:-1].reshape(t, -1))
    np.testing.assert_array_equal(data.next_observations[:t, 4:], episode.observations["image"][1:].reshape(t, -1))
    env = gym.make("ToyGrid-v0")
    model = DiscreteCQL("MultiInputPolicy", env, dataset=grid_dataset.id, offline_steps=50, batch_size=16,
                        target_update_interval=10, seed=0)  # fmt: skip
    model.learn()
    obs, _ = env.reset(seed=1)
    action, _ = model.predict(obs, deterministic=True)
    flat = np.concatenate([np.eye(4)[obs["direction"]], obs["image"].reshape(-1)]).astype(np.float32)
    assert action == model.predict(flat, deterministic=True)[0] and action in range(3)
    # SB3's VecEnvs hold no Text space, so the env the model trains in is flattened (mission left out) before
    # vectorization, and evaluate_policy takes that one
    assert model.get_env().observation_space == data.observation_space
    mean, _ = evaluate_policy(model, model.get_env(), n_eval_episodes=2)
    assert np.isfinite(mean)
    model.save(tmp_path / "grid.zip")
    loaded = DiscreteCQL.load(tmp_path / "grid.zip")
    assert loaded.predict(obs, deterministic=True)[0] == action


def test_missions_that_differ_are_refused_with_the_reason(minari_root):
    env = gym.make("ToyGrid-v0", missions=("go to the red ball", "open the door"))
    with pytest.raises(DatasetError, match=r"Text observation entry 'mission' with 2 different values.*no text encoder"):
        collect_dataset("tests/toygrid/missions-v0", env, "random", n_steps=200, seed=0)


def test_atari_s_published_layout_loads_as_frames_stored_once(minari_root):
    """Minari's ``atari/*`` layout: raw RGB frames ``(210, 160, 3)`` uint8, Discrete actions. They load channel-first
    and uint8, each frame once (``T + 1`` per episode), the rows' observation columns holding frame indices."""
    import minari

    env = gym.make("ToyAtari-v0", shape=(210, 160, 3))
    ds = collect_dataset("tests/toyatari/raw-v0", env, "random", n_steps=90, seed=0)
    data = load_offline_data(ds.id)
    assert data.observation_space == spaces.Box(0, 255, (3, 210, 160), np.uint8) and data.is_image
    n_frames = len(data) + data.n_episodes
    assert data.frames.shape == (n_frames, 3, 210, 160) and data.frames.dtype == np.uint8
    assert data.packed.shape == (90, 7)  # obs index, next-obs index, action, reward, terminated, truncated, MC return
    stored = np.concatenate([ep.observations for ep in minari.load_dataset(ds.id).iterate_episodes()])
    np.testing.assert_array_equal(data.frames, stored.transpose(0, 3, 1, 2))
    start = 0
    for k, end in enumerate(data.episode_ends):  # episode k's frames follow the k frames of the episodes before
        rows = np.arange(start, end)
        np.testing.assert_array_equal(data.observations[rows, 0], rows + k)
        np.testing.assert_array_equal(data.next_observations[rows, 0], rows + k + 1)
        start = end
    np.testing.assert_array_equal(data.observation_frames([3, 4], next_observations=True), data.frames[[4, 5]])
    with pytest.raises(ValueError, match="1/255"):
        data.observation_stats()


@pytest.fixture(scope="module")
def atari_dataset(minari_root):
    return collect_dataset("tests/toyatari/random-v0", "ToyAtari-v0", "random", n_steps=400, seed=0)


def _image_buffer(buffer_size: int = 10, **kwargs):
    from sb3_offline.common.buffers import OfflineReplayBuffer

    space = spaces.Box(0, 255, (3, 6, 6), np.uint8)
    return OfflineReplayBuffer(buffer_size, space, spaces.Discrete(3), "cpu", seed=0, **kwargs)


@pytest.mark.parametrize("complete_episodes", [False, True])
def test_online_images_are_stored_and_sampled_with_their_rows(complete_episodes):
    """Each online transition ``k`` has the observation filled with ``k``, the next one with ``k + 1`` and reward
    ``k``: every sampled row's images must be its own, through the FIFO's wrap-around and held episodes."""
    buffer = _image_buffer(complete_episodes=complete_episodes)
    for k in range(25):
        obs = np.full((1, 3, 6, 6), k, np.uint8)
        buffer.add(obs, obs + 1, np.array([[k % 3]]), np.array([float(k)]), np.array([k % 4 == 3]), [{}])
    assert buffer.n_online == 10 and buffer.online_frames.shape[1:] == (2, 3, 6, 6)
    batch = buffer.sample(64)
    assert batch.observations.dtype == th.uint8 and batch.observations.shape == (64, 3, 6, 6)
    k = batch.rewards.reshape(-1, 1, 1, 1).to(th.uint8)
    assert (batch.observations == k).all() and (batch.next_observations == k + 1).all()
    written = 24 if complete_episodes else 25  # held episodes: transition 24's has not ended
    assert set(batch.rewards.reshape(-1).tolist()) <= set(range(written - 10, written))  # the last 10 written only


def test_offline_and_online_images_mix_in_one_batch(atari_dataset):
    """With ``mixing_ratio`` half of a batch comes from the dataset's frames and half from the online store, each
    looked up in its own store."""
    from sb3_offline.common.buffers import OfflineReplayBuffer

    data = load_offline_data(atari_dataset.id)

    buffer = OfflineReplayBuffer(50, data.observation_space, data.action_space, "cpu", seed=0, mixing_ratio=0.5,
                                 offline_data=data)  # fmt: skip
    for _ in range(20):
        obs = np.full((1, 3, 44, 44), 7, np.uint8)
        buffer.add(obs, obs + 1, np.array([[1]]), np.array([-1.0]), np.array([False]), [{}])
    state = buffer.generator.get_state()
    batch = buffer.sample(32)
    buffer.generator.set_state(state)
    offline_rows = th.randint(len(data), (16,), generator=buffer.generator).numpy()
    np.testing.assert_array_equal(batch.observations[:16].numpy(), data.observation_frames(offline_rows))
    np.testing.assert_array_equal(batch.next_observations[:16].numpy(), data.observation_frames(offline_rows, True))
    assert (batch.observations[16:] == 7).all() and (batch.next_observations[16:] == 8).all()


@pytest.mark.parametrize("cls", [DiscreteCQL, DiscreteBCQ, DiscreteIQL, DiscreteQRCQL])
def test_image_observations_round_trip_from_the_dataset_to_predict(cls, atari_dataset, tmp_path):
    """``CnnPolicy`` (SB3's NatureCNN) trains offline on the frames and online in the env (``[H, W, C]`` frames,
    transposed by SB3); the saved model predicts the env's own frames as before."""
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.torch_layers import NatureCNN

    env = gym.make("ToyAtari-v0")
    model = cls("CnnPolicy", env, dataset=atari_dataset.id, offline_steps=20, online_steps=12, batch_size=8,
                learning_starts=0, seed=0)  # fmt: skip
    assert model.observation_space.shape == (3, 44, 44) and not model.normalize_observations
    assert isinstance(model.policy.features_extractor if cls is DiscreteIQL else model.policy.q_net.features_extractor
                      if cls is not DiscreteQRCQL else model.policy.quantile_net.features_extractor, NatureCNN)  # fmt: skip
    before = {name: p.detach().clone() for name, p in model.policy.named_parameters() if "target" not in name}
    model.learn()
    assert model.replay_buffer.n_online >= 12
    untrained = [name for name, p in model.policy.named_parameters() if name in before and th.equal(before[name], p)]
    assert not untrained, "every parameter but the targets' (the CNNs included) must be trained"
    obs, _ = env.reset(seed=1)
    frames = np.stack([env.step(a)[0] for a in (0, 1, 2, 2)])
    actions, _ = model.predict(frames, deterministic=True)
    assert actions.shape == (4,) and set(actions.tolist()) <= {0, 1, 2}
    mean, _ = evaluate_policy(model, Monitor(env), n_eval_episodes=2)
    assert np.isfinite(mean)
    model.save(tmp_path / "atari.zip")
    loaded = cls.load(tmp_path / "atari.zip")
    np.testing.assert_array_equal(loaded.predict(frames, deterministic=True)[0], actions)


def test_image_datasets_are_refused_where_they_cannot_train(atari_dataset):
    with pytest.raises(DatasetError, match=r"image observations.*discrete-action algorithms take them"):
        IQL("MlpPolicy", None, dataset=atari_dataset.id)
    with pytest.raises(ValueError, match="normalize_observations=True.*image observations"):
        DiscreteCQL("CnnPolicy", None, dataset=atari_dataset.id, normalize_observations=True)
    from sb3_offline.datasets.checks import check_spaces

    with pytest.raises(DatasetError, match=r"shape \(4, 4\).*uint8 images"):
        check_spaces(spaces.Box(0, 1, (4, 4), np.float32), spaces.Discrete(2), "X", discrete=True)
