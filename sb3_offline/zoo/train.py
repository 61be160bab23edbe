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
import os
import shutil
import sys
import tempfile
from typing import Any

import yaml

# Step counts that a YAML file may write as integer-valued floats (1e6)
from sb3_offline.cli import INT_KEYS, dataset_env


class ZooArgumentError(SystemExit):
    def __init__(self, message: str):
        super().__init__(f"sb3_offline.zoo.train: error: {message}")


def _pre_parser() -> argparse.ArgumentParser:
    from rl_zoo3.utils import StoreDict

    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument("--algo", default="ppo")
    parser.add_argument("--env")
    parser.add_argument("--dataset")
    parser.add_argument("-conf", "--conf-file")
    parser.add_argument("-params", "--hyperparams", nargs="+", action=StoreDict, default={})
    parser.add_argument("--env-kwargs", nargs="+", action=StoreDict)
    parser.add_argument("--gym-packages", nargs="+", default=[])
    return parser


def zoo_hyperparams(algo: str, dataset: str | None, env_id: str, overrides: dict[str, Any]) -> tuple[str, dict[str, Any]]:
    """sb3-offline's entry for (dataset, env) in RL Zoo's form: the key it came from, and the entry with
    ``n_timesteps`` and ``dataset``."""
    from sb3_offline.cli import algo_class
    from sb3_offline.hyperparams import HYPERPARAMS_DIR, lookup, read_yaml

    algo_class(algo)  # a clear error for an unknown name
    path = os.path.join(HYPERPARAMS_DIR, f"{algo}.yml")
    key, params = lookup(read_yaml(path), [dataset, env_id], path)
    params = {k: int(v) if k in INT_KEYS and isinstance(v, float) and v.is_integer() else v for k, v in params.items()}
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
    online = int(overrides.get("online_steps", params.get("online_steps", 0)) or 0)
    params.setdefault("n_timesteps", offline + online)
    return key, params


def prepare_argv(argv: list[str]) -> list[str]:
    """RL Zoo's arguments for an sb3-offline run: ``--dataset`` taken out, ``--env`` and ``-conf`` filled in."""
    known, _ = _pre_parser().parse_known_args(argv)
    argv = list(argv)
    if "--dataset" in argv:
        i = argv.index("--dataset")
        del argv[i : i + 2]
    argv = [a for a in argv if not a.startswith("--dataset=")]
    import importlib

    for module in known.gym_packages:
        importlib.import_module(module)
    dataset = known.dataset or known.hyperparams.get("dataset")
    env_id, env_kwargs = known.env, {}
    if dataset is not None and (env_id is None or known.conf_file is None):
        dataset_env_id, dataset_kwargs = dataset_env(dataset)
        if env_id is None:
            env_id, env_kwargs = dataset_env_id, dataset_kwargs
            argv += ["--env", env_id]
        elif env_id == dataset_env_id:
            env_kwargs = dataset_kwargs
    if env_id is None:
        raise ZooArgumentError("give --dataset ID (the env is the dataset's) or --env ID")
    if known.conf_file is None:
        _, params = zoo_hyperparams(known.algo, dataset, env_id, known.hyperparams)
        if env_kwargs and "env_kwargs" not in params:
            params["env_kwargs"] = env_kwargs
        folder = tempfile.mkdtemp(prefix="sb3-offline-zoo-")
        conf = os.path.join(folder, f"{known.algo}.yml")
        with open(conf, "w") as f:
            yaml.safe_dump({env_id: params}, f, sort_keys=True)
        argv += ["-conf", conf]
    return argv


def main(argv: list[str] | None = None) -> None:
    from sb3_offline.zoo import register

    register()
    from rl_zoo3.train import train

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
