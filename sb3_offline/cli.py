"""``sb3-offline train | collect | evaluate``: RL-Zoo-style runs on Minari datasets."""

from __future__ import annotations

import argparse
import json
import os
import sys
from typing import Any

import numpy as np
import yaml

ALGOS = {
    "iql": "sb3_offline.iql:IQL",
    "edac": "sb3_offline.edac:EDAC",
    "sacn": "sb3_offline.edac:SACN",
    "cql": "sb3_offline.calql:CQL",
    "calql": "sb3_offline.calql:CalQL",
    "afu": "sb3_offline.afu:AFU",
}


def algo_class(name: str):
    import importlib

    if name not in ALGOS:
        raise SystemExit(f"unknown --algo {name!r}; available: {', '.join(ALGOS)}")
    module, _, attr = ALGOS[name].partition(":")
    return getattr(importlib.import_module(module), attr)


def run_folder(log_folder: str, algo: str, name: str) -> str:
    """``LOGDIR/<algo>/<name>_<k>`` with ``k`` one more than the largest already there (RL Zoo's layout)."""
    base = os.path.join(log_folder, algo)
    os.makedirs(base, exist_ok=True)
    taken = [d[len(name) + 1 :] for d in os.listdir(base) if d.startswith(name + "_")]
    k = max([int(t) for t in taken if t.isdigit()], default=0) + 1
    path = os.path.join(base, f"{name}_{k}")
    os.makedirs(path)
    return path


def _yaml_safe(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _yaml_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_yaml_safe(v) for v in value]
    if isinstance(value, type):
        return f"{value.__module__}.{value.__qualname__}"
    return value


def _env_id_of(dataset: str) -> str | None:
    from sb3_offline.datasets.loading import open_dataset

    env = open_dataset(dataset).recover_environment(eval_env=True)
    env.close()
    return env.spec.id if env.spec is not None else None


def cmd_train(args: argparse.Namespace) -> int:
    import gymnasium as gym
    import torch as th
    from stable_baselines3.common.callbacks import EvalCallback
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor

    from sb3_offline.datasets.loading import load_offline_data, normalized_score
    from sb3_offline.hyperparams import load_hyperparams

    if args.threads:
        th.set_num_threads(args.threads)
    cls = algo_class(args.algo)
    if args.dataset is None and args.env is None:
        raise SystemExit("train: give --dataset (offline, then online if configured) or --env (online only)")
    data = load_offline_data(args.dataset) if args.dataset else None  # builds a recipe dataset on first use
    env_id = args.env or _env_id_of(args.dataset)
    key, params, special = load_hyperparams(cls, args.algo, args.dataset, env_id, args.conf_file)
    if args.offline_steps is not None:
        params["offline_steps"] = args.offline_steps
    if args.online_steps is not None:
        params["online_steps"] = args.online_steps
    n_timesteps = args.n_timesteps or special.get("n_timesteps")
    params.update(args.hyperparams or {})
    name = (args.dataset or env_id).replace("/", "-")
    folder = run_folder(args.log_folder, args.algo, name)
    config = {
        "algo": args.algo,
        "dataset": args.dataset,
        "env": env_id,
        "hyperparams_key": key,
        "seed": args.seed,
        "n_timesteps": n_timesteps,
        "hyperparams": _yaml_safe(params),
    }
    with open(os.path.join(folder, "config.yml"), "w") as f:
        yaml.safe_dump(config, f, sort_keys=False)
    # SB3's EvalCallback needs a training env even when the run stays offline (it is never stepped then).
    env = Monitor(gym.make(env_id))
    model = cls(
        special.get("policy", "MlpPolicy"),
        env,
        dataset=data,
        seed=args.seed,
        device=args.device,
        verbose=args.verbose,
        tensorboard_log=folder,
        **params,
    )
    eval_env = Monitor(gym.make(env_id))
    callback = EvalCallback(
        eval_env,
        n_eval_episodes=args.eval_episodes,
        eval_freq=args.eval_freq,
        log_path=folder,
        best_model_save_path=None,
        deterministic=True,
        verbose=0,
        warn=False,
    )
    model.learn(n_timesteps, callback=callback, progress_bar=args.progress)
    model.save(os.path.join(folder, name))
    returns, _ = evaluate_policy(
        model, eval_env, n_eval_episodes=args.eval_episodes, deterministic=True, return_episode_rewards=True
    )
    mean, std = float(np.mean(returns)), float(np.std(returns))
    summary: dict[str, Any] = {"run_folder": folder, "timesteps": model.num_timesteps, "mean_return": mean, "std_return": std}
    try:
        summary["normalized_score"] = float(normalized_score(data, mean)) if data is not None else None
    except ValueError:
        summary["normalized_score"] = None
    with open(os.path.join(folder, "result.json"), "w") as f:
        json.dump(summary, f, indent=2)
    score = summary["normalized_score"]
    print(
        f"{args.algo} on {args.dataset or env_id}: return {mean:.1f} +/- {std:.1f} over {args.eval_episodes} episodes", end=""
    )
    print(f", normalized score {score:.1f}" if score is not None else "", end="")
    print(f"\nrun folder: {folder}")
    return 0


