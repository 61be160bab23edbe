"""Learning checks: each algorithm, at a budget CI can afford, clearly beats its data.

The fast checks, run in CI: every algorithm, offline from random data of ``ToyReach`` (``tests/toy_env.py``: a 1-D
reach towards a goal side given in the observation), with small networks, 1,000 gradient steps, must head for the
goal on both sides. They take seconds each, and a model that does not learn, or ignores its observation, fails them.
They check that learning works end to end, not each term: a pessimism term switched off, or one-step targets, could
still pass on data that cover every action (the loss tests check each term against a brute-force computation).

The ``slow`` checks (``python -m pytest tests/test_learning.py -m slow``) train each algorithm on the pinned Pendulum
and CartPole recipes at the yml's settings, minutes each. CI leaves them out: the fast checks cover what they check,
that each algorithm learns (offline, and AFU online), on a cheaper task. Normalized scores are on D4RL's scale
(random 0, expert 100); the pinned Pendulum medium recipe's own data scores 20.2 (`sb3-offline collect --recipe
--dataset-id sb3-offline/pendulum/medium-v0` prints it). Thresholds sit well below what was measured (stated per
test), so that a change that breaks learning fails while run-to-run noise does not. The figures in the docstrings
were measured on earlier, unpinned builds of the recipes; every threshold also holds on the pinned data the recipes
are built from now.
"""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.evaluation import evaluate_policy

from sb3_offline import AFU, CQL, EDAC, IQL, SACN, CalQL, DiscreteBCQ, DiscreteCQL, DiscreteIQL, normalized_score
from sb3_offline.discrete import DiscreteQRCQL


def _score(model, dataset_id):
    env = gym.make("Pendulum-v1")
    env.reset(seed=123)
    mean, _ = evaluate_policy(model, env, n_eval_episodes=10, warn=False)
    return mean, normalized_score(dataset_id, mean)


def _best_of_checkpoints(model, dataset_id, chunks: int, chunk_steps: int, first: bool = True) -> list[float]:
    """Normalized scores after each of ``chunks`` stretches of ``chunk_steps`` gradient steps (evaluation does not
    touch the training randomness, so the run is the same as one uninterrupted ``learn``). ``first=False`` goes on
    from steps already taken."""
    scores = []
    for k in range(chunks):
        model.learn(chunk_steps, reset_num_timesteps=first and k == 0)
        scores.append(_score(model, dataset_id)[1])
    return scores


@pytest.mark.slow
@pytest.mark.parametrize("cls", [SACN, EDAC])
def test_ensemble_methods_beat_random_on_pendulum_medium(pendulum_medium, cls):
    """SAC-N and EDAC (N = 10, sacn.yml / edac.yml's settings for this recipe) are not stable on this one-dimensional
    task at these budgets: the curve rises and falls. So the check is the best of the evaluations at 3k and 6k
    steps, like keeping EvalCallback's best model. Measured on the recipe as CI builds it (seed 0, 2 threads):
    SAC-N -18.7, 86.5 (59.2 at 9k); EDAC -19.6, 46.4 (18.5 at 9k). With 1 thread, as the suite runs now: SAC-N 39.5,
    100.7; EDAC 14.3, 100.5. On an earlier build of the recipe (another
    behaviour checkpoint), 1 thread, SAC-N reached 63-83 after 3k steps over three seeds."""
    th.set_num_threads(1)
    model = cls("MlpPolicy", None, dataset=pendulum_medium.id, n_critics=10, normalize_observations=True,
                offline_steps=6_000, seed=0, policy_kwargs={"net_arch": [256, 256]})  # fmt: skip
    scores = _best_of_checkpoints(model, pendulum_medium.id, chunks=2, chunk_steps=3_000)
    print(f"{cls.__name__} pendulum medium, normalized after 3k and 6k steps: {scores}")
    assert max(scores) > 30.0, scores


@pytest.mark.slow
def test_afu_learns_online_on_pendulum():
    """Pendulum is one of gymnasium's two continuous classic-control tasks; the other, MountainCarContinuous, is an
    exploration problem (a sparse goal reward behind a cost on every action) that tells little about the critic.
    The seed study reports AFU struggling online on Pendulum, so the bar is "clearly better than random", not
    "solved": random actions score about -1230; measured (seed 0) -445 after 4k steps, -620 after 8k."""
    th.set_num_threads(1)
    model = AFU("MlpPolicy", "Pendulum-v1", learning_starts=1_000, seed=0)
    model.learn(8_000)
    env = gym.make("Pendulum-v1")
    env.reset(seed=123)
    mean, _ = evaluate_policy(model, env, n_eval_episodes=10, warn=False)
    print(f"AFU online Pendulum after 8k steps: return {mean:.1f}")
    assert mean > -900, mean


