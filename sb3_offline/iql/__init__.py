from sb3_offline.iql.iql import IQL
from sb3_offline.iql.policies import IQLPolicy, MlpPolicy

__all__ = ["IQL", "IQLPolicy", "MlpPolicy"]
