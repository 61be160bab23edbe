"""The seed study's hyperparameters (its appendix, "Hyperparameters"), which ``sb3-offline experiment uniform`` and
``offline-to-online`` use by default: its two protocols with its settings.

Every algorithm: hidden size 256 (two layers), learning rate 3e-4, discount 0.99, batch 256, replay buffer 200,000,
target update rate 0.01. AFU: gradient reduction (``rho``) 0.5. IQL: expectile 0.9, inverse temperature 3.0. Cal-QL:
conservative factor 5, 4 random repetitions. DDPG's exploration noise (0.1) is left out: DDPG runs only under the
uniform protocol, where every action is drawn uniformly and the policy's noise never reaches the data.

What the study does not give stays as each algorithm has it (SB3's defaults for SAC / DDPG, this project's yml for
the offline-to-online algorithms on the dataset's env, e.g. Cal-QL's actor learning rate and mixing ratio); ``-params``
override both.
"""

from __future__ import annotations

from typing import Any

from sb3_offline.registry import DECLARATIONS

COMMON: dict[str, Any] = {
    "learning_rate": 3e-4,
    "gamma": 0.99,
    "batch_size": 256,
    "buffer_size": 200_000,
    "tau": 0.01,
    "policy_kwargs": {"net_arch": [256, 256]},
}
# Each algorithm's own settings from the study are in its declaration (``study=``).
PER_ALGO: dict[str, dict[str, Any]] = {name: dict(a.study) for name, a in DECLARATIONS.items() if a.study}


def study_hyperparams(algo: str) -> dict[str, Any]:
    """The study's settings for ``algo`` (a fresh dict: safe to update)."""
    return {**COMMON, "policy_kwargs": dict(COMMON["policy_kwargs"]), **PER_ALGO.get(algo, {})}
