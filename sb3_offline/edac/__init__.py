from sb3_offline.common.declaration import Algorithm
from sb3_offline.common.samplers import convert_common, draw_common
from sb3_offline.edac.edac import EDAC, SACN
from sb3_offline.edac.policies import EDACPolicy, MlpPolicy


def sample_edac_params(trial, n_actions: int, n_envs: int, additional_args: dict) -> dict:
    """EDAC: the ensemble size N and the diversity weight eta."""
    params = {"n_critics": trial.suggest_int("n_critics", 2, 20), "eta": trial.suggest_float("eta", 0.1, 10.0, log=True)}
    return convert_common(draw_common(trial, params))


def sample_sacn_params(trial, n_actions: int, n_envs: int, additional_args: dict) -> dict:
    """SAC-N: the ensemble size N."""
    return convert_common(draw_common(trial, {"n_critics": trial.suggest_int("n_critics", 2, 20)}))


ALGORITHMS = (
    Algorithm("edac", EDAC, sample_edac_params, seed_batch=True, tiny={"n_critics": 3}),
    Algorithm("sacn", SACN, sample_sacn_params, seed_batch=True, tiny={"n_critics": 2}),
)

__all__ = ["ALGORITHMS", "EDAC", "SACN", "EDACPolicy", "MlpPolicy"]
