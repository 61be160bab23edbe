"""RL-Zoo-style hyperparameter files, one per algorithm, keyed by dataset id, then env id, then ``default``."""

from __future__ import annotations

import inspect
import os
from typing import Any

import yaml
from stable_baselines3.common.utils import LinearSchedule

from sb3_offline.hyperparams.safe_eval import parse_kwargs

HYPERPARAMS_DIR = os.path.dirname(__file__)
# Keys of a YAML entry that are not constructor arguments: ours, then RL Zoo's keys for the env and the run, which
# `sb3-offline train` applies as RL Zoo does (or refuses with the reason: see `sb3_offline.cli.zoo_keys`).
ZOO_KEYS = (
    "env_kwargs",
    "env_wrapper",
    "vec_env_wrapper",
    "callback",
    "n_envs",
    "frame_stack",
    "normalize",
    "monitor_kwargs",
    "noise_type",
    "noise_std",
)
# `dataset` too: a yml written for RL Zoo's train loop names its dataset (`--dataset` / `-params dataset:` win).
SPECIAL_KEYS = ("n_timesteps", "policy", "dataset", *ZOO_KEYS)


def parse_schedule(name: str, value: Any) -> Any:
    """RL Zoo's ``lin_<x>``: a rate falling linearly from ``x`` to 0 over the run (SB3's ``LinearSchedule``); other
    values as they are. Only ``learning_rate`` takes a schedule."""
    if not (isinstance(value, str) and value.startswith("lin_")):
        return value
    if name != "learning_rate":
        raise ValueError(f"{name}: {value!r}: only learning_rate takes a schedule (lin_<x>); give {name} a number")
    try:
        start = float(value[len("lin_") :])
    except ValueError:
        raise ValueError(f"{name}: {value!r} is not lin_<number> (e.g. lin_3e-4)") from None
    return LinearSchedule(start, 0.0, 1.0)


def read_yaml(path: str) -> dict[str, Any]:
    """A hyperparameter file's table; a file that is not plain YAML (a syntax error, or a tag such as ``!!python``
    that safe loading refuses) is a ValueError naming the file, the line and the problem."""
    with open(path) as f:
        try:
            content = yaml.safe_load(f) or {}
        except yaml.YAMLError as e:
            mark = getattr(e, "problem_mark", None)
            where = f", line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
            problem = getattr(e, "problem", None) or str(e).splitlines()[0]
            raise ValueError(f"{path}{where}: not a plain YAML hyperparameter file ({problem})") from None
    if not isinstance(content, dict):
        raise ValueError(f"{path}: a hyperparameter file maps dataset/env ids to dicts of hyperparameters")
    return content


def lookup(table: dict[str, Any], keys: list[str | None], source: str) -> tuple[str, dict[str, Any]]:
    """The first entry of ``table`` among ``keys`` (dataset id, env id), else ``default``."""
    for key in [*[k for k in keys if k], "default"]:
        if key in table:
            return key, dict(table[key] or {})
    raise KeyError(f"{source} has no entry for {', '.join(k for k in keys if k)} and no `default` entry")


def constructor_parameters(algo_class: type) -> list[str]:
    """The keyword arguments ``algo_class(...)`` accepts, following ``**kwargs`` up to the parent classes."""
    names: list[str] = []
    for cls in algo_class.__mro__:
        if "__init__" not in vars(cls):
            continue
        parameters = inspect.signature(cls.__init__).parameters.values()
        names += [p.name for p in parameters if p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]
        if not any(p.kind == p.VAR_KEYWORD for p in parameters):
            break
    return list(dict.fromkeys(names))


def check_names(algo_class: type, names, source: str) -> None:
    """Refuse hyperparameter names that ``algo_class(...)`` does not take (the message lists the valid ones)."""
    valid = [p for p in constructor_parameters(algo_class) if p not in ("self", "env", "dataset")]
    valid = [p for p in valid if not p.startswith("_")]
    unknown = sorted(set(names) - set(valid) - set(SPECIAL_KEYS))
    if unknown:
        raise ValueError(
            f"{source}: unknown hyperparameter(s) {', '.join(unknown)} for {algo_class.__name__}. "
            f"Valid keys: {', '.join(sorted({*valid, *SPECIAL_KEYS}))}"
        )


def load_hyperparams(
    algo_class: type,
    algo: str,
    dataset: str | None,
    env_id: str | None,
    conf_file: str | None = None,
    overrides: dict[str, Any] | None = None,
):
    """Hyperparameters for ``algo`` from ``conf_file`` (or the packaged ``<algo>.yml``), then ``overrides`` (the
    CLI's ``-params``), validated against the constructor's signature and parsed.

    :return: the key that matched, the constructor kwargs, and the special keys (``n_timesteps``, ``policy``).
    :raises ValueError: an unknown hyperparameter key (the message lists the valid ones).
    """
    path = conf_file or os.path.join(HYPERPARAMS_DIR, f"{algo}.yml")
    key, params = lookup(read_yaml(path), [dataset, env_id], path)
    check_names(algo_class, params, f"{path} [{key}]")
    check_names(algo_class, overrides or {}, "-params")
    params.update(overrides or {})
    special = {k: params.pop(k) for k in SPECIAL_KEYS if k in params}
    for name in list(params):
        if name.endswith("_kwargs") and params[name] is not None:
            params[name] = parse_kwargs(params[name], name)
        elif name.endswith("learning_rate"):
            params[name] = parse_schedule(name, params[name])
    for name in ("env_kwargs", "monitor_kwargs"):
        if special.get(name) is not None:
            special[name] = parse_kwargs(special[name], name)
    return key, params, special


def yml_dataset_ids() -> list[str]:
    """The dataset ids the packaged yml files have entries for (the keys with a ``/``: this project's recipes and
    published Minari datasets such as ``mujoco/hopper/medium-v0``), sorted."""
    found: set[str] = set()
    for name in sorted(os.listdir(HYPERPARAMS_DIR)):
        if name.endswith(".yml"):
            found.update(str(key) for key in read_yaml(os.path.join(HYPERPARAMS_DIR, name)) if "/" in str(key))
    return sorted(found)
