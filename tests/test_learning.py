"""Learning checks: each algorithm, at a budget CI can afford, clearly beats the random reference.

Normalized scores are on D4RL's scale (random 0, expert 100); the Pendulum medium recipe's own data scores about 22.
Thresholds sit well below what was measured (stated per test), so that a change that breaks learning fails while
run-to-run noise does not.
"""

import gymnasium as gym
import pytest
import torch as th
from stable_baselines3.common.evaluation import evaluate_policy

from sb3_offline import AFU, EDAC, IQL, SACN, normalized_score


def _score(model, dataset_id):
    env = gym.make("Pendulum-v1")
    env.reset(seed=123)
    mean, _ = evaluate_policy(model, env, n_eval_episodes=10, warn=False)
    return mean, normalized_score(dataset_id, mean)


@pytest.mark.parametrize(
    "cls,steps,threshold",
    [
        # Measured with these settings (sacn.yml / edac.yml for this recipe), seeds 0, 1, 2: SAC-N 63.1 / 75.2 / 82.9
        # after 3k steps (93-95 from 6k on); EDAC (seed 0) 49.2 after 3k, 93.1 after 6k steps.
        (SACN, 3_000, 30.0),
        (EDAC, 6_000, 50.0),
    ],
    ids=["SACN", "EDAC"],
)
def test_ensemble_methods_beat_random_on_pendulum_medium(pendulum_medium, cls, steps, threshold):
    th.set_num_threads(2)
    model = cls("MlpPolicy", None, dataset=pendulum_medium.id, n_critics=10, normalize_observations=True,
                offline_steps=steps, seed=0, policy_kwargs={"net_arch": [256, 256]})  # fmt: skip
    model.learn()
    mean, score = _score(model, pendulum_medium.id)
    print(f"{cls.__name__} pendulum medium after {steps} steps: return {mean:.1f}, normalized {score:.1f}")
    assert score > threshold, score


def test_afu_learns_online_on_pendulum():
    """Pendulum is one of gymnasium's two continuous classic-control tasks; the other, MountainCarContinuous, is an
    exploration problem (a sparse goal reward behind a cost on every action) that tells little about the critic.
    The seed study reports AFU struggling online on Pendulum, so the bar is "clearly better than random", not
    "solved": random actions score about -1230; measured (seed 0) -445 after 4k steps, -620 after 8k."""
    th.set_num_threads(2)
    model = AFU("MlpPolicy", "Pendulum-v1", learning_starts=1_000, seed=0)
    model.learn(8_000)
    env = gym.make("Pendulum-v1")
    env.reset(seed=123)
    mean, _ = evaluate_policy(model, env, n_eval_episodes=10, warn=False)
    print(f"AFU online Pendulum after 8k steps: return {mean:.1f}")
    assert mean > -900, mean


def test_afu_offline_beats_random_on_pendulum_medium(pendulum_medium):
    """AFU from the dataset alone (observations normalized): measured (seed 0) normalized -6.0 after 2k steps,
    88.2 after 4k, 92.6 after 6k."""
    th.set_num_threads(2)
    model = AFU("MlpPolicy", None, dataset=pendulum_medium.id, offline_steps=5_000, normalize_observations=True, seed=0)
    model.learn()
    mean, score = _score(model, pendulum_medium.id)
    print(f"AFU offline pendulum medium after 5k steps: return {mean:.1f}, normalized {score:.1f}")
    assert score > 40.0, score


def test_iql_beats_random_on_pendulum_medium(pendulum_medium):
    """IQL offline on the medium recipe with iql.yml's budget for it, 20k gradient steps. Threshold 20. Measured:
    47.3 (seeded evaluation reset, as here: 61.4 and 19.7 in two runs whose evaluation episodes were not seeded, which
    is why every check here seeds the first reset)."""
    th.set_num_threads(2)
    model = IQL("MlpPolicy", None, dataset=pendulum_medium.id, offline_steps=20_000, seed=0)
    model.learn()
    mean, score = _score(model, pendulum_medium.id)
    print(f"IQL pendulum medium: return {mean:.1f}, normalized {score:.1f}")
    assert score > 20, score
