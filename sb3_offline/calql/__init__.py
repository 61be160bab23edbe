from sb3_offline.calql.calql import CQL, CalQL
from sb3_offline.calql.policies import CQLPolicy, MlpPolicy

__all__ = ["CQL", "CQLPolicy", "CalQL", "MlpPolicy"]
