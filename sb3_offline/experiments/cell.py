"""The cell, the unit of an experiment's work and failure: one training run of (algorithm, env or dataset, seed) under
a protocol, and what its model is built with (:func:`model_arguments`, as its ``result.json`` records them:
:func:`described_arguments`)."""

from __future__ import annotations

import copy
import json
import math
import os
import re
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sb3_offline.datasets.ids import resolve
from sb3_offline.registry import SB3_ALGOS, algo_class
from sb3_offline.run import hyperparams_for


@dataclass(frozen=True)
class Cell:
    """One training run of an experiment."""

    # "uniform" (the study's off-policy protocol), "offline" (offline steps on a dataset), "offline-to-online"
    # (hyperparams["offline_steps"] on the dataset, then the rest of ``steps`` online in the dataset's env) or
    # "select" (offline, with held-out episodes and the offline estimators at every evaluation: see select.py)
    protocol: str
    algo: str
    seed: int
    steps: int
    env: str | None = None
    dataset: str | None = None
    eval_freq: int = 1000
    eval_episodes: int = 10
    hyperparams: dict[str, Any] = field(default_factory=dict)
    # A label of the hyperparameters when an experiment trains several settings of one algorithm (a selection grid)
    variant: str = ""
    # The protocol's own settings (select: fqe_steps, soft_opc_threshold)
    options: dict[str, Any] = field(default_factory=dict)
    # How its evaluation episodes start (sb3_offline.registry.EVAL_RULES). In an experiment its folder decides
    # (evaluation_rule): "fixed-starts" for one started now, "continued" for one started before the rule.
    evaluation: str = "fixed-starts"

    @property
    def label(self) -> str:
        """The algorithm, and its variant in brackets when it has one: ``calql[no-max-backup]``."""
        return f"{self.algo}[{self.variant}]" if self.variant else self.algo

    @property
    def name(self) -> str:
        target = (self.dataset or self.env or "").replace("/", "-")
        return f"{self.label}__{target}__seed{self.seed}"


def model_class(cell: Cell):
    """The class a cell trains (and its ``model.zip`` loads with): offline-to-online SAC is SAC-N."""
    return algo_class("sacn" if cell.protocol == "offline-to-online" and cell.algo == "sac" else cell.algo)


def finished(folder: str, cell: Cell) -> bool:
    return os.path.isfile(os.path.join(folder, "cells", cell.name, "result.json"))


def yml_offline_steps(algo: str, dataset: str) -> int:
    """The packaged yml's ``offline_steps`` for ``algo`` on ``dataset`` (by dataset id, then its env's id): the
    offline protocol's budget when none is given."""
    _, params, _ = hyperparams_for(algo, dataset, resolve(dataset).env_id)
    steps = params.get("offline_steps")
    if not steps:
        raise ValueError(f"{algo}.yml gives no offline_steps for {dataset}: give --steps")
    return int(steps)


def model_arguments(cell: Cell, eval_env_id: str | None) -> tuple[str, dict[str, Any]]:
    """The policy and the keyword arguments a cell's model is built with (``dataset`` and ``seed`` apart): the cell's
    own hyperparameters over the packaged yml's entry for its data (offline protocols), or over the protocol's
    defaults (uniform)."""
    kwargs = copy.deepcopy(cell.hyperparams)  # SB3 writes into policy_kwargs: each cell its own copy
    if cell.protocol == "uniform":
        if cell.algo not in SB3_ALGOS:
            kwargs.setdefault("offline_steps", 0)
        # One gradient step per sample from the first on: the data are uniform already, so a random warm-up adds
        # nothing (and AFU's 10,000-step default would leave short runs untrained).
        kwargs.setdefault("learning_starts", 0)
        return "MlpPolicy", kwargs
    assert cell.dataset is not None
    if cell.protocol in ("offline", "select"):
        _, params, special = hyperparams_for(cell.algo, cell.dataset, eval_env_id, kwargs)
        params.update(offline_steps=cell.steps, online_steps=0)
    else:  # offline-to-online
        if cell.algo == "sac":  # SAC offline is SAC-N with 2 critics, on the same schedule (model_class)
            kwargs.setdefault("n_critics", 2)
        # Online from the offline policy at once: no random warm-up (the yml's online-only entries for the env have
        # one, e.g. AFU's 10,000 steps, which counted from step 0 would swallow a short online phase).
        kwargs.setdefault("learning_starts", 0)
        name = "sacn" if cell.algo == "sac" else cell.algo
        _, params, special = hyperparams_for(cell.algo, cell.dataset, eval_env_id, kwargs, name=name)
        params["online_steps"] = cell.steps - params.get("offline_steps", 0)
    return special.get("policy", "MlpPolicy"), params


def _canonical(value: Any) -> Any:
    """``value`` as JSON that reads the same in every process: dicts by their keys' text, sets sorted, numpy scalars
    as Python's, NaN and infinities as text, and anything else by its repr (memory addresses left out)."""
    if isinstance(value, dict):
        return {str(k): _canonical(v) for k, v in sorted(value.items(), key=lambda kv: str(kv[0]))}
    if isinstance(value, (list, tuple)):
        return [_canonical(v) for v in value]
    if isinstance(value, (set, frozenset)):
        return sorted((_canonical(v) for v in value), key=lambda v: json.dumps(v, sort_keys=True))
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return repr(value)
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    return re.sub(r" at 0x[0-9a-fA-F]+", "", repr(value))


def described_arguments(cell: Cell, eval_env_id: str | None) -> dict[str, Any]:
    """:func:`model_arguments` as a cell's ``result.json`` records them (``model_arguments``): canonical JSON
    (:func:`_canonical`: classes, schedules and other objects by their repr), the policy under ``policy``."""
    policy, params = model_arguments(cell, eval_env_id)
    return _canonical({"policy": policy, **params})
