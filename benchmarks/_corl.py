"""CORL's scripts imported from a checkout as they are, with empty stand-ins for the modules they import but do not
use in an update (d4rl, gym, pyrallis, wandb, ...). No torch here: the JAX helper imports it too."""

from __future__ import annotations

import importlib.util
import os
import sys
import types

CORL_FILES = {"td3_bc": "td3_bc.py", "awac": "awac.py", "bc": "any_percent_bc.py", "rebrac": "rebrac.py"}


class _StandIn(types.ModuleType):
    """A module whose every attribute is a harmless callable (CORL's scripts decorate and annotate with them)."""

    def __getattr__(self, name):
        if name.startswith("__"):
            raise AttributeError(name)
        return _anything


def _anything(*args, **kwargs):
    return args[0] if len(args) == 1 and callable(args[0]) and not kwargs else _anything


def load_corl(path: str, algo: str, stand_ins=("d4rl", "gym", "pyrallis", "wandb")):
    """CORL's ``algorithms/offline/<script>`` for ``algo``, imported from the checkout ``path``."""
    for name in stand_ins:
        sys.modules.setdefault(name, _StandIn(name))
    file = os.path.join(path, "algorithms", "offline", CORL_FILES[algo])
    spec = importlib.util.spec_from_file_location(f"corl_{algo}", file)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
