"""Offline and offline-to-online reinforcement learning for Stable-Baselines3."""

from types import ModuleType as _ModuleType

# The algorithms and the public helpers, one line each (a new algorithm's folder adds its own line: see
# docs/guide/contributing.md)
from sb3_offline.afu import AFU as AFU
from sb3_offline.awac import AWAC as AWAC
from sb3_offline.bc import BC as BC
from sb3_offline.calql import CQL as CQL
from sb3_offline.calql import CalQL as CalQL
from sb3_offline.common.seed_batch import SeedBatch as SeedBatch
from sb3_offline.datasets import collect_dataset as collect_dataset
from sb3_offline.datasets import load_offline_data as load_offline_data
from sb3_offline.datasets import make_dataset as make_dataset
from sb3_offline.datasets import normalized_score as normalized_score
from sb3_offline.discrete import DiscreteBCQ as DiscreteBCQ
from sb3_offline.discrete import DiscreteCQL as DiscreteCQL
from sb3_offline.discrete import DiscreteIQL as DiscreteIQL
from sb3_offline.edac import EDAC as EDAC
from sb3_offline.edac import SACN as SACN
from sb3_offline.iql import IQL as IQL
from sb3_offline.rebrac import ReBRAC as ReBRAC
from sb3_offline.td3_bc import TD3BC as TD3BC

__version__ = "0.1.0"

# Every name imported above (the subpackages that the imports bind apart)
__all__ = sorted(name for name, value in dict(globals()).items()
                 if not name.startswith("_") and not isinstance(value, _ModuleType))  # fmt: skip
