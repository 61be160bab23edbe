"""A training run's folder in RL Zoo's layout: ``LOGDIR/<algo>/<env>_<k>/`` with ``config.yml``, ``result.json``, the
model, ``evaluations.npz``, and RL Zoo's own ``<env>/config.yml`` and ``<env>/args.yml``, so that RL Zoo's ``enjoy``
and ``plots`` read a run of ``sb3-offline train`` as one of their own."""

from __future__ import annotations

import json
import os
from typing import Any

import gymnasium as gym
import yaml

from sb3_offline.files import atomic_open
from sb3_offline.run import dataset_env
from sb3_offline.run.options import TrainOptions


def run_folder(log_folder: str, algo: str, name: str, suffix: str = "") -> str:
    """``LOGDIR/<algo>/<name>_<k><suffix>`` with ``k`` one more than the largest already there (RL Zoo's layout;
    ``suffix``: RL Zoo's ``-uuid``, ``_<uuid4>``).

    Race-free: a folder another process created first is skipped, so runs started at once get different folders."""
    base = os.path.join(log_folder, algo)
    os.makedirs(base, exist_ok=True)
    # Not RL Zoo's get_latest_run_id: importing rl_zoo3 patches gymnasium's TimeLimit for the whole process.
    taken = [d[len(name) + 1 :].split("_")[0] for d in os.listdir(base) if d.startswith(name + "_")]
    k = max([int(t) for t in taken if t.isdigit()], default=0) + 1
    while True:
        path = os.path.join(base, f"{name}_{k}{suffix}")
        try:
            os.makedirs(path)
            return path
        except FileExistsError:
            k += 1


def write_run_file(path: str, content: Any) -> None:
    """``config.yml`` / ``result.json`` of a run folder, written atomically (whole or not at all)."""
    with atomic_open(path, "w") as f:
        if path.endswith(".json"):
            json.dump(content, f, indent=2)
        else:
            yaml.safe_dump(content, f, sort_keys=False)


def yaml_safe(value: Any) -> Any:
    """``value`` as plain YAML: classes by their path, anything else unknown by its repr."""
    if isinstance(value, dict):
        return {k: yaml_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [yaml_safe(v) for v in value]
    if isinstance(value, type):
        return f"{value.__module__}.{value.__qualname__}"
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    return repr(value)  # a schedule, an action noise...


def spec_summary(env: gym.Env) -> dict[str, Any]:
    spec = env.unwrapped.spec if env.spec is None else env.spec
    return {"id": spec.id, "kwargs": yaml_safe(dict(spec.kwargs)), "max_episode_steps": spec.max_episode_steps}


def first_env(env: Any) -> Any:
    return env.envs[0] if hasattr(env, "envs") else env


def write_zoo_files(
    folder: str, env_name: str, options: TrainOptions, params: dict, special: dict, env_kwargs: dict, env_id: str,
    source: Any = None,
) -> None:
    """RL Zoo's ``<run>/<env>/config.yml`` (the hyperparameters) and ``args.yml`` (the command's arguments), so that
    RL Zoo's ``enjoy`` and ``plots`` read a run of ``sb3-offline train`` as one of their own."""
    zoo_dir = os.path.join(folder, env_name)
    os.makedirs(zoo_dir, exist_ok=True)
    hyperparams = {**params, **special, "dataset": options.dataset}
    hyperparams.pop("action_noise", None)
    if options.env is None and options.dataset is not None:  # the dataset's env: its kwargs and step limit, for `enjoy`
        env_kwargs = {**dataset_env(source or options.dataset)[1], **env_kwargs}
    if env_kwargs:
        hyperparams["env_kwargs"] = env_kwargs
    write_run_file(os.path.join(zoo_dir, "config.yml"), yaml_safe(dict(sorted(hyperparams.items()))))
    arguments = options.arguments()
    arguments.update(env=env_id, env_kwargs=env_kwargs or None)
    write_run_file(os.path.join(zoo_dir, "args.yml"), yaml_safe(arguments))
