"""IQL's offline phase on a dataset, evaluated every few thousand steps, for several settings and seeds (JSON).

    python scripts/iql_offline_probe.py                      # Pendulum medium: defaults, beta 1, constant actor lr
    python scripts/iql_offline_probe.py --variants '{"default": {}, "beta1": {"beta": 1.0}}' --seeds 0 1 2

Each evaluation is 10 deterministic episodes from a seeded reset. Beside each score: the fraction of a 4096-row
batch whose advantage weight sits at ``max_weight`` (the clip), and the mean |advantage|. Runs go ``--jobs`` at a
time, one torch thread each.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor

VARIANTS = {"default": {}, "beta1": {"beta": 1.0}, "constant_actor_lr": {"actor_lr_schedule": "constant"}}


def run(dataset: str, steps: int, every: int, name: str, kwargs: dict, seed: int) -> dict:
    import torch as th
    from stable_baselines3.common.evaluation import evaluate_policy

    from sb3_offline import IQL, normalized_score
    from sb3_offline.common.losses import awr_weights
    from sb3_offline.datasets import recover_env

    th.set_num_threads(1)
    model = IQL("MlpPolicy", None, dataset=dataset, offline_steps=steps, seed=seed, **kwargs)
    env = recover_env(dataset)
    curve = []
    for k in range(steps // every):
        model.learn(every, reset_num_timesteps=k == 0)
        env.reset(seed=123)
        mean, _ = evaluate_policy(model, env, n_eval_episodes=10, warn=False)
        batch = model.replay_buffer.sample(4096)
        with th.no_grad():
            features = model.policy.features_extractor(batch.observations)
            q = model.critic_target.q_values_from_features(features, batch.actions).min(dim=0).values
            advantage = q - model.value_net(features)
            weights = awr_weights(advantage, model.beta, model.max_weight, model.nonpositive_advantage)
        curve.append(
            {
                "step": model.num_timesteps,
                "normalized": round(float(normalized_score(dataset, mean)), 1),
                "clipped_weights": round(float((weights >= model.max_weight).float().mean()), 3),
                "mean_abs_advantage": round(float(advantage.abs().mean()), 2),
            }
        )
    return {"variant": name, "seed": seed, "curve": curve}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dataset", default="sb3-offline/pendulum/medium-v0")
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--every", type=int, default=5_000)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--variants", type=json.loads, default=VARIANTS, help="JSON: name -> IQL keyword arguments")
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()

    from sb3_offline.datasets import load_offline_data, normalized_score

    data = load_offline_data(args.dataset)
    cells = [(name, kwargs, seed) for name, kwargs in args.variants.items() for seed in args.seeds]
    os.environ["OMP_NUM_THREADS"] = "1"
    with ProcessPoolExecutor(args.jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = [pool.submit(run, args.dataset, args.steps, args.every, *cell) for cell in cells]
        runs = [f.result() for f in futures]
    report = {
        "dataset": args.dataset,
        "dataset_sha256": data.metadata.get("sb3_offline_fingerprint", {}).get("sha256"),
        "dataset_normalized_score": round(float(normalized_score(data, data.episode_returns().mean())), 1),
        "runs": runs,
    }
    print(json.dumps(report))


if __name__ == "__main__":
    main()