@pytest.mark.slow
def test_afu_offline_beats_random_on_pendulum_random_data(pendulum_random_recipe):
    """AFU from a fixed dataset alone: the random recipe (broad coverage, the spirit of the seed study's
    off-policy-from-uniform-samples protocol). Measured (seed 0, 1 thread): normalized 93.4 / 101.0 / 101.3 after
    3k / 6k / 9k steps. On the narrow medium, medium-replay, medium-expert and expert recipes AFU (alpha or beta,
    raw or normalized observations) falls to about -40 after 3k-9k steps: it has no pessimism, and the seed study
    also reports AFU's incomplete offline convergence on Pendulum."""
    th.set_num_threads(1)
    model = AFU("MlpPolicy", None, dataset=pendulum_random_recipe.id, offline_steps=3_000, normalize_observations=True,
                seed=0)  # fmt: skip
    model.learn()
    mean, score = _score(model, pendulum_random_recipe.id)
    print(f"AFU offline pendulum random after 3k steps: return {mean:.1f}, normalized {score:.1f}")
    assert score > 40.0, score


@pytest.mark.slow
def test_afu_with_bc_beats_random_on_pendulum_medium(pendulum_medium):
    """AFU on the narrow medium recipe needs the actor held near the data: plain AFU (alpha or beta, rho 0.2-0.5, raw
    or normalized observations) sits at about -40 from 1.5k to 30k steps, its actor pushing one way where Q's
    extrapolation says so; with ``bc_coef=1.0`` (afu.yml's setting for this recipe; not part of AFU) it clears the
    random reference. Best of the evaluations after 4k and 6k steps, threshold 10. Measured (1 thread) for seeds
    0 / 1 / 2: 16.7, 23.0 / 21.1, 28.5 / 19.5, 28.1; every evaluation from 2k to 12k steps lay in 12.7-39.3."""
    th.set_num_threads(1)
    model = AFU("MlpPolicy", None, dataset=pendulum_medium.id, bc_coef=1.0, offline_steps=6_000, seed=0)
    model.learn(2_000)
    scores = _best_of_checkpoints(model, pendulum_medium.id, chunks=2, chunk_steps=2_000, first=False)
    print(f"AFU (bc_coef=1) pendulum medium, normalized after 4k and 6k steps: {scores}")
    assert max(scores) > 10.0, scores


@pytest.mark.slow
def test_iql_beats_random_on_pendulum_medium(pendulum_medium):
    """IQL offline on the medium recipe with iql.yml's budget for it, 20k gradient steps. Threshold 20. Measured:
    47.3 (seeded evaluation reset, as here: 61.4 and 19.7 in two runs whose evaluation episodes were not seeded, which
    is why every check here seeds the first reset)."""
    th.set_num_threads(1)
    model = IQL("MlpPolicy", None, dataset=pendulum_medium.id, offline_steps=20_000, seed=0)
    model.learn()
    mean, score = _score(model, pendulum_medium.id)
    print(f"IQL pendulum medium: return {mean:.1f}, normalized {score:.1f}")
    assert score > 20, score


@pytest.mark.slow
@pytest.mark.parametrize(
    "cls, kwargs",
    [
        (DiscreteCQL, {"learning_rate": 1e-3, "batch_size": 64, "target_update_interval": 500}),
        (DiscreteBCQ, {"learning_rate": 1e-3, "batch_size": 64, "target_update_interval": 500}),
        (DiscreteIQL, {}),
        (DiscreteQRCQL, {"learning_rate": 1e-3, "batch_size": 64, "target_update_interval": 500,
                         "policy_kwargs": {"net_arch": [256, 256], "n_quantiles": 50}}),  # discrete_qrcql.yml's
    ],
    ids=["DiscreteCQL", "DiscreteBCQ", "DiscreteIQL", "DiscreteQRCQL"],
)
def test_the_discrete_algorithms_beat_their_data_on_cartpole_medium(minari_root, cls, kwargs):
    """4,000 offline steps on the pinned CartPole medium recipe; the best of the greedy policy's evaluations after 2k
    and 4k steps (10 seeded episodes each, like keeping EvalCallback's best model) must beat the data's own mean
    episode return. Both figures are printed (``-s``); the data's behaviour acts epsilon-greedily around a policy
    that scores 200.2 greedy (``sb3_offline/datasets/pinned/cartpole/scores.json``), so there is little room above the
    data at this budget. Measured (seed 0, 1 thread), data 216.5: DiscreteCQL 232.1 / 231.7, DiscreteBCQ 199.7 /
    244.6, DiscreteIQL 220.8 / 222.4 (IQL's margin is thin: 3 %), DiscreteQRCQL (50 quantiles) 215.8 / 237.8."""
    from stable_baselines3.common.monitor import Monitor

    from sb3_offline.datasets import load_offline_data, make_dataset

    dataset = make_dataset("sb3-offline/cartpole/medium-v0", verbose=0).id
    own = float(load_offline_data(dataset).episode_returns().mean())
    kwargs = {"policy_kwargs": {"net_arch": [256, 256]}, **kwargs}
    model = cls("MlpPolicy", None, dataset=dataset, offline_steps=4_000, seed=0, **kwargs)
    scores = []
    for k in range(2):
        model.learn(2_000, reset_num_timesteps=k == 0)
        env = Monitor(gym.make("CartPole-v1"))
        env.reset(seed=123)
        scores.append(evaluate_policy(model, env, n_eval_episodes=10, deterministic=True)[0])
    print(f"{cls.__name__} CartPole medium after 2k and 4k steps: {scores} (the data's episodes: {own:.1f})")
    assert max(scores) > own, (scores, own)