def cmd_collect(args: argparse.Namespace) -> int:
    from sb3_offline.datasets import collect_dataset, make_dataset

    if args.recipe:
        ds = make_dataset(args.dataset_id, seed=args.seed, overwrite=args.overwrite)
    else:
        if not args.env:
            raise SystemExit("collect: give --env (or --recipe for one of the project's recipe datasets)")
        policy: Any = "random"
        if args.policy and args.policy != "random":
            import stable_baselines3

            name = args.policy_algo
            cls = algo_class(name) if name in ALGOS else getattr(stable_baselines3, name.upper())
            policy = cls.load(args.policy, device="cpu")
        ds = collect_dataset(
            args.dataset_id,
            args.env,
            policy,
            n_steps=args.n_steps,
            n_episodes=args.n_episodes,
            deterministic=args.deterministic,
            seed=args.seed,
            ref_min_score=args.ref_min_score,
            ref_max_score=args.ref_max_score,
            overwrite=args.overwrite,
        )
    print(f"{ds.id}: {ds.total_steps} transitions, {ds.total_episodes} episodes")
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    import gymnasium as gym
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor

    from sb3_offline.datasets.loading import normalized_score

    cls = algo_class(args.algo)
    model = cls.load(args.model, device=args.device)
    env_id = args.env or (_env_id_of(model.dataset) if model.dataset else None)
    if env_id is None:
        raise SystemExit("evaluate: give --env (the model does not name a dataset to recover it from)")
    returns, _ = evaluate_policy(
        model, Monitor(gym.make(env_id)), n_eval_episodes=args.n_episodes, deterministic=True, return_episode_rewards=True
    )
    mean = float(np.mean(returns))
    result = {"mean_return": mean, "std_return": float(np.std(returns))}
    dataset = args.dataset or model.dataset
    if dataset:
        try:
            result["normalized_score"] = float(normalized_score(dataset, mean))
        except (ValueError, FileNotFoundError):
            pass
    print(json.dumps(result))
    return 0


class _ParseHyperparams(argparse.Action):
    def __call__(self, parser, namespace, values, option_string=None):
        from sb3_offline.hyperparams.safe_eval import parse_kwargs

        out = {}
        for item in values:
            key, _, value = item.partition(":")
            out[key] = parse_kwargs(f"dict(v={value})")["v"]
        setattr(namespace, self.dest, out)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="sb3-offline", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    train = sub.add_parser("train", help="train an algorithm on a dataset (then online, if configured)")
    train.add_argument("--algo", required=True, choices=list(ALGOS))
    train.add_argument("--dataset", help="Minari dataset id (recipe ids are built on first use); omit to train online")
    train.add_argument("--env", help="env id for online steps and evaluation (default: the dataset's eval env)")
    train.add_argument("-conf", "--conf-file", help="hyperparameter YAML (default: the packaged <algo>.yml)")
    train.add_argument("--seed", type=int, default=0)
    train.add_argument("--offline-steps", type=int)
    train.add_argument("--online-steps", type=int)
    train.add_argument("-n", "--n-timesteps", type=int, help="offline + online steps (default: the configured schedule)")
    train.add_argument("--eval-freq", type=int, default=5000, help="evaluate every N steps (both phases)")
    train.add_argument("--eval-episodes", type=int, default=10)
    train.add_argument("-f", "--log-folder", default="logs")
    train.add_argument("--device", default="auto")
    train.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    train.add_argument("--verbose", type=int, default=0)
    train.add_argument("--no-progress", dest="progress", action="store_false", help="hide the progress bar")
    train.add_argument("-params", "--hyperparams", nargs="+", action=_ParseHyperparams, help="overrides, e.g. beta:3.0")
    train.set_defaults(func=cmd_train)

    collect = sub.add_parser("collect", help="make a Minari dataset (a recipe, or a policy run in an env)")
    collect.add_argument("--dataset-id", required=True)
    collect.add_argument("--recipe", action="store_true", help="build the recipe dataset of this id")
    collect.add_argument("--env")
    collect.add_argument("--policy", default="random", help="'random' or the path of a saved model zip")
    collect.add_argument("--policy-algo", default="sac", help="the algorithm of --policy (sac, td3, iql, ...)")
    collect.add_argument("--n-steps", type=int)
    collect.add_argument("--n-episodes", type=int)
    collect.add_argument("--deterministic", action="store_true")
    collect.add_argument("--seed", type=int, default=0)
    collect.add_argument("--ref-min-score", type=float)
    collect.add_argument("--ref-max-score", type=float)
    collect.add_argument("--overwrite", action="store_true")
    collect.set_defaults(func=cmd_collect)

    evaluate = sub.add_parser("evaluate", help="evaluate a saved model")
    evaluate.add_argument("--algo", required=True, choices=list(ALGOS))
    evaluate.add_argument("--model", required=True, help="path of the saved model zip")
    evaluate.add_argument("--env")
    evaluate.add_argument("--dataset", help="dataset whose reference scores normalize the return")
    evaluate.add_argument("--n-episodes", type=int, default=10)
    evaluate.add_argument("--device", default="auto")
    evaluate.set_defaults(func=cmd_evaluate)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if getattr(args, "command", None) == "collect" and not args.recipe and args.n_steps is None and args.n_episodes is None:
        args.n_steps = 10_000
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
