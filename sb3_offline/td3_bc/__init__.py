from sb3_offline.common.declaration import Algorithm
from sb3_offline.common.samplers import convert_common, draw_common
from sb3_offline.td3_bc.policies import MlpPolicy, TD3BCPolicy
from sb3_offline.td3_bc.td3_bc import TD3BC


def sample_td3_bc_params(trial, n_actions: int, n_envs: int, additional_args: dict) -> dict:
    """TD3+BC: alpha, the weight of the normalized Q term against the behaviour-cloning term."""
    return convert_common(draw_common(trial, {"alpha": trial.suggest_float("alpha", 0.5, 10.0, log=True)}))


ALGORITHMS = (Algorithm("td3_bc", TD3BC, sample_td3_bc_params),)

__all__ = ["ALGORITHMS", "MlpPolicy", "TD3BC", "TD3BCPolicy"]
