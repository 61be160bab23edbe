"""``python -m sb3_offline.zoo.train``: RL Zoo's own ``train`` with sb3-offline's algorithms and hyperparameters.

Every RL Zoo flag works as in ``python -m rl_zoo3.train``. Two additions:

- ``--dataset ID``: the offline phase's Minari dataset (or ``-params dataset:"'ID'"``, RL Zoo's way). Without
  ``--env``, the env is the dataset's own (its id, and its env kwargs and step limit as ``env_kwargs``).
- without ``-conf``, the hyperparameters are sb3-offline's packaged ``<algo>.yml``, looked up by dataset id, then
  env id, then ``default``, and written to a temporary RL Zoo file keyed by the env id, with ``n_timesteps``
  (``offline_steps + online_steps`` unless the entry gives it) and ``dataset`` added. The run folder's
  ``config.yml`` records them, as RL Zoo does.
"""

from __future__ import annotations

import argparse
import importlib
import os
import shutil
import sys
import tempfile
from typing import Any

import yaml

from sb3_offline.datasets.ids import resolve
from sb3_offline.files import saved_model_data
from sb3_offline.hyperparams import HYPERPARAMS_DIR, lookup, read_yaml
from sb3_offline.registry import algo_class, int_steps
from sb3_offline.run import dataset_env
from sb3_offline.zoo import register


class ZooArgumentError(SystemExit):
    def __init__(self, message: str):
        super().__init__(f"sb3_offline.zoo.train: error: {message}")


def _pre_parser() -> argparse.ArgumentParser:
    from rl_zoo3.utils import StoreDict  # RL Zoo is the [zoo] extra, and importing it patches gymnasium's TimeLimit

    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument("--algo", default="ppo")
    parser.add_argument("--env")
    parser.add_argument("--dataset")
    parser.add_argument("-conf", "--conf-file")
    parser.add_argument("-params", "--hyperparams", nargs="+", action=StoreDict, default={})
    parser.add_argument("--env-kwargs", nargs="+", action=StoreDict)
    parser.add_argument("--eval-env-kwargs", nargs="+", action=StoreDict)
    parser.add_argument("-i", "--trained-agent", default="")
    parser.add_argument("-n", "--n-timesteps", type=int, default=-1)
    parser.add_argument("--gym-packages", nargs="+", default=[])
    return parser


def zoo_hyperparams(algo: str, dataset: str | None, env_id: str, overrides: dict[str, Any]) -> tuple[str, dict[str, Any]]:
    """sb3-offline's entry for (dataset, env) in RL Zoo's form: the key it came from, and the entry with
    ``n_timesteps`` and ``dataset``."""
    algo_class(algo, sb3=False)  # a clear error for an unknown name
    path = os.path.join(HYPERPARAMS_DIR, f"{algo}.yml")
    key, params = lookup(read_yaml(path), [dataset, env_id], path)
    params = int_steps(params)
    params.setdefault("policy", "MlpPolicy")
    dataset = overrides.get("dataset", dataset)
    if dataset is not None:
        params["dataset"] = dataset
    offline = int(overrides.get("offline_steps", params.get("offline_steps", 0)) or 0)
    if "dataset" not in params and offline > 0:
        if "offline_steps" in overrides:
            raise ZooArgumentError(f"offline_steps={offline} trains on a dataset: give --dataset ID")
        params["offline_steps"] = 0  # online only, as `sb3-offline train --env` without a dataset
        offline = 0
    if "dataset" not in params and "normalize_observations" not in overrides:  # the yml's takes a dataset's statistics
        params.pop("normalize_observations", None)
    online = int(overrides.get("online_steps", params.get("online_steps", 0)) or 0)
    params.setdefault("n_timesteps", offline + online)
    return key, params


def _drop(argv: list[str], names: tuple[str, ...]) -> list[str]:
    """``argv`` without the options ``names`` and their values (the words up to the next option)."""
    out, skipping = [], False
    for word in argv:
        if word in names:
            skipping = True
            continue
        if skipping and not word.startswith("-"):
            continue
        skipping = False
        out.append(word)
    return out


def _as_store_dict(kwargs: dict[str, Any]) -> list[str]:
    """``key:value`` words that RL Zoo's ``StoreDict`` evaluates back into ``kwargs``."""
    return [f"{key}:{value!r}" for key, value in kwargs.items()]


