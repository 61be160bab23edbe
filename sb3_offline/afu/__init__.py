from sb3_offline.afu.afu import AFU
from sb3_offline.afu.policies import AFUPolicy, MlpPolicy

__all__ = ["AFU", "AFUPolicy", "MlpPolicy"]
