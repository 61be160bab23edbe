from sb3_offline.common.declaration import Algorithm
from sb3_offline.common.samplers import convert_common, draw_actor_rate, draw_common, draw_expectile_beta
from sb3_offline.iql.iql import IQL
from sb3_offline.iql.policies import IQLPolicy, MlpPolicy


def sample_iql_params(trial, n_actions: int, n_envs: int, additional_args: dict) -> dict:
    """IQL: the expectile tau and the inverse temperature beta of the advantage weights."""
    return convert_common(draw_common(trial, draw_actor_rate(trial, draw_expectile_beta(trial, {}))))


ALGORITHMS = (
    Algorithm("iql", IQL, sample_iql_params, study={"expectile": 0.9, "beta": 3.0}, seed_batch=True),
)

__all__ = ["ALGORITHMS", "IQL", "IQLPolicy", "MlpPolicy"]
