from sb3_offline.afu.afu import AFU
from sb3_offline.afu.policies import AFUPolicy, MlpPolicy
from sb3_offline.common.declaration import Algorithm
from sb3_offline.common.samplers import convert_common, draw_common


def sample_afu_params(trial, n_actions: int, n_envs: int, additional_args: dict) -> dict:
    """AFU: the gradient-stopping parameter rho."""
    return convert_common(draw_common(trial, {"rho": trial.suggest_float("rho", 0.05, 0.9)}))


ALGORITHMS = (
    Algorithm("afu", AFU, sample_afu_params, study={"rho": 0.5}, seed_batch=True, variants=({"variant": "beta"},)),
)

__all__ = ["ALGORITHMS", "AFU", "AFUPolicy", "MlpPolicy"]
