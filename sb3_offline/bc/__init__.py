from sb3_offline.bc.bc import BC, top_episodes
from sb3_offline.bc.policies import BCPolicy, CategoricalActor, MlpPolicy
from sb3_offline.common.declaration import Algorithm
from sb3_offline.common.samplers import convert_common


def sample_bc_params(trial, n_actions: int, n_envs: int, additional_args: dict) -> dict:
    """BC: the learning rate, the batch size, the networks' size and the fraction of best episodes kept."""
    params = {
        "learning_rate": trial.suggest_float("learning_rate", 1e-5, 1e-3, log=True),
        "batch_size_pow": trial.suggest_int("batch_size_pow", 6, 8),
        "net_arch": trial.suggest_categorical("net_arch", ["small", "medium", "big"]),
        "top_fraction": trial.suggest_categorical("top_fraction", [0.1, 0.25, 0.5, 1.0]),
    }
    return convert_common(params)


ALGORITHMS = (
    Algorithm("bc", BC, sample_bc_params, online=False, discrete=True, tiny={"top_fraction": 0.5}),
)

__all__ = ["ALGORITHMS", "BC", "BCPolicy", "CategoricalActor", "MlpPolicy", "top_episodes"]
