"""The algorithms by name, once for every front end: ``sb3-offline``'s verbs, the experiments runner, RL Zoo.

Each algorithm is declared once, in its own folder (``ALGORITHMS`` in ``sb3_offline/<folder>/__init__.py``, an
:class:`~sb3_offline.common.declaration.Algorithm` each); this module finds those declarations and derives the tables
below from them, so adding an algorithm edits nothing here (``docs/guide/contributing.md``). SB3's own off-policy
algorithms (``sac``, ``td3``, ``ddpg``) are here too, for the seed study's protocols, which compare against them.
"""

from __future__ import annotations

import importlib
import pkgutil
from typing import Any

import sb3_offline
from sb3_offline.common.declaration import Algorithm

# The package's folders that are not algorithms (its layers and tools). Every other folder declares ALGORITHMS.
NOT_ALGORITHMS = frozenset({"common", "datasets", "envs", "experiments", "hyperparams", "ope", "run", "zoo"})


def _declarations() -> dict[str, Algorithm]:
    found: dict[str, Algorithm] = {}
    for module in sorted(pkgutil.iter_modules(sb3_offline.__path__), key=lambda m: m.name):
        if not module.ispkg or module.name in NOT_ALGORITHMS or module.name.startswith("_"):
            continue
        folder = importlib.import_module(f"sb3_offline.{module.name}")
        declared = getattr(folder, "ALGORITHMS", None)
        if not declared or not all(isinstance(a, Algorithm) for a in declared):
            raise ImportError(f"sb3_offline/{module.name}/__init__.py declares no ALGORITHMS = (Algorithm(...), ...): "
                              "every algorithm folder declares its algorithms (docs/guide/contributing.md)")  # fmt: skip
        for algorithm in declared:
            if algorithm.name in found:
                raise ImportError(f"two algorithms are named {algorithm.name!r} (sb3_offline/{module.name})")
            found[algorithm.name] = algorithm
    return found


# Every algorithm of this package, by name, in the folders' order; then the Box-action and the Discrete-action ones
# (an algorithm that takes both, BC, is in both).
DECLARATIONS: dict[str, Algorithm] = _declarations()
ALGOS: dict[str, Algorithm] = {name: a for name, a in DECLARATIONS.items() if a.box}
DISCRETE_ALGOS: dict[str, Algorithm] = {name: a for name, a in DECLARATIONS.items() if a.discrete}
# SB3's off-policy algorithms the experiments compare against (online only: they train on no dataset).
SB3_ALGOS = {"sac": "stable_baselines3:SAC", "td3": "stable_baselines3:TD3", "ddpg": "stable_baselines3:DDPG"}

# Step counts that a YAML file may write as integer-valued floats (RL Zoo's `n_timesteps: !!float 1e6`).
INT_KEYS = ("offline_steps", "online_steps", "learning_starts", "buffer_size", "batch_size", "gradient_steps", "n_timesteps")

# How evaluation episodes start (sb3_offline.run.evaluation_callback). "fixed-starts": every evaluation's episode k
# (k = 0 .. n - 1) resets with seed EVAL_SEED + k, the same list at every evaluation point, for every algorithm and
# seed, so a model's figure is a function of the model alone. "continued", the rule of experiments started before it:
# the evaluation env is reset once with EVAL_SEED_OFFSET + the run's seed and each evaluation continues its stream.
EVAL_RULES = ("fixed-starts", "continued")
EVAL_SEED = 10_000
EVAL_SEED_OFFSET = 10_000


class UnknownAlgorithmError(ValueError):
    """An algorithm name that is in neither table."""


def names(**flags: bool) -> list[str]:
    """This package's algorithms whose declaration has every flag given (``names(offline=True, box=True)``)."""
    return [name for name, a in DECLARATIONS.items() if all(getattr(a, flag) == value for flag, value in flags.items())]


def declaration(name: str) -> Algorithm:
    """The declaration of this package's algorithm ``name``."""
    if name not in DECLARATIONS:
        raise UnknownAlgorithmError(f"unknown algorithm {name!r}; available: {', '.join(DECLARATIONS)}")
    return DECLARATIONS[name]


def algo_class(name: str, sb3: bool = True) -> type:
    """The class of the algorithm ``name`` (one of :data:`DECLARATIONS`, or with ``sb3`` one of :data:`SB3_ALGOS`)."""
    if sb3 and name in SB3_ALGOS:
        module, _, attr = SB3_ALGOS[name].partition(":")
        return getattr(importlib.import_module(module), attr)
    if name not in DECLARATIONS:
        known = [*DECLARATIONS, *(SB3_ALGOS if sb3 else {})]
        raise UnknownAlgorithmError(f"unknown algorithm {name!r}; available: {', '.join(known)}")
    return DECLARATIONS[name].load()


def int_steps(params: dict[str, Any]) -> dict[str, Any]:
    """``params`` with the :data:`INT_KEYS` that a YAML file wrote as integer-valued floats made ints."""
    return {k: int(v) if k in INT_KEYS and isinstance(v, float) and v.is_integer() else v for k, v in params.items()}