def _remaining_steps(model_path: str, offline_steps: int, online_steps: int) -> int:
    """What is left of an ``offline_steps + online_steps`` schedule for the saved model at ``model_path``: its
    offline phase goes on where it stopped (see ``OfflineAlgorithm.learn``), then ``online_steps``."""
    data = saved_model_data(model_path)
    if data is None:
        raise ZooArgumentError(f"{model_path} is not a readable SB3 model zip")
    done = data.get("offline_steps_done", min(int(data.get("num_timesteps", 0)), int(data.get("offline_steps", 0))))
    return max(0, offline_steps + online_steps - min(int(done), offline_steps))


def prepare_argv(argv: list[str]) -> list[str]:
    """RL Zoo's arguments for an sb3-offline run: ``--dataset`` taken out (into ``-conf`` or ``-params``), ``--env``
    and ``-conf`` filled in, the dataset's env kwargs and step limit passed as ``--env-kwargs`` (and
    ``--eval-env-kwargs``, from Minari's ``eval_env_spec``) merged under the user's, and, with ``-i`` and no ``-n``,
    ``-n`` set to what is left of the model's schedule."""
    known, _ = _pre_parser().parse_known_args(argv)
    argv = _drop([a for a in argv if not a.startswith("--dataset=")], ("--dataset",))
    for module in known.gym_packages:
        importlib.import_module(module)
    dataset = known.dataset or known.hyperparams.get("dataset")
    env_id = known.env
    if dataset is not None:
        source = resolve(dataset)  # opened once for both envs' kwargs
        dataset_env_id, train_kwargs = dataset_env(source)
        if env_id is None:
            env_id = dataset_env_id
            argv += ["--env", env_id]
        if env_id == dataset_env_id:  # RL Zoo's eval env takes only --eval-env-kwargs / --env-kwargs, not the yml's
            eval_kwargs = dataset_env(source, eval_env=True)[1]
            user = known.env_kwargs or {}
            train_kwargs = {**train_kwargs, **user}
            eval_kwargs = {**eval_kwargs, **(known.eval_env_kwargs if known.eval_env_kwargs is not None else user)}
            argv = _drop(argv, ("--env-kwargs", "--eval-env-kwargs"))
            argv += ["--env-kwargs", *_as_store_dict(train_kwargs)] if train_kwargs else []
            argv += ["--eval-env-kwargs", *_as_store_dict(eval_kwargs)] if eval_kwargs else []
    if env_id is None:
        raise ZooArgumentError("give --dataset ID (the env is the dataset's) or --env ID")
    if known.conf_file is None:
        _, params = zoo_hyperparams(known.algo, dataset, env_id, known.hyperparams)
        folder = tempfile.mkdtemp(prefix="sb3-offline-zoo-")
        conf = os.path.join(folder, f"{known.algo}.yml")
        with open(conf, "w") as f:
            yaml.safe_dump({env_id: params}, f, sort_keys=True)
        argv += ["-conf", conf]
        schedule = (int(params.get("offline_steps", 0)), int(params.get("online_steps", 0)))
    else:
        if known.dataset is not None:  # into -params, beside the user's (a second -params would replace them)
            at = next((i for i, a in enumerate(argv) if a in ("-params", "--hyperparams")), None)
            item = f"dataset:{known.dataset!r}"
            argv = [*argv[: at + 1], item, *argv[at + 1 :]] if at is not None else [*argv, "-params", item]
        schedule = None
    if known.trained_agent and known.n_timesteps <= 0 and schedule is not None:
        overrides = known.hyperparams
        left = _remaining_steps(known.trained_agent, overrides.get("offline_steps", schedule[0]),
                                overrides.get("online_steps", schedule[1]))  # fmt: skip
        if left == 0:
            raise ZooArgumentError(f"{known.trained_agent} has run its whole schedule: give -n N for N more steps")
        argv += ["-n", str(left)]
    return argv


def main(argv: list[str] | None = None) -> None:
    register()
    from rl_zoo3.train import train  # RL Zoo is the [zoo] extra

    argv = prepare_argv(sys.argv[1:] if argv is None else argv)
    saved = sys.argv
    sys.argv = [saved[0], *argv]
    try:
        train()
    finally:
        sys.argv = saved
        conf = argv[argv.index("-conf") + 1] if "-conf" in argv else ""
        if os.path.basename(os.path.dirname(conf)).startswith("sb3-offline-zoo-"):  # the file written above
            shutil.rmtree(os.path.dirname(conf), ignore_errors=True)


if __name__ == "__main__":
    main()
