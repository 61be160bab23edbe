"""An algorithm declared once, in its own folder: ``ALGORITHMS = (Algorithm(...), ...)`` in ``<folder>/__init__.py``.

:mod:`sb3_offline.registry` finds the declarations, and everything that names algorithms derives from them: the
registry and the CLI's choices, the RL Zoo wrappers and their Optuna samplers, the experiments runner and its
protocols, the seed study's settings, the docs index and every shared test table. Adding an algorithm is one folder
(``docs/guide/contributing.md``).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class Algorithm:
    """One algorithm, as every front end and shared test sees it.

    :param name: its name in the CLI, the yml and RL Zoo (lower case, RL Zoo's style), e.g. ``"iql"``
    :param cls: the class, or ``"module:Class"`` for one that needs an optional extra (imported on first use)
    :param sampler: RL Zoo's ``-optimize`` sampler, ``sampler(trial, n_actions, n_envs, additional_args) -> kwargs``
        (the helpers of :mod:`sb3_offline.common.samplers` draw the values every algorithm shares)
    :param study: the seed study's own settings for it, over :data:`sb3_offline.experiments.study.COMMON`
    :param offline: it trains on a dataset (the ``offline`` and ``select`` protocols take it)
    :param online: it goes on online after the offline phase (``offline-to-online`` and ``uniform`` take it)
    :param box: it acts in Box (continuous) action spaces
    :param discrete: it acts in Discrete action spaces (BC takes both)
    :param seed_batch: :class:`~sb3_offline.common.seed_batch.SeedBatch` trains its seeds side by side
    :param tiny: constructor arguments small enough for the shared tests (networks, batch, ensemble sizes)
    :param variants: further argument sets the shared tests also run (each over ``tiny``), e.g. a second loss
    :param extra: the ``pip install "sb3-offline[<extra>]"`` its class needs, if any
    :param yml: its hyperparameter file's name in ``sb3_offline/hyperparams`` (default ``<name>.yml``)
    """

    name: str
    cls: type | str
    sampler: Callable[..., dict[str, Any]] | None = None
    study: dict[str, Any] = field(default_factory=dict)
    offline: bool = True
    online: bool = True
    box: bool = True
    discrete: bool = False
    seed_batch: bool = False
    tiny: dict[str, Any] = field(default_factory=dict)
    variants: tuple[dict[str, Any], ...] = ()
    extra: str | None = None
    yml: str | None = None

    def __post_init__(self):
        if not self.name or self.name != self.name.lower() or not self.name.replace("_", "").isalnum():
            raise ValueError(f"Algorithm name {self.name!r}: lower-case letters, digits and '_' (RL Zoo's style)")
        if not (self.box or self.discrete):
            raise ValueError(f"Algorithm {self.name!r} takes neither Box nor Discrete actions")
        if not (self.offline or self.online):
            raise ValueError(f"Algorithm {self.name!r} trains neither offline nor online")

    def load(self) -> type:
        """The class (imported now if it was declared as ``"module:Class"``)."""
        if not isinstance(self.cls, str):
            return self.cls
        module, _, attr = self.cls.partition(":")
        try:
            return getattr(importlib.import_module(module), attr)
        except ImportError as e:
            hint = f': pip install "sb3-offline[{self.extra}]"' if self.extra else ""
            raise ImportError(f"{self.name} needs {e.name or module}{hint}") from e

    @property
    def yml_name(self) -> str:
        return self.yml or f"{self.name}.yml"

    def test_settings(self) -> list[dict[str, Any]]:
        """The argument sets the shared tests run: ``tiny``, then each variant over it."""
        return [dict(self.tiny), *({**self.tiny, **variant} for variant in self.variants)]


__all__ = ["Algorithm"]
