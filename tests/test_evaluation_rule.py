"""One figure per model (issue 42): evaluation episodes start from a fixed list of seeds, so a model's evaluation
does not depend on when or how often it was evaluated before, and every model of an experiment sees the same starts;
a stored experiment keeps the rule it was started with."""

from __future__ import annotations

import json
import os

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.monitor import Monitor

from sb3_offline import IQL, TD3BC
from sb3_offline.experiments.cell import Cell
from sb3_offline.experiments.runner import run_experiment
from sb3_offline.experiments.store import evaluation_rule
from sb3_offline.registry import EVAL_SEED
from sb3_offline.run import FixedStarts, evaluation_callback, seed_eval_env, train_and_evaluate

SMALL = {"policy_kwargs": {"net_arch": [16]}, "batch_size": 32}


class StartRecorder(gym.Wrapper):
    """Records every reset's first observation."""

    def __init__(self, env):
        super().__init__(env)
        self.starts = []

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.starts.append(np.array(obs))
        return obs, info


def _final(pendulum_small, eval_freq: int, rule: str, folder) -> list:
    model = IQL("MlpPolicy", "Pendulum-v1", dataset=pendulum_small.id, offline_steps=120, seed=0, **SMALL)
    eval_env = Monitor(gym.make("Pendulum-v1"))
    seed_eval_env(eval_env, 0)
    evaluation = evaluation_callback(eval_env, 3, log_path=str(folder / f"{rule}-{eval_freq}"), rule=rule)
    train_and_evaluate(model, None, evaluation, eval_freq)
    return evaluation.evaluations_results[-1]  # the final evaluation's episode returns


def test_the_same_model_evaluated_on_two_schedules_gives_the_same_final_figure(pendulum_small, tmp_path):
    often, once = (_final(pendulum_small, freq, "fixed-starts", tmp_path) for freq in (20, 0))
    assert often == once
    # The rule of the older experiments: each evaluation continues the env's stream, so the figure moves
    assert _final(pendulum_small, 20, "continued", tmp_path) != _final(pendulum_small, 0, "continued", tmp_path)


def test_two_models_see_the_same_initial_states_at_every_evaluation(pendulum_small):
    starts = []
    data = {"dataset": pendulum_small.id, "offline_steps": 40}
    for model in (IQL("MlpPolicy", "Pendulum-v1", seed=0, **data, **SMALL),
                  TD3BC("MlpPolicy", "Pendulum-v1", seed=5, **data, **SMALL)):  # fmt: skip
        recorder = StartRecorder(gym.make("Pendulum-v1"))
        train_and_evaluate(model, None, evaluation_callback(Monitor(recorder), 2, log_path=None), 20)
        starts.append(np.stack(recorder.starts))
    np.testing.assert_array_equal(starts[0], starts[1])
    # 3 evaluations (steps 20 and 40, the last one final) of 2 episodes: the same two starts each time
    first_two = starts[0][:2]
    for k in range(0, 6, 3):  # each evaluation resets 3 times (2 episodes, then SB3's auto-reset)
        np.testing.assert_array_equal(starts[0][k : k + 2], first_two)


def test_fixed_starts_are_the_documented_seeds():
    env = FixedStarts(gym.make("Pendulum-v1"), 3)
    assert env.seeds == [EVAL_SEED, EVAL_SEED + 1, EVAL_SEED + 2]
    first = [env.reset(seed=123)[0] for _ in range(3)]  # a seed passed in is ignored
    env.restart()
    again = [env.reset()[0] for _ in range(3)]
    expected = [gym.make("Pendulum-v1").reset(seed=EVAL_SEED + k)[0] for k in range(3)]
    np.testing.assert_array_equal(first, expected)
    np.testing.assert_array_equal(again, expected)


def _cells(seeds):
    return [Cell("uniform", "sac", seed, 60, env="Pendulum-v1", eval_freq=30, eval_episodes=1, hyperparams=SMALL)
            for seed in seeds]  # fmt: skip


def _result(folder, seed):
    with open(os.path.join(folder, "cells", f"sac__Pendulum-v1__seed{seed}", "result.json")) as f:
        return json.load(f)


def test_a_new_experiment_takes_the_fixed_starts_and_a_stored_one_keeps_its_rule(tmp_path):
    new = str(tmp_path / "new")
    assert evaluation_rule(new) == "fixed-starts"
    run_experiment(_cells([0]), new, jobs=0, progress=False)
    assert evaluation_rule(new) == "fixed-starts"
    assert _result(new, 0)["evaluation"] == {"rule": "fixed-starts", "seeds": [EVAL_SEED]}
    old = str(tmp_path / "old")  # an experiment started before the rule was recorded
    run_experiment(_cells([0]), old, jobs=0, progress=False)
    with open(os.path.join(old, "experiment.json")) as f:
        record = json.load(f)
    record.pop("evaluation")
    for cell in record["cells"]:
        cell.pop("evaluation")
    with open(os.path.join(old, "experiment.json"), "w") as f:
        json.dump(record, f)
    stored = os.path.join(old, "cells", "sac__Pendulum-v1__seed0", "result.json")
    result = _result(old, 0)
    result["cell"].pop("evaluation")
    result.pop("evaluation")
    with open(stored, "w") as f:
        json.dump(result, f)
    assert evaluation_rule(old) == "continued"
    run_experiment(_cells([0, 1]), old, jobs=0, progress=False)  # a new seed of the stored experiment
    assert _result(old, 1)["evaluation"] == {"rule": "continued"}
    assert evaluation_rule(old) == "continued"


def test_an_unknown_rule_is_refused():
    with pytest.raises(ValueError, match="unknown evaluation rule"):
        evaluation_callback(gym.make("Pendulum-v1"), 1, log_path=None, rule="random")
