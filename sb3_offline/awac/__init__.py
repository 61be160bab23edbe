from sb3_offline.awac.awac import AWAC
from sb3_offline.awac.policies import AWACActor, AWACPolicy, MlpPolicy
from sb3_offline.common.declaration import Algorithm
from sb3_offline.common.samplers import convert_common, draw_common


def sample_awac_params(trial, n_actions: int, n_envs: int, additional_args: dict) -> dict:
    """AWAC: the temperature lambda of the advantage weights."""
    return convert_common(draw_common(trial, {"awac_lambda": trial.suggest_float("awac_lambda", 0.05, 3.0, log=True)}))


ALGORITHMS = (Algorithm("awac", AWAC, sample_awac_params),)

__all__ = ["ALGORITHMS", "AWAC", "AWACActor", "AWACPolicy", "MlpPolicy"]
