"""Optuna samplers for RL Zoo's ``-optimize``, in RL Zoo's form: each algorithm's own, from its declaration
(:mod:`sb3_offline.common.samplers` has what they share)."""

from __future__ import annotations

from sb3_offline.common.samplers import NET_ARCH, convert_common
from sb3_offline.registry import DECLARATIONS

SAMPLERS = {name: a.sampler for name, a in DECLARATIONS.items() if a.sampler is not None}
CONVERTERS = dict.fromkeys(SAMPLERS, convert_common)

__all__ = ["CONVERTERS", "NET_ARCH", "SAMPLERS", "convert_common"]
