"""RL Zoo drives sb3-offline: every algorithm (the Discrete-action ones included) registered in ``rl_zoo3.ALGOS``,
with an Optuna sampler each.

Needs the ``[zoo]`` extra (``pip install "sb3-offline[zoo]"``)::

    python -m sb3_offline.zoo.train --algo iql --dataset sb3-offline/pendulum/medium-v0 -n 30000
    python -m sb3_offline.zoo.enjoy --algo iql --env Pendulum-v1 -f logs --load-best --no-render

Both run RL Zoo's own ``train`` / ``enjoy`` (its ``ExperimentManager``, log layout, callbacks, ``-optimize``) after
:func:`register`. From Python, call :func:`register` once, then use ``rl_zoo3`` as usual.
"""

from __future__ import annotations

from sb3_offline.registry import DECLARATIONS, algo_class
from sb3_offline.zoo.hyperparams_opt import CONVERTERS, SAMPLERS


def _import_zoo():
    try:  # RL Zoo is the [zoo] extra
        import rl_zoo3.hyperparams_opt
        import rl_zoo3.utils
    except ImportError as e:  # pragma: no cover - exercised only without the extra
        raise ImportError(
            "sb3_offline.zoo needs RL Zoo: pip install 'sb3-offline[zoo]' (or pip install rl_zoo3)"
        ) from e
    return rl_zoo3


def register() -> dict[str, type]:
    """Add every sb3-offline algorithm to RL Zoo's ``ALGOS`` and its samplers to ``HYPERPARAMS_SAMPLER`` /
    ``HYPERPARAMS_CONVERTER`` (idempotent). Returns the algorithms added, by RL Zoo name."""
    rl_zoo3 = _import_zoo()

    added = {name: algo_class(name) for name in DECLARATIONS}
    rl_zoo3.utils.ALGOS.update(added)
    rl_zoo3.hyperparams_opt.HYPERPARAMS_SAMPLER.update(SAMPLERS)
    rl_zoo3.hyperparams_opt.HYPERPARAMS_CONVERTER.update(CONVERTERS)
    return added


__all__ = ["register"]