# The fast checks: ToyReach's score is the worse of the two goal sides' mean returns (10 seeded episodes each). The
# best policy scores 20.75; random actions -4.6, standing still -4.4, a fixed push to the right -5.7: a policy that
# ignores the goal in its observation scores below zero on one side.
_TOY = {"policy_kwargs": {"net_arch": [64, 64]}, "batch_size": 64, "learning_rate": 1e-3, "gamma": 0.9}


@pytest.fixture(scope="module")
def reach_random(minari_root):
    from sb3_offline.datasets import collect_dataset

    return {
        "box": collect_dataset("tests/reach/random-v0", "ToyReach-v0", "random", n_steps=4000, seed=0),
        "discrete": collect_dataset("tests/reach-discrete/random-v0", "ToyReachDiscrete-v0", "random", n_steps=4000,
                                    seed=0),  # fmt: skip
    }


def _toy_score(model, env_id: str) -> float:
    env = gym.make(env_id)
    sides = []
    for goal in (-1.0, 1.0):
        total = 0.0
        for k in range(10):
            obs, _ = env.reset(seed=100 + k, options={"goal": goal})
            done = False
            while not done:
                action, _ = model.predict(obs, deterministic=True)
                obs, reward, terminated, truncated, _ = env.step(action)
                total, done = total + float(reward), terminated or truncated
        sides.append(total / 10)
    return min(sides)


@pytest.mark.parametrize(
    "cls, kwargs",
    [
        (IQL, {}),
        (SACN, {"n_critics": 5}),
        (EDAC, {"n_critics": 5}),
        (CQL, {"actor_learning_rate": 1e-3, "n_actions": 4, "cql_alpha": 1.0}),
        (CalQL, {"actor_learning_rate": 1e-3, "n_actions": 4, "cql_alpha": 1.0}),
        (AFU, {}),
        (DiscreteCQL, {"target_update_interval": 100}),
        (DiscreteBCQ, {"target_update_interval": 100}),
        (DiscreteIQL, {}),
        (DiscreteQRCQL, {"target_update_interval": 100, "policy_kwargs": {"net_arch": [64, 64], "n_quantiles": 25}}),
    ],
    ids=["IQL", "SACN", "EDAC", "CQL", "CalQL", "AFU", "DiscreteCQL", "DiscreteBCQ", "DiscreteIQL", "DiscreteQRCQL"],
)
def test_every_algorithm_learns_toy_reach_offline_from_random_data(reach_random, cls, kwargs):
    """1,000 offline steps from 4,000 random transitions (their episodes return -0.5 with Box actions, -0.8 with
    Discrete ones); the bar is a score of 8. Measured (1 thread) for seeds 0 / 1 / 2: IQL 12.1 / 13.1 / 13.1, SAC-N
    (5 critics) 17.6 / 17.3 / 17.1, EDAC 17.6 / 17.2 / 17.0, CQL (alpha 1) 11.8 / 14.6 / 12.3, Cal-QL (alpha 1)
    16.6 / 16.2 / 14.8, AFU 17.6 / 17.9 / 18.4, DiscreteCQL, DiscreteBCQ and DiscreteQRCQL 20.75 each, DiscreteIQL
    18.8 / 13.0 / 14.4. With the default alpha 10, CQL and Cal-QL learn it more slowly."""
    from sb3_offline.datasets import load_offline_data

    discrete = cls.__name__.startswith("Discrete")
    dataset = reach_random["discrete" if discrete else "box"]
    own = float(load_offline_data(dataset.id).episode_returns().mean())
    model = cls("MlpPolicy", None, dataset=dataset.id, offline_steps=1_000, seed=0, **{**_TOY, **kwargs})
    model.learn()
    score = _toy_score(model, "ToyReachDiscrete-v0" if discrete else "ToyReach-v0")
    print(f"{cls.__name__} ToyReach after 1k offline steps: {score:.2f} (the data's episodes: {own:.2f})")
    assert own < 1.0 and np.isfinite(score) and score > 8.0, (score, own)


def test_afu_learns_toy_reach_online():
    """AFU online from scratch (200 random steps first), 1,000 env steps. Measured (1 thread) for seeds 0 / 1 / 2:
    16.7 / 15.2 / 15.5; bar 8."""
    model = AFU("MlpPolicy", "ToyReach-v0", learning_starts=200, seed=0, **_TOY)
    model.learn(1_000)
    score = _toy_score(model, "ToyReach-v0")
    print(f"AFU online ToyReach after 1k steps: {score:.2f}")
    assert score > 8.0, score
